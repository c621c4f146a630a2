"""The handle fit on the bundled synthetic sample session, against its ground truth (truth.json).

The session's handle paths are minimum-jerk paths of known strategy and parameters, recorded
through the synthetic QTM export (1.5 mm marker noise, lab frame turned and shifted), so this
checks the fit end to end on files rather than arrays.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mocapwhip.fitting.minjerk_fit import fit_path
from mocapwhip.ingest.qtm_tsv import read_qtm_tsv
from mocapwhip.ingest.trial import PlaneMapping

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data"


def test_sample_session_strategies_and_parameters():
    truth = json.loads((SAMPLE / "truth.json").read_text())
    pl = truth["plane"]
    plane = PlaneMapping(np.asarray(pl["origin_m"]), np.asarray(pl["x_axis"]),
                         np.asarray(pl["z_axis"]))
    noise_m = truth["noise_mm"] / 1000.0
    for tr in truth["trials"]:
        rec = read_qtm_tsv(SAMPLE / f"{tr['name']}.tsv")
        xz = plane.to_plane(rec.positions[:, rec.markers.index("handle"), :])
        fit = fit_path(rec.time, xz)
        assert fit.model == tr["strategy"], tr["name"]
        mf = fit.chosen
        # the noise estimate from the raw samples' fourth differences agrees with the residuals
        # of the true model (about 3 of its standard errors: 6 %) and with the nominal noise
        resid_sigma = mf.rmse_m * np.sqrt(2 * mf.n_samples / (2 * mf.n_samples - mf.n_params))
        assert fit.noise_m == pytest.approx(resid_sigma, rel=0.06)
        assert fit.noise_m == pytest.approx(noise_m, rel=0.12)
        for k, v in tr["params"].items():
            tol = 0.005 if k[0] in "xz" else (0.05 * v if k[0] == "t" else 3.0)  # m, s, %
            assert abs(mf.params[k] - v) <= tol, (tr["name"], k, mf.params[k], v)
        assert mf.t0 == pytest.approx(tr["t0_s"], abs=0.02)
