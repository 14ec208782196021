"""Tracked platform with bounce, pitch and roll on two tracks of N road wheels (seed 002).

Generalises :mod:`trackjax.vehicles.inplane` to two sides and shares its components:
the wheel-track-ground contact, track tension and loop length of track.py, the trailing
arm of kinematics.py (through suspension.py), the station layout of stations.py and the
static-equilibrium solver of trackjax.solvers.
With identical sides and a symmetric road it reduces to the in-plane model with
``sides = 2`` (tests/test_platform.py checks bounce and pitch agree to 1e-9).

DOFs: hull bounce z (CG, up), pitch theta (nose up), roll phi (left side up) [m, rad,
small angles: the hull point at (x, y) moves z + x theta + y phi], wheel displacements
w[s, i] (s = 0 left, 1 right; i = 0 front .. N-1), and one friction (hysteresis) state
h[s, i] per suspension element (identically 0 on torsion-bar axles: AxleSet). Stations x_i are from
the CG, forward positive; the tracks run at y = +b/2 (left) and -b/2 (right), b the track
gauge. Travel f = w - z - x theta - y phi (hull frame, up). Equations (g gravity, F_s the
element's wheel force incl. an axle's damper, Q the track force)::

    m_s z''      = sum_{s,i} (F_s - Q) - m_s g
    I_y theta''  = sum_{s,i} x_i (F_s - Q)
    I_x phi''    = sum_{s,i} y_s (F_s - Q)
    m_u w''      = -F_s + F_c + Q - m_u g
    h'           = hysteresis_rate(f, f', h)                 (suspension.py (b))
    F_s          = spring (bar or pack, suspension.py (a), (b)) + damper (c) of the axle
    F_c = contact_force(q - w, q' - w')                      (track.py (a))
    Q[s] = -T_s dL_s/df[s],  T_s = tension(L_s - L_st,s, L_s')  (track.py (b), per side)

Static equilibrium (``prepare``): z, theta, phi, w solve the 3 + 2N balances on level
ground with h = 0 and T = T0 (defines L_st per side; trackjax.solvers.newton_implicit:
Newton under stop_gradient, then one differentiable step). ``initial_state`` re-solves
on the road heights at t = 0. Approximations: those of inplane.py (small angles, fixed
stations, vertical wheel points) plus: principal hull axes (no products of inertia), CG
on the centre line, no track jumping span, friction state starts at zero (the backbone
carries the load).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import params_dataclass
from trackjax._validate import check_choice, check_positive
from trackjax.presets import load_preset, parameter_table
from trackjax.protocols import Model
from trackjax.road import RoadInput, wheel_inputs
from trackjax.solvers import newton_implicit
from trackjax.vehicles import track as trk
from trackjax.vehicles.stations import check_stations, station_offsets
from trackjax.vehicles.suspension import (
    DEG,
    RotaryArm,
    SpringPack,
    TorsionBar,
    WheelDamper,
    pack_stiffness_for_frequency,
)

__all__ = [
    "PlatformParams",
    "PlatformState",
    "PlatformStatic",
    "PlatformModel",
    "platform_inputs",
    "wheel_envelope",
    "platform_preset",
    "AxleSet",
    "PLATFORM_CONFIGS",
]

G = 9.81
PLATFORM_CONFIGS = ("basic", "first_modernised", "second_modernised")
_SPRINGS = (TorsionBar, SpringPack)


@params_dataclass
class AxleSet:
    """The N axles' suspension elements stacked into arrays (one element per axle, the same
    on both sides), so that the physics is written once over the wheel axis and every
    choice of elements has one pytree structure (one compilation; DESIGN.md item 11).

    spring: SpringPack with (N,) array fields and n_springs = 1 (pack totals; a torsion
      bar is a pack with zero friction, whose friction state stays exactly 0);
    damper: WheelDamper with (N,) array fields; damper_on: (N,) 1.0 where the axle has a
      damper, else 0.0; is_pack: (N,) 1.0 for spring-pack axles (bookkeeping only).
    Build it with :meth:`from_elements`.
    """

    spring: SpringPack
    damper: WheelDamper
    damper_on: jax.Array
    is_pack: jax.Array

    @classmethod
    def from_elements(cls, springs, dampers):
        """springs: tuple of N TorsionBar / SpringPack; dampers: N WheelDamper or None."""
        if not isinstance(springs, tuple) or not isinstance(dampers, tuple) or (
                len(springs) != len(dampers)):
            raise ValueError(f"springs ({springs!r}) and dampers ({dampers!r}); allowed: two "
                             "tuples of equal length (one entry per axle)")
        for name, seq, kinds in (("springs", springs, _SPRINGS),
                                 ("dampers", dampers, (WheelDamper, type(None)))):
            for i, el in enumerate(seq):
                if not isinstance(el, kinds):
                    allowed = " or ".join(k.__name__ for k in kinds)
                    raise ValueError(f"{name}[{i}] is a {type(el).__name__}; allowed: {allowed}")
        ref = next((d for d in dampers if d is not None), WheelDamper(1.0, 0.0, 1.0))
        stack = lambda vals: jnp.asarray(np.asarray(vals, dtype=float))
        pack = [isinstance(s, SpringPack) for s in springs]
        spring = SpringPack(
            spring_stiffness=stack([s.total_stiffness for s in springs]),
            spring_friction=stack([s.friction_torque if k else 0.0
                                   for s, k in zip(springs, pack, strict=True)]),
            transition_angle=stack([s.transition_angle if k else 1.0
                                    for s, k in zip(springs, pack, strict=True)]),
            rate_width=stack([s.rate_width if k else 1.0
                              for s, k in zip(springs, pack, strict=True)]),
            arm=RotaryArm(*(stack([getattr(s.arm, f) for s in springs]) for f in
                            ("arm_length", "alpha_rebound", "alpha_bump"))),
            free_angle=stack([s.unloaded_angle for s in springs]), n_springs=1)
        damper = WheelDamper(*(stack([getattr(ref if d is None else d, f.name) for d in dampers])
                               for f in dataclasses.fields(WheelDamper)))
        return cls(spring=spring, damper=damper,
                   damper_on=stack([d is not None for d in dampers]), is_pack=stack(pack))

    @property
    def n_axles(self) -> int:
        return int(np.shape(self.damper_on)[0])

    def kinds(self):
        return tuple("pack" if v > 0.5 else "bar" for v in np.asarray(self.is_pack))

    def validate(self):
        """Shapes only: the spring pack, its arm and the damper validate their own values
        (elementwise) when they are built."""
        n = self.n_axles
        leaves = jax.tree_util.tree_leaves(self)
        if any(np.shape(v) != (n,) for v in leaves):
            raise ValueError(f"axles: every field must have shape ({n},) (one value per axle)")
        return self

    def forces(self, f, fdot, h):
        """Wheel forces and friction-state rates, shapes of f (..., N)."""
        force = self.spring.wheel_force(f, fdot, h) + self.damper_on * self.damper.wheel_force(
            f, fdot)
        return force, self.spring.hysteresis_rate(f, fdot, h)

    def travel_guess(self, load):
        return self.spring.travel_guess(load)


@params_dataclass
class PlatformParams:
    """Two-track platform (SI). Per-wheel quantities are for one road wheel.

    sprung_mass: hull mass m_s [kg]; pitch_inertia: I_y [kg m^2]; roll_inertia: I_x
    [kg m^2] (about the CG); unsprung_mass: m_u per road wheel [kg];
    stations: x_i of the road wheels from the CG, forward positive, strictly decreasing
      [m], shape (N,); track_gauge: b, lateral distance of the track centre lines [m];
    axles: AxleSet, the suspension element (+ damper) of each axle, both sides
      (``AxleSet.from_elements(springs, dampers)``);
    contact: track.ContactParams (per wheel); track: track.TrackParams (each side) or None;
    gravity: g [m/s^2].
    """

    sprung_mass: float
    pitch_inertia: float
    roll_inertia: float
    unsprung_mass: float
    stations: jax.Array
    track_gauge: float
    axles: AxleSet
    contact: trk.ContactParams
    track: trk.TrackParams | None = None
    gravity: float = G

    @property
    def n_wheels(self) -> int:
        return int(np.shape(self.stations)[0])

    def validate(self):
        check_positive("sprung_mass", self.sprung_mass, "kg")
        check_positive("pitch_inertia", self.pitch_inertia, "kg m^2")
        check_positive("roll_inertia", self.roll_inertia, "kg m^2")
        check_positive("unsprung_mass", self.unsprung_mass, "kg")
        check_positive("track_gauge", self.track_gauge, "m")
        check_positive("gravity", self.gravity, "m/s^2")
        check_stations(self.stations)
        if self.axles.n_axles != self.n_wheels:
            raise ValueError(f"axles has {self.axles.n_axles} entries; allowed: "
                             f"{self.n_wheels} (one per station)")
        return self


class PlatformState(NamedTuple):
    """z, vz [m, m/s]; theta, vtheta, phi, vphi [rad, rad/s] (scalars); w, vw [m, m/s] and
    h (hysteresis state, [N m] for a spring pack), shape (2, N): side (left, right) x axle."""

    z: jax.Array
    vz: jax.Array
    theta: jax.Array
    vtheta: jax.Array
    phi: jax.Array
    vphi: jax.Array
    w: jax.Array
    vw: jax.Array
    h: jax.Array


class PlatformStatic(NamedTuple):
    """Level-ground static equilibrium: z, theta, phi; w, travel, wheel_load,
    suspension_force (2, N) [m, N]; loop_length L_st (2,) [m]; tension T0 (2,) [N]."""

    z: jax.Array
    theta: jax.Array
    phi: jax.Array
    w: jax.Array
    travel: jax.Array
    wheel_load: jax.Array
    suspension_force: jax.Array
    loop_length: jax.Array
    tension: jax.Array


class PlatformPrepared(NamedTuple):
    params: PlatformParams
    static: PlatformStatic


def _lateral(p):
    b = 0.5 * p.track_gauge
    return jnp.stack([b, -b])[:, None] * jnp.ones((1, p.n_wheels))


def _loads(p, y, q, qd, l_st, t_fixed=None):
    x, yl = p.stations, _lateral(p)
    f = y.w - y.z - (x * y.theta)[None, :] - yl * y.phi
    fd = y.vw - y.vz - (x * y.vtheta)[None, :] - yl * y.vphi
    fs, dh = p.axles.forces(f, fd, y.h)
    delta = q - y.w
    fc = trk.contact_force(p.contact, delta, qd - y.vw)
    if p.track is None:
        t, qf, length = None, jnp.zeros_like(f), None
    else:
        length, grad = jax.vmap(lambda ff: trk.loop_length_gradient(p.track, x, ff))(f)
        if t_fixed is None:
            t = trk.tension(p.track, length - l_st, jnp.sum(grad * fd, axis=1))
        else:
            t = t_fixed * jnp.ones(2, dtype=f.dtype)
        qf = -t[:, None] * grad
    net = fs - qf
    return dict(f=f, fd=fd, fs=fs, dh=dh, delta=delta, fc=fc, t=t, qf=qf, length=length,
                hull_force=jnp.sum(net) - p.sprung_mass * p.gravity,
                pitch_moment=jnp.sum(x[None, :] * net), roll_moment=jnp.sum(yl * net),
                wheel_force=-fs + fc + qf - p.unsprung_mass * p.gravity)


def _at_rest(p, x):
    n = p.n_wheels
    zero = jnp.zeros_like(x[0])
    w = x[3:].reshape(2, n)
    return PlatformState(z=x[0], vz=zero, theta=x[1], vtheta=zero, phi=x[2], vphi=zero,
                         w=w, vw=jnp.zeros_like(w), h=jnp.zeros_like(w))


def _residual(p, x, q, l_st, t_fixed):
    ld = _loads(p, _at_rest(p, x), q, jnp.zeros_like(q), l_st, t_fixed)
    return jnp.concatenate([jnp.stack([ld["hull_force"], ld["pitch_moment"], ld["roll_moment"]]),
                            ld["wheel_force"].reshape(-1)])


def _solve_static(p, q, x0, l_st, t_fixed, n_steps):
    """x = (z, theta, phi, w) at rest on road heights q (trackjax.solvers.newton_implicit)."""
    return newton_implicit(lambda pp, xx: _residual(pp, xx, q, l_st, t_fixed), p, x0, n_steps)


def _guess(p, q):
    n = p.n_wheels
    load = p.sprung_mass * p.gravity / (2 * n)
    f0 = p.axles.travel_guess(load)
    w = q - (load + p.unsprung_mass * p.gravity) / p.contact.pad_stiffness
    r = jnp.mean(w, axis=0) - f0
    x = p.stations
    xm, rm = jnp.mean(x), jnp.mean(r)
    theta = jnp.sum((x - xm) * (r - rm)) / jnp.sum((x - xm) ** 2)
    return jnp.concatenate([jnp.stack([rm - theta * xm, theta, jnp.zeros_like(theta)]),
                            w.reshape(-1)])


class PlatformModel(Model):
    """Model object (DESIGN.md item 4); inputs: RoadInput(q, qdot), each (2N+1, 2, n)."""

    def __init__(self, n_newton: int = 30, n_start: int = 8):
        self.n_newton = int(n_newton)
        self.n_start = int(n_start)

    # equal by configuration (it holds no state): compiled programs that take the model as
    # a static argument (trackjax.stepsize) are shared by equal instances
    def __eq__(self, other):
        return type(other) is type(self) and (self.n_newton, self.n_start) == (
            other.n_newton, other.n_start)

    def __hash__(self):
        return hash((type(self).__name__, self.n_newton, self.n_start))

    def prepare(self, params: PlatformParams) -> PlatformPrepared:
        p = params
        dtype = jnp.asarray(p.stations).dtype
        t0 = None if p.track is None else trk.static_tension(p.track)
        q = jnp.zeros((2, p.n_wheels), dtype=dtype)
        x = _solve_static(p, q, _guess(p, q), 0.0, t0, self.n_newton)
        y = _at_rest(p, x)
        ld = _loads(p, y, q, q, 0.0, t0)
        zero2 = jnp.zeros(2, dtype=dtype)
        l_st = zero2 if p.track is None else ld["length"]
        tens = zero2 if p.track is None else ld["t"]
        static = PlatformStatic(z=y.z, theta=y.theta, phi=y.phi, w=y.w, travel=ld["f"],
                                wheel_load=ld["fc"], suspension_force=ld["fs"],
                                loop_length=l_st, tension=tens)
        return PlatformPrepared(p, static)

    def initial_state(self, params, inputs):
        p, st = self.prepare(params)
        q = jnp.asarray(inputs.q)[0] + jnp.zeros_like(st.w)
        x0 = jnp.concatenate([jnp.stack([st.z + jnp.mean(q), st.theta, st.phi]),
                              (st.w + q).reshape(-1)])
        return _at_rest(p, _solve_static(p, q, x0, st.loop_length, None, self.n_start))

    def _evaluate(self, prep, y, u):
        p, st = prep
        ld = _loads(p, y, u.q, u.qdot, st.loop_length)
        acc = (ld["hull_force"] / p.sprung_mass, ld["pitch_moment"] / p.pitch_inertia,
               ld["roll_moment"] / p.roll_inertia, ld["wheel_force"] / p.unsprung_mass)
        return ld, acc

    def vector_field(self, t, y, args):
        prep, u = args
        ld, (az, ath, aph, aw) = self._evaluate(prep, y, u)
        return PlatformState(z=y.vz, vz=az, theta=y.vtheta, vtheta=ath, phi=y.vphi, vphi=aph,
                             w=y.vw, vw=aw, h=ld["dh"])

    def outputs(self, prep, y, u):
        """hull_acc [m/s^2] (vertical, CG), pitch_acc, roll_acc [rad/s^2]; pitch, roll [rad];
        pitch_rate, roll_rate [rad/s]; z [m]; (2, N): travel [m], wheel_force (pad, static +
        dynamic) [N], suspension_force [N], hysteresis h [N m], road [m];
        tension (2,) [N] with a track."""
        p, st = prep
        ld, (az, ath, aph, _) = self._evaluate(prep, y, u)
        out = {"hull_acc": az, "pitch_acc": ath, "roll_acc": aph, "pitch": y.theta,
               "roll": y.phi, "pitch_rate": y.vtheta, "roll_rate": y.vphi, "z": y.z,
               "travel": ld["f"], "wheel_force": ld["fc"], "suspension_force": ld["fs"],
               "hysteresis": y.h, "road": u.q}
        if p.track is not None:
            out["tension"] = ld["t"]
        return out


# ----------------------------------------------------------------------- inputs
def wheel_envelope(z, dx, radius):
    """Centre path of a rigid disc of ``radius`` [m] rolling on profile z [m] (spacing dx),
    minus the radius: q(x) = max_|u|<=r [z(x+u) + sqrt(r^2 - u^2)] - r. numpy (inputs)."""
    z = np.asarray(z, dtype=float)
    k = int(np.floor(radius / dx))
    u = dx * np.arange(-k, k + 1)
    lift = np.sqrt(np.maximum(radius**2 - u**2, 0.0)) - radius
    pad = np.concatenate([np.full(k, z[0]), z, np.full(k, z[-1])])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * k + 1)
    return np.max(win + lift[None, :], axis=1)


def platform_inputs(params, z_left, z_right, dx, speed, dt, n_steps, x_start=None):
    """RoadInput (2N+1, 2, N): left and right profiles [m] on x_k = k dx, delayed by
    station (offsets stations[0] - stations[i]); see road.wheel_inputs."""
    offs = station_offsets(params.stations)
    sides = [wheel_inputs(jnp.asarray(zz), dx, speed, dt, n_steps, offsets=offs, x_start=x_start)
             for zz in (z_left, z_right)]
    return RoadInput(q=jnp.stack([s.q for s in sides], axis=1),
                     qdot=jnp.stack([s.qdot for s in sides], axis=1))


# ----------------------------------------------------------------------- presets
def platform_preset(config: str, name: str = "seed002_2s1", **overrides) -> PlatformParams:
    """PlatformParams of one configuration (``PLATFORM_CONFIGS``) of a preset (validated on
    construction).

    Derived values (docs/seed002.md): stations evenly spaced over the ground-contact
    length, shifted by the CG offset; box inertias of the hull; the pack stiffness from the
    test-stand frequency (:func:`suspension.pack_stiffness_for_frequency`) and its friction
    torque as a fraction of the stand's static torque; the constant idler force converted
    to track tension T = F / (1 + cos psi_rear). ``overrides``: PlatformParams fields.
    """
    data = load_preset(name)
    check_choice("config", config, tuple(data["config"]))
    veh, cfg = data["vehicle"], data["config"][config]
    n = int(veh["n_wheels"])
    check_positive("vehicle.n_wheels", n - 1)
    m = float(cfg["hull_mass"])
    check_positive("config.hull_mass", m, "kg")
    g = float(veh["gravity"])
    a = data["arm"]
    arm = RotaryArm(a["arm_length"], a["alpha_rebound_deg"] * DEG, a["alpha_bump_deg"] * DEG)
    bar = TorsionBar(stiffness=data["torsion_bar"]["stiffness_nm_per_deg"] / DEG, arm=arm)
    sp = data["spring_pack"]
    stand_cfg = sp["stand_mass_share"]
    check_choice("spring_pack.stand_mass_share", stand_cfg, tuple(data["config"]))
    stand_mass = float(data["config"][stand_cfg]["hull_mass"]) / (2 * n)
    k_pack = pack_stiffness_for_frequency(sp["stand_frequency"], stand_mass, arm, g)
    n_sp = int(sp["n_springs"])
    # static torque on the stand: M = m g R cos(alpha) at the loaded angle (solved in
    # pack_stiffness_for_frequency's inner root; recomputed here by fixed point)
    alpha = arm.alpha_rebound
    for _ in range(200):
        alpha = arm.alpha_rebound + stand_mass * g * arm.arm_length * np.cos(alpha) / k_pack
    m_stand = k_pack * (alpha - arm.alpha_rebound)
    pack = SpringPack(spring_stiffness=k_pack / n_sp,
                      spring_friction=sp["friction_fraction"] * m_stand / n_sp,
                      transition_angle=sp["transition_angle_deg"] * DEG, arm=arm,
                      rate_width=sp["rate_width"], n_springs=n_sp)
    kinds = tuple(cfg["springs"])
    if len(kinds) != n:
        raise ValueError(f"config.{config}.springs has {len(kinds)} entries; allowed: {n}")
    for i, k in enumerate(kinds):
        check_choice(f"config.{config}.springs[{i}]", k, ("bar", "pack"))
    springs = tuple(bar if k == "bar" else pack for k in kinds)
    damper = WheelDamper(**parameter_table(data["damper"]))
    dampers = tuple(damper if i in (0, n - 1) else None for i in range(n))
    axles = AxleSet.from_elements(springs, dampers)
    length = float(veh["ground_contact_length"])
    stations = 0.5 * length - length * np.arange(n) / (n - 1) - float(cfg["cg_forward"])
    box = (veh["hull_length"], veh["hull_width"], veh["hull_height"])
    tr = data["track"]
    base = {k: tr[k] for k in ("front_span_dx", "front_span_dy", "rear_span_dx",
                               "rear_span_dy", "span_mass", "span_damping", "tension_width")}
    check_choice(f"config.{config}.idler", cfg["idler"], ("locked", "constant"))
    if cfg["idler"] == "locked":
        tension, k_t = float(cfg["locked_tension"]), float(cfg["locked_stiffness"])
    else:
        psi = np.arctan2(tr["rear_span_dy"], tr["rear_span_dx"])
        tension, k_t = float(cfg["idler_force"] / (1.0 + np.cos(psi))), 0.0
    check_positive(f"config.{config} track tension", tension, "N")
    track = trk.TrackParams(tension_pressure=tension / tr["tensioner_area"],
                            tensioner_area=tr["tensioner_area"], tensioner_stiffness=k_t,
                            tensioner_damping=0.0, sprocket_front=True, **base)
    params = PlatformParams(
        sprung_mass=m, pitch_inertia=m * (box[0] ** 2 + box[2] ** 2) / 12.0,
        roll_inertia=m * (box[1] ** 2 + box[2] ** 2) / 12.0,
        unsprung_mass=float(veh["unsprung_mass"]),
        stations=jnp.asarray(stations, dtype=jnp.result_type(float)),
        track_gauge=float(veh["track_gauge"]), axles=axles,
        contact=trk.ContactParams(**parameter_table(data["contact"])), track=track, gravity=g)
    return dataclasses.replace(params, **overrides) if overrides else params
