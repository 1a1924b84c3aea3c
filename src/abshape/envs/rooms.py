"""Abstract room MDPs (SPEC §1.3, M2 in the paper) and, generally, MDPs over partitions of cells.

A partition of a map's cells into blocks (regions, or smaller tiles inside regions) defines an
abstract "go to block j" MDP: states are blocks, there is one action per block; if the current
block and j are connected (some two 4-neighbouring cells lie in them) or joined by an extra edge,
the action reaches j with probability 1 - ``fail_prob`` and stays otherwise; any other action
stays. Entering a goal block gives reward 1 and terminates; goal blocks are terminating
self-loops with reward 0 (a Goal MDP, Def. 2). The mapping φ sends each cell to its block; goal
blocks must be exactly the blocks of goal cells (Assumption 4, Eq. 9-11).

Extra edges model the paper's modelling errors (Fig. 7): M2(b) adds ``p-G`` and M2(c) adds
``p-G,b-p`` to the 8-rooms abstraction, transitions impossible in the grid. Edges are undirected.

**Neighbour actions** (``actions="neighbours"``): the same moves with fewer actions. Action k
from block i is "go to the k-th neighbour of i" (its neighbours in increasing block order,
:func:`block_neighbours`); there are as many actions as the largest number of neighbours of a
non-goal block, and an action beyond block i's own neighbours stays. Each state has the same set
of possible moves (each with the same probability 1 - ``fail_prob``) as with one action per block,
only without the B - degree actions that all stay, so the Bellman optimality equation, and V*
(the potential Φ = V* ∘ φ, Eq. 3), is the same state for state; a learner has S·A pairs to try
instead of S·B.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from abshape.core import AbshapeError, BoolArray, IntArray
from abshape.envs.edges import EdgeSpec, parse_edges
from abshape.envs.grid import check_fail_prob
from abshape.envs.maps import GridMap, load_map
from abshape.envs.render import render_frame
from abshape.mdp import TabularMDP
from abshape.shaping import GoalConsistency, TabularMapping, goal_consistency
from abshape.validation import check_memory

MAX_BLOCKS = 4096
"""Most blocks :func:`partition_mdp` accepts with ``actions="blocks"``: one action per block (B²
pairs)."""

BlockActions = Literal["blocks", "neighbours"]
"""A block graph MDP's actions: one "go to block j" per block, or "go to the k-th neighbour"."""

BLOCK_ACTIONS: tuple[BlockActions, ...] = ("blocks", "neighbours")


def check_block_actions(actions: str) -> BlockActions:
    """``actions`` if it is one of :data:`BLOCK_ACTIONS`, else a one-line AbshapeError."""
    if actions not in BLOCK_ACTIONS:
        raise AbshapeError(f"actions is {actions!r}; use 'blocks' (one 'go to block j' action "
                           "per block) or 'neighbours' (one per neighbour)")
    return actions


def region_mapping(grid: GridMap | str) -> TabularMapping:
    """φ from cells to regions (cell index -> region index).

    Example:
        >>> region_mapping("rooms4").phi[:5].tolist()   # the first cells lie in 'g' then 'y'
        [0, 0, 0, 0, 1]
    """
    grid = load_map(grid)
    return TabularMapping(grid.cell_region, grid.n_regions, require_surjective=True)


def check_labels(labels: Sequence[int] | np.ndarray, n_states: int,
                 what: str = "state", where: str = "") -> tuple[IntArray, int]:
    """Validate a partition: one block per state, blocks numbered 0..B-1 without gaps.

    Returns:
        ``(labels as int64, B)``.

    Raises:
        AbshapeError: naming the bad shape, type, negative label or empty block.

    Example:
        >>> check_labels([0, 1, 1], 3)[1]
        2
        >>> check_labels([0, 2], 2)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: block 1 has no states (the largest label is 2, with 2 blocks \
in use); number the blocks 0..B-1 without gaps
    """
    try:
        lab = np.asarray(labels)
    except (OverflowError, ValueError) as err:
        raise AbshapeError(f"the partition cannot be read as integers ({err}); give one block "
                           f"index per {what}, 0..B-1") from None
    if lab.dtype == object:  # Python ints beyond int64 (2**70) land here
        big = next((v for v in lab.ravel() if isinstance(v, int) and not isinstance(v, bool)
                    and not -2 ** 63 <= v < 2 ** 63), None)
        if big is not None:
            raise AbshapeError(f"label {big} is beyond 64-bit integers; number the blocks "
                               "0..B-1")
    if lab.shape != (n_states,):
        raise AbshapeError(
            f"the partition has shape {lab.shape}, expected ({n_states},): one block per {what}"
            f"{where}")
    if lab.size and not np.issubdtype(lab.dtype, np.integer):
        raise AbshapeError(f"the partition must hold integer block indices, got {lab.dtype}")
    lab = lab.astype(np.int64)
    if lab.size == 0:
        raise AbshapeError("the partition is empty; give one block per state")
    if lab.min() < 0:
        raise AbshapeError(f"label[{int(np.argmin(lab))}] is {lab.min()}; blocks are >= 0")
    n_blocks = int(lab.max()) + 1
    present = np.unique(lab)  # O(S) memory whatever the largest label (never an arange of it)
    if present.size != n_blocks:
        gaps = np.flatnonzero(present != np.arange(present.size))
        first = int(gaps[0]) if gaps.size else int(present.size)
        raise AbshapeError(
            f"block {first} has no {what}s (the largest label is {n_blocks - 1}, with "
            f"{present.size} blocks in use); number the blocks 0..B-1 without gaps")
    return lab, n_blocks


def _check_labels(grid: GridMap, labels: Sequence[int] | np.ndarray) -> tuple[IntArray, int]:
    return check_labels(labels, grid.n_cells, "cell", f" of map {grid.name!r}")


def partition_edges(grid: GridMap, labels: Sequence[int] | np.ndarray,
                    extra_edges: Sequence[tuple[int, int]] = ()) -> IntArray:
    """(E, 2) the undirected block pairs (i, j), i < j, of a partition, sorted.

    Derived edges plus ``extra_edges``: the sparse form of :func:`partition_adjacency` (E
    pairs, not B²).

    Example:
        >>> partition_edges(load_map("rooms4"), load_map("rooms4").cell_region).tolist()
        [[0, 1], [0, 2], [1, 3], [2, 3]]
    """
    lab, n_blocks = _check_labels(grid, labels)
    pairs = set(grid.label_edges(lab))
    for edge in extra_edges:
        i, j = (int(v) for v in edge)
        if not (0 <= i < n_blocks and 0 <= j < n_blocks) or i == j:
            raise AbshapeError(
                f"extra edge {edge!r} must join two different blocks in [0, {n_blocks})"
            )
        pairs.add((min(i, j), max(i, j)))
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def partition_adjacency(grid: GridMap, labels: Sequence[int] | np.ndarray,
                        extra_edges: Sequence[tuple[int, int]] = ()) -> BoolArray:
    """(B, B) symmetric connectivity of a partition: derived edges plus ``extra_edges``.

    Raises:
        AbshapeError: for bad labels or edges, or a (B, B) matrix above the memory budget
            (:func:`abshape.validation.check_memory`; :func:`partition_edges` is the sparse
            form).

    Example:
        >>> adj = partition_adjacency(load_map("rooms4"), load_map("rooms4").cell_region)
        >>> adj.astype(int).tolist()        # regions g y r b
        [[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]]
    """
    edges = partition_edges(grid, labels, extra_edges)
    n_blocks = int(np.asarray(labels).max()) + 1
    check_memory(f"the ({n_blocks}, {n_blocks}) adjacency of a partition", n_blocks ** 2,
                 "use larger blocks, or the sparse partition_edges (actions='neighbours')")
    adj = np.zeros((n_blocks, n_blocks), dtype=bool)
    adj[edges[:, 0], edges[:, 1]] = adj[edges[:, 1], edges[:, 0]] = True
    return adj


class CellNames(Sequence[str]):
    """``cell (x, y)`` per cell index: a goal-consistency message's states are cells."""

    def __init__(self, grid: GridMap) -> None:
        self._cells = grid.cells

    def __len__(self) -> int:
        return len(self._cells)

    def __getitem__(self, i: Any) -> Any:
        x, y = self._cells[int(i)]
        return f"cell ({int(x)}, {int(y)})"


def check_goal_blocks(grid: GridMap, labels: Sequence[int] | np.ndarray) -> GoalConsistency:
    """Assumption 4 (Eq. 9-11) for a partition, with goal blocks = blocks holding goal cells.

    ``.ok`` is True iff every block is all goal cells or has none.
    """
    lab, n_blocks = _check_labels(grid, labels)
    goal_blocks = np.zeros(n_blocks, dtype=bool)
    goal_blocks[lab[grid.is_goal_cell]] = True
    return goal_consistency(TabularMapping(lab, n_blocks), grid.is_goal_cell, goal_blocks)


def _move_graph(adjacency: np.ndarray, goal_blocks: np.ndarray) -> tuple[BoolArray, BoolArray]:
    """(adjacency without self-loops and without moves out of goal blocks, goal mask)."""
    adj = np.array(adjacency, dtype=bool)
    B = adj.shape[0]
    if adj.ndim != 2 or adj.shape != (B, B):
        raise AbshapeError(f"adjacency has shape {adj.shape}; it must be square (B, B)")
    goal = np.asarray(goal_blocks, dtype=bool)
    if goal.shape != (B,):
        raise AbshapeError(f"goal_blocks has shape {goal.shape}, expected ({B},)")
    np.fill_diagonal(adj, False)
    adj[goal] = False  # goal blocks only self-loop
    return adj, goal


def block_neighbours(adjacency: np.ndarray, goal_blocks: np.ndarray) -> IntArray:
    """(B, A) the block that neighbour action k leads to from block i (i itself: it stays).

    Row i lists the blocks i can move to in increasing order, then i for the remaining slots;
    A is the largest number of moves of a block (at least 1). Goal blocks move nowhere.

    Example:
        A path 0 - 1 - 2 (goal 2): block 1 has two neighbours, block 0 one.

        >>> adj = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], bool)
        >>> block_neighbours(adj, np.array([False, False, True])).tolist()
        [[1, 0], [0, 2], [2, 2]]
    """
    adj, _ = _move_graph(adjacency, goal_blocks)
    rows, cols = np.nonzero(adj)  # row-major: each row's neighbours in increasing order
    return _neighbour_table(adj.shape[0], rows, cols)


def edge_neighbours(n_blocks: int, edges: np.ndarray, goal_blocks: np.ndarray) -> IntArray:
    """:func:`block_neighbours` of undirected edges (E, 2), in O(E) memory: the same table.

    ``edges`` as :func:`partition_edges` gives them; no (B, B) matrix is built.

    Example:
        >>> edge_neighbours(3, np.array([[0, 1], [1, 2]]), np.array([False, False, True])
        ...                 ).tolist()
        [[1, 0], [0, 2], [2, 2]]
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    goal = np.asarray(goal_blocks, dtype=bool)
    if goal.shape != (n_blocks,):
        raise AbshapeError(f"goal_blocks has shape {goal.shape}, expected ({n_blocks},)")
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    keep = (rows != cols) & ~goal[rows]  # no self-loops, no moves out of goal blocks
    order = np.unique(rows[keep] * np.int64(n_blocks) + cols[keep])  # sorted, row-major
    return _neighbour_table(n_blocks, order // n_blocks, order % n_blocks)


def _neighbour_table(B: int, rows: np.ndarray, cols: np.ndarray) -> IntArray:
    """The (B, A) table of directed moves ``rows -> cols``, sorted row-major and unique."""
    degree = np.bincount(rows, minlength=B)
    n_actions = max(1, int(degree.max()) if B else 1)
    check_memory(f"the ({B}, {n_actions}) neighbour-action table", 48 * B * n_actions,
                 "use larger blocks (a coarser level): some block has "
                 f"{n_actions} neighbours")
    first = np.zeros(B, dtype=np.int64)
    np.cumsum(degree[:-1], out=first[1:])
    table = np.repeat(np.arange(B, dtype=np.int64)[:, None], n_actions, axis=1)
    table[rows, np.arange(rows.size) - first[rows]] = cols
    return table


def block_graph_mdp(adjacency: np.ndarray, goal_blocks: np.ndarray, initial: np.ndarray,
                    fail_prob: float = 0.1, gamma: float = 0.9,
                    state_names: Sequence[str] | None = None,
                    actions: BlockActions = "blocks") -> TabularMDP:
    """The "go to block j" MDP of a block graph (module docstring).

    Args:
        adjacency: (B, B) bool, ``[i, j]``: block i can move to block j.
        goal_blocks: (B,) bool.
        initial: (B,) start distribution over blocks.
        fail_prob: probability that a possible move stays instead (paper: 0.1).
        gamma: discount γ (paper: 0.9).
        state_names: optional block names (with ``actions="blocks"`` the actions are then named
            ``go <name>``).
        actions: ``"blocks"``: action j is "go to block j", B actions (the paper's);
            ``"neighbours"``: action k is "go to the k-th neighbour" (:func:`block_neighbours`,
            named ``go to neighbour k``), as many actions as the most neighbours of a block.
            Both have the same V* (module docstring).

    Raises:
        AbshapeError: for a non-square adjacency, a bad ``actions``, or more than
            :data:`MAX_BLOCKS` blocks with ``actions="blocks"``.

    Example:
        Two blocks, 0 → 1 (goal): V*(0) = 0.9 + 0.1 γ V*(0).

        >>> from abshape.mdp import value_iteration
        >>> m = block_graph_mdp(np.array([[0, 1], [1, 0]], bool), np.array([False, True]),
        ...                     np.array([1.0, 0.0]))
        >>> round(float(value_iteration(m).values[0]), 6)        # 0.9 / 0.91
        0.989011
        >>> n = block_graph_mdp(np.array([[0, 1], [1, 0]], bool), np.array([False, True]),
        ...                     np.array([1.0, 0.0]), actions="neighbours")
        >>> n.n_actions, n.action_names, round(float(value_iteration(n).values[0]), 6)
        (1, ('go to neighbour 0',), 0.989011)
    """
    f = check_fail_prob(fail_prob)
    kind = check_block_actions(actions)
    adj, goal = _move_graph(adjacency, goal_blocks)
    B = adj.shape[0]
    if kind == "blocks" and B > MAX_BLOCKS:
        raise AbshapeError(
            f"the partition has {B} blocks; the abstract MDP has one action per block and "
            f"accepts at most {MAX_BLOCKS}: use larger blocks (a coarser level), or "
            "actions='neighbours'")
    if kind == "blocks":
        target = np.broadcast_to(np.arange(B)[None, :], (B, B))
        return _moves_mdp(target, adj, goal, initial, f, gamma, state_names, kind)
    target = block_neighbours(adj, goal)
    return _moves_mdp(target, target != np.arange(B)[:, None], goal, initial, f, gamma,
                      state_names, kind)


def _moves_mdp(target: np.ndarray, moves: np.ndarray, goal: BoolArray, initial: np.ndarray,
               f: float, gamma: float, state_names: Sequence[str] | None,
               kind: BlockActions) -> TabularMDP:
    """The block graph MDP of (B, A) targets and where each action moves (module docstring)."""
    B, A = target.shape
    move_p = np.where(moves, 1.0 - f, 0.0)
    stay_p = 1.0 - move_p
    i_idx = np.broadcast_to(np.arange(B)[:, None], (B, A))
    nxt = np.stack([target, i_idx], axis=-1)
    prob = np.stack([move_p, stay_p], axis=-1)
    keep = prob > 0.0
    counts = keep.reshape(B * A, 2).sum(axis=1)
    ptr = np.zeros(B * A + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    next_state = nxt[keep]
    from_goal = np.broadcast_to(goal[:, None, None], keep.shape)[keep]
    enters = goal[next_state] & ~from_goal
    names = None if state_names is None else list(state_names)
    if kind == "neighbours":
        action_names: list[str] | None = [f"go to neighbour {k}" for k in range(A)]
    else:
        action_names = None if names is None else [f"go {n}" for n in names]
    return TabularMDP(B, A, ptr, next_state, prob[keep], enters.astype(np.float64),
                      enters | from_goal, np.asarray(initial, dtype=np.float64), gamma,
                      state_names=names, action_names=action_names)


def partition_mdp(
    grid: GridMap | str,
    labels: Sequence[int] | np.ndarray,
    fail_prob: float = 0.1,
    gamma: float = 0.9,
    extra_edges: Sequence[tuple[int, int]] = (),
    state_names: Sequence[str] | None = None,
    allow_goal_mismatch: bool = False,
    actions: BlockActions = "blocks",
) -> TabularMDP:
    """The "go to block j" MDP over a partition of the cells (module docstring).

    Args:
        grid: the map (its goal cells define the goal blocks).
        labels: block index per cell, shape (n_cells,), blocks numbered 0..B-1.
        fail_prob: probability that a move between connected blocks stays instead (paper: 0.1).
        gamma: discount γ (paper: 0.9).
        extra_edges: additional undirected edges as pairs of block indices.
        state_names: optional names of the blocks.
        allow_goal_mismatch: accept a partition that breaks Assumption 4 (a block mixing goal
            and non-goal cells); such a block counts as a goal. Off by default.
        actions: ``"blocks"`` (one "go to block j" per block) or ``"neighbours"`` (one per
            neighbour, the same V*), see :func:`block_graph_mdp`.

    Raises:
        AbshapeError: for a map without goals, bad labels or edges, a bad ``actions``, more
            than :data:`MAX_BLOCKS` blocks (``actions="blocks"``), or a partition breaking
            Assumption 4.

    Example:
        Three regions in a row, a-b-c, goal c: V*(b) = 0.9 + 0.1 γ V*(b) and
        V*(a) = 0.9 γ V*(b) + 0.1 γ V*(a).

        >>> from abshape.mdp import value_iteration
        >>> m = GridMap("row", ("#####", "#abc#", "#####"), (1, 1), ("c",))
        >>> v = value_iteration(partition_mdp(m, m.cell_region)).values
        >>> vb = 0.9 / (1 - 0.09)
        >>> bool(np.allclose(v, [0.81 * vb / 0.91, vb, 0.0]))
        True
    """
    grid = load_map(grid)
    if not grid.goal_regions:
        raise AbshapeError(
            f"map {grid.name!r} has no goal regions, so its abstract MDP has no reward; add a "
            "'goal: R' header line, or take the goal from a task automaton"
        )
    f = check_fail_prob(fail_prob)
    kind = check_block_actions(actions)
    lab, B = _check_labels(grid, labels)
    if kind == "blocks" and B > MAX_BLOCKS:
        raise AbshapeError(
            f"the partition has {B} blocks; partition_mdp has one action per block and accepts "
            f"at most {MAX_BLOCKS}: use larger blocks, or actions='neighbours'"
        )
    consistency = check_goal_blocks(grid, lab)
    if not consistency.ok and not allow_goal_mismatch:
        raise AbshapeError(
            consistency.message(CellNames(grid)) + "; make goal blocks hold only goal cells, "
            "or pass allow_goal_mismatch=True"
        )
    goal = np.zeros(B, dtype=bool)
    goal[lab[grid.is_goal_cell]] = True
    initial = np.zeros(B)
    initial[lab[grid.start_cell]] = 1.0
    if kind == "blocks":
        return block_graph_mdp(partition_adjacency(grid, lab, extra_edges), goal, initial, f,
                               gamma, state_names=state_names, actions=kind)
    # the sparse path (it exists to pass MAX_BLOCKS): no (B, B) matrix, the same table
    target = edge_neighbours(B, partition_edges(grid, lab, extra_edges), goal)
    return _moves_mdp(target, target != np.arange(B)[:, None], goal, initial, f, gamma,
                      state_names, kind)


def _region_edge_indices(grid: GridMap, extra_edges: EdgeSpec) -> tuple[tuple[int, int], ...]:
    return tuple((grid.region_index(a), grid.region_index(b)) for a, b in parse_edges(extra_edges))


def room_mdp(grid: GridMap | str, fail_prob: float = 0.1, gamma: float = 0.9,
             extra_edges: EdgeSpec = ()) -> TabularMDP:
    """The abstract room MDP M2: :func:`partition_mdp` over the map's regions.

    States are regions (named by their characters, in :attr:`GridMap.regions` order), action j
    is "go j". ``extra_edges`` takes region characters (``"p-G,b-p"``, see :func:`parse_edges`).

    Example:
        >>> from abshape.mdp import value_iteration
        >>> m = room_mdp("rooms8")
        >>> m.state_names, m.action_names[:2]
        (('g', 'b', 'o', 'p', 'r', 'y', 'B', 'G'), ('go g', 'go b'))
        >>> v = value_iteration(m).values
        >>> round(float(v[m.state_names.index("B")]), 6)   # one step from G: 0.9 / (1 - 0.1 γ)
        0.989011
    """
    grid = load_map(grid)
    return partition_mdp(grid, grid.cell_region, fail_prob, gamma,
                         _region_edge_indices(grid, extra_edges), state_names=grid.regions)


def block_partition(grid: GridMap | str, block: int = 2,
                    parent: int | None = None) -> tuple[IntArray, TabularMapping]:
    """Split every region into ``block`` x ``block`` tiles: a middle level between cells and rooms.

    A block is the set of cells in the same tile *and* the same region, so blocks nest inside
    regions (rooms -> blocks -> cells). Tiles are aligned on the map (tile ``x // block``,
    ``y // block``), so the blocks of a size nest inside the blocks of any multiple of it, and
    hierarchies of several block levels can be stacked (rooms -> 4x4 -> 2x2 -> cells). Blocks are
    numbered by first appearance in row-major cell order. A block may be disconnected inside its
    tile where walls cut it diagonally; the partition MDP then still treats it as one state.

    Args:
        grid: the map.
        block: the tile size.
        parent: the tile size of the level above, a multiple of ``block``; None: the level above
            is the regions.

    Returns:
        ``(labels, up)``: the block of each cell (feed it to :func:`partition_mdp` and to
        :class:`TabularMapping`), and φ from these blocks to the level above (the regions, or the
        ``parent`` blocks).

    Raises:
        AbshapeError: for a tile size that is not a positive integer, or a parent that is not a
            larger multiple of it.

    Example:
        5x5 tiles cut rooms4's g into 3 blocks (its room and two door cells), y into 2, and
        leave r and b whole:

        >>> labels, up = block_partition("rooms4", 5)
        >>> int(labels.max()) + 1, np.bincount(up.phi).tolist()    # regions g y r b
        (7, [3, 2, 1, 1])
        >>> fine, up = block_partition("rooms4", 2, parent=4)       # 2x2 blocks in 4x4 blocks
        >>> coarse, _ = block_partition("rooms4", 4)
        >>> bool((up.phi[fine] == coarse).all())
        True
    """
    grid = load_map(grid)
    b = _tile_size("block", block)
    xs, ys = grid.cells[:, 0] // b, grid.cells[:, 1] // b
    tiles_x = (grid.width + b - 1) // b
    key = (grid.cell_region * ((grid.height + b - 1) // b) + ys) * tiles_x + xs
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    # Renumber so that blocks appear in row-major cell order.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    labels = rank[inverse.ravel()].astype(np.int64)
    if parent is None:
        above, n_above = grid.cell_region, grid.n_regions
    else:
        p = _tile_size("parent", parent)
        if p <= b or p % b:
            raise AbshapeError(
                f"parent tile size {parent} must be a larger multiple of the block size {block}, "
                "so that every block lies inside one parent block")
        above, _ = block_partition(grid, p)
        n_above = int(above.max()) + 1
    block_above = np.empty(order.size, dtype=np.int64)
    block_above[labels] = above
    return labels, TabularMapping(block_above, n_above, require_surjective=True)


def _tile_size(name: str, value: Any) -> int:
    if (isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating)
            or value != int(value) or value < 1):
        raise AbshapeError(f"{name} is {value!r}; it must be a positive integer")
    return int(value)


class RoomEnv(gym.Env[int, int]):
    """Gymnasium simulator of the room MDP M2; :meth:`to_mdp` is its exact model.

    Observations and actions are region indices (``Discrete(n_regions)``). Action j moves to
    region j with probability 1 - ``fail_prob`` if it is connected to the current one, else
    the agent stays. Randomness comes from ``self.np_random`` only. No internal time limit
    (registered ids use 30 steps).

    Example:
        >>> env = RoomEnv("rooms8")
        >>> obs, info = env.reset(seed=0)
        >>> info["region"], int(env.action_space.n)
        ('g', 8)
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(self, grid: GridMap | str = "rooms8", fail_prob: float = 0.1,
                 extra_edges: EdgeSpec = (), render_mode: str | None = None) -> None:
        self.grid = load_map(grid)
        self.fail_prob = check_fail_prob(fail_prob)
        self.extra_edges = parse_edges(extra_edges)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise AbshapeError(f"render_mode is {render_mode!r}; use None, 'ansi' or 'rgb_array'")
        self.render_mode = render_mode
        self.to_mdp()  # validates goals, edges and Assumption 4 up front
        self._adj = partition_adjacency(self.grid, self.grid.cell_region,
                                        _region_edge_indices(self.grid, self.extra_edges))
        self._goal = self.grid.is_goal_region
        n = self.grid.n_regions
        self.observation_space = spaces.Discrete(n)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(n)  # type: ignore[assignment]
        self._start = int(self.grid.cell_region[self.grid.start_cell])
        self._region = self._start

    def to_mdp(self, gamma: float = 0.9) -> TabularMDP:
        """The exact model with the same dynamics (:func:`room_mdp`)."""
        return room_mdp(self.grid, self.fail_prob, gamma, self.extra_edges)

    def _info(self) -> dict[str, Any]:
        return {"region": self.grid.regions[self._region]}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Start in the region of the map's start cell."""
        super().reset(seed=seed)
        self._region = self._start
        return self._region, self._info()

    def step(self, action: int) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """Try to go to region ``action``; reward 1 and ``terminated`` on entering a goal."""
        j = int(action)
        if not 0 <= j < self.grid.n_regions:
            raise AbshapeError(f"action {action!r} is not a region index in [0, "
                               f"{self.grid.n_regions})")
        if self._goal[self._region]:
            return self._region, 0.0, True, False, self._info()
        if self._adj[self._region, j] and self.np_random.random() < 1.0 - self.fail_prob:
            self._region = j
        terminated = bool(self._goal[self._region])
        return self._region, 1.0 if terminated else 0.0, terminated, False, self._info()

    def render(self) -> str | np.ndarray | None:
        """The map with the current region marked (``*`` in text, brighter in RGB)."""
        return render_frame(self.render_mode, self.grid, highlight_region=self._region)
