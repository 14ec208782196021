"""Trailing arm + crank + actuation cylinder of seed 001 (Han et al. 2017, Fig. 2, eqs. 1-5).

Geometry (plane of the arm, origin at the arm pivot on the hull, x along the arm's
direction at alpha = 0, i.e. rearward for a trailing arm, y up; all angles in radians):

* wheel centre  W(alpha) = R (cos alpha, sin alpha); alpha from the x axis, Table 2:
  alpha0 = -28 deg at full rebound, alpha_j = -14 deg static, alpha_d = +30 deg full bump;
* crank pin     P(alpha) = r_s (cos(alpha + phi), sin(alpha + phi)), rigid with the arm
  (``crank_phase`` phi);
* hull anchor   A = (anchor_x, anchor_y) of the actuation cylinder (revolute joint).

Derived quantities (the stroke is compression from full extension, as in HPSUnit)::

    f(alpha) = R (sin alpha - sin alpha0)           wheel travel (up) from full rebound
    L(alpha) = |P(alpha) - A|,   s(alpha) = L(alpha0) - L(alpha)            stroke
    alpha(f) = arcsin(sin alpha0 + f/R)             (inverse map; |.| < 1 checked)
    i(f)     = ds/df                                lever (transmission) ratio
    F_wheel  = i(f) F_unit(s, s'),  s' = i f'       (virtual work: F_wheel df = F_unit ds)
    k        = d F_wheel/df = i^2 k_s + F_s di/df   (seed 001 eq. 1, F_s the gas force)
    c        = i^2 c_d,  c_d = dF_c/ds'             (eq. 1 and eq. 6)

i and di/df are computed by forward-mode autodiff of s(f) (``jax.jvp``), never by hand.

Paper formulas compared in :func:`kinematics_table` (angles of our geometry, defined
as Table 2 names them): beta = crank angle from the y axis = alpha + phi - pi/2;
gamma = angle between crank (O->P) and cylinder axis (A->P); delta = inclination of the
cylinder axis from x; l_g = L(alpha) the cylinder (pin-to-pin) length::

    eq. 2:  i = (r_s/R) sin(gamma) / (cos(delta) cos(alpha))
    eq. 5:  di/df = (r_s/R^2) (1/cos^3 alpha) [sin(alpha_d/2 + alpha0)
                                                - (r_s/l_g) sin^2(beta) cos(alpha)]

The exact ratio is i = r_s sin(gamma)/(R cos(alpha)) (|dL/dalpha| = r_s sin gamma,
df/dalpha = R cos alpha), so eq. 2 is exact where the cylinder is horizontal (delta = 0)
and differs by 1/cos(delta) elsewhere. Eq. 5 as printed is garbled; our reading is the
one above. It is what differentiating eq. 2 gives for a cylinder that is horizontal
(delta = 0) to first order in r_s/l_g if the crank phase satisfies
alpha - beta = alpha_d/2 + alpha0 (= -13 deg), i.e. beta = alpha + 13 deg: with
sin(gamma) = cos(beta - delta) and d(delta)/d(alpha) = -(r_s/l_g) sin(beta),
d/df[(r_s/R) cos(beta - delta)/cos(alpha)] reproduces both bracket terms. So eq. 5
encodes a crank that is perpendicular to a horizontal cylinder at alpha = -13 deg.

Anchor derivation (:func:`fit_anchor_geometry`, numbers in :data:`HAN2017_ARM`).
L(alpha) only depends on the anchor distance |A| and the angle between A and the crank,
so a rotation of A and phi together is a gauge; we fix it by putting the cylinder
horizontal at the static angle (anchor at the crank-pin height at alpha_j), which makes
eq. 2 exact there and is the configuration about which eq. 5 is expanded. One more
length is not in the paper: the pin-to-pin length at full extension, L(alpha0), which we
estimate as 0.55 m (a single-stage cylinder is at least stroke + ~0.15 m of piston,
gland and eyes long when closed: 0.35 m closed + 0.20 m stroke). The remaining unknown
phi is the least-squares solution of two equally weighted relative residuals::

    r1 = (s(alpha_d) - S)/S,                       S = 0.20 m  (Table 2)
    r2 = (i(alpha_j) - i_j*)/i_j*,  i_j* = (r_s/R) cos(beta_j*)/cos(alpha_j) = 0.5410

where i_j* is eq. 2 at the static angle with the angles eq. 5 implies (delta = 0,
gamma = 90 deg - beta, beta_j* = alpha_j - (alpha_d/2 + alpha0) = -1 deg). Result:
phi = 97.135 deg, A = (-0.4751, 0.2085) m, cylinder 0.550 m long at full extension and
0.500 m at static; residuals r1 = -0.35 % (stroke 0.1993 m) and r2 = -0.70 %
(i_j = 0.5372). The two cannot both vanish for a finite cylinder: the longest
possible cylinder gives at most S = 0.1976 m with i_j = i_j*, because i decreases over
the travel (di/df < 0, the sign eq. 5 also has). The mismatch with eq. 5 is larger:
our crank is perpendicular to the cylinder at beta = 0, alpha = -7.14 deg instead of
-13 deg (the stroke target pulls the phase), so eq. 5's constant term sin(-13 deg)
over-estimates |di/df| near static (-0.33 vs our -0.19 1/m, see the table). With the
phase of our geometry in place of alpha_d/2 + alpha0, eq. 5 matches the autodiff
di/df at the static angle (where delta = 0) and departs as |delta| and r_s/l_g grow
(-9 % at full rebound, -36 % at full bump), the terms its expansion drops. Wheel
travel f(alpha_d) = 0.3878 m vs Table 2's D_w = 0.39 m (-0.57 %, the paper rounds).

The horizontal motion of the wheel centre (R cos alpha varies by 4.7 cm over the
travel) is not used by the in-plane model (wheel stations are fixed on the hull).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import params_dataclass
from trackjax._validate import check_positive, check_range

__all__ = [
    "TrailingArmParams",
    "HAN2017_TABLE2",
    "HAN2017_ARM",
    "han2017_arm",
    "fit_anchor_geometry",
    "wheel_travel",
    "cylinder_length",
    "stroke_of_angle",
    "angle_from_travel",
    "stroke_from_travel",
    "lever_ratio",
    "lever_ratio_slope",
    "equivalent_stiffness",
    "equivalent_damping",
    "paper_angles",
    "lever_ratio_eq2",
    "lever_ratio_slope_eq5",
    "kinematics_table",
    "stroke_rate_closed_form",
]

_DEG = math.pi / 180.0

HAN2017_TABLE2 = {
    "arm_length": 0.40,  # R [m]
    "crank_radius": 0.21,  # r_s [m]
    "wheel_diameter": 0.60,  # d [m]
    "alpha_static": -14.0 * _DEG,  # alpha_j [rad]
    "alpha_rebound": -28.0 * _DEG,  # alpha_0 [rad]
    "alpha_bump": 30.0 * _DEG,  # alpha_d [rad]
    "design_travel": 0.39,  # D_w [m]
    "design_stroke": 0.20,  # S [m]
    "cylinder_area": 4.4e-3,  # A_s [m^2]
}
"""Seed 001 Table 2 (SI; angles converted to radians)."""

EXTENDED_LENGTH_ESTIMATE = 0.55
"""Pin-to-pin cylinder length at full extension [m] (estimate, see module docstring)."""


@params_dataclass
class TrailingArmParams:
    """Trailing arm with crank and actuation cylinder (SI; module docstring). Fields are
    scalars, or (N,) arrays for N different arms (validated elementwise).

    arm_length: R, pivot to wheel centre [m]; crank_radius: r_s [m];
    wheel_diameter: road-wheel diameter [m] (reference only);
    alpha_rebound, alpha_static, alpha_bump: arm angles from x [rad], increasing;
    crank_phase: phi, crank-pin angle relative to the arm [rad];
    anchor_x, anchor_y: hull anchor of the cylinder relative to the pivot [m].
    """

    arm_length: float
    crank_radius: float
    wheel_diameter: float
    alpha_rebound: float
    alpha_static: float
    alpha_bump: float
    crank_phase: float
    anchor_x: float
    anchor_y: float

    def validate(self):
        check_positive("arm.arm_length", self.arm_length, "m")
        check_positive("arm.crank_radius", self.crank_radius, "m")
        check_positive("arm.wheel_diameter", self.wheel_diameter, "m")
        for name in ("alpha_rebound", "alpha_static", "alpha_bump"):
            check_range(f"arm.{name}", getattr(self, name), -0.5 * math.pi, 0.5 * math.pi,
                        "rad", lo_open=True, hi_open=True)
        a0, aj, ad = (np.asarray(v, dtype=float) for v in
                      (self.alpha_rebound, self.alpha_static, self.alpha_bump))
        if not np.all((a0 < aj) & (aj < ad)):
            raise ValueError(
                f"arm angles inverted: alpha_rebound = {self.alpha_rebound!r}, alpha_static = "
                f"{self.alpha_static!r}, alpha_bump = {self.alpha_bump!r} rad; allowed: "
                "alpha_rebound < alpha_static < alpha_bump"
            )
        alphas = np.linspace(a0, ad, 59)  # (59,) or (59, N)
        slope = np.asarray(stroke_rate_closed_form(self, alphas))
        if np.any(slope <= 0.0):
            bad = alphas.reshape(-1)[np.argmax(slope.reshape(-1) <= 0.0)]
            raise ValueError(
                f"arm anchor (anchor_x = {self.anchor_x!r}, anchor_y = {self.anchor_y!r} m, "
                f"crank_phase = {self.crank_phase!r} rad) gives a stroke that does not grow "
                f"with wheel travel at alpha = {bad:.4g} rad; allowed: ds/dalpha > 0 over "
                "[alpha_rebound, alpha_bump]"
            )
        return self


# ----------------------------------------------------------------------- kinematics
def wheel_travel(arm, alpha):
    """f = R (sin alpha - sin alpha0) [m]: wheel travel (up) from full rebound."""
    return arm.arm_length * (jnp.sin(alpha) - jnp.sin(arm.alpha_rebound))


def _pin(arm, alpha):
    a = alpha + arm.crank_phase
    return arm.crank_radius * jnp.cos(a), arm.crank_radius * jnp.sin(a)


def cylinder_length(arm, alpha):
    """Pin-to-pin cylinder length L(alpha) = |P(alpha) - A| [m]."""
    px, py = _pin(arm, alpha)
    return jnp.sqrt((px - arm.anchor_x) ** 2 + (py - arm.anchor_y) ** 2)


def stroke_of_angle(arm, alpha):
    """Stroke s = L(alpha0) - L(alpha) [m], compression from full extension."""
    return cylinder_length(arm, arm.alpha_rebound) - cylinder_length(arm, alpha)


_ARCSIN_LIMIT = 1.0 - 1e-12


def _sine_of_travel(arm, f):
    """sin alpha(f) = sin alpha0 + f/R, checked (concrete) or clamped (traced)."""
    x = jnp.sin(arm.alpha_rebound) + f / arm.arm_length
    if not isinstance(x, jax.core.Tracer):
        xv = np.asarray(x, dtype=float)
        if np.any(~np.isfinite(xv)) or np.any(np.abs(xv) >= 1.0):
            r, s0 = np.asarray(arm.arm_length), np.sin(np.asarray(arm.alpha_rebound))
            lo, hi = -r * (1.0 + s0), r * (1.0 - s0)
            raise ValueError(
                f"wheel travel f = {f!r} m is outside the arm's reach; allowed range: "
                f"({np.array2string(lo, precision=4)}, {np.array2string(hi, precision=4)}) m "
                "(|sin alpha0 + f/R| < 1)"
            )
    return jnp.clip(x, -_ARCSIN_LIMIT, _ARCSIN_LIMIT)


def angle_from_travel(arm, f):
    """alpha(f) = arcsin(sin alpha0 + f/R) [rad] (smooth on the arm's range).

    Concrete inputs with |sin alpha0 + f/R| >= 1 are rejected (ValueError naming f); traced
    values are clamped just inside +-1 so that an optimiser's trial step stays finite.
    """
    return jnp.arcsin(_sine_of_travel(arm, f))


def stroke_from_travel(arm, f):
    """Stroke s(f) [m] for wheel travel f [m] (any shape, elementwise).

    s = L(alpha0) - |P(alpha(f)) - A| written without trigonometry in f: with
    x = sin alpha = sin alpha0 + f/R and cos alpha = sqrt(1 - x^2) (alpha in (-90, 90)
    deg on a trailing arm), the crank pin is
    P = r_s (cos alpha cos phi - x sin phi, x cos phi + cos alpha sin phi)
    (the angle-sum identities), equal to cylinder_length(arm, angle_from_travel(arm, f))
    to rounding. An arcsin, a sine and a cosine fewer per wheel and evaluation; XLA
    copied them into every fusion that used the angle (benchmarks/README.md, "The
    vector field by part"). Same range check / clamp as angle_from_travel.
    """
    x = _sine_of_travel(arm, f)
    c = jnp.sqrt(1.0 - x * x)
    cp, sp = jnp.cos(arm.crank_phase), jnp.sin(arm.crank_phase)
    px = arm.crank_radius * (c * cp - x * sp)
    py = arm.crank_radius * (x * cp + c * sp)
    return cylinder_length(arm, arm.alpha_rebound) - jnp.sqrt(
        (px - arm.anchor_x) ** 2 + (py - arm.anchor_y) ** 2)


def _as_float(x):
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.result_type(float))


def lever_ratio(arm, f):
    """i = ds/df [-] by forward-mode autodiff (elementwise in f)."""
    f = _as_float(f)
    return jax.jvp(lambda x: stroke_from_travel(arm, x), (f,), (jnp.ones_like(f),))[1]


def lever_ratio_slope(arm, f):
    """di/df [1/m] by nested forward-mode autodiff (elementwise in f)."""
    f = _as_float(f)
    return jax.jvp(lambda x: lever_ratio(arm, x), (f,), (jnp.ones_like(f),))[1]


def equivalent_stiffness(arm, unit, f):
    """Seed 001 eq. 1: k = i^2 k_s + F_s di/df [N/m] at wheel travel f (elementwise).

    unit: HPSUnit (uses its gas force F_s(s) = (p - p_a) A_s, eq. 3, and k_s = dF_s/ds).
    Equal to d(i F_s)/df, the wheel-rate of the gas spring alone. For a unit with
    hydraulic states (``unit.has_state``) F_s = (p_c - p_a) A_s with the cylinder pressure
    at rest (``unit.rest_signals``: oil and gas in equilibrium, the thermal gas at the wall
    temperature; no stops, no friction): the quasi-static (isothermal) rate, not the
    near-adiabatic rate of the road band.
    """
    f = _as_float(f)
    s = stroke_from_travel(arm, f)
    if unit.has_state:
        def spring(x):
            return (unit.rest_signals(x)["cylinder_pressure"] - unit.p_atm) * unit.area
    else:
        spring = unit.gas_force
    f_s, k_s = jax.jvp(spring, (s,), (jnp.ones_like(s),))
    i = lever_ratio(arm, f)
    return i**2 * k_s + f_s * lever_ratio_slope(arm, f)


def equivalent_damping(arm, unit, f, wheel_velocity):
    """Seed 001 eq. 1: c = i^2 c_d [N s/m], c_d = dF_c/ds' (eq. 6) at s' = i f'."""
    f = _as_float(f)
    i = lever_ratio(arm, f)
    sdot = i * wheel_velocity
    c_d = jax.jvp(unit.damping_force, (sdot,), (jnp.ones_like(sdot),))[1]
    return i**2 * c_d


# ------------------------------------------------------------------ paper's formulas
def paper_angles(arm, alpha):
    """(beta, gamma, delta, l_g) of Table 2 / eqs. 2, 5 for our geometry at alpha [rad, m]."""
    px, py = _pin(arm, alpha)
    dx, dy = px - arm.anchor_x, py - arm.anchor_y
    l_g = jnp.sqrt(dx**2 + dy**2)
    a = alpha + arm.crank_phase
    cos_g = (jnp.cos(a) * dx + jnp.sin(a) * dy) / l_g
    return a - 0.5 * jnp.pi, jnp.arccos(jnp.clip(cos_g, -1.0, 1.0)), jnp.arctan2(dy, dx), l_g


def lever_ratio_eq2(arm, alpha):
    """Seed 001 eq. 2 with our geometry's gamma and delta [-]."""
    _, gamma, delta, _ = paper_angles(arm, alpha)
    return (arm.crank_radius / arm.arm_length) * jnp.sin(gamma) / (jnp.cos(delta) * jnp.cos(alpha))


def lever_ratio_slope_eq5(arm, alpha, phase=None):
    """Seed 001 eq. 5 (our reading, module docstring) with our beta and l_g [1/m].

    phase: the constant of the first bracket term; None uses the printed
    alpha_d/2 + alpha0; pass ``pi/2 - crank_phase`` for our geometry's own phase.
    """
    beta, _, _, l_g = paper_angles(arm, alpha)
    c = 0.5 * arm.alpha_bump + arm.alpha_rebound if phase is None else phase
    r, rs = arm.arm_length, arm.crank_radius
    bracket = jnp.sin(c) - (rs / l_g) * jnp.sin(beta) ** 2 * jnp.cos(alpha)
    return (rs / r**2) * bracket / jnp.cos(alpha) ** 3


def kinematics_table(angles_deg, arm=None):
    """Our kinematics against seed 001 eqs. 2 and 5 at arm angles ``angles_deg`` [deg].

    Returns a dict of numpy arrays: alpha_deg, travel [m], stroke [m], i (autodiff),
    i_eq2, di_df (autodiff) [1/m], di_df_eq5 (printed phase), di_df_eq5_own_phase,
    beta_deg, gamma_deg, delta_deg, l_g [m].
    """
    arm = HAN2017_ARM if arm is None else arm
    a_deg = np.atleast_1d(np.asarray(angles_deg, dtype=float))
    out = _table(arm, jnp.asarray(a_deg * _DEG))
    return {"alpha_deg": a_deg} | {k: np.asarray(v, dtype=float) for k, v in out.items()}


@jax.jit
def _table(arm, alpha):
    f = wheel_travel(arm, alpha)
    beta, gamma, delta, l_g = paper_angles(arm, alpha)
    return {
        "travel": f,
        "stroke": stroke_of_angle(arm, alpha),
        "i": lever_ratio(arm, f),
        "i_eq2": lever_ratio_eq2(arm, alpha),
        "di_df": lever_ratio_slope(arm, f),
        "di_df_eq5": lever_ratio_slope_eq5(arm, alpha),
        "di_df_eq5_own_phase": lever_ratio_slope_eq5(arm, alpha, 0.5 * jnp.pi - arm.crank_phase),
        "beta_deg": beta / _DEG,
        "gamma_deg": gamma / _DEG,
        "delta_deg": delta / _DEG,
        "l_g": l_g,
    }


# ------------------------------------------------------------------------ the fit
def stroke_rate_closed_form(arm, alpha):
    """ds/dalpha = -(P - A).P'/L [m/rad] in numpy (closed form, independent of the jax
    code); alpha and the arm's fields broadcast."""
    rs, phi = np.asarray(arm.crank_radius, dtype=float), np.asarray(arm.crank_phase, dtype=float)
    a = np.asarray(alpha) + phi
    px, py = rs * np.cos(a), rs * np.sin(a)
    dx = px - np.asarray(arm.anchor_x, dtype=float)
    dy = py - np.asarray(arm.anchor_y, dtype=float)
    return -(dx * (-rs * np.sin(a)) + dy * (rs * np.cos(a))) / np.hypot(dx, dy)


def _arm_from_phase(phi, t, extended_length):
    """Arm with anchor at the pin height at alpha_j and L(alpha0) = extended_length."""
    rs = t["crank_radius"]
    pjx, pjy = rs * math.cos(t["alpha_static"] + phi), rs * math.sin(t["alpha_static"] + phi)
    p0x, p0y = rs * math.cos(t["alpha_rebound"] + phi), rs * math.sin(t["alpha_rebound"] + phi)
    dx, dy = p0x - pjx, p0y - pjy
    l_j = -dx + math.sqrt(extended_length**2 - dy**2)  # |P0 - (Pj - (l_j, 0))| = L0
    return TrailingArmParams(
        arm_length=t["arm_length"], crank_radius=rs, wheel_diameter=t["wheel_diameter"],
        alpha_rebound=t["alpha_rebound"], alpha_static=t["alpha_static"],
        alpha_bump=t["alpha_bump"], crank_phase=phi, anchor_x=pjx - l_j, anchor_y=pjy)


def _np_residuals(phi, t, extended_length):
    arm = _arm_from_phase(phi, t, extended_length)
    rs, r, phi_ = arm.crank_radius, arm.arm_length, arm.crank_phase

    def length(alpha):
        a = alpha + phi_
        return math.hypot(rs * math.cos(a) - arm.anchor_x, rs * math.sin(a) - arm.anchor_y)

    stroke = length(t["alpha_rebound"]) - length(t["alpha_bump"])
    aj = t["alpha_static"]
    i_j = float(stroke_rate_closed_form(arm, aj)) / (r * math.cos(aj))
    beta_j = aj - (0.5 * t["alpha_bump"] + t["alpha_rebound"])
    i_star = (rs / r) * math.cos(beta_j) / math.cos(aj)
    return np.array([(stroke - t["design_stroke"]) / t["design_stroke"], (i_j - i_star) / i_star])


def fit_anchor_geometry(table=None, extended_length=EXTENDED_LENGTH_ESTIMATE):
    """Least-squares crank phase and hull anchor (module docstring) -> (arm, residuals).

    table: dict like :data:`HAN2017_TABLE2` (default). extended_length: L(alpha0) [m].
    Uses scipy (not differentiable; the result is a preset constant).
    """
    from scipy.optimize import least_squares

    t = dict(HAN2017_TABLE2 if table is None else table)
    check_positive("extended_length", extended_length, "m")
    sol = least_squares(lambda x: _np_residuals(float(x[0]), t, extended_length),
                        x0=[math.pi / 2 + 10.0 * _DEG], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    phi = float(sol.x[0])
    return _arm_from_phase(phi, t, extended_length), _np_residuals(phi, t, extended_length)


HAN2017_ARM = TrailingArmParams(
    arm_length=0.40, crank_radius=0.21, wheel_diameter=0.60,
    alpha_rebound=-28.0 * _DEG, alpha_static=-14.0 * _DEG, alpha_bump=30.0 * _DEG,
    crank_phase=1.695327997731988, anchor_x=-0.4750685662974352,
    anchor_y=0.20849447523030634,
)
"""Seed 001 arm with the fitted anchor (:func:`fit_anchor_geometry`, default estimate)."""


def han2017_arm(**overrides):
    """:data:`HAN2017_ARM` with fields replaced by ``overrides`` (validated on construction)."""
    return dataclasses.replace(HAN2017_ARM, **overrides)
