"""optimize/run.py: a run killed after a checkpoint and resumed ends with the same design
as an uninterrupted run; the checkpoint is written atomically (no temporary file left)."""

import numpy as np
import pytest

from optimize.run import Interrupted, OptConfig, optimise
from tests.test_optimize import qc_problem  # noqa: F401  (shared fixture)


@pytest.mark.parametrize("method", ["lbfgs"])
def test_killed_and_resumed_run_ends_with_same_design(qc_problem, tmp_path, method):  # noqa: F811
    cfg = OptConfig(method=method, max_iter=4, checkpoint_every=1, ftol=1e-12, gtol=1e-12)
    full = optimise(qc_problem, cfg, checkpoint=tmp_path / "a.npz", progress=lambda m: None)
    ck = tmp_path / "b.npz"
    with pytest.raises(Interrupted):
        optimise(qc_problem, cfg, checkpoint=ck, progress=lambda m: None, interrupt_at=2)
    assert ck.exists() and not (tmp_path / "b.npz.tmp").exists()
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
