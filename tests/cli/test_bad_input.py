"""Bad input on the command line: one ``error: <file>: <problem>`` line, exit 2, nothing written.

Covers ``simulate``, ``fit`` and ``retarget``: missing, empty, binary and wrong-kind files, JSON
with wrong keys or NaN, a folder where a file is expected, an output that is a folder, lies
below a regular file or would replace an input; and the robot-limit exit status 3. Every case
also checks that no file appeared and that the inputs are byte-for-byte unchanged. Then the
readers behind them, and the warnings (stderr, exit 0) for likely unit or usage mistakes. All
inputs are tiny and made in ``tmp_path``; one small fit runs to the end, no identification.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from mocapwhip.cli import main
from mocapwhip.ingest.trial import PlaneMapping, Trial, write_trial

PNG = b"\x89PNG\r\n\x1a\n" + bytes(64)


def _snapshot(root: Path) -> dict[str, str]:
    """Relative path -> sha256 (or ``"dir"``) of everything under ``root``."""
    out: dict[str, str] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _small_trial(rng: np.random.Generator, n: int = 60, *, name: str = "tiny",
                 nan_time_at: int | None = None) -> Trial:
    """A 100 Hz trial with a resting handle and a two-link whip (metres, lab frame)."""
    t = np.arange(n) / 100.0
    if nan_time_at is not None:
        t[nan_time_at] = np.nan
    markers = ("handle", "W01", "W02")
    base = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.95], [0.0, 0.0, 0.90]])
    raw = base[None, :, :] + 1e-3 * rng.standard_normal((n, 3, 3))
    zeros = np.zeros((n, 3, 3))
    return Trial(name=name, frame=np.arange(1, n + 1), time=t, markers=markers,
                 positions=np.repeat(base[None], n, axis=0), velocities=zeros,
                 accelerations=zeros, raw=raw, filled=np.zeros((n, 3), bool),
                 roles={"handle": "handle", "link_1": "W01", "link_2": "W02"},
                 plane=PlaneMapping.identity())


@pytest.fixture
def inputs(tmp_path: Path, rng: np.random.Generator) -> dict[str, Path]:
    """Good and bad input files of every kind the three commands read."""
    d = tmp_path
    files: dict[str, Path] = {}

    def put(name: str, data: str | bytes) -> None:
        p = d / name
        if isinstance(data, bytes):
            p.write_bytes(data)
        else:
            p.write_text(data)
        files[name] = p

    t = np.linspace(0.0, 0.3, 31)
    rows = "\n".join(f"{a:.3f},{0.1 * a:.4f},0" for a in t)
    put("handle.csv", "t,x,z\n" + rows + "\n")
    put("handle_nan.csv", "t,x,z\n0,0,0\n0.01,nan,0\n0.02,0,0\n0.03,0,0\n0.04,0,0\n")
    put("handle_cols.csv", "a,b,c\n0,0,0\n0.01,0,0\n0.02,0,0\n0.03,0,0\n")
    put("handle_semicolon.csv", "t;x;z\n0;0;0\n0.01;0;0\n0.02;0;0\n0.03;0;0\n")
    put("handle_back.csv", "t,x,z\n0,0,0\n0.02,0,0\n0.01,0,0\n0.03,0,0\n")
    put("whip.json", json.dumps({"n_links": 3}))
    put("whip_keys.json", json.dumps({"n_links": 3, "lenght": 0.05}))
    put("whip_huge.json", json.dumps({"n_links": 100000}))
    put("whip_nan.json", '{"n_links": 3, "stiffness": NaN}')
    put("empty.csv", "")
    put("empty.json", "")
    put("empty.parquet", b"")
    put("image.png", PNG)
    put("image.json", PNG)
    put("image.parquet", PNG)
    put("list.json", "[1, 2, 3]")
    put("wrong_keys.json", json.dumps({"foo": 1}))
    put("bad_model.json", json.dumps({"model": "banana", "t0": 0.0}))
    put("fit_nan.json", json.dumps({"model": "strike", "t0": 0.0, "strike": {"params": {
        "x_i": 0.0, "z_i": 0.0, "x_f": float("nan"), "z_f": 0.0, "t_f": 0.5}}}))
    put("fit.json", json.dumps({"model": "strike", "t0": 0.0, "strike": {"params": {
        "x_i": 0.0, "z_i": 0.0, "x_f": 0.05, "z_f": 0.0, "t_f": 0.8}}}))
    put("fit_t0_nan.json", '{"model": "strike", "t0": NaN, "strike": {"params": {"x_i": 0, '
        '"z_i": 0, "x_f": 0.05, "z_f": 0, "t_f": 0.8}}}')
    for name, t0 in (("fit_t0_null.json", "null"), ("fit_t0_huge.json", "1e12")):
        put(name, '{"model": "strike", "t0": ' + t0 + ', "strike": {"params": {"x_i": 0, '
            '"z_i": 0, "x_f": 0.05, "z_f": 0, "t_f": 0.8}}}')
    put("result_target_nan.json", '{"strategy": "strike", "target": [NaN, -0.5], "params": '
        '{"x_i": 0, "z_i": 0, "x_f": 0.05, "z_f": 0, "t_f": 0.8}}')
    put("result_target_text.json", '{"strategy": "strike", "target": "there", "params": '
        '{"x_i": 0, "z_i": 0, "x_f": 0.05, "z_f": 0, "t_f": 0.8}}')
    put("fast.json", json.dumps({"strategy": "strike", "params": {
        "x_i": -0.1, "z_i": 0.0, "x_f": 0.15, "z_f": 0.0, "t_f": 0.15}}))
    put("file.txt", "not a folder")
    put("export.tsv", "NO_OF_FRAMES\t2\n")
    (d / "folder").mkdir()
    files["folder"] = d / "folder"
    pq, js = write_trial(_small_trial(rng), d)
    files["tiny.parquet"], files["tiny.json"] = pq, js
    files["short.parquet"] = write_trial(_small_trial(rng, 3, name="short"), d)[0]
    files["nan_time.parquet"] = write_trial(_small_trial(rng, name="nan_time", nan_time_at=10),
                                            d)[0]
    return files


def _run(argv: list[str], root: Path, capsys: pytest.CaptureFixture[str], *,
         status: int = 2) -> str:
    """Run the CLI; check the status, one ``error:`` line, and that nothing under root changed."""
    before = _snapshot(root)
    assert main(argv) == status
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: "), lines[0]
    assert "Traceback" not in captured.err
    assert _snapshot(root) == before, "an output appeared or an input changed"
    return lines[0]


# -- simulate -------------------------------------------------------------------------------

SIMULATE_CASES = {
    # id: (--handle, --whip, --out, the file named in the message, a word of the problem)
    "handle missing": ("nope.csv", "whip.json", "sim.csv", "nope.csv", "not found"),
    "handle empty": ("empty.csv", "whip.json", "sim.csv", "empty.csv", "empty"),
    "handle png": ("image.png", "whip.json", "sim.csv", "image.png", "binary"),
    "handle is parquet": ("tiny.parquet", "whip.json", "sim.csv", "tiny.parquet", "binary"),
    "handle is folder": ("folder", "whip.json", "sim.csv", "folder", "folder"),
    "handle nan": ("handle_nan.csv", "whip.json", "sim.csv", "handle_nan.csv", "finite"),
    "handle columns": ("handle_cols.csv", "whip.json", "sim.csv", "handle_cols.csv", "column"),
    "handle semicolons": ("handle_semicolon.csv", "whip.json", "sim.csv", "handle_semicolon.csv",
                          "commas"),
    "handle time backwards": ("handle_back.csv", "whip.json", "sim.csv", "handle_back.csv",
                              "increasing"),
    "whip missing": ("handle.csv", "nope.json", "sim.csv", "nope.json", "not found"),
    "whip empty": ("handle.csv", "empty.json", "sim.csv", "empty.json", "JSON"),
    "whip png": ("handle.csv", "image.json", "sim.csv", "image.json", "binary"),
    "whip list": ("handle.csv", "list.json", "sim.csv", "list.json", "object"),
    "whip unknown key": ("handle.csv", "whip_keys.json", "sim.csv", "whip_keys.json", "lenght"),
    "whip nan": ("handle.csv", "whip_nan.json", "sim.csv", "whip_nan.json", "finite"),
    "whip with 100000 links": ("handle.csv", "whip_huge.json", "sim.csv", "whip_huge.json",
                               "at most"),
    "whip is folder": ("handle.csv", "folder", "sim.csv", "folder", "folder"),
    "whip is a fit": ("handle.csv", "fit.json", "sim.csv", "fit.json", "unknown key"),
    "out is folder": ("handle.csv", "whip.json", "folder", "folder", "folder"),
    "out below a file": ("handle.csv", "whip.json", "file.txt/sim.csv", "file.txt/sim.csv",
                         "not a folder"),
    "out is the handle": ("handle.csv", "whip.json", "handle.csv", "handle.csv", "input"),
    "out is the whip": ("handle.csv", "whip.json", "whip.json", "whip.json", "input"),
}


@pytest.mark.parametrize("case", list(SIMULATE_CASES), ids=list(SIMULATE_CASES))
def test_simulate_bad_input(case, inputs, tmp_path, capsys, monkeypatch) -> None:
    handle, whip, out, named, word = SIMULATE_CASES[case]
    monkeypatch.chdir(tmp_path)
    err = _run(["simulate", "--handle", handle, "--whip", whip, "--out", out], tmp_path, capsys)
    assert err.startswith(f"error: {named}: "), err
    assert word in err, err


def test_simulate_nan_error_shows_the_value_plainly(inputs, tmp_path, capsys,
                                                    monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    err = _run(["simulate", "--handle", "handle_nan.csv", "--whip", "whip.json", "--out",
                "sim.csv"], tmp_path, capsys)
    assert err == "error: handle_nan.csv: line 3: column x: nan is not a finite number"


# -- fit ------------------------------------------------------------------------------------

FIT_CASES = {
    # id: (arguments after "fit", the file named in the message, a word of the problem)
    "missing": (["nope.parquet", "--out", "fit_out.json"], "nope.parquet", "not found"),
    "empty": (["empty.parquet", "--out", "fit_out.json"], "empty.parquet", "Parquet"),
    "png": (["image.png", "--out", "fit_out.json"], "image.png", "Parquet"),
    "png named parquet": (["image.parquet", "--out", "fit_out.json"], "image.parquet",
                          "Parquet"),
    "csv": (["handle.csv", "--out", "fit_out.json"], "handle.csv", "Parquet"),
    "trial json": (["tiny.json", "--out", "fit_out.json"], "tiny.json", "Parquet"),
    "folder": (["folder", "--out", "fit_out.json"], "folder", "folder"),
    "qtm export": (["export.tsv", "--out", "fit_out.json"], "export.tsv", "mocapwhip ingest"),
    "out is folder": (["tiny.parquet", "--out", "folder"], "folder", "folder"),
    "out below a file": (["tiny.parquet", "--out", "file.txt/fit.json"], "file.txt/fit.json",
                         "not a folder"),
    "out is the trial": (["tiny.parquet", "--out", "tiny.parquet"], "tiny.parquet", "input"),
    "out is the trial's json": (["tiny.parquet", "--out", "tiny.json"], "tiny.json", "input"),
    "no such marker": (["tiny.parquet", "--marker", "nosuch", "--out", "fit_out.json"],
                       "tiny.parquet", "nosuch"),
    "nan noise": (["tiny.parquet", "--noise-m", "nan", "--out", "fit_out.json"],
                  "tiny.parquet", "noise_m"),
    "infinite noise": (["tiny.parquet", "--noise-m", "inf", "--out", "fit_out.json"],
                       "tiny.parquet", "finite"),
    "nan bic threshold": (["tiny.parquet", "--bic-threshold", "nan", "--out", "fit_out.json"],
                          "tiny.parquet", "bic_threshold"),
    "trial of 3 frames": (["short.parquet", "--out", "fit_out.json"], "short.parquet",
                          "too short"),
    "trial with a nan time": (["nan_time.parquet", "--out", "fit_out.json"], "nan_time.parquet",
                              "finite"),
    "no movement": (["tiny.parquet", "--out", "fit_out.json"], "tiny.parquet", "movement"),
}


@pytest.mark.parametrize("case", list(FIT_CASES), ids=list(FIT_CASES))
def test_fit_bad_input(case, inputs, tmp_path, capsys, monkeypatch) -> None:
    args, named, word = FIT_CASES[case]
    monkeypatch.chdir(tmp_path)
    err = _run(["fit", *args], tmp_path, capsys)
    assert err.startswith(f"error: {named}: "), err
    assert word in err, err


# -- retarget -------------------------------------------------------------------------------

RETARGET_CASES = {
    # id: (arguments after "retarget", the file named in the message, a word of the problem)
    "missing": (["nope.json", "--out", "robot.csv"], "nope.json", "not found"),
    "empty": (["empty.json", "--out", "robot.csv"], "empty.json", "JSON"),
    "png": (["image.png", "--out", "robot.csv"], "image.png", "binary"),
    "png named json": (["image.json", "--out", "robot.csv"], "image.json", "binary"),
    "csv": (["handle.csv", "--out", "robot.csv"], "handle.csv", "JSON"),
    "empty parquet": (["empty.parquet", "--out", "robot.csv"], "empty.parquet", "Parquet"),
    "list": (["list.json", "--out", "robot.csv"], "list.json", "object"),
    "wrong keys": (["wrong_keys.json", "--out", "robot.csv"], "wrong_keys.json", "FIT.json"),
    "a whip": (["whip.json", "--out", "robot.csv"], "whip.json", "FIT.json"),
    "bad model": (["bad_model.json", "--out", "robot.csv"], "bad_model.json", "banana"),
    "nan parameter": (["fit_nan.json", "--out", "robot.csv"], "fit_nan.json", "x_f"),
    "nan t0": (["fit_t0_nan.json", "--out", "robot.csv"], "fit_t0_nan.json", "t0"),
    "null t0": (["fit_t0_null.json", "--out", "robot.csv"], "fit_t0_null.json",
                "t0 must be a number of seconds within +-1e+06, got None"),
    "t0 beyond the clock's resolution": (["fit_t0_huge.json", "--out", "robot.csv"],
                                         "fit_t0_huge.json", "within +-1e+06, got 1e+12"),
    "nan stored target": (["result_target_nan.json", "--out", "robot.csv"],
                          "result_target_nan.json", "target"),
    "text stored target": (["result_target_text.json", "--out", "robot.csv"],
                           "result_target_text.json", "target"),
    "folder": (["folder", "--out", "robot.csv"], "folder", "folder"),
    "qtm export": (["export.tsv", "--out", "robot.csv"], "export.tsv", "mocapwhip ingest"),
    "out is folder": (["fit.json", "--out", "folder"], "folder", "folder"),
    "out ends in json": (["fit.json", "--out", "robot.json"], "robot.json", ".json"),
    "out below a file": (["fit.json", "--out", "file.txt/robot.csv"], "file.txt/robot.csv",
                         "not a folder"),
    "out json is the input": (["fit.json", "--out", "fit.csv"], "fit.json", "input"),
    "whip missing": (["fit.json", "--out", "robot.csv", "--whip", "nope.json"], "nope.json",
                     "not found"),
    "whip png": (["fit.json", "--out", "robot.csv", "--whip", "image.json"], "image.json",
                 "binary"),
    "whip folder": (["fit.json", "--out", "robot.csv", "--whip", "folder"], "folder", "folder"),
    "whip unknown key": (["fit.json", "--out", "robot.csv", "--whip", "whip_keys.json"],
                         "whip_keys.json", "lenght"),
    "nan tool pitch": (["fit.json", "--out", "robot.csv", "--tool-pitch", "nan"], "fit.json",
                       "tool_pitch"),
    "zero scale": (["fit.json", "--out", "robot.csv", "--scale", "0"], "fit.json", "scale"),
    "nan anchor": (["fit.json", "--out", "robot.csv", "--anchor", "nan", "0", "0"], "fit.json",
                   "anchor"),
    "trial of 3 frames": (["short.parquet", "--out", "robot.csv"], "short.parquet", "4 samples"),
    "trial with a nan time": (["nan_time.parquet", "--out", "robot.csv"], "nan_time.parquet",
                              "not finite"),
    "trial without the marker": (["tiny.parquet", "--out", "robot.csv", "--marker", "nosuch"],
                                 "tiny.parquet", "nosuch"),
}


@pytest.mark.parametrize("case", list(RETARGET_CASES), ids=list(RETARGET_CASES))
def test_retarget_bad_input(case, inputs, tmp_path, capsys, monkeypatch) -> None:
    args, named, word = RETARGET_CASES[case]
    monkeypatch.chdir(tmp_path)
    err = _run(["retarget", *args], tmp_path, capsys)
    assert err.startswith(f"error: {named}: "), err
    assert word in err, err


def test_retarget_limit_violation_exits_3_and_writes_nothing(inputs, tmp_path, capsys,
                                                             monkeypatch) -> None:
    # a 25 cm strike in 0.15 s asks more than the FR3's joint jerk bound (5000 rad/s^3)
    monkeypatch.chdir(tmp_path)
    err = _run(["retarget", "fast.json", "--out", "robot.csv"], tmp_path, capsys, status=3)
    assert err.startswith("error: robot limit: "), err
    assert "--slow-down-to-limits" in err


# -- library readers behind the commands ----------------------------------------------------

@pytest.mark.parametrize("name, match", [
    ("nope.csv", "nope.csv: file not found"),
    ("folder", "folder: is a folder"),
    ("image.png", "image.png: not a ROBOT.csv: binary"),
    ("handle.csv", r"handle.csv: line 1: expected the columns t,q1"),
    ("empty.csv", r"empty.csv: line 1: expected the columns t,q1"),
])
def test_read_robot_csv_bad_files(name, match, inputs, tmp_path) -> None:
    from mocapwhip.errors import InputError
    from mocapwhip.robot.export import read_robot_csv

    with pytest.raises(InputError, match=match) as info:
        read_robot_csv(tmp_path / name)
    assert str(info.value).count(str(tmp_path / name)) == 1  # named once, not nested


def test_simulate_warns_about_millimetres_and_milliseconds() -> None:
    from mocapwhip.cli.simulate import _unit_warnings

    t = np.linspace(0.0, 1.0, 11)
    metres = np.column_stack([0.2 * t, 0.05 * t])
    assert _unit_warnings(t, metres) == []
    (mm,) = _unit_warnings(t, 1000.0 * metres)
    assert "200 m" in mm and "metres" in mm
    (ms,) = _unit_warnings(1000.0 * t, metres)
    assert "1000 s" in ms and "seconds" in ms


# -- warnings that do not stop a command ----------------------------------------------------

def test_fit_warns_when_the_plane_is_unknown(tmp_path, rng, capsys, monkeypatch) -> None:
    from mocapwhip.minjerk import strike_path

    t = np.arange(150) / 100.0
    path = strike_path(x_i=0.0, z_i=1.0, x_f=0.2, z_f=1.05, t_f=0.6, t0=0.4)
    clipped = np.clip(t, path.t0, path.t_end)
    xz = path.position(clipped)
    lab = np.column_stack([xz[:, 0], np.zeros_like(t), xz[:, 1]])[:, None, :]
    zeros = np.zeros_like(lab)
    trial = Trial(name="moving", frame=np.arange(t.size), time=t, markers=("handle",),
                  positions=lab, velocities=zeros, accelerations=zeros,
                  raw=lab + 5e-4 * rng.standard_normal(lab.shape),
                  filled=np.zeros((t.size, 1), bool), roles={"handle": "handle"})
    pq, js = write_trial(trial, tmp_path)
    js.unlink()
    monkeypatch.chdir(tmp_path)
    assert main(["fit", pq.name, "--out", "fit.json"]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == ("warning: moving.parquet: no moving.json beside it: the "
                                    "motion plane is unknown and the lab x-z plane was used")
    assert "strike" in captured.out and (tmp_path / "fit.json").is_file()


def test_retarget_without_a_target_uses_the_whip_for_the_torques(inputs, tmp_path, capsys,
                                                                 monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["retarget", "fit.json", "--out", "robot.csv", "--whip", "whip.json"]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err
    assert (tmp_path / "robot.csv").is_file()
    meta = json.loads((tmp_path / "robot.json").read_text())
    assert meta["torque"]["load"]["whip"]["source"] == "whip.json"


def test_handle_csv_column_names_ignore_case_and_spaces(tmp_path) -> None:
    from mocapwhip.whip.files import read_handle_csv

    p = tmp_path / "upper.csv"
    p.write_text(" T, X ,Z\n0,0.0,1\n0.01,0.1,1\n0.02,0.2,1\n0.03,0.3,1\n")
    h = read_handle_csv(p)
    assert np.array_equal(h.t, [0.0, 0.01, 0.02, 0.03])
    assert np.array_equal(h.x, [0.0, 0.1, 0.2, 0.3]) and np.array_equal(h.z, [1.0] * 4)


def test_an_output_linked_to_an_input_is_refused(inputs, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "link.csv").symlink_to(tmp_path / "handle.csv")
    err = _run(["simulate", "--handle", "handle.csv", "--whip", "whip.json", "--out", "link.csv"],
               tmp_path, capsys)
    assert err.startswith("error: link.csv: is an input"), err
