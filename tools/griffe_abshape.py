"""A griffe extension for the API reference (mkdocs.yml): abshape's docstring conventions.

Two conventions of the docstrings that griffe's Google parser does not read as intended:

- ``Example:`` (singular, as Napoleon accepts it) opens an examples section; griffe knows only
  ``Examples:`` and would render the doctest as Markdown (its output lines as broken links).
- Sphinx roles (``:func:`~abshape.mdp.value_iteration```, ``:data:`TIME_LIMITS```) name
  objects; Markdown has no roles, so they become inline code (``~`` keeps the last part).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_EXAMPLE = re.compile(r"^(\s*)Example:\s*$", re.MULTILINE)
_ROLE = re.compile(r":(?:py:)?(?:func|meth|class|data|attr|mod|obj|exc|const|ref):`(~?)([^`]+)`")


def _role(match: re.Match[str]) -> str:
    tilde, target = match.groups()
    target = target.strip()
    if tilde:
        target = target.rsplit(".", 1)[-1]
    return f"`{target}`"


def rewrite(text: str) -> str:
    """The docstring with ``Example:`` read as ``Examples:`` and roles as inline code."""
    return _ROLE.sub(_role, _EXAMPLE.sub(r"\1Examples:", text))


class AbshapeDocstrings(griffe.Extension):
    """Rewrites each docstring once, when griffe has loaded its object."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        """Rewrite ``obj``'s docstring (a no-op for objects without one)."""
        if obj.docstring is not None:
            obj.docstring.value = rewrite(obj.docstring.value)
