"""QTM 6DOF (rigid body) TSV exports, unlabelled trajectories and exports that are not read."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocapwhip.errors import InputError
from mocapwhip.ingest import ingest_file, read_trial, write_trial
from mocapwhip.ingest.qtm_tsv import read_qtm_tsv, rotation_from_qtm_angles

from ingest_synth import tsv_6d_text, tsv_text


def _bodies(n: int, k: int, rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth positions (mm), angles (deg) and the matching rotations of k bodies."""
    t = np.arange(n) / 100.0
    pos = np.stack([np.stack([300 * np.sin(2 * np.pi * 0.5 * t + j), 20 * j + 0 * t,
                              1000 + 200 * np.cos(2 * np.pi * 0.5 * t)], -1)
                    for j in range(k)], 1)
    ang = np.stack([np.stack([40 * np.sin(t + j), 30 * np.cos(0.7 * t), 60 * np.sin(0.3 * t)],
                             -1) for j in range(k)], 1) + rng.uniform(-1, 1, (1, k, 3))
    rot = Rotation.from_euler("XYZ", ang.reshape(-1, 3), degrees=True).as_matrix()
    return pos, ang, rot.reshape(n, k, 3, 3)


@pytest.mark.parametrize("kw", [{}, {"column_header": False},
                                {"column_header": False, "frame_time": False}])
def test_6d_export_reads_bodies(tmp_path: Path, rng: np.random.Generator, kw: dict) -> None:
    n = 200
    pos, ang, rot = _bodies(n, 2, rng)
    pos[50:60, 0] = np.nan  # the handle body lost for 10 frames: empty fields
    p = tmp_path / "t_6d.tsv"
    p.write_text(tsv_6d_text(["Handle", "Hand"], pos, ang, rot, **kw))
    rec = read_qtm_tsv(p)
    assert rec.markers == ("Handle", "Hand") and rec.format == "qtm_tsv_6d"
    np.testing.assert_allclose(rec.positions[:50, 0], pos[:50, 0] / 1000.0, atol=1e-6)
    assert np.isnan(rec.positions[50:60, 0]).all() and np.isnan(rec.rotations["Handle"][55]).all()
    r = rec.rotations["Hand"]
    np.testing.assert_allclose(r, rot[:, 1], atol=2e-6)  # column order: R[i, j] = Rot[3 j + i]
    eye = np.swapaxes(r, 1, 2) @ r
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-5)
    body = rec.header["bodies"]["Hand"]
    assert body["orthonormality_error"] < 1e-5
    assert body["largest_angle_to_roll_pitch_yaw_deg"] < 0.01  # Qualisys' roll-pitch-yaw


def test_qualisys_angles_match_an_independent_reference(rng: np.random.Generator) -> None:
    a = rng.uniform(-np.pi / 2, np.pi / 2, (50, 3))
    np.testing.assert_allclose(rotation_from_qtm_angles(a),
                               Rotation.from_euler("XYZ", a).as_matrix(), atol=1e-12)


def test_6d_body_missing_everywhere_is_left_out(tmp_path: Path, rng: np.random.Generator) -> None:
    pos, ang, rot = _bodies(50, 3, rng)
    pos[:, 1] = np.nan
    p = tmp_path / "m_6d.tsv"
    p.write_text(tsv_6d_text(["A", "Lost", "B"], pos, ang, rot))
    rec = read_qtm_tsv(p)
    assert rec.markers == ("A", "B") and set(rec.rotations) == {"A", "B"}
    np.testing.assert_allclose(rec.positions[:, 1], pos[:, 2] / 1000.0, atol=1e-6)
    assert any("Lost" in s and "left out" in s for s in rec.notes)


def test_6d_handle_body_becomes_a_trial_member(tmp_path: Path, rng: np.random.Generator) -> None:
    n = 300
    pos, ang, rot = _bodies(n, 1, rng)
    pos[100:110, 0] = np.nan  # a short gap: filled
    p = tmp_path / "s_6d.tsv"
    p.write_text(tsv_6d_text(["WhipHandle"], pos, ang, rot))
    trial = ingest_file(p)
    assert trial.roles["handle"] == "WhipHandle"
    j = trial.marker_index("handle")
    assert trial.filled[100:110, j].all() and np.isfinite(trial.positions[100:110, j]).all()
    ok = np.isfinite(pos[:, 0, 0])
    ok[:5] = ok[-5:] = False  # the smoother's ends start from rest
    np.testing.assert_allclose(trial.positions[ok, j], pos[ok, 0] / 1000.0, atol=1e-3)
    r = trial.rotations["WhipHandle"]
    assert np.isfinite(r).all()  # the gap is filled by slerp between its neighbours
    np.testing.assert_allclose(r[:100], rot[:100, 0], atol=2e-6)
    # slerp across 11 frames of slowly turning body: within a fraction of a degree
    ang_err = Rotation.from_matrix(r[100:110]).inv() * Rotation.from_matrix(rot[100:110, 0])
    assert np.rad2deg(ang_err.magnitude()).max() < 0.5
    pq, _ = write_trial(trial, tmp_path / "out")
    cols = __import__("pandas").read_parquet(pq).columns
    assert {"WhipHandle/x", "WhipHandle/R00", "WhipHandle/R12", "WhipHandle/R22"} <= set(cols)
    back = read_trial(pq)
    np.testing.assert_array_equal(back.rotations["WhipHandle"], r)
    assert back.markers == trial.markers and back.roles["handle"] == "WhipHandle"


def test_6d_bad_column_count(tmp_path: Path, rng: np.random.Generator) -> None:
    pos, ang, rot = _bodies(20, 2, rng)
    text = tsv_6d_text(["A", "B"], pos, ang, rot).split("\r\n")
    text[13] = "\t".join(text[13].split("\t")[:-3])
    p = tmp_path / "bad_6d.tsv"
    p.write_text("\r\n".join(text))
    with pytest.raises(InputError, match=r"bad_6d.tsv: line 14: inconsistent column count"):
        read_qtm_tsv(p)


def test_unlabelled_trajectory_is_named_by_its_column(tmp_path: Path,
                                                      rng: np.random.Generator) -> None:
    data = rng.uniform(-500, 500, (30, 3, 3))
    text = tsv_text(["A", "", "B"], data)
    p = tmp_path / "u.tsv"
    p.write_text(text)
    rec = read_qtm_tsv(p)
    assert rec.markers == ("A", "marker_2", "B")
    np.testing.assert_allclose(rec.positions[:, 1], np.round(data[:, 1], 3) / 1000.0, atol=1e-9)
    assert any("marker_2" in s for s in rec.notes)
    # one unlabelled trajectory only: "MARKER_NAMES\t" and the column header "Frame Time  X  Y  Z"
    one = tmp_path / "one.tsv"
    one.write_text(tsv_text([""], data[:, :1]))
    assert b"MARKER_NAMES\t\r\n" in one.read_bytes() and b"\t X\t Y\t Z" in one.read_bytes()
    rec = read_qtm_tsv(one)
    assert rec.markers == ("marker_1",)
    np.testing.assert_allclose(rec.positions[:, 0], np.round(data[:, 0], 3) / 1000.0, atol=1e-9)


def _header_file(tmp_path: Path, name: str, keys: list[str], body: str = "1\t0.0\t1.0\n") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(keys) + "\n" + body)
    return p


@pytest.mark.parametrize("name,keys,match", [
    ("t_a.tsv", ["NO_OF_SAMPLES\t10", "FREQUENCY\t1000", "DATA_INCLUDED\tAnalog",
                 "CHANNEL_NAMES\tEMG1\tEMG2"], r"t_a.tsv: line 4: not a marker export: a QTM "
                                               r"analog export .*_a.tsv; it has CHANNEL_NAMES"),
    ("t_f_1.tsv", ["NO_OF_SAMPLES\t10", "FREQUENCY\t1000", "DATA_INCLUDED\tForce",
                   "FORCE_PLATE_TYPE\t2", "FORCE_PLATE_MODEL\tAMTI"],
     r"line 4: not a marker export: a QTM force export .*_f_<plate>.tsv"),
    ("t_s_Bob.tsv", ["NO_OF_FRAMES\t10", "FREQUENCY\t100", "DATA_INCLUDED\tSkeleton",
                     "SKELETON\tBob"], r"a QTM skeleton export .*_s_<skeleton>.tsv"),
    ("t_2d.tsv", ["NO_OF_FRAMES\t10", "NO_OF_CAMERAS\t4", "FREQUENCY\t100",
                  "DATA_INCLUDED\t2D"], r"line 4: not a marker export: DATA_INCLUDED is '2D' "
                                        r"\(a QTM 2D export\)"),
])
def test_other_qtm_exports_say_what_they_are(tmp_path: Path, name: str, keys: list[str],
                                             match: str) -> None:
    with pytest.raises(InputError, match=match):
        read_qtm_tsv(_header_file(tmp_path, name, keys))
