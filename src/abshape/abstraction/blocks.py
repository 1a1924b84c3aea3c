"""Abstractions of any tabular model: a partition's abstract MDP, and coarser partitions.

Nothing here knows about grids: a partition is an int label per ground state (blocks numbered
0..B-1), the ground is any :class:`~abshape.mdp.TabularMDP`. The grid-specific part (finding the
rooms of a map) is :mod:`abshape.abstraction.rooms`.

**The abstract MDP of a partition** (:func:`partition_abstract_mdp`): states are blocks, there is
one action per block; action j from block i reaches j with probability 1 - ``fail_prob`` if some
ground transition (p > 0, any action) goes from a state of i to a state of j, and stays
otherwise. Entering a goal block gives reward 1 and terminates; goal blocks are terminating
self-loops with reward 0 (a Goal MDP, Def. 2). On a grid map this is exactly
:func:`abshape.envs.partition_mdp` (the tests check it array by array). With
``actions="neighbours"`` action k is "go to the k-th neighbouring block" instead
(:func:`~abshape.envs.rooms.block_neighbours`): as many actions as the most neighbours of a block,
the same possible moves, hence the same V* (:mod:`abshape.envs.rooms`).

**Coarser partitions** (:func:`coarsen`, :func:`coarsen_levels`): blocks are merged with
neighbouring blocks by rounds of greedy matching on the (undirected) block graph, so each group is
connected, and blocks of different classes (goal and non-goal: Assumption 4) are never merged.
A round visits the blocks from the smallest (cells) to the largest, ties by index, and matches
each unmatched block with its unmatched neighbour of the same class that is smallest, then
shares most neighbours with it, then has the lowest index. A level repeats rounds until it has at
most ``ceil(B / factor)`` groups (at least 2) or no round merges anything.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from abshape.core import AbshapeError, BoolArray, FloatArray, IntArray
from abshape.envs.rooms import (
    BlockActions,
    block_graph_mdp,
    check_block_actions,
    check_labels,
)
from abshape.mdp import TabularMDP
from abshape.shaping import TabularMapping, goal_consistency

DEFAULT_TOP = 8
"""``levels="auto"`` stops at the first level with at most this many blocks."""

DEFAULT_FACTOR = 4
"""Each coarser level aims at this many times fewer blocks than the one below."""


def transition_adjacency(mdp: TabularMDP, labels: Sequence[int] | np.ndarray) -> BoolArray:
    """(B, B) directed block graph: ``[i, j]`` iff some transition with p > 0 goes from i to j ≠ i.

    Example:
        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 1.0, True),
        ...     (2, 0, 2, 1.0, 0.0, True)], initial=[1, 0, 0])
        >>> transition_adjacency(m, [0, 0, 1]).astype(int).tolist()
        [[0, 1], [0, 0]]
    """
    lab, n = check_labels(labels, mdp.n_states)
    src = np.repeat(np.arange(mdp.n_states), np.diff(mdp.ptr).reshape(mdp.n_states, -1).sum(1))
    a, b = lab[src], lab[mdp.next_state]
    cross = (mdp.prob > 0) & (a != b)
    adj = np.zeros((n, n), dtype=bool)
    adj[a[cross], b[cross]] = True
    return adj


def default_goals(mdp: TabularMDP) -> BoolArray:
    """The goal states of a Goal MDP: entered by a terminating transition with reward 1 (Def. 2).

    (The same definition as :func:`abshape.analysis.goal_states`.)
    """
    hit = mdp.terminated & np.isclose(mdp.reward, 1.0) & (mdp.prob > 0)
    goals = np.zeros(mdp.n_states, dtype=bool)
    goals[mdp.next_state[hit]] = True
    return goals


def goal_blocks(labels: IntArray, n_blocks: int, goals: np.ndarray) -> BoolArray:
    """(B,) the blocks that hold a goal state."""
    out = np.zeros(n_blocks, dtype=bool)
    out[labels[np.asarray(goals, dtype=bool)]] = True
    return out


def partition_abstract_mdp(
    mdp: TabularMDP,
    labels: Sequence[int] | np.ndarray,
    fail_prob: float = 0.1,
    gamma: float = 0.9,
    goals: Sequence[bool] | np.ndarray | None = None,
    state_names: Sequence[str] | None = None,
    allow_goal_mismatch: bool = False,
    actions: BlockActions = "blocks",
) -> TabularMDP:
    """The "go to a neighbouring block" MDP of a partition of any tabular model.

    Args:
        mdp: the ground model (its transitions define which blocks neighbour which, its initial
            distribution the blocks' one).
        labels: block of each ground state, blocks numbered 0..B-1.
        fail_prob: probability that a possible move stays instead.
        gamma: the abstract discount.
        goals: mask of the ground goal states (default: :func:`default_goals`).
        state_names: optional block names.
        allow_goal_mismatch: accept a block mixing goal and non-goal states (it counts as a
            goal). Off by default: Assumption 4 (Eq. 9-11) must hold.
        actions: ``"blocks"`` (action j: "go to block j") or ``"neighbours"`` (action k: "go
            to the k-th neighbouring block"; the same V*), see
            :func:`~abshape.envs.rooms.block_graph_mdp`.

    Raises:
        AbshapeError: for bad labels, no goal, a bad ``actions``, more than ``MAX_BLOCKS``
            blocks (``actions="blocks"``), or a partition that breaks Assumption 4.

    Example:
        A chain 0 → 1 → 2 → 3 (goal), blocks {0, 1}, {2}, {3}:

        >>> m = TabularMDP.from_transitions(4, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 0.0, False),
        ...     (2, 0, 3, 1.0, 1.0, True), (3, 0, 3, 1.0, 0.0, True)], initial=[1, 0, 0, 0])
        >>> a = partition_abstract_mdp(m, [0, 0, 1, 2])
        >>> a.n_states, a.initial.tolist()
        (3, [1.0, 0.0, 0.0])
    """
    kind = check_block_actions(actions)
    lab, B = check_labels(labels, mdp.n_states)
    g = default_goals(mdp) if goals is None else np.asarray(goals, dtype=bool)
    if g.shape != (mdp.n_states,):
        raise AbshapeError(f"goals has shape {g.shape}, expected ({mdp.n_states},)")
    if not g.any():
        raise AbshapeError(
            "the ground model has no goal states, so the abstract MDP has no reward; give "
            "goals= (a mask of the goal states)")
    gb = goal_blocks(lab, B, g)
    consistency = goal_consistency(TabularMapping(lab, B), g, gb)
    if not consistency.ok and not allow_goal_mismatch:
        raise AbshapeError(
            consistency.message() + "; make goal blocks hold only goal states, or pass "
            "allow_goal_mismatch=True")
    initial = np.bincount(lab, weights=mdp.initial, minlength=B)
    return block_graph_mdp(transition_adjacency(mdp, lab), gb, initial, fail_prob, gamma,
                           state_names, actions=kind)


# ------------------------------------------------------------------------ coarser partitions
def _block_graph(adjacency: np.ndarray | Sequence[tuple[int, int]],
                 sizes: Sequence[float] | np.ndarray, classes: Sequence[int] | np.ndarray | None
                 ) -> tuple[FloatArray, IntArray, list[set[int]]]:
    """Checked (sizes, classes, neighbour sets) of a block graph; one line for a bad shape."""
    try:
        w = np.asarray(sizes, dtype=np.float64)
        cls = (np.zeros(w.size, dtype=np.int64) if classes is None
               else np.asarray(classes, dtype=np.int64))
    except (TypeError, ValueError, OverflowError) as err:
        raise AbshapeError(f"sizes and classes must be numbers, one per block ({err})") from None
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or (w < 0).any():
        raise AbshapeError(f"sizes has shape {w.shape}; give one finite size >= 0 per block")
    if cls.shape != w.shape:
        raise AbshapeError(f"classes has shape {cls.shape}, expected {w.shape}: one per block")
    return w, cls, _neighbour_sets(adjacency, w.size)


def _neighbour_sets(adjacency: np.ndarray | Sequence[tuple[int, int]], n: int
                    ) -> list[set[int]]:
    nbrs: list[set[int]] = [set() for _ in range(n)]
    if isinstance(adjacency, np.ndarray) and adjacency.ndim == 2 and (
            adjacency.dtype == bool or adjacency.shape == (n, n)):  # else an (E, 2) pair array
        if adjacency.shape != (n, n):
            raise AbshapeError(f"adjacency has shape {adjacency.shape}, expected ({n}, {n}) for "
                               f"{n} blocks")
        pairs = np.argwhere(adjacency | adjacency.T)
    else:
        try:
            pairs = np.asarray(list(adjacency), dtype=np.int64)
        except (TypeError, ValueError, OverflowError) as err:
            raise AbshapeError(f"adjacency must be a (B, B) matrix or (i, j) pairs ({err})"
                               ) from None
        if pairs.size and (pairs.ndim != 2 or pairs.shape[1] != 2):
            raise AbshapeError(f"adjacency pairs have shape {pairs.shape}; give (i, j) pairs")
        pairs = pairs.reshape(-1, 2)
        outside = np.flatnonzero(((pairs < 0) | (pairs >= n)).any(axis=1))
        if outside.size:
            i, j = pairs[outside[0]].tolist()
            raise AbshapeError(f"adjacency pair ({i}, {j}) joins a block outside [0, {n})")
    for i, j in pairs.tolist():
        if i != j:
            nbrs[i].add(j)
            nbrs[j].add(i)
    return nbrs


def _match_round(nbrs: list[set[int]], sizes: FloatArray, classes: IntArray) -> IntArray:
    """One round of greedy matching: the group of each block (groups numbered by first block)."""
    n = len(nbrs)
    partner = np.full(n, -1, dtype=np.int64)
    for g in np.lexsort((np.arange(n), sizes)).tolist():
        if partner[g] >= 0:
            continue
        cands = [h for h in nbrs[g] if partner[h] < 0 and classes[h] == classes[g]]
        if not cands:
            continue
        h = min(cands, key=lambda c: (sizes[c], -len(nbrs[g] & nbrs[c]), c))
        partner[g], partner[h] = h, g
    root = np.where(partner >= 0, np.minimum(np.arange(n), partner), np.arange(n))
    _, group = np.unique(root, return_inverse=True)
    return group.astype(np.int64).ravel()


def coarsen(adjacency: np.ndarray | Sequence[tuple[int, int]], sizes: Sequence[float] | np.ndarray,
            classes: Sequence[int] | np.ndarray | None = None,
            factor: float = DEFAULT_FACTOR) -> IntArray:
    """One coarser level: the group of each block (module docstring), groups numbered 0..G-1.

    Args:
        adjacency: the block graph, a (B, B) bool matrix (symmetrised) or (i, j) pairs.
        sizes: the weight of each block (its cells).
        classes: blocks of different classes are never merged (e.g. 1 for goal blocks).
        factor: aim at ``ceil(B / factor)`` groups (at least 2).

    Example:
        A path of 4 blocks becomes two pairs:

        >>> coarsen([(0, 1), (1, 2), (2, 3)], [1, 1, 1, 1], factor=2).tolist()
        [0, 0, 1, 1]
    """
    w, cls, nbrs = _block_graph(adjacency, sizes, classes)
    n = w.size
    if not float(factor) > 1.0:
        raise AbshapeError(f"factor is {factor}; it must be > 1")
    target = max(2, math.ceil(n / float(factor)))
    group = np.arange(n, dtype=np.int64)
    while group.max() + 1 > target:
        g = _match_round(nbrs, w, cls)
        m = int(g.max()) + 1
        if m == len(nbrs):
            break  # nothing merged
        new_nbrs: list[set[int]] = [set() for _ in range(m)]
        for i, s in enumerate(nbrs):
            new_nbrs[g[i]].update(int(g[j]) for j in s)
        for i, s in enumerate(new_nbrs):
            s.discard(i)
        new_w = np.bincount(g, weights=w, minlength=m).astype(np.float64)
        new_cls = np.zeros(m, dtype=np.int64)
        new_cls[g] = cls
        nbrs, w, cls, group = new_nbrs, new_w, new_cls, g[group]
    return group


def coarsen_levels(adjacency: np.ndarray | Sequence[tuple[int, int]],
                   sizes: Sequence[float] | np.ndarray,
                   classes: Sequence[int] | np.ndarray | None = None,
                   levels: int | str = "auto", top: int = DEFAULT_TOP,
                   factor: float = DEFAULT_FACTOR) -> list[IntArray]:
    """Parents of successively coarser levels above a partition.

    Args:
        adjacency: the block graph of the finest partition.
        sizes: cells per block.
        classes: blocks of different classes never merge.
        levels: ``"auto"`` (coarsen while a level has more than ``top`` blocks and can still
            shrink) or the number K >= 1 of abstract levels in all, the finest one included
            (K - 1 coarser levels).
        top: see ``levels="auto"``.
        factor: each level aims at this many times fewer blocks.

    Returns:
        ``parents[k]``: the block of level k + 1 of each block of level k (level 0 is the
        given partition).

    Raises:
        AbshapeError: for a bad ``levels``, or K levels that the graph cannot give (a level that
            cannot shrink any more).

    Example:
        A path of 8 blocks: pairs, then pairs of pairs.

        >>> path = [(i, i + 1) for i in range(7)]
        >>> ps = coarsen_levels(path, [1] * 8, levels=3, factor=2)
        >>> [p.tolist() for p in ps]
        [[0, 0, 1, 1, 2, 2, 3, 3], [0, 0, 1, 1]]
    """
    want = parse_levels(levels)
    w, cls, nbrs = _block_graph(adjacency, sizes, classes)
    pairs = [(i, j) for i, s in enumerate(nbrs) for j in s if i < j]
    parents: list[IntArray] = []
    n = w.size
    if isinstance(top, bool) or not isinstance(top, int) or top < 2:
        raise AbshapeError(f"top is {top!r}; it must be an integer >= 2")
    while (n > top) if want is None else (len(parents) + 1 < want):
        group = coarsen(pairs, w, cls, factor=factor)
        m = int(group.max()) + 1
        if m == n:
            if want is None:
                break
            raise AbshapeError(
                f"levels is {want}, but level {len(parents) + 1} ({n} blocks) cannot be "
                "coarsened any more (a level keeps at least 2 blocks and merges only "
                "neighbouring blocks of one class, goal blocks apart): use at most "
                f"--levels {len(parents) + 1}, or auto")
        parents.append(group)
        w = np.bincount(group, weights=w, minlength=m).astype(np.float64)
        new_cls = np.zeros(m, dtype=np.int64)
        new_cls[group] = cls
        cls = new_cls
        pairs = sorted({(min(a, b), max(a, b)) for a, b in
                        ((int(group[i]), int(group[j])) for i, j in pairs) if a != b})
        n = m
    return parents


def parse_levels(levels: int | str) -> int | None:
    """``"auto"`` → None, an integer K >= 1 (or its text) → K.

    Example:
        >>> parse_levels("auto"), parse_levels("3"), parse_levels(2)
        (None, 3, 2)
    """
    if isinstance(levels, str) and levels.strip().lower() == "auto":
        return None
    try:
        if isinstance(levels, bool | float):
            raise ValueError
        k = int(levels)
    except (TypeError, ValueError):
        raise AbshapeError(
            f"levels is {levels!r}; give 'auto' or a number K >= 1 of abstract levels") from None
    if k < 1:
        raise AbshapeError(f"levels is {k}; give 'auto' or a number K >= 1 of abstract levels")
    return k
