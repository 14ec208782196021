"""The benchmark workloads: one module per model, each a function returning a ``Workload``.

To add one, write ``<name>_workload(duration, dt, settle, ...) -> Workload`` in a new module
here (as :func:`quarter_car_workload` and :func:`tracked_workload`) and add it to
:data:`WORKLOADS`; the runner and the harness CLI pick it up by name.
"""

from .base import Method, Prepared, SkipRow, Workload
from .quarter_car import quarter_car_workload
from .tracked import TRACKED_UNIT_LABELS, TRACKED_UNITS, tracked_workload

__all__ = [
    "WORKLOADS",
    "WORKLOAD_DEFAULTS",
    "Method",
    "Prepared",
    "SkipRow",
    "TRACKED_UNITS",
    "TRACKED_UNIT_LABELS",
    "Workload",
    "quarter_car_workload",
    "tracked_workload",
]

WORKLOADS = {"quarter_car": quarter_car_workload, "tracked": tracked_workload}
"""name -> workload function(duration, dt, settle, ...) (``--workload``; "all" runs every one)."""

WORKLOAD_DEFAULTS = {
    # the tracked gradient without checkpointing stores every RK4 stage of 6 HPS units:
    # ~40 GB at B = 1024 x 10 s, so its memory curve runs at B = 64
    "tracked": {"curve_seeds": 64},
}
"""Per-workload defaults of options left unset on the command line."""
