"""Ride-safety and road-friendliness metrics: DLC, relative dynamic load, Table-1 criteria.

Every function takes 1-D time series of one instance (batch with ``jax.vmap``), is pure
``jax.numpy`` and is jit/vmap/grad-safe (square roots use the double-`where` trick).

1. Dynamic load coefficient (seed 003, eq. 18, after refs. [14-16] there)::

       DLC = F_T,RMS / F_s,   F_T,RMS = sqrt( mean_{n >= discard} (F_n - F_s)^2 ),

   F the vertical tyre (wheel-ground) force and F_s the static tyre load. Seed 003 calls
   F_T,RMS "the root mean square of the vertical dynamic tire force"; the dynamic part is taken
   here as F - F_s (not F - mean(F)). For a settled, stationary response without lift-off the
   two agree (mean(F) = F_s by static equilibrium); using F_s keeps any residual drift or
   incomplete settling visible in the metric instead of silently removing it, and makes DLC the
   RMS of the relative dynamic load below.

2. Relative dynamic load of a wheel (seed 001, section 2.1 (3))::

       r(t) = (F(t) - F_s) / F_s,

   and its RMS (= DLC) is required to stay below 1/3: "If the RMS of the ratio is more than
   1/3, the wheel load on the road will be negative" (Gaussian process, 3-sigma).

3. Seed 001 Table 1 ride-safety criteria, each "RMS value < (1/3) limit":

       D_rms  track-wheel gap          < (1/3) grouser (track-teeth) height, 58 mm (sec. 4.2)
       F_rms  wheel dynamic force      < (1/3) static load of the road wheel
       S_rms  actuation-cylinder stroke < (1/3) designed stroke, 0.20 m (Table 2, sec. 4.2)
       W_rms  track jumping quantity   < (1/3) effective engagement length between track and
                                         sprocket teeth (no value given in seed 001: an argument)

   ``one_third_ratio(value, limit) = value / (limit / 3)``: a ratio below 1 meets the
   criterion. F_rms is the RMS of F - F_s, so its ratio is 3 DLC.

4. Fluctuation of the track tensioning force, seed 001 section 4.3: the (population) standard
   deviation F_D = sqrt( mean (F - mean F)^2 ).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from trackjax._validate import check_positive
from trackjax.metrics.comfort import rms
from trackjax.metrics.signal import as_signal, check_discard, safe_sqrt

GROUSER_HEIGHT_M = 0.058  # track grouser (teeth) height, seed 001 sec. 4.2 [m]
DESIGN_STROKE_M = 0.20  # designed actuation-cylinder stroke, seed 001 Table 2 [m]
ONE_THIRD = 1.0 / 3.0  # Table 1: RMS limit as a fraction of the physical limit (3-sigma)


def dynamic_load_ratio(force, static_load):
    """Relative dynamic load r(t) = (F(t) - F_s) / F_s [-], shape (N,) (seed 001 sec. 2.1).

    force: vertical wheel/tyre force [N], positive in compression, shape (N,).
    static_load: static wheel load F_s [N], scalar > 0.
    """
    check_positive("static_load", static_load, "N")
    f = as_signal("force", force)
    return (f - static_load) / static_load


def dlc(tire_force, static_load, discard=0):
    """Dynamic load coefficient DLC = RMS(F - F_s) / F_s [-] (seed 003 eq. 18).

    tire_force: vertical tyre force [N], positive in compression, shape (N,).
    static_load: static tyre load F_s [N], scalar > 0.
    discard: number of initial samples skipped (settling), static int.
    """
    return rms(dynamic_load_ratio(tire_force, static_load), discard)


def rms_ratio(x, criterion, discard=0):
    """RMS(x[discard:]) / criterion [-]: below 1 means the RMS criterion is met.

    x: signal [unit], shape (N,). criterion: allowed RMS value [unit], scalar > 0.
    """
    check_positive("criterion", criterion)
    return rms(x, discard) / criterion


def one_third_ratio(rms_value, limit):
    """rms_value / (limit / 3) [-] for a seed-001 Table-1 criterion "RMS < (1/3) limit".

    rms_value: RMS of the evaluated quantity [unit]. limit: physical limit [unit] > 0.
    """
    check_positive("limit", limit)
    return jnp.asarray(rms_value) / (ONE_THIRD * limit)


class RideSafetyRatios(NamedTuple):
    """Seed 001 Table 1 value/criterion ratios [-]; each below 1 meets its criterion."""

    gap: jnp.ndarray  # D_rms / (grouser height / 3)
    wheel_force: jnp.ndarray  # F_rms / (static wheel load / 3)
    stroke: jnp.ndarray  # S_rms / (designed stroke / 3)
    jumping: jnp.ndarray  # W_rms / (track-sprocket engagement length / 3)


def one_third_criteria(
    gap_rms,
    wheel_force_rms,
    stroke_rms,
    jumping_rms,
    static_load,
    engage_length,
    grouser_height=GROUSER_HEIGHT_M,
    design_stroke=DESIGN_STROKE_M,
) -> RideSafetyRatios:
    """All four seed-001 Table-1 ratios at once (a NamedTuple, hence a pytree).

    gap_rms: RMS track-wheel gap D_rms [m]. wheel_force_rms: RMS wheel dynamic force F_rms =
    RMS(F - F_s) [N]. stroke_rms: RMS cylinder stroke S_rms [m]. jumping_rms: RMS track jumping
    W_rms [m]. static_load: static road-wheel load [N] > 0. engage_length: effective engagement
    length between track and sprocket teeth [m] > 0. grouser_height: [m] > 0, default 0.058
    (seed 001). design_stroke: [m] > 0, default 0.20 (seed 001 Table 2).
    """
    check_positive("static_load", static_load, "N")
    check_positive("engage_length", engage_length, "m")
    check_positive("grouser_height", grouser_height, "m")
    check_positive("design_stroke", design_stroke, "m")
    return RideSafetyRatios(
        gap=one_third_ratio(gap_rms, grouser_height),
        wheel_force=one_third_ratio(wheel_force_rms, static_load),
        stroke=one_third_ratio(stroke_rms, design_stroke),
        jumping=one_third_ratio(jumping_rms, engage_length),
    )


def stroke_rms(stroke, discard=0):
    """RMS actuation-cylinder stroke S_rms [m] (seed 001 Table 1).

    stroke: cylinder stroke measured from the static (equilibrium) position [m], shape (N,).
    discard: number of initial samples skipped (settling), static int.
    """
    return rms(as_signal("stroke", stroke), discard)


def std(x, discard=0):
    """Population standard deviation of x[discard:] [unit of x], e.g. F_D of the track
    tensioning force (seed 001 sec. 4.3)."""
    x = as_signal("x", x)
    d = check_discard(discard, x.shape[0])
    x = x[d:]
    return safe_sqrt(jnp.mean((x - jnp.mean(x)) ** 2))
