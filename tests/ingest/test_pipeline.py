"""ingest_file / ingest_paths: trials, JSON metadata, per-file failures, CLI."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from mocapwhip.cli import main
from mocapwhip.errors import InputError
from mocapwhip.ingest.pipeline import MissingMarkerWarning, ingest_file, ingest_paths
from mocapwhip.ingest.trial import read_trial, write_trial

from ingest_synth import smooth_paths, tsv_text

NAMES = ["Shoulder", "Elbow", "Wrist", "Handle", "W01", "W02", "W03", "Target"]


def _session_tsv(tmp_path: Path, rng: np.random.Generator, name: str = "trial1.tsv",
                 missing: str = "zero", n: int = 800) -> tuple[Path, np.ndarray]:
    truth = smooth_paths(n, len(NAMES), 100.0, rng)
    truth[:, -1] = [3.0, 0.5, 1.0]  # a still target
    d = (truth + rng.normal(0, 0.001, truth.shape)) * 1000.0
    d[100:110, 4] = np.nan  # 0.1 s: filled
    d[300:340, 5] = np.nan  # 0.4 s: left missing
    p = tmp_path / name
    p.write_text(tsv_text(NAMES, d, missing=missing, first_frame=51,
                          events=[("crack", 400, 3.99)]))
    return p, truth


def test_ingest_file_trial_and_metadata(tmp_path: Path, rng: np.random.Generator) -> None:
    p, truth = _session_tsv(tmp_path, rng)
    tr = ingest_file(p)
    assert tr.n_frames == 800 and tr.frame[0] == 51 and tr.frequency_hz == pytest.approx(100.0)
    assert tr.roles["handle"] == "Handle" and tr.roles["link_3"] == "W03"
    assert tr.marker_index("tip") == NAMES.index("W03")
    j4, j5 = NAMES.index("W01"), NAMES.index("W02")
    assert tr.filled[100:110, j4].all() and np.isfinite(tr.positions[100:110, j4]).all()
    assert np.isnan(tr.positions[300:340, j5]).all()
    assert np.isnan(tr.raw[100:110, j4]).all()
    err = tr.positions[:, :-1] - truth[:, :-1]
    assert np.sqrt(np.nanmean(err ** 2)) < 0.0006  # half the 1 mm noise (m)
    md = tr.metadata
    assert md["source"]["sha256"] and md["source"]["path"].endswith("trial1.tsv")
    assert md["qtm"]["cameras"] == 8 and md["qtm"]["events"][0]["name"] == "crack"
    g = md["gaps"]
    assert g["W01"]["gaps"] == 1 and g["W01"]["frames_filled"] == 10
    assert g["W02"]["longest_gap_frames"] == 40 and g["W02"]["frames_left_missing"] == 40
    assert g["W02"]["gaps_too_long"] == 1
    assert md["smoothing"]["max_gap_frames"] == 20
    assert md["smoothing"]["per_marker"]["W01"]["measurement_std_m"] == pytest.approx(0.001,
                                                                                     rel=0.25)
    assert md["plane_detection"]["x_sign_from"] == "target"


def test_write_read_roundtrip_and_json(tmp_path: Path, rng: np.random.Generator) -> None:
    p, _ = _session_tsv(tmp_path, rng, missing="nan")
    out = tmp_path / "out"
    s = ingest_paths([p], out)
    assert s.ok and len(s.written) == 1
    tr = read_trial(out / "trial1.parquet")
    ref = ingest_file(p)
    np.testing.assert_array_equal(tr.positions, ref.positions)
    np.testing.assert_array_equal(tr.filled, ref.filled)
    assert tr.roles == ref.roles
    np.testing.assert_allclose(tr.plane.x_axis, ref.plane.x_axis)
    js = json.loads((out / "trial1.json").read_text())
    for key in ("source", "qtm", "markers", "gaps", "smoothing", "plane"):
        assert key in js
    assert {m["name"]: m["role"] for m in js["markers"]}["Handle"] == "handle"
    assert js["plane"]["out_of_plane_rms_m"] >= 0


def test_all_missing_marker_warns(tmp_path: Path, rng: np.random.Generator) -> None:
    d = smooth_paths(200, 2, 100.0, rng) * 1000
    d[:, 1] = np.nan
    p = tmp_path / "half.tsv"
    p.write_text(tsv_text(["W01", "W02"], d))
    with pytest.warns(MissingMarkerWarning, match="W02"):
        tr = ingest_file(p)
    assert np.isnan(tr.positions[:, 1]).all() and tr.metadata["gaps"]["W02"]["all_missing"]


def test_folder_with_failures_and_c3d(tmp_path: Path, rng: np.random.Generator) -> None:
    sess = tmp_path / "session"
    sess.mkdir()
    _session_tsv(sess, rng, "a.tsv")
    (sess / "b.tsv").write_text("")  # empty: fails
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["Handle", "W01"]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, 2, 300))
    pts[:3] = np.transpose(smooth_paths(300, 2, 100.0, rng), (2, 1, 0)) * 1000
    c["data"]["points"] = pts
    c.write(str(sess / "c.c3d"))
    before = {q.name: q.read_bytes() for q in sess.iterdir()}
    out = tmp_path / "out"
    s = ingest_paths([sess], out)
    assert sorted(q.name for q, _, _ in s.written) == ["a.tsv", "c.c3d"]
    assert len(s.failed) == 1 and "b.tsv" in s.failed[0][1] and "empty file" in s.failed[0][1]
    assert not (out / "b.parquet").exists() and not (out / "b.json").exists()
    assert {q.name: q.read_bytes() for q in sess.iterdir()} == before  # inputs untouched
    # existing outputs are kept unless --overwrite
    s2 = ingest_paths([sess / "a.tsv"], out)
    assert not s2.ok and "--overwrite" in s2.failed[0][1]
    assert ingest_paths([sess / "a.tsv"], out, overwrite=True).ok
    assert not list(out.glob(".*tmp"))  # no temporaries left behind


def test_cli_ingest_and_inspect(tmp_path: Path, rng: np.random.Generator,
                                capsys: pytest.CaptureFixture[str]) -> None:
    good, _ = _session_tsv(tmp_path, rng, "good.tsv")
    bad = tmp_path / "bad.tsv"
    lines = good.read_text().splitlines()
    lines[20] = lines[20].replace("\t", "\tx", 1)
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    rc = main(["ingest", str(good), str(bad), "--out", str(out)])
    cap = capsys.readouterr()
    err = cap.err
    assert rc == 2
    assert (out / "good.parquet").exists() and not (out / "bad.parquet").exists()
    errs = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errs) == 1 and "bad.tsv: line 21: non-numeric value" in errs[0]
    assert "ingested" not in err  # the summary is on stdout, not stderr
    assert "ingested 1 file(s), 1 failed: bad.tsv" in cap.out
    rc = main(["ingest", str(good), "--out", str(tmp_path / "o2"), "--max-gap", "0.5"])
    assert rc == 0
    md = json.loads((tmp_path / "o2" / "good.json").read_text())
    assert md["smoothing"]["max_gap_frames"] == 50 and md["gaps"]["W02"]["frames_filled"] == 40
    capsys.readouterr()
    assert main(["inspect", str(good)]) == 0
    text = capsys.readouterr().out
    assert "frequency_hz     100.0" in text and "W02" in text and "handle" in text
    assert main(["inspect", str(tmp_path / "o2" / "good.parquet")]) == 0
    text = capsys.readouterr().out
    assert "W02" in text and "link_2" in text and "100.0" in text
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "line 21" in err[0]


def test_cli_missing_token(tmp_path: Path, rng: np.random.Generator,
                           capsys: pytest.CaptureFixture[str]) -> None:
    p, _ = _session_tsv(tmp_path, rng, "tok.tsv", missing="o")
    assert main(["ingest", str(p), "--out", str(tmp_path / "a")]) == 2
    assert "--missing-token o" in capsys.readouterr().err
    assert main(["ingest", str(p), "--out", str(tmp_path / "b"), "--missing-token", "o"]) == 0


def test_real_exports_ingest(shared_qtm: Path, tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MissingMarkerWarning)
        s = ingest_paths([shared_qtm], tmp_path)
    assert s.ok and len(s.written) == 7
    tr = read_trial(tmp_path / "handemb_recording.parquet")
    assert tr.roles["shoulder"] == "right_shoulder" and tr.roles["elbow"] == "right_elbow"
    md = json.loads((tmp_path / "handemb_recording.json").read_text())
    assert md["gaps"]["thumb_tip"]["frames_missing"] == 493
    assert md["source"]["sha256"] == \
        "75ea91c0dd0ad54b6ef8860f240ff6a2175a6e2c0db248fc8861cf0c4b640141"
    # velocities are the motion's, not the noise's: no marker's peak smoothed speed is far
    # above its largest speed over 10 raw frames (15.6 times with a 10 um noise floor, at a
    # hip marker whose reconstruction jumps by 2.5 mm; see docs/ingest.md)
    worst = 0.0
    for _src, pq, _js in s.written:
        tr = read_trial(pq)
        df = tr.to_frame()
        for m in tr.markers:
            raw = df[[f"{m}/raw_{c}" for c in "xyz"]].to_numpy()
            speed = np.linalg.norm(df[[f"{m}/v{c}" for c in "xyz"]].to_numpy(), axis=1)
            moved = np.linalg.norm(raw[10:] - raw[:-10], axis=1) * tr.frequency_hz / 10
            if np.isfinite(moved).sum() >= 10 and np.isfinite(speed).any():
                worst = max(worst, np.nanmax(speed) / max(np.nanmax(moved), 1e-6))
    assert 1.0 < worst < 2.5


def test_bad_options(tmp_path: Path, rng: np.random.Generator) -> None:
    p, _ = _session_tsv(tmp_path, rng)
    with pytest.raises(InputError, match="max gap"):
        ingest_file(p, max_gap_s=-1.0)
    with pytest.raises(InputError, match="measurement noise"):
        ingest_file(p, measurement_std_m=0.0)


def test_noise_overrides(tmp_path: Path, rng: np.random.Generator) -> None:
    p, _ = _session_tsv(tmp_path, rng, n=300)
    tr = ingest_file(p, measurement_std_m=0.002, jerk_std_m_s3=50.0)
    pm = tr.metadata["smoothing"]["per_marker"]
    assert all(v == {"measurement_std_m": 0.002, "jerk_std_m_s3": 50.0} for v in pm.values())
    assert tr.metadata["smoothing"]["jerk_std_source"] == "given"
    tr2 = ingest_file(p, measurement_std_m=0.002)
    pm2 = tr2.metadata["smoothing"]["per_marker"]
    assert all(v["measurement_std_m"] == 0.002 and v["jerk_std_m_s3"] >= 1.0
               for v in pm2.values())


def test_bad_out_folder_refused_before_reading(tmp_path: Path, rng: np.random.Generator) -> None:
    p, _ = _session_tsv(tmp_path, rng, n=200)
    afile = tmp_path / "taken.csv"
    afile.write_text("x\n")
    with pytest.raises(InputError, match="--out must be a folder") as ei:
        ingest_paths([p], afile)
    assert ei.value.path == str(afile) and afile.read_text() == "x\n"
    with pytest.raises(InputError, match="is not a folder"):
        ingest_paths([p], afile / "sub")
    with pytest.raises(InputError, match="must be a positive number"):
        ingest_paths([p], tmp_path / "o", jerk_std_m_s3=float("nan"))
    assert not (tmp_path / "o").exists()
    # nothing ingested: the output folders made for the call are removed again
    s = ingest_paths([tmp_path / "missing.tsv"], tmp_path / "a" / "b")
    assert not s.ok and not (tmp_path / "a").exists()


def test_a_failed_input_does_not_take_its_trial_name(tmp_path: Path,
                                                    rng: np.random.Generator) -> None:
    (tmp_path / "s1").mkdir()
    (tmp_path / "s2").mkdir()
    (tmp_path / "s1" / "trialX.tsv").write_text("")  # fails
    _session_tsv(tmp_path / "s2", rng, "trialX.tsv", n=200)
    s = ingest_paths([tmp_path / "s1" / "trialX.tsv", tmp_path / "s2" / "trialX.tsv"],
                     tmp_path / "out")
    assert [q for q, _, _ in s.written] == [tmp_path / "s2" / "trialX.tsv"]
    assert len(s.failed) == 1 and "empty file" in s.failed[0][1]
    # two good files of the same name: the second is refused, the first is kept
    _session_tsv(tmp_path / "s1", rng, "trialX.tsv", n=200)
    s = ingest_paths([tmp_path / "s1", tmp_path / "s2"], tmp_path / "out2")
    assert len(s.written) == 1 and "already taken" in s.failed[0][1]


def test_an_output_never_replaces_an_input(tmp_path: Path, rng: np.random.Generator) -> None:
    p, _ = _session_tsv(tmp_path, rng, "trial3.tsv", n=200)
    disguised = tmp_path / "trial3.json"  # an export under the name of the trial's JSON
    disguised.write_bytes(p.read_bytes())
    before = disguised.read_bytes()
    s = ingest_paths([disguised], tmp_path, overwrite=True)
    assert not s.written and "is an input file" in s.failed[0][1]
    assert disguised.read_bytes() == before and not (tmp_path / "trial3.parquet").exists()


def test_a_write_failure_names_the_file_and_the_others_go_on(
        tmp_path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    import pandas as pd

    a, _ = _session_tsv(tmp_path, rng, "a.tsv", n=200)
    b, _ = _session_tsv(tmp_path, rng, "b.tsv", n=200)
    real = pd.DataFrame.to_parquet
    calls = []

    def full_disk(self, path, *args, **kwargs):  # the first trial's Parquet does not fit
        calls.append(path)
        if len(calls) == 1:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full_disk)
    out = tmp_path / "out"
    s = ingest_paths([a, b], out)
    assert [q for q, _, _ in s.written] == [b]
    assert s.failed == ((a, f"{out / 'a.parquet'}: cannot write (No space left on device)"),)
    assert sorted(q.name for q in out.iterdir()) == ["b.json", "b.parquet"]


def test_write_trial_both_or_neither(tmp_path: Path, rng: np.random.Generator) -> None:
    p, _ = _session_tsv(tmp_path, rng, n=200)
    tr = ingest_file(p)
    out = tmp_path / "o"
    (out / f"{tr.name}.json").mkdir(parents=True)  # the JSON cannot be written
    with pytest.raises(InputError, match="is a folder"):
        write_trial(tr, out)
    assert sorted(q.name for q in out.iterdir()) == [f"{tr.name}.json"]  # no parquet, no temp
