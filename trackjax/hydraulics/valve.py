"""Nonparametric damping laws: a monotone, smooth, piecewise-linear force-velocity (or
pressure-flow) law with k segments per direction, and the quarter-car strut built on it.

The law (``KnotLaw``). Knots 0 < v_1 < ... < v_{k-1} (static, the same for both
directions) cut each direction into k segments; compression segment j has the damping
coefficient (slope) c_j > 0 on [v_j, v_{j+1}] (v_0 = 0, v_k = infinity), rebound segment j
the slope r_j on [-v_{j+1}, -v_j]. The exact law is the piecewise-linear F with F(0) = 0
and those slopes; the smooth law replaces the length of [0, v] inside segment j by a
smooth clamp with width w_j:

    F(v) = sum_j c_j [h_j(v) - h_j(0)] - sum_j r_j [h_j(-v) - h_j(0)],
    h_j(v) = w_j q((v - a_j) / w_j) - w_j q((v - b_j) / w_j)   (finite segment)
    h_j(v) = w_j q((v - a_j) / w_j)                             (last segment)

with [a_j, b_j] = [v_j, v_{j+1}] and q the C1 piecewise-quadratic ramp

    q(x) = 0 (x <= -1),  (x + 1)^2 / 4 (|x| < 1),  x (x >= 1),

(max(0, x) with its kink rounded over |x| < 1; q' = clip((x + 1)/2, 0, 1)), and the width
w_j = ``width`` (b_j - a_j) for a finite segment, w = ``width`` v_{k-1} for the last
segment (``width`` v_ref when k = 1). No transcendental function is evaluated: the law
costs a few multiply-adds per segment (a softplus form cost 8x the quarter car's whole
vector field at k = 23). Properties (tests/test_valve.py):

* monotone for any positive slopes: dF/dv = sum_j c_j [q'((v-a_j)/w_j) - q'((v-b_j)/w_j)]
  + (rebound alike); every bracket is >= 0 (q' is non-decreasing and both terms of a
  segment share its width), and away from the knots the bracket of the segment holding v
  is 1, so dF/dv > 0 everywhere (a passive damper) and equals the segment's slope there;
* C1 in v (the second derivative jumps at |v - knot| = w), linear in the slopes, so dF/dc
  is exact and the design gradient is finite; F(0) = 0;
* exact away from the knots: where |v| >= w_0 and ||v| - v_i| >= w_i for every knot, q is
  max(0, x) on every argument and F(v) - F_exact(v) = (r_0 - c_0) w_0 / 4, the constant
  offset of rounding the kink at v = 0 while keeping F(0) = 0 (zero for c_0 = r_0). Near
  a knot each adjacent segment's rounded end adds at most w_j c_j / 4 (0 <= q(x) -
  max(0, x) <= 1/4), so everywhere |F - F_exact| <= |r_0 - c_0| w_0 / 4 +
  sum_j w_j (c_j + r_j) / 2.

The slopes are the design variables of the nonparametric valve studies: a damping
coefficient per segment is the well-conditioned parametrisation (equal relative steps
change the force by equal relative amounts on that segment), where raw orifice areas
give a plateau (dF/dlog A -> 0 for large A). The same law in pressure-flow form
(slopes in Pa s/m^3) is the optional series valve of the seed-001 HPS unit
(``HPSUnit.valve``, strut.py).

``ValveStrut``: the gas spring, seal friction and end stops of ``ConsistentStrut``
(two-chamber topology; strut.py, module doc item 2: F_gas = (p_g - p_atm) A2 with the
polytropic p_g of gas.py) with the orifice damping replaced by a KnotLaw in the stroke
velocity: F = F_gas(s) + F_valve(s') + F_fric(s') + F_stop(s, s').

``knot_law_from(force, knots, ...)``: the slopes that reproduce a given damper law
(secants between knots), used to start a study from the baseline orifice strut.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_nonnegative, check_positive, check_range
from trackjax.hydraulics.friction import stribeck_friction
from trackjax.hydraulics.gas import P_ATM, check_gas_spring, gas_pressure
from trackjax.hydraulics.stops import end_stop_force

__all__ = ["KnotLaw", "ValveStrut", "knot_law_from", "valve_strut_from", "geometric_knots"]


def geometric_knots(segments: int, v_min: float, v_max: float) -> tuple:
    """The k - 1 knots of a k-segment law, geometric on [v_min, v_max] (one knot v_min
    for k = 2, none for k = 1)."""
    if int(segments) != segments or segments < 1:
        raise ValueError(f"segments = {segments!r}; allowed: integer >= 1")
    if not (0 < v_min < v_max and math.isfinite(v_max)):
        raise ValueError(f"knot range [{v_min}, {v_max}]; allowed: 0 < v_min < v_max, finite")
    n = int(segments) - 1
    if n == 0:
        return ()
    if n == 1:
        return (float(v_min),)
    return tuple(float(v) for v in np.geomspace(v_min, v_max, n))


def _segments(knots, width, v_ref):
    """(lower bounds, upper bounds or None, widths) of the k segments of one direction."""
    a = (0.0,) + tuple(knots)
    b = tuple(knots) + (None,)
    w = []
    for j in range(len(a)):
        if b[j] is not None:
            w.append(width * (b[j] - a[j]))
        elif j > 0:
            w.append(width * a[j])
        else:
            w.append(width * v_ref)
    return a, b, w


def _ramp(x):
    """q(x) of the module doc: max(0, x) with its kink rounded over |x| < 1 (C1)."""
    y = jnp.clip(x, -1.0, 1.0)
    return 0.25 * (y + 1.0) ** 2 + jnp.maximum(x - 1.0, 0.0)


def _ramp0(x: float) -> float:
    """q(x) for a Python float."""
    y = min(max(x, -1.0), 1.0)
    return 0.25 * (y + 1.0) ** 2 + max(x - 1.0, 0.0)


def _direction(v, c, knots, width, v_ref):
    """sum_j c_j [h_j(v) - h_j(0)] over the segments of one direction; v (...,), c (..., k).
    The segments are a static (k,) axis: one fused elementwise expression. Its derivative
    is written out (``_direction_jvp``: dF/dv = sum_j c_j [q'(x_a) - q'(x_b)], dF/dc_j =
    h_j - h_j(0)), so reverse mode stores one (..., k) basis and dF/dv per call instead of
    the masks of every clip and max."""
    return _direction_core(v, c, (tuple(float(k) for k in knots), float(width), float(v_ref)))


def _direction_parts(v, c, spec):
    """(F, dF/dv, basis h - h0) of one direction (``_direction``)."""
    knots, width, v_ref = spec
    a, b, w = _segments(knots, width, v_ref)
    k = len(a)
    lo = np.asarray(a, dtype=float)
    hi = np.asarray([a[j] + 1.0 if b[j] is None else b[j] for j in range(k)], dtype=float)
    wd = np.asarray(w, dtype=float)
    finite = np.asarray([0.0 if b[j] is None else 1.0 for j in range(k)])
    h0 = np.asarray([wd[j] * (_ramp0(-lo[j] / wd[j]) - finite[j] * _ramp0(-hi[j] / wd[j]))
                     for j in range(k)])
    x = jnp.asarray(v)[..., None]
    c = jnp.asarray(c)
    nd = max(x.ndim, c.ndim)  # explicit broadcasting (the tests run rank promotion "raise")
    x = _lead(x, nd)
    c = _lead(c, nd)
    lo, hi, wd, finite, h0 = (_lead(jnp.asarray(t, dtype=x.dtype), nd)
                              for t in (lo, hi, wd, finite, h0))
    xa, xb = (x - lo) / wd, (x - hi) / wd
    basis = wd * (_ramp(xa) - finite * _ramp(xb)) - h0
    slope = jnp.clip(0.5 * (xa + 1.0), 0.0, 1.0) - finite * jnp.clip(0.5 * (xb + 1.0), 0.0, 1.0)
    return jnp.sum(c * basis, axis=-1), jnp.sum(c * slope, axis=-1), basis


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def _direction_core(v, c, spec):
    return _direction_parts(v, c, spec)[0]


@_direction_core.defjvp
def _direction_jvp(spec, primals, tangents):
    v, c = primals
    dv, dc = tangents
    f, dfdv, basis = _direction_parts(v, c, spec)
    dc = _lead(jnp.asarray(dc), basis.ndim)
    dv = jnp.asarray(dv)
    dv = _lead(dv, dfdv.ndim) if dv.ndim else dv
    return f, dfdv * dv + jnp.sum(dc * basis, axis=-1)


def _lead(a, nd):
    """``a`` with leading unit axes up to ``nd`` dimensions."""
    return a.reshape((1,) * (nd - a.ndim) + a.shape)


@params_dataclass
class KnotLaw:
    """Monotone smooth piecewise-linear damping law (module doc).

    c_comp, c_reb: slopes of the k compression / rebound segments, array (..., k) > 0
      (N s/m for a force-velocity law, Pa s/m^3 for a pressure-flow law); leading axes
      broadcast against the argument (per-station units: (N, k) with an (N,) argument);
    knots: the k - 1 positive increasing knots (static; m/s or m^3/s);
    width: smoothing width as a fraction of the segment length (static, (0, 0.5]);
    v_ref: the scale of the width when k = 1 (static).
    """

    c_comp: float
    c_reb: float
    knots: tuple = static_field(default=())
    width: float = static_field(default=0.1)
    v_ref: float = static_field(default=1.0)

    def validate(self):
        k = len(self.knots) + 1
        for name in ("c_comp", "c_reb"):
            val = np.asarray(getattr(self, name), dtype=float)
            if val.ndim < 1 or val.shape[-1] != k:
                raise ValueError(f"valve.{name}: shape {val.shape}; allowed: (..., {k}) "
                                 f"(one slope per segment, {len(self.knots)} knots)")
            check_positive(f"valve.{name}", val)
        kn = np.asarray(self.knots, dtype=float)
        if kn.size and (np.any(kn <= 0) or np.any(np.diff(kn) <= 0) or
                        not np.all(np.isfinite(kn))):
            raise ValueError(f"valve.knots = {self.knots}; allowed: positive, strictly "
                             "increasing, finite")
        check_range("valve.width", self.width, 0.0, 0.5, lo_open=True)
        check_positive("valve.v_ref", self.v_ref)
        return self

    @property
    def segments(self) -> int:
        return len(self.knots) + 1

    def __call__(self, v):
        """F(v): the law at v (compression / positive flow positive)."""
        v = jnp.asarray(v)
        return (_direction(v, self.c_comp, self.knots, self.width, self.v_ref)
                - _direction(-v, self.c_reb, self.knots, self.width, self.v_ref))

    def exact(self, v):
        """The piecewise-linear law without smoothing (numpy; for checks and reports)."""
        v = np.asarray(v, dtype=float)
        edges = np.concatenate([[0.0], np.asarray(self.knots, dtype=float)])

        def one(x, c):
            c = np.asarray(c, dtype=float)
            lo = edges
            hi = np.concatenate([edges[1:], [np.inf]])
            return np.sum(c * np.clip(x[..., None] - lo, 0.0, hi - lo), axis=-1)

        return one(np.maximum(v, 0.0), self.c_comp) - one(np.maximum(-v, 0.0), self.c_reb)


def knot_law_from(force, knots, width=0.1, v_ref=1.0, v_top=None) -> KnotLaw:
    """The KnotLaw whose slopes are the secants of ``force(v)`` (a numpy-callable odd-ish
    damper law, compression positive) over each segment: [v_j, v_{j+1}] for the finite
    ones, [v_{k-1}, v_top] (default 1.5 v_{k-1}, or v_ref for k = 1) for the last."""
    knots = tuple(float(k) for k in knots)
    edges = [0.0, *knots]
    top = v_top if v_top is not None else (1.5 * knots[-1] if knots else v_ref)
    ends = [*knots, top]
    comp, reb = [], []
    for a, b in zip(edges, ends, strict=True):
        fa, fb = float(force(a)), float(force(b))
        comp.append((fb - fa) / (b - a))
        ra, rb = float(force(-a)), float(force(-b))
        reb.append((ra - rb) / (b - a))
    c = np.maximum(np.array(comp), 1e-9)
    r = np.maximum(np.array(reb), 1e-9)
    return KnotLaw(c_comp=jnp.asarray(c), c_reb=jnp.asarray(r), knots=knots, width=width,
                   v_ref=v_ref)


@params_dataclass
class ValveStrut:
    """Two-chamber gas-oil strut with a nonparametric valve (module doc).

    Fields (SI): p0 absolute charge pressure at full extension [Pa]; v0 gas volume at full
    extension [m^3]; n polytropic exponent; a2 rod (gas) area [m^2]; valve: KnotLaw in the
    stroke velocity [N s/m]; stroke_max bump-stop position [m]; stop_stiffness [N/m],
    stop_damping [N s/m], stop_width [m]; f_coulomb, f_static [N], v_stribeck [m/s],
    c_viscous [N s/m], friction_width [m/s] (seal friction, friction.py); p_atm [Pa].
    """

    p0: float
    v0: float
    n: float
    a2: float
    valve: KnotLaw
    stroke_max: float
    stop_stiffness: float = 2.0e7
    stop_damping: float = 2.0e4
    stop_width: float = 5.0e-4
    f_coulomb: float = 0.0
    f_static: float = 0.0
    v_stribeck: float = 0.01
    c_viscous: float = 0.0
    friction_width: float = 1.0e-3
    p_atm: float = P_ATM

    uses_gravity = True

    def validate(self):
        for name in ("p0", "v0", "a2", "stroke_max", "stop_width", "v_stribeck",
                     "friction_width", "p_atm"):
            check_positive(f"strut.{name}", getattr(self, name))
        for name in ("stop_stiffness", "stop_damping", "f_coulomb", "f_static", "c_viscous"):
            check_nonnegative(f"strut.{name}", getattr(self, name))
        check_range("strut.n", self.n, 1.0, 1.67)
        check_gas_spring(self.p0, self.v0, self.a2, self.stroke_max, self.p_atm)
        return self

    def linearisation_strokes(self) -> dict:
        return {"bump stop": self.stroke_max + 2 * self.stop_width,
                "rebound stop": -2 * self.stop_width}

    def gas_volume(self, stroke):
        return self.v0 - self.a2 * stroke

    def gas_pressure(self, stroke):
        return gas_pressure(self.gas_volume(stroke), self.p0, self.v0, self.n)

    def damping_force(self, velocity):
        return self.valve(velocity)

    def force(self, stroke, velocity):
        f_gas = (self.gas_pressure(stroke) - self.p_atm) * self.a2
        f_fric = -stribeck_friction(velocity, self.f_coulomb, self.f_static, self.v_stribeck,
                                    self.c_viscous, self.friction_width)
        f_stop = -end_stop_force(stroke, velocity, 0.0, self.stroke_max, self.stop_stiffness,
                                 self.stop_damping, self.stop_width)
        return f_gas + self.valve(velocity) + f_fric + f_stop


def valve_strut_from(strut, segments: int = 8, v_min: float = 0.05, v_max: float = 1.5,
                     width: float = 0.1) -> ValveStrut:
    """A ValveStrut with the gas spring, friction and stops of the two-chamber
    ``ConsistentStrut`` ``strut`` and a ``segments``-segment valve whose slopes are the
    secants of that strut's orifice damping (knots geometric on [v_min, v_max] m/s)."""
    if getattr(strut, "rod_orifice", False):
        raise ValueError("valve_strut_from: strut.rod_orifice = True; allowed: the two-chamber "
                         "ConsistentStrut (strut='consistent')")
    knots = geometric_knots(segments, v_min, v_max)

    def damping(v):
        return float(np.asarray(strut.force(strut.stroke_max / 2, v)
                                - strut.force(strut.stroke_max / 2, 0.0)))

    law = knot_law_from(damping, knots, width=width, v_ref=v_max)
    return ValveStrut(p0=strut.p0, v0=strut.v0, n=strut.n, a2=strut.a2, valve=law,
                      stroke_max=strut.stroke_max, stop_stiffness=strut.stop_stiffness,
                      stop_damping=strut.stop_damping, stop_width=strut.stop_width,
                      f_coulomb=strut.f_coulomb, f_static=strut.f_static,
                      v_stribeck=strut.v_stribeck, c_viscous=strut.c_viscous,
                      friction_width=strut.friction_width, p_atm=strut.p_atm)
