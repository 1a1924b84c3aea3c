"""The exact model of a pinned MiniGrid layout: a breadth-first search through the env's own step.

:func:`minigrid_model` restores each reachable state into the env and calls the env's own
``step`` (a subclass's override included: success on picking up the right object, a mission,
a box that holds a key), so the model's dynamics are the env's. The state is everything
``step`` reads and changes: the agent's cell and direction, what it carries, each door's state,
each key's, ball's and box's cell (or: carried, inside its box, gone), and whether the episode
ended there. The rest of the env (the mission, targets, the step count, which MiniGrid's
``step`` reads only for its time limit and time-dependent reward) is fixed for a layout seed;
:class:`_Watch` checks that ``step`` leaves it alone and draws no random numbers, and refuses
the env in one line naming the attribute otherwise.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from abshape.core import AbshapeError
from abshape.envs.minigrid.index import MiniGridIndex, no_obs
from abshape.envs.minigrid.layout import (
    ACTION_NAMES,
    END_TYPES,
    ENDED_FAILURE,
    ENDED_GOAL,
    N_ACTIONS,
    Layout,
    check_minigrid,
    env_name,
    minigrid_env_class,
    scan,
    state_bound,
)
from abshape.mdp import TabularMDP

DEFAULT_MAX_STATES = 300_000
"""The search stops (a one-line refusal) past this many reachable states; raise it to go on."""

BYTES_PER_STATE = 1_000
"""About what a state costs in memory while it is searched and after (measured on DoorKey-8x8
and KeyCorridorS3R3 with tracemalloc: 700-900 bytes; the estimate rounds it up)."""

PROGRESS_EVERY = 16_384
"""Expansions between two calls of ``progress``."""

_TRACKED = frozenset({"agent_pos", "agent_dir", "carrying", "step_count", "gen_obs"})
"""The env's attributes that are the state (or reset by the search): the rest must not change."""

_WATCH_ALL = 512
_WATCH_EVERY = 61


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


class _Watch:
    """Refuses an env whose ``step`` changes what the state does not hold, or draws at random.

    Every attribute of the env outside the state keeps its value (the same object) across a
    step, and the env's random generator its state: checked on the first steps of the search and
    on one step in :data:`_WATCH_EVERY` after them (a change shows at once: the same code runs
    at every step).
    """

    def __init__(self, base: Any) -> None:
        self.base = base
        self.fixed = [(k, v) for k, v in vars(base).items() if k not in _TRACKED]
        self.count = 0

    def due(self) -> bool:
        self.count += 1
        return self.count <= _WATCH_ALL or self.count % _WATCH_EVERY == 0

    def rng(self) -> Any:
        rng = getattr(self.base, "_np_random", None)
        return None if rng is None else rng.bit_generator.state

    def check(self, before: Any) -> None:
        names = vars(self.base)
        for k, v in self.fixed:
            if names.get(k, _MISSING) is not v:
                self._refuse(f"changes its attribute {k!r}")
        if len(names) - len(_TRACKED & names.keys()) != len(self.fixed):
            new = sorted(set(names) - _TRACKED - {k for k, _ in self.fixed})
            self._refuse(f"adds the attribute {new[0]!r}")
        if self.rng() != before:
            self._refuse("draws random numbers (np_random), so its dynamics are random")

    def _refuse(self, what: str) -> None:
        raise AbshapeError(f"{env_name(self.base)}: its step {what}, which this model's state "
                           "does not hold; it cannot be modelled exactly")


_MISSING: Any = object()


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
    mib = max_states * BYTES_PER_STATE / 2**20
    return (f"{name} has more than {max_states:,} reachable states (the search stopped there "
            f"after {seconds:.1f} s; the bound before it was {bound:,}); a model of them needs "
            f"more than ~{mib:,.0f} MiB (about {BYTES_PER_STATE} bytes a state): raise "
            "--max-states (max_states=) if that fits in memory")


def minigrid_model(
    env: Any,
    layout_seed: int,
    gamma: float,
    *,
    goal_reward: float = 1.0,
    max_states: int = DEFAULT_MAX_STATES,
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[SearchProgress], None] | None = None,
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
        max_states: stop (a refusal) once more states than this are found.
        env_kwargs: keyword arguments of ``gym.make`` when ``env`` is an id.
        progress: called with a :class:`SearchProgress` before the search (its estimate) and
            every :data:`PROGRESS_EVERY` expansions.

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
    layout_seed = _check_count("layout_seed", layout_seed, 0)
    max_states = _check_count("max_states", max_states, 1)
    goal_reward = _check_number("goal_reward", goal_reward)
    if not 0.0 <= _check_number("gamma", gamma, positive=False) <= 1.0:
        raise AbshapeError(f"gamma is {gamma!r}; it must be in [0, 1]")
    if isinstance(env, str):
        minigrid_env_class()
        try:
            env = gym.make(env, **(env_kwargs or {}))
        except gym.error.Error as err:
            raise AbshapeError(f"cannot make {env!r}: {err}") from err
    elif env_kwargs:
        raise AbshapeError("env_kwargs is only for an env id; make the env with them yourself")
    base = check_minigrid(env)
    try:
        base.reset(seed=layout_seed)
    except gym.error.DependencyNotInstalled as err:  # (the WFC envs: imageio, networkx)
        raise AbshapeError(f"{env_name(base)} needs minigrid's optional extra: pip install "
                           f"'minigrid[wfc]' ({err})") from None
    layout = scan(base)
    bound = state_bound(base, layout)
    index = MiniGridIndex(env_name(base), layout_seed, base.grid.width, base.grid.height,
                          int(base.max_steps), (), layout.door_cells, layout.groups,
                          layout.group_sizes, np.zeros(0, np.int8), layout.static, {})
    t0 = time.perf_counter()
    base.gen_obs = no_obs  # the view is not needed while searching
    try:
        keys, ids, nxt, kind, end_of = _search(base, index, layout, max_states, bound,
                                               progress)
    finally:
        del base.gen_obs
        base.reset(seed=layout_seed)
    enumerate_s = time.perf_counter() - t0
    n = len(keys)
    kinds = np.array(kind, dtype=np.int8)
    kinds.setflags(write=False)
    from_end = np.repeat(np.array(end_of) != 0, N_ACTIONS)
    # entries out of end states are terminating self-loops with reward 0 (never taken)
    reward = np.where((kinds == 1) & ~from_end, goal_reward, 0.0)
    initial = np.zeros(n)
    initial[0] = 1.0
    mdp = TabularMDP(n, N_ACTIONS, np.arange(n * N_ACTIONS + 1), np.array(nxt, dtype=np.int64),
                     np.ones(n * N_ACTIONS), reward, kinds != 0, initial, gamma,
                     action_names=ACTION_NAMES)
    final = MiniGridIndex(index.env_id, layout_seed, index.width, index.height, index.max_steps,
                          tuple(keys), layout.door_cells, layout.groups, layout.group_sizes,
                          kinds, layout.static, ids)
    return MiniGridModel(mdp, final, enumerate_s, bound)


def _search(base: Any, index: MiniGridIndex, layout: Layout, max_states: int, bound: int,
            progress: Callable[[SearchProgress], None] | None
            ) -> tuple[list[tuple[int, ...]], dict[tuple[int, ...], int], list[int], list[int],
                       list[int]]:
    """Breadth first from the start: the states' keys and the model's entries.

    Returns each state's key, its index, each entry's successor and end kind (states in the
    order found, entries ``state * 7 + action``), and each state's end kind.
    """
    name = f"{index.env_id} (layout seed {index.layout_seed})"
    t0 = time.perf_counter()
    start = index._key(base)
    keys: list[tuple[int, ...]] = [start]
    ids: dict[tuple[int, ...], int] = {start: 0}
    end_of = [0]  # per state: 0, or the end kind of the steps into it
    nxt: list[int] = []
    kind: list[int] = []
    end_tile = [s is not None and s[0] in END_TYPES for s in layout.static]
    watch = _Watch(base)
    queue = deque([0])
    expanded = 0
    w = index.width
    cur = start  # the key of the env's state now
    if progress is not None:
        progress(SearchProgress(1, 0, 0.0, bound, max_states))
    while queue:
        i = queue.popleft()
        if end_of[i]:
            nxt.extend([i] * N_ACTIONS)
            kind.extend([end_of[i]] * N_ACTIONS)
            continue
        key = keys[i]
        rest = key[2:]
        for a in range(N_ACTIONS):
            if cur[2:] == rest:  # only the agent differs (most steps turn or move): put it back
                base.agent_pos = (key[0] % w, key[0] // w)
                base.agent_dir = key[1]
            else:
                index._restore(base, key)
            base.step_count = 0
            if watch.due():
                before = watch.rng()
                _, reward, terminated, _, _ = base.step(a)
                watch.check(before)
            else:
                _, reward, terminated, _, _ = base.step(a)
            k2 = cur = index._key(base)
            k = 0
            if terminated:
                k = 1 if float(reward) > 0 else 2
                if not end_tile[k2[0]]:
                    k2 = (*k2, ENDED_GOAL if k == 1 else ENDED_FAILURE)
            elif reward != 0 or end_tile[k2[0]]:
                _unmodelled(name, index, key, a, float(reward))
            if k == 2 and float(reward) < 0:
                raise AbshapeError(f"{name}: action {ACTION_NAMES[a]} from "
                                   f"{index._describe_key(key)} pays {float(reward):g}; this "
                                   "model covers ends with a positive reward or none")
            j = ids.get(k2)
            if j is None:
                j = len(keys)
                if j >= max_states:
                    raise AbshapeError(over_max_states(name, max_states,
                                                       time.perf_counter() - t0, bound))
                ids[k2] = j
                keys.append(k2)
                end_of.append(k)
                queue.append(j)
            nxt.append(j)
            kind.append(k)
        expanded += 1
        if progress is not None and expanded % PROGRESS_EVERY == 0:
            progress(SearchProgress(len(keys), expanded, time.perf_counter() - t0, bound,
                                    max_states))
    return keys, ids, nxt, kind, end_of


def _unmodelled(name: str, index: MiniGridIndex, key: tuple[int, ...], a: int,
                reward: float) -> None:
    raise AbshapeError(
        f"{name}: action {ACTION_NAMES[a]} from {index._describe_key(key)} pays {reward:g} "
        "without ending the episode or enters a goal or lava tile without ending it, which "
        "this model does not cover"
    )
