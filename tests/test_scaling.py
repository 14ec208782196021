"""optimize/scaling.py (the dimension-scaling study), the robust objective, out-of-sample
re-evaluation and the extended comparison of optimize/study.py, at tiny sizes."""

import numpy as np
import pytest

from optimize import scaling
from optimize.study import comparison, load_study, out_of_sample

TINY = {"n_seeds": 2, "duration": 1.5, "settle": 0.5, "dt": 1e-3, "checkpoint": False}


@pytest.fixture(scope="module")
def tiny_study():
    st = load_study("scaling_qc_valve")
    st = dict(st)
    st["sim"] = TINY
    st["conditions"] = st["conditions"][:1]
    st["optimiser"] = st["optimiser"] | {"max_iter": 3}
    st["scaling"] = st["scaling"] | {"dims": [4], "budget_per_dim": 1, "budget_min": 12,
                                     "methods": ["gradient", "cma_es", "random"]}
    return st


def test_family_problem_dimensions(tiny_study):
    cfg = scaling.ScalingConfig(dims=(4,))
    for d in (4,):  # larger d: the same code path (a d = 12 build costs a compile)
        pb = scaling.family_problem(tiny_study, d, cfg)
        k = (d - 2) // 2
        assert len(pb.design.variables) == d
        assert pb.base.strut.valve.segments == k
        assert len(pb.base.strut.valve.knots) == k - 1
        # the start is the linear valve: every slope at c_init
        x0 = pb.design.x0()
        np.testing.assert_allclose(x0[:2 * k], cfg.c_init)


def test_config_rejects_bad_dims():
    with pytest.raises(ValueError, match="dims"):
        scaling.ScalingConfig(dims=(3,)).validate()
    with pytest.raises(ValueError, match="methods"):
        scaling.ScalingConfig(methods=("cma_es",)).validate()


def test_run_scaling_budgets_and_resume(tiny_study, tmp_path):
    res = scaling.run_scaling(tiny_study, tmp_path, progress=lambda m: None)
    assert [r["d"] for r in res["rows"]] == [4]
    for r in res["rows"]:
        n = r["sims_per_eval"]
        # the best J of a dimension is the best any method found, and the target is 1 % above
        assert r["J_best"] == pytest.approx(min(m["best_J"] for m in r["methods"].values()))
        assert r["target"] == pytest.approx(r["J_best"] + 0.01 * abs(r["J_best"]))
        for name, m in r["methods"].items():
            if name != "gradient":
                assert m["n_evals"] <= r["budget_evals"]
                assert m["budget_sims"] == r["budget_evals"] * n
            if m["sims_to_1pct"] is not None:
                assert m["sims_to_1pct"] <= m["sims_total"] + 1e-9
            assert m["oos_J"] is None or np.isfinite(m["oos_J"])
        # at least one method reached the target (the one that found J_best)
        assert any(m["sims_to_1pct"] is not None for m in r["methods"].values())
        for name, q in r["ratio_vs_gradient"].items():
            if q is not None and q["lower_bound"]:
                assert r["methods"][name]["sims_to_1pct"] is None
    assert (tmp_path / "scaling_d4.json").exists()
    # a resumed run reuses the finished dimensions (same numbers, no recomputation)
    seen = []
    again = scaling.run_scaling(tiny_study, tmp_path, progress=seen.append)
    assert any("finished earlier" in s for s in seen)
    assert again["rows"][0]["J_best"] == res["rows"][0]["J_best"]


def test_robust_objective_and_out_of_sample(tiny_study):
    cfg = scaling.ScalingConfig(dims=(4,))
    st = dict(tiny_study)
    pb = scaling.family_problem(st, 4, cfg)
    st["objective"] = st["objective"] | {"robust_k": 1.0}
    rob = scaling.family_problem(st, 4, cfg)
    u0 = pb.design.u0()
    _, a = pb.value_aux(u0)
    _, b = rob.value_aux(u0)
    # both normalise at the baseline: J(x_base) = sum of the weights, robust or not
    assert float(a["terms"]) == pytest.approx(1.0, rel=1e-9)
    assert float(b["terms"]) == pytest.approx(1.0, rel=1e-9)
    # the robust constraint ratio is the mean + 1 std one: larger than the mean's
    m = pb.metrics(u0)
    i = pb.names.index("stroke_ratio")
    mean, std = m[:, :, i].mean(axis=1), m[:, :, i].std(axis=1, ddof=1)
    assert float(b["constraint_ratio"][i]) == pytest.approx(float(np.max(mean + std)), rel=1e-9)
    assert float(a["constraint_ratio"][i]) == pytest.approx(float(np.max(mean)), rel=1e-9)
    # the robust gradient is finite
    _, g, _ = rob.value_and_grad(u0)
    assert np.all(np.isfinite(g))
    # fresh seeds: other roads, same normalisation
    oos = out_of_sample(pb, {"baseline": pb.design.x0()}, 1000, progress=lambda m: None)
    v = oos["designs"]["baseline"]
    assert v["valid"] and v["J_in"] == pytest.approx(1.0, rel=1e-9)
    assert v["J_out"] != pytest.approx(v["J_in"], rel=1e-6)
    with pytest.raises(ValueError, match="seed"):
        pb.fresh_seeds(pb.sim.seed)
    with pytest.raises(ValueError, match="robust_k"):
        st2 = dict(st)
        st2["objective"] = st["objective"] | {"robust_k": -1.0}
        scaling.family_problem(st2, 4, cfg)


class _Pb:
    sims_per_eval = 2


def _trace(js):
    return [{"J": j, "valid": j is not None, "cost": 1.0} for j in js]


def test_comparison_lower_bound_for_a_method_that_never_arrives():
    grad = {"best": {"J": 1.0}, "evals": _trace([3.0, 1.5, 1.0]), "history": [],
            "sims_per_eval": 2}
    cma = {"best": {"J": 1.2}, "evals": _trace([3.0] * 9 + [1.2]), "sims_total": 20.0}
    rnd = {"best": {"J": 0.999}, "evals": _trace([2.0] * 4 + [0.999]), "sims_total": 10.0}
    c = comparison(_Pb(), grad, None, None, others={"cma_es": cma, "random": rnd})
    assert c["J_best"] == 0.999
    assert c["gradient_all_starts"] == 6.0  # 3 evaluations x 2 simulations
    assert c["cma_es"] is None and c["ratio_cma_es"] is None
    assert c["ratio_cma_es_lower"] == pytest.approx(20.0 / 6.0)
    assert c["random"] == 10.0 and c["ratio_random"] == pytest.approx(10.0 / 6.0)
    assert c["ratio_random_lower"] is None


def test_forward_and_reverse_mode_gradients_agree(tiny_study):
    """grad_mode "auto" takes forward mode for d <= FORWARD_MODE_MAX_VARS; both modes give
    the same gradient (and the same value and aux), single and batched."""
    from optimize.objectives import FORWARD_MODE_MAX_VARS

    cfg = scaling.ScalingConfig(dims=(4,))
    fwd = scaling.family_problem(tiny_study, 4, cfg)
    assert fwd.grad_mode == "forward" and 4 <= FORWARD_MODE_MAX_VARS
    st = dict(tiny_study)
    st["optimiser"] = st["optimiser"] | {"grad_mode": "reverse"}
    rev = scaling.family_problem(st, 4, cfg)
    assert rev.grad_mode == "reverse"
    u = fwd.design.u0() + np.array([0.3, -0.2, 0.1, -0.4])
    j1, g1, a1 = fwd.value_and_grad(u)
    j2, g2, a2 = rev.value_and_grad(u)
    assert j1 == pytest.approx(j2, rel=1e-12)
    np.testing.assert_allclose(g1, g2, rtol=1e-7, atol=1e-12 * np.abs(g2).max())
    np.testing.assert_allclose(a1["mbar"], a2["mbar"], rtol=1e-12)
    us = np.stack([u, u + 0.05])
    _, gb, _ = fwd.values_and_grads(us)
    np.testing.assert_allclose(gb[0], g1, rtol=1e-9, atol=1e-14)
