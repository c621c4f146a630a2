"""Parallel, checkpointed sweeps: local process pool or a dask.distributed cluster.

:func:`parallel_map` runs a picklable function over argument tuples on all local cores (a
:class:`concurrent.futures.ProcessPoolExecutor`), in this process (``workers=1``), or on a
dask.distributed scheduler (``scheduler="tcp://host:port"`` or a ``distributed.Client``), and
yields results as they finish.

:func:`run_sweep` builds a table on top of it: each finished item's rows are merged into a Parquet
file immediately and atomically (written beside it, then renamed), so the file is always readable
and holds every finished item; ``resume=True`` skips the items already in it. Rows are kept sorted
by the key columns, so an interrupted and resumed sweep yields the same table as an uninterrupted
one.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .._io import atomic_path
from ..errors import InputError
from ..progress import progress_bar

__all__ = ["SweepOutcome", "parallel_map", "run_sweep", "read_table", "default_workers"]


def default_workers() -> int:
    """All local cores (the CPU affinity mask when available)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not on Linux
        return max(os.cpu_count() or 1, 1)


def parallel_map(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], *,
                 workers: int | None = None, scheduler: Any = None
                 ) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, fn(*args[index]))`` in completion order.

    Parameters
    ----------
    fn
        A module-level (picklable) function.
    args
        Argument tuples.
    workers
        Local processes (default all cores); 1 runs in this process. Ignored with ``scheduler``.
    scheduler
        A dask.distributed scheduler address or ``distributed.Client``: run there instead.

    Closing the generator early (``break``, an exception) cancels the pending work.
    """
    if not args:
        return
    if scheduler is not None:
        yield from _dask_map(fn, args, scheduler)
        return
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if n == 1 or len(args) == 1:
        for i, a in enumerate(args):
            yield i, fn(*a)
        return
    import multiprocessing

    pool = ProcessPoolExecutor(max_workers=min(n, len(args)),
                               mp_context=multiprocessing.get_context("spawn"))
    try:
        pending = {pool.submit(fn, *a): i for i, a in enumerate(args)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                i = pending.pop(fut)
                yield i, fut.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_map(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], scheduler: Any
              ) -> Iterator[tuple[int, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise InputError(f"`scheduler` needs dask.distributed ({exc})") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=30) if own else scheduler
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the dask scheduler {scheduler!r} ({exc})") from None
    futures = [client.submit(fn, *a, pure=False) for a in args]
    index = {f.key: i for i, f in enumerate(futures)}
    try:
        for fut in as_completed(futures):
            yield index[fut.key], fut.result()
    finally:
        client.cancel(futures)
        if own:
            client.close()


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did.

    Attributes
    ----------
    table
        All rows in the checkpoint file (done before and now), sorted by the key columns.
    computed
        Items computed in this call.
    skipped
        Items skipped because the checkpoint already held them (``resume``).
    complete
        Whether every item is now in the table.
    """

    table: pd.DataFrame
    computed: int
    skipped: int
    complete: bool


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a sweep's Parquet table."""
    try:
        return pd.read_parquet(path)
    except FileNotFoundError:
        raise InputError("file not found", path=path) from None
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable Parquet table ({exc})", path=path) from None


def row_key(values: Sequence[Any]) -> tuple[Any, ...]:
    """A row's key values as compared between runs (floats rounded to 1e-9)."""
    return tuple(round(float(v), 9) if isinstance(v, float) else v for v in values)


def _write(path: Path, frames: list[pd.DataFrame], key_columns: Sequence[str]) -> pd.DataFrame:
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    if len(table):
        table = table.sort_values(list(key_columns), kind="stable").reset_index(drop=True)
    with atomic_path(path) as tmp:
        table.to_parquet(tmp, index=False)
    return table


def run_sweep(fn: Callable[..., list[dict[str, Any]]], items: Sequence[tuple[Any, ...]], *,
              keys: Sequence[tuple[Any, ...]], key_columns: Sequence[str], out_path: str | Path,
              workers: int | None = None, scheduler: Any = None, resume: bool = False,
              stop_after: int | None = None, desc: str = "targets") -> SweepOutcome:
    """Run ``fn(*item)`` for every item, checkpointing its rows into ``out_path`` (Parquet).

    Parameters
    ----------
    fn
        Picklable function returning the item's rows (dicts holding ``key_columns``).
    items
        Argument tuples, one per item.
    keys
        The key of each item (values of ``key_columns``), to recognise finished items.
    key_columns
        Columns identifying an item (rows are sorted by them, then by their order in ``fn``'s
        output).
    out_path
        The Parquet checkpoint / result table.
    workers, scheduler
        See :func:`parallel_map`.
    resume
        Keep the rows in ``out_path`` and skip their items. Without it an existing ``out_path``
        is an error (nothing is overwritten by accident).
    stop_after
        Stop (cleanly, as if interrupted) after this many items computed in this call.
    desc
        Progress bar label.
    """
    path = Path(out_path)
    if len(keys) != len(items):
        raise InputError(f"{len(items)} items but {len(keys)} keys")
    frames: list[pd.DataFrame] = []
    done: set[tuple[Any, ...]] = set()
    if path.exists():
        if not resume:
            raise InputError("already exists; pass `resume` to continue it, or choose another "
                             "output folder", path=path)
        old = read_table(path)
        missing = [c for c in key_columns if c not in old.columns]
        if len(old) and missing:
            raise InputError(f"cannot resume: the table lacks columns {missing}", path=path)
        if len(old):
            frames.append(old)
            done = {row_key(row) for row in old[list(key_columns)].itertuples(index=False)}
    todo = [i for i, k in enumerate(keys) if row_key(k) not in done]
    skipped = len(items) - len(todo)
    table = _write(path, frames, key_columns)
    computed = 0
    bar = progress_bar(total=len(todo), desc=desc, unit="target")
    try:
        if stop_after is not None and stop_after <= 0:
            todo = []
        for _j, rows in parallel_map(fn, [items[i] for i in todo], workers=workers,
                                    scheduler=scheduler):
            frames.append(pd.DataFrame(rows))
            table = _write(path, frames, key_columns)
            frames = [table]
            computed += 1
            bar.update(1)
            if stop_after is not None and computed >= stop_after:
                break
    finally:
        bar.close()
    finished = {row_key(row) for row in table[list(key_columns)].itertuples(index=False)} \
        if len(table) else set()
    complete = all(row_key(k) in finished for k in keys)
    return SweepOutcome(table=table, computed=computed, skipped=skipped, complete=complete)
