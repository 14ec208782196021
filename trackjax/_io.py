"""Small shared I/O helpers: JSON-ready conversion and atomic writes.

Every results JSON in trackjax, optimize/, benchmarks/ and scripts/ goes through
:func:`write_json`: numpy / JAX scalars and arrays become numbers and lists, non-finite
floats become ``null`` (never a NaN in a file; ``allow_nan=False`` enforces it), paths
under the repository become relative (trackjax._paths.portable), and the file is written
atomically (a temporary file in the same folder, then ``os.replace``), so an interrupted
run never leaves a truncated result. A results object (a dict) is stamped with
:func:`provenance` under the key ``"provenance"``: package versions, the git commit of the
checkout the code ran from (``null`` outside a git checkout) and the command line.
"""

from __future__ import annotations

import functools
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from trackjax._paths import portable

__all__ = ["json_ready", "write_json", "write_text", "read_json", "provenance"]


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


def write_text(path, text: str, *, relative_paths: bool = True) -> Path:
    """Write ``text`` to ``path`` atomically (parent folders created), with repository
    paths made relative (``relative_paths``; trackjax._paths.portable). Returns the path."""
    if relative_paths:
        text = portable(text)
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


_PACKAGES = ("trackjax", "jax", "jaxlib", "numpy", "scipy", "optax", "matplotlib")


def _git_state() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout holding this package; (None, None) outside one."""
    from trackjax._paths import REPO

    if not (REPO / ".git").exists():
        return None, None
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True)
        status = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain",
                                 "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit.stdout.strip() or None, bool(status.stdout.strip())


@functools.cache
def _versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance(argv: list[str] | None = None) -> dict:
    """Where a result came from: package versions, git commit (+ whether the checkout had
    uncommitted changes to tracked files) and the command line (``argv``, default
    ``sys.argv``; repository paths made relative)."""
    commit, dirty = _git_state()
    argv = list(sys.argv if argv is None else argv)
    if argv:
        argv[0] = Path(argv[0]).name
    return {"versions": _versions(), "git_commit": commit, "git_dirty": dirty,
            "command": portable(" ".join(argv))}


def write_json(path, obj, *, indent: int | None = 1, digits: int | None = None,
               relative_paths: bool = True, stamp: bool = True) -> Path:
    """``obj`` (json_ready) to ``path`` atomically; repository paths made relative. A dict
    is stamped with :func:`provenance` (key ``"provenance"``) unless ``stamp`` is False
    (checkpoints and data files, or an object that already carries one)."""
    if stamp and isinstance(obj, dict) and "provenance" not in obj:
        obj = {**obj, "provenance": provenance()}
    text = json.dumps(json_ready(obj, digits), indent=indent, allow_nan=False)
    return write_text(path, text + "\n", relative_paths=relative_paths)


def read_json(path):
    """The JSON file at ``path`` as Python objects."""
    return json.loads(Path(path).read_text())
