"""Closing the loop with measured data: loaders of rig records (``data``), rigs that
predict them (``rig``: strut and quarter-car rigs; ``drop``: the half-car drop rig), fits
(``fit``), residual diagnostics (``diagnose``), candidate physical effects (``effects``)
and the loop that fits, diagnoses, adds an effect and validates on held-out data
(``loop``). See docs/closing_the_loop.md."""
