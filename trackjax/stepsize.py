"""Step-size safety of the fixed-step integrators: stability limit and accuracy estimate.

A model linearised about a state y* (with the input held at u*) is y' = J (y - y*) + ...,
J = d(vector_field)/dy. A fixed-step Runge-Kutta method applied to y' = lambda y
multiplies each step by its stability function R(z), z = lambda dt (Hairer & Wanner,
*Solving ODEs II*, sec. IV.2)::

    RK4:   R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
    Heun:  R(z) = 1 + z + z^2/2
    Euler: R(z) = 1 + z

and the step is stable for that mode when |R(z)| <= 1. For RK4 the stability region
reaches z = -2.785 on the real axis and |z| = 2.828 on the imaginary axis.
:func:`max_stable_dt` finds the largest dt for which every eigenvalue of J lies in the
region (bisection on dt, the region being star-shaped about 0 along each ray that
points into the left half plane; an eigenvalue with Re(lambda) > 0 is an unstable
mode of the model itself and limits nothing).

Accuracy estimate: for an oscillatory mode lambda = i omega the RK4 step has a phase
error of (omega dt)^5/120 and an amplitude loss of (omega dt)^6/144 (Taylor expansion of
R(i x) against exp(i x), x = omega dt; Butcher 2008, *Numerical Methods for ODEs*,
sec. 23), i.e. per period of that mode a phase error of x^4/120 of the period and an
amplitude loss of 2 pi x^5/144. :func:`check_step` warns (:class:`StepSizeWarning`)
above ``ACCURACY_LIMIT`` = 0.6 (phase 0.1 % of a period, amplitude 0.34 % per period)
and raises ``ValueError`` beyond the stability limit, naming dt and the limit.

Where it is linearised: at the model's static equilibrium ``initial_state`` and at the
extra states a model lists in ``linearisation_states(prepared, y0)`` (e.g. the strut
pressed onto its bump or rebound stop, where the stop stiffness sets the fastest mode).
"""

from __future__ import annotations

import math
import warnings
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from trackjax._validate import check_choice, check_positive
from trackjax.protocols import prepare_and_start

__all__ = ["StepSizeWarning", "ACCURACY_LIMIT", "linear_eigenvalues", "max_stable_dt",
           "step_report", "check_step"]

ACCURACY_LIMIT = 0.6
"""Largest |lambda| dt accepted without a :class:`StepSizeWarning` (module doc)."""

_R = {
    "rk4": lambda z: 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24,
    "heun": lambda z: 1 + z + z**2 / 2,
    "euler": lambda z: 1 + z,
}


class StepSizeWarning(UserWarning):
    """dt is stable but above the accuracy estimate of the fastest mode."""


def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def linear_eigenvalues(model, params, inputs, states=None) -> dict:
    """Eigenvalues of the model's Jacobian at its static state and its extra states.

    inputs: any input grid of the model (only the first sample is used).
    states: None (static equilibrium + ``model.linearisation_states``) or a dict
      {label: state}. Returns {label: complex eigenvalues (numpy)}.
    """
    u0 = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[0], inputs)
    first = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[:1], inputs)  # one shape for all
    if states is None:
        prepared, y0 = _prepare_and_start(model, params, first)
        states = {"static equilibrium": y0}
        states.update(model.linearisation_states(prepared, y0))
    else:
        prepared = _prepare(model, params)
    flats = jnp.stack([ravel_pytree(y)[0] for y in states.values()])
    template = next(iter(states.values()))
    jac = np.asarray(_jacobians(model, template, flats, prepared, u0), dtype=float)
    return {label: np.linalg.eigvals(j) for label, j in zip(states, jac, strict=True)}


# module-level programs with the model static: a second check of the same model object
# (and shapes) reuses the compiled code
@partial(jax.jit, static_argnums=0)
def _prepare(model, params):
    return model.prepare(params)


@partial(jax.jit, static_argnums=0)
def _prepare_and_start(model, params, inputs):
    return prepare_and_start(model, params, inputs)  # one static solve where offered


@partial(jax.jit, static_argnums=0)
def _jacobians(model, template, flats, prepared, u0):
    unravel = ravel_pytree(template)[1]  # the state's structure (traced template: no retrace)

    def f(v):
        return ravel_pytree(model.vector_field(0.0, unravel(v), (prepared, u0)))[0]

    return jax.vmap(jax.jacfwd(f))(flats)


def max_stable_dt(eigenvalues, method: str = "rk4") -> float:
    """Largest dt [s] with |R(lambda dt)| <= 1 for every eigenvalue with Re <= 0 (inf if none)."""
    check_choice("method", method, tuple(_R))
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    lam = lam[(lam.real <= 0) & (np.abs(lam) > 0)]
    if lam.size == 0:
        return math.inf
    r = _R[method]
    limit = math.inf
    for lm in lam:
        hi = 4.0 / abs(lm)  # beyond every region above along any ray
        if abs(r(hi * lm)) <= 1.0:
            continue  # (a ray inside the region up to |z| = 4: no limit from this mode)
        lo = 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if abs(r(mid * lm)) <= 1.0:
                lo = mid
            else:
                hi = mid
        limit = min(limit, lo)
    return limit


_REPORTS: dict = {}
_REPORTS_MAX = 64


def _report_key(model, params, inputs, method):
    """Hashable key of a concrete check: the model (hashable, equal by configuration),
    the method, and the parameter and input values."""
    u0 = jax.tree_util.tree_map(lambda a: np.asarray(a)[0], inputs)
    leaves, tree = jax.tree_util.tree_flatten((params, u0))
    return (model, method, str(tree),
            tuple(np.asarray(x).tobytes() + str(np.asarray(x).dtype).encode() for x in leaves))


def step_report(model, params, inputs, method: str = "rk4") -> dict:
    """Stability limit and accuracy estimate: dict with ``dt_stable`` [s], ``dt_accurate``
    [s] (|lambda| dt = ACCURACY_LIMIT for the fastest mode), ``lambda_max`` [1/s] and
    ``where`` (the linearisation state of the fastest mode)."""
    eig = linear_eigenvalues(model, params, inputs)
    stable, lam_max, where = math.inf, 0.0, None
    for label, lam in eig.items():
        lam = lam[lam.real <= 0]
        s = max_stable_dt(lam, method)
        stable = min(stable, s)
        m = float(np.max(np.abs(lam))) if lam.size else 0.0
        if m > lam_max:
            lam_max, where = m, label
    accurate = ACCURACY_LIMIT / lam_max if lam_max > 0 else math.inf
    return {"dt_stable": stable, "dt_accurate": accurate, "lambda_max": lam_max,
            "where": where}


def check_step(model, params, inputs, dt: float, method: str = "rk4") -> dict | None:
    """Refuse a dt beyond the stability limit (ValueError), warn above the accuracy estimate.

    Runs only on concrete parameters and inputs (it is a boundary check: under ``jit``
    or ``vmap`` it returns None and checks nothing). Returns :func:`step_report`'s dict.
    """
    check_positive("dt", dt, "s")
    if not (_is_concrete(params) and _is_concrete(inputs)):
        return None
    key = _report_key(model, params, inputs, method)
    rep = _REPORTS.get(key)
    if rep is None:
        rep = step_report(model, params, inputs, method)
        if len(_REPORTS) >= _REPORTS_MAX:
            _REPORTS.pop(next(iter(_REPORTS)))
        _REPORTS[key] = rep
    if dt > rep["dt_stable"]:
        raise ValueError(
            f"dt = {dt:g} s is beyond the {method.upper()} stability limit "
            f"{rep['dt_stable']:.4g} s of the model's fastest mode (|lambda| = "
            f"{rep['lambda_max']:.4g} 1/s, linearised at the {rep['where']}); allowed: "
            f"dt <= {rep['dt_stable']:.4g} s (accurate below {rep['dt_accurate']:.3g} s)")
    if dt > rep["dt_accurate"]:
        warnings.warn(
            f"dt = {dt:g} s is stable but coarse for the model's fastest mode (|lambda| dt = "
            f"{dt * rep['lambda_max']:.2f} > {ACCURACY_LIMIT}, linearised at the "
            f"{rep['where']}); results may depend on dt: use dt <= {rep['dt_accurate']:.3g} s",
            StepSizeWarning, stacklevel=2)
    return rep
