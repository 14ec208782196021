"""Gradient-free optimisers on the same objective and road seeds as the gradient runner:
the papers' grid sweep, Nelder-Mead, CMA-ES (with IPOP restarts) and random search.

All use forward evaluations only (1 simulation-equivalent per run). The grid is the
seeds' method (one value per grid point, the minimum read off): n points per variable,
geometric between the bounds for log-type transforms, linear for ``logit``; a full grid
must be run before its minimum is known, so its cost to reach any level is its size.
Nelder-Mead is scipy's (adaptive = False, initial simplex: the baseline plus a step of
``step`` in each u coordinate), in the same unconstrained u space as the gradient runner,
from the baseline design.

CMA-ES (:func:`cma_es`) and random search (:func:`random_search`) work in the box of the
transformed space, the unit cube of t (:func:`t_of_u`):

    t_i = sigmoid(u_i)                                  ("loglogit", "logit": the normalised
                                                         log / linear position in [lo, hi]),
    t_i = (log x_i - log lo_i) / (log hi_i - log lo_i)  ("log", u_i = log x_i),

so sigma0 = 0.3 is 0.3 of every variable's range. CMA-ES is the ``cmaes`` library's ``CMA``
(Nomura & Shibata 2024, "cmaes: A Simple yet Practical Python Library for CMA-ES",
arXiv:2402.01373; the algorithm of Hansen 2016, "The CMA Evolution Strategy: A Tutorial",
arXiv:1604.00772) with bounds [0, 1]^n (a sample outside is redrawn, up to 100 times, then
clipped), default population lambda = 4 + floor(3 ln n), mean at t of the baseline design
(the gradient runner's start). IPOP (Auger & Hansen 2005, "A restart CMA evolution strategy
with increasing population size", CEC 2005): when the library's stopping test fires
(``should_stop``: flat function values, tiny or divergent steps, ill-conditioned C) and
budget remains, restart with lambda doubled and sigma = sigma0, from a mean drawn uniformly
in the box (as the paper's restarts draw their initial point uniformly in the search
region; restarting from the baseline again would repeat the first run's basin). Each
generation is one ``problem.values(U)`` call (the population vmapped); every design costs
one forward evaluation, and the run stops exactly at ``budget`` evaluations (a last, partial
generation is evaluated and recorded but not told to the library; its call is padded
with copies of its first design to keep the compiled shape, the copies' results
discarded). Random search (Bergstra & Bengio 2012, "Random Search for Hyper-Parameter
Optimization", JMLR 13) evaluates the baseline, then designs drawn uniformly in the box.

Nelder-Mead, CMA-ES and random search minimise and record ``aux["merit"]``, the
exterior-penalty objective (equal to J when the problem's multipliers are zero; INVALID_J,
finite, for an invalid design), so that they are compared on the same value whatever
multipliers the gradient runner left on the problem (the grid records J: the same value
at zero multipliers). Trace entries: {"J": merit or None if invalid, "valid",
"cost": 1.0}.

``sims_to_within(trace, target)``: forward-simulation equivalents spent until the best
valid value so far is <= target (None if never).
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import scipy.optimize
import scipy.special

from optimize.objectives import INVALID_J
from trackjax.progress import tick

__all__ = ["grid_search", "nelder_mead", "cma_es", "random_search", "sims_to_within",
           "grid_axes", "u_of_x_clipped", "t_of_u", "u_of_t", "T_CLIP"]

T_CLIP = 1e-9  # u_of_t clips t to [T_CLIP, 1 - T_CLIP], so that u stays finite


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
    u0 + ``step`` along each axis), at most ``max_evals`` forward evaluations, minimising
    and recording ``aux["merit"]`` (module doc); an invalid design returns the finite
    INVALID_J so the simplex moves away."""
    design = problem.design
    u0 = design.u0()
    trace = []
    t0 = time.time()

    def fun(u):
        _, aux = problem.value_aux(u)
        m, ok = _merit(aux["merit"], aux["valid"])
        trace.append({"J": m if ok else None, "valid": ok, "cost": 1.0,
                      "u": np.asarray(u).tolist()})
        tick(progress, len(trace), max_evals, "Nelder-Mead evaluations")
        return m  # INVALID_J (finite, huge) for an invalid design: the simplex moves away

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


def _box(design):
    """(is_log (n,) bool, log lo (n,), log hi (n,)) of the design's variables."""
    v = design.variables
    return (np.array([w.transform == "log" for w in v]),
            np.log(np.array([w.lo for w in v], dtype=float)),
            np.log(np.array([w.hi for w in v], dtype=float)))


def t_of_u(design, u) -> np.ndarray:
    """Position t in the unit box of u, (n,) or (P, n) (module doc): sigmoid(u) for
    "loglogit" / "logit", (u - log lo) / (log hi - log lo) for "log" (u = log x; outside
    [0, 1] when x is outside its bounds)."""
    u = np.asarray(u, dtype=float)
    is_log, llo, lhi = _box(design)
    if u.shape[-1] != len(is_log):
        raise ValueError(f"u: last axis {u.shape[-1]}; allowed: {len(is_log)} (the design's "
                         "variables)")
    return np.where(is_log, (u - llo) / (lhi - llo), scipy.special.expit(u))


def u_of_t(design, t) -> np.ndarray:
    """Inverse of :func:`t_of_u`, with t clipped to [T_CLIP, 1 - T_CLIP] so that u is finite
    (logit(t) for "loglogit" / "logit", log lo + t (log hi - log lo) for "log")."""
    t = np.asarray(t, dtype=float)
    is_log, llo, lhi = _box(design)
    if t.shape[-1] != len(is_log):
        raise ValueError(f"t: last axis {t.shape[-1]}; allowed: {len(is_log)} (the design's "
                         "variables)")
    if not np.all(np.isfinite(t)):
        raise ValueError("t: non-finite entries; allowed: finite values (clipped to [0, 1])")
    t = np.clip(t, T_CLIP, 1.0 - T_CLIP)
    return np.where(is_log, llo + t * (lhi - llo), scipy.special.logit(t))


def _merit(m, valid) -> tuple[float, bool]:
    """(value to minimise, valid): a design counts as valid only with a finite merit; an
    invalid one gets INVALID_J (finite), so no NaN reaches an optimiser or a trace."""
    m = float(m)
    ok = bool(valid) and math.isfinite(m)
    return (m if ok else INVALID_J), ok


def _int_at_least(name: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} = {value!r}; allowed: an integer >= {lo}")
    return int(value)


class _Evaluator:
    """Budgeted batch evaluation in t: evaluates at most the remaining budget of a batch
    (one ``problem.values`` call; a partial batch is padded with copies of its first design
    to keep the compiled shape, the copies' results discarded), records the trace and the
    best valid design."""

    def __init__(self, problem, budget: int):
        self.problem, self.design, self.budget = problem, problem.design, budget
        self.evals: list[dict] = []
        self.best: dict | None = None  # {"J", "u"}

    @property
    def left(self) -> int:
        return self.budget - len(self.evals)

    def __call__(self, t) -> tuple[np.ndarray, list[float | None]]:
        """(values to minimise, recorded J (None: invalid)) of the first min(P, left) rows."""
        t = np.asarray(t, dtype=float)
        k = min(len(t), self.left)
        u = u_of_t(self.design, t[:k])
        pad = np.concatenate([u, np.repeat(u[:1], len(t) - k, axis=0)]) if k < len(t) else u
        _, aux = self.problem.values(pad)
        merit, valid = np.asarray(aux["merit"]), np.asarray(aux["valid"])
        vals, rec = np.empty(k), []
        for i in range(k):
            m, ok = _merit(merit[i], valid[i])
            vals[i] = m
            rec.append(m if ok else None)
            self.evals.append({"J": rec[-1], "valid": ok, "cost": 1.0})
            if ok and (self.best is None or m < self.best["J"]):
                self.best = {"J": m, "u": u[i].tolist()}
        return vals, rec

    def result(self, t0: float, message: str) -> dict:
        best = dict(self.best) if self.best is not None else {"J": None, "u": None}
        best["x"] = None if self.best is None else \
            np.asarray(self.design.x_of_u(np.asarray(best["u"]))).tolist()
        n = len(self.evals)
        return {"best": {"x": best["x"], "J": best["J"], "u": best["u"]}, "evals": self.evals,
                "n_evals": n, "sims_total": self.problem.sims_per_eval * n,
                "message": message, "wall_s": time.time() - t0}

    def summary(self, name: str, t0: float) -> str:
        head = f"{name}: {len(self.evals)} evaluations, "
        if self.best is None:
            return head + f"no valid design ({time.time() - t0:.0f} s)"
        x = np.asarray(self.design.x_of_u(np.asarray(self.best["u"])))
        return (head + f"best J = {self.best['J']:.6g} at "
                + ", ".join(f"{k} = {v:.4g}" for k, v in self.design.describe(x).items())
                + f" ({time.time() - t0:.0f} s")


def _sigma_of(es) -> float | None:
    """The current step size of a ``cmaes.CMA`` (the library keeps it as ``_sigma``; None
    if a later version does not)."""
    sig = getattr(es, "_sigma", None)
    return float(sig) if sig is not None and math.isfinite(float(sig)) else None


def cma_es(problem, budget, sigma0=0.3, popsize=None, ipop=True, seed=0,
           progress=print) -> dict:
    """CMA-ES (the ``cmaes`` library) in the unit box of t with IPOP restarts (module doc).

    problem: a Problem (``design``, ``values(U)``, ``sims_per_eval``); budget: forward
    evaluations (designs), >= 1, never exceeded; sigma0: initial step as a fraction of the
    box, (0, 1]; popsize: lambda of the first run (default 4 + floor(3 ln n)), >= 2;
    ipop: restart with doubled lambda when the library's stopping test fires and budget
    remains (otherwise stop there); seed: the library's and the restart means' seed.
    Minimises ``aux["merit"]``. Returns {"best": {"x", "J", "u"} (J None, x None if no
    design was valid), "evals" (one entry per evaluated design, in order), "generations"
    (per generation: restart, generation, popsize, n_evals so far, gen_best, best, sigma),
    "n_evals", "sims_total", "restarts", "popsizes", "message", "wall_s", "library"}.
    """
    import cmaes

    budget = _int_at_least("budget", budget, 1)
    if isinstance(sigma0, bool) or not isinstance(sigma0, (int, float, np.floating)) \
            or not (math.isfinite(sigma0) and 0 < sigma0 <= 1):
        raise ValueError(f"sigma0 = {sigma0!r}; allowed: (0, 1] (a fraction of the unit box "
                         "of t)")
    if popsize is not None:
        popsize = _int_at_least("popsize", popsize, 2)
    seed = _int_at_least("seed", seed, 0)
    design = problem.design
    n = len(design.variables)
    rng = np.random.default_rng(seed)
    bounds = np.tile([0.0, 1.0], (n, 1))
    mean = np.clip(t_of_u(design, design.u0()), 0.0, 1.0)
    lam = popsize
    ev = _Evaluator(problem, budget)
    gens: list[dict] = []
    popsizes: list[int] = []
    restart, message = 0, ""
    t0 = time.time()
    while True:
        es = cmaes.CMA(mean=mean, sigma=float(sigma0), bounds=bounds,
                       seed=int(rng.integers(2 ** 31)), population_size=lam)
        p = es.population_size
        popsizes.append(p)
        progress(f"CMA-ES run {restart}: population {p}, sigma0 = {sigma0:g} of the box, "
                 f"{ev.left} evaluations left")
        stopped = False
        while ev.left > 0:
            t = np.array([es.ask() for _ in range(p)])
            vals, rec = ev(t)
            good = [j for j in rec if j is not None]
            gens.append({"restart": restart, "generation": es.generation, "popsize": p,
                         "n_evals": len(ev.evals), "gen_best": min(good) if good else None,
                         "best": None if ev.best is None else ev.best["J"],
                         "sigma": _sigma_of(es)})
            tick(progress, len(ev.evals), budget, "CMA-ES evaluations")
            if len(vals) < p:  # budget spent inside this generation
                break
            es.tell(list(zip(t, vals.tolist(), strict=True)))
            if es.should_stop():
                stopped = True
                break
        if ev.left == 0:
            message = f"budget of {budget} evaluations spent"
            break
        if not (stopped and ipop):
            message = f"converged (cmaes should_stop) in run {restart}, no restart (ipop off)"
            break
        restart += 1
        lam = 2 * p
        mean = rng.uniform(0.0, 1.0, n)
    res = ev.result(t0, message)
    res.update({"generations": gens, "restarts": restart, "popsizes": popsizes,
                "library": f"cmaes {cmaes.__version__}", "sigma0": float(sigma0),
                "seed": seed})
    progress(ev.summary("CMA-ES", t0) + f"; {restart} restarts, populations "
             f"{popsizes}; {message})")
    return res


def random_search(problem, budget, seed=0, batch=64, progress=print) -> dict:
    """Random search: the baseline design, then designs drawn uniformly in the unit box of t
    (module doc), ``batch`` per ``problem.values`` call, ``budget`` forward evaluations in
    all (>= 1). Records ``aux["merit"]``; the result has the format of :func:`cma_es`
    (without the CMA-ES fields)."""
    budget = _int_at_least("budget", budget, 1)
    batch = _int_at_least("batch", batch, 1)
    seed = _int_at_least("seed", seed, 0)
    design = problem.design
    n = len(design.variables)
    rng = np.random.default_rng(seed)
    ev = _Evaluator(problem, budget)
    t0 = time.time()
    first = True
    while ev.left > 0:
        t = rng.uniform(0.0, 1.0, (batch, n))
        if first:
            t[0] = np.clip(t_of_u(design, design.u0()), 0.0, 1.0)
            first = False
        ev(t)
        tick(progress, len(ev.evals), budget, "random-search evaluations")
    message = f"budget of {budget} evaluations spent"
    res = ev.result(t0, message)
    res.update({"seed": seed, "batch": batch})
    progress(ev.summary("random search", t0) + ")")
    return res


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
