"""Gradient-free optimisers on the same objective and road seeds as the gradient runner:
the papers' grid sweep and Nelder-Mead.

Both use forward evaluations only (1 simulation-equivalent per run). The grid is the
seeds' method (one value per grid point, the minimum read off): n points per variable,
geometric between the bounds for log-type transforms, linear for ``logit``; a full grid
must be run before its minimum is known, so its cost to reach any level is its size.
Nelder-Mead is scipy's (adaptive = False, initial simplex: the baseline plus a step of
``step`` in each u coordinate), in the same unconstrained u space as the gradient runner,
from the baseline design.

``sims_to_within(trace, target)``: forward-simulation equivalents spent until the best
valid value so far is <= target (None if never).
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import scipy.optimize

from trackjax.progress import tick

__all__ = ["grid_search", "nelder_mead", "sims_to_within", "grid_axes", "u_of_x_clipped"]


def grid_axes(design, n: int) -> list[np.ndarray]:
    """``n`` grid values per design variable over its box: linear for a logit transform,
    geometric otherwise (the papers' sweeps are in log of area / pressure)."""
    out = []
    for v in design.variables:
        if v.transform == "logit":
            out.append(np.linspace(v.lo, v.hi, n))
        else:
            out.append(np.geomspace(v.lo, v.hi, n))
    return out


def u_of_x_clipped(design, x):
    """u of a design x, with sigmoid(u) clipped to [1e-12, 1 - 1e-12] so that a point on
    a bound (a grid end) maps to a finite u."""
    u = []
    for v, xi in zip(design.variables, x, strict=True):
        if v.transform == "log":
            u.append(np.log(xi))
            continue
        t = (np.log(xi) - np.log(v.lo)) / (np.log(v.hi) - np.log(v.lo)) \
            if v.transform == "loglogit" else (xi - v.lo) / (v.hi - v.lo)
        t = np.clip(t, 1e-12, 1 - 1e-12)
        u.append(np.log(t) - np.log1p(-t))
    return np.array(u)


def grid_search(problem, n: int, progress=print) -> dict:
    """Full-factorial grid of ``n`` points per variable (:func:`grid_axes`), each one
    forward evaluation; the best feasible point, every J, and the simulation count."""
    design = problem.design
    axes = grid_axes(design, n)
    t0 = time.time()
    pts: list[list[float]] = []
    js: list[float | None] = []
    trace: list[dict] = []
    n_total = math.prod(len(a) for a in axes)
    for x in itertools.product(*axes):
        tick(progress, len(pts), n_total, "grid")
        u = u_of_x_clipped(design, np.array(x))
        j, aux = problem.value_aux(u)
        pts.append(list(x))
        js.append(j if aux["valid"] else None)
        trace.append({"J": js[-1], "valid": bool(aux["valid"]), "cost": 1.0})
    feasible = {k: j for k, j in enumerate(js) if j is not None}
    i = min(feasible, key=feasible.__getitem__)
    progress(f"grid {n}^{len(axes)} = {len(pts)} points: best J = {js[i]:.6g} at "
             + ", ".join(f"{k} = {v:.4g}" for k, v in design.describe(pts[i]).items())
             + f" ({time.time() - t0:.0f} s)")
    return {"n": n, "axes": [a.tolist() for a in axes], "points": pts, "J": js,
            "best": {"x": pts[i], "J": js[i]}, "evals": trace,
            "sims_total": problem.sims_per_eval * len(pts), "wall_s": time.time() - t0}


def nelder_mead(problem, max_evals=200, step=0.5, xatol=1e-3, fatol=1e-5,
                progress=print) -> dict:
    """scipy's Nelder-Mead in the design's u space from the baseline (initial simplex:
    u0 + ``step`` along each axis), at most ``max_evals`` forward evaluations; an invalid
    design returns the finite INVALID_J so the simplex moves away."""
    design = problem.design
    u0 = design.u0()
    trace = []
    t0 = time.time()

    def fun(u):
        j, aux = problem.value_aux(u)
        trace.append({"J": j if aux["valid"] else None, "valid": bool(aux["valid"]),
                      "cost": 1.0, "u": np.asarray(u).tolist()})
        tick(progress, len(trace), max_evals, "Nelder-Mead evaluations")
        return j  # INVALID_J (finite, huge) for an invalid design: the simplex moves away

    simplex = np.vstack([u0] + [u0 + step * e for e in np.eye(len(u0))])
    res = scipy.optimize.minimize(fun, u0, method="Nelder-Mead",
                                  options={"maxfev": max_evals, "xatol": xatol,
                                           "fatol": fatol, "initial_simplex": simplex})
    valid = [t for t in trace if t["J"] is not None]
    best = min(valid, key=lambda t: t["J"])
    x = np.asarray(design.x_of_u(np.asarray(best["u"])))
    progress(f"Nelder-Mead: {len(trace)} evaluations, best J = {best['J']:.6g} at "
             + ", ".join(f"{k} = {v:.4g}" for k, v in design.describe(x).items())
             + f" ({time.time() - t0:.0f} s; scipy: {res.message})")
    return {"best": {"x": x.tolist(), "J": best["J"], "u": best["u"]}, "evals": trace,
            "n_evals": len(trace), "sims_total": problem.sims_per_eval * len(trace),
            "message": str(res.message), "wall_s": time.time() - t0}


def sims_to_within(trace, target, sims_per_eval, whole=False):
    """Simulation equivalents until the best valid J so far <= target; None if never.
    whole: the trace must be run to its end before its best is known (a grid)."""
    spent, best = 0.0, np.inf
    for e in trace:
        spent += e["cost"] * sims_per_eval
        if e["J"] is not None:
            best = min(best, e["J"])
        if not whole and best <= target:
            return spent
    if whole and best <= target:
        return spent
    return None
