"""The multi-host recipe of benchmarks/README.md, run: two processes equal one (issue 14).

benchmarks/distributed.py starts two Python processes on 127.0.0.1, each with one CPU
device, joined by ``jax.distributed.initialize`` (gloo CPU collectives), which run the
recipe (``seed_mesh()`` over both processes' devices, each process making only its own
seeds' roads, ``jax.make_array_from_process_local_data``, ``many(fn, sharding=mesh)``,
``multihost_utils.process_allgather``), and at the same time one single-process run of
the same per-seed function on one device. B = 8 quarter-car seeds of 0.5 s, float64; the
per-seed DLC and final states must agree to rtol 1e-12. Every subprocess has a deadline,
so a hang fails the test instead of blocking the suite.
"""

import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "distributed.py"
TIMEOUT_S = 120.0


def _load_script():
    spec = importlib.util.spec_from_file_location("benchmarks_distributed", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


dist = _load_script()


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return dist.launch(tmp_path_factory.mktemp("distributed"), processes=2, timeout=TIMEOUT_S)


def test_two_processes_equal_one(run):
    assert run["ok"], dist.report(run)  # the report carries every process's stderr
    d, s = run["distributed"], run["single"]
    assert int(d["processes"]) == 2 and int(d["devices"]) == 2 and int(d["local_devices"]) == 1
    assert int(s["devices"]) == 1
    b = run["case"]["seeds"]
    assert d["dlc"].shape == s["dlc"].shape == (b,)
    assert d["y_final"].shape == s["y_final"].shape and d["y_final"].shape[0] == b
    assert d["dlc"].dtype == np.float64 and d["y_final"].dtype == np.float64
    assert np.all(np.isfinite(d["dlc"])) and np.all(d["dlc"] > 0)
    # every seed its own road: no two seeds (in particular not seed i and i + B/2) alike
    assert len(np.unique(d["dlc"])) == b
    np.testing.assert_allclose(d["dlc"], s["dlc"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(d["y_final"], s["y_final"], rtol=1e-12, atol=0)
    assert max(run["max_rel_dev"].values()) <= 1e-12
    for i in range(2):  # each process made and ran only its half of the seeds
        lo, hi = i * b // 2, (i + 1) * b // 2 - 1
        assert f"process {i}/2: seeds {lo}..{hi}, 2 devices" in run["stdout"][f"worker{i}"]


def test_a_hang_fails_within_the_deadline(tmp_path):
    """Process 0 of 2 without its peer waits in ``initialize``: killed at the deadline."""
    cmd = dist.worker_command(0, 2, dist.free_port(), tmp_path, init_timeout=60)
    t0 = time.perf_counter()
    res = dist.run_all({"alone": cmd}, timeout=4.0)
    assert res["timed_out"] == ["alone"]
    assert res["returncodes"]["alone"] != 0
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / dist.RESULT_FILES["worker"]).exists()


def test_max_rel_dev():
    assert dist.max_rel_dev([1.0, 0.0], [1.0, 0.0]) == 0.0
    assert dist.max_rel_dev([1.0 + 1e-9, 2.0], [1.0, 2.0]) == pytest.approx(1e-9, rel=1e-6)
    assert dist.max_rel_dev([1.0, 1e-300], [1.0, 0.0]) > 1
