"""Benchmark of the whip engine: build time, warm simulation time, accuracy, batch throughput.

Command::

    python benchmarks/bench_whip.py [--repeats 20] [--batch 100] [--workers 2]

A 20-link whip (k = 0.02 N m/rad, b = 0.005 N m s/rad) follows a 2 s preparing-and-striking
minimum-jerk path, output at 1 kHz. Printed: the first-call build time in a fresh cache
folder (code generation + C compilation) and the load time from that cache; the median warm
simulation time; the old step policy (1 ms steps tied to the 1 kHz outputs, no error control)
against the default one (steps chosen by the error estimate, dense output), timed alternately
in the same run, and both policies' accuracy on hard paths against a 0.25 ms run (tip, handle
force, the planning effort sum |lambda|^2 dt, the closest approach to a target); the time of
the straightforward implementation (absolute angles, numpy,
``scipy.integrate.solve_ivp`` Radau at rtol 1e-6) measured in the same run and the ratio; the
tip and handle-force error against a tight-tolerance reference (Radau, rtol 1e-10); the
throughput of a batch of simulations with different handle paths on ``--workers`` threads
(the compiled code releases the GIL) against the same batch run serially.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--batch", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-reference", action="store_true",
                        help="skip the (slow, ~10-60 s) tight-tolerance reference")
    args = parser.parse_args(argv)

    fresh = tempfile.mkdtemp(prefix="mocapwhip-bench-cache-")
    os.environ["MOCAPWHIP_CACHE_DIR"] = fresh

    from mocapwhip.minjerk import prepare_strike_path
    from mocapwhip.whip import WhipParams, simulate
    from mocapwhip.whip import cache as whip_cache
    from mocapwhip.whip.reference import reference_simulate

    params = WhipParams(n_links=20, stiffness=0.02, damping=0.005)
    path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.15, t1_f=1.0, x2_f=0.2,
                               z2_f=0.05, t2_f=1.0, overlap=25.0)
    t_out = np.linspace(0.0, 2.0, 2001)
    print(f"load average at start: {os.getloadavg()[0]:.2f} (timings are inflated by load)")

    t0 = time.perf_counter()
    sim = simulate(params, path, t_out)
    build_s = time.perf_counter() - t0
    whip_cache._memory.clear()
    t0 = time.perf_counter()
    simulate(params, path, t_out)
    cached_s = time.perf_counter() - t0
    print(f"first call (generate + compile + run): {build_s:.2f} s; "
          f"first call with the disk cache: {cached_s * 1e3:.1f} ms; compiled={sim.compiled}")

    times, cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        sim = simulate(params, path, t_out)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    warm = statistics.median(times)
    print(f"warm simulate: wall median {warm * 1e3:.1f} ms, min {min(times) * 1e3:.1f} ms; "
          f"CPU time median {statistics.median(cpu) * 1e3:.1f} ms (what an idle machine would "
          f"take) over {args.repeats} runs ({sim.n_steps} steps, refined chunks "
          f"{sim.refined_chunks})")

    policies(params, path, t_out, args.repeats)
    engine_parts(params, path, t_out, args.repeats)
    accuracy(params)
    sensitivities(params, path, t_out, args.repeats)

    acc = lambda s: path.acceleration([s])[0]  # noqa: E731
    t0, c0 = time.perf_counter(), time.process_time()
    base = reference_simulate(params, path.position, acc, t_out, rtol=1e-6, atol=1e-8)
    base_s, base_cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"straightforward solve_ivp (Radau, rtol 1e-6): wall {base_s:.2f} s, CPU "
          f"{base_cpu:.2f} s -> ratio {base_s / warm:.0f}x (wall), "
          f"{base_cpu / statistics.median(cpu):.0f}x (CPU)")

    if not args.no_reference:
        t0 = time.perf_counter()
        ref = reference_simulate(params, path.position, acc, t_out, rtol=1e-10, atol=1e-12)
        ref_s = time.perf_counter() - t0
        tip_err = np.linalg.norm(sim.tip - ref.tip, axis=1)
        base_err = np.linalg.norm(base.tip - ref.tip, axis=1)
        lam_rms = np.sqrt(np.mean(np.sum(ref.lam**2, axis=1)))
        lam_err = np.sqrt(np.mean(np.sum((sim.lam - ref.lam) ** 2, axis=1))) / lam_rms
        print(f"tight reference (Radau, rtol 1e-10) took {ref_s:.1f} s; engine tip error max "
              f"{tip_err.max():.2e} m, lambda RMS error {lam_err:.2e} (relative); "
              f"rtol 1e-6 solve_ivp tip error max {base_err.max():.2e} m")

    rng = np.random.default_rng(7)
    paths = []
    for _ in range(args.batch):
        x1f, z1f, x2f, z2f = rng.uniform(-0.2, 0.2, 4)
        paths.append(prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=x1f, z1_f=z1f,
                                         t1_f=rng.uniform(1.0, 1.2), x2_f=x2f, z2_f=z2f,
                                         t2_f=rng.uniform(0.7, 0.8), overlap=rng.uniform(0, 100)))
    t0 = time.perf_counter()
    for p in paths:
        simulate(params, p, t_out)
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=args.workers) as pool:
        list(pool.map(lambda p: simulate(params, p, t_out), paths))
    par_s = time.perf_counter() - t0
    print(f"batch of {args.batch}: serial {serial_s:.2f} s ({args.batch / serial_s:.0f} sims/s), "
          f"{args.workers} threads {par_s:.2f} s ({args.batch / par_s:.0f} sims/s, "
          f"speed-up {serial_s / par_s:.2f})")
    return 0


OLD_POLICY = {"max_step": 1e-3, "tolerance_m": None}


def policies(params, path, t_out, repeats: int) -> None:
    """CPU medians of the old step policy and the default one, timed alternately."""
    from mocapwhip.whip import simulate, simulate_tip

    runs = {"old policy simulate": lambda: simulate(params, path, t_out, **OLD_POLICY),
            "new policy simulate": lambda: simulate(params, path, t_out),
            "old policy simulate_tip": lambda: simulate_tip(params, path, t_out, **OLD_POLICY),
            "new policy simulate_tip": lambda: simulate_tip(params, path, t_out)}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(max(repeats, 5)):
        for name, fn in runs.items():
            c0 = time.process_time()
            fn()
            cpu[name].append(time.process_time() - c0)
    med = {name: statistics.median(v) for name, v in cpu.items()}
    for name in runs:
        print(f"{name:24s} CPU median {med[name] * 1e3:6.2f} ms")
    sim = simulate(params, path, t_out)
    print(f"new policy: {sim.n_steps} steps (base step {sim.step_s * 1e3:.1f} ms, refined "
          f"chunks {sim.refined_chunks}); speed-up simulate "
          f"{med['old policy simulate'] / med['new policy simulate']:.2f}x, simulate_tip "
          f"{med['old policy simulate_tip'] / med['new policy simulate_tip']:.2f}x")


def engine_parts(params, path, t_out, repeats: int) -> None:
    """Where a default simulate_tip spends its CPU time (medians): the compiled chunks with the
    step control (``_integrate``), the sampling at the outputs with the dense output
    (``_sample``), the handle path's evaluation (wherever it is called), and the rest."""
    from mocapwhip.minjerk import MinJerkPath
    from mocapwhip.whip import simulate_tip

    sim_mod = sys.modules["mocapwhip.whip.simulate"]
    spent: dict[str, float] = {}
    inside: list[float] = []  # CPU time of the timed calls nested in the current one

    def timed(owner, name, label):
        original = getattr(owner, name)

        def call(*a, **kw):  # the call's own time, without the timed calls inside it
            inside.append(0.0)
            c0 = time.process_time()
            out = original(*a, **kw)
            total = time.process_time() - c0
            spent[label] = spent.get(label, 0.0) + total - inside.pop()
            if inside:
                inside[-1] += total
            return out
        return original, call

    # every evaluation of a minimum-jerk path goes through one of its methods
    one_pass = "derivatives" if "derivatives" in vars(MinJerkPath) else "derivative"
    targets = [(sim_mod, "_integrate", "_integrate"), (sim_mod, "_sample", "_sample"),
               (MinJerkPath, one_pass, "handle")]
    originals = []
    for owner, name, label in targets:
        original, call = timed(owner, name, label)
        originals.append((owner, name, original))
        setattr(owner, name, call)
    rows: dict[str, list[float]] = {"total": [], "_integrate": [], "_sample": [], "handle": []}
    try:
        for _ in range(max(repeats, 5)):
            spent.clear()
            c0 = time.process_time()
            simulate_tip(params, path, t_out)
            rows["total"].append(time.process_time() - c0)
            for label in ("_integrate", "_sample", "handle"):
                rows[label].append(spent.get(label, 0.0))
    finally:
        for owner, name, original in reversed(originals):
            setattr(owner, name, original)
    med = {label: statistics.median(v) * 1e3 for label, v in rows.items()}
    rest = med["total"] - med["_integrate"] - med["_sample"] - med["handle"]
    print(f"new policy simulate_tip parts (CPU medians): total {med['total']:.2f} ms = "
          f"_integrate {med['_integrate']:.2f} + _sample {med['_sample']:.2f} + handle path "
          f"{med['handle']:.2f} + rest {rest:.2f} ms")


def accuracy(params) -> None:
    """Both policies against a 0.25 ms run on hard paths (1 kHz outputs, as planning)."""
    from mocapwhip.minjerk import prepare_strike_path, strike_path
    from mocapwhip.planning.cost import closest_approach
    from mocapwhip.planning.problem import tip_velocity
    from mocapwhip.whip import simulate_tip

    paths = {
        "bench prepare-strike": prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.15,
                                                    t1_f=1.0, x2_f=0.2, z2_f=0.05, t2_f=1.0,
                                                    overlap=25.0),
        "prepare-strike": prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.15, z1_f=0.12,
                                              t1_f=0.9, x2_f=0.2, z2_f=0.05, t2_f=0.8,
                                              overlap=30.0),
        "hard prepare-strike": prepare_strike_path(x1_i=0.2, z1_i=-0.2, x1_f=-0.2, z1_f=0.2,
                                                   t1_f=1.0, x2_f=0.2, z2_f=-0.2, t2_f=1.0,
                                                   overlap=80.0),
        "2.8 s prepare-strike": prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=-0.2,
                                                    t1_f=1.3, x2_f=0.2, z2_f=0.2, t2_f=1.0,
                                                    overlap=0.0),
        "hard strike": strike_path(x_i=-0.2, z_i=-0.2, x_f=0.2, z_f=0.2, t_f=1.0),
    }
    target = np.array([0.5, -0.5])
    print("accuracy against a 0.25 ms run (tip max error; lambda max error; relative change "
          "of sum |lambda|^2 dt; change of the closest approach to (0.5, -0.5) m):")
    for name, path in paths.items():
        t = np.arange(int(round((path.t_end + 0.5) * 1000)) + 1) / 1000.0
        fine = simulate_tip(params, path, t, max_step=2.5e-4, tolerance_m=None)
        d_fine = closest_approach(t, fine.tip, target,
                                  tip_velocity=tip_velocity(fine, fine.handle_velocity))
        for label, kw in (("old", OLD_POLICY), ("new", {})):
            sim = simulate_tip(params, path, t, **kw)
            d = closest_approach(t, sim.tip, target,
                                 tip_velocity=tip_velocity(sim, sim.handle_velocity))
            tip = np.max(np.linalg.norm(sim.tip - fine.tip, axis=1))
            lam = np.max(np.abs(sim.lam - fine.lam))
            effort = np.sum(sim.lam**2) / np.sum(fine.lam**2) - 1.0
            print(f"  {name:21s} {label} ({sim.n_steps:4d} steps): tip {tip * 1e3:.4f} mm, "
                  f"lambda {lam:.1e} N, effort {effort:+.1e}, closest approach "
                  f"{(d.distance_m - d_fine.distance_m) * 1e3:+.4f} mm")


def sensitivities(params, path, t_out, repeats: int) -> None:
    """A gradient in 9 directions (the preparing-and-striking parameters) against a plain
    simulation, timed alternately, with the parts of its time: the forward sensitivities at
    every output (``simulate_tip_sensitivities``), and the planner's two gradients (the
    effort and the closest approach to (0.5, -0.5) m) by the backward pass
    (``simulate_tip_adjoint``)."""
    from mocapwhip.whip import simulate_tip
    from mocapwhip.whip import sensitivity as sens_mod
    from mocapwhip.whip.sensitivity import (minjerk_derivative, simulate_tip_adjoint,
                                            simulate_tip_sensitivities)

    deriv = minjerk_derivative(path)
    t0 = time.perf_counter()
    simulate_tip_sensitivities(params, path, t_out, handle_derivative=deriv)
    print(f"sensitivities, first call (generate + compile 9 directions): "
          f"{time.perf_counter() - t0:.1f} s")
    # the planner's weights: 2 lambda on the forces, the unit vector from the target at the
    # closest sample, shared by it and the next
    sim = simulate_tip(params, path, t_out)
    target = np.array([0.5, -0.5])
    i = int(np.argmin(np.linalg.norm(sim.tip - target, axis=1)))
    i = min(i, t_out.size - 2)
    unit = (sim.tip[i] - target) / np.linalg.norm(sim.tip[i] - target)
    tip_w = np.zeros((2, t_out.size, 2))
    tip_w[1, i], tip_w[1, i + 1] = 0.5 * unit, 0.5 * unit

    def planner_gradient():
        run = simulate_tip_adjoint(params, path, t_out, handle_derivative=deriv)
        lam_w = np.zeros((2, t_out.size, 2))
        lam_w[0] = 2.0 * run.sim.lam
        return run.gradient(lam_w, tip_w)

    t0 = time.perf_counter()
    planner_gradient()
    print(f"backward pass, first call (generate + compile): {time.perf_counter() - t0:.1f} s")
    parts: dict[str, float] = {}
    names = {"full": ("simulate_steps", "_replay", "_sample"),
             "adjoint": ("simulate_steps", "_dense_adjoint", "_dense_adjoints_compiled",
                         "_backward")}
    originals = {name: getattr(sens_mod, name) for group in names.values() for name in group}

    def timed(key, name):
        def call(*a, **kw):
            c0 = time.process_time()
            out = originals[name](*a, **kw)
            parts[key] = parts.get(key, 0.0) + time.process_time() - c0
            return out
        return call

    def run_timed(group, fn):
        for name in names[group]:
            setattr(sens_mod, name, timed((group, name), name))
        c0 = time.process_time()
        fn()
        cpu = time.process_time() - c0
        for name in names[group]:
            setattr(sens_mod, name, originals[name])
        return cpu

    def plain_cpu() -> float:
        c0 = time.process_time()
        simulate_tip(params, path, t_out)
        return time.process_time() - c0

    # each gradient alternates with its own plain simulations: the forward sensitivities'
    # large arrays slow the simulation run after them, which would flatter both ratios
    plain, grad, plain_a, adj = [], [], [], []
    for _ in range(max(repeats, 5)):
        plain.append(plain_cpu())
        grad.append(run_timed("full", lambda: simulate_tip_sensitivities(
            params, path, t_out, handle_derivative=deriv)))
    for _ in range(max(repeats, 5)):
        plain_a.append(plain_cpu())
        adj.append(run_timed("adjoint", planner_gradient))
    n = len(grad)
    p, g, a = statistics.median(plain), statistics.median(grad), statistics.median(adj)
    pa = statistics.median(plain_a)
    ms = {key: v / n * 1e3 for key, v in parts.items()}
    print(f"simulate_tip CPU median {p * 1e3:.2f} ms; with sensitivities in 9 directions "
          f"{g * 1e3:.2f} ms = {g / p:.2f} simulations; of which (means) the simulation that "
          f"chooses the steps {ms['full', 'simulate_steps']:.2f} ms, the steps again with "
          f"tangents {ms['full', '_replay']:.2f} ms, the dense output's tangents "
          f"{ms['full', '_sample']:.2f} ms")
    rest = sum(adj) / n * 1e3 - sum(v for (group, _), v in ms.items() if group == "adjoint")
    dense = ms.get(("adjoint", "_dense_adjoint"), 0.0) + ms.get(
        ("adjoint", "_dense_adjoints_compiled"), 0.0)
    print(f"the planner's gradient (effort and closest approach, 9 directions, backward pass) "
          f"CPU median {a * 1e3:.2f} ms = {a / pa:.2f} simulations (simulate_tip alternated "
          f"with it: {pa * 1e3:.2f} ms); of which (means) the "
          f"simulation {ms['adjoint', 'simulate_steps']:.2f} ms, the dense outputs' adjoints "
          f"{dense:.2f} ms, the backward pass over the steps "
          f"{ms['adjoint', '_backward']:.2f} ms, the rest (weights, the path's derivatives) "
          f"{rest:.2f} ms; {g / a:.2f}x faster than the forward sensitivities")


if __name__ == "__main__":
    sys.exit(main())
