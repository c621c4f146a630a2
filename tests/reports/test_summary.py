"""Summary numbers against closed forms of the synthetic folder."""

from __future__ import annotations

import numpy as np

from mocapwhip.reports.results import load_results
from mocapwhip.reports.summary import robot_utilisation, summarize_trial, tip_error_series
from mocapwhip.robot import fr3

from reports_synthetic import (PREP_TIP_ERROR, sim_frame, ROBOT_A, ROBOT_MOVE, SIM_OFFSET_X, STRIKE, TARGET_OFFSET,
                      TIP_GAP)


def _by_name(res):
    return {t.name: t for t in res.trials}


def test_peak_speeds_and_target_distance(results_dir):
    root, truth = results_dir
    res = load_results(root)
    tr = _by_name(res)["strike01"]
    s = summarize_trial(tr, whip=res.whip)
    d = np.hypot(STRIKE["x_f"] - STRIKE["x_i"], STRIKE["z_f"] - STRIKE["z_i"])
    # minimum-jerk peak speed 1.875 D / t_f, sampled exactly at tau = 0.5 (t = 1.0 s)
    assert abs(s.peak_handle_speed_mps - 1.875 * d / STRIKE["t_f"]) < 1e-9
    tv = truth["strike01"].tip_v
    assert abs(s.peak_tip_speed_mps - np.hypot(tv[:, 0], tv[:, 1]).max()) < 1e-9
    # the target sits 4 mm beside the tip at t = 2 s; the marker mean carries ~0.1 mm noise
    tip = truth["strike01"].tip
    tgt = np.asarray(tr.target)
    expect = np.hypot(*(tip - tgt).T).min()
    assert abs(s.min_tip_distance_m - expect) < 1e-12
    assert abs(s.min_tip_distance_m - np.linalg.norm(TARGET_OFFSET)) < 5e-4
    assert s.hit is True
    assert s.strategy == "strike" and s.rmse_m == 0.00123 and s.r2 == 0.99871


def test_model_distance_from_the_simulated_tip(results_dir):
    root, truth = results_dir
    res = load_results(root)
    tr = _by_name(res)["strike01"]
    s = summarize_trial(tr)
    sim = sim_frame(truth["strike01"])
    at_samples = np.hypot(sim["tip_x"] - tr.target[0], sim["tip_z"] - tr.target[1]).min()
    # between samples too, as analyze reports it: the straight segments sampled densely
    w = np.linspace(0.0, 1.0, 2001)[None, :]
    x, z = sim["tip_x"].to_numpy(), sim["tip_z"].to_numpy()
    xs = x[:-1, None] + w * np.diff(x)[:, None]
    zs = z[:-1, None] + w * np.diff(z)[:, None]
    dense = np.hypot(xs - tr.target[0], zs - tr.target[1]).min()
    assert s.model_min_tip_distance_m <= at_samples
    assert abs(s.model_min_tip_distance_m - dense) < 1e-6
    # the simulation's own tip path, not the recorded one (which passes 4 mm from the target)
    assert abs(s.model_min_tip_distance_m - s.min_tip_distance_m) > 1e-3


def test_refused_export_status_comes_from_session(results_dir):
    root, _ = results_dir
    res = load_results(root)
    p = _by_name(res)["prep01"]
    s = summarize_trial(p, session_entry={"name": "prep01", "robot_status": "refused: joint jerk"})
    assert s.robot_status == "refused: joint jerk"


def test_tip_error_excludes_missing_recorded_samples(results_dir):
    root, _ = results_dir
    res = load_results(root)
    tr = _by_name(res)["strike01"]
    ts, err = tip_error_series(tr)
    # the simulation is thrown 1 m off only while the recorded tip is missing: excluded
    assert err.size == 301 - (TIP_GAP.stop - TIP_GAP.start)
    assert err.max() < SIM_OFFSET_X + 0.005
    # offset 2 cm in x, recorded noise 1 mm: mean within 0.5 mm of 2 cm
    assert abs(err.mean() - SIM_OFFSET_X) < 5e-4
    s = summarize_trial(tr, whip=res.whip)
    assert s.tip_error_source == "simulation" and s.passes_5cm is True
    assert abs(s.tip_error_mean_m - err.mean()) < 1e-15


def test_identification_value_preferred_and_robot_status(results_dir):
    root, _ = results_dir
    res = load_results(root)
    p = summarize_trial(_by_name(res)["prep01"], whip=res.whip)
    assert p.tip_error_source == "identification" and p.tip_error_mean_m == PREP_TIP_ERROR
    assert p.robot_status == "missing" and np.isnan(p.max_utilisation)
    s = summarize_trial(_by_name(res)["strike01"], whip=res.whip)
    assert s.robot_status == "exported"
    assert s.max_utilisation == 0.73 and s.max_utilisation_of == "J4 joint acceleration"


def test_robot_utilisation_closed_form(results_dir):
    root, _ = results_dir
    robot = _by_name(load_results(root))["strike01"].robot
    u = robot_utilisation(robot)
    dur = ROBOT_MOVE[1]
    # minimum-jerk joint motion: peak velocity 1.875 A / T (sampled at tau = 0.5 exactly)
    np.testing.assert_allclose(u["joint velocity"], 1.875 * ROBOT_A / dur / fr3.DQ_MAX, rtol=1e-9)
    assert abs(u["joint velocity"][3] - 0.25) < 1e-9
    # peak acceleration (10 / sqrt(3)) A / T^2, from 1 kHz backward differences: within 0.1 %
    np.testing.assert_allclose(u["joint acceleration"], 10 / np.sqrt(3) * ROBOT_A / dur**2 / fr3.DDQ_MAX,
                               rtol=1e-3, atol=1e-12)
