"""Seed 002 reproduction: the 2S1 platform over a one-sided triangular obstacle.

``trackjax reproduce seed002`` runs the three configurations of the paper (basic,
first and second modernised; trackjax/presets/seed002_2s1.toml) in straight-line
driving at 3.8 km/h over a triangular obstacle (base 142 mm, height 71 mm) under the
right-hand track only, starting from the solved static equilibrium at constant speed
(a settled start; the paper accelerates for 8 s and meets the obstacle at 20 s). The
road under each wheel is the centre path of the rigid road wheel rolling on the
obstacle (platform.wheel_envelope, wheel radius from the preset). Outputs: hull vertical
acceleration at the CG, pitch and roll rate, absorbed power with the TACOM vertical
filter (metrics/comfort.py 3.), CAP and RCAP of seed 002 eq. 6.1 relative to the basic
model's CAP_max, periodograms, and the linearised modes at rest. The claims table
compares the paper's ranking with ours; verdict thresholds are fixed in CLAIM_RULES
before any run (never tuned to the result). The claims table and figures are written by
trackjax/reproduce/seed002.py.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

from trackjax._validate import check_positive
from trackjax.metrics import absorbed_power_series, cap, periodogram
from trackjax.progress import tick
from trackjax.road import triangular_obstacle_profile
from trackjax.simulate import simulate
from trackjax.stepsize import check_step
from trackjax.vehicles.platform import (
    PLATFORM_CONFIGS,
    PlatformModel,
    platform_inputs,
    platform_preset,
    wheel_envelope,
)
from trackjax.vehicles.suspension import DEG, RotaryArm, pack_stiffness_for_frequency

OUTPUTS = ("hull_acc", "pitch_rate", "roll_rate", "travel", "hysteresis", "wheel_force",
           "tension")
CLAIM_RULES = {
    "much_lower": 0.5,  # CAP/CAP_basic at the same T below this = "much lower"; < 0.9 partly
    "pitch_band_deg_s": (1.5, 6.0),  # "about 3 deg/s"
    "similar_ratio": 1.5,  # max/min of the pitch-rate peaks for "similar"
    "basic_band_hz": (0.7, 1.3),  # "about 1 Hz"
    "modern_band_hz": (1.8, 2.7),  # "2 Hz to 2.5 Hz" with a 0.2 Hz tolerance
    "spectrum_band_hz": (0.3, 8.0),  # search band of the dominant frequency
}


@dataclasses.dataclass(frozen=True)
class Config:
    """dt: step [s]; save_every: output decimation; dx: profile spacing [m];
    lead_time, tail_time: None = preset values [s]; envelope: wheel-envelope input."""

    dt: float = 1e-3
    save_every: int = 5
    dx: float = 0.002
    lead_time: float | None = None
    tail_time: float | None = None
    envelope: bool = True

    def validate(self):
        check_positive("dt", self.dt, "s")
        check_positive("dx", self.dx, "m")
        if int(self.save_every) != self.save_every or self.save_every < 1:
            raise ValueError(f"save_every = {self.save_every!r}; allowed: integer >= 1")
        for name in ("lead_time", "tail_time"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name), "s")
        return self


def small_config():
    return Config(dt=2e-3, save_every=5, dx=0.004, lead_time=0.5, tail_time=0.5)


def _manoeuvre():
    from trackjax.presets import load_preset

    return load_preset("seed002_2s1")["manoeuvre"]


def build_inputs(params, config: Config):
    """(inputs, n_steps, t_hit): the one-sided obstacle run of the preset's manoeuvre."""
    man = _manoeuvre()
    v = man["speed_kmh"] / 3.6
    lead = man["lead_time"] if config.lead_time is None else config.lead_time
    tail = man["tail_time"] if config.tail_time is None else config.tail_time
    x = np.asarray(params.stations, dtype=float)
    wb = x[0] - x[-1]
    dur = lead + (wb + man["obstacle_base"]) / v + tail
    block = config.save_every
    n = int(math.ceil(dur / config.dt / block)) * block
    length = v * n * config.dt + wb + 1.0
    z = np.asarray(triangular_obstacle_profile(length, config.dx, wb + lead * v,
                                               man["obstacle_base"], man["obstacle_height"]))
    if config.envelope:
        from trackjax.presets import load_preset

        z = wheel_envelope(z, config.dx, load_preset("seed002_2s1")["arm"]["wheel_radius"])
    flat = np.zeros_like(z)
    left, right = (z, flat) if man["obstacle_side"] == "left" else (flat, z)
    t_hit = (config.dx * np.argmax(z > 1e-9) - wb) / v  # first wheel's input starts to rise
    return platform_inputs(params, left, right, config.dx, v, config.dt, n), n, t_hit


def pack_variant(params, **fields):
    """params with the stacked pack fields (AxleSet.spring, pack totals) replaced on the
    spring-pack axles only (sensitivity runs; works on traced values)."""
    ax = params.axles
    vals = {k: jnp.where(ax.is_pack > 0.5, v, getattr(ax.spring, k)) for k, v in fields.items()}
    return dataclasses.replace(params, axles=dataclasses.replace(
        ax, spring=dataclasses.replace(ax.spring, **vals)))


SENSITIVITY = {
    "pack friction off": {"spring_friction": 0.0},
    "pack transition angle 2 deg": {"transition_angle": 2.0 * DEG},
}
"""Alternative pack estimates reported next to the nominal claims (not used to tune)."""


_MODEL = PlatformModel()


@functools.lru_cache(maxsize=8)
def _runner(dt, save_every):
    """One jitted simulation per (dt, save_every): every configuration has the same pytree
    structure (AxleSet), so the three configurations share one compilation."""
    return jax.jit(lambda pp, uu: simulate(_MODEL, pp, uu, dt, save_every=save_every,
                                           outputs=OUTPUTS))


_prepare = jax.jit(_MODEL.prepare)


def simulate_config(name, config: Config, pack=None):
    """Simulate one configuration (pack: stacked pack field changes, see pack_variant);
    returns (params, Solution, t_hit)."""
    p = platform_preset(name)
    if pack:
        p = pack_variant(p, **pack)
    u, _, t_hit = build_inputs(p, config)
    check_step(_MODEL, p, u, config.dt)  # the boundary dt check (concrete params, inputs)
    return p, _runner(config.dt, config.save_every)(p, u), t_hit


@jax.jit
def _jacobian_at_rest(params):
    prep = _MODEL.prepare(params)
    st = prep.static
    zero = jnp.zeros_like(st.w)
    from trackjax.road import RoadInput
    from trackjax.vehicles.platform import PlatformState

    y0 = PlatformState(z=st.z, vz=0.0 * st.z, theta=st.theta, vtheta=0.0 * st.z, phi=st.phi,
                       vphi=0.0 * st.z, w=st.w, vw=zero, h=zero)
    flat0, unravel = jax.flatten_util.ravel_pytree(y0)
    u = RoadInput(q=zero, qdot=zero)
    return jax.jacfwd(lambda v: jax.flatten_util.ravel_pytree(
        _MODEL.vector_field(0.0, unravel(v), (prep, u)))[0])(flat0)


def linear_modes(params):
    """Frequencies [Hz] and dominant hull DOF of the modes linearised at rest (flat road).

    Friction state at rest linearises to its pre-sliding stiffness (Dahl, alpha' -> 0)."""
    lam, vec = np.linalg.eig(np.asarray(_jacobian_at_rest(params)))
    n = params.n_wheels
    sl = {"vz": slice(1, 2), "vtheta": slice(3, 4), "vphi": slice(5, 6),
          "vw": slice(6 + 2 * n, 6 + 4 * n)}
    weights = {"bounce": ("vz", params.sprung_mass), "pitch": ("vtheta", params.pitch_inertia),
               "roll": ("vphi", params.roll_inertia), "wheels": ("vw", params.unsprung_mass)}
    modes = []
    for k in range(lam.size):
        if lam[k].imag <= 1e-6:
            continue
        e = {d: float(np.sum(np.abs(vec[sl[s], k]) ** 2) * w) for d, (s, w) in weights.items()}
        tot = sum(e.values())
        modes.append({"freq_hz": float(abs(lam[k]) / (2 * math.pi)),
                      "damping_ratio": float(-lam[k].real / abs(lam[k])),
                      "dominant": max(e, key=e.get),
                      "share": {d: v / tot for d, v in e.items()}})
    return sorted(modes, key=lambda m: m["freq_hz"])


def _dominant_freq(f, pxx, band):
    sel = (f >= band[0]) & (f <= band[1])
    return float(f[sel][np.argmax(pxx[sel])])


def magnitude_check(config_name="basic"):
    """Torsion-bar magnitude against the hull mass (docs/seed002.md)."""
    p = platform_preset(config_name)
    i = p.axles.kinds().index("bar")
    sp = p.axles.spring
    arm = RotaryArm(*(float(getattr(sp.arm, f)[i]) for f in ("arm_length", "alpha_rebound",
                                                              "alpha_bump")))
    k = float(sp.spring_stiffness[i])
    out = {}
    for label, scale in (("as_printed", 1.0), ("times_10", 10.0)):
        for cfg in ("basic", "first_modernised"):
            m_w = platform_preset(cfg).sprung_mass / (2 * p.n_wheels)
            kk = k * scale
            a = arm.alpha_rebound
            for _ in range(500):
                a = arm.alpha_rebound + m_w * p.gravity * arm.arm_length * math.cos(a) / kk
            f = float(arm.travel(a))
            dfda = arm.arm_length * math.cos(a)
            df_da = kk / dfda + kk * (a - arm.alpha_rebound) * math.sin(a) / (
                arm.arm_length * math.cos(a) ** 2)
            rate = df_da / dfda
            out[f"{label}/{cfg}"] = {
                "stiffness_nm_per_deg": kk * DEG, "wheel_load_kg": m_w,
                "static_twist_deg": (a - arm.alpha_rebound) / DEG, "static_travel_mm": 1e3 * f,
                "wheel_rate_kn_per_m": rate / 1e3,
                "single_wheel_freq_hz": math.sqrt(rate / m_w) / (2 * math.pi)}
    try:
        k1 = pack_stiffness_for_frequency(1.0, platform_preset("basic").sprung_mass / 14, arm)
        out["stiffness_for_1hz_basic_nm_per_deg"] = k1 * DEG
    except ValueError:
        out["stiffness_for_1hz_basic_nm_per_deg"] = None
    return out


def evaluate(name, config: Config, pack=None, modes=True):
    """Metrics (dict) and series (dict) of one configuration's obstacle run
    (modes: also the linearised modes at rest)."""
    p, sol, t_hit = simulate_config(name, config, pack)
    dt_out = config.dt * config.save_every
    t = np.asarray(sol.ts)
    acc = np.asarray(sol.out["hull_acc"])
    acc_dyn = acc - acc[0]
    pr = np.asarray(sol.out["pitch_rate"]) / DEG
    rr = np.asarray(sol.out["roll_rate"]) / DEG
    pw = np.asarray(absorbed_power_series(jnp.asarray(acc_dyn), dt_out))
    caps = np.asarray(cap(jnp.asarray(pw), dt_out))
    pre = t < t_hit - 0.05  # 50 ms margin: the first input sample rises within one step
    spec = {}
    for key, sig in (("hull_acc", acc_dyn), ("pitch_rate", pr), ("roll_rate", rr)):
        f, pxx = periodogram(jnp.asarray(sig - sig.mean()), dt_out)
        spec[key] = (np.asarray(f), np.asarray(pxx))
    band = CLAIM_RULES["spectrum_band_hz"]
    st = _prepare(p).static
    metrics = {
        "hull_mass_kg": float(p.sprung_mass),
        "wheel_pass_hz": float(_manoeuvre()["speed_kmh"] / 3.6 / np.mean(-np.diff(
            np.asarray(p.stations)))),
        "acc_peak": float(np.max(np.abs(acc_dyn))),
        "acc_rms_after_hit": float(np.sqrt(np.mean(acc_dyn[~pre] ** 2))),
        "acc_peak_before_hit": float(np.max(np.abs(acc_dyn[pre]))) if pre.any() else 0.0,
        "pitch_rate_peak_deg_s": float(np.max(np.abs(pr))),
        "roll_rate_peak_deg_s": float(np.max(np.abs(rr))),
        "roll_rate_rms_deg_s": float(np.sqrt(np.mean(rr[~pre] ** 2))),
        "cap_end_w": float(caps[-1]), "cap_max_w": float(caps.max()),
        "absorbed_power_peak_w": float(pw.max()),
        "freq_acc_hz": _dominant_freq(*spec["hull_acc"], band),
        "freq_pitch_hz": _dominant_freq(*spec["pitch_rate"], band),
        "freq_roll_hz": _dominant_freq(*spec["roll_rate"], band),
        "modes": [m for m in linear_modes(p) if m["dominant"] != "wheels"] if modes else [],
        "static_wheel_load_kn": (np.asarray(st.wheel_load)[1] / 1e3).round(2).tolist(),
        "tension_kn": float(np.asarray(st.tension)[0] / 1e3),
    }
    series = {"t": t, "acc": acc_dyn, "pitch_rate": pr, "roll_rate": rr, "cap": caps,
              "spec": spec, "travel": np.asarray(sol.out["travel"]),
              "hysteresis": np.asarray(sol.out["hysteresis"]), "t_hit": t_hit}
    return metrics, series


def _relative(runs, series=None):
    cap_ref = runs["basic"]["cap_max_w"]
    for name in runs:
        runs[name]["rcap_end"] = runs[name]["cap_end_w"] / cap_ref
        if series is not None:
            series[name]["rcap"] = series[name]["cap"] / cap_ref


def run(config: Config | None = None, progress=None, keep_series=True, sensitivity=True,
        modes=True):
    """Simulate the three configurations, evaluate the claims, and (sensitivity) repeat the
    modernised ones with the alternative pack estimates of SENSITIVITY; modes: linearise."""
    config = (config or Config()).validate()
    say = progress or (lambda m: None)
    res = {"config": dataclasses.asdict(config), "runs": {}}
    series = {}
    n_runs = len(PLATFORM_CONFIGS) * (1 + (len(SENSITIVITY) if sensitivity else 0))
    for name in PLATFORM_CONFIGS:
        tick(progress, len(res["runs"]), n_runs, "seed002 runs")
        say(f"simulating {name} ...")
        res["runs"][name], series[name] = evaluate(name, config, modes=modes)
        say(f"  {name}: peak |a| = {res['runs'][name]['acc_peak']:.3f} m/s^2, "
            f"CAP = {res['runs'][name]['cap_end_w']:.4g} W")
    _relative(res["runs"], series)
    res["claims"] = claims(res["runs"])
    res["sensitivity"] = {}
    for label, fields in (SENSITIVITY.items() if sensitivity else ()):
        say(f"sensitivity: {label} ...")
        runs = {"basic": dict(res["runs"]["basic"])}
        for name in PLATFORM_CONFIGS[1:]:
            runs[name] = evaluate(name, config, fields, modes=modes)[0]
        _relative(runs)
        res["sensitivity"][label] = {"runs": runs, "claims": claims(runs)}
    res["magnitude_check"] = magnitude_check()
    if keep_series:
        res["series"] = series
    return res


def _bounce(r):
    fs = [m["freq_hz"] for m in r.get("modes", []) if m["dominant"] == "bounce"]
    return f"{fs[0]:.2f}" if fs else "n/a"


def _verdict(ok_all, ok_any):
    return "reproduced" if ok_all else ("partly" if ok_any else "not reproduced")


def claims(runs):
    """The paper's statements against our numbers (rules in CLAIM_RULES)."""
    b, f1, f2 = (runs[k] for k in PLATFORM_CONFIGS)
    rows = []
    peaks = {k: runs[k]["acc_peak"] for k in runs}
    rmss = {k: runs[k]["acc_rms_after_hit"] for k in runs}
    ok_peak = min(peaks, key=peaks.get) == "first_modernised"
    ok_rms = min(rmss, key=rmss.get) == "first_modernised"
    order = f1["acc_peak"] < f2["acc_peak"] < b["acc_peak"]
    rows.append({
        "claim": "smallest hull acceleration amplitudes: first modernised; second higher "
                 "but below basic (6.1, Fig. 10a)",
        "ours": "peak |a| [m/s^2] basic {:.3f}, first {:.3f}, second {:.3f}; RMS after the hit "
                "{:.3f}, {:.3f}, {:.3f}".format(b["acc_peak"], f1["acc_peak"], f2["acc_peak"],
                                                b["acc_rms_after_hit"], f1["acc_rms_after_hit"],
                                                f2["acc_rms_after_hit"]),
        "verdict": _verdict(ok_peak and ok_rms and order, ok_peak or ok_rms)})
    lim = CLAIM_RULES["much_lower"]
    r1, r2 = f1["cap_end_w"] / b["cap_end_w"], f2["cap_end_w"] / b["cap_end_w"]
    rows.append({
        "claim": "absorbed power of both modernised models much lower than basic (Fig. 10b)",
        "ours": f"CAP(T) / CAP_basic(T) at the end of the record: first {r1:.3f}, second "
                f"{r2:.3f} (much lower: < {lim}); RCAP(T) = CAP/CAP_max,basic: basic "
                f"{b['rcap_end']:.3f}, first {f1['rcap_end']:.3f}, second {f2['rcap_end']:.3f}; "
                f"CAP basic {b['cap_end_w']:.3g} W",
        "verdict": _verdict(r1 < lim and r2 < lim, min(r1, r2) < 0.9)})
    rolls = {k: runs[k]["roll_rate_peak_deg_s"] for k in runs}
    rrms = {k: runs[k]["roll_rate_rms_deg_s"] for k in runs}
    ok_r = min(rolls, key=rolls.get) == "basic" and max(rolls, key=rolls.get) == "second_modernised"
    ok_rr = min(rrms, key=rrms.get) == "basic" and max(rrms, key=rrms.get) == "second_modernised"
    rows.append({
        "claim": "roll most stable in basic, worst in second modernised (Fig. 10d)",
        "ours": "peak |roll rate| [deg/s] basic {:.2f}, first {:.2f}, second {:.2f}; RMS {:.2f}, "
                "{:.2f}, {:.2f}".format(rolls["basic"], rolls["first_modernised"],
                                        rolls["second_modernised"], rrms["basic"],
                                        rrms["first_modernised"], rrms["second_modernised"]),
        "verdict": _verdict(ok_r and ok_rr, ok_r or ok_rr or min(rolls, key=rolls.get) == "basic"
                            or max(rolls, key=rolls.get) == "second_modernised")})
    pk = [runs[k]["pitch_rate_peak_deg_s"] for k in PLATFORM_CONFIGS]
    lo, hi = CLAIM_RULES["pitch_band_deg_s"]
    in_band = [lo <= v <= hi for v in pk]
    similar = max(pk) / min(pk) < CLAIM_RULES["similar_ratio"]
    rows.append({
        "claim": "pitch velocity similar for all models, peaks about 3 deg/s (Fig. 10c)",
        "ours": "peak |pitch rate| [deg/s] basic {:.2f}, first {:.2f}, second {:.2f} (band "
                "{}-{}, similar: max/min < {})".format(*pk, lo, hi, CLAIM_RULES["similar_ratio"]),
        "verdict": _verdict(all(in_band) and similar, any(in_band))})
    blo, bhi = CLAIM_RULES["basic_band_hz"]
    mlo, mhi = CLAIM_RULES["modern_band_hz"]
    ok_b = blo <= b["freq_acc_hz"] <= bhi
    ok_m = [mlo <= r["freq_acc_hz"] <= mhi for r in (f1, f2)]
    rows.append({
        "claim": "main hull vertical frequency about 1 Hz basic, 2-2.5 Hz modernised (Fig. 11a)",
        "ours": "periodogram peak [Hz] basic {:.2f}, first {:.2f}, second {:.2f} (the "
                "wheel-passing line v/dx = {:.2f} Hz and its harmonics dominate the spectra); "
                "linearised bounce mode [Hz] {}, {}, {}".format(
                    b["freq_acc_hz"], f1["freq_acc_hz"], f2["freq_acc_hz"], b["wheel_pass_hz"],
                    _bounce(b), _bounce(f1), _bounce(f2)),
        "verdict": _verdict(ok_b and all(ok_m), ok_b or any(ok_m))})
    return rows
