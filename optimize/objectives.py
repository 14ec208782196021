"""Objectives: weighted comfort and safety terms, one-third constraints, road seeds and speeds.

A Problem is a model, a Design (optimize/design.py), a list of operating conditions
(ISO 8608 road class, speed, weight w_k) and S road seeds per condition. The roads are drawn
once, when the Problem is built, and reused for every design (common random numbers), so
the difference between two designs and the gradient carry no road-sampling noise of their
own. Per condition k and seed s one simulation gives the metrics m_j(x; k, s) (tables
below); the objective is

    J(x) = sum_k w_k sum_j alpha_j  r_kj(x) / r_kj(x_base)
         + rho sum_k w_k sum_{j in C} max(0, r_kj(x) / L_j - 1)^2,

    r_kj = mbar_kj + k_r s_kj   (robust form; k_r = ``robust_k``, default 0),
    mbar_kj = (1/S) sum_s m_j(x; k, s)   (Monte Carlo expectation over road seeds),
    s_kj = sample standard deviation of m_j(x; k, s) over the S seeds.

With k_r > 0 a constraint r_kj <= L_j is a chance constraint: under a normal spread over
road realisations it holds for a fraction Phi(k_r) of roads (k_r = 1.28: 90 %), and the
terms penalise the spread as well as the mean (mean + k std). With k_r = 0 everything
below reads with r = mbar.

Augmented Lagrangian (``Problem.with_multipliers``): with multipliers lam_kj >= 0 the
penalty term is the Powell-Hestenes-Rockafellar form with penalty 2 rho,

    P = sum_k w_k sum_{j in C} (max(0, lam_kj + 2 rho g_kj)^2 - lam_kj^2) / (4 rho),
    g_kj = r_kj / L_j - 1,

which is the exterior penalty above at lam = 0; the first-order multiplier update is
lam <- max(0, lam + 2 rho g) (optimize/run.py). ``aux["merit"]`` is always the exterior
penalty objective (lam = 0), the value every method is compared on.

with sum_k w_k = 1. Comfort and safety terms are normalised by their value at the baseline
design, so J(x_base) = sum_j alpha_j when no constraint is violated and the weights
alpha_j read as "relative importance per relative change". Constraints C are
``mbar_kj <= L_j`` on the seed mean at every condition; they enter as a smooth exterior
(quadratic) penalty: C1 everywhere, zero where the constraint holds, with weight rho
(``penalty``, default 100: a violation of 10 % costs rho/100 = 1, i.e. as much as the whole
baseline objective). The seed-001 "one third" criteria are the ratio metrics
``*_ratio = RMS / (limit / 3)``, so their constraint is L = 1.

Guard (no NaN ever written; a design that drives a gas volume to zero is rejected): every
evaluation also returns ``gas_frac_min``, the smallest gas volume over time, wheels,
seeds and conditions as a fraction of its volume at the reference state, and ``valid``:
all metrics finite, gas_frac_min >= GAS_FRAC_MIN and (in-plane) hull peak acceleration
below DIVERGED_ACC. An invalid design gets the objective INVALID_J (finite, far above any
valid value) so that a line search backs off from it; the runner rejects it with a message.

The per-run metrics are the vehicle kernels of trackjax.metrics.vehicles (equations and
sources in its docstring), run after ``settle`` s:
quarter car (QC_METRICS): dlc (seed 003 eq. 18), dlc_ratio = 3 dlc (the one-third
  criterion F_rms < F_s/3), body_acc_rms [m/s^2], body_acc_wk_rms (ISO 2631-1 Wk) [m/s^2],
  absorbed_power [W], stroke_rms [m] (about static), stroke_ratio = stroke_rms / (s_gas / 3)
  with s_gas the strut's usable stroke (V0/A3 for the seed-003 strut), gas_frac_min;
in-plane tracked vehicle (INPLANE_METRICS; seed 001 Table 1, worst of the road wheels):
  D_rms [m] track-wheel gap, D_ratio = D_rms / (58 mm / 3); F_rms [N] dynamic wheel force of
  the wheel with the largest F_ratio = F_rms / (static load / 3); S_rms [m], S_ratio =
  S_rms / (200 mm / 3); W_rms [m] track jumping, W_ratio = W_rms / (50 mm / 3);
  hull_acc_rms, driver_wk_rms [m/s^2], driver_ap [W] (driver station), gas_frac_min,
  peak_acc (hull peak acceleration, the divergence guard).
``max`` over wheels is differentiable almost everywhere (the gradient is the worst wheel's).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from optimize.design import Design
from trackjax import (
    ISO8608_GQ0,
    InplaneModel,
    Model,
    QuarterCar,
    RoadInput,
    best_chunk,
    check_step,
    quarter_car_preset,
    quarter_car_road,
    simulate,
)
from trackjax.metrics.vehicles import (
    DIVERGED_ACC,
    QUARTER_CAR_OUTPUTS,
    TRACKED_OUTPUTS,
    quarter_car_metrics,
    tracked_metrics,
)

__all__ = ["FORWARD_MODE_MAX_VARS", "GRAD_MODES", "value_and_grad_fn",
           "Condition", "SimConfig", "Problem", "QC_METRICS", "INPLANE_METRICS",
           "GAS_FRAC_MIN", "INVALID_J", "DIVERGED_ACC", "MODELS", "RUNS", "quarter_car_run",
           "inplane_run", "step_check", "quarter_car_base"]

GAS_FRAC_MIN = 0.05  # smallest admissible gas volume / reference volume [-]
INVALID_J = 1.0e6  # objective of a rejected (invalid) design [-]
QC_METRICS = ("dlc", "dlc_ratio", "body_acc_rms", "body_acc_wk_rms", "absorbed_power",
              "stroke_rms", "stroke_ratio", "gas_frac_min")
INPLANE_METRICS = ("D_rms", "D_ratio", "F_rms", "F_ratio", "S_rms", "S_ratio", "W_rms",
                   "W_ratio", "hull_acc_rms", "driver_wk_rms", "driver_ap", "gas_frac_min",
                   "peak_acc")


@dataclasses.dataclass(frozen=True)
class Condition:
    """Operating condition: ISO 8608 road class, speed [km/h], weight (> 0, normalised)."""

    road_class: str
    speed_kmh: float
    weight: float = 1.0

    def validate(self):
        if self.road_class not in ISO8608_GQ0:
            raise ValueError(f"road_class = {self.road_class!r}; allowed: "
                             f"{', '.join(ISO8608_GQ0)}")
        if not (math.isfinite(self.speed_kmh) and 0 < self.speed_kmh <= 200):
            raise ValueError(f"speed_kmh = {self.speed_kmh!r}; allowed: (0, 200] km/h")
        if not (math.isfinite(self.weight) and self.weight > 0):
            raise ValueError(f"condition weight = {self.weight!r}; allowed: finite > 0")
        return self


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Simulation size: n_seeds road seeds, duration [s], settle [s] discarded, dt [s],
    save_every (in-plane output decimation), dx road sample step [m] (in-plane), seed;
    checkpoint: two-level checkpointing of the time loop in reverse mode (chunk about
    sqrt(N), simulate's ``checkpoint_chunk``); off stores every step (faster for the small
    quarter car, whose tape is a few tens of MB)."""

    n_seeds: int = 8
    duration: float = 10.0
    settle: float = 2.0
    dt: float = 1e-3
    save_every: int = 1
    dx: float = 0.03
    seed: int = 0
    checkpoint: bool = True

    def validate(self):
        if int(self.n_seeds) != self.n_seeds or self.n_seeds < 1:
            raise ValueError(f"n_seeds = {self.n_seeds!r}; allowed: integer >= 1")
        if not 0 <= self.settle < self.duration:
            raise ValueError(f"settle = {self.settle} s; allowed: [0, duration = "
                             f"{self.duration}) s")
        if not 0 < self.dt <= 0.01:
            raise ValueError(f"dt = {self.dt!r} s; allowed: (0, 0.01] s")
        if self.n_steps % self.save_every:
            raise ValueError(f"save_every = {self.save_every} must divide N = {self.n_steps}")
        return self

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def k0(self) -> int:
        return int(round(self.settle / (self.dt * self.save_every)))


# ----------------------------------------------------------------------------- per run
_QC = QuarterCar()
_INPLANE = InplaneModel()


def quarter_car_run(params, u, sim: SimConfig) -> dict:
    """Metrics of one quarter-car run on the road input ``u`` (trackjax.metrics.vehicles
    quarter_car_metrics); two-level checkpointing with chunks of ``trackjax.best_chunk(N)``
    if ``sim.checkpoint``."""
    chunk = best_chunk(sim.n_steps) if sim.checkpoint else None
    o = simulate(_QC, params, u, sim.dt, outputs=QUARTER_CAR_OUTPUTS, checkpoint_chunk=chunk).out
    return quarter_car_metrics(params, o, sim.dt, sim.settle)


def inplane_run(params, u, sim: SimConfig) -> dict:
    """Metrics of one in-plane tracked-vehicle run on the road input ``u``
    (trackjax.metrics.vehicles tracked_metrics, with the HPS unit's gas fraction);
    checkpoint chunks of ``trackjax.best_chunk(N, save_every)`` if ``sim.checkpoint``."""
    chunk = best_chunk(sim.n_steps, sim.save_every) if sim.checkpoint else None
    sol = simulate(_INPLANE, params, u, sim.dt, save_every=sim.save_every,
                   checkpoint_chunk=chunk, outputs=TRACKED_OUTPUTS)
    load = sol.prepared.static.wheel_load  # the run's own static solve (no second one)
    return tracked_metrics(sol.out, load, sim.dt * sim.save_every, sim.settle,
                           unit=params.suspension.unit)


RUNS = {"quarter_car": quarter_car_run, "inplane": inplane_run}
"""The per-run metrics function of each model kind."""
MODELS = tuple(RUNS)


def step_check(model: str, base, dt: float) -> dict:
    """The boundary dt check (trackjax.check_step) on the baseline design, on a level road."""
    sim_model: Model
    shape: tuple[int, ...]
    if model == "quarter_car":
        sim_model, shape = _QC, (3,)
    else:
        sim_model, shape = _INPLANE, (3, base.n_wheels)
    flat = jnp.zeros(shape, dtype=jnp.result_type(float))
    rep = check_step(sim_model, base, RoadInput(q=flat, qdot=flat), dt)
    if rep is None:
        raise ValueError("step_check: base holds traced values; allowed: concrete parameters")
    return rep


# ----------------------------------------------------------------------------- compiled
@functools.lru_cache(maxsize=16)
def _compiled(design: Design, model: str, sim: SimConfig, names: tuple):
    """(metrics_fn, value_fn) for a problem structure; data (roads, weights) are arguments,
    so problems that differ only in roads, speeds or weights share one compiled program."""
    run = RUNS[model]
    i_gas = names.index("gas_frac_min")

    def metrics(u, base, inputs):
        p = design.apply(base, design.x_of_u(u))
        m = jax.vmap(lambda uu: run(p, uu, sim))(inputs)  # leaves (K*S,)
        return jnp.stack([m[k] for k in names], axis=-1)  # (K*S, M)

    def value(u, base, data):
        m = metrics(u, base, data["inputs"])
        k = data["cond_w"].shape[0]
        per = m.reshape(k, -1, m.shape[-1])  # (K, S, M)
        mbar = per.mean(axis=1)  # (K, M)
        # robust form: mean + k std over seeds (sample std; k = 0: the plain mean)
        var = jnp.sum((per - mbar[:, None, :]) ** 2, axis=1) / max(per.shape[1] - 1, 1)
        pos = var > 0
        std = jnp.where(pos, jnp.sqrt(jnp.where(pos, var, 1.0)), 0.0)  # finite gradient at 0
        mrob = mbar + data["robust_k"] * std
        alpha, limit, cmask = (data[k][None, :] for k in ("alpha", "limit", "cmask"))  # (1, M)
        w = data["cond_w"][:, None]
        terms = jnp.sum(w * alpha * mrob / data["ref"])
        g = jnp.where(cmask > 0, mrob / limit - 1.0, -1.0)  # (K, M) constraint values
        rho, lam = data["rho"], data["lam"]
        # Powell-Hestenes-Rockafellar augmented Lagrangian with multipliers lam (K, M);
        # lam = 0 is the exterior quadratic penalty rho max(0, g)^2 (module doc)
        safe_rho = jnp.maximum(rho, 1e-300)
        phr = (jnp.maximum(lam + 2.0 * rho * g, 0.0) ** 2 - lam ** 2) / (4.0 * safe_rho)
        pen = jnp.sum(w * jnp.where(cmask > 0, phr, 0.0))
        ext = data["rho_merit"] * jnp.sum(w * jnp.where(cmask > 0, jnp.maximum(g, 0.0),
                                                        0.0) ** 2)
        j = terms + pen
        gas = jnp.min(m[:, i_gas])
        valid = jnp.all(jnp.isfinite(m)) & (gas >= GAS_FRAC_MIN)
        if "peak_acc" in names:
            valid = valid & (jnp.max(m[:, names.index("peak_acc")]) < DIVERGED_ACC)
        j = jnp.where(valid, j, INVALID_J)
        merit = jnp.where(valid, terms + ext, INVALID_J)
        cons = jnp.max(jnp.where(cmask > 0, mrob / limit, -jnp.inf), axis=0)
        aux = {"terms": terms, "penalty": pen, "gas_frac_min": gas, "valid": valid,
               "mbar": mbar, "mstd": std, "constraint_ratio": cons, "g": g,
               "merit": merit, "violation": jnp.sum(w * jnp.where(cmask > 0, jnp.maximum(
                   g, 0.0), 0.0) ** 2)}
        return j, aux

    return jax.jit(metrics), value


class Problem:
    """Objective over road seeds and conditions (see module doc).

    model: "quarter_car" or "inplane"; base: parameter pytree; design: Design;
    conditions: Conditions; sim: SimConfig; terms: {metric: alpha}; constraints:
    {metric: limit}; penalty: rho; robust_k: k of the robust form mean + k std over seeds
    (module doc; 0: the seed mean); inputs: road inputs (default: drawn from sim.seed);
    ref: normalisation (K, M) (default: the baseline design's metrics; pass another
    problem's ``data["ref"]`` to evaluate on fresh seeds with the same J scale);
    grad_mode: "auto" (forward mode up to FORWARD_MODE_MAX_VARS variables, else reverse),
    "forward" or "reverse".
    """

    def __init__(self, model, base, design: Design, conditions, sim: SimConfig, terms: dict,
                 constraints: dict | None = None, penalty: float = 100.0, inputs=None,
                 robust_k: float = 0.0, ref=None, grad_mode: str = "auto"):
        if model not in MODELS:
            raise ValueError(f"model = {model!r}; allowed: {', '.join(MODELS)}")
        self.model, self.base, self.design = model, base, design.validate().check(base)
        self.conditions = tuple(c.validate() for c in conditions)
        self.sim = sim.validate()
        self.names = QC_METRICS if model == "quarter_car" else INPLANE_METRICS
        constraints = dict(constraints or {})
        for k, v in list(terms.items()) + list(constraints.items()):
            if k not in self.names:
                raise ValueError(f"metric {k!r}; allowed for {model}: {', '.join(self.names)}")
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"weight / limit of {k!r} = {v!r}; allowed: finite > 0")
        if not terms:
            raise ValueError("objective terms: at least one metric with a weight")
        if not (math.isfinite(penalty) and penalty >= 0):
            raise ValueError(f"penalty = {penalty!r}; allowed: finite >= 0")
        if not (math.isfinite(robust_k) and 0 <= robust_k <= 5):
            raise ValueError(f"robust_k = {robust_k!r}; allowed: [0, 5] (mean + k std)")
        if robust_k > 0 and self.sim.n_seeds < 2:
            raise ValueError(f"robust_k = {robust_k} needs n_seeds >= 2 (a std over seeds); "
                             f"got n_seeds = {self.sim.n_seeds}")
        self.terms, self.constraints, self.penalty = dict(terms), constraints, float(penalty)
        self.robust_k = float(robust_k)
        if grad_mode not in GRAD_MODES:
            raise ValueError(f"grad_mode = {grad_mode!r}; allowed: {', '.join(GRAD_MODES)}")
        n_vars = len(self.design.variables)
        self.grad_mode = grad_mode if grad_mode != "auto" else \
            ("forward" if n_vars <= FORWARD_MODE_MAX_VARS else "reverse")
        self.step_report = step_check(model, base, self.sim.dt)
        self._metrics, self._value = _compiled(self.design, model, self.sim, self.names)
        w = np.array([c.weight for c in self.conditions])
        idx = {k: i for i, k in enumerate(self.names)}
        alpha = np.zeros(len(self.names))
        limit = np.ones(len(self.names))
        cmask = np.zeros(len(self.names))
        for k, a in self.terms.items():
            alpha[idx[k]] = a
        for k, lim in constraints.items():
            limit[idx[k]], cmask[idx[k]] = lim, 1.0
        self.inputs = inputs if inputs is not None else self._roads()
        self.data = {"inputs": self.inputs, "cond_w": jnp.asarray(w / w.sum()),
                     "alpha": jnp.asarray(alpha), "limit": jnp.asarray(limit),
                     "cmask": jnp.asarray(cmask), "rho": jnp.asarray(self.penalty),
                     "ref": jnp.ones((len(self.conditions), len(self.names))),
                     "lam": jnp.zeros((len(self.conditions), len(self.names))),
                     "rho_merit": jnp.asarray(self.penalty),
                     "robust_k": jnp.asarray(self.robust_k)}
        base_all = self.metrics(design.u0())  # (K, S, M)
        base_m = base_all.mean(axis=1)
        if not np.all(np.isfinite(base_m)):
            raise FloatingPointError("the baseline design gives non-finite metrics")
        if ref is None:  # the robust value of the baseline, so J(x_base) = sum alpha
            rob = base_m + self.robust_k * (base_all.std(axis=1, ddof=1)
                                            if self.sim.n_seeds > 1 else 0.0)
            ref = np.where(np.abs(rob) > 0, rob, 1.0)
        self.data["ref"] = jnp.asarray(ref)
        self.baseline_metrics = base_m

    def fresh_seeds(self, seed: int) -> Problem:
        """The same problem on road seeds drawn from ``seed`` (out-of-sample evaluation),
        with this problem's normalisation ``ref`` so that J values compare."""
        if seed == self.sim.seed:
            raise ValueError(f"seed = {seed} is the optimisation's own seed; allowed: another")
        return Problem(self.model, self.base, self.design, self.conditions,
                       dataclasses.replace(self.sim, seed=int(seed)), self.terms,
                       self.constraints, self.penalty, robust_k=self.robust_k,
                       ref=np.asarray(self.data["ref"]), grad_mode=self.grad_mode)

    def with_multipliers(self, lam, rho=None) -> None:
        """Set the augmented-Lagrangian multipliers lam (K, M) >= 0 (0: exterior penalty)
        and, if given, its penalty rho > 0 (the merit keeps the problem's own ``penalty``)."""
        lam = np.asarray(lam, dtype=float)
        if lam.shape != (len(self.conditions), len(self.names)) or np.any(~np.isfinite(lam)) \
                or np.any(lam < 0):
            raise ValueError(f"multipliers: shape {lam.shape}; allowed: finite >= 0 of shape "
                             f"{(len(self.conditions), len(self.names))}")
        self.data["lam"] = jnp.asarray(lam, dtype=jnp.result_type(self.data["lam"]))
        if rho is not None:
            if not (math.isfinite(float(rho)) and float(rho) > 0):
                raise ValueError(f"rho = {rho!r}; allowed: finite > 0")
            self.data["rho"] = jnp.asarray(float(rho), dtype=jnp.result_type(self.data["rho"]))

    @property
    def sims_per_eval(self) -> int:
        return len(self.conditions) * self.sim.n_seeds

    # roads ---------------------------------------------------------------------------
    def _roads(self):
        sim = self.sim
        if self.model == "quarter_car":
            keys = jax.random.split(jax.random.PRNGKey(sim.seed), sim.n_seeds)
            qs, qds = [], []
            # the base design's contact patch: the roads are drawn once, so a design
            # variable on tire_contact_length would not reach them
            l_c = float(self.base.tire_contact_length)
            for c in self.conditions:
                v = c.speed_kmh / 3.6

                def one(k, cls=c.road_class, v=v):
                    return quarter_car_road(k, cls, v, sim.duration, sim.dt, contact_length=l_c)

                u = jax.jit(jax.vmap(one))(keys)
                qs.append(u.q)
                qds.append(u.qdot)
            return type(u)(jnp.concatenate(qs), jnp.concatenate(qds))
        from trackjax.papers import seed001

        cfg = self.seed001_config()
        length = seed001.road_length(cfg, self.base)
        prof = {}
        qs, qds = [], []
        for c in self.conditions:
            road = f"iso:{c.road_class}"
            if road not in prof:
                prof[road] = seed001.road_profiles(road, cfg, length)
            u = seed001.road_inputs(self.base, prof[road], cfg, c.speed_kmh)
            qs.append(u.q)
            qds.append(u.qdot)
        return type(u)(jnp.asarray(np.concatenate(qs)), jnp.asarray(np.concatenate(qds)))

    def seed001_config(self, **kw):
        """The trackjax.papers.seed001 Config with this problem's roads (same seeds)."""
        from trackjax.papers import seed001

        s = self.sim
        speeds = tuple(sorted({c.speed_kmh for c in self.conditions}))
        return seed001.Config(n_seeds=s.n_seeds, duration=s.duration, settle=s.settle, dt=s.dt,
                              save_every=s.save_every, dx=s.dx, seed=s.seed, measured=False,
                              speeds_kmh=speeds, **kw).validate()

    # evaluation ----------------------------------------------------------------------
    def metrics(self, u) -> np.ndarray:
        """Per-run metrics, (K, S, M) numpy."""
        m = np.asarray(self._metrics(jnp.asarray(u), self.base, self.inputs))
        return m.reshape(len(self.conditions), self.sim.n_seeds, len(self.names))

    def metric_means(self, u) -> np.ndarray:
        return self.metrics(u).mean(axis=1)

    def value_aux(self, u):
        """(J, aux) at u, forward only (numpy)."""
        j, aux = _jit_value(self._value)(jnp.asarray(u), self.base, self.data)
        return float(j), jax.tree_util.tree_map(np.asarray, aux)

    def value_and_grad(self, u):
        """(J, dJ/du, aux) at u (numpy)."""
        (j, aux), g = _jit_vg(self._value, self.grad_mode)(jnp.asarray(u), self.base,
                                                            self.data)
        return float(j), np.asarray(g), jax.tree_util.tree_map(np.asarray, aux)

    def values(self, us):
        """(J (P,), aux with a leading P axis) of P designs ``us`` (P, n) in one vmapped,
        forward-only call (a CMA-ES population, the starts of a multi-start); P
        simulation-equivalents per design, as P calls of value_aux."""
        j, aux = _jit_values(self._value)(jnp.asarray(us), self.base, self.data)
        return np.asarray(j), jax.tree_util.tree_map(np.asarray, aux)

    def values_and_grads(self, us, lams=None, rhos=None):
        """(J (P,), dJ/du (P, n), aux) of P designs in one vmapped value_and_grad call;
        lams (P, K, M), rhos (P,): per-design augmented-Lagrangian multipliers and penalties
        (both or neither; default: the problem's own, shared)."""
        if (lams is None) != (rhos is None):
            raise ValueError("values_and_grads: give both lams and rhos, or neither")
        if lams is None:
            (j, aux), g = _jit_vgs(self._value, self.grad_mode)(jnp.asarray(us), self.base,
                                                                 self.data)
        else:
            data = dict(self.data)
            data["lam"] = jnp.asarray(np.asarray(lams, dtype=float),
                                      dtype=jnp.result_type(self.data["lam"]))
            data["rho"] = jnp.asarray(np.asarray(rhos, dtype=float),
                                      dtype=jnp.result_type(self.data["rho"]))
            fn = _jit_vgs_per_design(self._value, tuple(sorted(data)), self.grad_mode)
            (j, aux), g = fn(jnp.asarray(us), self.base, data)
        return np.asarray(j), np.asarray(g), jax.tree_util.tree_map(np.asarray, aux)

    def describe_metrics(self, mbar) -> dict:
        """{condition label: {metric: value}} of a (K, M) mean-metric array."""
        return {f"{c.road_class}@{c.speed_kmh:g}": {k: float(mbar[i, j])
                                                     for j, k in enumerate(self.names)}
                for i, c in enumerate(self.conditions)}


@functools.lru_cache(maxsize=16)
def _jit_value(value):
    return jax.jit(value)


FORWARD_MODE_MAX_VARS = 6
"""``grad_mode = "auto"`` differentiates in forward mode up to this many design variables
and in reverse mode above. Forward mode pushes one tangent per variable through the
simulation alongside the primal (vmapped tangents, one primal pass); reverse mode runs the
simulation once forward, storing every step (or checkpoints), and once backward. Measured
on the quarter car of the scaling study (d = 4, 2 x 2 seeds, 5 s): forward mode 2.7x a
forward simulation, reverse 4.1x (docs/optimize.md, "How it works", Gradients); the crossover is
near d = 7."""
GRAD_MODES = ("auto", "forward", "reverse")


def value_and_grad_fn(value, mode: str):
    """(u, base, data) -> ((J, aux), dJ/du) of ``value`` by forward mode (jvp over the unit
    tangents, vmapped) or reverse mode (jax.value_and_grad)."""
    if mode == "reverse":
        return jax.value_and_grad(value, has_aux=True)
    if mode != "forward":
        raise ValueError(f"grad_mode = {mode!r}; allowed: forward, reverse")

    def fwd(u, base, data):
        def one(t):
            return jax.jvp(lambda uu: value(uu, base, data), (u,), (t,), has_aux=True)

        j, dj, aux = jax.vmap(one, out_axes=(None, 0, None))(jnp.eye(u.shape[0], dtype=u.dtype))
        return (j, aux), dj

    return fwd


@functools.lru_cache(maxsize=16)
def _jit_vg(value, mode="reverse"):
    return jax.jit(value_and_grad_fn(value, mode))


@functools.lru_cache(maxsize=16)
def _jit_values(value):
    return jax.jit(jax.vmap(value, in_axes=(0, None, None)))


@functools.lru_cache(maxsize=16)
def _jit_vgs_per_design(value, keys, mode="reverse"):
    axes = {k: (0 if k in ("lam", "rho") else None) for k in keys}
    return jax.jit(jax.vmap(value_and_grad_fn(value, mode), in_axes=(0, None, axes)))


@functools.lru_cache(maxsize=16)
def _jit_vgs(value, mode="reverse"):
    return jax.jit(jax.vmap(value_and_grad_fn(value, mode), in_axes=(0, None, None)))


def quarter_car_base(preset="seed003_truck", strut="model2", **overrides):
    """The quarter-car preset the quarter-car studies start from (field overrides by name)."""
    return quarter_car_preset(preset, strut=strut, **overrides)
