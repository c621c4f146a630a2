"""SIM.csv written and read back by whip.files, and resolve_whip (the one default whip)."""

from __future__ import annotations

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.minjerk import strike_path
from mocapwhip.whip import WhipParams, save_whip, simulate
from mocapwhip.whip.files import read_sim_csv, sim_columns, write_sim_csv
from mocapwhip.whip.params import SEED_DAMPING, SEED_STIFFNESS, resolve_whip


def test_sim_csv_round_trip(tmp_path):
    p = WhipParams(n_links=3)
    sim = simulate(p, strike_path(x_i=0, z_i=0, x_f=0.2, z_f=0.05, t_f=0.5),
                   np.linspace(0.0, 0.6, 61))
    path = write_sim_csv(tmp_path / "SIM.csv", sim)
    assert path.read_text().splitlines()[0] == ",".join(sim_columns(3))
    back = read_sim_csv(path)
    for name in ("t", "handle", "tip", "lam", "q"):
        np.testing.assert_allclose(getattr(back, name), getattr(sim, name), rtol=1e-8,
                                   atol=1e-12)
        assert not getattr(back, name).flags.writeable
    assert back.path == path


def test_sim_csv_without_lambda_and_q(tmp_path):
    path = tmp_path / "SIM.csv"
    path.write_text("t,handle_x,handle_z,tip_x,tip_z\n0,0,0,0,-1\n0.1,0,0,0,-1\n")
    back = read_sim_csv(path)
    assert np.isnan(back.lam).all() and back.q.shape == (2, 0)
    path.write_text("t,handle_x,handle_z,tip_x\n0,0,0,0\n")
    with pytest.raises(InputError, match="missing columns tip_z"):
        read_sim_csv(path)


def test_resolve_whip(tmp_path):
    seed = resolve_whip(None)
    assert seed == WhipParams()
    assert seed.k.tolist() == [SEED_STIFFNESS] * 20 and seed.b.tolist() == [SEED_DAMPING] * 20
    assert np.allclose(seed.lengths, 0.05) and np.allclose(seed.masses, 0.010)
    other = WhipParams(n_links=4, stiffness=0.1)
    assert resolve_whip(other) is other
    save_whip(tmp_path / "WHIP.json", other)
    assert resolve_whip(tmp_path / "WHIP.json") == other
    assert resolve_whip(str(tmp_path / "WHIP.json")) == other
    with pytest.raises(TypeError, match="whip must be a WhipParams"):
        resolve_whip(0.05)  # type: ignore[arg-type]
