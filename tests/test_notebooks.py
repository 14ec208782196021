"""Execute the notebooks on a reduced size (TRACKJAX_NB_SMALL=1)."""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from tests.conftest import SHARED_DATA

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"


def _run(name, tmp_path):
    nb = nbformat.read(NB_DIR / name, as_version=4)
    os.environ["TRACKJAX_NB_SMALL"] = "1"
    os.environ["TRACKJAX_SHARED_DATA"] = str(SHARED_DATA)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(NB_DIR)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors


def test_quarter_car_notebook(tmp_path):
    _run("quarter_car.ipynb", tmp_path)


def test_closing_the_loop_notebook(tmp_path):
    if not (SHARED_DATA / "damper_dyno").is_dir():
        pytest.skip(f"measured data not present at {SHARED_DATA}")
    _run("closing_the_loop.ipynb", tmp_path)


def test_design_optimisation_notebook(tmp_path):
    _run("design_optimisation.ipynb", tmp_path)


def test_platform_2s1_notebook(tmp_path):
    _run("platform_2s1.ipynb", tmp_path)
