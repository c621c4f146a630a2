"""Shared fixtures: a seeded RNG and the location of the real QTM exports."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_QTM = REPO.parent / "shared" / "qtm"


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded random generator: every test that draws numbers uses this."""
    return np.random.default_rng(20261214)


@pytest.fixture
def shared_qtm() -> Path:
    """``../shared/qtm`` beside the repository; tests using it are skipped when it is absent."""
    if not SHARED_QTM.is_dir():
        pytest.skip("../shared/qtm is not present")
    return SHARED_QTM
