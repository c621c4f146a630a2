"""The README's "In a notebook" example runs on the bundled sample session."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_notebook_example_runs(capsys):
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## In a notebook", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("prepare_strike fit RMSE")  # the sample's trial 02 prepares
    assert "passes: True" in out[1]
    assert "limits passed: True" in out[3]
    ident = namespace["ident"]
    # the sample session was made with k = 0.05, b = 0.005 (sample_data/truth.json)
    assert ident.params.k[1] == pytest.approx(0.05, rel=0.1)
    assert ident.tip_error_mean_m < 0.05
