"""Small shared I/O helpers: JSON-ready conversion and atomic writes.

Every results JSON in trackjax, optimize/, benchmarks/ and scripts/ goes through
:func:`write_json`: numpy / JAX scalars and arrays become numbers and lists, non-finite
floats become ``null`` (never a NaN in a file; ``allow_nan=False`` enforces it), paths
under the repository become relative (trackjax._paths.portable), and the file is written
atomically (a temporary file in the same folder, then ``os.replace``), so an interrupted
run never leaves a truncated result.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from trackjax._paths import portable

__all__ = ["json_ready", "write_json", "write_text", "read_json"]


def json_ready(obj, digits: int | None = None):
    """``obj`` as plain JSON types. Non-finite floats -> None; ``digits`` (optional)
    rounds floats to that many significant digits (for committed, diff-friendly files)."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v, digits) for v in obj]
    if hasattr(obj, "_asdict"):
        return json_ready(obj._asdict(), digits)
    if isinstance(obj, Path):
        return portable(str(obj))
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, str) or obj is None:
        return obj
    if hasattr(obj, "shape") and hasattr(obj, "dtype"):
        arr = np.asarray(obj)
        if arr.dtype.kind in "biuf":
            return json_ready(arr.tolist() if arr.ndim else arr.item(), digits)
        return json_ready(arr.tolist(), digits)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        if not math.isfinite(v):
            return None
        if digits is not None and v != 0.0:
            v = float(f"{v:.{digits}g}")
        return v
    return str(obj)


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (parent folders created). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json(path, obj, *, indent: int | None = 1, digits: int | None = None,
               relative_paths: bool = True) -> Path:
    """``obj`` (json_ready) to ``path`` atomically; repository paths made relative."""
    text = json.dumps(json_ready(obj, digits), indent=indent, allow_nan=False)
    if relative_paths:
        text = portable(text)
    return write_text(path, text + "\n")


def read_json(path):
    return json.loads(Path(path).read_text())
