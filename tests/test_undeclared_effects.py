"""Undeclared effects: data made by the simulator with exactly one effect on (or none),
plus noise, handed as a bare native CSV file to ``trackjax calibrate``. The loop must name
the effect, bring the hold-out NRMSE within 1.5x the noise floor, and add nothing when
there is no effect.

Excitation: 12 s multisine (seed 1, train segments), 4 s multisine (seed 2, validation),
4 s logarithmic sweep (hold-out), so the hold-out excitation differs from the fitting one
(``--split tail``). Noise: Gaussian, 1 % of the clean force's standard deviation (a
load-cell noise of ~80 N on a ~30 kN unit). Noise floor on the hold-out =
noise_std / std(measured[hold-out]).
"""

import json

import jax
import numpy as np
import pytest

from trackjax.cli import main
from trackjax.identify.data import StrutRecord
from trackjax.identify.loop import split_three
from trackjax.identify.rig import (
    HanUnitRig,
    QuarterCarRig,
    default_excitation,
    simulate_rig_record,
)

FS = 200.0

TRUTH = {
    "none": {},
    "seal_friction": {"f_coulomb": 300.0, "df_stribeck": 150.0, "v_stribeck": 0.01},
    "fluid_inertia": {"l_inertia": 3.0},
    "sensor_delay": {"delay": 0.004},
    "gas_heat_transfer": {"tau_gas": 1.0},
}
# the candidates: every effect of TRUTH plus a stateful distractor (the full pool of 12 is
# tests/test_campaign.py's no-effect test; here each case would take minutes)
POOL = ",".join([k for k in TRUTH if k != "none"] + ["oil_compressibility"])


def _excitation(offset, amplitude, f_hi=12.0):
    parts = [default_excitation("multisine", seed=1, duration=12.0, fs=FS, amplitude=amplitude,
                                offset=offset, f_lo=0.3, f_hi=f_hi),
             default_excitation("multisine", seed=2, duration=4.0, fs=FS, amplitude=amplitude,
                                offset=offset, f_lo=0.3, f_hi=f_hi),
             default_excitation("sweep", seed=3, duration=4.0, fs=FS, amplitude=amplitude,
                                offset=offset, f_lo=0.3, f_hi=f_hi)]
    x = np.concatenate([parts[0][1]] + [p[1][1:] for p in parts[1:]])
    return np.arange(x.size) / FS, x


def _write(rig, truth, t, x, path, rel_noise=0.01):
    clean = simulate_rig_record(rig, truth, t, x)
    noise = rel_noise * float(np.std(clean.force_N))
    rec = simulate_rig_record(rig, truth, t, x, noise_std=noise, key=jax.random.PRNGKey(7))
    # only the data: no model, effect or parameters in the file
    StrutRecord(rec.time_s, rec.displacement_m, rec.force_N, source="bench rig").to_csv(path)
    ho = split_three(rec.force_N.size, 10, "tail")[2]
    return noise / float(np.std(rec.force_N[ho]))


def _calibrate(path, tmp_path, *extra):
    report = tmp_path / "report.json"
    rc = main(["calibrate", str(path), "--model", "strut", "--preset", "han2017_unit",
               "--report", str(report), "--split", "tail", "--starts", "1",
               "--candidates", POOL, *extra])
    assert rc == 0
    return json.loads(report.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("effect", list(TRUTH))
def test_calibrate_names_the_undeclared_effect(effect, tmp_path):
    rig = HanUnitRig(effects=() if effect == "none" else (effect,))
    t, x = _excitation(offset=0.06, amplitude=0.03)
    path = tmp_path / f"{effect}.csv"
    floor = _write(rig, TRUTH[effect], t, x, path)
    # the full loop for "none" and for one effect (it must stop by itself); one step else
    extra = [] if effect in ("none", "seal_friction") else ["--max-effects", "1"]
    rep = _calibrate(path, tmp_path, *extra)
    expected = [] if effect == "none" else [effect]
    assert rep["effects_added"] == expected, rep["outcome"]
    assert rep["nrmse_holdout_after"] <= 1.5 * floor, (rep["nrmse_holdout_after"], floor)
    if effect != "none":
        assert rep["nrmse_holdout_before"] > 2.0 * floor  # the effect was really visible
    assert json.dumps(rep, allow_nan=False)


@pytest.mark.slow
def test_quarter_car_rig_undeclared_bump_stop(tmp_path):
    """Quarter-car rig: measured road (displacement column) -> body acceleration (force
    column); the strut hits an undeclared bump stop 12 mm into compression."""
    rig = QuarterCarRig(effects=("end_stop",))
    t, q = _excitation(offset=0.0, amplitude=0.02, f_hi=15.0)
    path = tmp_path / "qc.csv"
    floor = _write(rig, {"x_stop": 0.012, "k_stop": 2e5}, t, q, path)
    report = tmp_path / "report.json"
    rc = main(["calibrate", str(path), "--model", "quarter-car", "--report", str(report),
               "--split", "tail", "--starts", "1", "--max-effects", "1"])
    assert rc == 0
    rep = json.loads(report.read_text())
    assert rep["effects_added"] == ["end_stop"], rep["outcome"]
    assert rep["nrmse_holdout_after"] <= 1.5 * floor
    assert rep["nrmse_holdout_before"] > 2.0 * floor
