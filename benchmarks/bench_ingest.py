"""Benchmark: ingest + smoothing of a 10-minute session against a per-series filterpy loop.

Run from the repository root::

    python benchmarks/bench_ingest.py [--frames 60000] [--markers 23] [--repeat 3]
                                      [--baseline-series 3]

A synthetic QTM TSV export (100 Hz, ``--markers`` markers, 5 % of frames missing in gaps of
1-10 frames) is written to a temporary folder. Timed:

* ``ingest_file`` (parse + noise estimation + Kalman/RTS smoothing of every marker + roles +
  plane + gap statistics + metadata), median of ``--repeat`` runs after one small warm-up call
  of the smoother (the process's one-time numba import and kernel load, printed on its own);
* ``kalman_rts`` alone (the compiled smoother, same data and noise levels), median;
* ``read_qtm_tsv`` alone (parsing), median;
* ``find_strikes`` on the recorded handle path (the session's paths are sums of sinusoids, so
  the count it prints is not meaningful; the time is), median;
* the first call in a fresh process (``python -c``: import, then ``estimate_noise`` +
  ``kalman_rts`` on a small array), once with an empty numba cache folder (``NUMBA_CACHE_DIR``
  set to a new temporary folder: the kernels are compiled) and once more with that folder (the
  compiled kernels are loaded). Skipped with ``--no-cold``;
* the baseline: a straightforward loop over every coordinate series and segment with filterpy's
  ``KalmanFilter.batch_filter`` + ``rts_smoother`` on the same settings. It is slow, so it is
  run on ``--baseline-series`` series and extrapolated linearly to all ``3 * markers`` series
  (its cost is linear in the number of series).

Ratios printed: smoothing (baseline / ``kalman_rts``) and whole ingest ((parse + baseline) /
``ingest_file``; the baseline gets no noise estimation, which favours it). The baseline's outputs
are compared with the ingest's (max abs difference in position, m).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "ingest"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _timing import median_time  # noqa: E402
from ingest_synth import smooth_paths, tsv_text  # noqa: E402

from mocapwhip.ingest import smoothing as sm  # noqa: E402
from mocapwhip.ingest.pipeline import ingest_file  # noqa: E402
from mocapwhip.ingest.qtm_tsv import read_qtm_tsv  # noqa: E402
from mocapwhip.ingest.strikes import find_strikes  # noqa: E402

FREQ = 100.0

_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from mocapwhip.ingest import smoothing as sm
t1 = time.perf_counter()
z = np.random.default_rng(0).normal(0.0, 1e-3, (300, 2, 3))
r, j = sm.estimate_noise(z, 0.01)
sm.kalman_rts(z, 0.01, measurement_std=r, jerk_std=j, max_gap_frames=20)
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def first_call(cache_dir: str) -> tuple[float, float]:
    """(import s, first estimate_noise + kalman_rts s) in a fresh process with that cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def make_session(n: int, m: int, rng: np.random.Generator) -> np.ndarray:
    """(n, m, 3) mm with 1 mm noise and 5 % of frames missing per marker (gaps of 1-10)."""
    d = (smooth_paths(n, m, FREQ, rng) + rng.normal(0, 0.001, (n, m, 3))) * 1000.0
    for j in range(m):
        target = int(0.05 * n)
        miss = np.zeros(n, bool)
        while miss.sum() < target:
            a = int(rng.integers(1, n - 12))
            miss[a:a + int(rng.integers(1, 11))] = True
        d[miss, j] = np.nan
    return d


def filterpy_series(z: np.ndarray, r: float, j: float, dt: float, max_gap: int) -> np.ndarray:
    """Smoothed positions of one series (n,) with filterpy, segment by segment."""
    from filterpy.kalman import KalmanFilter

    F, H, Q1 = sm.motion_model(dt)
    out = np.full(z.shape[0], np.nan)
    for a, b in sm.segments(np.isfinite(z), max_gap):
        kf = KalmanFilter(dim_x=3, dim_z=1)
        kf.F, kf.H, kf.Q = F, H, Q1 * (j * dt) ** 2
        kf.R = np.array([[r * r]])
        kf.x = np.array([[z[a]], [0.0], [0.0]])
        kf.P = np.diag([r * r, sm.PRIOR_VELOCITY_STD ** 2, sm.PRIOR_ACCELERATION_STD ** 2])
        mu, cov, _, _ = kf.batch_filter([None if not np.isfinite(v) else v for v in z[a:b]])
        xs, _, _, _ = kf.rts_smoother(mu, cov)
        out[a:b] = xs[:, 0, 0]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60_000)
    ap.add_argument("--markers", type=int, default=23)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline-series", type=int, default=3)
    ap.add_argument("--no-cold", action="store_true", help="skip the fresh-process first calls")
    args = ap.parse_args()
    rng = np.random.default_rng(2)
    n, m = args.frames, args.markers
    d = make_session(n, m, rng)
    names = [f"W{k:02d}" for k in range(1, m - 2)] + ["handle", "wrist", "target"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "session.tsv"
        path.write_text(tsv_text(names[:m], d, missing="nan"))
        print(f"session: {n} frames x {m} markers at {FREQ:g} Hz, "
              f"{np.isnan(d[:, :, 0]).mean() * 100:.1f} % missing, "
              f"{path.stat().st_size / 1e6:.1f} MB TSV")
        # One-time cost of the process (import of numba, loading or compiling the kernels),
        # reported on its own so the medians are the steady state.
        t0 = time.perf_counter()
        zs = np.random.default_rng(0).normal(0.0, 1e-3, (300, 2, 3))
        sm.kalman_rts(zs, 0.01, measurement_std=1e-3, jerk_std=10.0, max_gap_frames=20)
        sm.estimate_noise(zs, 0.01)
        print(f"numba import + kernel load (or compile) in this process: "
              f"{time.perf_counter() - t0:.2f} s")
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            trial = ingest_file(path)
            times.append(time.perf_counter() - t0)
        t_ours = statistics.median(times)
        print(f"ingest_file (parse + smooth + plane): median {t_ours:.3f} s over "
              f"{args.repeat} runs ({', '.join(f'{t:.3f}' for t in times)})")
        per = trial.metadata["smoothing"]["per_marker"]
        mgf = trial.metadata["smoothing"]["max_gap_frames"]
        r = np.array([per[mk]["measurement_std_m"] for mk in trial.markers])
        jj = np.array([per[mk]["jerk_std_m_s3"] for mk in trial.markers])

        t_smooth, _ = median_time(lambda: sm.kalman_rts(np.asarray(trial.raw), 1.0 / FREQ,
                                                        measurement_std=r, jerk_std=jj,
                                                        max_gap_frames=mgf), args.repeat)
        t_parse, _ = median_time(lambda: read_qtm_tsv(path), args.repeat)
        print(f"kalman_rts alone: median {t_smooth:.3f} s; read_qtm_tsv alone: median "
              f"{t_parse:.3f} s")
        handle = np.asarray(trial.raw[:, trial.marker_index("handle")])
        t_strikes, found = median_time(lambda: find_strikes(trial.time, handle), args.repeat)
        print(f"find_strikes on the raw handle path: median {t_strikes * 1000:.1f} ms "
              f"({len(found)} movement(s) between rests)")
        k = args.baseline_series
        picks = [(jj % m, jj % 3) for jj in range(0, 3 * m, max(1, 3 * m // k))][:k]
        t0 = time.perf_counter()
        diffs = []
        for jm, c in picks:
            mk = trial.markers[jm]
            ref = filterpy_series(trial.raw[:, jm, c], per[mk]["measurement_std_m"],
                                  per[mk]["jerk_std_m_s3"], 1.0 / FREQ, mgf)
            ours = trial.positions[:, jm, c]
            assert np.array_equal(np.isnan(ref), np.isnan(ours))
            diffs.append(float(np.nanmax(np.abs(ref - ours))))
        t_base_k = time.perf_counter() - t0
        t_base = t_base_k * (3 * m) / k
        print(f"filterpy per-series loop: {t_base_k:.2f} s for {k} series -> "
              f"{t_base:.1f} s extrapolated to {3 * m} series")
        print(f"speed-up, smoothing (baseline / kalman_rts): {t_base / t_smooth:.0f}x")
        print(f"speed-up, whole ingest ((parse + baseline) / ingest_file): "
              f"{(t_parse + t_base) / t_ours:.0f}x")
        print(f"max |position difference| vs filterpy: {max(diffs):.2e} m")
        if not args.no_cold:
            cache = Path(tmp) / "numba-cache"
            (i0, c0), (i1, c1) = first_call(str(cache)), first_call(str(cache))
            print(f"first call in a fresh process (import; estimate_noise + kalman_rts on "
                  f"300 frames): no numba cache {i0:.2f} s + {c0:.2f} s (compiling), "
                  f"cached {i1:.2f} s + {c1:.2f} s")


if __name__ == "__main__":
    main()
