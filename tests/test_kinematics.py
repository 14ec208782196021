"""Trailing arm + crank of seed 001 (trackjax/vehicles/kinematics.py): Table 2, the lever
ratio by autodiff against finite differences, the closed form and the paper's eqs. 1, 2
and 5, and validation of scalar and per-arm (N,) fields."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.hydraulics.strut import PAPER_AS_WRITTEN
from trackjax.vehicles import kinematics as kin
from trackjax.vehicles.inplane import inplane_preset


def test_kinematics_against_table2():
    arm = kin.HAN2017_ARM
    t2 = kin.HAN2017_TABLE2
    travel = float(kin.wheel_travel(arm, arm.alpha_bump))
    assert travel == pytest.approx(0.4 * (math.sin(math.radians(30)) + math.sin(math.radians(28))))
    assert travel == pytest.approx(t2["design_travel"], rel=0.006)  # 0.3878 vs 0.39 (rounded)
    stroke = float(kin.stroke_of_angle(arm, arm.alpha_bump))
    assert stroke == pytest.approx(t2["design_stroke"], rel=0.004)  # documented -0.35 %
    assert float(kin.stroke_of_angle(arm, arm.alpha_rebound)) == 0.0
    assert float(kin.cylinder_length(arm, arm.alpha_rebound)) == pytest.approx(0.55, rel=1e-12)
    # the preset constants are the fit's result, with the documented residuals
    fitted, res = kin.fit_anchor_geometry()
    for name in ("crank_phase", "anchor_x", "anchor_y"):
        assert float(getattr(fitted, name)) == pytest.approx(float(getattr(arm, name)), abs=1e-9)
    assert res == pytest.approx([-0.00353, -0.00702], abs=2e-5)


@jax.jit
def _rest_gas_force(unit, s):
    if not unit.has_state:
        return unit.gas_force(s)
    return (unit.rest_signals(s)["cylinder_pressure"] - unit.p_atm) * unit.area


def _lever_checks(arm, unit, f):
    h = 1e-6
    wf = lambda x: kin.lever_ratio(arm, x) * _rest_gas_force(unit, kin.stroke_from_travel(arm, x))
    return dict(
        i=kin.lever_ratio(arm, f),
        i_fd=(kin.stroke_from_travel(arm, f + h) - kin.stroke_from_travel(arm, f - h)) / (2 * h),
        di=kin.lever_ratio_slope(arm, f),
        di_fd=(kin.lever_ratio(arm, f + h) - kin.lever_ratio(arm, f - h)) / (2 * h),
        alpha=kin.angle_from_travel(arm, f),
        k=kin.equivalent_stiffness(arm, unit, f),
        k_fd=(wf(f + h) - wf(f - h)) / (2 * h),
        c=kin.equivalent_damping(arm, unit, f, 0.0),
        c_ref=kin.lever_ratio(arm, f) ** 2 * unit.damping_force(1e-9) / 1e-9,
    )


def test_lever_ratio_autodiff_fd_and_eq2():
    arm = kin.HAN2017_ARM
    unit = inplane_preset("han2017_vehicle").suspension.unit
    paper = dataclasses.replace(unit, **PAPER_AS_WRITTEN)
    f = jnp.linspace(0.01, 0.37, 9)
    # the default unit at rest is isothermal: its quasi-static rate is below the paper's
    # polytropic (n = 1.3) one, by about the ratio of the exponents near the static stroke
    k_rest = np.asarray(kin.equivalent_stiffness(arm, unit, f))
    k_paper = np.asarray(kin.equivalent_stiffness(arm, paper, f))
    np.testing.assert_allclose(k_rest, np.asarray(_lever_checks(arm, unit, f)["k_fd"]), rtol=1e-6)
    assert np.all(k_rest < k_paper)
    unit = paper
    r = {k: np.asarray(v) for k, v in _lever_checks(arm, unit, f).items()}
    np.testing.assert_allclose(r["i"], r["i_fd"], rtol=1e-8)
    np.testing.assert_allclose(r["di"], r["di_fd"], rtol=1e-6)
    # closed form i = r_s sin(gamma) / (R cos alpha) (numpy, independent code path)
    alpha = r["alpha"]
    closed = kin.stroke_rate_closed_form(arm, alpha) / (0.4 * np.cos(alpha))
    np.testing.assert_allclose(r["i"], closed, rtol=1e-12)
    # eq. 1: k = i^2 k_s + F_s di/df equals d(i F_s)/df; c = i^2 c_d
    np.testing.assert_allclose(r["k"], r["k_fd"], rtol=1e-6)
    np.testing.assert_allclose(r["c"], r["c_ref"], rtol=1e-5)
    tab = kin.kinematics_table([-28, -14, 0, 15, 30])
    # eq. 2 is exact where the cylinder is horizontal (the static angle, by construction)
    # and over-estimates by 1/cos(delta) elsewhere
    assert tab["delta_deg"][1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(tab["i_eq2"] * np.cos(np.radians(tab["delta_deg"])), tab["i"],
                               rtol=1e-10)
    # against the paper's eq. 2 static value implied by eq. 5 (documented -0.70 %)
    i_star = 0.21 / 0.4 * math.cos(math.radians(-1.0)) / math.cos(math.radians(-14.0))
    assert tab["i"][1] == pytest.approx(i_star, rel=0.0075)
    # eq. 5 with our own phase is exact at delta = 0 (first-order expansion about it)
    assert tab["di_df_eq5_own_phase"][1] == pytest.approx(tab["di_df"][1], rel=2e-3)
    assert np.all(tab["di_df"] < 0) and np.all(tab["di_df_eq5"] < 0)  # i falls with travel
    with pytest.raises(ValueError, match="wheel travel f"):
        kin.angle_from_travel(arm, 0.7)


def test_per_arm_arrays_validate_elementwise():
    """(N,) fields (one arm per station) validate elementwise and give the scalar arm's
    kinematics entry by entry."""
    a = kin.HAN2017_ARM
    three = kin.TrailingArmParams(**{f.name: jnp.full(3, getattr(a, f.name))
                                     for f in dataclasses.fields(a)})
    f = jnp.asarray([0.05, 0.1, 0.2])
    np.testing.assert_allclose(kin.lever_ratio(three, f), kin.lever_ratio(a, f), rtol=1e-15)
    with pytest.raises(ValueError, match="arm angles inverted"):
        dataclasses.replace(three, alpha_static=jnp.asarray([-0.2, 0.6, -0.2]))
    with pytest.raises(ValueError, match=r"arm.crank_radius = .*-0\.1"):
        dataclasses.replace(three, crank_radius=jnp.asarray([0.21, -0.1, 0.21]))
    with pytest.raises(ValueError, match="wheel travel f"):
        kin.angle_from_travel(three, jnp.asarray([0.1, 0.7, 0.1]))


def test_overrides_are_validated_on_construction():
    assert kin.han2017_arm(arm_length=0.45).arm_length == 0.45
    with pytest.raises(ValueError, match="arm.arm_length"):
        kin.han2017_arm(arm_length=-0.4)
    with pytest.raises(ValueError, match="stroke that does not grow"):
        kin.han2017_arm(crank_phase=kin.HAN2017_ARM.crank_phase + math.pi)


def test_trig_free_stroke_equals_the_angle_form():
    """stroke_from_travel (no trigonometry in f) equals L(alpha0) - L(alpha(f)) through the
    angle, and its lever ratio equals the angle form's, over the arm's travel."""
    arm = kin.HAN2017_ARM
    f = jnp.linspace(0.0, float(kin.wheel_travel(arm, arm.alpha_bump)) - 1e-3, 201)
    ref = kin.stroke_of_angle(arm, kin.angle_from_travel(arm, f))
    assert float(jnp.max(jnp.abs(kin.stroke_from_travel(arm, f) - ref))) < 1e-14
    angle_form = lambda x: kin.stroke_of_angle(arm, kin.angle_from_travel(arm, x))
    ratio_ref = jax.vmap(jax.grad(angle_form))(f)
    assert float(jnp.max(jnp.abs(kin.lever_ratio(arm, f) - ratio_ref))) < 1e-12
    with pytest.raises(ValueError, match="wheel travel f"):
        kin.stroke_from_travel(arm, jnp.asarray(5.0))
