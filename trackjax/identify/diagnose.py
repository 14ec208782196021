"""Residual diagnostics and the ranking of candidate effects (numpy + scipy; nothing here is
differentiated, so nothing here is jax).

``diagnose`` describes what structure is left in a fit residual, without naming a model
effect:

* Conditional mean per signal: quantile bins (equal counts) of the signal, the mean
  residual per bin, and the correlation ratio eta^2 = SS_between / SS_total. For white
  noise E[eta^2] = (B-1)/(n-1), so the reported ``r2`` is the adjusted value
  1 - (1 - eta^2)(n-1)/(n-B), clipped at 0 (~0 for noise, the explained fraction otherwise).
  For a signal taking both signs, the conditional mean f is split into odd and even parts
  about 0 (``oddness`` = |f_odd|^2 / (|f_odd|^2 + |f_even - mean|^2) over the samples in the
  symmetric range); odd shapes are classed by the best of sign(s), s, s|s| fitted to the
  bin means; ``monotonicity`` is the Spearman rank correlation of bin means with centres
  (``scipy.stats.spearmanr``; 0 when it is undefined, e.g. constant means).
* Spectra (Bendat & Piersol, *Random Data*, 4th ed. 2010, ch. 11): Welch averages of Hann
  windowed, 50 %-overlapped, mean-removed segments, one-sided density scaling
  (``scipy.signal.welch``), and the coherence gamma^2 = |G_xy|^2 / (G_xx G_yy) with the input
  (``scipy.signal.coherence``, same segments; 0 where a density is 0). Coherence is "high" above
  max(0.5, 1 - 0.01^(1/(K-1))) (the 99 % level of the estimate for zero true coherence with
  K segments); ``coherent_fraction`` is the residual power linearly coherent with the input,
  sum(gamma_c^2 G_rr)/sum(G_rr), with the bias-corrected gamma_c^2 = max(0, (gamma^2 - 1/K)
  / (1 - 1/K)). Spectral peaks: local maxima above 10x the median density
  (``scipy.signal.find_peaks``, the 5 highest); ``excitation_hz`` is the
  input's PSD peak (Gaussian-interpolated); a harmonic m is reported when a residual peak
  lies within one bin of m * excitation_hz (m <= 5).
* Loop area: the closed integral of residual d(displacement) (trapezoid = shoelace formula)
  over each cycle between upward zero crossings of the mean-removed displacement, averaged
  per cycle; positive when the residual is in phase with velocity (hysteresis not
  explained). ``loop_area_rel`` divides by pi * (sqrt2 std x)(sqrt2 std r), the area of the
  ellipse of a residual 90 degrees ahead of x with the same RMS (1 for a pure c*v).
* Delay: cross-correlation of mean-removed measured x and model y (FFT), normalised per
  lag over the overlapping samples (Pearson coefficient, so the edge taper of the plain sum
  does not pull the peak toward 0); integer peak within |lag| <= N/4, refined by a parabola
  through the mean squared difference MSD(k) = (S_xx + S_yy - 2 S_xy)/(N - |k|) at the peak
  and its neighbours (for a pure delay MSD is quadratic in the sub-sample offset, while the
  correlation peak of a finite record of low-frequency content is not symmetric); positive
  lag = the measurement lags the model [s].
* Whiteness: sample autocorrelation and Ljung & Box (1978)
  Q = n(n+2) sum_{k<=h} rho_k^2/(n-k), h = min(20, n//5), p = ``scipy.stats.chi2.sf(Q, h)``.
* ``structure_score`` = max(max over signals of r2, coherent_fraction), in [0, 1], ~0 for
  white noise.

``rank_candidates`` compares refitted candidates with the base fit: hold-out NRMSE change
(absolute and relative) and delta BIC on the train set, computed with one sample count for
both models: the candidate's n_eff when the fits used ``effective_n`` (its residual is the
better estimate of the noise correlation if the effect is real), else n:
dBIC = n_ref log(RSS_c/RSS_b) + (k_c - k_b) log n_ref. A candidate qualifies when its
hold-out NRMSE improves by more than ``min_rel_improvement`` (relative) AND dBIC < -10,
"very strong" evidence on Kass & Raftery's (1995) scale (2 ln B > 10). Sorted best first by
hold-out NRMSE, ties by dBIC.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
from scipy import signal, stats

from trackjax._io import json_ready
from trackjax.identify.fit import FitResult

__all__ = [
    "CandidateScore",
    "Diagnosis",
    "SignalStructure",
    "diagnose",
    "explain_remaining",
    "rank_candidates",
]

R2_MENTION = 0.1  # r2 above which a signal is named in the summary
R2_STRUCT = 0.05  # r2 below which a signal shows "no structure"
BIC_STRONG = -10.0  # Kass & Raftery (1995): 2 ln B > 10
HANN_OVERLAP = 1.056  # K / K_eff for Hann windows at 50 % overlap (Welch 1967)


# ----------------------------------------------------------------------------- spectra
def _segments(n, nperseg):
    """Number K of Welch segments of length nperseg at 50 % overlap in n samples."""
    return (n - nperseg) // (nperseg - nperseg // 2) + 1


def _welch_kw(fs, nperseg):
    return dict(fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                detrend="constant")


def _psd(x, fs, nperseg):
    """One-sided Welch PSD (scipy.signal.welch: Hann, 50 % overlap, mean removed)."""
    return signal.welch(x, scaling="density", **_welch_kw(fs, nperseg))


def _coherence(x, y, fs, nperseg):
    """Magnitude-squared coherence (scipy.signal.coherence, same segments as _psd); 0 where
    a density vanishes (scipy gives NaN there)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        c = signal.coherence(x, y, **_welch_kw(fs, nperseg))[1]
    return np.where(np.isfinite(c), c, 0.0)


def _bands(f, ok, coh):
    out, i = [], 0
    while i < f.size:
        if ok[i]:
            j = i
            while j + 1 < f.size and ok[j + 1]:
                j += 1
            out.append((float(f[i]), float(f[j]), float(coh[i : j + 1].max())))
            i = j + 1
        else:
            i += 1
    return out


def _peaks(f, p, n_max=5):
    """Frequencies of the n_max highest local maxima of p above 10x its median (no DC)."""
    if p.size <= 2:
        return []
    i, props = signal.find_peaks(p, height=10.0 * np.median(p[1:]))
    i = i[np.argsort(props["peak_heights"])[::-1][:n_max]]
    return [float(v) for v in f[np.sort(i)]]


# ----------------------------------------------------------------------------- binning
@dataclasses.dataclass
class SignalStructure:
    """Residual structure against one signal: binned conditional mean and its shape."""

    centres: np.ndarray
    means: np.ndarray
    counts: np.ndarray
    r2: float
    r2_raw: float
    r2_linear: float
    oddness: float | None
    monotonicity: float
    shape: str


def _wls_r2(g, m, w):
    """Weighted R^2 of m ~ a + b g."""
    X = np.stack([np.ones_like(g), g], axis=1) * np.sqrt(w)[:, None]
    y = m * np.sqrt(w)
    coef = np.linalg.lstsq(X, y, rcond=None)[0]
    mw = np.average(m, weights=w)
    tot = float(np.sum(w * (m - mw) ** 2))
    return 1.0 - float(np.sum((y - X @ coef) ** 2)) / tot if tot > 0 else 0.0


def _spearman(a, b) -> float:
    """Spearman rank correlation (scipy.stats.spearmanr); 0 when undefined (constant)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.ConstantInputWarning)
        rho = float(stats.spearmanr(a, b).statistic)
    return rho if math.isfinite(rho) else 0.0


def _structure(s, r, name, n_bins) -> SignalStructure:
    n = r.size
    edges = np.unique(np.quantile(s, np.linspace(0, 1, n_bins + 1)))
    if edges.size < 3:
        z = np.zeros(1)
        return SignalStructure(z + s.mean(), z + r.mean(), z + n, 0.0, 0.0, 0.0, None, 0.0,
                               f"{name} is constant")
    b = np.clip(np.searchsorted(edges[1:-1], s, side="right"), 0, edges.size - 2)
    counts = np.bincount(b, minlength=edges.size - 1)
    keep = counts > 0
    centres = (np.bincount(b, weights=s, minlength=counts.size)[keep]) / counts[keep]
    means = (np.bincount(b, weights=r, minlength=counts.size)[keep]) / counts[keep]
    counts, B = counts[keep], int(keep.sum())
    rm = r.mean()
    tot = float(np.sum((r - rm) ** 2))
    eta2 = float(np.sum(counts * (means - rm) ** 2)) / tot if tot > 0 else 0.0
    adj = lambda r2_, p: max(0.0, 1.0 - (1.0 - r2_) * (n - 1) / max(n - p, 1))
    r2 = adj(eta2, B)
    sc = s - s.mean()
    lin = float((sc @ (r - rm)) ** 2 / ((sc @ sc) * tot)) if tot > 0 and sc @ sc > 0 else 0.0
    r2_lin = adj(lin, 2)
    mono = _spearman(centres, means) if B > 2 else 0.0
    odd = None
    S = min(-s.min(), s.max())
    inside = np.abs(s) <= S
    if S > 0 and inside.mean() >= 0.5:
        fp, fm = np.interp(s[inside], centres, means), np.interp(-s[inside], centres, means)
        fo, fe = 0.5 * (fp - fm), 0.5 * (fp + fm)
        so, se = float(fo @ fo), float(np.sum((fe - fe.mean()) ** 2))
        odd = so / (so + se) if so + se > 0 else None
    if r2 < R2_STRUCT:
        shape = f"no structure in {name}"
    elif odd is not None and odd >= 0.7:
        fits = {"step-like at zero: friction-like": np.sign(centres),
                "proportional: viscous-like": centres,
                "growing faster than linear: quadratic-like": centres * np.abs(centres)}
        kind = max(fits, key=lambda key: _wls_r2(fits[key], means, counts))
        shape = f"odd in {name}, {kind}"
    elif odd is not None and odd <= 0.3 and abs(mono) < 0.9:
        shape = f"even in {name} (depends on its magnitude)"
    elif abs(mono) >= 0.9:
        word = "increasing" if mono > 0 else "decreasing"
        shape = f"monotone {word} in {name}" + (" (trend)" if name in ("time", "temperature")
                                                 else "")
        shape += ", nearly linear" if r2_lin >= 0.9 * r2 else ", nonlinear"
    else:
        shape = f"non-monotone in {name}"
    return SignalStructure(centres, means, counts, r2, eta2, r2_lin, odd, mono, shape)


# ----------------------------------------------------------------------------- loop, lag, LB
def _loop_area(x, r):
    xc = x - x.mean()
    up = np.flatnonzero((xc[:-1] < 0) & (xc[1:] >= 0)) + 1
    if up.size < 2:
        return None, None, 0
    areas = [float(np.sum(0.5 * (r[a:b] + r[a + 1 : b + 1]) * np.diff(x[a : b + 1])))
             for a, b in zip(up[:-1], up[1:], strict=True)]
    area = float(np.mean(areas))
    ref = 2.0 * math.pi * float(np.std(xc[up[0] : up[-1]])) * float(np.std(r[up[0] : up[-1]]))
    return area, (area / ref if ref > 0 else None), len(areas)


def _lag(measured, model, dt):
    """Delay of measured behind model [s] and the peak correlation (see module docstring)."""
    x, y = measured - measured.mean(), model - model.mean()
    n = x.size
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    c = np.fft.irfft(np.fft.rfft(x, nfft) * np.conj(np.fft.rfft(y, nfft)), nfft)
    lags = np.arange(-max(1, n // 4), max(1, n // 4) + 1)
    sxy = c[lags % nfft]  # sum over the overlap of x[i + k] y[i]
    cx, cy = np.r_[0.0, np.cumsum(x**2)], np.r_[0.0, np.cumsum(y**2)]
    kp, km = np.maximum(lags, 0), np.maximum(-lags, 0)
    sxx, syy = cx[n - km] - cx[kp], cy[n - kp] - cy[km]
    with np.errstate(divide="ignore", invalid="ignore"):
        pear = np.where(sxx * syy > 0, sxy / np.sqrt(sxx * syy), -np.inf)
    msd = (sxx + syy - 2.0 * sxy) / (n - np.abs(lags))
    i = int(np.argmax(pear))
    delta = 0.0
    if 0 < i < lags.size - 1:
        den = msd[i - 1] - 2.0 * msd[i] + msd[i + 1]
        delta = float(np.clip(0.5 * (msd[i - 1] - msd[i + 1]) / den, -1, 1)) if den > 0 else 0.0
    return float((lags[i] + delta) * dt), float(pear[i]) if np.isfinite(pear[i]) else 0.0


def _acf(r, nlag):
    rc = r - r.mean()
    nfft = 1 << int(math.ceil(math.log2(2 * r.size)))
    R = np.fft.rfft(rc, nfft)
    c = np.fft.irfft(R * np.conj(R), nfft)[: nlag + 1]
    return c / c[0] if c[0] > 0 else np.zeros(nlag + 1)


# ----------------------------------------------------------------------------- diagnosis
@dataclasses.dataclass
class Diagnosis:
    """Structure left in a residual (units: the residual's; frequencies [Hz]; times [s]).

    rms, n, dt; signals: per-signal SignalStructure; freqs, psd: Welch density of the
    residual; peaks_hz; excitation_hz (input or displacement PSD peak) and harmonics (the
    multiples of it at which the residual has a peak); coherence (with the input, or
    None), coherence_threshold, coherent_bands [(f_lo, f_hi, max gamma^2)],
    coherent_fraction; loop_area [residual unit x m per cycle], loop_area_rel, n_cycles;
    lag_s, lag_corr; rho1, acf (lags 0..h), ljung_box_q, ljung_box_h, ljung_box_p;
    structure_score in [0, 1].
    """

    rms: float
    n: int
    dt: float
    signals: dict[str, SignalStructure]
    freqs: np.ndarray
    psd: np.ndarray
    peaks_hz: list[float]
    excitation_hz: float | None
    harmonics: list[int]
    coherence: np.ndarray | None
    coherence_threshold: float | None
    coherent_bands: list[tuple[float, float, float]]
    coherent_fraction: float
    loop_area: float | None
    loop_area_rel: float | None
    n_cycles: int
    lag_s: float | None
    lag_corr: float | None
    rho1: float
    acf: np.ndarray
    ljung_box_q: float
    ljung_box_h: int
    ljung_box_p: float
    structure_score: float

    def to_dict(self) -> dict:
        """JSON-serialisable dict (non-finite values as None)."""
        return json_ready(dataclasses.asdict(self))

    def summary(self) -> str:
        """Short plain-text description of the structure (no model effect named)."""
        parts = []
        for name, st in sorted(self.signals.items(), key=lambda kv: -kv[1].r2):
            if st.r2 >= R2_MENTION:
                parts.append(f"residual correlates with {name} (R2={st.r2:.2f}, {st.shape})")
        if self.harmonics:
            hs = ", ".join(str(m) for m in self.harmonics if m > 1)
            fe = f"the excitation frequency ({self.excitation_hz:.3g} Hz)"
            if 1 in self.harmonics:
                parts.append(f"it is periodic at {fe}" + (f" and its harmonics {hs}" if hs
                                                          else ""))
            else:
                parts.append(f"it is periodic at harmonics {hs} of {fe}")
        if self.coherent_bands:
            b = ", ".join(f"{lo:.3g}-{hi:.3g} Hz" for lo, hi, _ in self.coherent_bands[:3])
            parts.append(f"it is coherent with the input in {b} "
                         f"({100 * self.coherent_fraction:.0f} % of its power)")
        if self.loop_area_rel is not None and abs(self.loop_area_rel) >= 0.3:
            sense = "in phase with velocity" if self.loop_area_rel > 0 else "against velocity"
            parts.append(f"it encloses a loop against displacement ({self.loop_area:.3g} per "
                         f"cycle, {sense}: hysteresis not explained)")
        if (self.lag_s is not None and self.lag_corr is not None and self.lag_corr >= 0.5
                and abs(self.lag_s) >= 0.5 * self.dt):
            word = "lags" if self.lag_s > 0 else "leads"
            parts.append(f"the measurement {word} the model by {1e3 * abs(self.lag_s):.3g} ms")
        white = self.ljung_box_p >= 0.01
        if not parts:
            tail = "consistent with white noise" if white else "not white (Ljung-Box " \
                f"p={self.ljung_box_p:.2g}) but without structure in the signals given"
            return f"no structure found in the residual (RMS={self.rms:.3g}); it is {tail}"
        if not white:
            parts.append(f"it is not white (Ljung-Box Q={self.ljung_box_q:.3g}, "
                         f"p={self.ljung_box_p:.2g}, rho1={self.rho1:.2f})")
        return "; ".join(parts)


def diagnose(residual, t, signals: dict, input_signal=None, measured=None, model=None,
             dt=None, n_bins: int = 20, nperseg: int | None = None) -> Diagnosis:
    """Describe the structure left in ``residual`` (N,) sampled at times ``t`` (N,) [s].

    signals: {name: (N,) array}, e.g. velocity, displacement, acceleration, temperature,
    time ("displacement", when present, gives the loop area); input_signal: (N,) excitation
    for the coherence; measured and model: (N,) for the delay; dt: sample step [s]
    (default the median step of t; spectra assume uniform sampling); n_bins: quantile bins;
    nperseg: Welch segment length (default the power of 2 <= N/8, in [16, 8192]).
    """
    r = np.asarray(residual, dtype=float)
    t = np.asarray(t, dtype=float)
    n = r.size
    if r.ndim != 1 or t.shape != r.shape or n < 16:
        raise ValueError(f"residual and t must be 1-D of equal length >= 16, got {r.shape}, "
                         f"{t.shape}")
    arrays = {"residual": r, "t": t} | {f"signals[{k!r}]": v for k, v in signals.items()}
    arrays |= {nm: v for nm, v in (("input_signal", input_signal), ("measured", measured),
                                   ("model", model)) if v is not None}
    for nm, v in arrays.items():
        v = np.asarray(v, dtype=float)
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{nm} must be a finite array of shape ({n},), got {v.shape}")
    dt = float(np.median(np.diff(t))) if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"dt must be > 0 [s], got {dt}")
    fs = 1.0 / dt
    structs = {nm: _structure(np.asarray(v, dtype=float), r, nm, n_bins)
               for nm, v in signals.items()}

    if nperseg is None:
        nperseg = int(min(8192, max(16, 2 ** int(math.floor(math.log2(max(n / 8, 1)))))))
    nperseg = min(int(nperseg), n)
    f, psd = _psd(r, fs, nperseg)
    K = _segments(n, nperseg)
    peaks = _peaks(f, psd)
    exc_src = input_signal if input_signal is not None else signals.get("displacement")
    f_exc, harmonics = None, []
    if exc_src is not None:
        Gxx = _psd(np.asarray(exc_src, float), fs, nperseg)[1]
        df, j = f[1] - f[0], 1 + int(np.argmax(Gxx[1:]))
        if Gxx[j] > 0:
            f_exc = float(f[j])
            if j + 1 < f.size and np.all(Gxx[j - 1 : j + 2] > 0):  # Gaussian interpolation
                lg = np.log(Gxx[j - 1 : j + 2])
                den = lg[0] - 2 * lg[1] + lg[2]
                f_exc += float(np.clip(0.5 * (lg[0] - lg[2]) / den, -0.5, 0.5)) * df \
                    if den < 0 else 0.0
            harmonics = sorted({m for p in peaks for m in range(1, 6)
                                if abs(p - m * f_exc) <= df})
    coh, thr, bands, cfrac = None, None, [], 0.0
    if input_signal is not None:
        u = np.asarray(input_signal, dtype=float)
        coh = _coherence(u, r, fs, nperseg)
        k_eff = K / HANN_OVERLAP
        thr = max(0.5, 1.0 - 0.01 ** (1.0 / max(k_eff - 1.0, 1.0)))
        bands = _bands(f, coh >= thr, coh)
        raw = float(np.sum(coh * psd) / np.sum(psd)) if psd.sum() > 0 else 0.0
        cfrac = max(0.0, (raw - 1.0 / k_eff) / (1.0 - 1.0 / k_eff)) if k_eff > 1 else 0.0

    area, area_rel, n_cyc = (None, None, 0)
    if "displacement" in signals:
        area, area_rel, n_cyc = _loop_area(np.asarray(signals["displacement"], float), r)
    lag_s = lag_c = None
    if measured is not None and model is not None:
        lag_s, lag_c = _lag(np.asarray(measured, float), np.asarray(model, float), dt)

    h = max(1, min(20, n // 5))
    acf = _acf(r, h)
    q = float(n * (n + 2) * np.sum(acf[1:] ** 2 / (n - np.arange(1, h + 1))))
    p = float(stats.chi2.sf(q, h))
    score = max([st.r2 for st in structs.values()] + [cfrac])
    return Diagnosis(
        rms=float(np.sqrt(np.mean(r**2))), n=n, dt=dt, signals=structs, freqs=f, psd=psd,
        peaks_hz=peaks, excitation_hz=f_exc, harmonics=harmonics, coherence=coh,
        coherence_threshold=thr, coherent_bands=bands, coherent_fraction=cfrac,
        loop_area=area, loop_area_rel=area_rel, n_cycles=n_cyc, lag_s=lag_s, lag_corr=lag_c,
        rho1=float(acf[1]), acf=acf, ljung_box_q=q, ljung_box_h=h, ljung_box_p=p,
        structure_score=float(score),
    )


# ----------------------------------------------------------------------------- ranking
@dataclasses.dataclass
class CandidateScore:
    """One candidate against the base fit (NRMSE on the hold-out; BIC on the train set)."""

    name: str
    nrmse_holdout_base: float
    nrmse_holdout: float | None
    abs_improvement: float | None
    rel_improvement: float | None
    delta_bic: float | None
    delta_k: int
    qualifies: bool
    reason: str

    def to_dict(self) -> dict:
        return json_ready(dataclasses.asdict(self))


def _delta_bic(base: FitResult, cand: FitResult) -> float:
    n_ref = cand.n_eff if (base.effective_n and cand.effective_n) else float(cand.n_train)
    ratio = max(cand.rss_train, np.finfo(float).tiny) / max(base.rss_train, np.finfo(float).tiny)
    return n_ref * math.log(ratio) + (cand.k - base.k) * math.log(n_ref)


def rank_candidates(base: FitResult, candidates: dict[str, FitResult],
                    min_rel_improvement: float = 0.02) -> list[CandidateScore]:
    """Score refitted candidates against ``base``; best first (hold-out NRMSE, then dBIC)."""
    if base.nrmse_holdout is None:
        raise ValueError("base fit has no hold-out NRMSE: fit it with holdout_idx")
    b = base.nrmse_holdout
    out = []
    for name, c in candidates.items():
        if c.n_train != base.n_train:
            raise ValueError(f"candidate {name!r} was fitted on {c.n_train} train samples, "
                             f"the base on {base.n_train}: BIC needs the same train set")
        dbic = _delta_bic(base, c)
        if c.nrmse_holdout is None:
            out.append(CandidateScore(name, b, None, None, None, dbic, c.k - base.k, False,
                                      "no hold-out NRMSE"))
            continue
        a = b - c.nrmse_holdout
        rel = a / b if b > 0 else 0.0
        ok_h, ok_b = rel > min_rel_improvement, dbic < BIC_STRONG
        reason = (f"hold-out NRMSE {b:.4g} -> {c.nrmse_holdout:.4g} ({100 * rel:+.2f} %, "
                  f"{'>' if ok_h else '<='} {100 * min_rel_improvement:.3g} %), dBIC "
                  f"{dbic:+.1f} ({'<' if ok_b else '>='} {BIC_STRONG:g})")
        out.append(CandidateScore(name, b, c.nrmse_holdout, a, rel, dbic, c.k - base.k,
                                  ok_h and ok_b, reason))
    inf = math.inf
    out.sort(key=lambda s: (s.nrmse_holdout if s.nrmse_holdout is not None else inf,
                            s.delta_bic if s.delta_bic is not None else inf))
    return out


def explain_remaining(diagnosis: Diagnosis, ranking: list[CandidateScore]) -> str:
    """Plain statement of the outcome: the best qualifying candidate, or, when none
    qualifies, "no candidate explains the residual; remaining structure: <summary>" (with
    the best candidate tried). ``diagnosis`` is that of the residual being explained."""
    good = [s for s in ranking if s.qualifies]
    rest = diagnosis.summary()
    if good:
        return f"candidate {good[0].name!r} qualifies ({good[0].reason}); diagnosis: {rest}"
    tried = f" (best tried: {ranking[0].name!r}, {ranking[0].reason})" if ranking else ""
    return f"no candidate explains the residual{tried}; remaining structure: {rest}"
