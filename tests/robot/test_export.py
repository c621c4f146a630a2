"""ROBOT.csv / ROBOT.json, the file loaders, the whip re-simulation and the retarget command."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from mocapwhip.cli import main
from mocapwhip.errors import InputError, RobotLimitError
from mocapwhip.ingest.trial import Trial, write_trial
from mocapwhip.minjerk import prepare_strike_path, strike_path
from mocapwhip.robot import fr3
from mocapwhip.robot.export import (
    CSV_COLUMNS,
    export_trajectory,
    load_handle,
    read_robot_csv,
    retarget_file,
)
from mocapwhip.robot.limits import check_limits
from mocapwhip.robot.retarget import DEFAULT_ANCHOR, predict_tip_distance, retarget

DT = fr3.DT_S
PREP = dict(x1_i=0.1, z1_i=0.05, x1_f=-0.1, z1_f=0.15, t1_f=1.5, x2_f=0.3, z2_f=0.05, t2_f=1.2,
            overlap=30.0)
FAST = dict(x_i=-0.15, z_i=-0.1, x_f=0.2, z_f=0.1, t_f=0.6)


def _fit_json(path, model="prepare_strike", params=None, t0=0.4):
    doc = {"model": model, "t0": t0,
           "strike": {"params": {"x_i": 0.0, "z_i": 0.0, "x_f": 0.3, "z_f": 0.0, "t_f": 1.0}},
           "prepare_strike": {"params": dict(PREP)}}
    if params is not None:
        doc[model] = {"params": params}
    path.write_text(json.dumps(doc))
    return path


def _result_json(path, params, target=(0.5, -0.7)):
    path.write_text(json.dumps({"strategy": "strike", "params": params, "target": list(target)}))
    return path


def test_csv_round_trip_is_exact_and_reproduces_the_path(tmp_path):
    fit = _fit_json(tmp_path / "FIT.json")
    res = retarget_file(fit, tmp_path / "out" / "ROBOT.csv")
    assert res.csv_path.exists() and res.json_path == tmp_path / "out" / "ROBOT.json"
    header = res.csv_path.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    t, q, dq = read_robot_csv(res.csv_path)
    traj = res.trajectory
    # full precision: the numbers read back are the very doubles
    assert np.array_equal(t, traj.t) and np.array_equal(q, traj.q)
    assert np.array_equal(dq, traj.dq)
    # exactly 1 kHz from t = 0
    assert t[0] == 0.0 and np.array_equal(t, np.arange(t.size) / 1000.0)
    # the file's FK reproduces the intended handle path within 1 mm at every sample: the fit's
    # path relative to its start point (the rest position), placed at the anchor
    path = prepare_strike_path(**PREP, t0=0.4)
    k0 = int(round(traj.strategy_start_s / DT))
    want = np.zeros((t.size - k0, 3))
    want[:, [0, 2]] = path.position(0.4 + t[k0:] - traj.strategy_start_s) - path.start_point
    want += DEFAULT_ANCHOR
    h = fr3.tool_pose(q, tool_offset=traj.tool_offset_m)[:, :3, 3]
    assert np.max(np.linalg.norm(h[k0:] - want, axis=1)) < 1e-3
    # limits re-checked from the file alone agree with what ROBOT.json says
    rep = check_limits(t, q, dq)
    meta = json.loads(res.json_path.read_text())
    assert rep.passed and meta["limits_passed"]
    for name, vals in rep.utilisation.items():
        np.testing.assert_allclose(meta["utilisation"][name], vals, rtol=1e-12)
    for key in ("anchor", "scale", "tool_offset_m", "home_q", "strategy_start_s", "time_scale"):
        assert key in meta
    assert meta["anchor"] == list(DEFAULT_ANCHOR) and meta["time_scale"] == 1.0
    assert meta["strategy_start_s"] == traj.strategy_start_s
    np.testing.assert_array_equal(meta["home_q"], fr3.HOME_Q)
    assert meta["predicted_min_tip_distance_m"] is None


def test_refused_export_writes_nothing(tmp_path):
    src = _result_json(tmp_path / "RESULT.json", FAST)
    out = tmp_path / "out" / "ROBOT.csv"
    with pytest.raises(RobotLimitError, match="joint acceleration exceeded at joint 6") as ei:
        retarget_file(src, out)
    assert ei.value.limit == "joint acceleration" and ei.value.joint == 6
    assert 3.0 < ei.value.time_s < 6.0
    assert not out.exists() and not out.with_suffix(".json").exists()
    # allowed: written, with the violation on record
    res = retarget_file(src, out, allow_limit_violations=True)
    assert out.exists() and res.warnings and "joint acceleration" in res.warnings[0]
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["exported_with_violations"] and not meta["limits_passed"]
    assert meta["first_violation"]["limit"] == "joint acceleration"


def test_slowed_export_passes_from_the_file(tmp_path):
    src = _result_json(tmp_path / "RESULT.json", FAST)
    res = retarget_file(src, tmp_path / "ROBOT.csv", slow_down_to_limits=True)
    t, q, dq = read_robot_csv(res.csv_path)
    assert check_limits(t, q, dq).passed
    meta = json.loads(res.json_path.read_text())
    assert meta["time_scale"] > 1.0 and meta["limits_passed"]
    # the RESULT.json's target: the whip re-simulated under the slowed, executed path, and at
    # human timing for comparison (slowing a strike changes what the whip does)
    assert meta["target"] == [0.5, -0.7]
    d, d_human = meta["predicted_min_tip_distance_m"], meta["human_timing_min_tip_distance_m"]
    assert d is not None and d_human is not None
    assert abs(d - d_human) > 0.01
    assert meta["target_hit"] == (d < 0.01)


def test_export_trajectory_refuses_directly(tmp_path):
    traj = retarget(strike_path(**FAST))
    with pytest.raises(RobotLimitError):
        export_trajectory(traj, tmp_path / "R.csv")
    assert list(tmp_path.iterdir()) == []


def test_loaders(tmp_path):
    fit = load_handle(_fit_json(tmp_path / "FIT.json", model="strike"))
    assert fit.rest_point == (0.0, 0.0) and fit.path.strategy == "strike"
    fit2 = load_handle(_fit_json(tmp_path / "FIT2.json"))
    assert fit2.rest_point == (PREP["x1_i"], PREP["z1_i"]) and fit2.path.t0 == 0.4
    res = load_handle(_result_json(tmp_path / "RESULT.json", FAST))
    assert res.rest_point == (0.0, 0.0) and res.target == (0.5, -0.7)
    bad = tmp_path / "BAD.json"
    bad.write_text(json.dumps({"model": "strike", "strike": {"params": {"x_i": 0.0}}}))
    with pytest.raises(InputError, match="strike params lack z_i"):
        load_handle(bad)
    with pytest.raises(InputError, match="neither a FIT.json"):
        load_handle(_write(tmp_path / "X.json", "{}"))
    with pytest.raises(InputError, match="file not found"):
        load_handle(tmp_path / "missing.json")


def _write(path, text):
    path.write_text(text)
    return path


def _trial(tmp_path, rng):
    """A trial whose handle marker follows a known minimum-jerk path (lab x, z = plane x, z)."""
    path = prepare_strike_path(**PREP, t0=0.5)
    t = np.arange(0.0, 3.4, 0.01)
    n = t.size
    pos = np.zeros((n, 1, 3))
    vel = np.zeros((n, 1, 3))
    acc = np.zeros((n, 1, 3))
    pos[:, 0, [0, 2]] = path.position(t) + [1.0, 1.2]
    pos[:, 0, 1] = 0.3
    vel[:, 0, [0, 2]] = path.velocity(t)
    acc[:, 0, [0, 2]] = path.acceleration(t)
    raw = pos + rng.normal(0.0, 1e-4, pos.shape)
    trial = Trial(name="T1", frame=np.arange(n), time=t, markers=("Handle",), positions=pos,
                  velocities=vel, accelerations=acc, raw=raw, filled=np.zeros((n, 1), bool),
                  roles={"handle": "Handle"})
    pq, _ = write_trial(trial, tmp_path)
    return pq, path


def test_trial_input(tmp_path, rng):
    pq, path = _trial(tmp_path, rng)
    res = retarget_file(pq, tmp_path / "ROBOT.csv")
    traj = res.trajectory
    # relative to the first frame, placed at the anchor; the recording starts and ends at rest
    # so the tapers change nothing, and the 100 Hz Hermite interpolation is sub-millimetre
    k0 = int(round(traj.strategy_start_s / DT))
    tt = traj.t[k0:] - traj.strategy_start_s
    want = path.position(tt) - path.position([0.0])[0] + [DEFAULT_ANCHOR[0], DEFAULT_ANCHOR[2]]
    h = fr3.tool_pose(traj.q, tool_offset=traj.tool_offset_m)[k0:, :3, 3]
    assert np.max(np.abs(h[:, [0, 2]] - want)) < 1e-3
    assert json.loads(res.json_path.read_text())["source"]["kind"] == "trial"
    with pytest.raises(InputError, match="no marker or role 'wrist'"):
        retarget_file(pq, tmp_path / "R2.csv", marker="wrist")


def test_whip_resimulation_matches_a_direct_simulation():
    from mocapwhip.whip import WhipParams, simulate

    whip = WhipParams()
    path = prepare_strike_path(**{**PREP, "x1_i": 0.0, "z1_i": 0.0, "x2_f": 0.2})
    traj = retarget(path)
    target = (0.45, -0.75)
    pred = predict_tip_distance(traj, target, whip=whip)
    assert pred.target == target and pred.predicted_min_tip_distance_m is not None
    # reference: the whip under the intended minimum-jerk path itself, from the same start
    T = traj.duration_s - traj.strategy_start_s
    tt = np.arange(int(round(T * 1000)) + 1) / 1000.0
    sim = simulate(whip, path, tt)
    d_ref = float(np.min(np.linalg.norm(sim.tip - np.asarray(target), axis=1)))
    # the prediction takes the closest approach on the polyline, never above the sampled one
    assert pred.predicted_min_tip_distance_m <= d_ref + 1e-4
    assert pred.predicted_min_tip_distance_m == pytest.approx(d_ref, abs=1e-3)
    assert pred.target_hit == (pred.predicted_min_tip_distance_m < 0.01)


# -- the command line ---------------------------------------------------------------------------
def test_cli_exit_codes(tmp_path, capsys):
    fit = _fit_json(tmp_path / "FIT.json")
    out = tmp_path / "ROBOT.csv"
    assert main(["retarget", str(fit), "--out", str(out)]) == 0
    assert out.exists() and out.with_suffix(".json").exists()
    cap = capsys.readouterr()
    assert "joint velocity" in cap.out and cap.err == ""

    fast = _result_json(tmp_path / "FAST.json", FAST)
    out3 = tmp_path / "ROBOT_FAST.csv"
    assert main(["retarget", str(fast), "--out", str(out3)]) == 3
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "joint acceleration" in err and "joint 6" in err and "t = " in err
    assert not out3.exists() and not out3.with_suffix(".json").exists()

    assert main(["retarget", str(fast), "--out", str(out3), "--allow-limit-violations"]) == 0
    assert out3.exists() and "warning:" in capsys.readouterr().err

    out4 = tmp_path / "SLOW.csv"
    assert main(["retarget", str(fast), "--out", str(out4), "--slow-down-to-limits",
                 "--anchor", "0.65", "0", "0.25", "--tool-offset", "0.1"]) == 0
    assert json.loads(out4.with_suffix(".json").read_text())["time_scale"] > 1.0
    capsys.readouterr()

    # a strike no slow-down of at most 20 times can fix: the message says the cap was reached
    flash = _result_json(tmp_path / "FLASH.json", dict(FAST, t_f=0.01))
    out5 = tmp_path / "ROBOT_FLASH.csv"
    assert main(["retarget", str(flash), "--out", str(out5), "--slow-down-to-limits"]) == 3
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: robot limit: joint ")
    assert "even slowed down 20 times, the most --slow-down-to-limits does" in err
    assert not out5.exists() and not out5.with_suffix(".json").exists()


def test_cli_bad_input(tmp_path, capsys):
    bad = _write(tmp_path / "BAD.json", "{not json")
    out = tmp_path / "ROBOT.csv"
    assert main(["retarget", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and str(bad) in err and "line 1" in err
    assert err.count("\n") == 0
    far = _result_json(tmp_path / "FAR.json", dict(x_i=0.0, z_i=0.0, x_f=0.7, z_f=0.0, t_f=1.5))
    assert main(["retarget", str(far), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "out of reach" in err and str(far) in err and err.count("\n") == 0
    assert re.search(r"handle path out of reach at t = \d+\.\d{3} s of the export: the tool "
                     r"point \(-?\d+\.\d{4}, -?\d+\.\d{4}\) m is out of reach", err), err
    assert main(["retarget", str(_fit_json(tmp_path / "F.json")), "--out", str(out),
                 "--scale", "-1"]) == 2
    assert "scale" in capsys.readouterr().err
    assert not out.exists()
    # ROBOT.json beside F.csv would overwrite the input F.json
    assert main(["retarget", str(tmp_path / "F.json"), "--out", str(tmp_path / "F.csv")]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert json.loads((tmp_path / "F.json").read_text())["model"] == "prepare_strike"


def test_torque_columns_round_trip_and_json_torque_block(tmp_path):
    from mocapwhip.robot import dynamics, inertia

    fit = _fit_json(tmp_path / "FIT.json")
    res = retarget_file(fit, tmp_path / "ROBOT.csv", tool_mass=0.4)
    header = res.csv_path.read_text().splitlines()[0].split(",")
    assert header[15:] == [f"tau{i}" for i in range(1, 8)] and header == list(CSV_COLUMNS)
    back = read_robot_csv(res.csv_path)
    traj = res.trajectory
    assert np.array_equal(back.tau, traj.torques.tau) and np.array_equal(back.q, traj.q)
    # at t = 0 the arm rests at home with the whip hanging still: gravity, the tool mass and the
    # whip's weight (0.2 kg) at the tool point, by J^T
    J = fr3.jacobian(fr3.HOME_Q, tool_offset=traj.tool_offset_m)
    weight = np.array([0.0, 0.0, -(0.4 + 0.2) * inertia.GRAVITY_M_S2])
    np.testing.assert_allclose(back.tau[0], dynamics.gravity_torques(fr3.HOME_Q) - J[:3].T
                               @ weight, atol=1e-9)
    # the limits re-checked from the file alone, torques included, agree with ROBOT.json
    rep = check_limits(back.t, back.q, back.dq, tau=back.tau, payload_kg=0.6)
    meta = json.loads(res.json_path.read_text())
    assert rep.passed and meta["limits_passed"] and meta["csv_columns"] == list(CSV_COLUMNS)
    block = meta["torque"]
    np.testing.assert_allclose(block["peak_abs_tau_nm"], np.abs(back.tau).max(axis=0),
                               rtol=1e-12)
    dtau = np.diff(back.tau, axis=0) / DT
    np.testing.assert_allclose(block["peak_abs_dtau_nm_s"], np.abs(dtau).max(axis=0),
                               rtol=1e-9)
    assert block["tau_max_nm"] == [87.0] * 4 + [12.0] * 3 and block["dtau_max_nm_s"] == [1000.0] * 7
    for name in ("joint torque", "joint torque rate"):
        np.testing.assert_allclose(block["utilisation"][name], rep.utilisation[name], rtol=1e-12)
    load = block["load"]
    assert load["tool_mass_kg"] == 0.4 and load["whip_force_included"]
    assert load["whip"]["params"]["stiffness"] == 0.05
    assert load["whip"]["mass_kg"] == pytest.approx(0.2)
    assert load["payload_kg"] == pytest.approx(0.6) and load["payload_max_kg"] == 3.0
    assert meta["client"]["name"] == "pylibfranka"


def test_reads_a_robot_csv_without_torque_columns(tmp_path):
    traj = retarget(strike_path(x_i=0.0, z_i=0.0, x_f=0.1, z_f=0.0, t_f=1.5))
    old = tmp_path / "OLD.csv"
    rows = np.column_stack([traj.t, traj.q, traj.dq]).tolist()
    old.write_text(",".join(CSV_COLUMNS[:15]) + "\n"
                   + "\n".join(",".join(map(repr, r)) for r in rows) + "\n")
    back = read_robot_csv(old)
    assert back.tau is None and np.array_equal(back.q, traj.q)
    t, q, dq = back                                   # the older three-array form unpacks
    assert np.array_equal(dq, traj.dq) and check_limits(t, q, dq).passed
    bad = tmp_path / "BAD.csv"
    bad.write_text(",".join(CSV_COLUMNS) + "\n" + ",".join(["0"] * 15) + "\n")
    with pytest.raises(InputError, match="expected 22 columns"):
        read_robot_csv(bad)


def test_cli_heavy_tool_and_franky_client(tmp_path, capsys):
    fit = _fit_json(tmp_path / "FIT.json")
    out = tmp_path / "ROBOT.csv"
    # 3.5 kg of tool and 0.2 kg of whip: beyond the FR3's 3 kg payload, a limit (exit 3)
    assert main(["retarget", str(fit), "--out", str(out), "--tool-mass", "3.5"]) == 3
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "payload" in err and "3.7 kg" in err and "3 kg" in err
    assert not out.exists() and not out.with_suffix(".json").exists()
    assert main(["retarget", str(fit), "--out", str(out), "--tool-mass", "-1"]) == 2
    assert "tool_mass" in capsys.readouterr().err and not out.exists()
    # this strategy passes pylibfranka's limits (the FR3's own) but needs 2.1754 rad/s of
    # joint 4, beyond franky's 2.175 rad/s ceiling
    assert main(["retarget", str(fit), "--out", str(out)]) == 0
    assert "peak |tau|" in capsys.readouterr().out
    assert json.loads(out.with_suffix(".json").read_text())["client"]["name"] == "pylibfranka"
    out2 = tmp_path / "FRANKY.csv"
    assert main(["retarget", str(fit), "--out", str(out2), "--client", "franky"]) == 3
    err = capsys.readouterr().err
    assert "joint velocity" in err and "franky's ceiling" in err and "2.175 rad/s" in err
    assert not out2.exists()
    assert main(["retarget", str(fit), "--out", str(out2), "--client", "franky",
                 "--slow-down-to-limits"]) == 0
    capsys.readouterr()
    meta = json.loads(out2.with_suffix(".json").read_text())
    assert meta["client"] == {"name": "franky", "dq_max_rad_s": [2.175] * 4 + [2.61] * 3}
    assert meta["time_scale"] > 1.0 and meta["limits_passed"]


def test_static_torque_limit_is_refused_even_with_slow_down(tmp_path, capsys):
    # 2.8 kg of tool 0.36 m beyond the flange (3.0 kg with the whip, the whole payload): joint 6
    # needs more than its 12 N m already to hold the tool during the lead-in
    fit = _fit_json(tmp_path / "FIT.json", model="strike")
    out = tmp_path / "ROBOT.csv"
    args = ["retarget", str(fit), "--out", str(out), "--tool-mass", "2.8", "--tool-offset", "0.36"]
    assert main(args + ["--slow-down-to-limits"]) == 3
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and not out.exists() and not out.with_suffix(".json").exists()
    m = re.search(r"joint torque exceeded at joint 6, t = (\d+\.\d{3}) s: (\S+) N·m beyond the "
                  r"bound 12 N·m; before the strategy starts", err)
    assert m, err
    assert float(m.group(2)) > 12.0 and "--tool-mass" in err
    # the same file exported anyway: the CSV's own torques show the violation at that time
    assert main(args + ["--allow-limit-violations"]) == 0
    assert "joint torque" in capsys.readouterr().err
    back = read_robot_csv(out)
    k = int(np.argmin(np.abs(back.t - float(m.group(1)))))
    assert abs(back.tau[k, 5]) > 12.0 and np.all(np.abs(back.tau[:k, 5]) <= 12.0)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["exported_with_violations"] and meta["first_violation"]["limit"] == "joint torque"


def test_check_robot_csv_reads_the_load_and_client_from_robot_json(tmp_path):
    from mocapwhip.robot.export import check_robot_csv

    fit = _fit_json(tmp_path / "FIT.json")
    res = retarget_file(fit, tmp_path / "ROBOT.csv")
    rep = check_robot_csv(res.csv_path)
    meta = json.loads(res.json_path.read_text())
    assert rep.passed and rep.torques_checked and rep.client == "pylibfranka"
    assert rep.utilisation["payload"] == (pytest.approx(0.5 / 3.0),)
    for name, vals in meta["utilisation"].items():
        np.testing.assert_allclose(rep.utilisation[name], vals, rtol=1e-12)
    # played by franky instead, joint 4's 2.1754 rad/s is beyond its 2.175 rad/s ceiling
    franky = check_robot_csv(res.csv_path, client="franky")
    assert franky.violation.limit == "joint velocity" and franky.violation.joint == 4
    with pytest.raises(InputError, match="client"):
        check_robot_csv(res.csv_path, client="ros")


def test_robot_json_names_the_whip_behind_the_torques(tmp_path, capsys):
    from mocapwhip.whip import WhipParams, save_whip

    fit = _fit_json(tmp_path / "FIT.json")
    heavy = WhipParams(link_mass=0.02, stiffness=0.05, damping=0.005)      # 0.4 kg
    save_whip(tmp_path / "WHIP.json", heavy)
    out = tmp_path / "ROBOT.csv"
    assert main(["retarget", str(fit), "--out", str(out), "--whip",
                 str(tmp_path / "WHIP.json")]) == 0
    capsys.readouterr()
    load = json.loads(out.with_suffix(".json").read_text())["torque"]["load"]
    assert load["whip"]["source"] == str(tmp_path / "WHIP.json")
    assert load["whip"]["mass_kg"] == pytest.approx(0.4)
    assert load["payload_kg"] == pytest.approx(0.7)
    res = retarget_file(fit, tmp_path / "R2.csv", whip=heavy)
    load2 = json.loads(res.json_path.read_text())["torque"]["load"]
    assert load2["whip"]["source"] == "given by the caller"
    # the heavier whip's extra 0.2 kg at rest: J^T of its weight, at t = 0 (home)
    light = retarget_file(fit, tmp_path / "R3.csv").trajectory.torques.tau[0]
    J = fr3.jacobian(fr3.HOME_Q, tool_offset=res.trajectory.tool_offset_m)
    np.testing.assert_allclose(res.trajectory.torques.tau[0] - light,
                               -J[:3].T @ np.array([0.0, 0.0, -0.2 * 9.81]), atol=1e-9)


def test_the_in_memory_retarget_is_what_the_command_exports(tmp_path) -> None:
    # retarget_strategy gives the trajectory retarget_file writes, sample for sample
    from mocapwhip.fitting import read_fit
    from mocapwhip.robot import read_robot_csv, retarget_file, retarget_strategy

    fit_json = tmp_path / "fit.json"
    fit_json.write_text(json.dumps({
        "model": "strike", "t0": 0.5,
        "strike": {"params": {"x_i": 0.0, "z_i": 0.0, "x_f": 0.05, "z_f": 0.02, "t_f": 1.5}}}))
    fit = read_fit(fit_json)
    traj = retarget_strategy(fit.path, rest_point=fit.path.start_point, target=(0.3, -0.8))
    res = retarget_file(fit_json, tmp_path / "robot.csv", target=(0.3, -0.8))
    back = read_robot_csv(res.csv_path)
    assert traj.limits.passed
    np.testing.assert_allclose(back.q, traj.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.tau, traj.torques.tau, rtol=0, atol=1e-9)
    meta = json.loads(res.json_path.read_text())
    assert meta["predicted_min_tip_distance_m"] == pytest.approx(
        traj.predicted_min_tip_distance_m, abs=1e-12)
