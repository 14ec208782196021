"""Shared writer of the notebook generators (scripts/make_*notebook*.py).

A notebook is a list of cell sources; a source starting with ``md:`` is a markdown cell,
any other a code cell. The notebooks are written without outputs (the test suite
executes them).
"""

from __future__ import annotations

from pathlib import Path

import nbformat as nbf

NB = Path(__file__).resolve().parents[1] / "notebooks"


def write_notebook(name: str, cells: list[str]) -> Path:
    """Write ``notebooks/<name>`` from ``cells``; returns the path."""
    nb = nbf.v4.new_notebook()
    nb.cells = [nbf.v4.new_markdown_cell(c[3:]) if c.startswith("md:") else nbf.v4.new_code_cell(c)
                for c in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    NB.mkdir(exist_ok=True)
    path = NB / name
    nbf.write(nb, path)
    print(f"written: {path}")
    return path
