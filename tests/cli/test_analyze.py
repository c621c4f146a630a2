"""``mocapwhip analyze`` on the command line (in-process, slow stages replaced by stand-ins)."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import pytest

import mocapwhip.analysis as A
import mocapwhip.analysis.stages as S
import mocapwhip.pipeline as P
from mocapwhip.cli import main
from mocapwhip.errors import InputError

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_data"
TRUTH = {t["name"]: t for t in json.loads((SAMPLE / "truth.json").read_text())["trials"]}


@dataclass(frozen=True)
class _FakeIdentification:
    params: object
    names: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"tip_error_mean_m": 0.003, "passes_5cm": True,
                "trials": [{"trial": n, "tip_error_mean_m": 0.003, "passes_5cm": True}
                           for n in self.names]}


@pytest.fixture
def quick(monkeypatch):
    """`analyze` with identification, report and recording replaced by quick stand-ins."""
    from mocapwhip._io import write_bytes, write_text
    from mocapwhip.whip import WhipParams

    def identify(trials, **kw):
        return _FakeIdentification(WhipParams(stiffness=0.05, damping=0.005),
                                   tuple(t.name for t in trials))

    table = P.replace_stage(P.STAGE_TABLE, "identify",
                            partial(S.run_identify, identify=identify))
    table = P.replace_stage(table, "report", partial(
        S.run_report, report=lambda d: (write_text(d / "report.html", "<html/>"), None),
        record=lambda d: write_bytes(d / "session.rrd", b"rrd")))
    monkeypatch.setattr(A, "analyze", partial(A.analyze, stages=table))


def _session(tmp: Path, names: list[str]) -> Path:
    src = tmp / "session"
    src.mkdir()
    for n in names:
        shutil.copy(SAMPLE / f"{n}.tsv", src)
    return src


def test_analyze_prints_the_summary(tmp_path: Path, quick, capsys) -> None:
    src = _session(tmp_path, ["trial02", "trial03"])
    out = tmp_path / "res"
    assert main(["analyze", str(src), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    lines = cap.out.splitlines()
    row = {ln.split()[0]: ln.split() for ln in lines if ln.startswith("trial0")}
    assert row["trial02"][1] == TRUTH["trial02"]["strategy"] == "prepare_strike"
    assert row["trial03"][1] == TRUTH["trial03"]["strategy"] == "strike"
    assert any("passes the 5 cm check" in ln for ln in lines)
    assert f"report: {out / 'report.html'}" in lines
    assert "[1/7] ingest" in cap.err and "[7/7] report" in cap.err   # progress on stderr
    assert "[1/7]" not in cap.out
    assert json.loads((out / "session.json").read_text())["trials"][0]["name"] == "trial02"
    # resume: same summary, nothing recomputed
    assert main(["analyze", str(src), "--out", str(out), "--resume"]) == 0
    again = capsys.readouterr().out.splitlines()
    assert [ln for ln in again if ln.startswith("trial0")] == \
        [ln for ln in lines if ln.startswith("trial0")]


def test_missing_input_folder_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nowhere"
    assert main(["analyze", str(missing), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {missing}: session folder not found"]


def test_no_exports_is_exit_2(tmp_path: Path, capsys) -> None:
    assert main(["analyze", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {tmp_path}: no QTM exports (*.tsv, *.c3d) in the session folder"


def test_an_unreadable_trial_gives_exit_2_and_the_others_are_analysed(tmp_path: Path, quick,
                                                                      capsys) -> None:
    src = _session(tmp_path, ["trial01"])
    (src / "broken.tsv").write_text("NO_OF_FRAMES\tmany\r\n")
    assert main(["analyze", str(src), "--out", str(tmp_path / "o")]) == 2
    out = capsys.readouterr().out
    assert "problem: ingest:" in out and "broken.tsv" in out
    assert any(ln.startswith("trial01") and "strike" in ln for ln in out.splitlines())


def test_bad_max_gap_is_exit_2(tmp_path: Path, capsys) -> None:
    assert main(["analyze", str(tmp_path), "--out", str(tmp_path / "o"),
                 "--max-gap", "-1"]) == 2
    assert "--max-gap must be a non-negative number" in capsys.readouterr().err


def test_default_input_is_the_bundled_session(tmp_path: Path, monkeypatch, capsys) -> None:
    seen = {}

    def fake(input_dir, out_dir, **kw):
        seen["input"] = P.default_session_dir() if input_dir is None else input_dir
        raise InputError("stop here")

    monkeypatch.setattr(A, "analyze", fake)
    assert main(["analyze", "--out", str(tmp_path / "o")]) == 2
    assert (Path(seen["input"]) / "truth.json").exists()


def test_roles_name_the_markers_of_a_qtm_default_export(tmp_path: Path, quick, capsys) -> None:
    from mocapwhip.ingest import read_recording
    from mocapwhip.synth import write_qtm_tsv

    rec = read_recording(SAMPLE / "trial05.tsv")
    new = {m: f"New {k:04d}" for k, m in enumerate(rec.markers)}
    src = tmp_path / "session"
    src.mkdir()
    write_qtm_tsv(src / "trial05.tsv", list(new.values()), rec.positions,
                  frequency_hz=rec.frequency_hz)
    out = tmp_path / "res"
    assert main(["analyze", str(src), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert ('problem: fit: trial \'trial05\' has no marker or role \'handle\'' in printed
            and 'choose the handle marker with --roles ROLES.toml (handle = "New 0000")'
            in printed)
    roles = tmp_path / "ROLES.toml"
    links = ", ".join(f'"{new[f"W{k:02d}"]}"' for k in range(1, 21))
    roles.write_text(f'[roles]\nhandle = "{new["handle"]}"\ntarget = "{new["target"]}"\n'
                     f'links = [{links}]\n')
    assert main(["analyze", str(src), "--out", str(out), "--roles", str(roles)]) == 0
    row = next(ln.split() for ln in capsys.readouterr().out.splitlines()
               if ln.startswith("trial05"))
    assert row[1] == TRUTH["trial05"]["strategy"] == "prepare_strike"


def test_a_missing_roles_file_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    src = _session(tmp_path, ["trial01"])
    missing = tmp_path / "ROLES.toml"
    assert main(["analyze", str(src), "--out", str(tmp_path / "o"), "--roles",
                 str(missing)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == \
        [f"error: {missing}: roles TOML file not found"]


def test_a_capture_is_split_into_strikes_unless_split_none(tmp_path: Path, quick,
                                                          capsys) -> None:
    src = _session(tmp_path, ["trial07"])
    assert main(["analyze", str(src), "--out", str(tmp_path / "a")]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [ln.split()[:2] for ln in lines if ln.startswith("trial07")]
    assert rows == [["trial07-1", "strike"], ["trial07-2", "prepare_strike"],
                    ["trial07-3", "prepare_strike"]]
    (cap,) = [ln for ln in lines if ln.startswith("capture ")]
    assert cap.startswith("capture trial07: 3 strikes (0.")
    assert cap.endswith(" s): trial07-1, trial07-2, trial07-3")
    assert main(["analyze", str(src), "--out", str(tmp_path / "b"), "--split", "none"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines if ln.startswith("trial07")] == ["trial07"]
    assert not any(ln.startswith("capture ") for ln in lines)
