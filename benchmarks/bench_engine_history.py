"""Benchmark: the whip engine of this checkout against the engine of another checkout.

Command::

    python benchmarks/bench_engine_history.py --other PATH [--pairs 5] [--repeats 40]

``PATH`` is another checkout of the project (e.g. ``git worktree add /tmp/old <commit>``).
Each tree runs in its own process (``PYTHONPATH`` set to it, its own compiled-code cache
folder), the two alternated ``--pairs`` times; each process times warm ``simulate`` and
``simulate_tip`` of the 20-link whip (k = 0.02 N m/rad, b = 0.005 N m s/rad) on the
benchmark's 2 s preparing-and-striking minimum-jerk path at 1 kHz outputs, with its own
defaults (CPU medians of ``--repeats``). Printed: each process's medians, and per pair and
overall (medians of the pairs) how many times faster this checkout is.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, statistics, sys, time
import numpy as np
from mocapwhip.minjerk import prepare_strike_path
from mocapwhip.whip import WhipParams, simulate, simulate_tip
params = WhipParams(n_links=20, stiffness=0.02, damping=0.005)
path = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.15, t1_f=1.0, x2_f=0.2,
                           z2_f=0.05, t2_f=1.0, overlap=25.0)
t_out = np.linspace(0.0, 2.0, 2001)
out = {}
for name, fn in (("simulate", simulate), ("simulate_tip", simulate_tip)):
    fn(params, path, t_out)
    cpu = []
    for _ in range(int(sys.argv[1])):
        c0 = time.process_time()
        fn(params, path, t_out)
        cpu.append(time.process_time() - c0)
    out[name] = statistics.median(cpu)
print(json.dumps(out))
"""


def _run(tree: Path, cache: str, repeats: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), MOCAPWHIP_CACHE_DIR=cache)
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(repeats)], env=env, cwd=tree,
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", type=Path, required=True, help="the other checkout")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=40)
    args = parser.parse_args(argv)
    here = Path(__file__).resolve().parents[1]
    other = args.other.resolve()
    if not (other / "mocapwhip" / "whip").is_dir():
        print(f"error: {other}: not a checkout of the project", file=sys.stderr)
        return 2
    caches = {tree: tempfile.mkdtemp(prefix="mocapwhip-history-") for tree in (here, other)}
    for tree in (here, other):  # build both engines before timing
        _run(tree, caches[tree], 1)
    ratios: dict[str, list[float]] = {"simulate": [], "simulate_tip": []}
    print(f"this checkout: {here}\nother: {other}")
    for pair in range(args.pairs):
        got = {tree: _run(tree, caches[tree], args.repeats) for tree in (other, here)}
        line = []
        for name in ratios:
            ratio = got[other][name] / got[here][name]
            ratios[name].append(ratio)
            line.append(f"{name} {got[other][name] * 1e3:.2f} -> {got[here][name] * 1e3:.2f} "
                        f"ms ({ratio:.2f}x)")
        print(f"pair {pair + 1}: " + "; ".join(line), flush=True)
    print("median of the pairs: " + "; ".join(
        f"{name} {statistics.median(v):.2f}x faster (pairs {min(v):.2f}-{max(v):.2f}x)"
        for name, v in ratios.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
