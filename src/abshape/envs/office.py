"""The office map and the paper's interaction task at three levels (SPEC §1.5, Fig. 5, 6).

Map ``office`` (21 x 11, start (16, 6)): corridor ``G``; room 1 has entrance ``r`` (fluent
``out1``) and inside ``g`` (``in1``); room 2 has entrance ``b`` (``out2``) and inside ``y``
(``in2``). Each episode each room's door is closed with probability 1/2 and holds a person with
probability 1/2, independently. The fluents after each step: the location of the agent
(``out1``, ``in1``, ``out2``, ``in2`` or none in the corridor), ``closed`` at an entrance whose
door is closed, ``person`` inside a room with a person, and ``bip`` when the *executed* action
was interact. Doors do not block movement [ref]: "closed" is only a perception.

The task (:func:`office_task`, the file ``tasks/office.json``, 10 states) reads those letters:
W1 -(out1 & closed)-> W2, W1 -(out1 & !closed)-> E1, E1 -(in1 & !person)-> N1,
E1 -(in1 & person)-> P1, N1 -(bip)-> sink else W2, P1 -(bip)-> W2 else sink, and the same for
room 2 with "W3" = accept. :func:`office_ltlf` is the same task as an LTLf formula.

Levels (the product with the task is each level's Goal MDP; actions end with interact):

- rooms (M2): states are the 5 regions (``GridMap.regions`` order: g G y r b), actions
  "go j" per region (reach j w.p. 1 - fail_prob if the regions touch, else stay) and interact
  (stay, emits bip). fail_prob 0.1, γ 0.9, time limit 30 [ref].
- grid (M1): states are cells, actions left, up, right, down, interact; with probability
  fail_prob (0.05) the executed action is uniform over all 5; interact stays and emits bip.
  Time limit 70 [ref].
- robot (M0): :mod:`abshape.envs.robot`, time limit 200.

φ between levels: cell -> region (grid to rooms), pose -> cell (robot to grid), each extended
to (·, q) -> (φ(·), q) with the same automaton (:func:`abshape.envs.product.product_mapping`).

**Why the tabular products are Markov in (s, q).** The true state is (s, q, h) with the hidden
h = (door 1, person 1, door 2, person 2); the learners observe (s, q) only. The automaton
consults each hidden bit in exactly one state (door k in Wk, person k in Ek), at most once per
run: either value of the bit leaves that state, never to return (:func:`check_single_exposure`
verifies this on the automaton). Before that step no transition of (s, q) depended on the bit,
so given any history of (s, q) it is still a fair coin. The exact model of the process the
learner sees therefore draws ``closed`` (at an entrance) and ``person`` (inside a room) afresh,
with probability 1/2, at every step: the same distribution over (s, q)-trajectories as the
simulator with per-episode hidden variables, under any policy of the (s, q)-history. The
simulators (:class:`OfficeGridEnv`, :class:`OfficeRoomEnv`, and the robot) do draw h once per
episode; tests check the product model against them statistically.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from abshape.core import AbshapeError, BoolArray, IntArray
from abshape.envs.automata import DFA, load_task
from abshape.envs.grid import ACTION_NAMES as GRID_MOVE_NAMES
from abshape.envs.grid import check_fail_prob, executed_action_probs
from abshape.envs.maps import GridMap, load_map
from abshape.envs.product import (
    Labeller,
    TaskProductEnv,
    product_mapping,
    product_mdp,
)
from abshape.envs.render import grid_ansi, render_frame
from abshape.envs.rooms import partition_adjacency, region_mapping
from abshape.mdp import TabularMDP
from abshape.shaping import TabularMapping

OFFICE_PROPOSITIONS: tuple[str, ...] = ("out1", "in1", "out2", "in2", "closed", "person", "bip")
"""The fluents of the interaction task, in the automaton's bit order."""

OFFICE_ROLES: dict[str, str] = {"r": "out1", "g": "in1", "b": "out2", "y": "in2"}
"""Region character -> location fluent on the office map (``G`` is the corridor)."""

OFFICE_TIME_LIMITS: dict[str, int] = {"rooms": 30, "grid": 70, "robot": 200}
"""Episode time limits per level: rooms 30 and grid 70 [ref], robot 200 (SPEC §1.4)."""

OFFICE_GAMMAS: dict[str, float] = {"rooms": 0.9, "grid": 0.98, "robot": 0.99}
"""Default discounts per level: rooms 0.9 [ref], grid 0.98 [ref], robot 0.99 (SPEC §3)."""

OFFICE_FAIL_PROBS: dict[str, float] = {"rooms": 0.1, "grid": 0.05, "robot": 0.03}
"""Default failure probabilities per level (SPEC §1.2-1.4)."""

GRID_ACTION_NAMES: tuple[str, ...] = (*GRID_MOVE_NAMES, "interact")
GRID_INTERACT = 4
"""Index of the interact action at the grid level."""


def office_task() -> DFA:
    """The interaction task automaton (10 states), from ``tasks/office.json``.

    Example:
        >>> t = office_task()
        >>> t.state_names[t.run([{"out1"}, {"in1", "person"}, {"bip"}, {"out2", "closed"}])]
        'accept'
    """
    return load_task("office")


def office_ltlf() -> str:
    """The interaction task as an LTLf formula (``ltlf2dfa`` syntax), equivalent to the file.

    Room k with continuation C: (!out_k) U (out_k & ((closed & C) | (!closed & X((!in_k) U
    (in_k & ((!person & X(!bip & C)) | (person & X(bip & C)))))))), the first visit of the
    entrance deciding; the task is room 1 with continuation X(room 2 with continuation true).
    Equivalence with :func:`office_task` is tested (needs ``mona``).
    """
    def room(k: int, cont: str) -> str:
        return (f"((!out{k}) U (out{k} & ((closed & {cont}) | (!closed & X((!in{k}) U "
                f"(in{k} & ((!person & X(!bip & {cont})) | (person & X(bip & {cont})))))))))")

    return room(1, "X" + room(2, "true"))


def office_map() -> GridMap:
    """The built-in ``office`` map."""
    return load_map("office")


# ---------------------------------------------------------------------- fluents
class OfficeLayout:
    """Where each location fluent is, per state of a level, and the hidden-variable fluents.

    Args:
        grid: the map.
        dfa: the task (its propositions must include the location fluents, ``closed``,
            ``person`` and ``bip``).
        roles: region char -> location fluent ``out{k}`` or ``in{k}``.
        level: ``"grid"`` (states are cells) or ``"rooms"`` (states are regions).

    Attributes:
        n_rooms: number of rooms k.
        location: per level state, -1 (no location) or the index of its location fluent.
        room: per level state, the room k - 1 of its location or -1.
        is_entrance: per level state, whether its location is an ``out`` fluent.
        base_letter: per level state, the letter of its location fluent alone.
    """

    def __init__(self, grid: GridMap, dfa: DFA, roles: Mapping[str, str] = OFFICE_ROLES,
                 level: str = "grid") -> None:
        self.grid = grid
        self.dfa = dfa
        for needed in ("closed", "person", "bip"):
            if needed not in dfa.propositions:
                raise AbshapeError(f"task {dfa.name!r} lacks the fluent {needed!r}")
        rooms: set[int] = set()
        region_room = np.full(grid.n_regions, -1, dtype=np.int64)
        region_entrance = np.zeros(grid.n_regions, dtype=bool)
        region_letter = np.zeros(grid.n_regions, dtype=np.int64)
        for ch, fluent in roles.items():
            r = grid.region_index(ch)
            if fluent not in dfa.propositions:
                raise AbshapeError(f"role {ch!r} -> {fluent!r}: not a fluent of task {dfa.name!r}")
            if fluent.startswith("out") and fluent[3:].isdigit():
                entrance, k = True, int(fluent[3:])
            elif fluent.startswith("in") and fluent[2:].isdigit():
                entrance, k = False, int(fluent[2:])
            else:
                raise AbshapeError(f"role {ch!r} -> {fluent!r}: location fluents are out<k> or "
                                   "in<k> with a room number k >= 1")
            region_entrance[r] = entrance
            region_room[r] = k - 1
            region_letter[r] = dfa.letter({fluent})
            rooms.add(k)
        if sorted(rooms) != list(range(1, len(rooms) + 1)):
            raise AbshapeError(f"room numbers {sorted(rooms)} must be 1..K")
        self.n_rooms = len(rooms)
        if level == "grid":
            per_state = grid.cell_region
        elif level == "rooms":
            per_state = np.arange(grid.n_regions)
        else:
            raise AbshapeError(f"level is {level!r}; use 'grid' or 'rooms'")
        self.room: IntArray = region_room[per_state]
        self.is_entrance: BoolArray = region_entrance[per_state] & (self.room >= 0)
        self.base_letter: IntArray = region_letter[per_state]
        self.closed_bit = dfa.letter({"closed"})
        self.person_bit = dfa.letter({"person"})
        self.bip_bit = dfa.letter({"bip"})

    def hidden_letter(self, closed: np.ndarray, person: np.ndarray) -> IntArray:
        """Per level state, the letter (location + perceptions) for given hidden variables."""
        k = np.maximum(self.room, 0)
        out = self.base_letter.copy()
        has = self.room >= 0
        out |= np.where(has & self.is_entrance & closed[k], self.closed_bit, 0)
        out |= np.where(has & ~self.is_entrance & person[k], self.person_bit, 0)
        return out

    def entry_letters(self, next_state: IntArray, interacted: BoolArray, p_closed: float,
                      p_person: float) -> tuple[IntArray, np.ndarray]:
        """The memoryless labelling of a level model (module docstring): (nnz, 2) letters/probs."""
        base = self.base_letter[next_state] | np.where(interacted, self.bip_bit, 0)
        room = self.room[next_state]
        entrance = self.is_entrance[next_state]
        extra = np.where(room < 0, 0, np.where(entrance, self.closed_bit, self.person_bit))
        p = np.where(room < 0, 0.0, np.where(entrance, p_closed, p_person))
        letters = np.stack([base, base | extra], axis=1).astype(np.int64)
        probs = np.stack([1.0 - p, p], axis=1)
        return letters, probs


class OfficeFluents(Labeller):
    """The office fluents of a simulator, with per-episode hidden doors and persons.

    Reads ``info[state_key]`` (the level state after the step) and ``info["interacted"]``.

    Args:
        layout: the level's :class:`OfficeLayout`.
        state_key: ``"cell_index"`` (grid, robot) or ``"region_index"`` (rooms).
        p_closed: probability that a door is closed.
        p_person: probability that a room holds a person.
    """

    def __init__(self, layout: OfficeLayout, state_key: str, p_closed: float = 0.5,
                 p_person: float = 0.5) -> None:
        self.layout = layout
        self.state_key = state_key
        self.p_closed = _check_prob("p_closed", p_closed)
        self.p_person = _check_prob("p_person", p_person)
        self.closed = np.zeros(layout.n_rooms, dtype=bool)
        self.person = np.zeros(layout.n_rooms, dtype=bool)
        self._letter = layout.hidden_letter(self.closed, self.person).tolist()
        self._bip = layout.bip_bit

    def reset(self, rng: np.random.Generator) -> None:
        """Draw each door (closed w.p. p_closed) and person (present w.p. p_person)."""
        self.closed = rng.random(self.layout.n_rooms) < self.p_closed
        self.person = rng.random(self.layout.n_rooms) < self.p_person
        self._letter = self.layout.hidden_letter(self.closed, self.person).tolist()

    def set_hidden(self, closed: Sequence[bool], person: Sequence[bool]) -> None:
        """Fix this episode's doors and persons (per room), e.g. for tests or demonstrations."""
        c, p = np.asarray(closed, dtype=bool), np.asarray(person, dtype=bool)
        if c.shape != (self.layout.n_rooms,) or p.shape != (self.layout.n_rooms,):
            raise AbshapeError(f"give one door and one person flag per room "
                               f"({self.layout.n_rooms} rooms)")
        self.closed, self.person = c, p
        self._letter = self.layout.hidden_letter(c, p).tolist()

    def __call__(self, obs: Any, action: int, info: dict[str, Any]) -> int:
        """The letter of the state reached, plus bip if interact was executed."""
        letter: int = self._letter[info[self.state_key]]
        return letter | self._bip if info["interacted"] else letter


def _check_prob(name: str, p: float) -> float:
    if not 0.0 <= float(p) <= 1.0:
        raise AbshapeError(f"{name} is {p}; it must be in [0, 1]")
    return float(p)


def check_single_exposure(dfa: DFA, layout: OfficeLayout) -> None:
    """Check that the automaton consults each hidden bit at most once per run (module docstring).

    For room k, the door bit is *consulted* by (q, letter) when the letter holds ``out_k`` (and
    no other location fluent: the letters a level can emit) and
    δ(q, letter + closed) != δ(q, letter - closed); likewise the person bit with ``in_k``. After
    any consulting transition no consulting state may be reachable again.

    Raises:
        AbshapeError: naming the room, bit and state where the memoryless model would be wrong.
    """
    letters = np.arange(dfa.n_letters)
    reach = _reach_closure(dfa)
    all_locations = int(np.bitwise_or.reduce(layout.base_letter))
    for k in range(layout.n_rooms):
        for is_door in (True, False):
            loc = [int(b) for b, rm, e in zip(layout.base_letter, layout.room, layout.is_entrance,
                                             strict=True) if rm == k and e == is_door]
            if not loc:
                continue
            bit = layout.closed_bit if is_door else layout.person_bit
            # Only letters the level can emit: this location and no other.
            with_loc = (letters & all_locations) == loc[0]
            on = dfa.table[:, letters | bit]
            off = dfa.table[:, letters & ~bit]
            consult = (on != off) & with_loc[None, :]
            states = np.flatnonzero(consult.any(axis=1))
            for q in states:
                after = np.unique(np.concatenate([on[q, consult[q]], off[q, consult[q]]]))
                again = reach[after][:, states].any()
                if again:
                    raise AbshapeError(
                        f"task {dfa.name!r} consults the {'door' if is_door else 'person'} of "
                        f"room {k + 1} again after state {dfa.state_names[q]!r}; the memoryless "
                        "product model is exact only if each hidden bit is consulted once"
                    )


def _reach_closure(dfa: DFA) -> BoolArray:
    n = dfa.n_states
    adj = np.zeros((n, n), dtype=bool)
    adj[np.repeat(np.arange(n), dfa.n_letters), dfa.table.ravel()] = True
    reach = adj | np.eye(n, dtype=bool)
    for _ in range(n):
        reach = reach | (reach.astype(np.int64) @ reach.astype(np.int64) > 0)
    return reach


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


# ---------------------------------------------------------------------- simulators
class OfficeGridEnv(gym.Env[int, int]):
    """The grid level's dynamics with interact (no task): cell index obs, 5 actions.

    ``info``: ``cell_index`` and ``interacted`` (the executed action was interact). Compose with
    the task through :func:`make_office_env` (that is what the registered id does).
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}  # noqa: RUF012

    def __init__(self, grid: GridMap | str = "office", fail_prob: float = 0.05,
                 render_mode: str | None = None) -> None:
        self.grid = load_map(grid)
        self.fail_prob = check_fail_prob(fail_prob)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise AbshapeError(f"render_mode is {render_mode!r}; use None, 'ansi' or 'rgb_array'")
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(self.grid.n_cells)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(5)  # type: ignore[assignment]
        self._nb = self.grid.neighbours.tolist()
        self._cell = self.grid.start_cell

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Start at the map's start cell."""
        super().reset(seed=seed)
        self._cell = self.grid.start_cell
        return self._cell, {"cell_index": self._cell, "interacted": False}

    def step(self, action: int) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """One move or interact; with probability fail_prob a uniformly random action."""
        a = int(action)
        if not 0 <= a < 5:
            raise AbshapeError(f"action {action!r} is not one of 0..4 "
                               "(left, up, right, down, interact)")
        if self.np_random.random() < self.fail_prob:
            a = int(self.np_random.integers(5))
        if a < 4:
            nb = self._nb[self._cell][a]
            if nb >= 0:
                self._cell = nb
        return self._cell, 0.0, False, False, {"cell_index": self._cell,
                                               "interacted": a == GRID_INTERACT}

    def render(self) -> str | np.ndarray | None:
        """The map with the agent."""
        return render_frame(self.render_mode, self.grid, self._cell)


class OfficeRoomEnv(gym.Env[int, int]):
    """The room level's dynamics with interact (no task): region index obs, R + 1 actions.

    ``info``: ``region_index`` and ``interacted``.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 4}  # noqa: RUF012

    def __init__(self, grid: GridMap | str = "office", fail_prob: float = 0.1,
                 render_mode: str | None = None) -> None:
        self.grid = load_map(grid)
        self.fail_prob = check_fail_prob(fail_prob)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise AbshapeError(f"render_mode is {render_mode!r}; use None or 'ansi'")
        self.render_mode = render_mode
        self._adj = partition_adjacency(self.grid, self.grid.cell_region).tolist()
        R = self.grid.n_regions
        self.observation_space = spaces.Discrete(R)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(R + 1)  # type: ignore[assignment]
        self._start = int(self.grid.cell_region[self.grid.start_cell])
        self._region = self._start

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Start in the start cell's region."""
        super().reset(seed=seed)
        self._region = self._start
        return self._region, {"region_index": self._region, "interacted": False}

    def step(self, action: int) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """Go to region j (if it touches the current one, w.p. 1 - fail_prob) or interact."""
        a = int(action)
        R = self.grid.n_regions
        if not 0 <= a <= R:
            raise AbshapeError(f"action {action!r} is not one of 0..{R} ({R} = interact)")
        if a < R and self._adj[self._region][a] and self.np_random.random() >= self.fail_prob:
            self._region = a
        return self._region, 0.0, False, False, {"region_index": self._region,
                                                 "interacted": a == R}

    def render(self) -> str | None:
        """The map with the current region starred."""
        if self.render_mode == "ansi":
            return grid_ansi(self.grid, highlight_region=self._region)
        return None


def make_office_env(level: str = "grid", fail_prob: float | None = None,
                    p_closed: float = 0.5, p_person: float = 0.5,
                    render_mode: str | None = None, **robot_kwargs: Any) -> TaskProductEnv:
    """The office Goal MDP as an env (no time limit; the registered ids add it).

    Args:
        level: ``"rooms"``, ``"grid"`` or ``"robot"``.
        fail_prob: default :data:`OFFICE_FAIL_PROBS`.
        p_closed: probability that a door is closed.
        p_person: probability that a room holds a person.
        render_mode: passed to the level env.
        **robot_kwargs: extra :class:`abshape.envs.robot.RobotEnv` arguments
            (``normalize``) and ``automaton_obs`` for the robot.

    Example:
        >>> env = make_office_env("grid")
        >>> obs, info = env.reset(seed=0)
        >>> divmod(obs, 10) == (env.unwrapped.grid.start_cell, 0)
        True
    """
    dfa = office_task()
    f = OFFICE_FAIL_PROBS.get(level) if fail_prob is None else fail_prob
    if level == "grid":
        env: gym.Env[Any, Any] = OfficeGridEnv("office", f, render_mode)  # type: ignore[arg-type]
        key = "cell_index"
    elif level == "rooms":
        env = OfficeRoomEnv("office", f, render_mode)  # type: ignore[arg-type]
        key = "region_index"
    elif level == "robot":
        from abshape.envs.robot import RobotEnv

        automaton_obs = robot_kwargs.pop("automaton_obs", "index")
        env = RobotEnv("office", fail_prob=f, render_mode=render_mode,  # type: ignore[arg-type]
                       **robot_kwargs)
        layout = OfficeLayout(env.grid, dfa, OFFICE_ROLES, "grid")
        return TaskProductEnv(env, dfa, OfficeFluents(layout, "cell_index", p_closed, p_person),
                              automaton_obs=automaton_obs)
    else:
        raise AbshapeError(f"level is {level!r}; use 'rooms', 'grid' or 'robot'")
    if robot_kwargs:
        raise AbshapeError(f"unexpected arguments {sorted(robot_kwargs)} for level {level!r}")
    layout = OfficeLayout(env.grid, dfa, OFFICE_ROLES, level)  # type: ignore[attr-defined]
    return TaskProductEnv(env, dfa, OfficeFluents(layout, key, p_closed, p_person))


def make_office_rooms_env(**kwargs: Any) -> TaskProductEnv:
    """Entry point of ``abshape/OfficeRooms-v0``."""
    return make_office_env("rooms", **kwargs)


def make_office_grid_env(**kwargs: Any) -> TaskProductEnv:
    """Entry point of ``abshape/OfficeGrid-v0``."""
    return make_office_env("grid", **kwargs)


def make_office_robot_env(**kwargs: Any) -> TaskProductEnv:
    """Entry point of ``abshape/OfficeRobot-v0``."""
    return make_office_env("robot", **kwargs)

