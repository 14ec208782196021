"""The contracts between the parts of trackjax, written as ``typing.Protocol``s.

They are structural (as optax's ``TransformInitFn`` / ``TransformUpdateFn``): a class
satisfies a protocol by having the methods, without inheriting from it. Fields that hold
a component are typed by its protocol (``QuarterCarParams.strut: Strut``,
``InplaneParams.suspension: Suspension``), and the time loop (trackjax.simulate) and the
step-size check (trackjax.stepsize) call exactly the methods listed here.

Data flow (docs/architecture.md):

    preset (TOML) -> *Params pytree -> Model.prepare -> Model.initial_state
        -> simulate (RK4 in lax.scan over Model.vector_field) -> Model.outputs
        -> metrics -> objective (optimize/) or fit (identify/)
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax

__all__ = ["Model", "Strut", "Unit", "Suspension", "Rig", "prepare_and_start"]

PyTree = Any


@runtime_checkable
class Model(Protocol):
    """A vehicle model (DESIGN.md item 4). Models hold only static configuration, are
    hashable and compare equal by it (compiled programs are shared by equal models).

    ``vector_field(t, y, args) -> dy/dt`` with ``args = (prepared, u)`` (diffrax's
    signature), ``u`` the inputs at time t.
    ``outputs(prepared, y, u) -> dict`` of named signals (SI).
    ``prepare(params) -> prepared``: everything that does not change in time (static
    equilibrium, derived constants).
    ``initial_state(params, inputs) -> y0``: the static equilibrium on the road at t = 0,
    solved, not guessed.
    ``linearisation_states(prepared, y0) -> dict``: extra states at which
    trackjax.stepsize linearises (e.g. pressed onto the end stops).

    A model class may subclass ``Model`` explicitly to inherit the defaults: ``prepare``
    is the identity, ``linearisation_states`` is ``{}``, and ``initial_state`` asks for an
    explicit ``y0``.
    """

    def vector_field(self, t: jax.Array | float, y: PyTree, args: tuple) -> PyTree: ...

    def outputs(self, prepared: PyTree, y: PyTree, u: PyTree) -> dict: ...

    def prepare(self, params: PyTree) -> PyTree:
        return params

    def initial_state(self, params: PyTree, inputs: PyTree) -> PyTree:
        raise ValueError(f"{type(self).__name__} has no static-equilibrium initial state; "
                         "allowed: pass y0 explicitly")

    def linearisation_states(self, prepared: PyTree, y0: PyTree) -> dict:
        return {}


def prepare_and_start(model, params, inputs) -> tuple[PyTree, PyTree]:
    """(model.prepare(params), model.initial_state(params, inputs)).

    A model whose prepare and initial_state solve the same static balance offers its own
    ``prepare_and_start``, which traces that solve once (InplaneModel); trackjax.simulate
    and trackjax.stepsize call this function, so that every caller takes the one-solve
    path where it exists.
    """
    both = getattr(model, "prepare_and_start", None)
    if both is not None:
        return both(params, inputs)
    return model.prepare(params), model.initial_state(params, inputs)


@runtime_checkable
class Strut(Protocol):
    """A strut between body and axle of the quarter car (trackjax.hydraulics.strut):
    ``force(stroke, velocity)`` [N] on the body (stroke: compression positive [m]);
    ``uses_gravity``: True if the force holds the static load (an absolute model, which
    then also has ``stroke_max`` [m], the upper end of the static-equilibrium bracket),
    False for a deviation model written about the static equilibrium;
    ``linearisation_strokes()`` -> {label: stroke [m]}: strokes at which
    trackjax.stepsize linearises besides the static one (e.g. pressed onto each end stop;
    ``{}`` for a strut without stops)."""

    @property
    def uses_gravity(self) -> bool: ...

    def force(self, stroke: jax.Array, velocity: jax.Array) -> jax.Array: ...

    def linearisation_strokes(self) -> dict: ...


@runtime_checkable
class Unit(Protocol):
    """A suspension unit with internal states (seed-001 HPSUnit): the cylinder force and
    the rates of its hydraulic states, ``evaluate(state, stroke, velocity) ->
    (force, state_rate, signals)``, and its rest state for a given stroke."""

    def evaluate(self, state: PyTree, stroke: jax.Array, velocity: jax.Array) -> tuple: ...

    def rest_state(self, stroke: jax.Array) -> PyTree: ...


@runtime_checkable
class Suspension(Protocol):
    """What a vehicle wheel sees of its suspension (trackjax.vehicles.inplane /
    platform): ``stroke(f)`` [m] of wheel travel f [m], ``wheel_force(f, fdot)`` [N]
    at the wheel, ``stroke_rate(f, fdot)`` [m/s], ``travel_guess(load)`` [m], the start
    of the static solve for a wheel load [N]; ``has_state``: True if the suspension
    carries internal (hydraulic) states, which it then integrates through
    ``rest_wheel_force(f)`` and ``wheel_force_state(h, f, fdot)``; ``rest_state(f)``:
    those states at rest (None without states); ``signals(f, fdot)`` -> dict of extra
    named outputs; ``linearisation_travels()`` -> {label: travel [m]} for
    trackjax.stepsize (``{}`` without stops). trackjax.vehicles.suspension.
    StatelessSuspension gives the defaults of a suspension without states."""

    @property
    def has_state(self) -> bool: ...

    def stroke(self, f: jax.Array) -> jax.Array: ...

    def wheel_force(self, f: jax.Array, fdot: jax.Array) -> jax.Array: ...

    def stroke_rate(self, f: jax.Array, fdot: jax.Array) -> jax.Array: ...

    def travel_guess(self, load: jax.Array) -> jax.Array: ...

    def rest_state(self, f: jax.Array) -> PyTree: ...

    def signals(self, f: jax.Array, fdot: jax.Array) -> dict: ...

    def linearisation_travels(self) -> dict: ...


@runtime_checkable
class Rig(Protocol):
    """A test rig of trackjax.identify: a model of the measured channel(s) with named
    parameters and switchable candidate effects.

    ``effects``: the candidate effects switched on (names, canonical order);
    ``param_spec(data)`` -> {name: ParamSpec} (bounds, transform, start value of each base
    and effect parameter); ``initial_theta(data)`` -> {name: start value}. ``data`` is the
    record the rig is fitted to: a rig whose start values come from it (the drop rig:
    release time, sensor zeros) reads it, the others accept and ignore it (and default
    it to None). ``predict(theta, data)`` -> the predicted measured channel(s), a 1-D
    array (pure jnp: jit/grad-safe); ``with_effect(name)`` -> the rig with one more
    candidate effect; ``check_data(data)`` raises ValueError on records the rig cannot
    fit."""

    @property
    def effects(self) -> tuple[str, ...]: ...

    def param_spec(self, data: PyTree) -> dict: ...

    def initial_theta(self, data: PyTree) -> dict: ...

    def predict(self, theta: dict, data: PyTree) -> jax.Array: ...

    def with_effect(self, name: str) -> Rig: ...

    def check_data(self, data: PyTree) -> None: ...
