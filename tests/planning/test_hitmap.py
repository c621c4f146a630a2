import json
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import pytest

from mocapwhip.errors import InputError
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.hitmap import grid_targets, run_hitmap, summarize
from mocapwhip.planning.optimize import DefaultMethodSettings
from mocapwhip.planning.sweep import read_table, run_sweep

from .toy import ToySimulator

FAST = CostSettings(sample_rate_hz=100.0, t_after_s=0.1)
TINY = DefaultMethodSettings(n_library=16, n_starts=1, evaluations_per_start=12)
GRID = {"x_range": (0.5, 0.9), "z_range": (-0.8, -0.6), "step": 0.2}   # 3 x 2 targets


def _run(out, **kw):
    opts = dict(GRID, simulator=ToySimulator(), settings=FAST, default=TINY, n_library=16,
                workers=1)
    opts.update(kw)
    return run_hitmap(out, **opts)


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=["wall_s"]).reset_index(drop=True)


def test_grid_includes_both_ends():
    g = grid_targets((0.3, 0.7), (-0.9, -0.6), 0.05)
    assert g.shape == (9 * 7, 2)
    np.testing.assert_allclose(g[0], [0.3, -0.9])
    np.testing.assert_allclose(g[-1], [0.7, -0.6])
    with pytest.raises(InputError, match="whole number of 0.25 m steps"):
        grid_targets((0.3, 0.7), (-0.9, -0.6), 0.25)


def test_full_sweep_writes_table_summary_and_figure(tmp_path):
    out = _run(tmp_path / "hm")
    assert out.complete and out.computed == 6
    t = read_table(tmp_path / "hm" / "hitmap.parquet")
    assert len(t) == 12 and set(t["strategy"]) == {"strike", "prepare_strike"}
    for col in ("target_x", "target_z", "hit", "J", "J_effort", "p_x_i", "p_overlap",
                "evaluations", "method", "converged", "t_end_s"):
        assert col in t.columns
    strike = t[t.strategy == "strike"]
    assert strike["p_overlap"].isna().all() and strike["p_x_i"].notna().all()
    # preparing and striking is never worse: its start points include the strike optimum
    js = t[t.strategy == "strike"].set_index(["target_x", "target_z"])["J"]
    jp = t[t.strategy == "prepare_strike"].set_index(["target_x", "target_z"])["J"]
    assert np.all(jp <= js * (1 + 1e-12))
    summary = json.loads((tmp_path / "hm" / "summary.json").read_text())
    assert summary == json.loads(json.dumps(summarize(t)) ) | {
        "wall_s_total_targets": summary["wall_s_total_targets"]}
    assert sum(summary["categories"].values()) == 6
    assert (tmp_path / "hm" / "hitmap.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(InputError, match="pass `resume`"):
        _run(tmp_path / "hm")


def test_interrupted_and_resumed_equals_uninterrupted(tmp_path):
    whole = _run(tmp_path / "a").table
    part = _run(tmp_path / "b", stop_after=2)
    assert not part.complete and part.computed == 2
    assert len(read_table(tmp_path / "b" / "hitmap.parquet")) == 4   # readable mid-way
    assert not (tmp_path / "b" / "summary.json").exists()
    resumed = _run(tmp_path / "b", resume=True)
    assert resumed.complete and resumed.skipped == 2 and resumed.computed == 4
    pd.testing.assert_frame_equal(_comparable(resumed.table), _comparable(whole))
    again = _run(tmp_path / "b", resume=True)   # nothing left: nothing recomputed
    assert again.computed == 0 and again.skipped == 6


def test_resume_refuses_other_settings(tmp_path):
    _run(tmp_path / "c", stop_after=1)
    with pytest.raises(InputError, match="other settings"):
        _run(tmp_path / "c", resume=True, step=0.1, x_range=(0.5, 0.9))


def _fails_on(key, fail):
    if fail is not None and key == fail:
        raise RuntimeError("injected failure")
    return [{"k": key, "v": key * 2.0}]


def test_exception_mid_sweep_keeps_checkpoint_and_resume_completes(tmp_path):
    keys = [(float(k),) for k in range(6)]
    path = tmp_path / "t.parquet"
    with pytest.raises(RuntimeError, match="injected"):
        run_sweep(_fails_on, [(k[0], 3.0) for k in keys], keys=keys, key_columns=("k",),
                  out_path=path, workers=1)
    assert list(read_table(path)["k"]) == [0.0, 1.0, 2.0]
    done = run_sweep(_fails_on, [(k[0], None) for k in keys], keys=keys, key_columns=("k",),
                     out_path=path, workers=1, resume=True)
    assert done.computed == 3 and done.complete
    assert list(done.table["v"]) == [2.0 * k for k in range(6)]


def test_process_pool_and_dask_give_the_same_table(tmp_path):
    from distributed import Client, LocalCluster

    small = {"x_range": (0.5, 0.7), "z_range": (-0.7, -0.7)}    # 2 targets
    serial = _run(tmp_path / "s", **small).table
    pool = _run(tmp_path / "p", workers=2, **small).table
    pd.testing.assert_frame_equal(_comparable(pool), _comparable(serial))
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dask = _run(tmp_path / "d", scheduler=client.scheduler.address, **small).table
    pd.testing.assert_frame_equal(_comparable(dask), _comparable(serial))


def test_overwrite_starts_afresh(tmp_path):
    _run(tmp_path / "o", stop_after=1)
    out = _run(tmp_path / "o", overwrite=True, x_range=(0.5, 0.7), z_range=(-0.7, -0.7))
    assert out.complete and out.computed == 2 and len(out.table) == 4


class _Stop(Exception):
    pass


@dataclass(frozen=True)
class _Counting:
    """The stand-in simulator, counting its runs in ``log`` and failing after ``fail_after``."""

    log: list = field(repr=False, compare=False)
    fail_after: int | None = field(default=None, repr=False, compare=False)

    def __call__(self, path, t_out):
        if self.fail_after is not None and len(self.log) >= self.fail_after:
            raise _Stop("interrupted")
        self.log.append(1)
        return ToySimulator()(path, t_out)


def test_library_build_interrupted_and_resumed_simulates_each_sample_once(tmp_path):
    from mocapwhip.planning.library import load_library

    opts = dict(n_library=64, default=DefaultMethodSettings(n_library=64, evaluations_per_start=12))
    whole = _run(tmp_path / "a", **opts)
    runs: list = []
    with pytest.raises(_Stop):
        _run(tmp_path / "b", simulator=_Counting(runs, fail_after=40), **opts)
    assert len(runs) == 40
    partial = tmp_path / "b" / "library_strike.partial.npz"
    assert partial.exists()
    with np.load(partial) as p:
        assert p["done"].sum() == 2            # two whole chunks of 16 (the third was cut)
    with pytest.raises(InputError, match="pass `resume`"):
        _run(tmp_path / "b", **opts)
    more: list = []
    resumed = _run(tmp_path / "b", simulator=_Counting(more), resume=True, **opts)
    assert resumed.complete and not partial.exists()
    # Nothing simulated twice: the rest of the striking-only library, all of preparing and
    # striking's, then the targets' own searches.
    assert len(more) == (64 - 32) + 64 + int(resumed.table["evaluations"].sum())
    for s in ("strike", "prepare_strike"):
        a = load_library(tmp_path / "a" / f"library_{s}.npz")
        b = load_library(tmp_path / "b" / f"library_{s}.npz")
        np.testing.assert_array_equal(a.distance, b.distance)
        np.testing.assert_array_equal(a.effort, b.effort)
    pd.testing.assert_frame_equal(_comparable(resumed.table), _comparable(whole.table))


def test_plot_has_the_dynamic_effort_panels(tmp_path):
    import pandas as pd

    from mocapwhip.planning.hitmap import plot_hitmap

    rows = []
    for x in (0.3, 0.35, 0.4):
        for z in (-0.9, -0.85):
            for s, dyn in (("strike", 100.0), ("prepare_strike", 80.0 + 100 * x)):
                rows.append({"target_x": x, "target_z": z, "strategy": s, "hit": z < -0.86
                             or s == "prepare_strike", "lambda_rms_N": 1.97,
                             "J_effort_dynamic": dyn, "J_effort": 5800.0})
    out = plot_hitmap(pd.DataFrame(rows), tmp_path / "hitmap.png")
    from matplotlib.image import imread

    img = imread(out)
    assert img.shape[0] > 900  # two rows of panels (A-C, D-F) at 120 dpi


def test_summary_counts_preparations_that_are_striking_only_paths():
    from mocapwhip.minjerk import PARAM_NAMES
    from mocapwhip.planning.problem import embed_strike

    strike_x = [-0.1, 0.1, 0.2, 0.1, 1.0]
    prep_rows = [embed_strike(strike_x),                                  # no preparation
                 [-0.1, 0.1, -0.2, 0.0, 1.0, 0.2, 0.1, 1.2, 80.0]]       # a real one
    rows = []
    for (x, z), prep in zip(((0.5, -0.8), (0.55, -0.8)), prep_rows, strict=True):
        for strategy, params, effort in (("strike", strike_x, 5800.0),
                                         ("prepare_strike", prep, 5799.0)):
            row = {"target_x": x, "target_z": z, "strategy": strategy, "hit": True,
                   "J_effort": effort, "J_effort_dynamic": effort - 5700.0, "wall_s": 1.0,
                   "evaluations": 10}
            for s in ("strike", "prepare_strike"):
                for name in PARAM_NAMES[s]:
                    row[f"p_{name}"] = np.nan
            row.update({f"p_{n}": float(v) for n, v in zip(PARAM_NAMES[strategy], params,
                                                           strict=True)})
            rows.append(row)
    summary = summarize(pd.DataFrame(rows))
    assert summary["common_hits"] == 2
    assert summary["common_prepare_is_strike_path"] == 1
    assert summary["common_prepare_less_effort"] == 2
