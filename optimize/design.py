"""Design space: named design variables, bounds, smooth transforms, and their write-back.

A design is a point x of physical values (SI) of a few named parameters; the optimiser
works on an unconstrained vector u with one entry per variable. Transforms (per variable):

* ``"loglogit"`` (default): log x = log lo + (log hi - log lo) sigmoid(u). Bounded, and
  equal relative steps in x for equal steps in u: the natural scale for areas, diameters
  and pressures spanning decades.
* ``"logit"``: x = lo + (hi - lo) sigmoid(u) (bounded, linear scale).
* ``"log"``: x = exp(u) (positive, unbounded; lo / hi only checked at the boundary).

The inverse maps are exact, so u of the baseline design is finite whenever lo < x < hi.

Write-back (the simulator needs no change): a design is written into the model's
parameter pytree by ``dataclasses.replace`` (quarter car: the strut's fields) or
``inplane_replace`` (tracked vehicle). Names:

quarter car (seed 003 strut): ``p0`` [Pa], ``a12`` [m^2], ``a13`` [m^2] (any Seed003Strut /
ConsistentStrut field name is accepted).
in-plane vehicle (seed 001): ``d`` = tube_diameter [m], ``p0`` [Pa], ``p_T`` =
tension_pressure [Pa]; per-axle variants ``d_front``, ``d_rear``, ``p0_front``, ``p0_rear``
set the front / rear half of the road-wheel stations (a per-wheel array leaf; stations are
ordered front to rear). A per-axle variant and its shared name cannot both be variables.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Variable", "Design", "TRANSFORMS", "INPLANE_NAMES"]

TRANSFORMS = ("loglogit", "logit", "log")
INPLANE_NAMES = {"d": "tube_diameter", "p0": "p0", "p_T": "tension_pressure"}
_AXLE = ("_front", "_rear")


@dataclasses.dataclass(frozen=True)
class Variable:
    """One design variable.

    name: parameter name (see module doc); lo, hi: bounds in SI units, 0 < lo < hi;
    init: baseline value (lo < init < hi); transform: one of TRANSFORMS; unit: for reports;
    scale: factor from SI to the reported unit (e.g. 1e3 for mm).
    """

    name: str
    lo: float
    hi: float
    init: float
    transform: str = "loglogit"
    unit: str = ""
    scale: float = 1.0

    def validate(self):
        if self.transform not in TRANSFORMS:
            raise ValueError(f"variable {self.name!r}: transform = {self.transform!r}; "
                             f"allowed: {', '.join(TRANSFORMS)}")
        for k in ("lo", "hi", "init"):
            v = float(getattr(self, k))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"variable {self.name!r}: {k} = {v!r}; allowed: finite > 0")
        if not self.lo < self.init < self.hi:
            raise ValueError(f"variable {self.name!r}: init = {self.init!r}; allowed: "
                             f"({self.lo}, {self.hi}) (strictly inside the bounds)")
        return self

    def to_x(self, u):
        lo, hi = self.lo, self.hi
        if self.transform == "loglogit":
            return jnp.exp(np.log(lo) + (np.log(hi) - np.log(lo)) * jax.nn.sigmoid(u))
        if self.transform == "logit":
            return lo + (hi - lo) * jax.nn.sigmoid(u)
        return jnp.exp(u)

    def to_u(self, x):
        x = np.asarray(x, dtype=float)
        if self.transform == "loglogit":
            t = (np.log(x) - np.log(self.lo)) / (np.log(self.hi) - np.log(self.lo))
            return np.log(t) - np.log1p(-t)
        if self.transform == "logit":
            t = (x - self.lo) / (self.hi - self.lo)
            return np.log(t) - np.log1p(-t)
        return np.log(x)


@dataclasses.dataclass(frozen=True)
class Design:
    """A tuple of Variables for a model kind ("quarter_car" or "inplane")."""

    variables: tuple
    model: str

    def validate(self):
        if self.model not in ("quarter_car", "inplane"):
            raise ValueError(f"design model = {self.model!r}; allowed: quarter_car, inplane")
        if not self.variables:
            raise ValueError("a design needs at least one variable")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate design variables in {names}")
        for v in self.variables:
            v.validate()
            if self.model == "inplane":
                root = _root(v.name)
                if root not in INPLANE_NAMES:
                    raise ValueError(f"in-plane design variable {v.name!r}; allowed: "
                                     + ", ".join(f"{k}, {k}_front, {k}_rear"
                                                 for k in INPLANE_NAMES))
                if root == "p_T" and v.name != root:
                    raise ValueError("p_T acts on the one tensioner: no per-axle variant")
                if v.name != root and root in names:
                    raise ValueError(f"{v.name!r} and {root!r} cannot both be variables")
        return self

    @property
    def names(self):
        return tuple(v.name for v in self.variables)

    def u0(self):
        """Unconstrained vector of the baseline design (numpy)."""
        return np.array([v.to_u(v.init) for v in self.variables], dtype=float)

    def x_of_u(self, u):
        return jnp.stack([v.to_x(u[i]) for i, v in enumerate(self.variables)])

    def u_of_x(self, x):
        return np.array([v.to_u(xi) for v, xi in zip(self.variables, x, strict=True)])

    def x0(self):
        return np.array([v.init for v in self.variables], dtype=float)

    def bounds(self):
        return np.array([[v.lo, v.hi] for v in self.variables], dtype=float)

    def apply(self, base, x):
        """Parameter pytree ``base`` with the design ``x`` (SI values, traced ok) written in."""
        vals = {v.name: x[i] for i, v in enumerate(self.variables)}
        if self.model == "quarter_car":
            strut = dataclasses.replace(base.strut, **vals)
            return dataclasses.replace(base, strut=strut)
        from trackjax.vehicles.inplane import inplane_replace

        n = len(base.stations)
        front = np.arange(n) < (n + 1) // 2
        out = {}
        for root, field in INPLANE_NAMES.items():
            if root in vals:
                out[field] = vals[root]
            elif any(root + s in vals for s in _AXLE):
                cur = getattr(base.suspension.unit, field)
                f = vals.get(root + "_front", cur)
                r = vals.get(root + "_rear", cur)
                out[field] = jnp.where(jnp.asarray(front), f, r)
        return inplane_replace(base, **out)

    def describe(self, x) -> dict:
        """{name: value in the reported unit} of a design x."""
        return {v.name: float(x[i]) * v.scale for i, v in enumerate(self.variables)}


def _root(name: str) -> str:
    for s in _AXLE:
        if name.endswith(s):
            return name[: -len(s)]
    return name


def variables_from_table(rows) -> tuple:
    """Variables from a list of TOML tables (keys as the Variable fields)."""
    allowed = {f.name for f in dataclasses.fields(Variable)}
    out = []
    for row in rows:
        unknown = set(row) - allowed
        if unknown:
            raise ValueError(f"unknown variable keys {sorted(unknown)}; allowed: {sorted(allowed)}")
        out.append(Variable(**row).validate())
    return tuple(out)
