"""Hysteretic friction laws (hydraulics/friction.py: LuGre, Dahl), the effects that use
them and the mount compliance (identify/effects.py, rig.py), the export interface of the
strut rigs (quasi_static_force, to_config / rig_from_config), discovered terms, the
reparametrised digressive valve and the fitted rod area."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trackjax.hydraulics import friction
from trackjax.hydraulics.gas import P_ATM
from trackjax.hydraulics.smooth import softplus
from trackjax.identify import effects as fx
from trackjax.identify.rig import (
    DYNAMIC_EFFECTS,
    GasDamperRig,
    HanUnitRig,
    QuarterCarRig,
    RigData,
    rig_from_config,
)

EPS = 1e-4  # smoothing width of |v| in the friction-law tests [m/s]
WIDTH = GasDamperRig().friction_width  # the rigs' width (seal_friction and the bristles)
LUGRE = jax.jit(friction.lugre_friction)  # one compile per record length
DAHL = jax.jit(friction.dahl_friction)


def _jnp(theta):
    return {k: jnp.asarray(v) for k, v in theta.items()}


_JITS = {}


def _predict(model, theta, data):
    if model not in _JITS:
        _JITS[model] = jax.jit(model.predict)
    return np.asarray(_JITS[model](_jnp(theta), data))


def _sine(freq, amp, duration, fs, offset=0.0, phase=0.0):
    t = np.arange(int(round(duration * fs)) + 1) / fs
    w = 2 * np.pi * freq
    ph = w * t + phase
    return RigData.exact(t, offset + amp * np.sin(ph), amp * w * np.cos(ph),
                         -amp * w * w * np.sin(ph))


def _vabs(v, eps):
    """|v|_eps = v coth(v/eps) (numpy; friction.py)."""
    v = np.asarray(v, float)
    r = v / eps
    small = np.abs(r) < 1e-4
    return np.where(small, eps * (1 + r * r / 3), eps * np.where(small, 1.0, r)
                    / np.tanh(np.where(small, 1.0, r)))


def _multisine(n, fs, offset, amp):
    t = np.arange(n) / fs
    f, ph = np.array([1.3, 3.7, 8.9]), np.array([0.2, 1.1, 2.5])
    w = 2 * np.pi * f
    s = amp / 3
    x = offset + s * np.sum(np.sin(np.outer(t, w) + ph) / (w / w[0]), 1)
    v = s * np.sum(np.cos(np.outer(t, w) + ph) * w[0], 1)
    a = -s * np.sum(np.sin(np.outer(t, w) + ph) * w * w[0], 1)
    return RigData.exact(t, x, v, a, temperature_K=300.0 + 20.0 * t)


@dataclasses.dataclass(frozen=True)
class StandInTerm:
    """Tiny stand-in of identify/discover.py's DiscoveredTerm (the interface only):
    F = sum_j c_j phi_j, phi = (x/x_ref) |v|/v_ref, v/v_ref, coefficients in N."""

    features: tuple = ("x_absv", "v")
    x_ref: float = 0.02
    v_ref: float = 0.2

    def param_names(self):
        return tuple(f"disc_{f}" for f in self.features)

    def scales(self):
        return (50.0,) * len(self.features)

    def evaluate(self, coefs, x, v):
        phi = {"x_absv": (x / self.x_ref) * jnp.sqrt(v * v + 1e-6) / self.v_ref,
               "v": v / self.v_ref}
        total = 0.0
        for c, f in zip(coefs, self.features, strict=True):
            total = total + c * phi[f]
        return total

    def to_dict(self):
        return {"features": list(self.features), "x_ref": self.x_ref, "v_ref": self.v_ref}

    @classmethod
    def from_dict(cls, d):
        return cls(tuple(d["features"]), d["x_ref"], d["v_ref"])


# ---------------------------------------------------------------- LuGre / Dahl laws
def test_lugre_steady_state_is_the_stribeck_curve_and_exact_for_constant_v():
    s0, fc, fs, vs = 1e6, 20.0, 30.0, 0.01
    for v in (-0.3, -0.01, 0.004, 0.05):
        vv = jnp.full(200, v)
        f = np.asarray(LUGRE(vv, 1e-3, s0, 0.0, fc, fs, vs, EPS))
        g = fc + (fs - fc) * math.exp(-((v / vs) ** 2))
        assert f[-1] == pytest.approx(math.copysign(g, v), rel=1e-12)  # |v| >> eps
        # the sign of the rig: the negative of stribeck_friction's force on the rod, with
        # the same smooth sign tanh(v/eps) (|v|_eps = v coth(v/eps))
        ref = -float(friction.stribeck_friction(v, fc, fs, vs, 0.0, EPS))
        assert f[-1] == pytest.approx(ref, rel=1e-12)
        v_small = 0.7 * EPS  # inside the smoothing width: g tanh(v/eps)
        f = np.asarray(LUGRE(jnp.full(200, v_small), 0.05, s0, 0.0, fc, fs, vs, EPS))
        g = fc + (fs - fc) * math.exp(-((v_small / vs) ** 2))
        assert f[-1] == pytest.approx(g * math.tanh(0.7), rel=1e-12)
    # exact for constant v at any step (z = z_ss + (z0 - z_ss) e^{-a t}) and stable for a
    # stiff bristle: a h = 1e12 * 0.05/20 * 0.01 = 2.5e7
    v, h = 0.05, 1e-2
    for s in (1e2, 1e4, 1e12):
        a = s * float(_vabs(v, EPS)) / fc
        z = np.asarray(LUGRE(jnp.full(6, v), h, s, 0.0, fc, fc, 1.0, EPS, z0=-1e-3)) / s
        t = h * np.arange(6)
        zss = v / a
        np.testing.assert_allclose(z, zss + (-1e-3 - zss) * np.exp(-a * t), rtol=1e-12,
                                   atol=1e-15)


def test_lugre_presliding_stiffness_and_dahl_reversal():
    s0, fc = 1e5, 20.0  # presliding stroke fc/s0 = 0.2 mm
    fs = 20000.0
    t = np.arange(201) / fs
    v = np.full(t.size, 1e-3)  # 10 us: x << fc/s0
    f = np.asarray(LUGRE(jnp.asarray(v), 1 / fs, s0, 0.0, fc, 30.0, 0.01, EPS))
    x = v * t
    assert f[1] / x[1] == pytest.approx(s0, rel=1e-3)  # dF/dx = sigma0 at the start
    assert f[-1] / x[-1] == pytest.approx(s0, rel=0.03)
    # Dahl, exponent 1, monotone motion from F0 (eps -> 0): F = Fc - (Fc - F0) e^{-s x/Fc};
    # after a reversal from steady sliding (F0 = -Fc) the slope is 2 sigma0
    eps = 1e-9
    vd = jnp.full(401, 0.02)
    fd = np.asarray(DAHL(vd, 1 / fs, s0, fc, eps, z0=-fc / s0))
    xd = 0.02 * np.arange(401) / fs
    np.testing.assert_allclose(fd, fc - 2 * fc * np.exp(-s0 * xd / fc), rtol=1e-9, atol=1e-9)
    secant = 2 * fc * -math.expm1(-s0 * xd[1] / fc) / xd[1]  # -> 2 s0 as x -> 0
    assert (fd[1] - fd[0]) / xd[1] == pytest.approx(secant, rel=1e-9)
    assert secant == pytest.approx(2 * s0, rel=3e-3)
    lug = LUGRE(vd, 1 / fs, s0, 0.0, fc, fc, 0.123, eps, z0=-fc / s0)
    np.testing.assert_allclose(np.asarray(lug), fd, rtol=1e-14, atol=1e-12)


def test_lugre_matches_solve_ivp_on_a_sinusoid():
    s0, s1, fc, fs_, vs = 1e5, 300.0, 20.0, 30.0, 0.01
    w, amp = 2 * np.pi * 2.0, 0.004  # +-4 mm, 50 mm/s: presliding and sliding

    def g(v):
        return fc + (fs_ - fc) * np.exp(-((v / vs) ** 2))

    def rhs(t, z):
        v = amp * w * np.cos(w * t)
        return [v - s0 * _vabs(v, EPS) * z[0] / g(v)]

    errs = []
    for fs in (1000.0, 4000.0):
        t = np.arange(int(fs) + 1) / fs
        v = amp * w * np.cos(w * t)
        f = np.asarray(LUGRE(jnp.asarray(v), 1 / fs, s0, s1, fc, fs_, vs, EPS))
        sol = solve_ivp(rhs, (0.0, t[-1]), [0.0], method="Radau", t_eval=t, rtol=1e-10,
                        atol=1e-14)
        z = sol.y[0]
        ref = s0 * z + s1 * (v - s0 * _vabs(v, EPS) * z / g(v))
        errs.append(np.max(np.abs(f - ref)) / np.max(np.abs(ref)))
    assert errs[1] < 2e-5 and errs[0] > 4 * errs[1]  # converges (order > 1)


def test_lugre_gradients_match_central_differences():
    fs = 1000.0
    t = np.arange(300) / fs
    v = jnp.asarray(0.03 * np.cos(2 * np.pi * 3.0 * t))  # crosses zero: both branches
    wts = jnp.asarray(np.sin(7.0 * t))
    p0 = np.array([1e5, 200.0, 20.0, 30.0, 0.01])

    @jax.jit
    def loss(p):
        return jnp.sum(wts * friction.lugre_friction(v, 1 / fs, p[0], p[1], p[2], p[3], p[4],
                                                     EPS))

    grad = np.asarray(jax.jit(jax.grad(loss))(jnp.asarray(p0)))
    for i in range(p0.size):
        h = 1e-5 * p0[i]
        e = np.zeros(p0.size)
        e[i] = h
        cd = (float(loss(jnp.asarray(p0 + e))) - float(loss(jnp.asarray(p0 - e)))) / (2 * h)
        assert np.isfinite(grad[i]) and grad[i] == pytest.approx(cd, rel=1e-5, abs=1e-9), i
    # the step at and around the series threshold of phi(a h), and a -> 0: z0 + v h
    for ah in (0.0, 1e-3 * (1 - 1e-9), 1e-3, 1e-3 * (1 + 1e-9), 0.3):
        g = 10.0
        s = ah * g / (float(_vabs(0.01, EPS)) * 1e-3) if ah else 0.0
        z1 = float(friction.lugre_step(1e-5, 0.01, 1e-3, s, g, EPS))
        ref = math.exp(-ah) * 1e-5 + 0.01 * 1e-3 * (-math.expm1(-ah) / ah if ah else 1.0)
        assert z1 == pytest.approx(ref, rel=1e-13)
    d = jax.grad(friction.lugre_step, argnums=(0, 1, 3, 4))(1e-5, 0.0, 1e-3, 0.0, 10.0, EPS)
    assert all(np.isfinite(float(a)) for a in d)


def test_friction_laws_reject_bad_input():
    v = jnp.zeros(5)
    with pytest.raises(ValueError, match="v has shape"):
        friction.lugre_friction(jnp.zeros((2, 3)), 1e-3, 1e5, 0.0, 1.0, 1.0, 0.1, EPS)
    with pytest.raises(ValueError, match="h = "):
        friction.lugre_friction(v, -1e-3, 1e5, 0.0, 1.0, 1.0, 0.1, EPS)
    with pytest.raises(ValueError, match="h has shape"):
        friction.lugre_friction(v, jnp.ones(3), 1e5, 0.0, 1.0, 1.0, 0.1, EPS)
    with pytest.raises(ValueError, match="eps"):
        friction.dahl_friction(v, 1e-3, 1e5, 1.0, 0.0)
    with pytest.raises(ValueError, match="v_mid"):
        friction.dahl_friction(v, 1e-3, 1e5, 1.0, EPS, v_mid=jnp.zeros(5))


# ---------------------------------------------------------------- effects on the rigs
def test_effect_laws_call_the_hydraulics_laws():
    v = jnp.linspace(-0.1, 0.1, 41)
    hand = (20.0 + 10.0 * jnp.exp(-((v / 0.01) ** 2))) * jnp.tanh(v / 2e-3)
    np.testing.assert_allclose(np.asarray(fx.friction_force(v, 20.0, 10.0, 0.01, 2e-3)),
                               np.asarray(hand), rtol=1e-14)
    x = jnp.linspace(-0.05, 0.05, 41)
    np.testing.assert_allclose(np.asarray(fx.stop_force(x, 0.02, 1e6, 1e-3)),
                               np.asarray(1e6 * softplus(x - 0.02, 1e-3)), rtol=1e-14)
    g = jax.vmap(jax.grad(fx.stop_force, argnums=(0, 1, 2)), (0, None, None, None))(
        x, 0.02, 1e6, 1e-3)
    assert all(np.all(np.isfinite(np.asarray(a))) for a in g)


def test_dahl_loop_energy_is_coulomb_work_less_the_presliding_loss():
    """Dahl loop of a sine of amplitude X >> F/sigma: per cycle 4 F X - 4 F^2/sigma (the
    integral of F = F (1 - 2 e^{-sigma (x + X)/F}) up and its mirror down); seal_friction
    (tanh) gives 4 F X."""
    d = _sine(2.0, 0.002, 2.0, 4000.0, phase=np.pi / 2)  # 4 cycles, starts at x = X, v = 0
    m = GasDamperRig(effects=("dahl_friction",), fit_offset=False, friction_width=1e-5)
    base = GasDamperRig(fit_offset=False)
    f_d, sig = 20.0, 1e5
    th = {**m.initial_theta(), "f_dahl": f_d, "sigma_dahl": sig}
    x = np.asarray(d.x)
    extra = _predict(m, th, d) - _predict(base, base.initial_theta(), d)
    last = np.asarray(d.t) >= 1.5  # the last cycle (steady loop)
    e = float(np.sum(0.5 * (extra[last][1:] + extra[last][:-1]) * np.diff(x[last])))
    assert e == pytest.approx(4 * f_d * 0.002 - 4 * f_d**2 / sig, rel=5e-3)
    assert e < 0.95 * 4 * f_d * 0.002


def test_bristle_effects_reach_the_steady_curve_and_neutral_limits():
    t = np.arange(400) / 1000.0
    d = RigData.exact(t, 0.08 * t, 0.08, 0.0)  # constant v = 0.08 m/s
    for eff in ("dahl_friction", "breakaway_friction"):
        m = GasDamperRig(effects=(eff,), fit_offset=False)
        th = m.initial_theta()
        f = _predict(m, th, d)
        np.testing.assert_allclose(f, np.asarray(m.quasi_static_force(_jnp(th), d.x, d.v)),
                                   rtol=1e-12)
    m = GasDamperRig(effects=("breakaway_friction",), fit_offset=False)
    base = GasDamperRig(fit_offset=False)
    th = {**m.initial_theta(), "f_c_lugre": 15.0, "f_s_lugre": 40.0, "v_s_lugre": 0.02}
    v = jnp.asarray([-0.2, -0.02, 0.005, 0.02, 0.2])
    qs = np.asarray(m.quasi_static_force(_jnp(th), 0.0, v)
                    - base.quasi_static_force(_jnp(base.initial_theta()), 0.0, v))
    vv = np.asarray(v)
    g = 15.0 + 25.0 * np.exp(-((vv / 0.02) ** 2))  # breakaway peak near v = 0
    np.testing.assert_allclose(qs, g * np.tanh(vv / WIDTH), rtol=1e-12)
    # the steady curve is seal_friction's law (LuGre's sigma0 -> inf limit, nested)
    seal = fx.friction_force(v, 15.0, 25.0, 0.02, WIDTH)
    np.testing.assert_allclose(qs, np.asarray(seal), rtol=1e-12)
    s = GasDamperRig(effects=("seal_friction",), fit_offset=False)
    d = _multisine(400, 500.0, 0.0, 0.02)
    th_s = {**s.initial_theta(), "f_coulomb": 15.0, "df_stribeck": 25.0, "v_stribeck": 0.02}
    f_seal = _predict(s, th_s, d)
    f_stiff = _predict(m, {**th, "sigma0_lugre": 1e12}, d)
    f_soft = _predict(m, {**th, "sigma0_lugre": 2e5}, d)
    # the discrete scheme has the nested limit too (z_k -> z_ss(v_k), error ~ 1/sigma0)
    assert np.max(np.abs(f_stiff - f_seal)) < 1e-5 * np.max(np.abs(f_seal))
    scale = np.max(np.abs(f_seal - _predict(base, base.initial_theta(), d)))
    assert np.sqrt(np.mean((f_soft - f_seal) ** 2)) > 0.1 * scale  # presliding shows


def test_series_compliance_is_a_spring_in_series_solve_ivp():
    """GasDamper on a linear valve c behind a mount k_m, exact model: F = k_m (x - x_d) =
    G(x_d) + c x_d' (solve_ivp). The rig evaluates the gas at x: relative error ~ k_gas/k_m."""
    c, k_m = 2000.0, 2e5  # tau = c/k_m = 10 ms
    m = GasDamperRig(effects=("series_compliance",), fit_offset=False)
    th = {**m.initial_theta(), "c_comp": c, "c_reb": c, "c2_comp": 1e-12, "c2_reb": 1e-12,
          "k_mount": k_m}
    freq, amp = 8.0, 0.01
    d = _sine(freq, amp, 0.5, 4000.0)
    f = _predict(m, th, d)
    w = 2 * np.pi * freq
    p0, v0, n, a = m.p0, m.v0, m.n, m.to_config()["a_rod"]
    gas = lambda xx: (p0 * (v0 / (v0 - a * xx)) ** n - P_ATM) * a
    x = lambda t: amp * np.sin(w * t)
    f0 = _predict(GasDamperRig(fit_offset=False), th, d)  # the quasi-static start
    xd0 = -f0[0] / k_m  # mount deflection of the start: k_m (x - x_d) = F
    sol = solve_ivp(lambda t, y: [(k_m * (x(t) - y[0]) - gas(y[0])) / c], (0.0, 0.5), [xd0],
                    method="Radau", t_eval=np.asarray(d.t), rtol=1e-10, atol=1e-14)
    ref = k_m * (x(sol.t) - sol.y[0])
    k_gas = n * p0 * a * a / v0
    assert k_gas / k_m < 5e-3
    assert np.max(np.abs(f - ref)) < 2 * k_gas / k_m * np.max(np.abs(ref)) + 1e-3
    assert np.max(np.abs(f - f0)) > 0.2 * np.max(np.abs(f0))  # a visible effect


def test_series_compliance_and_oil_are_springs_in_series():
    """HanUnit: the mount and the oil are one spring V_c/beta + A_s^2/k_mount (CONFOUNDED);
    GasDamper: each limit of the pair reproduces the single effect."""
    d = _multisine(200, 500.0, 0.08, 0.03)
    han = HanUnitRig()
    area, vc = han.unit.area, han.oil_volume
    oil, mount = HanUnitRig(effects=("oil_compressibility",)), HanUnitRig(
        effects=("series_compliance",))
    both = HanUnitRig(effects=("oil_compressibility", "series_compliance"))
    beta, k_m = 1.5e9, 3e8
    f_oil = _predict(oil, {**oil.initial_theta(), "beta_eff": beta}, d)
    f_m = _predict(mount, {**mount.initial_theta(), "k_mount": area**2 * beta / vc}, d)
    np.testing.assert_allclose(f_m, f_oil, rtol=1e-11)
    beta_series = vc / (vc / beta + area**2 / k_m)
    f_b = _predict(both, {**both.initial_theta(), "beta_eff": beta, "k_mount": k_m}, d)
    f_oil2 = _predict(oil, {**oil.initial_theta(), "beta_eff": beta_series}, d)
    np.testing.assert_allclose(f_b, f_oil2, rtol=1e-11)
    assert np.max(np.abs(f_b - f_oil)) > 1e-3 * np.max(np.abs(f_oil))
    g = _multisine(200, 500.0, 0.0, 0.02)
    effs = ("oil_compressibility", "series_compliance")
    gb = GasDamperRig(effects=effs)
    th = {**gb.initial_theta(), "beta_eff": 2e8, "k_mount": 3e5}
    one = {e: GasDamperRig(effects=(e,)) for e in effs}
    np.testing.assert_allclose(_predict(gb, {**th, "k_mount": 1e20}, g),
                               _predict(one[effs[0]], th, g), rtol=1e-9)
    np.testing.assert_allclose(_predict(gb, {**th, "beta_eff": 1e20}, g),
                               _predict(one[effs[1]], th, g), rtol=1e-9)
    assert fx.confounded_with("series_compliance").keys() == {"oil_compressibility",
                                                              "sensor_delay"}
    for pair, why in fx.CONFOUNDED.items():
        assert len(pair) == 2 and pair <= set(fx.EFFECTS) and why


# ---------------------------------------------------------------- GasDamper changes
def test_digressive_valve_in_inverse_knee_velocity():
    m = GasDamperRig(valve="digressive", fit_offset=False)
    spec = m.param_spec()
    assert "vb_comp" not in spec and spec["s_comp"].transform == "none"
    assert spec["s_reb"].value == pytest.approx(20.0) and spec["s_reb"].scale == 20.0
    v = jnp.asarray([0.05, 0.5, 2.0])
    th = {**m.initial_theta(), "c_comp": 3000.0, "chi_comp": 400.0}
    gas = m.quasi_static_force(_jnp(th), 0.0, 0.0)
    for s in (0.0, 20.0, -20.0):
        f = np.asarray(m.quasi_static_force(_jnp({**th, "s_comp": s}), 0.0, v) - gas)
        vv = np.asarray(v)
        sig = 1 / (1 + np.exp(-vv / m.valve_width))  # rebound side weight 1 - sig ~ 0
        hand = sig * (3000.0 * vv / np.sqrt(1 + (s * vv) ** 2) + 400.0 * vv)
        hand += (1 - sig) * (th["c_reb"] * vv / np.sqrt(1 + (th["s_reb"] * vv) ** 2)
                             + th["chi_reb"] * vv)
        np.testing.assert_allclose(f, hand, rtol=1e-12)
    # s = 0 (the linear valve) is an interior, smooth point: zero slope in s there
    ds = jax.grad(lambda s: m.quasi_static_force({**_jnp(th), "s_comp": s}, 0.0, 0.5))(0.0)
    assert float(ds) == 0.0
    ds = float(jax.grad(lambda s: m.quasi_static_force({**_jnp(th), "s_comp": s}, 0.0,
                                                       0.5))(10.0))
    hand = -3000.0 * 0.5 * 10.0 * 0.25 / (1 + 25.0) ** 1.5  # d/ds c v (1 + s^2 v^2)^-1/2
    assert ds == pytest.approx(hand * (1 / (1 + math.exp(-0.5 / m.valve_width))), rel=1e-9)


def test_fit_area_parameter():
    m = GasDamperRig(fit_area=True, fit_offset=False, a_rod=2e-4)
    spec = m.param_spec()["a_rod"]
    assert (spec.transform, spec.lower, spec.upper, spec.value) == ("logit", 2e-5, 1e-3, 2e-4)
    d = _multisine(300, 500.0, 0.0, 0.02)
    th = m.initial_theta()
    np.testing.assert_allclose(_predict(m, th, d),
                               _predict(GasDamperRig(fit_offset=False, a_rod=2e-4), th, d),
                               rtol=1e-13)
    # gas force (p - p_atm) A with p at V = v0 - A x: hand calculation at another area
    th2 = {**th, "a_rod": 4e-4}
    x = jnp.asarray([0.0, 0.01])
    f = np.asarray(m.quasi_static_force(_jnp(th2), x, 0.0))
    hand = (m.p0 * (m.v0 / (m.v0 - 4e-4 * np.asarray(x))) ** m.n - P_ATM) * 4e-4
    np.testing.assert_allclose(f, hand, rtol=1e-12)
    with pytest.raises(ValueError, match="a_rod = 0.002 m"):
        GasDamperRig(fit_area=True, a_rod=2e-3)
    assert "a_rod" not in GasDamperRig().param_spec()


# ---------------------------------------------------------------- gradients
GRAD_CASES = [
    (GasDamperRig, ("dahl_friction", "breakaway_friction", "oil_compressibility",
                    "series_compliance", "sensor_delay"),
     {"valve": "digressive", "fit_area": True, "discovered": StandInTerm()}),
    (HanUnitRig, ("breakaway_friction", "series_compliance", "oil_compressibility"), {}),
]


@pytest.mark.parametrize("cls, effects, kw", GRAD_CASES)
def test_gradient_matches_central_differences(cls, effects, kw):
    m = cls(effects=effects, **kw)
    d = _multisine(300, 500.0, 0.08 if cls is HanUnitRig else 0.0,
                   0.03 if cls is HanUnitRig else 0.02)
    th0 = m.initial_theta()
    spec = m.param_spec()
    if "delay" in th0:
        th0["delay"] = 0.0031
    if "disc_v" in th0:
        th0.update(disc_v=30.0, disc_x_absv=-20.0)
    if "k_mount" in th0 and cls is GasDamperRig:
        th0["k_mount"] = 3e5  # a soft mount: the gas share of the series spring matters
    truth = {k: v * 1.05 if spec[k].transform == "log" else v + 1e-3 * spec[k].scale
             for k, v in th0.items()}

    def loss(th, meas):
        pred = m.predict(th, d)
        return jnp.sum((pred - meas) ** 2), pred

    value_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))
    (_, meas), _ = value_grad(_jnp(truth), jnp.zeros_like(d.F))
    _, grad = value_grad(_jnp(th0), meas)
    for k, v in th0.items():
        h = 1e-4 * (abs(v) if v != 0 else spec[k].scale)
        if spec[k].transform == "logit":
            h = min(h, 1e-3 * (spec[k].upper - spec[k].lower))
        f = [float(value_grad(_jnp({**th0, k: v + j * h}), meas)[0][0]) for j in (-1, 1)]
        cd = (f[1] - f[0]) / (2 * h)  # O(h^2) = O(1e-8) relative
        assert np.isfinite(float(grad[k]))
        assert float(grad[k]) == pytest.approx(cd, rel=1e-5, abs=1e-9 * abs(cd) + 1e-12), k


# ---------------------------------------------------------------- export interface
STATIC = ("seal_friction", "end_stop", "leakage", "temperature_viscosity")


@pytest.mark.parametrize("cls", [GasDamperRig, HanUnitRig])
def test_quasi_static_force_equals_predict_without_dynamic_effects(cls):
    han = cls is HanUnitRig
    m = cls(effects=STATIC).with_discovered(StandInTerm())
    th = {**m.initial_theta(), "disc_x_absv": 40.0, "disc_v": -25.0}
    th["x_stop"] = 0.1 if han else 0.012  # engaged on part of the record
    t = np.arange(200) / 400.0
    x = (0.08 if han else 0.0) + (0.03 if han else 0.015) * np.sin(2 * np.pi * 2.5 * t)
    v = (0.03 if han else 0.015) * 2 * np.pi * 2.5 * np.cos(2 * np.pi * 2.5 * t)
    d = RigData.exact(t, x, v, 0.0, temperature_K=300.0)  # constant T = T0
    qsf = jax.jit(m.quasi_static_force)
    qs = np.asarray(qsf(_jnp(th), d.x, d.v))
    np.testing.assert_allclose(qs, _predict(m, th, d), rtol=1e-12)
    # elementwise: scalars and a 2-D array give the same values
    grid = qsf(_jnp(th), jnp.asarray(x[:6]).reshape(2, 3), jnp.asarray(v[:6]).reshape(2, 3))
    assert grid.shape == (2, 3)
    np.testing.assert_allclose(np.asarray(grid).ravel(), qs[:6], rtol=1e-13)
    assert float(m.quasi_static_force(_jnp(th), x[3], v[3])) == pytest.approx(qs[3], rel=1e-13)
    # the dynamic effects are dropped: with all of them on, the static force is unchanged
    full = cls(effects=STATIC + tuple(e for e in DYNAMIC_EFFECTS if e not in (
        "dahl_friction", "breakaway_friction"))).with_discovered(StandInTerm())
    th_full = {**full.initial_theta(), **th}
    np.testing.assert_allclose(np.asarray(jax.jit(full.quasi_static_force)(
        _jnp(th_full), d.x, d.v)), qs, rtol=1e-12)
    with pytest.raises(ValueError, match="theta lacks"):
        m.quasi_static_force({"p0": 1e6}, 0.0, 0.0)


def test_to_config_round_trip():
    from trackjax.identify.discover import DiscoveredTerm

    d = _multisine(200, 500.0, 0.0, 0.02)
    term = DiscoveredTerm(("x_absv", "sgnv"), x_ref=0.02, v_ref=0.3, scale=40.0)
    rigs = [GasDamperRig(effects=("dahl_friction", "sensor_delay"), valve="digressive",
                         fit_area=True, p0=9e5, init={"c_comp": 1800.0}).with_discovered(term),
            HanUnitRig(effects=("series_compliance",), fit_offset=True),
            QuarterCarRig(effects=("end_stop",), body_mass=200.0)]
    for rig in rigs:
        cfg = rig.to_config()
        text = json.dumps(cfg, allow_nan=False)
        assert "None" not in text and "null" not in text  # TOML has no null either
        back = rig_from_config(json.loads(text))
        assert type(back) is type(rig) and back.effects == rig.effects
        assert back.param_spec() == rig.param_spec()
        assert back.to_config() == cfg
    gas, back = rigs[0], rig_from_config(json.loads(json.dumps(rigs[0].to_config())))
    assert back.discovered == term and back.param_spec()["c_comp"].value == 1800.0
    th = {**gas.initial_theta(), "disc_sgnv": 0.3, "delay": 2e-3}
    np.testing.assert_allclose(_predict(back, th, d), _predict(gas, th, d), rtol=1e-14)
    stand = GasDamperRig().with_discovered(StandInTerm())
    assert rig_from_config(stand.to_config(), term_cls=StandInTerm).discovered == StandInTerm()
    with pytest.raises(ValueError, match="'valve_widht' is not known for GasDamperRig"):
        rig_from_config({**GasDamperRig().to_config(), "valve_widht": 1e-3})
    with pytest.raises(ValueError, match="class = 'Shock'"):
        rig_from_config({"class": "Shock"})
    with pytest.raises(ValueError, match="'class' key"):
        rig_from_config({"effects": []})


def test_discovered_term_in_predict_and_with_effect():
    term = StandInTerm()
    m = GasDamperRig(effects=("sensor_delay",)).with_discovered(term)
    spec = m.param_spec()
    assert {k: (s.effect, s.transform, s.value, s.scale) for k, s in spec.items()
            if k.startswith("disc_")} == {n: ("discovered", "none", 0.0, 50.0)
                                          for n in term.param_names()}
    m2 = m.with_effect("seal_friction")
    assert m2.discovered is term and "disc_v" in m2.param_spec()
    assert m2.with_discovered(StandInTerm(("v",))).param_spec().keys() == (
        m2.param_spec().keys() - {"disc_x_absv"})
    d = _multisine(300, 500.0, 0.0, 0.02)
    th = {**m.initial_theta(), "delay": 0.0047}
    coefs = (35.0, -12.0)
    f0 = _predict(m, th, d)
    f1 = _predict(m, {**th, **dict(zip(term.param_names(), coefs, strict=True))}, d)
    xd, vd, _ = fx.delayed(d, 0.0047)  # the term sees the delayed x, v
    np.testing.assert_allclose(f1 - f0, np.asarray(term.evaluate(coefs, xd, vd)), rtol=1e-9,
                               atol=1e-9)
    with pytest.raises(ValueError, match="discovered ="):
        GasDamperRig(discovered="x*v")

    class Clash(StandInTerm):
        def param_names(self):
            return ("c_comp",)

    with pytest.raises(ValueError, match="clash"):
        GasDamperRig().with_discovered(Clash(("v",)))
