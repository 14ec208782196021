"""Close the loop: fit the base model, diagnose the residual, add the effect that pays
for its parameters, refit, repeat until no candidate qualifies.

Data split (by contiguous time segments, ``split_three``): **train** segments are the
only data any fit sees; **validation** segments choose the effects (candidate ranking by
validation NRMSE reduction + BIC on train, diagnose.rank_candidates); **hold-out**
segments are used for nothing but the reported before/after errors. So candidates are
ranked by their error reduction on data no fit has seen (validation; fit_least_squares
gets the validation indices as its ``holdout_idx``, so a FitResult's ``nrmse_holdout``
is the validation NRMSE here), and the hold-out errors the report quotes come from data
that no fit and no choice has seen. With ``mode="interleaved"`` (default) the record is
cut into ``n_segments`` pieces and the validation / hold-out pieces alternate through it,
so slow drifts (temperature) are present in all three sets; ``mode="tail"`` takes the
last pieces as hold-out (excitation in the hold-out differs from the fitting one when
the record was made that way: the undeclared-effect tests do that).

Each step records the model (effects), the parameters with standard errors, train /
validation / hold-out NRMSE (``fit.nrmse``: RMS(residual) / RMS(measured - mean)), the
diagnosis of the residual, and the candidate ranking. When no candidate qualifies and
structure remains, the report says so plainly (``diagnose.explain_remaining``).

Candidate fits start from the current fitted parameters plus the effect's initial
values (start 0), with ``n_starts - 1`` random restarts around them.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jnp
import numpy as np

from trackjax._io import json_ready
from trackjax.identify import effects as fx
from trackjax.identify.data import StrutRecord
from trackjax.identify.diagnose import Diagnosis, diagnose, explain_remaining, rank_candidates
from trackjax.identify.fit import FitResult, fit_least_squares, nrmse
from trackjax.identify.rig import GasDamperRig, HanUnitRig, QuarterCarRig, RigData, rig_data
from trackjax.progress import tick
from trackjax.protocols import Rig

__all__ = ["split_three", "close_the_loop", "LoopResult", "make_rig"]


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


def make_rig(model: str = "strut", preset: str = "han2017_unit", fit_offset: bool = False,
             effects=()) -> Rig:
    """Rig model from CLI words: model "strut" with preset "han2017_unit" (seed-001 unit,
    or any preset path with a [unit] section) or "gas_damper" (generic gas damper), or
    model "quarter-car" (measured road in the displacement column -> body acceleration
    in the force column)."""
    if model in ("quarter-car", "quarter_car"):
        return QuarterCarRig(effects=effects)
    if model != "strut":
        raise ValueError(f"model = {model!r}; allowed: strut, quarter-car")
    if preset in ("gas_damper", "gas-damper"):
        return GasDamperRig(effects=effects, fit_offset=True if fit_offset is None else fit_offset)
    return HanUnitRig(effects=effects, preset=preset, fit_offset=fit_offset)


@dataclasses.dataclass
class LoopResult:
    """report (JSON-ready dict), final and base rig and FitResult, the (decimated) data,
    the (train, validation, holdout) split, residuals (n,) of the base and final fits."""

    report: dict
    rig: Rig
    fit: FitResult
    base_rig: Rig
    base_fit: FitResult
    data: RigData
    split: tuple
    residual_before: np.ndarray
    residual_after: np.ndarray


def _errors(rig: Rig, fit: FitResult, data, measured, split):
    y = np.asarray(rig.predict({k: jnp.asarray(v) for k, v in fit.theta.items()}, data))
    e = y - measured
    tr, va, ho = split
    return e, {"train": nrmse(e, measured, tr), "validation": nrmse(e, measured, va),
               "holdout": nrmse(e, measured, ho)}


def _diag(e, data) -> Diagnosis:
    sig = {"velocity": np.asarray(data.v), "displacement": np.asarray(data.x),
           "acceleration": np.asarray(data.a), "time": np.asarray(data.t)}
    if data.has_temperature:
        sig["temperature"] = np.asarray(data.T)
    return diagnose(e, np.asarray(data.t), sig, input_signal=np.asarray(data.x),
                    dt=float(data.dt))


def _fit(rig: Rig, data, measured, split, n_starts, seed, init=None, max_iter=60,
         fixed=None) -> FitResult:
    spec = rig.param_spec(data)
    if init:
        spec = {k: (dataclasses.replace(s, value=_start_value(float(init[k]), s))
                    if k in init else s) for k, s in spec.items()}
    tr, va, _ = split
    fixed = {k: v for k, v in (fixed or {}).items() if k in spec}
    return fit_least_squares(rig.predict, data, measured, spec, tr, holdout_idx=va,
                             n_starts=n_starts, key_or_seed=seed, max_iter=max_iter,
                             fixed=fixed or None)


def _step_record(rig: Rig, data, fit: FitResult, errs, diag: Diagnosis, ranking=None, note=""):
    spec = rig.param_spec(data)
    return {
        "effects": list(rig.effects),
        "parameters": {k: {"value": v, "stderr": json_ready(fit.stderr.get(k)),
                           "unit": spec[k].unit, "effect": spec[k].effect}
                       for k, v in fit.theta.items()},
        "k": fit.k,
        "bic": fit.bic,
        "nrmse_train": errs["train"],
        "nrmse_validation": errs["validation"],
        "nrmse_holdout": errs["holdout"],
        "identifiable": fit.identifiable,
        "unidentifiable": list(fit.unidentifiable),
        "diagnosis_summary": diag.summary(),
        "diagnosis": {k: v for k, v in diag.to_dict().items() if k not in ("freqs", "psd",
                                                                             "coherence", "acf")},
        "candidates": [c.to_dict() for c in ranking] if ranking is not None else None,
        "note": note,
    }


def close_the_loop(record: StrutRecord, model: str = "strut", preset: str = "gas_damper",
                   fit_offset: bool | None = None, *, rig: Rig | None = None,
                   n_segments: int = 10,
                   split_mode: str = "interleaved", n_starts: int = 3, max_effects: int = 3,
                   candidates=None, seed: int = 0, decimate: int = 1, smooth_window=None,
                   min_rel_improvement: float = 0.02, fixed=None, progress=None) -> LoopResult:
    """Run the loop on one rig record; returns the report and the fitted models.

    rig: a rig model instance (overrides model/preset/fit_offset); candidates: effect
    names to consider (default: all that apply to the rig and data); decimate: keep
    every k-th sample (after differentiation) to speed up exploratory runs; fixed:
    {parameter: value} held at a known value in every fit (e.g. a declared gas charge);
    progress: ``progress(message)`` per stage (None: silent), and
    ``trackjax.progress.tick`` over the candidate fits of each step (a bar with ETA when it
    is a ``trackjax.progress.Progress``).
    """
    t_start = time.time()
    say = progress or (lambda m: None)
    if int(decimate) != decimate or decimate < 1:
        raise ValueError(f"decimate = {decimate!r}; allowed: integer >= 1")
    data = rig_data(record, smooth_window=smooth_window)
    if decimate > 1:
        data = _decimate(data, decimate)
    if rig is None:
        zero_known = record.meta.get("displacement_zero_known", True)
        fo = (not zero_known) if fit_offset is None else fit_offset
        rig = make_rig(model, preset, fo)
    measured = np.asarray(data.F)
    split = split_three(measured.size, n_segments, split_mode)
    pool = fx.available_effects(rig, data) if candidates is None else list(candidates)
    for name in pool:
        fx.check_effects((name,), type(rig).__name__)

    say(f"base fit: {type(rig).__name__}, {measured.size} samples, {len(split[0])} train")
    base_fit = _fit(rig, data, measured, split, n_starts, seed, fixed=fixed)
    e0, err0 = _errors(rig, base_fit, data, measured, split)
    d0 = _diag(e0, data)
    steps = [_step_record(rig, data, base_fit, err0, d0, note="base model")]
    cur_rig, cur_fit, cur_err, cur_e, cur_d = rig, base_fit, err0, e0, d0
    outcome = ""
    while len(cur_rig.effects) - len(rig.effects) < max_effects:
        left = [n for n in pool if n not in cur_rig.effects]
        if not left:
            outcome = "every candidate effect is in the model"
            break
        cand_fits, cand_rigs = {}, {}
        label = f"step {len(steps)}: candidate fits"
        tick(progress, 0, len(left), label)
        for i_c, name in enumerate(left):
            r = cur_rig.with_effect(name)
            t_c = time.time()
            try:
                cand_fits[name] = _fit(r, data, measured, split, max(1, n_starts - 1),
                                       seed + 1, init=cur_fit.theta, fixed=fixed)
                cand_rigs[name] = r
                say(f"  candidate {name}: validation NRMSE {cand_fits[name].nrmse_holdout:.4g} "
                    f"({time.time() - t_c:.1f} s)")
            except (RuntimeError, ValueError, FloatingPointError) as exc:
                say(f"  candidate {name}: fit failed ({exc})")
            tick(progress, i_c + 1, len(left), label)
        ranking = rank_candidates(cur_fit, cand_fits, min_rel_improvement)
        steps[-1]["candidates"] = [c.to_dict() for c in ranking]
        best = next((c for c in ranking if c.qualifies), None)
        if best is None:
            outcome = explain_remaining(cur_d, ranking)
            break
        cur_rig, cur_fit = cand_rigs[best.name], cand_fits[best.name]
        cur_e, cur_err = _errors(cur_rig, cur_fit, data, measured, split)
        cur_d = _diag(cur_e, data)
        steps.append(_step_record(cur_rig, data, cur_fit, cur_err, cur_d,
                                  note=f"added {best.name}: {best.reason}"))
        say(f"added {best.name}: hold-out NRMSE {cur_err['holdout']:.4g}")
    else:
        outcome = f"stopped after max_effects = {max_effects}"
    if not outcome:
        outcome = "no candidate qualifies"
    added = [e for e in cur_rig.effects if e not in rig.effects]
    report = {
        "source": record.source,
        "model": type(rig).__name__,
        "n_samples": int(measured.size),
        "dt_s": float(data.dt),
        "split": {"mode": split_mode, "n_segments": n_segments,
                  "n_train": int(split[0].size), "n_validation": int(split[1].size),
                  "n_holdout": int(split[2].size)},
        "effects_added": added,
        "nrmse_train_before": err0["train"],
        "nrmse_train_after": cur_err["train"],
        "nrmse_validation_before": err0["validation"],
        "nrmse_validation_after": cur_err["validation"],
        "nrmse_holdout_before": err0["holdout"],
        "nrmse_holdout_after": cur_err["holdout"],
        "fixed": {k: float(v) for k, v in (fixed or {}).items()},
        "outcome": outcome,
        "remaining_structure": cur_d.summary(),
        "steps": steps,
        "wall_s": time.time() - t_start,
    }
    _check_finite(report)
    return LoopResult(report=report, rig=cur_rig, fit=cur_fit, base_rig=rig, base_fit=base_fit,
                      data=data, split=split, residual_before=e0, residual_after=cur_e)


def _start_value(value, spec):
    """Start a refit from a previous fitted value; a log-parameter that underflowed to 0
    (or a bounded one that reached its bound) restarts just inside its domain."""
    if spec.transform == "log" and not value > 0:
        return spec.value * 1e-9
    if spec.transform == "logit":
        span = spec.upper - spec.lower
        return min(max(value, spec.lower + 1e-6 * span), spec.upper - 1e-6 * span)
    return value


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
