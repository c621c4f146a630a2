"""Tests of the minimum-jerk handle fitting and the strategy choice (mocapwhip.fitting.minjerk_fit).

Synthetic trials follow the seed paper's ranges: displacements up to 0.4 m, durations 0.3-2 s,
overlaps 0-75 %, 100 Hz, 1 mm white marker noise, the hand still for 0.5-0.8 s before and 0.5 s
after the movement. The preparation moves backwards (-x), the strike forwards (+x).
"""

from __future__ import annotations

import json
import re
import math

import numpy as np
import pytest

from mocapwhip.cli import main
from mocapwhip.errors import InputError
from mocapwhip.fitting.minjerk_fit import (
    backward_excursion,
    detect_movement,
    estimate_noise,
    fit_handle,
    fit_path,
    model_jacobian,
    read_fit,
    write_fit,
)
from mocapwhip.ingest.trial import PlaneMapping, Trial, write_trial
from mocapwhip.minjerk import PARAM_NAMES, MinJerkPath, prepare_strike_path, strike_path

RATE_HZ = 100.0
NOISE_M = 0.001


# -- synthetic data --------------------------------------------------------------------------
def draw_path(rng: np.random.Generator, strategy: str) -> MinJerkPath:
    """A random path over the seed's ranges (see the module docstring)."""
    xi, zi = rng.uniform(-0.1, 0.1, 2)
    t0 = rng.uniform(0.5, 0.8)
    if strategy == "strike":
        d = np.array([rng.uniform(0.1, 0.4), rng.uniform(-0.15, 0.15)])
        d *= min(1.0, 0.4 / np.hypot(*d))
        return strike_path(x_i=xi, z_i=zi, x_f=xi + d[0], z_f=zi + d[1],
                           t_f=rng.uniform(0.3, 2.0), t0=t0)
    while True:
        t1, t2, ov = rng.uniform(0.3, 2.0), rng.uniform(0.3, 2.0), rng.uniform(0.0, 75.0)
        d1 = np.array([-rng.uniform(0.05, 0.25), rng.uniform(-0.1, 0.1)])
        d2 = np.array([rng.uniform(0.1, 0.4), rng.uniform(-0.15, 0.15)])
        d2 *= min(1.0, 0.4 / np.hypot(*d2))
        path = prepare_strike_path(x1_i=xi, z1_i=zi, x1_f=xi + d1[0], z1_f=zi + d1[1], t1_f=t1,
                                   x2_f=xi + d1[0] + d2[0], z2_f=zi + d1[1] + d2[1], t2_f=t2,
                                   overlap=ov, t0=t0)
        # the strike outlasts the overlapped part of the preparation, and the hand really goes
        # back first (>= 2 cm; about 1 % of the draws go back less and are redrawn)
        if ov / 100.0 * t1 <= t2 and backward_excursion(path) >= 0.02:
            return path


def sample(path: MinJerkPath, rng: np.random.Generator, *, noise_m: float = NOISE_M,
           t_start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(t_start, path.t_end + 0.5, 1.0 / RATE_HZ)
    return t, path.position(t) + rng.normal(0.0, noise_m, (t.size, 2))


def make_trial(t: np.ndarray, xz_raw: np.ndarray, *, name: str = "synthetic",
               plane: PlaneMapping | None = None) -> Trial:
    """A Trial holding one handle marker (plus an unrelated marker) built with the constructor.

    With the identity plane lab x is plane x and lab z plane z. The smoothed positions are a
    5-sample moving average of the gap-filled raw samples (standing in for the ingest smoother).
    """
    n = t.size
    plane = plane or PlaneMapping.identity()
    ok = np.all(np.isfinite(xz_raw), axis=1)
    filled = np.column_stack([np.interp(t, t[ok], xz_raw[ok, k]) for k in range(2)]) \
        if ok.any() else np.full((n, 2), np.nan)
    kernel = np.ones(5) / 5.0
    smooth = np.column_stack([np.convolve(np.pad(filled[:, k], 2, mode="edge"), kernel, "valid")
                              for k in range(2)])

    def lab(xz: np.ndarray) -> np.ndarray:   # plane (x, z) -> lab points on the plane
        return plane.origin + xz[:, :1] * plane.x_axis + xz[:, 1:] * plane.z_axis

    raw = np.stack([lab(xz_raw), np.zeros((n, 3))], axis=1)
    pos = np.stack([lab(smooth), np.zeros((n, 3))], axis=1)
    zeros = np.zeros((n, 2, 3))
    return Trial(name=name, frame=np.arange(n), time=t, markers=("Handle", "Tip"),
                 positions=pos, velocities=zeros, accelerations=zeros, raw=raw,
                 filled=np.column_stack([~ok, np.zeros(n, bool)]),
                 roles={"handle": "Handle", "link_1": "Tip"}, plane=plane)


def param_errors(fitted: MinJerkPath, truth: MinJerkPath) -> tuple[dict, dict]:
    pos = {k: abs(fitted.params[k] - truth.params[k]) for k in truth.params if k[0] in "xz"}
    dur = {k: abs(fitted.params[k] / truth.params[k] - 1.0) for k in truth.params if k[0] == "t"}
    return pos, dur


# -- the model's Jacobian --------------------------------------------------------------------
@pytest.mark.parametrize("strategy", ["strike", "prepare_strike"])
def test_jacobian_matches_finite_differences(strategy, rng):
    t = np.linspace(0.0, 4.0, 401)
    for overlap in (0.0, 35.0, 75.0):
        path = draw_path(rng, strategy)
        theta = np.r_[path.t0, path.as_vector()]
        if strategy == "prepare_strike":
            theta[-1] = overlap
        pos, jac = model_jacobian(strategy, theta, t)
        ref = MinJerkPath(strategy, dict(zip(PARAM_NAMES[strategy], theta[1:], strict=False)), theta[0])
        np.testing.assert_allclose(pos, ref.position(t), atol=1e-12)
        for k in range(theta.size):
            h = 1e-6 * max(1.0, abs(theta[k]))
            up, down = theta.copy(), theta.copy()
            up[k] += h
            down[k] -= h
            fd = (model_jacobian(strategy, up, t)[0] - model_jacobian(strategy, down, t)[0]) / (2 * h)
            # central differences are accurate to ~h^2 * third derivative; 1e-6 relative is ample
            np.testing.assert_allclose(jac[:, :, k], fd, atol=1e-6 * max(1.0, np.abs(fd).max()),
                                       err_msg=f"{strategy} parameter {k}")


# -- noise and movement detection ------------------------------------------------------------
def test_noise_estimate_from_raw_samples(rng):
    path = draw_path(rng, "prepare_strike")
    for sigma in (0.0005, 0.001, 0.002):
        t, y = sample(path, rng, noise_m=sigma)
        y[rng.random(t.size) < 0.1] = np.nan           # 10 % dropped samples
        y[100:130] = np.nan                             # and one 0.3 s gap
        # 5 stencils share samples, so the estimate scatters more than sqrt(1/N): 15 % allowed
        assert estimate_noise(t, y) == pytest.approx(sigma, rel=0.15)


def test_detected_onset_and_offset_bracket_the_movement(rng):
    for _ in range(5):
        path = draw_path(rng, "strike")
        t, y = sample(path, rng)
        mv = detect_movement(t, y, noise_m=NOISE_M)
        tf = path.duration_s
        # the 2 % speed threshold is crossed at tau ~ 0.04 of a segment; allow 0.1 tf and noise
        assert path.t0 - 0.05 <= mv.onset_s <= path.t0 + 0.1 * tf
        assert path.t_end - 0.1 * tf <= mv.offset_s <= path.t_end + 0.05
        assert mv.window_s[0] <= mv.onset_s - 0.2 and mv.window_s[1] >= mv.offset_s + 0.2
        np.testing.assert_allclose(mv.peak_time_s, path.t0 + 0.5 * tf, atol=0.03)


# -- recovery and model choice ---------------------------------------------------------------
def test_recovery_and_model_choice_on_a_mixed_set(rng):
    """40 trials, half of each strategy: the right model on >= 95 %, parameters recovered.

    Tolerances: positions within 5 mm, durations within 5 %. The points where the hand rests
    (start and end of the movement) and the striking-only duration must meet them on every
    trial. The preparation's end point and the two durations of an overlapped movement are
    partly hidden (the overlapped part of the preparation is never seen on its own): with a
    small preparation and more than ~50 % overlap their statistical error at 1 mm noise can
    exceed the tolerance (x1_f missed 5 mm on 2.7 % of 150 such trials). So every parameter must
    be within tolerance on >= 90 % of the trials, and on every trial the true parameters must
    lie inside the fit's 99.9 % joint confidence region (chi-square with k degrees of freedom),
    which also shows that the multi-start found the global optimum.
    """
    from scipy.stats import chi2

    rested = {"x_i", "z_i", "x_f", "z_f", "t_f", "x1_i", "z1_i", "x2_f", "z2_f"}
    n_right = n_all_ok = 0
    for i in range(40):
        strategy = ("strike", "prepare_strike")[i % 2]
        truth = draw_path(rng, strategy)
        t, y = sample(truth, rng)
        fit = fit_handle(make_trial(t, y, name=f"trial{i}"))
        n_right += fit.model == strategy
        mf = fit.fits()[strategy]
        pos, dur = param_errors(mf.path, truth)
        ok = {k: e <= 0.005 for k, e in pos.items()} | {k: e <= 0.05 for k, e in dur.items()}
        assert all(ok[k] for k in ok if k in rested), (i, strategy, pos, dur)
        n_all_ok += all(ok.values())
        assert mf.t0 == pytest.approx(truth.t0, abs=0.03)
        # the true model explains the data down to the noise ...
        assert 0.8 < mf.chi2_per_dof * (fit.noise_m / NOISE_M) ** 2 < 1.2
        # ... and the truth is inside the joint confidence region of the fit
        w0, w1 = fit.movement.window_s
        sel = (t >= w0) & (t <= w1)
        d_chi2 = (np.sum((truth.position(t[sel]) - y[sel]) ** 2)
                  - np.sum((mf.path.position(t[sel]) - y[sel]) ** 2)) / NOISE_M**2
        assert d_chi2 < chi2.ppf(0.999, mf.n_params), (i, d_chi2)
    assert n_right >= 38
    assert n_all_ok >= 36


def test_standard_errors_are_calibrated(rng):
    """Across noisy repetitions of one path the errors scatter like the reported stderr."""
    truth = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.15, z1_f=0.04, t1_f=0.8,
                                x2_f=0.25, z2_f=0.1, t2_f=0.6, overlap=40.0, t0=0.6)
    z = []
    for _ in range(12):
        t, y = sample(truth, rng)
        mf = fit_path(t, y, noise_m=NOISE_M).prepare_strike
        z.append([(mf.params[k] - truth.params[k]) / mf.stderr[k] for k in truth.params])
    rms = np.sqrt(np.mean(np.square(z)))
    # 108 z-scores: their RMS is 1 within about +-0.15 (2 sigma) if the stderrs are right
    assert 0.75 < rms < 1.3


def test_striking_only_is_not_taken_for_a_preparation(rng):
    """The two-segment model can mimic one segment (a motionless first segment): it then fits
    about as well, never worse, and the BIC penalty makes the simpler model win."""
    truth = strike_path(x_i=0.0, z_i=0.0, x_f=0.35, z_f=0.08, t_f=0.6, t0=0.7)
    for _ in range(5):
        t, y = sample(truth, rng)
        fit = fit_path(t, y)
        assert fit.model == "strike"
        # nested models: the richer one is never worse (tiny slack for the solver's tolerance)
        assert fit.prepare_strike.rmse_m <= fit.strike.rmse_m * (1 + 1e-6)
        k_extra = fit.prepare_strike.n_params - fit.strike.n_params
        n_res = 2 * fit.strike.n_samples
        # the penalty of 4 extra parameters (~4 ln N) is barely dented by fitting noise
        assert fit.delta_bic < -(k_extra * math.log(n_res) - 30.0)
        assert fit.delta_bic < fit.bic_threshold


@pytest.mark.parametrize("warp", [0.8, 0.7])
def test_a_strike_that_is_not_minimum_jerk_stays_a_strike(rng, warp):
    """A forward movement with a skewed speed profile (time warped, tau**warp): the two-segment
    model wins on BIC by reshaping it with a small, fully overlapped first segment, but the
    handle never goes back 1 cm, so the choice is striking only."""
    from mocapwhip.minjerk import shape

    t = np.arange(0.0, 2.5, 0.01)
    tau = np.clip((t - 0.6) / 0.8, 0.0, 1.0) ** warp
    clean = np.column_stack([0.3 * shape(tau), 0.1 * shape(tau)])
    y = clean + rng.normal(0.0, NOISE_M, clean.shape)
    assert np.all(np.diff(clean[:, 0]) >= 0)          # the data never move back
    fit = fit_path(t, y)
    assert fit.delta_bic > fit.bic_threshold           # BIC alone would say "preparation"
    assert fit.prep_backward_m < fit.min_prep_m
    assert fit.model == "strike"


def test_backward_excursion_closed_form():
    # back-to-back: the handle goes back the full preparation along the strike's direction
    p = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.1, z1_f=0.0, t1_f=0.5,
                            x2_f=0.3, z2_f=0.0, t2_f=0.5, overlap=0.0)
    assert backward_excursion(p) == pytest.approx(0.1, abs=1e-9)
    # a preparation at right angles to the strike does not go back
    p = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=0.0, z1_f=0.1, t1_f=0.5,
                            x2_f=0.3, z2_f=0.1, t2_f=0.5, overlap=0.0)
    assert backward_excursion(p) == pytest.approx(0.0, abs=1e-12)
    assert backward_excursion(strike_path(x_i=0, z_i=0, x_f=0.3, z_f=0, t_f=1)) == 0.0


def test_small_slow_preparation_before_a_fast_strike_is_found(rng):
    truth = prepare_strike_path(x1_i=0.0, z1_i=0.0, x1_f=-0.05, z1_f=0.0, t1_f=1.8,
                                x2_f=0.35, z2_f=0.05, t2_f=0.3, overlap=5.0, t0=0.6)
    t, y = sample(truth, rng)
    fit = fit_path(t, y)
    assert fit.model == "prepare_strike"
    assert fit.movement.window_s[0] <= truth.t0
    pos, dur = param_errors(fit.path, truth)
    assert max(pos.values()) <= 0.005 and max(dur.values()) <= 0.05


def test_missing_samples_and_time_shift(rng):
    truth = draw_path(rng, "prepare_strike")
    t, y = sample(truth, rng)
    y[rng.random(t.size) < 0.15] = np.nan
    y[80:100] = np.nan
    fit = fit_path(t, y)
    n_rec = int(np.all(np.isfinite(y), axis=1)[(t >= fit.movement.window_s[0])
                                                & (t <= fit.movement.window_s[1])].sum())
    assert fit.prepare_strike.n_samples == n_rec
    shifted = fit_path(t + 100.0, y)
    assert shifted.model == fit.model
    assert shifted.prepare_strike.n_samples == fit.prepare_strike.n_samples
    assert shifted.t0 == pytest.approx(fit.t0 + 100.0, abs=1e-6)
    for k, v in fit.prepare_strike.params.items():
        assert shifted.prepare_strike.params[k] == pytest.approx(v, abs=1e-6)


def test_window_leaves_out_a_later_movement(rng):
    """A strike, then (1 s later) a faster return to the start: the speed peak is the return
    and so is the detected movement; with window_s ending before the return, the fit sees only
    the strike."""
    strike = strike_path(x_i=0.0, z_i=0.0, x_f=0.3, z_f=0.1, t_f=0.6, t0=0.6)
    back = strike_path(x_i=0.3, z_i=0.1, x_f=0.0, z_f=0.0, t_f=0.4, t0=2.2)  # faster
    t = np.arange(0.0, 3.5, 0.01)
    clean = np.where((t < 2.0)[:, None], strike.position(t), back.position(t))
    y = clean + rng.normal(0.0, NOISE_M, clean.shape)
    whole = fit_path(t, y)
    assert whole.movement.offset_s > 2.2            # the record's largest span is the return
    fit = fit_path(t, y, window_s=(0.0, 1.9))
    assert fit.model == "strike" and fit.movement.window_s[1] <= 1.9
    pos, dur = param_errors(fit.path, strike)
    assert max(pos.values()) <= 0.005 and max(dur.values()) <= 0.05


def test_fit_handle_uses_the_motion_plane(rng):
    """A trial recorded in a tilted, rotated plane gives the same fit as the plane coordinates."""
    truth = draw_path(rng, "strike")
    t, y = sample(truth, rng)
    c, s = np.cos(0.7), np.sin(0.7)
    plane = PlaneMapping(origin=np.array([1.0, -2.0, 0.9]), x_axis=np.array([c, s, 0.0]),
                         z_axis=np.array([0.0, 0.0, 1.0]))
    trial = make_trial(t, y, plane=plane)
    fit = fit_handle(trial, marker="Handle")
    ref = fit_path(t, y, xz_smooth=make_trial(t, y).plane_positions("handle"))
    assert fit.model == ref.model == "strike"
    for k, v in ref.strike.params.items():
        assert fit.strike.params[k] == pytest.approx(v, abs=1e-6)
    assert fit.marker == "Handle" and fit.plane["x_axis"] == pytest.approx([c, s, 0.0])


# -- FIT.json --------------------------------------------------------------------------------
def test_fit_json_round_trip(tmp_path, rng):
    truth = draw_path(rng, "prepare_strike")
    t, y = sample(truth, rng)
    fit = fit_handle(make_trial(t, y, name="T1"))
    out = write_fit(tmp_path / "fit.json", fit)
    data = json.loads(out.read_text())
    assert data["model"] == fit.model and data["t0"] == pytest.approx(fit.t0)
    for s in ("strike", "prepare_strike"):
        assert set(PARAM_NAMES[s]) == set(data[s]["params"]) == set(data[s]["stderr"])
        assert {"rmse_m", "r2", "bic"} <= set(data[s])
    back = read_fit(out)
    assert back.model == fit.model and back.t0 == fit.t0 and back.trial == "T1"
    tt = np.linspace(t[0], t[-1], 200)
    np.testing.assert_allclose(back.path.position(tt), fit.path.position(tt), atol=1e-12)
    assert back.strike.bic == pytest.approx(fit.strike.bic)


def test_read_fit_accepts_the_minimal_layout(tmp_path):
    """FIT.json with only the fields issue 4 requires (no extras) is readable."""
    ps = dict(x_i=0.0, z_i=0.0, x_f=0.3, z_f=0.1, t_f=0.8)
    pp = dict(x1_i=0.0, z1_i=0.0, x1_f=-0.1, z1_f=0.05, t1_f=0.7, x2_f=0.3, z2_f=0.1,
              t2_f=0.8, overlap=20.0)
    entry = {"stderr": {}, "rmse_m": 0.001, "r2": 0.99, "bic": -100.0}
    f = tmp_path / "min.json"
    f.write_text(json.dumps({"model": "prepare_strike", "t0": 1.25,
                             "strike": {"params": ps, **entry},
                             "prepare_strike": {"params": pp, **entry}}))
    fit = read_fit(f)
    assert fit.model == "prepare_strike" and fit.t0 == 1.25
    expected = prepare_strike_path(**pp, t0=1.25)
    t = np.linspace(0.0, 4.0, 81)
    np.testing.assert_allclose(fit.path.position(t), expected.position(t), atol=1e-15)


def test_read_fit_rejects_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"model": "strike", "t0": 0.0}')
    with pytest.raises(InputError, match="missing key 'strike'"):
        read_fit(bad)
    bad.write_text('{"model": "wave"}')
    with pytest.raises(InputError, match="model"):
        read_fit(bad)


def test_read_fit_reads_what_the_robot_export_read(tmp_path):
    """The chosen model's block alone, ``prepare-strike`` for ``prepare_strike``, extra names."""
    pp = dict(x1_i=0.0, z1_i=0.0, x1_f=-0.1, z1_f=0.05, t1_f=0.7, x2_f=0.3, z2_f=0.1,
              t2_f=0.8, overlap=20.0)
    f = tmp_path / "fit.json"
    f.write_text(json.dumps({"model": "prepare-strike", "t0": 0.5,
                             "prepare_strike": {"params": {**pp, "note": 1.0}}}))
    fit = read_fit(f)
    assert fit.model == "prepare_strike" and fit.strike is None and fit.t0 == 0.5
    assert set(fit.fits()) == {"prepare_strike"} and dict(fit.chosen.params) == pp
    t = np.linspace(0.0, 3.0, 61)
    np.testing.assert_array_equal(fit.path.position(t),
                                  prepare_strike_path(**pp, t0=0.5).position(t))
    out = write_fit(tmp_path / "again.json", fit)  # written back without the absent model
    assert "strike" not in json.loads(out.read_text())
    assert read_fit(out).chosen.params == fit.chosen.params


@pytest.mark.parametrize(("t0", "shown"), [("null", "None"), ("1e12", "1e+12"), ("NaN", "nan"),
                                           ("true", "True"), ('"0"', "'0'")])
def test_read_fit_checks_t0(tmp_path, t0, shown):
    f = tmp_path / "fit.json"
    f.write_text('{"model": "strike", "t0": ' + t0 + ', "strike": {"params": {"x_i": 0, '
                 '"z_i": 0, "x_f": 0.05, "z_f": 0, "t_f": 0.8}}}')
    with pytest.raises(InputError, match=r"t0 must be a number of seconds within \+-1e\+06, "
                                         f"got {re.escape(shown)}$"):
        read_fit(f)


def test_read_fit_names_a_missing_parameter(tmp_path):
    f = tmp_path / "fit.json"
    f.write_text(json.dumps({"model": "strike", "strike": {"params": {"x_i": 0.0}}}))
    with pytest.raises(InputError, match="strike params lack z_i, x_f, z_f, t_f") as info:
        read_fit(f)
    assert str(f) in str(info.value)


# -- bad input -------------------------------------------------------------------------------
def test_bad_input(rng):
    truth = draw_path(rng, "strike")
    t, y = sample(truth, rng)
    with pytest.raises(InputError, match="no marker or role 'wrist'"):
        fit_handle(make_trial(t, y), marker="wrist")
    with pytest.raises(InputError, match="too short"):
        fit_handle(make_trial(t[:10], y[:10]))
    with pytest.raises(InputError, match="missing in every frame"):
        fit_path(t, np.full_like(y, np.nan))
    still = np.full_like(y, 0.2) + rng.normal(0.0, NOISE_M, y.shape)
    with pytest.raises(InputError, match="no movement"):
        fit_path(t, still)
    with pytest.raises(InputError, match=r"expected shape \(\d+, 2\)"):
        fit_path(t, y[:, :1])
    with pytest.raises(TypeError, match="unexpected keyword argument 'noise'"):
        fit_handle(make_trial(t, y), noise=0.001)


# -- command line ----------------------------------------------------------------------------
def test_cli_fit_writes_fit_json(tmp_path, rng, capsys):
    truth = draw_path(rng, "prepare_strike")
    t, y = sample(truth, rng)
    pq, _ = write_trial(make_trial(t, y, name="cli_trial"), tmp_path)
    out = tmp_path / "fits" / "cli_trial.json"
    assert main(["fit", str(pq), "--out", str(out)]) == 0
    assert "prepare_strike" in capsys.readouterr().out
    fit = read_fit(out)
    assert fit.model == "prepare_strike" and fit.marker == "Handle"


def test_cli_fit_bad_input_exits_2(tmp_path, rng, capsys):
    truth = draw_path(rng, "strike")
    t, y = sample(truth, rng)
    pq, _ = write_trial(make_trial(t, np.full_like(y, np.nan), name="empty"), tmp_path)
    assert main(["fit", str(pq), "--out", str(tmp_path / "f.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and str(pq) in err and "missing" in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "f.json").exists()
    pq2, _ = write_trial(make_trial(t, y, name="ok"), tmp_path)
    assert main(["fit", str(pq2), "--marker", "elbow", "--out", str(tmp_path / "g.json")]) == 2
    assert "no marker or role 'elbow'" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "nope.parquet"), "--out", str(tmp_path / "h.json")]) == 2
