"""One metrics kernel per vehicle: the scalar ride metrics of one simulated run.

Each kernel takes the output dict of one ``trackjax.simulate`` run (one instance; batch
with ``jax.vmap``), is pure ``jax.numpy`` and jit/vmap/grad-safe. The first ``settle``
seconds (``k0 = round(settle / dt)`` samples) are discarded as start-up transient. The
metrics themselves are those of trackjax/metrics/comfort.py and safety.py; their equations
and sources are there. The simulation must save the outputs named in
``QUARTER_CAR_OUTPUTS`` / ``TRACKED_OUTPUTS``.

Quarter car with an HPS strut (trackjax/vehicles/quarter_car.py), :func:`quarter_car_metrics`:

    dlc               = RMS(F_t - F_s) / F_s,  F_s = (m_a + m_b) g     (seed 003 eq. 18)
    dlc_ratio         = 3 dlc: the one-third criterion F_rms < F_s / 3 (seed 001 sec. 2.1)
    body_acc_rms      = RMS(z_b'')                                      (ISO 2631-1 eq. 1)
    body_acc_wk_rms   = RMS of the Wk-weighted z_b''                    (ISO 2631-1 Annex A)
    absorbed_power    = mean absorbed power of z_b'' [W]                (Lee-Pradko, TACOM)
    stroke_rms        = RMS(s - s_st) [m]
    stroke_ratio      = stroke_rms / (s_gas / 3)
    gas_frac_min      = 1 - max_t s / s_gas: the smallest gas volume over the whole run as a
                        fraction of its volume at the reference stroke (V = V0 - A s)
    tire_force_min    = min F_t [N]
    lift_off_fraction = share of the samples with F_t < LIFT_OFF_LOAD F_s

s_gas is the strut's usable stroke, the compression at which its gas volume vanishes:
V0/A3 for the seed-003 strut (Seed003Strut, Table 1: 0.1 m), V0/A2 for the consistent
strut (ConsistentStrut, whose gas sits above the rod).

In-plane tracked vehicle (trackjax/vehicles/inplane.py, with the track), per road wheel i
and for the vehicle (seed 001 Table 1 criteria "RMS < limit / 3"), :func:`tracked_metrics`:

    gap_rms_i      = RMS D_i, track-wheel gap [m]
    force_rms_i    = RMS(F_i - F_st,i), dynamic wheel force [N]
    stroke_rms_i   = RMS(s_i - s_st,i) [m];  stroke_abs_rms_i = RMS s_i (from full extension)
    lift_i         = share of the samples with D_i > LIFT_GAP_M
    D_rms  = max_i gap_rms_i,      D_ratio = D_rms / (GROUSER_HEIGHT_M / 3)   (58 mm, sec. 4.2)
    F_ratio = max_i force_rms_i / (F_st,i / 3),  F_rms = force_rms_i of that wheel
    S_rms  = max_i stroke_rms_i,   S_ratio = S_rms / (DESIGN_STROKE_M / 3)    (200 mm, Table 2)
    S_abs_rms = max_i stroke_abs_rms_i,  D_rms_front = gap_rms_0 (the front wheel)
    W_rms  = RMS W, jumping of the sprocket-side span [m],
             W_ratio = W_rms / (ENGAGE_LENGTH_M / 3)
    F_D    = sqrt(mean (T - mean T)^2), fluctuation of the track tension    (seed 001 sec. 4.3)
    hull_acc_rms = RMS of the hull acceleration at the CG [m/s^2]
    driver_wk_rms, driver_ap = Wk-weighted RMS [m/s^2] and absorbed power [W] at the driver
    lift_fraction = max_i lift_i
    peak_acc = max_t |hull acceleration| over the whole run (divergence guard: DIVERGED_ACC)
    gas_frac_min = min_i (1 - A max_t s_i / V0), the smallest accumulator gas volume as a
                   fraction of V0 (only with ``unit``, an HPS suspension)

``max`` over wheels is differentiable almost everywhere (the gradient is the worst wheel's).
Seed 001 does not give the track-sprocket engagement length of the W criterion:
ENGAGE_LENGTH_M = 50 mm is our choice (the tooth engagement depth of a tank sprocket is
about 40-60 mm).
"""

from __future__ import annotations

import jax.numpy as jnp

from trackjax.hydraulics.strut import Seed003Strut
from trackjax.metrics.comfort import absorbed_power, rms, wk_weighted_rms
from trackjax.metrics.safety import DESIGN_STROKE_M, GROUSER_HEIGHT_M, dlc

__all__ = ["quarter_car_metrics", "tracked_metrics", "usable_stroke", "QUARTER_CAR_OUTPUTS",
           "TRACKED_OUTPUTS",
           "QUARTER_CAR_METRICS", "TRACKED_METRICS", "TRACKED_WHEEL_METRICS", "LIFT_OFF_LOAD",
           "LIFT_GAP_M", "ENGAGE_LENGTH_M", "DIVERGED_ACC"]

LIFT_OFF_LOAD = 0.01
"""Tyre load, as a fraction of the static load, below which a sample counts as off the road
(the unilateral tyre's smoothed force never reaches exactly zero) [-]."""
LIFT_GAP_M = 1e-3
"""Track-wheel gap above which a road wheel counts as lifted off the track [m]."""
ENGAGE_LENGTH_M = 0.05
"""Track-sprocket effective engagement length of the W criterion [m] (our choice, module doc)."""
DIVERGED_ACC = 1000.0
"""Hull peak acceleration beyond which a tracked-vehicle run is called diverged [m/s^2]."""

QUARTER_CAR_OUTPUTS = ("tire_force", "body_acc", "stroke", "stroke_dyn")
TRACKED_OUTPUTS = ("gap", "wheel_force_dyn", "stroke", "stroke_dyn", "span_jump", "tension",
                   "hull_acc", "driver_acc")
QUARTER_CAR_METRICS = ("dlc", "dlc_ratio", "body_acc_rms", "body_acc_wk_rms", "absorbed_power",
                       "stroke_rms", "stroke_ratio", "gas_frac_min", "tire_force_min",
                       "lift_off_fraction")
TRACKED_WHEEL_METRICS = ("gap_rms", "force_rms", "stroke_rms", "stroke_abs_rms", "lift")
TRACKED_METRICS = ("D_rms", "D_ratio", "D_rms_front", "F_rms", "F_ratio", "S_rms", "S_ratio",
                   "S_abs_rms", "W_rms", "W_ratio", "F_D", "hull_acc_rms", "driver_wk_rms",
                   "driver_ap", "lift_fraction", "peak_acc")


def _settle_samples(out, names, dt, settle):
    missing = [k for k in names if k not in out]
    if missing:
        raise ValueError(f"outputs {missing} are missing; allowed: a simulate(...).out that "
                         f"holds {', '.join(names)}")
    if not dt > 0:
        raise ValueError(f"dt = {dt!r} s; allowed: > 0 (the output sample step)")
    n = out[names[0]].shape[0]
    k0 = int(round(settle / dt))
    if not (settle >= 0 and k0 < n):
        raise ValueError(f"settle = {settle!r} s; allowed: [0, {n * dt:g}) s (the record "
                         f"holds {n} samples every {dt:g} s)")
    return k0


def usable_stroke(strut):
    """Compression at which the strut's gas volume vanishes [m]: V0/A3 (Seed003Strut),
    V0/A2 (ConsistentStrut)."""
    return strut.v0 / strut.a3 if isinstance(strut, Seed003Strut) else strut.v0 / strut.a2


def quarter_car_metrics(params, out, dt, settle) -> dict:
    """Scalar metrics of one quarter-car run (module doc), dict of QUARTER_CAR_METRICS.

    params: the QuarterCarParams of the run; out: ``simulate(QuarterCar(), params, ...).out``
    holding QUARTER_CAR_OUTPUTS, each (N,); dt: sample step [s]; settle: start-up time
    discarded [s], static.
    """
    k0 = _settle_samples(out, QUARTER_CAR_OUTPUTS, dt, settle)
    acc = out["body_acc"][k0:]
    tire = out["tire_force"][k0:]
    static = params.static_load()
    s_gas = usable_stroke(params.strut)
    d = dlc(tire, static)
    s_rms = rms(out["stroke_dyn"][k0:])
    return {
        "dlc": d,
        "dlc_ratio": 3.0 * d,
        "body_acc_rms": rms(acc),
        "body_acc_wk_rms": wk_weighted_rms(acc, dt),
        "absorbed_power": absorbed_power(acc, dt),
        "stroke_rms": s_rms,
        "stroke_ratio": s_rms / (s_gas / 3.0),
        "gas_frac_min": 1.0 - jnp.max(out["stroke"]) / s_gas,
        "tire_force_min": jnp.min(tire),
        "lift_off_fraction": jnp.mean(tire < LIFT_OFF_LOAD * static),
    }


def tracked_metrics(out, static_load, dt, settle, unit=None) -> dict:
    """Per-wheel and vehicle metrics of one in-plane tracked-vehicle run (module doc).

    out: ``simulate(InplaneModel(), params, ..., save_every=k).out`` holding TRACKED_OUTPUTS
    (per-wheel signals (N, n_wheels), hull / track signals (N,)); static_load: level-ground
    static wheel loads F_st [N], (n_wheels,) (``model.prepare(params).static.wheel_load``);
    dt: output sample step [s] (the integration step times save_every); settle: start-up
    time discarded [s], static; unit: the HPS unit (``params.suspension.unit``) for
    gas_frac_min, None to leave it out.

    Returns TRACKED_WHEEL_METRICS ((n_wheels,) arrays), TRACKED_METRICS (scalars) and
    gas_frac_min when ``unit`` is given.
    """
    k0 = _settle_samples(out, TRACKED_OUTPUTS, dt, settle)

    def rms0(x):
        return jnp.sqrt(jnp.mean(x[k0:] ** 2, axis=0))

    gap, force, stroke = rms0(out["gap"]), rms0(out["wheel_force_dyn"]), rms0(out["stroke_dyn"])
    stroke_abs = rms0(out["stroke"])
    lift = jnp.mean(out["gap"][k0:] > LIFT_GAP_M, axis=0)
    ratio = force / (static_load / 3.0)
    worst = jnp.argmax(ratio)
    w = rms0(out["span_jump"])
    tension = out["tension"][k0:]
    d_rms, s_rms = jnp.max(gap), jnp.max(stroke)
    m = {
        "gap_rms": gap, "force_rms": force, "stroke_rms": stroke, "stroke_abs_rms": stroke_abs,
        "lift": lift,
        "D_rms": d_rms, "D_ratio": d_rms / (GROUSER_HEIGHT_M / 3.0), "D_rms_front": gap[0],
        "F_rms": force[worst], "F_ratio": jnp.max(ratio),
        "S_rms": s_rms, "S_ratio": s_rms / (DESIGN_STROKE_M / 3.0),
        "S_abs_rms": jnp.max(stroke_abs),
        "W_rms": w, "W_ratio": w / (ENGAGE_LENGTH_M / 3.0),
        "F_D": jnp.sqrt(jnp.mean((tension - jnp.mean(tension)) ** 2)),
        "hull_acc_rms": rms0(out["hull_acc"]),
        "driver_wk_rms": wk_weighted_rms(out["driver_acc"], dt, k0),
        "driver_ap": absorbed_power(out["driver_acc"], dt, k0),
        "lift_fraction": jnp.max(lift),
        "peak_acc": jnp.max(jnp.abs(out["hull_acc"])),
    }
    if unit is not None:
        m["gas_frac_min"] = jnp.min(1.0 - unit.area * jnp.max(out["stroke"], axis=0) / unit.v0)
    return m
