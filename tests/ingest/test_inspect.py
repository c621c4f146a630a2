"""inspect: events with their context, optional roles as information only."""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np
import pytest

from mocapwhip.ingest import inspect_file, inspect_session

from ingest_synth import tsv_text


def test_c3d_events_show_their_context(tmp_path: Path, rng: np.random.Generator) -> None:
    p = tmp_path / "ev.c3d"
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["Handle"]
    pts = np.ones((4, 1, 300))
    pts[:3] = rng.uniform(0, 100, (3, 1, 300))
    c["data"]["points"] = pts
    c.add_parameter("EVENT", "USED", [2])
    c.add_parameter("EVENT", "LABELS", ["Foot Strike", "Foot Off"])
    c.add_parameter("EVENT", "CONTEXTS", ["Left", "Right"])
    c.add_parameter("EVENT", "TIMES", np.array([[0.0, 0.0], [1.23, 2.5]]))
    c.write(str(p))
    text = inspect_file(p).render()
    assert "Left Foot Strike at 1.230 s (frame 124)" in text
    assert "Right Foot Off at 2.500 s (frame 251)" in text


def test_full_body_sides_are_info_not_warnings(tmp_path: Path, rng: np.random.Generator) -> None:
    names = ["LSHO", "RSHO", "LELB", "RELB", "Handle", "W01", "W02"]
    p = tmp_path / "fb.tsv"
    p.write_text(tsv_text(names, rng.uniform(-500, 500, (40, len(names), 3))))
    ins = inspect_file(p)
    assert not [n for n in ins.notes if "ambiguous" in n]
    assert any(i.startswith("shoulder matches LSHO, RSHO") for i in ins.info)
    text = ins.render()
    assert "warning: role" not in text and "info: elbow matches LELB, RELB" in text
    assert dict(ins.markers)["Handle"] == "handle"


def _two_strikes_mm(rng: np.random.Generator) -> np.ndarray:
    """(500, 2, 3) mm: a handle striking twice (at 1 s and 3 s, rest between) and a link."""
    from mocapwhip.minjerk import strike_path

    t = np.arange(500) / 100.0
    x = np.zeros(t.size)
    for t0, d in ((1.0, 0.3), (3.0, -0.3)):
        x += strike_path(x_i=0, z_i=0, x_f=d, z_f=0, t_f=0.6, t0=t0).position(t)[:, 0]
    handle = np.stack([500 + 1000 * x, 200 + 0 * t, 1000 + 0 * t], axis=1)
    link = handle + [0.0, 0.0, -300.0]
    return np.stack([handle, link], axis=1) + rng.normal(0, 1.0, (t.size, 2, 3))


def test_inspect_session_folder(tmp_path: Path, rng: np.random.Generator,
                                capsys: pytest.CaptureFixture[str]) -> None:
    from mocapwhip.cli import main

    data = _two_strikes_mm(rng)
    (tmp_path / "capture.tsv").write_text(tsv_text(["Handle", "W01"], data))
    (tmp_path / "nohandle.tsv").write_text(tsv_text(["A", "B"], data))
    (tmp_path / "capture_a.tsv").write_text("NO_OF_SAMPLES\t10\nFREQUENCY\t1000\n"
                                            "CHANNEL_NAMES\tEMG1\n1\t0.5\n")
    s = inspect_session(tmp_path)
    by = {f.path.name: f for f in s.files}
    assert len(by["capture.tsv"].strikes) == 2 and by["capture.tsv"].roles["handle"] == "Handle"
    w1, w2 = by["capture.tsv"].strikes
    assert w1.start_s < 1.0 < 1.6 < w1.end_s < w2.start_s < 3.0 < 3.6 < w2.end_s
    assert by["nohandle.tsv"].strikes == () and "no handle" in by["nohandle.tsv"].notes[-1]
    assert "analog export" in by["capture_a.tsv"].error
    assert main(["inspect", str(tmp_path)]) == 2
    cap = capsys.readouterr()
    assert "capture strike 2: " in cap.out and "2 export(s) analyze would use" in cap.out
    errs = cap.err.strip().splitlines()
    assert len(errs) == 1 and errs[0].startswith("error: ") and "capture_a.tsv" in errs[0]
