"""scipy in place of the hand-written numpy of identify/ (issue 16, item 4): old and new on
the same data.

The references below are copies of the implementations that trackjax/identify/ carried
before (``git show 312109a:trackjax/identify/{fit,rig,diagnose}.py``): the Nielsen-damped
Levenberg-Marquardt of fit.py, the Savitzky-Golay rows of rig.py, and the Welch
estimator, peak picker, rank correlation and Ljung-Box p-value of diagnose.py. Where the
algorithm is the same (Savitzky-Golay, Welch/CSD/coherence, Ljung-Box p, Spearman without
ties, peaks without plateaus) the tolerance is round-off; the optimiser changed (Nielsen's
LM -> scipy's trust-region "trf"), so there the test asks that both reach the same minimum
of a well-posed problem: cost equal to 1e-9 relative and parameters within 1e-3 of their
standard errors (the stopping tests of either allow that much). Synthetic records, plus
the damper dyno files of ../shared/data when present (skipped cleanly when absent).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from jax.scipy.special import gammaincc

from tests._helpers import OSC_SPEC, OSC_TRUE, oscillator
from trackjax.identify.data import load_damper_dyno
from trackjax.identify.diagnose import diagnose
from trackjax.identify.fit import fit_least_squares, from_unconstrained, to_unconstrained
from trackjax.identify.rig import (
    GasDamperRig,
    default_window,
    rig_data,
    savgol,
    savgol_cutoff,
    simulate_rig_record,
)

# ============================================================ references (former code)
MU_MAX = 1e30


class _Run:
    def __init__(self, u, cost, r, J, n_iter, converged, message):
        self.u, self.cost, self.r, self.J = u, cost, r, J
        self.n_iter, self.converged, self.message = n_iter, converged, message


def old_levenberg_marquardt(res_fn, jac_fn, u0, max_iter, tol):
    """Nielsen-damped LM from u0 (former identify/fit.py, verbatim but for _Run)."""
    u = np.asarray(u0, dtype=float)
    r = np.asarray(res_fn(u), dtype=float)
    if not np.all(np.isfinite(r)):
        return "residual not finite at the start point"
    J = np.asarray(jac_fn(u), dtype=float)
    if not np.all(np.isfinite(J)):
        return "Jacobian not finite at the start point"
    F = 0.5 * float(r @ r)
    A, g = J.T @ J, J.T @ r
    dA = np.diag(A).copy()
    D = np.where(dA > 0, dA, 1.0)
    mu, nu = 1e-3, 2.0
    for it in range(1, max_iter + 1):
        cnorm = np.sqrt(np.where(dA > 0, dA, 1.0)) * math.sqrt(2 * F)
        if F == 0.0 or np.max(np.abs(g) / np.where(cnorm > 0, cnorm, 1.0)) <= tol:
            return _Run(u, F, r, J, it - 1, True, "gradient (cosine) below tol")
        try:
            h = np.linalg.solve(A + mu * np.diag(D), -g)
        except np.linalg.LinAlgError:
            h = np.full_like(u, np.nan)
        if not np.all(np.isfinite(h)):
            mu, nu = mu * nu, nu * 2.0
            continue
        if np.linalg.norm(h) <= tol * (np.linalg.norm(u) + tol):
            return _Run(u, F, r, J, it, True, "step below tol")
        pred = 0.5 * float(h @ (mu * D * h - g))  # L(0) - L(h) > 0
        u_new = u + h
        r_new = np.asarray(res_fn(u_new), dtype=float)
        with np.errstate(over="ignore"):
            F_new = 0.5 * float(r_new @ r_new) if np.all(np.isfinite(r_new)) else math.inf
        rho = (F - F_new) / pred if pred > 0 and math.isfinite(F_new) else -1.0
        J_new = None
        if rho > 0:
            J_new = np.asarray(jac_fn(u_new), dtype=float)
            if not np.all(np.isfinite(J_new)):
                rho = -1.0
        small = abs(F - F_new) <= tol * F and pred <= tol * F and rho <= 2.0
        if rho > 0:
            u, r, J, F = u_new, r_new, J_new, F_new
            A, g = J.T @ J, J.T @ r
            dA = np.diag(A).copy()
            D = np.maximum(D, dA)
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
        else:
            mu, nu = mu * nu, nu * 2.0
        if small:
            return _Run(u, F, r, J, it, True, "relative cost change below tol")
        if mu > MU_MAX:
            return _Run(u, F, r, J, it, False, "damping limit reached without a better step")
    return _Run(u, F, r, J, max_iter, False, f"max_iter = {max_iter} reached")


def old_savgol_rows(window, polyorder, deriv, at):
    m = window // 2
    j = np.arange(-m, m + 1, dtype=float)
    pinv = np.linalg.pinv(np.vander(j, polyorder + 1, increasing=True))
    k = np.arange(polyorder + 1)
    fac = np.array([math.factorial(i) / math.factorial(i - deriv) if i >= deriv else 0.0
                    for i in k])
    basis = fac * np.asarray(at, float)[:, None] ** np.clip(k - deriv, 0, None)
    return basis @ pinv


def old_savgol(y, window, polyorder, deriv, dt):
    y = np.asarray(y, float)
    n, m, out = y.shape[0], window // 2, np.empty(y.shape[0])
    centre = old_savgol_rows(window, polyorder, deriv, [0.0])[0]
    out[m:n - m] = np.correlate(y, centre, mode="valid")
    out[:m] = old_savgol_rows(window, polyorder, deriv, np.arange(-m, 0)) @ y[:window]
    out[n - m:] = old_savgol_rows(window, polyorder, deriv, np.arange(1, m + 1)) @ y[-window:]
    return out / dt**deriv


def old_savgol_cutoff(window, polyorder, fs):
    c = old_savgol_rows(window, polyorder, 0, [0.0])[0]
    f = np.linspace(0.0, 0.5, 4001)
    mag = np.abs(np.exp(-2j * np.pi * np.outer(f, np.arange(window) - window // 2)) @ c)
    below = np.flatnonzero(mag < 1.0 / np.sqrt(2.0))
    return float(f[below[0]] * fs) if below.size else 0.5 * fs


def old_welch(x, y, fs, nperseg):
    step = nperseg - nperseg // 2
    win = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)  # periodic Hann
    starts = np.arange(0, x.size - nperseg + 1, step)
    seg = lambda z: np.stack([z[s : s + nperseg] for s in starts])
    sx, sy = seg(x), seg(y)
    X = np.fft.rfft((sx - sx.mean(axis=1, keepdims=True)) * win, axis=1)
    Y = np.fft.rfft((sy - sy.mean(axis=1, keepdims=True)) * win, axis=1)
    G = (np.conj(X) * Y).mean(axis=0) / (fs * (win**2).sum())
    G[1 : nperseg // 2 + (nperseg % 2)] *= 2.0
    return np.fft.rfftfreq(nperseg, 1.0 / fs), G, starts.size


def old_peaks(f, p, n_max=5):
    thr = 10.0 * np.median(p[1:]) if p.size > 2 else np.inf
    i = np.flatnonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:]) & (p[1:-1] > thr)) + 1
    i = i[np.argsort(p[i])[::-1][:n_max]]
    return [float(v) for v in f[np.sort(i)]]


def old_monotonicity(centres, means):
    rank = lambda a: np.argsort(np.argsort(a)).astype(float)
    return float(np.corrcoef(rank(centres), rank(means))[0, 1])


def old_ljung_box_p(q, h):
    return float(gammaincc(0.5 * h, 0.5 * q))


def old_coherence(u, r, fs, nperseg):
    _, Guu, _ = old_welch(u, u, fs, nperseg)
    _, Grr, _ = old_welch(r, r, fs, nperseg)
    _, Gur, _ = old_welch(u, r, fs, nperseg)
    Guu, Grr = Guu.real, Grr.real
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where((Guu > 0) & (Grr > 0), np.abs(Gur) ** 2 / (Guu * Grr), 0.0)


# ============================================================ helpers
def old_fit(predict, data, measured, spec, idx, max_iter=60, tol=1e-10):
    """The former fit's start 0: LM on u = to_unconstrained(spec values), same residual."""
    names = list(spec)
    m, ii = jnp.asarray(measured[idx]), jnp.asarray(idx)

    def residual(u):
        th = from_unconstrained({k: u[i] for i, k in enumerate(names)}, spec)
        return jnp.asarray(predict(th, data))[ii] - m

    u0 = np.array([float(v) for v in to_unconstrained(
        {k: s.value for k, s in spec.items()}, spec).values()])
    run = old_levenberg_marquardt(jax.jit(residual), jax.jit(jax.jacfwd(residual)), u0,
                                  max_iter, tol)
    assert not isinstance(run, str), run
    th = from_unconstrained({k: run.u[i] for i, k in enumerate(names)}, spec)
    return {k: float(v) for k, v in th.items()}, run


def assert_same_minimum(new, theta_old, cost_old, cost_rtol=1e-9, sd_frac=1e-3):
    assert new.cost == pytest.approx(cost_old, rel=cost_rtol)
    for k, v in theta_old.items():
        assert abs(new.theta[k] - v) <= sd_frac * new.stderr[k], (k, new.theta[k], v)


def _signals(n=6000, fs=500.0, seed=0):
    t = np.arange(n) / fs
    rng = np.random.default_rng(seed)
    u = np.sin(2 * np.pi * 7.0 * t) + 0.5 * np.sin(2 * np.pi * 21.3 * t) + rng.normal(size=n)
    r = 0.4 * np.sin(2 * np.pi * 7.0 * t + 0.3) + 0.2 * np.sin(2 * np.pi * 14.0 * t) + \
        0.3 * rng.normal(size=n)
    return t, u, r


# ============================================================ Savitzky-Golay
@pytest.mark.parametrize("window", [7, 23, 51])
def test_savgol_filter_equals_former_rows(window):
    y = np.random.default_rng(1).normal(size=2000).cumsum()
    for deriv in (0, 1, 2):
        old, new = old_savgol(y, window, 3, deriv, 1e-3), savgol(y, window, 3, deriv, 1e-3)
        np.testing.assert_allclose(new, old, rtol=0, atol=1e-11 * np.max(np.abs(old)))
    for fs in (300.0, 300.03, 1000.0):  # same grid: the same first grid point below -3 dB
        assert savgol_cutoff(window, 3, fs) == old_savgol_cutoff(window, 3, fs)


def test_default_window_unchanged():
    for fs, f_cut in ((300.03, 10.0), (1000.0, 10.0), (1000.0, 50.0)):  # W = 33, 107, 23
        old = 5
        while old_savgol_cutoff(old, 3, fs) > f_cut and old < 10001:
            old += 2
        assert default_window(fs, 3, f_cut) == old


# ============================================================ spectra, peaks, ranks, LB
def test_welch_csd_coherence_equal_former_estimator():
    _, u, r = _signals()
    fs, nperseg = 500.0, 512
    f0, G0, K = old_welch(u, r, fs, nperseg)
    kw = dict(fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2)
    f1, G1 = scipy.signal.csd(u, r, **kw)
    np.testing.assert_allclose(f1, f0, rtol=1e-14)
    np.testing.assert_allclose(G1, G0, rtol=1e-10, atol=1e-14 * np.max(np.abs(G0)))
    d = diagnose(r, np.arange(r.size) / fs, {}, input_signal=u, nperseg=nperseg)
    np.testing.assert_allclose(d.freqs, f0, rtol=1e-14)
    np.testing.assert_allclose(d.psd, old_welch(r, r, fs, nperseg)[1].real, rtol=1e-10)
    np.testing.assert_allclose(d.coherence, old_coherence(u, r, fs, nperseg), rtol=1e-9,
                               atol=1e-13)
    assert K == (r.size - nperseg) // (nperseg // 2) + 1  # the segment count the threshold uses
    assert d.coherence_threshold == pytest.approx(
        max(0.5, 1.0 - 0.01 ** (1.0 / max(K / 1.056 - 1.0, 1.0))), rel=1e-12)


def test_peaks_ranks_and_ljung_box_equal_former():
    t, u, r = _signals()
    d = diagnose(r, t, {"velocity": u, "time": t}, nperseg=512)
    assert d.peaks_hz == old_peaks(d.freqs, d.psd) and len(d.peaks_hz) >= 2
    assert any(abs(p - 7.0) <= d.freqs[1] for p in d.peaks_hz)
    for name, st in d.signals.items():
        assert st.monotonicity == pytest.approx(old_monotonicity(st.centres, st.means),
                                                abs=1e-12), name
    assert d.ljung_box_p == pytest.approx(old_ljung_box_p(d.ljung_box_q, d.ljung_box_h),
                                          rel=1e-9, abs=1e-300)
    white = np.random.default_rng(9).normal(size=4000)
    dw = diagnose(white, np.arange(4000) / 500.0, {})
    assert 1e-3 < dw.ljung_box_p < 1.0
    assert dw.ljung_box_p == pytest.approx(old_ljung_box_p(dw.ljung_box_q, dw.ljung_box_h),
                                           rel=1e-9)


# ============================================================ least squares
def test_trust_region_reaches_the_former_lm_minimum():
    t = np.linspace(0.0, 3.0, 600)
    y = np.asarray(oscillator(OSC_TRUE, t))
    y = y + 0.02 * np.random.default_rng(0).normal(size=t.size)
    idx = np.arange(t.size)
    th_old, run = old_fit(oscillator, jnp.asarray(t), y, OSC_SPEC, idx)
    new = fit_least_squares(oscillator, jnp.asarray(t), y, OSC_SPEC, idx, n_starts=1)
    assert run.converged and new.converged and new.identifiable
    assert_same_minimum(new, th_old, run.cost)
    # the covariance is that of the same J^T J: stderr from the former J at its optimum
    s2 = 2 * run.cost / (idx.size - 5)
    G = np.array([th_old["A"], th_old["tau"],  # dtheta/du: log, log, logit(1, 6), none, none
                  (th_old["f"] - 1.0) * (6.0 - th_old["f"]) / 5.0, 1.0, 1.0])
    sd_old = np.sqrt(np.diag(s2 * np.linalg.inv(run.J.T @ run.J)) * G**2)
    np.testing.assert_allclose([new.stderr[k] for k in OSC_SPEC], sd_old, rtol=1e-4)


def test_gas_damper_synthetic_same_minimum():
    """A rig model (GasDamperRig, digressive valve) on a synthetic multisine record."""
    rig = GasDamperRig(fit_offset=False, valve="digressive")
    t = np.arange(0.0, 2.0, 1 / 500.0)
    x = 0.015 * np.sin(2 * np.pi * 1.5 * t) + 0.004 * np.sin(2 * np.pi * 6.3 * t + 0.4)
    truth = {"p0": 1.1e6, "c_comp": 2200.0, "c_reb": 3500.0, "s_comp": 1 / 0.08}
    rec = simulate_rig_record(rig, truth, t, x, noise_std=5.0, key=jax.random.key(3))
    data = rig_data(rec)
    spec, meas = rig.param_spec(data), np.asarray(data.F)
    idx = np.arange(meas.size)
    th_old, run = old_fit(rig.predict, data, meas, spec, idx, max_iter=200)
    new = fit_least_squares(rig.predict, data, meas, spec, idx, n_starts=1, max_iter=200)
    assert run.converged and new.converged
    assert_same_minimum(new, th_old, run.cost, sd_frac=2e-3)


# ============================================================ measured dyno data
def test_dyno_record_old_and_new(shared_data):
    files = sorted((shared_data / "damper_dyno").glob("*_s5_n10_*.csv"))
    if not files:
        pytest.skip("no short damper_dyno record")
    rec = load_damper_dyno(files[0])
    x, dt = np.asarray(rec.displacement_m), rec.dt
    w = default_window(1.0 / dt, 3, 10.0)
    for deriv in (1, 2):
        old = old_savgol(x, w, 3, deriv, dt)
        np.testing.assert_allclose(savgol(x, w, 3, deriv, dt), old, rtol=0,
                                   atol=1e-10 * np.max(np.abs(old)))
    f = np.asarray(rec.force_N)
    r = f - savgol(f, w, 3, 0, dt)  # a residual-like signal with structure
    d = diagnose(r, np.asarray(rec.time_s), {"displacement": x}, input_signal=x)
    nps = d.freqs.size * 2 - 2
    np.testing.assert_allclose(d.psd, old_welch(r, r, 1 / dt, nps)[1].real, rtol=1e-9)
    np.testing.assert_allclose(d.coherence, old_coherence(x, r, 1 / dt, nps), rtol=1e-8,
                               atol=1e-12)
    assert d.peaks_hz == old_peaks(d.freqs, d.psd)
    assert d.ljung_box_p == pytest.approx(old_ljung_box_p(d.ljung_box_q, d.ljung_box_h),
                                          rel=1e-9, abs=1e-300)
    # base fit of the digressive gas damper on the first 40 % of the record: same start,
    # LM and trust region; the measured problem is not noise-limited, so the test asks for
    # the same cost to 1e-6 and parameters within 1e-2 stderr
    data = rig_data(rec, w)
    rig = GasDamperRig(fit_offset=False, valve="digressive", p0=rec.meta["gas_charge_abs_Pa"])
    spec, meas = rig.param_spec(data), np.asarray(data.F)
    idx = np.arange(int(0.4 * meas.size))
    th_old, run = old_fit(rig.predict, data, meas, spec, idx, max_iter=200)
    new = fit_least_squares(rig.predict, data, meas, spec, idx, n_starts=1, max_iter=200)
    assert new.cost <= run.cost * (1 + 1e-6)
    assert_same_minimum(new, th_old, run.cost, cost_rtol=1e-6, sd_frac=1e-2)


def test_degenerate_valve_does_not_stall_the_candidate_fit(shared_data):
    """The long 50 psi record drives the compression valve to its degenerate limit
    (vb_comp -> 0, c_comp -> 0: the law no longer depends on them). A trust region scaled
    by the Jacobian's column norms then took steps of 1e27 along that flat direction, every
    one rejected, and the sensor_delay candidate never left the base point; with the round
    trust region in u (and non-finite Jacobians rejected as steps) it finds the former LM's
    minimum (validation NRMSE 0.1086 -> 0.0746 on the full record)."""
    path = shared_data / "damper_dyno" / "t1_3_3_18_18_s5_n100_50psi.csv"
    if not path.is_file():
        pytest.skip(f"{path.name} not present")
    from trackjax.identify.loop import close_the_loop

    rec = load_damper_dyno(path)
    rig = GasDamperRig(fit_offset=False, valve="digressive", p0=rec.meta["gas_charge_abs_Pa"])
    res = close_the_loop(rec, rig=rig, n_starts=2, max_effects=1, candidates=["sensor_delay"],
                         decimate=4, smooth_window=default_window(1.0 / rec.dt, 3, 10.0),
                         discover=False, backward=False)
    rep = res.report
    assert rep["effects_added"] == ["sensor_delay"]
    assert rep["nrmse_validation_after"] < 0.8 * rep["nrmse_validation_before"]
