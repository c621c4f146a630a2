"""Benchmark of ``mocapwhip analyze`` on one long capture holding many strikes (no hit map).

Command (from the repository root)::

    python benchmarks/bench_session.py [--strikes 200] [--rest-s REST]

The capture is synthetic (:func:`mocapwhip.synth.make_capture`): the strikes of the bundled
sample's three-strike capture ``trial07`` (``default_session_spec().captures``), repeated in
order (strike, prepare-and-strike, prepare-and-strike, strike, ...), each starting where the
last one ended, with ``--rest-s`` of rest before each one. By default the rest is chosen so that
every strike takes 6 s of capture (200 strikes: a 20-minute capture). The strikes are cycled
unchanged except where the cycle wraps: the last strike of a cycle (``trial07-3``) ends where
the next cycle's first strike (``trial07-1``) starts, since a capture's strikes are one
continuous handle path. The capture is written as one QTM TSV in a temporary folder and analysed
with ``hitmap="none"`` (ingest + split, fit, identify, simulate, retarget, report).

Prints the wall time of every stage, in total and per strike (per trial ``analyze`` made), the
report's sizes (HTML and PDF bytes, PDF pages), and how the splitter did (trials made against
the strikes written; strikes merged or missed). The baseline, measured in the same run, is the
bundled sample session analysed the same way, per trial; the ratio per strike is long capture /
bundled sample. Progress goes to stderr when it is a terminal.

The first run with an empty cache (``MOCAPWHIP_CACHE_DIR``) also compiles what is cached on
disk, and the baseline, run first, pays for it (its ingest took 7.8 s instead of 1.7 s); run
once to fill the cache before reading the ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mocapwhip.analysis import STAGES, analyze, default_session_dir
from mocapwhip.synth.session import CaptureSpec, TrialSpec, default_session_spec, make_capture
from mocapwhip.synth.writers import write_qtm_tsv

#: Capture time per strike (s) when ``--rest-s`` is not given: 200 strikes in 20 minutes.
SECONDS_PER_STRIKE = 6.0


def _start_names(strategy: str) -> tuple[str, str]:
    return ("x_i", "z_i") if strategy == "strike" else ("x1_i", "z1_i")


def _end_names(strategy: str) -> tuple[str, str]:
    return ("x_f", "z_f") if strategy == "strike" else ("x2_f", "z2_f")


def long_capture_spec(n_strikes: int, rest_s: float | None, name: str = "long"
                      ) -> CaptureSpec:
    """``n_strikes`` of the sample capture's strikes in turn, ``rest_s`` (s) of rest before each."""
    base = default_session_spec().captures[0].strikes
    if rest_s is None:
        moving = float(np.mean([sp.path().duration_s for sp in base]))
        rest_s = max(0.5, SECONDS_PER_STRIKE - moving)
    specs: list[TrialSpec] = []
    for k in range(n_strikes):
        sp = base[k % len(base)]
        params = dict(sp.params)
        if k + 1 < n_strikes:                       # end where the next strike starts
            nxt = base[(k + 1) % len(base)]
            sx, sz = _start_names(nxt.strategy)
            ex, ez = _end_names(sp.strategy)
            params[ex], params[ez] = nxt.params[sx], nxt.params[sz]
        specs.append(dataclasses.replace(
            sp, name=f"{name}-{k + 1}", params=params, target_group="L",
            hold_before_s=sp.hold_before_s if k == 0 else rest_s,
            hold_after_s=1.0 if k + 1 == n_strikes else sp.hold_after_s))
    return CaptureSpec(name, tuple(specs))


def pdf_pages(path: Path) -> tuple[int, str]:
    """Pages of a PDF and how they were counted."""
    try:
        from pypdf import PdfReader
    except ImportError:
        data = path.read_bytes()
        return len(re.findall(rb"/Type\s*/Page(?![A-Za-z])", data)), "'/Type /Page' objects"
    return len(PdfReader(str(path)).pages), "pypdf"


def _sizes(summary) -> dict[str, object]:
    html = summary.report_html
    pdf = summary.report_pdf
    out: dict[str, object] = {
        "html": html.stat().st_size if html is not None and html.exists() else None,
        "pdf": pdf.stat().st_size if pdf is not None and pdf.exists() else None,
        "pages": None, "pages_how": ""}
    if out["pdf"] is not None:
        out["pages"], out["pages_how"] = pdf_pages(pdf)
    return out


def _split_check(spec: CaptureSpec, summary) -> tuple[int, list[int], list[int]]:
    """Windows found, strikes (1-based) no window covers, windows covering several strikes."""
    onsets = [(p.t0, p.t_end) for p in spec.paths()]
    windows = [w for c in summary.captures for w in c.windows_s]
    missed = [k + 1 for k, (a, b) in enumerate(onsets)
              if not any(w0 <= 0.5 * (a + b) <= w1 for w0, w1 in windows)]
    merged = [j + 1 for j, (w0, w1) in enumerate(windows)
              if sum(w0 <= 0.5 * (a + b) <= w1 for a, b in onsets) > 1]
    return len(windows), missed, merged


def _fmt_bytes(n: object) -> str:
    return "-" if n is None else f"{int(n) / 1e6:.2f} MB ({int(n)} B)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strikes", type=int, default=200, help="strikes in the capture (200)")
    parser.add_argument("--rest-s", type=float, default=None,
                        help=f"rest before each strike, s (default: {SECONDS_PER_STRIKE:.0f} s "
                             "of capture per strike)")
    args = parser.parse_args(argv)
    if args.strikes < 1:
        parser.error("--strikes must be at least 1")
    tty = sys.stderr.isatty()
    log = (lambda m: print(m, file=sys.stderr, flush=True)) if tty else None

    def say(msg: str) -> None:
        if tty:
            print(msg, file=sys.stderr, flush=True)

    session = default_session_spec()
    spec = long_capture_spec(args.strikes, args.rest_s)
    rest = spec.strikes[1].hold_before_s if args.strikes > 1 else 0.0
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "session"
        src.mkdir()
        say(f"simulating {args.strikes} strikes ({spec.duration_s:.0f} s of capture) ...")
        t0 = time.perf_counter()
        cap = make_capture(spec, session, rng=np.random.default_rng((session.seed, 1)))
        tsv = write_qtm_tsv(src / f"{spec.name}.tsv", cap.markers, cap.positions_m,
                            frequency_hz=session.frequency_hz, missing=spec.missing)
        t_make = time.perf_counter() - t0
        tsv_bytes = tsv.stat().st_size

        say("baseline: the bundled sample session ...")
        t0 = time.perf_counter()
        base = analyze(default_session_dir(), Path(tmp) / "sample", hitmap="none", log=log)
        base_total = time.perf_counter() - t0
        base_sizes = _sizes(base)

        say("the long capture ...")
        t0 = time.perf_counter()
        run = analyze(src, Path(tmp) / "long", hitmap="none", log=log)
        total = time.perf_counter() - t0
        sizes = _sizes(run)
        n_windows, missed, merged = _split_check(spec, run)

    n = len(run.trials)
    nb = len(base.trials)
    print(f"mocapwhip analyze (hitmap none) on one capture of {args.strikes} strikes: "
          f"{spec.duration_s:.0f} s at {session.frequency_hz:.0f} Hz, rest {rest:.2f} s, "
          f"{len(cap.markers)} markers, TSV {_fmt_bytes(tsv_bytes)}; "
          f"made in {t_make:.1f} s (not timed below)")
    print(f"  split: {n} trials made from {args.strikes} strikes ({n_windows} windows; "
          f"missed {missed or 'none'}; windows holding several strikes {merged or 'none'})")
    print(f"  baseline: bundled sample {default_session_dir()}, {nb} trials")
    failed = [(s.name, s.message) for s in (*run.stages, *base.stages) if s.status == "failed"]
    by_stage = {s.name: s for s in run.stages}
    by_base = {s.name: s for s in base.stages}
    print(f"  {'stage':<9} {'long s':>9} {'per strike':>11} {'sample s':>9} {'per trial':>10} "
          f"{'ratio/strike':>13}")
    for name in STAGES:
        a, b = by_stage.get(name), by_base.get(name)
        if a is None or b is None:
            continue
        pa, pb = a.wall_s / max(n, 1), b.wall_s / max(nb, 1)
        ratio = f"{pa / pb:.2f}x" if pb > 1e-3 else "-"
        print(f"  {name:<9} {a.wall_s:9.2f} {pa:11.3f} {b.wall_s:9.2f} {pb:10.3f} {ratio:>13}")
    pa, pb = total / max(n, 1), base_total / max(nb, 1)
    print(f"  {'total':<9} {total:9.2f} {pa:11.3f} {base_total:9.2f} {pb:10.3f} "
          f"{pa / pb:12.2f}x")
    print(f"  per strike written ({args.strikes}): {total / args.strikes:.3f} s")
    for label, sz in (("long", sizes), ("sample", base_sizes)):
        print(f"  report ({label}): HTML {_fmt_bytes(sz['html'])}, PDF {_fmt_bytes(sz['pdf'])}, "
              f"{sz['pages']} PDF pages (counted by {sz['pages_how'] or '-'})")
    if sizes["html"] is not None and n:
        print(f"  report per strike: HTML {int(sizes['html']) / n / 1e3:.1f} kB, PDF "
              f"{int(sizes['pdf'] or 0) / n / 1e3:.1f} kB, "
              f"{(sizes['pages'] or 0) / n:.2f} pages")
    w = run.whip
    if w.get("source") == "identified":
        print(f"  identified (long) k = {w['stiffness']:.5g} N m/rad, "
              f"b = {w['damping']:.5g} N m s/rad (truth {session.stiffness}, {session.damping})")
    else:
        print(f"  whip (long): {w.get('source', '?')}")
    for name, msg in failed:
        print(f"  FAILED stage {name}: {msg}")
    problems = [(t.name, p) for t in run.trials for p in t.problems]
    if problems:
        print(f"  trial problems (long): {len(problems)}, e.g. {problems[0][0]}: {problems[0][1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
