"""optimize/run.py: a run killed after a checkpoint and resumed ends with the same design
as an uninterrupted run; the checkpoint is written atomically (no temporary file left) and
restores the optimiser state exactly."""

import numpy as np
import pytest

from optimize.run import Interrupted, OptConfig, optimise
from tests.test_optimize import qc_problem  # noqa: F401  (shared fixture)


@pytest.mark.parametrize("method", ["lbfgs"])
def test_killed_and_resumed_run_ends_with_same_design(qc_problem, tmp_path, method):  # noqa: F811
    cfg = OptConfig(method=method, max_iter=4, checkpoint_every=1, ftol=1e-12, gtol=1e-12)
    full = optimise(qc_problem, cfg, checkpoint=tmp_path / "a.json", progress=lambda m: None)
    ck = tmp_path / "b.json"
    with pytest.raises(Interrupted):
        optimise(qc_problem, cfg, checkpoint=ck, progress=lambda m: None, interrupt_at=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json"]  # no temporary
    msgs = []
    resumed = optimise(qc_problem, cfg, checkpoint=ck, progress=msgs.append)
    assert any("resumed from" in m for m in msgs)
    assert len(full["history"]) == len(resumed["history"]) == 4
    np.testing.assert_array_equal(full["best"]["u"], resumed["best"]["u"])
    np.testing.assert_array_equal([h["J"] for h in full["history"]],
                                  [h["J"] for h in resumed["history"]])
    # the run made progress (the test would be vacuous at a fixed point)
    assert full["history"][-1]["J"] < full["history"][0]["J"]


def test_main_job_cli_tiny(tmp_path, capsys):
    """`python -m optimize` (the README's main job) end to end at smoke-test size."""
    import json

    from optimize.__main__ import main

    assert main(["default", "--tiny", "--out", str(tmp_path), "--fresh"]) == 0
    out = capsys.readouterr().out
    assert "baseline" in out and "optimum" in out and "Nelder-Mead" in out
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["optimum"]["J"] <= res["baseline"]["J"]
    assert (tmp_path / "report.md").exists() and (tmp_path / "convergence.png").exists()
    assert res["fd_check"]["optimum"]["max_rel_err"] < 1e-3


def test_checkpoint_round_trips_optimiser_state_exactly(tmp_path):
    """Float leaves (inf / NaN / -0.0 included), integer and bool leaves keep their values,
    dtypes and shapes; the runner state keeps its floats to the last bit."""
    import jax.numpy as jnp

    from optimize.run import load_checkpoint, save_checkpoint

    state = {"u": [0.1, 1.0 / 3.0, -2.5e-300], "it": 3, "history": [{"J": 1e6 / 7.0}]}
    opt_state = (jnp.array([0.1, -0.0, jnp.inf, -jnp.inf, jnp.nan, 5e-324]),
                 jnp.array(7, dtype=jnp.int32), jnp.zeros((2, 3)) + 1.0 / 3.0,
                 jnp.array([True, False]), jnp.array(2.5, dtype=jnp.float32))
    path = tmp_path / "ck.json"
    save_checkpoint(path, state, opt_state)
    st, leaves = load_checkpoint(path, opt_state)
    assert st == state
    for a, b in zip(opt_state, leaves, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.signbit(np.asarray(leaves[0])[1])
