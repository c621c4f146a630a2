"""``mocapwhip report`` and ``mocapwhip view`` in-process."""

from __future__ import annotations

from mocapwhip.cli import main

from reports_synthetic import build_results


def test_report_cli_defaults_inside_results(tmp_path, rng, capsys):
    root = tmp_path / "r"
    build_results(root, rng, parts=("fits", "whip"))  # small: only the fitted handle paths
    assert main(["report", str(root)]) == 0
    out = capsys.readouterr().out
    assert (root / "report.html").exists() and (root / "report.pdf").exists()
    assert "HTML report" in out and "strike01: strike" in out and "no hit map" in out
    html = (root / "report.html").read_text(encoding="utf-8")
    assert "no simulation of the identified whip" in html and "no robot export" in html
    # the strikes compared, and one figure per strike
    assert "no ingested trial" in html and html.count("<img ") == 3


def test_report_cli_paths_and_bad_folder(tmp_path, rng, capsys):
    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest",))
    html = tmp_path / "x" / "a.html"
    assert main(["report", str(root), "--html", str(html), "--no-pdf"]) == 0
    assert html.exists() and not (root / "report.pdf").exists()
    text = html.read_text(encoding="utf-8")
    # missing parts are listed, not fatal; each strike's page (coverage and handle path without
    # a fit) is still drawn, after the strikes compared
    assert "no hit map" in text and "no whip.json" in text and "no handle fit" in text
    assert text.count("<img ") == 3
    capsys.readouterr()
    assert main(["report", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "results folder not found" in err[0]


def test_view_cli(tmp_path, rng, capsys, monkeypatch):
    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest", "sims", "robot", "whip"))
    whip = root / "whip.json"
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rrd = tmp_path / "o" / "t.rrd"
    rc = main(["view", str(root / "ingest" / "strike01.parquet"), "--sim",
               str(root / "sims" / "strike01.csv"), "--robot", str(root / "robot" / "strike01.csv"),
               "--rrd", str(rrd), "--spawn", "--whip", str(whip), "--sim-offset", "0"])
    assert rc == 0 and rrd.stat().st_size > 10000
    out = capsys.readouterr().out
    assert "301 frames" in out
    assert "viewer" in out  # no display here: a message, not a failure


def test_view_cli_bad_input(tmp_path, rng, capsys):
    root = tmp_path / "r"
    build_results(root, rng, parts=("ingest",))
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    rc = main(["view", str(root / "ingest" / "strike01.parquet"), "--sim", str(bad),
               "--rrd", str(tmp_path / "t.rrd")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.csv" in err[0] and "missing columns" in err[0]
    assert not (tmp_path / "t.rrd").exists()
    build_results(root, rng, parts=("sims",))
    whip = tmp_path / "whip20.json"
    whip.write_text('{"n_links": 20, "link_length": 0.05}')
    rc = main(["view", str(root / "ingest" / "strike01.parquet"), "--sim",
               str(root / "sims" / "strike01.csv"), "--whip", str(whip),
               "--rrd", str(tmp_path / "t.rrd")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "20 links" in err[0] and "5 joint angles" in err[0]
    assert not (tmp_path / "t.rrd").exists()
