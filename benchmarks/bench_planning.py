"""Benchmark: the default method against the seed's pattern search, per target and strategy.

Run (the full benchmark of issue 6 takes long: pattern search needs hundreds of simulations per
target)::

    python benchmarks/bench_planning.py --targets 20
    python benchmarks/bench_planning.py --targets 4          # a quick look
    python benchmarks/bench_planning.py --hitmap --workers 2 # time the default grid

Targets are drawn uniformly (seeded) in the default hit-map region. The baseline is the seed's
pattern search (200 iterations, mesh 1e-4, tolerance 1e-4) from the centre of the box, for each
strategy independently. The default method builds one library per strategy scored against all the
sampled targets at once (its time is shared out equally over the targets) and then refines each
target (striking only first; its optimum seeds preparing and striking). Printed: median time and
simulations per target and strategy, the ratio of total times, and how often the default's J is
at most the baseline's (exactly, and within 0.1 % / 1 %). All timings come from the same run.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

from mocapwhip.minjerk import STRATEGIES
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.hitmap import (DEFAULT_X_RANGE, DEFAULT_Z_RANGE, default_whip,
                                       run_hitmap)
from mocapwhip.planning.library import Library, sample_box, score_samples
from mocapwhip.planning.optimize import DefaultMethodSettings, optimize_both, optimize_target
from mocapwhip.planning.problem import EngineSimulator, StrikeProblem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--library", type=int, default=512, help="library samples per strategy")
    ap.add_argument("--budget", type=int, default=None,
                    help="simulations per local search (default: 24 per parameter)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hitmap", action="store_true", help="time the default hit-map grid")
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    whip = default_whip()
    sim = EngineSimulator(whip)
    settings = CostSettings()
    if args.hitmap:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = run_hitmap(tmp, whip=whip, workers=args.workers)
            print(f"default grid, both strategies: {len(out.table) // 2} targets in "
                  f"{time.perf_counter() - t0:.1f} s wall ({args.workers or 'all'} workers)")
        return
    rng = np.random.default_rng(args.seed)
    targets = np.column_stack([rng.uniform(*DEFAULT_X_RANGE, args.targets),
                               rng.uniform(*DEFAULT_Z_RANGE, args.targets)])
    default = DefaultMethodSettings(evaluations_per_start=args.budget)
    libs: dict[str, Library] = {}
    lib_time = {}
    for s in STRATEGIES:
        problem = StrikeProblem(s, sim, settings=settings)
        xs = sample_box(problem.lower, problem.upper, args.library, seed=default.seed)
        t0 = time.perf_counter()
        effort, distance = score_samples(problem, xs, targets)
        lib_time[s] = time.perf_counter() - t0
        libs[s] = Library(s, xs, effort, distance, targets)
    combined = libs["prepare_strike"].concat(libs["strike"].as_prepare_strike())
    rows = []
    for j, target in enumerate(targets):
        kw = {"alpha": settings.alpha, "hit_radius_m": settings.hit_radius_m,
              "return_costs": True}
        k = default.n_starts + default.n_retries
        sx, sj = libs["strike"].best_starts(j, k, **kw)
        px, pj = combined.best_starts(j, k, **kw)
        t0 = time.perf_counter()
        d_strike, d_prep = optimize_both(target, simulator=sim, settings=settings,
                                         default=default,
                                         starts={"strike": sx, "prepare_strike": px},
                                         starts_J={"strike": sj, "prepare_strike": pj})
        for s, d in (("strike", d_strike), ("prepare_strike", d_prep)):
            ps = optimize_target(target, strategy=s, simulator=sim, settings=settings,
                                 method="patternsearch")
            share = lib_time[s] / len(targets)
            rows.append({"strategy": s, "target": target, "ps_J": ps.J, "ps_s": ps.wall_s,
                         "ps_evals": ps.evaluations, "ps_hit": ps.hit, "def_J": d.J,
                         "def_s": d.wall_s + share, "def_evals": d.evaluations
                         + args.library / len(targets), "def_hit": d.hit})
            r = rows[-1]
            print(f"{s:15s} ({target[0]:.3f}, {target[1]:.3f}): PS J {r['ps_J']:.6g} "
                  f"{'hit' if r['ps_hit'] else 'miss'} {r['ps_s']:.1f} s {r['ps_evals']} sims | "
                  f"default J {r['def_J']:.6g} {'hit' if r['def_hit'] else 'miss'} "
                  f"{r['def_s']:.1f} s {r['def_evals']:.0f} sims", flush=True)
    print()
    for s in STRATEGIES:
        sub = [r for r in rows if r["strategy"] == s]
        ps_t = sum(r["ps_s"] for r in sub)
        de_t = sum(r["def_s"] for r in sub)
        le = sum(r["def_J"] <= r["ps_J"] for r in sub)
        le1 = sum(r["def_J"] <= r["ps_J"] * 1.001 for r in sub)
        le10 = sum(r["def_J"] <= r["ps_J"] * 1.01 for r in sub)
        print(f"{s}: median per target PS {statistics.median(r['ps_s'] for r in sub):.1f} s "
              f"({statistics.median(r['ps_evals'] for r in sub):.0f} sims), default "
              f"{statistics.median(r['def_s'] for r in sub):.1f} s "
              f"({statistics.median(r['def_evals'] for r in sub):.0f} sims incl. library share); "
              f"speed-up {ps_t / de_t:.1f}x; default J <= PS J on {le}/{len(sub)} "
              f"(within 0.1 %: {le1}, 1 %: {le10}); hits PS {sum(r['ps_hit'] for r in sub)}, "
              f"default {sum(r['def_hit'] for r in sub)}")


if __name__ == "__main__":
    main()
