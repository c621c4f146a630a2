"""Benchmark: the Python work ``mocapwhip play`` does per 1 kHz control cycle (budget: 1 ms).

Run::

    python benchmarks/bench_play.py [--seconds 20] [--repeats 5]

:func:`mocapwhip.robot.play.stream_joint_positions` runs a trajectory of ``--seconds`` at 1 kHz
against a stand-in control handle that answers at once (no robot, no network), so every
microsecond measured is play's own: reading the state's ``q``, ``q_d``, ``dq`` and ``tau_J``
into the record, choosing the sample at the robot's time, building the command and handing it
over. The state's fields are fresh 7-element lists on every access, as pylibfranka's are; the
command is a real ``pylibfranka.JointPositions`` when pylibfranka is installed.

Printed: the per-cycle time (the interval between consecutive commands) as the median over the
repeats of each run's median, 99th percentile and maximum, and the same for a baseline in the
same run: the bare loop (read the state, hand over a ready-made command; nothing recorded).
The difference is play's overhead. Timings depend on the machine's load; the margin against
the 1 ms cycle is what matters.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mocapwhip.robot import fr3  # noqa: E402
from mocapwhip.robot.play import stream_joint_positions  # noqa: E402


class _Period:
    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def to_sec(self) -> float:
        return self.seconds


class _State:
    """Like pylibfranka's RobotState: each field access builds a new list."""

    def __init__(self) -> None:
        self._q = list(fr3.HOME_Q)

    @property
    def q(self) -> list[float]:
        return list(self._q)

    q_d = dq = tau_J = q


class _Control:
    def __init__(self, n: int) -> None:
        self.state, self.first, self.period = _State(), _Period(0.0), _Period(0.001)
        self.stamps = np.zeros(n)
        self.i = 0

    def readOnce(self):  # noqa: N802  (libfranka: the first period of a motion is 0)
        return self.state, (self.period if self.i else self.first)

    def writeOnce(self, command) -> None:  # noqa: N802
        self.stamps[self.i] = time.perf_counter()
        self.i += 1


def _command_builder():
    try:
        import pylibfranka as pf
    except ImportError:
        return (lambda q, finished: (q, finished)), "a tuple (pylibfranka not installed)"

    def build(q, finished):
        cmd = pf.JointPositions(q)
        if finished:
            cmd.motion_finished = True
        return cmd

    return build, f"pylibfranka {pf.__version__} JointPositions"


def _stats_us(stamps: np.ndarray) -> tuple[float, float, float]:
    dt = np.diff(stamps) * 1e6
    return float(np.median(dt)), float(np.percentile(dt, 99)), float(dt.max())


def _bare_loop(control: _Control, n: int, command) -> None:
    for _ in range(n):
        control.readOnce()
        control.writeOnce(command)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    n = int(args.seconds * 1000) + 1
    rng = np.random.default_rng(1)
    commands = fr3.HOME_Q + np.cumsum(rng.normal(0.0, 1e-5, (n, 7)), axis=0)
    build, what = _command_builder()
    play_runs, bare_runs = [], []
    for _ in range(max(1, args.repeats)):
        ctl = _Control(n)
        log = stream_joint_positions(ctl, commands, joint_positions=build)
        assert log.finished and log.n_cycles == n and ctl.i == n
        play_runs.append(_stats_us(ctl.stamps))
        bare = _Control(n)
        _bare_loop(bare, n, build(list(commands[0]), False))
        bare_runs.append(_stats_us(bare.stamps))

    def med(runs: list[tuple[float, float, float]], k: int) -> float:
        return statistics.median(r[k] for r in runs)

    print(f"{n} cycles ({args.seconds:g} s at 1 kHz), {args.repeats} repeats; command: {what}")
    print(f"{'per cycle (us)':<34}{'median':>9}{'p99':>9}{'max':>9}")
    for name, runs in (("play (stream_joint_positions)", play_runs),
                       ("baseline: bare read/write loop", bare_runs)):
        print(f"{name:<34}{med(runs, 0):9.2f}{med(runs, 1):9.2f}{med(runs, 2):9.1f}")
    overhead = med(play_runs, 0) - med(bare_runs, 0)
    print(f"play's overhead per cycle: {overhead:.2f} us median "
          f"({100 * med(play_runs, 1) / 1000:.1f} % of the 1 ms cycle at p99)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
