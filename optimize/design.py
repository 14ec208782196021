"""Design space: design variables on explicit parameter paths, bounds, smooth transforms.

A design is a point x of physical values (SI) of a few parameters; the optimiser works on
an unconstrained vector u with one entry per variable. Transforms (per variable):

* ``"loglogit"`` (default): log x = log lo + (log hi - log lo) sigmoid(u). Bounded, and
  equal relative steps in x for equal steps in u: the natural scale for areas, diameters
  and pressures spanning decades.
* ``"logit"``: x = lo + (hi - lo) sigmoid(u) (bounded, linear scale).
* ``"log"``: x = exp(u) (positive, unbounded; lo / hi only checked at the boundary).

The inverse maps are exact, so u of the baseline design is finite whenever lo < x < hi.

Write-back (the simulator needs no change): every variable names the parameter it sets
by an explicit path into the model's parameter pytree, written with ``trackjax.replace``:

    quarter car:       "strut.p0", "strut.a12", "strut.a13", "body_mass", ...
    in-plane vehicle:  "suspension.unit.tube_diameter", "suspension.unit.p0",
                       "track.tension_pressure", "stations[2]", ...

An index or slice into an array leaf sets part of it: "suspension.unit.p0[0:3]" (the
front three stations, stations ordered front to rear) on a base whose unit holds
per-station arrays (a study's ``[base] overrides``, e.g. ``"suspension.unit.p0" =
[6.8e6, 6.8e6, 6.8e6, 6.8e6, 6.8e6, 6.8e6]``). So per-station and per-knot variables need
no code of their own. ``trackjax.leaf_paths(base)`` lists the paths a base accepts.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trackjax import get_path, leaf_paths, replace

__all__ = ["Variable", "Design", "TRANSFORMS", "PATH_FORM", "variables_from_table"]

TRANSFORMS = ("loglogit", "logit", "log")
PATH_FORM = ("an explicit parameter path: field names joined by '.', each optionally "
             "indexed [i] or [a:b], e.g. 'strut.a12', 'suspension.unit.tube_diameter', "
             "'track.tension_pressure', 'suspension.unit.p0[0:3]'")
_TRAILING_INDEX = re.compile(r"\[[^\]]*\]$")


class _Leaf(NamedTuple):
    """Holds an array of element labels, to read which elements an index path selects."""

    leaf: Any


@dataclasses.dataclass(frozen=True)
class Variable:
    """One design variable.

    name: label in reports; path: where it goes in the parameter pytree (module doc);
    lo, hi: bounds in SI units, 0 < lo < hi; init: baseline value (lo < init < hi);
    transform: one of TRANSFORMS; unit: for reports; scale: factor from SI to the reported
    unit (e.g. 1e3 for mm).
    """

    name: str
    path: str
    lo: float
    hi: float
    init: float
    transform: str = "loglogit"
    unit: str = ""
    scale: float = 1.0

    def validate(self):
        if not isinstance(self.path, str) or not self.path.strip():
            raise ValueError(f"variable {self.name!r}: path = {self.path!r}; allowed: "
                             f"{PATH_FORM}")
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
    """A tuple of Variables, written into a parameter pytree by their paths."""

    variables: tuple

    def validate(self):
        if not self.variables:
            raise ValueError("a design needs at least one variable")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate design variables in {names}")
        for v in self.variables:
            v.validate()
        paths = [v.path.replace(" ", "") for v in self.variables]
        for i, a in enumerate(paths):
            for j, b in enumerate(paths):
                if i != j and (a == b or b.startswith(a + "[") or b.startswith(a + ".")):
                    raise ValueError(f"variables {names[i]!r} ({self.variables[i].path}) and "
                                     f"{names[j]!r} ({self.variables[j].path}) cannot both be "
                                     "variables: the first path contains the second")
        return self

    def check(self, base):
        """Raise ValueError unless every variable's path names an array leaf of ``base``
        (or an index / slice into one), and no two variables set the same element."""
        leaves = set(leaf_paths(base))
        owner = {}  # (leaf path, flat element index) -> variable name
        for v in self.variables:
            path = v.path.replace(" ", "")
            target = path
            while target not in leaves and _TRAILING_INDEX.search(target):
                target = _TRAILING_INDEX.sub("", target)
            if target not in leaves:
                shown = ", ".join(sorted(leaves))
                raise ValueError(f"variable {v.name!r}: path {v.path!r} is not an array leaf of "
                                 f"{type(base).__name__}; allowed: {PATH_FORM}; the leaves of "
                                 f"this base are: {shown}")
            try:
                get_path(base, path)
            except ValueError as e:
                raise ValueError(f"variable {v.name!r}: {e}") from None
            shape = np.shape(get_path(base, target))
            labels = np.arange(int(np.prod(shape))).reshape(shape)
            elements = np.asarray(get_path(_Leaf(labels), "leaf" + path[len(target):]))
            for el in elements.ravel().tolist():
                other = owner.setdefault((target, el), v.name)
                if other != v.name:
                    raise ValueError(f"variables {other!r} and {v.name!r} both set element {el} "
                                     f"of {target}; allowed: paths that do not overlap")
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
        return replace(base, {v.path: x[i] for i, v in enumerate(self.variables)})

    def describe(self, x) -> dict:
        """{name: value in the reported unit} of a design x."""
        return {v.name: float(x[i]) * v.scale for i, v in enumerate(self.variables)}


def variables_from_table(rows) -> tuple:
    """Variables from a list of TOML tables (keys as the Variable fields)."""
    allowed = {f.name for f in dataclasses.fields(Variable)}
    required = {f.name for f in dataclasses.fields(Variable)
                if f.default is dataclasses.MISSING}
    out = []
    for row in rows:
        unknown = set(row) - allowed
        if unknown:
            raise ValueError(f"unknown variable keys {sorted(unknown)}; allowed: {sorted(allowed)}")
        if "path" not in row:
            raise ValueError(f"variable {row.get('name')!r}: no path; allowed: {PATH_FORM}")
        missing = required - set(row)
        if missing:
            raise ValueError(f"variable {row.get('name')!r}: missing keys {sorted(missing)}")
        out.append(Variable(**row).validate())
    return tuple(out)
