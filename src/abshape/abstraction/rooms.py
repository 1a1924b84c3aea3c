"""Rooms of a grid map found from its walls, and the automatic hierarchy of a map.

**Rooms** (:func:`find_rooms`). Goal cells and the other cells are segmented apart, so that every
block is all goal or no goal (Assumption 4). In each class:

1. *Room cores*: the cells whose whole 3x3 neighbourhood is free and of the class (a binary
   erosion). Doorways and corridors up to two cells wide, and the cells along the walls, are
   not in any core; the cores are the connected components (4-neighbour) of the rest.
2. *Growing*: every other cell joins the core nearest to it through free cells of its class (a
   breadth-first search from all cores at once). A cell that two cores reach at the same
   distance, a doorway in the middle of a wall, joins the core whose room is fewer rooms away
   from a goal room, then the core that comes first in row-major order. Each cell joins the
   block of a neighbour one step nearer its core, so every block is connected.
3. Cells that no core reaches (a component of the class without any core, e.g. a corridor or a
   room narrower than 3 cells on its own) form one block per component.

Blocks are numbered by first appearance in row-major order (the order of
:attr:`GridMap.regions`). On ``rooms4`` this gives the hand-drawn regions exactly; on
``rooms8`` the same rooms and the same room graph, four of its eight doorway cells in the other
room they join. No rule that gives a doorway to the better of its two rooms, by any score of a
room (distance to the goal or the start, size, letter, value), can draw rooms8 by hand: its
doorways o|B, p|B and p|o are drawn in o, B and p, which would need o > B > p > o (a cycle; the
test ``test_no_rule_ranking_the_rooms_draws_rooms8s_doorways`` checks it). Rules on the door's
own geometry fail too (the g|r and o|B doors sit in the same wall, one drawn in the room below,
the other in the room above; a search, made while writing this and not kept as a test, of
lexicographic rules on up to three of 17 room and door features, directions and ground
distances included, found none that draws both maps). The
doorway cells change no room graph, no room MDP and neither δ nor the value loss (0 and 0 on
both maps, hand or automatic).

**The hierarchy** (:func:`map_abstraction`): the rooms (or the map's own regions), then coarser
levels grown from the room graph by :func:`abshape.abstraction.blocks.coarsen_levels`, goal blocks
never merged with the others.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from abshape.abstraction.blocks import (
    DEFAULT_FACTOR,
    DEFAULT_TOP,
    check_labels,
    coarsen_levels,
    goal_blocks,
)
from abshape.abstraction.induced import induced_abstract_mdp
from abshape.core import AbshapeError, BoolArray, IntArray
from abshape.envs.maps import GridMap, load_map
from abshape.envs.rooms import (
    BlockActions,
    check_block_actions,
    check_goal_blocks,
    edge_neighbours,
    partition_edges,
    partition_mdp,
)
from abshape.mdp import TabularMDP
from abshape.shaping import GoalConsistency, TabularMapping

_FAR = np.iinfo(np.int64).max // 4


def _first_cells(labels: IntArray, n: int) -> IntArray:
    """The smallest cell index of each label 0..n-1."""
    first = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(labels.size))
    return first


def renumber_by_first_cell(labels: IntArray) -> IntArray:
    """Relabel blocks 0..B-1 in order of their first cell (row-major).

    Example:
        >>> renumber_by_first_cell(np.array([5, 2, 5, 7])).tolist()
        [0, 1, 0, 2]
    """
    _, inv = np.unique(labels, return_inverse=True)
    inv = inv.ravel()
    n = int(inv.max()) + 1
    order = np.argsort(_first_cells(inv, n), kind="stable")
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    return rank[inv]


def _grow(neighbours: IntArray, cls: IntArray, seeds: IntArray, rank: IntArray) -> IntArray:
    """Multi-source BFS: each cell takes the lowest-rank label among its neighbours reached first.

    ``seeds`` holds a label per cell (-1 unlabeled); growth stays inside each cell's class.
    """
    lab = seeds.copy()
    frontier = np.flatnonzero(lab >= 0)
    while frontier.size:
        src = np.repeat(frontier, 4)
        dst = neighbours[frontier].ravel()
        ok = dst >= 0
        src, dst = src[ok], dst[ok]
        ok = (lab[dst] < 0) & (cls[dst] == cls[src])
        src, dst = src[ok], dst[ok]
        if not dst.size:
            break
        key = rank[lab[src]]
        order = np.lexsort((key, dst))
        dst, src = dst[order], src[order]
        first = np.ones(dst.size, dtype=bool)
        first[1:] = dst[1:] != dst[:-1]
        lab[dst[first]] = lab[src[first]]
        frontier = dst[first]
    return lab


def _graph_distance(n: int, edges: frozenset[tuple[int, int]], sources: BoolArray) -> IntArray:
    """Hops from each node to the nearest source (``_FAR`` if none is reachable)."""
    nbrs: list[list[int]] = [[] for _ in range(n)]
    for i, j in edges:
        nbrs[i].append(j)
        nbrs[j].append(i)
    dist = np.full(n, _FAR, dtype=np.int64)
    frontier = np.flatnonzero(sources).tolist()
    dist[frontier] = 0
    d = 0
    while frontier:
        d += 1
        nxt = []
        for i in frontier:
            for j in nbrs[i]:
                if dist[j] == _FAR:
                    dist[j] = d
                    nxt.append(j)
        frontier = nxt
    return dist


def _gap_cells(grid: GridMap) -> BoolArray:
    """(n_cells,) mask of the cells of gaps at most two cells wide in a wall.

    A gap is a run of at most two free cells between two walls along one axis, each with free
    cells on both sides across it.
    """
    free = grid.free_mask
    out = np.zeros(free.shape, dtype=bool)
    for axis in (0, 1):
        f = free if axis == 1 else free.T
        left = np.zeros_like(f)
        left[:, 1:] = ~f[:, :-1]
        right = np.zeros_like(f)
        right[:, :-1] = ~f[:, 1:]
        across = np.zeros_like(f)
        across[1:-1, :] = f[:-2, :] & f[2:, :]
        one = f & left & right
        two_a = np.zeros_like(f)  # the left cell of a two-cell run
        two_a[:, :-1] = f[:, :-1] & left[:, :-1] & f[:, 1:] & right[:, 1:]
        two = two_a.copy()
        two[:, 1:] |= two_a[:, :-1]
        gap = (one | two) & across
        out |= gap if axis == 1 else gap.T
    return out[free]


def find_rooms(grid: GridMap | str) -> IntArray:
    """The rooms of a map from its walls alone (module docstring): a block index per cell.

    Example:
        >>> m = load_map("rooms4")
        >>> bool((find_rooms(m) == m.cell_region).all())   # the hand-drawn rooms, exactly
        True
    """
    grid = load_map(grid)
    S = grid.n_cells
    cls = grid.is_goal_cell.astype(np.int64)
    # Room cores: erosion by a 3x3 square inside each class, components by 4-neighbourhood.
    seeds = np.full(S, -1, dtype=np.int64)
    n_cores = _label_components(grid, np.ones(S, dtype=bool), cls, seeds, 0, erode=True)
    # Rank of each core by its first cell (row-major): ties of the growth go to the first.
    has = np.flatnonzero(seeds >= 0)
    first_cell = np.full(n_cores, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(first_cell, seeds[has], has)
    order_rank = np.empty(n_cores, dtype=np.int64)
    order_rank[np.argsort(first_cell, kind="stable")] = np.arange(n_cores)
    lab = _finish(_grow(grid.neighbours, cls, seeds, order_rank), grid, cls, n_cores)
    n_blocks = int(lab.max()) + 1
    rank = np.arange(n_blocks, dtype=np.int64) + n_cores  # blocks without a core: after
    rank[:n_cores] = order_rank
    dist = _graph_distance(n_blocks, grid.label_edges(lab),
                           goal_blocks(lab, n_blocks, grid.is_goal_cell))
    dist = np.minimum(dist, n_blocks)  # no goal reachable: after every reachable one
    lab = _assign_doorways(grid, lab, cls, dist * (n_blocks + n_cores + 1) + rank)
    return renumber_by_first_cell(lab)


def _label_components(grid: GridMap, select: BoolArray, cls: IntArray, out: IntArray,
                      first: int, erode: bool = False) -> int:
    """Number the 4-connected components of the selected cells, class by class, from ``first``.

    Each class (non-goal 0, goal 1) is labelled on its own, so no component mixes them;
    ``erode`` first erodes each class by a 3x3 square (room cores). Writes ``out`` in place and
    returns the next free number.
    """
    nxt = first
    for c in (0, 1):
        mask = np.zeros(grid.free_mask.shape, dtype=bool)
        mask[grid.free_mask] = select & (cls == c)
        if erode:
            mask = ndimage.binary_erosion(mask, structure=np.ones((3, 3), bool), border_value=0)
        comp, n = ndimage.label(mask)
        if n:
            out[grid.cell_index[mask]] = comp[mask] - 1 + nxt
            nxt += n
    return nxt


def _assign_doorways(grid: GridMap, lab: IntArray, cls: IntArray, key: IntArray) -> IntArray:
    """Give each doorway to the block of lowest ``key`` among the blocks of its class it touches.

    A doorway is a connected run of gap cells of one class. Blocks stay connected: a doorway
    whose move would cut a block in two stays where the growth put it.
    """
    gap = _gap_cells(grid)
    if not gap.any():
        return lab
    # Doorways: components of gap cells joined through 4-neighbours of the same class.
    seg = np.full(lab.size, -1, dtype=np.int64)
    n_seg = _label_components(grid, gap, cls, seg, 0)
    cells = np.flatnonzero(seg >= 0)
    src = np.repeat(cells, 4)
    dst = grid.neighbours[cells].ravel()
    ok = dst >= 0
    src, dst = src[ok], dst[ok]
    ok = (seg[dst] != seg[src]) & (cls[dst] == cls[src])
    src, dst = src[ok], dst[ok]
    best = np.full(n_seg, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(best, seg[src], key[lab[dst]])
    touched = np.zeros(n_seg, dtype=np.int64)
    np.add.at(touched, seg[src], 1)
    by_key = np.argsort(key)  # keys are distinct
    out = lab.copy()
    moved = cells[(touched[seg[cells]] > 0)]
    target = by_key[np.searchsorted(key[by_key], best[seg[moved]])]
    out[moved] = target
    # A doorway that carried a block's only path between two of its parts stays where it was.
    for _ in range(2):
        broken = _disconnected_blocks(grid, out)
        if not broken.size:
            break
        back = np.isin(lab[moved], broken) | np.isin(out[moved], broken)
        revert_segs = np.unique(seg[moved[back]])
        undo = cells[np.isin(seg[cells], revert_segs)]
        out[undo] = lab[undo]
    return out


def _disconnected_blocks(grid: GridMap, lab: IntArray) -> IntArray:
    """Blocks whose cells are not connected through 4-neighbours of the block."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nb = grid.neighbours[:, 2:]  # right and down
    src = np.repeat(np.arange(lab.size), 2)
    dst = nb.ravel()
    ok = (dst >= 0)
    ok[ok] = lab[src[ok]] == lab[dst[ok]]
    g = coo_matrix((np.ones(int(ok.sum())), (src[ok], dst[ok])), shape=(lab.size, lab.size))
    _, comp = connected_components(g, directed=False)
    n_blocks = int(lab.max()) + 1
    pieces = np.zeros(n_blocks, dtype=np.int64)
    pairs = np.unique(np.stack([lab, comp], axis=1), axis=0)
    np.add.at(pieces, pairs[:, 0], 1)
    return np.flatnonzero(pieces > 1)


def _finish(lab: IntArray, grid: GridMap, cls: IntArray, n_cores: int) -> IntArray:
    """Give each component of cells no core reached (per class) a block of its own."""
    lab = lab.copy()
    rest = lab < 0
    if not rest.any():
        return lab
    _label_components(grid, rest, cls, lab, n_cores)
    return lab


# ------------------------------------------------------------------------ the hierarchy
@dataclass(frozen=True)
class MapAbstraction:
    """A hierarchy of partitions of a map's cells: rooms, then coarser groups of rooms.

    Attributes:
        grid: the map.
        cell_labels: per abstract level, finest (level 0, the rooms) first: the block of each
            cell. Level k's blocks nest inside level k + 1's.
        parents: ``parents[k]``: the block of level k + 1 of each block of level k.
        names: a name per level (``rooms``, ``groups1``, ``groups2``, ...).
        rooms: how the rooms were found: ``"auto"`` (:func:`find_rooms`) or ``"regions"`` (the
            map's own region characters).
    """

    grid: GridMap
    cell_labels: tuple[IntArray, ...]
    parents: tuple[IntArray, ...]
    names: tuple[str, ...]
    rooms: str = "auto"

    def __post_init__(self) -> None:
        if not self.cell_labels:
            raise AbshapeError("an abstraction needs at least one level")
        if len(self.parents) != len(self.cell_labels) - 1 or len(self.names) != len(
                self.cell_labels):
            raise AbshapeError("an abstraction needs one parent array per level above the rooms "
                               "and one name per level")
        for k, lab in enumerate(self.cell_labels):
            check_labels(lab, self.grid.n_cells, "cell")
            if k and not np.array_equal(self.parents[k - 1][self.cell_labels[k - 1]], lab):
                raise AbshapeError(f"level {k} does not nest: its blocks are not unions of the "
                                   f"blocks of level {k - 1}")

    @property
    def n_levels(self) -> int:
        """Abstract levels (the ground not counted)."""
        return len(self.cell_labels)

    def n_blocks(self, k: int) -> int:
        """Blocks of level k."""
        return int(self.cell_labels[k].max()) + 1

    @property
    def blocks(self) -> tuple[int, ...]:
        """Blocks per level, finest first."""
        return tuple(self.n_blocks(k) for k in range(self.n_levels))

    def cell_mapping(self, k: int) -> TabularMapping:
        """φ from cells to the blocks of level k (the composition of the levels below)."""
        return TabularMapping(self.cell_labels[k], self.n_blocks(k), require_surjective=True)

    def mapping_up(self, k: int) -> TabularMapping:
        """φ from the blocks of level k to those of level k + 1."""
        return TabularMapping(self.parents[k], self.n_blocks(k + 1), require_surjective=True)

    def goal_blocks(self, k: int) -> BoolArray:
        """The blocks of level k that hold goal cells."""
        return goal_blocks(self.cell_labels[k], self.n_blocks(k), self.grid.is_goal_cell)

    def goal_consistency(self, k: int) -> GoalConsistency:
        """Assumption 4 (Eq. 9-11) for level k against the cells."""
        return check_goal_blocks(self.grid, self.cell_labels[k])

    def block_names(self, k: int) -> tuple[str, ...]:
        """Names of the blocks of level k.

        Rooms: region characters (:meth:`room_chars`), else ``r<i>``; groups: ``<name>.<i>``.
        """
        n = self.n_blocks(k)
        if k == 0:
            chars = self.room_chars()
            return tuple(chars) if chars is not None else tuple(f"r{i}" for i in range(n))
        return tuple(f"{self.names[k]}.{i}" for i in range(n))

    def room_chars(self) -> str | None:
        """One region character per room, or None where there are too many rooms.

        The map's own characters when the rooms are its regions, else
        :data:`abshape.envs.generate.ROOM_CHARS` in room order.
        """
        from abshape.envs.generate import ROOM_CHARS

        if self.rooms == "regions":
            return "".join(self.grid.regions)
        n = self.n_blocks(0)
        return ROOM_CHARS[:n] if n <= len(ROOM_CHARS) else None

    def hops(self, k: int) -> int | None:
        """Moves between neighbouring blocks of level k from the start's block to a goal block.

        None when no goal block is reachable (or the map has no goal). A level's episodes need
        a time limit of at least this many steps (more with failures).

        Example:
            >>> map_abstraction("rooms8").hops(0)          # g r y p B G
            5
        """
        n = self.n_blocks(k)
        lab = self.cell_labels[k]
        start = np.zeros(n, dtype=bool)
        start[lab[self.grid.start_cell]] = True
        d = _graph_distance(n, self.grid.label_edges(lab), start)
        goal = self.goal_blocks(k)
        if not goal.any() or d[goal].min() >= _FAR:
            return None
        return int(d[goal].min())

    def n_actions(self, k: int, actions: BlockActions = "blocks") -> int:
        """Actions of level k's "go to a neighbouring block" MDP (:meth:`level_mdp`).

        ``"blocks"``: one per block; ``"neighbours"``: the most neighbours of a non-goal block.

        Example:
            >>> a = map_abstraction("rooms8")
            >>> a.n_actions(0), a.n_actions(0, "neighbours")
            (8, 3)
        """
        if check_block_actions(actions) == "blocks":
            return self.n_blocks(k)
        edges = partition_edges(self.grid, self.cell_labels[k])
        return int(edge_neighbours(self.n_blocks(k), edges, self.goal_blocks(k)).shape[1])

    def level_mdp(self, k: int, fail_prob: float = 0.1, gamma: float = 0.9,
                  model: Literal["neighbours", "induced"] = "neighbours",
                  ground: TabularMDP | None = None,
                  actions: BlockActions = "blocks") -> TabularMDP:
        """Level k's abstract MDP, one "go to block j" action per block (or per neighbour).

        Args:
            k: the level.
            fail_prob: the probability that a move fails (``"neighbours"`` only).
            gamma: the level's discount.
            model: ``"neighbours"``: the "go to a neighbouring block" MDP
                (:func:`abshape.envs.partition_mdp`); ``"induced"``: the model the ground
                induces, options run on ``ground`` from states drawn uniformly in each block
                (:func:`abshape.abstraction.induced.induced_abstract_mdp`).
            ground: the ground model of the map's cells (``"induced"`` only).
            actions: ``"blocks"``: action j is "go to block j" (B actions);
                ``"neighbours"``: action k is "go to the k-th neighbouring block"
                (:func:`abshape.envs.rooms.block_neighbours`; fewer actions, the same V*;
                ``model="neighbours"`` only).

        Raises:
            AbshapeError: for a map without goals, a level with more than 4096 blocks (with
                ``actions="blocks"``), an unknown model or actions, ``"induced"`` without a
                ground of the map's cells, or ``"induced"`` with neighbour actions.
        """
        kind = check_block_actions(actions)
        if model == "neighbours":
            return partition_mdp(self.grid, self.cell_labels[k], fail_prob, gamma,
                                 state_names=self.block_names(k), actions=kind)
        if model != "induced":
            raise AbshapeError(f"model is {model!r}; use 'neighbours' or 'induced'")
        if kind != "blocks":
            raise AbshapeError("the induced model has one 'go to block j' option per block; "
                               "use actions='blocks' with model='induced'")
        if ground is None or ground.n_states != self.grid.n_cells:
            raise AbshapeError("the induced model needs the ground model of the map's "
                               f"{self.grid.n_cells} cells (ground=grid_mdp(map))")
        return induced_abstract_mdp(ground, self.cell_labels[k], gamma,
                                    goals=self.grid.is_goal_cell,
                                    state_names=self.block_names(k))

    def room_map(self) -> GridMap:
        """The map with the rooms as its regions (when they fit in one character each).

        Raises:
            AbshapeError: for more rooms than region characters (93).
        """
        chars = self.room_chars()
        if chars is None:
            raise AbshapeError(
                f"map {self.grid.name!r} has {self.n_blocks(0)} rooms, more than the 93 region "
                "characters: its rooms live in the levels file only")
        codes = np.full(self.grid.free_mask.shape, ord("#"), dtype=np.uint8)
        codes[self.grid.free_mask] = np.frombuffer(chars.encode("ascii"), np.uint8)[
            self.cell_labels[0]]
        rows = tuple(r.tobytes().decode("ascii") for r in codes)
        goals = tuple(chars[i] for i in np.flatnonzero(self.goal_blocks(0)))
        return dataclasses.replace(self.grid, rows=rows, goal_regions=goals)


def map_abstraction(grid: GridMap | str, levels: int | str = "auto",
                    rooms: Literal["auto", "regions"] = "auto", top: int = DEFAULT_TOP,
                    factor: float = DEFAULT_FACTOR) -> MapAbstraction:
    """The automatic hierarchy of a map: its rooms, then coarser groups of neighbouring rooms.

    Args:
        grid: the map.
        levels: ``"auto"`` (coarsen until a level has at most ``top`` blocks, or cannot shrink)
            or the number K >= 1 of abstract levels (1: the rooms only).
        rooms: ``"auto"`` (:func:`find_rooms`) or ``"regions"`` (the map's region characters).
        top: the ``"auto"`` stopping size.
        factor: each coarser level aims at ``factor`` times fewer blocks.

    Raises:
        AbshapeError: for a bad ``levels`` or ``rooms``, or more levels than the map gives.

    Example:
        >>> map_abstraction("rooms8").blocks                # 8 rooms are few enough
        (8,)
        >>> a = map_abstraction("rooms8", levels=2, factor=2)
        >>> a.names, a.blocks, a.parents[0].tolist()       # 3 groups of rooms, the goal alone
        (('rooms', 'groups1'), (8, 4), [0, 0, 1, 2, 2, 1, 2, 3])
    """
    grid = load_map(grid)
    if rooms == "auto":
        room_labels = find_rooms(grid)
    elif rooms == "regions":
        room_labels = np.asarray(grid.cell_region, dtype=np.int64)
    else:
        raise AbshapeError(f"rooms is {rooms!r}; use 'auto' or 'regions'")
    n = int(room_labels.max()) + 1
    sizes = np.bincount(room_labels, minlength=n)
    classes = goal_blocks(room_labels, n, grid.is_goal_cell).astype(np.int64)
    parents = coarsen_levels(sorted(grid.label_edges(room_labels)), sizes, classes, levels, top,
                             factor)
    labels = [room_labels]
    for p in parents:
        labels.append(p[labels[-1]])
    names = ("rooms", *(f"groups{k}" for k in range(1, len(labels))))
    return MapAbstraction(grid, tuple(labels), tuple(parents), names, rooms)
