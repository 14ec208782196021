"""Figures. Units are converted only here (mm, kN, MPa on the axes; SI everywhere else).

Every figure is drawn on its own ``matplotlib.figure.Figure`` (no pyplot): nothing here
selects a backend, opens a window or leaves a figure registered with pyplot, so the
caller's backend and pyplot state are untouched. ``*_plot`` functions return the Figure
(a notebook displays it with ``display(fig)``); ``*_figures`` / ``quarter_car_figure``
draw the same figures and save them as PNG files.

The residual spectrum of the calibration figure is Welch's averaged periodogram,
``scipy.signal.welch`` (P. D. Welch, IEEE Trans. Audio Electroacoust. 15 (1967) 70-73):
Hann window, segments of the largest power of two <= max(16, n/8) samples, 50 % overlap,
the mean removed per segment, one-sided density [N^2/Hz].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal
from matplotlib.figure import Figure

DPI = 110  # saved PNGs


def quarter_car_plot(params, road_class, speed, duration, dt, mc_results, seed=0) -> Figure:
    """Time history of the first road seed of ``seed`` + the distribution of DLC over seeds.

    The time history re-simulates road ``jax.random.split(PRNGKey(seed), 1)[0]`` (the
    first road of trackjax.quarter_car_monte_carlo(..., seed=seed)), saving every 10th
    step; ``mc_results`` is that Monte Carlo's dict of per-seed metrics.
    """
    import jax

    from trackjax.road import quarter_car_road
    from trackjax.simulate import simulate
    from trackjax.vehicles.quarter_car import QuarterCar

    key = jax.random.split(jax.random.PRNGKey(seed), 1)[0]
    road = quarter_car_road(key, road_class, speed, duration, dt,
                            contact_length=float(params.tire_contact_length))
    sol = simulate(QuarterCar(), params, road, dt, save_every=10)
    t = np.asarray(sol.ts)
    o = {k: np.asarray(v) for k, v in sol.out.items()}
    fig = Figure(figsize=(11, 6))
    ax = fig.subplots(2, 2)
    sel = t <= min(duration, 10.0)
    ax[0, 0].plot(t[sel], 1e3 * o["road"][sel], label="road q")
    ax[0, 0].plot(t[sel], 1e3 * o["z_a"][sel], label="axle z_a")
    ax[0, 0].plot(t[sel], 1e3 * o["z_b"][sel], label="body z_b")
    ax[0, 0].set_ylabel("displacement [mm]")
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].plot(t[sel], o["tire_force"][sel] / 1e3)
    ax[0, 1].axhline(float(params.static_load()) / 1e3, color="k", lw=0.8, ls=":")
    ax[0, 1].set_ylabel("tyre force [kN]")
    ax[1, 0].plot(t[sel], o["body_acc"][sel])
    ax[1, 0].set_ylabel("body acceleration [m/s^2]")
    ax[1, 0].set_xlabel(f"time [s] (first road of seed {seed})")
    ax[1, 1].hist(mc_results["dlc"], bins=min(20, max(5, len(mc_results["dlc"]) // 2)))
    ax[1, 1].set_xlabel(f"DLC over {len(mc_results['dlc'])} road seeds")
    ax[1, 0].set_xlim(0, t[sel][-1])
    fig.suptitle(f"quarter car, class {road_class}, {speed * 3.6:.0f} km/h")
    fig.tight_layout()
    return fig


def quarter_car_figure(params, road_class, speed, duration, dt, mc_results, path, seed=0):
    """:func:`quarter_car_plot` saved as PNG at ``path``; returns the path."""
    path = Path(path)
    quarter_car_plot(params, road_class, speed, duration, dt, mc_results, seed).savefig(
        path, dpi=DPI)
    return path


def residual_psd(e, dt):
    """(f [Hz], one-sided PSD [unit^2/Hz]) of a residual ``e`` sampled every ``dt`` [s]
    (scipy.signal.welch, the segmenting of the module docstring)."""
    e = np.asarray(e, dtype=float)
    n = e.size
    seg = min(n, 1 << int(np.log2(max(16, n // 8))))
    return scipy.signal.welch(e, fs=1.0 / float(dt), window="hann", nperseg=seg,
                              noverlap=seg // 2, detrend="constant", scaling="density")


def calibration_plots(result) -> dict[str, Figure]:
    """{"loops": F-x and F-v, measured vs model before/after (hold-out samples),
    "residuals": residual vs t, v, x (T) and its Welch spectrum} for the result of
    trackjax.identify.loop.close_the_loop."""
    import jax.numpy as jnp

    d = result.data
    t, x, v, meas = (np.asarray(d.t), np.asarray(d.x), np.asarray(d.v), np.asarray(d.F))
    th0 = {k: jnp.asarray(val) for k, val in result.base_fit.theta.items()}
    th1 = {k: jnp.asarray(val) for k, val in result.fit.theta.items()}
    y0 = np.asarray(result.base_rig.predict(th0, d))
    y1 = np.asarray(result.rig.predict(th1, d))
    ho = result.split[2]
    names = ["base"] + list(result.report["effects_added"])
    out = getattr(result.rig, "output", "force")
    ylab, rlab = {"body_acc": ("body acceleration [m/s^2]", "residual [m/s^2]"),
                  "z_b": ("body displacement [m]", "residual [m]")}.get(
        out, ("force [N]", "residual [N]"))
    loops = Figure(figsize=(11, 4))
    ax = loops.subplots(1, 2)
    xl, vl = ("road [mm]", "road velocity [m/s]") if out in ("body_acc", "z_b") else (
        "stroke [mm]", "velocity [m/s]")
    for a, s, lab in ((ax[0], x * 1e3, xl), (ax[1], v, vl)):
        a.plot(s[ho], meas[ho], ".", ms=1.5, color="0.6", label="measured (hold-out)")
        a.plot(s[ho], y0[ho], ".", ms=1.0, label="base model")
        a.plot(s[ho], y1[ho], ".", ms=1.0, label=" + ".join(names))
        a.set_xlabel(lab)
        a.set_ylabel(ylab)
    ax[0].legend(fontsize=7, markerscale=6)
    loops.tight_layout()

    e0, e1 = np.asarray(result.residual_before), np.asarray(result.residual_after)
    cols = [("time [s]", t), ("velocity [m/s]", v), ("stroke [mm]", x * 1e3)]
    if d.has_temperature:
        cols.append(("temperature [C]", np.asarray(d.T) - 273.15))
    resid = Figure(figsize=(4 * (len(cols) + 1), 3.6))
    ax = resid.subplots(1, len(cols) + 1)
    for a, (lab, s) in zip(ax[:len(cols)], cols, strict=True):
        a.plot(s, e0, ".", ms=1, alpha=0.5, label="before")
        a.plot(s, e1, ".", ms=1, alpha=0.5, label="after")
        a.set_xlabel(lab)
        a.set_ylabel(rlab)
    ax[0].legend(fontsize=7, markerscale=6)
    for e, lab in ((e0, "before"), (e1, "after")):
        f, ps = residual_psd(e, d.dt)
        ax[-1].loglog(f[1:], ps[1:], label=lab)
    ax[-1].set_xlabel("frequency [Hz]")
    ax[-1].set_ylabel("residual PSD [" + rlab.split("[")[1].rstrip("]") + "^2/Hz]")
    ax[-1].legend(fontsize=7)
    resid.tight_layout()
    return {"loops": loops, "residuals": resid}


def calibration_figures(result, outdir, stem="calibration"):
    """:func:`calibration_plots` saved as ``<outdir>/<stem>_loops.png`` and
    ``<stem>_residuals.png``; returns the two paths."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in calibration_plots(result).items():
        p = outdir / f"{stem}_{name}.png"
        fig.savefig(p, dpi=DPI)
        paths.append(p)
    return paths
