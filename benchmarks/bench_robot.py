"""Benchmark: retargeting and limit-checking a 5 s FR3 trajectory (target: at most 1 s).

Run::

    python benchmarks/bench_robot.py [--repeats 7]

Measures CPU time (``time.process_time``), as medians over the repeats:

* ``retarget``: the closed-form planar retargeting, the joint torques and the check of every
  limit at every sample,
  for a 5 s preparing-and-striking strategy at 1 kHz; with the lead-in from home, the rest and
  the stop around it the exported trajectory lasts about 9.6 s (so this is conservative);
* ``check only``: :func:`mocapwhip.robot.limits.check_limits` on that trajectory;
* ``torques``: :func:`mocapwhip.robot.dynamics.joint_torques` on that trajectory as ``retarget``
  calls it (given the tool point's path), split into the whip's load (the whip simulated under
  the tool point's path, :func:`~mocapwhip.robot.dynamics.whip_load`, its wrench interpolated
  between the engine's steps) and the compiled recursive Newton-Euler pass
  (:func:`~mocapwhip.robot.dynamics.inverse_dynamics`), each per second of trajectory, and the
  ratio of the torques to the rest of ``retarget`` (target: a small fraction), the median of
  the ratios of runs timed one after the other; the forward kinematics of the tool point that
  passing the path saves; with pinocchio installed, its C++ ``rnea`` called once per sample
  from Python, for comparison;
* baseline ``torques as before``: the forward kinematics of the tool point and the whip's load
  from the engine's dense output at every 1 kHz sample (``dense_whip_output=True``), in the
  same runs, with its ratio to the rest of ``retarget``; and what the interpolation changes
  against it (largest differences of the handle force, the torques and the torque rate) on this
  trajectory and on a fast strike, and how far each is from the torques of a finer whip run
  (steps of at most 1 ms, every sample a step end);
* ``slow-down search``: the same strategy at a human timing too fast for the FR3, with the
  bisection for the smallest time scale;
* ``export``: writing ROBOT.csv (full precision) and ROBOT.json;
* baseline ``dls``: the same trajectory solved sample by sample with the general damped
  least-squares IK (an anchor 1 micrometre off the plane forces it), i.e. the straightforward
  approach without the closed form. The ratio baseline / retarget is printed.

The first line is the compiled Newton-Euler loop's first call in the process (importing numba and
loading the machine code from its cache, or compiling it when the cache is empty).
Timings depend on the machine's load: compare the ratios, which are measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mocapwhip.minjerk import prepare_strike_path  # noqa: E402
from mocapwhip.robot import dynamics  # noqa: E402
from mocapwhip.robot.export import export_trajectory  # noqa: E402
from mocapwhip.robot.inertia import DEFAULT_TOOL_MASS_KG  # noqa: E402
from mocapwhip.robot.limits import check_limits  # noqa: E402
from mocapwhip.robot.retarget import (  # noqa: E402
    DEFAULT_ANCHOR,
    retarget,
    retarget_within_limits,
)
from mocapwhip.whip.params import resolve_whip  # noqa: E402
from mocapwhip.whip.simulate import simulate_tip  # noqa: E402

T = TypeVar("T")


def cpu_time(fn: Callable[[], T]) -> tuple[float, T]:
    """CPU time (s) of one call of ``fn`` and its result."""
    c0 = time.process_time()
    out = fn()
    return time.process_time() - c0, out


def cpu_median(fn: Callable[[], T], repeats: int) -> tuple[float, T]:
    """Median CPU time (s) of ``repeats`` calls of ``fn`` and the last call's result."""
    runs = [cpu_time(fn) for _ in range(max(1, repeats))]
    return statistics.median(r[0] for r in runs), runs[-1][1]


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

    return cpu_median(run, 1)[0]


def _torques(traj, whip, *, before: bool = False) -> dynamics.TorqueProfile:
    """The joint torques as ``retarget`` computes them, or as it did before (the tool point by
    forward kinematics, the whip's load from the dense output at every sample)."""
    return dynamics.joint_torques(traj.t, traj.q, traj.dq, traj.ddq,
                                  tool_offset=traj.tool_offset_m, whip=whip,
                                  tool_point=None if before else traj.handle,
                                  dense_whip_output=before)


def _fine_torques(traj, whip) -> np.ndarray:
    """The joint torques (N m) with the whip's load from a run of steps of at most 1 ms, every
    1 kHz sample a step end (a finer reference than either sampling)."""
    t, tool = traj.t, traj.handle
    sim = simulate_tip(whip, (t, tool[:, 0], tool[:, 2]), t, max_step=1e-3)
    force = np.zeros((t.size, 3))
    force[:, [0, 2]] = -sim.lam
    moment = np.zeros((t.size, 3))
    moment[:, 1] = -(whip.k[0] * sim.q[:, 0] + whip.b[0] * sim.dq[:, 0])
    return dynamics.inverse_dynamics(traj.q, traj.dq, traj.ddq, tool_offset=traj.tool_offset_m,
                                     tool_mass=DEFAULT_TOOL_MASS_KG, tool_force=force,
                                     tool_moment=moment)


def _load_error(traj, whip) -> list[str]:
    """Largest differences of lambda (N), tau (N m) and dtau/dt (N m/s) between the whip's load
    interpolated between the engine's steps and its dense output at every sample, and of each
    against the 1 ms run."""
    new, ref = _torques(traj, whip), _torques(traj, whip, before=True)
    tool = traj.handle
    lam = dynamics.whip_load(traj.t, tool, whip).force_n
    lam_ref = dynamics.whip_load(traj.t, tool, whip, dense_output=True).force_n
    fine = _fine_torques(traj, whip)
    fine_rate = dynamics.torque_rate(fine)

    def diff(a, b) -> float:
        return float(np.max(np.abs(a - b)))

    return [f"max |d lambda| {diff(lam, lam_ref) * 1e3:.3f} mN, max |d tau| "
            f"{diff(new.tau, ref.tau) * 1e3:.4f} mN m, max |d dtau/dt| "
            f"{diff(new.dtau, ref.dtau):.3f} N m/s (peak |dtau/dt| {np.max(np.abs(ref.dtau)):.1f})",
            f"against 1 ms steps: interpolated |d tau| {diff(new.tau, fine) * 1e3:.4f} mN m, "
            f"|d dtau/dt| {diff(new.dtau, fine_rate):.3f} N m/s; dense output "
            f"{diff(ref.tau, fine) * 1e3:.4f} mN m, {diff(ref.dtau, fine_rate):.3f} N m/s"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    reps = args.repeats

    zero = np.zeros(7)
    t_first, _ = cpu_time(lambda: dynamics.inverse_dynamics(zero, zero, zero))
    print(f"compiled Newton-Euler, first call in this process {t_first * 1e3:8.1f} ms")

    # a strategy lasting 5 s (the part that grows with the trajectory), with the default lead-in
    # from home (about 2.6 s here), 1 s rest and 1 s stop around it
    path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.1, t1_f=2.5, x2_f=0.2,
                               z2_f=0.0, t2_f=2.5, overlap=0.0)
    opts: dict = {}
    traj = retarget(path, **opts)              # the whip's compiled integrator, built once
    assert traj.strategy_end_s - traj.strategy_start_s == 5.0
    whip = resolve_whip(None)                  # what retarget uses: the seed's whip
    # retarget and the torques, one after the other in each repeat: ratios of the same moment
    t_ret, t_tau, t_old, ratio, ratio_old = [], [], [], [], []
    for _ in range(max(1, reps)):
        t_ret.append(cpu_time(lambda: retarget(path, **opts))[0])
        t_tau.append(cpu_time(lambda: _torques(traj, whip))[0])
        t_old.append(cpu_time(lambda: _torques(traj, whip, before=True))[0])
        ratio.append(t_tau[-1] / (t_ret[-1] - t_tau[-1]))
        ratio_old.append(t_old[-1] / (t_ret[-1] - t_tau[-1]))
    med = statistics.median
    t_chk, _ = cpu_median(lambda: check_limits(traj.t, traj.q, traj.dq), reps)
    tool = traj.handle
    t_whip, _ = cpu_median(lambda: dynamics.whip_load(traj.t, tool, whip), reps)
    t_dense, _ = cpu_median(lambda: dynamics.whip_load(traj.t, tool, whip, dense_output=True),
                            reps)
    t_rnea, _ = cpu_median(lambda: dynamics.inverse_dynamics(
        traj.q, traj.dq, traj.ddq, tool_offset=traj.tool_offset_m, tool_mass=0.3,
        tool_force=np.zeros(3)), reps)
    t_fk, _ = cpu_median(lambda: dynamics.fr3.tool_pose(traj.q, tool_offset=traj.tool_offset_m),
                         reps)
    t_pin = _pinocchio_per_sample(traj)

    fast = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.1, t1_f=0.5, x2_f=0.2,
                               z2_f=0.0, t2_f=0.5, overlap=20.0)
    t_slow, slowed = cpu_median(lambda: retarget_within_limits(fast, slow_down=True, **opts),
                                max(1, reps // 2))
    fast_traj = retarget(fast, torques=False, **opts)   # human timing: too fast for the FR3

    with tempfile.TemporaryDirectory() as tmp:
        t_exp, _ = cpu_median(lambda: export_trajectory(traj, Path(tmp) / "ROBOT.csv"), reps)

    off_plane = (DEFAULT_ANCHOR[0], 1e-6, DEFAULT_ANCHOR[2])
    t_dls, dls = cpu_median(lambda: retarget(path, anchor=off_plane, **opts), 1)

    print(f"trajectory: {traj.n_samples} samples at 1 kHz ({traj.duration_s:.3f} s), "
          f"limits passed: {traj.limits.passed}")
    print(f"retarget + check (closed form)   median {med(t_ret) * 1e3:8.1f} ms  "
          "(target <= 1000 ms)")
    print(f"  of which check_limits          median {t_chk * 1e3:8.1f} ms")
    per_s = 1e3 / traj.duration_s
    print(f"  of which joint torques         median {med(t_tau) * 1e3:8.1f} ms  "
          f"({med(t_tau) * per_s:.2f} ms per s of trajectory)")
    print(f"    whip load (simulation)       median {t_whip * 1e3:8.1f} ms  "
          f"({t_whip * per_s:.2f} ms per s; interpolated between the engine's steps)")
    print(f"    recursive Newton-Euler       median {t_rnea * 1e3:8.1f} ms  "
          f"({t_rnea * per_s:.2f} ms per s; compiled loop)")
    print(f"  ratio torques / rest of retarget: {med(ratio):.2f}  "
          f"(repeats {min(ratio):.2f}-{max(ratio):.2f})")
    print(f"  baseline: torques as before    median {med(t_old) * 1e3:8.1f} ms  "
          f"(tool point by FK, whip load from dense output; ratio to the rest "
          f"{med(ratio_old):.2f})")
    print(f"    tool point FK (saved)        median {t_fk * 1e3:8.1f} ms")
    print(f"    whip load, dense output      median {t_dense * 1e3:8.1f} ms  "
          f"(ratio to interpolated {t_dense / t_whip:.1f}x)")
    for what, tr in (("this trajectory", traj), ("a fast strike at human timing", fast_traj)):
        dense, fine = _load_error(tr, whip)
        print(f"  whip load interpolated vs dense output, {what}:\n    {dense}\n    {fine}")
    if t_pin is not None:
        print(f"  pinocchio rnea, once per sample  {t_pin * 1e3:8.1f} ms  "
              f"(ratio to ours {t_pin / t_rnea:.1f}x)")
    print(f"slow-down search                 median {t_slow * 1e3:8.1f} ms  "
          f"(time scale {slowed.time_scale:.3f}, passed {slowed.limits.passed})")
    print(f"export ROBOT.csv + ROBOT.json    median {t_exp * 1e3:8.1f} ms")
    print(f"baseline: per-sample DLS IK      once   {t_dls * 1e3:8.1f} ms "
          f"(limits passed: {dls.limits.passed})")
    print(f"ratio baseline / closed form: {t_dls / med(t_ret):.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
