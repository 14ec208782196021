"""Adaptive and stiff reference solves of every trackjax model, through diffrax.

:func:`simulate_adaptive` integrates the same ``Model`` (trackjax.protocols) as the
fixed-step loop :func:`trackjax.simulate.simulate`, from the same stored inputs, and saves
on the same grid, so the two compare sample by sample. It is the reference for checking
the fixed-step RK4 (its error against dt) and the solver for stiff events (a strut on its
end stop), not the production loop: on the quarter car over an ISO road, RK4 at 0.5 ms
reaches the accuracy of Tsit5 at rtol 1e-8 about 5x faster (benchmarks/README.md,
"Adaptive reference solves"; the road's kinks make the adaptive pairs reject about half
of their step attempts).

Equations. The model's ODE ``y' = f(t, y, (prepare(params), u(t)))`` on [t0, t0 + N dt],
y(t0) = y0, with u(t) the continuous interpolant (below) of the samples stored on the
half-step grid t_j = t0 + j h, h = dt/2, j = 0 .. 2N (the layout of trackjax.simulate).

Solvers (``method``), all embedded Runge-Kutta pairs with local extrapolation:

* ``"tsit5"``: Tsitouras' explicit 5(4) pair, 7 stages, FSAL (Tsitouras 2011, Comput.
  Math. Appl. 62(2), 770-775); the default.
* ``"dopri5"``: Dormand-Prince explicit 5(4), 7 stages, FSAL (Dormand & Prince 1980,
  J. Comput. Appl. Math. 6(1), 19-26).
* ``"dopri8"``: Dormand-Prince explicit 8(7), 14 stages (Prince & Dormand 1981, J.
  Comput. Appl. Math. 7(1), 67-75).
* ``"kvaerno5"``: Kvaerno's ESDIRK 5(4), 7 stages, L-stable, for stiff problems
  (Kvaerno 2004, BIT 44(3), 489-502); each implicit stage
  ``k_i = f(t_n + c_i H, y_n + H sum_j a_ij k_j)`` is solved by full Newton iterations
  (optimistix.Newton, Jacobian df/dy re-formed at every iteration, at most 10, the
  controller's rtol/atol as its tolerance). diffrax's default root finder, VeryChord
  (Jacobian frozen at the step start), took 3-5x more step attempts on the quarter car
  against its end stops (the stop law's stiffness changes by orders of magnitude within
  a few smoothing widths), and once exhausted 200 000 steps in 0.5 s of a run.

Step-size control: diffrax's PIDController (Hairer, Norsett & Wanner 1993, *Solving
ODEs I*, sec. II.4; Soederlind 2003, Numer. Algorithms 31, 281-310). A step of size H
is accepted when the weighted RMS norm of the embedded error estimate e satisfies
``||e / (atol + rtol max(|y_n|, |y_n+1|))||_RMS <= 1`` and the next step is
``H (1/err_n)^(beta_1/k) (1/err_n-1)^(beta_2/k) ...`` (k = order + 1, beta from pcoeff,
icoeff). Defaults: an I controller (pcoeff = 0, icoeff = 1) for the explicit pairs, the
PI controller pcoeff = 0.3, icoeff = 0.4 for Kvaerno5 (diffrax's suggestion for mildly
stiff problems with a rough error estimate). The initial step is Hairer's estimate
(``dt0 = None``) or given. ``rtol``/``atol`` apply to every state component in SI units
(m, m/s, Pa, m^3, K): the defaults rtol = 1e-8, atol = 1e-10 resolve displacements to
0.1 nm; pressures (~1e6 Pa) are then controlled by rtol alone.

Input interpolant (``interpolation``). Every input leaf y (shape (2N+1, ...)) is
interpolated on its own, between knots t_j and t_j+1 with tau = (t - t_j)/h::

    "hermite":  u(t) = h00(tau) y_j + h10(tau) d_j + h01(tau) y_j+1 + h11(tau) d_j+1
                h00 = 2 tau^3 - 3 tau^2 + 1, h10 = tau^3 - 2 tau^2 + tau,
                h01 = -2 tau^3 + 3 tau^2,    h11 = tau^3 - tau^2
                d_j = h y'(t_j) estimated by the fourth-order central difference
                (y_j-2 - 8 y_j-1 + 8 y_j+1 - y_j+2)/12, at the two first and last
                knots by the fourth-order one-sided differences
                d_0 = (-25 y_0 + 48 y_1 - 36 y_2 + 16 y_3 - 3 y_4)/12,
                d_1 = (-3 y_0 - 10 y_1 + 18 y_2 - 6 y_3 + y_4)/12 (mirrored at the end)
    "linear":   u(t) = (1 - tau) y_j + tau y_j+1

(cubic Hermite interpolation, e.g. Fritsch & Carlson 1980, SIAM J. Numer. Anal. 17(2);
finite-difference weights from Fornberg 1988, Math. Comp. 51, 699-706). Both pass
through every stored sample, so RK4 at the stored dt (whose stages read only samples)
integrates exactly the ODE driven by this u(t): the difference between the two solves is
RK4's truncation error alone. "hermite" is C1 with interpolation error O(h^4) max|y''''|
on smooth inputs (fourth order, as RK4); "linear" is C0 and second order, O(h^2)
max|y''|/8, and its kinks at every knot cost the adaptive solver small steps. Each leaf is
interpolated independently: a RoadInput's ``qdot`` is not forced to equal dq/dt of the
interpolated ``q`` (trackjax.road's ``qdot`` is itself only O(dx^2) close to dq/dt). Past
the last knot (Kvaerno5 evaluates its stages slightly beyond t1) the last piece is
extended. A road that is only piecewise linear in x (trackjax.road, E7) is as smooth as
its samples allow; the interpolant then rounds its kinks over one half-step.

Streamed inputs (:class:`trackjax.simulate.InputStream`) are not supported: they exist
to avoid storing the input grid, which a continuous interpolant needs; they stay
fixed-step.

Transforms. Pure JAX: ``jit``, ``vmap`` over params and inputs (a batch runs in lock step:
every instance takes the steps of the hardest one) and reverse mode through diffrax's
RecursiveCheckpointAdjoint (discretise-then-optimise: the derivative of the computed
solution, with the step sizes held as computed; Stumm & Walther 2010 online
checkpointing), which needs a finite ``max_steps``. Gradients agree with central finite
differences of the solve to about the tolerance (tests/test_adaptive.py).

Sources: diffrax documentation (https://docs.kidger.site/diffrax/, Kidger 2021, *On
Neural Differential Equations*, PhD thesis, ch. 5), and the papers above.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import diffrax
import jax
import jax.numpy as jnp
import optimistix as optx

from trackjax._validate import check_choice, check_positive
from trackjax.simulate import InputStream, cast_floats, n_steps_of

__all__ = ["AdaptiveSolution", "ADAPTIVE_METHODS", "INTERPOLATIONS", "simulate_adaptive",
           "interpolate_inputs", "count_rhs_evaluations"]

ADAPTIVE_METHODS = ("tsit5", "dopri5", "dopri8", "kvaerno5")
"""Names accepted by :func:`simulate_adaptive` ``method`` (module doc)."""

INTERPOLATIONS = ("hermite", "linear")
"""Input interpolants accepted by ``interpolation`` (module doc)."""



def _kvaerno5_newton():
    """Kvaerno5 whose stages are solved by full Newton (Jacobian re-formed each iteration)
    with the step-size controller's tolerances (module doc, "kvaerno5")."""
    return diffrax.Kvaerno5(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())


_SOLVERS = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8,
            "kvaerno5": _kvaerno5_newton}
_PID_DEFAULTS = {"tsit5": (0.0, 1.0), "dopri5": (0.0, 1.0), "dopri8": (0.0, 1.0),
                 "kvaerno5": (0.3, 0.4)}


class AdaptiveSolution(NamedTuple):
    """Result of :func:`simulate_adaptive`: the fields of trackjax.simulate.Solution, in
    its order, plus the solver statistics.

    ts: output times [s], shape (M+1,), including t0 (the grid of ``simulate``).
    ys: state pytree, each leaf (M+1, ...), or None when not kept.
    out: dict of output signals, each (M+1, ...).
    y_final: state at t0 + N dt.
    stats: None (no running statistics here; reduce ``out`` instead).
    solver: dict of int arrays, ``num_steps`` (step attempts), ``num_accepted_steps``,
      ``num_rejected_steps``, ``max_steps``. Vector-field evaluations are counted by
      :func:`count_rhs_evaluations` (a diagnostic run).
    """

    ts: jax.Array
    ys: Any
    out: dict
    y_final: Any
    stats: None
    solver: dict


def _hermite_slopes(y):
    """d_j = h y'(t_j), fourth-order finite differences (module doc), y of shape (L, ...)."""
    d_mid = (y[:-4] - 8.0 * y[1:-3] + 8.0 * y[3:-1] - y[4:]) / 12.0
    d0 = (-25.0 * y[0] + 48.0 * y[1] - 36.0 * y[2] + 16.0 * y[3] - 3.0 * y[4]) / 12.0
    d1 = (-3.0 * y[0] - 10.0 * y[1] + 18.0 * y[2] - 6.0 * y[3] + y[4]) / 12.0
    dl = (25.0 * y[-1] - 48.0 * y[-2] + 36.0 * y[-3] - 16.0 * y[-4] + 3.0 * y[-5]) / 12.0
    dl1 = (3.0 * y[-1] + 10.0 * y[-2] - 18.0 * y[-3] + 6.0 * y[-4] - y[-5]) / 12.0
    return jnp.concatenate([d0[None], d1[None], d_mid, dl1[None], dl[None]], axis=0)


def interpolate_inputs(inputs, dt: float, *, t0: float = 0.0, interpolation: str = "hermite"):
    """Continuous interpolant u(t) of inputs stored on the half-step grid (module doc).

    Args:
      inputs: pytree of arrays with leading axis 2N+1 (the layout of
        trackjax.simulate), N >= 2 for "hermite" (five samples for its end formulas).
      dt: integrator step [s], > 0; the knots are t0 + j dt/2.
      t0: time of sample 0 [s].
      interpolation: "hermite" (C1, fourth order) or "linear" (C0, second order).

    Returns:
      ``u(t) -> pytree`` like one sample of ``inputs``, pure jnp (jit/vmap/grad pass
      through, also with respect to the stored samples); u(t_j) equals sample j.
    """
    if isinstance(inputs, InputStream):
        raise ValueError("inputs: an InputStream is not supported by the adaptive solvers "
                         "(a continuous interpolant needs the stored half-step grid); "
                         "allowed: a pytree of arrays on the half-step grid (2N+1, ...)")
    check_positive("dt", dt, "s")
    check_choice("interpolation", interpolation, INTERPOLATIONS)
    n = n_steps_of(inputs)
    if interpolation == "hermite" and n < 2:
        raise ValueError(f"inputs hold N = {n} step(s); allowed for interpolation = 'hermite': "
                         "N >= 2 (at least 5 half-step samples)")
    h = 0.5 * dt
    length = 2 * n + 1
    tmap = jax.tree_util.tree_map
    values = tmap(jnp.asarray, inputs)
    slopes = tmap(_hermite_slopes, values) if interpolation == "hermite" else None

    def u(t):
        s = (t - t0) / h
        jf = jnp.clip(jnp.floor(s), 0, length - 2)
        j = jf.astype(jnp.int32)
        tau = s - jf

        def lin(y):
            tt = jnp.reshape(tau, (1,) * (y.ndim - 1)).astype(y.dtype)
            return (1.0 - tt) * y[j] + tt * y[j + 1]

        def herm(y, d):
            tt = jnp.reshape(tau, (1,) * (y.ndim - 1)).astype(y.dtype)
            t2 = tt * tt
            t3 = t2 * tt
            return ((2.0 * t3 - 3.0 * t2 + 1.0) * y[j] + (t3 - 2.0 * t2 + tt) * d[j]
                    + (3.0 * t2 - 2.0 * t3) * y[j + 1] + (t3 - t2) * d[j + 1])

        if slopes is None:
            return tmap(lin, values)
        return tmap(herm, values, slopes)

    return u


def _check_int(name, value, lo):
    if isinstance(value, bool) or int(value) != value or value < lo:
        raise ValueError(f"{name} = {value!r}; allowed: integer >= {lo}")
    return int(value)


def simulate_adaptive(
    model,
    params,
    inputs,
    dt: float,
    *,
    y0=None,
    t0: float = 0.0,
    outputs: tuple[str, ...] | None = None,
    keep_states: bool = False,
    save_every: int = 1,
    method: str = "tsit5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dt0: float | None = None,
    pcoeff: float | None = None,
    icoeff: float | None = None,
    max_steps: int = 200_000,
    interpolation: str = "hermite",
    dtype=None,
) -> AdaptiveSolution:
    """Integrate ``model`` with an adaptive diffrax solver over the interpolated inputs.

    Mirrors :func:`trackjax.simulate.simulate` (same ``model``, ``params``, ``inputs``,
    ``dt``, ``y0``, ``t0``, ``outputs``, ``keep_states``, ``save_every``, ``dtype``):
    ``dt`` here is only the spacing of the stored inputs (knots every dt/2) and of the
    saved grid, not a step size. Equations, solvers, controller and interpolant: module
    doc.

    Args:
      model: a :class:`trackjax.protocols.Model`.
      params: parameter pytree of the model.
      inputs: pytree of arrays on the half-step grid, leading axis 2N+1 (an
        InputStream is refused: ValueError naming ``inputs``).
      dt: spacing of the stored inputs and the output grid [s], > 0.
      y0: initial state; default ``model.initial_state(params, inputs)``.
      t0: start time [s].
      outputs: names of the outputs to keep (None: all).
      keep_states: also return the state trajectory.
      save_every: save every k-th grid instant (k divides N).
      method: "tsit5" (default), "dopri5", "dopri8" or "kvaerno5" (stiff, L-stable).
      rtol, atol: relative and absolute tolerance of the local error, > 0; rtol >= 10
        machine epsilons of the working precision.
      dt0: first step [s] (> 0), or None for Hairer's automatic estimate.
      pcoeff, icoeff: PID coefficients (>= 0; None: the method's default, module doc).
      max_steps: step attempts allowed (integer >= 1); exceeding them raises an error
        at run time (no partial result is returned). Reverse mode stores about
        log(max_steps) checkpoints.
      interpolation: "hermite" (default, C1, fourth order) or "linear".
      dtype: None, jnp.float32 or jnp.float64.

    Returns:
      :class:`AdaptiveSolution`; ``out`` at t0 and every ``save_every`` grid steps,
      evaluated with the stored input samples at those instants (as ``simulate`` does).
    """
    if isinstance(inputs, InputStream):
        raise ValueError("inputs: an InputStream is not supported by simulate_adaptive "
                         "(it needs the stored half-step grid for a continuous "
                         "interpolant); allowed: a pytree of arrays (2N+1, ...); streamed "
                         "inputs stay with the fixed-step trackjax.simulate")
    check_positive("dt", dt, "s")
    check_choice("method", method, ADAPTIVE_METHODS)
    check_choice("interpolation", interpolation, INTERPOLATIONS)
    check_positive("rtol", rtol)
    check_positive("atol", atol)
    fdtype = jnp.dtype(dtype or jnp.result_type(float))
    eps = float(jnp.finfo(fdtype).eps)
    if not isinstance(rtol, jax.core.Tracer) and float(rtol) < 10.0 * eps:
        raise ValueError(f"rtol = {rtol!r} is below 10 machine epsilons of {fdtype.name} "
                         f"({10.0 * eps:.3g}); allowed range: >= {10.0 * eps:.3g}")
    if dt0 is not None:
        check_positive("dt0", dt0, "s")
    default_p, default_i = _PID_DEFAULTS[method]
    pcoeff = default_p if pcoeff is None else pcoeff
    icoeff = default_i if icoeff is None else icoeff
    for name, val in (("pcoeff", pcoeff), ("icoeff", icoeff)):
        if not float(val) >= 0.0:
            raise ValueError(f"{name} = {val!r}; allowed range: >= 0")
    if float(pcoeff) + float(icoeff) <= 0.0:
        raise ValueError(f"pcoeff + icoeff = {pcoeff!r} + {icoeff!r}; allowed: > 0")
    max_steps = _check_int("max_steps", max_steps, 1)
    save_every = _check_int("save_every", save_every, 1)
    n = n_steps_of(inputs)
    if n % save_every:
        raise ValueError(f"save_every = {save_every} must divide the number of steps N = {n}")

    params = cast_floats(params, dtype)
    inputs = cast_floats(inputs, dtype)
    tmap = jax.tree_util.tree_map
    if y0 is None:
        y0 = model.initial_state(params, inputs)
    y0 = cast_floats(y0, dtype)
    run_params = model.prepare(params)
    u_of_t = interpolate_inputs(inputs, dt, t0=t0, interpolation=interpolation)

    def select(out):
        if outputs is None:
            return out
        missing = [k for k in outputs if k not in out]
        if missing:
            raise ValueError(f"unknown outputs {missing}; the model provides {sorted(out)}")
        return {k: out[k] for k in outputs}

    u_first = tmap(lambda a: a[0], inputs)
    select(model.outputs(run_params, y0, u_first))  # reject unknown names before solving

    def field(t, y, args):
        prepared, _ = args
        return model.vector_field(t, y, (prepared, u_of_t(t)))

    n_save = n // save_every
    t1 = t0 + n * dt
    ts = t0 + dt * save_every * jnp.arange(n_save + 1, dtype=fdtype)
    controller = diffrax.PIDController(rtol=rtol, atol=atol, pcoeff=pcoeff, icoeff=icoeff)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field), _SOLVERS[method](), t0, t1, dt0, y0,
        args=(run_params, None), saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller, max_steps=max_steps,
        adjoint=diffrax.RecursiveCheckpointAdjoint(),
    )
    ys = sol.ys
    u_saved = tmap(lambda a: a[:: 2 * save_every], inputs)
    out = jax.vmap(lambda y, u: select(model.outputs(run_params, y, u)))(ys, u_saved)
    y_final = tmap(lambda a: a[-1], ys)
    stats = sol.stats
    solver = {k: stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps",
                                    "max_steps")}
    return AdaptiveSolution(ts=ts, ys=ys if keep_states else None, out=out, y_final=y_final,
                            stats=None, solver=solver)


class _Counting:
    """A Model that forwards to ``model`` and counts its vector-field calls on the host."""

    def __init__(self, model, calls):
        self.model, self.calls = model, calls

    def prepare(self, params):
        return self.model.prepare(params)

    def initial_state(self, params, inputs):
        return self.model.initial_state(params, inputs)

    def outputs(self, prepared, y, u):
        return self.model.outputs(prepared, y, u)

    def vector_field(self, t, y, args):
        jax.debug.callback(self._tick)
        return self.model.vector_field(t, y, args)

    def _tick(self):
        self.calls[0] += 1


def count_rhs_evaluations(model, params, inputs, dt: float, **kwargs) -> tuple:
    """Run :func:`simulate_adaptive` once and count the model's vector-field calls.

    A diagnostic (benchmarks/adaptive.py): the count is taken on the host by a
    ``jax.debug.callback`` in a wrapper of ``model.vector_field``, as executed (step
    attempts, rejected ones included, the initial-step estimate, the Newton iterations
    of Kvaerno5; a Jacobian formed in forward mode, all tangents at once, counts as one
    call). The explicit FSAL pairs Tsit5 and Dopri5 make 6 new calls per step attempt.
    Call it on concrete values, not under ``jit``/``vmap``/``grad``.

    Returns ``(solution, count)``; ``kwargs`` go to :func:`simulate_adaptive`.
    """
    calls = [0]
    sol = simulate_adaptive(_Counting(model, calls), params, inputs, dt, **kwargs)
    jax.block_until_ready(sol)
    jax.effects_barrier()
    return sol, calls[0]
