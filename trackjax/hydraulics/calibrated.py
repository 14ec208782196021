"""A coil-over strut whose damper is a calibrated rig model: design with identified data.

``CalibratedDamperStrut`` (a trackjax.protocols.Strut for the quarter car) puts a linear
coil spring in parallel with the quasi-static force law of a calibrated strut rig
(trackjax.identify.rig GasDamperRig / HanUnitRig, ``rig.quasi_static_force(theta, x, v)``:
gas force + valve or tube law + steady friction curves + end stop + discovered term, the
sensor delay and the dynamic effects dropped; the calibration file lists them,
trackjax.identify.export). Conventions of trackjax.hydraulics.strut: stroke s compression
positive [m], v = ds/dt, force push-apart positive [N].

Model (a deviation model about the static equilibrium, like seed 003's struts and the rig
strut of identify/rig.py: ``uses_gravity = False``)::

    F(s, v) = k s + [F_d0(x_r + s) - F_d0(x_r)] + lambda [F_d(x_r + s, v) - F_d0(x_r + s)]
    F_d(x, v) = rig.quasi_static_force(theta, x, v),   F_d0(x) = F_d(x, 0)

with s the stroke from the static position, x_r = ``x_ref`` the stroke in the record's
coordinates at which the car sits at rest (by default the record's mean stroke: the
damper is mounted so that the car's ride height falls where it was measured), k the coil
spring's rate [N/m] and lambda = ``damping_scale`` [-] a scale of the velocity-dependent
(dissipative) part F_d - F_d0 (valve or tube law, friction, the v-dependent discovered
terms; all zero at v = 0), lambda = 1 being the calibrated damper. The elastic part of
the damper (the gas spring, an end stop, x-only discovered terms) stays as calibrated and
adds its stiffness dF_d0/dx to k. The static load is carried by the spring's preload (the
perch of a coil-over is set for ride height), so F(0, 0) = 0 and the quarter car runs
without gravity (trackjax.vehicles.quarter_car, ``static_stroke`` = 0).

Gas geometry. ``a2`` (the gas law's area: rod area of a gas damper, piston area of the
seed-001 unit) [m^2] and ``v0`` (gas volume at s = 0) [m^3] are what
trackjax.metrics.vehicles.usable_stroke reads (usable stroke v0/a2: the compression from
the static position at which the calibrated gas volume would vanish, as for the
consistent strut); trackjax.identify.export computes them from the calibration.

Parameters as pytree leaves: ``theta`` is a NamedTuple of the calibrated values (one
class per tuple of names, ``parameter_tuple``), so ``trackjax.replace(params,
{"strut.theta.c_reb": x})`` and design paths work, and ``jax.vmap`` runs a stack of struts
drawn from the calibration's covariance. The rig is static configuration (``law``; equal
only to itself, so one loaded calibration is one compiled program).
"""

from __future__ import annotations

import functools
import keyword
from collections import namedtuple
from typing import Any

import jax.numpy as jnp

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_finite, check_positive

__all__ = ["CalibratedDamperStrut", "parameter_tuple", "calibrated_strut"]


@functools.lru_cache(maxsize=64)
def _tuple_class(names: tuple[str, ...]):
    return namedtuple("CalibratedTheta", names)


def parameter_tuple(theta: dict) -> Any:
    """The calibrated parameters {name: value} as a NamedTuple (pytree leaves, fields in
    the given order). One class per tuple of names, so struts from the same calibration
    share a tree structure (stack and vmap them). ValueError for a name that is not a
    Python identifier or starts with an underscore."""
    names = tuple(theta)
    for n in names:
        if not (isinstance(n, str) and n.isidentifier() and not keyword.iskeyword(n)
                and not n.startswith("_")):
            raise ValueError(f"calibrated parameter name {n!r}; allowed: identifiers without "
                             "a leading underscore")
    return _tuple_class(names)(*(theta[n] for n in names))


@params_dataclass
class CalibratedDamperStrut:
    """Coil spring + calibrated damper (module doc). Fields (SI):

    spring_stiffness: coil-spring rate k [N/m] (> 0)
    theta: NamedTuple of every parameter of the calibrated rig (``parameter_tuple``)
    damping_scale: lambda, scale of the velocity-dependent damper force [-] (> 0)
    x_ref: stroke of the record's coordinates at the static position [m]
    v0: gas volume at s = 0 [m^3]; a2: gas-law area [m^2] (usable stroke v0/a2)
    law: the calibrated rig (static): has ``quasi_static_force(theta: dict, x, v)`` and
      ``effects``; a rig with the end_stop effect also ``stop_width`` [m]
    """

    spring_stiffness: float
    theta: Any
    damping_scale: float = 1.0
    x_ref: float = 0.0
    v0: float = 1.0
    a2: float = 1.0
    law: Any = static_field(default=None)

    uses_gravity = False  # deviation model about the static position (module doc)
    stroke_max = 1.0  # the static-stroke bracket of quarter_car.static_stroke (unused)

    def validate(self):
        check_positive("strut.spring_stiffness", self.spring_stiffness, "N/m")
        check_positive("strut.damping_scale", self.damping_scale)
        check_finite("strut.x_ref", self.x_ref)
        check_positive("strut.v0", self.v0, "m^3")
        check_positive("strut.a2", self.a2, "m^2")
        if not callable(getattr(self.law, "quasi_static_force", None)):
            raise ValueError(f"strut.law = {type(self.law).__name__}; allowed: a calibrated "
                             "strut rig with quasi_static_force(theta, x, v) "
                             "(trackjax.identify.rig GasDamperRig, HanUnitRig)")
        for name, value in self.theta._asdict().items():
            check_finite(f"strut.theta.{name}", value)
        return self

    def damper_force(self, x, v):
        """F_d(x, v) of the calibrated rig at the record's stroke x [m] and rate v [N]."""
        return self.law.quasi_static_force(self.theta._asdict(), x, v)

    def force(self, stroke, velocity):
        x = self.x_ref + stroke
        elastic = self.damper_force(x, jnp.zeros_like(velocity + x))
        at_rest = self.damper_force(self.x_ref + jnp.zeros_like(x), jnp.zeros_like(x))
        dissipative = self.damper_force(x, velocity) - elastic
        return (self.spring_stiffness * stroke + elastic - at_rest
                + self.damping_scale * dissipative)

    def linearisation_strokes(self) -> dict:
        """Strokes 2 smoothing widths past the calibrated bump stop (end_stop effect) [m],
        where trackjax.stepsize linearises besides the static equilibrium; {} without one
        (the coil-over itself has no stops here)."""
        if "end_stop" not in tuple(getattr(self.law, "effects", ())):
            return {}
        x_stop = float(self.theta._asdict()["x_stop"])
        return {"bump stop": x_stop - float(self.x_ref) + 2 * float(self.law.stop_width)}


def calibrated_strut(law, theta: dict, spring_stiffness, *, x_ref=0.0, v0, a2,
                     damping_scale=1.0) -> CalibratedDamperStrut:
    """A validated CalibratedDamperStrut from a rig ``law`` and its parameters {name: value}
    (SI; see the class). trackjax.identify.export.calibrated_strut_of builds one from a
    calibration file's contents (x_ref, v0, a2 from the calibration)."""
    return CalibratedDamperStrut(spring_stiffness=spring_stiffness, theta=parameter_tuple(theta),
                                 damping_scale=damping_scale, x_ref=x_ref, v0=v0, a2=a2, law=law)
