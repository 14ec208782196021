"""trackjax.metrics.vehicles: the quarter-car and tracked-vehicle metric kernels against a
hand calculation on sinusoids (whole periods after the settle time, so every RMS is
amplitude / sqrt(2) and every share of samples is a count of grid points), and against the
numbers of their callers (trackjax.montecarlo, optimize.objectives, the seed-001 sweep)."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.test_optimize import qc_problem  # noqa: F401  (shared fixture)
from trackjax import (
    ROAD_DX,
    InplaneModel,
    QuarterCar,
    inplane_preset,
    quarter_car_monte_carlo,
    quarter_car_preset,
    quarter_car_road,
    replace,
    simulate,
)
from trackjax.metrics import (
    DESIGN_STROKE_M,
    GROUSER_HEIGHT_M,
    absorbed_power_coefficient,
    wk_weighting,
)
from trackjax.metrics.vehicles import (
    ENGAGE_LENGTH_M,
    QUARTER_CAR_METRICS,
    QUARTER_CAR_OUTPUTS,
    TRACKED_METRICS,
    TRACKED_OUTPUTS,
    TRACKED_WHEEL_METRICS,
    quarter_car_metrics,
    tracked_metrics,
)

DT = 1e-3
F_HZ = 5.0  # 200 samples per period at DT
SETTLE = 0.5  # 500 samples dropped, then 4 whole periods
N = 500 + 4 * 200
T = DT * np.arange(N)
SIN = np.sin(2 * np.pi * F_HZ * T)
R2 = np.sqrt(2.0)


def test_quarter_car_metrics_hand_calculation():
    p = quarter_car_preset("seed003_truck", strut="model2")
    f_s = float(p.static_load())
    s_gas = float(p.strut.v0 / p.strut.a3)  # V0/A3 (seed 003 Table 1)
    amp_f, amp_a, amp_s, s_st = 1.98 * f_s, 1.5, 0.01, 0.002
    out = {"tire_force": jnp.asarray(f_s + amp_f * SIN), "body_acc": jnp.asarray(amp_a * SIN),
           "stroke_dyn": jnp.asarray(amp_s * SIN), "stroke": jnp.asarray(s_st + amp_s * SIN)}
    m = {k: float(v) for k, v in quarter_car_metrics(p, out, DT, SETTLE).items()}
    assert set(m) == set(QUARTER_CAR_METRICS)
    a_rms = amp_a / R2
    expect = {
        "dlc": amp_f / R2 / f_s,  # seed 003 eq. 18
        "dlc_ratio": 3 * amp_f / R2 / f_s,
        "body_acc_rms": a_rms,
        "body_acc_wk_rms": float(wk_weighting(F_HZ)) * a_rms,  # |Wk(5 Hz)| a_rms
        "absorbed_power": float(absorbed_power_coefficient(F_HZ)) * a_rms**2,  # K(f) a_rms^2
        "stroke_rms": amp_s / R2,
        "stroke_ratio": amp_s / R2 / (s_gas / 3),
        "gas_frac_min": 1 - (s_st + amp_s) / s_gas,
        "tire_force_min": f_s - amp_f,
        # F < 0.01 F_s <=> sin < -0.5: samples k = 117 .. 183 of each 200
        "lift_off_fraction": 67 / 200,
    }
    for k, v in expect.items():
        # a share of samples is the mean of a boolean: float32 in JAX
        rel = 1e-7 if k == "lift_off_fraction" else 1e-11
        assert m[k] == pytest.approx(v, rel=rel, abs=1e-14), k
    with pytest.raises(ValueError, match=r"settle = 2\.5 s; allowed: \[0, 1\.3\) s"):
        quarter_car_metrics(p, out, DT, 2.5)
    with pytest.raises(ValueError, match="outputs \\['stroke'\\] are missing"):
        quarter_car_metrics(p, {k: v for k, v in out.items() if k != "stroke"}, DT, SETTLE)


def test_tracked_metrics_hand_calculation():
    gap_amp = np.array([2e-3, 0.5e-3, 4e-3])  # wheel 2 the largest gap, wheels 0, 2 lift
    force_amp = np.array([3e3, 6e3, 5e3])
    load = np.array([40e3, 60e3, 45e3])  # F_ratio = 3 F/(sqrt2 L): the worst is wheel 2
    stroke_amp = np.array([0.02, 0.05, 0.03])
    s_st = np.array([0.10, 0.12, 0.11])
    jump, t0, t1, acc, drv = 0.004, 2e5, 1e4, 2.0, 1.2
    col = SIN[:, None]
    out = {"gap": gap_amp * col, "wheel_force_dyn": force_amp * col,
           "stroke_dyn": stroke_amp * col, "stroke": s_st + stroke_amp * col,
           "span_jump": jump * SIN, "tension": t0 + t1 * SIN, "hull_acc": acc * SIN,
           "driver_acc": drv * SIN}
    unit = SimpleNamespace(area=1e-3, v0=0.85e-3)
    m = tracked_metrics({k: jnp.asarray(v) for k, v in out.items()}, jnp.asarray(load), DT,
                        SETTLE, unit=unit)
    assert set(m) == set(TRACKED_METRICS) | set(TRACKED_WHEEL_METRICS) | {"gas_frac_min"}
    ratio = force_amp / R2 / (load / 3)
    worst = int(np.argmax(ratio))
    assert worst == 2
    d_rms, s_rms = gap_amp.max() / R2, stroke_amp.max() / R2
    expect = {
        "gap_rms": gap_amp / R2, "force_rms": force_amp / R2, "stroke_rms": stroke_amp / R2,
        # gap > 1 mm <=> sin > 1e-3 / amplitude: 2 mm: sin > 0.5, samples 17 .. 83 of 200;
        # 4 mm: sin > 0.25, angles (0.0804 pi, 0.9196 pi): samples 9 .. 91
        "lift": np.array([67 / 200, 0.0, 83 / 200]),
        "D_rms": d_rms, "D_ratio": d_rms / (GROUSER_HEIGHT_M / 3), "D_rms_front": gap_amp[0] / R2,
        "F_rms": force_amp[worst] / R2, "F_ratio": ratio.max(),
        "S_rms": s_rms, "S_ratio": s_rms / (DESIGN_STROKE_M / 3),
        "W_rms": jump / R2, "W_ratio": jump / R2 / (ENGAGE_LENGTH_M / 3),
        "F_D": t1 / R2,  # std of the tension (seed 001 sec. 4.3)
        "hull_acc_rms": acc / R2,
        "driver_wk_rms": float(wk_weighting(F_HZ)) * drv / R2,
        "driver_ap": float(absorbed_power_coefficient(F_HZ)) * (drv / R2) ** 2,
        "lift_fraction": 83 / 200, "peak_acc": acc,
        "gas_frac_min": np.min(1 - unit.area * (s_st + stroke_amp) / unit.v0),
    }
    for k, v in expect.items():
        rel = 1e-7 if k in ("lift", "lift_fraction") else 1e-11  # shares: float32 (above)
        np.testing.assert_allclose(np.asarray(m[k]), v, rtol=rel, atol=1e-14, err_msg=k)
    assert "gas_frac_min" not in tracked_metrics(
        {k: jnp.asarray(v) for k, v in out.items()}, jnp.asarray(load), DT, SETTLE)


def test_quarter_car_kernel_is_what_the_monte_carlo_returns():
    """trackjax.montecarlo's per-seed metrics are the kernel's on the same roads."""
    p = quarter_car_preset("seed003_truck", strut="model2")
    speed, duration, settle = 40 / 3.6, 2.0, 0.5
    mc = quarter_car_monte_carlo(p, "D", speed, n_seeds=2, seed=3, duration=duration, dt=DT,
                                 settle=settle)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)

    def one(k):
        road = quarter_car_road(k, "D", speed, duration, DT, dx=ROAD_DX,
                                contact_length=float(p.tire_contact_length),
                                tire_damping=float(p.tire_damping))
        o = simulate(QuarterCar(), p, road, DT, outputs=QUARTER_CAR_OUTPUTS).out
        return quarter_car_metrics(p, o, DT, settle)

    m = jax.jit(jax.vmap(one))(keys)
    assert set(mc) < set(m)
    for k, v in mc.items():
        np.testing.assert_allclose(np.asarray(m[k]), v, rtol=1e-12, atol=0, err_msg=k)


def test_optimize_objective_metrics_are_the_kernels(qc_problem):  # noqa: F811
    """optimize's per-run quarter-car metrics (the default study, tiny) are the kernel's."""
    pb = qc_problem
    u0 = pb.design.u0()
    p = pb.design.apply(pb.base, pb.design.x_of_u(jnp.asarray(u0)))

    def one(u):
        o = simulate(QuarterCar(), p, u, pb.sim.dt, outputs=QUARTER_CAR_OUTPUTS).out
        m = quarter_car_metrics(p, o, pb.sim.dt, pb.sim.settle)
        return jnp.stack([m[k] for k in pb.names])

    want = np.asarray(jax.jit(jax.vmap(one))(pb.inputs)).reshape(pb.metrics(u0).shape)
    np.testing.assert_allclose(pb.metrics(u0), want, rtol=1e-12, atol=0)


def test_tracked_kernel_reproduces_the_seed001_sweep():
    """The seed-001 sweep's per-seed (worst wheel) and per-wheel numbers are the kernel's
    on the same roads and design (trackjax.papers.seed001.evaluate)."""
    from trackjax.papers import seed001

    cfg = seed001.small_config(duration=1.0, settle=0.5, measured=False)
    pt = seed001.nominal_point("iso:E", 47.0)
    res = seed001.evaluate([pt], cfg)[0]
    base = inplane_preset(seed001.PRESET)
    prof = seed001.road_profiles("iso:E", cfg, seed001.road_length(cfg, base))
    u = seed001.road_inputs(base, prof, cfg, pt.speed_kmh)
    p = replace(base, {"suspension.unit.tube_diameter": pt.d_mm * 1e-3,
                       "suspension.unit.p0": pt.p0_mpa * 1e6,
                       "track.tension_pressure": pt.pt_mpa * 1e6})
    model = InplaneModel()

    def one(q, qdot):
        load = model.prepare(p).static.wheel_load
        o = simulate(model, p, type(u)(q, qdot), cfg.dt, outputs=TRACKED_OUTPUTS,
                     save_every=cfg.save_every).out
        return tracked_metrics(o, load, cfg.dt * cfg.save_every, cfg.settle,
                               unit=p.suspension.unit)

    m = {k: np.asarray(v) for k, v in jax.jit(jax.vmap(one))(u.q, u.qdot).items()}
    assert res["ok"].all()
    for k, v in res["seeds"].items():
        np.testing.assert_allclose(m[k], v, rtol=1e-12, atol=0, err_msg=k)
    for k, v in res["per_wheel"].items():
        np.testing.assert_allclose(m[k].mean(axis=0), v, rtol=1e-12, atol=0, err_msg=k)

