"""Track of a tracked vehicle for the in-plane model: contact, gap, tension, jumping, filter.

Our own reduced model (seed 001 uses a RecurDyn multibody track of 101 plates; seed 000
cites the Wong / Dhir & Sankar track models). Everything here is for ONE track (one side);
the in-plane model multiplies forces by its number of sides. Coordinates: x forward along
the hull, y up; wheel travel f_i (up, relative to the hull, hull frame) and the pad
compression delta_i = q_i - w_i (road height minus the wheel's vertical displacement;
positive when the wheel presses the track into the ground).

(a) Wheel-track-ground contact. The road wheel presses the track onto the ground through a
track-pad spring-damper (rubber tyre of the wheel + track pad + ground, in series: one
stiffness k_p and damping c_p per road wheel). Unilateral and smooth (DESIGN.md item 5)::

        F_c = softplus(k_p delta + c_p delta', k_p eps_c)            [N], >= 0

    softplus(x, w) = w log(1 + e^(x/w)); as eps_c -> 0 this is max(0, k_p delta + c_p
    delta'), i.e. a Kelvin-Voigt pad that can only push and lets the wheel lift off (the
    damper cannot pull the wheel back either). Width eps_c (``contact_width``, default
    0.5 mm of compression): F_c(0) = k_p eps_c ln 2. The track-wheel gap (seed 001's D,
    "how far the wheel has lifted off the track/ground")::

        D = softplus(-delta, eps_D)       (smooth max(0, -delta); D(0) = eps_D ln 2)

    with width eps_D (``gap_width``, default 0.2 mm, i.e. 0.14 mm bias at touch-down,
    0.7 % of the seed-001 criterion 58/3 mm). Assumption: the track stays on the ground
    under a lifted wheel (it is pressed down by its neighbours and by tension), so the
    gap is the wheel's lift over the road profile.

(b) Track tension. Static tension T0 = p_T A_T from the tensioner cylinder (seed 001
    Table 3: 6.2 MPa on 2.0e-3 m^2 = 12.4 kN; we identify the cylinder force with the
    track tension: the paper gives no idler geometry; a 180-degree wrap would halve it).
    Seed 002's constant idler force (39 kN) is :func:`constant_tension`. The loop length
    changes with the wheel positions (hull frame)::

        L(f) = sum_i sqrt(dx_i^2 + (f_i+1 - f_i)^2)              lower run, wheel centres
             + sqrt(a_F^2 + (b_F - f_1)^2) + sqrt(a_R^2 + (b_R - f_N)^2)     end spans

    dx_i = x_i - x_i+1; (a, b) is the hull-fixed end of each free span (idler, sprocket)
    relative to the end wheel's centre at zero travel. Upper run, rollers and wraps are
    hull-fixed: constant length. Centre polylines are used because for equal wheel radii
    the length of a convex belt is (centre polygon) + 2 pi r: wrap arcs add a constant.
    The tensioner is a gas-charged cylinder (its accumulator makes it a spring; its
    orifice a damper) set so that T = T0 at the static equilibrium on level ground,
    L_st::

        T = softplus(T0 + k_T (L - L_st) + c_T L', eps_T)       [N], never negative

    k_T [N/m of loop length] is the series stiffness of track stretch and tensioner gas
    (estimate k_T ~ n p_T A_T^2 / V_T for a tensioner gas volume V_T, in series with the
    track's EA/L_loop); eps_T (``tension_width``) the smoothing width. With k_T = c_T = 0
    the tensioner is ideal (constant force). Vertical effect: the tension does virtual
    work -T dL, so the generalized force on f_i is Q_i = -T dL/df_i, i.e. for a middle
    wheel T (sin theta_left + sin theta_right) with the span angles to its neighbours
    (positive when the neighbours are higher: the track cradles the wheel) and for an end
    wheel T sin(psi) from its inclined free span; the reaction acts on the hull (at the
    wheel station: the arm transmits it; horizontal components are not modelled). So the
    end-span pull reaches the hull at the end wheel's station, not at the idler or
    sprocket, and a lower-run span's vertical couple T (f_i+1 - f_i) on its two wheels
    reaches the hull without the horizontal couple that balances it in reality: a pitch
    moment of ~0.1-0.3 kN m (seed 001) against the suspension's ~19 kN m per 0.01 rad.

(c) Track jumping W at the free span next to the sprocket: a taut string of length l_s
    (the span length at static) with an effective mid-span mass m_W and tension T has a
    transverse stiffness k_W = 2 T / (l_s/2) = 4 T / l_s. One DOF, the absolute mid-span
    displacement u (vertical, i.e. transverse up to cos psi)::

        m_W u'' = -k_W (u - c) - c_W (u' - c'),   c = (y_sprocket + y_wheel)/2,   W = u - c

    driven by the motion of its ends (hull point at the sprocket, end road wheel centre).
    One-way coupled (the span's inertia force on wheel and hull is neglected: m_W is a few
    per cent of an unsprung mass) and without gravity sag (W is the deviation from the
    static chord; the static sag does not enter W_rms).

(d) Geometric filtering by the track (optional): a wheel rolls on a shoe of pitch p and the
    shoe bridges road features shorter than p, so the effective input is the road averaged
    over one pitch (box moving average, :func:`filter_profile`; ``filter_length`` p, seed
    001: 101 plates, pitch ~0.15 m). On in the tracked presets (p = 0.15 m): without it
    the input velocity of an ISO 8608 road (w = 2, flat velocity spectrum) has content up
    to the profile's Nyquist frequency, so wheel forces depend on the sampling dx; with it
    they converge as dx -> 0. Off (0) for wheeled rigs.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_nonnegative, check_positive
from trackjax.hydraulics.smooth import softplus

__all__ = [
    "ContactParams",
    "TrackParams",
    "contact_force",
    "track_gap",
    "static_tension",
    "constant_tension",
    "loop_length",
    "loop_length_gradient",
    "tension",
    "span_length",
    "span_stiffness",
    "filter_profile",
]


@params_dataclass
class ContactParams:
    """Wheel-track-ground pad of one road wheel (one side), SI scalars.

    pad_stiffness: k_p [N/m]; pad_damping: c_p [N s/m];
    contact_width: eps_c, softplus width of the compression [m];
    gap_width: eps_D, width of the smooth max of the gap [m].
    """

    pad_stiffness: float
    pad_damping: float
    contact_width: float = 5.0e-4
    gap_width: float = 2.0e-4

    def validate(self):
        check_positive("contact.pad_stiffness", self.pad_stiffness, "N/m")
        check_nonnegative("contact.pad_damping", self.pad_damping, "N s/m")
        check_positive("contact.contact_width", self.contact_width, "m")
        check_positive("contact.gap_width", self.gap_width, "m")
        return self


@params_dataclass
class TrackParams:
    """One track (one side), SI scalars; see the module docstring for the equations.

    tension_pressure: p_T, tensioner set pressure [Pa]; tensioner_area: A_T [m^2];
    tensioner_stiffness: k_T [N/m of loop length]; tensioner_damping: c_T [N s/m];
    tension_width: eps_T [N];
    front_span_dx, front_span_dy: hull-fixed end of the front free span (idler or
      sprocket) ahead of / above the first wheel's centre at zero travel [m];
    rear_span_dx, rear_span_dy: the same behind / above the last wheel [m];
    span_mass: m_W, effective mid-span mass of the jumping span [kg];
    span_damping: c_W [N s/m];
    sprocket_front: static flag, True if the sprocket (jumping span) is at the front;
    filter_length: static, road-averaging length p [m] (0: off).
    """

    tension_pressure: float
    tensioner_area: float
    tensioner_stiffness: float
    tensioner_damping: float
    front_span_dx: float
    front_span_dy: float
    rear_span_dx: float
    rear_span_dy: float
    span_mass: float
    span_damping: float
    tension_width: float = 200.0
    sprocket_front: bool = static_field(default=False)
    filter_length: float = static_field(default=0.0)

    def validate(self):
        check_positive("track.tension_pressure", self.tension_pressure, "Pa")
        check_positive("track.tensioner_area", self.tensioner_area, "m^2")
        check_nonnegative("track.tensioner_stiffness", self.tensioner_stiffness, "N/m")
        check_nonnegative("track.tensioner_damping", self.tensioner_damping, "N s/m")
        check_positive("track.tension_width", self.tension_width, "N")
        for name in ("front_span_dx", "front_span_dy", "rear_span_dx", "rear_span_dy",
                     "span_mass"):
            check_positive(f"track.{name}", getattr(self, name))
        check_nonnegative("track.span_damping", self.span_damping, "N s/m")
        check_nonnegative("track.filter_length", self.filter_length, "m")
        return self


# ---------------------------------------------------------------------- (a) contact
def contact_force(contact, delta, delta_rate):
    """Pad force F_c = softplus(k_p delta + c_p delta', k_p eps_c) [N] (>= 0)."""
    k = contact.pad_stiffness
    return softplus(k * delta + contact.pad_damping * delta_rate, k * contact.contact_width)


def track_gap(contact, delta):
    """Track-wheel gap D = softplus(-delta, eps_D) [m] (smooth max(0, -delta))."""
    return softplus(-delta, contact.gap_width)


# ---------------------------------------------------------------------- (b) tension
def static_tension(track):
    """T0 = p_T A_T [N] (seed 001 Table 3: 12.4 kN)."""
    return track.tension_pressure * track.tensioner_area


def constant_tension(track, force=39.0e3):
    """An ideal constant-force tensioner (seed 002: 39 kN): T = force, k_T = c_T = 0."""
    check_positive("force", force, "N")
    return dataclasses.replace(track, tension_pressure=force / track.tensioner_area,
                               tensioner_stiffness=0.0, tensioner_damping=0.0)


def loop_length_gradient(track, stations, f):
    """(L, dL/df) [m, -] for wheel travels f, shape (N,): the length and its gradient."""
    dx = stations[:-1] - stations[1:]
    df = f[1:] - f[:-1]
    ell = jnp.sqrt(dx * dx + df * df)
    rise_f = track.front_span_dy - f[0]
    rise_r = track.rear_span_dy - f[-1]
    ell_f = jnp.sqrt(track.front_span_dx**2 + rise_f**2)
    ell_r = jnp.sqrt(track.rear_span_dx**2 + rise_r**2)
    sin_seg = df / ell
    grad = jnp.zeros_like(f).at[:-1].add(-sin_seg).at[1:].add(sin_seg)
    grad = grad.at[0].add(-rise_f / ell_f).at[-1].add(-rise_r / ell_r)
    return jnp.sum(ell) + ell_f + ell_r, grad


def loop_length(track, stations, f):
    """Variable part of the loop length L(f) [m]; f: the N wheel travels, shape (N,)."""
    return loop_length_gradient(track, stations, f)[0]


def tension(track, d_length, length_rate):
    """T = softplus(T0 + k_T dL + c_T dL', eps_T) [N]."""
    raw = (static_tension(track) + track.tensioner_stiffness * d_length
           + track.tensioner_damping * length_rate)
    return softplus(raw, track.tension_width)


# ---------------------------------------------------------------------- (c) jumping
def span_length(track, f_end):
    """Length l_s of the sprocket-side free span for end-wheel travel f_end [m]."""
    if track.sprocket_front:
        a, b = track.front_span_dx, track.front_span_dy
    else:
        a, b = track.rear_span_dx, track.rear_span_dy
    return jnp.sqrt(a * a + (b - f_end) ** 2)


def span_stiffness(t, l_s):
    """Transverse stiffness of a taut string at mid-span: k_W = 4 T / l_s [N/m]."""
    return 4.0 * t / l_s


# ---------------------------------------------------------------------- (d) filter
def filter_profile(z, dx, length):
    """Road profile averaged over ``length`` [m] by a centred box of 2k+1 samples.

    z: profile [m] on x_k = k dx, shape (M,). dx [m] > 0 and length [m] >= 0 are static;
    k = round(length / (2 dx)), so the window is (2k+1) dx (k = 0 returns z). The ends are
    padded with the end values. Differentiable in z.
    """
    check_positive("dx", dx, "m")
    check_nonnegative("length", length, "m")
    k = int(round(float(length) / (2.0 * float(dx))))
    z = jnp.asarray(z)
    if k == 0:
        return z
    if z.ndim != 1 or z.shape[0] < 2:
        raise ValueError(f"z has shape {z.shape}; allowed: 1-D with at least 2 samples")
    padded = jnp.concatenate([jnp.full(k, z[0]), z, jnp.full(k, z[-1])])
    kernel = jnp.asarray(np.full(2 * k + 1, 1.0 / (2 * k + 1)), dtype=z.dtype)
    return jnp.convolve(padded, kernel, mode="valid")

