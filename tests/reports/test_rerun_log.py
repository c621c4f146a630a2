"""The rerun recording, read back with rerun's own chunk API."""

from __future__ import annotations

import numpy as np
from rerun.chunk import RrdReader

from mocapwhip.reports.rerun_log import (simulated_points, write_recording,
                                         write_session_recording)
from mocapwhip.reports.results import load_results
from mocapwhip.whip.files import SimSamples as SimRecord

from reports_synthetic import LINK, N_FRAMES, N_LINKS


def _rows(path):
    rows: dict[str, int] = {}
    timelines: dict[str, set[str]] = {}
    for ch in RrdReader(path).stream():
        rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
        timelines.setdefault(ch.entity_path, set()).update(ch.timeline_names)
    return rows, timelines


def test_recording_holds_entities_and_frames(results_dir, tmp_path):
    root, _ = results_dir
    tr = {t.name: t for t in load_results(root).trials}["strike01"]
    out = tmp_path / "s.rrd"
    info = write_recording(tr.trial, out=out, sim=tr.sim, robot=tr.robot)
    assert out.exists() and not list(tmp_path.glob(".*.tmp"))
    rows, timelines = _rows(out)
    assert rows["/world/markers"] == N_FRAMES
    assert rows["/world/whip/recorded"] == N_FRAMES
    assert rows["/plots/speed/handle"] == rows["/plots/speed/tip"] == N_FRAMES
    assert rows["/world/handle/path"] == 1 and rows["/world/target"] == 1
    # 1501 samples at 2 ms, decimated to the 10 ms frame spacing
    assert rows["/world/whip/simulated"] == 301
    assert rows["/plots/lambda/norm"] == 1501
    for i in range(1, 8):
        assert rows[f"/plots/robot/q{i}"] == rows[f"/plots/robot/dq{i}"] == 4001
    assert {"time", "frame"} <= timelines["/world/markers"]
    assert timelines["/plots/robot/q1"] == {"robot_time"}
    assert {k.lstrip("/"): v for k, v in rows.items() if k != "/__properties"} == dict(info.entities)
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_markers_per_frame_skip_missing_samples(results_dir, tmp_path):
    root, _ = results_dir
    tr = {t.name: t for t in load_results(root).trials}["strike01"]
    out = tmp_path / "m.rrd"
    write_recording(tr.trial, out=out)
    lengths = []
    for ch in RrdReader(out).stream():
        if ch.entity_path == "/world/markers":
            col = ch.to_record_batch().column("Points3D:positions")
            lengths += [len(v) for v in col.to_pylist()]
    m = len(tr.trial.markers)
    expect = np.isfinite(tr.trial.positions).all(axis=2).sum(axis=1)
    assert sorted(lengths) == sorted(expect.tolist())
    assert max(lengths) == m and min(lengths) == m - 1  # link 3 is missing for 41 frames


def test_simulated_points_rebuild_a_consistent_whip(rng):
    n = 200
    q = rng.uniform(-0.6, 0.6, (n, N_LINKS))
    handle = rng.normal(0.0, 0.1, (n, 2))
    theta = np.cumsum(q, axis=1)
    for sense in (1.0, -1.0):
        tip = handle + LINK * np.stack([sense * np.sin(theta).sum(1), -np.cos(theta).sum(1)], 1)
        sim = SimRecord(t=np.arange(n) * 0.01, handle=handle, tip=tip, lam=np.zeros((n, 2)), q=q)
        pts = simulated_points(sim)  # link length and rotation sense inferred from the tip
        assert pts.shape == (n, N_LINKS + 1, 2)
        np.testing.assert_allclose(pts[:, -1], tip, atol=1e-12)
        np.testing.assert_allclose(pts[:, 0], handle, atol=0)
        np.testing.assert_allclose(np.hypot(*np.diff(pts, axis=1).transpose(2, 0, 1)), LINK,
                                   rtol=1e-12)
        given = simulated_points(sim, link_lengths=np.full(N_LINKS, LINK))
        np.testing.assert_allclose(given, pts, atol=1e-12)


def test_session_recording_holds_every_trial(results_dir, tmp_path):
    root, _ = results_dir
    out = tmp_path / "session.rrd"
    info = write_session_recording(root, out=out)
    rows, timelines = _rows(out)
    assert info.n_frames == 2 * N_FRAMES
    for name in ("strike01", "prep01"):
        assert rows[f"/trials/{name}/world/markers"] == N_FRAMES
        assert rows[f"/trials/{name}/world/whip/simulated"] == 301
        assert timelines[f"/trials/{name}/world/markers"] == {"time", "frame"}
    assert rows["/trials/strike01/plots/robot/q4"] == 4001
    assert not any(k.startswith("/trials/prep01/plots/robot") for k in rows)
