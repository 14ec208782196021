"""optimize/run.py: augmented Lagrangian (PHR) and the batched (lock-step) multi-start.

Most tests use a closed-form Problem stand-in (``Quad``) with the Problem's interface and
its PHR value function (objectives.py): minimise (u0 - 2)^2 + (u1 - 2)^2 + c (u0 - u1)^2
subject to (u0 + u1) / 2 <= 1. KKT point u* = (1, 1), multiplier of g = (u0 + u1)/2 - 1:
mu = 4 (stationarity 2 (u - 2) + mu / 2 = 0). The exterior penalty rho max(0, g)^2 stops
short of it: g_pen = mu / (2 rho) / (1 + ...) ~ 2 / rho (0.02 at rho = 100), above
al_tol = 1e-3, so the penalty run ends infeasible and the augmented Lagrangian must not.
One test runs the README's main job at its --tiny size from the baseline design, which is
infeasible under the stroke constraint (stroke_ratio 1.42)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from optimize import run as run_mod
from optimize.run import Interrupted, OptConfig, max_violation, multiplier_update, optimise
from tests.test_optimize import qc_problem  # noqa: F401  (shared fixture)
from trackjax import read_json

QUIET = {"progress": lambda m: None}


class _Design:
    variables = ("a", "b")
    names = ("a", "b")

    def u0(self):
        return np.array([2.5, 0.5])

    def x_of_u(self, u):
        return u

    def describe(self, x):
        return {"a": float(x[0]), "b": float(x[1])}


class Quad:
    """Closed-form stand-in for optimize.objectives.Problem (K = 1 condition, M = 2 metrics:
    the objective metric and the constrained one); the same PHR value function form."""

    names = ("f", "c")
    constraints = {"c": 1.0}
    sims_per_eval = 3

    def __init__(self, coupling=0.5, rho=100.0):
        self.design = _Design()
        self.base = jnp.asarray(coupling)
        self.data = {"rho": jnp.asarray(rho), "lam": jnp.zeros((1, 2)),
                     "rho_merit": jnp.asarray(rho),
                     "cmask": jnp.array([0.0, 1.0]), "limit": jnp.array([1.0, 1.0])}
        self.rows = 0  # designs computed by values_and_grads
        vg = jax.value_and_grad(self._value, has_aux=True)
        self._vg = jax.jit(vg)
        self._vgs = jax.jit(jax.vmap(vg, in_axes=(0, None, None)))
        axes = {k: (0 if k in ("lam", "rho") else None) for k in self.data}
        self._vgs_each = jax.jit(jax.vmap(vg, in_axes=(0, None, axes)))

    @staticmethod
    def _value(u, base, data):
        f = (u[0] - 2.0) ** 2 + (u[1] - 2.0) ** 2 + base * (u[0] - u[1]) ** 2
        m = jnp.stack([f, 0.5 * (u[0] + u[1])])[None, :]  # (K, M)
        cm = data["cmask"][None, :]
        g = jnp.where(cm > 0, m / data["limit"][None, :] - 1.0, -1.0)
        rho, lam = data["rho"], data["lam"]
        phr = (jnp.maximum(lam + 2.0 * rho * g, 0.0) ** 2 - lam ** 2) / (4.0 * rho)
        pen = jnp.sum(jnp.where(cm > 0, phr, 0.0))
        viol = jnp.sum(jnp.where(cm > 0, jnp.maximum(g, 0.0), 0.0) ** 2)
        aux = {"terms": f, "penalty": pen, "merit": f + data["rho_merit"] * viol,
               "violation": viol,
               "g": g, "valid": jnp.asarray(True), "mbar": m, "gas_frac_min": jnp.asarray(1.0),
               "constraint_ratio": jnp.max(jnp.where(cm > 0, m, -jnp.inf), axis=0)}
        return f + pen, aux

    def with_multipliers(self, lam, rho=None):
        lam = np.asarray(lam, dtype=float)
        assert lam.shape == (1, 2) and np.all(lam >= 0)
        self.data["lam"] = jnp.asarray(lam)
        if rho is not None:
            self.data["rho"] = jnp.asarray(float(rho))

    def value_and_grad(self, u):
        (j, aux), g = self._vg(jnp.asarray(u), self.base, self.data)
        return float(j), np.asarray(g), jax.tree_util.tree_map(np.asarray, aux)

    def values_and_grads(self, us, lams=None, rhos=None):
        self.rows += len(us)
        if lams is None:
            (j, aux), g = self._vgs(jnp.asarray(us), self.base, self.data)
        else:
            data = self.data | {"lam": jnp.asarray(lams), "rho": jnp.asarray(rhos)}
            (j, aux), g = self._vgs_each(jnp.asarray(us), self.base, data)
        return np.asarray(j), np.asarray(g), jax.tree_util.tree_map(np.asarray, aux)


def _cfg(**kw):
    base = {"max_iter": 40, "gtol": 1e-7, "ftol": 1e-10, "starts": 3, "checkpoint_every": 1}
    return OptConfig(**(base | kw))


def test_config_validation_names_field_and_range():
    for kw, pat in (({"constraints": "barrier"}, r"constraints = 'barrier'; allowed: penalty"),
                    ({"al_outer": 0}, r"al_outer = 0; allowed: integer >= 1"),
                    ({"al_inner": 2.5}, r"al_inner = 2.5; allowed: integer >= 1"),
                    ({"al_tol": -1.0}, r"al_tol = -1.0; allowed: finite >= 0"),
                    ({"al_tol": float("nan")}, r"al_tol = nan"),
                    ({"al_rho_growth": 0.5}, r"al_rho_growth = 0.5; allowed: finite >= 1"),
                    ({"batched": 1}, r"batched = 1; allowed: true or false"),
                    ({"method": "adam", "batched": True}, r"allowed: method = 'lbfgs'"),
                    ({"method": "adam", "constraints": "augmented_lagrangian"},
                     r"allowed: method = 'lbfgs'")):
        with pytest.raises(ValueError, match=pat):
            OptConfig(**kw).validate()
    OptConfig(constraints="augmented_lagrangian", batched=True).validate()


def test_multiplier_update_is_phr_and_masked():
    lam = np.array([[0.5, 2.0, 1.0]])
    g = np.array([[0.1, -0.3, -1.0]])
    new = multiplier_update(lam, g, np.array([1.0, 1.0, 0.0]), rho=5.0)
    np.testing.assert_allclose(new, [[0.5 + 1.0, 0.0, 0.0]])  # max(0, 2 - 3) = 0; unmasked 0
    assert max_violation({"g": g}) == pytest.approx(0.1)
    assert max_violation({"g": -np.ones((2, 3))}) == 0.0


@pytest.mark.parametrize("batched", [False, True])
def test_penalty_ends_infeasible_augmented_lagrangian_feasible(batched):
    pb = Quad()
    pen = optimise(pb, _cfg(batched=batched), **QUIET)
    al = optimise(pb, _cfg(batched=batched, constraints="augmented_lagrangian"), **QUIET)
    # the problem's multipliers and rho are restored (it is shared with the baselines)
    assert float(pb.data["rho"]) == 100.0 and not np.any(np.asarray(pb.data["lam"]))
    u_pen, u_al = np.array(pen["best"]["u"]), np.array(al["best"]["u"])
    g_pen = 0.5 * u_pen.sum() - 1.0
    assert g_pen > 10 * al["config"]["al_tol"]  # the exterior penalty stays outside
    assert al["best"]["feasible"] and al["best"]["max_g"] <= 1e-3
    np.testing.assert_allclose(u_al, [1.0, 1.0], atol=3e-3)
    assert abs(u_pen - 1.0).max() > 3 * abs(u_al - 1.0).max()
    # the merit is what the evals record, and the best's J is its merit
    assert al["best"]["J"] == pytest.approx(float(np.sum((u_al - 2.0) ** 2))
                                            + 100.0 * max(0.0, 0.5 * u_al.sum() - 1.0) ** 2)
    js = [e["J"] for e in al["evals"] if e["J"] is not None]
    assert al["best"]["J"] in js
    # multipliers were updated towards mu = 4 and history carries the AL bookkeeping
    assert any("multiplier update" in m for m in al["messages"])
    last = [h for h in al["history"] if h["start"] == al["best"]["start"]][-1]
    assert last["lam_norm"] == pytest.approx(4.0, rel=0.1)
    assert {"merit", "max_g", "lam_norm", "rho", "outer"} <= set(last)


@pytest.mark.parametrize("mode", ["penalty", "augmented_lagrangian"])
def test_batched_matches_sequential_and_counts_cost(mode, monkeypatch):
    pb = Quad()
    seq = optimise(pb, _cfg(constraints=mode), grad_cost=2.5, **QUIET)
    rows = []
    real = run_mod.values_and_grads_with_multipliers

    def counted(problem, us, lams, rhos):
        rows.append(len(us))
        return real(problem, us, lams, rhos)

    monkeypatch.setattr(run_mod, "values_and_grads_with_multipliers", counted)
    bat = optimise(pb, _cfg(constraints=mode, batched=True), grad_cost=2.5, **QUIET)
    if mode == "augmented_lagrangian":  # one call per round, always P = 3 rows
        assert rows and all(r == 3 for r in rows)
    else:
        rows = [pb.rows]
    assert len(seq["starts"]) == len(bat["starts"]) == 3
    for a, b in zip(seq["starts"], bat["starts"], strict=True):
        assert a["start"] == b["start"]
        np.testing.assert_allclose(a["u"], b["u"], atol=2e-3)
        assert b["J"] == pytest.approx(a["J"], rel=5e-3, abs=1e-6)
    # every round computes P = 3 designs, padded rows included, and all of them are cost
    n_designs = sum(rows)
    assert n_designs == len(bat["evals"]) == 3 * bat["batch_rounds"]
    assert bat["sims_total"] == pytest.approx(n_designs * 2.5 * pb.sims_per_eval)
    assert bat["padded_evals"] > 0  # the starts did not all stop at the same round
    assert all(e["J"] is None for e in bat["evals"] if e.get("padding"))
    assert [h["start"] for h in bat["history"]] != sorted(h["start"] for h in bat["history"])


@pytest.mark.parametrize("batched", [False, True])
def test_augmented_lagrangian_killed_and_resumed_equals_uninterrupted(tmp_path, batched):
    pb = Quad()
    cfg = _cfg(constraints="augmented_lagrangian", batched=batched, al_inner=3, starts=2)
    full = optimise(pb, cfg, checkpoint=tmp_path / "a.json", **QUIET)
    ck = tmp_path / "b.json"
    with pytest.raises(Interrupted):
        optimise(pb, cfg, checkpoint=ck, interrupt_at=7, **QUIET)
    assert float(pb.data["rho"]) == 100.0 and not np.any(np.asarray(pb.data["lam"]))
    saved = read_json(ck)["state"]  # the multipliers are in the checkpoint, and not zero
    lams = [s["lam"] for s in saved["S"]] if batched else [saved["lam"]]
    assert any(np.any(np.asarray(lam) > 0) for lam in lams)
    msgs = []
    resumed = optimise(pb, cfg, checkpoint=ck, progress=msgs.append)
    assert any("resumed from" in m for m in msgs)
    np.testing.assert_array_equal(full["best"]["u"], resumed["best"]["u"])
    assert [h["J"] for h in full["history"]] == [h["J"] for h in resumed["history"]]
    assert [h["lam_norm"] for h in full["history"]] == \
        [h["lam_norm"] for h in resumed["history"]]
    if batched:  # the whole state is in the checkpoint: the same evaluations, too
        assert [e["J"] for e in full["evals"]] == [e["J"] for e in resumed["evals"]]
    with pytest.raises(ValueError, match="written by a (batched|sequential) run"):
        optimise(pb, dataclasses.replace(cfg, batched=not batched), checkpoint=ck, **QUIET)


def test_main_job_tiny_baseline_leaves_infeasibility(qc_problem):  # noqa: F811
    """The README's main job (default study, --tiny size) from the baseline design, which
    violates the stroke constraint (stroke_ratio 1.42): the exterior penalty stops outside
    the feasible set by more than al_tol, the augmented Lagrangian inside it."""
    pb = qc_problem
    _, aux0 = pb.value_aux(pb.design.u0())
    assert max_violation(aux0) > 0.3
    i = pb.names.index("stroke_ratio")
    pen = optimise(pb, OptConfig(max_iter=30), **QUIET)
    al = optimise(pb, OptConfig(max_iter=30, constraints="augmented_lagrangian"), **QUIET)
    assert pen["best"]["constraints"][i] - 1.0 > 1e-3
    assert al["best"]["constraints"][i] - 1.0 <= 1e-3 and al["best"]["feasible"]
    # and it costs little in the objective: within 1 % of the penalty run's terms
    assert al["best"]["terms"] < 1.01 * pen["best"]["terms"] < 0.95
    j, aux = pb.value_aux(np.asarray(al["best"]["u"]))  # the problem is restored: lam = 0
    assert j == pytest.approx(al["best"]["J"], rel=1e-9)
