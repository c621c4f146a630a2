"""Tests of the whip identification (mocapwhip.identification.whip_id and its helper modules).

Synthetic trials: the whip engine (:func:`mocapwhip.whip.simulate`) driven by minimum-jerk handle
paths (0.2 s hanging still, then a preparing-and-striking or a striking motion), sampled at
100 Hz, written as marker data with 2 mm Gaussian noise per axis and tip occlusions. The mean
distance of 2-D Gaussian noise of 2 mm is 2.5 mm, the floor of any tip error against raw samples.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pytest
from numpy.typing import NDArray

from mocapwhip.cli import main
from mocapwhip.errors import InputError
from mocapwhip.identification.whip_data import link_angles, longest_gap_s, prepare_trial
from mocapwhip.identification.whip_id import MASS_DEGENERACY, assess_whip, identify_whip
from mocapwhip.whip.rollout import GAMMA, WhipStructure, rollout
from mocapwhip.identification.whip_spline import make_handle_spline
from mocapwhip.ingest.pipeline import ingest_file
from mocapwhip.ingest.trial import PlaneMapping, Trial, write_trial
from mocapwhip.minjerk import prepare_strike_path, strike_path
from mocapwhip.synth.writers import write_qtm_tsv
from mocapwhip.whip import WhipParams, load_whip, simulate

FS_HZ = 100.0
NOISE_M = 0.002


# -- synthetic data ------------------------------------------------------------------------------
def handle_path(kind: str = "prepare") -> object:
    """A human-like handle motion starting after 0.2 s of hanging still (ends by 1.35 s)."""
    if kind == "strike":
        return strike_path(x_i=0.0, z_i=0.0, x_f=0.3, z_f=0.12, t_f=0.7, t0=0.2)
    return prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.15, z1_f=0.06, t1_f=0.55,
                               x2_f=0.25, z2_f=0.1, t2_f=0.6, overlap=30.0, t0=0.2)


def simulated_points(params: WhipParams, path: object, duration_s: float = 1.6,
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Time (n,), handle (n, 2) and link far ends (n, N, 2) at 100 Hz (m), by the engine."""
    t = np.arange(int(round(duration_s * FS_HZ)) + 1) / FS_HZ
    sim = simulate(params, path, t, compile=False)
    return t, sim.handle, sim.points[:, 1:]


def marker_trial(name: str, t: NDArray[np.float64], handle: NDArray[np.float64],
                 links: NDArray[np.float64], rng: np.random.Generator, *,
                 noise_m: float = NOISE_M,
                 tip_gaps_s: Sequence[tuple[float, float]] = ((0.9, 0.98), (1.3, 1.36)),
                 handle_gaps_s: Sequence[tuple[float, float]] = (),
                 offset: Sequence[float] = (0.4, 1.1, 1.3)) -> Trial:
    """Markers ``Handle, W01..WNN`` in the lab plane y = 1.1 m (plane x = lab x, z = lab z)."""
    pl = np.concatenate([handle[:, None, :], links], axis=1)
    n, m = pl.shape[:2]
    off = np.asarray(offset, float)
    pos = np.zeros((n, m, 3))
    pos[..., 0], pos[..., 2] = pl[..., 0], pl[..., 1]
    pos += off
    vel = np.gradient(pos, t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    raw = pos + rng.normal(0.0, noise_m, pos.shape)
    filled = np.zeros((n, m), bool)
    for col, gaps in ((m - 1, tip_gaps_s), (0, handle_gaps_s)):
        for a, b in gaps:
            sel = (t >= a) & (t < b)
            raw[sel, col] = np.nan
            filled[sel, col] = True
    markers = ("Handle",) + tuple(f"W{j + 1:02d}" for j in range(m - 1))
    roles = {"handle": "Handle", **{f"link_{j + 1}": f"W{j + 1:02d}" for j in range(m - 1)}}
    plane = PlaneMapping(off, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    return Trial(name=name, frame=np.arange(n) + 1, time=t, markers=markers, positions=pos,
                 velocities=vel, accelerations=acc, raw=raw, filled=filled, roles=roles,
                 plane=plane)


def tip_error_against_raw(trial: Trial, tip: NDArray[np.float64]) -> float:
    """Independent mean tip error (m) over the recorded tip frames."""
    raw = trial.plane_positions("tip", raw=True)
    ok = np.all(np.isfinite(raw), axis=1)
    return float(np.mean(np.linalg.norm(tip[ok] - raw[ok], axis=1)))


TRUE_20 = WhipParams(stiffness=0.15, damping=0.012)


@pytest.fixture(scope="module")
def trial_20() -> Trial:
    """The 20-link default whip with k = 0.15 N m/rad, b = 0.012 N m s/rad."""
    t, h, links = simulated_points(TRUE_20, handle_path())
    return marker_trial("true20", t, h, links, np.random.default_rng(51))


# -- building blocks -----------------------------------------------------------------------------
def test_spline_reproduces_a_quintic_and_its_acceleration() -> None:
    spl = make_handle_spline(0.0, 1.0, knot_spacing_s=0.1)
    t = np.linspace(0.0, 1.0, 101)
    poly = np.stack([0.3 * t**5 - t**3 + 0.2 * t, -0.5 * t**4 + t**2], axis=1)
    acc = np.stack([6.0 * t**3 - 6.0 * t, -6.0 * t**2 + 2.0], axis=1)
    coef = spl.fit(t, poly, smoothing=0.0)
    np.testing.assert_allclose(spl.basis(t) @ coef, poly, atol=1e-10)
    np.testing.assert_allclose(spl.basis(t, 2) @ coef, acc, atol=1e-7)


def test_gap_length_and_angles() -> None:
    t = np.arange(10) * 0.01
    valid = np.ones(10, bool)
    valid[3:6] = False  # samples at 0.02 and 0.06 bracket the gap
    assert longest_gap_s(t, valid) == pytest.approx(0.04)
    ang = link_angles(np.zeros(2), np.array([[0.0, -1.0], [1.0, -1.0]]))
    np.testing.assert_allclose(ang, [0.0, np.pi / 2])


def test_single_link_small_oscillation_frequency() -> None:
    """Free single link (k = b = 0): period of small swings = 2 pi sqrt((m l^2/4 + I)/(m g l/2))."""
    p = WhipParams(n_links=1, link_length=0.05, link_mass=0.01, stiffness=0.0, damping=0.0)
    h = 2e-4
    n = 5000
    s = WhipStructure.from_params(p, h)
    r = rollout(s, np.array([0.01]), np.zeros(1), np.zeros((n, 2, 2)), np.zeros(1), np.zeros(1))
    phi = r.phi[:, 0]
    up = np.flatnonzero((phi[:-1] < 0) & (phi[1:] >= 0))
    frac = -phi[up] / (phi[up + 1] - phi[up])
    period = float(np.mean(np.diff((up + frac) * h)))
    m, l, inertia = 0.01, 0.05, float(p.inertias[0])
    expected = 2 * np.pi * np.sqrt((m * l**2 / 4 + inertia) / (m * 9.81 * l / 2))
    assert period == pytest.approx(expected, rel=1e-4)


def test_rollout_sensitivities_match_central_differences(rng: np.random.Generator) -> None:
    p = WhipParams(n_links=4, stiffness=0.1, damping=0.02)
    h, n = 2e-3, 300
    s = WhipStructure.from_params(p, h)
    tt = np.arange(n)[:, None] * h + np.array([GAMMA, 1.0]) * h
    acc0 = np.stack([8 * np.sin(9 * tt), 5 * np.cos(7 * tt)], axis=-1)  # (n, 2, 2)
    dacc = rng.normal(size=(n, 2, 2, 1))
    k, b = np.full(4, 0.1), np.full(4, 0.02)
    dk = rng.normal(size=(4, 1)) * 0.01
    db = rng.normal(size=(4, 1)) * 0.002
    r = rollout(s, np.zeros(4), np.zeros(4), acc0, k, b, dacc=dacc, dk=dk, db=db)
    eps = 1e-6
    rp = rollout(s, np.zeros(4), np.zeros(4), acc0 + eps * dacc[..., 0], k + eps * dk[:, 0],
                 b + eps * db[:, 0])
    rm = rollout(s, np.zeros(4), np.zeros(4), acc0 - eps * dacc[..., 0], k - eps * dk[:, 0],
                 b - eps * db[:, 0])
    fd = (rp.phi - rm.phi) / (2 * eps)
    assert r.dphi is not None
    np.testing.assert_allclose(r.dphi[..., 0], fd, atol=1e-6 * np.abs(fd).max())


def test_compiled_rollout_equals_the_virtual_machine(rng: np.random.Generator) -> None:
    p = WhipParams(n_links=3, stiffness=0.2, damping=0.03)
    s = WhipStructure.from_params(p, 2e-3)
    n = 700  # more stages than one compiled chunk (512)
    acc = rng.normal(size=(n, 2, 2))
    dacc = rng.normal(size=(n, 2, 2, 4))
    dk, db = rng.normal(size=(3, 4)), rng.normal(size=(3, 4))
    args = (s, np.full(3, 0.1), np.zeros(3), acc, p.k, p.b)
    vm = rollout(*args, dacc=dacc, dk=dk, db=db, compile=False)
    cc = rollout(*args, dacc=dacc, dk=dk, db=db, compile=True)
    np.testing.assert_allclose(cc.phi, vm.phi, rtol=0, atol=1e-12)
    assert cc.dphi is not None and vm.dphi is not None
    np.testing.assert_allclose(cc.dphi, vm.dphi, rtol=0, atol=1e-9 * np.abs(vm.dphi).max())


def test_rollout_agrees_with_the_engine_on_a_stiff_whip() -> None:
    """Stiff, strongly damped corner (k = 0.5, b = 0.05): tip within 0.5 mm of simulate."""
    p = WhipParams(stiffness=0.5, damping=0.05)
    path = handle_path()
    t = np.arange(161) / FS_HZ
    sim = simulate(p, path, t, compile=False)
    h = 2e-3
    n = 800
    s = WhipStructure.from_params(p, h)
    ts = np.arange(n) * h
    acc = path.acceleration(np.stack([ts + GAMMA * h, ts + h], 1).ravel()).reshape(n, 2, 2)
    r = rollout(s, np.zeros(20), np.zeros(20), acc, p.k, p.b)
    phi = r.phi[::5]
    tip = path.position(t) + np.stack([np.sum(p.lengths * np.sin(phi), 1),
                                       -np.sum(p.lengths * np.cos(phi), 1)], 1)
    assert np.max(np.linalg.norm(tip - sim.tip, axis=1)) < 5e-4


def test_prepare_trial_initial_state_from_data(rng: np.random.Generator) -> None:
    """A whip already swinging at the first frame: angles and rates come from the markers."""
    p = WhipParams(n_links=5, link_length=0.1, stiffness=0.05, damping=0.002)
    path = strike_path(x_i=0.0, z_i=0.0, x_f=0.2, z_f=0.0, t_f=0.5, t0=0.0)
    fine = np.arange(801) / 1000.0
    sim = simulate(p, path, fine, compile=False)
    i0 = 300  # start the recording mid-motion, at 0.3 s
    sub = slice(i0, None, 10)
    tr = marker_trial("moving", fine[sub], sim.handle[sub], sim.points[sub, 1:], rng,
                      tip_gaps_s=())
    # exact marker velocities (central differences at 1 kHz) instead of 100 Hz gradients
    pts = np.concatenate([sim.handle[:, None], sim.points[:, 1:]], axis=1)
    vel = np.gradient(pts, fine, axis=0)[sub]
    v3 = np.zeros(vel.shape[:2] + (3,))
    v3[..., 0], v3[..., 2] = vel[..., 0], vel[..., 1]
    tr = Trial(name=tr.name, frame=tr.frame, time=tr.time, markers=tr.markers,
               positions=tr.positions, velocities=v3, accelerations=tr.accelerations, raw=tr.raw,
               filled=tr.filled, roles=tr.roles, plane=tr.plane)
    d = prepare_trial(tr)
    assert not d.still_at_start
    np.testing.assert_allclose(d.absolute_angles0, np.cumsum(sim.q[i0]), atol=1e-3)
    true_rate = np.cumsum(sim.q[i0 + 1] - sim.q[i0 - 1]) / 2e-3
    np.testing.assert_allclose(d.absolute_rates0, true_rate, atol=0.01 * np.abs(true_rate).max())


# -- identification ------------------------------------------------------------------------------
def test_recovers_k_and_b_of_the_default_whip(trial_20: Trial) -> None:
    """20-link default whip, 2 mm noise, tip occlusions: k and b within 10 %, tip error < 5 mm."""
    res = identify_whip([trial_20], params=WhipParams())
    assert res.estimates["stiffness"] == pytest.approx(TRUE_20.k[0], rel=0.10)
    assert res.estimates["damping"] == pytest.approx(TRUE_20.b[0], rel=0.10)
    assert res.tip_error_mean_m < 0.005
    assert res.passes_5cm
    # the reported error is the error against the raw samples, gaps excluded
    fit = res.trials[0]
    ok = np.isfinite(fit.errors.tip_error_m)
    raw_tip = trial_20.plane_positions("tip", raw=True)
    assert fit.errors.n_tip_missing == int(np.isnan(raw_tip[:, 0]).sum()) > 0
    assert not ok[(trial_20.time >= 0.9) & (trial_20.time < 0.98)].any()
    sim = simulate(res.params, fit.handle_path, trial_20.time, compile=False)
    assert tip_error_against_raw(trial_20, sim.tip) == pytest.approx(res.tip_error_mean_m,
                                                                      abs=2e-4)
    # uncertainties: positive, small, and consistent with the truth (4 standard errors)
    for key in ("stiffness", "damping"):
        se = res.stderr[key]
        assert 0 < se < 0.05 * res.estimates[key]
    assert abs(res.estimates["stiffness"] - 0.15) < 4 * res.stderr["stiffness"] + 0.005 * 0.15
    assert fit.initial_state == "rest"


def test_smooth_drive_adds_no_error_with_the_true_parameters(trial_20: Trial) -> None:
    """True k, b: the estimated drive gives the tip error of the exact handle path; simulating
    from the noisy handle samples themselves spoils the tip by several millimetres."""
    res = assess_whip([trial_20], params=TRUE_20)
    err_drive = res.tip_error_mean_m
    exact = simulate(TRUE_20, handle_path(), trial_20.time, compile=False)
    err_exact = tip_error_against_raw(trial_20, exact.tip)
    assert abs(err_drive - err_exact) < 3e-4
    model_gap = np.linalg.norm(res.trials[0].errors.tip_model - exact.tip, axis=1)
    assert np.mean(model_gap) < 1e-3
    raw_h = trial_20.plane_positions("handle", raw=True)
    naive = simulate(TRUE_20, (trial_20.time, raw_h[:, 0], raw_h[:, 1]), trial_20.time,
                     compile=False)
    assert tip_error_against_raw(trial_20, naive.tip) > err_exact + 0.005


def test_extreme_parameters_recovered_per_trial(rng: np.random.Generator) -> None:
    """Corners of the ranges on a 6-link whip (0.1 m links), each trial on its own, with every
    link marker's error in the objective."""
    cases = {"soft": (0.02, 0.05), "stiff": (0.5, 0.005)}
    trials = []
    for name, (k, b) in cases.items():
        p = WhipParams(n_links=6, link_length=0.1, link_mass=0.02, stiffness=k, damping=b)
        t, h, links = simulated_points(p, handle_path())
        trials.append(marker_trial(name, t, h, links, rng))
    start = WhipParams(n_links=6, link_length=0.1, link_mass=0.02, stiffness=0.1, damping=0.01)
    res = identify_whip(trials, params=start, per_trial=True, link_weight=1.0,
                        compile=False)
    for name, (k, b) in cases.items():
        assert res.estimates[f"{name}/stiffness"] == pytest.approx(k, rel=0.10)
        assert res.estimates[f"{name}/damping"] == pytest.approx(b, rel=0.10)
    assert all(tf.errors.tip_error_mean_m < 0.005 for tf in res.trials)
    assert res.per_trial and len(res.trials) == 2


def test_corners_of_the_ranges_on_the_default_whip(rng: np.random.Generator) -> None:
    """20-link default whip at (k, b) = (0.01, 0.001) and (0.5, 0.05), each trial on its own,
    with every link marker's error in the objective (from the tip alone, k = 0.01 has a
    standard error of about 9 % on a 1.6 s trial)."""
    cases = {"low": (0.01, 0.001), "high": (0.5, 0.05)}
    trials = []
    for name, (k, b) in cases.items():
        t, h, links = simulated_points(WhipParams(stiffness=k, damping=b), handle_path())
        trials.append(marker_trial(name, t, h, links, rng))
    res = identify_whip(trials, params=WhipParams(), per_trial=True, link_weight=1.0)
    for name, (k, b) in cases.items():
        assert res.estimates[f"{name}/stiffness"] == pytest.approx(k, rel=0.10)
        assert res.estimates[f"{name}/damping"] == pytest.approx(b, rel=0.10)
        assert 0 < res.stderr[f"{name}/stiffness"] < 0.05 * k
    assert res.tip_error_mean_m < 0.005
    data = res.to_dict()
    assert [tr["stiffness"] for tr in data["trials"]] == pytest.approx(
        [res.estimates["low/stiffness"], res.estimates["high/stiffness"]])
    # the whip written for simulate is the geometric mean of the per-trial values
    assert res.params.k[0] == pytest.approx(np.sqrt(res.estimates["low/stiffness"]
                                                    * res.estimates["high/stiffness"]))


def test_linear_taper_recovered(rng: np.random.Generator) -> None:
    """k tapering 0.3 -> 0.05 and b 0.02 -> 0.005 along the 20 joints: ``taper`` recovers the
    four end values within 10 %; the uniform model on the same trial shows a larger error."""
    true = WhipParams(stiffness=list(np.linspace(0.3, 0.05, 20)),
                      damping=list(np.linspace(0.02, 0.005, 20)))
    t, h, links = simulated_points(true, handle_path())
    tr = marker_trial("tapered_kb", t, h, links, rng)
    res = identify_whip([tr], free=("stiffness", "damping", "taper"), link_weight=1.0)
    expect = {"stiffness_base": 0.3, "stiffness_tip": 0.05, "damping_base": 0.02,
              "damping_tip": 0.005}
    for key, value in expect.items():
        assert res.estimates[key] == pytest.approx(value, rel=0.10)
        assert res.stderr[key] > 0
    np.testing.assert_allclose(res.params.k, np.linspace(res.estimates["stiffness_base"],
                                                         res.estimates["stiffness_tip"], 20))
    uniform = identify_whip([tr], link_weight=1.0)
    assert uniform.tip_error_mean_m > res.tip_error_mean_m + 0.001


def test_structurally_different_whip_reports_its_real_error(rng: np.random.Generator) -> None:
    """Strongly tapered masses and stiffness, fitted with the uniform 20-link defaults: the error
    reported is the real one (re-simulated independently) and larger than the noise floor."""
    true = WhipParams(link_mass=list(np.linspace(0.019, 0.001, 20)),
                      stiffness=list(np.linspace(0.4, 0.01, 20)), damping=0.004)
    t, h, links = simulated_points(true, handle_path())
    tr = marker_trial("tapered", t, h, links, rng)
    res = identify_whip([tr], params=WhipParams(), max_nfev=10)
    sim = simulate(res.params, res.trials[0].handle_path, t, compile=False)
    real = tip_error_against_raw(tr, sim.tip)
    assert res.tip_error_mean_m == pytest.approx(real, abs=2e-4)
    assert res.tip_error_mean_m > 0.0045  # well above the 2.5 mm noise floor
    assert res.passes_5cm == (real < 0.05)
    assert res.trials[0].errors.tip_error_max_m >= res.tip_error_mean_m


def test_bundled_sample_trial_recovers_its_truth() -> None:
    """The first preparing-and-striking trial of the bundled sample session (QTM TSV, 1 mm
    noise, occlusions), ingested: k and b within 10 % of truth.json, tip error near the noise."""
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "sample_data"
    truth = json.loads((folder / "truth.json").read_text())
    entry = next(t for t in truth["trials"] if t["strategy"] == "prepare_strike")
    tsv = next(f for f in entry["files"] if f.endswith(".tsv"))
    trial = ingest_file(folder / tsv)
    res = identify_whip([trial], params=WhipParams(**{k: truth["whip"][k] for k in (
        "n_links", "link_length", "link_mass", "link_radius", "gravity")}))
    assert res.estimates["stiffness"] == pytest.approx(truth["whip"]["stiffness"], rel=0.10)
    assert res.estimates["damping"] == pytest.approx(truth["whip"]["damping"], rel=0.10)
    assert res.tip_error_mean_m < 2.0 * truth["noise_mm"] * 1e-3 * np.sqrt(np.pi / 2)
    assert res.trials[0].initial_state == "rest"


# -- bad input -----------------------------------------------------------------------------------
def test_freeing_masses_is_refused(trial_20: Trial) -> None:
    with pytest.raises(InputError, match="scaling every mass"):
        identify_whip([trial_20], free=("stiffness", "damping", "mass"))
    with pytest.raises(InputError, match="unknown parameter 'gravity'"):
        identify_whip([trial_20], free=("stiffness", "gravity"))
    assert "1/s" in MASS_DEGENERACY


def test_bad_trials_are_refused(trial_20: Trial, rng: np.random.Generator) -> None:
    no_links = Trial(name="nolinks", frame=trial_20.frame, time=trial_20.time,
                     markers=trial_20.markers,
                     positions=trial_20.positions, velocities=trial_20.velocities,
                     accelerations=trial_20.accelerations, raw=trial_20.raw,
                     filled=trial_20.filled, roles={"handle": "Handle"}, plane=trial_20.plane)
    with pytest.raises(InputError, match="no tip marker"):
        identify_whip([no_links])
    p = WhipParams(n_links=3, link_length=0.1, stiffness=0.1, damping=0.01)
    t, h, links = simulated_points(p, handle_path(), duration_s=1.0)
    gappy = marker_trial("gappy", t, h, links, rng, handle_gaps_s=((0.4, 0.7),))
    with pytest.raises(InputError, match="handle marker is missing for 0.3"):
        identify_whip([gappy], params=p)
    other = marker_trial("three", t, h, links, rng)
    with pytest.raises(InputError, match="different whips"):
        identify_whip([trial_20, other])
    with pytest.raises(InputError, match="crop the trial"):
        identify_whip([other], params=p, max_duration_s=0.5)


# -- command line --------------------------------------------------------------------------------
def test_cli_writes_a_whip_file_simulate_can_read(tmp_path, rng: np.random.Generator,
                                                  capsys) -> None:
    p = WhipParams(n_links=4, link_length=0.1, link_mass=0.02, stiffness=0.08, damping=0.008)
    t, h, links = simulated_points(p, handle_path(), duration_s=1.4)
    # through a QTM TSV export (mm, NaN for missing samples) and the ingest pipeline
    tr = marker_trial("cli", t, h, links, rng)
    tsv = write_qtm_tsv(tmp_path / "cli.tsv", tr.markers, tr.raw, frequency_hz=FS_HZ,
                        missing="nan")
    ingested = ingest_file(tsv)
    assert ingested.link_markers() == ["W01", "W02", "W03", "W04"]
    pq, _ = write_trial(ingested, tmp_path)
    start = tmp_path / "start.json"
    start.write_text(json.dumps({"n_links": 4, "link_length": 0.1, "link_mass": 0.02,
                                 "stiffness": 0.2, "damping": 0.02}))
    out = tmp_path / "whip.json"
    assert main(["identify", str(pq), "--whip", str(start), "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    ident = data["identification"]
    assert set(ident) >= {"tip_error_mean_m", "tip_error_rms_m", "passes_5cm", "trials", "stderr"}
    assert ident["trials"][0]["trial"] == "cli"
    assert ident["trials"][0]["n_tip_missing"] == 14  # the two occlusions, not filled in
    assert ident["passes_5cm"] is True and ident["tip_error_mean_m"] < 0.005
    whip = load_whip(out)
    assert whip.n_links == 4
    assert whip.k[0] == pytest.approx(0.08, rel=0.1)
    printed = capsys.readouterr().out
    assert "5 cm" in printed
    # the summary line carries the units of both estimates
    assert "N·m/rad" in printed.splitlines()[0] and "N·m·s/rad" in printed.splitlines()[0]
    # bad input: exit 2 and one line
    assert main(["identify", str(pq), "--out", str(out), "--free", "stiffness,masses"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err and "scaling" in err
    assert main(["identify", str(tmp_path / "missing.parquet"), "--out", str(out)]) == 2
    assert "file not found" in capsys.readouterr().err


def test_a_trial_given_twice_is_refused(trial_20: Trial) -> None:
    # the library refuses it (not only the command): it would shrink the standard errors
    with pytest.raises(InputError, match="given twice; give each trial once"):
        identify_whip([trial_20, trial_20])
