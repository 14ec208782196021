"""Parameter specifications shared by the rig models (effects.py, rig.py) and fit.py.

A rig to be identified (trackjax.protocols.Rig) exposes ``param_spec(data) ->
dict[str, ParamSpec]`` and ``predict(theta: dict[str, jax.Array], data) -> jax.Array``.
``fit.py`` maps each parameter to an unconstrained variable:

* ``transform="log"``   value = exp(u)            (positive parameters; the default)
* ``transform="logit"`` value = lo + (hi-lo)/(1+exp(-u))   (bounded parameters)
* ``transform="none"``  value = u                 (free sign, e.g. a displacement offset)
"""

from __future__ import annotations

import dataclasses

__all__ = ["ParamSpec"]


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One identifiable parameter.

    value: initial value (SI unit ``unit``); transform: "log", "logit" or "none";
    lower/upper: bounds for "logit" (and the range multi-start draws from for the
    others; None = value/10 .. value*10 for "log", value -/+ scale for "none");
    scale: typical magnitude for "none" parameters; unit and doc: for reports;
    effect: name of the effect that owns it ("base" for the base model);
    prior_mean, prior_sd: a Gaussian prior (MAP, fit.py "Priors"): on log(value) with
    standard deviation prior_sd (relative width, e.g. 0.1 = 10 %) for positive parameters
    ("log", and "logit" with lower >= 0), on the value itself (sd in the spec unit) for the
    others; None: no prior (the parameter's range, if any, still holds); prior_weak: a
    range-like default prior, not information (fit.py leaves it out of the
    identifiability test).
    """

    value: float
    transform: str = "log"
    lower: float | None = None
    upper: float | None = None
    scale: float = 1.0
    unit: str = ""
    doc: str = ""
    effect: str = "base"
    prior_mean: float | None = None
    prior_sd: float | None = None
    prior_weak: bool = False

    def __post_init__(self):
        if self.transform not in ("log", "logit", "none"):
            raise ValueError(f"transform = {self.transform!r}; allowed: log, logit, none")
        if self.transform == "log" and not self.value > 0:
            raise ValueError(f"ParamSpec value = {self.value!r} with transform 'log'; "
                             "allowed: value > 0")
        if self.transform == "logit":
            if self.lower is None or self.upper is None or not self.lower < self.value < self.upper:
                raise ValueError(
                    f"ParamSpec lower = {self.lower!r}, value = {self.value!r}, upper = "
                    f"{self.upper!r} with transform 'logit'; allowed: lower < value < upper"
                )
        if (self.prior_mean is None) != (self.prior_sd is None):
            raise ValueError(f"prior_mean = {self.prior_mean!r}, prior_sd = {self.prior_sd!r}; "
                             "allowed: both given or both None")
        if self.prior_sd is not None:
            if not self.prior_sd > 0:
                raise ValueError(f"prior_sd = {self.prior_sd!r}; allowed: > 0")
            if self.positive and not self.prior_mean > 0:
                raise ValueError(f"prior_mean = {self.prior_mean!r} of a positive parameter; "
                                 "allowed: > 0")

    @property
    def positive(self) -> bool:
        """True when the parameter is positive by construction (its prior acts on log)."""
        return self.transform == "log" or (self.transform == "logit" and self.lower is not None
                                            and self.lower >= 0)
