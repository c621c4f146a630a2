"""Benchmark of ``mocapwhip report`` on synthetic results folders of N strikes.

Command (from the repository root)::

    python benchmarks/bench_report.py [--strikes 6,50,200] [--repeats 3]

Each folder is the report tests' synthetic one (``tests/reports/reports_synthetic.py``: a
strike with its fit, simulation, FR3 trajectory with torques and an executed record, a
preparing-and-striking trial without robot export, a hit map with ``J_effort_dynamic`` and a
split capture) with its strikes copied under new names until it holds N trials; every strike
is a full strike page (coverage, fits, tip, limit use over time). Prints per N the median
build time of HTML and PDF together over ``--repeats`` builds, the time per strike, the HTML
and PDF sizes and the page count; the baseline is the first N (6 by default), built in the
same run: ``per strike / baseline`` near 1 means the build grows linearly with the session.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests" / "reports"))

from _timing import median_time  # noqa: E402
from reports_synthetic import build_results  # noqa: E402

from mocapwhip._io import read_json, write_json  # noqa: E402
from mocapwhip.reports import build_report  # noqa: E402

#: Files of one trial in a results folder (the executed record only for strike01).
_PARTS = (("ingest", ".parquet"), ("ingest", ".json"), ("fits", ".json"), ("sims", ".csv"),
          ("robot", ".csv"), ("robot", ".json"), ("robot", ".executed.parquet"),
          ("robot", ".executed.json"))


def make_folder(root: Path, n: int) -> Path:
    """A synthetic results folder of ``n`` trials (``n >= 2``): the tests' two, then copies."""
    build_results(root, np.random.default_rng(20261221))
    sources = ["strike01", "prep01"]
    session = dict(read_json(root / "session.json"))
    for k in range(3, n + 1):
        src = sources[k % 2]
        name = f"{'strike' if src == 'strike01' else 'prep'}{k:03d}"
        for sub, ext in _PARTS:
            f = root / sub / f"{src}{ext}"
            if f.exists():
                shutil.copy(f, root / sub / f"{name}{ext}")
        if src == "prep01":
            session["trials"] = [*session["trials"], {"trial": name, "target": [0.35, -0.1]}]
    write_json(root / "session.json", session)
    return root


def pdf_pages(path: Path) -> int:
    return len(re.findall(rb"/Type\s*/Page\b", path.read_bytes()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strikes", default="6,50,200",
                        help="comma-separated numbers of strikes; the first is the baseline")
    parser.add_argument("--repeats", type=int, default=3, help="builds per size (median)")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.strikes.split(",") if s]
    print(f"{'strikes':>7} {'build (s)':>10} {'per strike (s)':>15} {'/ baseline':>10} "
          f"{'HTML (MB)':>10} {'PDF (MB)':>9} {'pages':>6}")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            root = make_folder(Path(tmp) / f"r{n}", max(2, n))
            wall, out = median_time(lambda root=root: build_report(root), args.repeats)
            per = wall / n
            base = per if base is None else base
            assert out.html is not None and out.pdf is not None
            print(f"{n:>7} {wall:>10.2f} {per:>15.3f} {per / base:>10.2f} "
                  f"{out.html.stat().st_size / 1e6:>10.2f} {out.pdf.stat().st_size / 1e6:>9.2f} "
                  f"{pdf_pages(out.pdf):>6}", flush=True)
            shutil.rmtree(root)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
