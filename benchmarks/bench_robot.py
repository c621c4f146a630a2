"""Benchmark: retargeting and limit-checking a 5 s FR3 trajectory (target: at most 1 s).

Run::

    python benchmarks/bench_robot.py [--repeats 7]

Measures, as medians over the repeats:

* ``retarget``: the closed-form planar retargeting, the joint torques and the check of every
  limit at every sample,
  for a 5 s preparing-and-striking strategy at 1 kHz; with the lead-in from home, the rest and
  the stop around it the exported trajectory lasts about 9.6 s (so this is conservative);
* ``check only``: :func:`mocapwhip.robot.limits.check_limits` on that trajectory;
* ``torques``: :func:`mocapwhip.robot.dynamics.joint_torques` on that trajectory, split into the
  whip's load (the whip simulated under the tool point's path, :func:`~mocapwhip.robot.dynamics.
  whip_load`) and the vectorised recursive Newton-Euler pass
  (:func:`~mocapwhip.robot.dynamics.inverse_dynamics`), each per second of trajectory, and the
  ratio of the torques to the rest of ``retarget`` (target: a small fraction); with pinocchio
  installed, its C++ ``rnea`` called once per sample from Python, for comparison;
* ``slow-down search``: the same strategy at a human timing too fast for the FR3, with the
  bisection for the smallest time scale;
* ``export``: writing ROBOT.csv (full precision) and ROBOT.json;
* baseline ``dls``: the same trajectory solved sample by sample with the general damped
  least-squares IK (an anchor 1 micrometre off the plane forces it), i.e. the straightforward
  approach without the closed form. The ratio baseline / retarget is printed.

Timings depend on the machine's load: compare the ratio, which is measured in the same run.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mocapwhip.minjerk import prepare_strike_path  # noqa: E402
from mocapwhip.robot import dynamics  # noqa: E402
from mocapwhip.robot.export import export_trajectory  # noqa: E402
from mocapwhip.robot.limits import check_limits  # noqa: E402
from mocapwhip.whip.params import WhipParams  # noqa: E402
from mocapwhip.robot.retarget import (  # noqa: E402
    DEFAULT_ANCHOR,
    retarget,
    retarget_within_limits,
)


from _timing import median_time  # noqa: E402  (benchmarks/ is on sys.path)


def _pinocchio_per_sample(traj) -> float | None:
    """pinocchio's rnea over the trajectory, one call per sample (None if not installed)."""
    try:
        import franky_sim
        import pinocchio as pin
    except ImportError:
        return None
    urdf = Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()

    def run() -> None:
        for k in range(traj.t.size):
            pin.rnea(model, data, traj.q[k], traj.dq[k], traj.ddq[k])

    return median_time(run, 1)[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)

    # a strategy lasting 5 s (the part that grows with the trajectory), with the default lead-in
    # from home (about 2.6 s here), 1 s rest and 1 s stop around it
    path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.1, t1_f=2.5, x2_f=0.2,
                               z2_f=0.0, t2_f=2.5, overlap=0.0)
    opts: dict = {}
    t_ret, traj = median_time(lambda: retarget(path, **opts), args.repeats)
    assert traj.strategy_end_s - traj.strategy_start_s == 5.0
    t_chk, _ = median_time(lambda: check_limits(traj.t, traj.q, traj.dq), args.repeats)
    whip = WhipParams()
    tool = dynamics.fr3.tool_pose(traj.q, tool_offset=traj.tool_offset_m)[:, :3, 3]
    dynamics.whip_load(traj.t, tool, whip)        # the whip's compiled integrator, built once
    t_whip, _ = median_time(lambda: dynamics.whip_load(traj.t, tool, whip), args.repeats)
    t_rnea, _ = median_time(lambda: dynamics.inverse_dynamics(
        traj.q, traj.dq, traj.ddq, tool_offset=traj.tool_offset_m, tool_mass=0.3,
        tool_force=np.zeros(3)), args.repeats)
    t_tau, _ = median_time(lambda: dynamics.joint_torques(
        traj.t, traj.q, traj.dq, traj.ddq, tool_offset=traj.tool_offset_m, whip=whip),
        args.repeats)
    t_pin = _pinocchio_per_sample(traj)

    fast = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.1, t1_f=0.5, x2_f=0.2,
                               z2_f=0.0, t2_f=0.5, overlap=20.0)
    t_slow, slowed = median_time(lambda: retarget_within_limits(fast, slow_down=True, **opts),
                             max(1, args.repeats // 2))

    with tempfile.TemporaryDirectory() as tmp:
        t_exp, _ = median_time(lambda: export_trajectory(traj, Path(tmp) / "ROBOT.csv"),
                           args.repeats)

    off_plane = (DEFAULT_ANCHOR[0], 1e-6, DEFAULT_ANCHOR[2])
    t_dls, dls = median_time(lambda: retarget(path, anchor=off_plane, **opts), 1)

    print(f"trajectory: {traj.n_samples} samples at 1 kHz ({traj.duration_s:.3f} s), "
          f"limits passed: {traj.limits.passed}")
    print(f"retarget + check (closed form)   median {t_ret * 1e3:8.1f} ms  (target <= 1000 ms)")
    print(f"  of which check_limits          median {t_chk * 1e3:8.1f} ms")
    per_s = 1e3 / traj.duration_s
    print(f"  of which joint torques         median {t_tau * 1e3:8.1f} ms  "
          f"({t_tau * per_s:.2f} ms per s of trajectory)")
    print(f"    whip load (simulation)       median {t_whip * 1e3:8.1f} ms  "
          f"({t_whip * per_s:.2f} ms per s)")
    print(f"    recursive Newton-Euler       median {t_rnea * 1e3:8.1f} ms  "
          f"({t_rnea * per_s:.2f} ms per s)")
    print(f"  ratio torques / rest of retarget: {t_tau / (t_ret - t_tau):.2f}")
    if t_pin is not None:
        print(f"  pinocchio rnea, once per sample  {t_pin * 1e3:8.1f} ms  "
              f"(ratio to ours {t_pin / t_rnea:.1f}x)")
    print(f"slow-down search                 median {t_slow * 1e3:8.1f} ms  "
          f"(time scale {slowed.time_scale:.3f}, passed {slowed.limits.passed})")
    print(f"export ROBOT.csv + ROBOT.json    median {t_exp * 1e3:8.1f} ms")
    print(f"baseline: per-sample DLS IK      once   {t_dls * 1e3:8.1f} ms "
          f"(limits passed: {dls.limits.passed})")
    print(f"ratio baseline / closed form: {t_dls / t_ret:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
