"""The resume ledger of ``mocapwhip analyze``: which units of work are done, and on what.

Every unit of work (one trial's ingest, fit, simulation, export; the identification; the hit
map; the report) is recorded under a key (``"fit/trial01"``) with a fingerprint of its inputs
(SHA-256 over the package version, the options and the contents of the input files) and the
SHA-256 of every output. A unit is fresh when its fingerprint is the same and every output is
still there unchanged. The ledger is kept in ``DIR/session.json`` under ``ledger``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .. import __version__
from .._io import read_json
from ..errors import InputError

__all__ = ["Ledger", "fingerprint", "sha256_file"]


def sha256_file(path: Path) -> str:
    """SHA-256 (hex) of a file's contents."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fingerprint(files: Iterable[Path], options: Mapping[str, Any]) -> str:
    """SHA-256 over the input files' names and contents, the options and the package version."""
    h = hashlib.sha256()
    h.update(__version__.encode())
    h.update(json.dumps(options, sort_keys=True, default=str).encode())
    for p in files:
        h.update(p.name.encode())
        h.update(sha256_file(p).encode() if p.exists() else b"<missing>")
    return h.hexdigest()


class Ledger:
    """Which units of work are done, keyed by name, with input and output hashes.

    Parameters
    ----------
    out_dir
        The results folder; output paths are recorded relative to it.
    resume
        Read the previous ledger from ``out_dir/session.json`` (else start empty).
    """

    def __init__(self, out_dir: Path, *, resume: bool) -> None:
        self.out_dir = out_dir
        self.previous: dict[str, Any] = {}
        if resume and (out_dir / "session.json").exists():
            try:
                prev = read_json(out_dir / "session.json")
                if isinstance(prev, Mapping) and isinstance(prev.get("ledger"), Mapping):
                    self.previous = dict(prev["ledger"])
            except InputError:
                self.previous = {}
        self.current: dict[str, Any] = {}

    def fresh(self, key: str, inputs: str) -> dict[str, Any] | None:
        """The previous record of ``key`` if its inputs and outputs are unchanged, else None.

        A fresh record is carried over into the current ledger.
        """
        rec = self.previous.get(key)
        if not isinstance(rec, Mapping) or rec.get("inputs") != inputs:
            return None
        for rel, digest in rec.get("outputs", {}).items():
            p = self.out_dir / rel
            if not p.exists() or sha256_file(p) != digest:
                return None
        self.current[key] = dict(rec)
        return dict(rec)

    def record(self, key: str, inputs: str, outputs: Iterable[Path],
               info: Mapping[str, Any] | None = None) -> None:
        """Record ``key`` as done on ``inputs``, with the hashes of its existing ``outputs``."""
        self.current[key] = {
            "inputs": inputs,
            "outputs": {str(p.relative_to(self.out_dir)): sha256_file(p) for p in outputs
                        if p.exists()},
            "info": dict(info or {}),
        }

    def pending(self, key: str, inputs: str) -> bool:
        """Mark ``key`` as started on ``inputs``; whether a previous start had the same inputs.

        Used by long units (the hit map) that continue an interrupted run only when it was
        started with the same inputs.
        """
        prev = self.previous.get(key, {})
        same = isinstance(prev, Mapping) and prev.get("pending") == inputs
        self.current[key] = {"pending": inputs}
        return same
