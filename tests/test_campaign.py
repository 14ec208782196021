"""The calibration loop and campaigns against truths it did not generate (issue 13, item 8).

Every record here comes from tests/_truth.py: an analytic multisine (exact x, v, a), force
laws written from their equations in numpy, stateful truths integrated by scipy's
solve_ivp on a grid 4x finer than the record, white noise on the displacement channel and
AR(1) coloured noise (coefficient 0.8) on the force channel. The rigs see only the noisy
record and compute their own Savitzky-Golay derivatives, so no test passes because the
data were made by the model being fitted.

Tests (numbered as in the issue's list):
1. a campaign of three charges identifies the rod area that one record cannot;
2. one shared sensor delay for a campaign of two frequencies;
3. two effects at once (sensor delay + Coulomb friction): both named, nothing else;
4. a confounded pair (series mount spring on one sinusoid);
5. an effect outside the library (k x |v|): never explained by a library effect;
6. no effect: nothing added from the full candidate pool;
7. the loop end to end on every rig (gas damper, Han unit, quarter car, drop rig);
8. nested candidate fits: train errors of the accepted steps never rise; backward steps;
9. the CLI on two native CSV records: per-record parameters, LORO, export round trip.
Records are short (250 Hz, 6 s) and candidates restricted, as each candidate fit
compiles its own program.
"""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from tests._truth import (
    Damper,
    PolyDamper,
    QuarterCarTruth,
    charge_abs,
    multisine,
    noise_floor,
    truth_record,
)
from trackjax.identify import effects as fx
from trackjax.identify.loop import close_the_loop, split_three
from trackjax.identify.rig import GasDamperRig, HanUnitRig, QuarterCarRig, RigData

FS, FS_FINE, DURATION = 250.0, 1000.0, 6.0  # record rate, truth grid [Hz], length [s]
NOISE_X, NOISE_F = 2e-5, 4.0  # displacement white noise [m], force AR(1) noise sd [N]
LINES = (0.7, 1.3, 2.2, 3.1)  # multisine lines [Hz] (inside the 10 Hz smoothing band)
V_LINE = 0.06  # velocity amplitude per line [m/s] (peaks ~0.2 m/s: the valve knees show)
OFFSET = 0.02  # mean stroke [m] (strokes stay in ~[0, 0.046] m)


def _record(truth, seed, delay=0.0, psi=100.0, lines=LINES, v_line=V_LINE, source=None):
    ex = multisine(lines, v_amp=v_line, offset=OFFSET, seed=seed)
    p_decl = charge_abs(psi)
    return truth_record(truth, DURATION, ex.x, ex.v, FS_FINE, FS, NOISE_X, NOISE_F, ar=0.8,
                        seed=100 + seed, a_fn=ex.a, delay=delay,
                        meta={"gas_charge_abs_Pa": p_decl},
                        source=source or f"truth_{psi:g}psi_s{seed}")


def _rig(psi=100.0, **kw):
    return GasDamperRig(fit_offset=False, valve="digressive", p0=charge_abs(psi), **kw)


def _steps_table(rep) -> str:
    """Candidates of every step (for failure messages and the helper's report)."""
    lines = [f"outcome: {rep['outcome']}", f"effects_added: {rep['effects_added']}"]
    for s in rep["steps"]:
        lines.append(f"step '{s['note'][:60]}': nrmse_train {s['nrmse_train']:.4g}")
        for c in s["candidates"] or []:
            lines.append(f"    {c['name']}: {c['reason']}")
    if rep.get("discovery"):
        d = rep["discovery"]
        lines.append(f"discovery: {d.get('name')} accepted={d.get('accepted')} "
                     f"({d.get('reason')})")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the truth
def test_truth_helper_matches_rig_law_on_exact_data():
    """Cross-check of tests/_truth.py against the rig (two independent codings of one
    law): the stateless truth (gas spring + digressive valve, knee s = 1/v_b) equals
    GasDamperRig.predict on the exact excitation to rounding; the delayed truth equals the
    rig's sensor_delay on exact data (Hermite interpolation, error O(h^4)); the series-
    mount truth (index-reduced DAE, solve_ivp) matches the rig's series_compliance to the
    neglected gas share k_gas/k_mount; the AR(1) noise has the asked sd and lag-1
    correlation."""
    ex = multisine(LINES, v_amp=V_LINE, offset=OFFSET, seed=1)
    d = Damper(p0=charge_abs(100), v0=3.5e-5)
    rig = _rig()
    th = {**rig.initial_theta(), "p0": d.p0, "v0": d.v0, "c_comp": d.c_comp,
          "s_comp": 1 / d.vb_comp, "chi_comp": d.chi_comp, "c_reb": d.c_reb,
          "s_reb": 1 / d.vb_reb, "chi_reb": d.chi_reb}
    tr = truth_record(d, 4.0, ex.x, ex.v, FS_FINE, FS, NOISE_X, NOISE_F, a_fn=ex.a)
    t = tr.record.time_s
    data = RigData.exact(t, ex.x(t), ex.v(t), ex.a(t))
    j = lambda th: {k: jnp.asarray(v) for k, v in th.items()}
    f_rig = np.asarray(rig.predict(j(th), data))
    scale = np.max(np.abs(tr.force_clean))
    assert np.max(np.abs(f_rig - tr.force_clean)) < 1e-10 * scale
    # delay 7 ms: not a multiple of the 4 ms step, so the rig interpolates
    trd = truth_record(d, 4.0, ex.x, ex.v, FS_FINE, FS, 0.0, 0.0, a_fn=ex.a, delay=7e-3)
    f_d = np.asarray(rig.with_effect("sensor_delay").predict(j({**th, "delay": 7e-3}), data))
    shift = np.max(np.abs(trd.force_clean - tr.force_clean))
    assert np.max(np.abs(f_d - trd.force_clean)[5:]) < 1e-3 * shift
    # series mount, k_m = 5e5 N/m
    dm = Damper(p0=d.p0, v0=d.v0, k_mount=5e5)
    trm = truth_record(dm, 4.0, ex.x, ex.v, FS_FINE, FS, 0.0, 0.0, a_fn=ex.a)
    f_m = np.asarray(rig.with_effect("series_compliance").predict(j({**th, "k_mount": 5e5}),
                                                                  data))
    mount = np.max(np.abs(trm.force_clean - tr.force_clean))
    assert mount > 10 * NOISE_F, "the mount must change the force visibly"
    # the rig evaluates the gas at the measured x, the truth at the damper's x - F/k_m:
    # they differ by k_gas F/k_m (effects.py, series_compliance)
    k_gas = float(np.max(dm.gas_stiffness(ex.x(t))))
    neglected = k_gas / 5e5 * float(np.max(np.abs(trm.force_clean)))
    assert np.max(np.abs(f_m - trm.force_clean)) < 1.5 * neglected + 1e-3 * mount
    # the noise: sd and lag-1 correlation of the force noise, white x noise
    e = tr.force_noise
    assert np.std(e) == pytest.approx(NOISE_F, rel=0.15)
    assert np.corrcoef(e[:-1], e[1:])[0, 1] == pytest.approx(0.8, abs=0.05)
    assert np.std(tr.x_noise) == pytest.approx(NOISE_X, rel=0.1)
    assert abs(np.corrcoef(tr.x_noise[:-1], tr.x_noise[1:])[0, 1]) < 0.1


# ----------------------------------------------------------------------------- 1 rod area
A_TRUE = 2.0e-4  # true rod area [m^2]; the rig's default (start) is 1.27e-4
CHARGES = (50.0, 100.0, 150.0)  # declared charges [psi gauge]
P_SCALE = (1.03, 0.98, 1.01)  # true charge / declared (a gauge is not exact)


def _area_records():
    out = []
    for i, (psi, sc) in enumerate(zip(CHARGES, P_SCALE, strict=True)):
        d = Damper(p0=sc * charge_abs(psi), v0=3.5e-5, area=A_TRUE)
        out.append(_record(d, seed=10 + i, psi=psi))
    return out


def test_campaign_identifies_rod_area_that_one_record_cannot():
    """Three charges (50/100/150 psi declared in meta, true charges 3 %, -2 %, 1 % off),
    one damper with A_rod = 2.0e-4 m^2 (the rig starts at 1.27e-4), fit_area, p0 and v0
    per record: the campaign recovers a_rod within its 95 % interval and 10 %, as an
    identifiable parameter; one record alone (no charge prior) either flags a_rod
    unidentifiable or reports a stderr at least 3x the campaign's (p0 A degeneracy)."""
    truths = _area_records()
    recs = [t.record for t in truths]
    rigs = [_rig(psi, fit_area=True) for psi in CHARGES]
    res = close_the_loop(recs, rig=rigs, per_record=("p0", "v0"), prior_width=0.1,
                         max_effects=0, n_starts=1, discover=False, loro=False)
    rep = res.report
    a = rep["parameters"]["a_rod"]
    assert a["identifiable"], a
    lo, hi = a["interval"]
    assert lo <= A_TRUE <= hi, a
    assert a["value"] == pytest.approx(A_TRUE, rel=0.10), a
    assert {f"p0@{i}" for i in range(3)} <= set(res.fit.theta)
    assert [r["parameters"]["p0"]["prior"][0] for r in rep["records"]] == pytest.approx(
        [charge_abs(p) for p in CHARGES])
    single = close_the_loop(recs[1], rig=rigs[1], max_effects=0, n_starts=1, discover=False)
    s = single.report["parameters"]["a_rod"]
    flagged = not s["identifiable"] or s["stderr"] is None
    assert flagged or s["stderr"] >= 3.0 * a["stderr"], (s, a)


# ----------------------------------------------------------------------------- 2 delay
def test_campaign_shares_one_sensor_delay():
    """Two records of one damper with the same 8 ms delay, one sinusoid at 1.1 Hz and one
    at 3.3 Hz: the campaign adds sensor_delay once, as one shared parameter ``delay``
    (no per-record copy), within 1 ms of the truth."""
    d = Damper(p0=charge_abs(100), v0=3.5e-5)
    truths = [_record(d, seed=20, delay=8e-3, lines=(1.1,), v_line=0.15, source="slow"),
              _record(d, seed=21, delay=8e-3, lines=(3.3,), v_line=0.15, source="fast")]
    res = close_the_loop([t.record for t in truths], rig=[_rig(), _rig()],
                         per_record=("p0",), candidates=("sensor_delay", "fluid_inertia"),
                         n_starts=1, max_effects=1, discover=False, loro=False)
    rep = res.report
    assert "sensor_delay" in rep["effects_added"], _steps_table(rep)
    assert "delay" in rep["parameters"]
    assert not [k for k in res.fit.theta if k.startswith("delay@")]
    assert all("delay" not in r["parameters"] for r in rep["records"])
    assert rep["parameters"]["delay"]["value"] == pytest.approx(8e-3, abs=1e-3)


# ----------------------------------------------------------------------------- 3 two effects
TWO = ("sensor_delay", "seal_friction")


@pytest.fixture(scope="module")
def two_effects():
    """Truth: gas damper + 30 N Coulomb friction, force channel 7 ms late."""
    truth = _record(Damper(p0=charge_abs(100), v0=3.5e-5, f_c=30.0), seed=31, delay=7e-3)
    res = close_the_loop(truth.record, rig=_rig(), candidates=TWO, n_starts=1)
    return res, truth


def test_loop_names_two_effects_and_nothing_else(two_effects):
    """The full loop (max_effects 4, backward elimination, discovery) names exactly
    sensor_delay and seal_friction (any order), and reaches 1.5x the noise floor on the
    hold-out segments (noise floor: the NRMSE of the added force noise itself)."""
    res, truth = two_effects
    rep = res.report
    assert sorted(rep["effects_added"]) == sorted(TWO), _steps_table(rep)
    floor = noise_floor([truth])
    assert rep["nrmse_holdout_after"] <= 1.5 * floor, (rep["nrmse_holdout_after"], floor)


# ----------------------------------------------------------------------------- 4 confounded
@pytest.mark.xfail(strict=True, reason=(
    "effects.half_grid: the mid-step velocity 1.5 (x1 - x0)/h - (v0 + v1)/4 differentiates "
    "the raw stroke, so 20 um displacement noise becomes ~0.01 m/s velocity noise at 250 Hz "
    "inside series_compliance (5.6 N RMS model error at the true parameters vs 0.9 N with "
    "noise-free x); the lag then fits better and no confound is reported (noise-free x: "
    "series_compliance is added); see H3_report.md"))
def test_confounded_lag_and_mount_spring_on_one_sinusoid():
    """One sinusoid (2 Hz), truth with a series mount spring k_m = 5e5 N/m: on one
    frequency a lag and a series spring both add c tau w^2 x (effects.CONFOUNDED). The loop
    must not claim more than the data show: either it adds series_compliance, or it names
    the pair {sensor_delay, series_compliance} in report["confounded"] (or a correlated
    delay / k_mount pair in confounded_parameters). It must add one of the two (the phase
    shift is far above the noise)."""
    d = Damper(p0=charge_abs(100), v0=3.5e-5, k_mount=5e5)
    truth = _record(d, seed=40, lines=(2.0,), v_line=0.15)
    res = close_the_loop(truth.record, rig=_rig(),
                         candidates=("sensor_delay", "series_compliance"), n_starts=1,
                         max_effects=1, discover=False)
    rep = res.report
    added = set(rep["effects_added"])
    assert added & {"sensor_delay", "series_compliance"}, _steps_table(rep)
    pair = {"sensor_delay", "series_compliance"}
    named = any(set(c["effects"]) == pair for c in rep["confounded"])
    corr = any({"delay", "k_mount"} == set(c["parameters"])
               for c in rep["confounded_parameters"])
    assert "series_compliance" in added or named or corr, _steps_table(rep)
    for c in rep["confounded"]:
        assert c["why"] == fx.CONFOUNDED.get(frozenset(c["effects"]), c["why"])


# ----------------------------------------------------------------------------- 5 novel
K_XV = 2.0e4  # position-dependent damping k x |v| [N s/m^2]


def test_out_of_library_effect_is_not_named_as_a_library_effect():
    """Truth with F += k x |v| (k = 2e4 N s/m^2, in no library). Asserted: no library
    effect name (EFFECTS) in effects_added -- in particular not end_stop or seal_friction,
    the shapes a stroke- or sign-dependent force could be mistaken for; and any entry of
    effects_added is a ``discovered:`` term whose features include an x |v| feature
    (x_absv or x_v_absv) and whose expression has x and the smooth |v| = v tanh(v/v_w);
    when nothing is added, the remaining-structure summary does not call the residual
    structureless."""
    truth = _record(Damper(p0=charge_abs(100), v0=3.5e-5, k_xv=K_XV), seed=50)
    res = close_the_loop(truth.record, rig=_rig(),
                         candidates=("end_stop", "seal_friction"), n_starts=1)
    rep = res.report
    wrong = [e for e in rep["effects_added"] if e in fx.EFFECTS]
    assert not wrong, _steps_table(rep)
    if not rep["effects_added"]:  # explained by nothing: the report must not call it noise
        assert not rep["remaining_structure"].startswith("no structure found"), rep[
            "remaining_structure"]
    for e in rep["effects_added"]:
        assert e.startswith("discovered:"), e
        feats = rep["discovery"]["features"]
        assert {"x_absv", "x_v_absv"} & set(feats), feats
        assert "x" in e and "tanh(v/" in e, e


# ----------------------------------------------------------------------------- 6 nothing
@pytest.mark.slow
def test_base_truth_adds_nothing_from_the_full_pool():
    """Truth = the base model's law (gas spring + digressive valve) with coloured force
    noise: over every candidate effect of GasDamperRig (no temperature channel), the
    loop adds nothing and discovers nothing (a false-positive guard)."""
    truth = _record(Damper(p0=charge_abs(100), v0=3.5e-5), seed=60)
    res = close_the_loop(truth.record, rig=_rig(), n_starts=1)
    rep = res.report
    tried = {c["name"] for c in rep["steps"][0]["candidates"]}
    assert tried == set(fx.available_effects(GasDamperRig, res.data)) - {
        n for n, e in fx.EFFECTS.items() if e.needs_temperature}, tried
    assert rep["effects_added"] == [], _steps_table(rep)
    assert rep["nrmse_holdout_after"] <= 1.5 * noise_floor([truth])


# ----------------------------------------------------------------------------- 7 every rig
def _finite_report(rep):
    text = json.dumps(rep, allow_nan=False)
    assert "NaN" not in text and "Infinity" not in text
    return text


def _check_end_to_end(res, n_candidates):
    rep = res.report
    _finite_report(rep)
    assert len(rep["steps"][0]["candidates"]) >= min(n_candidates, 2)
    for arr in (res.residual_before, res.residual_after):
        assert np.all(np.isfinite(arr))
    for key in ("nrmse_train_after", "nrmse_holdout_after"):
        assert math.isfinite(rep[key]) and rep[key] > 0
    assert rep["nrmse_train_after"] <= rep["nrmse_train_before"] * (1 + 1e-9)
    assert isinstance(rep["outcome"], str) and rep["outcome"]


def test_end_to_end_gas_damper(two_effects):
    _check_end_to_end(two_effects[0], 2)


def test_end_to_end_han_unit():
    """HanUnitRig (seed-001 unit) on a gas spring + c v + c2 v|v| truth of its geometry."""
    rig = HanUnitRig()
    u = rig.unit
    truth_fn = PolyDamper(p0=0.95 * u.p0, v0=1.05 * u.v0, area=u.area, n=u.n, c=4000.0,
                          c2=3.0e4)
    ex = multisine(LINES, v_amp=V_LINE, offset=0.05, seed=70)
    truth = truth_record(truth_fn, DURATION, ex.x, ex.v, FS_FINE, FS, NOISE_X, 20.0,
                         a_fn=ex.a, seed=71)
    res = close_the_loop(truth.record, rig=rig, candidates=("sensor_delay", "seal_friction"),
                         n_starts=1, max_effects=1)
    _check_end_to_end(res, 2)


@pytest.mark.slow
def test_end_to_end_quarter_car():
    """QuarterCarRig on a 2-DOF quarter car integrated by solve_ivp (road multisine from
    rest, body acceleration + AR(1) noise)."""
    ex = multisine((0.8, 1.5, 3.0, 6.0), x_amp=0.004, seed=80, fade=0.5)
    truth = truth_record(QuarterCarTruth(k_s=22e3, c_s=1500.0, k_t=150e3), 4.0, ex.x,
                         ex.v, FS_FINE, FS, 1e-5, 0.02, a_fn=ex.a, seed=81, run_in=0.0,
                         meta={"output": "body_acc"})
    res = close_the_loop(truth.record, rig=QuarterCarRig(),
                         candidates=("sensor_delay", "seal_friction"), n_starts=1,
                         max_effects=1)
    _check_end_to_end(res, 2)
    assert res.fit.theta["k_s"] == pytest.approx(22e3, rel=0.1)


@pytest.mark.slow
def test_end_to_end_drop_rig():
    """The half-car drop rig through trackjax.identify.drop.close_drop_loop (synthetic
    drop of tests/test_drop.py) with two candidates."""
    from tests.test_drop import synthetic
    from trackjax.identify.drop import close_drop_loop

    data, _ = synthetic(seed=3, duration=1.5)
    res = close_drop_loop(data, candidates=("seal_friction", "end_stop"), fresh_start=False,
                          n_starts=1, max_effects=1)
    rep = res.report
    _finite_report(rep)
    assert len(rep["steps"][0]["candidates"]) == 2
    assert np.all(np.isfinite(res.residual_after))
    assert set(rep["nrmse_after"]) >= {"train", "validation", "holdout"}


# ----------------------------------------------------------------------------- 8 nesting
def test_nested_steps_never_raise_the_train_error(two_effects):
    """Each candidate starts from its parent's optimum with the effect neutral: its train
    residual is never above the parent's (likelihood-ratio statistic >= 0, no "not nested"
    note), the train NRMSE of the accepted (forward) steps never rises, and backward
    elimination tried every added effect."""
    rep = two_effects[0].report
    forward = [s for s in rep["steps"] if not s["note"].startswith("removed")]
    tr = [s["nrmse_train"] for s in forward]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(tr, tr[1:], strict=False)), tr
    for s in rep["steps"]:
        for c in s["candidates"] or []:
            assert "not nested" not in c["reason"], c
            # D = n_eff ln(RSS_p/RSS_c): the nesting holds for the MAP cost (data + prior),
            # so the data RSS may rise by rounding only (|ln ratio| <= 1e-6)
            assert c["lr_statistic"] >= -1e-6 * rep["split"]["n_train"], c
    lib = [e for e in rep["effects_added"] if e in fx.EFFECTS]
    assert len(rep["steps"]) >= 2 and rep["effects_added"], _steps_table(rep)
    assert {b["effect"] for b in rep["backward"]} >= set(lib)


# ----------------------------------------------------------------------------- 9 CLI
def test_cli_campaign_of_two_native_records(tmp_path):
    """trackjax calibrate on two native CSVs (StrutRecord.to_csv, charges in meta) with
    --per-record p0: the report has two records with leave-one-record-out NRMSE numbers,
    and --export writes a TOML that load_calibration reads back with the report's
    parameters (shared ones and record 0's own)."""
    from trackjax.cli import main
    from trackjax.identify.export import load_calibration

    paths = []
    for i, psi in enumerate((80.0, 120.0)):
        rec = _record(Damper(p0=charge_abs(psi), v0=3.5e-5), seed=90 + i, psi=psi).record
        paths.append(str(rec.to_csv(tmp_path / f"rec{i}.csv")))
    report, export = tmp_path / "r.json", tmp_path / "cal.toml"
    rc = main(["calibrate", *paths, "--preset", "gas_damper", "--per-record", "p0",
               "--report", str(report),
               "--export", str(export), "--starts", "1", "--max-effects", "0", "--quiet"])
    assert rc == 0
    rep = json.loads(report.read_text())
    assert len(rep["records"]) == 2
    for r in rep["records"]:
        assert isinstance(r["nrmse_loro"], float) and 0 < r["nrmse_loro"] < 1, r
        assert r["parameters"]["p0"]["prior"][0] == pytest.approx(r["meta"]
                                                                  ["gas_charge_abs_Pa"])
    cal = load_calibration(export)
    want = {k: v["value"] for k, v in rep["parameters"].items()}
    want |= {k: v["value"] for k, v in rep["records"][0]["parameters"].items()}
    assert set(cal.theta) == set(want)
    for k, v in want.items():
        assert cal.theta[k] == pytest.approx(v, rel=1e-12, abs=0.0), k


def test_split_is_what_the_noise_floor_uses():
    """The helper's noise floor uses the loop's own split (split_three, interleaved)."""
    truth = _record(Damper(), seed=99)
    ho = split_three(truth.record.n, 10, "interleaved")[2]
    assert noise_floor([truth]) == pytest.approx(truth.noise_floor(ho), rel=1e-12)
