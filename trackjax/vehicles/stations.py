"""Road-wheel stations along the hull, shared by the in-plane and platform models.

Stations x_i are the wheel positions from the CG along the hull [m], forward positive,
wheel 0 at the front: strictly decreasing. A road point reaches wheel i later than the
front wheel by (x_0 - x_i)/v at speed v (the offsets of trackjax.road.wheel_inputs).
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_stations", "station_offsets"]


def check_stations(stations) -> None:
    """Reject stations that are not a 1-D array of >= 2 finite, strictly decreasing
    values [m], naming the first pair out of order (concrete values only)."""
    x = np.asarray(stations, dtype=float)
    if x.ndim != 1 or x.size < 2 or not np.all(np.isfinite(x)):
        raise ValueError(f"stations = {stations!r}; allowed: 1-D, >= 2 finite values [m]")
    if np.any(np.diff(x) >= 0.0):
        k = int(np.argmax(np.diff(x) >= 0.0)) + 1
        raise ValueError(
            f"stations out of order: stations[{k}] = {float(x[k])!r} m is not behind "
            f"stations[{k - 1}] = {float(x[k - 1])!r} m; allowed: strictly decreasing "
            "(front wheel first, x forward from the CG)")


def station_offsets(stations) -> tuple:
    """Distances x_0 - x_i [m] of every wheel behind the front wheel (concrete)."""
    x = np.asarray(stations, dtype=float)
    return tuple(x[0] - x)
