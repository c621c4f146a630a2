"""Bad input to ``mocapwhip view`` and ``mocapwhip report``: one ``error:`` line, exit 2,
nothing written, every input unchanged (sha256 of the whole folder before and after).

The output checks must fire before any trial is read or any report is built: the loaders are
replaced by functions that fail the test when called.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

from mocapwhip.cli import main

from reports_synthetic import build_results

PNG = b"\x89PNG\r\n\x1a\n" + bytes(32)


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small synthetic results folder (trials, fits, sims, robot export, whip), built once."""
    root = tmp_path_factory.mktemp("bad_reports") / "R"
    build_results(root, np.random.default_rng(20261214),
                  parts=("ingest", "fits", "sims", "robot", "whip"))
    return root


def _snapshot(*folders: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            if p.is_file() and not p.is_symlink():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
            elif p.is_symlink() or p.is_dir():
                out[str(p)] = "link" if p.is_symlink() else "dir"
    return out


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str], names: str,
             *folders: Path) -> str:
    """Run ``argv``; assert exit 2, one ``error:`` line naming ``names``, no change on disk."""
    before = _snapshot(*folders)
    rc = main(argv)
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 2, cap.err
    assert len(lines) == 1 and lines[0].startswith("error: "), cap.err
    assert names in lines[0], lines[0]
    assert "Traceback" not in cap.err and cap.out == ""
    assert _snapshot(*folders) == before  # nothing written, nothing replaced
    return lines[0]


@pytest.fixture
def no_loading(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if a trial is read or a report/recording is built."""
    def boom(*a: object, **k: object) -> None:
        raise AssertionError("work started before the output was checked")

    import mocapwhip.ingest.trial as trial_mod
    import mocapwhip.reports.report as report_mod
    import mocapwhip.reports.rerun_log as rerun_mod

    monkeypatch.setattr(trial_mod, "read_trial", boom)
    monkeypatch.setattr(report_mod, "load_results", boom)
    monkeypatch.setattr(report_mod, "assemble", boom)
    monkeypatch.setattr(rerun_mod, "load_results", boom, raising=False)


# -- view -----------------------------------------------------------------------------------
def _view(results: Path, *extra: str) -> list[str]:
    return ["view", str(results / "ingest" / "strike01.parquet"),
            "--sim", str(results / "sims" / "strike01.csv"),
            "--robot", str(results / "robot" / "strike01.csv"),
            "--whip", str(results / "whip.json"), *extra]


@pytest.mark.parametrize("target", ["ingest/strike01.parquet", "ingest/strike01.json",
                                    "sims/strike01.csv", "robot/strike01.csv",
                                    "robot/strike01.json", "whip.json"])
def test_view_refuses_an_output_that_is_an_input(results, target, capsys, no_loading):
    out = results / target
    line = _refused(_view(results, "--rrd", str(out)), capsys, str(out), results)
    assert "is an input" in line


def test_view_trial_alone_rrd_equal_to_trial(results, capsys, no_loading):
    trial = results / "ingest" / "strike01.parquet"
    line = _refused(["view", str(trial), "--rrd", str(trial)], capsys, str(trial), results)
    assert "is an input" in line


def test_view_refuses_a_link_to_the_trial(results, tmp_path, capsys, no_loading):
    link = tmp_path / "alias.rrd"
    os.symlink(results / "ingest" / "strike01.parquet", link)
    _refused(["view", str(results / "ingest" / "strike01.parquet"), "--rrd", str(link)],
             capsys, str(link), results, tmp_path)


def test_view_rrd_is_a_folder(results, tmp_path, capsys, no_loading):
    (tmp_path / "adir").mkdir()
    line = _refused(_view(results, "--rrd", str(tmp_path / "adir")), capsys,
                    str(tmp_path / "adir"), results, tmp_path)
    assert "is a folder" in line and ".tmp" not in line


def test_view_rrd_unwritable(results, capsys, no_loading):
    line = _refused(_view(results, "--rrd", "/proc/v.rrd"), capsys, "/proc/v.rrd", results)
    assert "cannot write" in line and ".tmp" not in line


def test_view_rrd_below_a_regular_file(results, tmp_path, capsys, no_loading):
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "afile" / "v.rrd"
    line = _refused(_view(results, "--rrd", str(out)), capsys, str(out), results, tmp_path)
    assert "not a folder" in line


@pytest.mark.parametrize("option", ["--robot", "--whip", "--sim"])
def test_view_binary_side_input(results, tmp_path, option, capsys):
    bad = tmp_path / "image.png"
    bad.write_bytes(PNG)
    argv = ["view", str(results / "ingest" / "strike01.parquet"), option, str(bad),
            "--rrd", str(tmp_path / "o.rrd")]
    line = _refused(argv, capsys, str(bad), results, tmp_path)
    assert "binary or non-UTF-8" in line


@pytest.mark.parametrize("option", ["--robot", "--whip", "--sim", None])
def test_view_folder_as_input(results, tmp_path, option, capsys, no_loading):
    adir = tmp_path / "adir"
    adir.mkdir()
    trial = str(adir) if option is None else str(results / "ingest" / "strike01.parquet")
    argv = ["view", trial, *([option, str(adir)] if option else []),
            "--rrd", str(tmp_path / "o.rrd")]
    line = _refused(argv, capsys, str(adir), results, tmp_path)
    assert "is a folder, not a file" in line


def test_view_robot_json_beside_is_binary(results, tmp_path, capsys):
    csv = tmp_path / "rob.csv"
    csv.write_bytes((results / "robot" / "strike01.csv").read_bytes())
    (tmp_path / "rob.json").write_bytes(PNG)
    argv = ["view", str(results / "ingest" / "strike01.parquet"), "--robot", str(csv),
            "--rrd", str(tmp_path / "o.rrd")]
    line = _refused(argv, capsys, str(tmp_path / "rob.json"), results, tmp_path)
    assert "binary or non-UTF-8" in line


# -- report ---------------------------------------------------------------------------------
def test_report_on_a_file(tmp_path, capsys):
    f = tmp_path / "handle.csv"
    f.write_text("t,x,z\n0,0,0\n")
    line = _refused(["report", str(f)], capsys, str(f), tmp_path)
    assert "is a file, not a results folder" in line


@pytest.mark.parametrize("target", ["ingest/strike01.parquet", "ingest/new.html",
                                    "fits/strike01.json", "sims/x.html", "robot/strike01.csv",
                                    "hitmap/report.html", "whip.json"])
def test_report_refuses_outputs_among_its_inputs(results, target, capsys, no_loading):
    out = results / target
    _refused(["report", str(results), "--html", str(out), "--no-pdf"], capsys, str(out),
             results)
    _refused(["report", str(results), "--pdf", str(out), "--no-html"], capsys, str(out),
             results)


def test_report_refuses_a_link_to_an_input(results, tmp_path, capsys, no_loading):
    link = tmp_path / "report.html"
    os.symlink(results / "fits" / "strike01.json", link)
    _refused(["report", str(results), "--html", str(link), "--no-pdf"], capsys, str(link),
             results, tmp_path)


def test_report_html_and_pdf_the_same_file(results, tmp_path, capsys, no_loading):
    out = tmp_path / "r.out"
    line = _refused(["report", str(results), "--html", str(out), "--pdf", str(out)], capsys,
                    str(out), results, tmp_path)
    assert "two outputs" in line


def test_report_output_is_a_folder(results, tmp_path, capsys, no_loading):
    (tmp_path / "emptyd").mkdir()
    out = tmp_path / "emptyd"
    line = _refused(["report", str(results), "--html", str(out), "--no-pdf"], capsys,
                    str(out), results, tmp_path)
    assert "is a folder" in line and ".tmp" not in line


def test_report_output_unwritable(results, capsys, no_loading):
    line = _refused(["report", str(results), "--html", "/proc/r.html", "--no-pdf"], capsys,
                    "/proc/r.html", results)
    assert "cannot write" in line and ".tmp" not in line


def test_report_output_below_a_regular_file(results, tmp_path, capsys, no_loading):
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "x.pdf"
    line = _refused(["report", str(results), "--pdf", str(out), "--no-html"], capsys,
                    str(out), results, tmp_path)
    assert "not a folder" in line


def test_report_default_pdf_checked_with_html(results, tmp_path, capsys, no_loading):
    # a good --html does not let a bad (default) PDF through: both are checked first
    (results / "report.pdf").mkdir()
    try:
        _refused(["report", str(results), "--html", str(tmp_path / "ok.html")], capsys,
                 str(results / "report.pdf"), results, tmp_path)
        assert not (tmp_path / "ok.html").exists()
    finally:
        (results / "report.pdf").rmdir()
