"""Least-squares identification: scipy's trust-region least squares (exact jax Jacobian)
on unconstrained parameters.

Problem. Given ``predict(theta, data) -> (N,)`` (the model output over the whole record),
the measured record ``m`` (N,) and ParamSpecs, minimise over the free parameters

    F(u) = 1/2 sum_{i in train} w_i (predict(theta(u), data)_i - m_i)^2,

where ``theta(u)`` is the per-parameter map of params.py (log: exp(u); logit:
lo + (hi-lo)/(1+exp(-u)); none: u), so every trial point respects the bounds. Only the
training indices enter F: hold-out samples are never read by the fit (they may be NaN).

Algorithm. ``scipy.optimize.least_squares(method="trf")`` on u (no bounds: the
transforms keep theta inside them): without bounds "trf" is the trust-region
Gauss-Newton method of Moré (1978), "The Levenberg-Marquardt algorithm: implementation
and theory" (each step solves min ||J h + r|| subject to ||D h|| <= Delta exactly, by
SVD, the Levenberg-Marquardt step of the corresponding damping). The scaling D is the
column norms of J at the start, floored at SCALE_FLOOR = 1e-6 of the largest
(``x_scale`` = 1/D): scipy's own ``x_scale="jac"`` lets a nearly flat, degenerate
direction (a valve knee velocity -> 0, where the law no longer depends on it) take steps
of 1e27 in u, all of them rejected, which stalled every candidate fit of a long dyno
record, and a round trust region (``x_scale=1``) lost a quarter-car bump-stop fit whose
parameters differ in scale by orders of magnitude; both cases are tests
(tests/test_scipy_equivalence.py, tests/test_undeclared_effects.py); a floor of 1e-3
instead slowed the fluid-inertia refit past its evaluation budget. A trial point whose
residual or Jacobian is not finite is a rejected step (the residual is reported as
non-finite, so scipy shrinks the trust region, Delta *= 1/4, and goes on from the last
accepted point), as the damped LM it replaces did. Stops (scipy's tests, all with
``tol``): relative cost reduction <= tol with a good model fit (ftol), ||dx|| <= tol
(tol + ||x||) (xtol), ||J^T r||_inf <= tol (gtol), or ``max_iter`` trial evaluations
after the start (not converged). The Jacobian passed as ``jac`` is exact, from jax:
``jacfwd`` when k <= n_train (k tangent passes, the usual case of few parameters and a
long record), else ``jacrev``; residual and Jacobian are jitted once per call and reused
by every start. Only they are written in jax (they must be differentiable); the
optimiser is scipy's. tests/test_scipy_equivalence.py compares it with a hand-written
Nielsen-damped LM (Nielsen 1999, IMM-REP-1999-05) on the same problems.

Multi-start. Start 0 is the spec values; starts 1.. are drawn from
``numpy.random.default_rng(seed)``: log-uniform in [lower, upper] for "log" (default
value/10 .. value*10), uniform in the inner 90 % of (lower, upper) for "logit" (the logit
is finite there), uniform in [lower, upper] (default value -/+ scale) for "none". A start
whose initial cost is not finite is recorded (cost None) and skipped. The best train
cost wins.

Uncertainty. cov_u = s^2 (J^T J)^-1 with s^2 = RSS/(n - k) at the optimum, computed on
the column-scaled matrix (a correlation-type matrix) with a pseudo-inverse; the delta
method gives cov_theta = G cov_u G with G = diag(dtheta/du) (log: theta; logit:
(theta-lo)(hi-theta)/(hi-lo); none: 1). If the scaled J^T J has eigenvalues below
``RCOND`` x the largest, the fit is flagged ``identifiable=False`` and the parameters
carrying more than 10 % of the weight of those near-null eigenvectors are named; their
stderr is reported as infinite (None in ``to_dict``) because the pseudo-inverse value is
only the minimum-norm one. With autocorrelated residuals these stderr are optimistic by
about sqrt(n / n_eff).

Priors (MAP). A ParamSpec with ``prior_mean``/``prior_sd`` adds a Gaussian prior: on
log(theta) (sd = relative width) for positive parameters, on theta for the others. With
noise variance sigma^2 and the correlated train residual counted as n_eff independent
samples, -log posterior = (n_eff/n) RSS/(2 sigma^2) + 1/2 sum_j ((g(theta_j) - g(mu_j))/sd_j)^2;
multiplied by sigma^2 n/n_eff it is the least-squares cost RSS/2 + 1/2 sum_j (sqrt(c) (g -
g(mu))/sd)^2 with c = sigma^2 n/n_eff = RSS/n_eff, so the prior enters as k_prior extra
residual rows sqrt(c) (g - g(mu))/sd. c is estimated (``prior_scale=None``): first from
the start point (RSS/n), then once more from the best start's optimum (RSS/n_eff) with a
refit from there. ``rss_train``, NRMSE and BIC use the data rows only.

Covariance for reports (``cov``, ``stderr_eff``, ``interval``): the Gauss-Newton posterior
covariance with the correlated residual counted as n_eff samples, cov_eff = (n/n_eff) cov
(cov from the full stacked Jacobian, prior rows included). ``interval``: the 95 % Wald
interval u +/- 1.96 sd_u in the unconstrained variable, mapped back (inside the bounds;
multiplicative for "log"). ``identifiable`` tests the Jacobian of the data and the
informative priors only (a weak, range-like prior, ``ParamSpec.prior_weak``, makes any
direction well posed; that is not identification), and a parameter with
stderr_eff/|theta| > 1 is also named unidentifiable (``singular``: the null-direction
names only).

BIC (Schwarz 1978) on the TRAIN set: classic ``n log(RSS/n) + k log n``. Samples of an
oversampled record are not independent, so by default (``effective_n=True``) the BIC uses
n_eff = n (1 - rho1)/(1 + rho1) (rho1: lag-1 autocorrelation of the train residual over
consecutive indices, clipped at 0; the AR(1) effective sample size) in BOTH terms:
``n_eff log(RSS/n) + k log n_eff``. Using n_eff only in the penalty would make it weaker,
not more honest; scaling the fit term too stops a small RSS gain on 10^5 correlated
samples from counting as overwhelming evidence. ``bic_classic`` is always reported.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from trackjax._io import json_ready
from trackjax.identify.params import ParamSpec

__all__ = ["FitResult", "at_bound", "fit_least_squares", "from_unconstrained", "nrmse",
           "to_unconstrained"]

RCOND = 1e-9  # eigenvalue ratio of the scaled J^T J below which a direction is unidentifiable
NULL_WEIGHT = 0.1  # weight in the near-null eigenvectors that names a parameter


# ----------------------------------------------------------------------------- transforms
def _bounds(s: ParamSpec) -> tuple[float, float]:
    """Range used by logit (exact) and by the multi-start draws (others)."""
    if s.transform == "log":
        lo = s.lower if s.lower is not None and s.lower > 0 else s.value / 10.0
        hi = s.upper if s.upper is not None else s.value * 10.0
    else:
        lo = s.lower if s.lower is not None else s.value - s.scale
        hi = s.upper if s.upper is not None else s.value + s.scale
    return float(lo), float(hi)


def _u_of(v, s: ParamSpec):
    if s.transform == "log":
        return jnp.log(v)
    if s.transform == "logit":
        lo, hi = _bounds(s)
        return jnp.log((v - lo) / (hi - v))
    return jnp.asarray(v)


def _theta_of(u, s: ParamSpec):
    if s.transform == "log":
        return jnp.exp(u)
    if s.transform == "logit":
        lo, hi = _bounds(s)
        return lo + (hi - lo) * jax.nn.sigmoid(u)
    return jnp.asarray(u)


def _dtheta_du(theta: float, s: ParamSpec) -> float:
    if s.transform == "log":
        return theta
    if s.transform == "logit":
        lo, hi = _bounds(s)
        return (theta - lo) * (hi - theta) / (hi - lo)
    return 1.0


def to_unconstrained(theta: dict, spec: dict[str, ParamSpec]) -> dict:
    """Map physical values to unconstrained variables, per name of ``theta`` (pure jnp)."""
    return {name: _u_of(v, spec[name]) for name, v in theta.items()}


def from_unconstrained(u: dict, spec: dict[str, ParamSpec]) -> dict:
    """Inverse of ``to_unconstrained``; any finite u maps inside the bounds (pure jnp)."""
    return {name: _theta_of(v, spec[name]) for name, v in u.items()}


# ----------------------------------------------------------------------------- indices, NRMSE
def _index(idx, n: int, what: str) -> np.ndarray:
    """A 1-D int array (or bool mask, or list of contiguous int arrays) -> sorted-free int array."""
    if isinstance(idx, (list, tuple)) and any(np.ndim(a) >= 1 for a in idx):
        ii = np.concatenate([np.asarray(a).ravel() for a in idx]) if idx else np.zeros(0, int)
    else:
        ii = np.asarray(idx)
    if ii.dtype == bool:
        if ii.shape != (n,):
            raise ValueError(f"{what}: boolean mask of shape {ii.shape}, expected ({n},)")
        ii = np.flatnonzero(ii)
    if ii.ndim != 1 or (ii.size and not np.issubdtype(ii.dtype, np.integer)):
        raise ValueError(f"{what}: expected 1-D integer indices, got {ii.dtype} {ii.shape}")
    ii = ii.astype(np.int64)
    if ii.size and (ii.min() < 0 or ii.max() >= n):
        raise ValueError(f"{what}: indices must lie in [0, {n - 1}], got {ii.min()}..{ii.max()}")
    if np.unique(ii).size != ii.size:
        raise ValueError(f"{what}: repeated indices")
    return ii


def nrmse(residual, measured, idx=None):
    """RMS(residual) / RMS(measured - mean(measured)), optionally on the index subset ``idx``.

    ``idx`` as in ``fit_least_squares`` (1-D ints, bool mask, or list of contiguous index
    arrays); residual and measured are full-length arrays indexed by it. numpy in, float
    out; a jax array in (also under jit), a jax scalar out.
    """
    xp = jnp if isinstance(residual, jax.Array) or isinstance(measured, jax.Array) else np
    r, m = xp.asarray(residual), xp.asarray(measured)
    if idx is not None:
        ii = _index(idx, r.shape[0], "idx")
        r, m = r[ii], m[ii]
    value = xp.sqrt(xp.mean(r**2)) / xp.sqrt(xp.mean((m - xp.mean(m)) ** 2))
    return float(value) if xp is np else value


def _lag1(r: np.ndarray, ii: np.ndarray) -> float:
    """Lag-1 autocorrelation of r over pairs of consecutive record indices."""
    pair = np.flatnonzero(np.diff(ii) == 1)
    rc = r - r.mean()
    den = float(rc @ rc)
    if pair.size == 0 or den <= 0.0:
        return 0.0
    return float(rc[pair] @ rc[pair + 1]) * (r.size / pair.size) / den


# ----------------------------------------------------------------------------- result
@dataclasses.dataclass
class FitResult:
    """Outcome of ``fit_least_squares`` (SI units of the spec; train-set statistics).

    theta: all parameters, fitted and fixed [spec units]; stderr/stderr_rel: 1-sigma of the
    fitted ones by the delta method (inf where unidentifiable); correlation: (k, k) in the
    order ``param_names``; cost = RSS/2 (weighted); rss_train, n_train, k; rho1, n_eff:
    lag-1 autocorrelation of the train residual and the AR(1) effective sample size;
    bic (with n_eff when ``effective_n``), bic_classic; nrmse_train/holdout (unweighted;
    holdout None without hold-out or if it is not finite); n_iter, converged, message of
    the best start; starts: final cost per start (None = start failed); cond: condition
    number of the column-scaled J^T J; identifiable, unidentifiable (names).
    """

    theta: dict[str, float]
    stderr: dict[str, float]
    stderr_rel: dict[str, float]
    param_names: list[str]
    correlation: np.ndarray
    fixed: dict[str, float]
    cost: float
    rss_train: float
    n_train: int
    k: int
    rho1: float
    n_eff: float
    effective_n: bool
    bic: float
    bic_classic: float
    nrmse_train: float
    nrmse_holdout: float | None
    n_iter: int
    converged: bool
    starts: list[float | None]
    message: str
    cond: float
    identifiable: bool
    unidentifiable: list[str]
    cov: np.ndarray | None = None
    stderr_eff: dict | None = None
    interval: dict | None = None
    at_bound: list | None = None
    prior_scale: float | None = None
    n_prior: int = 0
    singular: list | None = None

    def to_dict(self) -> dict:
        """JSON-serialisable dict (``json.dumps(..., allow_nan=False)`` works)."""
        return json_ready(dataclasses.asdict(self))


# ----------------------------------------------------------------------------- optimiser
@dataclasses.dataclass
class _Run:
    u: np.ndarray
    cost: float
    r: np.ndarray
    J: np.ndarray
    n_iter: int
    converged: bool
    message: str


SCALE_FLOOR = 1e-6
"""Column norms of the start Jacobian below SCALE_FLOOR x the largest are raised to it
before they scale the trust region (see the module doc, "Algorithm")."""


def _scale(J0: np.ndarray) -> np.ndarray:
    """x_scale of the trust region: 1 / column norm of J at the start, the norms floored
    at SCALE_FLOOR x the largest (a degenerate, nearly flat direction gets no huge steps)."""
    norms = np.linalg.norm(J0, axis=0)
    top = float(np.max(norms)) if norms.size else 0.0
    if top <= 0.0:
        return np.ones_like(norms)
    return 1.0 / np.maximum(norms, SCALE_FLOOR * top)


def _trust_region(res_fn, jac_fn, u0, max_iter, tol) -> _Run | str:
    """scipy least_squares ("trf", floored Jacobian scaling) from u0; a _Run, or why the
    start failed.

    A trial point whose residual or Jacobian is not finite is a rejected step (the trust
    region shrinks and the fit goes on from the last accepted point), as in a damped
    Gauss-Newton method that tests the Jacobian before accepting a step: ``fun`` computes
    the Jacobian with the residual and reports a non-finite Jacobian as a non-finite
    residual, and ``jac`` returns the Jacobian ``fun`` computed at that point."""
    u0 = np.asarray(u0, dtype=float)
    r0 = np.asarray(res_fn(u0), dtype=float)
    if not np.all(np.isfinite(r0)):
        return "residual not finite at the start point"
    J0 = np.asarray(jac_fn(u0), dtype=float)
    if not np.all(np.isfinite(J0)):
        return "Jacobian not finite at the start point"
    cache = {u0.tobytes(): J0}

    def fun(u):
        u = np.asarray(u, dtype=float)
        r = np.asarray(res_fn(u), dtype=float)
        if not np.all(np.isfinite(r)):
            return r
        key = u.tobytes()
        if key not in cache:
            J = np.asarray(jac_fn(u), dtype=float)
            if not np.all(np.isfinite(J)):
                return np.full_like(r, np.inf)
            if len(cache) > 8:
                cache.clear()
            cache[key] = J
        return r

    def jac(u):
        u = np.asarray(u, dtype=float)
        J = cache.get(u.tobytes())
        return np.asarray(jac_fn(u), dtype=float) if J is None else J

    with np.errstate(over="ignore", invalid="ignore"):
        sol = least_squares(fun, u0, jac=jac, method="trf", x_scale=_scale(J0), ftol=tol,
                            xtol=tol, gtol=tol, max_nfev=int(max_iter) + 1)
    r = np.asarray(sol.fun, dtype=float)
    return _Run(np.asarray(sol.x, dtype=float), 0.5 * float(r @ r), r,
                np.asarray(sol.jac, dtype=float), int(sol.nfev) - 1, bool(sol.status > 0),
                str(sol.message))


def _draw(spec_free: dict[str, ParamSpec], rng: np.random.Generator) -> dict[str, float]:
    out = {}
    for name, s in spec_free.items():
        lo, hi = _bounds(s)
        if s.transform == "log":
            out[name] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        elif s.transform == "logit":
            out[name] = lo + (hi - lo) * float(rng.uniform(0.05, 0.95))
        else:
            out[name] = float(rng.uniform(lo, hi))
    return out


def _seed(key_or_seed) -> np.random.Generator:
    if isinstance(key_or_seed, (int, np.integer)):
        return np.random.default_rng(int(key_or_seed))
    key = key_or_seed
    if jnp.issubdtype(getattr(key, "dtype", None), jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return np.random.default_rng(np.asarray(key).astype(np.uint32).ravel().tolist())


def _uncertainty(J, rss, n, k, theta_free, spec_free, n_data=None):
    """Delta-method stderr, correlation, condition number and unidentifiable names.
    n_data: rows of J that are data (the rest: prior rows); the identifiability test
    uses the data rows only, the covariance all rows."""
    names = list(spec_free)
    if not np.all(np.isfinite(J)):
        inf = {nm: math.inf for nm in names}
        return inf, dict(inf), np.full((k, k), np.nan), math.inf, False, names
    if n_data is not None:
        Jd = J[:n_data]
        Ad = Jd.T @ Jd
        dd = np.sqrt(np.diag(Ad))
        dd = np.where(dd > 0, dd, 1.0)
        wd, Vd = np.linalg.eigh(Ad / np.outer(dd, dd))
        null_d = wd <= RCOND * max(float(wd[-1]), np.finfo(float).tiny)
        bad_d = [nm for nm, wt in zip(names, (Vd[:, null_d] ** 2).sum(axis=1), strict=True)
                 if null_d.any() and wt > NULL_WEIGHT]
    else:
        bad_d = []
    A = J.T @ J
    d = np.sqrt(np.diag(A))
    d = np.where(d > 0, d, 1.0)
    As = A / np.outer(d, d)
    w, V = np.linalg.eigh(As)
    wmax = max(float(w[-1]), np.finfo(float).tiny)
    null = w <= RCOND * wmax
    cond = float(wmax / w[0]) if w[0] > 0 else math.inf
    weight = (V[:, null] ** 2).sum(axis=1)
    bad = [nm for nm, wt in zip(names, weight, strict=True) if null.any() and wt > NULL_WEIGHT]
    bad_stats = list(bad)
    bad = sorted(set(bad) | set(bad_d))
    s2 = rss / (n - k) if n > k else math.inf
    cov_u = s2 * np.linalg.pinv(As, rcond=RCOND, hermitian=True) / np.outer(d, d)
    G = np.array([_dtheta_du(theta_free[nm], spec_free[nm]) for nm in names])
    with np.errstate(over="ignore", invalid="ignore"):  # a log parameter run off to ~1e300
        sd = np.sqrt(np.clip(np.diag(cov_u), 0.0, None)) * np.abs(G)  # sqrt(diag(G cov_u G))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov_u / np.outer(np.sqrt(np.diag(cov_u)), np.sqrt(np.diag(cov_u)))
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    stderr = {nm: (math.inf if nm in bad_stats or n <= k or not math.isfinite(s) else float(s))
              for nm, s in zip(names, sd, strict=True)}
    rel = {
        nm: (stderr[nm] / abs(theta_free[nm]) if theta_free[nm] != 0 else math.inf)
        for nm in names
    }
    identifiable = not bad and n > k
    return stderr, rel, corr, cond, identifiable, bad if n > k else names


# ----------------------------------------------------------------------------- driver
def _prior_rows(spec_free: dict[str, ParamSpec]):
    """[(index, spec)] of the free parameters that carry a prior, informative ones first."""
    rows = [(i, s) for i, s in enumerate(spec_free.values()) if s.prior_sd is not None]
    return sorted(rows, key=lambda r: r[1].prior_weak)


def _prior_g(theta, s: ParamSpec):
    return jnp.log(theta) if s.positive else theta


def at_bound(theta: float, s: ParamSpec, rel: float = 1e-3) -> bool:
    """True when a bounded ("logit") parameter lies within rel x span of a bound, or a
    "log" parameter has collapsed below 1e-9 x its spec value (run to zero)."""
    if s.transform == "logit":
        lo, hi = _bounds(s)
        span = hi - lo
        return bool(theta - lo < rel * span or hi - theta < rel * span)
    if s.transform == "log":
        return bool(theta < 1e-9 * abs(s.value) if s.value else False)
    return False


def _wald(u: float, sd_u: float, s: ParamSpec):
    if not math.isfinite(sd_u):
        return None
    lo, hi = (float(_theta_of(u + z * sd_u, s)) for z in (-1.959964, 1.959964))
    return [lo, hi] if all(map(math.isfinite, (lo, hi))) else None


def fit_least_squares(
    predict: Callable,
    data,
    measured,
    spec: dict[str, ParamSpec],
    train_idx,
    *,
    holdout_idx=None,
    fixed: dict[str, float] | None = None,
    n_starts: int = 4,
    key_or_seed=0,
    max_iter: int = 60,
    tol: float = 1e-10,
    weights=None,
    effective_n: bool = True,
    verbose: bool = False,
    prior_scale: float | None = None,
) -> FitResult:
    """Fit ``spec``'s free parameters to ``measured[train_idx]`` by multi-start least squares.

    predict(theta: dict[str, jax.Array], data) -> (N,) model output over the whole record;
    measured: (N,) [output unit]; train_idx / holdout_idx: 1-D int array, bool mask or list
    of contiguous index arrays (disjoint); fixed: {name: value} held constant [spec units];
    weights: (N,) non-negative per-sample weights (residual scaled by sqrt(w)); key_or_seed:
    int seed or jax PRNG key for the starts; max_iter: trial evaluations per start (scipy's
    max_nfev - 1); tol: scipy's ftol = xtol = gtol; effective_n: BIC with the AR(1)
    effective n.
    Raises ValueError for bad input and RuntimeError when every start fails.
    """
    eps = float(np.finfo(float).eps)
    if not eps <= tol < 1.0:
        raise ValueError(f"tol = {tol!r}; allowed: [{eps:.3g}, 1) (scipy's ftol/xtol/gtol)")
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter = {max_iter!r}; allowed: an integer >= 1")
    measured = np.asarray(measured, dtype=float)
    if measured.ndim != 1:
        raise ValueError(f"measured has shape {measured.shape}; allowed: 1-D (N,)")
    N = measured.shape[0]
    fixed = dict(fixed or {})
    unknown = sorted(set(fixed) - set(spec))
    if unknown:
        raise ValueError(f"fixed names {unknown} are not in the spec; allowed: {sorted(spec)}")
    spec_free = {nm: s for nm, s in spec.items() if nm not in fixed}
    names, k = list(spec_free), len(spec_free)
    if k == 0:
        raise ValueError("fixed holds every spec entry; allowed: at least one free parameter")
    tr = _index(train_idx, N, "train_idx")
    ho = None if holdout_idx is None else _index(holdout_idx, N, "holdout_idx")
    if ho is not None and np.intersect1d(tr, ho).size:
        raise ValueError("train_idx and holdout_idx overlap")
    n = tr.size
    if n == 0:
        raise ValueError("train_idx is empty; allowed: at least one index in [0, N - 1]")
    bad = tr[~np.isfinite(measured[tr])]
    if bad.size:
        raise ValueError(f"measured is not finite at {bad.size} train indices, first {bad[0]}")
    sw = np.ones(n)
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        if w.shape != (N,) or not np.all(np.isfinite(w[tr])) or np.any(w[tr] < 0):
            raise ValueError(f"weights must be (N,) = ({N},), finite and >= 0 on train_idx")
        sw = np.sqrt(w[tr])
    m_tr, sw_j, tr_j = jnp.asarray(measured[tr]), jnp.asarray(sw), jnp.asarray(tr)
    fixed_j = {nm: jnp.asarray(v, dtype=float) for nm, v in fixed.items()}

    def theta_of(u_vec):
        th = {nm: _theta_of(u_vec[i], spec_free[nm]) for i, nm in enumerate(names)}
        return {nm: (th[nm] if nm in th else fixed_j[nm]) for nm in spec}

    priors = _prior_rows(spec_free)
    pr_idx = [i for i, _ in priors]
    pr_mu = jnp.array([float(_prior_g(s.prior_mean, s)) for _, s in priors])
    pr_sd = jnp.array([float(s.prior_sd) for _, s in priors])

    def residual(u_vec, c):
        th = theta_of(u_vec)
        y = jnp.asarray(predict(th, data))
        r = sw_j * (y[tr_j] - m_tr)
        if not priors:
            return r
        g = jnp.stack([_prior_g(th[names[i]], spec_free[names[i]]) for i in pr_idx])
        return jnp.concatenate([r, jnp.sqrt(c) * (g - pr_mu) / pr_sd])

    u_spec = jnp.array([float(_u_of(s.value, s)) for s in spec_free.values()])
    out = jax.eval_shape(lambda u: jnp.asarray(predict(theta_of(u), data)), u_spec)
    if out.shape != (N,):
        raise ValueError(f"predict returned shape {out.shape}; expected (N,) = ({N},)")
    res_j = jax.jit(residual)
    jac_j = jax.jit(jax.jacfwd(residual) if k <= n else jax.jacrev(residual))
    c_now = [1.0]
    res_fn = lambda u: res_j(u, c_now[0])
    jac_fn = lambda u: jac_j(u, c_now[0])
    if priors:
        if prior_scale is not None:
            if not (math.isfinite(prior_scale) and prior_scale > 0):
                raise ValueError(f"prior_scale = {prior_scale!r}; allowed: finite > 0")
            c_now[0] = float(prior_scale)
        else:
            r0 = np.asarray(res_fn(jnp.asarray(u_spec)))[:n]
            rss0 = float(r0 @ r0) if np.all(np.isfinite(r0)) else 0.0
            c_now[0] = max(rss0 / n, np.finfo(float).tiny)

    rng = _seed(key_or_seed)
    starts0 = [{nm: s.value for nm, s in spec_free.items()}]
    starts0 += [_draw(spec_free, rng) for _ in range(max(n_starts, 1) - 1)]
    best: _Run | None = None
    costs: list[float | None] = []
    notes: list[str] = []
    for i, th0 in enumerate(starts0):
        u0 = np.array([float(_u_of(th0[nm], spec_free[nm])) for nm in names])
        run = _trust_region(res_fn, jac_fn, u0, max_iter, tol)
        if isinstance(run, str):
            costs.append(None)
            notes.append(f"start {i} failed: {run}")
        else:
            costs.append(run.cost)
            if best is None or run.cost < best.cost:
                best = run
        if verbose:
            print(f"[fit] start {i}: " + (run if isinstance(run, str) else
                  f"cost={run.cost:.6g} iter={run.n_iter} {run.message}"))
    if best is None:
        raise RuntimeError(f"all {len(starts0)} starts failed: " + "; ".join(notes))
    if priors and prior_scale is None:
        rd = best.r[:n]
        rho_b = max(_lag1(rd, tr), 0.0)
        ne_b = float(np.clip(n * (1.0 - rho_b) / (1.0 + rho_b), min(2.0, n), n))
        c_now[0] = max(float(rd @ rd) / ne_b, np.finfo(float).tiny)
        run = _trust_region(res_fn, jac_fn, best.u, max_iter, tol)
        if not isinstance(run, str):
            best = run

    th_free = {nm: float(_theta_of(best.u[i], spec_free[nm])) for i, nm in enumerate(names)}
    theta = {nm: (th_free[nm] if nm in th_free else float(fixed[nm])) for nm in spec}
    r_data = best.r[:n]
    rss = float(r_data @ r_data)
    n_info = n + sum(1 for _, sp in priors if not sp.prior_weak)
    stderr, rel, corr, cond, ident, bad_names = _uncertainty(
        best.J, rss, n, k, th_free, spec_free, n_data=n_info if priors else None
    )
    rho1 = max(_lag1(r_data, tr), 0.0)
    n_eff = float(np.clip(n * (1.0 - rho1) / (1.0 + rho1), min(2.0, n), n))
    infl = math.sqrt(n / n_eff)
    sd_arr = np.array([stderr[nm] for nm in names])
    cov = corr * np.outer(sd_arr, sd_arr) * (n / n_eff) if np.all(np.isfinite(sd_arr)) else None
    singular = list(bad_names)
    stderr_eff, interval, bounds = {}, {}, []
    for i, nm in enumerate(names):
        sd_e = stderr[nm] * infl
        g = abs(_dtheta_du(th_free[nm], spec_free[nm]))
        sd_u = sd_e / g if g > 0 else math.inf
        if math.isfinite(sd_e) and th_free[nm] != 0 and sd_e / abs(th_free[nm]) > 1.0 \
                and spec_free[nm].transform != "none":
            bad_names = sorted(set(bad_names) | {nm})
        stderr_eff[nm] = sd_e if nm not in bad_names else math.inf
        interval[nm] = _wald(float(best.u[i]), sd_u, spec_free[nm])
        if at_bound(th_free[nm], spec_free[nm]):
            bounds.append(nm)
    ident = ident and not bad_names
    log_s = math.log(max(rss, np.finfo(float).tiny) / n)
    bic_classic = n * log_s + k * math.log(n)
    bic = n_eff * log_s + k * math.log(n_eff) if effective_n else bic_classic

    y = np.asarray(predict({nm: jnp.asarray(v) for nm, v in theta.items()}, data), dtype=float)
    e = y - measured
    nr_ho = None
    if ho is not None and ho.size:
        v = nrmse(e, measured, ho)
        nr_ho = v if math.isfinite(v) else None
    message = best.message + ("" if not notes else " | " + "; ".join(notes))
    return FitResult(
        theta=theta, stderr=stderr, stderr_rel=rel, param_names=names, correlation=corr,
        fixed={nm: float(v) for nm, v in fixed.items()}, cost=best.cost, rss_train=rss,
        n_train=int(n), k=k, rho1=rho1, n_eff=n_eff, effective_n=effective_n, bic=bic,
        bic_classic=bic_classic, nrmse_train=nrmse(e, measured, tr), nrmse_holdout=nr_ho,
        n_iter=best.n_iter, converged=best.converged, starts=costs, message=message,
        cond=cond, identifiable=ident, unidentifiable=bad_names, cov=cov,
        stderr_eff=stderr_eff, interval=interval, at_bound=bounds,
        prior_scale=c_now[0] if priors else None, n_prior=len(priors), singular=singular,
    )
