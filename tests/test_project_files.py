"""CITATION.cff and CHANGELOG.md agree with the package they describe."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

import abshape
from abshape.core import PAPER_TITLE

ROOT = Path(__file__).resolve().parents[1]
PAPER_AUTHORS = ["Cipollone", "De Giacomo", "Favorito", "Iocchi", "Patrizi"]


def test_citation_names_this_version_and_the_paper():
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    version = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"][
        "version"]
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == version == abshape.__version__
    assert cff["license"] == "MIT"
    [paper] = cff["references"]
    assert [a["family-names"] for a in paper["authors"]] == PAPER_AUTHORS
    # The title as the package spells it (abshape.core.PAPER_TITLE, quoted by the README).
    assert paper["title"] == PAPER_TITLE
    assert PAPER_TITLE in " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())


def test_changelog_has_unreleased_and_this_version():
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    headings = re.findall(r"^## \[([^\]]+)\]", text, flags=re.MULTILINE)
    assert headings[0] == "Unreleased"
    assert abshape.__version__ in headings
