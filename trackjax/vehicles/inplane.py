"""In-plane (bounce + pitch) model of a vehicle on N road wheels, with an optional track.

DOFs: hull bounce z (CG, up) and pitch theta (nose up, rad; small-angle: the hull point
at station x moves z + x theta), N wheel DOFs and, with a track, the mid-span
displacement u of the sprocket-side free span (track.py (c)). Stations x_i are measured
from the CG along the hull, positive forward, wheel 0 at the front. Each road wheel
moves vertically on its trailing arm; its travel relative to the hull (hull frame, up)
is f_i = w_i - z - x_i theta, where w_i is the wheel centre's vertical displacement
(the state stores w_i, so that the mass matrix is diagonal). Reference (all zero): hull
at z = theta = 0, every wheel at zero travel (HPS: full rebound; linear: spring free
length) and resting on level ground with an unloaded pad. With ``sides`` = 2 one
in-plane wheel lumps a left + right pair: masses, suspension and pad forces and the
track forces are twice one side's; outputs are per side (per road wheel, per unit, per
track). Equations (g gravity, F_s,i the suspension's wheel force, push-apart)::

    m_s z''        = sum_i (F_s,i - Q_i) - m_s g
    I theta''      = sum_i x_i (F_s,i - Q_i)
    n m_u w_i''    = -F_s,i + F_c,i + Q_i - n m_u g             (n = sides)
    F_c,i = n contact_force(q_i - w_i, q_i' - w_i')            (track.py (a))
    Q_i   = -n T dL/df_i,  T = tension(L - L_st, L')           (track.py (b), 0 if off)

The track forces are the gradient of the tension's virtual work, so the model with
c_T = 0 and no dampers conserves kinetic + gravity + spring + pad + T0 dL + k_T dL^2/2
energy (tests/test_inplane.py). Suspension choices (one Suspension, trackjax.protocols,
per vehicle; its parameters scalars for identical units or (N,) arrays per station):

* :class:`HPSSuspension` - seed 001's HPS unit (hydraulics/strut.py HPSUnit) on the
  trailing arm of kinematics.py: s = s(f), s' = i f', F_s = i(f) F_unit(s, s') (virtual
  work, F_s df = F_unit ds). Stops, friction and tube damping all act through i. When the
  unit has hydraulic states (``HPSUnit.has_state``: oil column and/or thermal gas, the
  presets' default) F_unit = F_unit(h_i, s, s') and every unit carries its own state h_i
  (HPSState: oil volume dV, tube flow Q, gas temperature T; one unit per side, the left
  and right units of a station identical), integrated with the vehicle:
  dh_i/dt = HPSUnit.evaluate(h_i, s_i, s_i')[1]. With PAPER_AS_WRITTEN the unit is the
  stateless law and these states are absent (None).
* :class:`LinearSpringDamper` - F_s = k f + c f' (the half-car rig).
* the rotary springs of suspension.py (TorsionBar; SpringPack through its backbone).

Static equilibrium (``prepare``/``initial_state``): z, theta and the w_i solve the N+2
force and moment balances at rest (trackjax.solvers.newton_implicit: Newton, a fixed
number of steps under stop_gradient, then one differentiable step with the Jacobian held
fixed, which carries the implicit derivative). A unit with hydraulic states
enters the balances with its rest force (HPSUnit.rest_force: Q = 0, T = T_w, dV solved
per unit with its own implicit derivative), and ``initial_state`` sets h_i to the rest
state at the solved stroke.
``prepare`` solves on level ground with T = T0 (this defines L_st: the tensioner is set
at rest); ``initial_state`` re-solves on the road heights at t = 0 with the tension law.
The starting guess spreads the hull weight evenly and guesses each suspension's travel
for that load.

Approximations: small pitch; wheels move vertically at fixed stations (the arm's 4.7 cm
fore-aft swing and the road-input phase it causes are ignored); the arm and wheel
inertia is a vertical point mass; track.py lists the track model's own.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from trackjax._struct import params_dataclass, replace, static_field
from trackjax._validate import check_choice, check_nonnegative, check_positive, check_range
from trackjax.hydraulics.strut import HPSState, HPSUnit
from trackjax.presets import load_preset, parameter_table
from trackjax.protocols import Model, Suspension
from trackjax.road import wheel_inputs
from trackjax.solvers import newton_implicit
from trackjax.vehicles import kinematics as kin
from trackjax.vehicles import track as trk
from trackjax.vehicles.stations import check_stations, station_offsets
from trackjax.vehicles.suspension import StatelessSuspension

__all__ = [
    "HPSSuspension",
    "LinearSpringDamper",
    "InplaneParams",
    "InplaneState",
    "InplaneStatic",
    "InplanePrepared",
    "InplaneModel",
    "inplane_inputs",
    "inplane_preset",
    "INPLANE_PRESETS",
]

G = 9.81
INPLANE_PRESETS = ("han2017_vehicle", "solomon2011_vehicle", "halfcar_rig")


@params_dataclass
class HPSSuspension:
    """Seed-001 HPS unit on the trailing arm. unit: HPSUnit; arm: TrailingArmParams.

    The unit's (and the arm's) fields may be scalars (identical units) or (N,) arrays,
    one value per road-wheel station (e.g. ``unit.p0`` per station).
    """

    unit: HPSUnit
    arm: kin.TrailingArmParams

    def validate(self):
        s_bump = np.asarray(kin.stroke_of_angle(self.arm, self.arm.alpha_bump))
        s_max = np.asarray(self.unit.stroke_max)
        if not np.all(np.isfinite(s_max) & (s_max > 0.0) & (s_max <= s_bump)):
            raise ValueError(
                f"unit.stroke_max = {self.unit.stroke_max!r} m is out of range; allowed range: "
                f"(0, {np.array2string(s_bump, precision=4)}] m (the arm's stroke at "
                "alpha_bump)")
        return self

    def stroke(self, f):
        return kin.stroke_from_travel(self.arm, f)

    def stroke_and_ratio(self, f):
        return jax.jvp(lambda x: kin.stroke_from_travel(self.arm, x), (f,), (jnp.ones_like(f),))

    def wheel_force(self, f, fdot):
        s, i = self.stroke_and_ratio(f)
        return i * self.unit.force(s, i * fdot)

    def stroke_rate(self, f, fdot):
        return self.stroke_and_ratio(f)[1] * fdot

    @property
    def has_state(self) -> bool:
        return self.unit.has_state

    def rest_state(self, f):
        """HPSState of the units at rest at travel f (N,) [m]."""
        return self.unit.rest_state(self.stroke(f))

    def rest_wheel_force(self, f):
        """Wheel force at rest with the hydraulic states at rest [N]."""
        s, i = self.stroke_and_ratio(f)
        return i * self.unit.rest_force(s)

    def wheel_force_state(self, h, f, fdot):
        """(wheel force [N], dh/dt, unit signals) with hydraulic state h (HPSState)."""
        s, i = self.stroke_and_ratio(f)
        force, rates, sig = self.unit.evaluate(h, s, i * fdot)
        return i * force, rates, sig

    def signals(self, f, fdot):
        """Signals of the stateless unit (cylinder and gas pressure, tube flow A_s s')."""
        s, i = self.stroke_and_ratio(f)
        return self.unit.evaluate(HPSState(), s, i * fdot)[2]

    def travel_guess(self, load):
        """Travel for wheel load ``load`` [N] from the gas law at the static lever ratio."""
        u, arm = self.unit, self.arm
        i_j = kin.lever_ratio(arm, kin.wheel_travel(arm, arm.alpha_static))
        p = u.p_atm + load / (i_j * u.area)
        s = u.v0 * (1.0 - jnp.exp(jnp.log(u.p0 / p) / u.n)) / u.area
        return s / i_j

    def linearisation_travels(self) -> dict:
        """Wheel travels [m] with the units 2 smoothing widths onto their bump / rebound
        stop (for trackjax.stepsize; per-station units: the first unit to reach it).
        Solved with scipy on concrete parameters (the stroke is monotone in f)."""
        from scipy.optimize import brentq

        unit = self.unit
        width = float(np.max(np.asarray(unit.stop_width)))
        targets = {"bump stop": float(np.min(np.asarray(unit.stroke_max))) + 2 * width,
                   "rebound stop": -2 * width}
        g = lambda f, s: float(np.max(np.asarray(self.stroke(jnp.asarray(f))))) - s
        out = {}
        for label, s_target in targets.items():
            # bracket: 2 cm beyond full rebound .. the arm's bump angle (stroke monotone)
            hi = float(np.max(np.asarray(kin.wheel_travel(self.arm, self.arm.alpha_bump))))
            out[label] = brentq(g, -0.02, hi, args=(s_target,), xtol=1e-9)
        return out


@params_dataclass
class LinearSpringDamper(StatelessSuspension):
    """F = k f + c f' at the wheel. stiffness k [N/m], damping c [N s/m]; f from free length."""

    stiffness: float
    damping: float

    def validate(self):
        check_positive("stiffness", self.stiffness, "N/m")
        check_nonnegative("damping", self.damping, "N s/m")
        return self

    def stroke(self, f):
        return f

    def wheel_force(self, f, fdot):
        return self.stiffness * f + self.damping * fdot

    def stroke_rate(self, f, fdot):
        return fdot

    def travel_guess(self, load):
        return load / self.stiffness


@params_dataclass
class InplaneParams:
    """In-plane vehicle (SI). Per-side quantities are for one road wheel of one side.

    sprung_mass: hull mass m_s [kg]; pitch_inertia: I about the CG [kg m^2];
    unsprung_mass: m_u per road wheel and side [kg];
    stations: x_i of the road wheels from the CG, forward positive, strictly decreasing
      (front wheel first) [m], shape (N,);
    driver_station: x_d of the driver's seat [m];
    suspension: a Suspension (trackjax.protocols), per wheel and side: HPSSuspension,
      LinearSpringDamper, or a rotary spring of suspension.py (TorsionBar, SpringPack);
    contact: track.ContactParams (per wheel and side);
    track: track.TrackParams (one track) or None (off);
    gravity: g [m/s^2]; sides: static, wheels lumped per station (2 or 1).
    """

    sprung_mass: float
    pitch_inertia: float
    unsprung_mass: float
    stations: jax.Array
    driver_station: float
    suspension: Suspension
    contact: trk.ContactParams
    track: trk.TrackParams | None = None
    gravity: float = G
    sides: int = static_field(default=2)

    @property
    def n_wheels(self) -> int:
        return int(np.shape(self.stations)[0])

    def validate(self):
        check_positive("sprung_mass", self.sprung_mass, "kg")
        check_positive("pitch_inertia", self.pitch_inertia, "kg m^2")
        check_positive("unsprung_mass", self.unsprung_mass, "kg")
        check_positive("gravity", self.gravity, "m/s^2")
        if int(self.sides) != self.sides or self.sides < 1:
            raise ValueError(f"sides = {self.sides!r}; allowed: integer >= 1")
        check_stations(self.stations)
        check_range("driver_station", self.driver_station, -1e3, 1e3, "m")
        return self


class InplaneState(NamedTuple):
    """z, vz [m, m/s]; theta, vtheta [rad, rad/s] (scalars); w, vw: wheel displacements and
    velocities [m, m/s], shape (N,); span_u, span_v: jumping-span mid-point from its static
    position [m, m/s] (scalars, 0 without track).

    Hydraulic states of the HPS units (HPSUnit, one per road wheel and side), shape (N,),
    None when the model is off (linear suspension, PAPER_AS_WRITTEN): oil_dvol: oil volume
    dV compressed into the cylinder compliance [m^3] and tube_flow: tube flow Q toward the
    accumulator [m^3/s] (oil column); gas_temp: accumulator gas temperature [K] (thermal).

    The wheel fields are (N,) leaves, not N scalar leaves, so that the physics is written
    once over the wheel axis (one copy of the unit's graph per RK4 stage and per Newton
    step, not N); under vmap a leaf becomes (B, N), and no leaf mixes variable kinds.
    """

    z: jax.Array
    vz: jax.Array
    theta: jax.Array
    vtheta: jax.Array
    w: jax.Array
    vw: jax.Array
    span_u: jax.Array
    span_v: jax.Array
    oil_dvol: jax.Array | None = None
    tube_flow: jax.Array | None = None
    gas_temp: jax.Array | None = None

    @property
    def hydraulics(self) -> HPSState:
        return HPSState(self.oil_dvol, self.tube_flow, self.gas_temp)


class InplaneStatic(NamedTuple):
    """Static equilibrium on level ground (per side): z, theta; w, travel, stroke (N,) [m];
    wheel_load (N,) [N] pad force per road wheel; suspension_force (N,) [N]; loop_length
    L_st [m]; tension T0 [N]; span_length l_s [m]; unit_state: HPSState of the units at
    rest (None without hydraulic states)."""

    z: jax.Array
    theta: jax.Array
    w: jax.Array
    travel: jax.Array
    stroke: jax.Array
    wheel_load: jax.Array
    suspension_force: jax.Array
    loop_length: jax.Array
    tension: jax.Array
    span_length: jax.Array
    unit_state: HPSState | None = None


class InplanePrepared(NamedTuple):
    params: InplaneParams
    static: InplaneStatic


# ----------------------------------------------------------------------- forces
def _loads(p, z, theta, w, vz, vtheta, vw, q, qd, l_st, t_fixed=None, hyd=None, level=None):
    """Forces of the equations of motion (whole in-plane wheel = ``sides`` wheels).

    hyd: HPSState of the units, or None: then a suspension with hydraulic states is at
    rest (static solves; fd = 0) and any other is stateless. t_fixed: a tension [N] in
    place of the tensioner law; level: a traced 1.0 for t_fixed, 0.0 for the law
    (both static solves in one traced Newton, InplaneModel.prepare_and_start).
    """
    n = p.sides
    x = p.stations
    f = w - z - x * theta
    fd = vw - vz - x * vtheta
    sus = p.suspension
    hdot = sig = None
    if hyd is not None:
        fs1, hdot, sig = sus.wheel_force_state(hyd, f, fd)
    elif sus.has_state:
        fs1 = sus.rest_wheel_force(f)
    else:
        fs1 = sus.wheel_force(f, fd)
    fs = n * fs1
    delta = q - w
    fc = n * trk.contact_force(p.contact, delta, qd - vw)
    if p.track is None:
        t, qf, length = None, jnp.zeros_like(f), None
    else:
        length, grad = trk.loop_length_gradient(p.track, x, f)
        if t_fixed is not None and level is None:
            t = t_fixed
        else:
            t = trk.tension(p.track, length - l_st, jnp.sum(grad * fd))
            if level is not None:
                t = jnp.where(level > 0.5, t_fixed, t)
        qf = -n * t * grad
    net = fs - qf
    return dict(f=f, fd=fd, fs=fs, delta=delta, fc=fc, t=t, qf=qf, length=length,
                hdot=hdot, unit_signals=sig,
                hull_force=jnp.sum(net) - p.sprung_mass * p.gravity,
                hull_moment=jnp.sum(x * net),
                wheel_force=-fs + fc + qf - n * p.unsprung_mass * p.gravity)


# ----------------------------------------------------------------------- static solve
def _static_guess(p, q):
    """Even share of the hull weight, each suspension's guessed travel for it, hull fitted."""
    load = p.sprung_mass * p.gravity / (p.sides * p.n_wheels)  # per side
    f0 = p.suspension.travel_guess(load)
    w = q - (load + p.unsprung_mass * p.gravity) / p.contact.pad_stiffness
    x = p.stations
    # least squares for z + x theta = w - f0 (closed form of the 2x2 normal equations)
    r = w - f0
    xm, rm = jnp.mean(x), jnp.mean(r)
    theta = jnp.sum((x - xm) * (r - rm)) / jnp.sum((x - xm) ** 2)
    return jnp.concatenate([jnp.stack([rm - theta * xm, theta]), w])


def _residual(p, x, q, l_st, t_fixed, level=None):
    zero = jnp.zeros_like(x[0])
    vw = jnp.zeros_like(q)
    ld = _loads(p, x[0], x[1], x[2:], zero, zero, vw, q, vw, l_st, t_fixed, level=level)
    return jnp.concatenate([jnp.stack([ld["hull_force"], ld["hull_moment"]]), ld["wheel_force"]])


def _solve_static(p, q, x0, l_st, t_fixed, n_steps, level=None):
    """x = (z, theta, w) at rest on road heights q (trackjax.solvers.newton_implicit;
    the derivative also flows to q, l_st and t_fixed through the live step)."""
    return newton_implicit(lambda pp, xx: _residual(pp, xx, q, l_st, t_fixed, level), p, x0,
                           n_steps)


class InplaneModel(Model):
    """Model object (DESIGN.md item 4); inputs: RoadInput(q, qdot), each (2N+1, n_wheels).

    n_newton: Newton steps of the level-ground solve of ``prepare``; n_start: those of
    ``initial_state``, which starts from the level solution shifted by the road.
    """

    # simulate's RK4 traces the vector field once (a scan over the stages): the compiled
    # program is about three vector fields smaller (benchmarks/README.md, "Compile time")
    stage_loop = True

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

    def prepare(self, params: InplaneParams) -> InplanePrepared:
        p = params
        t0 = None if p.track is None else trk.static_tension(p.track)
        q = jnp.zeros(p.n_wheels, dtype=jnp.asarray(p.stations).dtype)
        x0 = lax.stop_gradient(_static_guess(p, q))
        return self._prepared(p, _solve_static(p, q, x0, 0.0, t0, self.n_newton), t0)

    @staticmethod
    def _prepared(p, x, t0) -> InplanePrepared:
        """InplanePrepared from the level-ground solution x = (z, theta, w)."""
        zero = jnp.zeros_like(x[0])
        q = jnp.zeros_like(x[2:])
        ld = _loads(p, x[0], x[1], x[2:], zero, zero, q, q, q, 0.0, t0)
        if p.track is None or t0 is None:
            l_st, l_s, tension = zero, zero, zero
        else:
            l_st, tension = ld["length"], t0 + zero
            l_s = trk.span_length(p.track, ld["f"][0] if p.track.sprocket_front else ld["f"][-1])
        static = InplaneStatic(
            z=x[0], theta=x[1], w=x[2:], travel=ld["f"], stroke=p.suspension.stroke(ld["f"]),
            wheel_load=ld["fc"] / p.sides, suspension_force=ld["fs"] / p.sides,
            loop_length=l_st, tension=tension, span_length=l_s,
            unit_state=p.suspension.rest_state(ld["f"]) if p.suspension.has_state else None)
        return InplanePrepared(p, static)

    @staticmethod
    def _start_guess(z, theta, w, q):
        """Start of the road solve: the level solution (z, theta, w) shifted by the road
        heights q."""
        return jnp.concatenate([jnp.stack([z + jnp.mean(q), theta]), w + q])

    def _state_at(self, prep, x) -> InplaneState:
        """InplaneState at rest at x = (z, theta, w) (hydraulics at their rest state)."""
        p = prep.params
        zero = jnp.zeros_like(x[0])
        u0 = self._span_chord(prep, x[0], x[1], x[2:])[0] if p.track is not None else zero
        h = HPSState()
        if p.suspension.has_state:
            h = p.suspension.rest_state(x[2:] - x[0] - p.stations * x[1])
        return InplaneState(z=x[0], vz=zero, theta=x[1], vtheta=zero, w=x[2:],
                            vw=jnp.zeros_like(x[2:]), span_u=u0, span_v=zero, oil_dvol=h.dvol,
                            tube_flow=h.flow, gas_temp=h.temp)

    def initial_state(self, params, inputs):
        """Rest on the road heights at t = 0 (solved; starts from the level solution)."""
        prep = self.prepare(params)
        p, st = prep
        q = jnp.asarray(inputs.q)[0] + jnp.zeros_like(st.w)
        x0 = self._start_guess(st.z, st.theta, st.w, q)
        x = _solve_static(p, q, x0, st.loop_length, None, self.n_start)
        return self._state_at(prep, x)

    def prepare_and_start(self, params, inputs):
        """(prepare(params), initial_state(params, inputs)) with one traced Newton solve.

        The level-ground solve (tension T0, ``n_newton`` steps) and the solve on the road
        heights at t = 0 (tensioner law about the level loop length, ``n_start`` steps,
        started from the level solution shifted by the road) are the two iterations of
        one ``lax.scan``, so the static balance and its Newton loop are compiled once
        (trackjax.simulate calls this; the results equal prepare's and initial_state's to
        rounding, tests/test_inplane.py).
        """
        p = params
        t0 = None if p.track is None else trk.static_tension(p.track)
        dtype = jnp.asarray(p.stations).dtype
        q_road = jnp.asarray(inputs.q)[0] + jnp.zeros(p.n_wheels, dtype=dtype)
        zero_q = jnp.zeros_like(q_road)
        guess = lax.stop_gradient(_static_guess(p, zero_q))

        def phase(carry, xs):
            x_prev, l_st = carry
            q, level, n_steps = xs
            x0 = jnp.where(level, guess, self._start_guess(x_prev[0], x_prev[1], x_prev[2:], q))
            # the level flag enters the residual as a float (the Newton iterations are
            # closure-converted, trackjax.solvers.without_derivative)
            x = _solve_static(p, q, x0, l_st, t0, n_steps,
                              level=level.astype(dtype) if t0 is not None else None)
            if p.track is not None:
                f = x[2:] - x[0] - p.stations * x[1]
                l_st = jnp.where(level, trk.loop_length_gradient(p.track, p.stations, f)[0],
                                 l_st)
            return (x, l_st), x

        xs = (jnp.stack([zero_q, q_road]), jnp.asarray([True, False]),
              jnp.asarray([self.n_newton, self.n_start]))
        # the carry starts batched like the road under vmap (+ 0 q), so that the scan's
        # batching rule traces the solves once
        start = (guess + 0 * q_road[0], 0 * q_road[0])
        _, x_both = lax.scan(phase, start, xs)
        prep = self._prepared(p, x_both[0], t0)
        return prep, self._state_at(prep, x_both[1])

    def linearisation_states(self, prep, y0):
        """States with every wheel at a travel of ``suspension.linearisation_travels()``
        (HPS: each unit pressed 2 smoothing widths onto its bump / rebound stop), hull and
        hydraulics as at rest (for trackjax.stepsize); {} for a suspension without stops."""
        p = prep.params
        out = {}
        for label, f in p.suspension.linearisation_travels().items():
            w = y0.z + p.stations * y0.theta + f
            out[label] = y0._replace(w=jnp.asarray(w, dtype=jnp.asarray(y0.w).dtype))
        return out

    @staticmethod
    def _span_chord(prep, z, theta, w, vz=0.0, vtheta=0.0, vw=None):
        """Chord mid-point c (from static) and rate c' of the sprocket-side span [m, m/s]."""
        p, st = prep
        tr = p.track
        k = 0 if tr.sprocket_front else p.n_wheels - 1
        x_s = p.stations[0] + tr.front_span_dx if tr.sprocket_front else (
            p.stations[-1] - tr.rear_span_dx)
        c = 0.5 * (z - st.z + x_s * (theta - st.theta) + w[k] - st.w[k])
        cd = 0.5 * (vz + x_s * vtheta + (0.0 if vw is None else vw[k]))
        return c, cd

    def _evaluate(self, prep, y, u):
        p, st = prep
        hyd = y.hydraulics if p.suspension.has_state else None
        ld = _loads(p, y.z, y.theta, y.w, y.vz, y.vtheta, y.vw, u.q, u.qdot, st.loop_length,
                    hyd=hyd)
        az = ld["hull_force"] / p.sprung_mass
        ath = ld["hull_moment"] / p.pitch_inertia
        aw = ld["wheel_force"] / (p.sides * p.unsprung_mass)
        if p.track is None:
            jump = aspan = jnp.zeros_like(y.z)
        else:
            c, cd = self._span_chord(prep, y.z, y.theta, y.w, y.vz, y.vtheta, y.vw)
            jump = y.span_u - c
            k_w = trk.span_stiffness(ld["t"], st.span_length)
            aspan = (-k_w * jump - p.track.span_damping * (y.span_v - cd)) / p.track.span_mass
        return ld, az, ath, aw, jump, aspan

    def vector_field(self, t, y, args):
        prep, u = args
        ld, az, ath, aw, _, aspan = self._evaluate(prep, y, u)
        h = ld["hdot"] if ld["hdot"] is not None else HPSState()
        return InplaneState(z=y.vz, vz=az, theta=y.vtheta, vtheta=ath, w=y.vw, vw=aw,
                            span_u=y.span_v, span_v=aspan, oil_dvol=h.dvol, tube_flow=h.flow,
                            gas_temp=h.temp)

    def outputs(self, prep, y, u):
        """Signals at one instant (per side; (N,) = one value per road wheel / unit):

        hull_acc, driver_acc (at x_d), pitch_acc [m/s^2, rad/s^2]; pitch [rad];
        pitch_rate [rad/s]; z [m]; wheel_acc (N,) [m/s^2]; wheel_force (N,): pad force,
        static + dynamic [N]; wheel_force_dyn (N,): minus the level-ground static load
        [N] (seed 001's F); suspension_force (N,): wheel force of one unit [N]; travel
        (N,) [m]; stroke, stroke_dyn (N,) [m] (seed 001's S: stroke minus static);
        stroke_rate (N,) [m/s]; gap (N,): track-wheel gap D [m]; road (N,) [m]; with a
        track: tension, tension_dyn [N] (one track), span_jump W [m], loop_length_dyn [m].
        HPS units (N,), per unit: cylinder_pressure p_c and gas_pressure p_g [Pa] (absolute),
        tube_flow Q [m^3/s] (A_s s' without the oil column); with the oil column
        cavity_volume [m^3]; with a thermal gas gas_temperature [K].
        """
        p, st = prep
        ld, az, ath, aw, jump, _ = self._evaluate(prep, y, u)
        stroke = p.suspension.stroke(ld["f"])
        wheel_force = ld["fc"] / p.sides
        out = {
            "hull_acc": az,
            "driver_acc": az + p.driver_station * ath,
            "pitch": y.theta,
            "pitch_rate": y.vtheta,
            "pitch_acc": ath,
            "z": y.z,
            "wheel_acc": aw,
            "wheel_force": wheel_force,
            "wheel_force_dyn": wheel_force - st.wheel_load,
            "suspension_force": ld["fs"] / p.sides,
            "travel": ld["f"],
            "stroke": stroke,
            "stroke_dyn": stroke - st.stroke,
            "stroke_rate": p.suspension.stroke_rate(ld["f"], ld["fd"]),
            "gap": trk.track_gap(p.contact, ld["delta"]),
            "road": u.q,
        }
        if p.track is not None:
            out.update(tension=ld["t"], tension_dyn=ld["t"] - st.tension, span_jump=jump,
                       loop_length_dyn=ld["length"] - st.loop_length)
        if ld["unit_signals"] is not None:
            out.update(ld["unit_signals"])
        else:
            out.update(p.suspension.signals(ld["f"], ld["fd"]))
        return out


# ----------------------------------------------------------------------- inputs
def inplane_inputs(params, z, dx, speed, dt, n_steps, x_start=None):
    """RoadInput for every wheel: profile filtered by the track (if on), delayed by station.

    z: profile [m] on x_k = k dx; the lead wheel starts at x_start (default: every wheel on
    the profile). Offsets are stations[0] - stations[i] (concrete stations needed).
    """
    if params.track is not None and params.track.filter_length > 0:
        z = trk.filter_profile(z, dx, params.track.filter_length)
    return wheel_inputs(z, dx, speed, dt, n_steps, offsets=station_offsets(params.stations),
                        x_start=x_start)


# ----------------------------------------------------------------------- presets
def inplane_preset(name: str, track: bool | None = None,
                   overrides: dict | None = None) -> InplaneParams:
    """InplaneParams of a preset (``INPLANE_PRESETS``), validated on construction.

    track: None keeps the preset's choice; False switches the track off; True requires
    the preset to have one. ``overrides``: {parameter path: value} applied with
    trackjax.replace, e.g. ``{"suspension.unit.tube_diameter": 4e-3}``.
    """
    check_choice("preset", name, INPLANE_PRESETS)
    data = load_preset(name)
    veh = parameter_table(data["vehicle"])
    sides = int(veh.pop("sides", 2))
    veh["stations"] = jnp.asarray(veh["stations"], dtype=jnp.result_type(float))
    kind = data["suspension"]["kind"]
    check_choice("suspension.kind", kind, ("hps", "linear"))
    sus: Suspension
    if kind == "hps":
        arm_tab = parameter_table(data.get("arm", {}))
        for key in ("alpha_rebound", "alpha_static", "alpha_bump", "crank_phase"):
            if key + "_deg" in arm_tab:
                arm_tab[key] = float(np.deg2rad(arm_tab.pop(key + "_deg")))
        arm = dataclasses.replace(kin.HAN2017_ARM, **arm_tab)
        sus = HPSSuspension(unit=HPSUnit(**parameter_table(data["unit"])), arm=arm)
    else:
        sus = LinearSpringDamper(**parameter_table(data["linear"]))
    contact = trk.ContactParams(**parameter_table(data["contact"]))
    tr_tab = data.get("track")
    if track and tr_tab is None:
        raise ValueError(f"preset {name!r} has no [track] table; allowed: track=None or False")
    tr = None if (tr_tab is None or track is False) else trk.TrackParams(**parameter_table(tr_tab))
    params = InplaneParams(suspension=sus, contact=contact, track=tr, sides=sides, **veh)
    return replace(params, overrides or {})
