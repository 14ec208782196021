#!/usr/bin/env bash
# Install trackjax with every dependency at its declared floor (pyproject.toml) in a fresh
# virtualenv and run a smoke subset of the tests, so the floors stay true.
#
#     bash scripts/check_floors.sh [VENV_DIR]      (default /tmp/trackjax-floors)
#
# The pins below must equal the ">=" floors of pyproject.toml's dependencies.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-/tmp/trackjax-floors}"
rm -rf "$venv"
python3 -m venv "$venv"
# shellcheck disable=SC1091
source "$venv/bin/activate"
python3 -m pip install --upgrade pip >/dev/null
cat > "$venv/floors.txt" <<'PINS'
jax==0.7.2
jaxlib==0.7.2
optax==0.2.4
numpy==2.0.2
matplotlib==3.9.0
scipy==1.13.0
diffrax==0.7.0
xarray==2024.6.0
tqdm==4.60.0
cmaes==0.13.0
PINS
python3 -m pip install ".[test]" -c "$venv/floors.txt"
python3 -m pip list 2>/dev/null | grep -E "^(jax|jaxlib|optax|numpy|matplotlib|scipy|diffrax|xarray|tqdm|cmaes) "
python3 -m pytest -q -p no:cacheprovider tests/test_simulate.py tests/test_batch.py \
    tests/test_progress_io.py tests/test_metrics.py tests/test_quarter_car.py \
    tests/test_adaptive.py tests/test_histories.py tests/test_scipy_equivalence.py \
    tests/test_gradient_free.py
