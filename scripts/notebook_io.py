"""Shared helpers of the notebook generators (scripts/make_*notebook*.py).

A notebook is a list of cell sources; a source starting with ``md:`` is a markdown cell,
any other a code cell. Each generator module defines ``NOTEBOOKS`` ({file name: cells})
and ``FIGURES`` ({file name: number of figures the notebook draws}) and a ``main()`` that
writes its notebooks without outputs; scripts/execute_notebooks.py regenerates and
executes them in place (the committed copies carry their outputs), and
tests/test_notebooks.py checks the committed copies against ``NOTEBOOKS``.

Every notebook ends with a cell printing one line ``NUMBERS_TAG {json}``: a few numbers
that tests/test_notebooks.py recomputes through the public API at the same size.
"""

from __future__ import annotations

from pathlib import Path

import nbformat as nbf

NB = Path(__file__).resolve().parents[1] / "notebooks"
NUMBERS_TAG = "NOTEBOOK_NUMBERS"
SIZE_NOTE = ("The committed copy of this notebook was executed by "
             "`python scripts/execute_notebooks.py` at the reduced size "
             "(`TRACKJAX_NB_SMALL=1`: {small}); unset `TRACKJAX_NB_SMALL` for the full size "
             "({full}).")


def size_note(small: str, full: str) -> str:
    """The sentence of the first markdown cell that states the executed size."""
    return SIZE_NOTE.format(small=small, full=full)


def numbers_cell(expr: str) -> str:
    """The closing code cell: ``print(NUMBERS_TAG, json.dumps(<expr>))``."""
    return f"import json\nprint({NUMBERS_TAG!r}, json.dumps({expr}))"


def build_notebook(cells: list[str]):
    """An nbformat v4 notebook (no outputs) from ``cells``."""
    nb = nbf.v4.new_notebook()
    nb.cells = [nbf.v4.new_markdown_cell(c[3:]) if c.startswith("md:") else nbf.v4.new_code_cell(c)
                for c in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def code_sources(nb) -> list[str]:
    """The sources of the code cells of a notebook, in order."""
    return [c.source for c in nb.cells if c.cell_type == "code"]


def write_notebook(name: str, cells: list[str]) -> Path:
    """Write ``notebooks/<name>`` from ``cells`` (no outputs); returns the path."""
    NB.mkdir(exist_ok=True)
    path = NB / name
    nbf.write(build_notebook(cells), path)
    print(f"written: {path}")
    return path


def write_all(notebooks: dict[str, list[str]]) -> list[Path]:
    return [write_notebook(name, cells) for name, cells in notebooks.items()]
