"""Strike splitting: synthetic captures of minimum-jerk strikes separated by rest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.ingest import read_trial, write_trial
from mocapwhip.ingest.strikes import find_strikes, handle_speed
from mocapwhip.minjerk import MinJerkPath, prepare_strike_path, strike_path

from ingest_synth import smooth_paths, tsv_text


def _capture(paths: list[MinJerkPath], t_end: float, rng: np.random.Generator,
             noise_m: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """100 Hz lab positions (n, 3) of a handle that follows ``paths`` one after the other (each
    starting where the previous ended) and rests in between; 1 mm white noise."""
    t = np.arange(0.0, t_end, 0.01)
    xz = np.zeros((t.size, 2))
    offset = np.zeros(2)
    for path in paths:
        inside = t >= path.t0
        xz[inside] = (path.position(t[inside]) - path.start_point + offset)
        offset = offset + path.end_point - path.start_point
    lab = np.stack([0.5 + xz[:, 0], np.full(t.size, 0.2), 1.0 + xz[:, 1]], axis=1)
    return t, lab + rng.normal(0.0, noise_m, lab.shape)


def _strikes(t0s: list[float], rng: np.random.Generator) -> list[MinJerkPath]:
    out = []
    for k, t0 in enumerate(t0s):
        d = rng.uniform(0.2, 0.5) * (1 if k % 2 == 0 else -1)
        out.append(strike_path(x_i=0.0, z_i=0.0, x_f=d, z_f=rng.uniform(-0.1, 0.1),
                               t_f=rng.uniform(0.4, 0.9), t0=t0))
    return out


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5])
def test_strikes_separated_by_rest(rng: np.random.Generator, count: int) -> None:
    t0s = [1.0 + 2.0 * k for k in range(count)]
    paths = _strikes(t0s, rng)
    t, p = _capture(paths, 1.0 + 2.0 * count + 0.5, rng)
    found = find_strikes(t, p)
    assert len(found) == count
    speed = handle_speed(t, p)
    for w, path in zip(found, paths, strict=True):
        # the window holds the whole movement, with rest before and after it
        assert w.start_s < path.t0 and w.end_s > path.t_end
        # the smoothing (0.1 s averages) spreads a fast strike's speed by up to ~0.1 s
        assert path.t0 - 0.1 <= w.onset_s < path.t0 + 0.2
        assert path.t_end - 0.2 < w.offset_s <= path.t_end + 0.1
        assert speed[w.start_index] < 0.05 and speed[w.stop_index - 1] < 0.05
        assert w.onset_s - w.start_s == pytest.approx(0.3, abs=0.011)
        true_peak = np.abs(path.velocity(t)).max(axis=0)
        assert 0.8 * np.hypot(*true_peak) < w.peak_speed_mps < 1.2 * np.hypot(*true_peak) + 0.05
    starts = [w.start_index for w in found] + [t.size]
    assert all(w.stop_index <= nxt for w, nxt in zip(found, starts[1:], strict=True))


@pytest.mark.parametrize("overlap", [0.0, 30.0, 70.0])
def test_preparing_and_striking_stays_one_strike(rng: np.random.Generator,
                                                 overlap: float) -> None:
    """Two overlapped (or back-to-back) segments with no rest between them are one strike."""
    prep = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.2, z1_f=0.05, t1_f=0.5, x2_f=0.3,
                               z2_f=0.0, t2_f=0.6, overlap=overlap, t0=1.0)
    first = strike_path(x_i=0.0, z_i=0.0, x_f=0.3, z_f=0.0, t_f=0.6, t0=3.5)
    t, p = _capture([prep, first], 6.0, rng)
    found = find_strikes(t, p)
    assert len(found) == 2
    assert found[0].start_s < prep.t0 and found[0].end_s > prep.t_end
    assert found[0].offset_s - found[0].onset_s > 0.8 * prep.duration_s


def test_no_rest_is_one_strike(rng: np.random.Generator) -> None:
    """A capture that starts and ends moving, with only brief pauses: one strike."""
    t = np.arange(0.0, 4.0, 0.01)
    lab = np.stack([0.3 * np.sin(2 * np.pi * 0.8 * t), 0 * t, 0.2 * np.cos(2 * np.pi * 0.4 * t)],
                   axis=1) + rng.normal(0, 1e-3, (t.size, 3))
    (w,) = find_strikes(t, lab)
    assert w.start_index == 0 and w.stop_index == t.size


def test_rest_only_and_gaps(rng: np.random.Generator) -> None:
    t = np.arange(0.0, 5.0, 0.01)
    still = np.array([0.5, 0.2, 1.0]) + rng.normal(0, 1e-3, (t.size, 3))
    assert find_strikes(t, still) == ()
    path = _strikes([1.5], rng)
    t, p = _capture(path, 4.0, rng)
    p[160:175] = np.nan  # the handle lost for 0.15 s in the middle of the strike
    (w,) = find_strikes(t, p)
    assert w.start_s < 1.5 < path[0].t_end < w.end_s


def test_bad_arguments() -> None:
    t = np.arange(10) / 100.0
    with pytest.raises(ValueError, match=r"handle_xyz_m: expected shape \(10, 3\) or \(10, 2\), "
                                         r"got \(9, 3\)"):
        find_strikes(t, np.zeros((9, 3)))
    with pytest.raises(ValueError, match="rest_speed_mps must be a positive number"):
        find_strikes(t, np.zeros((10, 3)), rest_speed_mps=0.0)
    with pytest.raises(TypeError):
        find_strikes(t, np.zeros((10, 3)), 0.05)  # options are keyword-only


def test_trial_window_keeps_times_and_roundtrips(tmp_path: Path,
                                                 rng: np.random.Generator) -> None:
    from mocapwhip.ingest import ingest_file

    names = ["Handle", "W01", "W02"]
    path = tmp_path / "s.tsv"
    data = smooth_paths(300, 3, 100.0, rng) * 1000.0
    path.write_text(tsv_text(names, data + rng.normal(0, 1, data.shape), first_frame=11))
    trial = ingest_file(path)
    assert trial.time[0] == pytest.approx(0.1)
    w = trial.window(0.6, 1.1, name="s_strike1")
    assert w.name == "s_strike1" and w.n_frames == 51
    assert w.time[0] == pytest.approx(0.6) and w.frame[0] == trial.frame[50] == 61
    np.testing.assert_array_equal(w.positions, trial.positions[50:101])
    assert w.metadata["window"]["parent"] == trial.name and w.roles == trial.roles
    pq, _ = write_trial(w, tmp_path / "out")
    back = read_trial(pq)
    np.testing.assert_array_equal(back.time, w.time)
    assert back.metadata["window"]["first_frame"] == int(trial.frame[50])
    with pytest.raises(InputError, match="holds 0 frame"):
        trial.window(100.0, 101.0)


def test_docstring_examples() -> None:
    import doctest

    import mocapwhip.ingest.strikes as module

    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0


def test_sample_session_trials_are_one_strike_each() -> None:
    """The bundled sample (synthetic, with its truth): each trial's window holds its movement."""
    import json

    from mocapwhip.ingest import read_recording

    sample = Path(__file__).resolve().parents[2] / "sample_data"
    truth = json.loads((sample / "truth.json").read_text())["trials"]
    for tr in truth:
        rec = read_recording(sample / f"{tr['name']}.tsv")
        handle = rec.positions[:, rec.markers.index("handle")]
        (w,) = find_strikes(rec.time, handle)
        assert w.start_s < tr["t0_s"] and w.end_s > tr["t_end_s"], tr["name"]
