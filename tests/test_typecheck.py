"""The library type-checks: mypy over trackjax/ (and the modules it imports, optimize/
included) with the configuration in pyproject.toml ([tool.mypy]) reports no error."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_reports_no_errors():
    pytest.importorskip("mypy")
    proc = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, (f"mypy exited with status {proc.returncode}:\n"
                                  f"{proc.stdout}{proc.stderr}")
