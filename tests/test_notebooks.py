"""The committed notebooks, without re-executing them (scripts/execute_notebooks.py does).

For every notebook of every generator (scripts/make_*notebook*.py): (a) its code cells
are the generator's (a stale notebook fails: regenerate and re-execute it); (b) it was
executed (every code cell has an execution count, no error output); (c) it carries its
figures (at least the generator's FIGURES count of image/png outputs); (d) the numbers
its last cell prints (``NOTEBOOK_NUMBERS {json}``) equal those of the public API at the
notebook's size, recomputed here with cheap calls.
"""

import json
import sys

import jax.numpy as jnp
import nbformat
import numpy as np
import pytest

from tests.conftest import REPO, SHARED_DATA

sys.path.insert(0, str(REPO / "scripts"))
import execute_notebooks  # noqa: E402
from notebook_io import NB, NUMBERS_TAG, build_notebook, code_sources  # noqa: E402

NOTEBOOKS = execute_notebooks.all_notebooks()
RTOL = 1e-6


def _committed(name):
    return nbformat.read(NB / name, as_version=4)


def _numbers(nb) -> dict:
    lines = [line for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
             if o.get("output_type") == "stream" for line in o.get("text", "").splitlines()
             if line.startswith(NUMBERS_TAG + " ")]
    assert len(lines) == 1, f"expected one {NUMBERS_TAG} line, got {len(lines)}"
    return json.loads(lines[0][len(NUMBERS_TAG) + 1:])


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_notebook_is_current_executed_and_carries_its_figures(name):
    cells, n_figures = NOTEBOOKS[name]
    nb = _committed(name)
    assert code_sources(nb) == code_sources(build_notebook(cells)), (
        f"{name} is stale: run python scripts/execute_notebooks.py {name.split('.')[0]}")
    assert [c.source for c in nb.cells if c.cell_type == "markdown"] == [
        c[3:] for c in cells if c.startswith("md:")]
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count is not None for c in code), "not executed"
    errors = [o for c in code for o in c.outputs if o.get("output_type") == "error"]
    assert not errors, errors[0].get("ename") if errors else ""
    pngs = sum("image/png" in o.get("data", {}) for c in code for o in c.outputs)
    assert pngs >= n_figures
    assert (NB / name).stat().st_size < 1.5e6
    _numbers(nb)  # present and parseable


def test_quarter_car_numbers():
    import jax

    import trackjax as tj

    got = _numbers(_committed("quarter_car.ipynb"))
    p = tj.quarter_car_preset("seed003_truck", strut="model1")
    v, dt = 40 / 3.6, 1e-3
    road = tj.quarter_car_road(jax.random.PRNGKey(0), "C", v, got["duration"], dt,
                               contact_length=p.tire_contact_length)
    sol = tj.simulate(tj.QuarterCar(), p, road, dt, save_every=5)
    np.testing.assert_allclose(got["body_rms_mm"],
                               float(1e3 * jnp.sqrt(jnp.mean(sol.out["z_b"] ** 2))), rtol=RTOL)
    np.testing.assert_allclose(got["tire_force_max_kN"],
                               float(jnp.max(sol.out["tire_force"]) / 1e3), rtol=RTOL)
    s = tj.summarize(tj.quarter_car_monte_carlo(tj.quarter_car_preset(strut="model1"), "C", v,
                                                got["seeds"], duration=got["duration"])["dlc"])
    np.testing.assert_allclose(got["dlc_C_model1"], s["mean"], rtol=RTOL)
    np.testing.assert_allclose(got["dlc_C_model1_ci95"], s["ci95"], rtol=RTOL)


def test_closing_the_loop_numbers():
    if not (SHARED_DATA / "damper_dyno").is_dir():
        pytest.skip(f"measured data not present at {SHARED_DATA}")
    from trackjax.identify.data import load_damper_dyno
    from trackjax.identify.fit import nrmse
    from trackjax.identify.loop import split_three
    from trackjax.identify.rig import GasDamperRig, rig_data

    got = _numbers(_committed("closing_the_loop.ipynb"))
    rec = load_damper_dyno(SHARED_DATA / "damper_dyno" / got["file"])
    rig = GasDamperRig(fit_offset=False, valve="digressive", p0=rec.meta["gas_charge_abs_Pa"])
    for effect in got["effects_added"]:
        rig = rig.with_effect(effect)
    data = rig_data(rec, smooth_window=got["window"])
    theta = {k: jnp.asarray(v) for k, v in got["theta"].items()}
    measured = np.asarray(data.F)
    e = np.asarray(rig.predict(theta, data)) - measured
    holdout = split_three(measured.size, 10, "interleaved")[2]
    np.testing.assert_allclose(got["nrmse_holdout_after"], nrmse(e, measured, holdout),
                               rtol=RTOL)


def test_design_optimisation_numbers():
    from optimize.study import build_problem, load_study, reduce_study

    got = _numbers(_committed("design_optimisation.ipynb"))
    st = reduce_study(load_study("default"), "tiny")
    assert got["study"] == st["name"]
    pb = build_problem(st)
    np.testing.assert_allclose(got["x_baseline"], pb.design.x0(), rtol=RTOL)
    np.testing.assert_allclose(got["J_baseline"], pb.value_aux(pb.design.u0())[0], rtol=RTOL)


def test_platform_numbers():
    import jax

    import trackjax as tj

    got = _numbers(_committed("platform_2s1.ipynb"))
    assert set(got["tension_kn"]) == set(tj.PLATFORM_CONFIGS)
    for name, t in got["tension_kn"].items():
        # the platform model broadcasts (N,) per-axle leaves against (2, N) (tests/conftest.py)
        with jax.numpy_rank_promotion("allow"):
            st = tj.PlatformModel().prepare(tj.platform_preset(name)).static
        np.testing.assert_allclose(t, float(np.asarray(st.tension)[0]) / 1e3, rtol=RTOL)


def test_tracked_vehicle_numbers():
    import trackjax as tj
    from trackjax.papers import seed001

    got = _numbers(_committed("tracked_vehicle.ipynb"))
    st = tj.InplaneModel().prepare(tj.inplane_preset(seed001.PRESET)).static
    np.testing.assert_allclose(got["static_load_N"], np.asarray(st.wheel_load), rtol=RTOL)


def test_explore_numbers_and_gradient():
    """Mean DLC and CI as tj.quarter_car_monte_carlo gives them on the same 64 roads; the
    gradient's p0 component against central differences of that Monte Carlo."""
    import trackjax as tj

    got = _numbers(_committed("explore.ipynb"))

    def mc(p0_factor=1.0):
        base = tj.quarter_car_preset("seed003_truck", strut="model2")
        p = tj.replace(base, {"strut.p0": float(base.strut.p0) * p0_factor})
        return tj.quarter_car_monte_carlo(p, "C", 40 / 3.6, got["seeds"],
                                          duration=got["duration"], settle=got["settle"])["dlc"]

    s = tj.summarize(mc())
    np.testing.assert_allclose(got["J_dlc"], s["mean"], rtol=RTOL)
    np.testing.assert_allclose(got["dlc_ci95"], s["ci95"], rtol=RTOL)
    # in ln p0; the mean DLC is strongly curved here (h = 1e-3 is 6 % off, h = 1e-4 0.07 %)
    h = 1e-5
    fd = (np.mean(mc(np.exp(h))) - np.mean(mc(np.exp(-h)))) / (2 * h)
    np.testing.assert_allclose(got["grad_dlc"]["p0"], fd, rtol=1e-4)
