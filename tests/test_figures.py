"""Library figures leave matplotlib alone: no backend switch, no pyplot figures left open,
no pyplot import in the modules that draw (trackjax/plots.py, optimize/report.py,
trackjax/reproduce/*.py); the residual spectrum is scipy's Welch."""

import ast
from types import SimpleNamespace

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
import scipy.signal

from tests.conftest import REPO

FIGURE_MODULES = [REPO / "trackjax" / "plots.py", REPO / "optimize" / "report.py",
                  *sorted((REPO / "trackjax" / "reproduce").glob("*.py"))]


@pytest.fixture
def pyplot_state():
    """Backend and open pyplot figures before the test; the test checks both after."""
    plt.close("all")
    return matplotlib.get_backend()


def _assert_untouched(backend):
    assert matplotlib.get_backend() == backend
    assert plt.get_fignums() == []


@pytest.mark.parametrize("path", FIGURE_MODULES, ids=lambda p: p.name)
def test_figure_modules_do_not_use_pyplot_or_switch_backend(path):
    tree = ast.parse(path.read_text())
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bad += [a.name for a in node.names if a.name.startswith("matplotlib.pyplot")]
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.startswith("matplotlib.pyplot") or (
                    node.module == "matplotlib" and any(a.name == "pyplot" for a in node.names)):
                bad.append(node.module)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ("use", "switch_backend")):
            bad.append(ast.unparse(node))
    assert not bad, f"{path.name}: {bad}"


def test_quarter_car_figure_saves_png_and_leaves_pyplot_alone(tmp_path, pyplot_state):
    import trackjax as tj
    from trackjax.plots import quarter_car_figure, quarter_car_plot

    p = tj.quarter_car_preset("seed003_truck")
    res = tj.quarter_car_monte_carlo(p, "C", 10.0, 2, duration=1.0, settle=0.2)
    path = quarter_car_figure(p, "C", 10.0, 1.0, 1e-3, res, tmp_path / "qc.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = quarter_car_plot(p, "C", 10.0, 1.0, 1e-3, res)
    assert len(fig.axes) == 4
    # the histogram holds every seed
    assert sum(b.get_height() for b in fig.axes[3].patches) == len(res["dlc"])
    _assert_untouched(pyplot_state)


def _fake_loop_result(n=2048, dt=1e-3):
    """The attributes of identify.loop.LoopResult that calibration_plots reads."""
    t = np.arange(n) * dt
    x = 0.02 * np.sin(2 * np.pi * 2.0 * t)
    v = np.gradient(x, dt)
    rng = np.random.default_rng(0)
    meas = 3e3 * v + 50 * rng.standard_normal(n)
    rig = SimpleNamespace(predict=lambda th, d: float(th["c"]) * np.asarray(d.v))
    data = SimpleNamespace(t=t, x=x, v=v, F=meas, dt=dt, has_temperature=False)
    e0, e1 = 2.5e3 * v - meas, 3e3 * v - meas
    return SimpleNamespace(data=data, base_rig=rig, rig=rig,
                           base_fit=SimpleNamespace(theta={"c": 2.5e3}),
                           fit=SimpleNamespace(theta={"c": 3e3}),
                           split=(np.arange(0, n, 3), np.arange(1, n, 3), np.arange(2, n, 3)),
                           report={"effects_added": ["viscous"]},
                           residual_before=e0, residual_after=e1)


def test_calibration_figures_and_welch_spectrum(tmp_path, pyplot_state):
    from trackjax.plots import calibration_figures, calibration_plots, residual_psd

    res = _fake_loop_result()
    paths = calibration_figures(res, tmp_path, stem="fake")
    assert [p.name for p in paths] == ["fake_loops.png", "fake_residuals.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    figs = calibration_plots(res)
    assert len(figs["residuals"].axes) == 4
    # Welch of white noise: the density integrates to the variance
    e = np.random.default_rng(1).standard_normal(8192) * 2.0
    f, ps = residual_psd(e, 1e-3)
    assert f[-1] == pytest.approx(500.0)
    assert np.trapezoid(ps, f) == pytest.approx(np.var(e), rel=0.05)
    np.testing.assert_allclose(ps, scipy.signal.welch(e, 1e3, nperseg=1024)[1], rtol=1e-12)
    _assert_untouched(pyplot_state)


def test_optimize_report_figures_leave_pyplot_alone(tmp_path, pyplot_state):
    from optimize import report

    rows = [{"metric": m, "speed_kmh": v, "sweep_d_mm": [4.0, 6.0, 8.0],
             "sweep_mean": [3e-3, 2e-3, 2.5e-3], "grad_d_mm": 6.1, "grad_value": 1.9e-3}
            for m in ("D_rms", "F_rms") for v in (30.0, 47.0)]
    paths = report.figures({"kind": "d_sweep", "rows": rows}, tmp_path)
    assert [p.name for p in paths] == ["d_sweep.png"] and paths[0].stat().st_size > 1000
    _assert_untouched(pyplot_state)
