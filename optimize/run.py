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
           "load_checkpoint"]


@dataclasses.dataclass(frozen=True)
class OptConfig:
    """method: "adam" or "lbfgs"; max_iter per start; lr: Adam step in u; gtol, ftol,
    patience: stopping rules; starts: number of starts (the first is the baseline design,
    the others uniform in sigmoid(u) on [0.15, 0.85], seeded by start_seed);
    checkpoint_every: iterations between checkpoints; max_rejects: consecutive rejections
    that stop a start."""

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

    def validate(self):
        if self.method not in ("adam", "lbfgs"):
            raise ValueError(f"method = {self.method!r}; allowed: adam, lbfgs")
        for k in ("max_iter", "starts", "checkpoint_every", "patience", "max_rejects"):
            v = getattr(self, k)
            if int(v) != v or v < 1:
                raise ValueError(f"{k} = {v!r}; allowed: integer >= 1")
        for k in ("lr", "gtol", "ftol"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} = {v!r}; allowed: finite > 0")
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
    return {"forward_s": f, "value_and_grad_s": g, "grad_cost": g / f}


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


# ----------------------------------------------------------------------------- runner
def _reason(aux) -> str:
    if not np.all(np.isfinite(aux["mbar"])):
        return "non-finite metrics (NaN/inf in the simulation)"
    if aux["gas_frac_min"] < GAS_FRAC_MIN:
        return (f"gas volume down to {100 * aux['gas_frac_min']:.1f} % of its reference "
                f"(limit {100 * GAS_FRAC_MIN:.0f} %)")
    return "diverged run (hull peak acceleration above the limit)"


def optimise(problem, cfg: OptConfig, checkpoint=None, progress=print, interrupt_at=None,
             grad_cost=1.0) -> dict:
    """Multi-start optimisation of ``problem``; returns a JSON-ready dict.

    checkpoint: path of the JSON checkpoint (resumed from if it exists); interrupt_at:
    raise Interrupted after the checkpoint written at that global iteration count.
    grad_cost: forward-evaluation equivalents of one value_and_grad (measure_grad_cost).
    """
    cfg.validate()
    design = problem.design
    if cfg.method == "adam":
        opt = optax.adam(cfg.lr)
    else:  # L-BFGS direction (two-loop recursion); the line search is below
        opt = optax.chain(optax.scale_by_lbfgs(), optax.scale(-1.0))
    upd_fn = _update_fn(opt)
    starts = start_points(problem, cfg)
    ckpt = Path(checkpoint) if checkpoint else None
    st = {"start": 0, "it": 0, "global_it": 0, "u": starts[0].tolist(), "u_prev": None,
          "lr_scale": 1.0, "rejects": 0, "history": [], "evals": [], "messages": [],
          "finished": [], "best_hist": []}
    opt_state = opt.init(jnp.asarray(starts[0]))
    prev_state = opt_state
    if ckpt is not None and ckpt.exists():
        st, (opt_state, prev_state) = load_checkpoint(ckpt, (opt_state, opt_state))
        progress(f"resumed from {ckpt} at start {st['start']}, iteration {st['it']}")
    t0 = time.time()
    n_sim = problem.sims_per_eval

    def evaluate(u):
        j, g, aux = problem.value_and_grad(np.asarray(u))
        ok = bool(aux["valid"]) and np.all(np.isfinite(g)) and math.isfinite(j)
        st["evals"].append({"J": j if ok else None, "valid": ok, "cost": grad_cost})
        return j, g, aux, ok

    def reject(u_bad, aux, why=None):
        why = why or (_reason(aux) if not aux["valid"] else "non-finite gradient")
        msg = (f"[start {st['start']}] iteration {st['it']}: design step rejected: {why}; "
               f"x = {design.describe(np.asarray(design.x_of_u(jnp.asarray(u_bad))))}")
        progress(msg)
        st["messages"].append(msg)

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
            x = np.asarray(design.x_of_u(jnp.asarray(u)))
            gn = float(np.linalg.norm(g))
            h = {"start": st["start"], "it": st["it"], "J": j, "terms": float(aux["terms"]),
                 "penalty": float(aux["penalty"]), "grad_norm": gn, "u": u.tolist(),
                 "x": x.tolist(), "constraints": np.asarray(aux["constraint_ratio"]).tolist(),
                 "sims": n_sim * sum(e["cost"] for e in st["evals"])}
            st["history"].append(h)
            cons = ", ".join(f"{k} {v:.3f}" for k, v in zip(problem.constraints,
                             _cons_vals(problem, aux), strict=True))
            progress(f"[start {st['start']} {cfg.method}] it {st['it']:3d}  J = {j:.6g}  "
                     f"(terms {h['terms']:.5g}, penalty {h['penalty']:.3g})  "
                     f"{'constraints ' + cons + '  ' if cons else ''}|g| = {gn:.2e}  "
                     + "  ".join(f"{k} = {v:.4g}" for k, v in design.describe(x).items())
                     + f"  [{h['sims']:.0f} sims, {time.time() - t0:.0f} s]")
            tick(progress, st["start"] * cfg.max_iter + st["it"] + 1, len(starts) * cfg.max_iter,
                 f"{cfg.method} iterations (at most)")
            best_now = min(e["J"] for e in st["history"] if e["start"] == st["start"])
            st["best_hist"].append(best_now)
            st["it"] += 1
            st["global_it"] += 1
            if gn < cfg.gtol:
                stop = f"gradient norm {gn:.2e} < gtol"
            elif len(st["best_hist"]) > cfg.patience:
                old = st["best_hist"][-1 - cfg.patience]
                if old - best_now <= cfg.ftol * abs(old):
                    stop = f"best J improved < ftol over {cfg.patience} iterations"
            if stop is None:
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
        mine = [e for e in st["history"] if e["start"] == st["start"]]
        if mine:
            st["finished"].append(min(mine, key=lambda e: e["J"]))
        st["start"] += 1
        st["it"], st["rejects"], st["lr_scale"], st["u_prev"], st["best_hist"] = 0, 0, 1.0, \
            None, []
        if st["start"] < len(starts):
            st["u"] = starts[st["start"]].tolist()
            opt_state = opt.init(jnp.asarray(st["u"]))
            prev_state = opt_state
        if ckpt is not None:
            save_checkpoint(ckpt, st, (opt_state, prev_state))
    if not st["finished"]:
        raise RuntimeError("no valid design was evaluated: " + "; ".join(st["messages"]))
    best = min(st["finished"], key=lambda e: e["J"])
    return {"method": cfg.method, "config": dataclasses.asdict(cfg), "best": best,
            "starts": st["finished"], "history": st["history"], "evals": st["evals"],
            "messages": st["messages"], "grad_cost": grad_cost, "sims_per_eval": n_sim,
            "sims_total": n_sim * sum(e["cost"] for e in st["evals"]),
            "wall_s": time.time() - t0}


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
