"""The files of an automatic abstraction: a map file plus a levels file beside it.

``write_abstraction(a, "maze.txt")`` writes two files:

- ``maze.txt``: a plain map file (:func:`abshape.envs.parse_map` reads it, so every command that
  takes a map does), whose **regions are the rooms** (one character per room, goal rooms named
  in its ``goal:`` line) when there are at most 93 rooms; with more rooms it keeps the map's own
  regions. A ``%`` comment in its header names the levels file.
- ``maze.txt.levels.json`` (:data:`LEVELS_SUFFIX`): every level's partition::

      {"format": "abshape-levels", "version": 1, "map": "maze", "cells": 740,
       "layout_sha256": "...", "rooms": "auto",
       "levels": [{"name": "rooms", "blocks": 9, "cell_block": [0, 0, ...]},
                  {"name": "groups1", "blocks": 3, "parent": [0, 0, 1, ...]}, ...]}

  ``cell_block`` gives the room of each cell (cells in row-major order, as
  :attr:`GridMap.cells`), ``parent`` the block of the level above of each block of the level
  below. ``layout_sha256`` fingerprints the walls, the start and the goal cells, so a levels file
  is never applied to another map. Any other keys of a level (``delta``, ``value_loss``) are
  informative.

:func:`load_abstraction` is what a command taking ``--map FILE --levels auto|K`` calls: the levels
file beside ``FILE`` if there is one, else the automatic hierarchy of the map.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from abshape.abstraction.blocks import DEFAULT_FACTOR, DEFAULT_TOP, parse_levels
from abshape.abstraction.rooms import MapAbstraction, map_abstraction
from abshape.core import AbshapeError
from abshape.envs.maps import BUILTIN_MAPS, GridMap, load_map
from abshape.envs.rooms import CellNames

LEVELS_SUFFIX = ".levels.json"
"""The levels file of map file ``F`` is ``F + LEVELS_SUFFIX``."""

FORMAT = "abshape-levels"
VERSION = 1


def layout_fingerprint(grid: GridMap) -> str:
    """SHA-256 of a map's walls, start and goal cells (not of its region characters).

    Example:
        >>> from abshape.abstraction.rooms import map_abstraction
        >>> g = load_map("rooms4")
        >>> layout_fingerprint(g) == layout_fingerprint(map_abstraction(g).room_map())
        True
    """
    h = hashlib.sha256()
    h.update(f"{grid.width}x{grid.height};{grid.start[0]},{grid.start[1]};".encode())
    h.update(np.packbits(grid.free_mask).tobytes())
    h.update(np.packbits(grid.is_goal_cell).tobytes())
    return h.hexdigest()


def levels_path(map_path: str | os.PathLike[str]) -> Path:
    """The levels file beside a map file."""
    return Path(os.fspath(map_path) + LEVELS_SUFFIX)


def write_abstraction(abstraction: MapAbstraction, path: str | os.PathLike[str],
                      level_info: Sequence[dict[str, Any]] | None = None) -> tuple[Path, Path]:
    """Write the map file and its levels file (module docstring).

    Args:
        abstraction: the hierarchy.
        path: the map file to write; the levels file is ``path + LEVELS_SUFFIX``.
        level_info: optional extra keys per level (e.g. ``delta``, ``value_loss``).

    Returns:
        ``(map file, levels file)``.

    Raises:
        AbshapeError: for ``level_info`` of the wrong length.
        OSError: where a file cannot be written.
    """
    a = abstraction
    if level_info is not None and len(level_info) != a.n_levels:
        raise AbshapeError(f"level_info has {len(level_info)} entries for {a.n_levels} levels")
    map_file, lv_file = Path(path), levels_path(path)
    grid = a.room_map() if a.room_chars() is not None else a.grid
    head, _, rest = grid.to_text().partition("\n")
    text = f"{head}\n% levels: {lv_file.name} (abshape abstract)\n{rest}"
    levels: list[dict[str, Any]] = []
    for k in range(a.n_levels):
        entry: dict[str, Any] = {"name": a.names[k], "blocks": a.n_blocks(k)}
        if k == 0:
            entry["cell_block"] = a.cell_labels[0].tolist()
        else:
            entry["parent"] = a.parents[k - 1].tolist()
        if level_info is not None:
            entry.update({key: v for key, v in level_info[k].items() if key not in entry})
        levels.append(entry)
    doc = {"format": FORMAT, "version": VERSION, "map": a.grid.name, "cells": a.grid.n_cells,
           "layout_sha256": layout_fingerprint(a.grid), "rooms": a.rooms, "levels": levels}
    map_file.parent.mkdir(parents=True, exist_ok=True)
    map_file.write_text(text, encoding="utf-8")
    lv_file.write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")
    return map_file, lv_file


def _bad(path: Path, what: str) -> AbshapeError:
    return AbshapeError(f"levels file {os.fspath(path)!r}: {what}; rewrite it with "
                        "'abshape abstract MAP --out FILE'")


def read_levels(map_path: str | os.PathLike[str], grid: GridMap | None = None
                ) -> MapAbstraction | None:
    """The hierarchy stored beside a map file, or None if it has no levels file.

    Raises:
        AbshapeError: for a levels file that is unreadable, malformed, or made for another map.
    """
    lv = levels_path(map_path)
    if os.fspath(map_path) in BUILTIN_MAPS or not lv.is_file():
        return None
    grid = load_map(map_path) if grid is None else grid
    try:
        doc = json.loads(lv.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise _bad(lv, f"cannot be read ({err})") from err
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise _bad(lv, f"is not an {FORMAT!r} file")
    if doc.get("version") != VERSION:
        raise _bad(lv, f"has version {doc.get('version')!r}, this abshape reads {VERSION}")
    if doc.get("layout_sha256") != layout_fingerprint(grid):
        raise _bad(lv, f"was written for another layout than map {grid.name!r} (walls, start "
                       "or goal cells differ)")
    levels = doc.get("levels")
    if not isinstance(levels, list) or not levels:
        raise _bad(lv, "has no levels")
    try:
        labels = [np.asarray(levels[0]["cell_block"], dtype=np.int64)]
        parents = [np.asarray(e["parent"], dtype=np.int64) for e in levels[1:]]
        names = tuple(str(e["name"]) for e in levels)
        for p, e in zip(parents, levels[1:], strict=True):
            if p.ndim != 1 or p.size != int(labels[-1].max()) + 1:
                raise ValueError(f"level {e['name']!r} has {p.size} parents for "
                                 f"{int(labels[-1].max()) + 1} blocks below")
            labels.append(p[labels[-1]])
        rooms = str(doc.get("rooms", "auto"))
        a = MapAbstraction(grid, tuple(labels), tuple(parents), names, rooms)
    except (KeyError, TypeError, ValueError, IndexError, OverflowError) as err:
        raise _bad(lv, f"is malformed ({err})") from err
    for k in range(a.n_levels):  # what every abstract level assumes (Assumption 4, coarser)
        if k and a.n_blocks(k) >= a.n_blocks(k - 1):
            raise _bad(lv, f"level {a.names[k]!r} has {a.n_blocks(k)} blocks, not fewer than "
                           f"the {a.n_blocks(k - 1)} of the level below: each level is coarser")
        consistency = a.goal_consistency(k)
        if not consistency.ok:
            raise _bad(lv, f"level {a.names[k]!r} has a block mixing goal and non-goal cells: "
                           f"{consistency.message(CellNames(grid))}")
    return a


def load_abstraction(map_or_path: GridMap | str | os.PathLike[str], levels: int | str = "auto",
                     rooms: Literal["auto", "regions"] = "auto", top: int = DEFAULT_TOP,
                     factor: float = DEFAULT_FACTOR) -> MapAbstraction:
    """The hierarchy of a map: its levels file if it has one, else :func:`map_abstraction`.

    Args:
        map_or_path: a :class:`GridMap`, a built-in name or a map file.
        levels: ``"auto"`` (a stored file: all its levels) or K (a stored file: its first K).
        rooms: ``"auto"`` (the levels file if there is one, else the rooms from the walls) or
            ``"regions"`` (the map's regions, ignoring any levels file).
        top: for maps without a levels file, see :func:`map_abstraction`.
        factor: for maps without a levels file, see :func:`map_abstraction`.

    Raises:
        AbshapeError: for a bad ``levels``, a bad levels file, or K larger than it holds.

    Example:
        >>> load_abstraction("rooms4").blocks
        (4,)
    """
    want = parse_levels(levels)
    if not isinstance(map_or_path, GridMap) and rooms == "auto":
        stored = read_levels(map_or_path)
        if stored is not None:
            if want is None or want == stored.n_levels:
                return stored
            if want > stored.n_levels:
                raise AbshapeError(
                    f"--levels is {want}, but {levels_path(map_or_path).name} holds "
                    f"{stored.n_levels}: use --levels {stored.n_levels} or fewer, or rewrite it "
                    f"with 'abshape abstract MAP --levels {want} --out FILE'")
            return MapAbstraction(stored.grid, stored.cell_labels[:want],
                                  stored.parents[:want - 1], stored.names[:want], stored.rooms)
    grid = map_or_path if isinstance(map_or_path, GridMap) else load_map(map_or_path)
    return map_abstraction(grid, levels, rooms, top, factor)
