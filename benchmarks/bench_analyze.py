"""Benchmark of ``mocapwhip analyze`` on the bundled sample session (no hit map).

Command (from the repository root)::

    python benchmarks/bench_analyze.py [--trials trial01,trial02] [--repeat 1]

Prints, per stage, the median wall time over ``--repeat`` fresh runs, the total against the
5-minute budget of the sample session, and, as the baseline measured in the same run, a resumed
run over the same results (every stage reused): the ratio fresh / resumed says how much of the
time is real work rather than reading, hashing and bookkeeping.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from mocapwhip.analysis import STAGES, analyze, default_session_dir

BUDGET_S = 300.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", default="", help="comma-separated trial names (default all)")
    parser.add_argument("--repeat", type=int, default=1, help="fresh runs (default 1)")
    args = parser.parse_args(argv)
    trials = tuple(t for t in args.trials.split(",") if t)
    src = default_session_dir()
    stage_times: dict[str, list[float]] = {s: [] for s in STAGES}
    totals, resumed = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            out = Path(tmp) / f"run{r}"
            t0 = time.perf_counter()
            s = analyze(src, out, trials=trials, log=None)
            totals.append(time.perf_counter() - t0)
            for st in s.stages:
                stage_times[st.name].append(st.wall_s)
            t0 = time.perf_counter()
            analyze(src, out, trials=trials, resume=True, log=None)
            resumed.append(time.perf_counter() - t0)
        n = len(s.trials)
    print(f"mocapwhip analyze, {n} trials of {src}, {args.repeat} fresh run(s)")
    for name in STAGES:
        print(f"  {name:<9} median {statistics.median(stage_times[name]):8.2f} s")
    total = statistics.median(totals)
    base = statistics.median(resumed)
    print(f"  total     median {total:8.2f} s  (budget {BUDGET_S:.0f} s on 2 cores: "
          f"{'within' if total <= BUDGET_S else 'OVER'})")
    print(f"  resumed   median {base:8.2f} s  (baseline: every stage reused)")
    print(f"  ratio fresh / resumed: {total / base:.1f}x")
    w = s.whip
    if w.get("source") == "identified":
        print(f"  identified k = {w['stiffness']:.5g} N m/rad, b = {w['damping']:.5g} N m s/rad; "
              f"strategies: {', '.join(f'{t.name}={t.strategy}' for t in s.trials)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
