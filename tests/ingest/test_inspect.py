"""inspect: events with their context, optional roles as information only."""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np

from mocapwhip.ingest import inspect_file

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
