"""optimize/: design transforms, write-back on explicit paths, objective gradient vs finite
differences, guard against invalid designs, gradient-free bookkeeping. Tiny sizes (2 seeds,
2-3 s runs)."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest

from optimize import gradient_free
from optimize.design import Design, Variable, variables_from_table
from optimize.objectives import INVALID_J, Condition, Problem, SimConfig, quarter_car_base
from optimize.run import OptConfig, optimise
from optimize.study import (
    base_params,
    build_problem,
    finite_difference_check,
    load_study,
    reduce_study,
)
from trackjax import inplane_preset, json_ready, leaf_paths, replace

SIM = SimConfig(n_seeds=2, duration=2.0, settle=0.5, dt=1e-3, checkpoint=False)


def _qc_design(p0_lo=0.5e6):
    return Design((Variable("a12", "strut.a12", 1e-6, 1e-3, 6e-4, unit="mm^2", scale=1e6),
                   Variable("a13", "strut.a13", 1e-6, 1e-3, 7.5e-4, unit="mm^2", scale=1e6),
                   Variable("p0", "strut.p0", p0_lo, 5e6, 1.5e6, unit="MPa", scale=1e-6)))


@pytest.fixture(scope="module")
def qc_problem():
    """The README's default study at its --tiny size (3 classes x 2 seeds, 2 s): the same
    compiled programs serve every test here and the main-job CLI test."""
    pb = build_problem(reduce_study(load_study("default"), "tiny"))
    assert pb.sim == SIM and pb.design == _qc_design()
    return pb


@pytest.mark.parametrize("tr", ["loglogit", "logit", "log"])
def test_transform_round_trip_and_bounds(tr):
    v = Variable("p0", "strut.p0", 1e5, 1e7, 2e6, transform=tr)
    x = np.array([1.5e5, 2e6, 9e6])
    np.testing.assert_allclose(np.asarray(v.to_x(jnp.asarray(v.to_u(x)))), x, rtol=1e-12)
    if tr != "log":
        xs = np.asarray(v.to_x(jnp.array([-40.0, 0.0, 40.0])))
        assert xs[0] >= 1e5 * (1 - 1e-12) and xs[-1] <= 1e7 * (1 + 1e-12)
        assert 1e5 < xs[1] < 1e7


def test_validation_names_field_and_range():
    with pytest.raises(ValueError, match=r"init .*\(0\.001, 0\.002\)"):
        Variable("a12", "strut.a12", 1e-3, 2e-3, 5e-3).validate()
    with pytest.raises(ValueError, match="transform"):
        Variable("a12", "strut.a12", 1e-3, 2e-3, 1.5e-3, transform="exp").validate()
    p0 = "suspension.unit.p0"
    with pytest.raises(ValueError, match="cannot both"):
        Design((Variable("p0", p0, 1e6, 9e6, 6e6),
                Variable("p0_rear", p0 + "[3:6]", 1e6, 9e6, 6e6))).validate()
    with pytest.raises(ValueError, match="allowed: ISO|allowed: A"):
        Condition("Z", 40.0).validate()
    with pytest.raises(ValueError, match="metric 'nope'"):
        Problem("quarter_car", quarter_car_base(), _qc_design(), [Condition("C", 40.0)], SIM,
                {"nope": 1.0})


def test_variable_paths_are_checked_with_name_and_allowed_form():
    """A variable without a path, or with one that names no array leaf of the base, is a
    ValueError naming the variable and the allowed form."""
    with pytest.raises(ValueError, match=r"variable 'a12': no path; allowed: an explicit "
                                         r"parameter path"):
        variables_from_table([{"name": "a12", "lo": 1e-6, "hi": 1e-3, "init": 6e-4}])
    with pytest.raises(ValueError, match=r"variable 'a12': path = ''; allowed: an explicit"):
        Variable("a12", "", 1e-6, 1e-3, 6e-4).validate()
    base = quarter_car_base()
    for path, why in (("a12", "not an array leaf"), ("strut.nope", "not an array leaf"),
                      ("strut.model", "not an array leaf"),  # a static field, not a leaf
                      ("strut", "not an array leaf"),  # a sub-tree
                      ("strut.a12[0]", "scalar")):  # an index into a scalar leaf
        d = Design((Variable("a12", path, 1e-6, 1e-3, 6e-4),)).validate()
        with pytest.raises(ValueError, match=rf"variable 'a12'.*{why}.*allowed"):
            d.check(base)
    with pytest.raises(ValueError, match=r"variable 'a12'.*strut\.a12"):
        Problem("quarter_car", base, Design((Variable("a12", "a12", 1e-6, 1e-3, 6e-4),)),
                [Condition("C", 40.0)], SIM, {"dlc": 1.0})
    ip = inplane_preset("han2017_vehicle")
    assert "suspension.unit.tube_diameter" in leaf_paths(ip)
    Design((Variable("d", "suspension.unit.tube_diameter", 3e-3, 16e-3, 6e-3),
            Variable("x2", "stations[2]", 0.1, 0.7, 0.39))).validate().check(ip)
    off = inplane_preset("han2017_vehicle", track=False)
    with pytest.raises(ValueError, match=r"variable 'p_T': path 'track.tension_pressure'"):
        Design((Variable("p_T", "track.tension_pressure", 1e6, 9e6, 6e6),)).check(off)


def test_apply_writes_design_into_params():
    base = quarter_car_base()
    d = _qc_design()
    p = d.apply(base, jnp.array([1e-5, 2e-5, 1e6]))
    assert float(p.strut.a12) == 1e-5 and float(p.strut.a13) == 2e-5 and float(p.strut.p0) == 1e6
    assert p.body_mass == base.body_mass and p.strut.model == 2
    ip = inplane_preset("han2017_vehicle")
    n = ip.n_wheels
    dv = Design((Variable("d", "suspension.unit.tube_diameter", 3e-3, 16e-3, 6e-3),
                 Variable("p_T", "track.tension_pressure", 1e6, 9e6, 6e6))).validate()
    q = dv.apply(ip, jnp.array([8e-3, 4e6]))
    assert float(q.suspension.unit.tube_diameter) == 8e-3
    assert float(q.track.tension_pressure) == 4e6
    assert q.suspension.unit.p0 == ip.suspension.unit.p0 and q.stations is ip.stations
    # per-station variables: index paths into a per-station array leaf, no code of their own
    per_station = replace(ip, {"suspension.unit.p0": jnp.full(n, 6.8e6)})
    dv = Design((Variable("p0_front", "suspension.unit.p0[0:3]", 1e6, 9e6, 6e6),
                 Variable("p0_rear", "suspension.unit.p0[3:6]", 1e6, 9e6, 6e6),
                 Variable("p0_last", "suspension.unit.p0[5]", 1e6, 9e6, 6e6))).validate()
    with pytest.raises(ValueError, match=r"'p0_rear' and 'p0_last' both set element 5 of "
                                         r"suspension\.unit\.p0"):
        dv.check(per_station)
    dv = Design(dv.variables[:1] + (dataclasses.replace(dv.variables[1],
                                                        path="suspension.unit.p0[3:5]"),)
                + dv.variables[2:]).validate().check(per_station)
    q = dv.apply(per_station, jnp.array([5e6, 7e6, 8e6]))
    np.testing.assert_array_equal(np.asarray(q.suspension.unit.p0), [5e6] * 3 + [7e6] * 2 + [8e6])
    # an index into the stations array (a vehicle field)
    dv = Design((Variable("x2", "stations[2]", 0.1, 0.7, 0.39),)).validate()
    q = dv.apply(ip, jnp.array([0.5]))
    expect = np.asarray(ip.stations).copy()
    expect[2] = 0.5
    np.testing.assert_array_equal(np.asarray(q.stations), expect)


def test_study_base_overrides_make_per_station_leaves(tmp_path):
    """A study's [base] overrides (parameter paths) give the base per-station arrays that
    index-path variables then set; unknown [base] keys are refused."""
    st = load_study("seed001_joint")
    st["base"] = {"preset": "han2017_vehicle",
                  "overrides": {"suspension.unit.p0": [6.8e6] * 6}}
    base = base_params(st)
    np.testing.assert_array_equal(np.asarray(base.suspension.unit.p0), [6.8e6] * 6)
    rows = [{"name": "p0_front", "path": "suspension.unit.p0[0:3]", "lo": 1e6, "hi": 9e6,
             "init": 6e6}]
    Design(variables_from_table(rows)).validate().check(base)
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nkind = "optimise"\nmodel = "inplane"\n[base]\nstrut = "m"\n')
    with pytest.raises(ValueError, match=r"unknown \[base\] keys \['strut'\]"):
        load_study(bad)


def test_objective_gradient_matches_finite_differences(qc_problem):
    pb = qc_problem
    j0, aux = pb.value_aux(pb.design.u0())
    assert aux["valid"] and np.isfinite(j0)
    # baseline normalisation: the terms equal sum(alpha) = 1 at the baseline
    assert float(aux["terms"]) == pytest.approx(1.0, rel=1e-12)
    for u in (pb.design.u0() + np.array([-3.0, -4.0, 0.5]),):
        r = finite_difference_check(pb, u, h=1e-5)
        assert np.all(np.isfinite(r["grad"]))
        np.testing.assert_allclose(r["grad"], r["fd"], rtol=2e-4,
                                   atol=1e-6 * np.max(np.abs(r["fd"])))
        assert np.max(np.abs(r["fd"])) > 1e-3  # a gradient that is not trivially zero


def test_gas_volume_guard():
    # seed 003 as written (no end stops): p0 at the lower bound makes the gas spring too
    # soft and on class F the strut empties the gas volume; the guard rejects the design
    # (class F: the contact-filtered class E road no longer empties it, gas_frac 0.21)
    pb = Problem("quarter_car", quarter_car_base(end_stops=False), _qc_design(p0_lo=2e3),
                 [Condition("F", 60.0)], SIM, {"dlc": 1.0})
    u_bad = pb.design.u0()
    u_bad[2] = -30.0
    j, aux = pb.value_aux(u_bad)
    assert not aux["valid"] and j == INVALID_J and aux["gas_frac_min"] < 0.05
    j0, aux0 = pb.value_aux(pb.design.u0())
    assert aux0["valid"] and aux0["gas_frac_min"] > 0.05 and j0 < INVALID_J
    # with the end stops (the default) the bump stop engages at 75 % of V0/A3: the same
    # design keeps about a quarter of its gas volume and stays valid
    pb_stops = Problem("quarter_car", quarter_car_base(), _qc_design(p0_lo=2e3),
                       [Condition("F", 60.0)], SIM, {"dlc": 1.0})
    j, aux = pb_stops.value_aux(u_bad)
    assert aux["valid"] and 0.15 < aux["gas_frac_min"] < 0.3


def test_invalid_design_is_rejected_with_message():
    # seed 003 as written (no stops) on class F: Adam's first steps (25 in u) drive the
    # orifices shut and RK4 blows up -> rejected. (On the default study's roads the
    # contact-filtered road and the stops keep every such step finite: no rejection.)
    pb = Problem("quarter_car", quarter_car_base(end_stops=False), _qc_design(p0_lo=2e3),
                 [Condition("F", 60.0)], SIM, {"dlc": 1.0})
    msgs = []
    res = optimise(pb, OptConfig(method="adam", lr=25.0, max_iter=4, max_rejects=2),
                   progress=msgs.append)
    rejected = [m for m in msgs if "design step rejected" in m]
    assert rejected and ("gas volume" in rejected[0] or "non-finite" in rejected[0])
    assert all(np.isfinite(h["J"]) and h["J"] < INVALID_J for h in res["history"])
    json.dumps(json_ready(res), allow_nan=False)  # raises on any NaN / inf left in the results


def test_sims_to_within_bookkeeping():
    tr = [{"J": 5.0, "cost": 1.0}, {"J": None, "cost": 1.0}, {"J": 2.0, "cost": 3.0},
          {"J": 1.0, "cost": 1.0}]
    assert gradient_free.sims_to_within(tr, 2.0, 10) == 50.0
    assert gradient_free.sims_to_within(tr, 0.5, 10) is None
    assert gradient_free.sims_to_within(tr, 5.0, 10, whole=True) == 60.0
    d = _qc_design()
    axes = gradient_free.grid_axes(d, 3)
    np.testing.assert_allclose(axes[0], [1e-6, np.sqrt(1e-9), 1e-3])
    u = gradient_free.u_of_x_clipped(d, np.array([1e-6, 1e-3, 1.5e6]))
    np.testing.assert_allclose(np.asarray(d.x_of_u(jnp.asarray(u))), [1e-6, 1e-3, 1.5e6],
                               rtol=1e-9)


def test_problems_share_compiled_program(qc_problem):
    """Changing speed / weights only changes data, not the compiled objective."""
    pb2 = Problem("quarter_car", quarter_car_base(), _qc_design(),
                  [Condition("C", 30.0), Condition("E", 60.0), Condition("E", 70.0, 3.0)], SIM,
                  {"absorbed_power": 1.0})
    assert pb2._value is qc_problem._value
    assert dataclasses.replace(SIM) == SIM
