"""Odd results folders: the report says what is wrong and still builds."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mocapwhip._io import write_json
from mocapwhip.reports.content import assemble, all_missing
from mocapwhip.reports.results import load_results
from mocapwhip.reports.summary import summarize_trial

from reports_synthetic import build_results


def test_odd_parts_are_reported(tmp_path, rng):
    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest", "fits", "sims"))
    # a refused export: ROBOT.json only, no CSV
    write_json(root / "robot" / "prep01.json", {"time_scale": 1.0, "limits_passed": False})
    # a simulation on another clock: no overlap with the trial's frames
    sim = pd.read_csv(root / "sims" / "strike01.csv")
    sim["t"] += 100.0
    sim.to_csv(root / "sims" / "strike01.csv", index=False)
    # a hit map without the required columns, a broken whip.json
    (root / "hitmap").mkdir()
    pd.DataFrame({"a": [1.0]}).to_parquet(root / "hitmap" / "hitmap.parquet")
    (root / "whip.json").write_text("[1, 2")
    res = load_results(root)
    assert res.whip is None and res.hitmap is None
    joined = " ".join(res.problems)
    assert "whip.json unreadable" in joined and "hitmap.parquet unreadable" in joined
    assert "not a hit map: lacks columns" in joined
    by = {t.name: t for t in res.trials}
    s = summarize_trial(by["strike01"])
    assert np.isnan(s.tip_error_mean_m) and s.passes_5cm is None  # nothing to compare
    p = summarize_trial(by["prep01"])
    assert p.robot_status == "refused"
    content = assemble(res)
    try:
        notes = " ".join(all_missing(content))
        assert "robot export refused" in notes
        assert "has no recorded tip sample in its span" in notes
        keys = [f.key for f in content.figures]
        assert keys == ["overview", "prep01-strike", "strike01-strike"]
        for f in content.figures:  # drawn when rendered: draw them now
            assert f.figure.axes
            f.release()
        assert not any("could not be drawn" in m for m in all_missing(content))
    finally:
        content.close()


def test_a_figure_that_cannot_be_drawn_is_a_page_saying_so(tmp_path, rng, monkeypatch):
    from mocapwhip.reports import panels
    from mocapwhip.reports.report import build_report

    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest", "fits"))

    def broken(tr):
        raise ValueError("no room for panels")

    monkeypatch.setattr(panels, "strike_figure", broken)
    out = build_report(root)
    notes = [m for m in out.missing if "could not be drawn" in m]
    assert notes == [f"Trial {n}: Strike at a glance: could not be drawn (ValueError: no room "
                     "for panels)" for n in ("prep01", "strike01")]
    assert out.pdf_pages >= 4 and "no room for panels" in out.html.read_text(encoding="utf-8")
