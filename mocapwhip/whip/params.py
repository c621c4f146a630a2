"""The whip model description :class:`WhipParams` and the WHIP.json file format.

A whip is a planar chain of ``n_links`` rigid links joined by hinges. Link ``i`` has length
``l_i`` (m), mass ``m_i`` (kg) with its centre of mass at mid-link and a moment of inertia about
the centre of mass of a solid sphere of radius ``r_i`` (m): ``I_i = 0.4 m_i r_i^2`` (the links of
the 3D-printed whip are 50 mm spheres). Joint ``j`` carries a linear torsional spring ``k_j``
(N m/rad, rest angle 0) and damper ``b_j`` (N m s/rad). Joint 1 is the hinge at the handle;
``k_1 = b_1 = 0`` makes it a free pin.

The defaults are the seed's whip, the one default of the package: 20 links of 50 mm and 10 g,
k = 0.05 N m/rad and b = 0.005 N m s/rad at every joint (:data:`SEED_STIFFNESS`,
:data:`SEED_DAMPING`). :func:`resolve_whip` turns any whip argument the package accepts
(``None`` for the seed's whip, a WHIP.json path, or a :class:`WhipParams`) into a
:class:`WhipParams`.

WHIP.json holds the keys of :meth:`WhipParams.to_dict`; missing keys take the defaults,
``link_length``, ``link_mass``, ``link_radius``, ``stiffness`` and ``damping`` may be arrays of
length ``n_links``. Unknown keys are an error, except ``identification`` (written by
``mocapwhip identify``), which is kept for the record (:class:`WhipFile`) and otherwise ignored.

Examples
--------
>>> p = WhipParams(n_links=3, stiffness=[0.0, 0.01, 0.01])
>>> p.k.tolist()
[0.0, 0.01, 0.01]
>>> round(p.total_mass, 3)
0.03
>>> w = resolve_whip(None)
>>> w.n_links, float(w.k[0]), float(w.b[0])
(20, 0.05, 0.005)
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._io import write_json
from ..errors import InputError
from ..paths import output_errors, read_json_input

__all__ = ["WhipParams", "WhipFile", "load_whip", "read_whip_file", "save_whip", "resolve_whip",
           "SPHERE_RADIUS_M", "SEED_STIFFNESS", "SEED_DAMPING", "MAX_LINKS"]

#: Radius (m) of the 50 mm spherical links of the 3D-printed whip.
SPHERE_RADIUS_M = 0.025
#: Joint stiffness (N m/rad) of the seed's whip, the default of :class:`WhipParams`.
SEED_STIFFNESS = 0.05
#: Joint damping (N m s/rad) of the seed's whip, the default of :class:`WhipParams`.
SEED_DAMPING = 0.005

_FLOAT_OR_ARRAY = ("link_length", "link_mass", "link_radius", "stiffness", "damping")
_KEYS = ("n_links",) + _FLOAT_OR_ARRAY + ("gravity",)

FloatOrArray = float | tuple[float, ...]


def _normalize(name: str, value: Any, n: int, *, positive: bool) -> FloatOrArray:
    """A scalar or a length-``n`` sequence of finite floats (> 0 or >= 0), as float or tuple."""
    if isinstance(value, bool):
        raise InputError(f"{name} must be a number or a list of {n} numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number or a list of {n} numbers, "
                         f"got {value!r}") from None
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
        raise InputError(f"{name} must be a number or a list of n_links={n} numbers, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {value!r}")
    bad = arr <= 0 if positive else arr < 0
    if np.any(bad):
        rel = "positive" if positive else "non-negative"
        raise InputError(f"{name} must be {rel}, got {value!r}")
    if arr.ndim == 0:
        return float(arr)
    return tuple(float(v) for v in arr)


#: Largest link count accepted (the printed whip has 20): a typo such as 20000 would otherwise
#: start a model build that does not finish in any useful time.
MAX_LINKS = 200


@dataclass(frozen=True)
class WhipParams:
    """An N-link planar whip (immutable model description); the defaults are the seed's whip.

    Parameters
    ----------
    n_links
        Number of links N (>= 1).
    link_length
        Link length l (m): a scalar or N values.
    link_mass
        Link mass m (kg): a scalar or N values.
    stiffness
        Joint stiffness k (N m/rad): a scalar or N values (joint 1 at the handle first);
        default the seed's 0.05.
    damping
        Joint damping b (N m s/rad): a scalar or N values; default the seed's 0.005.
    gravity
        Gravitational acceleration g (m/s^2) along -z.
    link_radius
        Radius r (m) of the sphere whose inertia 0.4 m r^2 the link has about its centre of
        mass: a scalar or N values (default 25 mm).

    Raises
    ------
    InputError
        For a non-positive length, mass or radius, a negative k or b, a non-finite value or an
        array of the wrong length.
    """

    n_links: int = 20
    link_length: FloatOrArray = 0.05
    link_mass: FloatOrArray = 0.010
    stiffness: FloatOrArray = SEED_STIFFNESS
    damping: FloatOrArray = SEED_DAMPING
    gravity: float = 9.81
    link_radius: FloatOrArray = SPHERE_RADIUS_M

    def __post_init__(self) -> None:
        n = self.n_links
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            if isinstance(n, float) and n.is_integer() and n >= 1:
                n = int(n)
            else:
                raise InputError(f"n_links must be a positive integer, got {self.n_links!r}")
        if n > MAX_LINKS:
            raise InputError(f"n_links must be at most {MAX_LINKS}, got {self.n_links!r}")
        object.__setattr__(self, "n_links", int(n))
        for name, positive in (("link_length", True), ("link_mass", True), ("link_radius", True),
                               ("stiffness", False), ("damping", False)):
            object.__setattr__(self, name, _normalize(name, getattr(self, name), int(n),
                                                      positive=positive))
        g = self.gravity
        if isinstance(g, bool) or not isinstance(g, (int, float, np.floating, np.integer)) \
                or not math.isfinite(float(g)) or float(g) < 0:
            raise InputError(f"gravity must be a finite non-negative number, got {g!r}")
        object.__setattr__(self, "gravity", float(g))

    # -- per-link arrays (read-only copies) -----------------------------------------------------
    def _array(self, name: str) -> NDArray[np.float64]:
        arr = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (self.n_links,)).copy()
        arr.setflags(write=False)
        return arr

    @property
    def lengths(self) -> NDArray[np.float64]:
        """Link lengths l (m), shape (N,)."""
        return self._array("link_length")

    @property
    def masses(self) -> NDArray[np.float64]:
        """Link masses m (kg), shape (N,)."""
        return self._array("link_mass")

    @property
    def radii(self) -> NDArray[np.float64]:
        """Link sphere radii r (m), shape (N,)."""
        return self._array("link_radius")

    @property
    def inertias(self) -> NDArray[np.float64]:
        """Link moments of inertia about their centres of mass, 0.4 m r^2 (kg m^2), shape (N,)."""
        out = 0.4 * self.masses * self.radii**2
        out.setflags(write=False)
        return out

    @property
    def k(self) -> NDArray[np.float64]:
        """Joint stiffnesses (N m/rad), shape (N,)."""
        return self._array("stiffness")

    @property
    def b(self) -> NDArray[np.float64]:
        """Joint dampings (N m s/rad), shape (N,)."""
        return self._array("damping")

    @property
    def total_mass(self) -> float:
        """Whip mass M (kg)."""
        return float(np.sum(self.masses))

    @property
    def total_length(self) -> float:
        """Whip length (m)."""
        return float(np.sum(self.lengths))

    def structure_key(self) -> str:
        """Hash of what the compiled equations depend on (N, lengths, masses, inertias, g).

        Stiffness and damping are inputs of the compiled functions, so they are not part of it.
        """
        cached = self.__dict__.get("_structure_key")
        if cached is not None:
            return cached
        key = self._compute_structure_key()
        object.__setattr__(self, "_structure_key", key)
        return key

    def _compute_structure_key(self) -> str:
        payload = json.dumps({
            "n": self.n_links,
            "l": [float.hex(v) for v in self.lengths.tolist()],
            "m": [float.hex(v) for v in self.masses.tolist()],
            "I": [float.hex(v) for v in self.inertias.tolist()],
            "g": float.hex(self.gravity),
        }, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> WhipParams:
        """A copy with some fields changed (validated again)."""
        d = {name: getattr(self, name) for name in _KEYS}
        unknown = sorted(set(changes) - set(_KEYS))
        if unknown:
            raise InputError(f"unknown whip parameter {unknown[0]!r}; "
                             f"expected one of {list(_KEYS)}")
        d.update(changes)
        return WhipParams(**d)

    # -- dict / JSON ------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The WHIP.json mapping (scalars stay scalars, per-link values are lists)."""
        out: dict[str, Any] = {"n_links": self.n_links}
        for name in _FLOAT_OR_ARRAY:
            v = getattr(self, name)
            out[name] = list(v) if isinstance(v, tuple) else v
        out["gravity"] = self.gravity
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> WhipParams:
        """Build from a WHIP.json mapping; missing keys take the defaults.

        Raises
        ------
        InputError
            For an unknown key (naming it) or an invalid value. ``identification`` is accepted
            and ignored here (see :func:`read_whip_file` to keep it).
        """
        if not isinstance(d, Mapping):
            raise InputError(f"a whip description must be a JSON object, got {type(d).__name__}")
        unknown = [key for key in d if key not in _KEYS and key != "identification"]
        if unknown:
            raise InputError(f"unknown key {unknown[0]!r} in whip description; "
                             f"allowed: {', '.join(_KEYS)}, identification")
        kwargs = {key: d[key] for key in _KEYS if key in d}
        for key, value in kwargs.items():
            if value is None:
                raise InputError(f"{key} must not be null")
        return cls(**kwargs)


@dataclass(frozen=True)
class WhipFile:
    """The content of a WHIP.json file.

    Attributes
    ----------
    params
        The whip model.
    identification
        The ``identification`` block written by ``mocapwhip identify`` (or ``None``), kept as read.
    """

    params: WhipParams
    identification: Mapping[str, Any] | None = field(default=None)


def read_whip_file(path: str | os.PathLike[str]) -> WhipFile:
    """Read WHIP.json keeping its ``identification`` block.

    Raises
    ------
    InputError
        For a missing or malformed file, an unknown key or an invalid value (with the path).
    """
    data = read_json_input(path, what="WHIP.json")
    try:
        params = WhipParams.from_dict(data)
    except InputError as exc:
        raise InputError(exc.problem, path=path) from None
    ident = data.get("identification") if isinstance(data, Mapping) else None
    if ident is not None and not isinstance(ident, Mapping):
        raise InputError("identification must be a JSON object", path=path)
    return WhipFile(params=params, identification=ident)


def load_whip(path: str | os.PathLike[str]) -> WhipParams:
    """Read the whip model from WHIP.json (the ``identification`` block is ignored).

    Raises
    ------
    InputError
        For a missing or malformed file, an unknown key or an invalid value (with the path).
    """
    return read_whip_file(path).params


def save_whip(path: str | os.PathLike[str], params: WhipParams, *,
              identification: Mapping[str, Any] | None = None) -> None:
    """Write WHIP.json atomically; ``identification`` (optional) is stored as its own block."""
    data = params.to_dict()
    if identification is not None:
        data["identification"] = dict(identification)
    with output_errors(path):
        write_json(path, data)


def resolve_whip(whip: WhipParams | str | os.PathLike[str] | None) -> WhipParams:
    """The whip a ``whip`` argument means: ``None`` -> the seed's whip (``WhipParams()``), a path
    -> :func:`load_whip`, a :class:`WhipParams` -> itself.

    Raises
    ------
    InputError
        For an unreadable or invalid WHIP.json (with the path).
    TypeError
        For anything else.
    """
    if whip is None:
        return WhipParams()
    if isinstance(whip, WhipParams):
        return whip
    if isinstance(whip, (str, os.PathLike)):
        return load_whip(whip)
    raise TypeError(f"whip must be a WhipParams, a WHIP.json path or None, got "
                    f"{type(whip).__name__}")
