"""Open-ended discovery of a missing strut force by sparse regression (SINDy-style).

When no library effect (effects.py) explains what a rig fit leaves, the residual force
r(t) = measured - predicted [N] is regressed on a library of functions of the strut
state, keeping only a few of them: sparse identification in the spirit of SINDy
(Brunton, Proctor & Kutz, "Discovering governing equations from data by sparse
identification of nonlinear dynamical systems", PNAS 113(15) (2016) 3932). The result
is a :class:`DiscoveredTerm`, a differentiable force F_disc(x, v) that a rig adds to its
prediction (and refits inside the differentiable model) and that a simulator's strut
``force(s, v)`` can evaluate. It is reported as ``discovered:<expression>``, never under
the name of a library effect; ``LIBRARY_ALIASES`` says which library shape a feature
resembles, so a report can say so honestly.

Conventions of identify/: stroke x compression positive [m], v = dx/dt [m/s], force
push-apart positive [N] (a damper resisting compression, v > 0, gives F > 0).

Feature library (acceleration-free and stateless, so that force(s, v) evaluates it).
Normalised state xn = (x - x0)/x_ref, vn = v/v_ref (``discover``: x0 = 0, the record's
coordinates, unless given; x_ref = max |x - x0|, v_ref = max |v| on the training
samples, so |phi| <= 1 there). Smooth sign s = tanh(vn/w) = tanh(v/v_w), v_w = w v_ref,
w = ``V_WIDTH_REL`` = 0.05 (|s| >= 0.96 for |v| >= 2 v_w = 0.1 v_ref); smooth absolute
value |v| ~ v s, within 0.28 v_w = 0.014 v_ref of |v| everywhere (max of u (1 - tanh u)).
Every feature is a monomial phi = xn^p vn^q s^m (``FEATURE_POWERS[name] = (p, q, m)``)::

    x   x2   x3        (p, 0, 0)  p = 1..3      stiffness shapes
    v   v2   v3        (0, q, 0)  q = 1..3      damping shapes (v2: even in v)
    absv               (0, 1, 1)  |v|           v_absv  (0, 2, 1)  v|v|
    sgnv               (0, 0, 1)  sign(v)       Coulomb-like
    xv  x2v            (p, 1, 0)                stroke-dependent linear damping
    x_absv  x_v_absv   (1, 1, 1), (1, 2, 1)     x|v|, x v|v|
    x_sgnv  x2_sgnv    (p, 0, 1)                stroke-dependent friction

phi is odd in v when q + m is odd. Lagged or filtered terms (and acceleration) are left
out: they need a state (or a) that a strut's force(s, v) does not have.

Library aliases (``LIBRARY_ALIASES``): features that the base models or a library
effect already produce, "base:<part>" for parts of the base model: x, x2, x3: the gas
spring (polytropic law, expanded about x0); v, v_absv: the valve / tube damping (linear
and quadratic); absv, v2: an asymmetric valve (c_comp != c_reb gives (c_c - c_r)/2 |v|,
c2_comp != c2_reb gives (c2_c - c2_r)/2 v^2); sgnv: seal_friction (its Coulomb part).
They resemble those parts; they are not library effects and are never named as one.
``NOVEL_FEATURES``: the others. A rig that already has the aliased part (e.g. any strut
rig: gas spring and damping) should discover over the features without it (``features=``):
refitted jointly with the base parameters, a duplicate would make the fit near-singular.

Term. F_disc(x, v) = scale sum_j c_j phi_j(xn, vn) [N]; the coefficients c_j are
dimensionless multipliers of ``scale`` (the RMS of the residual on the training
samples), O(1) when the term matters: ``scales()`` is 1.0 each. In SI,
K_j = c_j scale / (x_ref^p v_ref^q) [N / (m^p (m/s)^q)] multiplies (x - x0)^p v^q
tanh(v/v_w)^m (``expression``).

STLSQ (``stlsq``): the sequentially thresholded least squares of Brunton et al. (2016,
the "sparsifyDynamics" algorithm of the paper), with the columns normalised to unit
RMS and a small ridge as in PySINDy's STLSQ (de Silva et al., JOSS 5 (2020) 2104)::

    A = Phi D^-1 (D = diag RMS(Phi_j));  c = argmin |A c - r|^2 + ridge n |c|^2
    repeat (<= max_iter): S = {j in S: |c_j| >= threshold}; c = ridge fit on S, 0 off S
    until S stops changing; finally c_S = plain least squares on S (unbiased), D^-1 c.

So the threshold compares |c_j| RMS(Phi_j), the RMS contribution of term j, with
``threshold`` in the units of r; the zeros are exact.

Discovery (``discover``): on the training samples only, with a free intercept (a
constant force is the gas charge p0 A of the base model, not part of the term): columns
and r centred on their training means, r divided by ``scale``, STLSQ for each
threshold of a sweep (default ``THRESHOLDS``: 31 values log-spaced 1e-3..1, in units of
the residual's RMS); a model of more than ``max_terms`` terms is cut to its
``max_terms`` largest contributions and refitted (least squares). Each model is scored
by its validation NRMSE (``val_idx``: blocked segments, never fitted):
RMS(r - b - scale Phi c)/RMS(m - mean m) on the validation samples, m = ``measured``
when given (the normalisation of trackjax.identify.fit.nrmse) else the residual itself.
The pick is the sparsest model within ``SPARSE_TOL`` = 1 % of the best score (ties: the
lower score). It is returned only when it lowers the validation NRMSE of the
intercept-only model by more than ``MIN_GAIN`` = 2 % (relative); else ``term = None``.
The coefficients regressed on a residual are starting values only: the base fit has
already absorbed the part of the missing force that its own laws can mimic, so the
term is to be refitted jointly with the base parameters inside the rig (a synthetic
GasDamperRig record with F += 2e4 x|v|: 6.2e3 from the residual, 2.05e4 after the
joint refit).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from trackjax.identify.fit import nrmse

__all__ = ["FEATURE_POWERS", "FEATURE_NAMES", "LIBRARY_ALIASES", "NOVEL_FEATURES",
           "V_WIDTH_REL", "MIN_GAIN", "SPARSE_TOL", "THRESHOLDS", "DiscoveredTerm", "Discovery",
           "stlsq", "discover", "describe_shape"]

V_WIDTH_REL = 0.05  # width of the smooth sign tanh(v/v_w), v_w = V_WIDTH_REL v_ref [-]
MIN_GAIN = 0.02  # relative reduction of the validation NRMSE below which nothing is found
SPARSE_TOL = 0.01  # the sparsest model within 1 % of the best validation NRMSE is taken
THRESHOLDS = tuple(float(t) for t in np.geomspace(1e-3, 1.0, 31))  # [RMS of the residual]

# name: (p, q, m) of phi = xn^p vn^q tanh(vn/w)^m
FEATURE_POWERS: dict[str, tuple[int, int, int]] = {
    "x": (1, 0, 0), "x2": (2, 0, 0), "x3": (3, 0, 0),
    "v": (0, 1, 0), "v2": (0, 2, 0), "v3": (0, 3, 0),
    "absv": (0, 1, 1), "v_absv": (0, 2, 1), "sgnv": (0, 0, 1),
    "xv": (1, 1, 0), "x2v": (2, 1, 0),
    "x_absv": (1, 1, 1), "x_v_absv": (1, 2, 1),
    "x_sgnv": (1, 0, 1), "x2_sgnv": (2, 0, 1),
}
FEATURE_NAMES = tuple(FEATURE_POWERS)

LIBRARY_ALIASES: dict[str, str] = {
    "x": "base:gas_spring", "x2": "base:gas_spring", "x3": "base:gas_spring",
    "v": "base:valve", "v_absv": "base:valve",
    "absv": "base:valve_asymmetry", "v2": "base:valve_asymmetry",
    "sgnv": "seal_friction",
}
NOVEL_FEATURES = tuple(f for f in FEATURE_NAMES if f not in LIBRARY_ALIASES)


def _real(value) -> float | None:
    """float(value) for a finite real scalar (not bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    out = float(value)
    return out if math.isfinite(out) else None


def _check_features(features) -> tuple[str, ...]:
    if isinstance(features, str):
        features = (features,)
    names = tuple(features)
    bad = [f for f in names if f not in FEATURE_POWERS]
    if not names or bad or len(set(names)) != len(names):
        why = f"unknown {bad}" if bad else ("none" if not names else "repeated names")
        raise ValueError(f"features = {names!r} ({why}); allowed: distinct names among "
                         f"{', '.join(FEATURE_NAMES)}")
    return names


@dataclasses.dataclass(frozen=True)
class DiscoveredTerm:
    """A discovered force F(x, v) = scale sum_j c_j phi_j((x - x0)/x_ref, v/v_ref) [N]
    (module doc): features (names of ``FEATURE_POWERS``), x_ref [m], v_ref [m/s], scale
    [N] (> 0), x0 [m] (stroke origin of the features), v_width_rel [-] (smooth-sign width
    v_w = v_width_rel v_ref). Coefficients are dimensionless multipliers of ``scale``."""

    features: tuple[str, ...]
    x_ref: float
    v_ref: float
    scale: float
    x0: float = 0.0
    v_width_rel: float = V_WIDTH_REL

    def __post_init__(self):
        object.__setattr__(self, "features", _check_features(self.features))
        for name, unit in (("x_ref", "m"), ("v_ref", "m/s"), ("scale", "N"),
                           ("v_width_rel", "")):
            value = _real(getattr(self, name))
            if value is None or value <= 0:
                raise ValueError(f"DiscoveredTerm.{name} = {getattr(self, name)!r} {unit}; "
                                 "allowed range: > 0 (finite)")
            object.__setattr__(self, name, value)
        x0 = _real(self.x0)
        if x0 is None:
            raise ValueError(f"DiscoveredTerm.x0 = {self.x0!r} m; allowed: a finite number")
        object.__setattr__(self, "x0", x0)

    @property
    def name(self) -> str:
        """Stable label of the term, e.g. ``discovered:x_absv+sgnv`` (never a library name)."""
        return "discovered:" + "+".join(self.features)

    @property
    def v_width(self) -> float:
        """Width v_w of the smooth sign tanh(v/v_w) [m/s]."""
        return self.v_width_rel * self.v_ref

    def param_names(self) -> tuple[str, ...]:
        """Names of the coefficients as rig parameters: ``disc_<feature>``."""
        return tuple(f"disc_{f}" for f in self.features)

    def scales(self) -> tuple[float, ...]:
        """Typical magnitude of each coefficient (dimensionless, units of ``scale``): 1.0."""
        return (1.0,) * len(self.features)

    def phi(self, x, v, xp=jnp) -> list:
        """The feature values phi_j (list, one array per feature) at x [m], v [m/s];
        ``xp``: jax.numpy (default, differentiable) or numpy."""
        xn, vn = (x - self.x0) / self.x_ref, v / self.v_ref
        s = xp.tanh(vn / self.v_width_rel)
        out = []
        for f in self.features:
            p, q, m = FEATURE_POWERS[f]
            out.append(xn**p * vn**q * s**m)
        return out

    def evaluate(self, coefs, x, v):
        """F_disc(x, v) = scale sum_j coefs[j] phi_j [N]: pure jnp, jit/grad/vmap-safe;
        coefs: a sequence (or 1-D array) of len(features) dimensionless scalars; x [m] and
        v [m/s] scalars or arrays of one shape."""
        if len(coefs) != len(self.features):
            raise ValueError(f"coefs has {len(coefs)} entries; allowed: {len(self.features)} "
                             f"(one per feature {self.features})")
        total = 0.0
        for c, ph in zip(coefs, self.phi(x, v), strict=True):
            total = total + c * ph
        return self.scale * total

    def si_coefficients(self, coefs) -> list[float]:
        """K_j = c_j scale/(x_ref^p v_ref^q) [N/(m^p (m/s)^q)] of the SI expression."""
        if len(coefs) != len(self.features):
            raise ValueError(f"coefs has {len(coefs)} entries; allowed: {len(self.features)}")
        out = []
        for c, f in zip(coefs, self.features, strict=True):
            p, q, _ = FEATURE_POWERS[f]
            out.append(float(c) * self.scale / (self.x_ref**p * self.v_ref**q))
        return out

    def expression(self, coefs, digits: int = 4) -> str:
        """The term in SI, x [m], v [m/s] -> N, e.g. ``+41.2*x*v*tanh(v/0.005)
        - 3.1*tanh(v/0.005)`` (v*tanh(v/v_w) is the smooth |v|); a Python/numpy expression
        of x, v and tanh (exact to ``digits`` significant digits; terms with a zero
        coefficient are left out, "0" if all are)."""
        if not (isinstance(digits, int) and 1 <= digits <= 17):
            raise ValueError(f"digits = {digits!r}; allowed: an integer in [1, 17]")
        g = lambda a: f"{a:.{digits}g}"
        if self.x0 == 0.0:
            xs = "x"
        else:
            xs = f"(x - {g(self.x0)})" if self.x0 > 0 else f"(x + {g(-self.x0)})"
        sg = f"tanh(v/{g(self.v_width)})"
        parts = []
        for k, f in zip(self.si_coefficients(coefs), self.features, strict=True):
            if k == 0.0:
                continue
            p, q, m = FEATURE_POWERS[f]
            mono = ([xs if p == 1 else f"{xs}**{p}"] if p else []) + (
                ["v" if q == 1 else f"v**{q}"] if q else []) + ([sg] if m else [])
            sign = "-" if k < 0 else "+"
            parts.append(f"{sign} {g(abs(k))}*{'*'.join(mono)}")
        if not parts:
            return "0"
        text = " ".join(parts)
        return text[2:] if text.startswith("+ ") else "-" + text[2:]

    def to_dict(self) -> dict:
        """Plain types (TOML/JSON-ready); ``from_dict`` inverts it."""
        return {"features": list(self.features), "x_ref": self.x_ref, "v_ref": self.v_ref,
                "scale": self.scale, "x0": self.x0, "v_width_rel": self.v_width_rel}

    @classmethod
    def from_dict(cls, d: dict) -> DiscoveredTerm:
        """Inverse of ``to_dict``; ValueError on missing or unknown keys, unknown feature
        names or out-of-range values (x0, v_width_rel optional: 0, V_WIDTH_REL)."""
        if not isinstance(d, dict):
            raise ValueError(f"DiscoveredTerm.from_dict: expected a dict, got {type(d).__name__}")
        need, opt = {"features", "x_ref", "v_ref", "scale"}, {"x0", "v_width_rel"}
        if need - set(d) or set(d) - need - opt:
            raise ValueError(f"DiscoveredTerm.from_dict keys {sorted(d)}; allowed: "
                             f"{sorted(need)} and optionally {sorted(opt)}")
        feats = d["features"]
        if isinstance(feats, str) or not isinstance(feats, (list, tuple)):
            raise ValueError(f"features = {feats!r}; allowed: a list of names among "
                             f"{', '.join(FEATURE_NAMES)}")
        return cls(tuple(feats), d["x_ref"], d["v_ref"], d["scale"], d.get("x0", 0.0),
                   d.get("v_width_rel", V_WIDTH_REL))


# ----------------------------------------------------------------------------- STLSQ
def _lstsq(A, r, support, ridge):
    """Ridge (ridge > 0) or plain least squares on the columns in ``support``; 0 elsewhere."""
    c = np.zeros(A.shape[1])
    cols = np.flatnonzero(support)
    if cols.size == 0:
        return c
    As = A[:, cols]
    if ridge > 0:
        lam = math.sqrt(ridge * A.shape[0])
        As = np.vstack([As, lam * np.eye(cols.size)])
        r = np.concatenate([r, np.zeros(cols.size)])
    c[cols] = np.linalg.lstsq(As, r, rcond=None)[0]
    return c


def stlsq(Phi, r, threshold, ridge=1e-6, max_iter=20) -> np.ndarray:
    """Sequentially thresholded least squares (module doc; Brunton et al., PNAS 113 (2016)
    3932): coefficients c (k,) of r ~ Phi c with exact zeros. Phi (n, k), r (n,) finite
    numpy arrays; threshold >= 0 on |c_j| RMS(Phi_j) (units of r); ridge >= 0 relative to
    the unit-RMS columns; max_iter >= 1. A column that is identically zero gets c = 0."""
    Phi, r = np.asarray(Phi, float), np.asarray(r, float)
    if Phi.ndim != 2 or r.shape != (Phi.shape[0],) or Phi.shape[0] < 1 or Phi.shape[1] < 1:
        raise ValueError(f"Phi {Phi.shape}, r {r.shape}; allowed: Phi (n, k), r (n,), n, k >= 1")
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(r))):
        raise ValueError("Phi and r must be finite; allowed: finite real numbers")
    for name, val in (("threshold", threshold), ("ridge", ridge)):
        value = _real(val)
        if value is None or value < 0:
            raise ValueError(f"{name} = {val!r}; allowed range: >= 0 (finite)")
    threshold, ridge = float(threshold), float(ridge)
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
        raise ValueError(f"max_iter = {max_iter!r}; allowed: an integer >= 1")
    norms = np.sqrt(np.mean(Phi**2, axis=0))
    live = norms > 0
    A = np.where(live, Phi / np.where(live, norms, 1.0), 0.0)
    support = live.copy()
    c = _lstsq(A, r, support, ridge)
    for _ in range(int(max_iter)):
        new = support & (np.abs(c) >= threshold)
        if np.array_equal(new, support):
            break
        support = new
        c = _lstsq(A, r, support, ridge)
    c = _lstsq(A, r, support, 0.0)
    c[~support] = 0.0
    return np.where(live, c / np.where(live, norms, 1.0), 0.0)


# ----------------------------------------------------------------------------- discovery
@dataclasses.dataclass
class Discovery:
    """Outcome of ``discover`` (module doc). term: the DiscoveredTerm or None (nothing
    lowers the validation NRMSE by more than ``min_gain``); coefs (k,) dimensionless
    (empty when term is None); nrmse_val_before: the residual's validation NRMSE (as
    fit.nrmse(residual, measured, val_idx)); nrmse_val_intercept: with the training
    mean removed; nrmse_val_after: with intercept and term (= before when term is None);
    gain: relative reduction against the intercept-only model; threshold: the STLSQ
    threshold of the pick (None if none); intercept [N] of the pick (0 if none); path:
    (threshold, n_terms, val NRMSE) of every threshold; shape: describe_shape of the
    term on the training samples (None if none)."""

    term: DiscoveredTerm | None
    coefs: np.ndarray
    nrmse_val_before: float
    nrmse_val_after: float
    nrmse_val_intercept: float
    gain: float
    threshold: float | None
    intercept: float
    path: list
    shape: dict | None = None

    @property
    def name(self) -> str | None:
        """``discovered:<features>`` (the label for effects_added) or None."""
        return None if self.term is None else self.term.name

    @property
    def expression(self) -> str | None:
        """The term in SI (DiscoveredTerm.expression) or None."""
        return None if self.term is None else self.term.expression(self.coefs)

    def to_dict(self) -> dict:
        """Plain JSON types (no NaN)."""
        return {"name": self.name, "expression": self.expression,
                "term": None if self.term is None else self.term.to_dict(),
                "coefs": [float(c) for c in self.coefs],
                "param_names": [] if self.term is None else list(self.term.param_names()),
                "nrmse_val_before": self.nrmse_val_before,
                "nrmse_val_intercept": self.nrmse_val_intercept,
                "nrmse_val_after": self.nrmse_val_after, "gain": self.gain,
                "threshold": self.threshold, "intercept_N": self.intercept,
                "path": [[float(t), int(k), float(e)] for t, k, e in self.path],
                "shape": self.shape}


def _indices(idx, n: int, what: str) -> np.ndarray:
    """1-D int array, bool mask (n,) or list of int arrays -> int array in [0, n)."""
    if isinstance(idx, (list, tuple)) and any(np.ndim(a) >= 1 for a in idx):
        ii = np.concatenate([np.asarray(a).ravel() for a in idx])
    else:
        ii = np.asarray(idx)
    if ii.dtype == bool:
        if ii.shape != (n,):
            raise ValueError(f"{what}: boolean mask of shape {ii.shape}; allowed: ({n},)")
        ii = np.flatnonzero(ii)
    if ii.ndim != 1 or ii.size == 0 or not np.issubdtype(ii.dtype, np.integer):
        raise ValueError(f"{what}: {ii.dtype} {ii.shape}; allowed: non-empty 1-D integer "
                         "indices, a boolean mask or a list of index arrays")
    if ii.min() < 0 or ii.max() >= n or np.unique(ii).size != ii.size:
        raise ValueError(f"{what}: indices {ii.min()}..{ii.max()} (or repeated); allowed: "
                         f"distinct indices in [0, {n - 1}]")
    return ii.astype(np.int64)


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def discover(residual, x, v, train_idx, val_idx, features=None, thresholds=None,
             max_terms=4, measured=None, x0=0.0, min_gain=MIN_GAIN, tol=SPARSE_TOL,
             ridge=1e-6) -> Discovery:
    """Sparse regression of the residual force on the feature library (module doc).

    residual [N], x [m], v [m/s], measured [N] (optional, the NRMSE normalisation): 1-D
    arrays of one length n, finite on the train and validation samples (others unread);
    train_idx, val_idx: disjoint, as in fit.fit_least_squares (validation: blocked
    segments); features: names (default all ``FEATURE_NAMES``); thresholds: STLSQ
    thresholds in units of the residual's RMS (default ``THRESHOLDS``); max_terms >= 1;
    x0 [m]: stroke origin of the features; min_gain in [0, 1); tol >= 0."""
    r = np.asarray(residual, float)
    n = r.shape[0] if r.ndim == 1 else -1
    arrays = {"residual": r, "x": np.asarray(x, float), "v": np.asarray(v, float)}
    if measured is not None:
        arrays["measured"] = np.asarray(measured, float)
    for name, a in arrays.items():
        if a.ndim != 1 or a.shape[0] != n:
            raise ValueError(f"{name} has shape {a.shape}; allowed: 1-D of the residual's "
                             f"length {r.shape}")
    tr, va = _indices(train_idx, n, "train_idx"), _indices(val_idx, n, "val_idx")
    if np.intersect1d(tr, va).size:
        raise ValueError("train_idx and val_idx overlap; allowed: disjoint index sets")
    both = np.concatenate([tr, va])
    for name, a in arrays.items():
        if not np.all(np.isfinite(a[both])):
            raise ValueError(f"{name} is not finite on the train/validation samples; "
                             "allowed: finite real numbers")
    names = FEATURE_NAMES if features is None else _check_features(features)
    ths = np.asarray(THRESHOLDS if thresholds is None else thresholds, float)
    if ths.ndim != 1 or ths.size == 0 or not np.all(np.isfinite(ths)) or np.any(ths < 0):
        raise ValueError(f"thresholds = {thresholds!r}; allowed: a non-empty 1-D sequence of "
                         "finite values >= 0")
    if not (isinstance(max_terms, (int, np.integer)) and 1 <= max_terms <= len(names)):
        raise ValueError(f"max_terms = {max_terms!r}; allowed: an integer in "
                         f"[1, {len(names)}] (the number of features)")
    gain_min, tol_f, x0_f = _real(min_gain), _real(tol), _real(x0)
    if gain_min is None or not 0.0 <= gain_min < 1.0:
        raise ValueError(f"min_gain = {min_gain!r}; allowed range: [0, 1)")
    if tol_f is None or tol_f < 0:
        raise ValueError(f"tol = {tol!r}; allowed range: >= 0 (finite)")
    if x0_f is None:
        raise ValueError(f"x0 = {x0!r} m; allowed: a finite number")
    if tr.size < len(names) + 2:
        raise ValueError(f"train_idx has {tr.size} samples; allowed: >= {len(names) + 2} "
                         "(features + 2)")
    xa, vv = arrays["x"], arrays["v"]
    m = arrays.get("measured", r)
    if np.std(m[va]) == 0.0:
        raise ValueError("measured (or the residual) is constant on val_idx; the NRMSE "
                         "normalisation RMS(m - mean m) must be > 0")
    x_ref, v_ref = float(np.max(np.abs(xa[tr] - x0_f))), float(np.max(np.abs(vv[tr])))
    if x_ref == 0.0 or v_ref == 0.0:
        raise ValueError(f"max |x - x0| = {x_ref} m, max |v| = {v_ref} m/s on train_idx; "
                         "allowed: both > 0 (the stroke must move)")
    den = float(np.std(m[va]))
    before = nrmse(r[va], m[va])
    b0 = float(np.mean(r[tr]))
    scale = float(np.std(r[tr]))
    const = _rms(r[va] - b0) / den
    none = Discovery(None, np.zeros(0), before, before, const, 0.0, None, 0.0, [])
    if scale == 0.0:
        return none
    full = DiscoveredTerm(names, x_ref, v_ref, scale, x0_f)
    P = np.stack(full.phi(xa[both], vv[both], np), axis=1)
    Ptr, Pva = P[:tr.size], P[tr.size:]
    mu = Ptr.mean(axis=0)
    A, y = Ptr - mu, (r[tr] - b0) / scale
    path, models = [], []
    for th in ths:
        c = stlsq(A, y, float(th), ridge)
        nz = np.flatnonzero(c)
        if nz.size > max_terms:  # keep the largest contributions, refit
            keep = nz[np.argsort(-np.abs(c[nz]) * A[:, nz].std(axis=0))[:max_terms]]
            c = np.zeros_like(c)
            c[keep] = np.linalg.lstsq(A[:, keep], y, rcond=None)[0]
            nz = np.flatnonzero(c)
        icpt = b0 - scale * float(mu @ c)
        err = _rms(r[va] - icpt - scale * (Pva @ c)) / den
        path.append((float(th), int(nz.size), float(err)))
        if nz.size:
            models.append((int(nz.size), err, float(th), c, icpt))
    none.path = path
    if not models:
        return none
    best = min(e for _, e, *_ in models)
    k, err, th, c, icpt = min((mm for mm in models if mm[1] <= best * (1.0 + tol_f)),
                              key=lambda mm: (mm[0], mm[1]))
    gain = (const - err) / const if const > 0 else 0.0
    if not gain > gain_min:
        none.gain = float(gain)
        return none
    nz = np.flatnonzero(c)
    term = DiscoveredTerm(tuple(names[j] for j in nz), x_ref, v_ref, scale, x0_f)
    coefs = c[nz].copy()
    shape = describe_shape(term, coefs, xa[tr], vv[tr])
    return Discovery(term, coefs, before, float(err), const, float(gain), th, float(icpt),
                     path, shape)


# ----------------------------------------------------------------------------- shape
def describe_shape(term: DiscoveredTerm, coefs, x, v) -> dict:
    """The term's shape on samples x [m], v [m/s] (1-D, finite, n >= 2), for reports:

    rms_N, min_N, max_N of F = term.evaluate(coefs, x, v); mean_power_W = mean(F v)
    (> 0: it dissipates, as a damper); sensitivity_x_N = RMS(dF/dx) RMS(x - mean x),
    sensitivity_v_N = RMS(dF/dv) RMS(v) (exact derivatives, jax.jvp) and depends_on:
    "x" / "v" when one is more than 3 times the other, else "x and v"; odd_share_v =
    |F_odd|^2 / (|F_odd|^2 + |F_even|^2) with F_odd, F_even = (F(x, v) -/+ F(x, -v))/2
    and parity_v "odd" (> 0.9), "even" (< 0.1) or "mixed"; alias_shares: for each
    LIBRARY_ALIASES target, sum over its features of <F_j - mean, F - mean>/|F - mean|^2
    (the shares, with novel_share for the unaliased features, add up to 1);
    resembles: the target with a share >= 0.5, else None. F = 0: shares 0, "none"."""
    x, v = np.asarray(x, float), np.asarray(v, float)
    if x.ndim != 1 or x.shape != v.shape or x.size < 2:
        raise ValueError(f"x {x.shape}, v {v.shape}; allowed: 1-D of one length >= 2")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise ValueError("x and v must be finite; allowed: finite real numbers")
    c = [float(a) for a in coefs]
    if len(c) != len(term.features) or not all(math.isfinite(a) for a in c):
        raise ValueError(f"coefs = {coefs!r}; allowed: {len(term.features)} finite numbers")
    xj, vj = jnp.asarray(x), jnp.asarray(v)
    f = lambda xx, vv: term.evaluate(c, xx, vv)
    F = np.asarray(f(xj, vj))
    dfdx = np.asarray(jax.jvp(lambda xx: f(xx, vj), (xj,), (jnp.ones_like(xj),))[1])
    dfdv = np.asarray(jax.jvp(lambda vv: f(xj, vv), (vj,), (jnp.ones_like(vj),))[1])
    s_x, s_v = _rms(dfdx) * float(np.std(x)), _rms(dfdv) * _rms(v)
    Fm = np.asarray(f(xj, -vj))
    odd, even = _rms(0.5 * (F - Fm)) ** 2, _rms(0.5 * (F + Fm)) ** 2
    Fc = F - F.mean()
    norm2 = float(Fc @ Fc)
    parts = [term.scale * c[j] * ph for j, ph in enumerate(term.phi(x, v, np))]
    shares: dict[str, float] = {}
    novel = 0.0
    for feat, part in zip(term.features, parts, strict=True):
        share = float((part - part.mean()) @ Fc) / norm2 if norm2 > 0 else 0.0
        if feat in LIBRARY_ALIASES:
            shares[LIBRARY_ALIASES[feat]] = shares.get(LIBRARY_ALIASES[feat], 0.0) + share
        else:
            novel += share
    if s_x == 0.0 and s_v == 0.0:
        depends = "none"
    else:
        depends = "x" if s_x > 3 * s_v else ("v" if s_v > 3 * s_x else "x and v")
    odd_share = odd / (odd + even) if odd + even > 0 else 0.0
    parity = "none" if odd + even == 0 else (
        "odd" if odd_share > 0.9 else ("even" if odd_share < 0.1 else "mixed"))
    top = max(shares, key=lambda k: shares[k]) if shares else None
    return {"expression": term.expression(c), "n_samples": int(x.size),
            "rms_N": _rms(F), "min_N": float(F.min()), "max_N": float(F.max()),
            "mean_power_W": float(np.mean(F * v)),
            "sensitivity_x_N": s_x, "sensitivity_v_N": s_v, "depends_on": depends,
            "odd_share_v": float(odd_share), "parity_v": parity,
            "alias_shares": shares, "novel_share": float(novel),
            "resembles": top if top is not None and shares[top] >= 0.5 else None}
