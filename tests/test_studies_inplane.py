"""The in-plane reproductions (seed 001, seed 000, half-car validation: computed by
trackjax.papers, written by trackjax.reproduce), tiny size. (The tracked-vehicle notebook
is checked, without re-executing it, by tests/test_notebooks.py.)

Compile time dominates: each study compiles one program (one jit(vmap) for all its runs),
with a persistent compilation cache in a temporary folder shared by the tests here.
"""


import jax
import jax.experimental.compilation_cache.compilation_cache as cc
import numpy as np
import pytest

from trackjax.papers import halfcar_validation, seed000, seed001, seed001_claims
from trackjax.reproduce import halfcar_validation as halfcar_report
from trackjax.reproduce import seed000 as seed000_report
from trackjax.reproduce import seed001 as seed001_report


@pytest.fixture(scope="module")
def compile_cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("jax_cache")
    old = {k: getattr(jax.config, k) for k in ("jax_compilation_cache_dir",
                                               "jax_persistent_cache_min_compile_time_secs")}
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    cc.reset_cache()  # the cache is set up once per process: start it over with this folder
    yield path
    for k, v in old.items():
        jax.config.update(k, v)
    cc.reset_cache()


@pytest.fixture(scope="module")
def seed001_small(compile_cache):
    cfg = seed001.small_config(measured=True)
    return seed001.run(config=cfg, progress=lambda m: None, all_cores=False)


def test_trend_and_optimum_helpers():
    h = np.full(5, 0.1)
    assert seed001.trend([1, 2, 3, 4, 5], h) == "rising"
    assert seed001.trend([5, 4, 3, 2, 1], h) == "falling"
    assert seed001.trend([1, 3, 1, 3, 1], h) == "mixed"
    assert seed001.trend([1, 1.05, 1.0, 1.02, 1.04], h) == "flat"
    # a parabola in log d sampled with noise: the optimum and its bootstrap interval
    rng = np.random.default_rng(1)
    x = np.array([3.0, 4, 6, 8, 12])
    seeds = (np.log(x / 6.0) ** 2)[:, None] + 0.01 * rng.standard_normal((5, 16))
    x_opt, (lo, hi), interior, significant = seed001.optimum(x, seeds, np.ones((5, 16), bool))
    assert interior and significant
    assert lo <= x_opt <= hi and x_opt == pytest.approx(6.0, rel=0.1)
    _, _, interior, _ = seed001.optimum(x, np.log(x)[:, None] + 0 * seeds, np.ones((5, 16), bool))
    assert not interior


def test_seed001_small(seed001_small, tmp_path):
    res = seed001_small
    cfg = res["config"]
    full = [r for r in res["points"] if r["point"]["road"] == f"iso:{cfg['full_class']}"]
    assert len(full) == len(cfg["speeds_kmh"]) * len(cfg["diameters_mm"]) + len(
        cfg["p0_mpa"]) + len(cfg["pt_mpa"]) - 2  # the nominal point is shared by 3 sweeps
    for r in full:
        assert r["n_ok"] == cfg["n_seeds"]
        for key in ("D_rms", "F_rms", "S_rms", "W_rms", "F_D", "driver_wk_rms"):
            assert np.isfinite(r["summary"][key]["mean"]), key
        assert r["summary"]["F_D"]["mean"] > 0 and r["summary"]["S_rms"]["mean"] > 1e-4
    # the static loads carry the vehicle's weight (per side, 6 wheels, 2 sides)
    p = seed001.inplane_preset(seed001.PRESET)
    weight = float((p.sprung_mass + 12 * p.unsprung_mass) * p.gravity)
    assert 2 * sum(res["static_wheel_load_N"]) == pytest.approx(weight, rel=1e-9)
    md_path, claims_path, kin_path = seed001_report.write(res, tmp_path)
    assert "| -14 |" in kin_path.read_text()  # the static arm angle row of the table
    claims = claims_path.read_text()
    for c in seed001_claims.CLAIMS:
        assert c.text in claims, c.key
    assert claims.count("\n| ") >= len(seed001_claims.CLAIMS) + 1
    for verdict_row in seed001_claims.claims_table(res):
        assert verdict_row["full"][1] in ("reproduced", "partly", "not reproduced", "not run")
    assert "Class scan" in md_path.read_text()
    assert len(list((tmp_path / "figures" / "seed001").glob("*.png"))) == 10
    again = seed001_report.load_results(tmp_path / "seed001_results.json")
    assert [r["full"] for r in seed001_claims.claims_table(again)] == [
        r["full"] for r in seed001_claims.claims_table(res)]


def test_seed000_small(tmp_path, compile_cache):
    res = seed000.run(config=seed000.small_config(), progress=lambda m: None, all_cores=False)
    assert all(r["ok"] for r in res["runs"])
    for r in res["runs"]:
        assert np.isfinite(r["driver_wk_rms"]) and r["hull_acc_rms"] > 0
    kinds = {m["kind"] for m in res["modes"]}
    assert {"bounce", "pitch"} <= kinds
    bounce = next(m for m in res["modes"] if m["kind"] == "bounce")
    assert 0.5 < bounce["f_hz"] < 3.0  # a heavy tracked vehicle on gas springs
    text = seed000_report.write(res, tmp_path).read_text()
    assert "qualitative" in text and "Findings" in text


def test_halfcar_validation_one_file(shared_data, tmp_path, compile_cache):
    name = "centre_damped1000_test3_1.lvm"
    if not (shared_data / "half_car_rig" / name).is_file():
        pytest.skip("half-car file not present")
    res = halfcar_validation.run(data_dir=shared_data / "half_car_rig", files=[name],
                                 progress=lambda m: None)
    case = res["cases"][0]
    assert 10.0 < case["c_fit"] < 1e4
    for k, v in case["nrmse_fitted"].items():
        assert np.isfinite(v), k
    # the fit improves the sprung channels it was fitted to
    for k in ("sprung_LH", "sprung_RH"):
        assert case["nrmse_fitted"][k] <= case["nrmse_nominal"][k] + 1e-9
    bounce = case["modal_measured"]["bounce"]
    assert 1.0 < bounce["f_hz"] < 2.0  # README rig: ~1.45 Hz
    assert abs(case["modes_fitted"]["bounce"]["f_hz"] - bounce["f_hz"]) < 0.2
    text = halfcar_report.write(res, tmp_path).read_text()
    assert name.removesuffix(".lvm") in text and "NRMSE" in text


def test_halfcar_skips_without_data(tmp_path):
    assert halfcar_validation.run(data_dir=tmp_path / "absent") is None
