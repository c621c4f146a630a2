"""A rerun recording (``.rrd``) of one trial, with its simulation and robot trajectory.

Entities (lab frame, m; timelines ``time`` (s, the trial's clock), ``frame`` (the trial's own
frame numbers) and, for the robot, ``robot_time`` (s from the start of ROBOT.csv)):

``world/markers``              every marker's smoothed position per frame (Points3D)
``world/whip/recorded``        handle and whip link markers as a line strip per frame
``world/handle/path``          the whole smoothed handle path (static line strip)
``world/target``               the target marker's mean position (static), when the trial has one
``world/whip/simulated``       the simulated whip per sample, in the trial's motion plane, moved
                               ``sim_offset_m`` along the plane normal so it hangs beside the
                               recorded one
``plots/speed/handle``, ``plots/speed/tip``   plane speeds (m/s), per frame
``plots/lambda/x``, ``plots/lambda/z``, ``plots/lambda/norm``   handle force on the whip (N)
``plots/robot/q1..q7``, ``plots/robot/dq1..dq7``   FR3 joint positions (rad), velocities (rad/s)

Everything is sent with rerun's columnar API (``send_columns``) and written to a temporary file
that is renamed onto the output when complete. A default blueprint lays out a 3-D view beside the
time series (one tab per trial in a session recording) and selects the ``time`` timeline.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._io import atomic_path
from ..errors import InputError
from ..ingest.trial import Trial
from .outputs import check_writable
from ..whip.files import SimSamples
from ..robot.export import RobotExport
from .results import check_results_folder, load_results
import contextlib

__all__ = ["RecordingInfo", "write_recording", "write_session_recording", "simulated_points",
           "spawn_viewer"]

APPLICATION_ID = "mocapwhip"


@dataclass(frozen=True)
class RecordingInfo:
    """What :func:`write_recording` wrote: the path, rows per entity, and the viewer message."""

    path: Path
    n_frames: int
    entities: Mapping[str, int] = field(default_factory=dict)
    viewer: str = ""


def simulated_points(sim: SimSamples, *, link_lengths: NDArray[np.float64] | None = None
                     ) -> NDArray[np.float64]:
    """Every link end of a simulated whip, (n, N+1, 2) plane coordinates (m), handle first.

    Joint angles ``q`` (rad) are relative, the first from straight down; the absolute angle of
    link j is ``sum(q[:j])``. Without ``link_lengths`` (m, (N,)) uniform links are assumed with
    the length that best reproduces SIM.csv's own tip path (least squares), and the rotation
    sense (towards +x or -x for positive angles) is the one that matches the tip. Without joint
    angles the whip is drawn as the segment from handle to tip.
    """
    n, nq = sim.q.shape
    if nq == 0:
        return np.stack([sim.handle, sim.tip], axis=1)
    theta = np.cumsum(sim.q, axis=1)
    rel = sim.tip - sim.handle
    best = None
    for sense in (1.0, -1.0):
        d = np.stack([sense * np.sin(theta), -np.cos(theta)], axis=-1)  # (n, N, 2)
        if link_lengths is None:
            dsum = d.sum(axis=1)
            denom = float(np.sum(dsum * dsum))
            length = float(np.sum(dsum * rel) / denom) if denom > 0 else 0.05
            lengths = np.full(nq, length)
        else:
            given = np.asarray(link_lengths, float).reshape(-1)
            if given.size not in (1, nq):
                raise InputError(f"the whip has {given.size} links but the simulation has {nq} "
                                 "joint angles (q1..qN); pass the WHIP.json it was run with")
            lengths = np.broadcast_to(given, (nq,))
        pts = sim.handle[:, None, :] + np.cumsum(d * lengths[None, :, None], axis=1)
        resid = float(np.nanmean(np.sum((pts[:, -1] - sim.tip) ** 2, axis=1)))
        if best is None or resid < best[0]:
            best = (resid, pts)
    assert best is not None
    return np.concatenate([sim.handle[:, None, :], best[1]], axis=1)


def _blueprint(prefixes: list[str], *, robot: list[bool]) -> Any:
    """The default layout: per trial a 3-D view beside its time series (tabs per trial)."""
    import rerun.blueprint as rrb

    tabs = []
    for prefix, has_robot in zip(prefixes, robot, strict=False):
        series = [rrb.TimeSeriesView(origin=f"{prefix}plots/speed", name="speed (m/s)"),
                  rrb.TimeSeriesView(origin=f"{prefix}plots/lambda", name="handle force (N)")]
        if has_robot:
            series.append(rrb.TimeSeriesView(origin=f"{prefix}plots/robot",
                                             name="FR3 joints (rad, rad/s), timeline robot_time"))
        name = prefix.rstrip("/").rsplit("/", 1)[-1] or "trial"
        tabs.append(rrb.Horizontal(rrb.Spatial3DView(origin=f"{prefix}world", name="whip (m)"),
                                   rrb.Vertical(*series), column_shares=[3, 2], name=name))
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs)
    return rrb.Blueprint(root, rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline="time", state="expanded"))


def _plane_to_lab(trial: Trial, xz: NDArray[np.float64], offset_m: float) -> NDArray[np.float64]:
    p = trial.plane
    return (p.origin + xz[..., :1] * p.x_axis + xz[..., 1:2] * p.z_axis
            + offset_m * p.normal)


def _colours(trial: Trial) -> NDArray[np.uint8]:
    role_of = {mk: r for r, mk in trial.roles.items()}
    links = trial.link_markers()
    out = np.empty((len(trial.markers), 4), np.uint8)
    for j, mk in enumerate(trial.markers):
        role = role_of.get(mk, "")
        if role == "handle":
            out[j] = (220, 40, 40, 255)
        elif role == "target":
            out[j] = (40, 170, 60, 255)
        elif mk in links:
            f = links.index(mk) / max(1, len(links) - 1)
            out[j] = (int(40 + 200 * f), int(90 + 60 * f), int(220 - 180 * f), 255)
        else:
            out[j] = (150, 150, 150, 255)
    return out


def spawn_viewer(path: str | Path) -> str:
    """Open the rerun viewer on ``path`` when one can run here; return what happened."""
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists():
        return f"no rerun viewer found; install rerun-sdk and run: rerun {path}"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return f"no display available to open the viewer; open it elsewhere with: rerun {path}"
    try:
        subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError as exc:
        return f"could not start the viewer ({exc}); run: rerun {path}"
    return f"viewer started: rerun {path}"


def write_recording(trial: Trial, /, *, out: str | Path, sim: SimSamples | None = None,
                    robot: RobotExport | None = None,
                    link_lengths: NDArray[np.float64] | None = None,
                    sim_offset_m: float = 0.3, spawn: bool = False) -> RecordingInfo:
    """Write a rerun recording of ``trial`` (and ``sim``, ``robot``) to ``out`` atomically.

    Parameters
    ----------
    trial
        The ingested trial; its markers are logged in the lab frame (m).
    out
        The ``.rrd`` file to write.
    sim
        A simulation of the trial (SIM.csv, motion-plane coordinates on the trial's clock).
    robot
        An FR3 export (ROBOT.csv); logged on its own ``robot_time`` timeline.
    link_lengths
        (N,) m, for drawing the simulated whip; inferred from SIM.csv when not given.
    sim_offset_m
        Distance (m) along the motion plane's normal at which the simulated whip is drawn beside
        the recorded one (0 overlays them).
    spawn
        Open the viewer on the written file when one is available.
    """
    import rerun as rr

    if trial.n_frames == 0:
        raise InputError(f"trial {trial.name!r} has no frames to record")
    out = check_writable(out)
    entities: dict[str, int] = {}
    with atomic_path(out) as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{trial.name}")
        rec.save(tmp, default_blueprint=_blueprint(
            [""], robot=[robot is not None and robot.has_trajectory]))
        try:
            _log_trial(rec, rr, trial, sim=sim, robot=robot, link_lengths=link_lengths,
                       offset=sim_offset_m, prefix="", timeline_prefix="", entities=entities)
            rec.flush()
        finally:
            rec.disconnect()
    viewer = spawn_viewer(out) if spawn else ""
    return RecordingInfo(path=out, n_frames=trial.n_frames, entities=MappingProxyType(entities),
                         viewer=viewer)


def write_session_recording(results_dir: str | Path, /, *, out: str | Path,
                            sim_offset_m: float = 0.3, spawn: bool = False) -> RecordingInfo:
    """One recording of every ingested trial of a results folder (with sims and robot exports).

    Each trial's entities live under ``trials/<name>/`` (the same layout as
    :func:`write_recording` below that prefix), each on its own clock on the shared timelines
    ``time``, ``frame`` and ``robot_time``; the default blueprint has one tab per trial whose
    views show only that trial. ``n_frames`` of the result is the total over trials.
    """
    import rerun as rr

    from .outputs import check_results_outputs

    check_results_folder(results_dir)
    check_results_outputs(results_dir, [out])
    res = load_results(results_dir)
    link_lengths = res.whip.params.lengths if res.whip is not None else None
    trials = [tr for tr in res.trials if tr.trial is not None and tr.trial.n_frames]
    if not trials:
        raise InputError("no ingested trial to record (ingest/*.parquet)", path=results_dir)
    out = Path(out)
    entities: dict[str, int] = {}
    with atomic_path(out) as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"session-{res.name}")
        rec.save(tmp, default_blueprint=_blueprint(
            [f"trials/{tr.name}/" for tr in trials],
            robot=[tr.robot is not None and tr.robot.has_trajectory for tr in trials]))
        try:
            for tr in trials:
                lengths = link_lengths
                if (lengths is not None and tr.sim is not None
                        and tr.sim.q.shape[1] != lengths.size):
                    lengths = None  # the simulation used another whip: infer from SIM.csv
                _log_trial(rec, rr, tr.trial, sim=tr.sim, robot=tr.robot, link_lengths=lengths,
                           offset=sim_offset_m, prefix=f"trials/{tr.name}/",
                           timeline_prefix="", entities=entities)
            rec.flush()
        finally:
            rec.disconnect()
    viewer = spawn_viewer(out) if spawn else ""
    return RecordingInfo(path=out, n_frames=sum(tr.trial.n_frames for tr in trials),
                         entities=MappingProxyType(entities), viewer=viewer)


def _log_trial(rec: Any, rr: Any, trial: Trial, *, sim: SimSamples | None, robot: RobotExport | None,
               link_lengths: NDArray[np.float64] | None, offset: float, prefix: str,
               timeline_prefix: str, entities: dict[str, int]) -> None:
    """Send one trial's entities (names under ``prefix``, timelines named
    ``<timeline_prefix>time`` etc.) to ``rec``; count rows per entity into ``entities``."""
    n = trial.n_frames
    t = trial.time
    colours = _colours(trial)
    frame_idx = [rr.TimeColumn(f"{timeline_prefix}time", duration=t),
                 rr.TimeColumn(f"{timeline_prefix}frame", sequence=trial.frame)]
    pos = trial.positions
    ok = np.isfinite(pos).all(axis=2)  # (n, m)
    counts = ok.sum(axis=1)
    pts = pos[ok]
    cols = np.broadcast_to(colours[None], (n, *colours.shape))[ok]
    rec.send_columns(f"{prefix}world/markers", indexes=frame_idx,
                     columns=[*rr.Points3D.columns(positions=pts, colors=cols,
                                                   radii=np.full(len(pts), 0.008,
                                                                 np.float32)
                                                   ).partition(counts)])
    entities[f"{prefix}world/markers"] = n

    chain = []
    with contextlib.suppress(InputError):
        chain.append(trial.marker_index("handle"))
    chain += [trial.markers.index(mk) for mk in trial.link_markers()]
    if len(chain) >= 2:
        strips = [pos[i, chain][np.isfinite(pos[i, chain]).all(axis=1)] for i in range(n)]
        rec.send_columns(f"{prefix}world/whip/recorded", indexes=frame_idx,
                         columns=rr.LineStrips3D.columns(
                             strips=strips, colors=np.tile([[60, 110, 220, 255]], (n, 1)),
                             radii=np.full(n, 0.004, np.float32)).partition(np.ones(n, int)))
        entities[f"{prefix}world/whip/recorded"] = n
    if "handle" in trial.roles:
        hp = pos[:, trial.marker_index("handle")]
        hp = hp[np.isfinite(hp).all(axis=1)]
        rec.log(f"{prefix}world/handle/path", rr.LineStrips3D([hp], colors=[[220, 40, 40, 160]],
                                                     radii=[0.002]), static=True)
        entities[f"{prefix}world/handle/path"] = 1
    if "target" in trial.roles:
        tp = trial.raw[:, trial.marker_index("target")]
        tp = tp[np.isfinite(tp).all(axis=1)]
        if len(tp):
            rec.log(f"{prefix}world/target", rr.Points3D([tp.mean(axis=0)], colors=[[40, 170, 60, 255]],
                                                radii=[0.02]), static=True)
            entities[f"{prefix}world/target"] = 1

    for role in ("handle", "tip"):
        try:
            j = trial.marker_index(role)
        except InputError:
            continue
        v = trial.plane.vectors_to_plane(trial.velocities[:, j])
        speed = np.hypot(v[:, 0], v[:, 1])
        rec.send_columns(f"{prefix}plots/speed/{role}", indexes=frame_idx,
                         columns=rr.Scalars.columns(scalars=speed))
        entities[f"{prefix}plots/speed/{role}"] = n

    if sim is not None and sim.t.size:
        _log_sim(rec, rr, trial, sim, link_lengths, offset, entities, prefix=prefix,
                 timeline_prefix=timeline_prefix)
    if robot is not None and robot.has_trajectory:
        ridx = [rr.TimeColumn(f"{timeline_prefix}robot_time", duration=robot.t)]
        for i in range(robot.q.shape[1]):
            rec.send_columns(f"{prefix}plots/robot/q{i + 1}", indexes=ridx,
                             columns=rr.Scalars.columns(scalars=robot.q[:, i]))
            rec.send_columns(f"{prefix}plots/robot/dq{i + 1}", indexes=ridx,
                             columns=rr.Scalars.columns(scalars=robot.dq[:, i]))
            entities[f"{prefix}plots/robot/q{i + 1}"] = robot.t.size
            entities[f"{prefix}plots/robot/dq{i + 1}"] = robot.t.size


def _log_sim(rec: Any, rr: Any, trial: Trial, sim: SimSamples,
             link_lengths: NDArray[np.float64] | None, offset: float,
             entities: dict[str, int], *, prefix: str = "", timeline_prefix: str = "") -> None:
    # Keep at most about one simulated sample per trial frame (the viewer scrubs by frame).
    dt_trial = float(np.median(np.diff(trial.time))) if trial.n_frames > 1 else 0.01
    dt_sim = float(np.median(np.diff(sim.t))) if sim.t.size > 1 else dt_trial
    step = max(1, int(round(dt_trial / dt_sim))) if dt_sim > 0 else 1
    sel = np.arange(0, sim.t.size, step)
    pts2 = simulated_points(sim, link_lengths=link_lengths)[sel]
    pts3 = _plane_to_lab(trial, pts2, offset)
    ns = sel.size
    idx = [rr.TimeColumn(f"{timeline_prefix}time", duration=sim.t[sel])]
    rec.send_columns(f"{prefix}world/whip/simulated", indexes=idx,
                     columns=rr.LineStrips3D.columns(
                         strips=list(pts3), colors=np.tile([[230, 120, 30, 255]], (ns, 1)),
                         radii=np.full(ns, 0.004, np.float32)).partition(np.ones(ns, int)))
    entities[f"{prefix}world/whip/simulated"] = ns
    full = [rr.TimeColumn(f"{timeline_prefix}time", duration=sim.t)]
    lam = sim.lam
    for name, values in (("x", lam[:, 0]), ("z", lam[:, 1]),
                         ("norm", np.hypot(lam[:, 0], lam[:, 1]))):
        rec.send_columns(f"{prefix}plots/lambda/{name}", indexes=full,
                         columns=rr.Scalars.columns(scalars=values))
        entities[f"{prefix}plots/lambda/{name}"] = sim.t.size
