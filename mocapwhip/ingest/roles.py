"""Marker roles: which marker is the shoulder, elbow, wrist, handle, target and whip links.

Default recognition (case-insensitive; spaces, ``_``, ``-`` and ``.`` ignored):

========== ==============================================================================
role       names recognised
========== ==============================================================================
shoulder   ``shoulder``, ``sho``, with an optional side ``R``/``L``/``right``/``left`` before
           or after (``RShoulder``, ``right_shoulder``, ``shoulder_R``)
elbow      ``elbow``, ``elb`` (same side rule)
wrist      ``wrist``, ``wri`` (same side rule)
handle     ``handle``, ``whip_handle``, ``grip``
target     ``target``, ``tgt``
link_k     ``whip1``..``whipN``, ``W01``..``WNN``, ``link_1``.., ``L1``.. (ordered by number)
tip        ``tip``, ``whip_tip``: becomes the link after the highest-numbered one
========== ==============================================================================

A role matched by more than one marker is left unassigned. For the roles the analysis needs
(``handle``, ``target``, the whip links and the tip) that is a note; the arm roles (``shoulder``,
``elbow``, ``wrist``) are optional, and full-body marker sets match them on both sides (``LSHO``,
``RSHO``): :func:`optional_role_candidates` lists those for information. Unknown markers are
kept, without a role. A TOML file overrides the defaults::

    [roles]
    handle = "Handle"
    shoulder = "RSHO"
    links = ["W01", "W02", "W03"]   # handle to tip; replaces every recognised link
    tip = "W04"                      # optional: appended as the last link

Individual ``link_3 = "..."`` keys are accepted too.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..errors import InputError
from ..paths import read_toml_input

__all__ = ["RoleSpec", "BODY_ROLES", "OPTIONAL_ROLES", "default_roles", "load_roles",
           "assign_roles", "optional_role_candidates", "resolve_roles"]

#: Roles other than the whip links.
BODY_ROLES = ("shoulder", "elbow", "wrist", "handle", "target")
#: Roles the analysis does not need (an ambiguous match is not worth a warning).
OPTIONAL_ROLES = ("shoulder", "elbow", "wrist")

_SIDE = r"(?:r|l|right|left)?"
_PATTERNS = {
    "shoulder": re.compile(rf"^{_SIDE}(?:shoulder|sho){_SIDE}$"),
    "elbow": re.compile(rf"^{_SIDE}(?:elbow|elb){_SIDE}$"),
    "wrist": re.compile(rf"^{_SIDE}(?:wrist|wri){_SIDE}$"),
    "handle": re.compile(r"^(?:whip)?(?:handle|grip)$"),
    "target": re.compile(r"^(?:target|tgt)$"),
}
_LINK = re.compile(r"^(?:whip|w|link|l)0*(\d+)$")
_TIP = re.compile(r"^(?:whip)?tip$")


def _norm(name: str) -> str:
    return re.sub(r"[\s_\-.]+", "", name).lower()


@dataclass(frozen=True)
class RoleSpec:
    """Explicit role assignments (from a TOML file or code).

    Attributes
    ----------
    roles
        role -> marker name for ``shoulder``, ``elbow``, ``wrist``, ``handle``, ``target``,
        ``tip`` and ``link_k``.
    links
        Whip link markers from the handle to the tip; when given they replace the recognised links.
    source
        The file the spec came from (for messages), if any.
    """

    roles: Mapping[str, str] = field(default_factory=dict)
    links: tuple[str, ...] | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "roles", MappingProxyType(dict(self.roles)))
        if self.links is not None:
            object.__setattr__(self, "links", tuple(self.links))


def load_roles(path: str | PathLike[str]) -> RoleSpec:
    """Read a roles TOML file (see module docstring)."""
    path = Path(path)
    data = read_toml_input(path, what="roles TOML file")
    table: Any = data.get("roles", data)
    if not isinstance(table, Mapping):
        raise InputError("[roles] must be a table of role = \"marker\"", path=path)
    roles: dict[str, str] = {}
    links: tuple[str, ...] | None = None
    for key, value in table.items():
        if key == "links":
            if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
                raise InputError("links must be a list of marker names", path=path)
            links = tuple(value)
        elif key in BODY_ROLES or key == "tip" or re.fullmatch(r"link_[1-9]\d*", key):
            if not isinstance(value, str):
                raise InputError(f"role {key!r} must name one marker (a string)", path=path)
            roles[key] = value
        else:
            raise InputError(f"unknown role {key!r} (known: {', '.join(BODY_ROLES)}, tip, links, "
                             "link_1, link_2, ...)", path=path)
    return RoleSpec(roles=roles, links=links, source=str(path))


def default_roles(markers: Sequence[str]) -> tuple[dict[str, str], list[str]]:
    """Recognise roles from marker names; returns ``(roles, notes)``."""
    roles: dict[str, str] = {}
    notes: list[str] = []
    for role, pat in _PATTERNS.items():
        hits = [mk for mk in markers if pat.match(_norm(mk))]
        if len(hits) == 1:
            roles[role] = hits[0]
        elif len(hits) > 1 and role not in OPTIONAL_ROLES:
            notes.append(f"role {role} is ambiguous ({', '.join(hits)}): left unassigned; "
                         "name it in a roles file")
    numbered: dict[int, str] = {}
    for mk in markers:
        mt = _LINK.match(_norm(mk))
        if mt:
            k = int(mt.group(1))
            if k in numbered:
                notes.append(f"whip link {k} is named twice ({numbered[k]}, {mk}): kept {numbered[k]}")
                continue
            numbered[k] = mk
    tips = [mk for mk in markers if _TIP.match(_norm(mk))]
    links = [numbered[k] for k in sorted(numbered) if k >= 1]
    if len(tips) == 1:
        links.append(tips[0])
    elif len(tips) > 1:
        notes.append(f"tip is ambiguous ({', '.join(tips)}): left unassigned")
    for k, mk in enumerate(links, start=1):
        roles[f"link_{k}"] = mk
    return roles, notes


def resolve_roles(roles: RoleSpec | Mapping[str, Any] | str | PathLike[str] | None
                  ) -> RoleSpec | None:
    """A :class:`RoleSpec` from a spec, a mapping like the TOML ``[roles]`` table, or the path
    of a roles TOML file (``None`` stays ``None``: the default recognition)."""
    if roles is None or isinstance(roles, RoleSpec):
        return roles
    if isinstance(roles, Mapping):
        links = roles.get("links")
        return RoleSpec(roles={k: v for k, v in roles.items() if k != "links"},
                        links=tuple(links) if links is not None else None)
    return load_roles(roles)


def optional_role_candidates(markers: Sequence[str]) -> dict[str, list[str]]:
    """Optional roles (:data:`OPTIONAL_ROLES`) matched by more than one marker: role -> markers.

    Such a role is left unassigned without a warning (the analysis does not use it).
    """
    out = {}
    for role in OPTIONAL_ROLES:
        hits = [mk for mk in markers if _PATTERNS[role].match(_norm(mk))]
        if len(hits) > 1:
            out[role] = hits
    return out


def assign_roles(markers: Sequence[str], spec: RoleSpec | None = None, *,
                 trial: str | None = None) -> tuple[dict[str, str], list[str]]:
    """Roles for ``markers``: defaults, then ``spec`` on top. Returns ``(roles, notes)``.

    Raises
    ------
    InputError
        ``spec`` names a marker that is not among ``markers``.
    """
    roles, notes = default_roles(markers)
    if spec is None:
        return roles, notes
    known = set(markers)
    where = f" of {trial}" if trial else ""

    def check(mk: str, role: str) -> None:
        if mk not in known:
            raise InputError(f"roles file gives {role} = {mk!r}, which is not a marker{where} "
                             f"(markers: {', '.join(list(markers)[:10])}"
                             f"{'...' if len(markers) > 10 else ''})", path=spec.source)

    explicit_links = spec.links is not None or any(r.startswith("link_") or r == "tip"
                                                   for r in spec.roles)
    if explicit_links:
        roles = {r: mk for r, mk in roles.items() if not r.startswith("link_")}
    links: list[str] = list(spec.links or [])
    numbered = sorted((int(r[5:]), mk) for r, mk in spec.roles.items() if r.startswith("link_"))
    if numbered and spec.links is not None:
        raise InputError("give either links = [...] or link_k keys, not both", path=spec.source)
    if numbered:
        if [k for k, _ in numbered] != list(range(1, len(numbered) + 1)):
            raise InputError("link_k keys must be numbered 1, 2, ... without holes",
                             path=spec.source)
        links = [mk for _, mk in numbered]
    if "tip" in spec.roles:
        links.append(spec.roles["tip"])
    for k, mk in enumerate(links, start=1):
        check(mk, f"link_{k}")
        roles[f"link_{k}"] = mk
    for role, mk in spec.roles.items():
        if role in BODY_ROLES:
            check(mk, role)
            roles[role] = mk
    used: dict[str, str] = {}
    for role, mk in roles.items():
        if mk in used:
            raise InputError(f"marker {mk!r} has two roles ({used[mk]}, {role})",
                             path=spec.source)
        used[mk] = role
    return roles, notes
