"""JAX's persistent compilation cache of the commands (trackjax/cache.py).

The folder comes from the environment, "off" switches it off, the command writes compiled
programs into it, a second identical command reads them back (JAX's cache-hit event) and
prints the same numbers, and ``--no-cache`` writes nothing.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from trackjax.cache import cache_dir

REPO = Path(__file__).resolve().parents[1]

# a command run in a subprocess with JAX's cache-hit/miss events counted
RUNNER = """
import json, sys
import jax.monitoring
counts = {"hits": 0, "misses": 0}
def on_event(name, **kw):
    if name == "/jax/compilation_cache/cache_hits":
        counts["hits"] += 1
    if name == "/jax/compilation_cache/cache_misses":
        counts["misses"] += 1
jax.monitoring.register_event_listener(on_event)
from trackjax.cli import main
rc = main(sys.argv[1:])
print("CACHE_COUNTS " + json.dumps(counts))
sys.exit(rc)
"""


@pytest.mark.parametrize("value", ["off", "0", "none", "", "OFF "])
def test_off_values(monkeypatch, value):
    monkeypatch.setenv("TRACKJAX_CACHE_DIR", value)
    assert cache_dir() is None


def test_folder_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("TRACKJAX_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("TRACKJAX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "trackjax" / "jax"


def _run(tmp_path, cache, *extra):
    env = dict(os.environ, TRACKJAX_CACHE_DIR=str(cache), JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)
    cmd = [sys.executable, "-c", RUNNER, *extra, "simulate", "quarter-car", "--seeds", "2",
           "--duration", "0.5", "--settle", "0.1", "--no-figure", "--quiet",
           "--out", str(tmp_path / "out")]
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("CACHE_COUNTS ")][-1]
    metrics = json.loads((tmp_path / "out" / "quarter_car_metrics.json").read_text())
    metrics.pop("provenance", None)
    return json.loads(line.split(" ", 1)[1]), metrics


def test_command_writes_and_reads_the_cache(tmp_path):
    cache = tmp_path / "cache"
    first, m1 = _run(tmp_path, cache)
    entries = sorted(p.name for p in cache.iterdir())
    assert first["misses"] >= 1 and entries, (first, entries)
    second, m2 = _run(tmp_path, cache)
    # every program the first run cached is read back; a program whose compile time sits
    # near the cache's threshold (trackjax.cache.MIN_COMPILE_S) may be written by the
    # second run only, when the machine is loaded, so the entries may grow but not change
    assert second["hits"] >= len(entries), (second, entries)
    assert set(entries) <= {p.name for p in cache.iterdir()}
    assert m1 == m2  # the same numbers from the cached programs


def test_no_cache_writes_nothing(tmp_path):
    cache = tmp_path / "cache"
    counts, _ = _run(tmp_path, cache, "--no-cache")
    assert counts["hits"] == 0
    assert not cache.exists() or not any(cache.iterdir())
