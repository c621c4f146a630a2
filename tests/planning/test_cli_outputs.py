"""optimize and hitmap check their outputs before any simulation."""

from __future__ import annotations

import hashlib

import pytest

from mocapwhip.cli import main


@pytest.fixture
def no_work(monkeypatch):
    import mocapwhip.planning.hitmap as hitmap
    import mocapwhip.planning.optimize as optimize

    def fail(*args, **kwargs):
        raise AssertionError("work started before the output was checked")

    monkeypatch.setattr(optimize, "EngineSimulator", fail)
    monkeypatch.setattr(hitmap, "grid_targets", fail)


def _one_line_error(capsys, name):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and name in err
    return err


def test_optimize_refuses_to_overwrite_its_whip(tmp_path, capsys, no_work):
    whip = tmp_path / "whip.json"
    whip.write_text('{"n_links": 5}\n')
    before = hashlib.sha256(whip.read_bytes()).hexdigest()
    code = main(["optimize", "--target", "0.4", "-0.8", "--strategy", "strike",
                 "--whip", str(whip), "--out", str(whip)])
    assert code == 2
    assert "refusing to overwrite an input" in _one_line_error(capsys, "whip.json")
    assert hashlib.sha256(whip.read_bytes()).hexdigest() == before


def test_optimize_refuses_a_folder_as_output(tmp_path, capsys, no_work):
    code = main(["optimize", "--target", "0.4", "-0.8", "--strategy", "strike",
                 "--out", str(tmp_path)])
    assert code == 2
    assert "is a folder" in _one_line_error(capsys, str(tmp_path))


def test_hitmap_bad_workers_and_file_as_out_write_nothing(tmp_path, capsys, no_work):
    out = tmp_path / "hm"
    assert main(["hitmap", "--out", str(out), "--workers", "0"]) == 2
    assert "workers must be >= 1" in capsys.readouterr().err
    assert not out.exists()
    afile = tmp_path / "a.csv"
    afile.write_text("x\n")
    assert main(["hitmap", "--out", str(afile)]) == 2
    assert "must be a folder" in _one_line_error(capsys, "a.csv")
    assert afile.read_text() == "x\n"


def test_hitmap_edge_pass_flag_reaches_the_sweep(tmp_path, monkeypatch, capsys):
    import mocapwhip.planning.hitmap as hitmap

    seen = []

    def fake(out, **kwargs):
        seen.append(kwargs["repair"])
        return hitmap.HitmapOutcome(table=None, summary={}, complete=False, computed=0,
                                    skipped=0, wall_s=0.0)

    monkeypatch.setattr(hitmap, "run_hitmap", fake)
    assert main(["hitmap", "--out", str(tmp_path / "a")]) == 0
    assert main(["hitmap", "--out", str(tmp_path / "b"), "--no-edge-pass"]) == 0
    assert seen == [True, False]
    assert "0 edge-pass attempts computed" in capsys.readouterr().out
