"""Synthetic whip-cracking sessions with known ground truth.

A session is a few trials of one person hitting targets with the 20-link whip, recorded at
100 Hz. Each trial:

1. holds still (the whip hangs at rest), then moves the handle along a minimum-jerk path of one
   of the two strategies (:mod:`mocapwhip.minjerk`), then holds still again;
2. drives the whip with that path through :func:`mocapwhip.whip.simulate` (output at 1 kHz, so
   the minimum tip-to-target distance of the truth is taken on a dense path);
3. places the arm (shoulder, elbow, wrist from a two-link arm, :mod:`mocapwhip.synth.arm`), the
   handle, the whip link markers (link ``j``'s marker at its far end; the last one is the tip)
   and a static ``target`` marker in a lab frame that is *not* the whip's plane frame (the plane
   is turned about the vertical by ``yaw_deg`` and shifted by ``origin_m``);
4. adds isotropic Gaussian marker noise (``noise_mm``, 1.0 mm by default) and occlusions: fast
   links near the tip drop out in short runs (more often the faster they move), the other
   markers rarely.

Targets: trials are grouped by target. The group's first striking-only trial (its *anchor*;
the first trial when the group has none) defines the
target as the point of its simulated tip path that is farthest ahead (largest x), nudged by a few
millimetres; every other trial of the group has its strike end point tuned by a small
Nelder-Mead search so that its tip comes close to that target. The truth file records, per trial,
the true minimum distance and when it occurs.

Plane coordinates: x horizontal towards the targets, z up, origin at the nominal handle rest
position (``LabFrame.origin_m`` in the lab). All lengths are m, times s, overlap %.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._io import write_json
from ..minjerk import MinJerkPath, PathDerivatives, path_from_params
from ..criteria import closest_approach
from ..whip.params import WhipParams
from ..whip.simulate import simulate
from .arm import ArmGeometry, arm_points
from .writers import write_c3d, write_qtm_tsv

__all__ = [
    "LabFrame", "TrialSpec", "SessionSpec", "SyntheticTrial", "default_session_spec",
    "make_trial", "make_session", "write_session", "generate_sample_session",
    "link_marker_names", "CaptureSpec", "StrikeSequence", "SyntheticCapture",
    "make_capture", "make_captures",
]

#: Whip parameters of the sample session (20-link defaults for lengths and masses).
DEFAULT_STIFFNESS = 0.05   # N m / rad
DEFAULT_DAMPING = 0.005    # N m s / rad


@dataclass(frozen=True)
class LabFrame:
    """Where the whip's plane sits in the lab (z up, m).

    ``x_axis = (cos yaw, sin yaw, 0)``, ``z_axis = (0, 0, 1)``; a plane point ``(x, z)`` with a
    sideways offset ``s`` along the plane normal ``x_axis x z_axis`` is at
    ``origin + x x_axis + z z_axis + s normal``.
    """

    origin_m: tuple[float, float, float] = (1.12, 0.64, 1.34)
    yaw_deg: float = 27.0

    @property
    def x_axis(self) -> NDArray[np.float64]:
        a = np.deg2rad(self.yaw_deg)
        return np.array([np.cos(a), np.sin(a), 0.0])

    @property
    def z_axis(self) -> NDArray[np.float64]:
        return np.array([0.0, 0.0, 1.0])

    @property
    def normal(self) -> NDArray[np.float64]:
        return np.cross(self.x_axis, self.z_axis)

    def to_lab(self, xz: ArrayLike, lateral_m: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Plane points ``(..., 2)`` (m) with sideways offsets (m) -> lab points ``(..., 3)``."""
        xz = np.asarray(xz, dtype=float)
        s = np.asarray(lateral_m, dtype=float)
        return (np.asarray(self.origin_m) + xz[..., :1] * self.x_axis
                + xz[..., 1:2] * self.z_axis + s[..., None] * self.normal)

    def to_dict(self) -> dict[str, Any]:
        return {"origin_m": list(self.origin_m), "yaw_deg": self.yaw_deg,
                "x_axis": self.x_axis.tolist(), "z_axis": self.z_axis.tolist(),
                "normal": self.normal.tolist()}


@dataclass(frozen=True)
class TrialSpec:
    """One trial to generate.

    Attributes
    ----------
    name
        File stem of the export.
    strategy
        ``"strike"`` or ``"prepare_strike"``.
    params
        The strategy's minimum-jerk parameters (plane frame: m, s, overlap %).
    target_group
        Trials with the same group aim at the same target; the group's first trial defines it.
    hold_before_s, hold_after_s
        Still time before the movement and after it ends (s).
    missing
        How missing samples are written in the TSV (``"zero"`` or ``"nan"``).
    c3d
        Also write the trial as ``<name>.c3d``.
    """

    name: str
    strategy: Literal["strike", "prepare_strike"]
    params: Mapping[str, float]
    target_group: str
    hold_before_s: float = 0.6
    hold_after_s: float = 1.0
    missing: Literal["zero", "nan"] = "zero"
    c3d: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType({k: float(v) for k, v in
                                                              self.params.items()}))
        self.path()  # validates the parameters

    def path(self) -> MinJerkPath:
        """The handle's minimum-jerk path, onset at ``hold_before_s``."""
        return path_from_params(self.strategy, dict(self.params), t0=self.hold_before_s)

    @property
    def duration_s(self) -> float:
        return self.hold_before_s + self.path().duration_s + self.hold_after_s


@dataclass(frozen=True)
class StrikeSequence(PathDerivatives):
    """Several minimum-jerk paths one after the other, each starting where the last ended."""

    paths: tuple[MinJerkPath, ...]

    def derivative(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        """The ``order``-th time derivative (0-3) at times ``t`` (s), shape (n, 2); m, s."""
        out = self.paths[0].derivative(t, order)
        for p in self.paths[1:]:
            out = out + p.derivative(t, order) - (p.start_point if order == 0 else 0.0)
        return out


@dataclass(frozen=True)
class CaptureSpec:
    """One capture (one export) holding several strikes separated by rest.

    Attributes
    ----------
    name
        File stem of the export; strike ``k`` (from 1) is the trial ``<name>-<k>``.
    strikes
        The strikes in order. Each one's ``hold_before_s`` is the rest before it (the whip is
        not reset in between: it goes on swinging from the last strike); the last one's
        ``hold_after_s`` ends the capture. Strike ``k + 1`` starts where strike ``k`` ends.
    missing
        How missing samples are written in the TSV.
    """

    name: str
    strikes: tuple[TrialSpec, ...]
    missing: Literal["zero", "nan"] = "zero"

    def __post_init__(self) -> None:
        paths = self.paths()
        for k in range(1, len(paths)):
            if not np.allclose(paths[k].start_point, paths[k - 1].end_point, atol=1e-9):
                raise ValueError(f"capture {self.name!r}: strike {k + 1} starts at "
                                 f"{paths[k].start_point.tolist()}, not where strike {k} ends "
                                 f"({paths[k - 1].end_point.tolist()})")

    def paths(self) -> tuple[MinJerkPath, ...]:
        """The strikes' paths with their onsets in the capture's time (s)."""
        out: list[MinJerkPath] = []
        t = 0.0
        for sp in self.strikes:
            path = path_from_params(sp.strategy, dict(sp.params), t0=t + sp.hold_before_s)
            out.append(path)
            t = path.t_end
        return tuple(out)

    @property
    def duration_s(self) -> float:
        return self.paths()[-1].t_end + self.strikes[-1].hold_after_s

    def strike_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}-{k}" for k in range(1, len(self.strikes) + 1))


@dataclass(frozen=True)
class SessionSpec:
    """Everything that determines a synthetic session (it is deterministic given this)."""

    trials: tuple[TrialSpec, ...]
    stiffness: float = DEFAULT_STIFFNESS
    damping: float = DEFAULT_DAMPING
    frame: LabFrame = field(default_factory=LabFrame)
    arm: ArmGeometry = field(default_factory=ArmGeometry)
    frequency_hz: float = 100.0
    noise_mm: float = 1.0
    seed: int = 20260312
    link_prefix: str = "W"
    tune_targets: bool = True
    tune_evaluations: int = 40
    captures: tuple[CaptureSpec, ...] = ()

    def whip_params(self) -> WhipParams:
        """The session's :class:`~mocapwhip.whip.WhipParams` (20-link defaults, k and b)."""
        return WhipParams(stiffness=self.stiffness, damping=self.damping)


@dataclass(frozen=True)
class SyntheticTrial:
    """A generated trial: marker data as it would be recorded, and its ground truth.

    Attributes
    ----------
    spec
        The trial's specification, with the parameters actually used (after target tuning).
    time
        (n,) s, from 0 at ``frequency_hz``.
    markers
        Marker names in column order.
    positions_m
        (n, m, 3) recorded lab positions (noise added, NaN where occluded), m.
    true_positions_m
        (n, m, 3) noise-free lab positions, m.
    target_xz
        (2,) target in plane coordinates, m.
    min_distance_m, t_min_s
        Closest approach of the simulated tip to the target (on the continuous path,
        :func:`mocapwhip.criteria.closest_approach`) and when (s).
    tip_speed_max_m_s
        Peak tip speed (m/s).
    """

    spec: TrialSpec
    time: NDArray[np.float64]
    markers: tuple[str, ...]
    positions_m: NDArray[np.float64]
    true_positions_m: NDArray[np.float64]
    target_xz: NDArray[np.float64]
    min_distance_m: float
    t_min_s: float
    tip_speed_max_m_s: float

    @property
    def missing_fraction(self) -> dict[str, float]:
        bad = ~np.all(np.isfinite(self.positions_m), axis=2)
        return {mk: float(bad[:, j].mean()) for j, mk in enumerate(self.markers)}

    def truth_dict(self) -> dict[str, Any]:
        path = self.spec.path()
        return {
            "name": self.spec.name, "strategy": self.spec.strategy,
            "params": dict(self.spec.params), "t0_s": path.t0, "t_end_s": path.t_end,
            "target_group": self.spec.target_group,
            "target_xz_m": self.target_xz.tolist(),
            "min_distance_m": self.min_distance_m, "t_min_s": self.t_min_s,
            "hit_1cm": bool(self.min_distance_m < 0.01),
            "tip_speed_max_m_s": self.tip_speed_max_m_s,
            "n_frames": int(self.time.size), "missing_style": self.spec.missing,
            "missing_fraction": self.missing_fraction,
            "files": [f"{self.spec.name}.tsv"] + ([f"{self.spec.name}.c3d"] if self.spec.c3d else []),
        }


@dataclass(frozen=True)
class SyntheticCapture:
    """A generated capture of several strikes, and the ground truth of each.

    Attributes
    ----------
    spec
        The capture's specification.
    time, markers, positions_m, true_positions_m, target_xz
        As in :class:`SyntheticTrial`, for the whole capture.
    min_distance_m, t_min_s
        Per strike: the closest approach of the simulated tip to the target between the
        strike's onset and the next one's (the end of the capture for the last) and when (s).
    """

    spec: CaptureSpec
    time: NDArray[np.float64]
    markers: tuple[str, ...]
    positions_m: NDArray[np.float64]
    true_positions_m: NDArray[np.float64]
    target_xz: NDArray[np.float64]
    min_distance_m: tuple[float, ...]
    t_min_s: tuple[float, ...]

    def truth_dict(self) -> dict[str, Any]:
        strikes = []
        for k, (sp, path) in enumerate(zip(self.spec.strikes, self.spec.paths(), strict=True)):
            strikes.append({
                "name": self.spec.strike_names()[k], "strategy": sp.strategy,
                "params": dict(sp.params), "t0_s": path.t0, "t_end_s": path.t_end,
                "target_xz_m": self.target_xz.tolist(),
                "min_distance_m": self.min_distance_m[k], "t_min_s": self.t_min_s[k],
                "hit_1cm": bool(self.min_distance_m[k] < 0.01)})
        return {"name": self.spec.name, "n_frames": int(self.time.size),
                "missing_style": self.spec.missing, "files": [f"{self.spec.name}.tsv"],
                "target_xz_m": self.target_xz.tolist(), "strikes": strikes}


def link_marker_names(n_links: int, prefix: str = "W") -> list[str]:
    """Whip link marker names ``W01..W20`` (handle to tip)."""
    return [f"{prefix}{j:02d}" for j in range(1, n_links + 1)]


SimulateFn = Callable[..., Any]
#: The engine the bundled sample was made with: 1 ms steps without error control (the steps the
#: engine took before they were chosen by accuracy), so the files regenerate exactly.
_SAMPLE_ENGINE: SimulateFn = functools.partial(simulate, max_step=1e-3, tolerance_m=None)


def _simulate(spec: TrialSpec, whip: Any, simulate: SimulateFn, dense_hz: float = 1000.0
              ) -> Any:
    n = int(round(spec.duration_s * dense_hz)) + 1
    t = np.arange(n) / dense_hz
    return simulate(whip, spec.path(), t)


def _target_of_anchor(sim: Any, spec: TrialSpec, rng: np.random.Generator
                      ) -> NDArray[np.float64]:
    """The anchor trial's target: the tip's farthest-ahead point after onset, nudged 3-8 mm."""
    after = sim.t >= spec.hold_before_s
    tip = np.asarray(sim.tip)[after]
    i = int(np.argmax(tip[:, 0]))
    ang = rng.uniform(0, 2 * np.pi)
    return tip[i] + rng.uniform(0.003, 0.008) * np.array([np.cos(ang), np.sin(ang)])


def _end_names(strategy: str) -> tuple[str, str]:
    return ("x_f", "z_f") if strategy == "strike" else ("x2_f", "z2_f")


def _tune(spec: TrialSpec, whip: Any, target: NDArray[np.float64], simulate: SimulateFn,
          max_evaluations: int) -> TrialSpec:
    """Move the strike's end point (within +-0.2 m of the origin) so the tip nears ``target``."""
    from scipy.optimize import minimize

    nx, nz = _end_names(spec.strategy)
    x0 = np.array([spec.params[nx], spec.params[nz]])

    def with_end(v: NDArray[np.float64]) -> TrialSpec:
        v = np.round(np.clip(v, -0.2, 0.2), 4)     # 0.1 mm: readable truth values
        return replace(spec, params={**spec.params, nx: float(v[0]), nz: float(v[1])})

    def cost(v: NDArray[np.float64]) -> float:
        s = with_end(v)
        sim = _simulate(s, whip, simulate, dense_hz=500.0)
        return closest_approach(sim.t, sim.tip, target).distance_m

    res = minimize(cost, x0, method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-4,
                            "initial_simplex": x0 + np.array([[0, 0], [0.04, 0], [0, 0.04]])})
    best = res.x if res.fun < cost(x0) else x0
    return with_end(best)


def _occlusions(speed: NDArray[np.float64], rng: np.random.Generator, *, fast_from: int,
                frequency_hz: float) -> NDArray[np.bool_]:
    """(n, m) True where a marker is occluded.

    Markers ``j >= fast_from`` (the outer whip links) start a dropout in a frame with probability
    ``0.002 + 0.05 (v / v_max)^2`` (``v`` the marker's speed, ``v_max`` the tip's peak); the run
    lasts 2-12 frames. Every other marker starts one with probability 0.0015 per frame (2-6
    frames). Runs are cut at the trial's ends.
    """
    n, m = speed.shape
    vmax = max(float(np.nanmax(speed)), 1e-9)
    out = np.zeros((n, m), dtype=bool)
    for j in range(m):
        fast = j >= fast_from
        p = (0.002 + 0.05 * (speed[:, j] / vmax) ** 2) if fast else np.full(n, 0.0015)
        starts = np.flatnonzero(rng.random(n) < p)
        for s in starts:
            length = int(rng.integers(2, 13) if fast else rng.integers(2, 7))
            out[s:s + length, j] = True
    return out


def _record(sim: Any, target: NDArray[np.float64], session: SessionSpec,
            rng: np.random.Generator) -> tuple[NDArray[np.float64], list[str],
                                                NDArray[np.float64], NDArray[np.float64]]:
    """Markers of a simulated whip as recorded: ``(t, names, noisy, true)``.

    The 1 kHz simulation is sampled at the session's rate; the arm reaches for the handle; the
    target marker sits still at ``target``; noise and occlusions are drawn from ``rng``.
    """
    step = int(round(1000.0 / session.frequency_hz))
    t = np.asarray(sim.t)[::step]
    points = np.asarray(sim.points)[::step]             # (n, N+1, 2): handle, link ends
    n_links = points.shape[1] - 1
    arm = arm_points(points[:, 0], geometry=session.arm)
    names = ["shoulder", "elbow", "wrist", "handle", "target",
             *link_marker_names(n_links, session.link_prefix)]
    fr = session.frame
    lab = np.empty((t.size, len(names), 3))
    lab[:, 0] = fr.to_lab(arm["shoulder"], np.full(t.size, 0.20))
    lab[:, 1] = fr.to_lab(arm["elbow"], np.full(t.size, 0.12))
    lab[:, 2] = fr.to_lab(arm["wrist"], np.full(t.size, 0.04))
    lab[:, 3] = fr.to_lab(points[:, 0])
    lab[:, 4] = fr.to_lab(np.broadcast_to(target, (t.size, 2)))
    lab[:, 5:] = fr.to_lab(points[:, 1:])

    noisy = lab + rng.normal(scale=session.noise_mm / 1000.0, size=lab.shape)
    speed = np.linalg.norm(np.gradient(lab, t, axis=0), axis=2)
    fast_from = 5 + int(round(0.65 * n_links))          # the outer third of the whip
    occluded = _occlusions(speed, rng, fast_from=fast_from, frequency_hz=session.frequency_hz)
    occluded[:, 4] = False                              # the static target is always seen
    noisy[occluded] = np.nan
    return t, names, noisy, lab


def make_trial(spec: TrialSpec, session: SessionSpec, *, target_xz: ArrayLike | None,
               rng: np.random.Generator, simulate: SimulateFn | None = None,
               whip: Any | None = None) -> SyntheticTrial:
    """Generate one trial (simulate, place markers, add noise and occlusions).

    Parameters
    ----------
    spec
        The trial.
    session
        Session-wide settings (whip, lab frame, arm, rate, noise).
    target_xz
        (2,) target in plane coordinates (m); ``None`` makes this trial a group anchor.
    rng
        Random generator for the target nudge, noise and occlusions.
    simulate
        The whip engine (``mocapwhip.whip.simulate`` by default).
    whip
        The whip given to ``simulate`` (``session.whip_params()`` by default).
    """
    if simulate is None:
        simulate = _SAMPLE_ENGINE
    if whip is None:
        whip = session.whip_params()
    if target_xz is not None and session.tune_targets:
        spec = _tune(spec, whip, np.asarray(target_xz, float), simulate,
                     session.tune_evaluations)
    sim = _simulate(spec, whip, simulate)
    target = (_target_of_anchor(sim, spec, rng) if target_xz is None
              else np.asarray(target_xz, dtype=float))
    ca = closest_approach(sim.t, sim.tip, target)
    d_min, t_min = ca.distance_m, ca.t_s
    tip_speed = np.linalg.norm(np.gradient(np.asarray(sim.tip), sim.t, axis=0), axis=1)

    t, names, noisy, lab = _record(sim, target, session, rng)
    return SyntheticTrial(spec=spec, time=t, markers=tuple(names), positions_m=noisy,
                          true_positions_m=lab, target_xz=target, min_distance_m=d_min,
                          t_min_s=t_min, tip_speed_max_m_s=float(np.max(tip_speed)))


def make_session(session: SessionSpec, *, simulate: SimulateFn | None = None,
                 progress: Callable[[str], None] | None = None) -> tuple[SyntheticTrial, ...]:
    """Generate every trial of ``session`` (deterministic given ``session.seed``)."""
    rng = np.random.default_rng(session.seed)
    # anchors first: the group's first striking-only trial (else its first trial)
    anchors: dict[str, int] = {}
    for i, spec in enumerate(session.trials):
        cur = anchors.get(spec.target_group)
        if cur is None or (spec.strategy == "strike"
                           and session.trials[cur].strategy != "strike"):
            anchors[spec.target_group] = i
    order = sorted(range(len(session.trials)),
                   key=lambda i: (i not in anchors.values(), i))
    targets: dict[str, NDArray[np.float64]] = {}
    made: dict[int, SyntheticTrial] = {}
    for i in order:
        spec = session.trials[i]
        if progress is not None:
            progress(spec.name)
        trial = make_trial(spec, session, target_xz=targets.get(spec.target_group),
                           rng=rng, simulate=simulate)
        targets.setdefault(spec.target_group, trial.target_xz)
        made[i] = trial
    return tuple(made[i] for i in range(len(session.trials)))


def make_capture(spec: CaptureSpec, session: SessionSpec, *, rng: np.random.Generator,
                 simulate: SimulateFn | None = None, whip: Any | None = None
                 ) -> SyntheticCapture:
    """Generate one capture of several strikes (one continuous simulation).

    The target is the first strike's (the farthest-ahead point of the tip while it moves,
    nudged 3-8 mm, as for a group anchor); no strike is tuned towards it. Markers, noise and
    occlusions as in :func:`make_trial`.
    """
    if simulate is None:
        simulate = _SAMPLE_ENGINE
    if whip is None:
        whip = session.whip_params()
    paths = spec.paths()
    n = int(round(spec.duration_s * 1000.0)) + 1
    sim = simulate(whip, StrikeSequence(paths), np.arange(n) / 1000.0)
    starts = [p.t0 for p in paths] + [float(sim.t[-1]) + 1.0]
    tip = np.asarray(sim.tip)
    first = (sim.t >= starts[0]) & (sim.t < starts[1])
    i = int(np.argmax(np.where(first, tip[:, 0], -np.inf)))
    ang = rng.uniform(0, 2 * np.pi)
    target = tip[i] + rng.uniform(0.003, 0.008) * np.array([np.cos(ang), np.sin(ang)])
    d_min, t_min = [], []
    for k in range(len(paths)):
        span = (sim.t >= starts[k]) & (sim.t < starts[k + 1])
        ca = closest_approach(sim.t[span], tip[span], target)
        d, tm = ca.distance_m, ca.t_s
        d_min.append(d)
        t_min.append(tm)
    t, names, noisy, lab = _record(sim, target, session, rng)
    return SyntheticCapture(spec=spec, time=t, markers=tuple(names), positions_m=noisy,
                            true_positions_m=lab, target_xz=target,
                            min_distance_m=tuple(d_min), t_min_s=tuple(t_min))


def make_captures(session: SessionSpec, *, simulate: SimulateFn | None = None,
                  progress: Callable[[str], None] | None = None
                  ) -> tuple[SyntheticCapture, ...]:
    """Generate every capture of ``session``; capture ``k`` draws from its own seeded generator
    (``(seed, k + 1)``), so adding one leaves the trials and the other captures unchanged."""
    out = []
    for k, spec in enumerate(session.captures):
        if progress is not None:
            progress(spec.name)
        rng = np.random.default_rng((session.seed, k + 1))
        out.append(make_capture(spec, session, rng=rng, simulate=simulate))
    return tuple(out)


def default_session_spec(**overrides: Any) -> SessionSpec:
    """The bundled sample session: 6 trials, 3 targets, both strategies at every target; and
    one capture of three strikes (one striking only, two preparing and striking)."""
    def strike(name: str, group: str, x_i: float, z_i: float, x_f: float, z_f: float,
               t_f: float, **kw: Any) -> TrialSpec:
        return TrialSpec(name, "strike", dict(x_i=x_i, z_i=z_i, x_f=x_f, z_f=z_f, t_f=t_f),
                         group, **kw)

    def prepare(name: str, group: str, x1_i: float, z1_i: float, x1_f: float, z1_f: float,
                t1_f: float, x2_f: float, z2_f: float, t2_f: float, overlap: float,
                **kw: Any) -> TrialSpec:
        return TrialSpec(name, "prepare_strike",
                         dict(x1_i=x1_i, z1_i=z1_i, x1_f=x1_f, z1_f=z1_f, t1_f=t1_f,
                              x2_f=x2_f, z2_f=z2_f, t2_f=t2_f, overlap=overlap), group, **kw)

    trials = (
        strike("trial01", "A", -0.010, 0.005, 0.180, 0.040, 1.10, c3d=True),
        prepare("trial02", "A", 0.005, -0.005, -0.140, 0.110, 1.00, 0.150, 0.020, 1.05, 30.0,
                missing="nan"),
        strike("trial03", "B", 0.015, -0.010, 0.120, 0.190, 1.30, hold_before_s=0.7),
        prepare("trial04", "B", -0.005, 0.010, -0.110, -0.080, 1.05, 0.100, 0.150, 1.20, 25.0),
        prepare("trial05", "C", 0.000, 0.000, -0.150, 0.150, 1.00, 0.190, 0.100, 1.00, 40.0,
                hold_before_s=0.5),
        strike("trial06", "C", 0.010, 0.015, 0.200, 0.190, 1.00, missing="nan"),
    )
    # three strikes in one capture, each from where the last ended, 1.2 s of rest between
    captures = (CaptureSpec("trial07", (
        strike("trial07-1", "D", -0.010, 0.000, 0.170, 0.050, 1.00, hold_before_s=0.5),
        prepare("trial07-2", "D", 0.170, 0.050, -0.130, 0.120, 0.90, 0.160, 0.030, 0.90, 30.0,
                hold_before_s=1.2),
        prepare("trial07-3", "D", 0.160, 0.030, -0.120, -0.060, 0.90, 0.150, 0.120, 0.95, 35.0,
                hold_before_s=1.2, hold_after_s=0.9),
    )),)
    return replace(SessionSpec(trials=trials, captures=captures), **overrides)


def write_session(out_dir: str | Path, trials: Sequence[SyntheticTrial], session: SessionSpec,
                  captures: Sequence[SyntheticCapture] = ()) -> list[Path]:
    """Write every trial and capture as QTM TSV (and C3D where asked) plus ``truth.json``.

    Returns the paths written. ``truth.json`` holds the trials under ``trials`` and, when there
    are any, the captures of several strikes under ``captures`` (each with its ``strikes``).
    """
    out_dir = Path(out_dir)
    written: list[Path] = []
    for k, tr in enumerate(trials):
        stamp = f"2026-03-12, 14:{5 + 2 * k:02d}:{(17 * k + 11) % 60:02d}.{(137 * k) % 1000:03d}"
        written.append(write_qtm_tsv(out_dir / f"{tr.spec.name}.tsv", tr.markers, tr.positions_m,
                                     frequency_hz=session.frequency_hz, missing=tr.spec.missing,
                                     time_stamp=stamp, time_stamp_s=812.5 + 131.25 * k))
        if tr.spec.c3d:
            written.append(write_c3d(out_dir / f"{tr.spec.name}.c3d", tr.markers,
                                     tr.positions_m, frequency_hz=session.frequency_hz))
    for j, cp in enumerate(captures, start=len(trials)):
        stamp = f"2026-03-12, 14:{5 + 2 * j:02d}:{(17 * j + 11) % 60:02d}.{(137 * j) % 1000:03d}"
        written.append(write_qtm_tsv(out_dir / f"{cp.spec.name}.tsv", cp.markers, cp.positions_m,
                                     frequency_hz=session.frequency_hz, missing=cp.spec.missing,
                                     time_stamp=stamp, time_stamp_s=812.5 + 131.25 * j))
    whip = session.whip_params()
    truth = {
        "synthetic": True,
        "generator": "mocapwhip.synth (scripts/make_sample_data.py)",
        "seed": session.seed,
        "frequency_hz": session.frequency_hz,
        "noise_mm": session.noise_mm,
        "units": {"length": "m", "time": "s", "overlap": "%"},
        "plane": {**session.frame.to_dict(),
                  "note": "plane coordinates: x towards the targets, z up, origin at the "
                          "nominal handle rest position (origin_m in the lab, m)"},
        "markers": {"arm": ["shoulder", "elbow", "wrist"], "handle": "handle",
                    "target": "target",
                    "links": link_marker_names(whip.n_links, session.link_prefix),
                    "link_marker_position": "far end of each link; the last is the tip"},
        "whip": _whip_dict(whip),
        "trials": [tr.truth_dict() for tr in trials],
    }
    if captures:
        truth["captures"] = [cp.truth_dict() for cp in captures]
    written.append(write_json(out_dir / "truth.json", truth))
    for p in written:  # readable by everyone, like any shipped data file
        p.chmod(0o644)
    return written


def _whip_dict(whip: WhipParams) -> dict[str, Any]:
    """The WHIP.json keys of ``whip``."""
    return dict(whip.to_dict())


def generate_sample_session(out_dir: str | Path, *, session: SessionSpec | None = None,
                            simulate: SimulateFn | None = None,
                            progress: Callable[[str], None] | None = None) -> list[Path]:
    """Generate the bundled sample session into ``out_dir`` (see :func:`default_session_spec`)."""
    session = default_session_spec() if session is None else session
    trials = make_session(session, simulate=simulate, progress=progress)
    captures = make_captures(session, simulate=simulate, progress=progress)
    return write_session(out_dir, trials, session, captures)

