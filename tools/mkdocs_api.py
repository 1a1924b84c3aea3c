"""A mkdocs hook (mkdocs.yml ``hooks:``) that writes the API reference pages at build time.

One page per top-level module or subpackage of ``src/abshape`` (``api/mdp.md`` holds
``::: abshape.mdp``, which renders the package and, recursively, its modules), listed under
"API reference" in the nav in the order of the import-linter layers of pyproject.toml (core
first); ``docs/api/index.md`` gets a table of them in place of its ``<!-- api-pages -->`` line,
each with the first line of the module's docstring. Nothing is written by hand, so a new module
or subpackage appears without an edit. Private names (a leading ``_``) are left out.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path
from typing import Any

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.structure.files import File, Files
from mkdocs.structure.pages import Page

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "abshape"
NAV_TITLE = "API reference"
MARKER = "<!-- api-pages -->"


def top_level_modules() -> list[str]:
    """The public top-level modules and subpackages of abshape, in layer order (core first)."""
    found = {p.stem for p in PACKAGE.glob("*.py") if not p.name.startswith("_")}
    found |= {p.name for p in PACKAGE.iterdir()
              if p.is_dir() and not p.name.startswith("_") and (p / "__init__.py").is_file()}
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    order: list[str] = []
    for contract in pyproject.get("tool", {}).get("importlinter", {}).get("contracts", []):
        for layer in reversed(contract.get("layers", [])):
            order += [name.strip().removeprefix("abshape.") for name in layer.split("|")]
    rank = {name: i for i, name in enumerate(order)}
    return sorted(found, key=lambda name: (rank.get(name, len(rank)), name))


def summary(name: str) -> str:
    """The first line of the module's docstring, read without importing it."""
    path = PACKAGE / name / "__init__.py" if (PACKAGE / name).is_dir() else PACKAGE / f"{name}.py"
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    return doc.strip().splitlines()[0].rstrip(".") if doc else ""


def on_config(config: MkDocsConfig, **kwargs: Any) -> MkDocsConfig:
    """Fill the nav's "API reference" section with a page per module."""
    pages = [{f"abshape.{name}": f"api/{name}.md"} for name in top_level_modules()]
    for entry in config.nav or []:
        if isinstance(entry, dict) and NAV_TITLE in entry:
            entry[NAV_TITLE] = ["api/index.md", *pages]
    return config


def on_files(files: Files, config: MkDocsConfig, **kwargs: Any) -> Files:
    """Add the generated pages: each is one mkdocstrings directive."""
    for name in top_level_modules():
        files.append(File.generated(config, f"api/{name}.md", content=f"::: abshape.{name}\n"))
    return files


def on_page_markdown(markdown: str, page: Page, **kwargs: Any) -> str:
    """Put the table of API pages into ``api/index.md``."""
    if page.file.src_uri != "api/index.md" or MARKER not in markdown:
        return markdown
    rows = [f"| [abshape.{name}]({name}.md) | {summary(name)} |" for name in top_level_modules()]
    return markdown.replace(MARKER, "\n".join(["| page | what |", "|---|---|", *rows]))
