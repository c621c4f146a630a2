"""The hit map's edge pass: missed targets retried from the optima of neighbours that hit.

The two checkerboard waves of :func:`mocapwhip.planning.hitmap.run_hitmap` give each second-wave
target its four first-wave neighbours' optima as extra start points, but the first-wave targets
get none, and a start point is refined only if it ranks first by ``J``. At the edge of a
strategy's reach that leaves holes: a target missed between two neighbours that hit. The edge
pass takes every target a strategy missed while at least one of its eight neighbours hit. The
optima of the nearest such neighbours (up to 3) are simulated once against it and, with its own
optimum (``J`` known), refined one after the other in order of ``J`` while the target is still
missed; the result is never worse than the row it replaces.

Rows are merged into the table by the lower ``J``; ``evaluations``, ``gradient_evaluations`` and
``wall_s`` then count both attempts, and the column ``repaired`` tells which rows the pass
improved. Candidates are fixed from the table the waves wrote (``repair.json``) and every
finished attempt is checkpointed (``repair.parquet``), so an interrupted pass resumes
deterministically.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .._io import read_json
from ..errors import InputError
from ..minjerk import PARAM_NAMES, STRATEGIES
from .cost import CostSettings
from .optimize import DefaultMethodSettings, optimize_target, result_row
from .problem import Bounds, Simulator, embed_strike
from .sweep import row_key

__all__ = ["REPAIR_KEY_COLUMNS", "repair_candidates", "read_candidates", "repair_starts",
           "repair_target", "merge_repairs"]

#: Key of a repair attempt: one target and one strategy.
REPAIR_KEY_COLUMNS = ("target_x", "target_z", "strategy")
#: Most neighbour optima refined per candidate (nearest first).
MAX_NEIGHBOUR_STARTS = 3


def _row_key(x: Any, z: Any, strategy: Any) -> tuple[Any, ...]:
    """A (target, strategy) key that tolerates float round-off (as the sweep's own keys)."""
    return row_key((float(x), float(z), strategy))


def _grid_index(table: pd.DataFrame) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    xs = np.unique(table["target_x"].to_numpy(dtype=float))
    zs = np.unique(table["target_z"].to_numpy(dtype=float))
    return (np.searchsorted(xs, table["target_x"].to_numpy(dtype=float)),
            np.searchsorted(zs, table["target_z"].to_numpy(dtype=float)))


def repair_candidates(table: pd.DataFrame) -> list[tuple[float, float, str]]:
    """``(x, z, strategy)`` of every miss with at least one of its 8 grid neighbours hit.

    Sorted by strategy (``STRATEGIES`` order), then x, then z.
    """
    if not len(table):
        return []
    ix, iz = _grid_index(table)
    hit = table["hit"].astype(bool).to_numpy()
    strategy = table["strategy"].to_numpy()
    out = []
    for s in STRATEGIES:
        rows = np.flatnonzero(strategy == s)
        hits = {(int(ix[r]), int(iz[r])) for r in rows if hit[r]}
        for r in rows:
            if hit[r]:
                continue
            a, b = int(ix[r]), int(iz[r])
            if any((a + da, b + db) in hits for da in (-1, 0, 1) for db in (-1, 0, 1)):
                out.append((float(table["target_x"].iloc[r]), float(table["target_z"].iloc[r]),
                            s))
    return sorted(out, key=lambda c: (STRATEGIES.index(c[2]), c[0], c[1]))


def read_candidates(path: Any, table: pd.DataFrame) -> list[tuple[float, float, str]]:
    """The candidates saved in ``repair.json``, checked against the table.

    Raises :class:`mocapwhip.errors.InputError` (naming the file) when the file is not a
    candidate list of this sweep.
    """
    data = read_json(path)
    cands = data.get("candidates") if isinstance(data, dict) else None
    if not isinstance(cands, list):
        raise InputError("not an edge-pass candidate list (no 'candidates' list)", path=path)
    keys = {_row_key(x, z, s)
            for x, z, s in zip(table["target_x"], table["target_z"], table["strategy"], strict=False)}
    out = []
    for c in cands:
        try:
            x, z, s = float(c[0]), float(c[1]), str(c[2])
            ok = len(c) == 3 and _row_key(x, z, s) in keys
        except (TypeError, ValueError, IndexError, KeyError):
            ok = False
        if not ok:
            raise InputError(f"edge-pass candidate {c!r} is not a (x, z, strategy) of this "
                             "sweep's table", path=path)
        out.append((x, z, s))
    return out


def repair_starts(table: pd.DataFrame, target: tuple[float, float], strategy: str
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Start points of one attempt: the target's own optimum (``J`` known) and the optima of its
    8 neighbours that hit (``J`` NaN: simulated once), nearest first, at most
    :data:`MAX_NEIGHBOUR_STARTS` of them.

    Returns ``(starts (k, N), starts_J (k,))``.
    """
    ix, iz = _grid_index(table)
    tx = table["target_x"].to_numpy(dtype=float)
    tz = table["target_z"].to_numpy(dtype=float)
    own = np.flatnonzero((table["strategy"].to_numpy() == strategy)
                         & np.isclose(tx, target[0], atol=1e-9)
                         & np.isclose(tz, target[1], atol=1e-9))
    if own.size != 1:
        raise ValueError(f"no single {strategy} row for target {target}")
    r0 = int(own[0])
    cols = [f"p_{n}" for n in PARAM_NAMES[strategy]]
    mask = ((table["strategy"].to_numpy() == strategy) & table["hit"].astype(bool).to_numpy()
            & (np.abs(ix - ix[r0]) <= 1) & (np.abs(iz - iz[r0]) <= 1))
    near = np.flatnonzero(mask)
    # nearest first (4-neighbours before diagonals), ties in table order (sorted by x, z)
    steps = np.abs(ix[near] - ix[r0]) + np.abs(iz[near] - iz[r0])
    near = near[np.argsort(steps, kind="stable")][:MAX_NEIGHBOUR_STARTS]
    params = table[cols].to_numpy(dtype=float)
    starts = np.vstack([params[r0:r0 + 1], params[near]])
    known = np.concatenate([[float(table["J"].iloc[r0])], np.full(near.size, np.nan)])
    return starts, known


def repair_target(target: tuple[float, float], strategy: str, simulator: Simulator,
                  bounds: Bounds, settings: CostSettings, default: DefaultMethodSettings,
                  starts: NDArray[np.float64], starts_J: NDArray[np.float64]
                  ) -> list[dict[str, Any]]:
    """One attempt: the default method from ``starts``, refined in order of ``J`` while missed.

    Returns the attempt's row (``evaluations`` and ``wall_s`` of this attempt alone).
    """
    retry = replace(default, n_starts=1, n_retries=max(int(starts.shape[0]) - 1, 0))
    result = optimize_target(target, strategy=strategy, simulator=simulator, bounds=bounds,
                             settings=settings, starts=starts, starts_J=starts_J,
                             default=retry)
    return [result_row(result)]


def merge_repairs(table: pd.DataFrame, attempts: pd.DataFrame,
                  bounds: Bounds = Bounds()) -> pd.DataFrame:
    """The table with every attempt merged: the lower ``J`` wins; costs add up.

    Adds the boolean columns ``repaired`` (whether the attempt replaced the row) and
    ``repaired_new_hit`` (a miss before, a hit now); the row order is kept. A striking-only row
    that the pass improved below its target's preparing-and-striking ``J`` is also given,
    embedded, to preparing and striking (``bounds``: those of the sweep).
    """
    out = table.copy()
    out["repaired"] = False
    hit_before = out["hit"].astype(bool).to_numpy().copy()
    if not len(attempts):
        out["repaired_new_hit"] = False
        return out
    index = {_row_key(x, z, s): i
             for i, (x, z, s) in enumerate(zip(out["target_x"], out["target_z"],
                                               out["strategy"], strict=False))}
    for _, att in attempts.iterrows():
        i = index[_row_key(att["target_x"], att["target_z"], att["strategy"])]
        label = out.index[i]
        evaluations = int(out.at[label, "evaluations"]) + int(att["evaluations"])
        wall = float(out.at[label, "wall_s"]) + float(att["wall_s"])
        counted = "gradient_evaluations" in out.columns and "gradient_evaluations" in att
        gradients = int(out.at[label, "gradient_evaluations"]) + int(
            att["gradient_evaluations"]) if counted else 0
        if _better(float(att["J"]), float(out.at[label, "J"])):
            for col in attempts.columns:
                if col in out.columns:
                    out.at[label, col] = att[col]
            out.at[label, "repaired"] = True
        out.at[label, "evaluations"] = evaluations
        out.at[label, "wall_s"] = wall
        if counted:
            out.at[label, "gradient_evaluations"] = gradients
    _prepare_not_worse(out, bounds)
    out["repaired_new_hit"] = out["repaired"].to_numpy() & out["hit"].astype(bool).to_numpy() \
        & ~hit_before
    return out


def _better(new_j: float, old_j: float) -> bool:
    """Whether ``new_j`` replaces ``old_j``: lower, or finite where the old one is NaN."""
    return new_j < old_j or (math.isnan(old_j) and not math.isnan(new_j))


def _prepare_not_worse(table: pd.DataFrame, bounds: Bounds) -> None:
    """Where an improved striking-only row now beats preparing and striking, the latter takes
    the striking-only optimum embedded (:func:`mocapwhip.planning.problem.embed_strike`: the
    same handle path, hence the same cost), so preparing and striking stays never worse. Not
    when the box excludes the embedded vector (e.g. an overlap bound below 100 %)."""
    strike_cols = [f"p_{n}" for n in PARAM_NAMES["strike"]]
    prep_cols = [f"p_{n}" for n in PARAM_NAMES["prepare_strike"]]
    lo, hi = bounds.arrays("prepare_strike")
    keyed = {_row_key(x, z, s): label
             for label, x, z, s in zip(table.index, table["target_x"], table["target_z"],
                                       table["strategy"], strict=False)}
    for (x, z, s), label in keyed.items():
        if s != "strike" or not bool(table.at[label, "repaired"]):
            continue
        other = keyed.get(_row_key(x, z, "prepare_strike"))
        if other is None or not _better(float(table.at[label, "J"]), float(table.at[other, "J"])):
            continue
        embedded = embed_strike(table.loc[label, strike_cols].to_numpy(dtype=float), bounds)
        if not (np.all(embedded >= lo - 1e-12) and np.all(embedded <= hi + 1e-12)):
            continue        # the box excludes a motionless, fully overlapped first segment
        for col in table.columns:
            if col.startswith("p_") or col in ("target_x", "target_z", "strategy",
                                               "evaluations", "wall_s",
                                               "gradient_evaluations"):
                continue
            table.at[other, col] = table.at[label, col]
        for col, value in zip(prep_cols, embedded, strict=False):
            table.at[other, col] = float(value)
        table.at[other, "repaired"] = True
