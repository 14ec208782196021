"""Pytree registration of the frozen parameter dataclasses (DESIGN.md item 1)."""

from __future__ import annotations

import dataclasses

import jax


def register_params(cls, meta=()):
    """Register a frozen dataclass as a pytree: every field is a (traced) leaf except
    the names in ``meta``, which are static (hashable configuration). Returns ``cls``."""
    names = [f.name for f in dataclasses.fields(cls)]
    jax.tree_util.register_dataclass(
        cls, data_fields=[n for n in names if n not in meta], meta_fields=list(meta))
    return cls
