"""Seed 001 claims (sections 4 and 5) evaluated on the Monte Carlo results of
:func:`trackjax.papers.seed001.run`: sweep curves with 95 % bands, trends, interior
optima (parabolic vertex in log d with a bootstrap interval over seeds), knees and
criterion crossings, and the verdict per claim ("reproduced / partly / not reproduced",
each with the reason). The rules are stated in the claims table's header
(:func:`trackjax.reproduce.seed001.claims_markdown`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from trackjax.metrics import DESIGN_STROKE_M, GROUSER_HEIGHT_M
from trackjax.papers.seed001 import METRICS, NOMINAL, half_width, optimum, trend


def matches(a, b) -> bool:
    """Two sweep coordinates are the same point (to 1e-9)."""
    return abs(float(a) - float(b)) < 1e-9


def curve(res, road, sweep, speed, metric):
    """(x, mean, lo, hi, seeds (n_x, S), ok (n_x, S)) of ``metric`` along ``sweep``
    ("d_mm", "p0_mpa", "pt_mpa", or "speed_kmh" at the nominal design) on ``road``."""
    rows = []
    for r in res["points"]:
        p = r["point"]
        if p["road"] != road:
            continue
        others = {k: v for k, v in NOMINAL.items() if k != sweep}
        if sweep != "speed_kmh" and not matches(p["speed_kmh"], speed):
            continue
        if all(matches(p[k], v) for k, v in others.items()):
            rows.append((p[sweep], r))
    rows.sort(key=lambda t: t[0])
    if not rows:
        return None
    x = np.array([t[0] for t in rows], dtype=float)
    s = [t[1]["summary"][metric] for t in rows]
    mean = np.array([v["mean"] for v in s])
    lo = np.array([v["ci95"][0] if v.get("ci95") else np.nan for v in s])
    hi = np.array([v["ci95"][1] if v.get("ci95") else np.nan for v in s])
    seeds = np.array([t[1]["seeds"][metric] for t in rows], dtype=float)
    ok = np.array([t[1]["ok"] for t in rows], dtype=bool)
    return x, mean, lo, hi, seeds, ok


# ----------------------------------------------------------------------------- claims
def _crossing(x, y, level):
    """First x where y crosses ``level`` (linear interpolation), scanning from x[0]; None."""
    for k in range(len(x) - 1):
        if (y[k] - level) * (y[k + 1] - level) <= 0 and y[k] != y[k + 1]:
            return float(x[k] + (level - y[k]) * (x[k + 1] - x[k]) / (y[k + 1] - y[k]))
    return None


def _fmt(v, metric, prec=3):
    return f"{v * METRICS[metric][1]:.{prec}g}"


class Claim(NamedTuple):
    key: str
    section: str
    text: str
    note: str  # what we lack / why, shown when not reproduced on the full class


_OPT_NOTE = (
    "With the ISO 8608 spectrum at w = 2 the road velocity under the wheels is white in time "
    "with an intensity proportional to v: a higher speed scales the input without changing its "
    "shape, so for a linear vehicle the best damping would not depend on speed. What is left is "
    "the nonlinearity: the turbulent tube (dp ~ Q^1.75) damps relatively more at higher flow, "
    "which favours a slightly LARGER tube at higher speed (ours: +0.1-0.2 mm from 20 to "
    "47 km/h). The paper's decrease needs an input whose spectral shape changes with speed "
    "(e.g. a band-limited road file, whose cut-off v n_max moves with v, or w != 2) or track "
    "dynamics that our per-wheel road filter + pad contact lack.")
_S_NOTE = (
    "Read about the static position, our stroke stays far from 66.7 mm RMS: the gas spring "
    "stiffens as it compresses and the bump stop (170 mm; static ~60 mm with the gas at rest "
    "isothermal, ~47 mm with the paper's polytropic law) caps the travel. "
    "Reaching 66.7 mm RMS needs the stroke range used end to end, i.e. a road between our "
    "E and G; the paper's figure values are not in the text.")
_P0_NOTE = (
    "At a fixed static load a lower p0 leaves less gas at the static position, so the gas "
    "spring is STIFFER (k ~ p0^(-1/n), wheel rates in seed001.md): our F_rms falls as p0 "
    "rises to ~7 MPa and jumps only when p0 exceeds the static cylinder pressure and the "
    "unit rests on its rebound stop (10 MPa). The paper's monotone rise needs a mechanism not "
    "in the text (e.g. a ride-height-levelled hull, or a top-out stop engaging progressively).")
_SP0_NOTE = (
    "Read about the static position, lower p0 makes the unit stiffer and its dynamic stroke "
    "smaller (20-30 km/h) or about the same (47 km/h); the sharp rise of the paper appears "
    "when the stroke is read from full extension (the '_abs' rows): the static compression "
    "grows as p0 falls (static strokes in seed001.md).")
_ABS = " (S read from full extension, static compression included)"

CLAIMS = (
    Claim("d_opt_D", "4.1, Fig. 8; 5 (1)", "an interior optimal tube diameter minimises D_rms "
          "at every speed", "-"),
    Claim("d_opt_F", "4.1, Fig. 9; 5 (1)", "an interior optimal tube diameter minimises F_rms "
          "at every speed", "-"),
    Claim("d_opt_D_speed", "4.1, Fig. 8; 5 (1)", "the optimal diameter for D_rms decreases as "
          "the speed increases", _OPT_NOTE),
    Claim("d_opt_F_speed", "4.1, Fig. 9; 5 (1)", "the optimal diameter for F_rms decreases as "
          "the speed increases", _OPT_NOTE),
    Claim("left_steeper_D", "4.1, Fig. 8", "below the optimum, decreasing d changes D_rms more "
          "than increasing d above it (slope per mm)", "-"),
    Claim("left_steeper_F", "4.1, Fig. 9", "below the optimum, decreasing d changes F_rms more "
          "than increasing d above it (slope per mm)", "-"),
    Claim("F_speed_effect", "4.1, Fig. 9", "the higher the speed, the stronger the effect of "
          "d on F_rms (range of F_rms over d grows with speed)", "The range saturates between "
          "40 and 47 km/h in our model."),
    Claim("F_low_speed_higher", "4.1, Fig. 9; 5 (1)", "with an improperly tuned d, F_rms at a "
          "low speed (20 km/h) can exceed F_rms at a high speed (47 km/h, best d)", "-"),
    Claim("S_rises_d_v", "4.1, Fig. 10", "S_rms increases with tube diameter and with speed",
          "At 40-47 km/h S_rms has a minimum at 5 mm: with the 4 mm tube the front wheel "
          "is off the ground about half of the time (lift-off share in seed001_results.json) "
          "and strokes on landing."),
    Claim("S_cross_10mm", "4.1, Fig. 10", "at 47 km/h S_rms passes 1/3 of the 200 mm stroke "
          "(66.7 mm) for d above about 10 mm", _S_NOTE),
    Claim("D_knee_2MPa", "4.2, Fig. 11", "D_rms rises slowly as p0 falls to 2 MPa and "
          "rapidly below 2 MPa", "At 20 km/h the wheels hardly lift off on class E at any p0."),
    Claim("D_cross_2MPa", "4.2, Fig. 11; 5 (2)", "D_rms passes 1/3 of the 58 mm grouser "
          "(19.3 mm) when p0 falls below about 2 MPa", "The knee is there (claim 11) but on "
          "class E D_rms stays below 19.3 mm down to 1 MPa; the level is set by the road class "
          "(the paper's G makes every wheel fly, see the class scan)."),
    Claim("F_rises_p0", "4.2, Fig. 12; 5 (2)", "F_rms increases with charge pressure at all "
          "speeds", _P0_NOTE),
    Claim("S_rises_low_p0", "5 (2)", "S_rms increases as the charge pressure decreases",
          _SP0_NOTE),
    Claim("S_knee_1p5MPa", "4.2, Fig. 13", "S_rms rises sharply as p0 falls below about "
          "1.5 MPa", _SP0_NOTE),
    Claim("S_cross_1p5MPa", "4.2, Fig. 13; 5 (2)", "at 47 km/h S_rms passes 1/3 of the stroke "
          "(66.7 mm) for p0 below about 1.5 MPa", _SP0_NOTE),
    Claim("S_rises_d_v_abs", "4.1, Fig. 10", "S_rms increases with tube diameter and with "
          "speed" + _ABS, "-"),
    Claim("S_cross_10mm_abs", "4.1, Fig. 10", "at 47 km/h S_rms passes 66.7 mm for d above "
          "about 10 mm" + _ABS, "-"),
    Claim("S_rises_low_p0_abs", "5 (2)", "S_rms increases as the charge pressure decreases"
          + _ABS, "-"),
    Claim("S_knee_1p5MPa_abs", "4.2, Fig. 13", "S_rms rises sharply as p0 falls below about "
          "1.5 MPa" + _ABS, "The static compression grows smoothly as p0 falls (no knee at "
          "1.5 MPa) until the unit reaches its bump stop."),
    Claim("S_cross_1p5MPa_abs", "4.2, Fig. 13; 5 (2)", "at 47 km/h S_rms passes 66.7 mm for "
          "p0 below about 1.5 MPa" + _ABS, "Read from full extension, the static compression "
          "alone passes 66.7 mm at a higher p0, at every speed."),
    Claim("W_rises_low_pT", "4.3, Fig. 14; 5 (3)", "W_rms increases as the tensioner pressure "
          "decreases", "-"),
    Claim("FD_rises_low_pT", "4.3, Fig. 14; 5 (3)", "F_D (std of track tension) increases as "
          "the tensioner pressure decreases", "Only the preload T0 = p_T A_T changes in our "
          "sweep (k_T fixed; a gas tensioner's stiffness would grow with p_T); slack-track "
          "flapping and plate impacts of the multibody track are not in a one-DOF span."),
)


def curve_has(res, road, sweep, v):
    c = curve(res, road, sweep, v, "D_rms")
    return c is not None and len(c[0]) >= 2


def sweep_speeds(res, road, sweep):
    """Sorted speeds [km/h] at which ``sweep`` has at least two points on ``road``."""
    return sorted({r["point"]["speed_kmh"] for r in res["points"] if r["point"]["road"] == road
                   and curve_has(res, road, sweep, r["point"]["speed_kmh"])})


def _verdict(flags):
    flags = list(flags)
    if not flags:
        return "not run"
    if all(flags):
        return "reproduced"
    return "partly" if any(flags) else "not reproduced"


def _opt_claim(res, road, key):
    metric = "D_rms" if "_D" in key else "F_rms"
    speeds = sweep_speeds(res, road, "d_mm")
    opts = {v: optimum(*curve(res, road, "d_mm", v, metric)[0:1],
                       *curve(res, road, "d_mm", v, metric)[4:6]) for v in speeds}
    if not key.endswith("speed"):
        txt = "; ".join(f"{v:g} km/h: d* = {o[0]:.1f} mm [{o[1][0]:.1f}, {o[1][1]:.1f}]"
                        f"{'' if o[3] else ' (not significant)'}" for v, o in opts.items())
        return txt, _verdict([o[3] for o in opts.values()])
    if len(speeds) < 2:
        return "one speed only", "not run"
    ds = [opts[v][0] for v in speeds]
    txt = (" -> ".join(f"{d:.1f}" for d in ds)
           + f" mm at {', '.join(f'{v:g}' for v in speeds)} km/h")
    decreasing = all(b <= a + 0.25 for a, b in zip(ds, ds[1:], strict=False))
    apart = opts[speeds[-1]][1][1] < opts[speeds[0]][1][0]  # bootstrap intervals of the ends
    verdict = ("reproduced" if decreasing and apart else
               "partly" if ds[-1] < ds[0] - 0.25 else "not reproduced")
    return txt + f"; ends' 95 % intervals {'apart' if apart else 'overlap'}", verdict


def _slopes_claim(res, road, metric):
    flags, parts = [], []
    for v in sweep_speeds(res, road, "d_mm"):
        x, m, *_ = curve(res, road, "d_mm", v, metric)
        i = int(np.argmin(m))
        if i in (0, len(x) - 1):
            parts.append(f"{v:g} km/h: optimum at grid end")
            flags.append(False)
            continue
        left, right = (m[0] - m[i]) / (x[i] - x[0]), (m[-1] - m[i]) / (x[-1] - x[i])
        flags.append(left > right)
        u = METRICS[metric][1]
        parts.append(f"{v:g} km/h: {left * u:.3g} vs {right * u:.3g} {METRICS[metric][2]}/mm")
    return "; ".join(parts), _verdict(flags)


def _knee_claim(res, road, metric, knee):
    flags, parts = [], []
    for v in sweep_speeds(res, road, "p0_mpa"):
        x, m, lo, hi, *_ = curve(res, road, "p0_mpa", v, metric)
        h = half_width(lo, hi)
        y = lambda p, x=x, m=m: float(np.interp(p, x, m))  # noqa: E731
        low = (y(x[0]) - y(knee)) / (knee - x[0])
        high = (y(knee) - y(NOMINAL["p0_mpa"])) / (NOMINAL["p0_mpa"] - knee)
        sig = m[0] - h[0] > y(knee) + float(np.interp(knee, x, h))
        flags.append(bool(sig and low > 3.0 * max(high, 0.0)))
        u = METRICS[metric][1]
        parts.append(f"{v:g} km/h: slope below {knee:g} MPa {low * u:.3g}, {knee:g}-6.8 MPa "
                     f"{high * u:.3g} {METRICS[metric][2]}/MPa")
    return "; ".join(parts), _verdict(flags)


def _cross_p0_claim(res, road, metric, level, knee, speeds):
    """Crossing from above as p0 rises: the metric exceeds ``level`` below some p0."""
    parts, found = [], []
    for v in speeds:
        x, m, *_ = curve(res, road, "p0_mpa", v, metric)
        c = _crossing(x, m, level) if m[0] > level else None
        found.append(c)
        parts.append(f"{v:g} km/h: {_fmt(m[0], metric)} at {x[0]:g} MPa, {_fmt(m[-1], metric)} "
                     f"at {x[-1]:g} MPa {METRICS[metric][2]}; above {level * 1e3:.1f} mm below "
                     + (f"{c:.2f} MPa" if c else "no p0 of the grid"))
    near = [c for c in found if c is not None and 0.6 * knee <= c <= 1.4 * knee]
    return "; ".join(parts), ("reproduced" if near else "partly" if any(found) else
                              "not reproduced")


def evaluate_claim(res, road, key):
    """(our numbers, verdict) of claim ``key`` on ``road`` from the study result."""
    s_metric = "S_abs_rms" if key.endswith("_abs") else "S_rms"
    key = key.removesuffix("_abs")
    level_s = DESIGN_STROKE_M / 3
    if key.startswith("d_opt_"):
        return _opt_claim(res, road, key)
    if key.startswith("left_steeper"):
        return _slopes_claim(res, road, "D_rms" if key.endswith("D") else "F_rms")
    speeds = sweep_speeds(res, road, "d_mm")
    if key == "F_speed_effect":
        rng = [np.ptp(curve(res, road, "d_mm", v, "F_rms")[1]) for v in speeds]
        txt = ", ".join(f"{v:g}: {r / 1e3:.3g}" for v, r in zip(speeds, rng, strict=True))
        if len(rng) < 2:
            return txt + " kN range", "not run"
        inc = all(b >= a for a, b in zip(rng, rng[1:], strict=False))
        return txt + " kN range", ("reproduced" if inc else
                                   "partly" if rng[-1] > rng[0] else "not reproduced")
    if key == "F_low_speed_higher":
        if len(speeds) < 2:
            return "one speed only", "not run"
        x, m20, lo20, *_ = curve(res, road, "d_mm", speeds[0], "F_rms")
        _, m47, _, hi47, *_ = curve(res, road, "d_mm", speeds[-1], "F_rms")
        j = int(np.argmin(m47))
        worse = lo20 > hi47[j]
        return (f"F_rms at {speeds[0]:g} km/h up to {m20.max() / 1e3:.3g} kN vs best at "
                f"{speeds[-1]:g} km/h {m47[j] / 1e3:.3g} kN (d = {x[j]:g} mm); exceeded "
                f"(95 % CIs apart) for d = {', '.join(f'{d:g}' for d in x[worse]) or 'none'} "
                "mm"), "reproduced" if worse.any() else "not reproduced"
    if key == "S_rises_d_v":
        curves = {v: curve(res, road, "d_mm", v, s_metric) for v in speeds}
        t_d = [trend(c[1], half_width(c[2], c[3])) for c in curves.values()]
        t_v = []
        for k in range(len(curves[speeds[0]][0])):
            m = np.array([curves[v][1][k] for v in speeds])
            h = np.array([half_width(curves[v][2], curves[v][3])[k] for v in speeds])
            t_v.append(trend(m, h) if len(speeds) > 1 else "rising")
        by_d = ", ".join(f"{v:g} km/h {t}" for v, t in zip(speeds, t_d, strict=True))
        return (f"vs d: {by_d}; vs speed: rising at {sum(t == 'rising' for t in t_v)}/"
                f"{len(t_v)} diameters"), _verdict(t == "rising" for t in t_d + t_v)
    if key == "S_cross_10mm":
        x, m, *_ = curve(res, road, "d_mm", speeds[-1], s_metric)
        c = _crossing(x, m, level_s) if m[0] < level_s else None
        return (f"{speeds[-1]:g} km/h: {_fmt(m[0], 'S_rms')}-{_fmt(m.max(), 'S_rms')} mm over "
                f"d = {x[0]:g}-{x[-1]:g} mm; 66.7 mm passed at "
                + (f"{c:.1f} mm" if c else "no d of the grid")), (
            "reproduced" if c and 8.0 <= c <= 12.5 else "partly" if c else "not reproduced")
    if key in ("D_knee_2MPa", "S_knee_1p5MPa"):
        return _knee_claim(res, road, *(("D_rms", 2.0) if key[0] == "D" else (s_metric, 1.5)))
    p_speeds = sweep_speeds(res, road, "p0_mpa")
    if key == "D_cross_2MPa":
        return _cross_p0_claim(res, road, "D_rms", GROUSER_HEIGHT_M / 3, 2.0, p_speeds)
    if key == "S_cross_1p5MPa":
        return _cross_p0_claim(res, road, s_metric, level_s, 1.5, p_speeds[-1:])
    if key in ("F_rises_p0", "S_rises_low_p0"):
        metric, want = ("F_rms", "rising") if key[0] == "F" else (s_metric, "falling")
        ts = {}
        for v in p_speeds:
            _, m, lo, hi, *_ = curve(res, road, "p0_mpa", v, metric)
            ts[v] = trend(m, half_width(lo, hi))
        return (", ".join(f"{v:g} km/h: {t} with p0" for v, t in ts.items()),
                _verdict(t == want for t in ts.values()))
    if key in ("W_rises_low_pT", "FD_rises_low_pT"):
        metric = "W_rms" if key[0] == "W" else "F_D"
        parts, flags = [], []
        for v in sweep_speeds(res, road, "pt_mpa"):
            x, m, lo, hi, *_ = curve(res, road, "pt_mpa", v, metric)
            t = trend(m, half_width(lo, hi))
            flags.append(t == "falling")
            parts.append(f"{v:g} km/h: {_fmt(m[0], metric)} at {x[0]:g} MPa -> "
                         f"{_fmt(m[-1], metric)} at {x[-1]:g} MPa {METRICS[metric][2]} ({t} "
                         "with p_T)")
        return "; ".join(parts), _verdict(flags)
    raise ValueError(f"unknown claim {key!r}")


def claims_table(res) -> list[dict]:
    """One row per claim: our numbers and verdict on the full class and the printed class."""
    cfg = res["config"]
    rows = []
    for c in CLAIMS:
        row: dict[str, str | tuple[str, str]] = {"key": c.key, "section": c.section,
                                                 "claim": c.text, "note": c.note}
        for tag, cls in (("full", cfg["full_class"]), ("printed", cfg["printed_class"])):
            try:
                row[tag] = evaluate_claim(res, f"iso:{cls}", c.key)
            except (TypeError, ValueError, IndexError, KeyError):  # sweep not run on this class
                row[tag] = ("sweep not run", "not run")
        rows.append(row)
    return rows

