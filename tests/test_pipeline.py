"""Tests of the session pipeline (mocapwhip.pipeline.analyze).

The end-to-end test runs every real stage on a reduced copy of the bundled sample session (one
trial of each strategy) and checks the values against ``truth.json``. The orchestration tests
(resume, unavailable stages, bad input) replace the slow stages (identification, report,
recording) with quick stand-ins so that they test the bookkeeping, not the stages.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import mocapwhip.pipeline as P
from mocapwhip.errors import InputError

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
TRUTH = json.loads((SAMPLE / "truth.json").read_text())
TRUE = {t["name"]: t for t in TRUTH["trials"]}


def _copy(tmp: Path, names: list[str]) -> Path:
    src = tmp / "session"
    src.mkdir()
    for n in names:
        shutil.copy(SAMPLE / f"{n}.tsv", src / f"{n}.tsv")
    return src


# -- quick stand-ins for the slow stages -------------------------------------------------------
def _fake_identify(trial_paths, out_path):
    from mocapwhip.whip import WhipParams, save_whip

    ident = {"tip_error_mean_m": 0.002, "passes_5cm": True,
             "trials": [{"trial": Path(p).stem, "tip_error_mean_m": 0.002, "passes_5cm": True}
                        for p in trial_paths]}
    save_whip(out_path, WhipParams(stiffness=0.05, damping=0.005), identification=ident)
    _fake_identify.calls += 1
    return json.loads(Path(out_path).read_text())


def _fake_report(results_dir):
    from mocapwhip._io import write_text

    s = json.loads((results_dir / "session.json").read_text())
    names = " ".join(t["name"] for t in s["trials"])
    return write_text(results_dir / "report.html", f"<html>{names}</html>"), None


def _fake_recording(results_dir, out, names):
    from mocapwhip._io import write_bytes

    return write_bytes(out, b"rrd " + " ".join(names).encode())


@pytest.fixture
def quick(monkeypatch):
    _fake_identify.calls = 0
    monkeypatch.setattr(P, "_identify", _fake_identify)
    monkeypatch.setattr(P, "_report", _fake_report)
    monkeypatch.setattr(P, "_recording", _fake_recording)
    return _fake_identify


# -- pieces ------------------------------------------------------------------------------------
def test_default_session_is_the_bundled_sample() -> None:
    d = P.default_session_dir()
    assert (d / "truth.json").exists()
    files, notes = P.find_session_files(d)
    assert sorted(files) == sorted(TRUE)
    assert all(p.suffix == ".tsv" for p in files.values())   # TSV preferred over the C3D
    assert notes == ["trial01.c3d: same trial as trial01.tsv, which is used"]


def test_find_session_files_rejects_bad_input(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="session folder not found"):
        P.find_session_files(tmp_path / "nope")
    with pytest.raises(InputError, match=r"no QTM exports \(\*\.tsv, \*\.c3d\)"):
        P.find_session_files(tmp_path)
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(InputError, match="not a QTM export"):
        P.find_session_files(tmp_path / "notes.txt")


def test_closest_approach_closed_form() -> None:
    t = np.linspace(0.0, 2.0, 21)
    tip = np.stack([np.full_like(t, 0.5), -0.5 * t], axis=1)     # falling along x = 0.5
    d, tm = P.closest_approach(t, tip, (0.47, -0.6123))
    assert d == pytest.approx(0.03, abs=1e-12) and tm == pytest.approx(1.2246, abs=1e-12)


def test_bad_options(tmp_path: Path) -> None:
    src = _copy(tmp_path, ["trial01"])
    with pytest.raises(InputError, match="hitmap must be"):
        P.analyze(src, tmp_path / "out", hitmap="huge")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="no such trial"):
        P.analyze(src, tmp_path / "out", trials=["trial09"])


# -- orchestration -------------------------------------------------------------------------------
def test_resume_recomputes_only_what_changed(tmp_path: Path, quick) -> None:
    src = _copy(tmp_path, ["trial01", "trial06"])
    out = tmp_path / "out"
    first = P.analyze(src, out, log=None)
    assert [s.status for s in first.stages] == ["done", "done", "done", "done", "done",
                                                 "skipped", "done"]
    assert quick.calls == 1
    sim_before = (out / "sims" / "trial01.csv").read_bytes()
    again = P.analyze(src, out, resume=True, log=None)
    assert {s.name: s.status for s in again.stages} == {
        "ingest": "reused", "fit": "reused", "identify": "reused", "simulate": "reused",
        "retarget": "reused", "hitmap": "skipped", "report": "reused"}
    assert quick.calls == 1
    assert [t.to_dict() for t in again.trials] == [t.to_dict() for t in first.trials]
    # change one input: that trial is redone, and whatever depends on all trials
    lines = (src / "trial06.tsv").read_bytes().split(b"\r\n")
    i = next(k for k, ln in enumerate(lines) if ln.startswith(b"1\t0.00000\t"))
    fields = lines[i].split(b"\t")
    fields[2] = b"%.3f" % (float(fields[2]) + 0.5)        # the shoulder moves by 0.5 mm
    lines[i] = b"\t".join(fields)
    (src / "trial06.tsv").write_bytes(b"\r\n".join(lines))
    third = P.analyze(src, out, resume=True, log=None)
    st = {s.name: s for s in third.stages}
    assert (st["ingest"].computed, st["ingest"].reused) == (1, 1)
    assert quick.calls == 2
    assert (out / "sims" / "trial01.csv").read_bytes() == sim_before
    # an output deleted behind our back is recomputed
    (out / "fits" / "trial01.json").unlink()
    fourth = P.analyze(src, out, resume=True, log=None)
    assert fourth.stage("fit").computed == 1 and (out / "fits" / "trial01.json").exists()
    # without resume everything runs again
    fifth = P.analyze(src, out, log=None)
    assert fifth.stage("ingest").computed == 2


def test_a_missing_stage_is_reported_and_the_rest_runs(tmp_path: Path, quick, monkeypatch
                                                       ) -> None:
    def unavailable(*_a, **_k):
        raise P.StageUnavailable("whip identification is not available (test)")

    monkeypatch.setattr(P, "_identify", unavailable)
    src = _copy(tmp_path, ["trial01"])
    s = P.analyze(src, tmp_path / "out", log=None)
    assert s.stage("identify").status == "unavailable"
    assert "not available" in s.stage("identify").message
    assert s.whip["source"] == "defaults" and s.passes_5cm is None
    assert not (tmp_path / "out" / "whip.json").exists()
    assert s.stage("simulate").status == "done"           # with the default whip
    assert (tmp_path / "out" / "sims" / "trial01.csv").exists()
    saved = json.loads((tmp_path / "out" / "session.json").read_text())
    assert saved["whip"]["source"] == "defaults"
    assert saved["stages"][2]["status"] == "unavailable"


def test_a_broken_file_does_not_stop_the_session(tmp_path: Path, quick) -> None:
    src = _copy(tmp_path, ["trial01"])
    (src / "trial02.tsv").write_text("NO_OF_FRAMES\t3\r\nthis is not a QTM export\r\n")
    s = P.analyze(src, tmp_path / "out", log=None)
    by = {t.name: t for t in s.trials}
    assert by["trial02"].problems and by["trial02"].problems[0].startswith("ingest:")
    assert by["trial02"].strategy is None
    assert by["trial01"].strategy == TRUE["trial01"]["strategy"]
    assert not (tmp_path / "out" / "ingest" / "trial02.parquet").exists()


# -- end to end, every real stage ----------------------------------------------------------------
@pytest.mark.slow
def test_end_to_end_recovers_the_truth(tmp_path: Path) -> None:
    names = ["trial01", "trial02"]            # striking only, and preparing and striking
    src = _copy(tmp_path, names)
    out = tmp_path / "results"
    s = P.analyze(src, out, log=None)
    assert [t.name for t in s.trials] == names
    for t in s.trials:
        truth = TRUE[t.name]
        assert t.problems == ()
        assert t.strategy == truth["strategy"]
        # the fitted path's parameters: positions within 5 mm, durations within 5 %, after
        # mapping the detected plane's coordinates into the truth's plane frame
        plane = json.loads((out / "ingest" / f"{t.name}.json").read_text())["plane"]
        tp = TRUTH["plane"]

        def to_truth(x: float, z: float) -> np.ndarray:
            lab = (np.array(plane["origin_m"]) + x * np.array(plane["x_axis"])
                   + z * np.array(plane["z_axis"]))
            d = lab - np.array(tp["origin_m"])
            return np.array([d @ np.array(tp["x_axis"]), d @ np.array(tp["z_axis"])])

        for nx in [k for k in t.params if k.startswith("x")]:
            nz = "z" + nx[1:]
            np.testing.assert_allclose(to_truth(t.params[nx], t.params[nz]),
                                       [truth["params"][nx], truth["params"][nz]], atol=5e-3)
        for nd in [k for k in t.params if k.startswith("t")]:
            assert t.params[nd] == pytest.approx(truth["params"][nd], rel=0.05)
        if "overlap" in t.params:
            assert t.params["overlap"] == pytest.approx(truth["params"]["overlap"], abs=5.0)
        assert t.t0_s == pytest.approx(truth["t0_s"], abs=0.02)
        np.testing.assert_allclose(to_truth(*t.target), truth["target_xz_m"], atol=1e-3)
        # the simulated tip with the identified whip and the fitted drive comes as close to
        # the target as the true one did, within 1 cm
        assert t.min_distance_m is not None
        assert abs(t.min_distance_m - truth["min_distance_m"]) < 0.01
        assert t.tip_error_mean_m is not None and t.tip_error_mean_m < 0.005
        assert t.passes_5cm is True
        assert t.robot_status is not None
    ident = s.stage("identify")
    if ident.status != "unavailable":
        assert s.whip["source"] == "identified"
        assert s.whip["stiffness"] == pytest.approx(TRUTH["whip"]["stiffness"], rel=0.10)
        assert s.whip["damping"] == pytest.approx(TRUTH["whip"]["damping"], rel=0.10)
        assert s.passes_5cm is True
    # files of every stage, with the values the summary reports
    for n in names:
        assert (out / "ingest" / f"{n}.parquet").exists()
        fit = json.loads((out / "fits" / f"{n}.json").read_text())
        assert fit["model"] == TRUE[n]["strategy"]
        sim = pd.read_csv(out / "sims" / f"{n}.csv")
        assert list(sim.columns[:7]) == ["t", "handle_x", "handle_z", "tip_x", "tip_z",
                                         "lambda_x", "lambda_z"]
        tip = sim[["tip_x", "tip_z"]].to_numpy()
        d = np.linalg.norm(tip - np.array(s.trials[names.index(n)].target), axis=1).min()
        assert d == pytest.approx(s.trials[names.index(n)].min_distance_m, abs=1e-3)
    saved = json.loads((out / "session.json").read_text())
    assert [t["strategy"] for t in saved["trials"]] == [TRUE[n]["strategy"] for n in names]
    if s.report_html is not None:
        html = s.report_html.read_text(encoding="utf-8")
        assert all(n in html for n in names)
    if s.report_pdf is not None:
        assert s.report_pdf.read_bytes()[:5] == b"%PDF-"
    if s.recording is not None:
        assert s.recording.stat().st_size > 1000
    # resuming redoes nothing
    again = P.analyze(src, out, resume=True, log=None)
    assert all(st.computed == 0 for st in again.stages)


def test_hitmap_modes_are_passed_on_and_resumed(tmp_path: Path, quick, monkeypatch) -> None:
    import mocapwhip.planning.hitmap as hm

    calls = []

    def fake_run_hitmap(out_dir, **kw):
        calls.append(kw)
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        pd.DataFrame({"target_x": [0.4], "target_z": [-0.8], "strategy": ["strike"],
                      "hit": [True]}).to_parquet(out_dir / "hitmap.parquet")

    monkeypatch.setattr(hm, "run_hitmap", fake_run_hitmap)
    src = _copy(tmp_path, ["trial01"])
    s = P.analyze(src, tmp_path / "out", hitmap="coarse", log=None)
    assert s.stage("hitmap").status == "done" and s.hitmap == "coarse"
    assert calls[0]["step"] == P.COARSE_HITMAP_STEP_M and calls[0]["resume"] is False
    assert calls[0]["whip"].stiffness == 0.05                 # the identified whip
    s = P.analyze(src, tmp_path / "out", hitmap="coarse", resume=True, log=None)
    assert s.stage("hitmap").status == "reused" and len(calls) == 1
    # another grid: a new sweep, not a continuation of the coarse one
    s = P.analyze(src, tmp_path / "out", hitmap="full", resume=True, log=None)
    assert s.stage("hitmap").status == "done" and "step" not in calls[1]
    assert calls[1]["resume"] is False

    # an interrupted sweep is continued by --resume with the same settings
    def interrupted(out_dir, **kw):
        calls.append(kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(hm, "run_hitmap", interrupted)
    with pytest.raises(KeyboardInterrupt):
        P.analyze(src, tmp_path / "out", hitmap="coarse", log=None)
    monkeypatch.setattr(hm, "run_hitmap", fake_run_hitmap)
    s = P.analyze(src, tmp_path / "out", hitmap="coarse", resume=True, log=None)
    assert calls[-1]["resume"] is True and s.stage("hitmap").status == "done"
