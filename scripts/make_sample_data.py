"""Regenerate the bundled synthetic sample session in ``sample_data/``.

Usage (from the repository root)::

    python scripts/make_sample_data.py [--out sample_data]

The session is deterministic (seeded): the same code gives the same files. See
``sample_data/README.md`` and :mod:`mocapwhip.synth` for what is generated.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mocapwhip.synth import generate_sample_session

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "sample_data",
                        help="output folder (default: the repository's sample_data/)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    written = generate_sample_session(
        args.out, progress=lambda name: print(f"[{time.perf_counter() - t0:6.1f} s] {name}",
                                              file=sys.stderr))
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
