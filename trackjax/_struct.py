"""Parameter pytrees: one decorator, static fields declared on the field, validation on
construction, and explicit parameter paths.

    @params_dataclass
    class Seed003Strut:
        p0: float                       # a traced leaf (differentiable)
        model: int = static_field(default=1)  # static configuration (hashable, part of the treedef)

        def validate(self):             # optional: called on every construction
            check_positive("strut.p0", self.p0)

``params_dataclass`` makes the class a frozen dataclass and registers it as a JAX pytree
(with attribute keys, so ``jax.tree_util.tree_flatten_with_path`` names every leaf). The
pattern follows jax-md's ``dataclasses.dataclass`` + ``static_field()`` and brax's
``struct.field(pytree_node=False)``.

Validation on construction (the choice, DESIGN.md "validation on construction"): the
class's ``validate()`` runs in ``__post_init__``, i.e. on every call of the constructor,
including ``dataclasses.replace`` and :func:`replace`, so it cannot be skipped. JAX
rebuilds pytrees with tracers, ``None`` or placeholder objects (``vmap`` axis specs,
``tree_map`` results, transposes); those rebuilds go through the registered unflatten,
which here restores the fields with ``object.__setattr__`` and does *not* call the
constructor, so no check ever sees a placeholder. A constructor call with traced leaves
(``replace(params, {"strut.p0": x})`` inside ``jit``) skips the checks of that object
(traced values cannot be checked without a host callback); the concrete boundary
(presets, loaders, CLI) has already checked the values the design started from.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from typing import Any, dataclass_transform

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["params_dataclass", "static_field", "replace", "leaf_paths", "get_path"]

_STATIC = "static"


def static_field(*, default=dataclasses.MISSING, **kw):
    """A dataclass field that is static pytree metadata (not a leaf): hashable
    configuration such as a model number, a flag or a string choice."""
    metadata = dict(kw.pop("metadata", {}) or {})
    metadata[_STATIC] = True
    if default is not dataclasses.MISSING:
        kw["default"] = default
    return dataclasses.field(metadata=metadata, **kw)


def _has_tracer(obj) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(obj))


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, static_field))
def params_dataclass(cls=None, *, frozen: bool = True):
    """Class decorator: frozen dataclass + pytree registration + validation on construction.

    Fields made with :func:`static_field` are static metadata; every other field is a
    pytree child (an array leaf or a nested parameter pytree). If the class defines
    ``validate(self)``, it is called after every constructor call whose leaves are all
    concrete (module docstring).
    """
    if cls is None:
        return lambda c: params_dataclass(c, frozen=frozen)
    user_post_init = cls.__dict__.get("__post_init__")

    def __post_init__(self):
        if user_post_init is not None:
            user_post_init(self)
        check = getattr(self, "validate", None)
        if check is not None and not _has_tracer(self):
            check()

    cls.__post_init__ = __post_init__
    cls = dataclasses.dataclass(frozen=frozen)(cls)
    fields = dataclasses.fields(cls)
    data = tuple(f.name for f in fields if not f.metadata.get(_STATIC, False))
    meta = tuple(f.name for f in fields if f.metadata.get(_STATIC, False))
    keys = tuple(jax.tree_util.GetAttrKey(n) for n in data)

    def flatten_with_keys(obj):
        children = tuple((k, getattr(obj, n)) for k, n in zip(keys, data, strict=True))
        return children, tuple(getattr(obj, n) for n in meta)

    def flatten(obj):
        return tuple(getattr(obj, n) for n in data), tuple(getattr(obj, n) for n in meta)

    def unflatten(aux, children):
        obj = object.__new__(cls)
        for n, v in zip(meta, aux, strict=True):
            object.__setattr__(obj, n, v)
        for n, v in zip(data, children, strict=True):
            object.__setattr__(obj, n, v)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    cls.__pytree_data_fields__ = data
    cls.__pytree_static_fields__ = meta
    return cls


# ---------------------------------------------------------------- explicit parameter paths

_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\]]*\])*)$")
_INDEX = re.compile(r"\[([^\]]*)\]")


def _parse_index(text: str, path: str):
    text = text.strip()
    try:
        if ":" in text:
            parts = [p.strip() for p in text.split(":")]
            if len(parts) > 3:
                raise ValueError
            return slice(*(int(p) if p else None for p in parts))
        return int(text)
    except ValueError:
        raise ValueError(
            f"parameter path {path!r}: index [{text}] is not allowed; allowed: an integer "
            "[i] or a slice [a:b] / [a:b:c]") from None


def _parse(path: str):
    """'a.b[3].c[0:2]' -> [('a', ()), ('b', (3,)), ('c', (slice(0, 2),))]."""
    if not isinstance(path, str) or not path:
        raise ValueError(f"parameter path {path!r}: allowed: a non-empty string 'field.field[i]'")
    out = []
    for seg in path.split("."):
        m = _SEGMENT.match(seg)
        if m is None:
            raise ValueError(
                f"parameter path {path!r}: segment {seg!r} is not allowed; allowed: a field "
                "name optionally followed by [i] or [a:b]")
        out.append((m.group(1), tuple(_parse_index(i, path) for i in _INDEX.findall(m.group(2)))))
    return out


def _field_names(obj):
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    if hasattr(obj, "_fields"):
        return list(obj._fields)
    return []


def _get_attr(obj, name, path):
    names = _field_names(obj)
    if name not in names:
        allowed = ", ".join(names) if names else "(none: this value has no fields)"
        raise ValueError(f"parameter path {path!r}: {type(obj).__name__} has no field "
                         f"{name!r}; allowed: {allowed}")
    return getattr(obj, name)


def _set_attr(obj, name, value):
    if dataclasses.is_dataclass(obj):
        return dataclasses.replace(obj, **{name: value})
    return obj._replace(**{name: value})


def _set_index(container, idx, value, path):
    if isinstance(container, tuple | list):
        if not isinstance(idx, int):
            raise ValueError(f"parameter path {path!r}: a slice into a {type(container).__name__} "
                             "is not allowed; allowed: an integer index")
        items = list(container)
        items[idx] = value
        return type(container)(items)
    if (dataclasses.is_dataclass(container) or hasattr(container, "_fields")
            or isinstance(container, Mapping)):
        raise ValueError(f"parameter path {path!r}: cannot index a {type(container).__name__}")
    arr = jnp.asarray(container)
    if arr.ndim == 0:
        raise ValueError(f"parameter path {path!r}: the field is a scalar; allowed: no index")
    return arr.at[idx].set(value)


def _get_index(container, idx, path="?"):
    if isinstance(container, tuple | list):
        return container[idx]
    arr = jnp.asarray(container)
    if arr.ndim == 0:
        raise ValueError(f"parameter path {path!r}: the field is a scalar; allowed: no index")
    return arr[idx]


def get_path(tree, path: str):
    """The value at ``path`` (e.g. ``"suspension.unit.d"``, ``"units[2].p0"``)."""
    obj = tree
    for name, idxs in _parse(path):
        obj = _get_attr(obj, name, path)
        for i in idxs:
            obj = _get_index(obj, i, path)
    return obj


def _replace_one(obj, segs, value, path):
    (name, idxs), rest = segs[0], segs[1:]
    child = _get_attr(obj, name, path)
    return _set_attr(obj, name, _replace_in(child, idxs, rest, value, path))


def _replace_in(child, idxs, rest, value, path):
    if idxs:
        inner = _get_index(child, idxs[0], path)
        new_inner = _replace_in(inner, idxs[1:], rest, value, path)
        return _set_index(child, idxs[0], new_inner, path)
    if rest:
        return _replace_one(child, rest, value, path)
    return value


def replace(tree, updates: Mapping[str, Any]):
    """A copy of the parameter pytree ``tree`` with the values at the given paths replaced.

    ``updates`` maps explicit paths to values, in the spirit of brax's ``tree_replace``::

        replace(params, {"suspension.unit.d": x, "suspension.unit.p0[0:3]": y})

    A path is dot-separated field names, each optionally indexed: ``[i]`` into a tuple or
    an array leaf, ``[a:b]`` into an array leaf (the slice is set with ``.at[].set``, so a
    traced value works inside ``jit``). Every rebuilt dataclass goes through its
    constructor, so its validation runs on concrete values. An unknown field or a bad
    index raises ``ValueError`` naming the path and the allowed fields.
    """
    if not isinstance(updates, Mapping):
        raise TypeError("replace(tree, updates): updates must be a mapping {path: value}")
    for path, value in updates.items():
        tree = _replace_one(tree, _parse(path), value, path)
    return tree


def _key_text(k) -> str:
    if isinstance(k, jax.tree_util.GetAttrKey):
        return f".{k.name}"
    if isinstance(k, jax.tree_util.SequenceKey):
        return f"[{k.idx}]"
    if isinstance(k, jax.tree_util.DictKey):
        return f"[{k.key!r}]"
    return str(k)


def leaf_paths(tree) -> list[str]:
    """The path of every array leaf of ``tree`` (the names :func:`replace` accepts)."""
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return ["".join(_key_text(k) for k in kp).lstrip(".") for kp, _ in flat]


def is_concrete(*values) -> bool:
    """True if no value holds a JAX tracer (cross-field checks need concrete numbers)."""
    return not any(_has_tracer(v) for v in values)


def as_float(value) -> float:
    return float(np.asarray(value))
