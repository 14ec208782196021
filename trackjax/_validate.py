"""Boundary validation helpers (DESIGN.md item 7).

Every public constructor, preset loader and CLI entry point checks its inputs with these
helpers, so that a bad value is rejected with a message naming the field and the allowed
range. Nothing is clipped. They are meant to be called on concrete (non-traced) values;
on traced values they are no-ops so that the same constructor works inside `jit`.
"""

from __future__ import annotations

import math

import jax
import numpy as np


def _concrete(value):
    """Return a numpy array for concrete values, or None for JAX tracers."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"expected a number, got {value!r}") from exc


def check_finite(name: str, value) -> None:
    arr = _concrete(value)
    if arr is None:
        return
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (got {value!r}); allowed: finite real numbers")


def check_positive(name: str, value, unit: str = "") -> None:
    """Reject value <= 0, NaN or inf, naming the field and the allowed range."""
    arr = _concrete(value)
    if arr is None:
        return
    u = f" {unit}" if unit else ""
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} = {value!r}{u} is not allowed; allowed range: > 0{u} (finite)")


def check_nonnegative(name: str, value, unit: str = "") -> None:
    arr = _concrete(value)
    if arr is None:
        return
    u = f" {unit}" if unit else ""
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} = {value!r}{u} is not allowed; allowed range: >= 0{u} (finite)")


def check_range(name: str, value, lo: float, hi: float, unit: str = "",
                lo_open: bool = False, hi_open: bool = False) -> None:
    """Reject values outside [lo, hi] (or open ends), naming the field and the range."""
    arr = _concrete(value)
    if arr is None:
        return
    u = f" {unit}" if unit else ""
    bad = ~np.isfinite(arr)
    bad |= (arr <= lo) if lo_open else (arr < lo)
    bad |= (arr >= hi) if hi_open else (arr > hi)
    if np.any(bad):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        hi_s = "inf" if math.isinf(hi) else f"{hi:g}"
        raise ValueError(
            f"{name} = {value!r}{u} is out of range; allowed range: {lb}{lo:g}, {hi_s}{rb}{u}"
        )


def check_choice(name: str, value, choices) -> None:
    if value not in choices:
        allowed = ", ".join(map(str, choices))
        raise ValueError(f"{name} = {value!r} is not known; allowed: {allowed}")
