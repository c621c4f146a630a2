"""A session folder: its trial files and its description (``session.toml``).

A session folder holds QTM exports (``*.tsv``, ``*.c3d``) and, optionally, ``session.toml``,
which says what the exports cannot (see ``docs/session.md``)::

    target = [0.45, -0.80]          # m, motion-plane frame; used when there is no target marker
    anchor = [0.65, 0.0, 0.25]      # m, robot base frame: the handle's rest position
    tool_offset_m = 0.10            # m, flange to handle
    whip = "WHIP.json"              # a WHIP.json beside session.toml, or a [whip] table:

    [whip]
    n_links = 20
    link_length = 0.05              # m, scalar or one per link
    link_mass = 0.010               # kg, scalar or one per link

    [roles]                         # the schema of ROLES.toml (mocapwhip.ingest.roles)
    handle = "New 0003"
    links = ["New 0004", "New 0005"]

Unknown keys are an error naming the file and the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..paths import read_toml_input
from ..ingest.roles import RoleSpec, load_roles
from ..whip.params import WhipParams, load_whip

__all__ = ["SessionDescription", "load_session_description", "SESSION_FILE",
           "default_session_dir", "find_session_files", "TRIAL_SUFFIXES"]

#: The session description's file name in a session folder.
SESSION_FILE = "session.toml"
#: Trial file types analyze reads, in order of preference when one trial comes in several.
TRIAL_SUFFIXES = (".tsv", ".c3d")

_TOP_KEYS = ("roles", "whip", "target", "anchor", "tool_offset_m")
_WHIP_KEYS = ("n_links", "link_length", "link_mass", "stiffness", "damping")


@dataclass(frozen=True)
class SessionDescription:
    """What ``session.toml`` (and ``--roles``) say about a session; ``None`` where not said.

    Attributes
    ----------
    roles
        Marker roles (as a ROLES.toml gives them).
    whip
        The whip: the identification's start and the whip used when it is not identified.
    whip_source
        Where the whip came from (the WHIP.json path or ``session.toml``).
    target
        (x, z) of the target in every trial's motion-plane frame (m), used for a trial without
        a target marker.
    anchor
        (x, y, z) of the handle's rest position in the robot base frame (m).
    tool_offset_m
        Flange-to-handle distance of the robot tool (m).
    source
        The file the description came from, if any.
    """

    roles: RoleSpec | None = None
    whip: WhipParams | None = None
    whip_source: str | None = None
    target: tuple[float, float] | None = None
    anchor: tuple[float, float, float] | None = None
    tool_offset_m: float | None = None
    source: str | None = None

    def options(self) -> dict[str, Any]:
        """The parts that were given, JSON-ready (for the resume fingerprints)."""
        out: dict[str, Any] = {}
        if self.roles is not None:
            out["roles"] = {"roles": dict(self.roles.roles),
                            "links": None if self.roles.links is None else list(self.roles.links)}
        if self.whip is not None:
            out["whip"] = self.whip.to_dict()
        if self.target is not None:
            out["target"] = list(self.target)
        if self.anchor is not None:
            out["anchor"] = list(self.anchor)
        if self.tool_offset_m is not None:
            out["tool_offset_m"] = self.tool_offset_m
        return out


def _numbers(value: Any, n: int, key: str, path: Path, unit: str) -> tuple[float, ...]:
    ok = (isinstance(value, list) and len(value) == n
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
          and all(math.isfinite(float(v)) for v in value))
    if not ok:
        raise InputError(f"{key} must be a list of {n} finite numbers ({unit}), got {value!r}",
                         path=path)
    return tuple(float(v) for v in value)


def _whip_of(value: Any, path: Path) -> tuple[WhipParams, str]:
    if isinstance(value, str):
        whip_path = path.parent / value
        return load_whip(whip_path), str(whip_path)
    if not isinstance(value, Mapping):
        raise InputError("whip must be a WHIP.json file name or a [whip] table", path=path)
    unknown = [k for k in value if k not in _WHIP_KEYS]
    if unknown:
        raise InputError(f"unknown key whip.{unknown[0]} (known: {', '.join(_WHIP_KEYS)})",
                         path=path)
    try:
        return WhipParams(**dict(value)), str(path)
    except InputError as exc:
        raise InputError(f"[whip]: {exc.problem}", path=path) from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"[whip]: {exc}", path=path) from None


def load_session_description(path: str | Path) -> SessionDescription:
    """Read a ``session.toml`` (see the module docstring).

    Raises
    ------
    InputError
        An unreadable file, invalid TOML, an unknown key or a bad value (naming the file).
    """
    path = Path(path)
    data = read_toml_input(path, what="session.toml")
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r} (known: {', '.join(_TOP_KEYS)})",
                         path=path)
    roles = load_roles(path) if "roles" in data else None
    whip, whip_source = _whip_of(data["whip"], path) if "whip" in data else (None, None)
    target = anchor = tool = None
    if "target" in data:
        x, z = _numbers(data["target"], 2, "target", path, "x, z in m, motion-plane frame")
        target = (x, z)
    if "anchor" in data:
        ax, ay, az = _numbers(data["anchor"], 3, "anchor", path, "x, y, z in m, robot base frame")
        anchor = (ax, ay, az)
    if "tool_offset_m" in data:
        v = data["tool_offset_m"]
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and v >= 0):
            raise InputError(f"tool_offset_m must be a number of metres >= 0, got {v!r}",
                             path=path)
        tool = float(v)
    return SessionDescription(roles=roles, whip=whip, whip_source=whip_source, target=target,
                              anchor=anchor, tool_offset_m=tool, source=str(path))


# -- locating the session ----------------------------------------------------------------------
def default_session_dir() -> Path:
    """The bundled sample session.

    Looked up as the package data ``mocapwhip.sample_data`` first (a normal install ships it),
    then as ``sample_data/`` of a repository checkout beside the package.

    Raises
    ------
    InputError
        Neither is present.
    """
    try:
        from importlib.resources import files

        res = files("mocapwhip.sample_data")
        path = Path(str(res))
        if path.is_dir() and any(path.glob("*.tsv")):
            return path
    except (ModuleNotFoundError, TypeError, ValueError):
        pass
    checkout = Path(__file__).resolve().parents[2] / "sample_data"
    if checkout.is_dir() and any(checkout.glob("*.tsv")):
        return checkout
    raise InputError("the bundled sample session was not found (neither the package data "
                     "mocapwhip.sample_data nor sample_data/ of a checkout); give the session "
                     "folder explicitly")


def find_session_files(input_dir: str | Path) -> tuple[dict[str, Path], list[str]]:
    """The trial files of a session folder: ``{trial name: path}`` and notes on skipped files.

    Trial files are ``*.tsv`` and ``*.c3d`` directly in the folder (not recursive). When one
    trial name comes as both, the TSV is used and the other is noted.

    Raises
    ------
    InputError
        No such folder, a file that is not an export, or no exports in the folder.
    """
    folder = Path(input_dir)
    if not folder.exists():
        raise InputError("session folder not found", path=folder)
    if folder.is_file():
        if folder.suffix.lower() not in TRIAL_SUFFIXES:
            raise InputError("not a QTM export (.tsv or .c3d) or a session folder", path=folder)
        return {folder.stem: folder}, []
    found: dict[str, Path] = {}
    notes: list[str] = []
    files = sorted(p for p in folder.iterdir() if p.is_file()
                   and p.suffix.lower() in TRIAL_SUFFIXES and not p.name.startswith("."))
    files.sort(key=lambda p: (p.stem, TRIAL_SUFFIXES.index(p.suffix.lower())))
    for p in files:
        if p.stem in found:
            notes.append(f"{p.name}: same trial as {found[p.stem].name}, which is used")
            continue
        found[p.stem] = p
    if not found:
        raise InputError("no QTM exports (*.tsv, *.c3d) in the session folder", path=folder)
    return dict(sorted(found.items())), notes
