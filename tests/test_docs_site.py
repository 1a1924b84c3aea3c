"""The documentation site builds with warnings as errors, and documents the whole public API.

"Public" (as docs/api/index.md states it): every module of abshape whose dotted path has no
part starting with ``_`` (``__main__`` is an entry point, not API); in it, each function (numba
dispatchers included) and class that the module itself defines under a name without a leading
``_``, and each such name of its ``__all__``. Each must have an anchor in the built API pages:
``id="abshape.mdp.solvers.value_iteration"``; a re-export of ``__all__`` either under the package
(``id="abshape.mdp.value_iteration"``) or where its object is defined.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

import abshape

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("mkdocs")
pytest.importorskip("mkdocstrings_handlers.python")


def public_modules() -> list[ModuleType]:
    """Every public module of abshape, imported; one whose optional extra is missing is skipped."""
    names = ["abshape"] + [
        m.name for m in pkgutil.walk_packages(abshape.__path__, "abshape.")
        if not any(part.startswith("_") for part in m.name.split("."))
    ]
    modules = []
    for name in names:
        try:
            modules.append(importlib.import_module(name))
        except ImportError as err:  # an optional extra (torch, ray, ltlf2dfa) not installed
            if not err.name or err.name.split(".")[0] == "abshape":
                raise
    return modules


def public_names(module: ModuleType) -> list[str]:
    """The names of ``module`` that the API reference must show."""
    def defined_here(obj: object) -> bool:
        func = getattr(obj, "py_func", obj)  # a numba dispatcher wraps its Python function
        return ((inspect.isclass(obj) or inspect.isfunction(func))
                and getattr(func, "__module__", None) == module.__name__)

    own = {name for name, obj in vars(module).items()
           if not name.startswith("_") and defined_here(obj)}
    exported = {name for name in getattr(module, "__all__", ()) if not name.startswith("_")}
    return sorted(own | exported)


def places(module: ModuleType, name: str) -> set[str]:
    """Where the API reference may show ``module.name``: under the module, or, for a re-export
    (a package's lazy ``__getattr__`` ones included), where the object is defined."""
    out = {f"{module.__name__}.{name}"}
    obj = getattr(module, name, None)
    obj = getattr(obj, "py_func", obj)
    home, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(home, str) and home.startswith("abshape") and isinstance(qualname, str):
        out.add(f"{home}.{qualname}")
    return out


def test_public_api_definition_finds_known_names():
    """The walk itself: known public objects are in, private ones and __main__ are out."""
    found = {m.__name__: public_names(m) for m in public_modules()}
    assert "value_iteration" in found["abshape.mdp.solvers"]
    assert "value_iteration" in found["abshape.mdp"]            # the package's re-export
    assert "GridEnv" in found["abshape.envs.grid"]
    assert "AbshapeError" in found["abshape"]
    assert "shaping_bonus" in found["abshape.shaping.bonus"]    # a numba-compiled function
    assert "abshape._registration" not in found and "abshape.cli.__main__" not in found
    assert all(not n.startswith("_") for names in found.values() for n in names)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # `make test` builds the site (`make docs`, --strict) just before pytest and names it in
    # ABSHAPE_DOCS_SITE: the checks below read that build instead of building it again (half
    # a minute). Without the variable the test builds the site itself.
    built = os.environ.get("ABSHAPE_DOCS_SITE")
    if built:
        assert (Path(built) / "index.html").is_file(), f"ABSHAPE_DOCS_SITE={built}: no site there"
        return Path(built)
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--site-dir", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stdout}\n{done.stderr}"
    return out


def test_site_has_the_pages(site: Path):
    for page in ("index", "guide", "experiments", "analysis", "design", "api/index", "api/mdp"):
        assert (site / f"{page}.html").is_file(), page
    guide = (site / "guide.html").read_text(encoding="utf-8")
    assert "abshape/Rooms8AbstractC-v0" in guide  # the env table of the guide is on the site


def test_every_public_object_is_in_the_api_reference(site: Path):
    html = "".join(p.read_text(encoding="utf-8") for p in sorted((site / "api").glob("*.html")))
    anchors = set(re.findall(r'id="(abshape[\w.]*)"', html))
    missing = [m.__name__ for m in public_modules() if m.__name__ not in anchors]
    missing += [f"{m.__name__}.{n}" for m in public_modules() for n in public_names(m)
                if not anchors & places(m, n)]
    assert not missing, f"not in the API reference (docs/api/*.md, mkdocs.yml): {missing}"
    assert len(anchors) > 500
