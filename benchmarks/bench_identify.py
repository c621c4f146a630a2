"""Benchmark: identifying whip stiffness and damping from synthetic 3 s trials.

Run::

    python benchmarks/bench_identify.py [--repeats 1] [--pooled 10]

Trials: the 20-link default whip (k = 0.15 N m/rad, b = 0.012 N m s/rad) simulated by the whip
engine over 3 s at 100 Hz (0.2 s hanging still, a preparing-and-striking handle motion with a
different amplitude per trial), 2 mm marker noise, a tip occlusion. Prints the median wall time
of :func:`mocapwhip.identification.whip_id.identify_whip` on one trial (target: <= 30 s on 2 cores) and
on ``--pooled`` trials pooled into one parameter set (target for 10: <= 3 min), the recovered
k and b, and, as the baseline measured in the same run, the median time of one model evaluation
with its full Jacobian on one trial; the ratio is the number of such evaluations the
identification costs (grid start + solver iterations).
"""

from __future__ import annotations

import argparse

import numpy as np

from mocapwhip.identification.whip_data import prepare_trial
from mocapwhip.identification.whip_id import _Shared, _TrialProblem, identify_whip
from mocapwhip.ingest.trial import PlaneMapping, Trial
from mocapwhip.minjerk import prepare_strike_path
from mocapwhip.whip import WhipParams, simulate

TRUE = WhipParams(stiffness=0.15, damping=0.012)


from _timing import median_time  # noqa: E402  (benchmarks/ is on sys.path)


def _trial(i: int, rng: np.random.Generator) -> Trial:
    s = 1.0 + 0.08 * (i - 5)
    path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.15 * s, z1_f=0.06, t1_f=0.55,
                               x2_f=0.25 * s, z2_f=0.1, t2_f=0.6 + 0.02 * i, overlap=30.0,
                               t0=0.2)
    t = np.arange(301) / 100.0
    sim = simulate(TRUE, path, t)
    pl = np.concatenate([sim.handle[:, None], sim.points[:, 1:]], axis=1)
    n, m = pl.shape[:2]
    pos = np.zeros((n, m, 3))
    pos[..., 0], pos[..., 2] = pl[..., 0], pl[..., 1]
    vel = np.gradient(pos, t, axis=0)
    raw = pos + rng.normal(0.0, 0.002, pos.shape)
    raw[(t >= 0.9) & (t < 0.98), -1] = np.nan
    filled = np.isnan(raw[..., 0])
    markers = ("Handle",) + tuple(f"W{j + 1:02d}" for j in range(m - 1))
    roles = {"handle": "Handle", **{f"link_{j + 1}": f"W{j + 1:02d}" for j in range(m - 1)}}
    return Trial(name=f"t{i:02d}", frame=np.arange(n), time=t, markers=markers, positions=pos,
                 velocities=vel, accelerations=np.gradient(vel, t, axis=0), raw=raw,
                 filled=filled, roles=roles, plane=PlaneMapping.identity())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--pooled", type=int, default=10, help="number of pooled trials (0: skip)")
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    trials = [_trial(i, rng) for i in range(max(1, args.pooled))]

    # Baseline: one model evaluation with its Jacobian on one trial (warm).
    pr = _TrialProblem(prepare_trial(trials[0]), WhipParams(), max_step_s=2e-3,
                       knot_spacing_s=0.075, link_weight=0.0, handle_weight=3.0)
    sh = _Shared(n=20, free=("stiffness", "damping"), k_fixed=np.zeros(20), b_fixed=np.zeros(20))
    k, b, dk, db = sh.kb(sh.theta0(0.1, 0.01))
    pr.evaluate(k, b, pr.coef0, dk=dk, db=db, jacobian=True)
    t_eval, _ = median_time(lambda: pr.evaluate(k, b, pr.coef0, dk=dk, db=db, jacobian=True), 3)
    print(f"baseline: one 3 s model evaluation + Jacobian: {t_eval:.2f} s")

    t_one, res = median_time(lambda: identify_whip(trials[:1]), args.repeats)
    print(f"identify 1 trial (3 s): median {t_one:.1f} s (target <= 30 s), "
          f"{res.n_evaluations} solver evaluations, ratio to baseline {t_one / t_eval:.1f}; "
          f"k = {res.estimates['stiffness']:.4f} (true 0.15), "
          f"b = {res.estimates['damping']:.5f} (true 0.012), "
          f"tip error {res.tip_error_mean_m * 1e3:.2f} mm")
    if args.pooled > 1:
        t_pool, res = median_time(lambda: identify_whip(trials), args.repeats)
        print(f"identify {len(trials)} pooled trials: median {t_pool:.1f} s "
              f"(target for 10 <= 180 s), ratio to baseline {t_pool / t_eval:.1f}; "
              f"k = {res.estimates['stiffness']:.4f}, b = {res.estimates['damping']:.5f}, "
              f"tip error {res.tip_error_mean_m * 1e3:.2f} mm")


if __name__ == "__main__":
    main()
