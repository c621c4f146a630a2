"""Tests of the session analysis (mocapwhip.analysis.analyze, also as mocapwhip.pipeline).

The end-to-end test runs every real stage on a reduced copy of the bundled sample session (one
trial of each strategy) and checks the values against ``truth.json``. The orchestration tests
(resume, failing stages, bad input) run a stage table whose slow stages (identification,
report, recording) call quick stand-ins, so that they test the bookkeeping, not the stages.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import mocapwhip.analysis.stages as S
import mocapwhip.pipeline as P
from mocapwhip.errors import InputError

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
TRUTH = json.loads((SAMPLE / "truth.json").read_text())
TRUE = {t["name"]: t for t in TRUTH["trials"]}
(CAPTURE,) = TRUTH["captures"]                       # trial07: three strikes in one capture
STRIKES = {t["name"]: t for t in CAPTURE["strikes"]}


def _copy(tmp: Path, names: list[str]) -> Path:
    src = tmp / "session"
    src.mkdir(exist_ok=True)
    for n in names:
        shutil.copy(SAMPLE / f"{n}.tsv", src / f"{n}.tsv")
    return src


# -- quick stand-ins for the slow stages -------------------------------------------------------
@dataclass(frozen=True)
class _FakeIdentification:
    params: object
    trials: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"tip_error_mean_m": 0.002, "passes_5cm": True,
                "trials": [{"trial": n, "tip_error_mean_m": 0.002, "passes_5cm": True}
                           for n in self.trials]}


def _fake_identify(trials, **kw):
    from mocapwhip.whip import WhipParams

    _fake_identify.calls += 1
    _fake_identify.kwargs = kw
    return _FakeIdentification(WhipParams(stiffness=0.05, damping=0.005),
                               tuple(t.name for t in trials))


def _fake_report(results_dir):
    from mocapwhip._io import write_text

    s = json.loads((results_dir / "session.json").read_text())
    names = " ".join(t["name"] for t in s["trials"])
    return write_text(results_dir / "report.html", f"<html>{names}</html>"), None


def _fake_recording(results_dir):
    from mocapwhip._io import write_bytes

    s = json.loads((results_dir / "session.json").read_text())
    names = " ".join(t["name"] for t in s["trials"])
    return write_bytes(results_dir / "session.rrd", b"rrd " + names.encode())


def _quick_table(table=P.STAGE_TABLE):
    """The stage table with identification, report and recording replaced by stand-ins."""
    table = P.replace_stage(table, "identify", partial(S.run_identify, identify=_fake_identify))
    return P.replace_stage(table, "report", partial(S.run_report, report=_fake_report,
                                                    record=_fake_recording))


@pytest.fixture
def quick():
    _fake_identify.calls = 0
    _fake_identify.kwargs = None
    return _quick_table()


# -- pieces ------------------------------------------------------------------------------------
def test_default_session_is_the_bundled_sample() -> None:
    d = P.default_session_dir()
    truth = json.loads((d / "truth.json").read_text())
    files, notes = P.find_session_files(d)
    assert sorted(files) == sorted([t["name"] for t in truth["trials"]]
                                   + [c["name"] for c in truth.get("captures", [])])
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


def test_bad_options(tmp_path: Path) -> None:
    src = _copy(tmp_path, ["trial01"])
    with pytest.raises(InputError, match="hitmap must be"):
        P.analyze(src, tmp_path / "out", hitmap="huge")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="no such trial"):
        P.analyze(src, tmp_path / "out", trials=["trial09"])
    with pytest.raises(InputError, match="split must be"):
        P.analyze(src, tmp_path / "out", split="some")  # type: ignore[arg-type]


# -- orchestration -------------------------------------------------------------------------------
def test_resume_recomputes_only_what_changed(tmp_path: Path, quick) -> None:
    src = _copy(tmp_path, ["trial01", "trial06"])
    out = tmp_path / "out"
    first = P.analyze(src, out, log=None, stages=quick)
    assert [s.status for s in first.stages] == ["done", "done", "done", "done", "done",
                                                 "skipped", "done"]
    assert _fake_identify.calls == 1
    sim_before = (out / "sims" / "trial01.csv").read_bytes()
    again = P.analyze(src, out, resume=True, log=None, stages=quick)
    assert {s.name: s.status for s in again.stages} == {
        "ingest": "reused", "fit": "reused", "identify": "reused", "simulate": "reused",
        "retarget": "reused", "hitmap": "skipped", "report": "reused"}
    assert _fake_identify.calls == 1
    assert [t.to_dict() for t in again.trials] == [t.to_dict() for t in first.trials]
    # change one input: that trial is redone, and whatever depends on all trials
    lines = (src / "trial06.tsv").read_bytes().split(b"\r\n")
    i = next(k for k, ln in enumerate(lines) if ln.startswith(b"1\t0.00000\t"))
    fields = lines[i].split(b"\t")
    fields[2] = b"%.3f" % (float(fields[2]) + 0.5)        # the shoulder moves by 0.5 mm
    lines[i] = b"\t".join(fields)
    (src / "trial06.tsv").write_bytes(b"\r\n".join(lines))
    third = P.analyze(src, out, resume=True, log=None, stages=quick)
    st = {s.name: s for s in third.stages}
    assert (st["ingest"].computed, st["ingest"].reused) == (1, 1)
    assert _fake_identify.calls == 2
    assert (out / "sims" / "trial01.csv").read_bytes() == sim_before
    # an output deleted behind our back is recomputed
    (out / "fits" / "trial01.json").unlink()
    fourth = P.analyze(src, out, resume=True, log=None, stages=quick)
    assert fourth.stage("fit").computed == 1 and (out / "fits" / "trial01.json").exists()
    # without resume everything runs again
    fifth = P.analyze(src, out, log=None, stages=quick)
    assert fifth.stage("ingest").computed == 2


def test_a_failing_stage_is_recorded_and_the_later_stages_run(tmp_path: Path, quick) -> None:
    def broken(ctx):
        raise InputError("the identification broke (test)")

    src = _copy(tmp_path, ["trial01"])
    s = P.analyze(src, tmp_path / "out", log=None,
                  stages=P.replace_stage(quick, "identify", broken))
    assert [st.name for st in s.stages] == list(P.STAGES)
    assert s.stage("identify").status == "failed"
    assert s.stage("identify").message == "the identification broke (test)"
    assert s.stage("identify").wall_s >= 0.0
    assert s.whip["source"] == "defaults" and s.passes_5cm is None
    assert s.whip["stiffness"] == 0.05 and s.whip["damping"] == 0.005  # the seed's whip
    assert not (tmp_path / "out" / "whip.json").exists()
    assert {st.name: st.status for st in s.stages if st.name != "identify"} == {
        "ingest": "done", "fit": "done", "simulate": "done", "retarget": "done",
        "hitmap": "skipped", "report": "done"}                # with the default whip
    assert (tmp_path / "out" / "sims" / "trial01.csv").exists()
    saved = json.loads((tmp_path / "out" / "session.json").read_text())
    assert saved["whip"]["source"] == "defaults"
    assert saved["stages"][2] == {"name": "identify", "status": "failed",
                                  "message": "the identification broke (test)",
                                  "wall_s": saved["stages"][2]["wall_s"], "computed": 0,
                                  "reused": 0}


def test_an_identification_error_falls_back_to_the_default_whip(tmp_path: Path) -> None:
    def refuses(trials, **kw):
        raise InputError("trial 'trial01' has no whip link markers (test)")

    table = _quick_table()
    table = P.replace_stage(table, "identify", partial(S.run_identify, identify=refuses))
    s = P.analyze(_copy(tmp_path, ["trial01"]), tmp_path / "out", log=None, stages=table)
    assert s.stage("identify").status == "failed"
    assert s.stage("identify").message == ("trial 'trial01' has no whip link markers (test); "
                                           "the seed's whip is used")
    assert s.stage("simulate").status == "done"


def test_without_fits_the_trial_stages_are_skipped(tmp_path: Path, quick) -> None:
    def no_fits(ctx):
        raise InputError("no fits (test)")

    s = P.analyze(_copy(tmp_path, ["trial01"]), tmp_path / "out", log=None,
                  stages=P.replace_stage(quick, "fit", no_fits))
    assert {st.name: st.status for st in s.stages} == {
        "ingest": "done", "fit": "failed", "identify": "done", "simulate": "skipped",
        "retarget": "skipped", "hitmap": "skipped", "report": "done"}
    assert s.trials[0].strategy is None and s.trials[0].robot_status is None


def test_a_broken_file_does_not_stop_the_session(tmp_path: Path, quick) -> None:
    src = _copy(tmp_path, ["trial01"])
    (src / "trial02.tsv").write_text("NO_OF_FRAMES\t3\r\nthis is not a QTM export\r\n")
    s = P.analyze(src, tmp_path / "out", log=None, stages=quick)
    by = {t.name: t for t in s.trials}
    assert by["trial02"].problems and by["trial02"].problems[0].startswith("ingest:")
    assert by["trial02"].strategy is None
    assert by["trial01"].strategy == TRUE["trial01"]["strategy"]
    assert not (tmp_path / "out" / "ingest" / "trial02.parquet").exists()
    assert s.stage("ingest").status == "done"
    assert s.stage("ingest").message == "1 of 2 trials"


# -- end to end, every real stage ----------------------------------------------------------------
def _plane(out: Path, name: str) -> dict:
    return json.loads((out / "ingest" / f"{name}.json").read_text())["plane"]


def _to_truth(plane: dict, x: float, z: float) -> np.ndarray:
    """Plane coordinates of a detected plane (m) mapped into the truth's plane frame."""
    tp = TRUTH["plane"]
    lab = np.array(plane["origin_m"]) + x * np.array(plane["x_axis"]) + \
        z * np.array(plane["z_axis"])
    d = lab - np.array(tp["origin_m"])
    return np.array([d @ np.array(tp["x_axis"]), d @ np.array(tp["z_axis"])])


def _check_against_truth(t: P.TrialOutcome, truth: dict, plane: dict) -> None:
    """One analysed trial against its truth: the fit (:func:`_check_fit_against_truth`); the
    simulated tip (identified whip, fitted drive) as close to the target as the true one,
    within 1 cm; the model's tip error under 5 mm."""
    assert t.problems == ()
    _check_fit_against_truth(t, truth, plane)
    assert t.min_distance_m is not None
    assert abs(t.min_distance_m - truth["min_distance_m"]) < 0.01
    assert t.tip_error_mean_m is not None and t.tip_error_mean_m < 0.005
    assert t.passes_5cm is True
    assert t.robot_status is not None


def _check_fit_against_truth(t: P.TrialOutcome, truth: dict, plane: dict) -> None:
    """The strategy; the fitted path's parameters: positions within 5 mm, durations within
    5 %, overlap within 5 points (after mapping the detected plane's coordinates into the
    truth's plane frame); the onset within 20 ms; the target within 1 mm."""
    assert t.strategy == truth["strategy"]
    assert sorted(t.params) == sorted(truth["params"])
    for nx in [k for k in t.params if k.startswith("x")]:
        nz = "z" + nx[1:]
        np.testing.assert_allclose(_to_truth(plane, t.params[nx], t.params[nz]),
                                   [truth["params"][nx], truth["params"][nz]], atol=5e-3)
    for nd in [k for k in t.params if k.startswith("t")]:
        assert t.params[nd] == pytest.approx(truth["params"][nd], rel=0.05)
    for no in [k for k in t.params if k == "overlap"]:
        assert t.params[no] == pytest.approx(truth["params"][no], abs=5.0)
    assert t.t0_s == pytest.approx(truth["t0_s"], abs=0.02)
    np.testing.assert_allclose(_to_truth(plane, *t.target), truth["target_xz_m"], atol=1e-3)


@pytest.mark.slow
def test_end_to_end_recovers_the_truth(tmp_path: Path) -> None:
    names = ["trial01", "trial02"]            # striking only, and preparing and striking
    src = _copy(tmp_path, names + [CAPTURE["name"]])   # and a capture of three strikes
    out = tmp_path / "results"
    s = P.analyze(src, out, log=None)
    assert {st.name: st.status for st in s.stages} == {
        "ingest": "done", "fit": "done", "identify": "done", "simulate": "done",
        "retarget": "done", "hitmap": "skipped", "report": "done"}
    assert [(st.computed, st.reused) for st in s.stages] == [
        (3, 0), (5, 0), (1, 0), (5, 0), (5, 0), (0, 0), (2, 0)]
    assert [t.name for t in s.trials] == names + list(STRIKES)
    for t in s.trials[:2]:
        _check_against_truth(t, TRUE[t.name], _plane(out, t.name))
    # each strike of the capture: its strategy and its fitted path as for a trial of its own
    for t in s.trials[2:]:
        _check_fit_against_truth(t, STRIKES[t.name], _plane(out, t.name))
        assert t.source == str(src / "trial07.tsv")
        assert t.robot_status is not None
    # the third strike's window opens with the outer links occluded: the identification
    # leaves it out (and says so), and uses the four other trials
    assert [t.problems for t in s.trials] == [()] * 4 + [(
        "identify: left out: trial 'trial07-3': the link markers are not available at the "
        "first frame, so the initial state cannot be taken from the data",)]
    assert s.stage("identify").message.endswith(" (4 of 5 trials; left out: trial07-3)")
    assert [t.passes_5cm for t in s.trials] == [True] * 4 + [None]
    assert all(t.tip_error_mean_m < 0.005 for t in s.trials[:4])
    assert STRIKES["trial07-1"]["min_distance_m"] < 0.01
    assert abs(s.trials[2].min_distance_m - STRIKES["trial07-1"]["min_distance_m"]) < 0.01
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
    assert [t["strategy"] for t in saved["trials"]] == \
        [TRUE[n]["strategy"] for n in names] + [t["strategy"] for t in STRIKES.values()]
    assert [c["name"] for c in saved["captures"]] == names + ["trial07"]
    assert saved["captures"][2]["trials"] == list(STRIKES)
    assert s.report_html == out / "report.html"
    html = s.report_html.read_text(encoding="utf-8")
    assert all(n in html for n in names)
    assert s.report_pdf == out / "report.pdf"
    assert s.report_pdf.read_bytes()[:5] == b"%PDF-"
    assert s.recording == out / "session.rrd"
    assert s.recording.stat().st_size > 1000
    # resuming redoes nothing
    again = P.analyze(src, out, resume=True, log=None)
    assert [st.status for st in again.stages] == ["reused"] * 5 + ["skipped", "reused"]
    assert all(st.computed == 0 for st in again.stages)


def test_hitmap_modes_are_passed_on_and_resumed(tmp_path: Path, quick) -> None:
    calls = []

    def fake_run_hitmap(out_dir, **kw):
        calls.append(kw)
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        pd.DataFrame({"target_x": [0.4], "target_z": [-0.8], "strategy": ["strike"],
                      "hit": [True]}).to_parquet(out_dir / "hitmap.parquet")

    def interrupted(out_dir, **kw):
        calls.append(kw)
        raise KeyboardInterrupt

    def table(sweep):
        return P.replace_stage(quick, "hitmap", partial(S.run_hitmap_stage, sweep=sweep))

    src = _copy(tmp_path, ["trial01"])
    s = P.analyze(src, tmp_path / "out", hitmap="coarse", log=None, stages=table(fake_run_hitmap))
    assert s.stage("hitmap").status == "done" and s.hitmap == "coarse"
    assert calls[0]["step"] == P.COARSE_HITMAP_STEP_M and calls[0]["resume"] is False
    assert calls[0]["whip"].stiffness == 0.05                 # the identified whip
    s = P.analyze(src, tmp_path / "out", hitmap="coarse", resume=True, log=None,
                  stages=table(fake_run_hitmap))
    assert s.stage("hitmap").status == "reused" and len(calls) == 1
    # another grid: a new sweep, not a continuation of the coarse one
    s = P.analyze(src, tmp_path / "out", hitmap="full", resume=True, log=None,
                  stages=table(fake_run_hitmap))
    assert s.stage("hitmap").status == "done" and "step" not in calls[1]
    assert calls[1]["resume"] is False
    # an interrupted sweep is continued by --resume with the same settings
    with pytest.raises(KeyboardInterrupt):
        P.analyze(src, tmp_path / "out", hitmap="coarse", log=None, stages=table(interrupted))
    s = P.analyze(src, tmp_path / "out", hitmap="coarse", resume=True, log=None,
                  stages=table(fake_run_hitmap))
    assert calls[-1]["resume"] is True and s.stage("hitmap").status == "done"


# -- session descriptions ------------------------------------------------------------------------
def _renamed_session(tmp: Path, name: str, *, drop: tuple[str, ...] = ()) -> tuple[Path, dict]:
    """A session folder with one sample trial whose markers have QTM's default names
    (``New 0000``, ...); returns the folder and ``{original name: new name}``."""
    from mocapwhip.ingest import read_recording
    from mocapwhip.synth import write_qtm_tsv

    rec = read_recording(SAMPLE / f"{name}.tsv")
    keep = [k for k, m in enumerate(rec.markers) if m not in drop]
    new = {rec.markers[k]: f"New {i:04d}" for i, k in enumerate(keep)}
    src = tmp / "qtm_session"
    src.mkdir()
    write_qtm_tsv(src / f"{name}.tsv", list(new.values()), np.asarray(rec.positions)[:, keep],
                  frequency_hz=rec.frequency_hz)
    return src, new


def _roles_toml(new: dict) -> str:
    links = ", ".join(f'"{new[f"W{k:02d}"]}"' for k in range(1, 21))
    body = "".join(f'{role} = "{new[role]}"\n'
                   for role in ("shoulder", "elbow", "wrist", "handle", "target") if role in new)
    return f"[roles]\n{body}links = [{links}]\n"


def test_a_session_toml_names_the_markers_and_the_whip(tmp_path: Path, quick) -> None:
    src, new = _renamed_session(tmp_path, "trial02")
    # without a description the handle is not found, and the message names analyze's option
    bare = P.analyze(src, tmp_path / "bare", log=None, stages=quick)
    assert bare.stage("fit").status == "failed"
    (problem,) = bare.trials[0].problems
    assert problem.startswith("fit: trial 'trial02' has no marker or role 'handle'")
    assert problem.endswith('; choose the handle marker with --roles ROLES.toml '
                            '(handle = "New 0000")')
    (src / "session.toml").write_text(
        "anchor = [0.65, 0.0, 0.25]\ntool_offset_m = 0.10\n"
        "[whip]\nn_links = 20\nlink_length = 0.05\nlink_mass = 0.010\nstiffness = 0.08\n"
        + _roles_toml(new))
    s = P.analyze(src, tmp_path / "out", log=None, stages=quick)
    # the described whip is the identification's start
    assert _fake_identify.kwargs["params"].stiffness == 0.08
    assert _fake_identify.kwargs["params"].n_links == 20
    ref = P.analyze(_copy(tmp_path, ["trial02"]), tmp_path / "ref", log=None, stages=quick)
    assert _fake_identify.kwargs == {}
    assert [st.status for st in s.stages] == [st.status for st in ref.stages]
    # the same numbers as the sample trial with its own marker names
    assert {**s.trials[0].to_dict(), "source": ""} == {**ref.trials[0].to_dict(), "source": ""}
    assert s.trials[0].strategy == TRUE["trial02"]["strategy"]


def test_a_session_toml_target_is_used_without_a_target_marker(tmp_path: Path, quick) -> None:
    src, new = _renamed_session(tmp_path, "trial01", drop=("target",))
    (src / "session.toml").write_text("target = [0.45, -0.80]\n" + _roles_toml(new))
    s = P.analyze(src, tmp_path / "out", log=None, stages=quick)
    t = s.trials[0]
    assert t.target == (0.45, -0.80)
    sim = pd.read_csv(tmp_path / "out" / "sims" / "trial01.csv")
    d = np.hypot(sim["tip_x"] - 0.45, sim["tip_z"] + 0.80).min()
    assert t.min_distance_m == pytest.approx(d, abs=1e-3)


def test_roles_given_to_analyze_replace_those_of_session_toml(tmp_path: Path, quick) -> None:
    src, new = _renamed_session(tmp_path, "trial03")
    (src / "session.toml").write_text('[roles]\nhandle = "New 0001"\n')
    roles = tmp_path / "ROLES.toml"
    roles.write_text(_roles_toml(new))
    s = P.analyze(src, tmp_path / "out", log=None, stages=quick, roles=roles)
    assert s.trials[0].strategy == TRUE["trial03"]["strategy"]
    meta = json.loads((tmp_path / "out" / "ingest" / "trial03.json").read_text())
    assert meta["roles"]["handle"] == new["handle"] == "New 0003"


@pytest.mark.parametrize("text, message", [
    ("colour = 'red'\n", r"session\.toml: unknown key 'colour' \(known: roles, whip, target"),
    ("[whip]\nn_links = 20\nlength = 0.05\n", r"session\.toml: unknown key whip\.length"),
    ("[roles]\nhandel = 'New 0003'\n", r"session\.toml: unknown role 'handel'"),
    ("target = [0.4]\n", r"session\.toml: target must be a list of 2 finite numbers"),
    ("anchor = [0.6, 0, 'a']\n", r"session\.toml: anchor must be a list of 3 finite numbers"),
    ("tool_offset_m = -1\n", r"session\.toml: tool_offset_m must be a number of metres >= 0"),
    ("[whip]\nlink_mass = -0.01\n", r"session\.toml: \[whip\]: "),
    ("whip = 'nowhere.json'\n", r"nowhere\.json"),
    ("target = [0.4, \n", r"session\.toml: (line \d+: )?not valid TOML"),
])
def test_a_bad_session_toml_names_the_file_and_the_key(tmp_path: Path, text: str,
                                                        message: str) -> None:
    src = _copy(tmp_path, ["trial01"])
    (src / "session.toml").write_text(text)
    with pytest.raises(InputError, match=message):
        P.analyze(src, tmp_path / "out", log=None)
    assert not (tmp_path / "out").exists()


def test_a_whip_json_beside_session_toml_is_the_fallback_whip(tmp_path: Path, quick) -> None:
    from mocapwhip.whip import WhipParams, save_whip

    def broken(ctx):
        raise InputError("no identification (test)")

    src = _copy(tmp_path, ["trial01"])
    save_whip(src / "lab_whip.json", WhipParams(stiffness=0.04, damping=0.006))
    (src / "session.toml").write_text('whip = "lab_whip.json"\n')
    s = P.analyze(src, tmp_path / "out", log=None,
                  stages=P.replace_stage(quick, "identify", broken))
    assert s.whip == {"source": str(src / "lab_whip.json"), "stiffness": 0.04,
                      "damping": 0.006}
    assert s.stage("simulate").status == "done"


# -- several strikes per capture -----------------------------------------------------------------
def test_a_capture_of_three_strikes_becomes_three_trials(tmp_path: Path, quick) -> None:
    src = _copy(tmp_path, ["trial03", CAPTURE["name"]])
    out = tmp_path / "out"
    s = P.analyze(src, out, log=None, stages=quick)
    assert [t.name for t in s.trials] == ["trial03", *STRIKES]
    assert [t.strategy for t in s.trials] == [TRUE["trial03"]["strategy"]] + \
        [t["strategy"] for t in STRIKES.values()]
    assert [t.source for t in s.trials[1:]] == [str(src / "trial07.tsv")] * 3
    # the third strike opens with the outer links occluded: left out of the identification
    assert [t.problems for t in s.trials[:3]] == [()] * 3
    assert [p.split(":")[:2] for p in s.trials[3].problems] == [["identify", " left out"]]
    assert s.stage("ingest").message == "2 of 2 trials (4 after splitting the captures into " \
                                        "strikes)"
    one, capture = s.captures
    assert (one.name, one.trials, len(one.windows_s)) == ("trial03", ("trial03",), 1)
    assert capture.name == "trial07" and capture.trials == tuple(STRIKES)
    for (a, b), truth in zip(capture.windows_s, STRIKES.values(), strict=True):
        # each window holds its whole movement, and a little of the rest around it
        assert a < truth["t0_s"] < truth["t_end_s"] < b
        assert truth["t0_s"] - a < 0.5 and b - truth["t_end_s"] < 0.5
    for name, (a, b) in zip(STRIKES, capture.windows_s, strict=True):
        meta = json.loads((out / "ingest" / f"{name}.json").read_text())
        assert meta["window"]["parent"] == "trial07"
        assert (meta["window"]["start_s"], meta["window"]["end_s"]) == (a, b)
    saved = json.loads((out / "session.json").read_text())
    assert saved["split"] == "auto"
    assert saved["captures"][1] == {"name": "trial07", "source": str(src / "trial07.tsv"),
                                    "windows_s": [list(w) for w in capture.windows_s],
                                    "trials": list(STRIKES)}
    # one movement per file: the capture is one trial again, the strikes' results are gone
    whole = P.analyze(src, out, log=None, stages=quick, split="none", resume=True)
    assert [t.name for t in whole.trials] == ["trial03", "trial07"]
    assert whole.captures == () and "captures" not in json.loads(
        (out / "session.json").read_text())
    assert whole.stage("ingest").computed == 2
    assert sorted(p.name for p in (out / "fits").iterdir()) == ["trial03.json", "trial07.json"]
    assert not (out / "ingest" / "trial07-1.parquet").exists()


def test_without_identifiable_trials_the_identification_fails_and_says_why(tmp_path: Path,
                                                                          quick) -> None:
    src, new = _renamed_session(tmp_path, "trial02")
    (src / "session.toml").write_text(f'[roles]\nhandle = "{new["handle"]}"\n'
                                      f'target = "{new["target"]}"\n')
    s = P.analyze(src, tmp_path / "out", log=None, stages=quick)
    assert _fake_identify.calls == 0
    assert s.stage("identify").status == "failed"
    assert s.stage("identify").message == (
        "no trial has the markers the identification needs (trial 'trial02' has no whip link "
        "markers (roles link_1..link_N), so there is no tip marker to compare the model with); "
        "the seed's whip is used")
    assert s.trials[0].strategy == TRUE["trial02"]["strategy"]      # fitted all the same
