"""Hit maps and effort maps (the seed's Fig. 2): both strategies over a grid of targets.

:func:`run_hitmap` writes into ``DIR``:

``hitmap.parquet``
    One row per target and strategy: ``target_x``, ``target_z``, ``strategy``, the other fields
    of RESULT.json (``t_end_s``, ``hit``, ``min_distance_m``, ``t_hit_s``, ``J``, ``J_error``,
    ``J_effort``, ``lambda_rms_N``, ``evaluations``, ``wall_s``, ``method``, ``converged``,
    ``J_effort_dynamic``) and
    the parameters as ``p_<name>`` columns (NaN for the other strategy's names). Checkpointed
    after every finished target (atomically), so it is always readable.
``hitmap.json``
    The sweep's configuration (whip, grid, bounds, cost settings, method); ``resume`` refuses a
    different configuration.
``library_strike.npz``, ``library_prepare_strike.npz``
    The default method's simulation libraries (kept for resuming).
``repair.json``, ``repair.parquet``
    The edge pass (:mod:`mocapwhip.planning.repair`): its candidates and its finished attempts,
    merged into ``hitmap.parquet`` (column ``repaired``) when the pass is complete.
``hitmap.png`` (+ ``.svg``/``.pdf`` on request), ``summary.json``
    The figure (binary hit map, two effort maps masked to targets both strategies hit) and the
    seed's claims in numbers (:func:`summarize`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .._io import atomic_path, read_json, write_json
from ..criteria import HIT_RADIUS_M
from ..errors import InputError
from ..minjerk import PARAM_NAMES, STRATEGIES
from .cost import CostSettings
from .library import Library, load_library, sample_box, save_library, score_samples
from .optimize import METHODS, DefaultMethodSettings, is_strike_path, optimize_both, result_row
from .problem import Bounds, EngineSimulator, Simulator, StrikeProblem
from .repair import REPAIR_KEY_COLUMNS, merge_repairs, read_candidates, repair_candidates, \
    repair_starts, repair_target
from .sweep import parallel_map, read_table, run_sweep

__all__ = [
    "DEFAULT_X_RANGE",
    "DEFAULT_Z_RANGE",
    "DEFAULT_STEP",
    "PRESETS",
    "HitmapOutcome",
    "grid_targets",
    "run_hitmap",
    "summarize",
    "plot_hitmap",
    "read_hitmap",
    "HITMAP_COLUMNS",
]

#: Default grid (m): see docs/planning.md for how it was chosen.
DEFAULT_X_RANGE = (0.3, 1.0)
DEFAULT_Z_RANGE = (-0.9, -0.4)
DEFAULT_STEP = 0.05

#: Named grids: ``run_hitmap(out, **PRESETS["coarse"])``.
PRESETS: Mapping[str, Mapping[str, Any]] = {
    "default": {"x_range": DEFAULT_X_RANGE, "z_range": DEFAULT_Z_RANGE, "step": DEFAULT_STEP},
    "coarse": {"x_range": DEFAULT_X_RANGE, "z_range": DEFAULT_Z_RANGE, "step": 0.1},
}

KEY_COLUMNS = ("target_x", "target_z")
CATEGORIES = ("both", "only prepare_strike", "only strike", "neither")


def grid_targets(x_range: Sequence[float], z_range: Sequence[float], step: float
                 ) -> NDArray[np.float64]:
    """Targets on a grid, both ends of each range included, shape (m, 2), x-major.

    Raises :class:`InputError` when a range is not a whole number of steps (within 1e-6 of one).
    """
    if not (math.isfinite(step) and step > 0):
        raise InputError(f"step must be a positive number of metres, got {step}")
    axes = []
    for label, (a, b) in (("x", tuple(x_range)), ("z", tuple(z_range))):
        if not (math.isfinite(a) and math.isfinite(b) and a <= b):
            raise InputError(f"{label} range must be two numbers A <= B, got ({a}, {b})")
        n_steps = (b - a) / step
        if abs(n_steps - round(n_steps)) > 1e-6:
            raise InputError(f"{label} range {a}..{b} is not a whole number of {step} m steps; "
                             f"adjust the range or the step")
        axes.append(np.round(np.linspace(a, b, int(round(n_steps)) + 1), 9))
    xx, zz = np.meshgrid(axes[0], axes[1], indexing="ij")
    return np.column_stack([xx.ravel(), zz.ravel()])


def _solve_target(target: tuple[float, float], simulator: Simulator, method: str,
                  bounds: Bounds, settings: CostSettings, default: DefaultMethodSettings,
                  starts: tuple[Mapping[str, NDArray[np.float64]],
                                Mapping[str, NDArray[np.float64]]] | None
                  ) -> list[dict[str, Any]]:
    x, j = (None, None) if starts is None else starts
    results = optimize_both(target, simulator=simulator, method=method, bounds=bounds,
                            settings=settings, starts=x, starts_J=j, default=default)
    return [result_row(r) for r in results]


def _score_chunk(problem: StrikeProblem, x: NDArray[np.float64], targets: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return score_samples(problem, x, targets)


#: The library build writes its partial results at least this often (s).
LIBRARY_CHECKPOINT_S = 10.0


def _library(out_dir: Path, problem: StrikeProblem, targets: NDArray[np.float64], *,
             n_samples: int, seed: int, resume: bool, workers: int | None, scheduler: Any,
             chunk: int = 16) -> Library:
    """The strategy's library, built chunk by chunk and checkpointed.

    Finished chunks are written to ``library_<strategy>.partial.npz`` (atomically, at most every
    :data:`LIBRARY_CHECKPOINT_S` seconds and when the build stops for any reason), so a resumed
    sweep simulates only the chunks that were not finished; the complete library is written to
    ``library_<strategy>.npz`` and the partial file removed.
    """
    path = out_dir / f"library_{problem.strategy}.npz"
    partial = out_dir / f"library_{problem.strategy}.partial.npz"
    if resume and path.exists():
        lib = load_library(path)
        if lib.x.shape[0] == n_samples and np.allclose(lib.targets, targets):
            return lib
    lo, hi = problem.lower, problem.upper
    xs = sample_box(lo, hi, n_samples, seed=seed)
    starts = list(range(0, xs.shape[0], chunk))
    effort = np.empty(xs.shape[0])
    distance = np.empty((xs.shape[0], targets.shape[0]))
    done = np.zeros(len(starts), dtype=bool)
    if resume and partial.exists():
        try:
            with np.load(partial) as old:
                if (old["x"].shape == xs.shape and np.array_equal(old["x"], xs)
                        and np.array_equal(old["targets"], targets)
                        and int(old["chunk"]) == chunk):
                    done = old["done"].astype(bool)
                    effort[:] = old["effort"]
                    distance[:] = old["distance"]
        except (OSError, KeyError, ValueError):
            done[:] = False  # unreadable: build afresh
    elif partial.exists():
        partial.unlink()

    def save_partial() -> None:
        finished = np.repeat(done, chunk)[:xs.shape[0]]   # per sample; unfinished ones as NaN
        with atomic_path(partial) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, x=xs, targets=targets, chunk=np.array(chunk), done=done,
                     effort=np.where(finished, effort, np.nan),
                     distance=np.where(finished[:, None], distance, np.nan))

    todo = [i for i in range(len(starts)) if not done[i]]
    from ..progress import progress_bar

    bar = progress_bar(total=len(starts), desc=f"library {problem.strategy}", unit="chunk")
    bar.update(len(starts) - len(todo))
    last = time.monotonic()
    unsaved = False
    try:
        jobs = [(problem, xs[starts[i]:starts[i] + chunk], targets) for i in todo]
        for k, (e, d) in parallel_map(_score_chunk, jobs, workers=workers,
                                      scheduler=scheduler):
            i = todo[k]
            effort[starts[i]:starts[i] + len(e)] = e
            distance[starts[i]:starts[i] + len(e)] = d
            done[i] = True
            unsaved = True
            bar.update(1)
            if time.monotonic() - last >= LIBRARY_CHECKPOINT_S:
                save_partial()
                last, unsaved = time.monotonic(), False
    finally:
        bar.close()
        if unsaved and not done.all():
            save_partial()
    lib = Library(problem.strategy, xs, effort, distance, targets)
    save_library(path, lib)
    if partial.exists():
        partial.unlink()
    return lib


def _starts(libraries: Mapping[str, Library], j: int, n_starts: int,
            settings: CostSettings) -> tuple[dict[str, NDArray[np.float64]],
                                             dict[str, NDArray[np.float64]]]:
    kw = {"alpha": settings.alpha, "hit_radius_m": settings.hit_radius_m, "return_costs": True}
    sx, sj = libraries["strike"].best_starts(j, n_starts, **kw)
    combined = libraries["prepare_strike"].concat(libraries["strike"].as_prepare_strike())
    px, pj = combined.best_starts(j, n_starts, **kw)
    return {"strike": sx, "prepare_strike": px}, {"strike": sj, "prepare_strike": pj}


def _with_neighbours(starts: tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]],
                     table: pd.DataFrame, ix: NDArray[np.intp], iz: NDArray[np.intp], j: int,
                     xs_axis: NDArray[np.float64], zs_axis: NDArray[np.float64]
                     ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
    """Add the finished 4-neighbours' optima (J unknown for this target: NaN) to the starts."""
    x_starts, j_starts = dict(starts[0]), dict(starts[1])
    near = []
    for dx, dz in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        a, b = ix[j] + dx, iz[j] + dz
        if 0 <= a < xs_axis.size and 0 <= b < zs_axis.size:
            near.append((xs_axis[a], zs_axis[b]))
    if not near:
        return starts
    tx = table["target_x"].to_numpy(dtype=float)
    tz = table["target_z"].to_numpy(dtype=float)
    mask = np.zeros(len(table), dtype=bool)
    for x, z in near:
        mask |= np.isclose(tx, x, atol=1e-9) & np.isclose(tz, z, atol=1e-9)
    rows = table[mask & table["hit"].astype(bool).to_numpy()]
    for s in STRATEGIES:
        sub = rows[rows["strategy"] == s]
        if not len(sub):
            continue
        cols = [f"p_{n}" for n in PARAM_NAMES[s]]
        extra = sub[cols].to_numpy(dtype=float)
        x_starts[s] = np.vstack([x_starts[s], extra])
        j_starts[s] = np.concatenate([j_starts[s], np.full(extra.shape[0], np.nan)])
    return x_starts, j_starts


@dataclass(frozen=True)
class HitmapOutcome:
    """What :func:`run_hitmap` produced.

    Attributes
    ----------
    table
        The hit-map table (see the module docstring).
    summary
        :func:`summarize` of the table (empty when the sweep is incomplete).
    complete
        Whether every target is in the table.
    computed, skipped
        Targets computed in this call and targets found already done.
    edge_attempts
        Edge-pass attempts (one target and strategy each) computed in this call.
    wall_s
        Wall-clock time of the call (s).
    files
        Files written, by role.
    """

    table: pd.DataFrame
    summary: Mapping[str, Any]
    complete: bool
    computed: int
    skipped: int
    wall_s: float
    files: Mapping[str, Path] = field(default_factory=dict)
    edge_attempts: int = 0


def run_hitmap(out_dir: str | Path, *, whip: Any = None,
               x_range: Sequence[float] = DEFAULT_X_RANGE,
               z_range: Sequence[float] = DEFAULT_Z_RANGE, step: float = DEFAULT_STEP,
               workers: int | None = None, scheduler: Any = None, resume: bool = False,
               method: str = "default", bounds: Bounds = Bounds(),
               settings: CostSettings = CostSettings(),
               default: DefaultMethodSettings = DefaultMethodSettings(),
               n_library: int = 1024, simulator: Simulator | None = None,
               stop_after: int | None = None, figure_formats: Sequence[str] = ("png",),
               overwrite: bool = False, repair: bool = True) -> HitmapOutcome:
    """Hit map and effort maps of both strategies over a grid of targets.

    Parameters
    ----------
    out_dir
        Output folder (created).
    whip
        :class:`mocapwhip.whip.WhipParams`, a WHIP.json path or ``None`` for the seed's whip
        (:func:`mocapwhip.whip.params.resolve_whip`).
    x_range, z_range, step
        The grid (m), both ends included.
    workers, scheduler
        Local processes (default all cores) or a dask.distributed scheduler address / Client.
    resume
        Continue the sweep in ``out_dir``: finished targets are not recomputed.
    method
        ``"default"`` (library + local search) or ``"patternsearch"`` (the seed's).
    bounds, settings, default
        Parameter box, cost settings and default-method settings.
    n_library
        Library samples per strategy (default method).
    simulator
        Replaces the whip engine (e.g. a cheap stand-in in tests); must be picklable to run in
        other processes.
    stop_after
        Stop after this many targets and edge-pass attempts (as if interrupted; resume later).
    figure_formats
        Figure formats among ``png``, ``svg``, ``pdf``.
    overwrite
        Start afresh in an ``out_dir`` that holds a previous sweep (its table, libraries and
        summary are removed first). Without it (and without ``resume``) an existing table is an
        error.
    repair
        Run the edge pass after the two waves (default method only; see
        :mod:`mocapwhip.planning.repair`): every target a strategy missed next to one it hit is
        retried from the neighbours' optima.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    _check_options(out, method=method, figure_formats=figure_formats, workers=workers)
    targets = grid_targets(x_range, z_range, step)
    if simulator is None:
        simulator = EngineSimulator(whip)
        whip = simulator.whip
    whip_desc = whip.to_dict() if hasattr(whip, "to_dict") else repr(simulator)
    config = {
        "x_range": [float(v) for v in x_range], "z_range": [float(v) for v in z_range],
        "step": float(step), "method": method, "whip": whip_desc, "bounds": bounds.to_dict(),
        "settings": settings.to_dict(), "default_method": vars(default).copy(),
        "n_library": int(n_library), "repair": bool(repair and method == "default"),
    }
    repair = bool(config["repair"])
    _prepare_folder(out, config, resume=resume, overwrite=overwrite)
    table_path = out / "hitmap.parquet"
    repair_path = out / "repair.parquet"

    done_keys: set[tuple[float, float]] = set()
    if resume and table_path.exists():
        old_table = read_table(table_path)
        if len(old_table):
            done_keys = {(round(float(a), 9), round(float(b), 9))
                         for a, b in zip(old_table["target_x"], old_table["target_z"],
                                         strict=True)}
    remaining = [tuple(t) not in done_keys for t in np.round(targets, 9)]
    libraries: dict[str, Library] = {}
    if method == "default" and any(remaining):
        libraries = {
            s: _library(out, StrikeProblem(s, simulator, bounds, settings), targets,
                        n_samples=n_library, seed=default.seed, resume=resume,
                        workers=workers, scheduler=scheduler)
            for s in STRATEGIES
        }
    run = _Run(out=out, simulator=simulator, method=method, bounds=bounds, settings=settings,
               default=default, workers=workers, scheduler=scheduler, resume=resume,
               stop_after=stop_after)
    keys = [(float(t[0]), float(t[1])) for t in targets]
    computed, skipped = _waves(run, targets, keys, remaining, libraries)
    final = read_table(table_path)
    done = {(round(float(a), 9), round(float(b), 9))
            for a, b in zip(final["target_x"], final["target_z"], strict=True)} if len(final) \
        else set()
    complete = all((round(k[0], 9), round(k[1], 9)) in done for k in keys)
    attempts = 0
    if complete and repair and "repaired" not in final.columns:
        final, attempts, complete = _edge_pass(run, final, computed)
    files: dict[str, Path] = {"table": table_path, "config": out / "hitmap.json"}
    if repair and repair_path.exists():
        files["edge_pass"] = repair_path
    summary: dict[str, Any] = {}
    if complete:
        summary = summarize(final, hit_radius_m=settings.hit_radius_m)
        summary["wall_s_total_targets"] = float(final["wall_s"].sum())
        files["summary"] = write_json(out / "summary.json", summary)
        for fmt in figure_formats:
            files[f"figure_{fmt}"] = plot_hitmap(final, out / f"hitmap.{fmt}")
    return HitmapOutcome(table=final, summary=summary, complete=complete, computed=computed,
                         skipped=skipped, wall_s=time.perf_counter() - t_start, files=files,
                         edge_attempts=attempts)


def _check_options(out: Path, *, method: str, figure_formats: Sequence[str],
                   workers: int | None) -> None:
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    bad = [f for f in figure_formats if f not in ("png", "svg", "pdf")]
    if bad:
        raise InputError(f"unknown figure formats {bad}; use png, svg or pdf")
    if workers is not None and int(workers) < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if out.exists() and not out.is_dir():
        raise InputError("`out_dir` must be a folder (it is an existing file)", path=out)


def _prepare_folder(out: Path, config: dict[str, Any], *, resume: bool, overwrite: bool) -> None:
    """Clear (``overwrite``), check (``resume``: the same settings) or refuse an existing sweep,
    then write its settings (hitmap.json)."""
    config_path = out / "hitmap.json"
    table_path = out / "hitmap.parquet"
    repair_json = out / "repair.json"
    repair_path = out / "repair.parquet"
    if overwrite and not resume:
        for stale in (table_path, config_path, out / "summary.json", repair_json, repair_path,
                      *(out / f"library_{s}.npz" for s in STRATEGIES),
                      *(out / f"library_{s}.partial.npz" for s in STRATEGIES)):
            if stale.exists():
                stale.unlink()
    if resume and config_path.exists():
        old = read_json(config_path)
        if isinstance(old, dict) and "repair" not in old:
            old["repair"] = config["repair"]   # a sweep begun before the edge pass existed
        if old != _jsonish(config):
            diff = sorted(k for k in set(old) | set(config) if old.get(k) != _jsonish(config).get(k))
            raise InputError(f"cannot resume: the sweep was started with other settings "
                             f"({', '.join(diff)})", path=config_path)
    elif not resume:
        for existing in (table_path, repair_path, repair_json,
                         *(out / f"library_{s}.partial.npz" for s in STRATEGIES)):
            if existing.exists():
                raise InputError("already exists; pass `resume` to continue it, or choose "
                                 "another output folder", path=existing)
    write_json(config_path, config)


@dataclass(frozen=True)
class _Run:
    """The settings every sweep of one hit map shares."""

    out: Path
    simulator: Simulator
    method: str
    bounds: Bounds
    settings: CostSettings
    default: DefaultMethodSettings
    workers: int | None
    scheduler: Any
    resume: bool
    stop_after: int | None


def _waves(run: _Run, targets: NDArray[np.float64], keys: list[tuple[float, float]],
           remaining: list[bool], libraries: Mapping[str, Library]) -> tuple[int, int]:
    """The two waves over a checkerboard; returns the targets computed and skipped.

    The second wave's targets also start from the optima that the first wave found for their
    four neighbours (warm starts; deterministic, so a resumed sweep gives the same table).
    """
    table_path = run.out / "hitmap.parquet"
    default = run.default
    xs_axis = np.unique(targets[:, 0])
    zs_axis = np.unique(targets[:, 1])
    ix = np.searchsorted(xs_axis, targets[:, 0])
    iz = np.searchsorted(zs_axis, targets[:, 1])
    computed = skipped = 0
    for wave in (0, 1):
        members = [j for j in range(len(targets)) if (ix[j] + iz[j]) % 2 == wave]
        table = read_table(table_path) if table_path.exists() else None
        items = []
        for j in members:
            starts = None
            if libraries and remaining[j]:
                starts = _starts(libraries, j, default.n_starts + default.n_retries,
                                 run.settings)
                if wave == 1 and table is not None and len(table):
                    starts = _with_neighbours(starts, table, ix, iz, j, xs_axis, zs_axis)
            items.append((keys[j], run.simulator, run.method, run.bounds, run.settings, default,
                          starts))
        left = None if run.stop_after is None else run.stop_after - computed
        outcome = run_sweep(_solve_target, items, keys=[keys[j] for j in members],
                            key_columns=KEY_COLUMNS, out_path=table_path, workers=run.workers,
                            scheduler=run.scheduler, resume=run.resume or wave == 1,
                            stop_after=left, desc=f"hit map ({wave + 1}/2)")
        computed += outcome.computed
        skipped += outcome.skipped
        if not outcome.complete:
            break
    return computed, skipped


def _edge_pass(run: _Run, final: pd.DataFrame, computed: int) -> tuple[pd.DataFrame, int, bool]:
    """The edge pass: candidates fixed from the waves' table (kept for a resumed sweep).

    Returns the table (with the repairs merged when the pass is complete), the attempts
    computed and whether the pass is complete.
    """
    repair_json = run.out / "repair.json"
    if repair_json.exists():
        cands = read_candidates(repair_json, final)
    else:
        cands = repair_candidates(final)
        write_json(repair_json, {"candidates": [list(c) for c in cands]})
    items = []
    for x, z, s in cands:
        st, sj = repair_starts(final, (x, z), s)
        items.append(((x, z), s, run.simulator, run.bounds, run.settings, run.default, st, sj))
    left = None if run.stop_after is None else run.stop_after - computed
    pass_out = run_sweep(repair_target, items, keys=cands, key_columns=REPAIR_KEY_COLUMNS,
                         out_path=run.out / "repair.parquet", workers=run.workers,
                         scheduler=run.scheduler, resume=True, stop_after=left,
                         desc="hit map (edge pass)")
    if pass_out.complete:
        final = merge_repairs(final, pass_out.table, run.bounds)
        with atomic_path(run.out / "hitmap.parquet") as tmp:
            final.to_parquet(tmp, index=False)
    return final, pass_out.computed, pass_out.complete


def _jsonish(obj: Any) -> Any:
    import json

    from .._io import to_jsonable

    return json.loads(json.dumps(to_jsonable(obj)))


def _pivot(table: pd.DataFrame, strategy: str, column: str) -> pd.Series:
    sub = table[table["strategy"] == strategy].set_index(list(KEY_COLUMNS))
    return sub[column]


def categories(table: pd.DataFrame) -> pd.Series:
    """Category of every target: ``both``, ``only prepare_strike``, ``only strike``, ``neither``."""
    hs = _pivot(table, "strike", "hit").astype(bool)
    hp = _pivot(table, "prepare_strike", "hit").astype(bool).reindex(hs.index, fill_value=False)
    cat = np.where(hs & hp, CATEGORIES[0], np.where(hp, CATEGORIES[1],
                                                    np.where(hs, CATEGORIES[2], CATEGORIES[3])))
    return pd.Series(cat, index=hs.index, name="category")


#: Columns every hit map has (besides the RESULT.json fields and ``p_<name>`` parameters).
HITMAP_COLUMNS = ("target_x", "target_z", "strategy", "hit")


def read_hitmap(path: str | Path) -> pd.DataFrame:
    """Read hitmap.parquet (one row per target and strategy, as :func:`run_hitmap` writes it).

    Raises
    ------
    InputError
        Naming the file: not a readable Parquet table, or a table without the columns
        :data:`HITMAP_COLUMNS`.
    """
    table = read_table(path)
    missing = [c for c in HITMAP_COLUMNS if c not in table.columns]
    if missing:
        raise InputError(f"not a hit map: lacks columns {missing}", path=path)
    return table


def summarize(table: pd.DataFrame, *, hit_radius_m: float = HIT_RADIUS_M) -> dict[str, Any]:
    """The seed's claims in numbers for a finished hit-map table.

    Returns a JSON-ready dict: targets; per strategy the number of hits, the farthest hit (largest
    ``target_x``, and largest distance from the handle's rest position) and the highest hit
    (largest ``target_z``); the four categories' counts; on the common hits, on how many
    preparing and striking needs less effort (``J_effort``; also counted only when at least 1 %
    less, since preparing and striking starts from the striking-only optimum and is at most
    equal by construction) and the median and smallest effort ratio prepare/strike; and, when
    the table has ``J_effort_dynamic``, the same comparison of the effort beyond holding the
    whip still (``common_prepare_less_dynamic_effort`` of ``common_dynamic_effort_compared``,
    median / smallest / largest ratio); when the edge pass ran, per strategy the rows it
    improved (``edge_pass_improved``) and the hits it added (``edge_pass_new_hits``); with the
    parameter columns, on how many common hits preparing and striking's optimum is a
    striking-only path (``common_prepare_is_strike_path``, see
    :func:`mocapwhip.planning.optimize.is_strike_path`).
    """
    cats = categories(table)
    out: dict[str, Any] = {"targets": int(len(cats)), "hit_radius_m": hit_radius_m,
                           "strategies": {}}
    for s in STRATEGIES:
        sub = table[table["strategy"] == s]
        hits = sub[sub["hit"].astype(bool)]
        entry: dict[str, Any] = {"hits": int(len(hits))}
        if len(hits):
            far = hits.sort_values(["target_x", "target_z"]).iloc[-1]   # ties: the highest
            dist = np.hypot(hits["target_x"], hits["target_z"])
            farthest = hits.loc[dist.idxmax()]
            high = hits.sort_values(["target_z", "target_x"]).iloc[-1]  # ties: the farthest
            entry.update({
                "farthest_x_hit": [float(far["target_x"]), float(far["target_z"])],
                "farthest_from_handle_hit": [float(farthest["target_x"]),
                                             float(farthest["target_z"])],
                "farthest_from_handle_m": float(dist.max()),
                "highest_hit": [float(high["target_x"]), float(high["target_z"])],
            })
        entry["median_wall_s"] = float(sub["wall_s"].median()) if len(sub) else math.nan
        entry["median_evaluations"] = float(sub["evaluations"].median()) if len(sub) else math.nan
        out["strategies"][s] = entry
    out["categories"] = {c: int((cats == c).sum()) for c in CATEGORIES}
    if "repaired" in table.columns:
        rep = table[table["repaired"].astype(bool)]
        out["edge_pass_improved"] = {s: int((rep["strategy"] == s).sum()) for s in STRATEGIES}
        new_hit = (rep["repaired_new_hit"].astype(bool) if "repaired_new_hit" in rep.columns
                   else rep["hit"].astype(bool))
        out["edge_pass_new_hits"] = {s: int(((rep["strategy"] == s) & new_hit).sum())
                                     for s in STRATEGIES}
    es = _pivot(table, "strike", "J_effort")
    ep = _pivot(table, "prepare_strike", "J_effort").reindex(es.index)
    common = cats == CATEGORIES[0]
    out["common_hits"] = int(common.sum())
    if common.any():
        ratio = (ep[common] / es[common]).to_numpy(dtype=float)
        out["common_prepare_less_effort"] = int(np.sum(ratio < 1.0))
        out["common_prepare_less_effort_by_1pct"] = int(np.sum(ratio < 0.99))
        out["common_effort_ratio_median"] = float(np.median(ratio))
        out["common_effort_ratio_min"] = float(np.min(ratio))
        if "J_effort_dynamic" in table.columns:
            ds = _pivot(table, "strike", "J_effort_dynamic")
            dp = _pivot(table, "prepare_strike", "J_effort_dynamic").reindex(ds.index)
            dr = (dp[common] / ds[common]).to_numpy(dtype=float)
            dr = dr[np.isfinite(dr)]
            if dr.size:
                out["common_dynamic_effort_compared"] = int(dr.size)
                out["common_prepare_less_dynamic_effort"] = int(np.sum(dr < 1.0))
                out["common_dynamic_effort_ratio_median"] = float(np.median(dr))
                out["common_dynamic_effort_ratio_min"] = float(np.min(dr))
                out["common_dynamic_effort_ratio_max"] = float(np.max(dr))
        cols = [f"p_{n}" for n in PARAM_NAMES["prepare_strike"]]
        if all(c in table.columns for c in cols):
            prep = table[table["strategy"] == "prepare_strike"].set_index(
                list(KEY_COLUMNS))[cols].reindex(es.index)[common]
            out["common_prepare_is_strike_path"] = int(sum(
                is_strike_path(row) for row in prep.to_numpy(dtype=float)))
    else:
        out["common_prepare_less_effort"] = 0
        out["common_prepare_less_effort_by_1pct"] = 0
        out["common_effort_ratio_median"] = None
        out["common_effort_ratio_min"] = None
    return out


def format_summary(summary: Mapping[str, Any]) -> str:
    """A few lines of text for a :func:`summarize` dict."""
    if not summary:
        return "hit map incomplete: resume it to finish"
    lines = [f"targets: {summary['targets']}"]
    for s, e in summary["strategies"].items():
        line = f"{s}: {e['hits']} hits"
        if e["hits"]:
            line += (f"; farthest (x) {e['farthest_x_hit']}, highest {e['highest_hit']}, "
                     f"farthest from the handle {e['farthest_from_handle_m']:.3f} m")
        lines.append(line)
    lines.append("categories: " + ", ".join(f"{k} {v}" for k, v in summary["categories"].items()))
    if "edge_pass_new_hits" in summary:
        lines.append("edge pass: new hits " + ", ".join(
            f"{s} {n}" for s, n in summary["edge_pass_new_hits"].items()) + " (rows improved: "
            + ", ".join(f"{s} {n}" for s, n in summary["edge_pass_improved"].items()) + ")")
    if summary["common_hits"]:
        lines.append(f"common hits: {summary['common_hits']}; prepare_strike needs less effort "
                     f"on {summary['common_prepare_less_effort']} (at least 1 % less on "
                     f"{summary['common_prepare_less_effort_by_1pct']}; effort ratio "
                     f"prepare/strike median {summary['common_effort_ratio_median']:.4f}, "
                     f"smallest {summary['common_effort_ratio_min']:.4f})")
        if "common_prepare_is_strike_path" in summary:
            lines.append(f"prepare_strike's optimum is a striking-only path (no preparation) "
                         f"on {summary['common_prepare_is_strike_path']} of "
                         f"{summary['common_hits']} common hits")
        if summary.get("common_dynamic_effort_compared"):
            lines.append(f"effort beyond holding the whip still: prepare_strike less on "
                         f"{summary['common_prepare_less_dynamic_effort']} of "
                         f"{summary['common_dynamic_effort_compared']} common hits (ratio "
                         f"prepare/strike median "
                         f"{summary['common_dynamic_effort_ratio_median']:.3f}, range "
                         f"{summary['common_dynamic_effort_ratio_min']:.3f}-"
                         f"{summary['common_dynamic_effort_ratio_max']:.3f})")
    else:
        lines.append("common hits: 0")
    return "\n".join(lines)


def _dynamic_panels(fig: Any, axes: Any, effort: Mapping[str, NDArray[np.float64]],
                    ratio: NDArray[np.float64], extent: tuple[float, ...]) -> None:
    """Panels D-F of :func:`plot_hitmap`: the dynamic effort of each strategy (grids (nz, nx),
    N^2, NaN off the common hits) on one scale, and their ratio on a scale centred on 1."""
    from matplotlib.colors import TwoSlopeNorm

    values = np.concatenate([g[np.isfinite(g)] for g in effort.values()])
    vmin, vmax = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    for ax, s, letter in ((axes[0], "strike", "D"), (axes[1], "prepare_strike", "E")):
        im = ax.imshow(effort[s], origin="lower", extent=extent, cmap="viridis", vmin=vmin,
                       vmax=max(vmax, vmin + 1e-9), aspect="equal")
        ax.set_title(f"{letter}: beyond holding still, {s}")
    fig.colorbar(im, ax=list(axes[:2]), label="J_effort_dynamic (N²)", shrink=0.8)
    finite = ratio[np.isfinite(ratio)]
    spread = float(np.max(np.abs(finite - 1.0))) if finite.size else 0.1
    spread = max(spread, 1e-3)
    im3 = axes[2].imshow(ratio, origin="lower", extent=extent, cmap="RdBu_r",
                         norm=TwoSlopeNorm(1.0, 1.0 - spread, 1.0 + spread), aspect="equal")
    axes[2].set_title("F: ratio prepare_strike / strike")
    fig.colorbar(im3, ax=axes[2], label="dynamic effort ratio", shrink=0.8)


def plot_hitmap(table: pd.DataFrame, path: str | Path) -> Path:
    """Draw the seed's Fig. 2 from a hit-map table and save it atomically (format by suffix).

    Panel A: the four categories per target; B and C: ``lambda_rms_N`` (N) of striking only and
    of preparing and striking, masked to the targets both strategies hit, on one colour scale
    (the seed's panels). Below them, when the table has ``J_effort_dynamic``: D and E, the effort
    beyond holding the whip still (N^2) of each strategy on the common hits (one colour scale),
    and F, its ratio prepare/strike (a diverging scale centred on 1: blue where preparing and
    striking needs less). The seed's effort is dominated by the whip's weight, so B and C show
    almost nothing; D-F show what the strategies change.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure

    path = Path(path)
    cats = categories(table)
    xs = np.unique(cats.index.get_level_values(0))
    zs = np.unique(cats.index.get_level_values(1))

    def grid(series: pd.Series) -> NDArray[np.float64]:
        g = np.full((zs.size, xs.size), np.nan)
        for (x, z), v in series.items():
            g[np.searchsorted(zs, z), np.searchsorted(xs, x)] = v
        return g

    code = cats.map({c: i for i, c in enumerate(CATEGORIES)}).astype(float)
    common = cats == CATEGORIES[0]
    eff = {s: _pivot(table, s, "lambda_rms_N").reindex(cats.index).where(common)
           for s in STRATEGIES}
    dx = xs[1] - xs[0] if xs.size > 1 else 0.05
    dz = zs[1] - zs[0] if zs.size > 1 else 0.05
    extent = (xs[0] - dx / 2, xs[-1] + dx / 2, zs[0] - dz / 2, zs[-1] + dz / 2)
    dynamic = "J_effort_dynamic" in table.columns
    fig = Figure(figsize=(13, 8.4 if dynamic else 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    all_axes = fig.subplots(2 if dynamic else 1, 3, sharey=True, squeeze=False)
    axes = all_axes[0]
    cmap = ListedColormap(["#1f4e9c", "#5ab4f0", "#f0a35a", "#e6e6e6"])
    im = axes[0].imshow(grid(code), origin="lower", extent=extent, cmap=cmap,
                        norm=BoundaryNorm(np.arange(-0.5, 4.5), 4), aspect="equal")
    cbar = fig.colorbar(im, ax=axes[0], ticks=range(4), shrink=0.8)
    cbar.ax.set_yticklabels([f"{c} ({int((cats == c).sum())})" for c in CATEGORIES])
    axes[0].set_title("A: hits (min distance < 1 cm)")
    values = np.concatenate([e.dropna().to_numpy() for e in eff.values()])
    vmin, vmax = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    for ax, s, letter in ((axes[1], "strike", "B"), (axes[2], "prepare_strike", "C")):
        im2 = ax.imshow(grid(eff[s]), origin="lower", extent=extent, cmap="viridis",
                        vmin=vmin, vmax=vmax, aspect="equal")
        ax.set_title(f"{letter}: effort, {s}")
    fig.colorbar(im2, ax=list(axes[1:]), label="handle force RMS (N)", shrink=0.8)
    fig.suptitle("B-F on the targets both strategies hit")
    if dynamic:
        dyn = {s: _pivot(table, s, "J_effort_dynamic").reindex(cats.index).where(common)
               for s in STRATEGIES}
        _dynamic_panels(fig, all_axes[1], {s: grid(v) for s, v in dyn.items()},
                        grid(dyn["prepare_strike"] / dyn["strike"]), extent)
    for ax in all_axes[-1]:
        ax.set_xlabel("target x (m)")
    for row in all_axes:
        row[0].set_ylabel("target z (m)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=120)
    return path
