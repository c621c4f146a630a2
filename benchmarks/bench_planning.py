"""Benchmark: the default method against the seed's pattern search, per target and strategy.

Run (the full benchmark of issue 6 takes long: pattern search needs hundreds of simulations per
target)::

    python benchmarks/bench_planning.py --targets 20
    python benchmarks/bench_planning.py --targets 4          # a quick look
    python benchmarks/bench_planning.py --hitmap --workers 2 # time the default grid
    python benchmarks/bench_planning.py --targets 20 --locals slsqp   # the default's search only
    python benchmarks/bench_planning.py --single 6           # one call at a time
    python benchmarks/bench_planning.py --targets 20 --locals slsqp --library 512 256 --seed 1
                                     # two library sizes against one pattern search, other targets
    python benchmarks/bench_planning.py --targets 20 --locals slsqp --set polish_gradients=8 \
        miss_far=0                   # the default with other settings
    python benchmarks/bench_planning.py --targets 20 --locals slsqp --also reach_stall=5
                                     # and a second time with other settings, same PS

Targets are drawn uniformly (seeded) in the default hit-map region. The baseline is the seed's
pattern search (200 iterations, mesh 1e-4, tolerance 1e-4) from the centre of the box, for each
strategy independently. The default method builds one library per strategy (``--library``
samples; several sizes are run one after the other against the same pattern search) scored
against all the sampled targets at once (its CPU time is shared out equally over the targets)
and then refines
each target (striking only first; its optimum seeds preparing and striking), once with each local
search (``slsqp``: exact gradients; ``cobyqa``: the previous, derivative-free one) from the same
start points. Printed per target and strategy: J, hit, CPU time (``time.process_time``),
simulations and gradient evaluations and their cost in simulation equivalents (the CPU ratio of
a cost evaluation with the search's gradients to a plain one, measured at the start of the run);
then per strategy the medians, the ratio of total CPU times against pattern search, how often J is at most
pattern search's (exactly and within 0.1 %) and the hits pattern search has and the default lost.
All timings come from the same run. (The CPU of preparing and striking is that of
``optimize_both`` minus that of striking only solved alone just before it.) Last, on the targets
both strategies hit: how often preparing and striking needs less ``J_effort`` and less
``J_effort_dynamic`` than striking only, and the ratios.

``--single N``: ``optimize_both`` on the first N targets one call at a time, as ``mocapwhip
optimize`` runs it (its 64-sample libraries built by the first call in an empty cache folder and
kept; the compiled engine and closest-approach search loaded before), CPU in the same process,
against two pattern searches: the seed's, each strategy from the centre of the box (the whole
run's baseline), and pattern search's own ``optimize_both``, whose preparing-and-striking search
starts from the embedded striking-only optimum (cheaper, and it then misses most of what
the default hits). Printed: the CPU ratios, how often the default's J is within 0.1 % of
each one's, and the hits; then the default's calls again with the libraries read from the cache
folder (every later process for the same whip and bounds) against the same two totals.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

from mocapwhip.criteria import closest_approaches
from mocapwhip.minjerk import STRATEGIES
from mocapwhip.planning.cost import CostSettings
from mocapwhip.planning.hitmap import DEFAULT_X_RANGE, DEFAULT_Z_RANGE, run_hitmap
from mocapwhip.planning.library import Library, sample_box, score_samples
from mocapwhip.planning.optimize import DefaultMethodSettings, optimize_both, optimize_target
from mocapwhip.planning.problem import EngineSimulator, StrikeProblem
from mocapwhip.whip.params import resolve_whip

LOCALS = ("slsqp", "cobyqa")


def _unit_costs(sim: EngineSimulator, settings: CostSettings) -> dict[str, float]:
    """CPU time (s) of one cost evaluation and of one with the gradients the search uses
    (:meth:`StrikeProblem.cost_gradient`: the engine's backward pass), per strategy (medians
    of 7 at the centre of the box, warm, timed alternately)."""
    out = {}
    target = np.array([0.5, -0.75])
    for s in STRATEGIES:
        problem = StrikeProblem(s, sim, settings=settings)
        x = (problem.lower + problem.upper) / 2
        problem.cost(x, target), problem.cost_gradient(x, target)
        plain, grad = [], []
        for _ in range(7):
            c0 = time.process_time()
            problem.cost(x, target)
            c1 = time.process_time()
            problem.cost_gradient(x, target)
            grad.append(time.process_time() - c1)
            plain.append(c1 - c0)
        out[s] = statistics.median(plain)
        out[s + "_grad"] = statistics.median(grad)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--library", type=int, nargs="+", default=[256],
                    help="library samples per strategy (default 256: 12.8 per target, twice "
                         "the default grid's 1024 for 165); several sizes: the default method "
                         "once with each, against the same pattern search")
    ap.add_argument("--budget", type=int, default=None,
                    help="simulations per local search (default: 24 per parameter)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hitmap", action="store_true", help="time the default hit-map grid")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--locals", nargs="+", choices=LOCALS, default=list(LOCALS),
                    help="local searches of the default method to run (default both)")
    ap.add_argument("--single", type=int, default=None, metavar="N",
                    help="one call at a time: optimize_both on the first N targets, each call "
                         "alone (the 64-sample libraries built by the first and kept, then "
                         "read from the cache folder), against the seed's pattern search and "
                         "pattern search's optimize_both")
    ap.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE",
                    help="default-method settings (DefaultMethodSettings fields) for the "
                         "default's runs, e.g. --set polish_gradients=8 miss_far=0")
    ap.add_argument("--also", nargs="+", default=[], metavar="NAME=VALUE",
                    help="run the default a second time with these settings (on top of --set) "
                         "against the same pattern search, labelled '+also'")
    args = ap.parse_args()
    overrides = _settings(args.set)
    locals_ = tuple(args.locals)
    whip = resolve_whip(None)
    sim = EngineSimulator(whip)
    settings = CostSettings()
    if args.single is not None:
        _single_calls(sim, args.targets, args.seed, args.single, overrides)
        return
    if args.hitmap:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = run_hitmap(tmp, whip=whip, workers=args.workers)
            print(f"default grid, both strategies: {len(out.table) // 2} targets in "
                  f"{time.perf_counter() - t0:.1f} s wall ({args.workers or 'all'} workers)")
        return
    unit = _unit_costs(sim, settings)
    print("CPU per simulation: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in unit.items()))
    rng = np.random.default_rng(args.seed)
    targets = np.column_stack([rng.uniform(*DEFAULT_X_RANGE, args.targets),
                               rng.uniform(*DEFAULT_Z_RANGE, args.targets)])
    sizes = list(dict.fromkeys(args.library))
    # one variant per local search and library size, labelled by the search alone when one
    # size is run
    variants = [(loc if len(sizes) == 1 else f"{loc}@{n}", loc, n, overrides)
                for n in sizes for loc in locals_]
    if args.also:  # the same again with further settings, against the same pattern search
        also = {**overrides, **_settings(args.also)}
        variants += [(f"{label}+also", loc, n, also) for label, loc, n, _ in variants]
    libs: dict[int, dict[str, Library]] = {}
    lib_cpu: dict[int, dict[str, float]] = {}
    for n in sizes:
        libs[n], lib_cpu[n] = {}, {}
        for s in STRATEGIES:
            problem = StrikeProblem(s, sim, settings=settings)
            xs = sample_box(problem.lower, problem.upper, n, seed=0)
            c0 = time.process_time()
            effort, distance = score_samples(problem, xs, targets)
            lib_cpu[n][s] = time.process_time() - c0
            libs[n][s] = Library(s, xs, effort, distance, targets)
        print(f"library of {n} samples per strategy: " + ", ".join(
            f"{s} {lib_cpu[n][s]:.2f} s CPU" for s in STRATEGIES), flush=True)
    combined = {n: libs[n]["prepare_strike"].concat(libs[n]["strike"].as_prepare_strike())
                for n in sizes}
    rows = []
    kw = {"alpha": settings.alpha, "hit_radius_m": settings.hit_radius_m, "return_costs": True}
    for j, target in enumerate(targets):
        res: dict[str, dict] = {}
        for label, loc, n, ov in variants:
            default = DefaultMethodSettings(evaluations_per_start=args.budget, local=loc, **ov)
            k = default.n_starts + default.n_retries
            sx, sj = libs[n]["strike"].best_starts(j, k, **kw)
            px, pj = combined[n].best_starts(j, k, **kw)
            c0 = time.process_time()
            d_strike = optimize_target(target, strategy="strike", simulator=sim,
                                       settings=settings, default=default, starts=sx,
                                       starts_J=sj)
            c1 = time.process_time()
            _, d_prep = optimize_both(target, simulator=sim, settings=settings,
                                      default=default,
                                      starts={"strike": sx, "prepare_strike": px},
                                      starts_J={"strike": sj, "prepare_strike": pj})
            c2 = time.process_time()
            # optimize_both re-solves striking only: its CPU is taken out of the second figure
            res[label] = {"strike": (d_strike, c1 - c0),
                          "prepare_strike": (d_prep, (c2 - c1) - (c1 - c0))}
        for s in STRATEGIES:
            c0 = time.process_time()
            ps = optimize_target(target, strategy=s, simulator=sim, settings=settings,
                                 method="patternsearch",
                                 )
            ps_cpu = time.process_time() - c0
            row = {"strategy": s, "target": tuple(target), "ps_J": ps.J, "ps_cpu": ps_cpu,
                   "ps_evals": ps.evaluations, "ps_hit": ps.hit}
            line = (f"{s:15s} ({target[0]:.3f}, {target[1]:.3f}): PS J {ps.J:.6g} "
                    f"{'hit' if ps.hit else 'miss'} {ps_cpu:.2f} s {ps.evaluations} sims")
            for label, _loc, n, _ov in variants:
                share = lib_cpu[n][s] / len(targets)
                d, cpu = res[label][s]
                g = d.gradient_evaluations
                equiv = (d.evaluations - g) + g * unit[s + "_grad"] / unit[s] \
                    + n / len(targets)
                row.update({f"{label}_J": d.J, f"{label}_cpu": cpu + share,
                            f"{label}_hit": d.hit, f"{label}_evals": d.evaluations - g,
                            f"{label}_grads": g, f"{label}_equiv": equiv,
                            f"{label}_effort": d.J_effort,
                            f"{label}_dynamic": d.J_effort_dynamic})
                line += (f" | {label} J {d.J:.6g} {'hit' if d.hit else 'miss'} "
                         f"{cpu + share:.2f} s {d.evaluations - g} sims + {g} grads "
                         f"(= {equiv:.0f} sims incl. library share)")
            rows.append(row)
            print(line, flush=True)
    labels = tuple(v[0] for v in variants)
    print()
    _summary(rows, labels)
    _effort_summary(rows, labels)


def _settings(pairs: list[str]) -> dict:
    """``NAME=VALUE`` pairs as DefaultMethodSettings overrides (values parsed as the field's
    default's type; ``None`` for none; an int or a float for a field whose default is None)."""
    import dataclasses

    fields = {f.name: f.default for f in dataclasses.fields(DefaultMethodSettings)}
    out = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep or name not in fields:
            raise SystemExit(f"--set, --also: expected NAME=VALUE with NAME one of "
                             f"{sorted(fields)}, got {pair!r}")
        d = fields[name]
        if text == "None":
            out[name] = None
        elif isinstance(d, bool):
            out[name] = text.lower() in ("1", "true", "yes")
        elif d is None:
            out[name] = float(text) if any(ch in text for ch in ".eE") else int(text)
        else:
            out[name] = type(d)(text)
    return out


def _single_calls(sim: EngineSimulator, n_targets: int, seed: int, n: int,
                  overrides: dict | None = None) -> None:
    """``optimize_both`` one target at a time, the default (its kept libraries started empty:
    a fresh cache folder, emptied process cache) against two pattern searches, CPU in one
    process: the seed's (each strategy from the centre of the box, as in the whole run) and
    pattern search's own ``optimize_both`` (preparing and striking from the embedded
    striking-only optimum). Then the default again with the process cache emptied and the
    libraries read from the cache folder, as every ``mocapwhip optimize`` after the first for
    the same whip and bounds."""
    import os

    from mocapwhip.planning import library

    rng = np.random.default_rng(seed)
    targets = np.column_stack([rng.uniform(*DEFAULT_X_RANGE, n_targets),
                               rng.uniform(*DEFAULT_Z_RANGE, n_targets)])[:n]
    names = ("default", "seed PS", "PS optimize_both")
    totals = dict.fromkeys(names, 0.0)
    results: dict[str, list] = {k: [] for k in names}
    default = DefaultMethodSettings(**(overrides or {}))
    unit = _unit_costs(sim, CostSettings())      # also loads the compiled engine first
    print("CPU per simulation: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in unit.items()))
    # and the compiled closest-approach search (numba), as the engine: compiled code, not a
    # library, is what the fresh cache folder below must not count
    closest_approaches(np.arange(4.0), np.zeros((4, 2)), np.ones((2, 2)))
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MOCAPWHIP_CACHE_DIR"] = tmp
        library._TIP_LIBRARIES.clear()
        for target in targets:
            line = f"({target[0]:.3f}, {target[1]:.3f})"
            for name in names:
                c0 = time.process_time()
                if name == "default":
                    pair = optimize_both(target, simulator=sim,
                                         default=default)
                elif name == "PS optimize_both":
                    pair = optimize_both(target, simulator=sim, method="patternsearch")
                else:
                    pair = tuple(optimize_target(target, strategy=s, simulator=sim,
                                                 method="patternsearch") for s in STRATEGIES)
                cpu = time.process_time() - c0
                totals[name] += cpu
                results[name].append(pair)
                strike, prep = pair
                line += (f" | {name}: {cpu:.2f} s, strike J {strike.J:.6g} "
                         f"{'hit' if strike.hit else 'miss'} ({strike.evaluations} sims, "
                         f"{strike.gradient_evaluations} grads), prepare J {prep.J:.6g} "
                         f"{'hit' if prep.hit else 'miss'} ({prep.evaluations} sims, "
                         f"{prep.gradient_evaluations} grads)")
            print(line, flush=True)
        # each later process: the libraries from the model cache (disk), not simulated again
        library._TIP_LIBRARIES.clear()
        warm, same = 0.0, 0
        for target, pair in zip(targets, results["default"], strict=True):
            c0 = time.process_time()
            again = optimize_both(target, simulator=sim,
                                  default=default)
            warm += time.process_time() - c0
            same += sum(a.J == b.J for a, b in zip(again, pair, strict=True))
    for name in names[1:]:
        pairs = [(d, p) for dd, pp in zip(results["default"], results[name], strict=True)
                 for d, p in zip(dd, pp, strict=True)]
        within = sum(d.J <= p.J * 1.001 for d, p in pairs)
        lost = sum(p.hit and not d.hit for d, p in pairs)
        print(f"one call at a time, {len(targets)} targets: default "
              f"{totals['default']:.1f} s CPU, {name} {totals[name]:.1f} s: "
              f"{totals[name] / totals['default']:.2f}x; default J within 0.1 % of its J on "
              f"{within}/{len(pairs)}, its hits lost {lost}; hits default "
              f"{sum(d.hit for d, _ in pairs)}, {name} {sum(p.hit for _, p in pairs)}")
    print(f"one call at a time, {len(targets)} targets, the libraries from the model cache "
          f"(as every process after the first): default {warm:.1f} s CPU (the same J on "
          f"{same}/{2 * len(targets)}): " + ", ".join(
              f"{name} {totals[name] / warm:.2f}x" for name in names[1:]))


def _effort_summary(rows: list[dict], locals_: tuple[str, ...]) -> None:
    """On the targets both strategies hit: how often preparing and striking needs less effort
    (``J_effort``) and less dynamic effort (``J_effort_dynamic``) than striking only, and by
    how much (ratios prepare/strike)."""
    for loc in locals_:
        by_target: dict[tuple, dict[str, dict]] = {}
        for r in rows:
            by_target.setdefault(r["target"], {})[r["strategy"]] = r
        both = [v for v in by_target.values()
                if all(v[s][f"{loc}_hit"] for s in STRATEGIES)]
        if not both:
            print(f"default/{loc}: no target hit by both strategies")
            continue
        for key, name in (("effort", "J_effort"), ("dynamic", "J_effort_dynamic")):
            ratios = [v["prepare_strike"][f"{loc}_{key}"] / v["strike"][f"{loc}_{key}"]
                      for v in both]
            less = sum(q < 1.0 for q in ratios)
            print(f"default/{loc}, {len(both)} targets both hit: {name} of preparing and "
                  f"striking below striking only's on {less}; ratio prepare/strike min "
                  f"{min(ratios):.6f}, median {statistics.median(ratios):.6f}, max "
                  f"{max(ratios):.6f}")


def _summary(rows: list[dict], locals_: tuple[str, ...] = LOCALS) -> None:
    """Per strategy: medians, the ratio of total CPU times, J and hits against pattern search."""
    for s in STRATEGIES:
        sub = [r for r in rows if r["strategy"] == s]
        ps_t = sum(r["ps_cpu"] for r in sub)
        print(f"{s}: pattern search median {statistics.median(r['ps_cpu'] for r in sub):.2f} s "
              f"CPU, {statistics.median(r['ps_evals'] for r in sub):.0f} sims; hits "
              f"{sum(r['ps_hit'] for r in sub)}")
        for loc in locals_:
            t = sum(r[f"{loc}_cpu"] for r in sub)
            le = sum(r[f"{loc}_J"] <= r["ps_J"] for r in sub)
            le1 = sum(r[f"{loc}_J"] <= r["ps_J"] * 1.001 for r in sub)
            lost = sum(r["ps_hit"] and not r[f"{loc}_hit"] for r in sub)
            print(f"  default/{loc}: median {statistics.median(r[f'{loc}_cpu'] for r in sub):.2f}"
                  f" s CPU, {statistics.median(r[f'{loc}_evals'] for r in sub):.0f} sims + "
                  f"{statistics.median(r[f'{loc}_grads'] for r in sub):.0f} gradients = "
                  f"{statistics.median(r[f'{loc}_equiv'] for r in sub):.0f} simulation "
                  f"equivalents (incl. library share); CPU speed-up over the run "
                  f"{ps_t / t:.1f}x; J <= PS J on {le}/{len(sub)}, within 0.1 %: {le1}; hits "
                  f"{sum(r[f'{loc}_hit'] for r in sub)}, PS hits lost {lost}")
    tot_ps = sum(r["ps_cpu"] for r in rows)
    for loc in locals_:
        t = sum(r[f"{loc}_cpu"] for r in rows)
        le1 = sum(r[f"{loc}_J"] <= r["ps_J"] * 1.001 for r in rows)
        lost = sum(r["ps_hit"] and not r[f"{loc}_hit"] for r in rows)
        print(f"both strategies, default/{loc}: CPU {t:.1f} s against pattern search "
              f"{tot_ps:.1f} s: {tot_ps / t:.1f}x; J within 0.1 % of PS on {le1}/{len(rows)}; "
              f"PS hits lost {lost}; in all {sum(r[f'{loc}_evals'] for r in rows)} simulations "
              f"+ {sum(r[f'{loc}_grads'] for r in rows)} gradients = "
              f"{sum(r[f'{loc}_equiv'] for r in rows):.0f} simulation equivalents (incl. "
              f"library) against pattern search's {sum(r['ps_evals'] for r in rows)} "
              f"simulations")


if __name__ == "__main__":
    main()
