"""The dense figures and what they show: limit use over time, executed records, segmentation,
the effort beyond holding the whip still, and a report whose pages grow by one per strike."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from mocapwhip.reports import build_report
from mocapwhip.reports import panels as P
from mocapwhip.reports.content import assemble, executed_line
from mocapwhip.reports.results import load_results
from mocapwhip.robot import fr3

from reports_synthetic import EXEC_OFFSET_RAD, ROBOT_T, TAU_PEAK, build_results


def _by_name(res):
    return {t.name: t for t in res.trials}


def test_envelope_keeps_every_bins_largest_value(rng):
    t = np.arange(10_000) / 1000.0
    y = np.abs(rng.normal(size=(10_000, 3)))
    y[7777, 1] = 50.0
    tt, yy = P.envelope(t, y, n=300)
    assert tt.shape == (300,) and yy.shape == (300, 3)
    np.testing.assert_array_equal(yy.max(axis=0), y.max(axis=0))
    assert yy[7777 * 300 // 10_000, 1] == 50.0
    short_t, short_y = P.envelope(t[:100], y[:100], n=300)
    np.testing.assert_array_equal(short_y, y[:100])


def test_torque_use_over_time_closed_form(results_dir):
    robot = _by_name(load_results(results_dir[0]))["strike01"].robot
    assert robot.has_torques
    series = P.utilisation_series(robot)
    t, use = series["joint torque"]
    # tau_i = TAU_PEAK_i sin(pi t / T): the largest use is TAU_PEAK / tau_max at t = T / 2
    np.testing.assert_allclose(use.max(axis=0), TAU_PEAK / fr3.TAU_MAX, rtol=1e-9)
    assert t[np.argmax(use[:, 4])] == pytest.approx(ROBOT_T / 2, abs=1e-3)
    assert use.max(axis=0)[4] == pytest.approx(0.5)
    # the rate: d/dt of the sine, at most TAU_PEAK pi / T, far below 1000 N m/s
    _, rate = series["joint torque rate"]
    np.testing.assert_allclose(rate.max(axis=0), TAU_PEAK * np.pi / ROBOT_T / 1000.0, rtol=1e-3)


def test_executed_record_in_the_strike_page(results_dir):
    res = load_results(results_dir[0])
    tr = _by_name(res)["strike01"]
    assert tr.executed is not None and _by_name(res)["prep01"].executed is None
    # the record is no trial of its own
    assert sorted(t.name for t in res.trials) == ["prep01", "strike01"]
    line = executed_line(tr)
    # one cycle late plus 1 mrad on joint 2: joint 2 is the worst, by at least the offset
    m = re.search(r"tracking \|q - q_file\| max ([0-9.]+) mrad \(J(\d)\)", line)
    assert m is not None and m.group(2) == "2"
    assert float(m.group(1)) >= 1e3 * EXEC_OFFSET_RAD
    assert "closest approach 0.61 cm: hit (ROBOT.json predicted 0.52 cm)" in line
    assert "completed, 0 skipped" in line
    fig = P.strike_figure(tr)
    titles = [ax.get_title() for ax in fig.axes]
    assert "joint paths, commanded vs executed" in titles
    assert any(t.startswith("tracking error: max ") and t.endswith("(J2)") for t in titles)
    assert "joint torque: peak 69 % (J2)" in titles  # 60 of 87 N m


def test_load_model_and_torque_use_in_the_text(results_dir):
    content = assemble(load_results(results_dir[0]))
    try:
        sec = {s.id: s for s in content.sections}["trial-strike01"]
        joined = "\n".join(sec.text)
        assert ("load model: tool 0.35 kg at 0.1 m; whip 0.05 kg (whip.json), its force: "
                "simulated; payload 0.4 of 3 kg") in joined
        assert "joint torque [46 69 11 34 50 25 8]" in joined
    finally:
        content.close()


def test_segmentation_shades_and_names_every_window(results_dir):
    res = load_results(results_dir[0])
    content = assemble(res)
    try:
        sec = {s.id: s for s in content.sections}["segmentation"]
        assert sec.tables[0].rows == (("cap", "2", "strike01 0.00-3.00 s, prep01 0.00-3.00 s"),)
        fig = sec.figures[0].figure
        ax = fig.axes[0]
        labels = [t.get_text() for t in ax.texts]
        assert labels == ["strike01", "prep01"]
        assert len(ax.patches) == 2  # the two windows, shaded
        assert ax.get_xlabel() == "capture time (s)"
    finally:
        content.close()


def test_dynamic_effort_maps_and_ratio(results_dir):
    res = load_results(results_dir[0])
    fig = P.dynamic_effort_figure(res.hitmap)
    titles = [ax.get_title() for ax in fig.axes]
    assert f"ratio prepare / strike: less on 12 of 12, median {4.4 / 5.4:.3f}" in titles
    mesh = fig.axes[2].collections[0]
    vals = np.ma.compressed(mesh.get_array())
    np.testing.assert_allclose(np.sort(np.unique(np.round(vals, 12))),
                               [4.3 / 5.3, 4.4 / 5.4, 4.5 / 5.5])


def _copy_strikes(root, n):
    """``root``'s strike01 copied as strike01..strike<n> (ingest, fits, sims)."""
    for k in range(2, n + 1):
        for sub, ext in (("ingest", ".parquet"), ("ingest", ".json"), ("fits", ".json"),
                         ("sims", ".csv")):
            shutil.copy(root / sub / f"strike01{ext}", root / sub / f"strike{k:02d}{ext}")


def test_pages_grow_by_one_per_strike(tmp_path, rng):
    pages = {}
    for n in (2, 5):
        root = tmp_path / f"r{n}"
        build_results(root, rng, parts=("ingest", "fits", "sims", "whip"))
        (root / "ingest" / "prep01.parquet").unlink()
        for f in ("ingest/prep01.json", "fits/prep01.json", "sims/prep01.csv"):
            (root / f).unlink()
        _copy_strikes(root, n)
        out = build_report(root, html=False)
        pages[n] = out.pdf_pages
        assert out.figure_keys[0] == "overview"
        assert len(out.figure_keys) == 1 + n
    assert pages[5] - pages[2] == 3
