"""HPS components against hand calculations, limits and autodiff."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.hydraulics import friction, gas, restriction, stops
from trackjax.hydraulics.strut import ConsistentStrut, HPSUnit, Seed003Strut
from trackjax.vehicles.quarter_car import quarter_car_preset


def test_polytropic_pressure_hand_calc():
    # p0 V0^n = p V^n: halve the volume at n = 1.3
    p = gas.gas_pressure(0.5e-3, 6.8e6, 1.0e-3, 1.3)
    assert p == pytest.approx(6.8e6 * 2**1.3, rel=1e-12)


def test_gas_stiffness_is_derivative_of_force():
    args = (6.8e6, 0.85e-3, 1.3, 4.4e-3)
    for x in (0.0, 0.05, 0.15):
        k_auto = jax.grad(gas.gas_force)(x, *args)
        assert float(k_auto) == pytest.approx(float(gas.gas_stiffness(x, *args)), rel=1e-10)


def test_gas_energy_is_integral_of_force():
    from scipy.integrate import quad

    args = (6.8e6, 0.85e-3, 1.3, 4.4e-3)
    ref, _ = quad(lambda x: float(gas.gas_force(x, *args)), 0.0, 0.12)
    assert float(gas.gas_energy(0.12, *args)) == pytest.approx(ref, rel=1e-9)


def test_orifice_dp_matches_eq9_and_inverts_eq7():
    rho, cd, a = 870.0, 0.62, 7.5e-4
    q = 2e-3
    dp = orifice_dp = restriction.orifice_dp(q, a, cd, rho, q_eps=1e-12)
    assert float(orifice_dp) == pytest.approx(rho * q * q / (2 * cd**2 * a**2), rel=1e-8)
    q_back = restriction.orifice_flow(dp, a, cd, rho, dp_eps=1e-6)
    assert float(q_back) == pytest.approx(q, rel=1e-6)
    dp_neg = float(restriction.orifice_dp(-q, a, cd, rho, q_eps=1e-12))
    assert dp_neg == pytest.approx(-float(dp), rel=1e-9)


def test_tube_laminar_and_turbulent_limits():
    d, l, rho, nu = 6e-3, 1.2, 870.0, 1e-5
    area = np.pi * d**2 / 4
    for re, lam in ((200.0, 80.0 / 200.0), (3e4, 0.3164 / 3e4**0.25)):
        v = re * nu / d
        dp = restriction.tube_dp(v * area, d, l, rho, nu)
        expected = lam * l / d * rho * v**2 / 2  # seed 001 eq. 13
        assert float(dp) == pytest.approx(expected, rel=1e-6)
    # odd in the flow (eq. 16)
    assert float(restriction.tube_dp(-1e-4, d, l, rho, nu)) == pytest.approx(
        -float(restriction.tube_dp(1e-4, d, l, rho, nu)), rel=1e-12
    )


def test_tube_blend_width_recovers_switch():
    d, l, rho, nu = 6e-3, 1.2, 870.0, 1e-5
    area = np.pi * d**2 / 4
    v = 1900 * nu / d  # just laminar
    sharp = restriction.tube_dp(v * area, d, l, rho, nu, re_width=1.0)
    assert float(sharp) == pytest.approx(80 / 1900 * l / d * rho * v**2 / 2, rel=1e-9)
    wide = restriction.tube_dp(v * area, d, l, rho, nu, re_width=500.0)
    assert abs(float(wide) / float(sharp) - 1) > 1e-3  # the width is a real parameter


def test_component_gradients_finite_at_kinks():
    d, l, rho, nu = 6e-3, 1.2, 870.0, 1e-5
    area = np.pi * d**2 / 4
    q_crit = 2000 * nu / d * area
    for q in (0.0, q_crit, -q_crit):
        g = jax.grad(restriction.tube_dp, argnums=(0, 1))(q, d, l, rho, nu)
        assert np.all(np.isfinite(g))
    for v in (0.0, 0.01, -0.01):
        g = jax.grad(friction.seal_friction_han)(v, 200.0, 150.0, 0.3, 0.3, 0.01, 0.01)
        assert np.isfinite(g)
        g2 = jax.grad(friction.stribeck_friction)(v, 100.0, 150.0, 0.01, 50.0)
        assert np.isfinite(g2)
    for x in (0.0, 0.2):
        g = jax.grad(stops.end_stop_force, argnums=(0, 1))(x, 0.0, 0.0, 0.2, 1e7, 1e4)
        assert np.all(np.isfinite(g))
    assert np.isfinite(jax.grad(restriction.orifice_dp)(0.0, 7.5e-4, 0.62, 870.0))


def test_friction_limits_eq10_12():
    fp, fr, mu = 200.0, 100.0, 0.3
    # stick limit: |F| -> F_sta (eq. 11) just after zero velocity
    f_small = friction.seal_friction_han(0.02e-3 * 50, fp, fr, mu, mu, 0.01, 0.01, v_eps=1e-5)
    assert float(-f_small) == pytest.approx((fp + fr) * (1 - mu * 1e-3 / 0.01), rel=1e-3)
    # fully developed: (1 - mu) F (eq. 12)
    f_fast = friction.seal_friction_han(0.5, fp, fr, mu, mu, 0.01, 0.01, v_eps=1e-5)
    assert float(-f_fast) == pytest.approx((1 - mu) * (fp + fr), rel=1e-4)
    assert float(friction.seal_friction_han(-0.5, fp, fr, mu, mu, 0.01, 0.01)) > 0


def test_end_stop_engages_only_beyond_limits():
    k, c, w = 1e7, 0.0, 1e-4
    assert abs(float(stops.end_stop_force(0.1, 0.0, 0.0, 0.2, k, c, w))) < 1e-30
    pen = 2e-3
    f = float(stops.end_stop_force(0.2 + pen, 0.0, 0.0, 0.2, k, c, w))
    assert f == pytest.approx(-k * pen, rel=1e-6)
    f_lo = float(stops.end_stop_force(-pen, 0.0, 0.0, 0.2, k, c, w))
    assert f_lo == pytest.approx(k * pen, rel=1e-6)


def test_seed003_models_share_gas_law_and_differ_in_damping():
    m1 = quarter_car_preset(strut="model1").strut
    m2 = quarter_car_preset(strut="model2").strut
    # static force zero (deviation model), same elastic force at zero velocity
    assert float(m1.force(0.0, 0.0)) == 0.0
    assert float(m1.force(0.02, 0.0)) == pytest.approx(float(m2.force(0.02, 0.0)), rel=1e-12)
    # hand calculation of the Model 1 quadratic coefficient rho (A1-A2)^3/(2 Cd^2 A13^2)
    c1 = 870.0 * (0.9e-3) ** 3 / (2 * 0.62**2 * (7.5e-4) ** 2)
    assert float(m1.damping_coefficient()) == pytest.approx(c1, rel=1e-12)
    # compression velocity (s' > 0) is resisted
    assert float(m1.force(0.0, 0.5)) > 0 and float(m2.force(0.0, 0.5)) > float(m1.force(0.0, 0.5))


def test_consistent_strut_power_balance():
    s = quarter_car_preset(strut="consistent3").strut
    # force = gas + dissipative; dissipative part times velocity is >= 0
    for v in (-0.5, -0.01, 0.01, 0.5):
        diss = float(s.force(0.05, v) - s.force(0.05, 0.0))
        assert diss * v > 0


@pytest.mark.parametrize(
    "cls,field,value,match",
    [
        (HPSUnit, "tube_diameter", 0.0, "tube_diameter"),
        (HPSUnit, "p0", -1.0, "p0"),
        (HPSUnit, "v0", 0.0, "v0"),
        (HPSUnit, "area", -4e-3, "area"),
        (HPSUnit, "n", 1.8, r"polytropic exponent n.*\[1, 1.67\]"),
        (HPSUnit, "n", 0.9, r"\[1, 1.67\]"),
        (HPSUnit, "stroke_max", 0.3, "stroke_max.*gas volume"),
    ],
)
def test_unit_rejects_bad_input(cls, field, value, match):
    with pytest.raises(ValueError, match=match):  # validated on construction
        dataclasses.replace(cls(), **{field: value})


def test_linearisation_strokes_of_every_strut():
    """The strokes trackjax.stepsize linearises at: 2 smoothing widths past each stop."""
    u = HPSUnit()
    assert u.linearisation_strokes() == {"bump stop": 0.17 + 2e-3, "rebound stop": -2e-3}
    c = quarter_car_preset(strut="consistent").strut
    ends = c.linearisation_strokes()
    assert ends["bump stop"] == c.stroke_max + 2 * c.stop_width
    assert ends["rebound stop"] == -2 * c.stop_width
    m = quarter_car_preset(strut="model1").strut
    assert m.linearisation_strokes() == {"bump stop": m.stop_bump + 2 * m.stop_width,
                                         "rebound stop": -m.stop_rebound - 2 * m.stop_width}
    assert dataclasses.replace(m, end_stops=False).linearisation_strokes() == {}


def test_struts_validate_array_fields_elementwise():
    s = quarter_car_preset(strut="consistent").strut
    two = dataclasses.replace(s, p0=jnp.asarray([s.p0, 1.2 * s.p0]))
    np.testing.assert_allclose(two.force(0.05, 0.0)[0], s.force(0.05, 0.0), rtol=1e-15)
    with pytest.raises(ValueError, match="strut.p0 = .*50000.* must exceed p_atm"):
        dataclasses.replace(s, p0=jnp.asarray([s.p0, 5e4]))
    m = quarter_car_preset(strut="model1").strut
    with pytest.raises(ValueError, match="strut.stop_bump = .*out of range"):
        dataclasses.replace(m, stop_bump=jnp.asarray([0.05, 0.5]))


def test_strut_rejects_bad_areas():
    with pytest.raises(ValueError, match="a13"):
        quarter_car_preset(strut="model1", a13=0.0)
    with pytest.raises(ValueError, match="a1"):
        quarter_car_preset(strut="consistent", a1=1e-3)
    with pytest.raises(ValueError, match="p0"):
        quarter_car_preset(strut="consistent", p0=5e4)  # below atmospheric (absolute)
    assert isinstance(quarter_car_preset(strut="model2").strut, Seed003Strut)
    assert isinstance(quarter_car_preset(strut="consistent").strut, ConsistentStrut)


def test_hps_unit_force_components():
    u = HPSUnit()
    s, v = 0.06, 0.2
    gasf = (6.8e6 * (0.85e-3 / (0.85e-3 - 4.4e-3 * s)) ** 1.3 - gas.P_ATM) * 4.4e-3
    assert float(u.gas_force(s)) == pytest.approx(gasf, rel=1e-12)
    total = u.force(s, v)
    parts = u.gas_force(s) + u.damping_force(v) + u.friction_force(v) + u.stop_force(s, v)
    assert float(total) == pytest.approx(float(parts), rel=1e-12)
    assert float(u.damping_force(v)) > 0 and float(u.friction_force(v)) > 0
    g = jax.grad(lambda d: dataclasses.replace(u, tube_diameter=d).force(s, v))(6e-3)
    assert jnp.isfinite(g)
