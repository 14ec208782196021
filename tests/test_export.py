"""Back into design (trackjax/identify/export.py, trackjax/hydraulics/calibrated.py): the
calibration file round trip and its checks, the calibrated quarter-car strut against the
rig's quasi-static force and a hand calculation, gradients against finite differences,
covariance sampling, the seed-001 unit on the vehicle, the study hook and the command."""

import dataclasses
import math
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax import (
    QuarterCar,
    inplane_preset,
    replace,
    simulate,
    sinusoid_profile,
    wheel_inputs,
)
from trackjax.hydraulics.calibrated import CalibratedDamperStrut
from trackjax.identify import export as ex
from trackjax.identify.discover import DiscoveredTerm
from trackjax.identify.rig import GasDamperRig, HanUnitRig
from trackjax.metrics.vehicles import usable_stroke
from trackjax.vehicles.quarter_car import quarter_car_preset

# a dyno-like gas damper (values of the order of the fit to the FSAE damper of
# ../shared/data, not taken from it)
DAMPER = {"p0": 6.0e5, "v0": 1.7e-5, "c_comp": 1700.0, "s_comp": 9.0, "chi_comp": 100.0,
          "c_reb": 1800.0, "s_reb": 90.0, "chi_reb": 840.0, "f_coulomb": 15.0,
          "df_stribeck": 8.0, "v_stribeck": 0.01}
REL_SD = {"p0": 0.05, "v0": 0.08, "c_comp": 0.05, "s_comp": 0.05, "chi_comp": 0.1,
          "c_reb": 0.06, "s_reb": 0.05, "chi_reb": 0.02, "f_coulomb": 0.1}


def _damper_rig(discovered=None):
    return GasDamperRig(effects=("seal_friction",), fit_offset=False, valve="digressive",
                        p0=1.1e6, discovered=discovered)


def _cov(names, theta, rel, corr=0.3, seed=0):
    """A covariance with standard deviations rel * |theta| and random correlations."""
    rng = np.random.default_rng(seed)
    sd = np.array([rel[n] * abs(theta[n]) for n in names])
    a = rng.standard_normal((len(names), len(names)))
    c = np.eye(len(names)) + corr * (a @ a.T) / len(names)
    d = np.sqrt(np.diag(c))
    return (c / np.outer(d, d)) * np.outer(sd, sd)


@pytest.fixture
def damper_file(tmp_path):
    rig = _damper_rig()
    names = list(REL_SD)
    cov = _cov(names, DAMPER, REL_SD)
    meta = {"source": "test", "stroke_ref_m": -0.033, "stroke_range_m": [-0.05, -0.013],
            "nrmse_holdout": 0.05}
    path = ex.export_calibration(tmp_path / "damper.toml", rig, DAMPER, names, cov, meta)
    return path, rig, names, cov


def test_round_trip_values_covariance_effects_and_discovered_term(tmp_path):
    term = DiscoveredTerm(features=("x_absv", "sgnv"), x_ref=0.02, v_ref=0.1, scale=50.0)
    rig = _damper_rig(discovered=term)
    theta = DAMPER | {"disc_x_absv": 0.31, "disc_sgnv": -0.02}
    names = [*REL_SD, "disc_x_absv"]
    cov = _cov(names, theta | {"disc_x_absv": 1.0}, REL_SD | {"disc_x_absv": 0.1})
    meta = {"source": "t1", "weird key": "a\"b\\c \u00e9", "nested": {"k": [1, 2.5, True]}}
    path = ex.export_calibration(tmp_path / "c.toml", rig, theta, names, cov, meta)
    cal = ex.load_calibration(path)
    assert cal.theta == theta  # exact: repr of a float round-trips
    assert cal.names == tuple(names)
    np.testing.assert_array_equal(cal.cov, 0.5 * (cov + cov.T))
    assert cal.effects == ("seal_friction",) and cal.dropped == {}
    assert cal.meta == meta
    assert type(cal.rig) is GasDamperRig and cal.rig.valve == "digressive"
    assert cal.rig.discovered.to_dict() == term.to_dict()
    x, v = jnp.linspace(-0.05, -0.01, 7), jnp.linspace(-0.2, 0.2, 7)
    np.testing.assert_array_equal(cal.rig.quasi_static_force(theta, x, v),
                                  rig.quasi_static_force(theta, x, v))
    doc = tomllib.loads(path.read_text())
    assert doc["calibration"]["rig"] == rig.to_config()
    # a dynamic effect is listed as dropped
    rig2 = GasDamperRig(effects=("sensor_delay",), fit_offset=False, valve="digressive")
    th2 = {k: DAMPER[k] for k in rig2.param_spec() if k in DAMPER} | {"delay": 0.01}
    cal2 = ex.load_calibration(ex.export_calibration(tmp_path / "d.toml", rig2, th2, ["p0"],
                                                     [[1e6]]))
    assert cal2.quasi_static == () and "sensor_delay" in cal2.dropped


def _break(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("old,new,key", [
    ('format = "trackjax.calibration"', 'format = "other"', "format"),
    ("[covariance]", "[covariances]", "covariance"),
    ('names = ["p0"', 'names = ["p9"', "covariance.names"),
    ("matrix = [\n  [", "matrix = [\n  [1.0, ", "covariance.matrix"),
    ("c_comp = 1700.0", "c_comp = -1700.0", "parameters.c_comp"),
    ("chi_reb = 840.0\n", "", "parameters"),
    ('[calibration.rig]\nclass = "GasDamperRig"', '[calibration.rig]\nclass = "NoRig"',
     "calibration.rig"),
    ('rig_class = "GasDamperRig"', 'rig_class = "HanUnitRig"', "calibration.rig_class"),
    ('valve = "digressive"', 'valve = "spool"', "calibration.rig"),
    ("version = 1", "version = 7", "version"),
    ("[parameters]", "[parameters", "not valid TOML"),
])
def test_bad_file_raises_naming_the_key(damper_file, old, new, key):
    path = damper_file[0]
    _break(path, old, new)
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        ex.load_calibration(path)


def test_export_rejects_bad_covariance_and_values(tmp_path):
    rig, names = _damper_rig(), list(REL_SD)
    cov = _cov(names, DAMPER, REL_SD)
    not_psd = cov.copy()
    not_psd[0, 1] = not_psd[1, 0] = 10 * math.sqrt(cov[0, 0] * cov[1, 1])
    for theta, c, match in ((DAMPER, not_psd, "positive semi-definite"),
                            (DAMPER, cov[:-1], r"shape"),
                            (DAMPER | {"p0": 5e7}, cov, r"theta\.p0"),
                            (DAMPER, np.where(np.eye(len(names)) > 0, np.nan, cov), "finite")):
        with pytest.raises(ValueError, match=match):
            ex.export_calibration(tmp_path / "x.toml", rig, theta, names, c)
    with pytest.raises(ValueError, match="meta.bad"):
        ex.export_calibration(tmp_path / "x.toml", rig, DAMPER, names, cov, {"bad": None})
    assert not (tmp_path / "x.toml").exists()  # nothing written by a failed export


def test_strut_force_is_the_rigs_quasi_static_force(damper_file):
    path, rig, *_ = damper_file
    cal = ex.load_calibration(path)
    k, lam, x_ref = 21300.0, 1.7, cal.stroke_ref()
    s = cal.strut(k, damping_scale=lam)
    assert isinstance(s, CalibratedDamperStrut) and not s.uses_gravity
    ss, vv = (jnp.asarray(a) for a in np.meshgrid(np.linspace(-0.02, 0.03, 9),
                                                    np.linspace(-0.3, 0.3, 11)))
    qs = lambda x, v: rig.quasi_static_force(DAMPER, x, v)
    zero = jnp.zeros_like(ss)
    want = (k * ss + qs(x_ref + ss, zero) - qs(x_ref + zero, zero)
            + lam * (qs(x_ref + ss, vv) - qs(x_ref + ss, zero)))
    np.testing.assert_allclose(s.force(ss, vv), want, rtol=1e-13, atol=1e-9)
    assert float(s.force(0.0, 0.0)) == 0.0  # deviation model: the spring perch holds the load
    # hand calculation: elastic part = coil + polytropic gas on the rod area
    a, n, p_atm = 1.27e-4, 1.3, 101325.0
    gas = lambda x: (DAMPER["p0"] * (DAMPER["v0"] / (DAMPER["v0"] - a * x)) ** n - p_atm) * a
    assert float(s.force(0.01, 0.0)) == pytest.approx(k * 0.01 + gas(x_ref + 0.01) - gas(x_ref),
                                                      rel=1e-12)
    # a slow compression: the steady Stribeck friction (v >> its width) and the valve's
    # low-speed slope c + chi, scaled by lambda
    v = 1e-3
    fr = DAMPER["f_coulomb"] + DAMPER["df_stribeck"] * math.exp(-(v / 0.01) ** 2)
    valve = (DAMPER["c_comp"] / math.sqrt(1 + (DAMPER["s_comp"] * v) ** 2)
             + DAMPER["chi_comp"]) * v
    sig = 1.0 / (1.0 + math.exp(-v / 5e-3))  # the valve's smooth direction switch
    valve_reb = (DAMPER["c_reb"] / math.sqrt(1 + (DAMPER["s_reb"] * v) ** 2)
                 + DAMPER["chi_reb"]) * v
    diss = sig * valve + (1 - sig) * valve_reb + fr * math.tanh(v / 2e-3)
    assert float(s.force(0.0, v)) == pytest.approx(lam * diss, rel=1e-10)
    # usable stroke: the calibrated gas volume at the static position over the rod area
    v_ref = DAMPER["v0"] - a * x_ref
    assert usable_stroke(s) == pytest.approx(v_ref / a, rel=1e-12)
    with pytest.raises(ValueError, match="spring_stiffness"):
        cal.strut(-1.0)
    # struts of sampled parameters stack into one pytree and vmap
    struts = [cal.strut(k, theta=d) for d in ex.sample_parameters(cal, 3, seed=2)]
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(b) for b in a]), *struts)
    f = jax.vmap(lambda st: st.force(jnp.asarray(0.01), jnp.asarray(0.05)))(stacked)
    np.testing.assert_allclose(f, [float(st.force(0.01, 0.05)) for st in struts], rtol=1e-13)
    assert len(set(np.asarray(f).tolist())) == 3


def _bump_road(dt, n):
    """A 0.5 m wavelength, 1 cm sine from 1 m on, at 10 m/s (10 m of road)."""
    z = sinusoid_profile(10.0, 0.01, 0.5, 0.01, x_start=1.0)
    return wheel_inputs(z, 0.01, 10.0, dt, n)


def test_quarter_car_is_finite_and_its_gradient_matches_differences(damper_file):
    cal = ex.load_calibration(damper_file[0])
    params = quarter_car_preset("fsae_quarter_car", strut="calibrated", calibrated=cal)
    assert params.strut.spring_stiffness == 21300.0 and params.body_mass == 60.0
    dt, n = 4e-4, 1500  # 0.6 s over the sine: 6 m of road
    road = _bump_road(dt, n)
    model = QuarterCar()

    def cost(x):
        p = replace(params, {"strut.spring_stiffness": 21300.0 * x[0],
                             "strut.theta.c_reb": 1800.0 * x[1],
                             "strut.damping_scale": x[2]})
        out = simulate(model, p, road, dt, outputs=("body_acc", "tire_force_dyn", "stroke")).out
        j = jnp.mean(out["body_acc"] ** 2) + 1e-6 * jnp.mean(out["tire_force_dyn"] ** 2)
        return j, (jnp.all(jnp.isfinite(out["body_acc"])), jnp.max(jnp.abs(out["stroke"])))

    x0 = jnp.array([1.0, 1.0, 1.0])
    vg = jax.jit(jax.value_and_grad(cost, has_aux=True))  # one compiled program for both
    (_, (finite, stroke)), g = vg(x0)
    assert bool(finite) and float(stroke) > 5e-3  # the car moves on the strut
    f = lambda x: vg(x)[0][0]
    h = 1e-5
    fd = [(f(x0.at[i].add(h)) - f(x0.at[i].add(-h))) / (2 * h) for i in range(3)]
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    assert np.all(np.abs(np.asarray(g)) > 0)


def test_sampling_reproduces_the_covariance_and_stays_in_bounds(damper_file):
    cal = ex.load_calibration(damper_file[0])
    draws = ex.sample_parameters(cal, 4000, seed=3)
    st = ex.stack_parameters(draws)
    x = np.stack([st[n] for n in cal.names], axis=1)
    sd = np.sqrt(np.diag(cal.cov))
    # first order: mean theta_hat, covariance cov (relative spreads <= 10 %: the log-normal
    # bias is ~ sd^2/2 <= 0.5 %, well inside the sampling error checked here)
    np.testing.assert_allclose(x.mean(0), [cal.theta[n] for n in cal.names],
                               atol=0, rtol=0.01)
    c = np.cov(x.T)
    np.testing.assert_allclose(np.sqrt(np.diag(c)), sd, rtol=0.06)
    corr, corr_hat = cal.cov / np.outer(sd, sd), c / np.outer(np.sqrt(np.diag(c)),
                                                                np.sqrt(np.diag(c)))
    assert np.max(np.abs(corr - corr_hat)) < 0.06
    assert all(st[k].std() == 0 for k in cal.theta if k not in cal.names)  # not fitted: fixed
    # a bounded (logit) parameter with a spread of half its range stays strictly inside
    spec = cal.rig.param_spec()
    wide = np.array(cal.cov)
    i = cal.names.index("p0")
    wide[i, :] *= 40.0
    wide[:, i] *= 40.0  # sd_u of p0 (logit on [1.5e5, 1e7]) = 2.8
    cal_w = ex.Calibration.of(cal.rig, cal.theta, cal.names, wide, cal.meta)
    p0 = ex.stack_parameters(ex.sample_parameters(cal_w, 4000, seed=4))["p0"]
    assert spec["p0"].lower < p0.min() and p0.max() < spec["p0"].upper
    assert p0.std() > 2e5
    assert np.all(ex.stack_parameters(ex.sample_parameters(cal_w, 500))["c_comp"] > 0)


def test_sampling_refuses_an_unidentified_parameter_unless_held(damper_file):
    cal = ex.load_calibration(damper_file[0])
    c = np.array(cal.cov)
    i = cal.names.index("chi_comp")
    c[i, :] *= 1e4
    c[:, i] *= 1e4  # sd = 1000 x chi: a log parameter run off towards 0
    bad = ex.Calibration.of(cal.rig, cal.theta, cal.names, c, cal.meta)
    assert ex.unidentified(bad) == ["chi_comp"]
    with pytest.raises(ValueError, match="chi_comp"):
        ex.sample_parameters(bad, 10)
    draws = ex.stack_parameters(ex.sample_parameters(bad, 4000, seed=5, hold=["chi_comp"]))
    assert np.all(draws["chi_comp"] == cal.theta["chi_comp"])
    # the others: the conditional Gaussian in u (log) given the held one (Schur complement)
    spec = cal.rig.param_spec()
    names = [n for n in cal.names if n != "chi_comp"]
    g = np.array([cal.theta[n] if spec[n].transform == "log" else 1.0 for n in cal.names])
    cu = c / np.outer(g, g)
    j = [cal.names.index(n) for n in names if spec[n].transform == "log"]
    cond = cu[np.ix_(j, j)] - np.outer(cu[j, i], cu[i, j]) / cu[i, i]
    u = np.log(np.stack([draws[cal.names[k]] for k in j], axis=1))
    np.testing.assert_allclose(np.sqrt(np.diag(np.cov(u.T))), np.sqrt(np.diag(cond)), rtol=0.06)


def _unit_calibration(tmp_path, effects=("seal_friction", "oil_compressibility")):
    rig = HanUnitRig(effects=effects)
    theta = rig.initial_theta() | {"p0": 6.2e6, "n": 1.38, "tube_diameter": 5.6e-3,
                                   "f_coulomb": 250.0, "df_stribeck": 150.0,
                                   "v_stribeck": 0.02, "beta_eff": 8e8}
    names = ["p0", "n", "tube_diameter", "f_coulomb", "beta_eff"]
    cov = _cov(names, theta, dict.fromkeys(names, 0.03))
    path = ex.export_calibration(tmp_path / "unit.toml", rig, theta, names, cov,
                                 {"stroke_ref_m": 0.06})
    return ex.load_calibration(path), theta


def test_seed001_unit_replacement_sets_the_vehicle_fields(tmp_path):
    cal, th = _unit_calibration(tmp_path)
    base = inplane_preset("han2017_vehicle")
    unit = base.suspension.unit
    over, carried, not_carried = ex.unit_overrides(cal, unit)
    params = inplane_preset("han2017_vehicle", overrides=over)
    u = params.suspension.unit
    a, v0 = 4.4e-3, 0.85e-3
    # thermal unit: isotherm through the record's mean state (hand calculation)
    assert float(u.p0) == pytest.approx(6.2e6 * (v0 / (v0 - a * 0.06)) ** 0.38, rel=1e-12)
    assert float(u.tube_diameter) == 5.6e-3 and float(u.v0) == v0
    assert float(u.f_piston) == float(u.f_rod) == pytest.approx(200.0)
    assert float(u.mu_d1) == pytest.approx(150.0 / 400.0)
    assert float(u.v_tr1) == pytest.approx(math.sqrt(math.pi) * 0.02)
    assert float(u.oil_bulk_modulus) == pytest.approx(8e8 * 7.5e-4 / 8.0e-4)
    assert float(u.n) == float(unit.n) and "n" in not_carried  # no polytropic n when thermal
    assert float(u.stroke_max) == float(unit.stroke_max)  # the rest stays the preset's
    assert set(carried) >= {"p0", "tube_diameter", "f_piston", "oil_bulk_modulus"}
    # a polytropic unit takes p0 and n as fitted
    poly = dataclasses.replace(unit, gas_model="polytropic")
    over_p, *_ = ex.unit_overrides(cal, poly)
    assert over_p["suspension.unit.p0"] == 6.2e6 and over_p["suspension.unit.n"] == 1.38
    # drawn parameters map elementwise (arrays of draws)
    st = ex.stack_parameters(ex.sample_parameters(cal, 16, seed=1))
    over_s, *_ = ex.unit_overrides(cal, unit, theta=st)
    assert np.shape(over_s["suspension.unit.p0"]) == (16,)
    assert np.std(over_s["suspension.unit.tube_diameter"]) > 0
    with pytest.raises(ValueError, match="HanUnitRig"):
        ex.unit_overrides(ex.Calibration.of(_damper_rig(), DAMPER, ["p0"], [[1.0]]), unit)


def test_study_hook_and_command_accept_the_calibration(damper_file, tmp_path):
    from optimize.study import base_params

    path = damper_file[0]
    st = {"model": "quarter_car", "_path": str(tmp_path / "study.toml"),
          "base": {"preset": "fsae_quarter_car", "calibrated": path.name,
                   "overrides": {"strut.damping_scale": 1.3}}}
    base = base_params(st)
    assert isinstance(base.strut, CalibratedDamperStrut) and base.strut.damping_scale == 1.3
    with pytest.raises(ValueError, match="calibrated"):
        base_params(st | {"base": {"calibrated": "nope.toml"}})
    with pytest.raises(ValueError, match="spring_stiffness"):
        quarter_car_preset("seed003_truck", strut="calibrated",
                           calibrated=ex.load_calibration(path))
    with pytest.raises(ValueError, match="calibrated"):
        quarter_car_preset("fsae_quarter_car", strut="calibrated", calibrated=str(path))
    cal, _ = _unit_calibration(tmp_path)
    st_b = {"model": "inplane", "_path": str(tmp_path / "s.toml"),
            "base": {"calibrated": str(cal.path)}}
    assert float(base_params(st_b).suspension.unit.tube_diameter) == 5.6e-3

    from trackjax.cli import main

    out = tmp_path / "out"
    rc = main(["simulate", "quarter-car", "--preset", "fsae_quarter_car", "--strut",
               "calibrated", "--calibrated", str(path), "--seeds", "2", "--duration", "2",
               "--settle", "0.5", "--dt", "4e-4", "--no-figure", "--out", str(out)])
    assert rc == 0
    assert main(["simulate", "quarter-car", "--strut", "calibrated", "--out", str(out)]) == 2
