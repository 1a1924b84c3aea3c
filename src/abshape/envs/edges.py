"""The one grammar of extra abstract edges (``p-G,b-p``), apart from the room MDPs.

:mod:`abshape.envs.rooms` re-exports it; it lives here, with nothing heavier than the standard
library behind it, so that reading an experiment config (whose ``abstractions`` are edges)
imports neither Gymnasium nor numba (``abshape config list``, ``abshape --help``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from abshape.core import AbshapeError

EdgeSpec = str | Sequence[str] | Sequence[tuple[str, str]]
"""Extra edges as a string (``"p-G,b-p"``), strings (``["p-G"]``) or pairs (``[("p", "G")]``)."""


def parse_edges(spec: EdgeSpec) -> tuple[tuple[str, str], ...]:
    """Parse extra abstract edges: ``"p-G,b-p"``, ``["p-G", "b-p"]`` or ``[("p", "G")]``.

    The one edge grammar (``abshape domains --extra-edges``, ``train --extra-edges``, an
    experiment config's ``abstractions``): an edge is exactly three characters ``a-b``, two
    region characters joined by ``-``; any map character but ``#`` names a region, ``-`` too
    (``--p`` joins region ``-`` to ``p``); ``a`` and ``b`` differ (``p-p`` is refused: a region
    is always connected to itself). A string spec holds edges separated by commas, whitespace
    around each ignored; an empty spec gives no edges.

    Raises:
        AbshapeError: for a malformed edge, naming it.

    Example:
        >>> parse_edges("p-G, b-p")
        (('p', 'G'), ('b', 'p'))
        >>> parse_edges("")
        ()
        >>> parse_edges(["--p"])
        (('-', 'p'),)
    """
    items: list[Any]
    if isinstance(spec, str):
        items = [s for s in (part.strip() for part in spec.split(",")) if s]
    else:
        items = list(spec)
    out: list[tuple[str, str]] = []
    for item in items:
        if isinstance(item, str):
            edge = item.strip()
            if len(edge) != 3 or edge[1] != "-":
                raise AbshapeError(
                    f"extra edge {item!r} is not of the form 'a-b' (two region characters "
                    "joined by '-'); write e.g. 'p-G,b-p'"
                )
            a, b = edge[0], edge[2]
        elif isinstance(item, tuple | list) and len(item) == 2 and all(
                isinstance(c, str) and len(c) == 1 for c in item):
            a, b = item[0], item[1]
        else:
            raise AbshapeError(
                f"extra edge {item!r} is neither 'a-b' nor a pair of region characters"
            )
        if a == b:
            raise AbshapeError(f"extra edge {a}-{b} joins a region to itself; drop it")
        out.append((a, b))
    return tuple(out)
