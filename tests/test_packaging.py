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


def test_package_files_that_are_not_python_are_package_data():
    # a wheel carries only what package-data names (e.g. the C compiled into whip libraries)
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())
    data = conf["tool"]["setuptools"]["package-data"]
    needed = [p for p in (REPO / "mocapwhip").rglob("*")
              if p.is_file() and p.suffix in (".c", ".h", ".html", ".css", ".j2")]
    assert {"driver.c", "adjoint.c", "driver_common.h"} <= {p.name for p in needed}
    for path in needed:
        package = ".".join(path.parent.relative_to(REPO).parts)
        while package not in data and "." in package:
            package = package.rsplit(".", 1)[0]
        rel = path.relative_to(REPO.joinpath(*package.split(".")))
        assert any(rel.match(glob) for glob in data.get(package, [])), (
            f"{path.relative_to(REPO)} is not in [tool.setuptools.package-data]")
