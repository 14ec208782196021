"""Monte Carlo over ISO 8608 road seeds for the quarter car (one `jit(vmap(...))` call).

One road seed = one ``jax.random`` key -> one random profile (seed 003 eq. 17 by
default, or the spectral synthesis of seed 001 eq. 8) on nodes every ``road_dx`` (default
trackjax.road.ROAD_DX = 0.05 m), seen through the tyre's contact patch
(``params.tire_contact_length``, trackjax.road E8/E9) -> one simulation -> scalar
metrics. ``jax.vmap`` over the keys gives the whole batch in one compiled call. The road
does not depend on ``dt`` (``road_grid="half_step"`` samples it at v dt / 2, a road that
does depend on dt, for comparison; it warns with trackjax.road.StepDependentRoadWarning).
Common random numbers: the same ``seed`` gives the same roads for every parameter set,
so paired differences (Model 2 vs Model 1, design A vs B) have low variance.

Metrics per seed (``MONTE_CARLO_METRICS``, after discarding ``settle`` seconds of
start-up transient; the kernel trackjax.metrics.vehicles.quarter_car_metrics, whose
docstring has the equations): ``dlc`` (seed 003 eq. 18), ``body_acc_rms``,
``body_acc_wk_rms`` (ISO 2631-1 Wk), ``absorbed_power`` [W] (vertical, Lee-Pradko),
``stroke_rms`` (about the static stroke), ``tire_force_min`` [N] (negative only with
``tire_lift_off = False``: seed 003's linear tyre pulls, where a real wheel leaves the
road) and ``lift_off_fraction`` [-], the fraction of the samples with a tyre load below
``trackjax.metrics.vehicles.LIFT_OFF_LOAD`` = 1 % of the static load (the unilateral tyre's
smoothed force never reaches exactly zero).

Summaries: mean and the 95 % confidence interval of the mean (mean +- t_{0.975, n-1}
s/sqrt(n), Student t quantile from scipy.stats.t), and the 2.5-97.5 % spread of the seeds.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import scipy.stats

from trackjax._validate import check_choice, check_positive
from trackjax.metrics.vehicles import QUARTER_CAR_OUTPUTS, quarter_car_metrics
from trackjax.road import ROAD_DX, ROAD_GRIDS, ROAD_METHODS, RoadInput, quarter_car_road
from trackjax.simulate import simulate
from trackjax.stepsize import check_step
from trackjax.vehicles.quarter_car import QuarterCar

__all__ = ["quarter_car_road_metrics", "quarter_car_monte_carlo", "summarize", "ROAD_METHODS",
           "MONTE_CARLO_METRICS"]

_MODEL = QuarterCar()
MONTE_CARLO_METRICS = ("dlc", "body_acc_rms", "body_acc_wk_rms", "absorbed_power", "stroke_rms",
                       "tire_force_min", "lift_off_fraction")


def _check_run(speed, duration, dt, settle):
    check_positive("speed", speed, "m/s")
    check_positive("duration", duration, "s")
    check_positive("dt", dt, "s")
    if not 0 <= settle < duration:
        raise ValueError(f"settle = {settle} s; allowed range: [0, duration = {duration}) s")


def _static_length(value):
    if isinstance(value, jax.core.Tracer):
        raise TypeError("params.tire_contact_length is traced; allowed: a concrete number "
                        "(it sets the contact filter's window), or pass contact_length = l_c "
                        "[m] explicitly")
    return float(value)


def quarter_car_road_metrics(params, key, road_class: str, speed: float, *, duration=60.0,
                             dt=1e-3, settle=5.0, road_method="filtered_noise",
                             road_dx=ROAD_DX, road_grid="fixed", contact_length=None,
                             checkpoint_chunk=None, dtype=None):
    """Scalar ride metrics of one quarter-car run on one random road (one key).

    The road is ``trackjax.road.quarter_car_road(key, road_class, speed, duration, dt,
    dx=road_dx, contact_length=..., method=road_method, grid=road_grid)``.
    ``contact_length`` [m] (static): None takes ``params.tire_contact_length`` (which must
    then be concrete, not traced). ``dtype`` (None, jnp.float32 or jnp.float64) sets the
    precision of the simulation (the road is generated in the default precision, then
    cast).
    """
    if contact_length is None:
        contact_length = _static_length(params.tire_contact_length)
    return _road_metrics(params, key, road_class, speed, duration, dt, settle, road_method,
                         road_dx, road_grid, contact_length, params.tire_damping,
                         checkpoint_chunk, dtype)


def _road_metrics(params, key, road_class, speed, duration, dt, settle, road_method, road_dx,
                  road_grid, contact_length, tire_damping, checkpoint_chunk=None, dtype=None):
    road = quarter_car_road(key, road_class, speed, duration, dt, dx=road_dx,
                            contact_length=contact_length, method=road_method, grid=road_grid,
                            tire_damping=tire_damping)
    out = simulate(_MODEL, params, road, dt, outputs=QUARTER_CAR_OUTPUTS,
                   checkpoint_chunk=checkpoint_chunk, dtype=dtype).out
    m = quarter_car_metrics(params, out, dt, settle)
    return {k: m[k] for k in MONTE_CARLO_METRICS}


def quarter_car_monte_carlo(params, road_class: str = "C", speed: float = 40 / 3.6,
                            n_seeds: int = 16, *, seed: int = 0, duration=60.0, dt=1e-3,
                            settle=5.0, road_method="filtered_noise", road_dx=ROAD_DX,
                            road_grid="fixed"):
    """Metrics for ``n_seeds`` random roads in one ``jit(vmap)`` call: dict of (n_seeds,) arrays.

    Seed i's road is the same for every ``dt`` and every parameter set (common random
    numbers); ``road_dx`` [m] is its node spacing, ``road_grid`` "fixed" or the dt-dependent
    "half_step" (trackjax.road.quarter_car_road). ``params`` must be concrete.
    """
    _check_run(speed, duration, dt, settle)
    check_choice("road_method", road_method, ROAD_METHODS)
    check_choice("road_grid", road_grid, ROAD_GRIDS)
    check_positive("road_dx", road_dx, "m")
    if int(n_seeds) != n_seeds or n_seeds < 1:
        raise ValueError(f"n_seeds = {n_seeds!r}; allowed: integer >= 1")
    flat = jnp.zeros(3, dtype=jnp.result_type(float))
    check_step(_MODEL, params, RoadInput(q=flat, qdot=flat), dt)  # the boundary dt check
    keys = jax.random.split(jax.random.PRNGKey(seed), int(n_seeds))
    contact_length = _static_length(params.tire_contact_length)
    tire_damping = float(params.tire_damping)  # concrete here: the half-step grid's warning

    def one(p, k):
        return _road_metrics(p, k, road_class, speed, duration, dt, settle, road_method,
                             road_dx, road_grid, contact_length, tire_damping)

    res = jax.jit(jax.vmap(one, in_axes=(None, 0)))(params, keys)
    out = {k: np.asarray(v) for k, v in res.items()}
    for k, v in out.items():
        if not np.all(np.isfinite(v)):
            raise FloatingPointError(f"non-finite {k} in the Monte Carlo result (seeds "
                                     f"{np.flatnonzero(~np.isfinite(v)).tolist()})")
    return out


def summarize(samples) -> dict:
    """mean, 95 % CI of the mean (Student t), 2.5/97.5 % spread, n of a 1-D sample."""
    x = np.asarray(samples, dtype=float)
    n = x.size
    mean = float(np.mean(x))
    if n > 1:
        half = float(scipy.stats.t.ppf(0.975, n - 1)) * float(np.std(x, ddof=1)) / math.sqrt(n)
    else:
        half = float("nan")
    return {
        "mean": mean,
        "ci95": (mean - half, mean + half) if n > 1 else None,
        "spread95": (float(np.percentile(x, 2.5)), float(np.percentile(x, 97.5))),
        "n": n,
    }
