"""Benchmark: fitting one 3 s handle trial (both strategies, multi-start, BIC choice).

Run::

    python benchmarks/bench_fit.py [--repeats 15]

Prints the median wall time of :func:`mocapwhip.fitting.minjerk_fit.fit_path` on a 3 s, 100 Hz
preparing-and-striking trial with 1 mm noise (target: <= 0.5 s), and, as the baseline measured in
the same run, the median of fitting both models from a single start each (the true parameters)
with :func:`~mocapwhip.fitting.minjerk_fit.fit_model`. Their ratio is the cost of movement
detection, noise estimation and the data-driven multi-start.
"""

from __future__ import annotations

import argparse

import numpy as np

from mocapwhip.fitting.minjerk_fit import fit_model, fit_path
from mocapwhip.minjerk import prepare_strike_path


from _timing import median_time  # noqa: E402  (benchmarks/ is on sys.path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    rng = np.random.default_rng(4)
    truth = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.15, z1_f=0.05, t1_f=0.9,
                                x2_f=0.3, z2_f=0.1, t2_f=0.7, overlap=30.0, t0=0.8)
    t = np.arange(0.0, 3.0, 0.01)
    y = truth.position(t) + rng.normal(0.0, 0.001, (t.size, 2))

    fit = fit_path(t, y)
    w = fit.movement.window_s
    starts = {"strike": [np.r_[fit.strike.t0, fit.strike.path.as_vector()]],
              "prepare_strike": [np.r_[truth.t0, truth.as_vector()]]}

    def baseline() -> None:
        for s in ("strike", "prepare_strike"):
            fit_model(s, t, y, starts=starts[s], noise_m=0.001, window_s=w)

    base, _ = median_time(baseline, args.repeats)
    full, _ = median_time(lambda: fit_path(t, y), args.repeats)
    print(f"trial: 3.0 s at 100 Hz, {t.size} samples; chosen {fit.model}, "
          f"delta BIC {fit.delta_bic:.0f}, starts {fit.strike.n_starts} + {fit.prepare_strike.n_starts}")
    print(f"baseline (both models, one start each): median {base * 1e3:.1f} ms")
    print(f"fit_path (detection, noise, multi-start): median {full * 1e3:.1f} ms "
          f"(target <= 500 ms), ratio {full / base:.1f}x baseline")


if __name__ == "__main__":
    main()
