"""JAX's persistent compilation cache for the commands and studies (on by default there).

A compiled XLA program is written to disk the first time and read back by every later
process that compiles the same program (same JAX/jaxlib version, same shapes, dtypes,
flags and device count): a repeated ``trackjax simulate tracked ...`` or study skips
XLA's compile and pays only tracing and lowering (benchmarks/README.md, "Compile time").
See https://docs.jax.dev/en/latest/persistent_compilation_cache.html.

Where: ``$TRACKJAX_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/trackjax/jax`` (default
``~/.cache/trackjax/jax``). Off: ``TRACKJAX_CACHE_DIR=off`` (also ``0``, ``none`` or the
empty string), or ``trackjax --no-cache ...``. Programs that compile in under
``MIN_COMPILE_S`` are not written (they are cheaper to compile than to read). The cache
holds only compiled programs, never results; delete the folder to clear it.

The library itself never turns the cache on: ``import trackjax`` leaves JAX's
configuration alone; the CLI (trackjax.cli), ``python -m optimize`` and the study scripts
call :func:`enable_compilation_cache` at start-up.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["enable_compilation_cache", "cache_dir", "MIN_COMPILE_S"]

MIN_COMPILE_S = 0.5
_OFF = {"", "0", "off", "none", "false", "no"}


def cache_dir() -> Path | None:
    """The cache folder from the environment (module doc), or None when switched off."""
    env = os.environ.get("TRACKJAX_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "trackjax" / "jax"


def enable_compilation_cache(enabled: bool = True) -> Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_dir` (module doc).

    Returns the folder, or None when the cache is off (``enabled=False`` or the
    environment says so); then JAX's own setting is left as it was. A folder that cannot
    be created leaves the cache off with a warning (a read-only home must not stop a run).
    """
    path = cache_dir() if enabled else None
    if path is None:
        return None
    import jax

    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        import warnings

        warnings.warn(f"compilation cache off: cannot create {path} ({exc})", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
