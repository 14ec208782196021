"""Tests of trackjax.road: ISO 8608 spectra, random profiles, obstacles, measured profiles,
wheel delays, and boundary validation."""

import dataclasses
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import lax
from scipy.signal import welch

from trackjax import road

# ---------------------------------------------------------------- ISO 8608 constants, PSD


def test_iso8608_classes_differ_by_factor_4():
    gq = [road.iso8608_gq0(c) for c in "ABCDEFGH"]
    assert gq[0] == pytest.approx(16e-6, rel=1e-15)
    assert gq[-1] == pytest.approx(262144e-6, rel=1e-15)
    np.testing.assert_allclose(np.array(gq[1:]) / np.array(gq[:-1]), 4.0, rtol=1e-15)
    assert road.ISO8608_GQ0 == dict(zip("ABCDEFGH", gq, strict=True))
    assert road.ISO8608_N0 == 0.1


def test_iso8608_psd_formula():
    # Gd(n0) at n0; slope -w on log-log axes
    assert float(road.iso8608_psd(0.1, "C")) == pytest.approx(256e-6, rel=1e-13)
    n = jnp.array([0.05, 0.2, 1.0])
    np.testing.assert_allclose(road.iso8608_psd(n, "C"), 256e-6 * (n / 0.1) ** -2.0, rtol=1e-13)
    np.testing.assert_allclose(
        road.iso8608_psd(n, "B", waviness=3.0), 64e-6 * (n / 0.1) ** -3.0, rtol=1e-13
    )


def test_profiles_scale_with_class_as_sqrt_gq0():
    key = jax.random.key(3)
    for gen in (
        lambda c: road.profile_filtered_noise(key, c, 10.0, 50.0, 0.1),
        lambda c: road.profile_spectral(key, c, 50.0, 0.1),
    ):
        np.testing.assert_allclose(gen("D"), 2.0 * gen("C"), rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------- PSD acceptance criterion

_L, _DX, _SPEED = 4096.0, 0.025, 20.0
_EDGES = np.geomspace(0.05, 2.0, 17)  # 16 log-spaced bands (about 1/3 octave) over 0.05..2


def _band_errors(z, road_class):
    """Relative error of the key-averaged Welch PSD against E1, per log-spaced band.

    Both the estimate and the reference are averaged over the same Welch frequencies of
    each band. Hann segments of 16384 samples (409.6 m, 0.0024 cycles/m bins, 20 bins below
    the lowest band edge) keep the window bias far below 1 %; 64 profiles of 4096 m give
    a relative standard error of about 1.7 % in the lowest (narrowest) band.
    """
    n, p = welch(np.asarray(z), fs=1.0 / _DX, nperseg=16384, axis=-1)
    n, p = n[1:], p.mean(axis=0)[1:]  # drop n = 0
    gd = np.asarray(road.iso8608_psd(n, road_class))
    errors = []
    for lo, hi in zip(_EDGES[:-1], _EDGES[1:], strict=True):
        sel = (n >= lo) & (n < hi)
        assert sel.sum() >= 5
        errors.append(p[sel].mean() / gd[sel].mean() - 1.0)
    return np.array(errors)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["filtered_noise", "spectral"])
def test_generated_psd_matches_iso8608_within_10_percent(method):
    """Acceptance criterion: +-10 % in every band over 0.05-2 cycles/m.

    Known deterministic deviations, all well inside the tolerance: filtered noise is flat
    below f0/v = 0.0031 cycles/m (-0.4 % at 0.05) and aliased (+0.8 % at 2 cycles/m with
    dx = 0.025 m, module doc E3); spectral synthesis has none. Observed worst band
    (keys split from key(0)): about 2 % (filtered noise) and 0.6 % (spectral).
    """
    keys = jax.random.split(jax.random.key(0), 64)
    if method == "filtered_noise":
        gen = lambda k: road.profile_filtered_noise(k, "C", _SPEED, _L, _DX)
    else:
        gen = lambda k: road.profile_spectral(k, "C", _L, _DX)
    z = jax.jit(jax.vmap(gen))(keys)
    assert z.shape == (64, round(_L / _DX) + 1)
    errors = _band_errors(z, "C")
    assert np.max(np.abs(errors)) < 0.10, np.round(100 * errors, 2)


# ---------------------------------------------------------------- filtered noise (E2, E3)


def test_filtered_noise_is_stationary_ou_with_exact_step():
    """Variance sigma^2 = pi n0^2 Gq v/(2 f0) at the first and later samples (no transient)
    and lag-1 correlation exp(-2 pi f0 dx/v), even for a step as coarse as 0.9 time
    constants (where Euler-Maruyama would be badly off). 8192 keys: standard error of the
    variance 1.6 %, of the correlation 0.008."""
    speed, dx, f0 = 10.0, 12.0, 0.0628
    keys = jax.random.split(jax.random.key(11), 8192)
    z = jax.jit(jax.vmap(lambda k: road.profile_filtered_noise(k, "E", speed, 24.0, dx)))(keys)
    z = np.asarray(z)
    var = math.pi * 0.1**2 * road.iso8608_gq0("E") * speed / (2 * f0)
    np.testing.assert_allclose(np.mean(z**2, axis=0), var, rtol=0.07)
    phi = math.exp(-2 * math.pi * f0 * dx / speed)
    rho = np.mean(z[:, 0] * z[:, 1]) / np.sqrt(np.mean(z[:, 0] ** 2) * np.mean(z[:, 1] ** 2))
    assert rho == pytest.approx(phi, abs=0.04)


# ---------------------------------------------------------------- spectral synthesis (E4)


def test_spectral_variance_is_exact_sum_of_components():
    """Without the Nyquist bin each realisation has variance exactly sum Gd(n_i) dn
    (Parseval over one period), and the profile is periodic and zero-mean."""
    length, dx, n_min, n_max = 200.0, 0.1, 0.05, 3.0
    z = road.profile_spectral(jax.random.key(5), "D", length, dx, n_min=n_min, n_max=n_max)
    n = np.arange(1, 1001) / length
    n = n[(n >= n_min) & (n <= n_max)]
    expected = float(np.sum(road.iso8608_psd(n, "D")) / length)
    assert z[-1] == z[0]
    assert float(jnp.mean(z[:-1])) == pytest.approx(0.0, abs=1e-15)
    assert float(jnp.mean(z[:-1] ** 2)) == pytest.approx(expected, rel=1e-12)


def test_spectral_single_component_is_a_cosine():
    length, dx = 100.0, 0.1
    x = dx * np.arange(1001)
    z = np.asarray(road.profile_spectral(jax.random.key(2), "C", length, dx, 0.5, 0.5))
    amp = math.sqrt(2 * float(road.iso8608_psd(0.5, "C")) / length)
    phase = np.angle(np.sum(z[:-1] * np.exp(-2j * np.pi * 0.5 * x[:-1])))
    np.testing.assert_allclose(z, amp * np.cos(2 * np.pi * 0.5 * x + phase), atol=1e-14)
    # Nyquist bin: A cos(phi) (-1)^k
    zn = np.asarray(road.profile_spectral(jax.random.key(2), "C", length, dx, 5.0, None))
    alt = zn * (-1.0) ** np.arange(1001)
    assert np.ptp(alt[:-1]) < 1e-15
    assert abs(alt[0]) <= math.sqrt(2 * float(road.iso8608_psd(5.0, "C")) / length)


# ---------------------------------------------------------------- jit / vmap / keys


@pytest.mark.parametrize(
    "gen",
    [
        lambda k: road.profile_filtered_noise(k, "C", 11.1, 30.0, 0.05),
        lambda k: road.profile_spectral(k, "C", 30.0, 0.05),
    ],
    ids=["filtered_noise", "spectral"],
)
def test_vmap_loop_jit_and_keys(gen):
    keys = jax.random.split(jax.random.key(7), 4)
    batched = jax.jit(jax.vmap(gen))(keys)
    looped = jnp.stack([gen(k) for k in keys])
    np.testing.assert_allclose(batched, looped, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(jax.jit(gen)(keys[0]), gen(keys[0]), rtol=1e-12, atol=1e-15)
    assert batched.shape == (4, 601)
    for i in range(4):
        for j in range(i):
            assert not np.allclose(batched[i], batched[j])
    np.testing.assert_array_equal(gen(keys[1]), gen(keys[1]))


def test_filtered_noise_gradient_wrt_speed_is_finite_and_matches_fd():
    key = jax.random.key(1)
    f = lambda v: jnp.sum(road.profile_filtered_noise(key, "C", v, 20.0, 0.1) ** 2)
    g = jax.grad(f)(10.0)
    h = 1e-4
    fd = (f(10.0 + h) - f(10.0 - h)) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-5)


# ---------------------------------------------------------------- deterministic profiles


def test_sinusoid_geometry():
    length, dx, lam, amp, xs = 20.0, 0.01, 4.0, 0.05, 2.0
    x = dx * np.arange(2001)
    z = np.asarray(road.sinusoid_profile(length, dx, lam, amp, x_start=xs))
    assert z.shape == (2001,)
    assert np.all(z[x < xs - 1e-9] == 0.0)
    assert z.max() == pytest.approx(amp, rel=1e-12)
    assert z.min() == pytest.approx(-amp, rel=1e-12)
    on = x >= xs - 1e-9
    np.testing.assert_allclose(z[on], amp * np.sin(2 * np.pi * (x[on] - xs) / lam), atol=1e-14)
    rising = np.flatnonzero((z[:-1] <= 0) & (z[1:] > 0) & on[:-1])
    np.testing.assert_allclose(np.diff(x[rising]), lam, atol=dx)


def test_triangular_obstacle_geometry():
    length, dx, pos = 3.0, 0.001, 1.0
    x = dx * np.arange(3001)
    z = np.asarray(road.triangular_obstacle_profile(length, dx, pos))
    assert z.max() == pytest.approx(0.071, rel=1e-9)  # apex on a grid node
    assert x[np.argmax(z)] == pytest.approx(pos + 0.071, abs=dx / 2)
    nz = np.flatnonzero(z > 1e-12)
    assert (nz[-1] - nz[0] + 2) * dx == pytest.approx(0.142, abs=dx)  # base width
    assert np.all(z >= 0) and np.all(z[x < pos] == 0) and np.all(z[x > pos + 0.142 + dx] == 0)
    assert np.diff(z)[nz[0] + 5] / dx == pytest.approx(1.0, rel=1e-6)  # slope 2h/b
    assert np.trapezoid(z, x) == pytest.approx(0.5 * 0.142 * 0.071, rel=1e-4)
    # smooth corners: apex lowered by 4 ln2 h s / b, exact triangle as s -> 0
    s = 1e-3
    zs = np.asarray(road.triangular_obstacle_profile(length, dx, pos, smooth=s))
    assert zs.max() == pytest.approx(0.071 - 4 * math.log(2) * 0.071 * s / 0.142, rel=1e-6)
    zt = np.asarray(road.triangular_obstacle_profile(length, dx, pos, smooth=1e-9))
    np.testing.assert_allclose(zt, z, atol=1e-7)
    g = jax.grad(lambda h: road.triangular_obstacle_profile(length, dx, pos, height=h).sum())
    assert float(g(0.05)) == pytest.approx(float(z.sum()) / 0.071, rel=1e-9)


# ---------------------------------------------------------------- wheel inputs (E7)


def test_following_wheel_delay_is_exact():
    """Dyadic numbers make every operation exact, so q_i(t_j) == q_0(t_j - d_i/v) bitwise:
    d_i/v = m_i * dt/2 with m = (0, 12, 40)."""
    dx, speed, dt, n = 0.125, 4.0, 0.0625, 200
    z = road.profile_spectral(jax.random.key(9), "D", 80.0, dx)
    offsets = [0.0, 1.5, 5.0]
    ri = road.wheel_inputs(z, dx, speed, dt, n, offsets=offsets)
    assert ri.q.shape == ri.qdot.shape == (2 * n + 1, 3)
    for i, d in enumerate(offsets[1:], start=1):
        m = round(d / speed / (dt / 2))
        np.testing.assert_array_equal(ri.q[m:, i], ri.q[:-m, 0])
        np.testing.assert_array_equal(ri.qdot[m:, i], ri.qdot[:-m, 0])
    # the last wheel starts at x = 0 by default
    assert ri.q[0, 2] == z[0]


def test_following_wheel_delay_generic_numbers():
    dx, speed, dt, n = 0.02, 11.1, 0.001, 2000
    z = road.profile_filtered_noise(jax.random.key(4), "C", speed, 40.0, dx)
    m = 37
    d = m * speed * dt / 2
    ri = road.wheel_inputs(z, dx, speed, dt, n, offsets=[0.0, d])
    np.testing.assert_allclose(ri.q[m:, 1], ri.q[:-m, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ri.qdot[m:, 1], ri.qdot[:-m, 0], rtol=0, atol=1e-9)


def test_wheel_inputs_values_on_sinusoid():
    """q = z(x_start + v t) exactly at grid nodes; qdot = v dz/dx to O(dx^2)."""
    dx, speed, dt, n, lam, amp = 0.01, 2.0, 0.005, 1000, 2.0, 0.03
    z = road.sinusoid_profile(20.0, dx, lam, amp)
    ri = road.wheel_inputs(z, dx, speed, dt, n, x_start=1.0)
    assert ri.q.shape == ri.qdot.shape == (2 * n + 1,)
    x = 1.0 + speed * 0.5 * dt * np.arange(2 * n + 1)
    k = 2 * np.pi / lam
    np.testing.assert_allclose(ri.q, amp * np.sin(k * x), atol=amp * (k * dx) ** 2 / 8 + 1e-15)
    np.testing.assert_allclose(ri.qdot, speed * amp * k * np.cos(k * x), atol=1e-4 * speed)
    # at the nodes qdot is the central difference exactly
    j = np.arange(0, 2 * n + 1, 4)  # x on nodes every 4 half-steps (2*dt*speed = 2*dx)
    kk = np.rint(x[j] / dx).astype(int)
    zn = np.asarray(z)
    np.testing.assert_allclose(
        ri.qdot[j], speed * (zn[kk + 1] - zn[kk - 1]) / (2 * dx), rtol=1e-9, atol=1e-12
    )


def test_wheel_inputs_run_off_and_start():
    z = jnp.zeros(101)  # 10 m at dx = 0.1
    ri = road.wheel_inputs(z, 0.1, 2.0, 0.01, 500)  # reaches x = 10 m exactly
    assert ri.q.shape == (1001,)
    with pytest.raises(ValueError, match=r"length.*n_steps"):
        road.wheel_inputs(z, 0.1, 2.0, 0.01, 501)
    with pytest.raises(ValueError, match=r"length.*n_steps"):
        road.wheel_inputs(z, 0.1, 2.0, 0.01, 400, offsets=[0.0, 3.0])  # x_start = 3
    with pytest.raises(ValueError, match=r"x_start.*allowed range: \[3"):
        road.wheel_inputs(z, 0.1, 2.0, 0.01, 10, offsets=[0.0, 3.0], x_start=1.0)
    with pytest.raises(ValueError, match=r"offsets.*allowed range: \[0"):
        road.wheel_inputs(z, 0.1, 2.0, 0.01, 10, offsets=[0.0, -1.0])


def test_wheel_inputs_jit_and_vmap_over_keys():
    def run(key):
        z = road.profile_spectral(key, "C", 60.0, 0.05)
        return road.wheel_inputs(z, 0.05, 10.0, 0.01, 400, offsets=[0.0, 1.2, 2.4])

    keys = jax.random.split(jax.random.key(0), 3)
    batched = jax.jit(jax.vmap(run))(keys)
    assert batched.q.shape == (3, 801, 3)
    np.testing.assert_allclose(batched.q[1], run(keys[1]).q, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(batched.qdot[2], run(keys[2]).qdot, rtol=1e-12, atol=1e-13)


# ---------------------------------------------------------------- measured profiles


@pytest.mark.data
def test_load_shared_profiles(shared_data):
    folder = shared_data / "road_profiles"
    x, z = road.load_profile(folder / "sorel_iri_profile_1.txt")
    assert x.shape == z.shape == (2177,)
    assert x[0] == 478.0 and x[-1] == 1022.0
    np.testing.assert_allclose(np.diff(x), 0.25, atol=1e-9)
    assert z[0] == 583.137

    u, w = road.load_profile(folder / "belgian_block_centreline.csv")
    assert u.shape == w.shape == (1001,)
    assert u[-1] == pytest.approx(10.0)
    ur, wr = road.load_profile(folder / "belgian_block_centreline.csv", dx=0.05)
    assert ur.shape == (201,)
    np.testing.assert_allclose(wr[::2], w[::10], atol=1e-9)  # nodes shared with the file
    # 10 m only: repeat it for a 50 m run
    zr = road.repeat_profile(w - w[0], 5)
    assert zr.shape == (5005,)
    np.testing.assert_array_equal(zr[1001:2002], w - w[0])
    ri = road.wheel_inputs(zr, 0.01, 5.0, 0.001, 10000)
    assert ri.q.shape == (20001,)
    assert np.all(np.isfinite(ri.q)) and float(jnp.std(ri.q)) > 1e-3


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_small_files_and_resample(tmp_path):
    p = _write(tmp_path, "a.txt", "# comment\n0.0 1.0\n0.5 2.0\n\n1.0 4.0\n")
    x, z = road.load_profile(p)
    np.testing.assert_array_equal(x, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(z, [1.0, 2.0, 4.0])
    xr, zr = road.load_profile(p, dx=0.25)
    np.testing.assert_allclose(xr, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(zr, [1.0, 1.5, 2.0, 3.0, 4.0])
    q = _write(tmp_path, "b.csv", "u_m,z_m\n0,0.1\n0.1,0.2\n0.2,0.15\n")
    x, z = road.load_profile(q)
    np.testing.assert_allclose(x, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(z, [0.1, 0.2, 0.15])


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("nan.csv", "u_m,z_m\n0,0.1\n0.1,nan\n0.2,0.3\n", r"column 'z_m'.*row 1 \(line 3\)"),
        ("inf.csv", "u_m,z_m\n0,0.1\ninf,0.2\n", r"column 'u_m'.*row 1 \(line 3\)"),
        ("txt.csv", "u_m,z_m\n0,0.1\n0.1,abc\n", r"column 'z_m'.*'abc'.*row 1"),
        ("nan.txt", "0 0\n1 0\n2 NaN\n", r"column elevation \(column 2\).*row 2 \(line 3\)"),
        ("dec.txt", "0 0\n1 0\n0.5 0\n3 0\n", r"station.*decreases at row 2 \(line 3\)"),
        ("dup.csv", "u_m,z_m\n0,0\n1,0\n2,0\n2,1\n", r"station column 'u_m' repeats at row 3"),
        ("one.txt", "0 0\n1\n", r"row 1 \(line 2\) has 1 column"),
        ("short.txt", "0 0\n", r"1 data row"),
    ],
)
def test_load_profile_rejects_bad_files(tmp_path, name, text, match):
    with pytest.raises(ValueError, match=match):
        road.load_profile(_write(tmp_path, name, text))


def test_load_profile_rejects_bad_dx(tmp_path):
    p = _write(tmp_path, "a.txt", "0 0\n1 1\n")
    with pytest.raises(ValueError, match=r"dx.*allowed range: > 0"):
        road.load_profile(p, dx=0.0)
    with pytest.raises(ValueError, match=r"dx = 2.0 m is longer"):
        road.load_profile(p, dx=2.0)


# ---------------------------------------------------------------- boundary validation

_K = jax.random.key(0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: road.iso8608_gq0("Z"), r"road_class = 'Z'.*allowed: A, B, C, D, E, F, G, H"),
        (lambda: road.iso8608_psd(0.1, "c"), r"road_class = 'c'.*allowed: A"),
        (lambda: road.iso8608_psd(0.0, "C"), r"n = .*allowed range: > 0"),
        (lambda: road.iso8608_psd(0.1, "C", waviness=-1.0), r"waviness.*\(0, 5\]"),
        (lambda: road.profile_filtered_noise(_K, "X", 10.0, 10.0, 0.1), r"road_class"),
        (lambda: road.profile_filtered_noise(_K, "C", 0.0, 10.0, 0.1), r"speed.*> 0 m/s"),
        (lambda: road.profile_filtered_noise(_K, "C", -1.0, 10.0, 0.1), r"speed.*> 0 m/s"),
        (lambda: road.profile_filtered_noise(_K, "C", 10.0, 0.0, 0.1), r"length.*> 0 m"),
        (lambda: road.profile_filtered_noise(_K, "C", 10.0, 10.0, -0.1), r"dx.*> 0 m"),
        (lambda: road.profile_filtered_noise(_K, "C", 10.0, 10.0, 0.1, f0=0.0), r"f0.*> 0 Hz"),
        (lambda: road.profile_filtered_noise(_K, "C", 10.0, 0.1, 0.1), r"length.*>= 2\*dx"),
        (lambda: road.profile_spectral(_K, "C", 10.0, 0.0), r"dx.*> 0 m"),
        (lambda: road.profile_spectral(_K, "C", math.nan, 0.1), r"length.*> 0 m"),
        (lambda: road.profile_spectral(_K, "C", 10.0, 0.1, n_min=0.0), r"n_min.*> 0"),
        (lambda: road.profile_spectral(_K, "C", 10.0, 0.1, n_max=6.0), r"n_max.*\[0.011, 5\]"),
        (lambda: road.profile_spectral(_K, "C", 10.0, 0.1, waviness=0.0), r"waviness"),
        (lambda: road.sinusoid_profile(10.0, 0.1, 0.0, 0.01), r"wavelength.*> 0 m"),
        (lambda: road.sinusoid_profile(10.0, 0.1, 1.0, -0.01), r"amplitude.*\[0, inf\] m"),
        (lambda: road.sinusoid_profile(10.0, 0.1, 1.0, 0.01, x_start=11.0), r"x_start.*\[0, 10\]"),
        (lambda: road.sinusoid_profile(-1.0, 0.1, 1.0, 0.01), r"length.*> 0 m"),
        (lambda: road.triangular_obstacle_profile(5.0, 0.01, 1.0, height=-0.1), r"height.*\[0"),
        (lambda: road.triangular_obstacle_profile(5.0, 0.01, 1.0, base=0.0), r"base.*> 0 m"),
        (lambda: road.triangular_obstacle_profile(5.0, 0.01, 4.9), r"position.*\[0, 4.858\]"),
        (lambda: road.triangular_obstacle_profile(5.0, 0.01, 1.0, smooth=-1.0), r"smooth.*\[0"),
        (lambda: road.wheel_inputs(jnp.zeros(11), 0.1, 0.0, 0.01, 5), r"speed.*> 0 m/s"),
        (lambda: road.wheel_inputs(jnp.zeros(11), 0.0, 1.0, 0.01, 5), r"dx.*> 0 m"),
        (lambda: road.wheel_inputs(jnp.zeros(11), 0.1, 1.0, 0.0, 5), r"dt.*> 0 s"),
        (lambda: road.wheel_inputs(jnp.zeros(11), 0.1, 1.0, 0.01, 0), r"n_steps.*integer >= 1"),
        (lambda: road.wheel_inputs(jnp.zeros(11), 0.1, 1.0, 0.01, 2.5), r"n_steps.*integer"),
        (lambda: road.wheel_inputs(jnp.zeros((3, 3)), 0.1, 1.0, 0.01, 5), r"z has shape"),
        (lambda: road.repeat_profile(jnp.zeros(5), 0), r"n = 0.*> 0"),
        (lambda: road.repeat_profile(jnp.zeros(5), 1.5), r"n = 1.5.*integer"),
    ],
)
def test_bad_inputs_name_the_field(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# ---------------------------------------------------------------- quarter-car road (E8, E9)

_LC = 0.477  # seed003_truck's tyre contact length [m]


def test_contact_weights_are_the_moving_average_of_the_linear_profile():
    """E8 at the nodes equals (1/l_c) int z_lin over the footprint, integrated densely
    (trapezoid on 2e5 points per metre: error ~1e-10 of the profile's scale), for a
    footprint shorter than, equal to a multiple of, and longer than dx."""
    dx = 0.05
    z = np.asarray(road.profile_spectral(jax.random.key(8), "D", 20.0, dx))
    x = dx * np.arange(z.size)
    for lc in (0.03, 0.1, _LC, 1.3):
        w = road._contact_weights(lc, dx)
        big_j = (w.size - 1) // 2
        assert w.sum() == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(w, w[::-1], rtol=0, atol=1e-16)
        zc = np.asarray(road._contact_filter(jnp.asarray(z), jnp.asarray(w)))
        for k in (big_j + 3, big_j + 117, z.size - big_j - 5):
            s = np.linspace(x[k] - lc / 2, x[k] + lc / 2, int(2e5 * lc) + 1)
            ref = np.trapezoid(np.interp(s, x, z), s) / lc
            assert zc[k - big_j] == pytest.approx(ref, abs=1e-9 * np.abs(z).max())
    np.testing.assert_array_equal(road._contact_weights(0.0, dx), [1.0])


def test_contact_filter_gain_formula():
    """W(n) = sum_k H(n + k/dx) sinc^2(pi (n + k/dx) dx) (E8; the alias sum truncated at
    |k| <= 4000, remainder < 1e-10) and W -> sinc(pi n l_c) as dx -> 0."""
    dx = 0.05
    n = np.array([0.0, 0.3, 1.0, 2.0, 2.0964, 5.0, 9.9])
    k = np.arange(-4000, 4001)[:, None]
    nk = n[None, :] + k / dx
    alias = np.sum(np.sinc(nk * _LC) * np.sinc(nk * dx) ** 2, axis=0)
    np.testing.assert_allclose(road.contact_filter_gain(n, _LC, dx), alias, rtol=0, atol=1e-9)
    np.testing.assert_allclose(road.contact_filter_gain(n, _LC, 1e-4),
                               road.contact_filter_gain(n, _LC), rtol=0, atol=1e-6)
    assert road.contact_filter_gain(1 / _LC, _LC) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(road.contact_filter_gain(n, 0.0, dx), 1.0, rtol=1e-15)


_QC_EDGES = np.geomspace(0.05, 1.5, 13)  # 12 bands of about 0.4 octave, below the sinc zero


@pytest.mark.slow
@pytest.mark.parametrize("method", ["filtered_noise", "spectral"])
def test_filtered_road_psd_is_iso_times_sinc_squared(method):
    """The road the quarter car sees (quarter_car_road, fixed grid, l_c = 0.477 m) has the
    PSD Gd(n) sinc^2(pi n l_c) within 6 % in every band over 0.05-1.5 cycles/m (the
    first zero is at 2.1), and the exact PSD of its node sequence within 5 %.

    The run is node-aligned (v dt/2 = dx), so q is the filtered nodes. Exact PSD:
    |W(n)|^2 times the AR(1) PSD of E3 (filtered noise) or times Gd (spectral). Its
    deterministic deviation from Gd sinc^2 (band averages) is about sinc^2(pi n dx)
    (filtered noise: E3's aliasing cancels one of the two interpolation factors) or
    sinc^4 (spectral): at most -1.3 % / -2.6 % in the top band. Welch (Hann, 16384
    samples = 819 m) over 64 profiles of 4096 m: relative standard error about 2 % in the
    lowest band. Observed worst band (keys from key(0)): 1.9 % / 0.6 % against the exact
    PSD, 1.9 % / 2.7 % against Gd sinc^2 (filtered noise / spectral).
    """
    dx, speed = road.ROAD_DX, 20.0
    dt = 2 * dx / speed
    keys = jax.random.split(jax.random.key(0), 64)
    gen = jax.jit(jax.vmap(lambda k: road.quarter_car_road(
        k, "C", speed, 4096.0 / speed, dt, contact_length=_LC, method=method).q))
    q = np.asarray(gen(keys))
    n, p = welch(q, fs=1.0 / dx, nperseg=16384, axis=-1)
    n, p = n[1:], p.mean(axis=0)[1:]
    gd = np.asarray(road.iso8608_psd(n, "C"))
    w2 = road.contact_filter_gain(n, _LC, dx) ** 2
    if method == "filtered_noise":
        f0, sigma2 = 0.0628, math.pi * 0.01 * road.iso8608_gq0("C") * speed / (2 * 0.0628)
        phi = math.exp(-2 * math.pi * f0 * dx / speed)
        exact = 2 * dx * sigma2 * (1 - phi**2) / np.abs(1 - phi * np.exp(-2j * np.pi * n * dx)) ** 2
    else:
        exact = gd
    exact = w2 * exact
    target = gd * road.contact_filter_gain(n, _LC) ** 2
    err_exact, err_iso = [], []
    for lo, hi in zip(_QC_EDGES[:-1], _QC_EDGES[1:], strict=True):
        sel = (n >= lo) & (n < hi)
        assert sel.sum() >= 10
        err_exact.append(p[sel].mean() / exact[sel].mean() - 1.0)
        err_iso.append(p[sel].mean() / target[sel].mean() - 1.0)
    err_exact, err_iso = np.array(err_exact), np.array(err_iso)
    assert np.max(np.abs(err_exact)) < 0.05, np.round(100 * err_exact, 2)
    assert np.max(np.abs(err_iso)) < 0.06, np.round(100 * err_iso, 2)


def test_fixed_road_does_not_depend_on_dt():
    """Same key at dt = 1 ms and 0.5 ms: q(t), qdot(t) agree at the common times to
    rounding (1e-12 of their scale: the road is interpolated in x, E7, so both runs
    evaluate the same functions of t), and the in-between 0.5 ms samples are within the
    linear-interpolation bound of the 1 ms samples: a piecewise-linear function with a
    kink of slope jump J inside an interval of length h deviates from the chord by at
    most h J/4 (h = v dt/2 = 5.1 mm < dx: at most one node per interval; 37 km/h, so
    that the nodes do not fall on the 1 ms grid). The half-step grid, for contrast, is a
    different road at each dt."""
    speed, dur, key = 37 / 3.6, 3.0, jax.random.key(12)
    a = road.quarter_car_road(key, "C", speed, dur, 1e-3, contact_length=_LC)
    b = road.quarter_car_road(key, "C", speed, dur, 5e-4, contact_length=_LC)
    for u, v in ((a.q, b.q), (a.qdot, b.qdot)):
        scale = float(jnp.max(jnp.abs(u)))
        np.testing.assert_allclose(u, v[::2], rtol=0, atol=1e-12 * scale)
    # nodes of the filtered profile from a node-aligned run (v dt/2 = dx, same key)
    dx = road.ROAD_DX
    nodes = road.quarter_car_road(key, "C", speed, dur, 2 * dx / speed, contact_length=_LC)
    slope = np.gradient(np.asarray(nodes.q), dx)
    h = speed * 1e-3 / 2
    for u, v, y in ((a.q, b.q, np.asarray(nodes.q)), (a.qdot, b.qdot, speed * slope)):
        jump = np.max(np.abs(np.diff(y, 2))) / dx  # slope jumps of the piecewise-linear y(x)
        mid = 0.5 * (np.asarray(u)[:-1] + np.asarray(u)[1:])
        dev = np.abs(np.asarray(v)[1::2] - mid)
        assert dev.max() <= h * jump / 4 * (1 + 1e-9)
        assert dev.max() > 0.05 * h * jump / 4  # the bound is not vacuous
    with pytest.warns(road.StepDependentRoadWarning):
        la = road.quarter_car_road(key, "C", speed, dur, 1e-3, contact_length=_LC,
                                   grid="half_step")
        lb = road.quarter_car_road(key, "C", speed, dur, 5e-4, contact_length=_LC,
                                   grid="half_step")
    assert float(jnp.max(jnp.abs(la.q - lb.q[::2]))) > 1e-3  # not the same road


def test_half_step_grid_is_the_unfiltered_half_step_road_bit_for_bit():
    """grid="half_step" = E3/E4 at dx = v dt/2 fed by wheel_inputs, no E8 (composed here
    from the profile generators); it warns when the tyre is damped (or unknown), not when
    c_t = 0."""
    speed, dur, dt = 40 / 3.6, 2.0, 1e-3
    keys = jax.random.split(jax.random.key(4), 3)
    dx = 0.5 * speed * dt
    n = int(round(dur / dt))

    def direct(k, method):
        if method == "filtered_noise":
            z = road.profile_filtered_noise(k, "C", speed, speed * dur + dx, dx)
        else:
            z = road.profile_spectral(k, "C", speed * dur + dx, dx)
        return road.wheel_inputs(z, dx, speed, dt, n)

    for method in road.ROAD_METHODS:
        for k in keys:
            with pytest.warns(road.StepDependentRoadWarning, match="half_step"):
                new = road.quarter_car_road(k, "C", speed, dur, dt, contact_length=_LC,
                                            method=method, grid="half_step",
                                            tire_damping=2100.0)
            ref = direct(k, method)
            np.testing.assert_array_equal(new.q, ref.q)
            np.testing.assert_array_equal(new.qdot, ref.qdot)
    with warnings.catch_warnings():
        warnings.simplefilter("error", road.StepDependentRoadWarning)
        road.quarter_car_road(keys[0], "C", speed, dur, dt, contact_length=0.0,
                              grid="half_step", tire_damping=0.0)
        road.quarter_car_road(keys[0], "C", speed, dur, dt, contact_length=_LC)


def test_half_step_monte_carlo_equals_its_composition():
    """quarter_car_monte_carlo(road_grid="half_step") = the half-step road (composed as in
    the test above) + simulate + the metrics, jit(vmap) over the same keys, bit for bit."""
    from trackjax.metrics import absorbed_power, dlc, rms, wk_weighted_rms
    from trackjax.montecarlo import quarter_car_monte_carlo
    from trackjax.simulate import simulate
    from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

    p = quarter_car_preset("seed003_truck", strut="model1")
    speed, dur, dt, settle = 40 / 3.6, 3.0, 1e-3, 1.0

    def composed(params, key):
        n = int(round(dur / dt))
        dx = 0.5 * speed * dt
        z = road.profile_filtered_noise(key, "C", speed, speed * dur + dx, dx)
        out = simulate(QuarterCar(), params, road.wheel_inputs(z, dx, speed, dt, n), dt,
                       outputs=("tire_force", "body_acc", "stroke_dyn")).out
        k0 = int(round(settle / dt))
        acc = out["body_acc"][k0:]
        return {"dlc": dlc(out["tire_force"][k0:], params.static_load()),
                "body_acc_rms": rms(acc), "body_acc_wk_rms": wk_weighted_rms(acc, dt),
                "absorbed_power": absorbed_power(acc, dt),
                "stroke_rms": rms(out["stroke_dyn"][k0:]),
                "tire_force_min": jnp.min(out["tire_force"][k0:])}

    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    ref = jax.jit(jax.vmap(composed, in_axes=(None, 0)))(p, keys)
    with pytest.warns(road.StepDependentRoadWarning):
        new = quarter_car_monte_carlo(p, "C", speed, 3, duration=dur, dt=dt, settle=settle,
                                      road_grid="half_step")
    assert set(new) == set(ref) | {"lift_off_fraction"}  # the one metric not composed here
    for k in ref:
        np.testing.assert_array_equal(new[k], np.asarray(ref[k]), err_msg=k)


@pytest.mark.slow
def test_monte_carlo_converges_in_dt_on_the_fixed_road():
    """Model-1 strut, class C, 40 km/h, 4 seeds x 10 s: DLC and body-acceleration RMS at
    dt = 0.5 and 0.25 ms agree within 1 % (same roads: the fixed-grid road does not depend on dt;
    what is left is RK4's own error on a road with kinks every dx/v = 4.5 ms; observed
    about 1e-5 for every metric)."""
    from trackjax.montecarlo import quarter_car_monte_carlo
    from trackjax.vehicles.quarter_car import quarter_car_preset

    p = quarter_car_preset("seed003_truck", strut="model1")
    res = {dt: quarter_car_monte_carlo(p, "C", 40 / 3.6, 4, duration=10.0, dt=dt, settle=2.0)
           for dt in (5e-4, 2.5e-4)}
    for k in ("dlc", "body_acc_rms"):
        a, b = float(np.mean(res[5e-4][k])), float(np.mean(res[2.5e-4][k]))
        assert a == pytest.approx(b, rel=0.01), (k, a, b)
        assert b > 0


def _stream_vs_grid(key, lc, n_steps, dt=1e-3, speed=40 / 3.6):
    stream = road.filtered_noise_stream(key, "D", speed, dt, n_steps, contact_length=lc)
    z, dx = road.filtered_noise_stream_profile(key, "D", speed, dt, n_steps, contact_length=lc)
    return stream, road.wheel_inputs(z, dx, speed, dt, n_steps, x_start=dx)


@pytest.mark.parametrize("lc", [0.0, _LC])
def test_contact_filtered_stream_equals_its_profile(lc):
    """The streamed road (fixed dx, contact filter) gives the same run as the stored
    inputs built from filtered_noise_stream_profile: tyre force within 1e-11 of its
    scale, and the same gradient (rel 1e-8) with checkpointing."""
    from trackjax.simulate import simulate
    from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

    dt, n = 1e-3, 600
    stream, grid = _stream_vs_grid(jax.random.PRNGKey(7), lc, n, dt)
    base = quarter_car_preset(strut="model1")
    kw = dict(outputs=("tire_force",), running=("tire_force",), running_from=100)
    a = simulate(QuarterCar(), base, stream, dt, **kw)
    b = simulate(QuarterCar(), base, grid, dt, **kw)
    scale = float(jnp.max(jnp.abs(b.out["tire_force"])))
    np.testing.assert_allclose(a.out["tire_force"], b.out["tire_force"], atol=1e-11 * scale)
    if lc != _LC:
        return

    def var(p0, u, chunk):
        p = dataclasses.replace(base, strut=dataclasses.replace(base.strut, p0=p0))
        s = simulate(QuarterCar(), p, u, dt, outputs=(), running=("tire_force",),
                     running_from=50, checkpoint_chunk=chunk)
        return s.stats["tire_force"]["var"]

    g_stream = float(jax.grad(var)(base.strut.p0, stream, 24))
    g_grid = float(jax.grad(var)(base.strut.p0, grid, None))
    assert np.isfinite(g_stream) and g_stream != 0.0
    assert g_stream == pytest.approx(g_grid, rel=1e-8)


def test_stream_with_traced_speed_has_the_fd_gradient_and_vmaps():
    """Speed may be traced in filtered_noise_stream (as before): grad of a functional of
    the streamed q, qdot matches central differences (rel 1e-5); vmap over keys."""
    dt, n = 1e-3, 200

    def f(v, key=jax.random.PRNGKey(2)):
        s = road.filtered_noise_stream(key, "C", v, dt, n, contact_length=_LC)

        def body(g, j):
            g = s.advance(g, j)
            u = s.emit(g)
            return g, u.q**2 + 1e-3 * u.qdot**2

        return jnp.sum(lax.scan(body, s.state, jnp.arange(1, 2 * n + 1))[1])

    # 11.3 m/s: no sample time falls on a node (at 11 m/s every 100th does, and f has
    # kinks there, where the one-sided AD derivative and the central difference differ)
    v0, h = 11.3, 1e-5
    g = float(jax.grad(f)(v0))
    fd = (float(f(v0 + h)) - float(f(v0 - h))) / (2 * h)
    assert np.isfinite(g) and g == pytest.approx(fd, rel=1e-5)
    keys = jax.random.split(jax.random.key(1), 3)
    out = jax.vmap(lambda k: f(v0, k))(keys)
    np.testing.assert_allclose(out[1], f(v0, keys[1]), rtol=1e-12)


def test_quarter_car_road_jit_vmap_and_shape():
    keys = jax.random.split(jax.random.key(5), 3)
    run = lambda k: road.quarter_car_road(k, "C", 15.0, 2.0, 1e-3, contact_length=_LC,
                                          method="spectral")
    batched = jax.jit(jax.vmap(run))(keys)
    assert batched.q.shape == batched.qdot.shape == (3, 4001)
    np.testing.assert_allclose(batched.q[2], run(keys[2]).q, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(batched.qdot[1], run(keys[1]).qdot, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: road.quarter_car_road(_K, "C", 10.0, 1.0, 1e-3, contact_length=-0.1),
         r"contact_length = -0.1 m.*>= 0"),
        (lambda: road.quarter_car_road(_K, "C", 10.0, 1.0, 1e-3, contact_length=0.4, dx=0.0),
         r"dx = 0.0 m.*> 0"),
        (lambda: road.quarter_car_road(_K, "C", 10.0, 1.0, 1e-3, contact_length=0.4,
                                       grid="coarse"), r"grid = 'coarse'.*fixed, half_step"),
        (lambda: road.quarter_car_road(_K, "C", 10.0, 1.0, 1e-3, contact_length=0.4,
                                       method="x"), r"method = 'x'.*filtered_noise, spectral"),
        (lambda: road.quarter_car_road(_K, "C", 10.0, 1e-4, 1e-3, contact_length=0.4),
         r"duration.*0 steps"),
        (lambda: road.filtered_noise_stream(_K, "C", 20.0, 6e-3, 10),
         r"dt = 0.006 s.*v dt/2 = 0.06.*more than dx = 0.05 m.*allowed: dt <= 2 dx/speed = 0.005"),
        (lambda: road.filtered_noise_stream_profile(_K, "C", 20.0, 6e-3, 10),
         r"dt = 0.006 s.*allowed: dt <= 2 dx/speed"),
        (lambda: road.filtered_noise_stream(_K, "C", 10.0, 1e-3, 10, half_steps_per_sample=1,
                                            contact_length=0.4),
         r"contact_length = 0.4 m.*half_steps_per_sample.*allowed: 0"),
        (lambda: road.filtered_noise_stream(_K, "C", 10.0, 1e-3, 10, contact_length=-1.0),
         r"contact_length = -1.0 m.*>= 0"),
    ],
)
def test_quarter_car_road_bad_inputs_name_the_field(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_quarter_car_road_needs_a_concrete_speed():
    with pytest.raises(TypeError, match="speed is traced"):
        jax.jit(lambda v: road.quarter_car_road(_K, "C", v, 1.0, 1e-3,
                                                contact_length=0.4).q)(10.0)


def test_monte_carlo_road_keywords_and_traced_contact_length():
    """quarter_car_road_metrics needs a static contact length: from concrete params, or
    given explicitly when the params are traced; then it equals the Monte Carlo's seed."""
    from trackjax.montecarlo import quarter_car_monte_carlo, quarter_car_road_metrics
    from trackjax.vehicles.quarter_car import quarter_car_preset

    p = quarter_car_preset("seed003_truck", strut="model1")
    kw = dict(duration=1.0, dt=1e-3, settle=0.5)
    mc = quarter_car_monte_carlo(p, "C", 10.0, 2, road_dx=0.04, **kw)
    key = jax.random.split(jax.random.PRNGKey(0), 2)[1]
    with pytest.raises(TypeError, match="tire_contact_length is traced"):
        jax.jit(lambda q: quarter_car_road_metrics(q, key, "C", 10.0, **kw)["dlc"])(p)
    one = jax.jit(lambda q: quarter_car_road_metrics(
        q, key, "C", 10.0, road_dx=0.04, contact_length=p.tire_contact_length, **kw)["dlc"])
    assert float(one(p)) == pytest.approx(float(mc["dlc"][1]), rel=1e-12)
    with pytest.raises(ValueError, match="road_grid = 'x'"):
        quarter_car_monte_carlo(p, "C", 10.0, 2, road_grid="x", **kw)
    with pytest.raises(ValueError, match="road_dx = 0.0 m"):
        quarter_car_monte_carlo(p, "C", 10.0, 2, road_dx=0.0, **kw)


def test_wheel_inputs_on_nodes_agree_when_compiled_with_their_consumer():
    """Samples that land on nodes (v dt/2 = dx/8 here) give the same q, qdot eagerly and
    compiled together with a consumer of every other sample (as simulate does): without
    the floor guard of _interp_uniform, XLA evaluated x/dx with two roundings and the
    last qdot took the next node's slope (error 0.14 m/s)."""
    z = 0.01 * jax.random.normal(jax.random.PRNGKey(1), (254,))

    def f(z):
        r = road.wheel_inputs(z, 0.04, 10.0, 1e-3, 1000, x_start=0.04)
        return r, jnp.sum(r.qdot[2::2]) + jnp.sum(r.q[1::2])

    a, b = f(z)[0], jax.jit(f)(z)[0]
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(b.qdot, a.qdot, rtol=0, atol=1e-12)
