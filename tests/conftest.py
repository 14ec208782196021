"""Test configuration (DESIGN.md item 9), as diffrax's test/conftest.py: float64
everywhere, strict rank promotion (a silent broadcast between a (N,) wheel leaf and an
(N, N) or (1,) array is an error) and strict dtype promotion (no implicit int -> float or
float -> complex promotion of arrays; Python scalars stay weakly typed); the
persistent compilation cache off; and the shared-data path."""

import os
from pathlib import Path

import jax
import pytest

# hermetic: the commands run in-process by the tests do not write JAX's persistent
# compilation cache into the user's home (tests/test_cache.py sets its own folder)
os.environ.setdefault("TRACKJAX_CACHE_DIR", "off")

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture
def shared_data():
    """Path to ../shared/data; skips the test cleanly when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"measured data not present at {SHARED_DATA}")
    return SHARED_DATA
