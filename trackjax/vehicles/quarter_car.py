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

The tyre is the linear point-contact spring-damper of seed 003 (no lift-off; the
``tire_force`` output may therefore go negative on very rough roads: check
``min_tire_force`` before trusting DLC > 1/3).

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

from trackjax._validate import check_nonnegative, check_positive

__all__ = ["QuarterCarParams", "QuarterCarState", "QuarterCar", "static_stroke",
           "quarter_car_preset", "STRUT_KINDS"]

G = 9.81


class QuarterCarState(NamedTuple):
    """z_b, v_b (body), z_a, v_a (axle): displacements [m] and velocities [m/s]."""

    z_b: jax.Array
    v_b: jax.Array
    z_a: jax.Array
    v_a: jax.Array


@dataclasses.dataclass(frozen=True)
class QuarterCarParams:
    """Quarter-car parameters (SI, scalars).

    body_mass: sprung mass m_b [kg]; axle_mass: unsprung mass m_a [kg];
    tire_stiffness: k_t [N/m]; tire_damping: c_t [N s/m]; gravity: g [m/s^2];
    strut: a strut pytree from trackjax.hydraulics.strut (Seed003Strut, ConsistentStrut,
    HPSUnit) with a ``force(stroke, velocity)`` method.
    """

    body_mass: float
    axle_mass: float
    tire_stiffness: float
    tire_damping: float
    strut: object
    gravity: float = G

    def validate(self):
        check_positive("body_mass", self.body_mass, "kg")
        check_positive("axle_mass", self.axle_mass, "kg")
        check_positive("tire_stiffness", self.tire_stiffness, "N/m")
        check_nonnegative("tire_damping", self.tire_damping, "N s/m")
        check_positive("gravity", self.gravity, "m/s^2")
        self.strut.validate()
        return self

    def static_load(self):
        """Static tyre load F_s = (m_a + m_b) g [N] (denominator of seed 003 eq. 18)."""
        return (self.body_mass + self.axle_mass) * self.gravity


jax.tree_util.register_dataclass(
    QuarterCarParams,
    data_fields=["body_mass", "axle_mass", "tire_stiffness", "tire_damping", "strut", "gravity"],
    meta_fields=[],
)


def static_stroke(strut, load, s_hi=None, n_bisect=60, n_newton=3):
    """Stroke s with strut.force(s, 0) = load.

    Bisection on [0, s_hi] (no gradient), then ``n_newton`` Newton steps, which give the
    implicit-function derivative of s with respect to every parameter.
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


class QuarterCar:
    """Model object (DESIGN.md item 4); inputs are a RoadInput(q, qdot) on the half-step grid."""

    def prepare(self, params: QuarterCarParams):
        """(params, s_st, g_eff): the static stroke, solved once per run."""
        grav = params.gravity if params.strut.uses_gravity else 0.0
        s_st = static_stroke(params.strut, params.body_mass * grav)
        return params, s_st, grav

    def initial_state(self, params, inputs):
        q0 = jnp.asarray(inputs.q)[0]
        z = jnp.zeros_like(q0) + q0
        return QuarterCarState(z_b=z, v_b=jnp.zeros_like(z), z_a=z, v_a=jnp.zeros_like(z))

    def _forces(self, params, y, u, s_st, grav):
        stroke = s_st + y.z_a - y.z_b
        rate = y.v_a - y.v_b
        f_h = params.strut.force(stroke, rate)
        f_t_dyn = params.tire_stiffness * (u.q - y.z_a) + params.tire_damping * (u.qdot - y.v_a)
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


STRUT_KINDS = ("model1", "model2", "consistent", "consistent3")


def quarter_car_preset(name: str = "seed003_truck", strut: str = "model1", **overrides):
    """Validated QuarterCarParams from a preset.

    strut: "model1" / "model2" (seed 003 eqs. 12 / 14 as written), "consistent" (the
    physically consistent strut, two-chamber topology) or "consistent3" (with the
    rod orifice A12, Model 2's topology). ``overrides`` replace vehicle fields
    (body_mass, axle_mass, tire_stiffness, tire_damping) or strut fields by name.
    """
    from trackjax._validate import check_choice
    from trackjax.hydraulics.strut import ConsistentStrut, Seed003Strut
    from trackjax.presets import load_preset

    check_choice("strut", strut, STRUT_KINDS)
    data = load_preset(name)
    veh = dict(data["vehicle"])
    st = dict(data["strut"])
    vehicle_fields = {"body_mass", "axle_mass", "tire_stiffness", "tire_damping", "gravity"}
    for key, val in overrides.items():
        (veh if key in vehicle_fields else st)[key] = val
    if strut in ("model1", "model2"):
        allowed = {f.name for f in dataclasses.fields(Seed003Strut)}
        unknown = set(st) - allowed
        if unknown:
            raise ValueError(f"unknown strut fields {sorted(unknown)}; allowed: {sorted(allowed)}")
        s = Seed003Strut(**st, model=1 if strut == "model1" else 2)
    else:
        cons = dict(data.get("consistent", {}))
        cons.update({k: v for k, v in st.items() if k != "a3"})
        allowed = {f.name for f in dataclasses.fields(ConsistentStrut)}
        unknown = set(cons) - allowed
        if unknown:
            raise ValueError(f"unknown strut fields {sorted(unknown)}; allowed: {sorted(allowed)}")
        s = ConsistentStrut(**cons, rod_orifice=(strut == "consistent3"))
    return QuarterCarParams(strut=s, **veh).validate()
