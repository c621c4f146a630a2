"""Shared fixtures: a seeded RNG and the location of the real QTM exports."""

from __future__ import annotations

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
