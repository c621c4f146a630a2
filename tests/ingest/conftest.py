"""Fixtures of the ingest tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from ingest_synth import tsv_text


@pytest.fixture
def write_tsv(tmp_path: Path):
    def _write(name: str, *args, **kwargs) -> Path:
        p = tmp_path / name
        p.write_bytes(tsv_text(*args, **kwargs).encode())
        return p
    return _write


@pytest.fixture
def shared_qtm() -> Path:
    """The real QTM exports: ``shared/qtm`` in a folder above the repository (the nearest one);
    tests using it are skipped when there is none."""
    here = Path(__file__).resolve()
    for up in here.parents[2:]:
        if (up / "shared" / "qtm").is_dir():
            return up / "shared" / "qtm"
    pytest.skip("no shared/qtm folder above the repository")
