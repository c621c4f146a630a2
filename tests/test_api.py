"""The library namespace: ``import mocapwhip as mw`` and the functions a notebook types."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import mocapwhip as mw

REPO = Path(__file__).resolve().parents[1]


def test_import_is_cheap():
    code = ("import sys, mocapwhip; heavy = {'casadi', 'numba', 'matplotlib', 'scipy', 'pandas'}; "
            "print(sorted(heavy & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=REPO, env={"PYTHONPATH": str(REPO), "PATH": ""})
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(("name", "module", "attr"), [
    ("ingest_file", "mocapwhip.ingest.pipeline", "ingest_file"),
    ("read_trial", "mocapwhip.ingest.trial", "read_trial"),
    ("fit_handle", "mocapwhip.fitting", "fit_handle"),
    ("identify_whip", "mocapwhip.identification", "identify_whip"),
    ("WhipParams", "mocapwhip.whip", "WhipParams"),
    ("load_whip", "mocapwhip.whip", "load_whip"),
    ("simulate", "mocapwhip.whip", "simulate"),
    ("optimize_target", "mocapwhip.planning", "optimize_target"),
    ("run_hitmap", "mocapwhip.planning", "run_hitmap"),
    ("retarget", "mocapwhip.robot", "retarget_strategy"),
    ("build_report", "mocapwhip.reports", "build_report"),
    ("analyze", "mocapwhip.pipeline", "analyze"),
])
def test_every_name_is_the_library_function(name, module, attr):
    import importlib

    assert getattr(mw, name) is getattr(importlib.import_module(module), attr)
    assert name in mw.__all__ and name in dir(mw)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="has no attribute 'fit'"):
        mw.fit  # noqa: B018


def test_the_default_whip_is_the_seeds():
    w = mw.WhipParams()
    assert (w.n_links, float(w.k[0]), float(w.b[0])) == (20, 0.05, 0.005)
    assert w.total_length == pytest.approx(1.0) and w.total_mass == pytest.approx(0.2)
