"""The API reference builds from the docstrings (scripts/build_api_docs.py, pdoc), so it
cannot rot: every module renders, every public name is on its page with a docstring."""

import importlib
import inspect
import sys

import pytest

from trackjax._paths import REPO

pytest.importorskip("pdoc")
sys.path.insert(0, str(REPO / "scripts"))
import build_api_docs  # noqa: E402


def test_api_reference_builds(tmp_path):
    names, msgs = build_api_docs.build(tmp_path)
    # pdoc cannot resolve the string annotations of a NamedTuple's generated __init__
    # (a known pdoc limitation with ``from __future__ import annotations``); anything
    # else it reports is a real defect of a docstring or signature
    real = [m for m in msgs if not (m.startswith("Error parsing type annotation ForwardRef")
                                    and ".__init__." in m)]
    assert not real, real
    for name in names:
        page = tmp_path / (name.replace(".", "/") + ".html")
        assert page.is_file(), f"no API page for {name}"
    top = (tmp_path / "trackjax.html").read_text()
    import trackjax

    for public in trackjax.__all__:
        assert f'id="{public}"' in top, f"trackjax.{public} missing from the API reference"


def test_every_public_name_has_a_docstring():
    missing = []
    for name in build_api_docs.modules():
        mod = importlib.import_module(name)
        if not (mod.__doc__ or "").strip():
            missing.append(name)
        for public in getattr(mod, "__all__", []):
            obj = getattr(mod, public, None)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and not inspect.getdoc(obj):
                missing.append(f"{name}.{public}")
    assert not missing, f"public names without a docstring: {missing}"
