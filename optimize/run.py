"""Gradient-based runner: optax Adam or L-BFGS, multi-start, stopping rules, checkpoints.

The optimiser works on the unconstrained vector u of optimize/design.py. One *evaluation*
is J(u) over every condition and road seed of the Problem (K x S simulations); an
evaluation with its gradient (reverse mode through the simulation) costs ``grad_cost``
forward evaluations, a ratio measured in the same run (wall time of value_and_grad over
the forward value, medians of 3, after compilation). "Simulations" in every report are
forward-simulation equivalents: K x S x (1 for a forward evaluation, grad_cost for an
evaluation with gradient).

Per iteration:
* Adam (``optax.adam(lr)`` in u): one value_and_grad at the current design, one step.
* L-BFGS: the direction from ``optax.scale_by_lbfgs()`` (two-loop recursion, memory 10,
  updated from the actual steps taken), then a backtracking Armijo line search on the host
  (first trial step 1, capped at max |du| <= MAX_STEP_U; halving; at most MAX_LS trials);
  every trial is one value_and_grad whose gradient the next iteration reuses. A direction
  that is not a descent direction resets the memory (steepest descent). The one compiled
  value_and_grad is shared by every start, every Problem of the same structure (e.g. the
  speeds of a sweep), the finite-difference check and the cost measurement; a line search
  compiled inside the step (optax's zoom search in ``lax.while_loop``) would be compiled
  once per Problem, and is slow to compile for the tracked vehicle.

Rejection: an evaluation whose metrics are not finite, or which drives a gas volume below
GAS_FRAC_MIN of its reference volume (objectives.py), is invalid. If the design a step
produced is invalid the step is rejected with a message: the previous design is restored,
Adam's step is halved (L-BFGS: memory reset); after ``max_rejects`` consecutive rejections
the start stops. Invalid values are never recorded as results (no NaN is written).

Stopping rules (each start): ``max_iter`` iterations; gradient norm in u below ``gtol``;
relative decrease of the best objective below ``ftol`` over ``patience`` iterations.

Checkpoint: every ``checkpoint_every`` iterations, and at the end of every start, the
whole runner state (current start, u, optimiser state leaves, history, counters, finished
starts) is written to one JSON file by ``trackjax.write_json`` (a temporary file in the
same folder, then ``os.replace``: atomic on POSIX). The optimiser state's float leaves are
stored as hexadecimal floats (exact, inf / NaN included) with their dtype and shape; the
history's floats are exact decimal round trips (non-finite entries, e.g. the constraint
ratio -inf of a metric without a constraint, become null, as in results.json). A run
killed at any moment leaves the previous checkpoint intact, and a resumed run repeats
exactly the computation of an uninterrupted one (same inputs, deterministic CPU kernels),
so it ends with the same design (tests/test_optimize_run.py).

Constraints (``constraints``): "penalty" (default) minimises the Problem's objective as it
is, the exterior quadratic penalty rho sum w max(0, g)^2 (optimize/objectives.py). From an
infeasible start that penalty can hold L-BFGS in an infeasible basin (the README's main
job: the baseline start stalls at stroke_ratio 1.42 with the line search failing).
"augmented_lagrangian" runs the Powell-Hestenes-Rockafellar method (Hestenes 1969; Powell
1969; Rockafellar 1973; Nocedal & Wright, Numerical Optimization, 2nd ed., Sec. 17.3-17.4;
Birgin & Martinez, Practical Augmented Lagrangian Methods, 2014, Alg. 4.1) on top of it:

    L(u; lam, rho) = terms(u) + sum_k w_k sum_{j in C} (max(0, lam_kj + 2 rho g_kj(u))^2
                     - lam_kj^2) / (4 rho)           (Problem.with_multipliers),

    outer round r: u_r = argmin_u L(u; lam_r, rho_r)  (at most ``al_inner`` L-BFGS
                   iterations, the line search below, memory reset when lam changes),
                   lam_{r+1} = max(0, lam_r + 2 rho_r g(u_r))   (masked to the constraints),
                   rho_{r+1} = al_rho_growth rho_r  if V_r > al_tol and V_r > V_{r-1} / 4,
                   V = max(0, max_kj g_kj)          (the violation; V_{-1}: at the start).

An inner round ends on the gradient / ftol rules (``gtol``; ``ftol`` over ``patience``
iterations of this round, on L), on a failed line search, or after ``al_inner``
iterations. A start stops when V <= ``al_tol`` and the inner round converged (gradient,
ftol or line search), after ``al_outer`` multiplier updates and one more round, when
AL_MAX_STALLS = 2 rounds in a row ended in a failed line search without reducing V (a
local minimum of the violation, or an objective too rough for the line search: more
multiplier updates only scale the same landscape), or at ``max_iter`` iterations (the cap
on every start in every mode). A round that would leave lam and rho unchanged (lam = 0 at
a point with no active constraint) is not an update: the round goes on with its memory.
lam and rho are set with ``Problem.with_multipliers``; the Problem's multipliers and rho
are restored when the run ends (also when interrupted).
The value every method is compared on is the merit, the exterior-penalty objective with
the Problem's own rho0,

    merit = terms + rho0 sum_k w_k sum_{j in C} max(0, g_kj)^2 = aux["merit"]

(objectives.py computes it with the Problem's own penalty, whatever rho runs). The
``evals`` trace records the merit as "J";
history entries keep "J" = L (the function L-BFGS minimises) and add "merit", "max_g",
"lam_norm", "rho" and "outer" (the round). The result of a start is its lowest-merit
valid evaluation (line-search trials included) among those with V <= al_tol, or the
lowest-merit one if none is feasible. The checkpoint holds lam, rho and the round state.

Batched multi-start (``batched = True``, L-BFGS only): all P = ``starts`` starts advance in
lock-step, one evaluation per start per round: a start's pending point is its current
design (after a rejection, at its first iteration, or after a multiplier update) or its
line-search trial, and every round evaluates the P pending points in ONE batched
value_and_grad (``Problem.values_and_grads``; with the augmented Lagrangian a vmapped
value_and_grad with per-design multipliers and rho, each start keeps its own lam, rho).
Directions, Armijo tests, rejections, stopping rules and multiplier updates then run per
start on the host as in the sequential runner (the L-BFGS direction is optax's two-loop
recursion, one jitted update per start: the same compiled update as the sequential
runner). The batch shape stays P: a finished start's row is filled with a copy of an
active start's pending point. Those padded rows are computed, so they are counted as cost
(an "evals" entry with "padding": true, J null, cost grad_cost): sims_total is the number
of designs computed x grad_cost x sims_per_eval, i.e. rounds x P x grad_cost x K x S. A
start stops as soon as it has recorded ``max_iter`` iterations (the sequential runner
runs one last line search whose point it does not record). Checkpoint: after every round
(the whole state, the current point's value and gradient included, so a resumed run
repeats the uninterrupted one exactly); ``interrupt_at`` counts rounds.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from optimize.objectives import GAS_FRAC_MIN
from trackjax import read_json, write_json
from trackjax.progress import tick

__all__ = ["OptConfig", "optimise", "measure_grad_cost", "Interrupted", "save_checkpoint",
           "load_checkpoint", "CONSTRAINT_MODES", "merit_of", "max_violation",
           "multiplier_update", "values_and_grads_with_multipliers"]

CONSTRAINT_MODES = ("penalty", "augmented_lagrangian")


@dataclasses.dataclass(frozen=True)
class OptConfig:
    """method: "adam" or "lbfgs"; max_iter per start; lr: Adam step in u; gtol, ftol,
    patience: stopping rules; starts: number of starts (the first is the baseline design,
    the others uniform in sigmoid(u) on [0.15, 0.85], seeded by start_seed);
    checkpoint_every: iterations between checkpoints; max_rejects: consecutive rejections
    that stop a start; constraints: "penalty" or "augmented_lagrangian" (module doc);
    al_outer: most multiplier updates per start; al_inner: L-BFGS iterations per outer
    round; al_tol: violation tolerance (feasible: max g <= al_tol); al_rho_growth: factor on
    rho when the violation did not drop by 4x; batched: all starts in lock-step, one
    batched evaluation per round (module doc)."""

    method: str = "lbfgs"
    max_iter: int = 30
    lr: float = 0.2
    gtol: float = 1e-4
    ftol: float = 1e-4
    patience: int = 3
    starts: int = 1
    start_seed: int = 0
    checkpoint_every: int = 5
    max_rejects: int = 4
    constraints: str = "penalty"
    al_outer: int = 6
    al_inner: int = 10
    al_tol: float = 1e-3
    al_rho_growth: float = 4.0
    batched: bool = False
    grad_mode: str = "auto"

    def validate(self):
        if self.grad_mode not in ("auto", "forward", "reverse"):
            raise ValueError(f"grad_mode = {self.grad_mode!r}; allowed: auto, forward, reverse "
                             "(read by the Problem: optimize/objectives.py)")
        if self.method not in ("adam", "lbfgs"):
            raise ValueError(f"method = {self.method!r}; allowed: adam, lbfgs")
        for k in ("max_iter", "starts", "checkpoint_every", "patience", "max_rejects",
                  "al_outer", "al_inner"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v or v < 1:
                raise ValueError(f"{k} = {v!r}; allowed: integer >= 1")
        for k in ("lr", "gtol", "ftol"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} = {v!r}; allowed: finite > 0")
        if self.constraints not in CONSTRAINT_MODES:
            raise ValueError(f"constraints = {self.constraints!r}; allowed: "
                             f"{', '.join(CONSTRAINT_MODES)}")
        if not (isinstance(self.al_tol, (int, float)) and math.isfinite(self.al_tol)
                and self.al_tol >= 0):
            raise ValueError(f"al_tol = {self.al_tol!r}; allowed: finite >= 0")
        if not (isinstance(self.al_rho_growth, (int, float))
                and math.isfinite(self.al_rho_growth) and self.al_rho_growth >= 1):
            raise ValueError(f"al_rho_growth = {self.al_rho_growth!r}; allowed: finite >= 1")
        if not isinstance(self.batched, bool):
            raise ValueError(f"batched = {self.batched!r}; allowed: true or false")
        if self.method != "lbfgs" and (self.batched
                                       or self.constraints == "augmented_lagrangian"):
            raise ValueError(f"method = {self.method!r} with constraints = "
                             f"{self.constraints!r}, batched = {self.batched}; allowed: "
                             "method = 'lbfgs' for the augmented Lagrangian and the batched "
                             "multi-start")
        return self


class Interrupted(RuntimeError):
    """Raised by ``optimise(..., interrupt_at=k)`` right after the checkpoint of iteration k
    (tests: stands in for a kill)."""


def start_points(problem, cfg: OptConfig) -> list[np.ndarray]:
    rng = np.random.default_rng(cfg.start_seed)
    n = len(problem.design.variables)
    out = [problem.design.u0()]
    for _ in range(cfg.starts - 1):
        t = rng.uniform(0.15, 0.85, n)
        out.append(np.log(t) - np.log1p(-t))
    return out


def measure_grad_cost(problem, u=None, repeats=3) -> dict:
    """Wall time of a forward evaluation and of value_and_grad (medians, compiled first)."""
    u = problem.design.u0() if u is None else u
    problem.value_aux(u)
    problem.value_and_grad(u)
    tf, tg = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        problem.value_aux(u)
        tf.append(time.perf_counter() - t)
        t = time.perf_counter()
        problem.value_and_grad(u)
        tg.append(time.perf_counter() - t)
    f, g = float(np.median(tf)), float(np.median(tg))
    return {"forward_s": f, "value_and_grad_s": g, "grad_cost": g / f,
            "grad_mode": getattr(problem, "grad_mode", "reverse")}


# ----------------------------------------------------------------------------- checkpoint
def _encode_leaf(x) -> dict:
    a = np.asarray(x)
    flat = a.ravel().tolist()
    data = [float(v).hex() for v in flat] if a.dtype.kind == "f" else flat
    return {"dtype": str(a.dtype), "shape": list(a.shape), "data": data}


def _decode_leaf(d: dict):
    dtype = np.dtype(d["dtype"])
    data = [float.fromhex(v) for v in d["data"]] if dtype.kind == "f" else d["data"]
    return jnp.asarray(np.array(data, dtype=dtype).reshape(d["shape"]))


def save_checkpoint(path: Path, state: dict, opt_state):
    """Runner ``state`` (JSON-ready dict) and the optimiser state's leaves to ``path``,
    atomically (module doc, "Checkpoint")."""
    leaves = [_encode_leaf(x) for x in jax.tree_util.tree_leaves(opt_state)]
    write_json(path, {"state": state, "leaves": leaves}, indent=None, relative_paths=False,
               stamp=False)


def load_checkpoint(path: Path, template):
    """(state, optimiser state) from ``path``; ``template``: a pytree of the optimiser
    state's structure."""
    payload = read_json(path)
    leaves = [_decode_leaf(d) for d in payload["leaves"]]
    treedef = jax.tree_util.tree_structure(template)
    return payload["state"], jax.tree_util.tree_unflatten(treedef, leaves)


def _check_mode(path: Path, want: str):
    """A checkpoint of the other runner (sequential / batched) is refused by name."""
    got = read_json(path)["state"].get("mode", "sequential")
    if got != want:
        raise ValueError(f"checkpoint {path} was written by a {got} run; allowed: a "
                         f"checkpoint of a {want} run (or a fresh output folder: --fresh)")


# ----------------------------------------------------------------------------- runner
def _reason(aux) -> str:
    if not np.all(np.isfinite(aux["mbar"])):
        return "non-finite metrics (NaN/inf in the simulation)"
    if aux["gas_frac_min"] < GAS_FRAC_MIN:
        return (f"gas volume down to {100 * aux['gas_frac_min']:.1f} % of its reference "
                f"(limit {100 * GAS_FRAC_MIN:.0f} %)")
    return "diverged run (hull peak acceleration above the limit)"


def max_violation(aux) -> float:
    """V = max(0, max_kj g_kj): the largest constraint violation (aux["g"] is -1 on the
    entries that carry no constraint, so a problem without constraints has V = 0)."""
    return max(0.0, float(np.max(np.asarray(aux["g"]))))


def merit_of(aux, rho: float, rho0: float):
    """The merit (module doc): aux["merit"] (terms + the problem's own penalty rho0 times
    the violation, whatever rho the augmented Lagrangian runs at); None for an invalid
    evaluation. rho, rho0: kept for the call sites' record."""
    del rho, rho0
    if not bool(aux["valid"]):
        return None
    return float(aux["merit"])


def multiplier_update(lam, g, cmask, rho: float) -> np.ndarray:
    """First-order PHR update lam <- max(0, lam + 2 rho g) on the constrained entries
    (cmask > 0), 0 elsewhere; lam, g: (K, M), cmask: (M,)."""
    lam, g = np.asarray(lam, dtype=float), np.asarray(g, dtype=float)
    cm = np.broadcast_to(np.asarray(cmask) > 0, lam.shape)
    return np.where(cm, np.maximum(0.0, lam + 2.0 * rho * g), 0.0)


class _Multipliers:
    """The Problem's lam and rho: set per start / round (Problem.with_multipliers),
    restored at the end."""

    def __init__(self, problem):
        self.problem = problem
        self.lam0 = np.asarray(problem.data["lam"])
        self.rho_arr0 = problem.data["rho"]
        self.rho0 = float(np.asarray(self.rho_arr0))
        self.shape = self.lam0.shape
        self.cmask = np.asarray(problem.data["cmask"])

    def set(self, lam, rho):
        self.problem.with_multipliers(np.asarray(lam, dtype=float).reshape(self.shape), rho)

    def restore(self):
        self.problem.with_multipliers(self.lam0, self.rho0)


def _al_fresh() -> dict:
    return {"outer": 0, "round_it": 0, "v_prev": None, "best": None, "best_key": None,
            "ls_stalls": 0}


AL_MAX_STALLS = 2  # rounds in a row ending in a failed line search, V not reduced: stop


def _al_decide(al, lam, rho, aux, converged, cfg, mult, tag, progress, messages):
    """End of an inner round at the current iterate (aux): (stop message | None, lam, rho,
    changed); stop None and changed: the multipliers (or rho) were updated (module doc,
    "Constraints"); stop None and not changed (lam stays 0 at a point where no constraint
    is active): the round goes on, L and the L-BFGS memory unchanged, no update counted."""
    v = max_violation(aux)
    if v <= cfg.al_tol and converged is not None:
        return (f"feasible (max g = {v:.2e} <= al_tol) and the inner round converged "
                f"({converged})"), lam, rho, False
    if converged is not None and converged.startswith("line search failed") \
            and al["v_prev"] is not None and v >= al["v_prev"]:
        al["ls_stalls"] += 1  # the line search failed with the violation not reduced
        if al["ls_stalls"] >= AL_MAX_STALLS:
            return (f"stalled: {AL_MAX_STALLS} rounds in a row ended in a failed line search "
                    f"with the violation not reduced (max g = {v:.2e}): a local minimum of "
                    "the violation or a rough objective"), lam, rho, False
    else:
        al["ls_stalls"] = 0
    lam_arr = np.asarray(lam, dtype=float).reshape(mult.shape)
    lam_new = multiplier_update(lam_arr, aux["g"], mult.cmask, rho)
    rho_new = rho
    if al["v_prev"] is not None and v > cfg.al_tol and v > al["v_prev"] / 4.0:
        rho_new = rho * cfg.al_rho_growth
    if rho_new == rho and np.array_equal(lam_new, lam_arr):
        al["round_it"] = 0
        return None, lam, rho, False
    if al["outer"] >= cfg.al_outer:
        return (f"al_outer = {cfg.al_outer} multiplier updates done (max g = {v:.2e})"), lam, \
            rho, False
    al["v_prev"] = v
    al["outer"] += 1
    al["round_it"] = 0
    msg = (f"{tag} multiplier update {al['outer']}: max g = {v:.3e}, |lam| = "
           f"{np.linalg.norm(lam_new):.4g}, rho = {rho_new:.4g}"
           + (f" (x{cfg.al_rho_growth:g}: violation not down 4x)" if rho_new != rho else ""))
    progress(msg)
    messages.append(msg)
    return None, lam_new.ravel().tolist(), rho_new, True


def _al_improves(al, merit, aux, cfg) -> bool:
    """Whether this evaluation beats the start's best so far (feasible, V <= al_tol, first;
    then the lowest merit); if so its key is kept and the caller stores its record."""
    key = [0 if max_violation(aux) <= cfg.al_tol else 1, merit]
    if al["best_key"] is None or key < al["best_key"]:
        al["best_key"] = key
        return True
    return False


def _record(problem, u, j, g, aux, start, it, sims, al_mode, merit=None, lam=None, rho=None,
            outer=None) -> dict:
    """A history entry at u (J: the minimised function; with the augmented Lagrangian the
    merit, max g, |lam|, rho and the round as well)."""
    design = problem.design
    x = np.asarray(design.x_of_u(jnp.asarray(u)))
    h = {"start": start, "it": it, "J": j, "terms": float(aux["terms"]),
         "penalty": float(aux["penalty"]), "grad_norm": float(np.linalg.norm(g)),
         "u": np.asarray(u).tolist(), "x": x.tolist(),
         "constraints": np.asarray(aux["constraint_ratio"]).tolist(), "sims": sims}
    if al_mode:
        h.update({"merit": merit, "max_g": max_violation(aux),
                  "lam_norm": float(np.linalg.norm(lam)), "rho": rho, "outer": outer})
    return h


def _best_record(h, cfg) -> dict:
    """A start's result from its best evaluation's record: J is the merit (what every
    method is compared on), J_al the augmented Lagrangian value."""
    r = dict(h)
    r["J_al"], r["J"] = h["J"], h["merit"]
    r["penalty"] = h["merit"] - h["terms"]
    r["feasible"] = h["max_g"] <= cfg.al_tol
    return r


def _progress_line(problem, cfg, h, aux, t0, tag):
    design = problem.design
    cons = ", ".join(f"{k} {v:.3f}" for k, v in zip(problem.constraints,
                     _cons_vals(problem, aux), strict=True))
    al = ""
    if "merit" in h:
        al = f"merit {h['merit']:.6g}, max g {h['max_g']:.2e}, |lam| {h['lam_norm']:.3g}  "
    return (f"[{tag} {cfg.method}] it {h['it']:3d}  J = {h['J']:.6g}  "
            f"(terms {h['terms']:.5g}, penalty {h['penalty']:.3g})  {al}"
            f"{'constraints ' + cons + '  ' if cons else ''}|g| = {h['grad_norm']:.2e}  "
            + "  ".join(f"{k} = {v:.4g}" for k, v in design.describe(np.asarray(h["x"])).items())
            + f"  [{h['sims']:.0f} sims, {time.time() - t0:.0f} s]")


def optimise(problem, cfg: OptConfig, checkpoint=None, progress=print, interrupt_at=None,
             grad_cost=1.0) -> dict:
    """Multi-start optimisation of ``problem``; returns a JSON-ready dict.

    checkpoint: path of the JSON checkpoint (resumed from if it exists); interrupt_at:
    raise Interrupted after the checkpoint written at that global iteration count (batched:
    at that round). grad_cost: forward-evaluation equivalents of one value_and_grad
    (measure_grad_cost). ``cfg.constraints`` and ``cfg.batched``: module doc. The Problem's
    multipliers and rho are restored on return (and on any exception).
    """
    cfg.validate()
    mult = _Multipliers(problem)
    try:
        if cfg.batched:
            return _optimise_batched(problem, cfg, checkpoint, progress, interrupt_at,
                                     grad_cost, mult)
        return _optimise_sequential(problem, cfg, checkpoint, progress, interrupt_at,
                                    grad_cost, mult)
    finally:
        mult.restore()


def _optimise_sequential(problem, cfg, checkpoint, progress, interrupt_at, grad_cost, mult):
    design = problem.design
    al_mode = cfg.constraints == "augmented_lagrangian"
    if cfg.method == "adam":
        opt = optax.adam(cfg.lr)
    else:  # L-BFGS direction (two-loop recursion); the line search is below
        opt = optax.chain(optax.scale_by_lbfgs(), optax.scale(-1.0))
    upd_fn = _update_fn(opt)
    starts = start_points(problem, cfg)
    ckpt = Path(checkpoint) if checkpoint else None
    lam_zero = np.zeros(mult.shape).ravel().tolist()
    st = {"start": 0, "it": 0, "global_it": 0, "u": starts[0].tolist(), "u_prev": None,
          "lr_scale": 1.0, "rejects": 0, "history": [], "evals": [], "messages": [],
          "finished": [], "best_hist": []}
    if al_mode:
        st.update({"lam": lam_zero, "rho": mult.rho0, "al": _al_fresh()})
    opt_state = opt.init(jnp.asarray(starts[0]))
    prev_state = opt_state
    if ckpt is not None and ckpt.exists():
        _check_mode(ckpt, "sequential")
        st, (opt_state, prev_state) = load_checkpoint(ckpt, (opt_state, opt_state))
        progress(f"resumed from {ckpt} at start {st['start']}, iteration {st['it']}")
    t0 = time.time()
    n_sim = problem.sims_per_eval
    if al_mode:
        mult.set(st["lam"], st["rho"])

    def sims_now():
        return n_sim * sum(e["cost"] for e in st["evals"])

    def evaluate(u):
        j, g, aux = problem.value_and_grad(np.asarray(u))
        ok = bool(aux["valid"]) and np.all(np.isfinite(g)) and math.isfinite(j)
        if not al_mode:
            st["evals"].append({"J": j if ok else None, "valid": ok, "cost": grad_cost})
            return j, g, aux, ok
        m = merit_of(aux, st["rho"], mult.rho0) if ok else None
        st["evals"].append({"J": m, "valid": ok, "cost": grad_cost})
        if ok and _al_improves(st["al"], m, aux, cfg):
            st["al"]["best"] = _best_record(_record(
                problem, np.asarray(u, dtype=float), j, g, aux, st["start"], st["it"],
                sims_now(), True, m, st["lam"], st["rho"], st["al"]["outer"]), cfg)
        return j, g, aux, ok

    def reject(u_bad, aux, why=None):
        why = why or (_reason(aux) if not aux["valid"] else "non-finite gradient")
        msg = (f"[start {st['start']}] iteration {st['it']}: design step rejected: {why}; "
               f"x = {design.describe(np.asarray(design.x_of_u(jnp.asarray(u_bad))))}")
        progress(msg)
        st["messages"].append(msg)

    def al_end_round(aux, converged):
        """(stop message | None, changed): a multiplier update or the start's end."""
        stop, st["lam"], st["rho"], changed = _al_decide(
            st["al"], st["lam"], st["rho"], aux, converged, cfg, mult, f"[start {st['start']}]",
            progress, st["messages"])
        if changed:
            mult.set(st["lam"], st["rho"])
            st["best_hist"] = []
        return stop, changed

    while st["start"] < len(starts):
        u = np.asarray(st["u"], dtype=float)
        cur = None  # (J, grad, aux) at u
        stop = None
        while st["it"] < cfg.max_iter:
            if cur is None:
                j, g, aux, ok = evaluate(u)
                if not ok:
                    reject(u, aux)
                    st["rejects"] += 1
                    if st["u_prev"] is None or st["rejects"] >= cfg.max_rejects:
                        stop = f"{st['rejects']} consecutive rejections"
                        break
                    u = np.asarray(st["u_prev"])
                    st["lr_scale"] *= 0.5
                    opt_state = prev_state
                    st["it"] += 1
                    continue
                cur = (j, g, aux)
            j, g, aux = cur
            st["rejects"] = 0
            if al_mode:
                h = _record(problem, u, j, g, aux, st["start"], st["it"], sims_now(), True,
                            merit_of(aux, st["rho"], mult.rho0), st["lam"], st["rho"],
                            st["al"]["outer"])
                if st["al"]["v_prev"] is None:
                    st["al"]["v_prev"] = h["max_g"]
            else:
                h = _record(problem, u, j, g, aux, st["start"], st["it"], sims_now(), False)
            gn = h["grad_norm"]
            st["history"].append(h)
            progress(_progress_line(problem, cfg, h, aux, t0, f"start {st['start']}"))
            tick(progress, st["start"] * cfg.max_iter + st["it"] + 1, len(starts) * cfg.max_iter,
                 f"{cfg.method} iterations (at most)")
            if al_mode:  # the best L of this round (L changes with lam)
                best_now = min(e["J"] for e in st["history"] if e["start"] == st["start"]
                               and e["outer"] == st["al"]["outer"])
            else:
                best_now = min(e["J"] for e in st["history"] if e["start"] == st["start"])
            st["best_hist"].append(best_now)
            st["it"] += 1
            st["global_it"] += 1
            inner = None
            if gn < cfg.gtol:
                inner = f"gradient norm {gn:.2e} < gtol"
            elif len(st["best_hist"]) > cfg.patience:
                old = st["best_hist"][-1 - cfg.patience]
                if old - best_now <= cfg.ftol * abs(old):
                    inner = f"best J improved < ftol over {cfg.patience} iterations"
            updated = False
            if al_mode:
                st["al"]["round_it"] += 1
                if inner is not None or st["al"]["round_it"] >= cfg.al_inner:
                    stop, updated = al_end_round(aux, inner)
            else:
                stop = inner
            if updated:  # L changed: fresh memory, re-evaluate at u
                opt_state = opt.init(jnp.asarray(u))
                prev_state = opt_state
                cur = None
            elif stop is None:
                st["u_prev"] = u.tolist()
                prev_state = opt_state
                d, opt_state = upd_fn(jnp.asarray(g), opt_state, jnp.asarray(u))
                d = np.asarray(d)
                if cfg.method == "adam":
                    u = u + st["lr_scale"] * d
                    cur = None
                else:
                    u, cur, opt_state, why = _line_search(u, j, g, d, opt_state, opt, evaluate,
                                                          reject, cfg)
                    if cur is None:
                        if al_mode:  # infeasible here (else it stops): lam changes
                            stop, _ = al_end_round(aux, why)
                            if stop is None:
                                opt_state = opt.init(jnp.asarray(u))
                                prev_state = opt_state
                        else:
                            stop = why
            st["u"] = np.asarray(u).tolist()
            if stop is not None:
                break
            if ckpt is not None and st["global_it"] % cfg.checkpoint_every == 0:
                save_checkpoint(ckpt, st, (opt_state, prev_state))
                if interrupt_at is not None and st["global_it"] >= interrupt_at:
                    raise Interrupted(f"interrupted after iteration {st['global_it']}")
        msg = f"[start {st['start']}] stop at iteration {st['it'] - 1}: " + \
            (stop or f"max_iter = {cfg.max_iter}")
        st["messages"].append(msg)
        progress(msg)
        if al_mode:
            if st["al"]["best"] is not None:
                st["finished"].append(st["al"]["best"])
        else:
            mine = [e for e in st["history"] if e["start"] == st["start"]]
            if mine:
                st["finished"].append(min(mine, key=lambda e: e["J"]))
        st["start"] += 1
        st["it"], st["rejects"], st["lr_scale"], st["u_prev"], st["best_hist"] = 0, 0, 1.0, \
            None, []
        if al_mode:
            st["lam"], st["rho"], st["al"] = lam_zero, mult.rho0, _al_fresh()
            mult.set(st["lam"], st["rho"])
        if st["start"] < len(starts):
            st["u"] = starts[st["start"]].tolist()
            opt_state = opt.init(jnp.asarray(st["u"]))
            prev_state = opt_state
        if ckpt is not None:
            save_checkpoint(ckpt, st, (opt_state, prev_state))
    return _result(problem, cfg, st["finished"], st, grad_cost, t0)


def _result(problem, cfg, finished, st, grad_cost, t0, **extra) -> dict:
    if not finished:
        raise RuntimeError("no valid design was evaluated: " + "; ".join(st["messages"]))
    if cfg.constraints == "augmented_lagrangian":
        best = min(finished, key=lambda e: (not e["feasible"], e["J"]))
    else:
        best = min(finished, key=lambda e: e["J"])
    n_sim = problem.sims_per_eval
    return {"method": cfg.method, "config": dataclasses.asdict(cfg), "best": best,
            "starts": finished, "history": st["history"], "evals": st["evals"],
            "messages": st["messages"], "grad_cost": grad_cost, "sims_per_eval": n_sim,
            "sims_total": n_sim * sum(e["cost"] for e in st["evals"]),
            "wall_s": time.time() - t0, **extra}


def values_and_grads_with_multipliers(problem, us, lams, rhos):
    """(L (P,), dL/du (P, n), aux) of P designs, design p with its own multipliers
    ``lams[p]`` (K, M) and penalty ``rhos[p]`` (Problem.values_and_grads)."""
    return problem.values_and_grads(us, lams, rhos)


def _optimise_batched(problem, cfg, checkpoint, progress, interrupt_at, grad_cost, mult):
    """Lock-step multi-start (module doc, "Batched multi-start")."""
    al_mode = cfg.constraints == "augmented_lagrangian"
    opt = optax.chain(optax.scale_by_lbfgs(), optax.scale(-1.0))
    upd_fn = _update_fn(opt)
    starts = start_points(problem, cfg)
    n_p = len(starts)
    ckpt = Path(checkpoint) if checkpoint else None
    lam_zero = np.zeros(mult.shape).ravel().tolist()

    def fresh(u):
        s = {"u": np.asarray(u).tolist(), "phase": "eval", "it": 0, "rejects": 0,
             "u_prev": None, "best_hist": [], "d": None, "step": None, "slope": None,
             "ls_n": 0, "cur": None}
        if al_mode:
            s.update({"lam": lam_zero, "rho": mult.rho0, "al": _al_fresh()})
        return s

    st = {"mode": "batched", "round": 0, "S": [fresh(u) for u in starts], "history": [],
          "evals": [], "messages": [], "finished": [None] * n_p}
    opts = [opt.init(jnp.asarray(u)) for u in starts]
    prevs = list(opts)
    if ckpt is not None and ckpt.exists():
        _check_mode(ckpt, "batched")
        st, (opts, prevs) = load_checkpoint(ckpt, (opts, prevs))
        opts, prevs = list(opts), list(prevs)
        progress(f"resumed from {ckpt} at round {st['round']}")
    t0 = time.time()
    n_sim = problem.sims_per_eval
    design = problem.design
    S = st["S"]

    def sims_now():
        return n_sim * sum(e["cost"] for e in st["evals"])

    def pending(p):
        s = S[p]
        u = np.asarray(s["u"], dtype=float)
        if s["phase"] == "trial":
            return u + s["step"] * np.asarray(s["d"], dtype=float)
        return u

    def reject(p, u_bad, aux):
        why = _reason(aux) if not aux["valid"] else "non-finite gradient"
        msg = (f"[start {p}] iteration {S[p]['it']}: design step rejected: {why}; "
               f"x = {design.describe(np.asarray(design.x_of_u(jnp.asarray(u_bad))))}")
        progress(msg)
        st["messages"].append(msg)

    def finish(p, why):
        s = S[p]
        s["phase"] = "done"
        msg = f"[start {p}] stop at iteration {s['it'] - 1}: {why}"
        st["messages"].append(msg)
        progress(msg)
        if al_mode:
            st["finished"][p] = s["al"]["best"]
        else:
            mine = [e for e in st["history"] if e["start"] == p]
            st["finished"][p] = min(mine, key=lambda e: e["J"]) if mine else None

    def end_round(p, aux, converged):
        s = S[p]
        stop, s["lam"], s["rho"], changed = _al_decide(
            s["al"], s["lam"], s["rho"], aux, converged, cfg, mult, f"[start {p}]", progress,
            st["messages"])
        if changed:
            s["best_hist"] = []
            opts[p] = opt.init(jnp.asarray(s["u"]))
            prevs[p] = opts[p]
            s["phase"], s["cur"] = "eval", None
        return stop, changed

    def accept(p, u, j, g, aux):
        s = S[p]
        s["u"], s["rejects"] = np.asarray(u).tolist(), 0
        if al_mode:
            h = _record(problem, u, j, g, aux, p, s["it"], sims_now(), True,
                        merit_of(aux, s["rho"], mult.rho0), s["lam"], s["rho"],
                        s["al"]["outer"])
            if s["al"]["v_prev"] is None:
                s["al"]["v_prev"] = h["max_g"]
        else:
            h = _record(problem, u, j, g, aux, p, s["it"], sims_now(), False)
        st["history"].append(h)
        progress(_progress_line(problem, cfg, h, aux, t0, f"start {p}"))
        mine = [e["J"] for e in st["history"] if e["start"] == p
                and (not al_mode or e["outer"] == s["al"]["outer"])]
        best_now = min(mine)
        s["best_hist"].append(best_now)
        s["it"] += 1
        gn = h["grad_norm"]
        inner = None
        if gn < cfg.gtol:
            inner = f"gradient norm {gn:.2e} < gtol"
        elif len(s["best_hist"]) > cfg.patience:
            old = s["best_hist"][-1 - cfg.patience]
            if old - best_now <= cfg.ftol * abs(old):
                inner = f"best J improved < ftol over {cfg.patience} iterations"
        stop, updated = inner, False
        if al_mode:
            stop = None
            s["al"]["round_it"] += 1
            if inner is not None or s["al"]["round_it"] >= cfg.al_inner:
                stop, updated = end_round(p, aux, inner)
        if stop is not None:
            return finish(p, stop)
        if s["it"] >= cfg.max_iter:
            return finish(p, f"max_iter = {cfg.max_iter}")
        if updated:
            return None
        s["u_prev"] = s["u"]
        prevs[p] = opts[p]
        d, opts[p] = upd_fn(jnp.asarray(g), opts[p], jnp.asarray(u))
        d = np.asarray(d, dtype=float)
        slope = float(np.dot(g, d))
        if not slope < 0:  # not a descent direction: reset the memory (steepest descent)
            opts[p] = opt.init(jnp.asarray(u))
            d = -np.asarray(g, dtype=float)
            slope = float(np.dot(g, d))
        s.update({"phase": "trial", "d": d.tolist(), "slope": slope, "ls_n": 0,
                  "step": min(1.0, MAX_STEP_U / max(float(np.max(np.abs(d))), 1e-300)),
                  "cur": {"j": j, "cg": np.asarray(aux["g"]).tolist()}})
        return None

    def process(p, j, g, aux, ok):
        s = S[p]
        u = pending(p)
        if s["phase"] == "eval":
            if ok:
                return accept(p, u, j, g, aux)
            reject(p, u, aux)
            s["rejects"] += 1
            if s["u_prev"] is None or s["rejects"] >= cfg.max_rejects:
                return finish(p, f"{s['rejects']} consecutive rejections")
            s["u"] = s["u_prev"]
            opts[p] = prevs[p]
            s["it"] += 1
            if s["it"] >= cfg.max_iter:
                finish(p, f"max_iter = {cfg.max_iter}")
            return None
        if not ok:
            reject(p, u, aux)
        elif j <= s["cur"]["j"] + ARMIJO_C1 * s["step"] * s["slope"]:
            return accept(p, u, j, g, aux)
        s["step"] *= 0.5
        s["ls_n"] += 1
        if s["ls_n"] >= MAX_LS:
            why = f"line search failed after {MAX_LS} trials"
            if not al_mode:
                return finish(p, why)
            stop, _ = end_round(p, {"g": np.asarray(s["cur"]["cg"])}, why)
            if stop is not None:
                return finish(p, stop)
            if s["it"] >= cfg.max_iter:
                return finish(p, f"max_iter = {cfg.max_iter}")
        return None

    if al_mode:
        mult.set(lam_zero, mult.rho0)  # the shared data stay at the problem's own values
    while any(s["phase"] != "done" for s in S):
        act = [p for p in range(n_p) if S[p]["phase"] != "done"]
        rows = [p if p in act else act[0] for p in range(n_p)]  # padding: an active row
        us = np.stack([pending(p) for p in rows])
        if al_mode:
            lams = np.stack([np.asarray(S[p]["lam"]).reshape(mult.shape) for p in rows])
            js, gs, auxs = values_and_grads_with_multipliers(
                problem, us, lams, np.array([S[p]["rho"] for p in rows]))
        else:
            js, gs, auxs = problem.values_and_grads(us)
        for p in range(n_p):
            if p not in act:
                st["evals"].append({"J": None, "valid": False, "cost": grad_cost, "start": p,
                                    "padding": True})
                continue
            aux = {k: v[p] for k, v in auxs.items()}
            j, g = float(js[p]), np.asarray(gs[p])
            ok = bool(aux["valid"]) and bool(np.all(np.isfinite(g))) and math.isfinite(j)
            if al_mode:
                m = merit_of(aux, S[p]["rho"], mult.rho0) if ok else None
                st["evals"].append({"J": m, "valid": ok, "cost": grad_cost, "start": p})
                s_p = S[p]
                if ok and _al_improves(s_p["al"], m, aux, cfg):
                    s_p["al"]["best"] = _best_record(_record(
                        problem, pending(p), j, g, aux, p, s_p["it"], sims_now(), True, m,
                        s_p["lam"], s_p["rho"], s_p["al"]["outer"]), cfg)
            else:
                st["evals"].append({"J": j if ok else None, "valid": ok, "cost": grad_cost,
                                    "start": p})
            process(p, j, g, aux, ok)
        st["round"] += 1
        tick(progress, sum(min(s["it"], cfg.max_iter) for s in S), n_p * cfg.max_iter,
             f"{cfg.method} iterations (at most), batched")
        if ckpt is not None:
            save_checkpoint(ckpt, st, (opts, prevs))
            if interrupt_at is not None and st["round"] >= interrupt_at:
                raise Interrupted(f"interrupted after round {st['round']}")
    finished = [f for f in st["finished"] if f is not None]
    n_designs = len(st["evals"])
    return _result(problem, cfg, finished, st, grad_cost, t0, batch_rounds=st["round"],
                   designs_computed=n_designs,
                   padded_evals=sum(1 for e in st["evals"] if e.get("padding")))


MAX_STEP_U = 1.0  # largest first trial step of the line search, max |du| [-]
ARMIJO_C1 = 1e-4
MAX_LS = 8


def _line_search(u, j, g, d, state, opt, evaluate, reject, cfg):
    """Backtracking (Armijo) line search along the L-BFGS direction d; every trial is one
    value_and_grad (its gradient is the next iteration's). The first trial step is 1,
    capped so that max |du| <= MAX_STEP_U; invalid trials are rejected with a message and
    halve the step. If d is not a descent direction the memory is reset (steepest descent).
    Returns (u_new, (J, g, aux) | None, state, reason)."""
    slope = float(np.dot(g, d))
    if not slope < 0:
        state = opt.init(jnp.asarray(u))
        d = -g
        slope = float(np.dot(g, d))
    step = min(1.0, MAX_STEP_U / max(float(np.max(np.abs(d))), 1e-300))
    for _ in range(MAX_LS):
        u_try = u + step * d
        jt, gt, auxt, ok = evaluate(u_try)
        if not ok:
            reject(u_try, auxt)
        elif jt <= j + ARMIJO_C1 * step * slope:
            return u_try, (jt, gt, auxt), state, None
        step *= 0.5
    return u, None, state, f"line search failed after {MAX_LS} trials"


def _update_fn(opt):
    """The optax update, jitted. optax's internals mix int32 step counts with int64 and
    Python floats, so the update runs under standard dtype promotion even where the caller
    (the test suite) asks for strict promotion; our own code stays strict."""

    def update(g, s, u):
        with jax.numpy_dtype_promotion("standard"):
            return opt.update(g, s, u)

    return jax.jit(update)


def _cons_vals(problem, aux):
    idx = [problem.names.index(k) for k in problem.constraints]
    return [float(aux["constraint_ratio"][i]) for i in idx]
