"""Write notebooks/design_optimisation.ipynb (source of truth for its cells).

    python scripts/make_design_notebook.py

The notebook reads TRACKJAX_NB_SMALL=1 to run on a reduced size
(optimize.study.reduce_study 'tiny'); otherwise it runs the README's default study. The
committed copy is executed at the reduced size by scripts/execute_notebooks.py.
"""


from notebook_io import numbers_cell, size_note, write_all

CELLS = [
    "md:# Design optimisation end to end (optimize/)\n\n"
    "The seed-003 quarter car with the Model 2 strut: orifice areas A12, A13 and gas pressure "
    "p0 for minimum mean DLC on ISO 8608 classes C, D and E at 40 km/h, under the stroke "
    "constraint stroke_rms <= (V0/A3)/3 (smooth exterior penalty). L-BFGS with gradients "
    "through the simulation, against the papers' grid sweep and Nelder-Mead on the same "
    "objective and road seeds (common random numbers). `python -m optimize` runs the same "
    "study from the command line; `docs/optimize.md` has every study's results.\n\n"
    + size_note("optimize.study.reduce_study(study, 'tiny')", "the README's default study"),
    "%matplotlib inline\n"
    "import os, tempfile\nfrom pathlib import Path\nimport numpy as np\nimport jax\n"
    "jax.config.update('jax_enable_x64', True)\n"
    "from IPython.display import Image, display\n"
    "from optimize.study import load_study, reduce_study, run_study\n"
    "from optimize import report\n"
    "SMALL = os.environ.get('TRACKJAX_NB_SMALL') == '1'\n"
    "study = load_study('default')\n"
    "if SMALL:\n    study = reduce_study(study, 'tiny')\n"
    "print({k: study[k] for k in ('name', 'sim', 'optimiser', 'baselines')})",
    "md:## Run: gradient optimiser, grid sweep, Nelder-Mead, finite-difference check",
    "out = tempfile.mkdtemp()\n"
    "res = run_study(study, out, resume=False, progress=lambda m: print(m[:160]))",
    "md:## Optimum against the baseline design",
    "for key in ('baseline', 'optimum'):\n"
    "    print(key, {v['name']: f\"{x * v['scale']:.4g} {v['unit']}\" "
    "for v, x in zip(res['variables'], res[key]['x'])}, f\"J = {res[key]['J']:.5g}\")\n"
    "for cond in res['baseline']['metrics']:\n"
    "    b, o = res['baseline']['metrics'][cond], res['optimum']['metrics'][cond]\n"
    "    print(cond, f\"DLC {b['dlc']:.4f} -> {o['dlc']:.4f}, stroke/limit "
    "{b['stroke_ratio']:.3f} -> {o['stroke_ratio']:.3f}\")\n"
    "c = res['comparison']\n"
    "print('simulations to within 1 % of the best J:', {k: c[k] for k in "
    "('gradient_all_starts', 'grid', 'nelder_mead')})\n"
    "print('gradient vs central differences, max rel. error:', "
    "res['fd_check']['optimum']['max_rel_err'])",
    "md:## Figures: history, convergence against the baselines, final vs baseline, slices",
    "for p in report.figures(res, Path(out)):\n"
    "    display(Image(filename=str(p)))",
    "md:## Numbers checked by tests/test_notebooks.py against the public API",
    numbers_cell("{'study': study['name'], 'J_baseline': res['baseline']['J'], "
                 "'x_baseline': res['baseline']['x']}"),
]

NOTEBOOKS = {"design_optimisation.ipynb": CELLS}
FIGURES = {"design_optimisation.ipynb": 4}


def main():
    write_all(NOTEBOOKS)


if __name__ == "__main__":
    main()
