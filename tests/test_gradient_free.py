"""optimize/gradient_free.py: the t-box maps, CMA-ES (cmaes library, IPOP restarts), random
search and Nelder-Mead's bookkeeping, on a tiny fake problem (a function of u, no
simulation) and once on a real small quarter-car Problem."""

import json

import numpy as np
import pytest

from optimize import gradient_free as gf
from optimize.design import Design, Variable
from optimize.objectives import INVALID_J, Condition, Problem, SimConfig, quarter_car_base
from trackjax import json_ready

N = 6
T_STAR = np.array([0.2, 0.35, 0.5, 0.65, 0.8, 0.3])


def _design(n=N, transforms=None):
    transforms = transforms or ["loglogit"] * n
    return Design(tuple(Variable(f"v{i}", f"p.v{i}", 1e-3 * (i + 1), 1.0 * (i + 1),
                                 0.03 * (i + 1), transform=transforms[i]) for i in range(n)))


class FakeProblem:
    """The interface the gradient-free methods use: ``design``, ``sims_per_eval``,
    ``values(U)`` and ``value_aux(u)``; merit = f(t(u)), J = merit + j_offset (as when the
    multipliers are not zero), invalid where ``invalid(t)`` (merit then ``bad_merit``)."""

    def __init__(self, f=None, invalid=None, bad_merit=INVALID_J, j_offset=0.0, design=None):
        self.design = design or _design()
        self.sims_per_eval = 3
        self.f = f or (lambda t: np.sum((t - T_STAR) ** 2, axis=-1))
        self.invalid = invalid
        self.bad_merit, self.j_offset = bad_merit, j_offset
        self.calls = []  # the shape of every values() call

    def _eval(self, u):
        t = gf.t_of_u(self.design, u)
        m = self.f(t)
        valid = np.ones(m.shape, bool) if self.invalid is None else ~self.invalid(t)
        m = np.where(valid, m, self.bad_merit)
        return m + self.j_offset, {"merit": m, "valid": valid}

    def values(self, us):
        us = np.asarray(us)
        assert us.ndim == 2 and np.all(np.isfinite(us))
        self.calls.append(us.copy())
        return self._eval(us)

    def value_aux(self, u):
        j, aux = self._eval(np.asarray(u)[None, :])
        return float(j[0]), {k: v[0] for k, v in aux.items()}


def test_t_u_round_trip_and_box():
    d = _design(3, ["loglogit", "logit", "log"])
    rng = np.random.default_rng(1)
    # u inside the box of each transform (for "log": log lo < u < log hi)
    u = np.column_stack([rng.normal(0, 3, 50), rng.normal(0, 3, 50),
                         rng.uniform(np.log(3e-3) + 0.01, np.log(3.0) - 0.01, 50)])
    t = gf.t_of_u(d, u)
    assert t.shape == u.shape and np.all((t > 0) & (t < 1))
    np.testing.assert_allclose(gf.u_of_t(d, t), u, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(gf.t_of_u(d, gf.u_of_t(d, t[0])), t[0], rtol=1e-12)
    # t is the normalised log / linear / log position of x between lo and hi
    x = np.asarray(d.x_of_u(u[0]))
    lo, hi = d.bounds().T
    expect = [(np.log(x[0]) - np.log(lo[0])) / (np.log(hi[0]) - np.log(lo[0])),
              (x[1] - lo[1]) / (hi[1] - lo[1]),
              (np.log(x[2]) - np.log(lo[2])) / (np.log(hi[2]) - np.log(lo[2]))]
    np.testing.assert_allclose(t[0], expect, rtol=1e-9)
    # box corners map to finite u, and back onto the bounds
    for corner, bound in ((np.zeros(3), lo), (np.ones(3), hi)):
        uc = gf.u_of_t(d, corner)
        assert np.all(np.isfinite(uc))
        np.testing.assert_allclose(np.asarray(d.x_of_u(uc)), bound, rtol=1e-6)
    with pytest.raises(ValueError, match="t: last axis"):
        gf.u_of_t(d, np.zeros(2))


def test_cma_es_converges_within_budget_one_eval_per_design():
    pb = FakeProblem()
    msgs = []
    res = gf.cma_es(pb, 2000, progress=msgs.append)
    assert res["best"]["J"] < 1e-6
    assert res["n_evals"] <= 2000 and len(res["evals"]) == res["n_evals"]
    assert res["sims_total"] == 3 * res["n_evals"]
    # one values() call per generation, the whole population in it; the designs recorded
    # are the rows evaluated (a padded last call records only its first rows)
    assert len(pb.calls) == len(res["generations"])
    assert [c.shape[0] for c in pb.calls] == [g["popsize"] for g in res["generations"]]
    assert res["popsizes"][0] == 4 + int(np.floor(3 * np.log(N)))  # the library's default
    assert res["generations"][-1]["n_evals"] == res["n_evals"]
    js = [e["J"] for e in res["evals"]]
    assert all(e["valid"] and e["cost"] == 1.0 for e in res["evals"])
    assert res["best"]["J"] == min(js)
    # best u reproduces best J, and x is the design of u
    assert pb.value_aux(np.array(res["best"]["u"]))[0] == pytest.approx(res["best"]["J"])
    np.testing.assert_allclose(res["best"]["x"], np.asarray(pb.design.x_of_u(
        np.array(res["best"]["u"]))), rtol=1e-12)
    # the first generation is drawn around the baseline (mean = t of u0, sigma 0.3)
    t_first = gf.t_of_u(pb.design, pb.calls[0])
    t0 = gf.t_of_u(pb.design, pb.design.u0())
    assert np.linalg.norm(t_first.mean(axis=0) - t0) < np.linalg.norm(T_STAR - t0)
    assert res["library"].startswith("cmaes ") and "CMA-ES:" in msgs[-1]
    assert gf.sims_to_within(res["evals"], 1e-6, pb.sims_per_eval) <= res["sims_total"]


def test_cma_es_stops_exactly_at_budget():
    pb = FakeProblem()
    res = gf.cma_es(pb, 23, popsize=9, progress=lambda m: None)
    assert res["n_evals"] == 23 and res["sims_total"] == 69
    assert [c.shape[0] for c in pb.calls] == [9, 9, 9]  # last call padded: 5 of 9 recorded
    assert [g["n_evals"] for g in res["generations"]] == [9, 18, 23]
    assert res["message"].startswith("budget")
    # deterministic under a seed, different under another
    again = gf.cma_es(FakeProblem(), 23, popsize=9, progress=lambda m: None)
    other = gf.cma_es(FakeProblem(), 23, popsize=9, seed=1, progress=lambda m: None)
    assert [e["J"] for e in again["evals"]] == [e["J"] for e in res["evals"]]
    assert [e["J"] for e in other["evals"]] != [e["J"] for e in res["evals"]]


def test_ipop_restarts_double_the_population():
    # a flat function: the library's tolfun test stops each run after a few dozen
    # generations, so a budget of 1500 forces restarts
    flat = FakeProblem(f=lambda t: np.ones(t.shape[:-1]))
    res = gf.cma_es(flat, 1500, progress=lambda m: None)
    assert res["restarts"] >= 2 and res["n_evals"] == 1500
    ps = res["popsizes"]
    assert len(ps) == res["restarts"] + 1
    assert all(b == 2 * a for a, b in zip(ps, ps[1:], strict=False))
    restarts = [g["restart"] for g in res["generations"]]
    assert restarts == sorted(restarts) and restarts[-1] == res["restarts"]
    for g in res["generations"]:
        assert g["popsize"] == ps[g["restart"]]
    # a restart starts from a fresh mean in the box, not from the baseline
    first_of = {}
    for c, g in zip(flat.calls, res["generations"], strict=True):
        first_of.setdefault(g["restart"], gf.t_of_u(flat.design, c).mean(axis=0))
    t0 = gf.t_of_u(flat.design, flat.design.u0())
    assert np.linalg.norm(first_of[1] - t0) > 0.1
    # without IPOP the run ends at the first stop, inside the budget
    single = gf.cma_es(FakeProblem(f=lambda t: np.ones(t.shape[:-1])), 1500, ipop=False,
                       progress=lambda m: None)
    assert single["restarts"] == 0 and single["n_evals"] < 1500
    assert "converged" in single["message"]


def test_invalid_designs_are_none_and_never_best():
    # the unconstrained optimum (t0 = 0.2) lies in the invalid region t0 < 0.3; an invalid
    # design reports a NaN merit here (the real Problem gives INVALID_J): no NaN gets out
    pb = FakeProblem(invalid=lambda t: t[..., 0] < 0.3, bad_merit=np.nan)
    for res in (gf.cma_es(pb, 400, progress=lambda m: None),
                gf.random_search(pb, 300, batch=50, progress=lambda m: None)):
        bad = [e for e in res["evals"] if not e["valid"]]
        assert bad and all(e["J"] is None for e in bad)
        good = [e["J"] for e in res["evals"] if e["valid"]]
        assert res["best"]["J"] == min(good)
        assert gf.t_of_u(pb.design, np.array(res["best"]["u"]))[0] >= 0.3
        json.dumps(json_ready(res), allow_nan=False)
    # nothing valid: best is None, not an error
    none = gf.random_search(FakeProblem(invalid=lambda t: t[..., 0] >= 0), 10,
                            progress=lambda m: None)
    assert none["best"] == {"x": None, "J": None, "u": None} and none["n_evals"] == 10


def test_random_search_budget_baseline_first_and_best():
    pb = FakeProblem()
    res = gf.random_search(pb, 100, batch=16, seed=3, progress=lambda m: None)
    assert res["n_evals"] == 100 and res["sims_total"] == 300
    assert [c.shape[0] for c in pb.calls] == [16] * 7
    np.testing.assert_allclose(pb.calls[0][0], pb.design.u0(), rtol=1e-9)
    j0 = pb.value_aux(pb.design.u0())[0]
    assert res["evals"][0]["J"] == pytest.approx(j0)
    js = [e["J"] for e in res["evals"]]
    assert res["best"]["J"] == min(js) < j0
    # the recorded values are those of the evaluated rows, in order
    rows = np.concatenate(pb.calls)[:100]
    np.testing.assert_allclose(js, pb.values(rows)[1]["merit"], rtol=1e-12)
    t = gf.t_of_u(pb.design, rows[1:])
    assert np.all((t >= 0) & (t <= 1)) and t.std(axis=0).min() > 0.2  # spread over the box


def test_nelder_mead_records_and_minimises_merit():
    pb = FakeProblem(j_offset=5.0)  # J = merit + 5, as with non-zero multipliers
    res = gf.nelder_mead(pb, max_evals=60, progress=lambda m: None)
    assert 0 < res["n_evals"] <= 60 + N  # scipy may finish an iteration past maxfev
    m0 = pb.value_aux(pb.design.u0())[1]["merit"]
    assert res["evals"][0]["J"] == pytest.approx(m0)  # the merit, not J
    assert res["best"]["J"] == min(e["J"] for e in res["evals"]) < m0


@pytest.mark.parametrize("kw, field", [({"budget": 0}, "budget"), ({"budget": 2.5}, "budget"),
                                        ({"sigma0": 0.0}, "sigma0"), ({"sigma0": 1.5}, "sigma0"),
                                        ({"sigma0": float("nan")}, "sigma0"),
                                        ({"popsize": 1}, "popsize"), ({"seed": -1}, "seed")])
def test_bad_arguments_name_the_field(kw, field):
    args = {"budget": 10} | kw
    with pytest.raises(ValueError, match=rf"^{field} = .*allowed"):
        gf.cma_es(FakeProblem(), progress=lambda m: None, **args)


def test_random_search_bad_arguments():
    for kw, field in (({"budget": 0}, "budget"), ({"budget": 10, "batch": 0}, "batch")):
        with pytest.raises(ValueError, match=rf"^{field} = .*allowed"):
            gf.random_search(FakeProblem(), progress=lambda m: None, **kw)


def test_cma_es_on_a_small_quarter_car_problem():
    design = Design((Variable("a12", "strut.a12", 1e-6, 1e-3, 6e-4),
                     Variable("a13", "strut.a13", 1e-6, 1e-3, 7.5e-4),
                     Variable("p0", "strut.p0", 0.5e6, 5e6, 1.5e6)))
    sim = SimConfig(n_seeds=1, duration=1.0, settle=0.25, dt=1e-3, checkpoint=False)
    pb = Problem("quarter_car", quarter_car_base(), design, [Condition("C", 40.0)], sim,
                 {"dlc": 1.0})
    msgs = []
    res = gf.cma_es(pb, 20, progress=msgs.append)
    assert res["n_evals"] == 20 and res["sims_total"] == 20 * pb.sims_per_eval
    j, aux = pb.value_aux(np.array(res["best"]["u"]))
    assert res["best"]["J"] == pytest.approx(float(aux["merit"]), rel=1e-9)
    assert all(e["J"] is None or np.isfinite(e["J"]) for e in res["evals"])
    json.dumps(json_ready(res), allow_nan=False)
    assert "CMA-ES:" in msgs[-1]
