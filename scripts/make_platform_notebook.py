"""Write notebooks/platform_2s1.ipynb (source of truth for its cells).

    python scripts/make_platform_notebook.py

The notebook reads TRACKJAX_NB_SMALL=1 to run on a reduced size (the committed copy, executed
by scripts/execute_notebooks.py)
(seed002.small_config: 0.5 s before and after the obstacle, dt = 2 ms).
"""


from notebook_io import numbers_cell, size_note, write_all

CELLS = [
    "md:# 2S1 tracked platform: torsion bars vs spiral-spring packs (seed 002)\n\n"
    "`trackjax.vehicles.platform` (hull bounce + pitch + roll on two tracks of 7 road wheels) "
    "with the elements of `trackjax.vehicles.suspension`: linear torsion bars, logarithmic "
    "spiral-spring packs with Dahl friction hysteresis, lever dampers on axles 1 and 7. "
    "Three configurations cross a 142 x 71 mm triangular obstacle under the right track at "
    "3.8 km/h. `docs/seed002.md` has the full study (`trackjax reproduce seed002`).\n\n"
    + size_note("seed002.small_config(): 0.5 s before and after the obstacle, dt = 2 ms, "
                "no modes", "seed002.Config()"),
    "%matplotlib inline\n"
    "import os\nimport numpy as np\nimport jax\njax.config.update('jax_enable_x64', True)\n"
    "import matplotlib.pyplot as plt\n"
    "from trackjax.papers import seed002\n"
    "from trackjax.vehicles.platform import PLATFORM_CONFIGS, platform_preset\n"
    "SMALL = os.environ.get('TRACKJAX_NB_SMALL') == '1'\n"
    "cfg = seed002.small_config() if SMALL else seed002.Config()\n"
    "res = seed002.run(cfg, progress=print, sensitivity=False, modes=not SMALL)",
    "md:## The three configurations (preset `seed002_2s1`)",
    "for name in PLATFORM_CONFIGS:\n"
    "    p = platform_preset(name)\n"
    "    kinds = ''.join('P' if k == 'pack' else 'b' for k in p.axles.kinds())\n"
    "    r = res['runs'][name]\n"
    "    print(f\"{name:18s} hull {p.sprung_mass:7.0f} kg  springs {kinds}  \"\n"
    "          f\"tension {r['tension_kn']:.1f} kN  static loads [kN] {r['static_wheel_load_kn']}\")",
    "md:## Time histories (counterpart of the paper's Fig. 10)",
    "s = res['series']\n"
    "fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)\n"
    "for name in PLATFORM_CONFIGS:\n"
    "    d = s[name]\n"
    "    ax[0].plot(d['t'], d['acc'], lw=0.8, label=name)\n"
    "    ax[1].plot(d['t'], d['rcap'])\n"
    "    ax[2].plot(d['t'], d['pitch_rate'], lw=0.8)\n"
    "    ax[3].plot(d['t'], d['roll_rate'], lw=0.8)\n"
    "for a, lab in zip(ax, ['acc [m/s^2]', 'RCAP [-]', 'pitch rate [deg/s]', "
    "'roll rate [deg/s]']):\n"
    "    a.set_ylabel(lab)\n"
    "ax[0].legend(fontsize=7); ax[3].set_xlabel('t [s]'); plt.show()",
    "md:## Spring-pack friction loop (second modernised, axle 1)",
    "d = s['second_modernised']\n"
    "plt.plot(1e3 * d['travel'][:, 1, 0], d['hysteresis'][:, 1, 0], label='right')\n"
    "plt.plot(1e3 * d['travel'][:, 0, 0], d['hysteresis'][:, 0, 0], label='left')\n"
    "plt.xlabel('wheel travel [mm]'); plt.ylabel('friction torque [N m]'); plt.legend()\n"
    "plt.show()",
    "md:## Linearised hull modes at rest (full size only)",
    "for name in PLATFORM_CONFIGS:\n"
    "    print(name, [(m['dominant'], round(m['freq_hz'], 2)) for m in res['runs'][name]['modes']])",
    "md:## Claims of the paper against this run\n\n"
    "On the reduced size the record is shorter, so CAP values differ from the full study.",
    "for c in res['claims']:\n    print(f\"[{c['verdict']}] {c['claim']}\\n    {c['ours']}\")",
    "md:## Numbers checked by tests/test_notebooks.py against the public API\n\n"
    "The static track tension of each configuration (the static equilibrium of "
    "`PlatformModel.prepare`).",
    numbers_cell("{'small': SMALL, 'tension_kn': {n: res['runs'][n]['tension_kn'] "
                 "for n in PLATFORM_CONFIGS}}"),
]

NOTEBOOKS = {"platform_2s1.ipynb": CELLS}
FIGURES = {"platform_2s1.ipynb": 2}


def main():
    write_all(NOTEBOOKS)


if __name__ == "__main__":
    main()
