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
* L-BFGS (``optax.lbfgs()``, zoom line search, strong Wolfe): every value the line search
  asks for is one value_and_grad; the accepted point's value and gradient are reused
  (``optax.value_and_grad_from_state``). Evaluations are counted by a host callback inside
  the objective, so nothing the line search does goes uncounted.

Rejection: an evaluation whose metrics are not finite, or which drives a gas volume below
GAS_FRAC_MIN of its reference volume (objectives.py), is invalid. If the design a step
produced is invalid the step is rejected with a message: the previous design is restored,
Adam's step is halved (L-BFGS: memory reset); after ``max_rejects`` consecutive rejections
the start stops. Invalid values are never recorded as results (no NaN is written).

Stopping rules (each start): ``max_iter`` iterations; gradient norm in u below ``gtol``;
relative decrease of the best objective below ``ftol`` over ``patience`` iterations.

Checkpoint: every ``checkpoint_every`` iterations the whole runner state (current start,
u, optimiser state leaves, history, counters, finished starts) is written to one .npz file
through a temporary file and ``os.replace`` (atomic on POSIX): a run killed at any moment
leaves the previous checkpoint intact, and a resumed run repeats exactly the computation
of an uninterrupted one (same inputs, deterministic CPU kernels), so it ends with the same
design (tests/test_optimize_run.py).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

__all__ = ["OptConfig", "optimise", "measure_grad_cost", "Interrupted"]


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
def _save(path: Path, state: dict, opt_state):
    leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(opt_state)]
    meta = json.dumps(state, default=_json_default)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, meta=np.array(meta), n_leaves=np.array(len(leaves)),
                 **{f"leaf{i}": x for i, x in enumerate(leaves)})
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _load(path: Path, template):
    with np.load(path, allow_pickle=False) as z:
        state = json.loads(str(z["meta"]))
        leaves = [jnp.asarray(z[f"leaf{i}"]) for i in range(int(z["n_leaves"]))]
    treedef = jax.tree_util.tree_structure(template)
    return state, jax.tree_util.tree_unflatten(treedef, leaves)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(type(o))


# ----------------------------------------------------------------------------- runner
def _reason(aux) -> str:
    from optimize.objectives import GAS_FRAC_MIN

    if not np.all(np.isfinite(aux["mbar"])):
        return "non-finite metrics (NaN/inf in the simulation)"
    if aux["gas_frac_min"] < GAS_FRAC_MIN:
        return (f"gas volume down to {100 * aux['gas_frac_min']:.1f} % of its reference "
                f"(limit {100 * GAS_FRAC_MIN:.0f} %)")
    return "diverged run (hull peak acceleration above the limit)"


def optimise(problem, cfg: OptConfig, checkpoint=None, progress=print, interrupt_at=None,
             grad_cost=1.0) -> dict:
    """Multi-start optimisation of ``problem``; returns a JSON-ready dict.

    checkpoint: path of the .npz checkpoint (resumed from if it exists); interrupt_at:
    raise Interrupted after the checkpoint written at that global iteration count.
    grad_cost: forward-evaluation equivalents of one value_and_grad (measure_grad_cost).
    """
    cfg.validate()
    design = problem.design
    if cfg.method == "adam":
        opt = optax.adam(cfg.lr)
    else:
        opt = optax.lbfgs()
    records = []

    def record(u, j, aux):
        records.append((np.asarray(u), float(j), jax.tree_util.tree_map(np.asarray, aux)))

    f = problem.value_fn(record)

    if cfg.method == "adam":
        vg = jax.jit(lambda u: jax.value_and_grad(f)(u))
    else:
        vgs = optax.value_and_grad_from_state(f)

        @jax.jit
        def lbfgs_step(u, state):
            v, g = vgs(u, state=state)
            upd, state = opt.update(g, state, u, value=v, grad=g, value_fn=f)
            return optax.apply_updates(u, upd), state

    starts = start_points(problem, cfg)
    ckpt = Path(checkpoint) if checkpoint else None
    st = {"start": 0, "it": 0, "global_it": 0, "u": starts[0].tolist(), "u_prev": None,
          "lr_scale": 1.0, "rejects": 0, "history": [], "evals": [], "messages": [],
          "finished": [], "best_hist": []}
    opt_state = opt.init(jnp.asarray(starts[0]))
    prev_state = opt_state
    if ckpt is not None and ckpt.exists():
        st, (opt_state, prev_state) = _load(ckpt, (opt_state, opt_state))
        progress(f"resumed from {ckpt} at start {st['start']}, iteration {st['it']}")
    t0 = time.time()
    n_sim = problem.sims_per_eval

    def log_eval(j, aux, kind):
        st["evals"].append({"J": j if aux["valid"] else None, "valid": bool(aux["valid"]),
                            "cost": grad_cost if kind == "vg" else 1.0})

    while st["start"] < len(starts):
        u = jnp.asarray(st["u"])
        while st["it"] < cfg.max_iter:
            records.clear()
            if cfg.method == "adam":
                j, g = vg(u)
                g = np.asarray(g)
                rec = records[-1]
            else:
                u_new, new_state = lbfgs_step(u, opt_state)
                evals = list(records)
                for _, jj, aa in evals:
                    log_eval(jj, aa, "vg")
                match = [r for r in evals if np.array_equal(r[0], np.asarray(u_new))]
                if not match:  # line search returned a point it did not evaluate
                    records.clear()
                    jax.jit(jax.value_and_grad(f))(u_new)
                    log_eval(records[-1][1], records[-1][2], "vg")
                    match = records[-1:]
                rec = match[-1]
                g = np.asarray(optax.tree_utils.tree_get(new_state, "grad"))
            aux = rec[2]
            if cfg.method == "adam":
                log_eval(rec[1], aux, "vg")
            if not aux["valid"] or not np.all(np.isfinite(g)):
                why = _reason(aux) if not aux["valid"] else "non-finite gradient"
                msg = (f"[start {st['start']}] iteration {st['it']}: design step rejected: "
                       f"{why}; x = {design.describe(np.asarray(design.x_of_u(rec[0])))}")
                progress(msg)
                st["messages"].append(msg)
                st["rejects"] += 1
                if st["u_prev"] is None or st["rejects"] >= cfg.max_rejects:
                    st["messages"].append(f"[start {st['start']}] stopped: {st['rejects']} "
                                          "consecutive rejections")
                    break
                u = jnp.asarray(st["u_prev"])
                if cfg.method == "adam":
                    st["lr_scale"] *= 0.5
                    opt_state = prev_state
                else:
                    opt_state = opt.init(u)
                st["it"] += 1
                continue
            st["rejects"] = 0
            if cfg.method == "lbfgs":
                u, opt_state = u_new, new_state
            j = rec[1]
            x = np.asarray(design.x_of_u(jnp.asarray(rec[0])))
            gn = float(np.linalg.norm(g))
            h = {"start": st["start"], "it": st["it"], "J": j, "terms": float(aux["terms"]),
                 "penalty": float(aux["penalty"]), "grad_norm": gn, "u": rec[0].tolist(),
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
            mine = [e["J"] for e in st["history"] if e["start"] == st["start"]]
            best_now = min(mine)
            st["best_hist"].append(best_now)
            st["it"] += 1
            st["global_it"] += 1
            stop = None
            if gn < cfg.gtol:
                stop = f"gradient norm {gn:.2e} < gtol"
            elif len(st["best_hist"]) > cfg.patience:
                old = st["best_hist"][-1 - cfg.patience]
                if old - best_now <= cfg.ftol * abs(old):
                    stop = f"best J improved < ftol over {cfg.patience} iterations"
            if stop is None and cfg.method == "adam":
                st["u_prev"] = np.asarray(u).tolist()
                prev_state = opt_state
                upd, opt_state = opt.update(jnp.asarray(g), opt_state, u)
                u = u + st["lr_scale"] * upd
            elif stop is None:
                st["u_prev"] = np.asarray(u).tolist()
            st["u"] = np.asarray(u).tolist()
            if stop is not None:
                st["messages"].append(f"[start {st['start']}] stop at iteration "
                                      f"{st['it'] - 1}: {stop}")
                progress(st["messages"][-1])
                break
            if ckpt is not None and st["global_it"] % cfg.checkpoint_every == 0:
                _save(ckpt, st, (opt_state, prev_state))
                if interrupt_at is not None and st["global_it"] >= interrupt_at:
                    raise Interrupted(f"interrupted after iteration {st['global_it']}")
        else:
            st["messages"].append(f"[start {st['start']}] stop: max_iter = {cfg.max_iter}")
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
            _save(ckpt, st, (opt_state, prev_state))
    if not st["finished"]:
        raise RuntimeError("no valid design was evaluated: " + "; ".join(st["messages"]))
    best = min(st["finished"], key=lambda e: e["J"])
    return {"method": cfg.method, "config": dataclasses.asdict(cfg), "best": best,
            "starts": st["finished"], "history": st["history"], "evals": st["evals"],
            "messages": st["messages"], "grad_cost": grad_cost, "sims_per_eval": n_sim,
            "sims_total": n_sim * sum(e["cost"] for e in st["evals"]),
            "wall_s": time.time() - t0}


def _cons_vals(problem, aux):
    idx = [problem.names.index(k) for k in problem.constraints]
    return [float(aux["constraint_ratio"][i]) for i in idx]
