"""Parameter presets (TOML, SI units), named after their source.

``load_preset(name)`` reads ``trackjax/presets/<name>.toml`` (or a path) into a dict;
``parameter_table(table)`` is one of its tables without the annotation entries; the
model-specific constructors (e.g. trackjax.vehicles.quarter_car.quarter_car_preset) turn
them into parameter pytrees, which validate themselves on construction.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

PRESET_DIR = Path(__file__).resolve().parent

__all__ = ["available_presets", "load_preset", "parameter_table", "PRESET_DIR",
           "ANNOTATION_KEYS"]

ANNOTATION_KEYS = ("source", "notes", "kind")
"""Entries of a preset table that annotate it (where a value comes from, which model kind
it selects) and are not parameter fields."""


def available_presets() -> list[str]:
    """Names of the built-in presets (trackjax/presets/*.toml), sorted."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_preset(name_or_path) -> dict:
    """Read a preset by name (see ``available_presets()``) or by path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = PRESET_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ValueError(
            f"preset = {name_or_path!r} is not known; allowed: {', '.join(available_presets())} "
            "or a path to a .toml file"
        )
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def parameter_table(table: dict) -> dict:
    """A copy of the preset ``table`` without its annotation entries (``ANNOTATION_KEYS``),
    ready to be passed as keyword arguments to a parameter class."""
    return {k: v for k, v in table.items() if k not in ANNOTATION_KEYS}
