"""The hand-written tracked-vehicle baselines (benchmarks/baselines_tracked.py) implement the
same equations as trackjax's InplaneModel: vector field and metric outputs at random states,
for the default HPS unit (oil column, cavitation floor, thermal gas; 36 states) and for the
paper's stateless unit (PAPER_AS_WRITTEN; 18 states)."""

import importlib.util
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import baselines_tracked as bt  # noqa: E402

from trackjax import (  # noqa: E402
    PAPER_AS_WRITTEN,
    InplaneModel,
    InplaneState,
    RoadInput,
    inplane_preset,
    simulate,
)

MODES = {"default": {}, "paper": PAPER_AS_WRITTEN}
RTOL = 1e-12  # float64: same formulas and smoothing, so rounding-level agreement


@pytest.fixture(scope="module", params=sorted(MODES))
def setup(request):
    jax.config.update("jax_enable_x64", True)
    params = inplane_preset("han2017_vehicle", overrides={
        f"suspension.unit.{k}": v for k, v in MODES[request.param].items()})
    model = InplaneModel()
    prep = jax.jit(model.prepare)(params)
    return request.param, model, prep, bt.tracked_constants(params, prep.static)


def _random_cases(c, static, k=3):
    """k random states about the level rest, then (oil column) two with every unit near
    and far below the cavitation floor."""
    rng = np.random.default_rng(7)
    y_st, scale = bt.static_state(c, static), bt.state_scale(c)
    for _ in range(k):
        yield (y_st + rng.normal(size=y_st.size) * scale, rng.normal(size=6) * 0.02,
               rng.normal(size=6) * 0.3)
    if c.flags[0]:
        s_ = c.scalars
        for p_lin in (s_["p_cav"] + s_["w_cav"] * np.linspace(-3.0, 3.0, 6),
                      np.linspace(-2e6, -2e5, 6)):
            y = y_st + rng.normal(size=y_st.size) * scale
            y[18:24] = (p_lin - s_["p_atm"]) * s_["v_c"] / s_["beta"]
            yield y, rng.normal(size=6) * 0.02, rng.normal(size=6) * 0.3


def _state(y, c):
    """Flat baseline state -> InplaneState (unit states by the mode's flags)."""
    z, vz, th, vth, w, vw, su, sv, *hyd = bt.unpack_state(np.asarray(y))
    names = ("oil_dvol", "tube_flow") * c.flags[0] + ("gas_temp",) * c.flags[2]
    return InplaneState(z, vz, th, vth, jnp.asarray(w), jnp.asarray(vw), su, sv,
                        **{k: jnp.asarray(v) for k, v in zip(names, hyd, strict=True)})


def test_state_layout_matches_trackjax(setup):
    mode, model, prep, c = setup
    assert c.flags == ((True, True, True) if mode == "default" else (False, False, False))
    assert c.n_state == (36 if mode == "default" else 18)
    y = bt.static_state(c, prep.static)
    leaves = jax.tree_util.tree_leaves(_state(y, c))
    assert sum(np.size(v) for v in leaves) == c.n_state
    np.testing.assert_array_equal(bt.pack_state(bt.unpack_state(y)), y)


def test_vector_field_and_outputs_match_trackjax(setup):
    mode, model, prep, c = setup
    have_numba = importlib.util.find_spec("numba") is not None
    dev = {"numpy": 0.0, "numba": 0.0}
    for y, q, qd in _random_cases(c, prep.static):
        u = RoadInput(jnp.asarray(q), jnp.asarray(qd))
        dy = model.vector_field(0.0, _state(y, c), (prep, u))
        ref = np.concatenate([np.ravel(v) for v in jax.tree_util.tree_leaves(dy)])
        assert ref.size == c.n_state
        scale = np.maximum(np.abs(ref), 1e-6)
        got = bt.pack_state(bt.vector_field_np(c, bt.unpack_state(y), q, qd))
        dev["numpy"] = max(dev["numpy"], float(np.max(np.abs(got - ref) / scale)))
        if have_numba:
            got_nb = bt.numba_rhs(c, y, q, qd)
            dev["numba"] = max(dev["numba"], float(np.max(np.abs(got_nb - ref) / scale)))
        out = model.outputs(prep, _state(y, c), u)
        gap, fdyn, jump = bt.outputs_np(c, bt.unpack_state(y), q, qd)
        np.testing.assert_allclose(gap, out["gap"], rtol=RTOL, atol=1e-15)
        np.testing.assert_allclose(fdyn, out["wheel_force_dyn"], rtol=RTOL, atol=1e-8)
        np.testing.assert_allclose(jump, out["span_jump"], rtol=RTOL, atol=1e-15)
    print(f"{mode}: max rel. vector-field deviation {dev}")
    assert dev["numpy"] < RTOL and dev["numba"] < RTOL, dev


def test_numpy_batched_equals_single(setup):
    _, _, prep, c = setup
    cases = list(_random_cases(c, prep.static, 3))
    ys = np.stack([y for y, _, _ in cases], axis=1)  # (S, K)
    qs = np.stack([q for _, q, _ in cases], axis=1)  # (6, K)
    qds = np.stack([qd for _, _, qd in cases], axis=1)
    batched = bt.pack_state(bt.vector_field_np(c, bt.unpack_state(ys), qs, qds))
    for i, (y, q, qd) in enumerate(cases):
        single = bt.pack_state(bt.vector_field_np(c, bt.unpack_state(y), q, qd))
        np.testing.assert_allclose(batched[:, i], single, rtol=1e-14, atol=0)


def test_rk4_baselines_agree_with_trackjax_simulate(setup):
    """numpy and numba RK4 from trackjax's initial state vs trackjax simulate (0.05 s)."""
    mode, model, prep, c = setup
    dt, n = 1e-3, 50
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(size=(2 * n + 1, 6)) * 2e-4, axis=0)
    qd = np.gradient(q, 0.5 * dt, axis=0)
    u = RoadInput(jnp.asarray(q), jnp.asarray(qd))
    params = prep.params
    y0 = model.initial_state(params, u)
    flat0 = np.concatenate([np.ravel(v) for v in jax.tree_util.tree_leaves(y0)])
    sol = simulate(model, params, u, dt, outputs=("gap",), save_every=n, check_dt=False)
    ref = np.concatenate([np.ravel(v) for v in jax.tree_util.tree_leaves(sol.y_final)])
    _, y_np = bt.metric_numpy_rk4(q[:, :, None], qd[:, :, None], flat0[:, None], dt, 5, 0, c)
    yscale = np.maximum(np.abs(flat0), 1e-6)
    assert np.max(np.abs(y_np[:, 0] - ref) / np.maximum(yscale, np.abs(ref))) < 1e-9
    if importlib.util.find_spec("numba") is not None:
        _, y_nb = bt.metric_numba_rk4(q[None], qd[None], flat0[None], dt, 5, 0, c)
        assert np.max(np.abs(y_nb[:, 0] - ref) / np.maximum(yscale, np.abs(ref))) < 1e-9


def test_layout_carry_leaves_counted_from_the_model(setup):
    """The harness' state-layout table counts the carry leaves from the model: wheel arrays
    = 8 + one (6,) leaf per unit state, scalar leaves = the flat state length, one vector
    = 1 leaf; each relaid model is a trackjax.Model."""
    mode, model, _, c = setup
    from workloads.tracked import TRACKED_LAYOUTS, layout_model, tracked_workload

    import trackjax as tj

    wl = tracked_workload(duration=0.2, settle=0.05, unit=mode)
    leaves = {lay: wl.carry_leaves(lay) for lay in wl.layouts}
    n_unit_states = (c.n_state - bt.N_STATE) // 6
    assert leaves == {"wheel arrays": 8 + n_unit_states, "scalar leaves": c.n_state,
                      "one vector": 1}
    assert all(isinstance(layout_model(model, lay), tj.Model) for lay in TRACKED_LAYOUTS)


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba (bench extra)")
def test_vector_field_parts_agree_with_their_numba_twins():
    """Every part of benchmarks/tracked_parts.py (kinematics, track, units, contact,
    outputs, the whole vector field) equals the same equations in numba (64 states)."""
    import tracked_parts as tp

    params, model, prep, c, ys, qs, qds = tp.make_inputs("default", 64)
    fns = tp.jax_parts(params, model, prep, c.flags)
    kin_args = jnp.asarray(tp.part_arguments(c, ys, qs, qds, None)["kinematics"][0])
    s_i = jax.jit(jax.vmap(fns["kinematics"]))(kin_args)
    args = tp.part_arguments(c, ys, qs, qds, tuple(np.asarray(v) for v in s_i))
    calls, nb_out = tp.numba_calls(c, args)
    for name in tp.PARTS:
        calls[name]()  # fills nb_out[name]
        res = jax.jit(jax.vmap(fns[name]))(*(jnp.asarray(v) for v in args[name]))
        res = res if isinstance(res, tuple) else (res,)
        err = max(tp.relative_error(r, ref) for r, ref in zip(res, nb_out[name], strict=True))
        assert err <= tp.AGREE_RTOL, (name, err)
