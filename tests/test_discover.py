"""Open-ended discovery (identify/discover.py): STLSQ against hand-made sparse problems and
numpy least squares, recovery of an out-of-library force shape, nothing found on white
noise, gradients against finite differences, serialisation and the SI expression."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.identify.discover import (
    FEATURE_NAMES,
    FEATURE_POWERS,
    LIBRARY_ALIASES,
    MIN_GAIN,
    NOVEL_FEATURES,
    THRESHOLDS,
    V_WIDTH_REL,
    DiscoveredTerm,
    describe_shape,
    discover,
    stlsq,
)
from trackjax.identify.effects import EFFECTS, default_excitation
from trackjax.identify.fit import nrmse


def _record(seed=3, fs=500.0, duration=4.0):
    """Multisine stroke (+-30 mm, 0.5-10 Hz), its velocity, blocked train/val segments
    (10 segments: segments 1 and 6 validation, 3 and 8 left out as a hold-out)."""
    t, x = default_excitation("multisine", seed=seed, duration=duration, fs=fs,
                              amplitude=0.03, f_lo=0.5, f_hi=10.0, ramp=0.5)
    v = np.gradient(x, t)
    segs = np.array_split(np.arange(t.size), 10)
    val = np.concatenate([s for i, s in enumerate(segs) if i % 5 == 1])
    hold = np.concatenate([s for i, s in enumerate(segs) if i % 5 == 3])
    tr = np.concatenate([s for i, s in enumerate(segs) if i % 5 not in (1, 3)])
    return t, x, v, tr, val, hold


# ----------------------------------------------------------------------------- STLSQ
def _sparse_problem(seed=0, n=400):
    rng = np.random.default_rng(seed)
    scales = np.geomspace(1e-3, 1e3, 10)  # column scales over 6 decades: normalisation
    Phi = rng.normal(size=(n, 10)) * scales
    c = np.zeros(10)
    c[[1, 4, 8]] = np.array([2.0, -0.5, 1.5]) / scales[[1, 4, 8]]
    return Phi, c, rng


def test_stlsq_recovers_sparse_combination_exactly_without_noise():
    Phi, c_true, _ = _sparse_problem()
    c = stlsq(Phi, Phi @ c_true, threshold=0.05)
    zero = c_true == 0.0
    assert np.all(c[zero] == 0.0)  # exact zeros
    np.testing.assert_allclose(c[~zero], c_true[~zero], rtol=1e-10)


def test_stlsq_with_noise_is_least_squares_on_the_true_support():
    Phi, c_true, rng = _sparse_problem(seed=1)
    r0 = Phi @ c_true
    r = r0 + 0.02 * np.std(r0) * rng.normal(size=r0.size)
    c = stlsq(Phi, r, threshold=0.1)
    support = np.flatnonzero(c_true)
    np.testing.assert_array_equal(np.flatnonzero(c), support)
    # the final step is the unbiased least-squares fit on the support (hand check)
    ref = np.linalg.lstsq(Phi[:, support], r, rcond=None)[0]
    np.testing.assert_allclose(c[support], ref, rtol=1e-9)
    np.testing.assert_allclose(c[support], c_true[support], rtol=0.02)


def test_stlsq_threshold_is_on_the_rms_contribution():
    """Orthogonal columns of RMS 70.7 and 0.00707: contributions 1.0 and 0.1 [r units]."""
    t = np.linspace(0.0, 1.0, 1000, endpoint=False)
    Phi = np.stack([100.0 * np.sin(2 * np.pi * t), 0.01 * np.cos(2 * np.pi * 3 * t)], 1)
    rms = np.sqrt(np.mean(Phi**2, 0))
    r = Phi @ (np.array([1.0, 0.1]) / rms)  # contributions of RMS 1.0 and 0.1
    assert np.count_nonzero(stlsq(Phi, r, threshold=0.09)) == 2
    kept = stlsq(Phi, r, threshold=0.11)
    assert kept[1] == 0.0 and kept[0] == pytest.approx(1.0 / rms[0], rel=1e-12)
    assert np.all(stlsq(Phi, r, threshold=1.5) == 0.0)


def test_stlsq_rejects_bad_input():
    Phi = np.ones((5, 2))
    with pytest.raises(ValueError, match="threshold"):
        stlsq(Phi, np.ones(5), threshold=-1.0)
    with pytest.raises(ValueError, match="Phi"):
        stlsq(Phi, np.ones(4), threshold=0.1)
    with pytest.raises(ValueError, match="finite"):
        stlsq(Phi, np.array([1.0, np.nan, 0, 0, 0]), threshold=0.1)
    with pytest.raises(ValueError, match="max_iter"):
        stlsq(Phi, np.ones(5), threshold=0.1, max_iter=0)


# ----------------------------------------------------------------------------- discover
def test_discover_recovers_an_out_of_library_shape():
    """F = 50 x |v| (a stroke-dependent friction-like force no library effect has), 20 %
    noise: the single feature x_absv (smooth |v| = v tanh(v/v_w)), coefficient ~ 50."""
    t, x, v, tr, val, hold = _record()
    rng = np.random.default_rng(7)
    F = 50.0 * x * np.abs(v)
    r = F + 0.2 * np.std(F) * rng.normal(size=t.size)
    r[hold] = np.nan  # never read
    d = discover(r, x, v, tr, val)
    assert d.term is not None and d.term.features == ("x_absv",)
    assert "sgnv" not in d.term.features
    k = d.term.si_coefficients(d.coefs)[0]
    assert k == pytest.approx(50.0, rel=0.05)
    assert d.name == "discovered:x_absv" and d.name not in EFFECTS
    # the NRMSE normalisation of fit.nrmse (against the residual itself here)
    assert d.nrmse_val_before == pytest.approx(nrmse(r[val], r[val]), rel=1e-12)
    assert d.nrmse_val_after < 0.5 * d.nrmse_val_before and d.gain > 0.5
    # after = RMS of what is left on the validation samples (recomputed here)
    pred = d.intercept + np.asarray(d.term.evaluate(d.coefs, x[val], v[val]))
    assert d.nrmse_val_after == pytest.approx(nrmse(r[val] - pred, r[val]), rel=1e-9)
    assert len(d.path) == len(THRESHOLDS)
    shape = d.shape
    assert shape["parity_v"] == "even" and shape["resembles"] is None
    assert shape["depends_on"] == "x and v" and shape["novel_share"] > 0.9
    json.dumps(d.to_dict())  # plain types, no NaN


def test_discover_exact_law_and_measured_normalisation():
    """F = 50 x v tanh(v/v_w) is in the library: 5 % noise, coefficient within 1 %;
    with ``measured`` the NRMSE is fit.nrmse(residual, measured, val)."""
    t, x, v, tr, val, _ = _record(seed=5)
    v_w = V_WIDTH_REL * np.max(np.abs(v[tr]))
    F = 50.0 * x * v * np.tanh(v / v_w)
    rng = np.random.default_rng(2)
    r = F + 0.05 * np.std(F) * rng.normal(size=t.size)
    measured = 1e3 * np.sin(2 * np.pi * 1.3 * t) + r
    d = discover(r, x, v, tr, val, measured=measured)
    assert d.term.features == ("x_absv",)
    assert d.term.si_coefficients(d.coefs)[0] == pytest.approx(50.0, rel=0.01)
    assert d.nrmse_val_before == pytest.approx(nrmse(r, measured, val), rel=1e-12)


def test_discover_returns_none_on_white_noise():
    t, x, v, tr, val, _ = _record(seed=11)
    r = 3.0 * np.random.default_rng(4).normal(size=t.size)
    d = discover(r, x, v, tr, val)
    assert d.term is None and d.name is None and d.expression is None
    assert d.coefs.size == 0 and d.gain <= MIN_GAIN
    assert d.nrmse_val_after == d.nrmse_val_before
    assert len(d.path) == len(THRESHOLDS)
    json.dumps(d.to_dict())


def test_discover_names_a_friction_shape_by_resemblance_only():
    t, x, v, tr, val, _ = _record(seed=8)
    v_w = V_WIDTH_REL * np.max(np.abs(v[tr]))
    r = 30.0 * np.tanh(v / v_w) + 3.0 * np.random.default_rng(1).normal(size=t.size)
    d = discover(r, x, v, tr, val)
    assert d.term.features == ("sgnv",)
    assert d.name == "discovered:sgnv" and d.name not in EFFECTS
    assert LIBRARY_ALIASES["sgnv"] == "seal_friction" == d.shape["resembles"]
    assert d.shape["parity_v"] == "odd" and d.shape["depends_on"] == "v"
    assert d.shape["mean_power_W"] > 0  # dissipative, like a damper
    assert d.term.si_coefficients(d.coefs)[0] == pytest.approx(30.0, rel=0.02)


def test_discover_fits_on_train_only():
    """For a fixed threshold the coefficients do not depend on the validation samples."""
    t, x, v, tr, val, _ = _record(seed=3)
    r = 50.0 * x * np.abs(v) + 0.1 * np.random.default_rng(0).normal(size=t.size)
    r2 = r.copy()
    r2[val] += 5.0 * np.random.default_rng(9).normal(size=val.size)
    d1 = discover(r, x, v, tr, val, thresholds=[0.1], min_gain=0.0)
    d2 = discover(r2, x, v, tr, val, thresholds=[0.1], min_gain=0.0)
    assert d1.term == d2.term
    np.testing.assert_array_equal(d1.coefs, d2.coefs)
    assert d2.nrmse_val_after > d1.nrmse_val_after


def test_discover_rejects_bad_input():
    t, x, v, tr, val, _ = _record()
    r = x * np.abs(v)
    with pytest.raises(ValueError, match="overlap"):
        discover(r, x, v, tr, np.concatenate([val, tr[:3]]))
    with pytest.raises(ValueError, match="shape"):
        discover(r, x[:-1], v, tr, val)
    bad = r.copy()
    bad[tr[0]] = np.nan
    with pytest.raises(ValueError, match="finite"):
        discover(bad, x, v, tr, val)
    with pytest.raises(ValueError, match="max_terms"):
        discover(r, x, v, tr, val, max_terms=0)
    with pytest.raises(ValueError, match="features"):
        discover(r, x, v, tr, val, features=("x", "accel"))
    with pytest.raises(ValueError, match="stroke must move"):
        discover(r, np.zeros_like(x), v, tr, val)


# ----------------------------------------------------------------------------- the term
TERM = DiscoveredTerm(("x", "sgnv", "x_absv", "v3", "x2_sgnv", "v2"), x_ref=0.03,
                      v_ref=0.3, scale=40.0, x0=0.004)
COEFS = (0.7, -0.3, 1.2, 0.05, 0.4, -0.2)


def test_evaluate_gradient_matches_finite_differences():
    x = jnp.array([-0.02, 0.0, 0.013, 0.025])
    v = jnp.array([0.1, 0.0, -0.004, -0.25])  # v = 0 and |v| < v_w included
    c = jnp.asarray(COEFS)
    f = jax.jit(lambda cc, xx, vv: jnp.sum(TERM.evaluate(cc, xx, vv)))
    gc, gx, gv = jax.jit(jax.grad(f, argnums=(0, 1, 2)))(c, x, v)
    for g in (gc, gx, gv):
        assert np.all(np.isfinite(np.asarray(g)))
    for arg, g in ((0, gc), (1, gx), (2, gv)):
        base = (c, x, v)
        h = 1e-6 if arg else 1e-5
        for i in range(base[arg].shape[0]):
            e = jnp.zeros_like(base[arg]).at[i].set(h)
            up = list(base)
            dn = list(base)
            up[arg], dn[arg] = base[arg] + e, base[arg] - e
            fd = (f(*up) - f(*dn)) / (2 * h)
            assert float(g[i]) == pytest.approx(float(fd), rel=1e-6, abs=1e-6)
    # a simulator's force(s, v): scalars, under jit
    one = jax.jit(lambda s, vv: TERM.evaluate(COEFS, s, vv))(0.01, -0.1)
    assert float(one) == pytest.approx(float(TERM.evaluate(COEFS, jnp.array([0.01]),
                                                           jnp.array([-0.1]))[0]), rel=1e-14)


def test_evaluate_hand_calculation():
    """Each feature xn^p vn^q tanh(vn/w)^m times scale, by hand."""
    x, v = 0.019, -0.07
    xn, vn = (x - TERM.x0) / TERM.x_ref, v / TERM.v_ref
    s = math.tanh(vn / V_WIDTH_REL)
    want = TERM.scale * sum(c * xn**p * vn**q * s**m for c, (p, q, m) in
                            zip(COEFS, (FEATURE_POWERS[f] for f in TERM.features), strict=True))
    assert float(TERM.evaluate(COEFS, x, v)) == pytest.approx(want, rel=1e-13)
    assert TERM.v_width == pytest.approx(V_WIDTH_REL * 0.3)
    with pytest.raises(ValueError, match="coefs"):
        TERM.evaluate(COEFS[:2], x, v)


def test_param_names_and_scales():
    assert TERM.param_names() == tuple(f"disc_{f}" for f in TERM.features)
    assert TERM.scales() == (1.0,) * len(TERM.features)
    assert len(FEATURE_NAMES) >= 12 and set(LIBRARY_ALIASES) <= set(FEATURE_NAMES)
    assert set(NOVEL_FEATURES) == set(FEATURE_NAMES) - set(LIBRARY_ALIASES)


def test_to_dict_from_dict_round_trip():
    d = json.loads(json.dumps(TERM.to_dict()))
    back = DiscoveredTerm.from_dict(d)
    assert back == TERM
    x, v = np.linspace(-0.03, 0.03, 7), np.linspace(0.3, -0.3, 7)
    np.testing.assert_array_equal(np.asarray(back.evaluate(COEFS, x, v)),
                                  np.asarray(TERM.evaluate(COEFS, x, v)))
    with pytest.raises(ValueError, match="features"):
        DiscoveredTerm.from_dict({**d, "features": ["x", "jerk"]})
    with pytest.raises(ValueError, match="keys"):
        DiscoveredTerm.from_dict({k: d[k] for k in ("features", "x_ref", "v_ref")})
    with pytest.raises(ValueError, match="x_ref"):
        DiscoveredTerm.from_dict({**d, "x_ref": 0.0})
    with pytest.raises(ValueError, match="features"):
        DiscoveredTerm(("x", "x"), 0.03, 0.3, 1.0)


@pytest.mark.parametrize("x0", [0.004, 0.0, -0.007])
def test_expression_evaluates_to_evaluate(x0):
    term = DiscoveredTerm(TERM.features, TERM.x_ref, TERM.v_ref, TERM.scale, x0)
    coefs = (0.7, -0.3, 1.2, 0.0, 0.4, -0.2)  # a zero coefficient is left out
    rng = np.random.default_rng(0)
    x, v = rng.uniform(-0.03, 0.03, 200), rng.uniform(-0.3, 0.3, 200)
    want = np.asarray(term.evaluate(coefs, x, v))
    ns = {"x": x, "v": v, "tanh": np.tanh, "__builtins__": {}}
    exact = term.expression(coefs, digits=15)
    assert "v**3" not in exact
    np.testing.assert_allclose(eval(exact, ns), want, rtol=1e-12, atol=1e-12 * term.scale)
    short = term.expression(coefs)
    assert len(short) < len(exact)
    np.testing.assert_allclose(eval(short, ns), want, atol=2e-3 * np.max(np.abs(want)))
    assert term.expression((0.0,) * 6) == "0"


def test_describe_shape_hand_calculation():
    rng = np.random.default_rng(3)
    x, v = rng.uniform(-0.03, 0.03, 500), rng.uniform(-0.3, 0.3, 500)
    stiff = DiscoveredTerm(("x",), 0.03, 0.3, 10.0)
    s = describe_shape(stiff, [2.0], x, v)
    F = 10.0 * 2.0 * x / 0.03
    assert s["rms_N"] == pytest.approx(np.sqrt(np.mean(F**2)), rel=1e-12)
    assert s["max_N"] == pytest.approx(F.max()) and s["min_N"] == pytest.approx(F.min())
    assert s["sensitivity_v_N"] == 0.0 and s["depends_on"] == "x"
    assert s["sensitivity_x_N"] == pytest.approx(20.0 / 0.03 * np.std(x), rel=1e-12)
    assert s["parity_v"] == "even" and s["resembles"] == "base:gas_spring"
    damp = DiscoveredTerm(("v", "x_sgnv"), 0.03, 0.3, 10.0)
    s = describe_shape(damp, [1.0, 0.1], x, v)
    F = np.asarray(damp.evaluate([1.0, 0.1], x, v))
    assert s["mean_power_W"] == pytest.approx(np.mean(F * v), rel=1e-12) and s[
        "mean_power_W"] > 0
    assert s["parity_v"] == "odd" and s["resembles"] == "base:valve"
    total = sum(s["alias_shares"].values()) + s["novel_share"]
    assert total == pytest.approx(1.0, abs=1e-12)
    zero = describe_shape(damp, [0.0, 0.0], x, v)
    assert zero["parity_v"] == "none" and zero["depends_on"] == "none"
    assert zero["rms_N"] == 0.0 and zero["resembles"] is None
