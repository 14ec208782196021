"""fit.py (scipy least squares with the jax Jacobian, uncertainty, BIC) and diagnose.py
(residual structure)."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

from tests._helpers import OSC_SPEC, OSC_TRUE, oscillator
from trackjax.identify.diagnose import diagnose, explain_remaining, rank_candidates
from trackjax.identify.fit import (
    fit_least_squares,
    from_unconstrained,
    nrmse,
    to_unconstrained,
)
from trackjax.identify.params import ParamSpec


# ----------------------------------------------------------------------------- models
def expo(theta, t):
    return theta["a"] * jnp.exp(-theta["b"] * t) + theta["c"]


EXPO_TRUE = {"a": 1.5, "b": 2.0, "c": 0.3}
EXPO_SPEC = {"a": ParamSpec(1.0), "b": ParamSpec(1.0), "c": ParamSpec(0.0, "none")}


def json_ok(d):
    s = json.dumps(d, allow_nan=False)
    assert "NaN" not in s and "Infinity" not in s
    return s


# ----------------------------------------------------------------------------- fit.py
def test_transforms_round_trip_and_bounds():
    spec = {"p": ParamSpec(2.0), "q": ParamSpec(0.3, "logit", lower=0.1, upper=0.9),
            "z": ParamSpec(-1.0, "none")}
    rng = np.random.default_rng(1)
    for _ in range(20):
        th = {"p": rng.uniform(1e-6, 1e6), "q": rng.uniform(0.1001, 0.8999),
              "z": rng.normal() * 1e3}
        back = from_unconstrained(to_unconstrained(th, spec), spec)
        for k in th:
            assert float(back[k]) == pytest.approx(th[k], rel=1e-11, abs=1e-12)
    for u in (-700.0, -50.0, -3.0, 0.0, 3.0, 50.0, 700.0):
        th = from_unconstrained({"p": u, "q": u, "z": u}, spec)
        assert 0.1 <= float(th["q"]) <= 0.9 and np.isfinite(float(th["q"]))
        assert float(th["p"]) >= 0.0 and float(th["z"]) == u


def test_nrmse_hand_checked():
    r, m = np.array([1.0, -1.0, 1.0, -1.0]), np.array([0.0, 2.0, 4.0, 6.0])
    assert nrmse(r, m) == pytest.approx(1.0 / np.sqrt(5.0), rel=1e-14)  # RMS(m - 3) = sqrt 5
    assert float(nrmse(jnp.asarray(r), jnp.asarray(m))) == pytest.approx(1 / np.sqrt(5.0))
    r2, m2 = np.array([9.0, 2.0, 0.0, 9.0, 2.0]), np.array([9.0, 1.0, 3.0, 9.0, 5.0])
    # subset {1, 2} + {4}: RMS(2, 0, 2) = sqrt(8/3); m - mean = (-2, 0, 2): RMS sqrt(8/3)
    assert nrmse(r2, m2, [np.array([1, 2]), np.array([4])]) == pytest.approx(1.0)
    assert nrmse(r2, m2, np.array([1, 2, 4])) == pytest.approx(1.0)


def test_lm_recovers_damped_oscillator():
    t = np.linspace(0.0, 3.0, 600)
    y_true = np.asarray(oscillator(OSC_TRUE, t))
    rng = np.random.default_rng(0)
    y = y_true + 0.02 * rng.normal(size=t.size)
    idx = np.arange(t.size)
    res = fit_least_squares(oscillator, jnp.asarray(t), y, OSC_SPEC, idx[:450],
                            holdout_idx=idx[450:], n_starts=4)
    assert res.converged and res.identifiable
    for k, v in OSC_TRUE.items():  # within 4 sigma of the truth
        assert abs(res.theta[k] - v) < 4 * res.stderr[k], (k, res.theta[k], res.stderr[k])
    s_hat = np.sqrt(res.rss_train / (res.n_train - res.k))
    assert s_hat == pytest.approx(0.02, rel=0.1)
    assert res.bic_classic == pytest.approx(
        res.n_train * np.log(res.rss_train / res.n_train) + res.k * np.log(res.n_train))
    floor = nrmse(y_true - y, y, idx[450:])  # the noise-limited value of the true model
    assert res.nrmse_holdout == pytest.approx(floor, rel=0.05)
    assert res.correlation.shape == (5, 5)
    json_ok(res.to_dict())


def test_stderr_matches_scatter_over_noise_seeds():
    """1-sigma delta-method intervals cover the truth ~68 % of the time (40 seeds x 3)."""
    t = np.linspace(0.0, 2.0, 200)
    y0 = np.asarray(expo(EXPO_TRUE, t))
    idx = np.arange(t.size)
    est, sd = [], []
    for seed in range(40):
        y = y0 + 0.05 * np.random.default_rng(100 + seed).normal(size=t.size)
        r = fit_least_squares(expo, jnp.asarray(t), y, EXPO_SPEC, idx, n_starts=1)
        assert r.converged
        est.append([r.theta[k] for k in EXPO_TRUE])
        sd.append([r.stderr[k] for k in EXPO_TRUE])
    est, sd = np.array(est), np.array(sd)
    truth = np.array(list(EXPO_TRUE.values()))
    coverage = np.mean(np.abs(est - truth) <= sd)
    # binomial sd of 120 Bernoulli(0.68) trials is 0.043; the seeds are correlated across
    # the three parameters, so the tolerance is wide
    assert 0.5 <= coverage <= 0.85, coverage
    ratio = est.std(axis=0, ddof=1) / sd.mean(axis=0)  # sd of a 40-sample sd: ~11 %
    assert np.all((ratio > 0.65) & (ratio < 1.45)), ratio


def test_multistart_escapes_local_minimum():
    """Frequency fit: start 0 (omega=6) sits in a local minimum; a drawn start finds 20."""
    t = np.linspace(0.0, 1.0, 400)
    model = lambda th, tt: jnp.sin(th["omega"] * tt)
    y = np.sin(20.0 * t) + 0.01 * np.random.default_rng(3).normal(size=t.size)
    spec = {"omega": ParamSpec(6.0, "logit", lower=1.0, upper=40.0)}
    idx = np.arange(t.size)
    one = fit_least_squares(model, jnp.asarray(t), y, spec, idx, n_starts=1)
    many = fit_least_squares(model, jnp.asarray(t), y, spec, idx, n_starts=16, key_or_seed=7)
    assert abs(one.theta["omega"] - 20.0) > 1.0  # stuck
    assert many.theta["omega"] == pytest.approx(20.0, abs=0.01)
    assert many.starts[0] == pytest.approx(one.cost) and many.cost < 0.01 * one.cost
    again = fit_least_squares(model, jnp.asarray(t), y, spec, idx, n_starts=16, key_or_seed=7)
    assert again.starts == many.starts  # deterministic by seed


def test_holdout_never_touched():
    t = np.linspace(0.0, 2.0, 300)
    y = np.asarray(expo(EXPO_TRUE, t)) + 0.05 * np.random.default_rng(5).normal(size=t.size)
    train = [np.arange(0, 100), np.arange(150, 250)]
    hold = np.r_[100:150, 250:300]
    clean = fit_least_squares(expo, jnp.asarray(t), y, EXPO_SPEC, train, holdout_idx=hold)
    y_nan = y.copy()
    y_nan[hold] = np.nan
    dirty = fit_least_squares(expo, jnp.asarray(t), y_nan, EXPO_SPEC, train, holdout_idx=hold)
    assert dirty.theta == clean.theta and dirty.cost == clean.cost
    assert dirty.stderr == clean.stderr and dirty.bic == clean.bic
    assert all(np.isfinite(v) for v in dirty.theta.values())
    assert clean.nrmse_holdout is not None and dirty.nrmse_holdout is None
    json_ok(dirty.to_dict())
    with pytest.raises(ValueError, match="overlap"):
        fit_least_squares(expo, jnp.asarray(t), y, EXPO_SPEC, train, holdout_idx=np.r_[90:110])


def test_product_parameters_flagged_unidentifiable():
    t = np.linspace(0.0, 2.0, 200)
    model = lambda th, tt: th["a"] * th["b"] * jnp.exp(-th["c"] * tt)
    y = 3.0 * np.exp(-1.5 * t) + 0.01 * np.random.default_rng(2).normal(size=t.size)
    spec = {"a": ParamSpec(1.0), "b": ParamSpec(1.0), "c": ParamSpec(1.0)}
    r = fit_least_squares(model, jnp.asarray(t), y, spec, np.arange(t.size))
    assert not r.identifiable and set(r.unidentifiable) == {"a", "b"}
    assert r.theta["a"] * r.theta["b"] == pytest.approx(3.0, rel=0.01)
    assert r.theta["c"] == pytest.approx(1.5, rel=0.02) and np.isfinite(r.stderr["c"])
    d = r.to_dict()
    assert d["stderr"]["a"] is None and d["stderr"]["c"] > 0
    json_ok(d)
    # fixing one of them restores identifiability
    r2 = fit_least_squares(model, jnp.asarray(t), y, spec, np.arange(t.size), fixed={"b": 1.0})
    assert r2.identifiable and r2.theta["a"] == pytest.approx(3.0, rel=0.01)
    assert r2.k == 2 and r2.theta["b"] == 1.0 and "b" not in r2.stderr


def test_nonfinite_steps_and_failed_starts_are_skipped():
    """sqrt(3 - b) is NaN for b > 3: such trials are rejected, such starts are skipped."""
    t = np.linspace(0.0, 2.0, 200)
    model = lambda th, tt: th["a"] * jnp.exp(-th["b"] * tt) * jnp.sqrt(3.0 - th["b"])
    y = np.asarray(model({"a": 1.0, "b": 2.9}, t)) + 1e-3 * np.random.default_rng(4).normal(
        size=t.size)
    spec = {"a": ParamSpec(1.0), "b": ParamSpec(2.5, lower=0.3, upper=30.0)}
    r = fit_least_squares(model, jnp.asarray(t), y, spec, np.arange(t.size), n_starts=6)
    assert None in r.starts and "failed" in r.message
    assert all(np.isfinite(v) for v in r.theta.values()) and np.isfinite(r.cost)
    assert r.theta["b"] == pytest.approx(2.9, abs=0.02)
    json_ok(r.to_dict())


def test_bad_input_rejected_with_names():
    t = jnp.linspace(0.0, 1.0, 50)
    y = np.asarray(expo(EXPO_TRUE, t))
    with pytest.raises(ValueError, match="not in the spec"):
        fit_least_squares(expo, t, y, EXPO_SPEC, np.arange(50), fixed={"zz": 1.0})
    with pytest.raises(ValueError, match="shape"):
        fit_least_squares(lambda th, tt: expo(th, tt)[:-1], t, y, EXPO_SPEC, np.arange(49))
    with pytest.raises(ValueError, match="train_idx"):
        fit_least_squares(expo, t, y, EXPO_SPEC, np.arange(45, 55))
    y_bad = y.copy()
    y_bad[3] = np.nan
    with pytest.raises(ValueError, match="first 3"):
        fit_least_squares(expo, t, y_bad, EXPO_SPEC, np.arange(50))
    with pytest.raises(ValueError, match=r"tol = 0.0; allowed: \["):
        fit_least_squares(expo, t, y, EXPO_SPEC, np.arange(50), tol=0.0)
    with pytest.raises(ValueError, match="max_iter = 0; allowed"):
        fit_least_squares(expo, t, y, EXPO_SPEC, np.arange(50), max_iter=0)


# ----------------------------------------------------------------------------- diagnose.py
FS = 500.0


def _record(T=20.0, seed=0):
    t = np.arange(0.0, T, 1 / FS)
    x = 0.02 * np.sin(2 * np.pi * 1.3 * t) + 0.006 * np.sin(2 * np.pi * 4.1 * t + 0.5)
    v = np.gradient(x, t)
    a = np.gradient(v, t)
    temp = 40.0 + 10.0 * np.sin(2 * np.pi * 0.07 * t) + np.random.default_rng(seed).normal(
        size=t.size)
    return t, {"velocity": v, "displacement": x, "acceleration": a, "temperature": temp,
               "time": t}


def test_welch_and_coherence_match_scipy():
    t, sig = _record()
    rng = np.random.default_rng(1)
    u, r = rng.normal(size=t.size), rng.normal(size=t.size)
    r = r + 0.5 * u
    d = diagnose(r, t, {}, input_signal=u, nperseg=256)
    f, p = scipy.signal.welch(r, fs=FS, nperseg=256)
    np.testing.assert_allclose(d.freqs, f)
    np.testing.assert_allclose(d.psd, p, rtol=1e-10)
    _, c = scipy.signal.coherence(u, r, fs=FS, nperseg=256)
    np.testing.assert_allclose(d.coherence, c, rtol=1e-8, atol=1e-12)


def test_friction_like_residual_is_odd_in_velocity():
    t, sig = _record()
    r = 0.3 * np.sign(sig["velocity"]) + 0.05 * np.random.default_rng(2).normal(size=t.size)
    d = diagnose(r, t, sig)
    sv = d.signals["velocity"]
    assert sv.r2 > 0.8 and sv.oddness > 0.9 and "step-like" in sv.shape
    assert d.structure_score > 0.8
    assert "velocity" in d.summary() and "odd in velocity" in d.summary()
    json_ok(d.to_dict())


def test_white_noise_scores_low():
    t, sig = _record()
    rng = np.random.default_rng(3)
    r = rng.normal(size=t.size)
    d = diagnose(r, t, sig, input_signal=sig["displacement"] + 0.01 * rng.normal(size=t.size))
    assert max(s.r2 for s in d.signals.values()) < 0.01
    assert d.structure_score < 0.02 and d.coherent_bands == []
    assert d.ljung_box_p > 0.01 and abs(d.rho1) < 0.05
    assert abs(d.loop_area_rel) < 0.1
    assert d.summary().startswith("no structure found")
    json_ok(d.to_dict())


def test_pure_delay_recovered():
    t = np.arange(0.0, 10.0, 1 / 750.0)  # 5 ms = 3.75 samples
    sig = lambda tt: sum(np.sin(2 * np.pi * f * tt + p) / f for f, p in
                         ((0.9, 0.1), (2.3, 1.0), (5.1, 2.0), (11.7, 0.3), (19.0, 1.1)))
    model, measured = sig(t), sig(t - 0.005)
    d = diagnose(measured - model, t, {}, measured=measured, model=model)
    assert d.lag_s == pytest.approx(0.005, abs=2e-4) and d.lag_corr > 0.95
    assert "lags the model by 5" in d.summary()
    d2 = diagnose(model - measured, t, {}, measured=model, model=measured)  # the other way
    assert d2.lag_s == pytest.approx(-0.005, abs=2e-4)


def test_temperature_trend_found():
    t, sig = _record()
    r = 0.02 * (sig["temperature"] - 40.0) + 0.02 * np.random.default_rng(4).normal(size=t.size)
    d = diagnose(r, t, sig)
    st = d.signals["temperature"]
    assert st.r2 > 0.9 and "monotone increasing in temperature" in st.shape
    assert d.signals["velocity"].r2 < 0.05
    assert "temperature" in d.summary()


def test_coherence_one_at_a_sine_component():
    t, sig = _record()
    rng = np.random.default_rng(5)
    u = np.sin(2 * np.pi * 7.0 * t) + rng.normal(size=t.size)
    r = 0.5 * np.sin(2 * np.pi * 7.0 * t + 0.3) + 0.3 * rng.normal(size=t.size)
    d = diagnose(r, t, {}, input_signal=u)
    i7 = int(np.argmin(np.abs(d.freqs - 7.0)))
    assert d.coherence[i7] > 0.95
    assert any(lo <= 7.0 <= hi for lo, hi, _ in d.coherent_bands)
    assert np.median(d.coherence) < 0.05
    assert d.excitation_hz == pytest.approx(7.0, abs=d.freqs[1]) and 1 in d.harmonics


def test_loop_area_of_viscous_residual():
    """r = c v on x = X sin(w t): closed integral r dx = c pi X^2 w per cycle, rel area 1."""
    t = np.arange(0.0, 10.0, 1 / FS)
    X, w, c = 0.02, 2 * np.pi * 1.5, 300.0
    x = X * np.sin(w * t)
    v = X * w * np.cos(w * t)
    d = diagnose(c * v, t, {"displacement": x, "velocity": v})
    assert d.loop_area == pytest.approx(c * np.pi * X**2 * w, rel=2e-3)
    assert d.loop_area_rel == pytest.approx(1.0, rel=0.01) and d.n_cycles == 14
    assert "proportional" in d.signals["velocity"].shape


def _two_effect_data():
    t = np.linspace(0.0, 4.0, 800)
    y = 1.5 * np.exp(-1.2 * t) + 0.2 * np.sin(2 * np.pi * 1.1 * t)
    y = y + 0.02 * np.random.default_rng(6).normal(size=t.size)
    return t, y


def test_rank_candidates_real_vs_marginal():
    t, y = _two_effect_data()
    tj = jnp.asarray(t)
    blocks = np.arange(t.size).reshape(8, 100)
    train, hold = list(blocks[[0, 1, 3, 4, 6, 7]]), np.r_[blocks[2], blocks[5]]
    base_m = lambda th, tt: th["a"] * jnp.exp(-th["b"] * tt)
    base_s = {"a": ParamSpec(1.0), "b": ParamSpec(1.0)}
    sine_m = lambda th, tt: base_m(th, tt) + th["s"] * jnp.sin(2 * jnp.pi * 1.1 * tt)
    sine_s = base_s | {"s": ParamSpec(0.0, "none", scale=0.5, effect="sine")}
    junk_m = lambda th, tt: base_m(th, tt) + th["j"] * jnp.cos(2 * jnp.pi * 37.0 * tt)
    junk_s = base_s | {"j": ParamSpec(0.0, "none", scale=0.5, effect="junk")}
    fit = lambda m, s: fit_least_squares(m, tj, y, s, train, holdout_idx=hold, n_starts=2)
    base, real, junk = fit(base_m, base_s), fit(sine_m, sine_s), fit(junk_m, junk_s)
    # a made-up candidate: white train residual, half the RSS, but 0.5 % on the hold-out
    marginal = dataclasses.replace(base, k=base.k + 1, rss_train=0.5 * base.rss_train,
                                   rho1=0.0, n_eff=float(base.n_train),
                                   nrmse_holdout=0.995 * base.nrmse_holdout)
    ranking = rank_candidates(base, {"junk": junk, "marginal": marginal, "sine": real})
    assert [s.name for s in ranking][0] == "sine"
    by = {s.name: s for s in ranking}
    assert by["sine"].qualifies and by["sine"].delta_bic < -10
    assert by["sine"].rel_improvement > 0.5
    assert not by["marginal"].qualifies and by["marginal"].delta_bic < -10  # BIC alone: no
    assert by["marginal"].rel_improvement == pytest.approx(0.005)
    assert not by["junk"].qualifies
    json_ok([s.to_dict() for s in ranking])

    # the base residual shows the unexplained periodic structure
    e = np.asarray(base_m(base.theta, tj)) - y
    diag = diagnose(e, t, {"time": t}, input_signal=np.sin(2 * np.pi * 1.1 * t))
    text = explain_remaining(diag, rank_candidates(base, {"junk": junk, "marginal": marginal}))
    assert text.startswith("no candidate explains the residual") and "remaining structure" in text
    assert "sine" in explain_remaining(diag, ranking)
