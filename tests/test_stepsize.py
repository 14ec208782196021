"""Step-size safety (trackjax/stepsize.py): RK4 stability region, limits, refusal, warning."""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests._helpers import sine_road
from trackjax.protocols import Model
from trackjax.road import RoadInput
from trackjax.simulate import simulate
from trackjax.stepsize import (
    ACCURACY_LIMIT,
    StepSizeWarning,
    check_step,
    linear_eigenvalues,
    max_stable_dt,
    step_report,
)
from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

MODEL = QuarterCar()
FLAT = RoadInput(q=jnp.zeros(3), qdot=jnp.zeros(3))


def test_rk4_region_on_the_axes():
    # the classical values: -2.7853 on the real axis, 2.8284 (= 2 sqrt 2) on the imaginary
    assert max_stable_dt([-1.0]) == pytest.approx(2.785293563, rel=1e-8)
    assert max_stable_dt([1j, -1j]) == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-8)
    assert max_stable_dt([-1.0], "euler") == pytest.approx(2.0, rel=1e-10)
    assert max_stable_dt([-1.0], "heun") == pytest.approx(2.0, rel=1e-10)
    assert max_stable_dt([0.5]) == math.inf  # a growing mode of the model limits nothing


def test_limit_is_where_rk4_starts_to_grow():
    """A damped oscillator run by simulate at 0.99 and 1.01 times the limit."""
    omega, zeta = 200.0, 0.05
    lam = omega * (-zeta + 1j * math.sqrt(1 - zeta**2))
    dt_max = max_stable_dt([lam, lam.conjugate()])

    class Osc(Model):
        def initial_state(self, params, inputs):
            return (jnp.asarray(1.0), jnp.asarray(0.0))

        def vector_field(self, t, y, args):
            x, v = y
            return (v, -(omega**2) * x - 2 * zeta * omega * v)

        def outputs(self, params, y, u):
            return {"x": y[0]}

    def amp(dt):
        n = 4000
        road = RoadInput(q=jnp.zeros(2 * n + 1), qdot=jnp.zeros(2 * n + 1))
        x = simulate(Osc(), None, road, dt, outputs=("x",), check_dt=False).out["x"]
        return float(jnp.max(jnp.abs(x[-200:])))

    assert amp(0.99 * dt_max) < 1.0 and amp(1.01 * dt_max) > 1.0


def test_quarter_car_modes_and_report():
    p = quarter_car_preset(strut="model2")
    eig = linear_eigenvalues(MODEL, p, FLAT)
    assert set(eig) == {"static equilibrium", "bump stop", "rebound stop"}
    # at rest: the wheel-hop mode is near sqrt((k_t + k_strut)/m_a)
    wheel_hop = float(np.max(np.abs(eig["static equilibrium"])))
    assert math.sqrt(p.tire_stiffness / p.axle_mass) < wheel_hop < 2 * math.sqrt(
        p.tire_stiffness / p.axle_mass)
    rep = step_report(MODEL, p, FLAT)
    # on the stop: k_stop dominates, |lambda| ~ sqrt((k_stop + k_t)/m_a)
    est = math.sqrt((p.strut.stop_stiffness + p.tire_stiffness) / p.axle_mass)
    assert rep["where"] in ("bump stop", "rebound stop")
    assert rep["lambda_max"] == pytest.approx(est, rel=0.05)
    assert rep["dt_accurate"] == pytest.approx(ACCURACY_LIMIT / rep["lambda_max"])
    # without stops the limit comes from the static modes and is longer
    free = step_report(MODEL, quarter_car_preset(strut="model2", end_stops=False), FLAT)
    assert free["where"] == "static equilibrium" and free["dt_stable"] > 3 * rep["dt_stable"]


def test_check_step_refuses_warns_and_passes():
    p = quarter_car_preset(strut="model2")
    with pytest.raises(ValueError, match=r"dt = 0\.02 s is beyond the RK4 stability limit"):
        check_step(MODEL, p, FLAT, 0.02)
    with pytest.warns(StepSizeWarning, match="stable but coarse"):
        check_step(MODEL, p, FLAT, 2e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_step(MODEL, p, FLAT, 1e-3)["dt_stable"] > 1e-3
    # simulate refuses on concrete inputs, and checks nothing under jit
    road = sine_road(0.02, 10)
    with pytest.raises(ValueError, match="stability limit"):
        simulate(MODEL, p, road, 0.02)
    out = jax.jit(lambda pp: simulate(MODEL, pp, road, 0.02, outputs=("z_b",)).out["z_b"])(p)
    assert out.shape == (11,)


def test_cli_refuses_a_step_beyond_the_limit(capsys):
    from trackjax.cli import main

    assert main(["simulate", "quarter-car", "--dt", "0.5", "--seeds", "2",
                 "--duration", "2", "--settle", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "dt = 0.5 s is beyond the RK4 stability limit" in err and "allowed: dt <=" in err
