"""2S1 platform (seed 002): sharing with the in-plane model, no roll under symmetric input,
static equilibrium by hand, gradients through the hysteresis, validation, solve_ivp. (The
suspension elements themselves: tests/test_suspension.py.)

Sizes are tiny (compile time dominates): every run is < 1 s of simulated time.
"""

import dataclasses

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trackjax.papers import seed002
from trackjax.road import RoadInput, triangular_obstacle_profile, wheel_inputs
from trackjax.simulate import simulate
from trackjax.vehicles.inplane import InplaneModel, InplaneParams
from trackjax.vehicles.platform import (
    PLATFORM_CONFIGS,
    AxleSet,
    PlatformModel,
    platform_inputs,
    platform_preset,
)
from trackjax.vehicles.suspension import (
    DEG,
    RotaryArm,
    SpringPack,
    TorsionBar,
    WheelDamper,
)

_ARM = RotaryArm(0.30, -40.0 * DEG, 20.0 * DEG)
_PACK = SpringPack(spring_stiffness=968.3, spring_friction=20.66, transition_angle=0.5 * DEG,
                   arm=_ARM, rate_width=0.01)
_DAMPER = WheelDamper(20000.0, 4000.0, 0.10)
MODEL = PlatformModel()
DT = 2e-3
_INITIAL = jax.jit(MODEL.initial_state)  # called with one input row: one compile per size
_PREPARE = jax.jit(MODEL.prepare)
N_STEPS = 150


@pytest.fixture(autouse=True, scope="module")
def _platform_rank_promotion():
    """The 2S1 platform broadcasts its per-axle element parameters, shape (N,), against the
    side x axle states, shape (2, N), by design (trackjax/vehicles/platform.py,
    suspension.py): this module runs with rank promotion allowed, every other test module
    with tests/conftest.py's "raise" (making the (N,) -> (1, N) broadcasts explicit in the
    suspension elements is the open item)."""
    old = jax.config.jax_numpy_rank_promotion
    jax.config.update("jax_numpy_rank_promotion", "allow")
    yield
    jax.config.update("jax_numpy_rank_promotion", old)


def _f64(x):
    """Strongly typed float64 scalar (a weak Python float would miss the jit cache)."""
    return jnp.asarray(x, dtype=jnp.float64)


@jax.jit
def _run(p, u, y0, friction):
    """Outputs and their forward-mode derivative w.r.t. the spring packs' friction torque:
    one compilation serves the symmetry, solve_ivp and gradient tests (3-axle platforms of
    one pytree structure, N_STEPS steps)."""
    def outs(fr):
        return simulate(MODEL, seed002.pack_variant(p, spring_friction=fr), u, DT, y0=y0).out

    return jax.jvp(outs, (friction,), (jnp.ones_like(friction),))


def _small(config="second_modernised", kinds=("pack", "bar", "pack"), dampers=True):
    """A 3-axle platform from the preset's elements (stations 1, 4, 7; dampers at the
    ends): the same code path as the 7-axle one, with a smaller static solve."""
    p = platform_preset(config)
    bar = TorsionBar(platform_preset("basic").axles.spring.spring_stiffness[0].item(),
                     _ARM)
    springs = tuple(_PACK if k == "pack" else bar for k in kinds)
    damp = (_DAMPER, None, _DAMPER) if dampers else (None,) * 3
    return dataclasses.replace(p, stations=p.stations[::3],
                               axles=AxleSet.from_elements(springs, damp))


def _kicked(p, vz=0.15, vphi=0.08, vtheta=-0.05):
    """Static state on flat road with a velocity kick (excites the hysteresis)."""
    n = p.n_wheels
    u0 = RoadInput(q=jnp.zeros((1, 2, n)), qdot=jnp.zeros((1, 2, n)))
    y = _INITIAL(p, u0)
    return y._replace(vz=y.vz + vz, vphi=y.vphi + vphi, vtheta=y.vtheta + vtheta)


def _flat(p, n_steps):
    z = jnp.zeros((2 * n_steps + 1, 2, p.n_wheels))
    return RoadInput(q=z, qdot=z)


# ------------------------------------------------------------------ sharing / symmetry
def test_symmetric_obstacle_no_roll_and_equals_inplane():
    """Identical tracks + obstacle under both: roll stays 0 and bounce/pitch equal the
    in-plane model with sides = 2 built from the same components (bars, contact, track)."""
    p = _small("basic", ("bar",) * 3, dampers=False)
    n = N_STEPS
    v = 3.8 / 3.6
    x = np.asarray(p.stations)
    z = triangular_obstacle_profile(x[0] - x[-1] + v * n * DT + 0.5, 0.002, x[0] - x[-1] + 0.05)
    u = platform_inputs(p, z, z, 0.002, v, DT, n)
    y0 = _INITIAL(p, RoadInput(u.q[:1], u.qdot[:1]))
    out, _ = _run(p, u, y0, _f64(0.0))  # no packs: the friction is unused
    ip = InplaneParams(sprung_mass=p.sprung_mass, pitch_inertia=p.pitch_inertia,
                       unsprung_mass=p.unsprung_mass, stations=p.stations, driver_station=0.0,
                       suspension=TorsionBar(p.axles.spring.spring_stiffness[0].item(), _ARM),
                       contact=p.contact, track=p.track, sides=2)
    ui = wheel_inputs(z, 0.002, v, DT, n, offsets=tuple(x[0] - x))
    isol = jax.jit(lambda pp, uu: simulate(InplaneModel(), pp, uu, DT))(ip, ui)
    assert float(jnp.max(jnp.abs(out["pitch_rate"]))) > 1e-3  # the obstacle was hit
    assert float(jnp.max(jnp.abs(out["roll_rate"]))) < 1e-12
    assert float(jnp.max(jnp.abs(out["roll"]))) < 1e-14
    for key in ("z", "pitch", "hull_acc"):
        a, b = np.asarray(out[key]), np.asarray(isol.out[key])
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), key


# ------------------------------------------------------------------ static equilibrium
@pytest.mark.parametrize("config", PLATFORM_CONFIGS)
def test_static_equilibrium_by_hand(config):
    p = platform_preset(config)
    st = _PREPARE(p).static
    g, n = p.gravity, p.n_wheels
    load = np.asarray(st.wheel_load)
    total = (p.sprung_mass + 2 * n * p.unsprung_mass) * g
    np.testing.assert_allclose(load.sum(), total, rtol=1e-10)  # vertical balance
    x = np.asarray(p.stations)
    # moment about the CG: pad loads vs wheel weights (track forces are internal)
    np.testing.assert_allclose((load * x).sum(), (p.unsprung_mass * g * x).sum() * 2,
                               atol=1e-7 * total)
    np.testing.assert_allclose(load[0], load[1], rtol=1e-10)  # left = right
    assert abs(float(st.phi)) < 1e-12
    # each element's static force from its formula in numpy: F = M(alpha) / (R cos alpha)
    f = np.asarray(st.travel)
    sp = p.axles.spring
    r, a0, k = (np.asarray(v) for v in (sp.arm.arm_length, sp.arm.alpha_rebound,
                                         sp.spring_stiffness))
    alpha = np.arcsin(np.sin(a0) + f / r)
    force = k * (alpha - a0) / (r * np.cos(alpha))
    np.testing.assert_allclose(np.asarray(st.suspension_force), force, rtol=1e-10)
    kinds = p.axles.kinds()
    assert kinds.count("pack") == {"basic": 0, "first_modernised": 1,
                                   "second_modernised": 7}[config]
    assert np.all(load > 0.0)


# ------------------------------------------------------------------ gradients
def test_gradients_through_hysteresis_match_finite_differences():
    """Platform level: d(objective)/d(pack friction) by forward mode through the static
    solve and 0.3 s of kicked motion with slipping packs, against central differences
    (float64, rtol 1e-5). (The pre-sliding angle's derivative: the element test below.)"""
    p0 = _small()
    y0 = _kicked(p0)
    u = _flat(p0, N_STEPS)
    fr = float(p0.axles.spring.spring_friction[0])

    def objective(out):
        rr, acc = np.asarray(out["roll_rate"]), np.asarray(out["hull_acc"])
        return np.sum(rr**2) + 1e-2 * np.sum(acc**2)

    out, dout = _run(p0, u, y0, _f64(fr))
    grad = 2 * np.sum(np.asarray(out["roll_rate"]) * np.asarray(dout["roll_rate"])) + 2e-2 * (
        np.sum(np.asarray(out["hull_acc"]) * np.asarray(dout["hull_acc"])))
    slip = np.max(np.abs(np.asarray(out["hysteresis"])[:, :, 0])) / fr
    assert slip > 0.6  # the friction torque reached most of M_c: the packs slipped
    assert np.isfinite(grad) and grad != 0.0
    h = 1e-4 * fr
    fd = (objective(_run(p0, u, y0, _f64(fr + h))[0])
          - objective(_run(p0, u, y0, _f64(fr - h))[0])) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5)


# ------------------------------------------------------------------ validation
def test_bad_configuration_inputs_rejected(tmp_path):
    with pytest.raises(ValueError, match="config = 'turbo'.*allowed: basic"):
        platform_preset("turbo")
    p = platform_preset("basic")
    with pytest.raises(ValueError, match="axles has 3 entries; allowed: 7"):
        dataclasses.replace(p, axles=_small().axles)
    with pytest.raises(ValueError, match=r"springs\[2\] is a WheelDamper"):
        AxleSet.from_elements((_PACK, _PACK, _DAMPER), (None,) * 3)
    with pytest.raises(ValueError, match="two tuples of equal length"):
        AxleSet.from_elements((_PACK, _PACK), (None,) * 3)
    with pytest.raises(ValueError, match="stations.*strictly decreasing"):
        dataclasses.replace(p, stations=p.stations[::-1])
    with pytest.raises(ValueError, match="track_gauge = -1.0 m.*> 0"):
        dataclasses.replace(p, track_gauge=-1.0)
    with pytest.raises(ValueError, match=r"spring_stiffness = .*-1\."):
        dataclasses.replace(p.axles, spring=dataclasses.replace(
            p.axles.spring, spring_stiffness=p.axles.spring.spring_stiffness.at[2].set(-1.0)))
    from trackjax.presets import PRESET_DIR

    text = (PRESET_DIR / "seed002_2s1.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('springs = ["bar", "bar"', 'springs = ["coil", "bar"', 1))
    with pytest.raises(ValueError, match=r"config.basic.springs\[0\] = 'coil'.*allowed: bar"):
        platform_preset("basic", name=str(bad))
    bad.write_text(text.replace("hull_mass = 6700.0", "hull_mass = -6700.0", 1))
    with pytest.raises(ValueError, match="config.hull_mass = -6700.0 kg"):
        platform_preset("basic", name=str(bad))


# ------------------------------------------------------------------ solve_ivp
def test_agrees_with_solve_ivp_short_run():
    """RK4 (dt = 2 ms) against DOP853 on the nonlinear model with hysteresis, dampers and
    constant-tension tracks (3-axle platform, packs on axles 1 and 3), flat road, kicked
    start, 0.1 s (the packs slip within it)."""
    p = _small("first_modernised")
    prep = _PREPARE(p)
    y0 = _kicked(p)
    out, _ = _run(p, _flat(p, N_STEPS), y0, _f64(p.axles.spring.spring_friction[0]))
    k = N_STEPS // 3  # compare at t = k dt = 0.1 s (scipy cost grows with the horizon)
    flat0, unravel = jax.flatten_util.ravel_pytree(y0)
    zero = jnp.zeros((2, p.n_wheels))
    u = RoadInput(q=zero, qdot=zero)
    vf = jax.jit(lambda v: jax.flatten_util.ravel_pytree(
        MODEL.vector_field(0.0, unravel(v), (prep, u)))[0])
    ref = solve_ivp(lambda t, v: np.asarray(vf(jnp.asarray(v))), (0.0, k * DT),
                    np.asarray(flat0), method="DOP853", rtol=1e-10, atol=1e-12)
    yr = unravel(jnp.asarray(ref.y[:, -1]))
    for name, key in (("z", "z"), ("theta", "pitch"), ("phi", "roll"), ("vphi", "roll_rate")):
        ours, theirs = float(out[key][k]), float(getattr(yr, name))
        assert abs(ours - theirs) <= 1e-5 * max(abs(theirs), 1e-3), name  # RK4 O(dt^4)
    h_ours, h_ref = np.asarray(out["hysteresis"][k]), np.asarray(yr.h)
    assert np.max(np.abs(h_ref)) > 0.1 * float(p.axles.spring.spring_friction[0])
    np.testing.assert_allclose(h_ours, h_ref, atol=1e-5 * np.max(np.abs(h_ref)))
