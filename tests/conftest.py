"""Shared fixtures: a seeded RNG and the location of the real QTM exports; the run's compiled-code
cache in a temporary folder."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _find_shared_qtm() -> Path | None:
    """``shared/qtm`` in the nearest folder above the repository that has one."""
    for up in REPO.parents:
        if (up / "shared" / "qtm").is_dir():
            return up / "shared" / "qtm"
    return None


SHARED_QTM = _find_shared_qtm()
_RUN_CACHE: list[str] = []


def pytest_configure(config: pytest.Config) -> None:
    """Every compiled-code cache of the run (the whip engine's, identification's, numba's, the
    planner's kept libraries) goes to one temporary folder, shared by the xdist workers (they
    inherit the variable) and removed at the end, never the user's cache. A
    ``MOCAPWHIP_CACHE_DIR`` set by the caller is respected (to reuse compiled models)."""
    if "MOCAPWHIP_CACHE_DIR" in os.environ or hasattr(config, "workerinput"):
        return
    folder = tempfile.mkdtemp(prefix="mocapwhip-test-cache-")
    os.environ["MOCAPWHIP_CACHE_DIR"] = folder
    _RUN_CACHE.append(folder)


def pytest_unconfigure(config: pytest.Config) -> None:
    for folder in _RUN_CACHE:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded random generator: every test that draws numbers uses this."""
    return np.random.default_rng(20261214)


@pytest.fixture
def shared_qtm() -> Path:
    """``shared/qtm`` above the repository; tests using it are skipped when it is absent."""
    if SHARED_QTM is None:
        pytest.skip("no shared/qtm folder above the repository")
    return SHARED_QTM
