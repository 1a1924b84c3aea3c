"""Rooms of a MiniGrid-like layout as cell labels: rooms split at doors, lava given a room.

The one definition of how the ``rooms`` abstraction of a MiniGrid layout labels its cells, used
both by the fixed-layout abstraction of ``abshape env`` (on the exact model's states:
:func:`abshape.experiments.envs.build_abstraction`) and by the potential built anew at every
reset (:mod:`abshape.abstraction.minigrid_layout`):

1. the rooms of the map of the cells the agent can stand on, found from its walls
   (:func:`~abshape.abstraction.find_rooms`);
2. split where a door separates them (:func:`split_at_doors`);
3. cells the agent can enter but not stand on (lava: an end) take the room of the nearest
   labelled cell, goal rooms excluded (:func:`spread_labels`).
"""

from __future__ import annotations

import numpy as np

from abshape.core import BoolArray, IntArray
from abshape.envs.maps import GridMap


def compact_labels(labels: np.ndarray) -> IntArray:
    """Labels renumbered 0..B-1 in increasing order of their values.

    Example:
        >>> compact_labels(np.array([7, 2, 7, 5])).tolist()
        [2, 0, 2, 1]
    """
    _, inv = np.unique(labels, return_inverse=True)
    return np.asarray(inv.ravel(), dtype=np.int64)


def split_at_doors(grid: GridMap, cell_labels: IntArray, doors: BoolArray | None) -> IntArray:
    """Rooms split where a door separates them; each door joins a neighbouring room.

    A room narrower than 3 cells has no core, so :func:`~abshape.abstraction.find_rooms` joins it
    to the room behind its door. A door joins the room of its first free neighbour (left, up,
    right, down).

    Args:
        grid: the map.
        cell_labels: a room per cell of ``grid`` (``(n_cells,)``).
        doors: per cell of ``grid``, whether it holds a door; None: no doors.

    Example:
        Two rooms of one cell joined through a door cell: the door joins the left one.

        >>> m = GridMap("d", ("#####", "#abc#", "#####"), (1, 1), ("c",))
        >>> split_at_doors(m, np.array([0, 0, 1]), np.array([False, True, False])).tolist()
        [0, 0, 1]
    """
    from scipy import ndimage

    if doors is None or not doors.any():
        return cell_labels
    idx = grid.cell_index
    lab2d = np.full(idx.shape, -1, dtype=np.int64)
    lab2d[grid.free_mask] = cell_labels
    door2d = np.zeros(idx.shape, dtype=bool)
    door2d[grid.free_mask] = doors
    out = np.full(idx.shape, -1, dtype=np.int64)
    nxt = 0
    for b in range(int(cell_labels.max()) + 1):
        comp, n = ndimage.label((lab2d == b) & ~door2d)
        out[comp > 0] = comp[comp > 0] - 1 + nxt
        nxt += n
    for y, x in zip(*np.nonzero(door2d), strict=True):
        for dx, dy in ((-1, 0), (0, -1), (1, 0), (0, 1)):
            if out[y + dy, x + dx] >= 0:
                out[y, x] = out[y + dy, x + dx]
                break
        else:
            out[y, x] = nxt
            nxt += 1
    return compact_labels(out[grid.free_mask])


def spread_labels(grid: GridMap, cell_labels: IntArray) -> IntArray:
    """``(height, width)``: each cell's label, and off the map's cells the nearest one's.

    Positions that are not cells of ``grid`` (lava, walls) take the label of the nearest labelled
    position through other such positions (4-neighbours, left, up, right, down first), goal cells
    excluded; -1 where none is reachable.

    Example:
        The wall at (2, 1) takes the label of its left neighbour, the goal's (2) is not spread.

        >>> m = GridMap("l", ("#####", "#a#c#", "#abc#", "#####"), (1, 1), ("c",))
        >>> spread_labels(m, np.array([0, 2, 0, 1, 2]))[1:3].tolist()
        [[0, 0, 0, 2, 0], [0, 0, 1, 2, 1]]
    """
    idx = grid.cell_index
    h, w = grid.height, grid.width
    lab2d = np.full((h, w), -1, dtype=np.int64)
    ok = grid.free_mask.copy()
    ok[grid.free_mask] = ~grid.is_goal_cell
    lab2d[ok] = cell_labels[idx[ok]]
    while True:
        todo = (lab2d < 0) & ~grid.free_mask
        grown = lab2d.copy()
        for dy, dx in ((0, -1), (-1, 0), (0, 1), (1, 0)):
            shifted = np.full_like(lab2d, -1)
            ys = slice(max(dy, 0), h + min(dy, 0))
            yd = slice(max(-dy, 0), h + min(-dy, 0))
            xs = slice(max(dx, 0), w + min(dx, 0))
            xd = slice(max(-dx, 0), w + min(-dx, 0))
            shifted[yd, xd] = lab2d[ys, xs]
            take = todo & (grown < 0) & (shifted >= 0)
            grown[take] = shifted[take]
        if np.array_equal(grown, lab2d):
            break
        lab2d = grown
    goal2d = np.zeros(idx.shape, dtype=bool)
    goal2d[grid.free_mask] = grid.is_goal_cell
    lab2d[goal2d] = cell_labels[idx[goal2d]]
    return lab2d
