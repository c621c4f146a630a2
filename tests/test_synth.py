"""Tests of the synthetic-session generator and its QTM writers (mocapwhip.synth)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from mocapwhip.synth import (
    ArmGeometry,
    LabFrame,
    TrialSpec,
    arm_points,
    default_session_spec,
    make_trial,
    write_c3d,
    write_qtm_tsv,
)

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"


# -- an independent minimal reader of the TSV layout -------------------------------------------
def read_tsv(path: Path) -> tuple[dict[str, list[str]], list[str], np.ndarray, np.ndarray, bytes]:
    """Header keys -> values, marker names, frames (n,), positions (n, m, 3) mm (NaN missing),
    and the raw bytes. A ``0.000`` triplet counts as missing, as QTM means it."""
    raw = path.read_bytes()
    lines = raw.decode("ascii").split("\r\n")
    assert lines[-1] == ""
    lines = lines[:-1]
    header: dict[str, list[str]] = {}
    i = 0
    while not lines[i].startswith("Frame\t"):
        key, *vals = lines[i].split("\t")
        header.setdefault(key, []).extend(vals if key != "EVENT" else ["|".join(vals)])
        i += 1
    names = header["MARKER_NAMES"]
    cols = lines[i].split("\t")
    assert cols[-1] == "" and cols[:2] == ["Frame", "Time"]
    assert cols[2:-1] == [f"{n} {a}" for n in names for a in "XYZ"]
    rows = [ln.split("\t") for ln in lines[i + 1:]]
    assert all(len(r) == 2 + 3 * len(names) for r in rows)
    frames = np.array([int(r[0]) for r in rows])
    vals = np.array([[float(v) for v in r[2:]] for r in rows]).reshape(len(rows), len(names), 3)
    vals[np.all(vals == 0.0, axis=2)] = np.nan
    vals[np.any(np.isnan(vals), axis=2)] = np.nan
    return header, names, frames, vals, raw


def _positions(rng: np.random.Generator, n: int = 40, m: int = 4) -> np.ndarray:
    pos = rng.normal(scale=0.5, size=(n, m, 3)) + np.array([1.0, 0.5, 1.2])
    pos[5:9, 1] = np.nan
    pos[20, m - 1, 2] = np.nan      # one NaN coordinate drops the whole triplet
    return pos


@pytest.mark.parametrize("missing", ["zero", "nan"])
def test_tsv_round_trip(tmp_path: Path, rng: np.random.Generator, missing: str) -> None:
    pos = _positions(rng)
    names = ["shoulder", "handle", "W01", "W02"]
    path = write_qtm_tsv(tmp_path / "t.tsv", names, pos, frequency_hz=100.0, missing=missing,
                         events=[("hit", 12, 0.11)])
    header, got_names, frames, mm, raw = read_tsv(path)
    assert got_names == names
    assert header["NO_OF_FRAMES"] == ["40"] and header["NO_OF_MARKERS"] == ["4"]
    assert header["FREQUENCY"] == ["100"] and header["DATA_INCLUDED"] == ["3D"]
    assert header["TRAJECTORY_TYPES"] == ["Measured"] * 4
    assert header["EVENT"] == ["hit|12|0.110"]
    np.testing.assert_array_equal(frames, np.arange(1, 41))
    bad = ~np.all(np.isfinite(pos), axis=2)
    np.testing.assert_array_equal(np.isnan(mm[..., 0]), bad)
    # 3 decimals in mm: rounding error at most 0.0005 mm
    np.testing.assert_allclose(mm[~bad], pos[~bad] * 1000.0, atol=5e-4 + 1e-9, rtol=0)
    token = b"\t0.000\t0.000\t0.000" if missing == "zero" else b"\tnan\tnan\tnan"
    assert raw.count(token) == int(bad.sum())
    assert b"\n" not in raw.replace(b"\r\n", b"")          # CRLF only
    assert b"-0.000" not in raw


def test_tsv_header_matches_real_export(tmp_path: Path, rng: np.random.Generator,
                                        shared_qtm: Path) -> None:
    """Our header keys come in the order of a real recent QTM export, with the same shape."""
    path = write_qtm_tsv(tmp_path / "t.tsv", ["a", "b"], _positions(rng, m=2),
                         frequency_hz=100.0)
    def keys(p: Path) -> list[str]:
        out = []
        for line in p.read_bytes().split(b"\r\n"):
            k = line.split(b"\t")[0].decode()
            out.append(k)
            if k == "Frame":
                break
        return out
    real = shared_qtm / "reiv27_Measurement1.tsv"
    assert keys(path) == keys(real)
    ours_ts = path.read_bytes().split(b"\r\n")[7].split(b"\t")
    real_ts = real.read_bytes().split(b"\r\n")[7].split(b"\t")
    assert len(ours_ts) == len(real_ts) == 3
    assert len(ours_ts[1]) == len(real_ts[1])               # "YYYY-MM-DD, hh:mm:ss.fff"


def test_c3d_round_trip(tmp_path: Path, rng: np.random.Generator) -> None:
    ezc3d = pytest.importorskip("ezc3d")
    pos = _positions(rng)
    names = ["shoulder", "handle", "W01", "W02"]
    path = write_c3d(tmp_path / "t.c3d", names, pos, frequency_hz=100.0)
    c3d = ezc3d.c3d(str(path))
    assert list(c3d["parameters"]["POINT"]["LABELS"]["value"]) == names
    assert float(c3d["parameters"]["POINT"]["RATE"]["value"][0]) == 100.0
    assert c3d["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    pts = c3d["data"]["points"][:3].transpose(2, 1, 0)       # (n, m, 3) mm
    res = c3d["data"]["meta_points"]["residuals"][0].T       # (n, m)
    bad = ~np.all(np.isfinite(pos), axis=2)
    np.testing.assert_array_equal(res < 0, bad)
    np.testing.assert_allclose(pts[~bad], pos[~bad] * 1000.0, rtol=1e-6, atol=1e-3)


def test_writers_reject_bad_shapes(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"positions_m: expected shape \(n_frames, 2, 3\)"):
        write_qtm_tsv(tmp_path / "x.tsv", ["a", "b"], np.zeros((5, 3, 3)), frequency_hz=100)
    with pytest.raises(ValueError, match="unique"):
        write_qtm_tsv(tmp_path / "x.tsv", ["a", "a"], np.zeros((5, 2, 3)), frequency_hz=100)
    assert not (tmp_path / "x.tsv").exists()


def test_arm_segments_keep_their_lengths(rng: np.random.Generator) -> None:
    geo = ArmGeometry()
    handle = rng.uniform(-0.2, 0.2, size=(200, 2))
    arm = arm_points(handle, geometry=geo)
    np.testing.assert_allclose(np.linalg.norm(arm["elbow"] - arm["shoulder"], axis=1),
                               geo.upper_arm_m, rtol=1e-12)
    r = np.linalg.norm(arm["wrist"] - arm["shoulder"], axis=1)
    reach = np.linalg.norm(handle - arm["shoulder"], axis=1) - geo.hand_m
    ok = reach < 0.99 * (geo.upper_arm_m + geo.forearm_m)     # reachable: no clamping
    assert ok.mean() > 0.8
    np.testing.assert_allclose(np.linalg.norm(arm["wrist"] - arm["elbow"], axis=1)[ok],
                               geo.forearm_m, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(handle - arm["wrist"], axis=1)[ok], geo.hand_m,
                               rtol=1e-9)
    np.testing.assert_allclose(r[ok], reach[ok], rtol=1e-9)


def test_lab_frame_is_a_rigid_motion() -> None:
    fr = LabFrame(origin_m=(1.0, 2.0, 1.5), yaw_deg=30.0)
    axes = np.stack([fr.x_axis, fr.normal, fr.z_axis])
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-15)
    p = fr.to_lab(np.array([[0.3, -0.5]]), np.array([0.1]))[0]
    d = p - np.array(fr.origin_m)
    assert d @ fr.x_axis == pytest.approx(0.3) and d @ fr.z_axis == pytest.approx(-0.5)
    assert d @ fr.normal == pytest.approx(0.1)
    assert abs(fr.x_axis[0]) < 0.9      # the plane frame is not the lab frame


@dataclass(frozen=True)
class _HangingSim:
    t: np.ndarray
    handle: np.ndarray
    tip: np.ndarray
    points: np.ndarray


def _stiff_rod(params: object, handle: object, t: np.ndarray) -> _HangingSim:
    """A stand-in engine: a rigid whip hanging straight down from the handle."""
    h = handle.position(t)  # type: ignore[attr-defined]
    pts = h[:, None, :] + np.stack([np.zeros(21), -0.05 * np.arange(21)], axis=1)[None]
    return _HangingSim(t=t, handle=h, tip=pts[:, -1], points=pts)


def test_make_trial_markers_noise_and_occlusions(rng: np.random.Generator) -> None:
    session = default_session_spec(tune_targets=False, noise_mm=1.5)
    spec = TrialSpec("t", "strike", dict(x_i=0.0, z_i=0.0, x_f=0.3, z_f=0.1, t_f=1.0), "A")
    tr = make_trial(spec, session, target_xz=[0.35, -0.9], rng=rng, simulate=_stiff_rod,
                    whip=object())
    n = tr.time.size
    assert n == int(round(spec.duration_s * 100)) + 1
    assert tr.markers[:5] == ("shoulder", "elbow", "wrist", "handle", "target")
    assert tr.markers[5:] == tuple(f"W{j:02d}" for j in range(1, 21))
    # noise: isotropic, 1.5 mm per coordinate (within 10 % on ~20,000 samples)
    err = (tr.positions_m - tr.true_positions_m)[np.isfinite(tr.positions_m)]
    assert np.std(err) == pytest.approx(0.0015, rel=0.1)
    # the handle's true path, mapped back to the plane, is the minimum-jerk path
    fr = session.frame
    d = tr.true_positions_m[:, 3] - np.array(fr.origin_m)
    xz = np.stack([d @ fr.x_axis, d @ fr.z_axis], axis=1)
    np.testing.assert_allclose(xz, spec.path().position(tr.time), atol=1e-12)
    np.testing.assert_allclose(d @ fr.normal, 0.0, atol=1e-12)
    # occlusions: the static target never, the outer links more than the inner ones
    miss = tr.missing_fraction
    assert miss["target"] == 0.0
    outer = np.mean([miss[f"W{j:02d}"] for j in range(15, 21)])
    inner = np.mean([miss[f"W{j:02d}"] for j in range(1, 7)])
    assert outer > 2 * inner and 0.01 < outer < 0.3
    # the stand-in's tip is 1 m below the handle: its closest approach to the target is the
    # handle path's closest approach to the target shifted up by 1 m
    fine = np.linspace(0.0, tr.time[-1], 20001)
    d_ref = np.min(np.linalg.norm(spec.path().position(fine) - [0.35, 0.1], axis=1))
    assert tr.min_distance_m == pytest.approx(d_ref, abs=1e-4)


def test_make_trial_is_deterministic() -> None:
    session = default_session_spec(tune_targets=False)
    spec = session.trials[0]
    a = make_trial(spec, session, target_xz=None, rng=np.random.default_rng(5),
                   simulate=_stiff_rod, whip=object())
    b = make_trial(spec, session, target_xz=None, rng=np.random.default_rng(5),
                   simulate=_stiff_rod, whip=object())
    np.testing.assert_array_equal(a.positions_m, b.positions_m)
    np.testing.assert_array_equal(a.target_xz, b.target_xz)


def test_default_session_covers_both_strategies_and_three_targets() -> None:
    spec = default_session_spec()
    strategies = [t.strategy for t in spec.trials]
    assert len(spec.trials) >= 6
    assert strategies.count("prepare_strike") * 2 >= len(spec.trials) - 1
    assert strategies.count("strike") * 2 >= len(spec.trials) - 1
    assert len({t.target_group for t in spec.trials}) >= 3
    assert any(t.c3d for t in spec.trials)
    for t in spec.trials:            # human-like: durations 1-2 s, hand within +-0.2 m
        p = t.path()
        assert 0.8 <= p.duration_s <= 2.5
        xs = p.position(np.linspace(p.t0, p.t_end, 200))
        assert np.all(np.abs(xs) <= 0.2 + 1e-9)


# -- the bundled sample session ----------------------------------------------------------------
def _truth() -> dict:
    import json

    return json.loads((SAMPLE / "truth.json").read_text())


def _plane_xz(truth: dict, lab_mm: np.ndarray) -> np.ndarray:
    pl = truth["plane"]
    d = lab_mm / 1000.0 - np.array(pl["origin_m"])
    return np.stack([d @ np.array(pl["x_axis"]), d @ np.array(pl["z_axis"])], axis=-1)


def test_sample_session_matches_its_truth() -> None:
    """Every bundled trial: the recorded handle follows the true minimum-jerk path within the
    noise, the target marker sits on the true target, and the whip is 1 m long at rest."""
    from mocapwhip.minjerk import path_from_params

    truth = _truth()
    assert truth["synthetic"] is True
    assert truth["whip"]["stiffness"] == 0.05 and truth["whip"]["damping"] == 0.005
    assert {t["strategy"] for t in truth["trials"]} == {"strike", "prepare_strike"}
    assert len({tuple(t["target_xz_m"]) for t in truth["trials"]}) >= 3
    for tt in truth["trials"]:
        header, names, frames, mm, raw = read_tsv(SAMPLE / f"{tt['name']}.tsv")
        # the missing-data style of the truth file, and only that one
        zero, nan = b"\t0.000\t0.000\t0.000", b"\tnan\tnan\tnan"
        used, other = (zero, nan) if tt["missing_style"] == "zero" else (nan, zero)
        assert raw.count(used) > 0 and raw.count(other) == 0
        assert header["FREQUENCY"] == ["100"] and len(frames) == tt["n_frames"]
        t = (frames - 1) / 100.0
        path = path_from_params(tt["strategy"], tt["params"], t0=tt["t0_s"])
        h = _plane_xz(truth, mm[:, names.index("handle")])
        ok = np.all(np.isfinite(h), axis=1)
        resid = h[ok] - path.position(t[ok])
        assert np.sqrt(np.mean(resid**2)) == pytest.approx(truth["noise_mm"] / 1000, rel=0.15)
        tg = _plane_xz(truth, mm[:, names.index("target")])
        np.testing.assert_allclose(tg.mean(axis=0), tt["target_xz_m"], atol=3e-4)
        # at rest (first frame) the tip hangs 1 m below the handle, in the plane
        tip0 = _plane_xz(truth, np.nanmean(mm[:5, names.index("W20")], axis=0))
        np.testing.assert_allclose(tip0 - h[0], [0.0, -1.0], atol=4e-3)
        # the tip markers really drop out, the handle is mostly seen
        assert np.isnan(mm[:, names.index("W20"), 0]).mean() > 0.005
        assert np.isnan(mm[:, names.index("handle"), 0]).mean() < 0.05
        # the true tip came near the target (a few mm: anchors are nudged, others tuned)
        assert tt["min_distance_m"] < 0.01


def test_sample_c3d_equals_its_tsv() -> None:
    ezc3d = pytest.importorskip("ezc3d")
    _, names, _, mm, _ = read_tsv(SAMPLE / "trial01.tsv")
    c3d = ezc3d.c3d(str(SAMPLE / "trial01.c3d"))
    assert list(c3d["parameters"]["POINT"]["LABELS"]["value"]) == names
    pts = c3d["data"]["points"][:3].transpose(2, 1, 0)
    np.testing.assert_array_equal(np.isnan(pts[..., 0]), np.isnan(mm[..., 0]))
    ok = np.isfinite(mm)
    np.testing.assert_allclose(pts[ok], mm[ok], atol=5e-4 + 1e-6 * np.abs(mm[ok]).max())


def test_sample_session_is_reproducible(tmp_path: Path) -> None:
    """Regenerating the first trial (a group anchor: no tuning) gives the bundled file back
    (to 0.01 mm, allowing for last-digit changes of the engine's numerics)."""
    from dataclasses import replace

    from mocapwhip.synth import make_session, write_session

    session = default_session_spec()
    session = replace(session, trials=session.trials[:1])
    trials = make_session(session)
    write_session(tmp_path, trials, session)
    _, names_a, _, a, _ = read_tsv(SAMPLE / "trial01.tsv")
    _, names_b, _, b, _ = read_tsv(tmp_path / "trial01.tsv")
    assert names_a == names_b
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], atol=0.01)


def test_a_strike_sequence_is_its_strikes_one_after_the_other() -> None:
    from mocapwhip.synth import CaptureSpec, StrikeSequence

    cap = default_session_spec().captures[0]
    paths = cap.paths()
    seq = StrikeSequence(paths)
    for k, p in enumerate(paths):
        # inside strike k the sequence is strike k's own path, value and derivatives
        t = np.linspace(p.t0, p.t_end, 50)
        for order in range(4):
            np.testing.assert_allclose(seq.derivative(t, order), p.derivative(t, order),
                                       atol=1e-12)
        # at rest before it (after the last one) the handle holds still where it will start
        rest = np.linspace((paths[k - 1].t_end if k else 0.0), p.t0, 7)
        np.testing.assert_allclose(seq.position(rest), np.tile(p.start_point, (7, 1)),
                                   atol=1e-12)
        np.testing.assert_allclose(seq.velocity(rest), 0.0, atol=1e-12)
    assert cap.strike_names() == ("trial07-1", "trial07-2", "trial07-3")
    with pytest.raises(ValueError, match="strike 2 starts at"):
        CaptureSpec("bad", (cap.strikes[0], cap.strikes[2]))


def test_sample_capture_of_three_strikes_matches_its_truth() -> None:
    """The bundled capture of several strikes: the recorded handle follows the true sequence of
    minimum-jerk paths within the noise, holds still between them, and the target marker sits
    on the true target."""
    from mocapwhip.minjerk import path_from_params
    from mocapwhip.synth import StrikeSequence

    truth = _truth()
    (cap,) = truth["captures"]
    assert [s["name"] for s in cap["strikes"]] == ["trial07-1", "trial07-2", "trial07-3"]
    assert [s["strategy"] for s in cap["strikes"]] == ["strike", "prepare_strike",
                                                       "prepare_strike"]
    assert cap["name"] not in {t["name"] for t in truth["trials"]}
    _, names, frames, mm, _ = read_tsv(SAMPLE / f"{cap['name']}.tsv")
    assert len(frames) == cap["n_frames"]
    t = (frames - 1) / 100.0
    paths = [path_from_params(s["strategy"], s["params"], t0=s["t0_s"]) for s in cap["strikes"]]
    h = _plane_xz(truth, mm[:, names.index("handle")])
    ok = np.all(np.isfinite(h), axis=1)
    resid = h[ok] - StrikeSequence(tuple(paths)).position(t[ok])
    assert np.sqrt(np.mean(resid**2)) == pytest.approx(truth["noise_mm"] / 1000, rel=0.15)
    for before, after in zip(paths[:-1], paths[1:], strict=True):
        assert after.t0 - before.t_end >= 1.0                  # at least 1 s of rest between
        np.testing.assert_allclose(after.start_point, before.end_point, atol=1e-12)
    tg = _plane_xz(truth, mm[:, names.index("target")])
    np.testing.assert_allclose(tg.mean(axis=0), cap["target_xz_m"], atol=3e-4)
    assert cap["strikes"][0]["min_distance_m"] < 0.01        # the first strike sets the target
    assert t[-1] < 8.0          # short enough for the identification (8 s at most per trial)
