"""The exact model of a pinned MiniGrid layout: a breadth-first search through the env's own step.

:func:`minigrid_model` restores each reachable state into the env and calls the env's own
``step`` (a subclass's override included: success on picking up the right object, a mission,
a box that holds a key), so the model's dynamics are the env's. The state is everything
``step`` reads and changes: the agent's cell and direction, what it carries, each door's state,
each key's, ball's and box's cell (or: carried, inside its box, gone), and whether the episode
ended there. The rest of the env (the mission, targets, the step count, which MiniGrid's
``step`` reads only for its time limit and time-dependent reward) is fixed for a layout seed;
:class:`~abshape.envs.minigrid.stepper.Watch` checks that ``step`` leaves it alone and draws
no random numbers, and refuses the env in one line naming the attribute otherwise.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from abshape.core import AbshapeError
from abshape.envs.minigrid import frontier
from abshape.envs.minigrid.codes import KeyCodec, StateKeys
from abshape.envs.minigrid.index import MiniGridIndex, no_obs
from abshape.envs.minigrid.layout import (
    ACTION_NAMES,
    N_ACTIONS,
    Layout,
    check_minigrid,
    env_name,
    minigrid_env_class,
    reset_layout,
    scan,
    state_bound,
)
from abshape.envs.minigrid.stepper import Stepper
from abshape.mdp import TabularMDP

BYTES_PER_STATE = 600
"""About what a state costs in memory at the peak of the search and the model's construction
(tracemalloc, UnlockPickup, 17,344 states: 583 bytes at the peak, 349 held after by the model and
its index; before the integer codes of :mod:`~abshape.envs.minigrid.codes`: 755 and 396). Most
of what is held is the :class:`~abshape.mdp.TabularMDP`'s own arrays (7 entries a state of
successor, probability, reward, end flag and pointer: 246 bytes)."""

DEFAULT_MAX_STATES = 300_000
"""The bound where the physical memory is unknown (:func:`default_max_states`)."""


def default_max_states() -> int:
    """The search's default bound: the states that fit in half the physical memory.

    ``memory_limit() // BYTES_PER_STATE`` (:func:`abshape.validation.memory_limit`: half the
    physical memory, the budget of one allocation elsewhere in abshape), or
    :data:`DEFAULT_MAX_STATES` where the platform does not say.

    Example:
        >>> default_max_states() >= 1
        True
    """
    from abshape.validation import memory_limit

    limit = memory_limit()
    return DEFAULT_MAX_STATES if limit is None else max(1, limit // BYTES_PER_STATE)


def memory_estimate(states: int) -> str:
    """``states`` in memory, in words: ``"~586 MiB"`` (at :data:`BYTES_PER_STATE` a state)."""
    mib = states * BYTES_PER_STATE / 2**20
    return f"~{mib:,.0f} MiB" if mib < 10_240 else f"~{mib / 1024:,.0f} GiB"


PROGRESS_EVERY = 16_384
"""Expansions between two calls of ``progress``."""

class SearchProgress(NamedTuple):
    """Where the search stands, for a progress bar.

    Attributes:
        found: states found so far.
        expanded: states whose actions were stepped.
        seconds: time since the search began.
        bound: the estimate before the search (:func:`~abshape.envs.minigrid.layout.state_bound`).
        max_states: where the search stops.
    """

    found: int
    expanded: int
    seconds: float
    bound: int
    max_states: int


@dataclass(frozen=True)
class MiniGridModel:
    """An exact model of a pinned MiniGrid layout.

    Attributes:
        mdp: the deterministic :class:`TabularMDP` (7 actions, start state 0).
        index: the adapter between live envs and the model's states.
        enumerate_s: seconds the breadth-first search took.
        estimate: the upper bound on the state count computed before the search.
    """

    mdp: TabularMDP
    index: MiniGridIndex
    enumerate_s: float
    estimate: int


def _check_number(name: str, value: Any, positive: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise AbshapeError(f"{name} is {value!r}; it must be a number") from err
    if not math.isfinite(v) or (positive and v <= 0.0):
        raise AbshapeError(f"{name} is {value!r}; it must be a finite number > 0")
    return v


def _check_count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise AbshapeError(f"{name} is {value!r}; it must be an integer >= {low}")
    return int(value)


def over_max_states(name: str, max_states: int, seconds: float, bound: int) -> str:
    """The refusal of a layout with more than ``max_states`` reachable states: one line."""
    return (f"{name} has more than {max_states:,} reachable states (the search stopped there "
            f"after {seconds:.1f} s; the bound before it was {bound:,}); a model of them needs "
            f"more than {memory_estimate(max_states)} (about {BYTES_PER_STATE} bytes a state): "
            "raise --max-states (max_states=) if that fits in memory")


def minigrid_model(
    env: Any,
    layout_seed: int,
    gamma: float,
    *,
    goal_reward: float = 1.0,
    max_states: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[SearchProgress], None] | None = None,
    workers: int = 1,
) -> MiniGridModel:
    """Enumerate the reachable states of one MiniGrid layout into an exact model.

    The env is reset with ``seed=layout_seed`` (the layout, and the mission of envs that have
    one), its states are searched breadth first from the start through the env's own ``step``,
    and it is reset with that seed again at the end. A step that ends the episode with a
    positive reward (entering the Goal tile, picking up the object to fetch, ...) pays
    ``goal_reward`` and is a goal; one that ends it without a reward (lava, the wrong object) pays
    0 and is a failure; every other step pays 0. The states an episode ends in are ends: their
    actions are terminating self-loops with reward 0, never taken.

    Args:
        env: a MiniGrid env (wrapped or not) or its id, e.g. ``"MiniGrid-DoorKey-8x8-v0"``.
        layout_seed: the seed of ``reset`` that builds the layout (and the start).
        gamma: the discount of the model.
        goal_reward: the constant reward on reaching the goal, > 0 (see the package docstring
            for why MiniGrid's own time-dependent reward cannot be a stationary one).
        max_states: stop (a refusal) once more states than this are found (default
            :func:`default_max_states`: what fits in half the physical memory).
        env_kwargs: keyword arguments of ``gym.make`` when ``env`` is an id.
        progress: called with a :class:`SearchProgress` before the search (its estimate) and
            every :data:`PROGRESS_EVERY` expansions.
        workers: processes that step the states (:mod:`~abshape.envs.minigrid.frontier`,
            the same model); 1 (the default) searches in this process.

    Returns:
        The model, its index adapter, the search time and the state bound.

    Raises:
        AbshapeError: if minigrid is missing, the env is not a MiniGrid env, its step is random
            or changes what the state does not hold, the layout holds an object MiniGrid's
            step cannot move, or it has more than ``max_states`` reachable states.

    Example:
        An empty 5x5 room (3x3 inside): 8 cells x 4 directions, plus the goal entered facing
        right or down. The goal is 5 actions away (4 moves, 1 turn): V*(start) = γ^4.

        >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
        >>> from abshape.mdp import value_iteration
        >>> m = minigrid_model("MiniGrid-Empty-5x5-v0", layout_seed=0, gamma=0.9)
        >>> m.mdp.n_states, m.mdp.n_actions
        (34, 7)
        >>> round(float(value_iteration(m.mdp).values[0]), 9) == round(0.9 ** 4, 9)
        True
    """
    layout_seed, max_states, goal_reward, workers = _checked(layout_seed, max_states,
                                                             goal_reward, gamma, workers)
    base = check_minigrid(_made(env, env_kwargs))
    reset_layout(base, layout_seed)
    layout = scan(base)
    bound = state_bound(base, layout)
    index = _layout_index(base, layout_seed, layout)
    t0 = time.perf_counter()
    base.gen_obs = no_obs  # the view is not needed while searching
    try:
        codes, ids, nxt, kind, end_of = _search(base, index, layout, max_states, bound,
                                                progress, workers)
    finally:
        del base.gen_obs
        base.reset(seed=layout_seed)
    enumerate_s = time.perf_counter() - t0
    # each array of the search released once converted (the peak memory: BYTES_PER_STATE)
    kinds = np.frombuffer(kind, dtype=np.int8).copy()
    del kind
    kinds.setflags(write=False)
    successors = np.frombuffer(nxt, dtype=np.int32).astype(np.int64)
    del nxt
    mdp = _deterministic_mdp(successors, kinds, np.frombuffer(end_of, dtype=np.uint8) != 0,
                             goal_reward, gamma)
    return MiniGridModel(mdp, _with_states(index, codes, kinds, ids), enumerate_s, bound)


def _checked(layout_seed: Any, max_states: Any, goal_reward: Any, gamma: Any, workers: Any
             ) -> tuple[int, int, float, int]:
    """:func:`minigrid_model`'s numbers checked: seed, ``max_states``, reward, workers."""
    layout_seed = _check_count("layout_seed", layout_seed, 0)
    max_states = _check_count("max_states", default_max_states() if max_states is None
                              else max_states, 1)
    goal_reward = _check_number("goal_reward", goal_reward)
    if not 0.0 <= _check_number("gamma", gamma, positive=False) <= 1.0:
        raise AbshapeError(f"gamma is {gamma!r}; it must be in [0, 1]")
    return layout_seed, max_states, goal_reward, _check_count("workers", workers, 1)


def _made(env: Any, env_kwargs: dict[str, Any] | None) -> Any:
    """The env ``gym.make`` builds of an id (with ``env_kwargs``), or ``env`` itself."""
    if isinstance(env, str):
        minigrid_env_class()
        try:
            return gym.make(env, **(env_kwargs or {}))
        except gym.error.Error as err:
            raise AbshapeError(f"cannot make {env!r}: {err}") from err
    if env_kwargs:
        raise AbshapeError("env_kwargs is only for an env id; make the env with them yourself")
    return env


def _layout_index(base: Any, layout_seed: int, layout: Layout) -> MiniGridIndex:
    """The index of the layout ``base`` holds, with no state yet (what the search codes by)."""
    codec = KeyCodec(base.grid.width * base.grid.height, len(layout.door_cells),
                     sum(layout.group_sizes))
    return MiniGridIndex(env_name(base), layout_seed, base.grid.width, base.grid.height,
                         int(base.max_steps), StateKeys([], codec), layout.door_cells,
                         layout.groups, layout.group_sizes, np.zeros(0, np.int8), layout.static,
                         {})


def _with_states(index: MiniGridIndex, codes: list[int], kinds: np.ndarray,
                 ids: dict[int, int]) -> MiniGridIndex:
    """``index`` (of no state) with the states found: their codes, entries' end kinds, ids."""
    return MiniGridIndex(index.env_id, index.layout_seed, index.width, index.height,
                         index.max_steps, StateKeys(codes, index.codec), index.door_cells,
                         index.groups, index.group_sizes, kinds, index.static, ids)


def _deterministic_mdp(successors: np.ndarray, kinds: np.ndarray, from_end: np.ndarray,
                       goal_reward: float, gamma: float) -> TabularMDP:
    """The model of the entries found: one successor each, start state 0.

    Args:
        successors: each entry's successor (entries ``state * 7 + action``).
        kinds: each entry's end kind (0 none, 1 goal, 2 failure).
        from_end: per state, whether an episode ends there; its entries are terminating
            self-loops with reward 0 (never taken).
        goal_reward: the reward of a goal entry.
        gamma: the discount.
    """
    n = len(from_end)
    reward = np.where((kinds == 1) & ~np.repeat(from_end, N_ACTIONS), goal_reward, 0.0)
    initial = np.zeros(n)
    initial[0] = 1.0
    return TabularMDP(n, N_ACTIONS, np.arange(n * N_ACTIONS + 1), successors,
                      np.ones(n * N_ACTIONS), reward, kinds != 0, initial, gamma,
                      action_names=ACTION_NAMES)


class Found:
    """The states found, numbered in the order found, and the model's entries so far.

    Both searches (sequential: :func:`_search`; parallel: :mod:`~abshape.envs.minigrid.frontier`)
    add each expanded state's successors here in breadth-first order, so the numbering is the
    same. The queue of the search is the states in index order.

    Attributes:
        codes: each state's code (:mod:`~abshape.envs.minigrid.codes`), by index.
        ids: the index of each code.
        end_of: per state, 0, or the end kind of the steps into it.
        nxt: each entry's successor (int32; entries ``state * 7 + action``).
        kind: each entry's end kind (int8).
    """

    def __init__(self, start: int, max_states: int, refusal: Callable[[], str]) -> None:
        self.codes: list[int] = [start]
        self.ids: dict[int, int] = {start: 0}
        self.end_of = bytearray(1)
        self.nxt = array("i")
        self.kind = array("b")
        self.max_states = max_states
        self.refusal = refusal

    def add(self, flat: list[int], at: int = 0) -> None:
        """One state's successors: ``flat[at:at + 14]``, (code, kind) per action."""
        ids, codes, nxt = self.ids, self.codes, self.nxt
        stop = at + 2 * N_ACTIONS
        kinds = flat[at + 1:stop:2]
        for c2, k in zip(flat[at:stop:2], kinds, strict=True):
            j = ids.get(c2)
            if j is None:
                j = len(codes)
                if j >= self.max_states:
                    raise AbshapeError(self.refusal())
                ids[c2] = j
                codes.append(c2)
                self.end_of.append(k)
            nxt.append(j)
        self.kind.extend(kinds)

    def add_end(self, i: int) -> None:
        """State ``i``, an end: its actions are self-loops of its end kind."""
        self.nxt.extend([i] * N_ACTIONS)
        self.kind.extend([self.end_of[i]] * N_ACTIONS)


def _search(base: Any, index: MiniGridIndex, layout: Layout, max_states: int, bound: int,
            progress: Callable[[SearchProgress], None] | None, workers: int = 1
            ) -> tuple[list[int], dict[int, int], array, array, bytearray]:
    """Breadth first from the start: the states' codes and the model's entries.

    States are numbered in the order found (:class:`Found`); each is expanded by a
    :class:`~abshape.envs.minigrid.stepper.Stepper`, here or, after
    :data:`~abshape.envs.minigrid.frontier.PARALLEL_AFTER` expansions, in ``workers`` processes
    (:func:`~abshape.envs.minigrid.frontier.expand_parallel`). Returns each state's code, the
    index of each code, each entry's successor (int32) and end kind (int8; entries
    ``state * 7 + action``), and each state's end kind.
    """
    name = f"{index.env_id} (layout seed {index.layout_seed})"
    t0 = time.perf_counter()
    stepper = Stepper(base, index, layout, name)
    found = Found(stepper.start, max_states, lambda: over_max_states(
        name, max_states, time.perf_counter() - t0, bound))
    codes, end_of = found.codes, found.end_of

    def expanded(i: int) -> None:
        if progress is not None and i % PROGRESS_EVERY == 0:
            progress(SearchProgress(len(codes), i, time.perf_counter() - t0, bound,
                                    max_states))

    if progress is not None:
        progress(SearchProgress(1, 0, 0.0, bound, max_states))
    parallel = workers > 1 and frontier.can_fork()
    i = 0
    while i < len(codes):
        if parallel and i >= frontier.PARALLEL_AFTER:
            frontier.expand_parallel(stepper, found, i, workers, expanded)
            break
        if end_of[i]:
            found.add_end(i)
        else:
            found.add(stepper.expand(codes[i]))
        i += 1
        expanded(i)
    return codes, found.ids, found.nxt, found.kind, end_of
