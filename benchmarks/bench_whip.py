"""Benchmark of the whip engine: build time, warm simulation time, accuracy, batch throughput.

Command::

    python benchmarks/bench_whip.py [--repeats 20] [--batch 100] [--workers 2]

A 20-link whip (k = 0.02 N m/rad, b = 0.005 N m s/rad) follows a 2 s preparing-and-striking
minimum-jerk path, output at 1 kHz. Printed: the first-call build time in a fresh cache
folder (code generation + C compilation) and the load time from that cache; the median warm
simulation time; the time of the straightforward implementation (absolute angles, numpy,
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


if __name__ == "__main__":
    sys.exit(main())
