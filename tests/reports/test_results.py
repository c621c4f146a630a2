"""Loading a results folder: every part read back, every part optional."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.reports.results import load_results

from reports_synthetic import N_FRAMES, PREP_TARGET, STRIKE, T0, build_results


def test_full_folder_reads_every_part(results_dir):
    root, truth = results_dir
    res = load_results(root)
    assert [t.name for t in res.trials] == ["prep01", "strike01"]
    s = {t.name: t for t in res.trials}["strike01"]
    assert s.trial is not None and s.trial.n_frames == N_FRAMES
    assert s.fit is not None and s.fit.model == "strike" and s.fit.t0 == T0
    assert dict(s.fit.fits()["strike"].params) == STRIKE
    assert s.sim is not None and s.sim.q.shape == (1501, 5)
    assert s.robot is not None and s.robot.q.shape == (4001, 7)
    assert res.whip is not None and res.whip.params.stiffness == 0.0523
    assert res.whip.identification["passes_5cm"] is True
    assert res.hitmap is not None and len(res.hitmap) == 40
    assert res.problems == ()
    # the target: the marker's mean plane position for strike01 (1 mm noise, 301 frames)
    assert s.target_source == "target marker"
    np.testing.assert_allclose(s.target, truth["strike01"].target, atol=3e-4)
    p = {t.name: t for t in res.trials}["prep01"]
    assert p.target == PREP_TARGET and p.target_source == "session.json"
    assert p.robot is None and any("robot" in m for m in p.problems)


def test_partial_folder_lists_what_is_missing(tmp_path, rng):
    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest",))
    res = load_results(root)
    assert len(res.trials) == 2
    assert res.whip is None and res.hitmap is None
    joined = " ".join(res.problems)
    assert "whip.json" in joined and "hit map" in joined and "session.json" in joined
    for t in res.trials:
        assert t.fit is None and t.sim is None and t.robot is None
        assert len(t.problems) == 3


def test_unreadable_part_is_reported_not_fatal(tmp_path, rng):
    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest", "fits"))
    (root / "fits" / "strike01.json").write_text("{ not json")
    res = load_results(root)
    s = {t.name: t for t in res.trials}["strike01"]
    assert s.fit is None
    assert any("fit unreadable" in m and "line 1" in m for m in s.problems)


def test_missing_or_empty_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="results folder not found"):
        load_results(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no results"):
        load_results(tmp_path / "empty")


def test_a_session_json_alone_that_cannot_be_read_is_named(tmp_path):
    for text, problem in (("{", "not valid JSON"), ("[]", "not a session summary (a JSON list")):
        root = tmp_path / f"s{len(text)}"
        root.mkdir()
        (root / "session.json").write_text(text)
        with pytest.raises(InputError, match="session.json") as info:
            load_results(root)
        assert problem in str(info.value) and "holds no results" not in str(info.value)


def test_parts_the_engine_would_refuse_are_unreadable(tmp_path, rng):
    """The report reads each file with the reader every command uses: what they refuse, the
    report lists as unreadable."""
    import json

    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest", "fits", "whip"))
    whip = json.loads((root / "whip.json").read_text())
    whip["stiffness"] = -0.1
    (root / "whip.json").write_text(json.dumps(whip))
    fit = json.loads((root / "fits" / "strike01.json").read_text())
    fit["strike"]["params"]["t_f"] = -1.0
    (root / "fits" / "strike01.json").write_text(json.dumps(fit))
    res = load_results(root)
    assert res.whip is None
    assert any(m.startswith("whip.json unreadable:") and "stiffness must be non-negative" in m
               for m in res.problems)
    s = {t.name: t for t in res.trials}["strike01"]
    assert s.fit is None and any("fit unreadable" in m for m in s.problems)
    assert {t.name: t for t in res.trials}["prep01"].fit is not None


def test_a_sim_csv_with_a_gap_or_going_back_in_time_is_refused(tmp_path, rng):
    import pandas as pd

    from mocapwhip.whip.files import read_sim_csv as load_sim

    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest", "fits", "sims"))
    path = root / "sims" / "strike01.csv"
    good = pd.read_csv(path)
    assert load_sim(path).tip.shape == (len(good), 2)
    gap = good.copy()
    gap.loc[7, "tip_x"] = np.nan
    gap.to_csv(path, index=False)
    with pytest.raises(InputError, match="tip_x is not a finite number at data row 8"):
        load_sim(path)
    back = good.iloc[::-1]
    back.to_csv(path, index=False)
    with pytest.raises(InputError, match="not strictly increasing"):
        load_sim(path)
    res = load_results(root)
    s = {t.name: t for t in res.trials}["strike01"]
    assert s.sim is None and any("simulation unreadable" in m for m in s.problems)
