"""C3D reader: files written with ezc3d in the test, and the real QTM C3D."""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.ingest.c3d import read_c3d


def _write(path: Path, pts_units: np.ndarray, labels: list[str], *, rate: float = 200.0,
           units: str = "mm", residual: np.ndarray | None = None,
           long_frames: bool = False) -> None:
    m, n = pts_units.shape[1], pts_units.shape[2]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = labels
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    if long_frames:
        c.add_parameter("POINT", "LONG_FRAMES", [float(n)])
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
    """A file cut inside its data block: ezc3d reads what is there, the header says more."""
    n, m = 300, 4
    p = tmp_path / "full.c3d"
    _write(p, np.ones((3, m, n)), ["a", "b", "c", "d"])
    assert read_c3d(p).n_frames == n
    raw = p.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[:len(raw) - 100 * 16 * m])  # drop 100 frames of 4 float32 words each
    with pytest.raises(InputError, match=r"frames 1-300 \(300\) but the data block holds "
                                         r"\d+: truncated"):
        read_c3d(cut)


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
