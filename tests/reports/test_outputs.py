"""Output checks of the report and the recordings, and the loaders' errors for bad files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mocapwhip.errors import InputError
from mocapwhip.reports.outputs import (check_outputs, check_results_outputs, check_writable,
                                       results_inputs)
from mocapwhip.reports.results import check_results_folder
from mocapwhip.robot.export import read_robot_export
from mocapwhip.whip import read_whip_file as load_whip_record
from mocapwhip.whip.files import read_sim_csv as load_sim

from reports_synthetic import build_results

PNG = b"\x89PNG\r\n\x1a\n" + bytes(32)


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_check_writable_leaves_nothing_behind(tmp_path):
    out = tmp_path / "a" / "b" / "r.html"
    assert check_writable(out) == out
    assert _listing(tmp_path) == []  # the probe file is removed, no folder created
    with pytest.raises(InputError, match=r"/proc/x\.rrd: cannot write"):
        check_writable("/proc/x.rrd")
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is not a folder"):
        check_writable(tmp_path / "f" / "deeper" / "x.pdf")


def test_check_outputs(tmp_path):
    inp = tmp_path / "in.csv"
    inp.write_text("t\n0\n")
    check_outputs([tmp_path / "o1", None, tmp_path / "o2"], inputs=[inp, None])
    with pytest.raises(InputError, match=r"in\.csv: is an input"):
        check_outputs([inp], inputs=[inp])
    with pytest.raises(InputError, match="two outputs"):
        check_outputs([tmp_path / "o", tmp_path / "." / "o"])
    with pytest.raises(InputError, match="is a folder"):
        check_outputs([tmp_path])
    assert _listing(tmp_path) == ["in.csv"]


def test_results_inputs_and_stage_folders(tmp_path, rng):
    root = tmp_path / "R"
    build_results(root, rng, parts=("fits", "whip", "sims"))
    files = {str(p.relative_to(root)) for p in results_inputs(root)}
    assert files == {"whip.json", "fits/strike01.json", "fits/prep01.json",
                     "sims/strike01.csv", "sims/prep01.csv"}
    check_results_outputs(root, [root / "report.html", tmp_path / "elsewhere.pdf", None])
    # inside a stage folder, even one that does not exist yet, and through "..": refused
    for bad in (root / "fits" / "new.html", root / "hitmap" / "r.pdf",
                root / "whip.json", root / "x" / ".." / "sims" / "r.html"):
        with pytest.raises(InputError, match="results folder|is an input"):
            check_results_outputs(root, [bad])
    link = tmp_path / "link.html"
    os.symlink(root / "whip.json", link)
    with pytest.raises(InputError, match=r"link\.html: is an input"):
        check_results_outputs(root, [link])


def test_check_results_folder(tmp_path):
    f = tmp_path / "f.json"
    f.write_text("{}")
    with pytest.raises(InputError, match="is a file, not a results folder"):
        check_results_folder(f)
    with pytest.raises(InputError, match="results folder not found"):
        check_results_folder(tmp_path / "missing")
    assert check_results_folder(tmp_path) == tmp_path


def test_loaders_binary_and_folders(tmp_path):
    png = tmp_path / "image.png"
    png.write_bytes(PNG)
    with pytest.raises(InputError, match=r"image\.png: not a ROBOT\.csv: binary"):
        read_robot_export(png, None)
    with pytest.raises(InputError, match=r"image\.png: not a ROBOT\.json: binary"):
        read_robot_export(None, png)
    with pytest.raises(InputError, match=r"image\.png: not a WHIP\.json: binary"):
        load_whip_record(png)
    with pytest.raises(InputError, match=r"image\.png: not a SIM\.csv: binary"):
        load_sim(png)
    for fn in (load_whip_record, load_sim, lambda p: read_robot_export(p, None)):
        with pytest.raises(InputError, match="is a folder, not a file"):
            fn(tmp_path)
    with pytest.raises(InputError, match="file not found"):
        load_whip_record(tmp_path / "nope.json")


def test_build_report_checks_outputs_before_loading(tmp_path, rng, monkeypatch):
    import mocapwhip.reports.report as report_mod
    from mocapwhip.reports import build_report

    root = tmp_path / "R"
    build_results(root, rng, parts=("ingest",))
    monkeypatch.setattr(report_mod, "load_results",
                        lambda *a, **k: pytest.fail("loaded before checking the outputs"))
    before = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    with pytest.raises(InputError, match=r"strike01\.parquet: is inside the results folder"):
        build_report(root, html=root / "ingest" / "strike01.parquet", pdf=False)
    with pytest.raises(InputError, match=r"report\.pdf: is a folder"):
        (root / "report.pdf").mkdir()
        build_report(root)  # default html is fine, default pdf is a folder
    assert {p: p.read_bytes() for p in root.rglob("*") if p.is_file()} == before


def test_session_recording_refuses_stage_outputs(tmp_path, rng, monkeypatch):
    import mocapwhip.reports.results as results_mod
    from mocapwhip.reports import write_session_recording

    root = tmp_path / "R"
    build_results(root, rng, parts=("ingest",))
    monkeypatch.setattr(results_mod, "load_results",
                        lambda *a, **k: pytest.fail("loaded before checking the output"))
    pq = root / "ingest" / "strike01.parquet"
    data = pq.read_bytes()
    with pytest.raises(InputError, match=r"strike01\.parquet: is inside"):
        write_session_recording(root, out=pq)
    with pytest.raises(InputError, match="is a file, not a results folder"):
        write_session_recording(pq, out=tmp_path / "s.rrd")
    assert pq.read_bytes() == data and not (tmp_path / "s.rrd").exists()
