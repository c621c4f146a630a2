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

A second, post-hoc figure: the *time to the seed's J*, how long the default had run (library
share included) when its best J so far first reached the pattern search's final J on that
target. The default does not know that J and runs on to its own end; the figure says how much of
its run the seed's answer quality took. (The trace scores every simulation once more; that
scoring time is left out of the timestamps and of the default's times.)
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time

import numpy as np

from mocapwhip.minjerk import STRATEGIES
from mocapwhip.planning.cost import CostSettings, strike_cost
from mocapwhip.planning.hitmap import (DEFAULT_X_RANGE, DEFAULT_Z_RANGE, default_whip,
                                       run_hitmap)
from mocapwhip.planning.library import Library, sample_box, score_samples
from mocapwhip.planning.optimize import DefaultMethodSettings, optimize_both, optimize_target
from mocapwhip.planning.problem import EngineSimulator, StrikeProblem


class _Tracer:
    """The engine, recording (time, J against ``target``) after every simulation."""

    def __init__(self, inner: EngineSimulator, settings: CostSettings):
        self.inner = inner
        self.settings = settings
        self.start(np.zeros(2))

    def start(self, target: np.ndarray) -> None:
        self.target = target
        self.t0 = time.perf_counter()
        self.excluded = 0.0
        self.trace: list[tuple[float, float]] = []
        self.excluded_after: list[float] = []   # scoring time spent up to each entry (s)

    def __call__(self, path, t_out):
        try:
            sim = self.inner(path, t_out)
        except Exception:
            self.trace.append((time.perf_counter() - self.t0 - self.excluded, math.inf))
            self.excluded_after.append(self.excluded)
            raise
        t = time.perf_counter()
        j = strike_cost(sim, self.target, self.settings).J
        self.trace.append((t - self.t0 - self.excluded, j))
        self.excluded += time.perf_counter() - t
        self.excluded_after.append(self.excluded)
        return sim


def _time_to(trace: list[tuple[float, float]], known_best: float, level: float,
             total: float) -> tuple[float, bool]:
    """When the best J so far (from ``known_best`` at t = 0) first reached ``level``."""
    if known_best <= level:
        return 0.0, True
    for t, j in trace:
        if j <= level:
            return t, True
    return total, False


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
    tracer = _Tracer(sim, settings)
    rows = []
    for j, target in enumerate(targets):
        kw = {"alpha": settings.alpha, "hit_radius_m": settings.hit_radius_m,
              "return_costs": True}
        k = default.n_starts + default.n_retries
        sx, sj = libs["strike"].best_starts(j, k, **kw)
        px, pj = combined.best_starts(j, k, **kw)
        tracer.start(target)
        d_strike, d_prep = optimize_both(target, simulator=tracer, settings=settings,
                                         default=default,
                                         starts={"strike": sx, "prepare_strike": px},
                                         starts_J={"strike": sj, "prepare_strike": pj})
        n_strike = d_strike.evaluations
        traces = {"strike": tracer.trace[:n_strike], "prepare_strike": [
            (t - tracer.trace[n_strike - 1][0], jj) for t, jj in tracer.trace[n_strike:]]}
        # the trace's own scoring, taken out of the default's wall-clock time
        scoring = {"strike": tracer.excluded_after[n_strike - 1],
                   "prepare_strike": tracer.excluded - tracer.excluded_after[n_strike - 1]}
        known = {"strike": float(np.nanmin(sj)),
                 "prepare_strike": float(min(np.nanmin(pj), d_strike.J))}
        for s, d in (("strike", d_strike), ("prepare_strike", d_prep)):
            ps = optimize_target(target, strategy=s, simulator=sim, settings=settings,
                                 method="patternsearch")
            share = lib_time[s] / len(targets)
            own_s = d.wall_s - scoring[s]
            reach, reached = _time_to(traces[s], known[s], ps.J, own_s)
            rows.append({"strategy": s, "target": target, "ps_J": ps.J, "ps_s": ps.wall_s,
                         "reach_s": reach + share, "reached": reached,
                         "ps_evals": ps.evaluations, "ps_hit": ps.hit, "def_J": d.J,
                         "def_s": own_s + share, "def_evals": d.evaluations
                         + args.library / len(targets), "def_hit": d.hit})
            r = rows[-1]
            print(f"{s:15s} ({target[0]:.3f}, {target[1]:.3f}): PS J {r['ps_J']:.6g} "
                  f"{'hit' if r['ps_hit'] else 'miss'} {r['ps_s']:.1f} s {r['ps_evals']} sims | "
                  f"default J {r['def_J']:.6g} {'hit' if r['def_hit'] else 'miss'} "
                  f"{r['def_s']:.1f} s {r['def_evals']:.0f} sims | seed's J after "
              f"{r['reach_s']:.2f} s{'' if r['reached'] else ' (never)'}", flush=True)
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
        reach_t = sum(r["reach_s"] for r in sub)
        print(f"{s}: time to the seed's J (post hoc) median "
              f"{statistics.median(r['reach_s'] for r in sub):.2f} s, reached on "
              f"{sum(r['reached'] for r in sub)}/{len(sub)}; PS total / time-to-J total "
              f"{ps_t / reach_t:.1f}x")


if __name__ == "__main__":
    main()
