"""Fixtures of the report tests: the synthetic results folder of :mod:`reports_synthetic`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reports_synthetic import TrialTruth, build_results

@pytest.fixture
def results_dir(tmp_path: Path, rng: np.random.Generator) -> tuple[Path, dict[str, TrialTruth]]:
    """A complete synthetic results folder and its truth."""
    root = tmp_path / "results"
    return root, build_results(root, rng)


@pytest.fixture(scope="session")
def built_report(tmp_path_factory: pytest.TempPathFactory):
    """The full synthetic folder with its report built once per session (the slow part, shared)."""
    from mocapwhip.reports import build_report

    root = tmp_path_factory.mktemp("report") / "results"
    truth = build_results(root, np.random.default_rng(20261214))
    out = build_report(root)
    return root, truth, out


