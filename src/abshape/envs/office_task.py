"""The office task: propositions, the automaton, the map, its layout and fluents (SPEC §1.5).

Part of :mod:`abshape.envs.office` (which re-exports everything here): the ideas of the task,
independent of any level's model or simulator.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from abshape.core import AbshapeError, BoolArray, IntArray
from abshape.envs.automata import DFA, load_task
from abshape.envs.grid import ACTION_NAMES as GRID_MOVE_NAMES
from abshape.envs.maps import GridMap, load_map
from abshape.envs.product import (
    Labeller,
)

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
