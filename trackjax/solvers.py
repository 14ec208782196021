"""Root solvers with implicit differentiation: Newton without gradient, then one live step.

Problem: find x*(p) with r(p, x*) = 0 for a residual ``r(params, x)`` (a force balance,
a pressure balance), and differentiate x* with respect to every array leaf of ``params``.

Method. ``n_steps`` Newton steps x_{k+1} = x_k - J_k^-1 r(p, x_k), J_k = dr/dx at x_k,
run on ``stop_gradient(params)`` from ``stop_gradient(x0)``: no derivative is traced
through them. Then one more step, live in ``params``, with x_n and the last Jacobian
J = J_{n-1} held constant::

    x+ = x_n - J^-1 r(p, x_n)

Its value is one more (chord) Newton step, which moves x_n by O(|r(p, x_n)|): below
working precision once x_n has converged. Its derivative, with x_n and J constants, is

    dx+/dp = -J^-1 dr/dp (p, x_n),

which at x_n = x*(p) is the implicit-function theorem's dx*/dp = -(dr/dx)^-1 dr/dp
(e.g. Krantz & Parks, The Implicit Function Theorem, Birkhauser 2002), exact up to the
error of J. This is the "one-step differentiation" of a superlinearly convergent
iteration (Bolte, Pauwels & Vaiter, One-step differentiation of iterative algorithms,
NeurIPS 2023): the derivative that jaxopt's implicit differentiation obtains with a
linear solve in the backward pass (Blondel et al., Efficient and modular implicit
differentiation, NeurIPS 2022), here by ordinary autodiff of one step, so that forward
and reverse mode, ``jit`` and ``vmap`` pass through unchanged. The
residual may close over other arrays (road heights, a fixed tension): derivatives with
respect to them flow through the live step in the same way.

Two Jacobians:

* :func:`newton_implicit` - a system of m equations, x of shape (m,). J is a central
  difference from one vmapped evaluation of r at the 2m points x +- h e_j (and at x), with
  h = 0.1 eps^(1/3) (eps the dtype's machine epsilon; 6e-7 in float64): the step that
  balances the truncation error O(h^2) against rounding O(eps/h) (Nocedal & Wright,
  Numerical Optimization, 2nd ed., Springer 2006, sec. 8.1); relative error about 1e-11
  against ``jax.jacfwd`` on the vehicle balances. One vmapped residual is cheaper to
  compile than ``jax.jacfwd`` through residuals that contain forward-mode derivatives
  themselves (the lever ratio of the trailing arm). The steps run in ``lax.fori_loop``.
* :func:`newton_implicit_elementwise` - independent scalar equations, one per element of
  x (any shape): the exact slope dr_i/dx_i by one ``jax.jvp``. The steps run in ``lax.fori_loop``.

Neither safeguards the step: they are for smooth residuals started inside the basin of
convergence (the vehicle balances start from a load-sharing guess, the unit's rest state
from the incompressible-oil value). A scalar root that needs a bracket to be found
safely (trackjax.vehicles.quarter_car.static_stroke) keeps its own bisection.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["newton_implicit", "newton_implicit_elementwise", "without_derivative"]

Residual = Callable[[Any, jax.Array], jax.Array]


def _check_steps(n_steps) -> None:
    if isinstance(n_steps, jax.Array):
        return  # a traced step count (e.g. one per iteration of an outer scan)
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps = {n_steps!r}; allowed: an integer >= 1 (Newton steps "
                         "before the differentiable one)")


def without_derivative(fn, *args):
    """``fn(*args)`` with a zero derivative whose iterations autodiff never traces.

    ``lax.stop_gradient`` on the inputs gives the same zero derivative, but jvp / linearize
    still trace the loop inside ``fn`` (its body holds the whole residual) to find that out;
    here ``fn`` is closure-converted (``jax.closure_convert``: closed-over float tracers
    become explicit arguments; integer or boolean tracers must be passed in ``args``, as
    closure_convert leaves them closed over) and wrapped in a ``jax.custom_jvp`` whose
    tangent is zero, so reverse mode adds nothing to trace (benchmarks/README.md,
    "Compile time").
    """
    conv, consts = jax.closure_convert(fn, *args)

    @jax.custom_jvp
    def frozen(consts, *a):
        return conv(*a, *consts)

    @frozen.defjvp
    def frozen_jvp(primals, tangents):
        out = frozen(*primals)
        return out, jax.tree_util.tree_map(jnp.zeros_like, out)

    return frozen(consts, *args)


def newton_implicit(residual: Residual, params, x0: jax.Array, n_steps: int) -> jax.Array:
    """Root x* of ``residual(params, x)`` for x of shape (m,), differentiable in params.

    ``n_steps`` (an int >= 1, or an integer array, e.g. traced) Newton steps with a
    central-difference Jacobian under stop_gradient, then one live step with the Jacobian
    held fixed (module docstring). x0: start, shape (m,) (no gradient is taken through
    it). Returns x*, shape (m,).
    """
    _check_steps(n_steps)
    m = x0.shape[0]
    h = 0.1 * float(jnp.finfo(x0.dtype).eps) ** (1.0 / 3.0)
    eye = h * jnp.eye(m, dtype=x0.dtype)
    p_ng = lax.stop_gradient(params)

    def step(_, carry):
        x, _ = carry
        # one vmapped residual at the 2m probes and at x itself (traced once)
        probes = jnp.concatenate([x[None, :] + eye, x[None, :] - eye, x[None, :]])
        r_all = jax.vmap(lambda xx: residual(p_ng, xx))(probes)
        jac = ((r_all[:m] - r_all[m:2 * m]) / (2.0 * h)).T
        return x - jnp.linalg.solve(jac, r_all[2 * m]), jac

    x0 = lax.stop_gradient(x0)
    # the Jacobian's start takes x0's batch dimension under vmap (+ 0 x0[0]), so that the
    # loop's batching rule does not trace the residual a second time
    jac0 = jnp.eye(m, dtype=x0.dtype) + 0 * x0[0]
    # the step count is an argument (an integer tracer may not be closed over)
    x, jac = without_derivative(lambda a, b, k: lax.fori_loop(0, k, step, (a, b)), x0, jac0,
                                jnp.asarray(n_steps))
    x, jac = lax.stop_gradient(x), lax.stop_gradient(jac)
    return x - jnp.linalg.solve(jac, residual(params, x))


def newton_implicit_elementwise(residual: Residual, params, x0: jax.Array,
                                n_steps: int) -> jax.Array:
    """Roots of independent scalar equations ``residual(params, x)[i] = 0`` in x[i].

    The residual must act elementwise (r_i depends on x_i only; any shape). ``n_steps``
    Newton steps with the exact slope dr_i/dx_i (``jax.jvp``) under stop_gradient, then
    one live step with the last slope held fixed (module docstring). Returns x*.
    """
    _check_steps(n_steps)
    p_ng = lax.stop_gradient(params)

    def step(x):
        r, slope = jax.jvp(lambda d: residual(p_ng, d), (x,), (jnp.ones_like(x),))
        return x - r / slope, slope

    x0 = lax.stop_gradient(x0)
    slope0 = jnp.ones_like(x0) + 0 * x0  # batched like x0 under vmap (see newton_implicit)
    x, slope = without_derivative(
        lambda a, b: lax.fori_loop(0, n_steps, lambda _, c: step(c[0]), (a, b)), x0, slope0)
    x, slope = lax.stop_gradient(x), lax.stop_gradient(slope)
    return x - residual(params, x) / slope
