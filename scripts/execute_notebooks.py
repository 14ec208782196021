"""Regenerate every notebook from its generator and execute it in place (the committed copies).

    python scripts/execute_notebooks.py                 # all notebooks
    python scripts/execute_notebooks.py quarter_car     # those whose name contains a word

Size: every committed notebook is executed at the reduced size, ``TRACKJAX_NB_SMALL=1``
(each notebook's first markdown cell states what that size is, and how to run it at full
size). The kernel is ``python3`` (nbclient), the working directory ``notebooks/``; the
measured data of closing_the_loop.ipynb are read from ``TRACKJAX_SHARED_DATA`` (default
``../shared/data`` beside the repository). The outputs are kept, PNG figures included
(inline backend, figure dpi ``NB_DPI``), so that the notebooks read on GitHub with their
figures; tests/test_notebooks.py checks the committed copies (code equal to the
generators', executed, figures present, printed numbers equal to the public API's) without
re-executing them. Each notebook's execution time is printed.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

import nbformat
from notebook_io import NB, build_notebook

REPO = Path(__file__).resolve().parents[1]
GENERATORS = ("make_notebooks", "make_design_notebook", "make_tracked_notebook",
              "make_platform_notebook", "make_explore_notebook")
NB_DPI = 72  # inline figures: small committed notebooks
TIMEOUT_S = 1800  # per cell


def all_notebooks() -> dict:
    """{file name: (cells, number of figures)} over every generator."""
    out = {}
    for g in GENERATORS:
        mod = importlib.import_module(g)
        for name, cells in mod.NOTEBOOKS.items():
            out[name] = (cells, mod.FIGURES[name])
    return out


def execute(name: str, cells: list[str]) -> float:
    """Build notebooks/<name> from ``cells``, execute it, write it with outputs; seconds."""
    nb = build_notebook(cells)
    env = {"TRACKJAX_NB_SMALL": "1",
           "TRACKJAX_SHARED_DATA": os.environ.get("TRACKJAX_SHARED_DATA",
                                                  str(REPO.parent / "shared" / "data")),
           "MPLBACKEND": "module://matplotlib_inline.backend_inline",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO),
                                                       os.environ.get("PYTHONPATH")]))}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits the environment
    t0 = time.time()
    try:
        from nbclient import NotebookClient  # the notebooks extra (pip install ".[notebooks]")

        client = NotebookClient(nb, timeout=TIMEOUT_S, kernel_name="python3",
                                resources={"metadata": {"path": str(NB)}})
        with_dpi = nbformat.v4.new_code_cell(
            f"import matplotlib\nmatplotlib.rcParams['figure.dpi'] = {NB_DPI}")
        # the dpi setting runs first, then is dropped: the committed cells are the generator's
        nb.cells.insert(0, with_dpi)
        client.execute()
        nb.cells.pop(0)
        for i, c in enumerate(c for c in nb.cells if c.cell_type == "code"):
            c.execution_count = i + 1
            for o in c.get("outputs", []):
                if "execution_count" in o:
                    o["execution_count"] = i + 1
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    portable_outputs(nb)
    nbformat.write(nb, NB / name)
    return time.time() - t0


def portable_outputs(nb) -> None:
    """Repository paths in the printed outputs (warnings name their source file) written
    relative, as in every committed file (trackjax._paths.portable)."""
    from trackjax._paths import portable

    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            if "text" in o:
                o["text"] = portable(o["text"])
            if "text/plain" in o.get("data", {}):
                o["data"]["text/plain"] = portable(o["data"]["text/plain"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("only", nargs="*", help="execute only notebooks whose name contains one "
                    "of these words (default: all)")
    args = ap.parse_args(argv)
    t_all = time.time()
    for name, (cells, _) in all_notebooks().items():
        if args.only and not any(w in name for w in args.only):
            continue
        dt = execute(name, cells)
        size = (NB / name).stat().st_size
        print(f"{name}: executed in {dt:.0f} s, {size / 1e6:.2f} MB", flush=True)
    print(f"total {time.time() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
