"""The package list in pyproject.toml must name every subpackage, or a normal install breaks."""

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())
    listed = set(conf["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts)
             for p in (REPO / "mocapwhip").rglob("__init__.py")}
    missing = found - listed
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {sorted(missing)}"
    assert "mocapwhip.sample_data" in listed
    assert conf["tool"]["setuptools"]["package-dir"]["mocapwhip.sample_data"] == "sample_data"


def test_console_script_points_at_cli_main():
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert conf["project"]["scripts"]["mocapwhip"] == "mocapwhip.cli:main"
    from mocapwhip.cli import main
    assert callable(main)
