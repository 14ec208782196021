"""Close the loop: fit the base model, diagnose the residual, add the effect that pays
for its parameters, refit, repeat; then try to remove each added effect again, and when
no library effect explains what is left, look for an open-ended (discovered) term.

One algorithm for every rig (``run_loop`` over a :class:`Target`: the rig's data, the
measured vector, weights, the split, named groups of rows, a diagnosis function, the
candidate pool). ``close_the_loop`` builds the target of strut and quarter-car records
(one record, or a campaign of several: identify/campaign.py), ``trackjax.identify.drop.
close_drop_loop`` the one of the half-car drop rig.

Data split (contiguous time segments, ``split_three``, per record): **train** segments are
the only data any fit sees; **validation** segments choose the effects; **hold-out**
segments are used for nothing but the reported errors. ``mode="interleaved"`` (default)
cuts each record into ``n_segments`` pieces and alternates validation / hold-out pieces
through it (slow drifts are in all three sets); ``mode="tail"`` holds out the end. The
validation error is a blocked cross-validation error: whole segments (several excitation
cycles each), never single samples, so correlated residuals do not leak between the sets.
Errors: NRMSE = RMS(residual)/RMS(measured - mean) per group (record or channel), combined
as the RMS over groups.

Fits (identify/fit.py): weighted least squares, weights 1/var(measured) per group (the
cost is a sum of squared per-group NRMSE), MAP with the priors of the specs (declared
charges) and weak default priors on the base model's positive parameters (log-normal, sd =
ln(1000) about their start values: ranges, not information), one prior scale c for the
whole loop (estimated by the base fit), so every cost of the loop is comparable.

Selection, per step:
* **null candidate**: the current model refitted from a random start; if it reaches a
  lower train cost the current model is replaced by it first (so no candidate is credited
  with what a better optimum of its parent gives).
* **nested candidates**: each candidate effect starts from the parent optimum with the
  effect's typical start values; when that fit ends above the parent's train cost, once
  more from the parent optimum with the effect at its neutral value
  (``EffectInfo.neutral``: the start cost is the parent's, and the trust-region method
  never accepts a worse point, so a nested model cannot end worse than its parent); the
  lower cost is kept, and a candidate still above its parent is marked. Candidates are
  screened with ``screen_iter`` (25) trial evaluations; the chosen one is refined to the
  full budget (60) from its screening optimum and must still qualify.
* **criterion**: validation NRMSE lower by more than ``min_rel_improvement`` (2 %), and
  the likelihood-ratio test of the nested pair with the AR(1) effective sample size
  (D = n_eff ln(RSS_parent/RSS_child) > chi2_0.95(dk)): the profile likelihood of the
  effect at its neutral value, which is the parent. iid BIC is reported, not used.
* **identifiability gate**: the child must not add unidentifiable parameters (null
  directions of the data Jacobian, or relative stderr_eff > 1), none of the effect's
  parameters at a bound, and the 95 % interval of the effect's strength (its parameters
  with a neutral value; theta +/- 1.96 stderr_eff, for a neutral at infinity the interval
  of 1/theta) must exclude the neutral value.
* **confounded pairs**: when the best two qualifying candidates reach validation errors
  within ``confound_rel`` (2 %) of each other, the pair is reported as confounded (the data
  do not separate them; effects.CONFOUNDED says why where known); the better one is added.
  Parameter pairs of the final model with |correlation| > 0.95 are listed too.
After the forward steps, **backward elimination**: each added effect is removed in turn
(refit from the current optimum); it goes if the validation error does not rise by more
than ``min_rel_improvement`` or its likelihood-ratio test fails. Then **discovery**
(identify/discover.py): sparse regression of the train residual on state features; a found
term is fitted inside the model (its coefficients free, the rest restarted from the
optimum) and accepted by the same criterion; it is reported as ``discovered:<expression>``.

Campaigns (several records): parameters shared except ``per_record``; besides the in-record
hold-out, leave-one-record-out (LORO): the model refitted on the other records, then the
left-out record's per-record parameters fitted on its own train segments with everything
shared held, and its hold-out NRMSE reported as ``nrmse_loro``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
import numpy as np
from scipy.stats import chi2

from trackjax._io import json_ready
from trackjax.identify import effects as fx
from trackjax.identify.campaign import Campaign, record_slices, record_weights, split_name
from trackjax.identify.data import StrutRecord
from trackjax.identify.diagnose import Diagnosis, diagnose
from trackjax.identify.fit import FitResult, fit_least_squares, nrmse
from trackjax.identify.rig import GasDamperRig, HanUnitRig, QuarterCarRig, rig_data
from trackjax.progress import tick
from trackjax.protocols import Rig

__all__ = ["split_three", "close_the_loop", "LoopResult", "make_rig", "Target", "run_loop",
           "strut_target", "DEFAULT_SMOOTH_HZ", "auto_smooth_hz",
           "param_table", "format_value", "calibration_of", "export_result"]

SMOOTH_HZ_RANGE = (10.0, 50.0)  # range of the automatic Savitzky-Golay cutoff [Hz]
SMOOTH_FACTOR = 5.0  # automatic cutoff = this x the displacement's 99.99 % power frequency


def auto_smooth_hz(t, x) -> float:
    """Automatic smoothing cutoff [Hz]: SMOOTH_FACTOR x the frequency below which 99.99 % of
    the (Hann-windowed, mean-removed) displacement power lies, clipped to SMOOTH_HZ_RANGE.
    On the damper-dyno files (about 1 Hz cranks, harmonics to 2.2 Hz) it gives 10-11 Hz,
    the cutoff the documented pipeline found best (50 Hz let sensor noise into v and a);
    on a 0.3-12 Hz multisine 50 Hz (below 5x the content the smoother would bias v, a)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    x = x - x.mean()
    p = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
    if not p.sum() > 0:
        return SMOOTH_HZ_RANGE[1]
    f = np.fft.rfftfreq(x.size, float(np.median(np.diff(t))))
    f99 = f[min(int(np.searchsorted(np.cumsum(p) / p.sum(), 0.9999)), f.size - 1)]
    return float(np.clip(SMOOTH_FACTOR * f99, *SMOOTH_HZ_RANGE))


DEFAULT_SMOOTH_HZ = None  # None: auto_smooth_hz per record
WEAK_PRIOR_SD = math.log(1000.0)  # weak log-normal prior of base positive parameters
CORR_CONFOUNDED = 0.95


def split_three(n: int, n_segments: int = 10, mode: str = "interleaved"):
    """(train, validation, holdout) index arrays from contiguous time segments.

    interleaved: of every 5 consecutive segments, the 2nd is validation and the 4th
    hold-out (n_segments multiple of 5 gives 60/20/20); tail: the last 20 % hold-out,
    the 20 % before it validation.
    """
    if n_segments < 5:
        raise ValueError(f"n_segments = {n_segments}; allowed: >= 5")
    if n < 10 * n_segments:
        raise ValueError(f"record has {n} samples; allowed: >= 10 per segment "
                         f"(n_segments = {n_segments})")
    edges = np.linspace(0, n, n_segments + 1).astype(int)
    segs = [np.arange(edges[i], edges[i + 1]) for i in range(n_segments)]
    if mode == "interleaved":
        val = [s for i, s in enumerate(segs) if i % 5 == 1]
        ho = [s for i, s in enumerate(segs) if i % 5 == 3]
        tr = [s for i, s in enumerate(segs) if i % 5 not in (1, 3)]
    elif mode == "tail":
        k = max(1, round(0.2 * n_segments))
        ho, val, tr = segs[-k:], segs[-2 * k:-k], segs[:-2 * k]
    else:
        raise ValueError(f"mode = {mode!r}; allowed: interleaved, tail")
    return np.concatenate(tr), np.concatenate(val), np.concatenate(ho)


def make_rig(model: str = "strut", preset: str = "gas_damper", fit_offset: bool = False,
             effects=(), valve: str = "digressive", p0: float | None = None,
             fit_area: bool = False) -> Rig:
    """Rig model from CLI words: model "strut" with preset "gas_damper" (generic gas damper,
    ``valve`` law, start charge p0 [Pa abs], rod area fitted with ``fit_area``) or
    "han2017_unit" (seed-001 unit, or any
    preset path with a [unit] section), or model "quarter-car" (measured road in the
    displacement column -> body acceleration in the force column)."""
    if model in ("quarter-car", "quarter_car"):
        return QuarterCarRig(effects=effects)
    if model != "strut":
        raise ValueError(f"model = {model!r}; allowed: strut, quarter-car")
    if preset in ("gas_damper", "gas-damper"):
        kw = {} if p0 is None else {"p0": float(p0)}
        return GasDamperRig(effects=effects, fit_offset=bool(fit_offset), valve=valve,
                            fit_area=bool(fit_area), **kw)
    return HanUnitRig(effects=effects, preset=preset, fit_offset=fit_offset)


# ----------------------------------------------------------------------------- target
@dataclasses.dataclass
class Target:
    """What the loop needs besides the rig (module doc).

    data: the rig's data (passed to ``rig.predict``); measured (N,); weights (N,) or None;
    split: (train, validation, holdout) row indices; groups: {name: rows} (records or
    channels); diagnose(rig, theta, residual) -> {group: Diagnosis}; pool: candidate
    effect names; starts(theta) -> extra start dicts for candidate fits (or None);
    features() -> (x, v) per row for discovery (None: no discovery); max_iter: trial
    evaluations per start; kind: "strut" or "drop" (report layout)."""

    data: Any
    measured: np.ndarray
    weights: np.ndarray | None
    split: tuple
    groups: dict
    diagnose: Callable
    pool: list
    starts: Callable | None = None
    features: Callable | None = None
    max_iter: int = 60
    kind: str = "strut"
    fixed: dict = dataclasses.field(default_factory=dict)
    neutral: dict | None = None

    def neutral_of(self, effect: str) -> dict:
        """{parameter: neutral value} of an effect (``neutral`` overrides the registry)."""
        if self.neutral is not None and effect in self.neutral:
            return dict(self.neutral[effect])
        info = fx.EFFECTS.get(effect)
        return dict(info.neutral or {}) if info is not None else {}


@dataclasses.dataclass
class LoopResult:
    """report (JSON-ready dict); final and base rig and FitResult; the rig data (a tuple
    of per-record data for a campaign); the split; residuals of the base and final fits
    (N,); the target; errors_before/after: per set and group NRMSE."""

    report: dict
    rig: Rig
    fit: FitResult
    base_rig: Rig
    base_fit: FitResult
    data: Any
    split: tuple
    residual_before: np.ndarray
    residual_after: np.ndarray
    target: Target | None = None
    errors_before: dict | None = None
    errors_after: dict | None = None

    def record(self, i: int) -> LoopResult:
        """The result seen from record i of a campaign (plots, per-record reports)."""
        if not isinstance(self.rig, Campaign) or not isinstance(self.base_rig, Campaign):
            return self
        sl = record_slices([np.asarray(d.F).size for d in self.data])[i]
        n0 = sl.start
        sub = lambda idx: np.asarray(idx)[(idx >= sl.start) & (idx < sl.stop)] - n0
        theta = lambda th: self.rig.record_theta(th, i)
        fit = dataclasses.replace(self.fit, theta=theta(self.fit.theta))
        bfit = dataclasses.replace(self.base_fit, theta=theta(self.base_fit.theta))
        rep = dict(self.report["records"][i], effects_added=self.report["effects_added"])
        return LoopResult(rep, self.rig.rigs[i], fit, self.base_rig.rigs[i], bfit,
                          self.data[i], tuple(sub(s) for s in self.split),
                          self.residual_before[sl], self.residual_after[sl])


def _pred(rig, theta, data):
    return np.asarray(rig.predict({k: jnp.asarray(v) for k, v in theta.items()}, data),
                      dtype=float)


def _errors(target: Target, e) -> dict:
    """{set: {group: NRMSE, "combined": RMS over groups}} for train/validation/holdout."""
    m, out = target.measured, {}
    for name, idx in zip(("train", "validation", "holdout"), target.split, strict=True):
        per = {}
        for g, rows in target.groups.items():
            ii = np.intersect1d(idx, rows)
            per[g] = nrmse(e, m, ii) if ii.size else None
        vals = [v for v in per.values() if v is not None]
        out[name] = per | {"combined": float(np.sqrt(np.mean(np.square(vals))))}
    return out


# ----------------------------------------------------------------------------- fits
def _with_default_priors(spec):
    """Weak log-normal priors on the base model's positive parameters (module doc)."""
    out = {}
    for k, s in spec.items():
        if s.effect == "base" and s.transform == "log" and s.prior_sd is None:
            s = dataclasses.replace(s, prior_mean=s.value, prior_sd=WEAK_PRIOR_SD,
                                    prior_weak=True)
        out[k] = s
    return out


def _start_value(value, spec):
    """Start a refit from a previous fitted value; a log-parameter that underflowed to 0
    (or a bounded one that reached its bound) restarts just inside its domain."""
    if spec.transform == "log" and not value > 0:
        return spec.value * 1e-9
    if spec.transform == "logit":
        span = spec.upper - spec.lower
        return min(max(value, spec.lower + 1e-6 * span), spec.upper - 1e-6 * span)
    return value


class _Fitter:
    """Fits of one loop: the target, the prior scale, the jitted predictions."""

    def __init__(self, target: Target, seed: int):
        self.t, self.seed = target, seed
        self.c: float | None = None
        self.n_fits = 0
        self.held: dict = {}  # parameters held by accepted reduced candidates

    def fit(self, rig, inits=(None,), n_random=0, fixed=None, train=None,
            max_iter=None) -> FitResult:
        t = self.t
        spec0 = _with_default_priors(rig.param_spec(t.data))
        fixed = {k: v for k, v in {**t.fixed, **self.held, **(fixed or {})}.items()
                 if k in spec0}
        tr, va, _ = t.split
        tr = tr if train is None else train
        best = None
        for j, init in enumerate(inits):
            spec = spec0
            if init:
                spec = {k: (dataclasses.replace(s, value=_start_value(float(init[k]), s))
                            if k in init else s) for k, s in spec0.items()}
            try:
                f = fit_least_squares(rig.predict, t.data, t.measured, spec, tr,
                                      holdout_idx=va, weights=t.weights, fixed=fixed or None,
                                      n_starts=1 + (n_random if j == 0 else 0),
                                      key_or_seed=self.seed + j,
                                      max_iter=max_iter or t.max_iter,
                                      prior_scale=self.c)
            except (RuntimeError, ValueError, FloatingPointError) as exc:
                if j == len(inits) - 1 and best is None:
                    raise RuntimeError(str(exc)) from exc
                continue
            self.n_fits += 1
            if best is None or f.cost < best.cost:
                best = f
        if best is None:
            raise RuntimeError("every start of the fit failed")
        if self.c is None and best.prior_scale is not None:
            self.c = best.prior_scale
        return best


def _val(target, rig, fit):
    e = _pred(rig, fit.theta, target.data) - target.measured
    return e, _errors(target, e)


def _lr(parent: FitResult, child: FitResult) -> tuple[float, float]:
    """Likelihood-ratio statistic D = n_eff ln(RSS_p/RSS_c) and its chi2 p-value."""
    dk = max(child.k - parent.k, 1)
    ratio = max(parent.rss_train, 1e-300) / max(child.rss_train, 1e-300)
    d = child.n_eff * math.log(ratio)
    return d, float(chi2.sf(max(d, 0.0), dk))


def _strength(name, fit: FitResult, neutral: dict):
    """z = |theta|/stderr_eff of the effect's strength parameters (neutral values)."""
    out = {}
    for p in neutral:
        base = [k for k in fit.param_names if split_name(k)[0] == p]
        for k in base:
            sd = (fit.stderr_eff or {}).get(k, math.inf)
            out[k] = abs(fit.theta[k]) / sd if sd and math.isfinite(sd) and sd > 0 else 0.0
    return out


def _gate(name, parent: FitResult, child: FitResult, spec, neutral) -> tuple[bool, str]:
    """Identifiability gate of the module doc; (passes, reason). Fails on a new null
    direction of the data Jacobian, on an effect parameter at a bound (a strength
    parameter at its neutral end is only "not significant"), or when no strength
    parameter's 95 % interval excludes its neutral value. Parameters with relative
    stderr_eff > 1 are reported unidentifiable but do not fail the gate by themselves
    (a Stribeck excess of zero in a Coulomb-only seal, say)."""
    own = [k for k in child.param_names if spec[k].effect == name]
    # a parent parameter at a bound (its Jacobian column vanishes there) is not made
    # singular by the candidate
    # (nor one the parent already left undetermined, e.g. a degenerate valve knee:
    # relative stderr_eff > 1 in the parent)
    weak = {k for k, sd in (parent.stderr_eff or {}).items()
            if not (math.isfinite(sd) and sd < abs(parent.theta[k]))}
    pre = set(parent.singular or []) | set(parent.unidentifiable or []) | weak | set(
        parent.at_bound or []) | {k for k in (child.at_bound or []) if spec[k].effect != name}
    new_bad = sorted(set(child.singular or []) - pre)
    if new_bad:
        return False, f"singular (null direction of the data + prior Jacobian): " \
                      f"{', '.join(new_bad)}"
    z = _strength(name, child, neutral)
    bound = []
    for k in own:
        if k not in (child.at_bound or []):
            continue
        nv = neutral.get(split_name(k)[0])
        s = spec[k]
        if nv is not None and s.transform == "logit" and abs(child.theta[k] - nv) < 0.01 * (
                s.upper - s.lower):
            continue
        bound.append(k)
    if bound:
        return False, f"at bound: {', '.join(bound)}"
    if z and max(z.values()) < 1.959964:
        worst = ", ".join(f"{k} z = {v:.2g}" for k, v in z.items())
        return False, f"95 % interval includes the neutral value ({worst})"
    loose = sorted(set(child.unidentifiable) - set(parent.unidentifiable) - set(new_bad))
    return True, ("identifiable" + (f", strength z = {max(z.values()):.3g}" if z else "")
                  + (f"; not determined (rel. stderr > 1): {', '.join(loose)}" if loose else ""))


@dataclasses.dataclass
class _Cand:
    name: str
    rig: Any
    fit: FitResult
    err: dict
    e: np.ndarray
    rel: float
    lr: float
    p: float
    gate: bool
    gate_reason: str
    qualifies: bool
    reason: str
    fixed: dict = dataclasses.field(default_factory=dict)

    def to_dict(self, base_val):
        return json_ready({"name": self.name, "nrmse_validation_base": base_val,
                           "nrmse_validation": self.err["validation"]["combined"],
                           "rel_improvement": self.rel, "lr_statistic": self.lr,
                           "lr_p": self.p, "k": self.fit.k,
                           "bic": self.fit.bic, "gate": self.gate,
                           "gate_reason": self.gate_reason, "qualifies": self.qualifies,
                           "reason": self.reason})


def _score(name, rig, fit, target, parent_fit, parent_val, min_rel, alpha=0.05):
    e, err = _val(target, rig, fit)
    v = err["validation"]["combined"]
    rel = (parent_val - v) / parent_val if parent_val > 0 else 0.0
    lr, p = _lr(parent_fit, fit)
    spec = rig.param_spec(target.data)
    neutral = target.neutral_of(name)
    if name == "discovered":  # every coefficient of a discovered term is neutral at 0
        neutral = {k: 0.0 for k, s in spec.items() if s.effect == "discovered"}
    ok_g, why_g = _gate(name, parent_fit, fit, spec, neutral)
    ok_v, ok_l = rel > min_rel, p < alpha
    reason = (f"validation NRMSE {parent_val:.4g} -> {v:.4g} ({100 * rel:+.2f} %, "
              f"{'>' if ok_v else '<='} {100 * min_rel:.3g} %), LR {lr:.1f} (p = {p:.2g}"
              f"{', significant' if ok_l else ', not significant'}), {why_g}")
    return _Cand(name, rig, fit, err, e, rel, lr, p, ok_g, why_g, ok_v and ok_l and ok_g,
                 reason)


def _reduced(c, name, rig, fit, target, parent, pv, min_rel, F, screen_iter):
    """A candidate that fails the gate because some of its own parameters are not
    identifiable (singular, or relative stderr_eff > 1: a Stribeck excess and its velocity
    on data with Coulomb friction only, say)
    is refitted with those held: at their neutral values where the effect has them, else
    at their typical (spec) values; the effect's first strength parameter stays free. Returns the
    reduced candidate when it qualifies (its held parameters are reported as fixed)."""
    if c.gate or c.gate_reason.startswith("at bound"):
        return None
    spec = rig.param_spec(target.data)
    neu = target.neutral_of(name)
    own = [k for k in fit.param_names if spec[k].effect == name]
    bad = [k for k in own if k in set(fit.singular or []) | set(fit.unidentifiable or [])]
    primary = [k for k in own if split_name(k)[0] in neu][:1]
    hold = [k for k in bad if k not in primary]
    if not hold or len(hold) == len(own):
        return None
    # at the neutral value, else at the spec's typical value (a fitted value of a
    # parameter the data do not determine may have run off: v_s -> 1e24 m/s)
    fixed = {k: neu.get(split_name(k)[0], spec[k].value) for k in hold}
    try:
        f2 = F.fit(rig, [dict(fit.theta)], fixed=fixed, max_iter=screen_iter)
    except RuntimeError:
        return None
    c2 = _score(name, rig, f2, target, parent, pv, min_rel)
    if not c2.qualifies:
        return None
    c2.reason += f"; reduced: {', '.join(hold)} held (not identifiable from these data)"
    c2.fixed = fixed
    return c2


def _neutral_init(neu, theta, spec):
    """Parent optimum + the effect's parameters at their neutral values ``neu`` (typical
    start values where the effect lists none)."""
    init = dict(theta)
    for k, s in spec.items():
        base = split_name(k)[0]
        if k not in init:
            init[k] = neu.get(base, s.value)
    return init


def _confounded_params(rig, fit: FitResult, target) -> list:
    spec = rig.param_spec(target.data)
    out = []
    names = fit.param_names
    c = np.asarray(fit.correlation)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            a, b = names[i], names[j]
            if spec[a].effect != spec[b].effect and abs(c[i, j]) > CORR_CONFOUNDED:
                out.append({"parameters": [a, b], "effects": [spec[a].effect, spec[b].effect],
                            "correlation": float(c[i, j])})
    return out


def param_table(fit: FitResult, spec, names) -> dict:
    """{name: {value, stderr, interval, identifiable, at_bound, unit, effect}}."""
    out = {}
    for k in names:
        if k not in fit.theta:
            continue
        free = k in fit.param_names
        ident = free and k not in fit.unidentifiable
        sd = (fit.stderr_eff or {}).get(k) if free else None
        out[k] = json_ready({
            "value": fit.theta[k],
            "stderr": sd if ident and sd is not None and math.isfinite(sd) else None,
            "interval": (fit.interval or {}).get(k) if ident else None,
            "identifiable": bool(ident),
            "at_bound": bool(k in (fit.at_bound or [])),
            "fixed": not free,
            "unit": spec[k].unit, "effect": spec[k].effect,
            "prior": ([spec[k].prior_mean, spec[k].prior_sd]
                      if spec[k].prior_sd is not None and not spec[k].prior_weak
                      else None)})
    return out


def format_value(name, entry) -> str:
    """'name = v ± sd unit', or 'name = v unit (unidentifiable | at bound | fixed)'."""
    v, u = entry["value"], entry.get("unit", "")
    if entry.get("fixed"):
        return f"{name} = {v:.4g} {u} (fixed)"
    tag = []
    if entry.get("at_bound"):
        tag.append("at bound")
    if not entry.get("identifiable") or entry.get("stderr") is None:
        tag.append("unidentifiable")
    if tag:
        return f"{name} = {v:.4g} {u} ({', '.join(tag)})"
    return f"{name} = {v:.4g} ± {entry['stderr']:.2g} {u}"


def _step(rig, fit, err, diags, note, target, cands=None, base_val=None):
    spec = rig.param_spec(target.data)
    return json_ready({
        "effects": list(rig.effects) + (["discovered"] if _term(rig) is not None else []),
        "note": note, "k": fit.k, "bic": fit.bic,
        "identifiable": fit.identifiable, "unidentifiable": list(fit.unidentifiable),
        "parameters": param_table(fit, spec, list(fit.theta)),
        "nrmse_train": err["train"]["combined"],
        "nrmse_validation": err["validation"]["combined"],
        "nrmse_holdout": err["holdout"]["combined"],
        "nrmse": err,
        "diagnosis": {g: d.summary() for g, d in diags.items()},
        "diagnosis_summary": "; ".join(d.summary() if len(diags) == 1 else f"{g}: {d.summary()}"
                                       for g, d in diags.items()),
        "candidates": [c.to_dict(base_val) for c in cands] if cands else None})


def _term(rig):
    r = rig.rigs[0] if isinstance(rig, Campaign) else rig
    return getattr(r, "discovered", None)


def _without(rig, name, base_rig):
    if isinstance(rig, Campaign):
        return rig.without_effect(name, base_rig.rigs)
    out = base_rig
    for e in rig.effects:
        if e != name and e not in base_rig.effects:
            out = out.with_effect(e)
    term = _term(rig)
    if term is not None and name != "discovered":
        out = out.with_discovered(term)
    return out


# ----------------------------------------------------------------------------- the loop
def run_loop(rig: Rig, target: Target, *, n_starts: int = 2, max_effects: int = 4,
             min_rel_improvement: float = 0.02, confound_rel: float = 0.02, seed: int = 0,
             backward: bool = True, discover: bool = True, screen_iter: int | None = 25,
             progress=None) -> dict:
    """The loop of the module doc on any rig; returns a dict with the report parts and
    the fits (used by close_the_loop and drop.close_drop_loop). screen_iter: trial
    evaluations of each candidate's screening fit (the chosen one is then refined to the
    target's max_iter from its optimum; None: every candidate gets the full budget)."""
    say = progress or (lambda m: None)
    F = _Fitter(target, seed)
    say(f"base fit: {_rig_name(rig)}, {target.measured.size} samples, "
        f"{len(target.split[0])} train")
    base_fit = F.fit(rig, (None,), n_random=max(0, n_starts - 1))
    e0, err0 = _val(target, rig, base_fit)
    steps = [_step(rig, base_fit, err0, target.diagnose(rig, base_fit.theta, e0), "base model",
                   target)]
    cur_rig, cur_fit, cur_err, cur_e = rig, base_fit, err0, e0
    confounded, outcome = [], ""
    added = 0
    while added < max_effects:
        left = [n for n in target.pool if n not in cur_rig.effects]
        if not left:
            outcome = "every candidate effect is in the model"
            break
        # null candidate: the parent refitted from a fresh random start
        try:
            null = F.fit(cur_rig, ({},), n_random=1)
            if null.cost < cur_fit.cost * (1 - 1e-6):
                say(f"  null refit lowers the train cost {cur_fit.cost:.6g} -> {null.cost:.6g}")
                cur_fit = null
                cur_e, cur_err = _val(target, cur_rig, cur_fit)
        except RuntimeError:
            pass
        pv = cur_err["validation"]["combined"]
        cands = []
        label = f"step {len(steps)}: candidate fits"
        tick(progress, 0, len(left), label)
        for i_c, name in enumerate(left):
            r = cur_rig.with_effect(name)
            t_c = time.time()
            spec = r.param_spec(target.data)
            inits = [dict(cur_fit.theta)]
            if target.starts is not None:
                inits += target.starts(cur_fit.theta)
            try:
                f = F.fit(r, inits, max_iter=screen_iter)
            except RuntimeError:
                f = None
            if f is None or f.cost > cur_fit.cost * (1 + 1e-9):
                # the nested start (parent + neutral effect) only when the typical start
                # did not reach the parent's cost: it cannot end above the parent
                try:
                    fn = F.fit(r, [_neutral_init(target.neutral_of(name), cur_fit.theta, spec)],
                               max_iter=screen_iter)
                    f = fn if f is None or fn.cost < f.cost else f
                except RuntimeError as exc:
                    if f is None:
                        say(f"  candidate {name}: fit failed ({exc})")
                        tick(progress, i_c + 1, len(left), label)
                        continue
            c = _score(name, r, f, target, cur_fit, pv, min_rel_improvement)
            c = _reduced(c, name, r, f, target, cur_fit, pv, min_rel_improvement, F,
                         screen_iter) or c
            if f.cost > cur_fit.cost * (1 + 1e-6):
                c.reason += "; train cost above the parent's (not nested at the optimum)"
            cands.append(c)
            say(f"  candidate {name}: validation NRMSE {c.err['validation']['combined']:.4g} "
                f"({time.time() - t_c:.1f} s)")
            tick(progress, i_c + 1, len(left), label)
        cands.sort(key=lambda c: c.err["validation"]["combined"])
        steps[-1]["candidates"] = [c.to_dict(pv) for c in cands]
        good = [c for c in cands if c.qualifies]
        if not good:
            best = cands[0] if cands else None
            outcome = ("no candidate qualifies" + (f" (best tried: {best.name!r}, "
                                                   f"{best.reason})" if best else ""))
            break
        best = good[0]
        if screen_iter and screen_iter < target.max_iter:
            # the winner of the screening fits, refined to the full budget from its optimum
            try:
                fr = F.fit(best.rig, [dict(best.fit.theta)], fixed=best.fixed)
                if fr.cost <= best.fit.cost:
                    held = best.fixed
                    best = _score(best.name, best.rig, fr, target, cur_fit, pv,
                                  min_rel_improvement)
                    best.fixed = held
            except RuntimeError:
                pass
            if not best.qualifies:
                outcome = f"{best.name} qualified in screening but not after refinement"
                break
        if len(good) > 1:
            a, b = good[0], good[1]
            va, vb = a.err["validation"]["combined"], b.err["validation"]["combined"]
            if (vb - va) / max(va, 1e-300) < confound_rel:
                why = fx.CONFOUNDED.get(frozenset((a.name, b.name)), "") if hasattr(
                    fx, "CONFOUNDED") else ""
                confounded.append({"effects": [a.name, b.name], "step": len(steps),
                                   "nrmse_validation": [va, vb], "why": why,
                                   "resolution": f"{a.name} added (lower validation error); "
                                                 "the data do not separate the two"})
                say(f"  confounded: {a.name} vs {b.name} ({va:.4g} vs {vb:.4g})")
        cur_rig, cur_fit, cur_err, cur_e = best.rig, best.fit, best.err, best.e
        F.held.update(best.fixed)
        added += 1
        steps.append(_step(cur_rig, cur_fit, cur_err,
                           target.diagnose(cur_rig, cur_fit.theta, cur_e),
                           f"added {best.name}: {best.reason}", target))
        say(f"added {best.name}: validation NRMSE {cur_err['validation']['combined']:.4g}, "
            f"hold-out NRMSE {cur_err['holdout']['combined']:.4g}")
    else:
        outcome = f"stopped after max_effects = {max_effects}"

    removed = []
    if backward and len(cur_rig.effects) > len(rig.effects) + 0:
        for name in [e for e in reversed(cur_rig.effects) if e not in rig.effects]:
            r = _without(cur_rig, name, rig)
            spec = r.param_spec(target.data)
            try:
                f = F.fit(r, ({k: v for k, v in cur_fit.theta.items() if k in spec},))
            except RuntimeError:
                continue
            e, err = _val(target, r, f)
            v, vc = err["validation"]["combined"], cur_err["validation"]["combined"]
            lr, p = _lr(f, cur_fit)
            keep = (v - vc) / max(vc, 1e-300) > min_rel_improvement and p < 0.05
            entry = {"effect": name, "nrmse_validation_without": v, "nrmse_validation_with": vc,
                     "lr_statistic": lr, "lr_p": p, "removed": not keep}
            removed.append(json_ready(entry))
            if not keep:
                say(f"backward: removed {name} (validation {vc:.4g} -> {v:.4g}, p = {p:.2g})")
                cur_rig, cur_fit, cur_err, cur_e = r, f, err, e
                steps.append(_step(cur_rig, cur_fit, cur_err,
                                   target.diagnose(cur_rig, cur_fit.theta, cur_e),
                                   f"removed {name} (backward elimination)", target))

    discovery = None
    if discover and target.features is not None and hasattr(
            rig.rigs[0] if isinstance(rig, Campaign) else rig, "with_discovered"):
        discovery = _discover(cur_rig, cur_fit, cur_e, cur_err, target, F,
                              min_rel_improvement, say)
        if discovery is not None and discovery.pop("_accepted", False):
            cur_rig, cur_fit = discovery.pop("_rig"), discovery.pop("_fit")
            cur_e, cur_err = _val(target, cur_rig, cur_fit)
            steps.append(_step(cur_rig, cur_fit, cur_err,
                               target.diagnose(cur_rig, cur_fit.theta, cur_e),
                               f"added {discovery['name']}: {discovery['reason']}", target))
        elif discovery is not None:
            discovery.pop("_rig", None)
            discovery.pop("_fit", None)
    added_names = [e for e in cur_rig.effects if e not in rig.effects]
    if _term(cur_rig) is not None and discovery is not None:
        added_names.append(discovery["name"])
    return {"base_fit": base_fit, "fit": cur_fit, "rig": cur_rig, "e0": e0, "e1": cur_e,
            "err0": err0, "err1": cur_err, "steps": steps, "outcome": outcome or
            "no candidate qualifies", "confounded": confounded, "backward": removed,
            "discovery": discovery, "effects_added": added_names, "fitter": F,
            "confounded_parameters": _confounded_params(cur_rig, cur_fit, target)}


def _rig_name(rig):
    if isinstance(rig, Campaign):
        return f"{type(rig.rigs[0]).__name__} campaign of {rig.n_records}"
    return type(rig).__name__


def _discover(rig, fit, e, err, target, F, min_rel, say):
    """Sparse discovery on the residual, then the term fitted inside the model."""
    try:
        from trackjax.identify import discover as dsc
    except ImportError:  # pragma: no cover - the module is part of the package
        return None
    x, v = target.features()
    tr, va, _ = target.split
    # features without a library alias: a discovered term explains what the library
    # cannot, and never duplicates the rig's own laws (gas spring, valve, friction)
    res = dsc.discover(-e, x, v, tr, va, features=dsc.NOVEL_FEATURES, measured=target.measured)
    if res is None or res.term is None:
        return {"name": None, "accepted": False,
                "reason": "sparse regression finds no term that lowers the validation "
                          "residual", "path": json_ready(getattr(res, "path", None))}
    term = res.term
    r = rig.with_discovered(term)
    init = dict(fit.theta)
    for nm, c in zip(term.param_names(), res.coefs, strict=True):
        init[nm] = float(c)
    try:
        f = F.fit(r, (init,))
    except RuntimeError as exc:
        return {"name": None, "accepted": False, "reason": f"fit failed: {exc}"}
    c = _score("discovered", r, f, target, fit, err["validation"]["combined"], min_rel)
    coefs = [f.theta[nm] for nm in term.param_names()]
    name = f"discovered:{term.expression(coefs)}"
    shape = json_ready(dsc.describe_shape(term, coefs, x, v)) if hasattr(
        dsc, "describe_shape") else None
    aliases = [getattr(dsc, "LIBRARY_ALIASES", {}).get(ft) for ft in term.features]
    say(f"discovery: {name}: {c.reason}")
    return {"name": name, "accepted": c.qualifies, "reason": c.reason,
            "features": list(term.features), "coefficients": coefs,
            "nrmse_validation_before": err["validation"]["combined"],
            "nrmse_validation_after": c.err["validation"]["combined"],
            "residual_regression": {"nrmse_val_before": res.nrmse_val_before,
                                    "nrmse_val_after": res.nrmse_val_after},
            "resembles": sorted({a for a in aliases if a}), "shape": shape,
            "_accepted": c.qualifies, "_rig": r, "_fit": f}


# ----------------------------------------------------------------------------- strut records
def _diag(e, data) -> Diagnosis:
    sig = {"velocity": np.asarray(data.v), "displacement": np.asarray(data.x),
           "acceleration": np.asarray(data.a), "time": np.asarray(data.t)}
    if data.has_temperature:
        sig["temperature"] = np.asarray(data.T)
    return diagnose(e, np.asarray(data.t), sig, input_signal=np.asarray(data.x),
                    dt=float(data.dt))


def strut_target(records, rig, *, smooth_window=None, smooth_hz=DEFAULT_SMOOTH_HZ,
                 decimate=1, n_segments=10, split_mode="interleaved", candidates=None,
                 fixed=None, max_iter=60):
    """(target, datas) for strut/quarter-car records and a rig or Campaign (module doc)."""
    from trackjax.identify.rig import default_window

    if int(decimate) != decimate or decimate < 1:
        raise ValueError(f"decimate = {decimate!r}; allowed: integer >= 1")
    datas = []
    for rec in records:
        w = smooth_window
        if w is None and not rec.meta.get("smooth_window"):
            hz = auto_smooth_hz(rec.time_s, rec.displacement_m) if smooth_hz is None \
                else float(smooth_hz)
            w = default_window(1.0 / rec.dt, 3, hz)
        d = rig_data(rec, smooth_window=w)
        datas.append(_decimate(d, decimate) if decimate > 1 else d)
    sizes = [int(np.asarray(d.F).size) for d in datas]
    sl = record_slices(sizes)
    splits = [split_three(n, n_segments, split_mode) for n in sizes]
    split = tuple(np.concatenate([sp[k] + s.start for sp, s in zip(splits, sl, strict=True)])
                  for k in range(3))
    names = [rec.source or f"record {i}" for i, rec in enumerate(records)]
    if len(set(names)) != len(names):
        names = [f"{i}:{n}" for i, n in enumerate(names)]
    groups = {n: np.arange(s.start, s.stop) for n, s in zip(names, sl, strict=True)}
    measured = np.concatenate([np.asarray(d.F, float) for d in datas])
    base = rig.rigs[0] if isinstance(rig, Campaign) else rig
    has_t = all(d.has_temperature for d in datas)
    pool = fx.available_effects(base, datas[0] if has_t else None) if candidates is None \
        else list(candidates)
    if not has_t:
        pool = [p for p in pool if not fx.EFFECTS[p].needs_temperature]
    pool = [p for p in pool if p not in base.effects]
    for name in pool:
        fx.check_effects((name,), type(base).__name__)

    def diag(r, theta, e):
        return {n: _diag(e[s], d) for n, s, d in zip(names, sl, datas, strict=True)}

    def features():
        return (np.concatenate([np.asarray(d.x) for d in datas]),
                np.concatenate([np.asarray(d.v) for d in datas]))

    data = tuple(datas) if isinstance(rig, Campaign) else datas[0]
    tgt = Target(data=data, measured=measured,
                 weights=record_weights([np.asarray(d.F) for d in datas]), split=split,
                 groups=groups, diagnose=diag, pool=pool,
                 features=features if hasattr(base, "with_discovered") else None,
                 max_iter=max_iter, fixed=dict(fixed or {}))
    return tgt, datas


def close_the_loop(record, model: str = "strut", preset: str = "gas_damper",
                   fit_offset: bool | None = None, *, rig: Rig | None = None,
                   n_segments: int = 10, split_mode: str = "interleaved", n_starts: int = 2,
                   max_effects: int = 4, candidates=None, seed: int = 0, decimate: int = 1,
                   smooth_window=None, smooth_hz: float | None = DEFAULT_SMOOTH_HZ,
                   min_rel_improvement: float = 0.02, fixed=None, per_record=(),
                   prior_width: float = 0.1, loro: bool = True, backward: bool = True,
                   discover: bool = True, max_iter: int = 60, progress=None) -> LoopResult:
    """Run the loop on one rig record or a campaign (a list of records); returns the
    report and the fitted models.

    rig: a rig (overrides model/preset/fit_offset) or a list of rigs (one per record);
    per_record: parameter names fitted per record (campaign); a per-record ``p0`` with a
    declared charge (``record.meta["gas_charge_abs_Pa"]``) gets a log-normal prior of
    relative width ``prior_width``; candidates: effect names (default: all that apply);
    decimate: keep every k-th sample; smooth_window / smooth_hz: Savitzky-Golay window
    [samples] or cutoff [Hz] (None: ``auto_smooth_hz``); fixed: {parameter: value} held;
    loro: leave-one-record-out validation for campaigns; progress: ``progress(message)``
    per stage and
    ``trackjax.progress.tick`` over the candidate fits of each step.
    """
    t_start = time.time()
    records = list(record) if isinstance(record, (list, tuple)) else [record]
    if not records or not all(isinstance(r, StrutRecord) for r in records):
        raise ValueError("record: a StrutRecord or a non-empty list of them")
    if not (isinstance(prior_width, (int, float)) and prior_width > 0):
        raise ValueError(f"prior_width = {prior_width!r}; allowed: > 0 (relative sd)")
    campaign = isinstance(record, (list, tuple))
    if rig is None:
        rigs = []
        for rec in records:
            zero_known = rec.meta.get("displacement_zero_known", True)
            fo = (not zero_known) if fit_offset is None else fit_offset
            rigs.append(make_rig(model, preset, fo, p0=rec.meta.get("gas_charge_abs_Pa")))
    elif isinstance(rig, (list, tuple)):
        rigs = list(rig)
    else:
        rigs = [rig] * len(records)
    if len(rigs) != len(records):
        raise ValueError(f"{len(rigs)} rigs for {len(records)} records; allowed: one per record")
    spec0 = rigs[0].param_spec(None)
    known = set(spec0) | set(fx.PARAMS) | {"a_rod"}
    bad = [n for n in per_record if n not in known]
    if bad:
        raise ValueError(f"per_record names {bad} are not parameters of {type(rigs[0]).__name__}"
                         f"; allowed: {sorted(known)}")
    if campaign:
        priors = []
        for rec in records:
            pr = {}
            if "p0" in per_record and rec.meta.get("gas_charge_abs_Pa"):
                pr["p0"] = (float(rec.meta["gas_charge_abs_Pa"]), float(prior_width))
            priors.append(pr)
        rig_obj: Rig | Campaign = Campaign(rigs, per_record, priors,
                                           sources=[r.source for r in records])
    else:
        rig_obj = rigs[0]
    target, datas = strut_target(records, rig_obj, smooth_window=smooth_window,
                                 smooth_hz=smooth_hz, decimate=decimate, n_segments=n_segments,
                                 split_mode=split_mode, candidates=candidates, fixed=fixed,
                                 max_iter=max_iter)
    out = run_loop(rig_obj, target, n_starts=n_starts, max_effects=max_effects,
                   min_rel_improvement=min_rel_improvement, seed=seed, backward=backward,
                   discover=discover, progress=progress)
    fit, base_fit, cur_rig = out["fit"], out["base_fit"], out["rig"]
    err0, err1 = out["err0"], out["err1"]
    spec = cur_rig.param_spec(target.data)
    shared = [k for k in fit.theta if "@" not in k]
    sl = record_slices([np.asarray(d.F).size for d in datas])
    recs = []
    loro_err = _loro(cur_rig, fit, target, datas, out["fitter"], progress) if (
        campaign and loro and len(records) > 1) else [None] * len(records)
    for i, (rec, g) in enumerate(zip(records, target.groups, strict=True)):
        own = [k for k in fit.theta if split_name(k)[1] == i]
        recs.append(json_ready({
            "source": rec.source,
            "meta": {k: v for k, v in rec.meta.items()
                     if isinstance(v, (int, float, str, bool))},
            "parameters": {split_name(k)[0]: v for k, v in
                           param_table(fit, spec, own).items()},
            "n_samples": int(sl[i].stop - sl[i].start),
            "nrmse_train_before": err0["train"][g], "nrmse_train_after": err1["train"][g],
            "nrmse_validation_before": err0["validation"][g],
            "nrmse_validation_after": err1["validation"][g],
            "nrmse_holdout_before": err0["holdout"][g],
            "nrmse_holdout_after": err1["holdout"][g],
            "nrmse_loro": loro_err[i]}))
    d0 = datas[0]
    report = {
        "source": records[0].source if not campaign else [r.source for r in records],
        "model": _rig_name(rig_obj),
        "n_samples": int(target.measured.size),
        "dt_s": float(d0.dt),
        "smooth_window": [int(d.smooth_window) for d in datas],
        "split": {"mode": split_mode, "n_segments": n_segments,
                  "n_train": int(target.split[0].size),
                  "n_validation": int(target.split[1].size),
                  "n_holdout": int(target.split[2].size)},
        "per_record": list(per_record),
        "effects_added": out["effects_added"],
        "nrmse_train_before": err0["train"]["combined"],
        "nrmse_train_after": err1["train"]["combined"],
        "nrmse_validation_before": err0["validation"]["combined"],
        "nrmse_validation_after": err1["validation"]["combined"],
        "nrmse_holdout_before": err0["holdout"]["combined"],
        "nrmse_holdout_after": err1["holdout"]["combined"],
        "parameters": param_table(fit, spec, shared),
        "records": recs,
        "fixed": {k: float(v) for k, v in (fixed or {}).items()},
        "outcome": out["outcome"],
        "confounded": out["confounded"],
        "confounded_parameters": out["confounded_parameters"],
        "backward": out["backward"],
        "discovery": out["discovery"],
        "remaining_structure": {g: d.summary() for g, d in
                                target.diagnose(cur_rig, fit.theta, out["e1"]).items()},
        "steps": out["steps"],
        "n_fits": out["fitter"].n_fits,
        "prior_scale": out["fitter"].c,
        "wall_s": time.time() - t_start,
    }
    if not campaign:
        report["remaining_structure"] = next(iter(report["remaining_structure"].values()))
    report = json_ready(report)
    _check_finite(report)
    return LoopResult(report=report, rig=cur_rig, fit=fit, base_rig=rig_obj,
                      base_fit=base_fit, data=target.data, split=target.split,
                      residual_before=out["e0"], residual_after=out["e1"], target=target,
                      errors_before=err0, errors_after=err1)


def _loro(rig: Campaign, fit: FitResult, target: Target, datas, F: _Fitter, progress):
    """Leave-one-record-out hold-out NRMSE per record (module doc)."""
    say = progress or (lambda m: None)
    sl = record_slices([np.asarray(d.F).size for d in datas])
    out = []
    for j in range(rig.n_records):
        others = [i for i in range(rig.n_records) if i != j]
        try:
            sub = rig.sub(others)
            ren = {}
            for k, v in fit.theta.items():
                b, i = split_name(k)
                if i is None:
                    ren[k] = v
                elif i in others:
                    ren[f"{b}@{others.index(i)}"] = v
            tg = _sub_target(target, datas, others, sl)
            fo = _Fitter(tg, F.seed)
            fo.c = F.c
            f_others = fo.fit(sub, (ren,))
            one = rig.sub([j])
            tj = _sub_target(target, datas, [j], sl)
            shared = {k: v for k, v in f_others.theta.items() if "@" not in k}
            init = {**shared, **{f"{split_name(k)[0]}@0": v for k, v in fit.theta.items()
                                 if split_name(k)[1] == j}}
            spec_j = one.param_spec(tj.data)
            free = [k for k in spec_j if "@" in k]
            fj = _Fitter(tj, F.seed)
            fj.c = F.c
            if free:
                f_j = fj.fit(one, (init,), fixed=shared)
                theta_j = f_j.theta
            else:
                theta_j = {**shared}
            e = _pred(one, theta_j, tj.data) - tj.measured
            out.append(float(nrmse(e, tj.measured, tj.split[2])))
            say(f"LORO {rig.sources[j]}: hold-out NRMSE {out[-1]:.4g}")
        except (RuntimeError, ValueError) as exc:
            say(f"LORO {rig.sources[j]}: failed ({exc})")
            out.append(None)
    return out


def _sub_target(target: Target, datas, idx, sl):
    rows = [np.arange(sl[i].start, sl[i].stop) for i in idx]
    off = np.concatenate([[0], np.cumsum([r.size for r in rows])])
    split = []
    for s in target.split:
        parts = []
        for k, r in enumerate(rows):
            m = (s >= r[0]) & (s <= r[-1])
            parts.append(s[m] - r[0] + off[k])
        split.append(np.concatenate(parts))
    allrows = np.concatenate(rows)
    names = list(target.groups)
    groups = {names[i]: np.arange(off[k], off[k + 1]) for k, i in enumerate(idx)}
    return Target(data=tuple(datas[i] for i in idx), measured=target.measured[allrows],
                  weights=None if target.weights is None else target.weights[allrows],
                  split=tuple(split), groups=groups, diagnose=target.diagnose, pool=[],
                  max_iter=target.max_iter, fixed=target.fixed)


def _decimate(data, k):
    kw = {}
    for f in dataclasses.fields(data):
        v = getattr(data, f.name)
        if f.name == "dt":
            kw[f.name] = v * k
        elif hasattr(v, "shape") and getattr(v, "ndim", 0) == 1:
            kw[f.name] = jnp.asarray(v)[::k]
        else:
            kw[f.name] = v
    return type(data)(**kw)


def _check_finite(obj, path="report"):
    """No NaN or inf is ever written as a result."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{path}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{path}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        raise FloatingPointError(f"non-finite value at {path}")


def calibration_of(result: LoopResult, record: int = 0):
    """(rig, theta, names, cov, meta) of one record's calibrated unit from a loop result
    (a campaign: the shared parameters and record ``record``'s own), for
    trackjax.identify.export.export_calibration. cov: the fit's covariance (correlated
    residuals counted as n_eff samples, fit.py), restricted to the record's parameters;
    parameters without a finite covariance are left out of ``names`` (held at their value
    when sampled)."""
    fit, rig = result.fit, result.rig
    if isinstance(rig, Campaign):
        if not 0 <= record < rig.n_records:
            raise ValueError(f"record = {record}; allowed: 0 .. {rig.n_records - 1}")
        one, theta = rig.rigs[record], rig.record_theta(fit.theta, record)
        keep = [k for k in fit.param_names if split_name(k)[1] in (None, record)]
        rename = {k: split_name(k)[0] for k in keep}
        src = rig.sources[record]
    else:
        one, theta = rig, dict(fit.theta)
        keep = list(fit.param_names)
        rename = {k: k for k in keep}
        src = result.report.get("source")
    idx = [fit.param_names.index(k) for k in keep]
    cov = None if fit.cov is None else np.asarray(fit.cov)[np.ix_(idx, idx)]
    names = [rename[k] for k in keep]
    if cov is not None:
        ok = [i for i in range(len(names)) if np.isfinite(cov[i]).all() and cov[i, i] > 0]
        names, cov = [names[i] for i in ok], cov[np.ix_(ok, ok)]
    else:
        names, cov = [], np.zeros((0, 0))
    rep = result.report
    meta = {"source": str(src), "effects_added": list(rep.get("effects_added", [])),
            "nrmse_holdout_before": rep.get("nrmse_holdout_before"),
            "nrmse_holdout_after": rep.get("nrmse_holdout_after"),
            "campaign": [str(s) for s in rep["source"]] if isinstance(rep.get("source"), list)
            else [str(rep.get("source"))]}
    return one, {k: float(v) for k, v in theta.items()}, names, cov, json_ready(meta)


def export_result(result: LoopResult, path, record: int = 0):
    """Write the calibrated unit of ``result`` (``calibration_of``) as a preset TOML."""
    from trackjax.identify.export import export_calibration

    return export_calibration(path, *calibration_of(result, record))
