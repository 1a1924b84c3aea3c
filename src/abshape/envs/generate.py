"""Generated maps at scale: regular tilings of square rooms and random room mazes.

A generated map is a ``W`` x ``H`` grid of square rooms of ``K`` x ``K`` free cells, separated by
one-cell walls (the border included). Which walls between neighbouring rooms get a door, and
where, is decided here:

- ``doors="middle"``: every wall between two neighbouring rooms has a door in its middle (the
  regular tiling of :func:`~abshape.envs.maps.tiled_rooms_map`, the same cells);
- ``doors="random"``: a random spanning tree of the room graph (randomised Kruskal on the
  shuffled walls) plus ``extra_doors`` of the remaining walls (a fraction, rounded), each door at
  a uniform position along its wall. The tree keeps every room reachable; the extra doors add
  loops.

The start is the top-left cell (1, 1); the goal is the bottom-right room. Randomness comes only
from ``numpy.random.default_rng(seed)``, so a map is a pure function of its arguments.

Regions: with at most :data:`ROOM_CHARS` rooms (93), each room is its own region, named by
:data:`ROOM_CHARS` in row-major room order, so every command that reads regions sees the rooms. A
door cell belongs to one of the two rooms it joins: the one closer to the goal room (fewer doors
away), ties to the earlier room in row-major order; this is the rule of
:func:`abshape.abstraction.find_rooms`, which finds the same rooms from the walls alone. With more
rooms all cells are region ``.`` and the goal room is ``G``; ``abshape abstract`` finds the rooms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from abshape.core import AbshapeError, IntArray
from abshape.envs.maps import WALL, GridMap, is_region_char
from abshape.validation import physical_memory as available_memory

_ALNUM = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"
ROOM_CHARS = _ALNUM + "".join(c for c in map(chr, range(ord("!"), ord("~") + 1))
                              if is_region_char(c) and c not in _ALNUM)
"""The region characters of the rooms of a generated map, in order (all 93 usable ones)."""

MIN_ROOM_SIZE = 3
"""Smallest room side: a room of side 1 or 2 cannot be told from a doorway or a corridor."""

BYTES_PER_CELL = 1200
"""Peak memory of building the exact ground model of a map, per free cell (measured: about 0.9
kB per cell for :func:`~abshape.envs.grid.grid_mdp` at 1M cells, rounded up)."""

DoorMode = Literal["middle", "random"]


@dataclass(frozen=True)
class RoomLayout:
    """The room structure of a generated map (what :func:`generate_rooms_map` decided).

    Attributes:
        rooms_x: rooms per row (W).
        rooms_y: rooms per column (H).
        room_size: the side K of a room, in cells.
        doors: (n_doors, 2) room pairs (i, j), i < j, with a door between them; rooms are
            numbered row-major (room (col, row) is ``row * rooms_x + col``).
        door_cells: (n_doors, 2) the (x, y) of each door cell.
        tree_doors: how many of the doors form the spanning tree (the first ones).
    """

    rooms_x: int
    rooms_y: int
    room_size: int
    doors: IntArray
    door_cells: IntArray
    tree_doors: int

    @property
    def n_rooms(self) -> int:
        """W x H."""
        return self.rooms_x * self.rooms_y

    @property
    def n_cells(self) -> int:
        """Free cells: the rooms' plus one per door."""
        return self.n_rooms * self.room_size ** 2 + int(self.doors.shape[0])


def parse_rooms(text: str) -> tuple[int, int]:
    """Parse ``WxH`` (rooms per row x rooms per column), e.g. ``"4x3"``.

    Raises:
        AbshapeError: for anything but two positive integers joined by ``x``.

    Example:
        >>> parse_rooms("4x3"), parse_rooms("10X10")
        ((4, 3), (10, 10))
    """
    parts = str(text).lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        w, h = int(parts[0]), int(parts[1])
    except ValueError:
        raise AbshapeError(
            f"--rooms is {text!r}; write WxH with two positive integers, e.g. 4x4") from None
    if w < 1 or h < 1:
        raise AbshapeError(f"--rooms is {text!r}; both W and H must be >= 1, e.g. 4x4")
    return w, h




def estimate_map_bytes(n_cells: int) -> int:
    """Peak bytes of building a map of ``n_cells`` free cells and its exact ground model.

    Example:
        >>> estimate_map_bytes(1_000_000) / 1e9
        1.2
    """
    return int(n_cells) * BYTES_PER_CELL


def check_generate_args(rooms_x: int, rooms_y: int, room_size: int, doors: str,
                        extra_doors: float, memory: int | None = None) -> None:
    """Refuse, before any work, what :func:`generate_rooms_map` cannot build or what won't fit.

    Args:
        rooms_x: rooms per row.
        rooms_y: rooms per column.
        room_size: room side K.
        doors: ``"middle"`` or ``"random"``.
        extra_doors: fraction of the non-tree walls that also get a door (random doors only).
        memory: bytes the map may take (default: half the physical memory).

    Raises:
        AbshapeError: naming the bad value and the fix.
    """
    for name, v in (("rooms W", rooms_x), ("rooms H", rooms_y), ("room size", room_size)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise AbshapeError(f"{name} is {v!r}; it must be a positive integer")
    if rooms_x * rooms_y < 2:
        raise AbshapeError(
            f"--rooms {rooms_x}x{rooms_y} is one room; give at least two (one is the goal)")
    if room_size < MIN_ROOM_SIZE:
        raise AbshapeError(
            f"--room-size is {room_size}; rooms need at least {MIN_ROOM_SIZE}x{MIN_ROOM_SIZE} "
            "cells so that a room can be told from a doorway: use --room-size 3 or more")
    if doors not in ("middle", "random"):
        raise AbshapeError(f"--doors is {doors!r}; use 'middle' or 'random'")
    if not 0.0 <= float(extra_doors) <= 1.0:
        raise AbshapeError(
            f"--extra-doors is {extra_doors}; it is a fraction of the walls, in [0, 1]")
    n_cells = rooms_x * rooms_y * room_size ** 2 + 2 * rooms_x * rooms_y
    limit = memory
    if limit is None:
        phys = available_memory()
        limit = None if phys is None else phys // 2
    need = estimate_map_bytes(n_cells)
    if limit is not None and need > limit:
        raise AbshapeError(
            f"--rooms {rooms_x}x{rooms_y} --room-size {room_size} makes about {n_cells:,} cells; "
            f"its exact model needs about {need / 1e9:.1f} GB (~{BYTES_PER_CELL} B per cell), "
            f"more than the {limit / 1e9:.1f} GB allowed (half the memory): use fewer or "
            "smaller rooms")


def _room_edges(nx: int, ny: int) -> IntArray:
    """(E, 2) neighbouring room pairs (i, j), i < j: horizontal walls' pairs first, row-major."""
    idx = np.arange(nx * ny).reshape(ny, nx)
    horiz = np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], axis=1)
    vert = np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], axis=1)
    return np.concatenate([horiz, vert]).astype(np.int64)


def _spanning_tree(n: int, edges: IntArray, rng: np.random.Generator) -> tuple[IntArray, IntArray]:
    """Randomised Kruskal: (tree edge indices in the order taken, the other edge indices)."""
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    tree: list[int] = []
    rest: list[int] = []
    for e in rng.permutation(edges.shape[0]).tolist():
        ra, rb = find(int(edges[e, 0])), find(int(edges[e, 1]))
        if ra == rb:
            rest.append(e)
        else:
            parent[ra] = rb
            tree.append(e)
    return np.array(tree, dtype=np.int64), np.array(rest, dtype=np.int64)


def room_layout(rooms_x: int, rooms_y: int, room_size: int, doors: DoorMode = "middle",
                seed: int = 0, extra_doors: float = 0.1) -> RoomLayout:
    """Decide the doors of a generated map (see the module docstring).

    Example:
        >>> lay = room_layout(3, 3, 3, "random", seed=1, extra_doors=0.0)
        >>> lay.n_rooms, lay.doors.shape[0], lay.tree_doors     # a tree: 9 rooms, 8 doors
        (9, 8, 8)
    """
    check_generate_args(rooms_x, rooms_y, room_size, doors, extra_doors, memory=1 << 62)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise AbshapeError(f"--seed is {seed!r}; give an integer >= 0")
    nx, ny, k = int(rooms_x), int(rooms_y), int(room_size)
    edges = _room_edges(nx, ny)
    rng = np.random.default_rng(seed)
    if doors == "middle":
        chosen = np.arange(edges.shape[0])
        offsets = np.full(chosen.size, k // 2, dtype=np.int64)
        n_tree = nx * ny - 1
    else:
        tree, rest = _spanning_tree(nx * ny, edges, rng)
        n_extra = round(float(extra_doors) * rest.size)
        extra = rng.permutation(rest)[:n_extra] if n_extra else np.zeros(0, dtype=np.int64)
        chosen = np.concatenate([tree, extra]).astype(np.int64)
        offsets = rng.integers(0, k, size=chosen.size)
        n_tree = int(tree.size)
    pairs = edges[chosen]
    step = k + 1
    a = pairs[:, 0]
    col, row = a % nx, a // nx
    # rooms side by side (the door is in a vertical wall): the first ny (nx - 1) edges. (Not
    # "b == a + 1": with one room per row, rooms one above the other differ by 1 as well.)
    horizontal = chosen < ny * (nx - 1)
    x = np.where(horizontal, (col + 1) * step, col * step + 1 + offsets)
    y = np.where(horizontal, row * step + 1 + offsets, (row + 1) * step)
    return RoomLayout(nx, ny, k, pairs, np.stack([x, y], axis=1).astype(np.int64), n_tree)


def _door_owner(layout: RoomLayout, goal_room: int) -> IntArray:
    """The room each door cell joins: the one fewer doors from the goal, ties the earlier."""
    n = layout.n_rooms
    adj: list[list[int]] = [[] for _ in range(n)]
    for i, j in layout.doors.tolist():
        adj[i].append(j)
        adj[j].append(i)
    dist = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    dist[goal_room] = 0
    frontier = [goal_room]
    while frontier:
        nxt: list[int] = []
        for r in frontier:
            for s in adj[r]:
                if dist[s] > dist[r] + 1:
                    dist[s] = dist[r] + 1
                    nxt.append(s)
        frontier = nxt
    a, b = layout.doors[:, 0], layout.doors[:, 1]
    # a < b: the earlier room wins ties; the goal room never takes a door (it holds goal cells).
    take_b = (dist[b] < dist[a]) & (b != goal_room)
    take_b |= a == goal_room
    return np.where(take_b, b, a)


def generate_rooms_map(rooms_x: int, rooms_y: int, room_size: int, doors: DoorMode = "middle",
                       seed: int = 0, extra_doors: float = 0.1, name: str | None = None,
                       memory: int | None = None) -> GridMap:
    r"""A generated map of ``rooms_x`` x ``rooms_y`` rooms of ``room_size``² cells.

    Args:
        rooms_x: rooms per row (W).
        rooms_y: rooms per column (H).
        room_size: side K of a room (>= 3).
        doors: ``"middle"`` (every wall, in its middle) or ``"random"`` (a random spanning tree
            plus ``extra_doors``, at random positions).
        seed: seed of ``numpy.random.default_rng`` (random doors only).
        extra_doors: fraction of the walls outside the tree that also get a door.
        name: the map's name (default ``rooms_WxH_K_<doors>[_s<seed>]``).
        memory: bytes the map may take (default: half the physical memory).

    Returns:
        A valid :class:`GridMap`: enclosed, start (1, 1), goal the bottom-right room, every cell
        reachable from the start.

    Raises:
        AbshapeError: for rooms smaller than 3x3, fewer than two rooms, an unknown door mode, an
            extra-door fraction outside [0, 1], or a map whose estimated memory does not fit.

    Example:
        >>> m = generate_rooms_map(2, 2, 3)
        >>> print("\n".join(m.rows))
        #########
        #aaa#bbb#
        #aaabbbb#
        #aaa#bbb#
        ##c###b##
        #ccc#ddd#
        #ccccddd#
        #ccc#ddd#
        #########
        >>> m.goal_regions, m.n_cells
        (('d',), 40)
    """
    check_generate_args(rooms_x, rooms_y, room_size, doors, extra_doors, memory)
    layout = room_layout(rooms_x, rooms_y, room_size, doors, seed, extra_doors)
    nx, ny, k = layout.rooms_x, layout.rooms_y, layout.room_size
    step = k + 1
    w, h = nx * step + 1, ny * step + 1
    # Room index of every position (-1 on walls), then the doors.
    room = np.full((h, w), -1, dtype=np.int64)
    inner_x = np.arange(w) % step != 0
    inner_y = np.arange(h) % step != 0
    ids = (np.arange(h)[:, None] // step) * nx + (np.arange(w)[None, :] // step)
    room[np.ix_(inner_y, inner_x)] = ids[np.ix_(inner_y, inner_x)]
    goal_room = layout.n_rooms - 1
    owner = _door_owner(layout, goal_room)
    room[layout.door_cells[:, 1], layout.door_cells[:, 0]] = owner
    grid = np.full((h, w), ord(WALL), dtype=np.uint8)
    if layout.n_rooms <= len(ROOM_CHARS):
        chars = np.frombuffer(ROOM_CHARS.encode("ascii"), dtype=np.uint8)
        grid[room >= 0] = chars[room[room >= 0]]
        goal = ROOM_CHARS[goal_room]
    else:
        grid[room >= 0] = ord(".")
        grid[room == goal_room] = ord("G")
        goal = "G"
    rows = tuple(r.tobytes().decode("ascii") for r in grid)
    label = name or (f"rooms_{nx}x{ny}_{k}_{doors}" + (f"_s{seed}" if doors == "random" else ""))
    return GridMap(label, rows, (1, 1), (goal,))
