"""The hit map's edge pass: candidates, start points, merging, and a sweep that runs it."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mocapwhip.minjerk import PARAM_NAMES
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.hitmap import run_hitmap
from mocapwhip.planning.optimize import DefaultMethodSettings
from mocapwhip.planning.problem import StrikeProblem, embed_strike
from mocapwhip.planning.repair import (MAX_NEIGHBOUR_STARTS, merge_repairs, repair_candidates,
                                       repair_starts)
from mocapwhip.planning.sweep import read_table

from .toy import ToySimulator

FAST = CostSettings(sample_rate_hz=100.0, t_after_s=0.1)
TINY = DefaultMethodSettings(n_library=16, n_starts=1, evaluations_per_start=12)
# a toy grid whose edge pass has candidates and turns one striking-only miss into a hit
EDGE_GRID = {"x_range": (0.6, 1.2), "z_range": (-0.8, -0.4), "step": 0.2}


def _table(hits: dict[str, set[tuple[int, int]]], nx: int = 3, nz: int = 3) -> pd.DataFrame:
    """A hand-made hit-map table on a 0.1 m grid: J = 1 for hits, 1e6 + index for misses."""
    rows = []
    for i in range(nx):
        for k in range(nz):
            for s in ("strike", "prepare_strike"):
                hit = (i, k) in hits[s]
                row = {"target_x": 0.5 + 0.1 * i, "target_z": -0.8 + 0.1 * k, "strategy": s,
                       "hit": hit, "J": 1.0 if hit else 1e6 + 10 * i + k, "J_effort": 1.0,
                       "J_effort_dynamic": 0.5, "evaluations": 10, "wall_s": 1.0}
                for strategy in ("strike", "prepare_strike"):
                    for j, name in enumerate(PARAM_NAMES[strategy]):
                        row[f"p_{name}"] = (100 * i + 10 * k + j) if strategy == s else np.nan
                rows.append(row)
    return pd.DataFrame(rows)


def test_candidates_are_misses_next_to_a_hit():
    t = _table({"strike": {(0, 0)}, "prepare_strike": set()}, nx=4, nz=1)
    assert repair_candidates(t) == [(pytest.approx(0.6), pytest.approx(-0.8), "strike")]
    t = _table({"strike": {(1, 1)}, "prepare_strike": {(i, k) for i in range(3)
                                                       for k in range(3)}})
    cands = repair_candidates(t)
    assert len(cands) == 8 and all(s == "strike" for _, _, s in cands)   # all 8 around (1, 1)
    assert (pytest.approx(0.6), pytest.approx(-0.7), "strike") not in cands


def test_starts_are_the_own_optimum_then_the_nearest_hit_neighbours():
    t = _table({"strike": {(0, 0), (1, 0), (0, 1), (2, 2), (2, 1)}, "prepare_strike": set()})
    starts, known = repair_starts(t, (0.6, -0.7), "strike")      # grid (1, 1), a miss
    assert starts.shape == (1 + MAX_NEIGHBOUR_STARTS, 5)
    np.testing.assert_array_equal(starts[0], [110, 111, 112, 113, 114])   # its own optimum
    assert known[0] == 1e6 + 11 and np.all(np.isnan(known[1:]))
    # 4-neighbours first ((0, 1), (1, 0), (2, 1) in table order), diagonals after
    assert [tuple(s[:1]) for s in starts[1:]] == [(10.0,), (100.0,), (210.0,)]


def test_merge_keeps_the_lower_J_adds_costs_and_keeps_prepare_never_worse():
    t = _table({"strike": set(), "prepare_strike": set()}, nx=2, nz=1)
    better = t.iloc[[0]].copy()                                 # strike at (0.5, -0.8)
    better["J"], better["hit"], better["evaluations"], better["wall_s"] = 5.0, True, 7, 0.5
    for name, value in zip(PARAM_NAMES["strike"], (0.1, -0.1, 0.2, 0.0, 1.0), strict=False):   # in the box
        better[f"p_{name}"] = value
    worse = t.iloc[[2]].copy()                                  # strike at (0.6, -0.8)
    worse["J"], worse["evaluations"], worse["wall_s"] = 2e7, 3, 0.25
    merged = merge_repairs(t, pd.concat([better, worse]))
    assert list(merged.index) == list(t.index)                   # order kept
    row = merged.iloc[0]
    assert row["J"] == 5.0 and row["hit"] and row["repaired"]
    assert row["evaluations"] == 17 and row["wall_s"] == 1.5
    kept = merged.iloc[2]
    assert kept["J"] == t.iloc[2]["J"] and not kept["repaired"] and kept["evaluations"] == 13
    # preparing and striking at (0.5, -0.8) now takes the embedded striking-only optimum
    prep = merged.iloc[1]
    assert prep["J"] == 5.0 and prep["hit"] and prep["repaired"]
    assert prep["evaluations"] == 10                              # nothing simulated for it
    strike_x = merged.iloc[0][[f"p_{n}" for n in PARAM_NAMES["strike"]]].to_numpy(float)
    np.testing.assert_allclose(
        merged.iloc[1][[f"p_{n}" for n in PARAM_NAMES["prepare_strike"]]].to_numpy(float),
        embed_strike(strike_x))
    # both became hits here: a miss before, a hit now
    assert merged["repaired_new_hit"].tolist() == [True, True, False, False]
    # a box without a fully overlapped first segment: no embedding, preparing and striking kept
    from mocapwhip.planning.problem import Bounds

    narrow = merge_repairs(t, pd.concat([better, worse]), Bounds(overlap_pct=(0.0, 90.0)))
    assert narrow.iloc[1]["J"] == t.iloc[1]["J"] and not narrow.iloc[1]["repaired"]


def test_new_hits_count_only_misses_that_became_hits():
    from mocapwhip.planning.hitmap import summarize

    t = _table({"strike": set(), "prepare_strike": {(0, 0)}}, nx=2, nz=1)
    t.loc[1, "J"] = 3.0                                          # prepare hit at (0.5, -0.8)
    att = t.iloc[[0]].copy()
    att["J"], att["hit"] = 2.0, True
    for name, value in zip(PARAM_NAMES["strike"], (0.1, -0.1, 0.2, 0.0, 1.0), strict=False):
        att[f"p_{name}"] = value
    merged = merge_repairs(t, att)
    assert merged.iloc[1]["repaired"] and merged.iloc[1]["J"] == 2.0   # embedded, a hit before
    assert merged["repaired_new_hit"].tolist() == [True, False, False, False]
    summary = summarize(merged)
    assert summary["edge_pass_new_hits"] == {"strike": 1, "prepare_strike": 0}
    assert summary["edge_pass_improved"] == {"strike": 1, "prepare_strike": 1}


def test_a_nan_J_is_replaced_by_a_finite_one():
    t = _table({"strike": set(), "prepare_strike": set()}, nx=1, nz=1)
    t.loc[1, "J"] = np.nan                                       # prepare_strike
    att = t.iloc[[0]].copy()
    att["J"] = 7.0
    for name, value in zip(PARAM_NAMES["strike"], (0.1, -0.1, 0.2, 0.0, 1.0), strict=False):
        att[f"p_{name}"] = value
    merged = merge_repairs(t, att)
    assert merged.iloc[0]["J"] == 7.0 and merged.iloc[1]["J"] == 7.0


def _run(out, **kw):
    opts = dict(EDGE_GRID, simulator=ToySimulator(), settings=FAST, default=TINY, n_library=16,
                workers=1)
    opts.update(kw)
    return run_hitmap(out, **opts)


def test_edge_pass_only_improves_and_its_rows_are_their_own_cost(tmp_path):
    without = _run(tmp_path / "a", repair=False)
    assert "repaired" not in without.table.columns and without.edge_attempts == 0
    with_pass = _run(tmp_path / "b")
    cands = json.loads((tmp_path / "b" / "repair.json").read_text())["candidates"]
    assert with_pass.edge_attempts == len(cands) > 0
    a = without.table.set_index(["target_x", "target_z", "strategy"])
    b = with_pass.table.set_index(["target_x", "target_z", "strategy"])
    assert np.all(b["J"] <= a["J"].reindex(b.index))
    assert np.all(b["evaluations"] >= a["evaluations"].reindex(b.index))
    assert b["repaired"].sum() >= 1 and with_pass.summary["edge_pass_new_hits"]["strike"] >= 1
    js = b.xs("strike", level="strategy")["J"]
    jp = b.xs("prepare_strike", level="strategy")["J"]
    assert np.all(jp <= js.reindex(jp.index) * (1 + 1e-12))
    # every repaired row's cost is the cost of its parameters
    for (x, z, s), row in b[b["repaired"]].iterrows():
        problem = StrikeProblem(s, ToySimulator(), settings=FAST)
        x_vec = row[[f"p_{n}" for n in PARAM_NAMES[s]]].to_numpy(dtype=float)
        assert pytest.approx(row["J"], rel=1e-9) == problem.cost(x_vec, [x, z]).J


def test_interrupted_in_the_edge_pass_and_resumed_equals_uninterrupted(tmp_path):
    whole = _run(tmp_path / "a").table
    n_targets = len(whole) // 2
    part = _run(tmp_path / "b", stop_after=n_targets + 1)
    assert not part.complete and part.edge_attempts == 1
    assert "repaired" not in read_table(tmp_path / "b" / "hitmap.parquet").columns
    assert not (tmp_path / "b" / "summary.json").exists()
    resumed = _run(tmp_path / "b", resume=True)
    assert resumed.complete and resumed.computed == 0
    pd.testing.assert_frame_equal(resumed.table.drop(columns=["wall_s"]),
                                  whole.drop(columns=["wall_s"]))
    again = _run(tmp_path / "b", resume=True)                    # merged: nothing runs again
    assert again.edge_attempts == 0
    pd.testing.assert_frame_equal(again.table.drop(columns=["wall_s"]),
                                  whole.drop(columns=["wall_s"]))


def test_left_over_edge_pass_files_need_resume_and_overwrite_removes_them(tmp_path):
    from mocapwhip.errors import InputError

    out = tmp_path / "e"
    out.mkdir()
    (out / "repair.json").write_text('{"candidates": []}\n')
    with pytest.raises(InputError, match="pass `resume`") as err:
        _run(out)
    assert Path(err.value.path).name == "repair.json"
    done = _run(out, overwrite=True)
    assert done.complete
    cands = json.loads((out / "repair.json").read_text())["candidates"]
    assert len(cands) == done.edge_attempts > 0                 # made afresh by this sweep


def test_a_foreign_candidate_file_is_a_one_line_error(tmp_path):
    from mocapwhip.errors import InputError

    n_targets = len(_run(tmp_path / "a", repair=False).table) // 2
    _run(tmp_path / "b", stop_after=n_targets)                   # waves done, pass not started
    path = tmp_path / "b" / "repair.json"
    for bad in ('{"cands": []}', '[1, 2]', '{"candidates": [[0.6, -0.8]]}',
                '{"candidates": [[5.0, 5.0, "strike"]]}'):
        path.write_text(bad)
        with pytest.raises(InputError, match="candidate") as err:
            _run(tmp_path / "b", resume=True)
        assert err.value.path == str(path)


def test_a_sweep_begun_before_the_edge_pass_resumes(tmp_path):
    whole = _run(tmp_path / "a").table
    _run(tmp_path / "b", stop_after=2)
    config = tmp_path / "b" / "hitmap.json"
    old = json.loads(config.read_text())
    del old["repair"]                                            # as written before the pass
    config.write_text(json.dumps(old))
    resumed = _run(tmp_path / "b", resume=True)
    assert resumed.complete
    pd.testing.assert_frame_equal(resumed.table.drop(columns=["wall_s"]),
                                  whole.drop(columns=["wall_s"]))
