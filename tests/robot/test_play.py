"""``mocapwhip play``: checks before motion, the 1 kHz loop, the record, and the simulated FR3.

The loop and the record are tested against stand-in robots in this process (no network). The
end-to-end tests play through pylibfranka against franky-sim on 127.0.0.1 (see conftest.py).
franky-sim's joint controller is a plain PD without feed-forward: it lags the command by about
0.1 rad per rad/s of joint speed, which the tracking tolerances allow for; it reports its state
in float32.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from mocapwhip.cli import main
from mocapwhip.errors import InputError, RobotCommunicationError, RobotLimitError
from mocapwhip.minjerk import shape, strike_path
from mocapwhip.robot import export_trajectory, fr3, retarget_within_limits, write_robot_csv
from mocapwhip.robot.executed import (ExecutedRecord, executed_json_path, read_executed,
                                      tracking_error, write_executed)
from mocapwhip.robot.play import (check_file, connect_pylibfranka, plan_approach,
                                  play_trajectory, stream_joint_positions)
from mocapwhip.robot.retarget import executed_handle_path, predict_tip_distance

# a calm strike about the home pose's tool point, scaled down: joint speeds below 0.5 rad/s
_HOME_TOOL = fr3.tool_pose(fr3.HOME_Q, tool_offset=0.1)[:3, 3]
CALM_ANCHOR = (float(_HOME_TOOL[0]), 0.0, float(_HOME_TOOL[2]))


def calm_trajectory():
    path = strike_path(x_i=0.0, z_i=0.0, x_f=0.35, z_f=0.1, t_f=0.8)
    traj = retarget_within_limits(path, scale=0.15, anchor=CALM_ANCHOR, tool_pitch=0.0)
    assert traj.limits.passed
    return traj


def target_on_tip_path(traj) -> tuple[float, float]:
    """A target the predicted tip passes through (at its fastest), so it is a hit."""
    from mocapwhip.whip import WhipParams, simulate

    k0 = int(round(traj.strategy_start_s * 1000))
    h = executed_handle_path(traj)[k0:]
    t = traj.t[k0:] - traj.t[k0]
    sim = simulate(WhipParams(), (t, h[:, 0] - traj.anchor[0], h[:, 2] - traj.anchor[2]), t)
    tip = np.asarray(sim.tip)
    k = int(np.argmax(np.linalg.norm(np.diff(tip, axis=0), axis=1)))
    return float(tip[k, 0]), float(tip[k, 1])


@pytest.fixture(scope="module")
def calm_files(tmp_path_factory):
    """ROBOT.csv + ROBOT.json of the calm strike, with a target on the predicted tip path."""
    traj = calm_trajectory()
    traj = predict_tip_distance(traj, target_on_tip_path(traj))
    assert traj.target_hit
    out = tmp_path_factory.mktemp("calm") / "ROBOT.csv"
    export_trajectory(traj, out)
    return out, traj


def beyond_joint_limit(traj, path: Path) -> Path:
    """``traj`` with joint 1 turned by 2.9 rad (beyond its 2.7437 rad limit), written to path."""
    q = traj.q.copy()
    q[:, 0] += 2.9
    write_robot_csv(replace(traj, q=q), path)
    return path


# -- stand-ins for pylibfranka ---------------------------------------------------------------

@dataclass
class FakeState:
    q: list
    q_d: list
    dq: list
    tau_J: list


@dataclass
class FakePeriod:
    ms: int

    def to_sec(self) -> float:
        return self.ms / 1000.0


class FakeControl:
    """A robot that follows each command exactly one cycle later, on a given clock."""

    def __init__(self, q0, periods=None, fail_at=None, q_first=None):
        self.q = list(map(float, q0))
        self.q_first = q_first
        self.periods = periods
        self.fail_at = fail_at
        self.cycle = 0
        self.written = []

    def readOnce(self):  # noqa: N802
        if self.fail_at is not None and self.cycle == self.fail_at:
            raise RuntimeError("libfranka: Move command aborted: motion aborted by reflex!")
        ms = 0 if self.cycle == 0 else (self.periods[self.cycle] if self.periods else 1)
        q = self.q_first if (self.cycle == 0 and self.q_first is not None) else self.q
        self.cycle += 1
        return FakeState(list(q), list(self.q), [0.0] * 7, [0.5] * 7), FakePeriod(ms)

    def writeOnce(self, cmd):  # noqa: N802
        self.written.append(cmd)
        self.q = list(cmd[0])


class FakeRobot:
    host = "stand-in"
    client = "pylibfranka"
    library_version = "0.21.3"
    realtime = False
    errors = (RuntimeError,)

    def __init__(self, q0, **control):
        self.q0 = np.asarray(q0, dtype=float)
        self.control_args = control
        self.stopped = False
        self.control = None

    def read_q(self):
        return self.q0.copy()

    def start_joint_position_control(self):
        self.control = FakeControl(self.q0, **self.control_args)
        return self.control

    @staticmethod
    def joint_positions(q, finished):
        return (list(q), finished)

    def stop(self):
        self.stopped = True


def _commands(n, rng):
    return np.cumsum(rng.normal(0.0, 1e-4, (n, 7)), axis=0) + fr3.HOME_Q


# -- the approach ----------------------------------------------------------------------------

def test_approach_uses_the_given_share_of_the_limits_and_no_more(rng):
    q_from = fr3.HOME_Q + rng.uniform(-0.4, 0.4, 7)
    ap = plan_approach(q_from, fr3.HOME_Q, fraction=0.1)
    np.testing.assert_array_equal(ap.q[0], q_from)
    np.testing.assert_array_equal(ap.q[-1], fr3.HOME_Q)
    assert np.all(ap.dq[[0, -1]] == 0.0)
    assert ap.duration_s >= 1.0
    # finite differences of q, independent of the closed-form peaks used to plan it
    v = np.diff(ap.q, axis=0) * 1000
    a = np.diff(ap.q, 2, axis=0) * 1e6
    j = np.diff(ap.q, 3, axis=0) * 1e9
    ratio = max(np.max(np.abs(v) / fr3.DQ_MAX), np.max(np.abs(a) / fr3.DDQ_MAX),
                np.max(np.abs(j) / fr3.DDDQ_MAX))
    assert ratio <= 0.1 * (1 + 1e-3)
    # the shortest such motion: some limit is used to within a few per mille of 10 %
    if ap.duration_s > 1.0:
        assert ratio >= 0.1 * (1 - 5e-3)


def test_approach_from_beyond_a_joint_limit_is_refused():
    q_from = fr3.HOME_Q.copy()
    q_from[3] = fr3.Q_MAX[3] + 0.01  # joint 4 beyond its upper limit
    with pytest.raises(RobotLimitError, match="approach .*joint position.*not moved"):
        plan_approach(q_from, fr3.HOME_Q)


# -- the loop --------------------------------------------------------------------------------

def test_each_cycle_commands_the_sample_at_the_robots_time(rng):
    cmds = _commands(40, rng)
    periods = [0] + [1, 1, 2, 1, 3, 1] * 10
    ctl = FakeControl(cmds[0], periods=periods)
    log = stream_joint_positions(ctl, cmds, joint_positions=lambda q, f: (q, f))
    expected = np.minimum(np.cumsum(periods[:log.n_cycles]), 39)
    np.testing.assert_array_equal(log.index, expected)
    assert log.index[-1] == 39 and log.finished and log.error is None
    sent = np.array([c[0] for c in ctl.written])
    np.testing.assert_array_equal(sent, cmds[log.index])
    assert [c[1] for c in ctl.written] == [False] * (log.n_cycles - 1) + [True]
    # the recorded state is the one read in that cycle: q follows the previous command
    np.testing.assert_array_equal(log.q[1:], cmds[log.index[:-1]])


def test_a_robot_away_from_the_planned_start_is_held_and_nothing_played(rng):
    cmds = _commands(20, rng)
    away = cmds[0] + 0.01
    ctl = FakeControl(cmds[0], q_first=away)
    log = stream_joint_positions(ctl, cmds, joint_positions=lambda q, f: (q, f))
    assert log.n_cycles == 1 and not log.finished
    assert ctl.written == [(list(away), True)]
    assert "moved by 0.01 rad" in log.error


def test_a_robot_error_stops_the_loop_and_keeps_the_cycles_before_it(rng):
    cmds = _commands(200, rng)
    ctl = FakeControl(cmds[0], fail_at=57)
    log = stream_joint_positions(ctl, cmds, joint_positions=lambda q, f: (q, f))
    assert log.n_cycles == 57 and not log.finished
    assert "reflex" in log.error
    np.testing.assert_array_equal(log.index, np.arange(57))


# -- the record ------------------------------------------------------------------------------

def test_record_round_trips_and_is_read_only(tmp_path, rng):
    n = 50
    t = (np.arange(n) - 10) / 1000.0
    arrays = [rng.normal(size=(n, 7)) for _ in range(4)]
    rec = ExecutedRecord(t, *arrays, meta={"host": "h", "completed": True, "errors": []})
    path = write_executed(tmp_path / "EXECUTED.parquet", rec)
    back = read_executed(path)
    for name in ("t", "q", "q_d", "dq", "tau_J"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
        assert not getattr(back, name).flags.writeable
    assert back.meta["host"] == "h" and back.completed and back.error is None
    np.testing.assert_array_equal(back.sample, np.arange(n) - 10)
    executed_json_path(path).unlink()
    with pytest.raises(InputError, match="no EXECUTED.json beside it"):
        read_executed(path)


def test_ideal_robot_hits_as_predicted_and_robot_error_keeps_the_record(calm_files, tmp_path):
    """A robot that follows every command exactly, one cycle late, moves the tool along the
    file's path shifted by 1 ms: the whip (at rest before the strategy) then comes as close to
    the target as ROBOT.json predicts (time-shift invariance)."""
    csv, traj = calm_files
    check = check_file(csv)
    q0 = fr3.HOME_Q + 0.02
    res = play_trajectory(check, FakeRobot(q0), tmp_path / "EXECUTED.parquet")
    rec = read_executed(tmp_path / "EXECUTED.parquet")
    n_a = res.approach.q.shape[0]
    assert rec.n_cycles == n_a - 1 + check.n_samples  # one row per cycle, none skipped
    np.testing.assert_array_equal(rec.sample, np.arange(rec.n_cycles) - (n_a - 1))
    np.testing.assert_allclose(rec.q[n_a:], check.q[:-1], rtol=0, atol=0)
    assert res.whip.target_hit
    assert abs(res.whip.min_tip_distance_m - traj.predicted_min_tip_distance_m) < 1e-5
    meta = json.loads(executed_json_path(tmp_path / "EXECUTED.parquet").read_text())
    assert meta["completed"] and meta["errors"] == [] and meta["skipped_cycles"] == 0
    assert meta["whip"]["target_hit"] is True
    assert meta["tracking"]["max_abs_rad"] == pytest.approx(
        list(tracking_error(rec, check.q).max_abs_rad))
    # one cycle late, the tracking error is the largest step between consecutive samples
    np.testing.assert_allclose(res.tracking.max_abs_rad,
                               np.max(np.abs(np.diff(check.q, axis=0)), axis=0), atol=1e-9)

    robot = FakeRobot(q0, fail_at=n_a + 500)
    with pytest.raises(RobotCommunicationError, match="stopped after .* cycles: libfranka: Move "
                       "command aborted.*EXECUTED2.parquet"):
        play_trajectory(check, robot, tmp_path / "EXECUTED2.parquet")
    partial = read_executed(tmp_path / "EXECUTED2.parquet")
    assert robot.stopped and partial.n_cycles == n_a + 500 and not partial.completed
    assert "reflex" in partial.error


def test_without_robot_json_the_whip_is_not_resimulated(calm_files, tmp_path):
    _, traj = calm_files
    csv = write_robot_csv(traj, tmp_path / "BARE.csv")  # no ROBOT.json beside it
    res = play_trajectory(check_file(csv), FakeRobot(traj.q[0]), tmp_path / "EXECUTED.parquet")
    assert res.whip.min_tip_distance_m is None and res.whip.target_hit is None
    assert "no ROBOT.json beside the played file" in res.whip.notes[0]
    meta = read_executed(tmp_path / "EXECUTED.parquet").meta
    assert meta["whip"]["target"] is None and meta["completed"]


# -- checks before anything moves ------------------------------------------------------------

def test_franky_ceilings_are_lower_than_the_fr3s(calm_files, tmp_path):
    """Joint 1 at 2.3 rad/s: within the FR3's 2.62 rad/s, beyond franky's 2.175 rad/s."""
    _, traj = calm_files
    T, D, n = 2.0, 2.3 * 2.0 / 1.875, 2101  # 100 ms at rest at the end
    t = np.arange(n) / 1000.0
    q = np.tile(traj.q[0], (n, 1))
    dq = np.zeros((n, 7))
    q[:, 0] = -D / 2 + D * shape(t / T)
    dq[:, 0] = D * shape(t / T, 1) / T
    path = write_robot_csv(replace(traj, t=t, q=q, dq=dq, ddq=np.zeros((n, 7)), torques=None),
                           tmp_path / "FAST.csv")
    assert check_file(path).limits.passed
    with pytest.raises(RobotLimitError, match="joint velocity exceeded at joint 1.*franky's ceiling"):
        check_file(path, client="franky")
    assert max(fr3.CLIENT_DQ_MAX["franky"][:4]) < 2.3 < fr3.DQ_MAX[0]


def test_dry_run_without_a_robot_checks_the_file_only(calm_files, tmp_path, capsys):
    csv, traj = calm_files
    assert main(["play", str(csv), "--dry-run"]) == 0
    assert "dry run: nothing moved" in capsys.readouterr().out
    bad = beyond_joint_limit(traj, tmp_path / "BAD.csv")
    assert main(["play", str(bad), "--dry-run"]) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: robot limit: ") and "joint position" in err
    assert len(err.splitlines()) == 1


def _bad_input_cases(csv: Path, tmp: Path) -> list[tuple[list[str], str]]:
    """(arguments, expected message) pairs that fail before any robot is contacted."""
    binary = tmp / "BINARY.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    wrong = tmp / "WRONG.csv"
    wrong.write_text("t,x,z\n0,0,0\n0.001,0,0\n")
    rec = str(tmp / "EXECUTED.parquet")
    robot = ["--robot", "127.0.0.1"]
    return [
        ([str(tmp / "MISSING.csv"), *robot, "--record", rec], "MISSING.csv: file not found"),
        ([str(binary), *robot, "--record", rec], "BINARY.csv: not a ROBOT.csv"),
        ([str(wrong), *robot, "--record", rec], "WRONG.csv: line 1: expected the columns"),
        ([str(csv), *robot, "--record", str(csv)], "ROBOT.csv: is an input of this command"),
        ([str(csv), *robot, "--record", str(csv.with_suffix(".parquet"))],
         "ROBOT.json: is an input of this command"),  # EXECUTED.json would replace ROBOT.json
        ([str(csv), *robot, "--record", str(tmp / "X.json")], "must not end in .json"),
        ([str(csv), "--record", rec], "a robot (--robot HOST) and a record"),
        ([str(csv), *robot], "a robot (--robot HOST) and a record"),
        ([str(csv), *robot, "--record", rec, "--client", "franky"], "can only check the file"),
        ([str(csv), *robot, "--record", rec, "--approach-speed", "0"], "--approach-speed"),
        ([str(csv), "--dry-run", "--approach-speed", "nan"], "--approach-speed"),
    ]


def test_bad_input_is_one_line_exit_2_before_any_connection(calm_files, tmp_path, capsys):
    csv, _ = calm_files
    before = {p: p.read_bytes() for p in (csv, csv.with_suffix(".json"))}
    for args, expected in _bad_input_cases(csv, tmp_path):
        assert main(["play", *args]) == 2, args
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("error: "), (args, err)
        assert expected in err, (args, err)
    assert not list(tmp_path.glob("EXECUTED*")) and not (tmp_path / "X.json").exists()
    assert {p: p.read_bytes() for p in before} == before  # inputs untouched


def test_missing_pylibfranka_is_one_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "pylibfranka", None)
    with pytest.raises(RobotCommunicationError, match=r"pylibfranka is not installed.*"
                       r"mocapwhip\[robot\]"):
        connect_pylibfranka("127.0.0.1")


# -- against franky-sim on 127.0.0.1 ----------------------------------------------------------

def test_a_calm_trajectory_plays_on_the_simulated_fr3(calm_files, franky_sim, play_cli,
                                                      tmp_path):
    csv, traj = calm_files
    start_q = fr3.HOME_Q + np.array([0.03, -0.02, 0.02, 0.03, -0.02, 0.02, 0.03])
    sim = franky_sim(start_q)
    out = tmp_path / "EXECUTED.parquet"
    run = play_cli([csv, "--robot", sim.host, "--record", out, "--no-realtime"])
    assert run.returncode == 0, run.stderr
    rec = read_executed(out)
    check = check_file(csv)
    n_a = rec.meta["n_samples_approach"]
    # one row per cycle: the robot's clock advances 1 ms a cycle, or skips (and says so)
    steps = np.diff(rec.sample)
    assert np.all(steps >= 1)
    assert rec.n_cycles + rec.meta["skipped_cycles"] == n_a - 1 + check.n_samples
    assert rec.meta["skipped_cycles"] <= 0.25 * rec.n_cycles  # a late loop skips (loaded CI)
    assert rec.sample[0] == -(n_a - 1) and rec.sample[-1] == check.n_samples - 1
    assert rec.completed and rec.error is None
    assert rec.meta["host"] == "127.0.0.1" and rec.meta["client"] == "pylibfranka"
    assert rec.meta["libfranka_version"].startswith("0.21")
    # the approach started where the robot stood (float32 state)
    np.testing.assert_allclose(rec.meta["approach"]["q_start"], start_q, atol=1e-4)
    # commanded equals the file: q_d is the command the robot last received (float32), that
    # of the previous cycle, or of one a few cycles before when commands arrived late (on a
    # loaded machine the simulator often steps before the cycle's command has arrived)
    lags = range(1, 6)
    i = np.flatnonzero(rec.sample >= 0)
    i = i[i >= max(lags)]
    gaps = np.stack([np.max(np.abs(rec.q_d[i] - check.q[np.maximum(rec.sample[i - lag], 0)]),
                            axis=1) for lag in lags])
    assert np.all(gaps.min(axis=0) <= 1e-6)
    # the measured path tracks it, within the simulator's PD lag (0.1 s times the joint speed)
    err = np.abs(rec.q[rec.playback] - check.q[rec.sample[rec.playback]])
    bound = 0.15 * np.max(np.abs(check.dq), axis=0) + 0.01
    assert np.all(err.max(axis=0) <= bound), (err.max(axis=0), bound)
    # ... and it ends where the file ends, after the file's 1 s at rest
    np.testing.assert_allclose(rec.q[-1], check.q[-1], atol=5e-3)
    np.testing.assert_allclose(sim.q(), check.q[-1], atol=5e-3)
    whip = rec.meta["whip"]
    assert whip["target"] == pytest.approx(list(traj.target))
    assert whip["min_tip_distance_m"] is not None and np.isfinite(whip["min_tip_distance_m"])
    assert whip["target_hit"] == (whip["min_tip_distance_m"] < 0.01)
    assert "largest |q - q_file|" in run.stdout


def test_a_file_beyond_a_limit_is_refused_and_the_robot_does_not_move(calm_files, franky_sim,
                                                                      play_cli, tmp_path,
                                                                      caplog):
    _, traj = calm_files
    bad = beyond_joint_limit(traj, tmp_path / "BAD.csv")
    sim = franky_sim(fr3.HOME_Q)
    caplog.set_level(logging.INFO, logger="franky_sim")
    before = sim.settled_q()
    out = tmp_path / "EXECUTED.parquet"
    run = play_cli([bad, "--robot", sim.host, "--record", out, "--no-realtime"])
    assert run.returncode == 3, run.stderr
    err = run.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: robot limit: ")
    assert "joint position exceeded at joint 1" in err and "not moved" in err
    assert not out.exists() and not executed_json_path(out).exists()
    assert not any("Accepted new connection" in r.getMessage() for r in caplog.records)
    assert not sim.client_connected()
    # unmoved: the file would turn joint 1 by 2.9 rad; the arm only settles (~1e-5 rad)
    np.testing.assert_allclose(sim.q(), before, rtol=0, atol=1e-4)


def test_a_robot_that_goes_silent_mid_motion_exits_4_and_keeps_the_record(calm_files,
                                                                          franky_sim, play_cli,
                                                                          tmp_path):
    csv, _ = calm_files
    sim = franky_sim(fr3.HOME_Q + 0.03)
    out = tmp_path / "EXECUTED.parquet"
    proc = play_cli.start([csv, "--robot", sim.host, "--record", out, "--no-realtime"])
    try:
        deadline = time.monotonic() + 120.0
        while not sim.client_connected():  # the command imports, checks and connects first
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        time.sleep(2.0)  # into the motion (1 s approach, then the file's 1 s at rest)
        sim.halt()
        _, stderr = proc.communicate(timeout=120.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 4, stderr
    err = stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: robot: 127.0.0.1: ")
    assert "libfranka" in err and str(out) in err
    rec = read_executed(out)
    assert not rec.completed and "libfranka" in rec.error
    total = rec.meta["n_samples_approach"] - 1 + rec.meta["n_samples_file"]
    assert 0 < rec.n_cycles < total
    assert np.all(np.diff(rec.sample) >= 1)


def test_real_time_is_enforced_unless_no_realtime(calm_files, franky_sim, play_cli, tmp_path):
    if Path("/sys/kernel/realtime").exists():
        pytest.skip("this kernel has real-time scheduling; libfranka would not refuse")
    csv, _ = calm_files
    sim = franky_sim(fr3.HOME_Q)
    out = tmp_path / "EXECUTED.parquet"
    run = play_cli([csv, "--robot", sim.host, "--record", out])
    assert run.returncode == 4, run.stderr
    err = run.stderr.strip()
    assert len(err.splitlines()) == 1
    assert "realtime" in err and "pass --no-realtime" in err
    assert not out.exists()


def test_a_dry_run_reads_the_robot_and_moves_nothing(calm_files, franky_sim, play_cli):
    csv, _ = calm_files
    start_q = fr3.HOME_Q + 0.05
    sim = franky_sim(start_q)
    before = sim.settled_q()
    run = play_cli([csv, "--robot", sim.host, "--dry-run", "--no-realtime"])
    # the approach from where the robot stands (0.05 rad on every joint) was planned
    assert "largest joint move 0.05" in run.stdout
    assert run.returncode == 0, run.stderr
    assert "approach from the robot's configuration" in run.stdout
    assert "dry run: nothing moved" in run.stdout
    np.testing.assert_allclose(sim.q(), before, rtol=0, atol=1e-4)  # only settling (~1e-5)


def test_no_robot_listening_exits_4_with_libfrankas_message(calm_files, play_cli, tmp_path,
                                                            nothing_listening):
    csv, _ = calm_files
    out = tmp_path / "EXECUTED.parquet"
    run = play_cli([csv, "--robot", nothing_listening, "--record", out, "--no-realtime"])
    assert run.returncode == 4, run.stderr
    err = run.stderr.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("error: robot: 127.0.0.1: cannot connect: libfranka:")
    assert not out.exists()
