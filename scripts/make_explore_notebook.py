"""Write notebooks/explore.ipynb (source of truth for its cells): live exploration with sliders.

    python scripts/make_explore_notebook.py

Sliders (ipywidgets) over the seed-003 Model 2 strut's charge pressure p0 and orifice
areas A12, A13; each change re-runs one compiled program (``jax.jit`` of
``jax.value_and_grad``, compiled once per objective) of the quarter-car Monte Carlo at 64
road seeds x 10 s (ISO 8608 class C, 40 km/h, the same roads for every design: common
random numbers) and redraws the metrics with their 95 % confidence intervals
(trackjax.summarize) and the first seed's time history; beside each slider the gradient
of the objective (mean DLC or mean ISO 2631-1 Wk RMS body acceleration) with respect to
the log of its parameter, i.e. the direction to move it. The size does not depend on
TRACKJAX_NB_SMALL (64 seeds x 10 s is the issue's target). In the executed, committed copy
the widgets do not run: the notebook calls the update once with the defaults and draws
that static figure; the sliders work in a live kernel.
"""

from notebook_io import numbers_cell, write_all

CELLS = [
    "md:# Explore a design live: sliders, Monte Carlo with confidence intervals, gradients\n\n"
    "The seed-003 quarter car with the Model 2 strut on 64 ISO 8608 class C roads at 40 km/h, "
    "10 s each (the same roads for every design). Move a slider: one compiled program "
    "(`jax.jit(jax.value_and_grad(...))`) re-runs the 64 simulations, returns the objective, "
    "its gradient with respect to every slider's parameter and the per-seed metrics; the "
    "figure shows the metrics' means with their 95 % confidence intervals (baseline design "
    "vs the current one) and the first seed's time history. Beside each slider: dJ/d ln x, "
    "the change of the objective per relative change of the parameter, and the direction "
    "that lowers the objective. It is a local slope: the mean DLC is strongly curved in p0 "
    "(a central difference with a 0.1 % step is already 6 % off the gradient).\n\n"
    "The committed copy was executed by `python scripts/execute_notebooks.py` (the size is "
    "always 64 seeds x 10 s); the widgets need a live kernel, so the executed copy shows the "
    "static figure of the default design that the update function draws.",
    "%matplotlib inline\n"
    "import time\nimport numpy as np\nimport jax, jax.numpy as jnp\n"
    "jax.config.update('jax_enable_x64', True)\n"
    "import matplotlib.pyplot as plt\nimport ipywidgets as widgets\n"
    "from IPython.display import display, clear_output\n"
    "import trackjax as tj\n"
    "from trackjax.metrics.vehicles import QUARTER_CAR_OUTPUTS, quarter_car_metrics\n"
    "SEEDS, DURATION, DT, SETTLE = 64, 10.0, 1e-3, 2.0\n"
    "ROAD_CLASS, SPEED = 'C', 40 / 3.6\n"
    "BASE = tj.quarter_car_preset('seed003_truck', strut='model2')\n"
    "# slider: (parameter path, unit, SI value of one unit, lowest, highest)\n"
    "SLIDERS = {'p0': ('strut.p0', 'MPa', 1e6, 0.5, 4.0),\n"
    "           'a12': ('strut.a12', 'mm^2', 1e-6, 5.0, 2000.0),\n"
    "           'a13': ('strut.a13', 'mm^2', 1e-6, 5.0, 2000.0)}\n"
    "DEFAULTS = {k: float(tj.get_path(BASE, s[0])) / s[2] for k, s in SLIDERS.items()}\n"
    "OBJECTIVES = ('dlc', 'body_acc_wk_rms')\n"
    "SHOWN = {'dlc': '-', 'body_acc_wk_rms': 'm/s^2', 'absorbed_power': 'W', 'stroke_rms': 'm'}\n"
    "DEFAULTS",
    "md:## The compiled Monte Carlo and its gradient\n\n"
    "The roads are drawn once (`jax.random.split(PRNGKey(0), 64)`, the keys of "
    "`tj.quarter_car_monte_carlo(..., seed=0)`) and passed as an argument; the design "
    "variables are the logs of the slider values, so the gradient reads per relative change.",
    "keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)\n"
    "roads = jax.jit(jax.vmap(lambda k: tj.quarter_car_road(\n"
    "    k, ROAD_CLASS, SPEED, DURATION, DT, contact_length=float(BASE.tire_contact_length),\n"
    "    tire_damping=float(BASE.tire_damping))))(keys)\n\n"
    "def design(log_x):\n"
    "    return tj.replace(BASE, {SLIDERS[k][0]: jnp.exp(v) * SLIDERS[k][2] "
    "for k, v in log_x.items()})\n\n"
    "def one_road(params, road):\n"
    "    out = tj.simulate(tj.QuarterCar(), params, road, DT, outputs=QUARTER_CAR_OUTPUTS).out\n"
    "    return quarter_car_metrics(params, out, DT, SETTLE), out\n\n"
    "def objective(log_x, roads, name):\n"
    "    m, out = jax.vmap(one_road, in_axes=(None, 0))(design(log_x), roads)\n"
    "    history = {k: out[k][0, ::5] for k in ('body_acc', 'tire_force')}\n"
    "    return jnp.mean(m[name]), (m, history)\n\n"
    "value_and_grad = jax.jit(jax.value_and_grad(objective, has_aux=True), static_argnums=2)\n\n"
    "def update(name='dlc', **values):\n"
    "    \"\"\"Objective, gradient wrt ln(slider value), per-seed metrics, seed-0 history.\"\"\"\n"
    "    log_x = {k: jnp.log(float(values.get(k, DEFAULTS[k]))) for k in SLIDERS}\n"
    "    t0 = time.perf_counter()\n"
    "    (j, (m, hist)), g = value_and_grad(log_x, roads, name)\n"
    "    state = {'name': name, 'values': {k: float(jnp.exp(v)) for k, v in log_x.items()},\n"
    "             'J': float(j), 'grad': {k: float(v) for k, v in g.items()},\n"
    "             'metrics': {k: np.asarray(v) for k, v in m.items()},\n"
    "             'history': {k: np.asarray(v) for k, v in hist.items()}}\n"
    "    state['seconds'] = time.perf_counter() - t0\n"
    "    return state\n\n"
    "def direction(k, g):\n"
    "    return f'dJ/d ln {k} = {g:+.3g}: ' + (f'decrease {k}' if g > 0 else f'increase {k}')\n\n"
    "def draw(state, baseline):\n"
    "    fig = plt.figure(figsize=(12, 5.5))\n"
    "    gs = fig.add_gridspec(2, len(SHOWN))\n"
    "    for i, k in enumerate(SHOWN):\n"
    "        ax = fig.add_subplot(gs[0, i])\n"
    "        for x, (lab, st) in enumerate((('baseline', baseline), ('current', state))):\n"
    "            s = tj.summarize(st['metrics'][k])\n"
    "            ax.errorbar([x], [s['mean']], yerr=[[s['mean'] - s['ci95'][0]], "
    "[s['ci95'][1] - s['mean']]],\n"
    "                        fmt='o', capsize=4, color=f'C{x}')\n"
    "        ax.set_xticks([0, 1], ['baseline', 'current']); ax.set_xlim(-0.5, 1.5)\n"
    "        ax.set_title(f'{k} [{SHOWN[k]}]' + (' (objective)' if k == state['name'] else ''),\n"
    "                     fontsize=9)\n"
    "    ax = fig.add_subplot(gs[1, :])\n"
    "    t = np.arange(state['history']['body_acc'].size) * DT * 5\n"
    "    ax.plot(t, baseline['history']['body_acc'], lw=0.7, color='C0', label='baseline')\n"
    "    ax.plot(t, state['history']['body_acc'], lw=0.7, color='C1', label='current')\n"
    "    ax.set_xlabel('t [s] (road seed 0)'); ax.set_ylabel('body acceleration [m/s^2]')\n"
    "    ax.legend(fontsize=8)\n"
    "    fig.suptitle(', '.join(f'{k} = {v:.4g} {SLIDERS[k][1]}' "
    "for k, v in state['values'].items())\n"
    "                 + f\"; mean {state['name']} = {state['J']:.4g} (95 % CI over {SEEDS} "
    "seeds)\", fontsize=10)\n"
    "    fig.tight_layout()\n"
    "    return fig",
    "md:## The default design (a static figure: this is what the sliders redraw)",
    "t0 = time.perf_counter()\n"
    "baseline = update('dlc')\n"
    "print(f'first call (trace + compile + run): {time.perf_counter() - t0:.1f} s')\n"
    "times = [update('dlc', p0=DEFAULTS['p0'] * f)['seconds'] for f in (0.9, 1.1, 1.0)]\n"
    "UPDATE_S = float(np.median(times))\n"
    "print(f'one update (value_and_grad over {SEEDS} seeds x {DURATION:g} s, compiled): '\n"
    "      f'median {UPDATE_S:.2f} s of {len(times)}')\n"
    "for k, g in baseline['grad'].items():\n"
    "    print(direction(k, g))\n"
    "draw(baseline, baseline)\nplt.show()",
    "md:## Sliders (live kernel only)\n\n"
    "Each change re-runs the compiled program and redraws below (`continuous_update=False`: "
    "on release). Switching the objective compiles its program once.",
    "objective_w = widgets.Dropdown(options=OBJECTIVES, value='dlc', description='objective')\n"
    "sliders = {'p0': widgets.FloatSlider(value=DEFAULTS['p0'], min=SLIDERS['p0'][3], "
    "max=SLIDERS['p0'][4], step=0.05,\n"
    "                                     description='p0 [MPa]', continuous_update=False)}\n"
    "for k in ('a12', 'a13'):\n"
    "    sliders[k] = widgets.FloatLogSlider(value=DEFAULTS[k], base=10, "
    "min=np.log10(SLIDERS[k][3]),\n"
    "                                        max=np.log10(SLIDERS[k][4]), step=0.02,\n"
    "                                        description=f'{k} [mm^2]', "
    "continuous_update=False)\n"
    "labels = {k: widgets.Label(direction(k, baseline['grad'][k])) for k in SLIDERS}\n"
    "panel = widgets.Output()\n\n"
    "def redraw(change=None):\n"
    "    st = update(objective_w.value, **{k: s.value for k, s in sliders.items()})\n"
    "    for k, lab in labels.items():\n"
    "        lab.value = direction(k, st['grad'][k])\n"
    "    with panel:\n"
    "        clear_output(wait=True)\n"
    "        draw(st, baseline)\n"
    "        plt.show()\n"
    "        print(f\"update: {st['seconds']:.2f} s\")\n\n"
    "for w in (objective_w, *sliders.values()):\n"
    "    w.observe(redraw, names='value')\n"
    "display(widgets.VBox([objective_w] + [widgets.HBox([sliders[k], labels[k]]) "
    "for k in SLIDERS] + [panel]))",
    "md:## Numbers checked by tests/test_notebooks.py against the public API\n\n"
    "Mean DLC of the default design and its 95 % CI (tj.quarter_car_monte_carlo + "
    "tj.summarize on the same 64 roads), its gradient (checked against central differences), "
    "and the measured update time.",
    numbers_cell("{'seeds': SEEDS, 'duration': DURATION, 'settle': SETTLE, "
                 "'J_dlc': baseline['J'], 'dlc_ci95': list(tj.summarize("
                 "baseline['metrics']['dlc'])['ci95']), 'grad_dlc': baseline['grad'], "
                 "'update_s': UPDATE_S}"),
]

NOTEBOOKS = {"explore.ipynb": CELLS}
FIGURES = {"explore.ipynb": 1}


def main():
    write_all(NOTEBOOKS)


if __name__ == "__main__":
    main()
