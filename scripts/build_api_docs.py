"""Build the API reference (HTML) from the docstrings with pdoc.

    python scripts/build_api_docs.py [--out docs/api]

Documents trackjax (its public API, trackjax.__all__, on the top page and every module
of the package on its own page) and optimize/. Docstrings are reStructuredText. The test
suite builds it into a temporary folder (tests/test_apidoc.py), so the reference cannot
rot; the built HTML is not committed.
"""

from __future__ import annotations

import argparse
import pkgutil
import warnings
from pathlib import Path


def modules() -> list[str]:
    """Every module of trackjax and optimize, by name (subpackages once, with children)."""
    import optimize
    import trackjax

    names = []
    for pkg in (trackjax, optimize):
        names.append(pkg.__name__)
        names += [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
                  if not m.name.endswith(".__main__")]  # importing one runs the command
    return names


def build(out: Path) -> tuple[list[str], list[str]]:
    """Render every module of :func:`modules` into ``out``; returns (modules, warnings),
    the warnings being pdoc's own (a module repeated through its package is not one)."""
    import pdoc
    import pdoc.render

    names = modules()
    pdoc.render.configure(docformat="restructuredtext")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*names, output_directory=Path(out))
    msgs = [str(w.message) for w in caught if "has already been added" not in str(w.message)]
    return names, msgs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/api", help="output folder (default: docs/api)")
    a = ap.parse_args(argv)
    names, msgs = build(Path(a.out))
    for m in msgs:
        print(f"pdoc: {m}")
    print(f"API reference: {len(names)} modules in {a.out}/index.html")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
