"""Quarter car with an HPS strut: the 2-DOF model of seed 003, eqs. 15-16.

Coordinates: z_b (body) and z_a (axle) are vertical displacements, **upward positive**,
measured from the static equilibrium on a level road; q is the road height under the
tyre. The strut stroke (compression positive) is s = s_st + z_a - z_b and its rate
s' = z_a' - z_b'. With F_h = strut.force(s, s') the push-apart force of the strut::

    m_b z_b'' =  F_h - m_b g                                             (seed 003 eq. 15)
    m_a z_a'' = -F_h + F_t - m_a g,   F_t = F_t,st + k_t (q - z_a) + c_t (q' - z_a')   (eq. 16)

Seed 003 prints eqs. 15-16 as m_b z_b'' = -F_h and m_a z_a'' = F_h - [k_t(q - z_a) +
c_t(q' - z_a')]: both signs flip together, i.e. the paper's equations are this model in
**downward-positive** coordinates (with F_h the strut force as above); the strut laws
eqs. 4-14 use z_b - z_a with extension positive. We write everything upward-positive.
The paper's equations carry no gravity because Models 1 and 2 are deviation models
about the static position (F_h(0, 0) = 0); for those struts g is switched off
(``strut.uses_gravity = False``) and F_t,st is the static load only in the DLC. For the
physically consistent strut gravity is on and the static stroke s_st solves
F_h(s_st, 0) = m_b g (bisection, then Newton steps that carry the implicit derivative
ds_st/dtheta = -(dF/dtheta)/(dF/ds) into gradients).

Tyre. Seed 003 writes a linear point-contact spring-damper that also pulls; with
``tire_lift_off = True`` (the default) the tyre is unilateral, a Kelvin-Voigt contact
that can only push (the usual penalty form of a wheel that may leave the road, e.g.
Hunt & Crossley 1975 with the damper gated by the force)::

    F_t = softplus(F_t,st + k_t (q - z_a) + c_t (q' - z_a'),  w_F)
    softplus(x, w) = w ln(1 + exp(x/w)),  w_F = ``tire_lift_width`` [N]

so F_t >= 0 always and F_t = F_t,st + k_t(q - z_a) + c_t(q' - z_a') to within
w_F exp(-F/w_F) while the load is well above w_F (at the static load 11.2 kN and
w_F = 100 N: exact to 1e-45). ``tire_lift_off = False`` is seed 003 as written (the
``tire_force`` output may then go negative on rough roads: the wheel would have left
the ground). The road under the tyre is whatever the RoadInput says; for random roads
the contact-patch filter of ``tire_contact_length`` is applied when the road is built
(trackjax.road), not here.

Outputs (``QuarterCar.outputs``): body_acc [m/s^2], axle_acc [m/s^2], tire_force_dyn [N]
(F_t - F_t,st, the DLC numerator of eq. 18), tire_force [N], strut_force [N],
stroke [m] (compression from the strut's reference), stroke_dyn [m] (s - s_st),
stroke_rate [m/s], z_b [m], z_a [m], road [m].
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_choice, check_nonnegative, check_positive
from trackjax.hydraulics.smooth import softplus
from trackjax.hydraulics.strut import ConsistentStrut, Seed003Strut
from trackjax.hydraulics.valve import valve_strut_from
from trackjax.presets import load_preset
from trackjax.protocols import Model, Strut

__all__ = ["QuarterCarParams", "QuarterCarState", "QuarterCar", "static_stroke",
           "quarter_car_preset", "STRUT_KINDS", "CALIBRATED_FIELDS"]

G = 9.81


class QuarterCarState(NamedTuple):
    """z_b, v_b (body), z_a, v_a (axle): displacements [m] and velocities [m/s]."""

    z_b: jax.Array
    v_b: jax.Array
    z_a: jax.Array
    v_a: jax.Array


@params_dataclass
class QuarterCarParams:
    """Quarter-car parameters (SI, scalars).

    body_mass: sprung mass m_b [kg]; axle_mass: unsprung mass m_a [kg];
    tire_stiffness: k_t [N/m]; tire_damping: c_t [N s/m]; gravity: g [m/s^2];
    strut: a Strut (trackjax.protocols; Seed003Strut, ConsistentStrut or HPSUnit of
      trackjax.hydraulics.strut, CalibratedDamperStrut of trackjax.hydraulics.calibrated):
      ``force(stroke, velocity)``, ``uses_gravity``,
      ``linearisation_strokes()`` and, where ``uses_gravity``, ``stroke_max`` (the top of
      the static-stroke bracket).
    tire_contact_length: length l_c of the tyre's contact patch [m] (>= 0; 0 = point
      contact), used by the road builders' enveloping filter (trackjax.road);
    tire_lift_width: smoothing width w_F of the unilateral tyre [N] (> 0);
    tire_lift_off: static flag, True = unilateral tyre (the wheel may leave the road),
      False = seed 003's linear tyre that pulls.
    """

    body_mass: float
    axle_mass: float
    tire_stiffness: float
    tire_damping: float
    strut: Strut
    gravity: float = G
    tire_contact_length: float = 0.0
    tire_lift_width: float = 100.0
    tire_lift_off: bool = static_field(default=True)

    def validate(self):
        check_positive("body_mass", self.body_mass, "kg")
        check_positive("axle_mass", self.axle_mass, "kg")
        check_positive("tire_stiffness", self.tire_stiffness, "N/m")
        check_nonnegative("tire_damping", self.tire_damping, "N s/m")
        check_positive("gravity", self.gravity, "m/s^2")
        check_nonnegative("tire_contact_length", self.tire_contact_length, "m")
        check_positive("tire_lift_width", self.tire_lift_width, "N")
        if not isinstance(self.tire_lift_off, bool):
            raise ValueError(f"tire_lift_off = {self.tire_lift_off!r}; allowed: True or False")
        return self

    def static_load(self):
        """Static tyre load F_s = (m_a + m_b) g [N] (denominator of seed 003 eq. 18)."""
        return (self.body_mass + self.axle_mass) * self.gravity


def static_stroke(strut, load, s_hi=None, n_bisect=60, n_newton=3):
    """Stroke s with strut.force(s, 0) = load [m] (0 for a deviation model).

    Bisection on [0, s_hi] (default ``strut.stroke_max``; no gradient), then ``n_newton``
    Newton steps s <- s - F(s)/F'(s), F(s) = force(s, 0) - load, differentiated as they
    stand. After 60 halvings the bracket (0.17 m / 2^60 = 1.5e-19 m) is below the float64
    spacing of s, so each differentiated step starts at the root (F = 0 to rounding) and
    gives ds/dtheta = -(dF/dtheta)/(dF/ds), the implicit-function derivative.

    Why not trackjax.solvers.newton_implicit: the strut's force is monotone in s on
    [0, stroke_max] but stiff at both ends (the gas law's V -> 0 singularity lies just
    beyond stroke_max, the end stops rise by stop_stiffness over stop_width), so Newton
    from an unbracketed guess can step out of the domain; a bracket that always contains
    the root is the safe start, and a scalar bracket has no analogue for the vehicles'
    coupled balances.
    """
    load = jnp.asarray(load)
    if not jnp.issubdtype(load.dtype, jnp.floating):
        load = load.astype(jnp.result_type(float))
    if not strut.uses_gravity:
        return jnp.zeros_like(load)
    if s_hi is None:
        s_hi = strut.stroke_max
    f = lambda s: strut.force(s, jnp.zeros_like(s)) - load

    def bis(_, ab):
        a, b = ab
        m = 0.5 * (a + b)
        neg = f(m) < 0
        return jnp.where(neg, m, a), jnp.where(neg, b, m)

    lo = jnp.zeros_like(load)
    hi = jnp.zeros_like(lo) + s_hi
    a, b = lax.fori_loop(0, n_bisect, bis, (lo, hi))
    s = lax.stop_gradient(0.5 * (a + b))
    for _ in range(n_newton):
        s = s - f(s) / jax.grad(f)(s)
    return s


class QuarterCar(Model):
    """Model object (DESIGN.md item 4); inputs are a RoadInput(q, qdot) on the half-step grid."""

    # equal to every other instance (it holds no configuration): programs that take the
    # model as a static argument (trackjax.stepsize) are shared
    def __eq__(self, other):
        return type(other) is type(self)

    def __hash__(self):
        return hash(type(self).__name__)

    def prepare(self, params: QuarterCarParams):
        """(params, s_st, g_eff): the static stroke, solved once per run."""
        grav = params.gravity if params.strut.uses_gravity else 0.0
        s_st = static_stroke(params.strut, params.body_mass * grav)
        return params, s_st, grav

    def initial_state(self, params, inputs):
        q0 = jnp.asarray(inputs.q)[0]
        z = jnp.zeros_like(q0) + q0
        return QuarterCarState(z_b=z, v_b=jnp.zeros_like(z), z_a=z, v_a=jnp.zeros_like(z))

    def linearisation_states(self, prepared, y0):
        """States with the strut pressed onto its stops (for trackjax.stepsize).

        The strokes of ``strut.linearisation_strokes()`` (2 smoothing widths past each
        stop; empty for a strut without stops), the body at rest, the axle moved."""
        params, s_st, _ = prepared
        ends = params.strut.linearisation_strokes()
        return {k: y0._replace(z_a=y0.z_b + s - s_st) for k, s in ends.items()}

    def _forces(self, params, y, u, s_st, grav):
        stroke = s_st + y.z_a - y.z_b
        rate = y.v_a - y.v_b
        f_h = params.strut.force(stroke, rate)
        f_lin = params.tire_stiffness * (u.q - y.z_a) + params.tire_damping * (u.qdot - y.v_a)
        if params.tire_lift_off:
            f_st = params.static_load()
            f_t_dyn = softplus(f_st + f_lin, params.tire_lift_width) - f_st
        else:
            f_t_dyn = f_lin
        f_t = (params.body_mass + params.axle_mass) * grav + f_t_dyn
        a_b = (f_h - params.body_mass * grav) / params.body_mass
        a_a = (-f_h + f_t - params.axle_mass * grav) / params.axle_mass
        return stroke, rate, f_h, f_t_dyn, a_b, a_a

    def vector_field(self, t, y, args):
        (params, s_st, grav), u = args
        *_, a_b, a_a = self._forces(params, y, u, s_st, grav)
        return QuarterCarState(z_b=y.v_b, v_b=a_b, z_a=y.v_a, v_a=a_a)

    def outputs(self, prepared, y, u):
        params, s_st, grav = prepared
        stroke, rate, f_h, f_t_dyn, a_b, a_a = self._forces(params, y, u, s_st, grav)
        return {
            "body_acc": a_b,
            "axle_acc": a_a,
            "tire_force_dyn": f_t_dyn,
            "tire_force": params.static_load() + f_t_dyn,
            "strut_force": f_h,
            "stroke": stroke,
            "stroke_dyn": stroke - s_st,
            "stroke_rate": rate,
            "z_b": y.z_b,
            "z_a": y.z_a,
            "road": u.q,
        }


STRUT_KINDS = ("model1", "model2", "consistent", "consistent3", "valve", "calibrated")
CALIBRATED_FIELDS = ("spring_stiffness", "damping_scale")


def quarter_car_preset(name: str = "seed003_truck", strut: str = "model1", calibrated=None,
                       **overrides):
    """Validated QuarterCarParams from a preset.

    strut: "model1" / "model2" (seed 003 eqs. 12 / 14 as written), "consistent" (the
    physically consistent strut, two-chamber topology) or "consistent3" (with the
    rod orifice A12, Model 2's topology) or "valve" (the two-chamber consistent strut with
    its orifice replaced by a nonparametric valve: trackjax.hydraulics.valve.ValveStrut,
    ``valve_segments`` segments per direction (default 8), slopes the secants of the
    orifice law) or "calibrated" (a coil spring + a calibrated damper,
    trackjax.hydraulics.calibrated.CalibratedDamperStrut: ``calibrated`` is a
    trackjax.identify.export.Calibration, e.g. ``load_calibration(path)``; from a file,
    trackjax.identify.export.calibrated_quarter_car(name, path) does both; the coil spring
    ``spring_stiffness`` [N/m] and ``damping_scale`` [-] come from the preset's [strut]
    table where it has them (its other entries describe the other strut kinds), else from
    ``overrides``; damping_scale defaults to 1). ``overrides`` replace vehicle fields
    (body_mass, axle_mass, tire_stiffness, tire_damping) or strut fields by name.
    """
    check_choice("strut", strut, STRUT_KINDS)
    overrides = dict(overrides)
    segments = overrides.pop("valve_segments", 8)
    if strut != "valve" and segments != 8:
        raise ValueError(f"valve_segments = {segments!r} is only for strut = 'valve'")
    if (strut == "calibrated") != (calibrated is not None):
        raise ValueError(f"calibrated = {type(calibrated).__name__} with strut = {strut!r}; "
                         "allowed: a Calibration (trackjax.identify.export.load_calibration) "
                         "exactly when strut = 'calibrated'")
    data = load_preset(name)
    veh = dict(data["vehicle"])
    st = dict(data["strut"])
    vehicle_fields = {"body_mass", "axle_mass", "tire_stiffness", "tire_damping", "gravity",
                      "tire_contact_length", "tire_lift_width", "tire_lift_off"}
    strut_overrides: dict = {}
    s: Strut
    for key, val in overrides.items():
        (veh if key in vehicle_fields else strut_overrides)[key] = val
    if strut == "calibrated":
        # duck-typed (Calibration.strut): the vehicles layer does not import identify/
        # (identify's rigs import this module; tests/test_architecture.py forbids cycles)
        if not callable(getattr(calibrated, "strut", None)):
            raise ValueError(f"calibrated = {calibrated!r}; allowed: a trackjax.identify.export."
                             "Calibration (load_calibration(path)); for a path use "
                             "trackjax.identify.export.calibrated_quarter_car(name, path)")
        kw = {k: st[k] for k in CALIBRATED_FIELDS if k in st} | strut_overrides
        unknown = set(kw) - set(CALIBRATED_FIELDS)
        if unknown:
            raise ValueError(f"unknown calibrated strut fields {sorted(unknown)}; allowed: "
                             f"{list(CALIBRATED_FIELDS)}")
        if "spring_stiffness" not in kw:
            raise ValueError(f"spring_stiffness: preset {name!r} has no [strut] spring_stiffness;"
                             " allowed: pass spring_stiffness=... [N/m] (> 0), or a preset with "
                             "one (e.g. fsae_quarter_car)")
        return QuarterCarParams(strut=calibrated.strut(**kw), **veh)
    if strut in ("model1", "model2"):
        st.update(strut_overrides)
        allowed = {f.name for f in dataclasses.fields(Seed003Strut)}
        unknown = set(st) - allowed
        if unknown:
            raise ValueError(f"unknown strut fields {sorted(unknown)}; allowed: {sorted(allowed)}")
        s = Seed003Strut(**st, model=1 if strut == "model1" else 2)
    else:
        # the [consistent] table carries its own stops; the seed-003-only fields stay out
        seed003_only = {"a3", "stop_bump", "stop_rebound", "stop_stiffness", "stop_damping",
                        "stop_width"}
        cons = dict(data.get("consistent", {}))
        cons.update({k: v for k, v in st.items() if k not in seed003_only})
        cons.update(strut_overrides)
        allowed = {f.name for f in dataclasses.fields(ConsistentStrut)}
        unknown = set(cons) - allowed
        if unknown:
            raise ValueError(f"unknown strut fields {sorted(unknown)}; allowed: {sorted(allowed)}")
        s = ConsistentStrut(**cons, rod_orifice=(strut == "consistent3"))
        if strut == "valve":
            s = valve_strut_from(s, segments)
    return QuarterCarParams(strut=s, **veh)
