"""The :class:`Trial`: one ingested motion-capture recording, and its files on disk.

A trial is written as ``<name>.parquet`` (the samples) plus ``<name>.json`` (metadata). Parquet
columns: ``frame`` (int), ``time`` (s), and for every marker ``M``: ``M/x, M/y, M/z`` (smoothed
position, m), ``M/vx, M/vy, M/vz`` (m/s), ``M/ax, M/ay, M/az`` (m/s^2), ``M/raw_x, M/raw_y,
M/raw_z`` (as recorded, m, NaN where missing) and ``M/filled`` (bool: the recorded frame was
missing). A rigid body (6DOF export) is a member like a marker, its origin as the position, plus
``M/R00 .. M/R22``: its rotation matrix ``R[i, j]`` (columns: the body's axes in the lab frame).
Array convention: time on axis 0, markers ``(n_frames, n_markers, 3)``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .._io import atomic_path, read_json, write_json
from ..errors import InputError

__all__ = ["PlaneMapping", "Trial", "write_trial", "read_trial"]


def _readonly(a: Any, dtype: Any = float) -> NDArray[Any]:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PlaneMapping:
    """Map lab coordinates (m) onto the whip's motion plane.

    ``plane = ((p - origin) @ x_axis, (p - origin) @ z_axis)``: ``x_axis`` is horizontal and points
    towards the target, ``z_axis`` is up (within the plane), ``normal = x_axis x z_axis``.
    """

    origin: NDArray[np.float64]
    x_axis: NDArray[np.float64]
    z_axis: NDArray[np.float64]
    out_of_plane_rms_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("origin", "x_axis", "z_axis"):
            v = _readonly(getattr(self, name))
            if v.shape != (3,):
                raise ValueError(f"{name}: expected shape (3,), got {v.shape}")
            object.__setattr__(self, name, v)

    @property
    def normal(self) -> NDArray[np.float64]:
        return np.cross(self.x_axis, self.z_axis)

    def to_plane(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lab points ``(..., 3)`` (m) to plane coordinates ``(..., 2)`` as (x, z) in m."""
        d = np.asarray(points, dtype=float) - self.origin
        return np.stack([d @ self.x_axis, d @ self.z_axis], axis=-1)

    def vectors_to_plane(self, vectors: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lab vectors ``(..., 3)`` (velocities, accelerations) to plane components ``(..., 2)``."""
        v = np.asarray(vectors, dtype=float)
        return np.stack([v @ self.x_axis, v @ self.z_axis], axis=-1)

    @classmethod
    def identity(cls) -> PlaneMapping:
        """Lab x is plane x, lab z is plane z (lab y is the normal's opposite)."""
        return cls(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), 0.0)

    def to_dict(self) -> dict[str, Any]:
        return {"origin_m": self.origin.tolist(), "x_axis": self.x_axis.tolist(),
                "z_axis": self.z_axis.tolist(), "normal": self.normal.tolist(),
                "out_of_plane_rms_m": float(self.out_of_plane_rms_m)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PlaneMapping:
        return cls(np.asarray(d["origin_m"]), np.asarray(d["x_axis"]), np.asarray(d["z_axis"]),
                   float(d.get("out_of_plane_rms_m", 0.0)))


@dataclass(frozen=True)
class Trial:
    """One ingested trial (SI units).

    Attributes
    ----------
    name
        Trial name (the export's file stem).
    frame
        (n,) int: the file's own frame numbers.
    time
        (n,) s.
    markers
        Marker names, in column order.
    positions, velocities, accelerations
        (n, m, 3) smoothed position (m), velocity (m/s), acceleration (m/s^2), lab frame.
        NaN where a gap was too long to fill.
    raw
        (n, m, 3) positions as recorded (m), NaN where missing.
    filled
        (n, m) bool: the recorded sample was missing (and was filled by the smoother if finite).
    roles
        role -> marker name, e.g. ``{"handle": "Handle", "link_1": "W01", ..., "link_20": "W20"}``.
        The whip's tip is the highest-numbered link.
    plane
        The detected motion plane.
    metadata
        JSON-ready metadata (source, QTM header, gap statistics, smoothing settings, ...).
    rotations
        Rigid bodies: member name -> (n, 3, 3) rotation matrices, NaN where not known (the
        member's position is the body's origin).
    """

    name: str
    frame: NDArray[np.int64]
    time: NDArray[np.float64]
    markers: tuple[str, ...]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    accelerations: NDArray[np.float64]
    raw: NDArray[np.float64]
    filled: NDArray[np.bool_]
    roles: Mapping[str, str] = field(default_factory=dict)
    plane: PlaneMapping = field(default_factory=PlaneMapping.identity)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    rotations: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = np.asarray(self.time).shape[0]
        m = len(self.markers)
        object.__setattr__(self, "markers", tuple(str(s) for s in self.markers))
        object.__setattr__(self, "time", _readonly(self.time))
        object.__setattr__(self, "frame", _readonly(self.frame, np.int64))
        if self.time.shape != (n,) or self.frame.shape != (n,):
            raise ValueError(f"frame: expected shape ({n},), got {self.frame.shape}")
        for name in ("positions", "velocities", "accelerations", "raw"):
            arr = _readonly(getattr(self, name))
            if arr.shape != (n, m, 3):
                raise ValueError(f"{name}: expected shape ({n}, {m}, 3), got {arr.shape}")
            object.__setattr__(self, name, arr)
        filled = _readonly(self.filled, bool)
        if filled.shape != (n, m):
            raise ValueError(f"filled: expected shape ({n}, {m}), got {filled.shape}")
        object.__setattr__(self, "filled", filled)
        object.__setattr__(self, "roles", MappingProxyType(dict(self.roles)))
        for role, marker in self.roles.items():
            if marker not in self.markers:
                raise ValueError(f"role {role!r} names marker {marker!r}, which is not in the trial")
        rots = {}
        for name, r in self.rotations.items():
            arr = _readonly(r)
            if name not in self.markers or arr.shape != (n, 3, 3):
                raise ValueError(f"rotations[{name!r}]: expected a member with shape ({n}, 3, 3),"
                                 f" got {arr.shape}")
            rots[name] = arr
        object.__setattr__(self, "rotations", MappingProxyType(rots))

    # -- access ------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def frequency_hz(self) -> float:
        """Sampling frequency (Hz) from the time column."""
        return float(1.0 / np.median(np.diff(self.time))) if self.n_frames > 1 else float("nan")

    def marker_index(self, role_or_name: str) -> int:
        """Column index of a marker given by role (``"handle"``, ``"tip"``, ``"link_3"``) or name."""
        name = self.roles.get(role_or_name, None)
        if role_or_name == "tip" and name is None:
            links = self.link_markers()
            name = links[-1] if links else None
        if name is None:
            name = role_or_name
        if name not in self.markers:
            raise InputError(f"trial {self.name!r} has no marker or role {role_or_name!r} "
                             f"(markers: {', '.join(self.markers[:8])}{'...' if len(self.markers) > 8 else ''})")
        return self.markers.index(name)

    def link_markers(self) -> list[str]:
        """Whip link markers in order from the handle to the tip (by roles ``link_1..link_N``)."""
        links = sorted(((int(r.split("_", 1)[1]), mk) for r, mk in self.roles.items()
                        if r.startswith("link_") and r.split("_", 1)[1].isdigit()))
        return [mk for _, mk in links]

    def plane_positions(self, role_or_name: str, *, raw: bool = False) -> NDArray[np.float64]:
        """(n, 2) smoothed (or raw) position of one marker in the motion plane (x, z), m."""
        j = self.marker_index(role_or_name)
        src = self.raw if raw else self.positions
        return self.plane.to_plane(src[:, j, :])

    # -- files -------------------------------------------------------------------------------
    def to_frame(self) -> pd.DataFrame:
        cols: dict[str, Any] = {"frame": self.frame.astype(np.int64), "time": self.time}
        for j, mk in enumerate(self.markers):
            for k, ax in enumerate("xyz"):
                cols[f"{mk}/{ax}"] = self.positions[:, j, k]
            for k, ax in enumerate("xyz"):
                cols[f"{mk}/v{ax}"] = self.velocities[:, j, k]
            for k, ax in enumerate("xyz"):
                cols[f"{mk}/a{ax}"] = self.accelerations[:, j, k]
            for k, ax in enumerate("xyz"):
                cols[f"{mk}/raw_{ax}"] = self.raw[:, j, k]
            cols[f"{mk}/filled"] = self.filled[:, j]
            if mk in self.rotations:
                for i in range(3):
                    for k in range(3):
                        cols[f"{mk}/R{i}{k}"] = self.rotations[mk][:, i, k]
        return pd.DataFrame(cols)

    def window(self, start_s: float, end_s: float, *, name: str | None = None) -> Trial:
        """The frames with ``start_s <= time <= end_s`` as a trial of their own.

        Times and frame numbers are kept (not rebased to 0), so a window's samples keep the times
        of the capture and events still line up. Roles, plane and metadata are kept; the
        metadata gains ``window`` (``start_s``, ``end_s``, ``first_frame``, ``last_frame``, the
        parent trial's name). Writes and reads like any trial.

        Raises
        ------
        InputError
            The window holds fewer than 2 frames.
        """
        sel = np.flatnonzero((self.time >= start_s - 1e-9) & (self.time <= end_s + 1e-9))
        if sel.size < 2:
            raise InputError(f"trial {self.name!r}: the window {start_s:g}-{end_s:g} s holds "
                             f"{sel.size} frame(s) (the trial spans {self.time[0]:g}-"
                             f"{self.time[-1]:g} s)")
        a, b = int(sel[0]), int(sel[-1]) + 1
        meta = dict(self.metadata)
        meta["window"] = {"start_s": float(self.time[a]), "end_s": float(self.time[b - 1]),
                          "first_frame": int(self.frame[a]), "last_frame": int(self.frame[b - 1]),
                          "parent": self.name}
        return Trial(name=name or f"{self.name}_{int(self.frame[a])}", frame=self.frame[a:b],
                     time=self.time[a:b], markers=self.markers, positions=self.positions[a:b],
                     velocities=self.velocities[a:b], accelerations=self.accelerations[a:b],
                     raw=self.raw[a:b], filled=self.filled[a:b], roles=self.roles,
                     plane=self.plane, metadata=meta,
                     rotations={k: v[a:b] for k, v in self.rotations.items()})

    def json_dict(self) -> dict[str, Any]:
        meta = dict(self.metadata)
        meta["name"] = self.name
        meta["markers"] = [{"name": mk, "role": _role_of(self.roles, mk)} for mk in self.markers]
        meta["roles"] = dict(self.roles)
        meta["plane"] = self.plane.to_dict()
        return meta


def _role_of(roles: Mapping[str, str], marker: str) -> str | None:
    for role, mk in roles.items():
        if mk == marker:
            return role
    return None


def write_trial(trial: Trial, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``<out_dir>/<name>.parquet`` and ``.json`` atomically; return both paths.

    The JSON is written first, inside the Parquet file's atomic write: when either cannot be
    written, no new Parquet file appears.
    """
    out_dir = Path(out_dir)
    pq_path = out_dir / f"{trial.name}.parquet"
    js_path = out_dir / f"{trial.name}.json"
    with atomic_path(pq_path) as tmp:
        trial.to_frame().to_parquet(tmp, index=False)
        write_json(js_path, trial.json_dict())
    return pq_path, js_path


def read_trial(path: str | Path) -> Trial:
    """Read a trial written by :func:`write_trial` (give the ``.parquet``; the ``.json`` beside it
    is read when present)."""
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a file: give a TRIAL.parquet written by "
                         "`mocapwhip ingest`", path=path)
    if not path.exists():
        raise InputError("file not found", path=path)
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for foreign files
        raise InputError(f"not a Parquet trial file ({exc.__class__.__name__})", path=path) from None
    if "time" not in df.columns or "frame" not in df.columns:
        raise InputError("not a mocapwhip trial: no 'frame' and 'time' columns", path=path)
    markers: list[str] = []
    for col in df.columns:
        if col.endswith("/x") and not col.endswith("/raw_x"):
            markers.append(col[:-2])
    n, m = len(df), len(markers)

    def block(suffixes: tuple[str, str, str]) -> NDArray[np.float64]:
        arr = np.empty((n, m, 3))
        for j, mk in enumerate(markers):
            for k, sfx in enumerate(suffixes):
                arr[:, j, k] = df[f"{mk}/{sfx}"].to_numpy(dtype=float)
        return arr

    try:
        pos = block(("x", "y", "z"))
        vel = block(("vx", "vy", "vz"))
        acc = block(("ax", "ay", "az"))
        raw = block(("raw_x", "raw_y", "raw_z"))
        filled = np.stack([df[f"{mk}/filled"].to_numpy(dtype=bool) for mk in markers], axis=1) \
            if m else np.zeros((n, 0), bool)
    except KeyError as exc:
        raise InputError(f"trial file lacks column {exc.args[0]!r}", path=path) from None
    rotations = {mk: np.stack([np.stack([df[f"{mk}/R{i}{k}"].to_numpy(dtype=float)
                                         for k in range(3)], axis=-1) for i in range(3)], axis=1)
                 for mk in markers if f"{mk}/R00" in df.columns}
    meta: dict[str, Any] = {}
    js = path.with_suffix(".json")
    if js.exists():
        meta = _read_sidecar(js)
    roles = {str(k): v for k, v in meta.pop("roles", {}).items() if v in markers}
    plane = _plane_from_sidecar(meta.pop("plane"), js) if "plane" in meta \
        else PlaneMapping.identity()
    meta.pop("markers", None)
    name = meta.pop("name", path.stem)
    return Trial(name=name, frame=df["frame"].to_numpy(np.int64), time=df["time"].to_numpy(float),
                 markers=tuple(markers), positions=pos, velocities=vel, accelerations=acc,
                 raw=raw, filled=filled, roles=roles, plane=plane, metadata=meta,
                 rotations=rotations)


_NOT_METADATA = "not a trial metadata file"


def _read_sidecar(js: Path) -> dict[str, Any]:
    """Read and check the ``TRIAL.json`` beside a trial parquet (every problem names ``js``)."""
    if js.is_dir():
        raise InputError("is a folder, not a file (the trial's metadata file is expected "
                         "here)", path=js)
    try:
        data = read_json(js)
    except InputError as exc:
        if "binary" in exc.problem:
            raise InputError(f"{_NOT_METADATA}: binary or non-UTF-8 content", path=js) from None
        raise
    if not isinstance(data, dict):
        raise InputError(f"{_NOT_METADATA}: expected a JSON object, got "
                         f"{_json_kind(data)}", path=js)
    roles = data.get("roles", {})
    if not isinstance(roles, dict) or not all(isinstance(v, str) for v in roles.values()):
        raise InputError(f"{_NOT_METADATA}: 'roles' must be an object of role: \"marker name\"",
                         path=js)
    if "name" in data and not isinstance(data["name"], str):
        raise InputError(f"{_NOT_METADATA}: 'name' must be a string, got "
                         f"{_json_kind(data['name'])}", path=js)
    return data


def _json_kind(value: Any) -> str:
    kinds = {dict: "an object", list: "an array", str: "a string", bool: "true/false",
             int: "a number", float: "a number", type(None): "null"}
    return kinds.get(type(value), type(value).__name__)


def _plane_from_sidecar(d: Any, js: Path) -> PlaneMapping:
    """The ``plane`` entry of a sidecar as a :class:`PlaneMapping`; problems name ``js``."""
    if not isinstance(d, dict):
        raise InputError(f"{_NOT_METADATA}: 'plane' must be an object with origin_m, x_axis "
                         f"and z_axis, got {_json_kind(d)}", path=js)
    vecs: dict[str, NDArray[np.float64]] = {}
    for key in ("origin_m", "x_axis", "z_axis"):
        if key not in d:
            raise InputError(f"{_NOT_METADATA}: 'plane' lacks {key!r}", path=js)
        v = d[key]
        ok = isinstance(v, list) and len(v) == 3 and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)
        if not ok or not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise InputError(f"{_NOT_METADATA}: plane {key!r} must be 3 finite numbers, got "
                             f"{json.dumps(v)[:60]}", path=js)
        vecs[key] = np.asarray(v, dtype=float)
    for key in ("x_axis", "z_axis"):
        if not np.linalg.norm(vecs[key]) > 0.0:
            raise InputError(f"{_NOT_METADATA}: plane {key!r} is a zero vector", path=js)
    rms = d.get("out_of_plane_rms_m", 0.0)
    if rms is None:  # NaN is written as null
        rms = float("nan")
    if not isinstance(rms, (int, float)) or isinstance(rms, bool):
        raise InputError(f"{_NOT_METADATA}: plane 'out_of_plane_rms_m' must be a number, got "
                         f"{_json_kind(rms)}", path=js)
    return PlaneMapping(vecs["origin_m"], vecs["x_axis"], vecs["z_axis"], float(rms))
