"""C3D reader: files written with ezc3d in the test, and the real QTM C3D."""

from __future__ import annotations

import struct
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.ingest import ModelOutputWarning, ingest_file
from mocapwhip.ingest.c3d import read_c3d


def _write(path: Path, pts_units: np.ndarray, labels: list[str], *, rate: float = 200.0,
           units: str = "mm", residual: np.ndarray | None = None,
           long_frames: bool = False, point_params: dict | None = None) -> None:
    m, n = pts_units.shape[1], pts_units.shape[2]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = labels
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    if long_frames:
        c.add_parameter("POINT", "LONG_FRAMES", [float(n)])
    for key, value in (point_params or {}).items():
        c.add_parameter("POINT", key, value)
    pts = np.ones((4, m, n))
    pts[:3] = pts_units
    c["data"]["points"] = pts
    if residual is not None:
        c["data"]["meta_points"] = {"residuals": residual[None],
                                    "camera_masks": np.zeros((7, m, n), bool)}
    c.write(str(path))


def test_roundtrip_with_missing(tmp_path: Path, rng: np.random.Generator) -> None:
    n, m = 300, 3
    xyz_mm = rng.uniform(-1000, 2000, (3, m, n))
    res = np.zeros((m, n))
    res[1, 40:60] = -1.0
    p = tmp_path / "t.c3d"
    _write(p, xyz_mm, ["W01", "W02", "Handle"], residual=res)
    rec = read_c3d(p)
    assert rec.markers == ("W01", "W02", "Handle")
    assert rec.frequency_hz == 200.0 and rec.n_frames == n
    np.testing.assert_array_equal(rec.frame, np.arange(1, n + 1))
    np.testing.assert_allclose(rec.time, np.arange(n) / 200.0)
    expect = np.transpose(xyz_mm, (2, 1, 0)) / 1000.0
    expect[40:60, 1] = np.nan
    np.testing.assert_allclose(rec.positions, expect, rtol=1e-6, atol=1e-6)  # float32 storage
    assert rec.missing.sum() == 20


@pytest.mark.parametrize("units,scale", [("m", 1.0), ("cm", 0.01)])
def test_units(tmp_path: Path, units: str, scale: float) -> None:
    xyz = np.arange(3 * 2 * 10, dtype=float).reshape(3, 2, 10)
    p = tmp_path / "u.c3d"
    _write(p, xyz, ["a", "b"], units=units, rate=100.0)
    rec = read_c3d(p)
    np.testing.assert_allclose(rec.positions[:, :, :], np.transpose(xyz, (2, 1, 0)) * scale,
                               rtol=1e-6)


def test_long_frames(tmp_path: Path) -> None:
    n = 70_000  # above the 16-bit frame count of the C3D header
    x = np.arange(n, dtype=float) % 5000
    xyz = np.stack([x, 2 * x, -x])[:, None, :]
    p = tmp_path / "long.c3d"
    _write(p, xyz, ["tip"], rate=100.0, long_frames=True)
    rec = read_c3d(p)
    assert rec.n_frames == n and rec.header["long_frames"] == n
    np.testing.assert_allclose(rec.positions[[0, 65534, 65535, n - 1], 0, 1],
                               2 * x[[0, 65534, 65535, n - 1]] / 1000.0)


def test_truncated_c3d_is_refused(tmp_path: Path) -> None:
    """A file cut inside a frame: ezc3d reads what is there, the file's counts say more."""
    n, m = 300, 4
    p = tmp_path / "full.c3d"
    _write(p, np.ones((3, m, n)), ["a", "b", "c", "d"])
    assert read_c3d(p).n_frames == n
    raw = p.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[:len(raw) - 100 * 16 * m - 24])  # 100 frames and a part of one more
    with pytest.raises(InputError, match=r"cut.c3d: the header and POINT:FRAMES say 300 frames "
                                         r"but the data block holds 203 and ends inside frame "
                                         r"204: truncated"):
        read_c3d(cut)


def _set_frame_counts(path: Path, last: int, *, point_frames: bool) -> None:
    """Write ``last`` into the header's last-frame word (and into POINT:FRAMES)."""
    raw = bytearray(path.read_bytes())
    raw[8:10] = struct.pack("<H", last)  # word 5 of the header: last frame (Intel order)
    if point_frames:
        i = raw.index(b"FRAMES", (raw[0] - 1) * 512)  # the first is POINT:FRAMES
        assert raw[i - 2] in (6, 256 - 6) and raw[i + 8] == 2 and raw[i + 9] == 0  # int16 scalar
        raw[i + 10:i + 12] = struct.pack("<H", last)
    path.write_bytes(bytes(raw))


@pytest.mark.parametrize("point_frames", [False, True])
def test_stated_count_above_a_cleanly_ending_data_block_is_read(
        tmp_path: Path, rng: np.random.Generator, point_frames: bool) -> None:
    """As in NDI Optotrak files: the header (and POINT:FRAMES, though ezc3d reports the frames
    it read) say 1149 frames; the data block holds 29 and ends at a whole frame."""
    n = 29
    xyz = rng.uniform(-500, 500, (3, 2, n))
    p = tmp_path / "opto.c3d"
    _write(p, xyz, ["a", "b"], rate=30.0)
    _set_frame_counts(p, 1149, point_frames=point_frames)
    rec = read_c3d(p)
    assert rec.n_frames == n and rec.header["frames_in_header"] == 1149
    assert rec.header["frames_declared"] == (1149 if point_frames else n)
    np.testing.assert_allclose(rec.positions, np.transpose(xyz, (2, 1, 0)) / 1000.0, rtol=1e-6)
    expect = "ends cleanly after 29: 29 frames were read" if point_frames else \
        "header says frames 1-1149 (1149) but POINT:FRAMES and the data block hold 29"
    assert any(expect in s for s in rec.notes), rec.notes


def test_real_optotrak_layout(tmp_path: Path, rng: np.random.Generator) -> None:
    """A data block cut at a frame boundary is read like the NDI file, with the note."""
    n, m = 300, 4
    p = tmp_path / "full.c3d"
    _write(p, rng.uniform(0, 10, (3, m, n)), ["a", "b", "c", "d"])
    raw = p.read_bytes()
    start = 3 * 512  # DATA_START of ezc3d's files with one parameter block
    q = tmp_path / "short.c3d"
    q.write_bytes(raw[:start + 120 * 16 * m])
    rec = read_c3d(q)
    assert rec.n_frames == 120 and "120 frames were read" in rec.notes[0]


def test_model_outputs_are_not_markers(tmp_path: Path, rng: np.random.Generator) -> None:
    """A C3D after a gait model: angles (deg) and forces stored as POINTs are left out."""
    n = 120
    labels = ["W01", "W02", "Handle", "LHipAngles", "RKneeAngles", "LAnkleForce", "LHipPower"]
    xyz = rng.uniform(-800, 800, (3, len(labels), n))
    xyz[:, 3:] *= 50.0  # angles in degrees, forces in N: far off any marker
    p = tmp_path / "cgm2.c3d"
    _write(p, xyz, labels, point_params={
        "ANGLES": ["LHipAngles", "RKneeAngles"], "ANGLE_UNITS": ["deg"],
        "FORCES": ["LAnkleForce"], "MOMENTS": ["LAnkleMoment"], "POWERS": ["LHipPower"]})
    rec = read_c3d(p)
    assert rec.markers == ("W01", "W02", "Handle")
    np.testing.assert_allclose(rec.positions, np.transpose(xyz[:, :3], (2, 1, 0)) / 1000.0,
                               rtol=1e-6)
    mo = rec.header["model_outputs"]
    assert mo["ANGLES"] == {"count": 2, "labels": ["LHipAngles", "RKneeAngles"], "units": "deg"}
    assert mo["FORCES"]["count"] == 1 and mo["POWERS"]["count"] == 1
    assert "MOMENTS" not in mo  # its label is not a point of the file
    with pytest.warns(ModelOutputWarning, match="2 ANGLES, 1 FORCES, 1 POWERS"):
        trial = ingest_file(p)
    assert trial.markers == ("W01", "W02", "Handle")
    dropped = {d["group"]: d["count"] for d in trial.metadata["model_outputs_dropped"]}
    assert dropped == {"ANGLES": 2, "FORCES": 1, "POWERS": 1}
    assert set(trial.metadata["plane_detection"]["markers_used"]) <= {"W01", "W02", "Handle"}


def test_only_model_outputs_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "angles.c3d"
    _write(p, np.ones((3, 2, 10)), ["LHipAngles", "RHipAngles"],
           point_params={"ANGLES": ["LHipAngles", "RHipAngles"]})
    with pytest.raises(InputError, match=r"angles.c3d: C3D file has no marker points: all 2 "
                                         r"points are model outputs \(ANGLES\)"):
        read_c3d(p)


def test_event_contexts(tmp_path: Path) -> None:
    p = tmp_path / "ev.c3d"
    _write(p, np.ones((3, 1, 400)), ["a"])
    c = ezc3d.c3d(str(p))
    c.add_parameter("EVENT", "USED", [2])
    c.add_parameter("EVENT", "LABELS", ["Foot Strike", "Foot Off"])
    c.add_parameter("EVENT", "CONTEXTS", ["Left", "Right"])
    c.add_parameter("EVENT", "TIMES", np.array([[0.0, 0.0], [1.23, 1.5]]))
    c.write(str(p))
    ev = read_c3d(p).header["events"]
    assert [(e["context"], e["name"]) for e in ev] == [("Left", "Foot Strike"),
                                                        ("Right", "Foot Off")]
    assert ev[0]["time_s"] == pytest.approx(1.23, abs=1e-6)


def test_real_qtm_c3d(shared_qtm: Path) -> None:
    p = shared_qtm / "ezc3d_Qualisys.c3d"
    raw = ezc3d.c3d(str(p))
    rec = read_c3d(p)
    assert rec.n_frames == 340 and len(rec.markers) == 55 and rec.frequency_hz == 200.0
    assert (rec.frame[0], rec.frame[-1]) == (705, 1044)  # cropped: QTM's numbering kept
    assert rec.markers[0] == "L_IAS"
    np.testing.assert_allclose(rec.positions[10, 3], raw["data"]["points"][:3, 3, 10] / 1000.0)
    assert [e["name"] for e in rec.header["events"]][:3] == ["LHS", "RTO", "RHS"]
    assert rec.header["events"][0]["time_s"] == pytest.approx(3.59, abs=1e-6)


def test_bad_c3d(tmp_path: Path) -> None:
    p = tmp_path / "junk.c3d"
    p.write_bytes(b"not a c3d file at all" * 40)
    with pytest.raises(InputError, match="not a readable C3D"):
        read_c3d(p)
    e = tmp_path / "empty.c3d"
    e.write_bytes(b"")
    with pytest.raises(InputError, match="empty file"):
        read_c3d(e)
    q = tmp_path / "dup.c3d"
    _write(q, np.ones((3, 2, 5)), ["a", "a"])
    with pytest.raises(InputError, match="duplicate point label 'a'"):
        read_c3d(q)
    allmiss = tmp_path / "allmiss.c3d"
    _write(allmiss, np.ones((3, 1, 5)), ["a"], residual=-np.ones((1, 5)))
    with pytest.raises(InputError, match="no valid marker sample"):
        read_c3d(allmiss)
