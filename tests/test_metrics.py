"""Tests of trackjax.metrics: ISO 2631-1 Wk, absorbed power, CAP/RCAP, DLC, Table-1 ratios,
spectra; jit/vmap invariance and gradients against central finite differences (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal as ss

from trackjax import metrics as m

DT = 1e-3  # [s]


def _sine(freq, amp, n, dt=DT, phase=0.3):
    t = np.arange(n) * dt
    return amp * np.sin(2 * np.pi * freq * t + phase)


# ----------------------------------------------------------------------------- ISO 2631-1 Wk
# ISO 2631-1:1997 Table 3, principal weighting Wk (factor x 1000), one-third-octave nominal
# centre frequencies. Values as printed in the standard (3 significant figures).
ISO2631_TABLE3_WK = {
    0.5: 418,
    0.63: 459,
    0.8: 477,
    1.0: 482,
    1.25: 484,
    1.6: 494,
    2.0: 531,
    2.5: 631,
    3.15: 804,
    4.0: 967,
    5.0: 1039,
    6.3: 1054,
    8.0: 1036,
    10.0: 988,
    12.5: 902,
    16.0: 768,
    20.0: 636,
    25.0: 513,
    31.5: 405,
    40.0: 314,
    50.0: 246,
    63.0: 186,
    80.0: 132,
}


def test_wk_matches_iso2631_table3():
    # Tolerance 0.5 %: the table is rounded to 3 significant figures (up to 0.38 % for the
    # 132 entry at 80 Hz) and is evaluated at nominal, not exact base-10, band centres; the
    # largest deviation of the Annex A formula observed here is 0.28 % (80 Hz).
    f = np.array(list(ISO2631_TABLE3_WK))
    table = np.array(list(ISO2631_TABLE3_WK.values())) / 1000.0
    ours = np.asarray(m.wk_weighting(f))
    np.testing.assert_allclose(ours, table, rtol=5e-3)


def test_wk_limits():
    # High-pass below f1 (~f^2), acceleration-to-velocity ~1/f above f4, zero at DC.
    assert float(m.wk_weighting(0.0)) == 0.0
    lo = np.asarray(m.wk_weighting(np.array([0.01, 0.02])))
    assert lo[1] / lo[0] == pytest.approx(4.0, rel=1e-2)


@pytest.mark.parametrize("freq", [1.0, 5.0, 8.0, 16.0])
def test_wk_weighted_rms_of_sinusoid(freq):
    n = 8000  # 8 s: a whole number of periods for every freq above
    amp = 1.7
    acc = _sine(freq, amp, n)
    expected = float(m.wk_weighting(freq)) * amp / np.sqrt(2.0)
    assert float(m.wk_weighted_rms(acc, DT)) == pytest.approx(expected, rel=1e-3)
    # The weighted time signal has the same RMS (Parseval) and its amplitude is |Wk| A.
    aw = m.wk_filter(acc, DT)
    assert float(m.rms(aw)) == pytest.approx(expected, rel=1e-3)


def _wk_annex_a(f):
    """ISO 2631-1:1997 Annex A, Table A.2: Wk = H_h H_l H_t H_s at s = j 2 pi f, written
    out here from the standard (independent of trackjax.metrics.comfort)."""
    s, w = 2j * np.pi * f, lambda fi: 2 * np.pi * fi
    q = 1 / np.sqrt(2)
    h_h = s**2 / (s**2 + w(0.4) * s / q + w(0.4) ** 2)
    h_l = w(100.0) ** 2 / (s**2 + w(100.0) * s / q + w(100.0) ** 2)
    h_t = (1 + s / w(12.5)) / (1 + s / (0.63 * w(12.5)) + (s / w(12.5)) ** 2)
    h_s = ((w(2.37) / w(3.35)) ** 2 * (1 + s / (0.91 * w(2.37)) + (s / w(2.37)) ** 2)
           / (1 + s / (0.91 * w(3.35)) + (s / w(3.35)) ** 2))
    return h_h * h_l * h_t * h_s


def test_wk_filter_phase_matches_complex_response():
    freq, n = 4.0, 4000
    acc = _sine(freq, 1.0, n, phase=0.0)
    aw = np.asarray(m.wk_filter(acc, DT))
    h = complex(_wk_annex_a(freq))
    assert abs(h) == pytest.approx(float(m.wk_weighting(freq)), rel=1e-12)
    t = np.arange(n) * DT
    np.testing.assert_allclose(aw, abs(h) * np.sin(2 * np.pi * freq * t + np.angle(h)), atol=1e-9)


# ----------------------------------------------------------------------------- absorbed power
# Published formulation: Project Chrono, src/chrono/utils/ChFilters.cpp,
# ChAbsorbedPowerVertical::Config (bilinear-discretised TACOM human response filter, input
# ft/s^2, output sqrt(W)), with the driver GetAbsorbedPowerVertical = time average of y^2.
def _chrono_ap_coefficients(ts):
    b = np.array(
        [
            29.0 * ts * (22.0 * ts + 1.0),
            29.0 * ts * (22.0 * ts - 1.0),
            -29.0 * ts * (22.0 * ts + 1.0),
            -29.0 * ts * (22.0 * ts - 1.0),
        ]
    )
    a = np.array(
        [
            (63.0 * ts + 2.0) * (375.0 * ts * ts + 24.0 * ts + 2.0),
            (63.0 * ts - 2.0) * (375.0 * ts * ts + 24.0 * ts + 2.0)
            + (63.0 * ts + 2.0) * (750.0 * ts * ts - 4.0),
            (63.0 * ts + 2.0) * (375.0 * ts * ts - 24.0 * ts + 2.0)
            + (63.0 * ts - 2.0) * (750.0 * ts * ts - 4.0),
            (63.0 * ts - 2.0) * (375.0 * ts * ts - 24.0 * ts + 2.0),
        ]
    )
    return b / a[0], a / a[0]


def test_absorbed_power_filter_is_chronos_continuous_filter():
    # Tustin of H(s) = 14.5 s (s+44) / ((s+63)(s^2+24 s+750)) gives Chrono's coefficients.
    for ts in (1e-3, 2.5e-3):
        b, a = _chrono_ap_coefficients(ts)
        bz, az = ss.bilinear([14.5, 14.5 * 44.0, 0.0], np.polymul([1, 63], [1, 24, 750]), fs=1 / ts)
        np.testing.assert_allclose(b, bz, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a, az, rtol=1e-12)


@pytest.mark.parametrize("freq", [1.0, 2.0, 5.0, 8.0, 20.0])
def test_absorbed_power_of_sinusoid_matches_chrono_time_domain(freq):
    # Chrono's recursive filter in the time domain (independent code path), steady state.
    n, amp = 20000, 1.0  # 20 s at 1 kHz, 1 m/s^2 amplitude
    acc = _sine(freq, amp, n)
    b, a = _chrono_ap_coefficients(DT)
    y = ss.lfilter(b, a, acc / 0.3048)
    p_chrono = np.mean(y[n // 2 :] ** 2)  # second half: filter transient long gone
    p_ours = float(m.absorbed_power(acc, DT))
    # Chrono's digital filter at f equals the continuous one at the bilinear-warped frequency
    # f_w = tan(pi f dt) / (pi dt); with that the two agree to the averaging error only.
    f_w = np.tan(np.pi * freq * DT) / (np.pi * DT)
    k_w = float(m.absorbed_power_coefficient(f_w))
    assert k_w * amp**2 / 2 == pytest.approx(p_chrono, rel=1e-5)
    # unwarped: differ by the warping, (pi f dt)^2 / 3 relative in frequency (< 3e-3 here)
    assert p_ours == pytest.approx(p_chrono, rel=3e-3)
    # P = K(f) a_rms^2
    assert p_ours == pytest.approx(float(m.absorbed_power_coefficient(freq)) * amp**2 / 2, rel=1e-9)


def test_absorbed_power_check_values():
    # Hand evaluation of |H(j 2 pi 5)|^2 from the filter polynomials (Chrono formulation):
    s = 2j * np.pi * 5.0
    k_ft = abs(14.5 * s * (s + 44.0) / ((s + 63.0) * (s * s + 24.0 * s + 750.0))) ** 2
    assert k_ft == pytest.approx(0.19593, rel=1e-4)  # W/(ft/s^2)^2 at 5 Hz
    k_si = float(m.absorbed_power_coefficient(5.0))
    assert k_si == pytest.approx(k_ft / 0.3048**2, rel=1e-12)  # = 2.109 W/(m/s^2)^2
    # The 6-W limit at 5 Hz: a_rms = sqrt(6 / K) = 1.687 m/s^2 = 0.172 g.
    a_rms = np.sqrt(m.ABSORBED_POWER_LIMIT_W / k_si)
    assert a_rms / 9.80665 == pytest.approx(0.172, abs=1e-3)
    acc = _sine(5.0, a_rms * np.sqrt(2.0), 10000)
    assert float(m.absorbed_power(acc, DT)) == pytest.approx(6.0, rel=1e-9)
    # Peak of the body's absorption between 4 and 5 Hz (Lee-Pradko: most sensitive ~4-8 Hz).
    f = np.linspace(0.5, 30.0, 2000)
    assert 4.0 < f[np.argmax(np.asarray(m.absorbed_power_coefficient(f)))] < 5.0


def test_absorbed_power_series_cap_rcap():
    rng = np.random.default_rng(0)
    acc = ss.lfilter(*ss.butter(4, 40.0, fs=1 / DT), rng.normal(size=8192))  # band-limited
    p = m.absorbed_power_series(acc, DT)
    c = m.cap(p, DT)
    assert c.shape == acc.shape
    assert float(c[0]) == pytest.approx(float(p[0]))
    # mean of P(t) (last CAP value) equals the Parseval mean absorbed power
    assert float(c[-1]) == pytest.approx(float(m.absorbed_power(acc, DT)), rel=1e-6)
    r = m.rcap(c, float(c[-1]))
    assert float(r[-1]) == pytest.approx(1.0)
    # CAP by hand: running mean
    np.testing.assert_allclose(c, np.cumsum(np.asarray(p)) / np.arange(1, p.size + 1), rtol=1e-12)


# ----------------------------------------------------------------------------- RMS / safety
def test_rms_and_discard_by_hand():
    x = jnp.array([10.0, -10.0, 3.0, -4.0, 0.0, 5.0])
    assert float(m.rms(x)) == pytest.approx(np.sqrt(250.0 / 6.0))
    assert float(m.rms(x, discard=2)) == pytest.approx(np.sqrt((9 + 16 + 0 + 25) / 4.0))
    assert float(m.std(x, discard=2)) == pytest.approx(np.std([3.0, -4.0, 0.0, 5.0]))
    assert float(m.stroke_rms(x, 2)) == pytest.approx(float(m.rms(x, 2)))


def test_dlc_by_hand():
    fs = 20000.0
    force = fs + jnp.array([0.0, 3000.0, -4000.0, 0.0, 1000.0])
    # RMS of the dynamic part: sqrt((0 + 9e6 + 16e6 + 0 + 1e6)/5) = sqrt(5.2e6)
    assert float(m.dlc(force, fs)) == pytest.approx(np.sqrt(5.2e6) / fs)
    assert float(m.dlc(force, fs, discard=1)) == pytest.approx(np.sqrt(26e6 / 4) / fs)
    np.testing.assert_allclose(m.dynamic_load_ratio(force, fs), (force - fs) / fs)
    # sinusoidal load of amplitude 0.3 F_s: DLC = 0.3/sqrt(2)
    f_sin = fs * (1.0 + 0.3 * np.sin(2 * np.pi * np.arange(1000) / 100))
    assert float(m.dlc(f_sin, fs)) == pytest.approx(0.3 / np.sqrt(2), rel=1e-12)


def test_one_third_criteria():
    r = m.one_third_criteria(
        gap_rms=0.0058,
        wheel_force_rms=2000.0,
        stroke_rms=0.08,
        jumping_rms=0.01,
        static_load=30000.0,
        engage_length=0.06,
    )
    assert float(r.gap) == pytest.approx(0.0058 / (0.058 / 3))  # 0.3
    assert float(r.wheel_force) == pytest.approx(2000.0 / 10000.0)
    assert float(r.stroke) == pytest.approx(0.08 / (0.2 / 3))  # 1.2: criterion violated
    assert float(r.jumping) == pytest.approx(0.5)
    assert float(m.rms_ratio(jnp.array([3.0, -3.0]), 6.0)) == pytest.approx(0.5)


# ----------------------------------------------------------------------------- spectra
def test_periodogram_parseval_and_scipy():
    rng = np.random.default_rng(1)
    for n in (1000, 1001):
        x = rng.normal(size=n)
        f, p = m.periodogram(x, DT)
        fs_, ps = ss.periodogram(x, fs=1 / DT, window="boxcar", detrend=False)
        np.testing.assert_allclose(f, fs_, rtol=1e-12)
        np.testing.assert_allclose(p, ps, rtol=1e-10, atol=1e-16)
        assert float(jnp.sum(p) / (n * DT)) == pytest.approx(np.mean(x**2), rel=1e-12)


def test_welch_white_noise_flat_and_equal_to_scipy():
    rng = np.random.default_rng(2)
    sigma, n, nps = 0.7, 2**16, 256
    x = sigma * rng.normal(size=n)
    f, p = m.welch(x, DT, nps)
    fs_, ps = ss.welch(x, fs=1 / DT, nperseg=nps)
    np.testing.assert_allclose(f, fs_, rtol=1e-12)
    np.testing.assert_allclose(p, ps, rtol=1e-10)
    level = 2 * sigma**2 * DT  # one-sided white-noise density
    # ~511 Hann segments (50 % overlap): each bin has ~4 % scatter, the mean far less.
    # Bin 0 and 1 are depressed by the per-segment mean removal (Hann leakage of DC into bin 1).
    assert float(jnp.mean(p[2:-1])) == pytest.approx(level, rel=0.02)
    assert np.all(np.abs(np.asarray(p[2:-1]) / level - 1.0) < 0.2)
    f2, p2 = m.welch(x, DT, nps, overlap=0.0, window="boxcar")
    _, ps2 = ss.welch(x, fs=1 / DT, nperseg=nps, noverlap=0, window="boxcar")
    np.testing.assert_allclose(p2, ps2, rtol=1e-10, atol=1e-20)


def test_coherence_of_filtered_signal():
    rng = np.random.default_rng(3)
    x = rng.normal(size=2**14)
    y = ss.lfilter(*ss.butter(2, 50.0, fs=1 / DT), x)  # y = linear filter of x, no noise
    f, c = m.coherence(x, y, DT, 512)
    band = (f > 1.0) & (f < 100.0)
    assert float(jnp.min(c[band])) > 0.99
    _, cs = ss.coherence(x, y, fs=1 / DT, nperseg=512)
    np.testing.assert_allclose(c, cs, rtol=1e-8, atol=1e-12)
    # independent noise: low coherence
    _, c0 = m.coherence(x, rng.normal(size=x.size), DT, 512)
    assert float(jnp.mean(c0)) < 0.05


def test_band_average_by_hand():
    f = jnp.arange(10.0)
    p = 2.0 * f
    out = m.band_average(f, p, [0.0, 2.0, 5.0, 9.5, 20.0])
    np.testing.assert_allclose(out[:3], [1.0, 6.0, 14.0])  # means of {0,2}, {4,6,8}, 2*{5..9}
    assert np.isnan(float(out[3]))  # no frequency in [9.5, 20)


# ----------------------------------------------------------------------------- JAX transforms
def _metric_fns():
    return {
        "rms": lambda a: m.rms(a, discard=100),
        "wk_weighted_rms": lambda a: m.wk_weighted_rms(a, DT, discard=100),
        "absorbed_power": lambda a: m.absorbed_power(a, DT, discard=100),
        "dlc": lambda a: m.dlc(1e4 + 1e3 * a, 1e4, discard=100),
        "cap_last": lambda a: m.cap(m.absorbed_power_series(a, DT), DT)[-1],
        "welch_sum": lambda a: jnp.sum(m.welch(a, DT, 256)[1]),
        "std": lambda a: m.std(a),
    }


@pytest.mark.parametrize("name", list(_metric_fns()))
def test_jit_and_vmap_invariance(name):
    fn = _metric_fns()[name]
    rng = np.random.default_rng(4)
    xs = jnp.asarray(rng.normal(size=(3, 2048)))
    eager = np.array([float(fn(x)) for x in xs])
    jitted = jax.jit(fn)
    np.testing.assert_allclose([float(jitted(x)) for x in xs], eager, rtol=1e-12)
    np.testing.assert_allclose(jax.vmap(fn)(xs), eager, rtol=1e-12)
    assert jitted._cache_size() == 1  # no recompilation across calls of the same shape


@pytest.mark.parametrize("name", ["wk_weighted_rms", "absorbed_power"])
def test_grad_matches_central_differences(name):
    fn = _metric_fns()[name]
    rng = np.random.default_rng(5)
    base = jnp.asarray(rng.normal(size=4096))
    shape = jnp.asarray(_sine(5.0, 1.0, 4096))
    direction = jnp.asarray(rng.normal(size=4096))

    def g(theta):  # a design parameter scaling one component of the signal
        return fn(base + theta * shape)

    theta, h = 0.8, 1e-5
    dg = float(jax.grad(g)(theta))
    fd = (float(g(theta + h)) - float(g(theta - h))) / (2 * h)
    assert np.isfinite(dg)
    assert dg == pytest.approx(fd, rel=1e-5)
    # full gradient w.r.t. the signal, along a random direction
    grad_x = jax.grad(fn)(base)
    dd = float(jnp.vdot(grad_x, direction))
    fd2 = (float(fn(base + h * direction)) - float(fn(base - h * direction))) / (2 * h)
    assert dd == pytest.approx(fd2, rel=1e-5)


def test_grad_finite_at_zero_signal():
    z = jnp.zeros(512)
    for fn in (lambda a: m.rms(a), lambda a: m.wk_weighted_rms(a, DT), lambda a: m.std(a)):
        assert np.all(np.isfinite(np.asarray(jax.grad(fn)(z))))


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: m.wk_weighted_rms(np.ones(64), 0.0), "dt"),
        (lambda: m.absorbed_power(np.ones(64), -1e-3), "dt"),
        (lambda: m.wk_filter(np.ones(64), float("nan")), "dt"),
        (lambda: m.cap(np.ones(64), 0.0), "dt"),
        (lambda: m.welch(np.ones(64), -1.0, 16), "dt"),
        (lambda: m.periodogram(np.ones(64), 0.0), "dt"),
        (lambda: m.dlc(np.ones(64), 0.0), "static_load"),
        (lambda: m.dynamic_load_ratio(np.ones(64), -5.0), "static_load"),
        (lambda: m.rms_ratio(np.ones(64), -1.0), "criterion"),
        (lambda: m.one_third_ratio(1.0, 0.0), "limit"),
        (
            lambda: m.one_third_criteria(1, 1, 1, 1, static_load=1.0, engage_length=-1.0),
            "engage_length",
        ),
        (lambda: m.rcap(1.0, 0.0), "cap_max"),
        (lambda: m.rms(np.ones(64), discard=64), "discard"),
        (lambda: m.rms(np.ones(64), discard=-1), "discard"),
        (lambda: m.welch(np.ones(64), DT, 128), "nperseg"),
        (lambda: m.welch(np.ones(64), DT, 16, overlap=1.0), "overlap"),
        (lambda: m.welch(np.ones(64), DT, 16, window="hamming"), "window"),
        (lambda: m.rms(np.ones((2, 64))), "x"),
        (lambda: m.band_average(np.arange(4.0), np.ones(4), [1.0, 0.5]), "edges"),
    ],
)
def test_bad_inputs_raise_naming_the_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()
