"""Write notebooks/quarter_car.ipynb and notebooks/closing_the_loop.ipynb (source of truth
for their cells).

    python scripts/make_notebooks.py          # cells only, no outputs
    python scripts/execute_notebooks.py       # regenerate + execute (the committed copies)

Notebooks read TRACKJAX_NB_SMALL=1 to run on a reduced size; the committed copies are
executed at that size (scripts/execute_notebooks.py).
"""

from notebook_io import numbers_cell, size_note, write_all

QUARTER_CAR = [
    "md:# Quarter car with HPS struts (seed 003)\n\nSimulate one road, sweep the orifice "
    "area A13, and plot DLC against the ISO 8608 road class for Models 1 and 2.\n\n"
    + size_note("4 road seeds x 8 s", "32 road seeds x 60 s"),
    "%matplotlib inline\n"
    "import os, dataclasses\nimport jax, jax.numpy as jnp, numpy as np\n"
    "jax.config.update('jax_enable_x64', True)\n"
    "import matplotlib.pyplot as plt\nimport trackjax as tj\n"
    "SMALL = os.environ.get('TRACKJAX_NB_SMALL') == '1'\n"
    "SEEDS, DURATION = (4, 8.0) if SMALL else (32, 60.0)\n"
    "print(f'size: {SEEDS} road seeds x {DURATION:g} s')",
    "md:## One run on a class C road at 40 km/h",
    "p = tj.quarter_car_preset('seed003_truck', strut='model1')\n"
    "dt, v = 1e-3, 40 / 3.6\n"
    "# the road: nodes every tj.ROAD_DX = 0.05 m seen through the tyre's contact patch\n"
    "road = tj.quarter_car_road(jax.random.PRNGKey(0), 'C', v, DURATION, dt,\n"
    "                           contact_length=p.tire_contact_length)\n"
    "sol = tj.simulate(tj.QuarterCar(), p, road, dt, save_every=5)\n"
    "fig, ax = plt.subplots(2, 1, sharex=True)\n"
    "ax[0].plot(sol.ts, 1e3 * sol.out['z_b'], label='body'); "
    "ax[0].plot(sol.ts, 1e3 * sol.out['road'], label='road')\n"
    "ax[0].set_ylabel('mm'); ax[0].legend()\n"
    "ax[1].plot(sol.ts, sol.out['tire_force'] / 1e3); ax[1].set_ylabel('tyre force [kN]')\n"
    "ax[1].set_xlabel('t [s]'); plt.show()\n"
    "run = {'body_rms_mm': float(1e3 * jnp.sqrt(jnp.mean(sol.out['z_b'] ** 2))),\n"
    "       'tire_force_max_kN': float(jnp.max(sol.out['tire_force']) / 1e3)}\n"
    "run",
    "md:## Sweep the orifice area A13 (Model 2) – and its gradient",
    "areas = np.array([2.5e-5, 5e-5, 1e-4, 3e-4, 7.5e-4])\n"
    "base = tj.quarter_car_preset(strut='model2')\n"
    "def mean_dlc(a13):\n"
    "    pp = dataclasses.replace(base, strut=dataclasses.replace(base.strut, a13=a13))\n"
    "    return float(np.mean(tj.quarter_car_monte_carlo(pp, 'C', v, SEEDS, "
    "duration=DURATION)['dlc']))\n"
    "dlcs = [mean_dlc(a) for a in areas]\n"
    "plt.semilogx(areas, dlcs, 'o-'); plt.xlabel('A13 [m^2]'); plt.ylabel('mean DLC'); "
    "plt.show()\n"
    "print(dict(zip(areas.tolist(), np.round(dlcs, 4).tolist())))",
    "md:The printed Table 1 areas give almost no strut damping (see docs/seed003.md); "
    "only orifices about 10-30x smaller damp the body.",
    "md:## DLC vs ISO road class, Models 1 and 2 on the same roads (mean, 95 % CI)",
    "classes = ['A', 'B', 'C', 'D', 'E']\n"
    "res = {m: [tj.summarize(tj.quarter_car_monte_carlo(tj.quarter_car_preset(strut=m), c, v, "
    "SEEDS, duration=DURATION)['dlc']) for c in classes] for m in ('model1', 'model2')}\n"
    "for m, s in res.items():\n"
    "    mean = np.array([x['mean'] for x in s])\n"
    "    err = np.array([[x['mean'] - x['ci95'][0], x['ci95'][1] - x['mean']] for x in s]).T\n"
    "    plt.errorbar(classes, mean, yerr=err, fmt='o-', capsize=3, label=m)\n"
    "plt.yscale('log'); plt.ylabel('DLC'); plt.legend(); plt.show()\n"
    "{m: [round(x['mean'], 4) for x in s] for m, s in res.items()}",
    "md:## Numbers checked by tests/test_notebooks.py against the public API",
    numbers_cell("{'seeds': SEEDS, 'duration': DURATION, **run, "
                 "'dlc_C_model1': res['model1'][2]['mean'], "
                 "'dlc_C_model1_ci95': list(res['model1'][2]['ci95'])}"),
]

CLOSING_THE_LOOP = [
    "md:# Closing the loop on a real damper-dyno file\n\nLoad a measured file from "
    "`../shared/data/damper_dyno/`, fit the gas-charged damper model, diagnose the "
    "residual, add effects while they pay for their parameters on hold-out data.\n\n"
    + size_note("1 start, at most 1 effect out of 3 candidates",
                "3 starts, up to 3 effects out of all candidates"),
    "%matplotlib inline\n"
    "import os, json\nfrom pathlib import Path\nimport jax\n"
    "jax.config.update('jax_enable_x64', True)\n"
    "from IPython.display import display\n"
    "from trackjax.identify.data import load_damper_dyno\n"
    "from trackjax.identify.loop import close_the_loop\n"
    "SMALL = os.environ.get('TRACKJAX_NB_SMALL') == '1'\n"
    "DATA = Path(os.environ.get('TRACKJAX_SHARED_DATA', '../../shared/data')) / 'damper_dyno'\n"
    "FILE = 't1_1_1_18_18_s5_n10_150psi.csv' if (DATA / 't1_1_1_18_18_s5_n10_150psi.csv')"
    ".exists() else 't1_3_3_24_24_s5_n10_100psi.csv'\n"
    "rec = load_damper_dyno(DATA / FILE)\nrec.n, rec.dt, rec.meta",
    "from trackjax.identify.rig import GasDamperRig, default_window\n"
    "rig = GasDamperRig(fit_offset=False, valve='digressive', p0=rec.meta['gas_charge_abs_Pa'])\n"
    "WINDOW = default_window(1 / rec.dt, 3, 10.0)\n"
    "result = close_the_loop(rec, rig=rig, n_starts=1 if SMALL else 3, "
    "max_effects=1 if SMALL else 3,\n"
    "                        smooth_window=WINDOW,\n"
    "                        candidates=['seal_friction', 'sensor_delay', 'fluid_inertia'] "
    "if SMALL else None)\n"
    "print(json.dumps({k: result.report[k] for k in ('effects_added', 'nrmse_train_before', "
    "'nrmse_train_after', 'nrmse_holdout_before', 'nrmse_holdout_after')}, indent=1))",
    "for s in result.report['steps']:\n"
    "    print(s['effects'], round(s['nrmse_holdout'], 4), s.get('diagnosis_summary', ''))",
    "md:## Figures: loops and residuals before / after",
    "from trackjax.plots import calibration_plots\n"
    "for fig in calibration_plots(result).values():\n"
    "    display(fig)",
    "md:## Numbers checked by tests/test_notebooks.py against the public API\n\n"
    "The fitted parameters of the final model and its hold-out NRMSE: the test rebuilds the "
    "rig with these effects and recomputes the NRMSE from the parameters.",
    numbers_cell("{'file': FILE, 'window': WINDOW, 'effects_added': "
                 "result.report['effects_added'], 'theta': {k: float(v) for k, v in "
                 "result.fit.theta.items()}, 'nrmse_holdout_after': "
                 "result.report['nrmse_holdout_after']}"),
]

NOTEBOOKS = {"quarter_car.ipynb": QUARTER_CAR, "closing_the_loop.ipynb": CLOSING_THE_LOOP}
FIGURES = {"quarter_car.ipynb": 3, "closing_the_loop.ipynb": 2}


def main():
    write_all(NOTEBOOKS)


if __name__ == "__main__":
    main()
