"""breakaway_friction of the half-car drop rig (trackjax.identify.drop): the law against
hand values, its gradient against finite differences, the neutral values, the stability
of the stick mode at dt_sim = 2 ms, and the loop finding a declared-absent breakaway
force in a synthetic LH-lift drop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.identify import drop as D
from trackjax.stepsize import linear_eigenvalues, max_stable_dt

# simulate() warns that the stick mode is coarse at 2 ms (|lambda| dt 1.2-1.9 > 0.6); its
# stability and the 2 ms error are what test_stick_mode_is_stable_and_converged_at_dt_2ms
# asserts
pytestmark = pytest.mark.filterwarnings("ignore::trackjax.stepsize.StepSizeWarning")

T_REL = 0.10  # release time of the synthetic drops [s]
TRUE = {"c_LH": 150.0, "c_RH": 220.0, "t_release": T_REL, "off_sprung_LH": 0.010,
        "off_sprung_RH": 0.009, "off_unsprung_LH": 1.1e-3, "off_unsprung_RH": 1.05e-3,
        "k_s_scale": 0.95, "k_t_scale": 1.3, "gain_unsprung": 0.6}
BREAK = {"f_break_LH": 250.0, "f_break_RH": 30.0, "v_break": 0.03}
PRE = np.array([0.040, 0.003, 2.9e-3, 0.8e-3])  # LH lifted, as the lhs files [m]
NOISE = np.array([1e-4, 1e-4, 1e-5, 1e-5])  # white noise per channel [m], as in the files


def _j(theta):
    return {k: jnp.asarray(v, dtype=float) for k, v in theta.items()}


def _data(duration=1.0, fs=250.0, dt_sim=2e-3, meas=None):
    t = np.arange(T_REL - 0.02, T_REL + duration, 1.0 / fs)
    m = np.zeros((4, t.size)) if meas is None else meas
    return D.make_drop_data(t, m, PRE, T_REL, dt_sim=dt_sim)


def test_breakaway_law_hand_values_and_slope_bound():
    """F = -F_s exp(-(v/v_b)^2) tanh(v/w), w = sqrt(v0^2 + (F_s/C)^2), by hand; odd in v,
    |F| < F_s, slope at v = 0 equal to F_s/w and below C, gone beyond a few v_b."""
    fs, vb, c, v0 = 300.0, 0.02, 2e4, 1e-3
    w = np.sqrt(v0**2 + (fs / c) ** 2)  # 15.03 mm/s
    for v in (-0.05, -0.01, -1e-3, 0.0, 2e-3, 0.015, 0.1):
        hand = -fs * np.exp(-((v / vb) ** 2)) * np.tanh(v / w)
        assert float(D.breakaway_law(v, fs, vb, c, v0)) == pytest.approx(hand, abs=1e-12)
    v = jnp.linspace(-0.2, 0.2, 2001)
    f = np.asarray(D.breakaway_law(v, fs, vb, c, v0))
    np.testing.assert_allclose(f, -f[::-1], atol=1e-12)
    assert np.all(np.abs(f) < fs)
    slope = float(jax.grad(D.breakaway_law)(0.0, fs, vb, c, v0))
    assert slope == pytest.approx(-fs / w, rel=1e-12) and abs(slope) < c
    assert abs(float(D.breakaway_law(5 * vb, fs, vb, c, v0))) < 1e-8 * fs


def test_breakaway_gradients_match_finite_differences():
    """jax.grad of a weighted sum of the rig's outputs over a short LH-lift drop, with
    respect to the effect's parameters, against central differences (relative step
    1e-5); the law's derivative in v at and near 0 as well."""
    rig = D.HalfCarDropRig(effects=("breakaway_friction",))
    data = _data(duration=0.5)
    w = jnp.asarray(np.random.default_rng(3).standard_normal(4 * data.n))
    theta = TRUE | {"f_break_LH": 120.0, "f_break_RH": 40.0, "v_break": 0.03}

    def obj(th):
        return jnp.sum(w * rig.predict(th, data))

    g = jax.jit(jax.grad(obj))(_j(theta))
    f = jax.jit(obj)
    for k in ("f_break_LH", "f_break_RH", "v_break"):
        h = 1e-5 * theta[k]
        up, dn = dict(theta), dict(theta)
        up[k], dn[k] = theta[k] + h, theta[k] - h
        fd = (float(f(_j(up))) - float(f(_j(dn)))) / (2 * h)
        assert np.isfinite(float(g[k])) and float(g[k]) != 0.0, k
        assert float(g[k]) == pytest.approx(fd, rel=1e-4), k
    for v in (0.0, 1e-4, 0.01):
        dv = float(jax.grad(D.breakaway_law)(v, 120.0, 0.03))
        fd = (float(D.breakaway_law(v + 1e-7, 120.0, 0.03))
              - float(D.breakaway_law(v - 1e-7, 120.0, 0.03))) / 2e-7
        assert np.isfinite(dv) and dv == pytest.approx(fd, rel=1e-5)


def test_breakaway_neutral_values_reproduce_the_base_model():
    """DROP_NEUTRAL: the rig with breakaway_friction at its neutral values predicts the
    base model (F_s = 1e-9 N: the force is below 1e-9 N everywhere)."""
    data = _data(duration=0.6)
    base = np.asarray(D.HalfCarDropRig().predict(_j(TRUE), data))
    th = TRUE | D.DROP_NEUTRAL["breakaway_friction"] | {"v_break": 0.02}
    with_eff = np.asarray(D.HalfCarDropRig(effects=("breakaway_friction",)).predict(_j(th),
                                                                                     data))
    np.testing.assert_allclose(with_eff, base, atol=1e-12)


def test_stick_mode_is_stable_and_converged_at_dt_2ms():
    """The stiffest case the fit can reach (roll inertia at its 40 kg m^2 bound, F_s =
    1000 N, both sides): eigenvalues at rest (trackjax.stepsize) stable for RK4 at 2 ms;
    the fastest eigenvalue as M^-1 C by hand and as -C/mu (stick_mass); a rig with 4x
    the stick damping is refused at dt_sim = 2 ms (ValueError naming dt_sim); the 2 ms
    solution within 30 um of a 0.25 ms one (the channel noise is 100 um; at 1 ms it is
    within 2 um)."""
    rig = D.HalfCarDropRig(effects=("breakaway_friction",), fit_roll_inertia=True)
    th = TRUE | {"i_roll": 40.0, "f_break_LH": 1000.0, "f_break_RH": 1000.0, "v_break": 0.03}
    data = _data(duration=0.8)
    p = rig.physical(_j(th))
    p["y0"] = D.HalfCarState(*[jnp.zeros(())] * 8)
    lam = linear_eigenvalues(rig, p, jnp.zeros(3), states={"rest": p["y0"]})["rest"]
    assert max_stable_dt(lam) > data.dt_sim
    # by hand: the damping slopes c_j + F_s/w_j on the strut directions b_j, M^-1 C
    a, m = D.RIG["arm"], np.diag([D.RIG["m_body"], 40.0, D.RIG["m_unsprung"],
                                  D.RIG["m_unsprung"]])
    b = [np.array([1.0, a, -1.0, 0.0]), np.array([1.0, -a, 0.0, -1.0])]
    c = rig.stick_damping
    slope = 1000.0 / np.sqrt(rig.v_stick**2 + (1000.0 / c) ** 2)
    cm = sum((th[f"c_{s}"] + slope) * np.outer(v, v) for s, v in zip(("LH", "RH"), b, strict=True))
    fastest = np.max(np.linalg.eigvals(np.linalg.solve(m, cm)).real)
    assert np.min(lam.real) == pytest.approx(-fastest, rel=0.05)
    assert c / rig.stick_mass() == pytest.approx(fastest, rel=0.02)  # the module's mu
    assert fastest * data.dt_sim < 2.785  # RK4 real-axis limit
    stiff = D.HalfCarDropRig(effects=("breakaway_friction",), fit_roll_inertia=True,
                             stick_damping=4 * c)
    with pytest.raises(ValueError, match="data.dt_sim = 0.002 s with breakaway_friction"):
        stiff.check_data(data)
    rig.check_data(data)
    y2 = np.asarray(rig.predict(_j(th), data))
    y_fine = np.asarray(rig.predict(_j(th), _data(duration=0.8, dt_sim=2.5e-4)))
    assert np.max(np.abs(y2 - y_fine)) < 3e-5


def test_loop_adds_breakaway_friction_and_recovers_the_force():
    """A synthetic LH-lift drop (1 s) with a 250 N LH breakaway force (30 N RH, v_b 30
    mm/s) plus white noise: with candidates seal_friction and breakaway_friction the loop
    adds breakaway_friction first, recovers F_s,LH within 20 % and cuts the validation
    NRMSE by more than 20 %. (The candidate's start, F_s = 30 N from the parent optimum,
    matters: from 100 N, or from the truth with the parent's compensating dampers, the
    trust-region fit wanders to v_b ~ 1 m/s, a Coulomb-like law, within 150 evaluations.)"""
    rig = D.HalfCarDropRig(effects=("breakaway_friction",))
    clean = _data()
    y = np.asarray(rig.predict(_j(TRUE | BREAK), clean)).reshape(4, -1)
    noise = NOISE[:, None] * np.random.default_rng(5).standard_normal(y.shape)
    t = np.asarray(clean.t)
    data = D.make_drop_data(t, y + noise, PRE, T_REL + 4e-3)  # release estimate 4 ms off
    res = D.close_drop_loop(data, candidates=("seal_friction", "breakaway_friction"),
                            n_starts=1, fresh_start=False, max_effects=1, backward=False,
                            max_iter=60)
    assert res.report["effects_added"] == ["breakaway_friction"]
    assert res.fit.theta["f_break_LH"] == pytest.approx(BREAK["f_break_LH"], rel=0.2)
    before = res.report["nrmse_before"]["validation"]["combined"]
    after = res.report["nrmse_after"]["validation"]["combined"]
    assert after < 0.8 * before
