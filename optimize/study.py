"""Studies: a TOML file -> Problem(s), optimiser, gradient-free comparisons, results.

Kinds (``kind`` key):
* ``optimise``: one Problem; gradient runner (multi-start), the gradient-free grid sweep
  and Nelder-Mead (optimize/gradient_free.py) on the same objective and seeds,
  simulations to come within 1 % of the best objective, gradient vs central finite
  differences at the baseline and at the optimum, objective slices through the optimum;
  optional ``[gradient_quality]`` (variance vs seeds).
* ``d_sweep``: seed-001 vehicle, tube diameter only, one gradient optimisation per speed and
  metric, against the seed-001 sweep (trackjax.papers.seed001.evaluate) on the same roads,
  in the same run; the gradient optimum must lie within one grid step of the sweep minimum.
* ``comfort_limit``: an ``optimise`` study followed by a speed scan of a comfort metric for
  the baseline and the optimum: the highest speed at which it stays <= ``limit``.
* ``scaling``: simulations to within 1 % of the best design vs the number of design
  variables, gradient vs CMA-ES, Nelder-Mead and random search (optimize/scaling.py).

TOML layout: ``name``, ``title``, ``kind``, ``model`` ("quarter_car" | "inplane");
``[base]`` (preset, strut (quarter car), overrides = {parameter path: value} written with
trackjax.replace, e.g. per-station arrays, calibrated = "file.toml": a calibration of
trackjax.identify.export, relative to the study file's folder or the repository root;
quarter car: strut "calibrated" (the default then), in-plane: the seed-001 unit's fields
from it, unit_overrides), ``[sim]`` (SimConfig), ``[[conditions]]``
(road_class, speed_kmh, weight), ``[[variables]]`` (Variable: name, path, lo, hi, init,
transform, unit, scale; optimize/design.py), ``[objective]`` (terms, constraints, penalty),
``[optimiser]`` (OptConfig), ``[baselines]`` (grid = points per variable, nelder_mead = max
evaluations), ``[slices]`` (n), plus ``[d_sweep]`` / ``[comfort_limit]``.

Results are made JSON-ready by trackjax.json_ready (no NaN is ever written).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
import tomllib
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from optimize import gradient_free
from optimize.design import Design, variables_from_table
from optimize.objectives import MODELS, RUNS, Condition, Problem, SimConfig
from optimize.run import OptConfig, measure_grad_cost, optimise
from trackjax import inplane_preset, quarter_car_preset, replace

STUDY_DIR = Path(__file__).resolve().parent / "studies"
KINDS = ("optimise", "d_sweep", "comfort_limit", "scaling")
_KEYS = {"name", "title", "kind", "model", "base", "sim", "conditions", "variables",
         "objective", "optimiser", "baselines", "slices", "d_sweep", "comfort_limit",
         "gradient_quality", "scaling", "out_of_sample", "pareto", "fd_check"}
_BASE_KEYS = {"quarter_car": {"preset", "strut", "overrides", "valve_segments", "calibrated"},
              "inplane": {"preset", "overrides", "valve", "calibrated"}}


_REQUIRED = {  # kind: tables / keys a study of that kind must have
    "optimise": ("name", "sim", "conditions", "variables", "objective"),
    "comfort_limit": ("name", "sim", "conditions", "variables", "objective", "comfort_limit"),
    "d_sweep": ("name", "sim", "d_sweep"),
    "scaling": ("name", "sim", "conditions", "variables", "objective", "scaling"),
}


def list_studies() -> dict[str, str]:
    """{name: title} of the studies in optimize/studies/ (a file that does not parse is
    listed with its error as the title)."""
    out = {}
    for f in sorted(STUDY_DIR.glob("*.toml")):
        try:
            with open(f, "rb") as fh:
                out[f.stem] = str(tomllib.load(fh).get("title", ""))
        except tomllib.TOMLDecodeError as exc:
            out[f.stem] = f"(unreadable: {exc})"
    return out


def _find_study(path) -> Path:
    p = Path(path)
    for cand in (p, STUDY_DIR / p, STUDY_DIR / f"{p}.toml"):
        if cand.is_file():
            return cand
    raise ValueError(f"study = {str(path)!r} is neither a study file nor a name in "
                     f"optimize/studies/; allowed: {', '.join(list_studies())} or the path of "
                     "a .toml file (trackjax optimize --list)")


def load_study(path) -> dict:
    """The study TOML ``path`` (a file, or the name of one in optimize/studies/), checked:
    known keys, kind, model, [base] keys and the tables its kind needs (module doc), each
    error a ValueError naming the file, the key and the allowed values."""
    p = _find_study(path)
    try:
        with open(p, "rb") as fh:
            st = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p.name}: not valid TOML ({exc}); allowed: a TOML study file "
                         "(layout in optimize/study.py)") from None
    unknown = set(st) - _KEYS
    if unknown:
        raise ValueError(f"{p}: unknown keys {sorted(unknown)}; allowed: {sorted(_KEYS)}")
    if st.get("kind") not in KINDS:
        raise ValueError(f"{p}: kind = {st.get('kind')!r}; allowed: {', '.join(KINDS)}")
    if st.get("model") not in MODELS:
        raise ValueError(f"{p}: model = {st.get('model')!r}; allowed: {', '.join(MODELS)}")
    unknown = set(st.get("base", {})) - _BASE_KEYS[st["model"]]
    if unknown:
        raise ValueError(f"{p}: unknown [base] keys {sorted(unknown)}; allowed: "
                         f"{sorted(_BASE_KEYS[st['model']])}")
    missing = [k for k in _REQUIRED[st["kind"]] if k not in st]
    if missing:
        raise ValueError(f"{p.name}: kind {st['kind']!r} needs {', '.join(missing)} "
                         f"(e.g. [[variables]]: name, path, lo, hi, ...); required: "
                         f"{', '.join(_REQUIRED[st['kind']])}")
    if "objective" in st and "terms" not in st["objective"]:
        raise ValueError(f"{p.name}: [objective] has no terms; allowed: terms = "
                         "{metric = weight, ...}")
    for key in ("sim", "base", "objective", "optimiser", "baselines", "slices", "d_sweep",
                "comfort_limit", "scaling", "out_of_sample", "pareto", "fd_check"):
        if key in st and not isinstance(st[key], dict):
            raise ValueError(f"{p.name}: {key} must be a table [{key}]; got {st[key]!r}")
    for key in ("conditions", "variables"):
        if key in st and not (isinstance(st[key], list) and st[key]
                              and all(isinstance(v, dict) for v in st[key])):
            raise ValueError(f"{p.name}: {key} must be one or more [[{key}]] tables")
    st["_path"] = str(p)
    return st


def reduce_study(st: dict, factor: str) -> dict:
    """A smaller copy for tests / notebooks: ``factor`` = "tiny"."""
    st = {k: (dict(v) if isinstance(v, dict) else v) for k, v in st.items()}
    st["sim"] = st["sim"] | {"n_seeds": 2, "duration": 2.0, "settle": 0.5}
    st["optimiser"] = st.get("optimiser", {}) | {"max_iter": 3, "starts": 1}
    n_vars = len(st.get("variables", []))
    bl = st.get("baselines", {"grid": 2, "nelder_mead": 8})
    # a 2-point grid only where it stays small (2^d points); every other baseline 8 evals
    st["baselines"] = {k: (2 if k == "grid" else 8) for k, v in bl.items()
                       if v and (k != "grid" or 2 ** n_vars <= 64)}
    st["slices"] = {"n": 3 if st.get("slices", {}).get("n", 7) and n_vars <= 8 else 0}
    st.pop("gradient_quality", None)
    if "pareto" in st:
        st["pareto"] = st["pareto"] | {"weights": list(st["pareto"]["weights"])[:2],
                                       "max_iter": 2}
    if "fd_check" in st or n_vars > 8:
        st["fd_check"] = {"components": 2}
    if "scaling" in st:
        st["scaling"] = st["scaling"] | {"dims": [4], "budget_per_dim": 1, "budget_min": 8}
    return st


def base_params(st):
    """The study's base parameter pytree: ``[base]`` preset, then its ``overrides``
    ({parameter path: value}, trackjax.replace; a list becomes an array leaf), then (in-plane
    only) ``valve = {segments, q_min, q_max, c_init}`` (optional ``c_reb``, ``stations``,
    ``width``): a series valve on the HPS unit (trackjax.hydraulics.strut.with_valve: knots
    geometric on [q_min, q_max] m^3/s, slopes c_init Pa s/m^3, one law per station when
    the overrides made the unit per-station), so that "suspension.unit.valve.c_comp[i][j]"
    is a design path."""
    b = st.get("base", {})
    cal = _calibration(st, b["calibrated"]) if "calibrated" in b else None
    if st["model"] == "quarter_car":
        extra = {"valve_segments": int(b["valve_segments"])} if "valve_segments" in b else {}
        if cal is not None:
            extra["calibrated"] = cal
        base = quarter_car_preset(b.get("preset", "seed003_truck"),
                                  strut=b.get("strut", "model2" if cal is None else "calibrated"),
                                  **extra)
    else:
        base = inplane_preset(b.get("preset", "han2017_vehicle"))
        if cal is not None:
            from trackjax.identify.export import unit_overrides

            base = replace(base, unit_overrides(cal, base.suspension.unit)[0])
    overrides = {k: jnp.asarray(v, dtype=jnp.result_type(float)) if isinstance(v, list) else v
                 for k, v in b.get("overrides", {}).items()}
    base = replace(base, overrides) if overrides else base
    if "valve" in b:
        from trackjax.hydraulics.strut import with_valve

        v = b["valve"]
        need, extra = {"segments", "q_min", "q_max", "c_init"}, {"c_reb", "stations", "width"}
        if not isinstance(v, dict) or not need <= set(v) or set(v) - need - extra:
            raise ValueError(f"[base] valve = {v!r}; allowed: a table with keys "
                             f"{sorted(need)} (required) and {sorted(extra)} (optional)")
        base = replace(base, {"suspension.unit": with_valve(base.suspension.unit, **v)})
    return base


def _calibration(st, path):
    """The Calibration of ``[base] calibrated``: an absolute path, else relative to the
    study file's folder, then to the repository root (ValueError naming the key)."""
    from trackjax.identify.export import load_calibration

    p = Path(str(path))
    repo = STUDY_DIR.parents[1]
    cands = [p] if p.is_absolute() else [Path(st.get("_path", ".")).parent / p, repo / p]
    for c in cands:
        if c.is_file():
            return load_calibration(c)
    raise ValueError(f"[base] calibrated = {str(path)!r}: no such file (looked in "
                     f"{', '.join(str(c) for c in cands)}); allowed: a calibration TOML "
                     "(trackjax.identify.export.export_calibration)")


def build_problem(st, conditions=None, terms=None, variables=None, base=None, inputs=None):
    design = Design(variables or variables_from_table(st["variables"]))
    conds = conditions or [Condition(**c) for c in st["conditions"]]
    ob = st.get("objective", {})
    return Problem(st["model"], base if base is not None else base_params(st), design, conds,
                   SimConfig(**st["sim"]), terms or ob["terms"], ob.get("constraints", {}),
                   ob.get("penalty", 100.0), inputs=inputs,
                   robust_k=float(ob.get("robust_k", 0.0)),
                   grad_mode=str(st.get("optimiser", {}).get("grad_mode", "auto")))


def _opt_cfg(st):
    return OptConfig(**st.get("optimiser", {})).validate()


def machine() -> str:
    return (f"{platform.machine()}, {os.cpu_count()} cores, load average "
            f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}")


# ----------------------------------------------------------------------------- pieces
def finite_difference_check(problem, u, h=1e-4, components=None) -> dict:
    """dJ/du by reverse mode vs central differences (step h in u), forward evaluations;
    components: check only this many, evenly spaced (None: all)."""
    _, g, _ = problem.value_and_grad(u)
    idx = np.arange(len(u)) if components is None or components >= len(u) else \
        np.unique(np.linspace(0, len(u) - 1, int(components)).round().astype(int))
    fd = np.zeros(len(idx))
    for n, i in enumerate(idx):
        e = np.zeros_like(u)
        e[i] = h
        fd[n] = (problem.value_aux(u + e)[0] - problem.value_aux(u - e)[0]) / (2 * h)
    gi = g[idx]
    rel = np.abs(gi - fd) / np.maximum(np.abs(fd), 1e-12)
    return {"u": np.asarray(u).tolist(), "h": h, "components": idx.tolist(),
            "grad": gi.tolist(), "fd": fd.tolist(), "rel_err": rel.tolist(),
            "max_rel_err": float(rel.max())}


def slices(problem, x_opt, n, progress=print) -> dict:
    design = problem.design
    axes = gradient_free.grid_axes(design, n)
    out = {}
    for i, v in enumerate(design.variables):
        js = []
        for xi in axes[i]:
            x = np.array(x_opt, dtype=float)
            x[i] = xi
            j, aux = problem.value_aux(gradient_free.u_of_x_clipped(design, x))
            js.append(j if aux["valid"] else None)
        out[v.name] = {"x": axes[i].tolist(), "J": js}
    progress(f"slices: {n} points per variable through the optimum")
    return out


def comparison(problem, grad_res, grid_res, nm_res, tol=0.01, others=None) -> dict:
    """Simulations needed to come within ``tol`` of the best objective found by any method.

    others: {name: result} of further gradient-free methods (CMA-ES, random search), each
    with an ``evals`` trace; a method that never comes within ``tol`` gets None and its
    ratio to the gradient method the lower bound budget / gradient (``ratio_<name>_lower``).
    """
    others = dict(others or {})
    cands = [grad_res["best"]["J"]]
    if grid_res:
        cands.append(grid_res["best"]["J"])
    if nm_res:
        cands.append(nm_res["best"]["J"])
    cands += [r["best"]["J"] for r in others.values() if r["best"]["J"] is not None]
    j_best = min(cands)
    target = j_best + tol * abs(j_best)
    n = problem.sims_per_eval
    out = {"J_best": j_best, "target": target, "tol": tol,
           "gradient_all_starts": gradient_free.sims_to_within(grad_res["evals"], target, n)}
    # the first start alone (from the baseline design, as Nelder-Mead); a batched run tags
    # every evaluation with its start, a sequential one runs start 0 first
    if any("start" in e for e in grad_res["evals"]):
        first = [e for e in grad_res["evals"] if e.get("start") == 0]
    else:
        first = grad_res["evals"][:_evals_of_first_start(grad_res)]
    out["gradient_first_start"] = gradient_free.sims_to_within(first, target, n)
    out["grid"] = gradient_free.sims_to_within(grid_res["evals"], target, n, whole=True) \
        if grid_res else None
    out["nelder_mead"] = gradient_free.sims_to_within(nm_res["evals"], target, n) \
        if nm_res else None
    for name, r in others.items():
        out[name] = gradient_free.sims_to_within(r["evals"], target, n)
    g = out["gradient_all_starts"]
    spent = {"grid": grid_res, "nelder_mead": nm_res, **others}
    for key, r in spent.items():
        out[f"ratio_{key}"] = (out[key] / g) if (g and out[key]) else None
        out[f"ratio_{key}_lower"] = (r["sims_total"] / g) if (g and r and out[key] is None) \
            else None
    return out


def _evals_of_first_start(res):
    hist = [h for h in res["history"] if h["start"] == 0]
    if not hist:
        return 0
    sims_at_end = hist[-1]["sims"]
    spent, k = 0.0, 0
    for e in res["evals"]:
        if spent >= sims_at_end - 1e-9:
            break
        spent += e["cost"] * res["sims_per_eval"]
        k += 1
    return k


def out_of_sample(problem, designs: dict, seed: int, progress=print) -> dict:
    """Each design of ``designs`` ({label: x}) re-evaluated on fresh road seeds drawn from
    ``problem.sim.seed + seed`` (never optimised on), with the optimisation's
    normalisation: {label: {"J_in", "J_out", "terms_out", "constraint_ratio_out", "valid"}}.
    J is the merit (terms + exterior penalty); an invalid design gets null values."""
    fresh = problem.fresh_seeds(problem.sim.seed + seed)
    out: dict[str, Any] = {"seed": problem.sim.seed + seed, "designs": {}}
    for label, x in designs.items():
        u = problem.design.u_of_x(np.asarray(x, dtype=float))
        _, a_in = problem.value_aux(u)
        _, a_out = fresh.value_aux(u)
        ok = bool(a_out["valid"]) and bool(a_in["valid"])
        out["designs"][label] = {
            "J_in": float(a_in["merit"]) if ok else None,
            "J_out": float(a_out["merit"]) if ok else None,
            "terms_out": float(a_out["terms"]) if ok else None,
            "constraint_ratio_out": {k: float(a_out["constraint_ratio"][problem.names.index(k)])
                                     for k in problem.constraints} if ok else None,
            "valid": ok}
    progress("out-of-sample (fresh road seeds): " + "; ".join(
        f"{k}: J {v['J_in']:.4g} -> {v['J_out']:.4g}" if v["valid"] else f"{k}: invalid"
        for k, v in out["designs"].items()))
    return out


def _variant(problem, terms, design):
    """``problem`` with other objective terms / another start, on the same roads and with
    the same normalisation (the original baseline's metrics)."""
    return Problem(problem.model, problem.base, design, problem.conditions, problem.sim, terms,
                   problem.constraints, problem.penalty, inputs=problem.inputs,
                   robust_k=problem.robust_k, ref=np.asarray(problem.data["ref"]),
                   grad_mode=problem.grad_mode)


def pareto_front(st, problem, progress=print) -> dict:
    """Comfort-safety Pareto front by a sweep of the weight (``[pareto]``: comfort = {metric:
    alpha}, safety = {metric: alpha}, weights = [w, ...]): for each w the objective
    w * comfort + (1 - w) * safety (each normalised at the baseline, as every term) is
    minimised by the study's optimiser, warm-started from the previous weight's optimum,
    on the same roads and constraints; each optimum's comfort and safety parts are reported
    (normalised: 1 = baseline)."""
    pa = st["pareto"]
    comfort, safety = dict(pa["comfort"]), dict(pa["safety"])
    weights = [float(w) for w in pa["weights"]]
    if not weights or any(not 0 < w < 1 for w in weights):
        raise ValueError(f"pareto.weights = {weights}; allowed: values in (0, 1)")
    cfg = dataclasses.replace(_opt_cfg(st), starts=1,
                              max_iter=int(pa.get("max_iter", _opt_cfg(st).max_iter)))
    points = []
    x_start = problem.design.x0()
    for w in weights:
        terms = {k: w * a for k, a in comfort.items()}
        for k, a in safety.items():
            terms[k] = terms.get(k, 0.0) + (1 - w) * a
        vs = tuple(dataclasses.replace(v, init=float(np.clip(xi, v.lo * (1 + 1e-9),
                                                               v.hi * (1 - 1e-9))))
                   for v, xi in zip(problem.design.variables, x_start, strict=True))
        pb = _variant(problem, terms, Design(vs))
        res = optimise(pb, cfg, progress=lambda m: None)
        x = np.asarray(res["best"]["x"])
        parts = {}
        for label, group in (("comfort", comfort), ("safety", safety)):
            pg = _variant(problem, group, problem.design)
            _, aux = pg.value_aux(pg.design.u_of_x(x))
            parts[label] = float(aux["terms"]) / sum(group.values())
            parts[label + "_valid"] = bool(aux["valid"])
        _, aux = problem.value_aux(problem.design.u_of_x(x))
        points.append({"weight": w, "x": x.tolist(), **parts,
                       "constraint_ratio": {k: float(aux["constraint_ratio"][
                           problem.names.index(k)]) for k in problem.constraints},
                       "sims": res["sims_total"], "iterations": len(res["history"])})
        progress(f"pareto w = {w:g}: comfort {parts['comfort']:.4f}, safety "
                 f"{parts['safety']:.4f} (1 = baseline), {len(res['history'])} iterations")
        x_start = x
    return {"comfort": comfort, "safety": safety, "weights": weights, "points": points}


def gradient_quality(problem, seeds=(1, 2, 4, 8), progress=print) -> dict:
    """Spread of the S-seed Monte Carlo gradient over disjoint seed sets, S in ``seeds``.

    Uses one Problem with max(seeds) * n_sets road seeds (n_sets = 4 disjoint sets at the
    largest S); the gradient of the S-seed objective (terms only, no penalty) on each
    disjoint set of S seeds; std over sets / |mean| per component."""
    s_max = max(seeds)
    n_sets = 4
    st = dataclasses.replace(problem.sim, n_seeds=s_max * n_sets)
    pb = Problem(problem.model, problem.base, problem.design, problem.conditions, st,
                 problem.terms, {}, 0.0)
    alpha = np.asarray(pb.data["alpha"])
    w = np.asarray(pb.data["cond_w"])
    kk, ss = len(pb.conditions), st.n_seeds
    # per-run weight row: w_k alpha_j / ref_kj, one row per (condition, seed) instance
    rows = np.repeat(w[:, None] * alpha[None, :] / np.asarray(pb.data["ref"]), ss, axis=0)
    design, base, sim, names, run = pb.design, pb.base, pb.sim, pb.names, RUNS[pb.model]

    def single(u, uu, row):
        m = run(design.apply(base, design.x_of_u(u)), uu, sim)
        return jnp.sum(jnp.stack([m[k] for k in names]) * row)

    u0 = jnp.asarray(pb.design.u0())
    g = jax.jit(jax.vmap(jax.grad(single), in_axes=(None, 0, 0)))(u0, pb.inputs,
                                                                   jnp.asarray(rows))
    jac = np.asarray(g).reshape(kk, ss, -1).sum(axis=0)  # (S_total, n): sum over conditions
    out: dict[str, Any] = {"seeds": list(seeds), "n_sets": n_sets, "rows": []}
    g_all = jac.mean(axis=0)
    for s in seeds:
        sets = np.array([jac[i * s:(i + 1) * s].mean(axis=0)
                         for i in range(s_max * n_sets // s)])
        out["rows"].append({"S": s, "n_sets": len(sets), "mean": sets.mean(axis=0).tolist(),
                            "std": sets.std(axis=0, ddof=1).tolist(),
                            "rel_std": (sets.std(axis=0, ddof=1)
                                        / np.maximum(np.abs(g_all), 1e-300)).tolist()})
    out["grad_all"] = g_all.tolist()
    progress("gradient quality: std of the S-seed gradient / |gradient over all seeds|: "
             + "; ".join(f"S={r['S']}: " + ", ".join(f"{v:.3f}" for v in r["rel_std"])
                         for r in out["rows"]))
    return out


# ----------------------------------------------------------------------------- kinds
def run_optimise(st, out: Path, progress=print, resume=True, problem=None) -> dict:
    t0 = time.time()
    pb = problem or build_problem(st)
    design = pb.design
    progress(f"{st['name']}: {len(design.variables)} variables ({', '.join(design.names)}), "
             f"{len(pb.conditions)} conditions x {pb.sim.n_seeds} seeds = {pb.sims_per_eval} "
             f"simulations per evaluation ({pb.sim.duration:g} s at dt = {pb.sim.dt * 1e3:g} ms)")
    cost = measure_grad_cost(pb)
    progress(f"one evaluation: forward {cost['forward_s']:.3f} s, value_and_grad "
             f"{cost['value_and_grad_s']:.3f} s -> a gradient evaluation counts as "
             f"{cost['grad_cost']:.2f} forward evaluations")
    out.mkdir(parents=True, exist_ok=True)
    ck = out / "checkpoint.json"
    if not resume and ck.exists():
        ck.unlink()
    res = optimise(pb, _opt_cfg(st), checkpoint=ck, progress=progress,
                   grad_cost=cost["grad_cost"])
    bl = st.get("baselines", {})
    grid = gradient_free.grid_search(pb, int(bl["grid"]), progress) if bl.get("grid") else None
    nm = gradient_free.nelder_mead(pb, int(bl["nelder_mead"]), progress=progress) \
        if bl.get("nelder_mead") else None
    others = {}
    if bl.get("cma_es"):
        others["cma_es"] = gradient_free.cma_es(pb, int(bl["cma_es"]), progress=progress)
    if bl.get("random"):
        others["random"] = gradient_free.random_search(pb, int(bl["random"]), progress=progress)
    u0 = design.u0()
    u_opt = np.asarray(res["best"]["u"])
    x_opt = np.asarray(res["best"]["x"])
    j0, aux0 = pb.value_aux(u0)
    j1, aux1 = pb.value_aux(u_opt)
    comp = comparison(pb, res, grid, nm, others=others)
    n_fd = st.get("fd_check", {}).get("components")
    fd = {"baseline": finite_difference_check(pb, u0, components=n_fd),
          "optimum": finite_difference_check(pb, u_opt, components=n_fd)}
    progress(f"gradient vs central differences: max rel. error {fd['baseline']['max_rel_err']:.2e}"
             f" (baseline), {fd['optimum']['max_rel_err']:.2e} (optimum)")
    n_sl = int(st.get("slices", {}).get("n", 7))
    sl = slices(pb, x_opt, n_sl, progress) if n_sl > 0 else {}
    gq = gradient_quality(pb, tuple(st["gradient_quality"]["seeds"]), progress) \
        if "gradient_quality" in st else None
    bests = {"baseline": design.x0(), "gradient": x_opt}
    bests |= {"grid": np.asarray(grid["best"]["x"])} if grid else {}
    bests |= {"nelder_mead": np.asarray(nm["best"]["x"])} if nm else {}
    bests |= {k: np.asarray(r["best"]["x"]) for k, r in others.items()
              if r["best"]["x"] is not None}
    oos = out_of_sample(pb, bests, int(st.get("out_of_sample", {}).get("seed", 1000)),
                        progress)
    par = pareto_front(st, pb, progress) if "pareto" in st else None
    result = {
        "name": st["name"], "title": st.get("title", ""), "kind": st["kind"],
        "study": {k: v for k, v in st.items() if not k.startswith("_")},
        "variables": [dataclasses.asdict(v) for v in design.variables],
        "metric_names": list(pb.names), "conditions": [dataclasses.asdict(c)
                                                       for c in pb.conditions],
        "constraints": pb.constraints, "terms": pb.terms, "penalty": pb.penalty,
        "grad_cost": cost, "sims_per_eval": pb.sims_per_eval,
        "baseline": {"x": design.x0().tolist(), "J": j0, "terms": float(aux0["terms"]),
                     "penalty": float(aux0["penalty"]),
                     "metrics": pb.describe_metrics(aux0["mbar"])},
        "optimum": {"x": x_opt.tolist(), "J": j1, "terms": float(aux1["terms"]),
                    "penalty": float(aux1["penalty"]),
                    "metrics": pb.describe_metrics(aux1["mbar"])},
        "gradient": res, "grid": grid, "nelder_mead": nm, **others, "comparison": comp,
        "fd_check": fd, "slices": sl, "gradient_quality": gq, "out_of_sample": oos,
        "pareto": par,
        "wall_s": time.time() - t0, "machine": machine(),
    }
    return result


def run_comfort_limit(st, out: Path, progress=print, resume=True) -> dict:
    res = run_optimise(st, out, progress, resume)
    cl = st["comfort_limit"]
    metric, limit = cl.get("metric", "absorbed_power"), float(cl.get("limit", 6.0))
    speeds = [float(v) for v in cl["speeds_kmh"]]
    conds = [Condition(cl["road_class"], v) for v in speeds]
    pb = build_problem(st, conditions=conds)
    k = pb.names.index(metric)
    scan = {}
    for label, x in (("baseline", res["baseline"]["x"]), ("optimum", res["optimum"]["x"])):
        u = pb.design.u_of_x(np.asarray(x))
        mm = pb.metrics(u)  # (speeds, seeds, metrics)
        m = mm[:, :, k]
        mean = m.mean(axis=1)
        # the same limit with the study's constraints also met (seed means <= limits)
        worst = mean / limit
        for c, lim in pb.constraints.items():
            worst = np.maximum(worst, mm[:, :, pb.names.index(c)].mean(axis=1) / lim)
        scan[label] = {"mean": mean.tolist(), "seeds": m.tolist(),
                       "constraint_ratio": {c: (mm[:, :, pb.names.index(c)].mean(axis=1)
                                                / lim).tolist()
                                            for c, lim in pb.constraints.items()},
                       "limit_speed_kmh": _highest_below(speeds, mean, limit),
                       "limit_speed_feasible_kmh": _highest_below(speeds, worst, 1.0)}
        progress(f"comfort limit ({label}): {metric} <= {limit:g} up to "
                 f"{_fmt_speed(scan[label]['limit_speed_kmh'], speeds)}; with the constraints "
                 f"{sorted(pb.constraints)} also met: "
                 f"{_fmt_speed(scan[label]['limit_speed_feasible_kmh'], speeds)}")
    res["comfort_limit"] = {"metric": metric, "limit": limit, "road_class": cl["road_class"],
                            "speeds_kmh": speeds, **scan}
    return res


def _fmt_speed(v, speeds):
    if v is None:
        return f"none of the scanned speeds (>= {speeds[0]:g} km/h)"
    if v >= speeds[-1]:
        return f"the top of the scan, {speeds[-1]:g} km/h or more"
    return f"{v:.1f} km/h"


def _highest_below(speeds, vals, limit):
    """Highest speed with vals <= limit, by linear interpolation at the first crossing."""
    if vals[0] > limit:
        return None
    for i in range(len(speeds) - 1):
        if vals[i + 1] > limit:
            f = (limit - vals[i]) / (vals[i + 1] - vals[i])
            return float(speeds[i] + f * (speeds[i + 1] - speeds[i]))
    return float(speeds[-1])


def run_d_sweep(st, out: Path, progress=print, resume=True) -> dict:
    from trackjax.papers import seed001

    t0 = time.time()
    ds = st["d_sweep"]
    speeds = [float(v) for v in ds["speeds_kmh"]]
    metrics = list(ds.get("metrics", ["D_rms", "F_rms"]))
    diam = [float(d) for d in ds["diameters_mm"]]
    road = ds.get("road_class", "E")
    base = base_params(st)
    pb0 = build_problem(st, conditions=[Condition(road, speeds[0])], terms={metrics[0]: 1.0},
                        base=base)
    cfg = pb0.seed001_config(diameters_mm=tuple(diam), batch=int(ds.get("batch", 16)))
    pts = [seed001.nominal_point(f"iso:{road}", v, d_mm=d) for v in speeds for d in diam]
    progress(f"{st['name']}: seed-001 sweep, {len(pts)} points x {cfg.n_seeds} seeds "
             "(trackjax.papers.seed001.evaluate, same roads as the optimiser)")
    ts = time.time()
    sweep = seed001.evaluate(pts, cfg, progress)
    sweep_s = time.time() - ts
    cost = measure_grad_cost(pb0)
    progress(f"value_and_grad = {cost['grad_cost']:.2f} forward evaluations")
    rows = []
    for v in speeds:
        pv = build_problem(st, conditions=[Condition(road, v)], terms={metrics[0]: 1.0},
                           base=base)
        for metric in metrics:
            pb = build_problem(st, conditions=[Condition(road, v)], terms={metric: 1.0},
                               base=base, inputs=pv.inputs)
            sel = [r for r in sweep if r["point"].speed_kmh == v]
            x = np.array([r["point"].d_mm for r in sel])
            seeds = np.array([r["seeds"][metric] for r in sel])
            ok = np.array([r["ok"] for r in sel])
            mean = np.where(ok, seeds, np.nan)
            mean = np.nanmean(mean, axis=1)
            i = int(np.nanargmin(mean))
            x_v, ci, interior, sig = seed001.optimum(x, seeds, ok)
            ck = out / f"checkpoint_{metric}_{v:g}.json"
            out.mkdir(parents=True, exist_ok=True)
            if not resume and ck.exists():
                ck.unlink()
            progress(f"-- {metric} at {v:g} km/h: grid minimum {x[i]:g} mm")
            res = optimise(pb, _opt_cfg(st), checkpoint=ck, progress=progress,
                           grad_cost=cost["grad_cost"])
            d_opt = res["best"]["x"][0] * 1e3
            step = max(x[i] - x[i - 1] if i > 0 else 0.0, x[i + 1] - x[i] if i < len(x) - 1
                       else 0.0)
            j_base = float(pb.baseline_metrics[0, pb.names.index(metric)])
            nom = [r for r in sel if abs(r["point"].d_mm - 6.0) < 1e-9]
            consistency = (float(np.mean(nom[0]["seeds"][metric])) / j_base - 1.0) if nom \
                else None
            target_j = min(res["best"]["J"] * j_base, float(mean[i]))
            rows.append({
                "speed_kmh": v, "metric": metric, "sweep_d_mm": x.tolist(),
                "sweep_mean": mean.tolist(), "grid_min_d_mm": float(x[i]),
                "vertex_d_mm": x_v, "vertex_ci95_mm": list(ci), "interior": interior,
                "significant": sig, "grad_d_mm": d_opt, "grad_value": res["best"]["J"] * j_base,
                "grid_step_mm": float(step), "within_one_step": bool(abs(d_opt - x[i]) <= step),
                "iterations": len(res["history"]), "sims_gradient": res["sims_total"],
                "sims_grid": len(x) * cfg.n_seeds,
                "sims_gradient_to_1pct": gradient_free.sims_to_within(
                    res["evals"], 1.01 * target_j / j_base, pb.sims_per_eval),
                "consistency_vs_sweep_at_6mm": consistency, "messages": res["messages"],
                "history": res["history"]})
            r = rows[-1]
            progress(f"   {metric} {v:g} km/h: gradient d = {d_opt:.3f} mm, sweep grid min "
                     f"{x[i]:g} mm (vertex {x_v:.2f}), step {step:g} mm -> within one step: "
                     f"{r['within_one_step']}")
    return {"name": st["name"], "title": st.get("title", ""), "kind": "d_sweep",
            "study": {k: v for k, v in st.items() if not k.startswith("_")},
            "rows": rows, "grad_cost": cost, "sweep_wall_s": sweep_s,
            "wall_s": time.time() - t0, "machine": machine(),
            "all_within_one_step": all(r["within_one_step"] for r in rows)}


def run_study(st, out, progress=print, resume=True) -> dict:
    out = Path(out)
    if st["kind"] == "optimise":
        return run_optimise(st, out, progress, resume)
    if st["kind"] == "comfort_limit":
        return run_comfort_limit(st, out, progress, resume)
    if st["kind"] == "scaling":
        from optimize.scaling import run_scaling

        return run_scaling(st, out, progress, resume)
    return run_d_sweep(st, out, progress, resume)

