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
