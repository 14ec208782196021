"""Vehicle models. Public names of the seed-002 platform and its suspension elements are
re-exported here (the other vehicle modules are imported by their module path)."""

from trackjax.vehicles.platform import (
    PLATFORM_CONFIGS,
    AxleSet,
    PlatformModel,
    PlatformParams,
    PlatformState,
    platform_inputs,
    platform_preset,
    wheel_envelope,
)
from trackjax.vehicles.suspension import RotaryArm, SpringPack, TorsionBar, WheelDamper

__all__ = [
    "PLATFORM_CONFIGS",
    "AxleSet",
    "PlatformModel",
    "PlatformParams",
    "PlatformState",
    "RotaryArm",
    "SpringPack",
    "TorsionBar",
    "WheelDamper",
    "platform_inputs",
    "platform_preset",
    "wheel_envelope",
]
