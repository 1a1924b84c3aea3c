"""The office task's exact level models: the room and grid levels and their products.

Part of :mod:`abshape.envs.office` (which re-exports everything here); why the tabular products
are Markov in (s, q) is explained there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from abshape.core import AbshapeError, BoolArray
from abshape.envs.automata import DFA
from abshape.envs.grid import check_fail_prob, executed_action_probs
from abshape.envs.maps import GridMap, load_map
from abshape.envs.office_task import (
    GRID_ACTION_NAMES,
    GRID_INTERACT,
    OFFICE_FAIL_PROBS,
    OFFICE_GAMMAS,
    OFFICE_ROLES,
    OfficeLayout,
    _check_prob,
    check_single_exposure,
    office_task,
)
from abshape.envs.product import (
    product_mapping,
    product_mdp,
)
from abshape.envs.rooms import partition_adjacency, region_mapping
from abshape.mdp import TabularMDP
from abshape.shaping import TabularMapping


# ---------------------------------------------------------------------- level models
class LevelModel:
    """A level's model with one CSR entry per distinguishable outcome.

    Attributes:
        mdp: the level's :class:`TabularMDP` (no reward, no termination; the task adds them).
        interacted: per CSR entry, whether the executed action was interact (bip).
        layout: the level's :class:`OfficeLayout`.
    """

    def __init__(self, mdp: TabularMDP, interacted: BoolArray, layout: OfficeLayout) -> None:
        self.mdp = mdp
        self.interacted = interacted
        self.layout = layout

    def product(self, p_closed: float = 0.5, p_person: float = 0.5,
                gamma: float | None = None) -> TabularMDP:
        """The Goal MDP of the level with the task: states s * 10 + q (module docstring)."""
        check_single_exposure(self.layout.dfa, self.layout)
        letters, probs = self.layout.entry_letters(
            self.mdp.next_state, self.interacted, _check_prob("p_closed", p_closed),
            _check_prob("p_person", p_person))
        return product_mdp(self.mdp, self.layout.dfa, letters, probs, gamma=gamma)


def office_grid_level(grid: GridMap | str = "office", fail_prob: float = 0.05,
                      gamma: float = 0.98, dfa: DFA | None = None,
                      roles: Mapping[str, str] = OFFICE_ROLES) -> LevelModel:
    """The grid level with an interact action: 5 actions, failure uniform over all 5.

    Entries are (cell, chosen a, executed b) outcomes: the successor comes from the map's
    neighbour table (:attr:`GridMap.neighbours`, the grid's move model; interact and blocked
    moves stay) and :func:`abshape.envs.grid.executed_action_probs`.

    Example:
        >>> lv = office_grid_level(fail_prob=0.0)
        >>> lv.mdp.n_states, lv.mdp.n_actions, lv.mdp.action_names[-1]
        (152, 5, 'interact')
    """
    grid = load_map(grid)
    dfa = office_task() if dfa is None else dfa
    f = check_fail_prob(fail_prob)
    exec_p = executed_action_probs(f, 5)                       # (chosen, executed)
    S = grid.n_cells
    nb = grid.neighbours
    cell = np.arange(S)
    moved = np.where(nb >= 0, nb, cell[:, None])               # (S, 4)
    succ = np.concatenate([moved, cell[:, None]], axis=1)      # (S, 5) by executed action
    nxt = np.broadcast_to(succ[:, None, :], (S, 5, 5))
    prob = np.broadcast_to(exec_p[None, :, :], (S, 5, 5))
    inter = np.broadcast_to((np.arange(5) == GRID_INTERACT)[None, None, :], (S, 5, 5))
    keep = prob > 0.0
    ptr = np.zeros(S * 5 + 1, dtype=np.int64)
    np.cumsum(keep.reshape(S * 5, 5).sum(axis=1), out=ptr[1:])
    n = int(keep.sum())
    initial = np.zeros(S)
    initial[grid.start_cell] = 1.0
    names = [f"({x},{y})" for x, y in grid.cells.tolist()]
    mdp = TabularMDP(S, 5, ptr, nxt[keep], prob[keep], np.zeros(n), np.zeros(n, dtype=bool),
                     initial, gamma, state_names=names, action_names=GRID_ACTION_NAMES)
    return LevelModel(mdp, inter[keep].copy(), OfficeLayout(grid, dfa, roles, "grid"))


def office_room_level(grid: GridMap | str = "office", fail_prob: float = 0.1,
                      gamma: float = 0.9, dfa: DFA | None = None,
                      roles: Mapping[str, str] = OFFICE_ROLES) -> LevelModel:
    """The room level with an interact action: "go j" per region, then interact.

    Connectivity is derived from the map (:func:`abshape.envs.rooms.partition_adjacency`);
    "go j" reaches j with probability 1 - fail_prob if j touches the current region, else stays;
    interact always stays and emits bip.

    Example:
        >>> lv = office_room_level()
        >>> lv.mdp.state_names, lv.mdp.action_names[-1]
        (('g', 'G', 'y', 'r', 'b'), 'interact')
    """
    grid = load_map(grid)
    dfa = office_task() if dfa is None else dfa
    f = check_fail_prob(fail_prob)
    adj = partition_adjacency(grid, grid.cell_region)
    R = grid.n_regions
    ptr, nxt, prob, inter = [0], [], [], []
    for i in range(R):
        for j in range(R + 1):
            if j < R and adj[i, j]:
                outcomes = [(j, 1.0 - f, False), (i, f, False)]
            else:
                outcomes = [(i, 1.0, j == R)]
            for s2, p, b in outcomes:
                if p > 0.0:
                    nxt.append(s2)
                    prob.append(p)
                    inter.append(b)
            ptr.append(len(nxt))
    n = len(nxt)
    initial = np.zeros(R)
    initial[grid.cell_region[grid.start_cell]] = 1.0
    mdp = TabularMDP(R, R + 1, ptr, nxt, prob, np.zeros(n), np.zeros(n, dtype=bool), initial,
                     gamma, state_names=grid.regions,
                     action_names=[*(f"go {r}" for r in grid.regions), "interact"])
    return LevelModel(mdp, np.array(inter, dtype=bool), OfficeLayout(grid, dfa, roles, "rooms"))


def office_product(level: str = "grid", fail_prob: float | None = None,
                   gamma: float | None = None, p_closed: float = 0.5,
                   p_person: float = 0.5) -> TabularMDP:
    """The office Goal MDP at the ``"grid"`` or ``"rooms"`` level: states s * 10 + q.

    Defaults: :data:`OFFICE_FAIL_PROBS` and :data:`OFFICE_GAMMAS`.

    Example:
        >>> m = office_product("rooms")
        >>> m.n_states, m.n_actions, m.state_names[office_task().n_states * 1]
        (50, 6, 'G|W1')
    """
    if level == "grid":
        build = office_grid_level
    elif level == "rooms":
        build = office_room_level
    else:
        raise AbshapeError(f"level is {level!r}; use 'grid' or 'rooms' (the robot is not tabular)")
    model = build(fail_prob=OFFICE_FAIL_PROBS[level] if fail_prob is None else fail_prob,
                  gamma=OFFICE_GAMMAS[level] if gamma is None else gamma)
    return model.product(p_closed, p_person)


def grid_to_rooms_mapping(grid: GridMap | str = "office", n_q: int | None = None
                          ) -> TabularMapping:
    """φ1 on the products: (cell, q) -> (region(cell), q), indices s * n_q + q.

    Example:
        >>> phi = grid_to_rooms_mapping()
        >>> phi.n_ground, phi.n_abstract
        (1520, 50)
    """
    grid = load_map(grid)
    return product_mapping(region_mapping(grid), office_task().n_states if n_q is None else n_q)


def exploring_starts(mdp: TabularMDP, n_q: int, absorbing: Sequence[int]) -> TabularMDP:
    """The product ``mdp`` (states s * n_q + q) started uniformly in every (s, q), q live.

    Used by fig6's grid level (``grid_starts="uniform"``): started in every cell with every live
    automaton state, the grid level learns values where the robot goes, not only on its path.

    Example:
        >>> m = exploring_starts(office_product("grid"), 10, (8, 9))
        >>> int((m.initial > 0).sum()) == 152 * 8, float(m.initial.sum())
        (True, 1.0)
    """
    live = ~np.isin(np.arange(mdp.n_states) % n_q, np.asarray(absorbing))
    return mdp.with_initial(live / live.sum())


def office_exploring_grid() -> TabularMDP:
    """The office grid product with exploring starts.

    Every cell with every automaton state but accept and sink (:func:`exploring_starts`).

    Example:
        >>> m = office_exploring_grid()
        >>> m.n_states == office_product("grid").n_states, int((m.initial > 0).sum())
        (True, 1216)
    """
    task = office_task()
    absorbing = np.flatnonzero(task.accepting | task.rejecting).tolist()
    return exploring_starts(office_product("grid"), task.n_states, absorbing)
