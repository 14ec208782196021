"""Dimension scaling: simulations to come within 1 % of the best design vs the number of
design variables d, for the gradient method and the gradient-free baselines.

Problem family (study kind ``scaling``): the quarter car with the nonparametric valve strut
(trackjax.hydraulics.valve.ValveStrut, ``quarter_car_preset(strut="valve")``) with k
segments per direction, d = 2k + 2 design variables: the k compression and k rebound
damping coefficients c_j, r_j [N s/m] (a well-conditioned parametrisation: the slopes of
the force-velocity law, loglogit between ``c_lo`` and ``c_hi``, all starting at ``c_init``,
a linear damper) plus the charge pressure p0 and the gas volume V0 (bounds and starts from
``[[variables]]``). Every d uses the same roads (common random numbers: one seed set,
``sim.seed``), conditions, objective and constraint handling; only the knots change
(geometric on [``v_min``, ``v_max``] m/s, trackjax.hydraulics.valve.geometric_knots).

Methods, all from the same start (the baseline design: linear valve, p0, V0 inits), at
budgets counted in forward-simulation equivalents (an evaluation = K x S simulations; a
gradient evaluation = ``grad_cost`` forward evaluations, measured in the same run):

* gradient: optimize/run.py (L-BFGS with the study's ``[optimiser]``, e.g. the augmented
  Lagrangian constraint handling), one start;
* CMA-ES (optimize.gradient_free.cma_es, the ``cmaes`` library, default population,
  sigma0 = 0.3 of the box in t = sigmoid(u), IPOP restarts within the budget);
* Nelder-Mead (scipy) and random search, at the same budget as CMA-ES.

Every method minimises the same merit (objective terms + exterior penalty; the gradient
method's augmented Lagrangian is its own internal device, its trace records the merit).
The target of a dimension is J_best + 1 % |J_best|, J_best the best merit any method found
at that d; a method that never reaches it is reported as "> its budget" and the ratio to
the gradient method is then a lower bound. Each method's best design is re-evaluated on
fresh road seeds (``sim.seed + 1000``, never optimised on: out-of-sample).

Results of each finished dimension are written to ``<out>/scaling_d<d>.json`` at once and
reused on a resumed run (long runs never lose finished work).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from optimize import gradient_free
from optimize.design import Design, Variable, variables_from_table
from optimize.objectives import Condition, Problem, SimConfig
from optimize.run import OptConfig, measure_grad_cost, optimise
from trackjax import quarter_car_preset, read_json, replace, write_json
from trackjax.hydraulics.valve import KnotLaw, geometric_knots

__all__ = ["ScalingConfig", "family_problem", "run_scaling", "METHODS"]

METHODS = ("gradient", "cma_es", "nelder_mead", "random")
OOS_SEED_OFFSET = 1000


@dataclasses.dataclass(frozen=True)
class ScalingConfig:
    """dims: the d values (each even, >= 4: d = 2k + 2); c_lo, c_hi, c_init: bounds and
    start of every valve slope [N s/m]; v_min, v_max: knot range [m/s]; budget_per_dim:
    forward-evaluation budget of each gradient-free method = budget_per_dim * d (at least
    budget_min); methods: which to run."""

    dims: tuple = (4, 6, 12, 24, 48)
    c_lo: float = 300.0
    c_hi: float = 1.0e5
    c_init: float = 5000.0
    v_min: float = 0.05
    v_max: float = 1.5
    budget_per_dim: int = 40
    budget_min: int = 400
    methods: tuple = METHODS

    def validate(self):
        for d in self.dims:
            if int(d) != d or d < 4 or d % 2:
                raise ValueError(f"scaling.dims: d = {d!r}; allowed: even integers >= 4 "
                                 "(d = 2k + 2 for k valve segments per direction)")
        if not 0 < self.c_lo < self.c_init < self.c_hi:
            raise ValueError(f"scaling: c_lo < c_init < c_hi required; got {self.c_lo}, "
                             f"{self.c_init}, {self.c_hi} N s/m")
        if not 0 < self.v_min < self.v_max:
            raise ValueError(f"scaling: 0 < v_min < v_max required; got {self.v_min}, "
                             f"{self.v_max} m/s")
        for k in ("budget_per_dim", "budget_min"):
            v = getattr(self, k)
            if int(v) != v or v < 1:
                raise ValueError(f"scaling.{k} = {v!r}; allowed: integer >= 1")
        unknown = set(self.methods) - set(METHODS)
        if unknown or "gradient" not in self.methods:
            raise ValueError(f"scaling.methods = {list(self.methods)}; allowed: 'gradient' "
                             f"and any of {', '.join(METHODS[1:])}")
        return self

    def budget(self, d: int) -> int:
        return max(int(self.budget_min), int(self.budget_per_dim) * int(d))


def family_problem(st: dict, d: int, cfg: ScalingConfig) -> Problem:
    """The d-variable member of the family (module doc) for the study ``st``."""
    k = (d - 2) // 2
    b = st.get("base", {})
    base = quarter_car_preset(b.get("preset", "seed003_truck"), strut="valve",
                              valve_segments=k)
    law = base.strut.valve
    law = KnotLaw(c_comp=jnp.full(k, cfg.c_init), c_reb=jnp.full(k, cfg.c_init),
                  knots=geometric_knots(k, cfg.v_min, cfg.v_max), width=law.width,
                  v_ref=cfg.v_max)
    base = replace(base, {"strut": dataclasses.replace(base.strut, valve=law)})
    variables = [Variable(f"c{j}", f"strut.valve.c_comp[{j}]", cfg.c_lo, cfg.c_hi, cfg.c_init,
                          unit="kN s/m", scale=1e-3) for j in range(k)]
    variables += [Variable(f"r{j}", f"strut.valve.c_reb[{j}]", cfg.c_lo, cfg.c_hi, cfg.c_init,
                           unit="kN s/m", scale=1e-3) for j in range(k)]
    variables += list(variables_from_table(st["variables"]))
    if len(variables) != d:
        raise ValueError(f"scaling: [[variables]] must hold the 2 non-valve variables (p0, "
                         f"V0); got {len(variables) - 2 * k}")
    ob = st["objective"]
    return Problem("quarter_car", base, Design(tuple(variables)),
                   [Condition(**c) for c in st["conditions"]], SimConfig(**st["sim"]),
                   ob["terms"], ob.get("constraints", {}), ob.get("penalty", 100.0),
                   robust_k=float(ob.get("robust_k", 0.0)),
                   grad_mode=str(st.get("optimiser", {}).get("grad_mode", "auto")))


class _Sequential:
    """The problem's forward evaluation as ``values`` over a population, one compiled
    program for every population size (vmapping the population recompiles per size and
    ran no faster on 2 CPU cores: docs/optimize.md, "Dimension scaling")."""

    def __init__(self, problem):
        self.problem = problem
        self.design = problem.design
        self.sims_per_eval = problem.sims_per_eval
        self.data = problem.data

    def value_aux(self, u):
        return self.problem.value_aux(u)

    def values(self, us):
        out = [self.problem.value_aux(u) for u in np.asarray(us)]
        j = np.array([o[0] for o in out])
        aux = {k: np.stack([np.asarray(o[1][k]) for o in out]) for k in out[0][1]}
        return j, aux


def _method_row(res, target, n_sim, budget_sims, oos):
    reached = gradient_free.sims_to_within(res["evals"], target, n_sim)
    return {"best_J": res["best"]["J"], "best_x": list(np.asarray(res["best"]["x"], float)),
            "sims_total": res["sims_total"], "sims_to_1pct": reached,
            "budget_sims": budget_sims, "wall_s": res["wall_s"], "oos_J": oos,
            "n_evals": len(res["evals"])}


def run_dimension(st, d, cfg: ScalingConfig, progress=print) -> dict:
    """Every method on the d-variable member; JSON-ready dict (module doc)."""
    t0 = time.time()
    pb = family_problem(st, d, cfg)
    n_sim = pb.sims_per_eval
    progress(f"-- d = {d}: {(d - 2) // 2} valve segments per direction, {n_sim} simulations "
             "per evaluation")
    cost = measure_grad_cost(pb)
    progress(f"   forward {cost['forward_s']:.3f} s, value_and_grad {cost['value_and_grad_s']:.3f}"
             f" s: a gradient evaluation = {cost['grad_cost']:.2f} forward evaluations")
    opt_cfg = OptConfig(**(st.get("optimiser", {}) | {"starts": 1})).validate()
    results = {"gradient": optimise(pb, opt_cfg, progress=progress,
                                    grad_cost=cost["grad_cost"])}
    budget = cfg.budget(d)
    seq = _Sequential(pb)
    if "cma_es" in cfg.methods:
        results["cma_es"] = gradient_free.cma_es(seq, budget, progress=progress)
    if "nelder_mead" in cfg.methods:
        results["nelder_mead"] = gradient_free.nelder_mead(pb, budget, progress=progress)
    if "random" in cfg.methods:
        results["random"] = gradient_free.random_search(seq, budget, progress=progress)
    best = {m: float(r["best"]["J"]) for m, r in results.items()}
    j_best = min(best.values())
    target = j_best + 0.01 * abs(j_best)
    fresh = pb.fresh_seeds(pb.sim.seed + OOS_SEED_OFFSET)
    rows = {}
    for m, r in results.items():
        u = pb.design.u_of_x(np.asarray(r["best"]["x"], dtype=float))
        j_oos, aux = fresh.value_aux(u)
        oos = float(aux["merit"]) if bool(aux["valid"]) else None
        b_sims = (r["sims_total"] if m == "gradient" else budget * n_sim)
        rows[m] = _method_row(r, target, n_sim, b_sims, oos)
    g = rows["gradient"]["sims_to_1pct"]
    ratios: dict[str, dict | None] = {}
    for m in rows:
        if m == "gradient":
            continue
        s = rows[m]["sims_to_1pct"]
        if g is None:
            ratios[m] = None
        elif s is None:
            ratios[m] = {"value": rows[m]["budget_sims"] / g, "lower_bound": True}
        else:
            ratios[m] = {"value": s / g, "lower_bound": False}
    progress(f"   d = {d}: J_best {j_best:.5g}; sims to within 1 %: "
             + ", ".join(f"{m} {_fmt(rows[m]['sims_to_1pct'], rows[m]['budget_sims'])}"
                         for m in rows))
    return {"d": d, "k": (d - 2) // 2, "knots": list(pb.base.strut.valve.knots),
            "sims_per_eval": n_sim, "grad_cost": cost, "budget_evals": budget,
            "J_best": j_best, "target": target, "methods": rows, "ratio_vs_gradient": ratios,
            "gradient_messages": results["gradient"]["messages"],
            "baseline_J": float(pb.value_aux(pb.design.u0())[0]),
            "wall_s": time.time() - t0}


def _fmt(v, budget):
    return f"> {budget:.0f}" if v is None else f"{v:.0f}"


def run_scaling(st, out, progress=print, resume=True) -> dict:
    """The ``scaling`` study: every d of ``[scaling] dims`` (module doc)."""
    t0 = time.time()
    cfg = ScalingConfig(**{k: (tuple(v) if isinstance(v, list) else v)
                           for k, v in st.get("scaling", {}).items()}).validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for d in cfg.dims:
        f = out / f"scaling_d{d}.json"
        if resume and f.exists():
            rows.append(read_json(f))
            progress(f"-- d = {d}: finished earlier, read from {f}")
            continue
        row = run_dimension(st, int(d), cfg, progress)
        write_json(f, row, indent=1)
        rows.append(row)
    from optimize.study import machine

    return {"name": st["name"], "title": st.get("title", ""), "kind": "scaling",
            "study": {k: v for k, v in st.items() if not k.startswith("_")},
            "config": dataclasses.asdict(cfg), "rows": rows, "wall_s": time.time() - t0,
            "machine": machine()}
