"""``mocapwhip simulate`` end to end, and its one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mocapwhip.cli import main
from mocapwhip.minjerk import prepare_strike_path
from mocapwhip.whip import WhipParams, save_whip, simulate


@pytest.fixture
def files(tmp_path):
    path = prepare_strike_path(x1_i=0.1, z1_i=1.0, x1_f=-0.05, z1_f=1.1, t1_f=0.6, x2_f=0.25,
                               z2_f=1.05, t2_f=0.5, overlap=20)
    t = np.arange(0.0, 1.2 + 1e-9, 0.01)
    xz = path.position(t)
    handle = tmp_path / "handle.csv"
    pd.DataFrame({"t": t, "x": xz[:, 0], "z": xz[:, 1]}).to_csv(handle, index=False)
    whip = tmp_path / "whip.json"
    params = WhipParams(n_links=6, stiffness=0.02, damping=0.004)
    save_whip(whip, params, identification={"note": "kept"})
    return handle, whip, params, (t, xz[:, 0], xz[:, 1])


def test_simulate_writes_sim_csv(files, tmp_path, capsys) -> None:
    handle, whip, params, samples = files
    out = tmp_path / "sim.csv"
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip), "--out", str(out),
                 "--dt", "0.002", "--t-end", "1.0"]) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == ["t", "handle_x", "handle_z", "tip_x", "tip_z", "lambda_x",
                                "lambda_z", "q1", "q2", "q3", "q4", "q5", "q6"]
    assert df["t"].iloc[-1] == pytest.approx(1.0)
    assert len(df) == 501
    expected = simulate(params, samples, df["t"].to_numpy())
    assert np.allclose(df[["tip_x", "tip_z"]].to_numpy(), expected.tip, atol=1e-8)
    assert np.allclose(df[["lambda_x", "lambda_z"]].to_numpy(), expected.lam, atol=1e-7)
    # hanging at rest at the start
    assert df["lambda_z"].iloc[0] == pytest.approx(params.total_mass * params.gravity, rel=1e-6)
    assert "6 links" in capsys.readouterr().out


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("error: ")
    return err


def test_unknown_whip_key_exits_2(files, tmp_path, capsys) -> None:
    handle, whip, _, _ = files
    whip.write_text(json.dumps({"n_links": 3, "lenght": 0.1}))
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip),
                 "--out", str(tmp_path / "s.csv")]) == 2
    assert "unknown key 'lenght'" in _one_line_error(capsys)
    assert not (tmp_path / "s.csv").exists()


def test_non_monotone_handle_time_exits_2(files, tmp_path, capsys) -> None:
    handle, whip, _, _ = files
    df = pd.read_csv(handle)
    df.loc[10, "t"] = df.loc[8, "t"]
    df.to_csv(handle, index=False)
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip),
                 "--out", str(tmp_path / "s.csv")]) == 2
    err = _one_line_error(capsys)
    assert "handle.csv: line 12: time must be strictly increasing" in err


def test_nan_and_missing_columns_exit_2(files, tmp_path, capsys) -> None:
    handle, whip, _, _ = files
    df = pd.read_csv(handle)
    df.loc[5, "x"] = np.nan
    df.to_csv(handle, index=False)
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip),
                 "--out", str(tmp_path / "s.csv")]) == 2
    assert "line 7: column x" in _one_line_error(capsys)
    df.drop(columns="z").to_csv(handle, index=False)
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip),
                 "--out", str(tmp_path / "s.csv")]) == 2
    assert "missing column(s) z" in _one_line_error(capsys)


def test_t_end_beyond_samples_and_negative_mass_exit_2(files, tmp_path, capsys) -> None:
    handle, whip, _, _ = files
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip),
                 "--out", str(tmp_path / "s.csv"), "--t-end", "5"]) == 2
    assert "after the last handle sample" in _one_line_error(capsys)
    whip.write_text(json.dumps({"n_links": 3, "link_mass": [0.01, -0.01, 0.01]}))
    assert main(["simulate", "--handle", str(handle), "--whip", str(whip),
                 "--out", str(tmp_path / "s.csv")]) == 2
    assert "link_mass must be positive" in _one_line_error(capsys)
