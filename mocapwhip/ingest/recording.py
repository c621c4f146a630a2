"""The :class:`Recording`: marker samples exactly as an export holds them, in SI units.

Readers (:mod:`.qtm_tsv`, :mod:`.c3d`) return a recording; :mod:`.pipeline` smooths it into a
:class:`~mocapwhip.ingest.trial.Trial`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Recording"]


@dataclass(frozen=True)
class Recording:
    """Marker samples of one export (lab frame, SI units).

    Attributes
    ----------
    source
        The file read.
    format
        ``"qtm_tsv"``, ``"qtm_tsv_6d"`` (rigid bodies) or ``"c3d"``.
    markers
        Marker names in column order (unique).
    frame
        (n,) int: the file's own frame numbers (1, 2, ... when the file has none).
    time
        (n,) s, ``time[k] = time[0] + (frame[k] - frame[0]) / frequency_hz``.
    frequency_hz
        Marker sampling frequency (Hz), > 0.
    positions
        (n, m, 3) positions as recorded (m), NaN where the marker was missing.
    header
        JSON-ready metadata from the file (QTM header keys, events, ...).
    notes
        Things worth telling the user that are not errors (e.g. a marker missing in every frame).
    rotations
        Rigid bodies (6DOF exports): member name -> (n, 3, 3) rotation matrices (columns: the
        body's axes in the lab frame), NaN where missing; the body's origin is its position.
    """

    source: Path
    format: str
    markers: tuple[str, ...]
    frame: NDArray[np.int64]
    time: NDArray[np.float64]
    frequency_hz: float
    positions: NDArray[np.float64]
    header: Mapping[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    rotations: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = int(np.asarray(self.frame).shape[0])
        m = len(self.markers)
        pos = np.asarray(self.positions, dtype=float)
        if pos.shape != (n, m, 3):
            raise ValueError(f"positions: expected shape ({n}, {m}, 3), got {pos.shape}")
        if np.asarray(self.time).shape != (n,):
            raise ValueError(f"time: expected shape ({n},), got {np.asarray(self.time).shape}")
        for name, arr in (("frame", np.asarray(self.frame, dtype=np.int64)),
                          ("time", np.asarray(self.time, dtype=float)), ("positions", pos)):
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "markers", tuple(self.markers))
        object.__setattr__(self, "source", Path(self.source))
        object.__setattr__(self, "header", MappingProxyType(dict(self.header)))
        object.__setattr__(self, "notes", tuple(self.notes))
        rots = {}
        for name, r in self.rotations.items():
            arr = np.array(r, dtype=float)
            if name not in self.markers or arr.shape != (n, 3, 3):
                raise ValueError(f"rotations[{name!r}]: expected a member with shape ({n}, 3, 3),"
                                 f" got {arr.shape}")
            arr.setflags(write=False)
            rots[name] = arr
        object.__setattr__(self, "rotations", MappingProxyType(rots))

    @property
    def n_frames(self) -> int:
        return int(self.frame.shape[0])

    @property
    def missing(self) -> NDArray[np.bool_]:
        """(n, m) bool: the marker has no sample in the frame."""
        return ~np.all(np.isfinite(self.positions), axis=2)
