"""Write notebooks/tracked_vehicle.ipynb (source of truth for its cells).

    python scripts/make_tracked_notebook.py

The notebook reads TRACKJAX_NB_SMALL=1 to run on a reduced size (the committed copy, executed
by scripts/execute_notebooks.py);
every simulation goes through one compiled program (trackjax.papers.seed001.evaluate).
"""


from notebook_io import numbers_cell, size_note, write_all

CELLS = [
    "md:# Tracked vehicle with hydropneumatic suspension (seed 001)\n\n"
    "The in-plane model of `trackjax.vehicles.inplane` (hull bounce + pitch, 6 road-wheel "
    "stations with the seed-001 HPS unit on its trailing arm, track tension, jumping span at "
    "the sprocket) on ISO 8608 class E roads at 47 km/h: one run plotted, a sweep of the "
    "damping-tube diameter over road seeds, and the seed-001 Table 1 safety criteria. "
    "`docs/seed001.md` has the full study (`trackjax reproduce seed001`).\n\n"
    + size_note("seed001.small_config(): 2 road seeds x 1.5 s, diameters 4, 6, 12 mm",
                "16 road seeds, 8 diameters"),
    "%matplotlib inline\n"
    "import os\nimport numpy as np\nimport jax\njax.config.update('jax_enable_x64', True)\n"
    "import matplotlib.pyplot as plt\n"
    "from trackjax.papers import seed001\n"
    "SMALL = os.environ.get('TRACKJAX_NB_SMALL') == '1'\n"
    "cfg = seed001.small_config() if SMALL else seed001.Config(n_seeds=16, batch=32)\n"
    "DIAMETERS = (4.0, 6.0, 12.0) if SMALL else (4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 15.0)\n"
    "SPEED = 47.0\n"
    "points = [seed001.nominal_point('iso:E', SPEED, d_mm=d) for d in DIAMETERS]\n"
    "results = seed001.evaluate(points, cfg, keep_series=True)\n"
    "print(f'{len(points)} designs x {cfg.n_seeds} road seeds, {cfg.duration:g} s each')",
    "md:## One run: the nominal design (d = 6 mm, p0 = 6.8 MPa, p_T = 6.2 MPa), first seed",
    "nominal = results[DIAMETERS.index(6.0)]\ns = nominal['series']\n"
    "fig, ax = plt.subplots(5, 1, figsize=(9, 10), sharex=True)\n"
    "ax[0].plot(s['t'], 1e3 * s['road']); ax[0].set_ylabel('road under\\nwheel 1 [mm]')\n"
    "ax[1].plot(s['t'], 1e3 * s['gap'][:, 0], label='wheel 1'); "
    "ax[1].plot(s['t'], 1e3 * s['gap'][:, -1], label='wheel 6')\n"
    "ax[1].axhline(58 / 3, color='k', ls='--', lw=0.8)\n"
    "ax[1].set_ylabel('track-wheel\\ngap [mm]'); ax[1].legend(fontsize=7)\n"
    "ax[2].plot(s['t'], s['wheel_force_dyn'][:, 0] / 1e3)\n"
    "ax[2].set_ylabel('dyn. wheel\\nforce [kN]')\n"
    "ax[3].plot(s['t'], 1e3 * s['stroke_dyn'][:, 0]); ax[3].set_ylabel('stroke - static\\n[mm]')\n"
    "ax[4].plot(s['t'], s['tension_dyn'] / 1e3); ax[4].set_ylabel('tension - T0\\n[kN]')\n"
    "ax[4].set_xlabel('t [s]'); plt.show()",
    "md:## Diameter sweep (mean and 95 % CI over road seeds; worst of the 6 wheels)",
    "summ = [seed001.summary(r) for r in results]\n"
    "fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))\n"
    "for ax, (key, scale, unit, limit) in zip(axes, [('D_rms', 1e3, 'mm', 58 / 3), "
    "('F_ratio', 1, '-', 1.0), ('S_rms', 1e3, 'mm', 200 / 3)]):\n"
    "    m = np.array([x[key]['mean'] for x in summ]) * scale\n"
    "    ci = [x[key]['ci95'] for x in summ]\n"
    "    lo = np.array([c[0] if c else np.nan for c in ci]) * scale\n"
    "    hi = np.array([c[1] if c else np.nan for c in ci]) * scale\n"
    "    ax.plot(DIAMETERS, m, 'o-'); ax.fill_between(DIAMETERS, lo, hi, alpha=0.3)\n"
    "    ax.axhline(limit, color='k', ls='--', lw=0.8); ax.set_xlabel('tube diameter [mm]'); "
    "ax.set_ylabel(f'{key} [{unit}]')\n"
    "plt.tight_layout(); plt.show()",
    "md:## Safety criteria (seed 001 Table 1): value / (1/3 limit), < 1 passes\n\n"
    "Gap against 58/3 mm (grouser), wheel force against 1/3 of the static wheel load, "
    "stroke against 200/3 mm, track jumping against 1/3 of our 50 mm sprocket engagement "
    "length (seed 001 gives no value).",
    "limits = {'D_rms': 0.058 / 3, 'F_ratio': 1.0, 'S_rms': 0.2 / 3, "
    "'W_rms': seed001.ENGAGE_LENGTH_M / 3}\n"
    "print(f\"{'d [mm]':>7}\" + ''.join(f'{k:>10}' for k in limits))\n"
    "for d, x in zip(DIAMETERS, summ):\n"
    "    r = [x[k]['mean'] / lim for k, lim in limits.items()]\n"
    "    print(f'{d:7g}' + ''.join(f\"{v:9.2f}{'*' if v >= 1 else ' '}\" for v in r))\n"
    "print('* = criterion not met')",
    "md:## Numbers checked by tests/test_notebooks.py against the public API\n\n"
    "The static wheel loads of the nominal design (its static equilibrium).",
    numbers_cell("{'small': SMALL, 'static_load_N': np.asarray(nominal['static_load'])"
                 ".tolist()}"),
]

NOTEBOOKS = {"tracked_vehicle.ipynb": CELLS}
FIGURES = {"tracked_vehicle.ipynb": 2}


def main():
    write_all(NOTEBOOKS)


if __name__ == "__main__":
    main()
