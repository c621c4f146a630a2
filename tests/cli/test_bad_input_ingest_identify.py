"""Bad input to ``ingest``, ``inspect``, ``identify`` and the trial reader behind them.

Every case: exit status 2, stderr is exactly one line ``error: <file>: <problem>`` naming the
file (or the option), nothing written and the inputs byte-for-byte unchanged. The identify
cases replace :func:`~mocapwhip.identification.whip_id.identify_whip` by a function that fails the
test, which proves every check fires before the (slow) identification; no identification runs
here. All files are tiny and made in ``tmp_path``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from mocapwhip.cli import main
from mocapwhip.cli.identify import _unit
from mocapwhip.errors import InputError
from mocapwhip.identification.whip_id import check_identify_options
from mocapwhip.ingest.trial import PlaneMapping, Trial, read_trial, write_trial
from mocapwhip.synth.writers import write_qtm_tsv

PNG = b"\x89PNG\r\n\x1a\n" + bytes(64)
#: Writable by nobody, on Linux: creating anything in /proc fails.
UNWRITABLE = Path("/proc/mocapwhip-test")


def _snapshot(root: Path) -> dict[str, str]:
    """Relative path -> sha256 (or ``"dir"``) of everything under ``root``."""
    return {str(p.relative_to(root)): "dir" if p.is_dir() else
            hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))}


def _one_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    """The single stderr line; it starts with ``error: `` and contains every needle."""
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _tiny_trial(rng: np.random.Generator, n: int = 60) -> Trial:
    """A 100 Hz trial: a resting handle and a two-link whip (m, lab frame), 1 mm noise."""
    markers = ("handle", "W01", "W02")
    base = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.95], [0.0, 0.0, 0.90]])
    raw = base[None] + 1e-3 * rng.standard_normal((n, 3, 3))
    zeros = np.zeros((n, 3, 3))
    return Trial(name="t1", frame=np.arange(1, n + 1), time=np.arange(n) / 100.0,
                 markers=markers, positions=np.repeat(base[None], n, axis=0),
                 velocities=zeros, accelerations=zeros, raw=raw, filled=np.zeros((n, 3), bool),
                 roles={"handle": "handle", "link_1": "W01", "link_2": "W02"},
                 plane=PlaneMapping.identity())


@pytest.fixture
def files(tmp_path: Path, rng: np.random.Generator) -> dict[str, Path]:
    """``tsv`` (a good QTM export), ``pq``/``js`` (an ingested trial), ``png``, ``adir``,
    ``plain`` (a regular text file), ``whip`` (a WHIP.json)."""
    d = tmp_path / "in"
    d.mkdir()
    t = np.arange(80) / 100.0
    pos = np.stack([np.stack([0.1 * t + 0.01 * k, 1.0 + 0 * t, 1.0 - 0.05 * k + 0.02 * t], -1)
                    for k in range(3)], axis=1)
    out = {"tsv": write_qtm_tsv(d / "rec.tsv", ["Handle", "W01", "W02"], pos,
                                frequency_hz=100.0)}
    out["pq"], out["js"] = write_trial(_tiny_trial(rng), d)
    (d / "image.png").write_bytes(PNG)
    (d / "adir").mkdir()
    (d / "plain.csv").write_text("x\n")
    (d / "whip.json").write_text(json.dumps({"n_links": 2, "link_length": 0.05,
                                             "stiffness": 0.1, "damping": 0.01}))
    out.update(png=d / "image.png", adir=d / "adir", plain=d / "plain.csv",
               whip=d / "whip.json")
    return out


@pytest.fixture
def no_identification(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make any call of the identification itself fail the test."""
    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("identify_whip ran: a check came too late")
    monkeypatch.setattr("mocapwhip.identification.whip_id.identify_whip", boom)


# -- ingest ---------------------------------------------------------------------------------------
def test_ingest_one_missing_file_gives_one_error_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "new" / "sub"
    assert main(["ingest", str(tmp_path / "missing.tsv"), "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.err.splitlines() == [f"error: {tmp_path / 'missing.tsv'}: file not found"]
    assert "ingested 0 file(s), 1 failed: missing.tsv" in cap.out  # the summary: stdout
    assert not (tmp_path / "new").exists()  # the folders made for the output are gone again


@pytest.mark.parametrize("case", ["existing file", "below a file", "unwritable"])
def test_ingest_bad_out_folder(case: str, files: dict[str, Path], tmp_path: Path,
                               capsys) -> None:
    out = {"existing file": files["plain"], "below a file": files["plain"] / "sub",
           "unwritable": UNWRITABLE}[case]
    before = _snapshot(tmp_path)
    assert main(["ingest", str(files["tsv"]), "--out", str(out)]) == 2
    line = _one_error(capsys, f"error: {out}: ")
    assert {"existing file": "--out must be a folder", "below a file": "is not a folder",
            "unwritable": "cannot create the folder"}[case] in line
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("which, problem", [("png", "not a roles TOML file: binary"),
                                            ("adir", "is a folder, not a file")])
def test_ingest_unreadable_roles_file(which: str, problem: str, files: dict[str, Path],
                                      tmp_path: Path, capsys) -> None:
    before = _snapshot(tmp_path)
    out = tmp_path / "o"
    assert main(["ingest", str(files["tsv"]), "--out", str(out),
                 "--roles", str(files[which])]) == 2
    _one_error(capsys, f"error: {files[which]}: {problem}")
    assert not out.exists() and _snapshot(tmp_path) == before


@pytest.mark.parametrize("option, value, problem", [
    ("--max-gap", "nan", "--max-gap nan s must be a number >= 0"),
    ("--measurement-noise", "0", "measurement noise 0.0 must be a positive number"),
    ("--jerk-noise", "-inf", "jerk noise -inf must be a positive number"),
])
def test_ingest_bad_numbers_before_any_file(option: str, value: str, problem: str,
                                            files: dict[str, Path], tmp_path: Path,
                                            capsys) -> None:
    out = tmp_path / "o"
    assert main(["ingest", str(files["tsv"]), str(files["tsv"].with_name("x.tsv")),
                 "--out", str(out), f"{option}={value}"]) == 2
    _one_error(capsys, problem)
    assert not out.exists()


def test_ingest_good_file_still_works(files: dict[str, Path], tmp_path: Path, capsys) -> None:
    out = tmp_path / "deep" / "o"
    assert main(["ingest", str(files["tsv"]), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "ingested 1 file(s), 0 failed" in cap.out and "error" not in cap.err
    assert sorted(p.name for p in out.iterdir()) == ["rec.json", "rec.parquet"]  # no probe left
    assert read_trial(out / "rec.parquet").roles["link_2"] == "W02"


# -- the trial reader (read_trial), through inspect and identify ---------------------------------
SIDECARS = [
    ("[1, 2]", "expected a JSON object, got an array"),
    (PNG, "binary or non-UTF-8 content"),
    ('{"plane": {"origin_m": [0, 0, 0]}}', "'plane' lacks 'x_axis'"),
    ('{"plane": {"origin_m": [0, 0]}, "roles": {}}', "plane 'origin_m' must be 3 finite numbers"),
    ('{"plane": 5}', "'plane' must be an object"),
    ('{"plane": {"origin_m": [0, 0, 0], "x_axis": [1, 0, "a"], "z_axis": [0, 0, 1]}}',
     "plane 'x_axis' must be 3 finite numbers"),
    ('{"plane": {"origin_m": [0, 0, 0], "x_axis": [0, 0, 0], "z_axis": [0, 0, 1]}}',
     "plane 'x_axis' is a zero vector"),
    ('{"plane": {"origin_m": [0, 0, 0], "x_axis": [1, 0, 0], "z_axis": [0, 0, 1], '
     '"out_of_plane_rms_m": "small"}}', "'out_of_plane_rms_m' must be a number"),
    ('{"roles": ["handle"]}', "'roles' must be an object"),
    ('{"roles": {"handle": 3}}', "'roles' must be an object"),
    ('{"name": 5}', "'name' must be a string"),
]


@pytest.mark.parametrize("content, problem", SIDECARS)
def test_broken_sidecar_names_the_json_file(content: str | bytes, problem: str,
                                            files: dict[str, Path], tmp_path: Path,
                                            no_identification: None, capsys) -> None:
    js = files["js"]
    if isinstance(content, bytes):
        js.write_bytes(content)
    else:
        js.write_text(content)
    with pytest.raises(InputError, match="not a trial metadata file") as exc:
        read_trial(files["pq"])
    assert exc.value.path == str(js) and problem in str(exc.value)
    before = _snapshot(tmp_path)
    assert main(["inspect", str(files["pq"])]) == 2
    _one_error(capsys, f"error: {js}: not a trial metadata file", problem)
    out = tmp_path / "w.json"
    assert main(["identify", str(files["pq"]), "--out", str(out)]) == 2
    _one_error(capsys, f"error: {js}: ", problem)
    assert not out.exists() and _snapshot(tmp_path) == before


def test_sidecar_folder_and_folder_as_parquet(files: dict[str, Path], tmp_path: Path,
                                              capsys) -> None:
    files["js"].unlink()
    files["js"].mkdir()
    with pytest.raises(InputError, match="is a folder, not a file"):
        read_trial(files["pq"])
    folder = tmp_path / "dataset.parquet"
    folder.mkdir()
    with pytest.raises(InputError, match="is a folder, not a file") as exc:
        read_trial(folder)
    assert exc.value.path == str(folder)
    assert main(["inspect", str(folder)]) == 2
    _one_error(capsys, f"error: {folder}: is a folder, not a file")


def test_good_sidecar_still_reads(files: dict[str, Path]) -> None:
    js = json.loads(files["js"].read_text())
    js["plane"] = {"origin_m": [1, 2, 3], "x_axis": [0, 1, 0], "z_axis": [0, 0, 1],
                   "out_of_plane_rms_m": None}  # NaN is written as null
    files["js"].write_text(json.dumps(js))
    tr = read_trial(files["pq"])
    np.testing.assert_allclose(tr.plane.to_plane(np.array([1.0, 2.5, 4.0])), [0.5, 1.0],
                               atol=1e-12)
    assert np.isnan(tr.plane.out_of_plane_rms_m) and tr.roles["link_2"] == "W02"


def test_inspect_trial_json_points_to_the_export(files: dict[str, Path], capsys) -> None:
    assert main(["inspect", str(files["js"])]) == 2
    _one_error(capsys, f"error: {files['js']}: ", "not a QTM export", "t1.parquet",
               "give", ".tsv, .c3d")
    other = files["whip"]  # a JSON file with no trial beside it
    assert main(["inspect", str(other)]) == 2
    line = _one_error(capsys, f"error: {other}: ", "QTM export")
    assert ".parquet (the ingested trial)" not in line
    assert main(["inspect", str(files["tsv"]), "--max-gap", "nan"]) == 2
    _one_error(capsys, "--max-gap nan")
    assert main(["inspect", str(files["adir"])]) == 2
    _one_error(capsys, f"error: {files['adir']}: is a folder, not a file: give one export")


# -- identify ------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["nan", "inf", "-1", "-0.5"])
def test_identify_link_weight(value: str, files: dict[str, Path], tmp_path: Path,
                              no_identification: None, capsys) -> None:
    out = tmp_path / "w.json"
    assert main(["identify", str(files["pq"]), "--out", str(out), f"--link-weight={value}"]) == 2
    _one_error(capsys, "error: --link-weight must be a finite number >= 0, got "
               f"{float(value):g}")
    assert not out.exists()


@pytest.mark.parametrize("case", ["folder", "trial parquet", "trial sidecar", "start whip",
                                  "below a file", "unwritable"])
def test_identify_bad_out(case: str, files: dict[str, Path], tmp_path: Path,
                          no_identification: None, capsys) -> None:
    out = {"folder": files["adir"], "trial parquet": files["pq"], "trial sidecar": files["js"],
           "start whip": files["whip"], "below a file": files["plain"] / "w.json",
           "unwritable": UNWRITABLE / "w.json"}[case]
    problem = {"folder": "is a folder", "below a file": "is not a folder",
               "unwritable": "cannot write"}.get(case, "is an input of this command")
    before = _snapshot(tmp_path)
    assert main(["identify", str(files["pq"]), "--whip", str(files["whip"]),
                 "--out", str(out)]) == 2
    _one_error(capsys, f"error: {out}: ", problem)
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("args, needles", [
    (["--free", "stiffness,mass"], ("cannot free 'mass'",)),
    (["--free", "taper"], ("free at least one of stiffness, damping",)),
    (["--free", "stiffness,gravity"], ("unknown parameter 'gravity'",)),
])
def test_identify_bad_free(args: list[str], needles: tuple[str, ...], files: dict[str, Path],
                           tmp_path: Path, no_identification: None, capsys) -> None:
    out = tmp_path / "w.json"
    assert main(["identify", str(files["pq"]), "--out", str(out), *args]) == 2
    _one_error(capsys, *needles)
    assert not out.exists()


def test_identify_bad_trial_inputs(files: dict[str, Path], tmp_path: Path,
                                   no_identification: None, capsys) -> None:
    out = tmp_path / "w.json"
    for trial, problem in ((files["tsv"], "a QTM export, not an ingested trial: run `mocapwhip"),
                           (files["adir"], "is a folder, not a file"),
                           (tmp_path / "missing.parquet", "file not found"),
                           (files["png"].with_suffix(".parquet"), "file not found")):
        assert main(["identify", str(files["pq"]), str(trial), "--out", str(out)]) == 2
        _one_error(capsys, f"error: {trial}: {problem}")
    # the same trial twice (also under another spelling) would count its samples twice
    again = files["pq"].parent / ".." / files["pq"].parent.name / files["pq"].name
    assert main(["identify", str(files["pq"]), str(again), "--out", str(out)]) == 2
    _one_error(capsys, f"error: {again}: given twice (also as {files['pq']})")
    files["png"].rename(files["png"].with_suffix(".parquet"))
    bad = files["png"].with_suffix(".parquet")
    assert main(["identify", str(bad), "--out", str(out)]) == 2
    _one_error(capsys, f"error: {bad}: not a Parquet trial file")
    assert not out.exists()


def test_identify_options_checked_in_the_library() -> None:
    assert check_identify_options(free=["damping", "stiffness"]) == ("stiffness", "damping")
    for kw, match in (({"link_weight": float("nan")}, "`link_weight`"),
                      ({"handle_weight": -1.0}, "handle weight"),
                      ({"knot_spacing_s": 0.0}, "knot spacing"),
                      ({"max_step_s": float("inf")}, "max step"),
                      ({"max_duration_s": -8.0}, "max duration"),
                      ({"max_nfev": 0}, "max_nfev")):
        with pytest.raises(InputError, match=match):
            check_identify_options(**kw)


def test_identify_summary_units() -> None:
    assert _unit("stiffness") == "N·m/rad"
    assert _unit("damping") == "N·m·s/rad"
    assert _unit("trial01/stiffness_tip") == "N·m/rad"
    assert _unit("trial01/damping_base") == "N·m·s/rad"
