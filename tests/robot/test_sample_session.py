"""The bundled sample session's strategies on the FR3: inside the limits at human timing, and the
whip under the executed joint trajectory hits (or misses) its target as the generator says."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mocapwhip.minjerk import path_from_params
from mocapwhip.robot.retarget import predict_tip_distance, retarget

TRUTH = Path(__file__).resolve().parents[2] / "sample_data" / "truth.json"


def _truth():
    return json.loads(TRUTH.read_text())


def test_sample_strategies_retarget_within_limits_and_reproduce_the_truth():
    from mocapwhip.whip import WhipParams

    truth = _truth()
    whip = WhipParams(**truth["whip"])
    assert len(truth["trials"]) >= 4
    for tr in truth["trials"]:
        path = path_from_params(tr["strategy"], tr["params"], t0=0.0)
        # the plane's origin is the nominal handle rest position (truth.json's plane note)
        traj = retarget(path, rest_point=(0.0, 0.0))
        assert traj.limits.passed, (tr["name"], traj.limits.violation)
        pred = predict_tip_distance(traj, tr["target_xz_m"], whip=whip)
        # the generator simulated the same whip under the analytic path; the robot's executed
        # path (forward kinematics of the joint trajectory) must give the same closest approach
        assert pred.predicted_min_tip_distance_m == pytest.approx(tr["min_distance_m"],
                                                                  abs=1e-3), tr["name"]
        assert pred.target_hit == tr["hit_1cm"], tr["name"]
