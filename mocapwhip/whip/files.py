"""HANDLE.csv and SIM.csv, and the file-to-file simulation behind ``mocapwhip simulate``.

HANDLE.csv
    Columns ``t, x, z`` (s, m, m); one row per sample, time strictly increasing.
SIM.csv
    Columns ``t, handle_x, handle_z, tip_x, tip_z, lambda_x, lambda_z, q1..qN`` (s, m, N, rad),
    world x-z coordinates (z up; for a trial, its motion plane); ``lambda`` is the force the
    handle exerts on the whip. Written by :func:`write_sim_csv`, read by :func:`read_sim_csv`
    (which also reads a SIM.csv without the ``lambda`` or ``q`` columns).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .._arrays import readonly
from .._io import atomic_path
from ..errors import InputError
from ..paths import check_input_file, check_output_path, output_errors
from .params import load_whip
from .simulate import WhipSimulation, simulate

__all__ = ["HandleSamples", "read_handle_csv", "SimSamples", "read_sim_csv", "write_sim_csv",
           "sim_columns", "simulate_files"]


@dataclass(frozen=True)
class HandleSamples:
    """Handle samples read from HANDLE.csv: ``t`` (n,) s, ``x``, ``z`` (n,) m."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    z: NDArray[np.float64]

    def as_tuple(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        return (self.t, self.x, self.z)


def read_handle_csv(path: str | os.PathLike[str]) -> HandleSamples:
    """Read HANDLE.csv (columns ``t, x, z``).

    Raises
    ------
    InputError
        Missing file or columns, non-numeric or non-finite values, or time not strictly
        increasing (with the file and line).
    """
    check_input_file(path)
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except UnicodeDecodeError:
        raise InputError("not a HANDLE.csv: binary or non-UTF-8 content", path=path) from None
    except pd.errors.EmptyDataError:
        raise InputError("empty file; expected a HANDLE.csv with columns t,x,z",
                         path=path) from None
    except pd.errors.ParserError as exc:
        raise InputError(f"not a readable CSV file ({str(exc).strip().splitlines()[0]})",
                         path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path=path) from None
    df.columns = [str(c).strip().lower() for c in df.columns]  # "T,X,Z" is accepted too
    missing = [c for c in ("t", "x", "z") if c not in df.columns]
    if missing:
        hint = ""
        if len(df.columns) == 1 and any(sep in df.columns[0] for sep in (";", "\t", " ")):
            hint = " (columns must be separated by commas)"
        raise InputError(f"missing column(s) {', '.join(missing)}; expected columns t,x,z, "
                         f"found {','.join(df.columns)}{hint}", path=path)
    cols = {}
    for name in ("t", "x", "z"):
        values = pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raw = df[name].iloc[bad[0]]
            shown = f"{float(raw):g}" if isinstance(raw, (int, float, np.number)) else repr(raw)
            raise InputError(f"column {name}: {shown} is not a finite number",
                             path=path, line=int(bad[0]) + 2)
        cols[name] = values
    t = cols["t"]
    if t.size < 4:
        raise InputError(f"need at least 4 samples, found {t.size}", path=path)
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0]) + 1
        raise InputError(f"time must be strictly increasing: t = {t[i]:g} s follows "
                         f"{t[i - 1]:g} s", path=path, line=i + 2)
    return HandleSamples(t=t, x=cols["x"], z=cols["z"])


def sim_columns(n_links: int) -> list[str]:
    """SIM.csv column names for an ``n_links`` whip."""
    return (["t", "handle_x", "handle_z", "tip_x", "tip_z", "lambda_x", "lambda_z"]
            + [f"q{j}" for j in range(1, n_links + 1)])


@dataclass(frozen=True)
class SimSamples:
    """A SIM.csv read back: ``t`` (n,) s, ``handle``/``tip`` (n, 2) m, ``lam`` (n, 2) N (NaN
    when the file has no ``lambda`` columns), ``q`` (n, N) rad ((n, 0) without ``q`` columns);
    read-only arrays."""

    t: NDArray[np.float64]
    handle: NDArray[np.float64]
    tip: NDArray[np.float64]
    lam: NDArray[np.float64]
    q: NDArray[np.float64]
    path: Path | None = None

    def __post_init__(self) -> None:
        for name in ("t", "handle", "tip", "lam", "q"):
            object.__setattr__(self, name, readonly(getattr(self, name)))


def read_sim_csv(path: str | os.PathLike[str]) -> SimSamples:
    """Read SIM.csv (the columns of :func:`sim_columns`; ``lambda_*`` and ``q*`` optional).

    Raises
    ------
    InputError
        Missing file or columns, non-numeric or non-finite values, or times not strictly
        increasing (naming the file).
    """
    path = check_input_file(path)
    try:
        df = pd.read_csv(path)
    except UnicodeDecodeError:
        raise InputError("not a SIM.csv: binary or non-UTF-8 content", path=path) from None
    except Exception as exc:  # pandas raises several parser errors
        raise InputError(f"not a readable CSV ({exc.__class__.__name__})", path=path) from None
    df.columns = [c.strip() for c in df.columns]
    need = ["t", "handle_x", "handle_z", "tip_x", "tip_z"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError(f"not a SIM.csv: missing columns {', '.join(missing)}", path=path)
    qcols = sorted((c for c in df.columns if c.startswith("q") and c[1:].isdigit()),
                   key=lambda c: int(c[1:]))
    n = len(df)
    try:
        values = df[need + qcols].to_numpy(float)
    except ValueError:
        raise InputError("not a SIM.csv: non-numeric values", path=path) from None
    bad = ~np.isfinite(values)
    if bad.any():  # a simulation writes every value; a gap would break the drawn whip
        row, col = np.argwhere(bad)[0]
        raise InputError(f"{(need + qcols)[col]} is not a finite number at data row {row + 1}",
                         path=path)
    if n >= 2 and not np.all(np.diff(values[:, 0]) > 0):
        raise InputError("the times t are not strictly increasing", path=path)
    lam = (df[["lambda_x", "lambda_z"]].to_numpy(float)
           if {"lambda_x", "lambda_z"} <= set(df.columns) else np.full((n, 2), np.nan))
    return SimSamples(t=df["t"].to_numpy(float),
                      handle=df[["handle_x", "handle_z"]].to_numpy(float),
                      tip=df[["tip_x", "tip_z"]].to_numpy(float), lam=lam,
                      q=df[qcols].to_numpy(float) if qcols else np.zeros((n, 0)), path=path)


def write_sim_csv(path: str | os.PathLike[str], sim: WhipSimulation) -> Path:
    """Write SIM.csv atomically and return its path."""
    data = np.column_stack([sim.t, sim.handle, sim.tip, sim.lam, sim.q])
    df = pd.DataFrame(data, columns=sim_columns(sim.q.shape[1]))
    with output_errors(path), atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")
    return Path(path)


def simulate_files(handle_csv: str | os.PathLike[str], whip_json: str | os.PathLike[str],
                   out_csv: str | os.PathLike[str], *, dt: float = 1e-3,
                   t_end: float | None = None) -> WhipSimulation:
    """Simulate the whip of WHIP.json along HANDLE.csv and write SIM.csv.

    Parameters
    ----------
    dt
        Output spacing (s); outputs run from the first handle sample to ``t_end``.
    t_end
        Last output time (s); default the last handle sample. It must not exceed it.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"`dt` must be a positive number of seconds, got {dt!r}")
    check_output_path(out_csv, inputs=(handle_csv, whip_json))
    params = load_whip(whip_json)
    samples = read_handle_csv(handle_csv)
    t0, t_last = float(samples.t[0]), float(samples.t[-1])
    end = t_last if t_end is None else float(t_end)
    if not math.isfinite(end) or end <= t0:
        raise InputError(f"`t_end` must be after the first handle sample ({t0:g} s), got {end!r}")
    if end > t_last + 1e-9 * max(1.0, abs(t_last)):
        raise InputError(f"`t_end` {end:g} s is after the last handle sample ({t_last:g} s)",
                         path=handle_csv)
    n_out = int(math.floor((end - t0) / dt + 1e-9)) + 1
    if n_out < 2:
        raise InputError(f"`dt` {dt:g} s leaves fewer than 2 output samples before {end:g} s")
    t_out = t0 + dt * np.arange(n_out)
    try:
        sim = simulate(params, samples.as_tuple(), t_out)
    except InputError as exc:
        if exc.path is None:
            raise InputError(exc.problem, path=handle_csv) from None
        raise
    write_sim_csv(out_csv, sim)
    return sim
