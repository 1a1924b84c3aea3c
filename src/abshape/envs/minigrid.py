"""MiniGrid layouts as exact models: reachable states enumerated into a :class:`TabularMDP`.

A MiniGrid env (``minigrid==3.2.0``, the extra ``abshape[minigrid]``) rebuilds its grid at every
``reset``; pinned to one *layout seed* (``reset(seed=layout_seed)``) its dynamics are
deterministic and its state is small: the agent's cell and direction, each door's state (open,
closed, locked) and the cell of each key and ball, or which one the agent carries. This module
enumerates the states reachable from the start by breadth-first search over MiniGrid's 7 actions,
stepping MiniGrid's own ``step`` from each state (the env is restored to the state before each
expansion), into a deterministic :class:`~abshape.mdp.TabularMDP` plus a
:class:`MiniGridIndex` that maps a live env to its state index and back. The compiled engine and
the exact evaluation then apply to MiniGrid.

Restoring a state moves only what can change (agent, doors, keys and balls; walls, goals and lava
never change): 1-2 µs, against 130 µs (DoorKey-8x8) to 1 ms (MultiRoom, 25x25) to rebuild the
grid with ``Grid.decode`` of a stored encoding, or 0.2-0.7 ms to deep-copy it. During the search
MiniGrid's rendering of the agent's view (``gen_obs``, 0.12-0.16 ms, most of a step's cost) is
switched off: the search takes 0.1 ms a state or less (DoorKey-8x8, 9210 states: about 1 s).

Reward. MiniGrid pays ``1 - 0.9 * step_count / max_steps`` on reaching the goal and 0 otherwise.
The step count is not part of the state, so no stationary reward R(s, a, s') reproduces it: two
paths into the same goal transition are paid differently. It is a *linear* discount in time;
to first order it is a geometric discount with γ = 1 - 0.9 / max_steps (0.9986 on DoorKey-8x8,
``max_steps`` 640), but the two part at long episodes: at ``step_count = max_steps`` it pays 0.1
where that geometric discount pays e^-0.9 ≈ 0.41. Measured on the optimal paths of layout seed 0:
DoorKey-8x8, 17 steps, 0.9761 against 0.9764; FourRooms (``max_steps`` 100), 15 steps, 0.865
against 0.873; MultiRoom-N4-S5 (120), 36 steps, 0.730 against 0.763. The model pays a constant
``goal_reward`` (default 1) on arrival instead, and its own γ does the discounting. On a
deterministic layout both orderings prefer the shortest path, so the optimal policies coincide.
Its scale matters for shaping (issue 11): MiniGrid's goal reward lies in [0.1, 1] and can fall
below the potential of the room before the goal, so that the last step into the goal is shaped
negatively; with a constant ``goal_reward`` the potential's scale can be matched to it.

Ends. A termination on the Goal tile is a *goal*; any other (lava) is a *failure*;
:attr:`MiniGridIndex.entry_kind` says which for every transition. Truncation (MiniGrid's
``max_steps``) is outside the model, as for every :class:`TabularMDP`;
:attr:`MiniGridIndex.max_steps` gives the env's limit for training.

Fast stepping. :class:`MiniGridIndexEnv` steps the env without rendering the view and returns
the state index as the observation (a ``Discrete`` space): the same trajectories as the plain env,
about 25 times faster (DoorKey-8x8: 152k against 6.0k steps per CPU-second,
``benchmarks/bench_envs.py``).

The generic path. :func:`minigrid_layout_env` (a :class:`PinnedLayout`) is the plain env pinned
to one layout, and :meth:`MiniGridIndex.obs_index` the model's index as an
``obs_index(obs, env)``: with both, :func:`abshape.agents.loops.train_generic` reads the state
from the env and skips the rendering of the view itself (``skip_render``), also behind wrappers
that leave ``step`` alone; a level of :func:`abshape.hierarchy.train_hierarchy` trains on them
with ``GenericEnv``. There the state is read by :meth:`MiniGridIndex.reader` (found through
:meth:`MiniGridIndex.bind_reader`): the same index as :meth:`MiniGridIndex.index`, coded as one
integer, with the values that did not change since the last read not converted again.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from abshape.core import AbshapeError, BoolArray
from abshape.mdp import TabularMDP

N_ACTIONS = 7
"""MiniGrid's actions: left, right, forward, pickup, drop, toggle, done."""

ACTION_NAMES: tuple[str, ...] = ("left", "right", "forward", "pickup", "drop", "toggle", "done")

END_KINDS: tuple[str, ...] = ("none", "goal", "failure")
"""Codes of :attr:`MiniGridIndex.entry_kind`: 0 no end, 1 the Goal tile, 2 another end (lava)."""

DOOR_STATES: tuple[str, ...] = ("open", "closed", "locked")
"""Door states, coded as MiniGrid encodes them (0 open, 1 closed, 2 locked)."""

DEFAULT_MAX_STATES = 300_000
"""Layouts whose state count may exceed this are refused before the search (≈ 0.1 ms a state)."""

STATIC_TYPES = frozenset({"wall", "floor", "goal", "lava"})
MOVABLE_TYPES = frozenset({"key", "ball"})
_END_TYPES = frozenset({"goal", "lava"})
_CACHED_GRIDS = 8
_DIR_ARROWS = ">v<^"


def _minigrid_env_class() -> Any:
    """MiniGrid's base env class, importing minigrid (which registers its ids) on first use."""
    try:
        from minigrid.minigrid_env import MiniGridEnv
    except ImportError as err:
        raise AbshapeError(
            "MiniGrid is not installed; install the extra: pip install 'abshape[minigrid]' "
            "(minigrid==3.2.0)"
        ) from err
    return MiniGridEnv


def _no_obs() -> None:
    """Stands in for ``MiniGridEnv.gen_obs`` while the view is not needed."""
    return None


_UNSEEN: Any = object()
"""What :meth:`MiniGridIndex.reader` has seen before anything."""


_INT_TYPES = frozenset({int, bool, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16,
                        np.uint32, np.uint64, np.intc, np.uintc, np.longlong, np.ulonglong})
"""Immutable integer types (their values cannot change while the object is the same)."""


def _immutable_pair(p: Any) -> bool:
    """Whether ``p`` is a tuple of two integers (so its cell cannot change while it is the same)."""
    return (p.__class__ is tuple and len(p) == 2 and p[0].__class__ in _INT_TYPES
            and p[1].__class__ in _INT_TYPES)


def _env_name(base: Any) -> str:
    spec = getattr(base, "spec", None)
    return str(getattr(spec, "id", None) or type(base).__name__)


def _check_minigrid(env: Any) -> Any:
    """The unwrapped MiniGrid env of ``env``, or a one-line error saying why it is refused."""
    cls = _minigrid_env_class()
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, cls):
        raise AbshapeError(
            f"{_env_name(base)} is not a MiniGrid env (minigrid.minigrid_env.MiniGridEnv); "
            "MiniGrid layouts only: for toy-text envs use TabularMDP.from_gymnasium"
        )
    if type(base).step is not cls.step:
        raise AbshapeError(
            f"{_env_name(base)} overrides MiniGridEnv.step, so its dynamics may depend on state "
            "this model does not track; supported: envs with MiniGrid's own step (Empty, "
            "FourRooms, MultiRoom, DoorKey, LavaGap, LavaCrossing, SimpleCrossing, ...)"
        )
    return base


@dataclass(frozen=True)
class MiniGridState:
    """One state of a pinned MiniGrid layout, as :meth:`MiniGridIndex.state` describes it.

    Attributes:
        pos: the agent's cell ``(x, y)`` (y grows downward).
        dir: the agent's direction: 0 right, 1 down, 2 left, 3 up (MiniGrid's).
        doors: ``((x, y), state)`` of each door, state one of :data:`DOOR_STATES`.
        objects: ``(type, color, (x, y))`` of each key and ball on the grid.
        carrying: ``(type, color)`` of the carried object, or None.
    """

    pos: tuple[int, int]
    dir: int
    doors: tuple[tuple[tuple[int, int], str], ...]
    objects: tuple[tuple[str, str, tuple[int, int]], ...]
    carrying: tuple[str, str] | None

    def __str__(self) -> str:
        parts = [f"({self.pos[0]},{self.pos[1]}){_DIR_ARROWS[self.dir]}"]
        parts += [f"door({x},{y})={s}" for (x, y), s in self.doors]
        parts += [f"{c} {t}({x},{y})" for t, c, (x, y) in self.objects]
        if self.carrying is not None:
            parts.append(f"carrying {self.carrying[1]} {self.carrying[0]}")
        return " ".join(parts)


@dataclass(frozen=True, eq=False)
class MiniGridIndex:
    """The index adapter of a pinned MiniGrid layout: live env ↔ model state, both ways.

    A state's key is the tuple ``(agent cell, direction, door states..., object cells...)`` with
    cells coded ``x + width * y``, a carried object as -1, and the cells of identical objects
    (same type and colour) sorted, so that swapping them is the same state.

    Attributes:
        env_id: the env's id (or class name).
        layout_seed: the seed of ``reset`` that builds the layout.
        width: grid width.
        height: grid height.
        max_steps: the env's own time limit (MiniGrid truncates there).
        keys: the key of each state, by index.
        door_cells: the cell code of each door, in key order.
        groups: ``(type, color)`` of each group of identical keys or balls, in key order.
        group_sizes: the number of objects of each group.
        entry_kind: the end kind of each transition of the model (codes of :data:`END_KINDS`),
            aligned with its entries; the model is deterministic, so the entry of
            ``(state, action)`` is ``state * 7 + action``.
    """

    env_id: str
    layout_seed: int
    width: int
    height: int
    max_steps: int
    keys: tuple[tuple[int, ...], ...] = field(repr=False)
    door_cells: tuple[int, ...]
    groups: tuple[tuple[str, str], ...]
    group_sizes: tuple[int, ...]
    entry_kind: np.ndarray = field(repr=False)
    static: tuple[tuple[str, str] | None, ...] = field(repr=False)
    _ids: dict[tuple[int, ...], int] = field(repr=False)
    _cache: dict[int, Any] = field(default_factory=dict, repr=False)
    _codes: dict[str, dict[int, int] | None] = field(default_factory=dict, repr=False)

    @property
    def n_states(self) -> int:
        """Number of states of the model."""
        return len(self.keys)

    def index(self, env: Any) -> int:
        """The state index of a live env (wrapped or not), read from ``env.unwrapped``.

        MiniGrid's observation has no position, so the adapter reads the env itself: agent cell
        and direction, door states, where each key and ball is.

        Raises:
            AbshapeError: if the env's layout is not this model's (another layout seed or env) or
                its state is not one of the model's.
        """
        k = self._key(getattr(env, "unwrapped", env))
        i = self._ids.get(k)
        if i is None:
            raise AbshapeError(
                f"{self.env_id}: the env's state {self._describe_key(k)} is not in the model of "
                f"layout seed {self.layout_seed}; was it reset with that seed?"
            )
        return i

    def obs_index(self, obs: Any, env: Any) -> int:
        """:meth:`index` as the generic path's ``obs_index(obs, env)``: the observation is unused.

        So that :func:`~abshape.agents.loops.train_generic` gives it the env and skips
        MiniGrid's rendering of the view (a bound method of a picklable index: it goes to worker
        processes). The unwrapped env of the last ``env`` is remembered (the wrapper chain
        costs as much as the rest).
        """
        last = self._cache.get(-1)
        if last is not None and last[0] is env:
            base = last[1]
        else:
            base = getattr(env, "unwrapped", env)
            self._cache[-1] = (env, base)
        i = self._ids.get(self._key(base))
        return self.index(env) if i is None else i  # (the error, from the one place)

    def reader(self, env: Any) -> Callable[[], int]:
        """:meth:`index` of ``env`` as a function of no arguments: the same index, 3-4x faster.

        For loops that read the state of one env after every step (the generic path's fused
        loop, :class:`MiniGridIndexEnv`). It reads what :meth:`index` reads, in the same order
        and with the same fallbacks, but codes the key as one integer (mixed radix: agent cell x
        4 directions, 3 states per door, cell + 1 per object) looked up in a table of the
        model's states built once, instead of a tuple; and the agent's position and direction
        are converted only when they are new objects (immutable ones: a tuple of integers, an
        integer), an object's ``cur_pos`` likewise (its cell is then checked on the grid as
        :meth:`index` checks it, and looked for there if it is not). The doors and objects of
        a grid are found once per grid (a reset builds a new one), as :meth:`index` finds them.
        A state outside the table goes to :meth:`index` (its error).

        The same index as :meth:`index` on every state in which no key or ball lies on two
        cells at once (MiniGrid's steps never put one there): a ``cur_pos`` array changed in
        place is only noticed through that check on the grid.

        Example:
            >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
            >>> m = minigrid_model("MiniGrid-DoorKey-5x5-v0", layout_seed=0, gamma=0.9)
            >>> env = gym.make("MiniGrid-DoorKey-5x5-v0"); _ = env.reset(seed=0)
            >>> read = m.index.reader(env)
            >>> _ = env.step(2); read() == m.index.index(env)
            True
        """
        base = getattr(env, "unwrapped", env)
        table = self._code_table()
        if table is None:  # pragma: no cover - a model key outside the coded ranges
            return lambda: self.index(base)
        get = table.get
        w = self.width
        n = w * self.height
        radix = n + 1
        cell_of = self._cell_of
        objects = self._objects
        # the last grid seen and its doors and objects (one door, one object: unrolled)
        grid: Any = _UNSEEN
        doors: list[Any] = []
        door: Any = None
        groups: list[list[Any]] = []
        single: Any = None
        # the last agent position and direction objects seen, and their codes
        pos_seen: Any = _UNSEEN
        pos_code = 0
        dir_seen: Any = _UNSEEN
        dir_code = 0
        # per object: the last cur_pos object seen, and its cell
        seen: list[Any] = []
        cell: list[int] = []
        seen0: Any = _UNSEEN
        cell0 = 0

        def slow() -> int:
            return self.index(base)

        def read() -> int:
            nonlocal grid, doors, door, groups, single, pos_seen, pos_code, dir_seen, dir_code
            nonlocal seen, cell, seen0, cell0
            g = base.grid
            if g is not grid:
                found_doors, found_groups = objects(base)
                doors, groups, grid = list(found_doors), [list(x) for x in found_groups], g
                door = doors[0] if len(doors) == 1 else None
                seen = [_UNSEEN] * sum(map(len, groups))
                cell = [0] * len(seen)
                single = groups[0][0] if len(seen) == 1 else None
                seen0 = _UNSEEN
            p = base.agent_pos
            if p is not pos_seen:
                c = int(p[0]) + w * int(p[1])
                if not 0 <= c < n:
                    return slow()
                pos_code = c * 4
                pos_seen = p if p.__class__ is tuple and _immutable_pair(p) else _UNSEEN
            d = base.agent_dir
            if d is not dir_seen:
                dv = int(d)
                if not 0 <= dv < 4:
                    return slow()
                dir_code = dv
                dir_seen = d if d.__class__ in _INT_TYPES else _UNSEEN
            code = pos_code + dir_code
            if door is not None:
                code = code * 3 + (0 if door.is_open else (2 if door.is_locked else 1))
            else:
                for o in doors:
                    code = code * 3 + (0 if o.is_open else (2 if o.is_locked else 1))
            if single is not None:  # the loop below, unrolled
                if base.carrying is single:
                    code = code * radix
                else:
                    q = single.cur_pos
                    if q is seen0:
                        c = cell0
                    else:
                        c = int(q[0]) + w * int(q[1]) if q is not None else -2
                        seen0, cell0 = q, c
                    cells = g.grid
                    if not (0 <= c < len(cells) and cells[c] is single):
                        c = cell_of(base, single)
                    code = code * radix + c + 1
            elif groups:
                carrying, cells = base.carrying, g.grid
                k = 0
                for group in groups:
                    found = []
                    for o in group:
                        if carrying is o:
                            c = -1
                        else:
                            q = o.cur_pos
                            if q is seen[k]:
                                c = cell[k]
                            else:
                                c = int(q[0]) + w * int(q[1]) if q is not None else -2
                                seen[k], cell[k] = q, c
                            if not (0 <= c < len(cells) and cells[c] is o):
                                c = cell_of(base, o)
                        k += 1
                        found.append(c)
                    if len(found) > 1:
                        found.sort()
                    for c in found:
                        code = code * radix + c + 1
            i = get(code)
            return slow() if i is None else i

        return read

    def _code_table(self) -> dict[int, int] | None:
        """Each state's key coded as :meth:`reader` codes it, to its index (built once).

        None if a key lies outside the coded ranges (then the code would not be one-to-one).
        """
        if "table" in self._codes:
            return self._codes["table"]
        n = self.width * self.height
        nd = len(self.door_cells)
        table: dict[int, int] | None = {}
        for i, key in enumerate(self.keys):
            if not (0 <= key[0] < n and 0 <= key[1] < 4
                    and all(0 <= s < 3 for s in key[2:2 + nd])
                    and all(-1 <= c < n for c in key[2 + nd:])):
                table = None
                break
            code = key[0] * 4 + key[1]
            for s in key[2:2 + nd]:
                code = code * 3 + s
            for c in key[2 + nd:]:
                code = code * (n + 1) + c + 1
            assert table is not None
            table[code] = i
        self._codes["table"] = table
        return table

    def bind_reader(self, obs_index: Any, env: Any, n_states: int) -> Callable[[], int] | None:
        """:meth:`reader` of ``env`` if ``obs_index`` is this index's :meth:`obs_index`, else None.

        The hook by which :func:`~abshape.agents.loops.train_generic` finds the fast reader of
        an ``obs_index(obs, env)`` (its values must lie below ``n_states``).
        """
        if (getattr(obs_index, "__func__", None) is not MiniGridIndex.obs_index
                or getattr(obs_index, "__self__", None) is not self or self.n_states > n_states):
            return None
        return self.reader(env)

    def _key(self, base: Any) -> tuple[int, ...]:
        """The key of the env's current state."""
        grid = base.grid
        entry = self._cache.get(id(grid))
        if entry is not None and entry[0] is grid:
            doors = entry[1]
            objs = entry[2]
        else:
            doors, objs = self._objects(base)
        w = self.width
        pos = base.agent_pos
        key = [int(pos[0]) + w * int(pos[1]), int(base.agent_dir)]
        for d in doors:
            key.append(0 if d.is_open else (2 if d.is_locked else 1))
        if objs:
            carrying, cells = base.carrying, grid.grid
            for group in objs:
                found = []
                for o in group:  # _cell_of, inlined on its fast path (a step costs ~4 µs)
                    if carrying is o:
                        found.append(-1)
                        continue
                    p = o.cur_pos
                    c = int(p[0]) + w * int(p[1]) if p is not None else -2
                    found.append(c if 0 <= c < len(cells) and cells[c] is o
                                 else self._cell_of(base, o))
                if len(found) > 1:
                    found.sort()
                key += found
        return tuple(key)

    def state(self, i: int) -> MiniGridState:
        """The state with index ``i``, described.

        Raises:
            AbshapeError: if ``i`` is out of range.
        """
        if not 0 <= int(i) < self.n_states:
            raise AbshapeError(f"state {i} is out of range [0, {self.n_states})")
        return self._describe_key(self.keys[int(i)])

    def end_kind(self, state: int, action: int) -> str:
        """``"none"``, ``"goal"`` or ``"failure"``: how the transition ``(state, action)`` ends.

        Raises:
            AbshapeError: if the state or action is out of range.
        """
        if not 0 <= int(action) < N_ACTIONS:
            raise AbshapeError(f"action {action} is out of range [0, {N_ACTIONS})")
        self.state(state)
        return END_KINDS[int(self.entry_kind[int(state) * N_ACTIONS + int(action)])]

    def goal_states(self) -> BoolArray:
        """Which states have the agent on the Goal tile (entered by goal transitions)."""
        kinds = self.entry_kind.reshape(self.n_states, N_ACTIONS)[:, 0]
        return np.asarray(kinds == 1)

    def features(self) -> np.ndarray:
        """Each state's key as a short vector of one-hot blocks: ``(n_states, n_features)``.

        Blocks, in key order: the agent's x (``width`` columns) and y (``height``), its
        direction (4), each door's state (3: open, closed, locked), and per key or ball a
        "carried" flag, its x and its y (all three 0 but the flag while it is carried). DoorKey-8x8
        has 40 columns where a one-hot of the state index has 9210. Distinct states have distinct
        rows (the blocks code the whole key), so a learner that reads them sees the full state;
        nearby cells share columns, which an index's one-hot does not. For
        Stable-Baselines3 through :class:`abshape.envs.features.IndexFeatures`.

        Example:
            >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
            >>> m = minigrid_model("MiniGrid-DoorKey-5x5-v0", layout_seed=0, gamma=0.9)
            >>> f = m.index.features()
            >>> f.shape[1] == 5 + 5 + 4 + 3 + (1 + 5 + 5), len({r.tobytes() for r in f}) == len(f)
            (True, True)
            >>> s = m.index.state(0); x, y = s.pos
            >>> bool(f[0, x] == f[0, 5 + y] == f[0, 10 + s.dir] == 1), float(f[0, :14].sum())
            (True, 3.0)
        """
        from abshape.envs.features import cell_one_hot, one_hot

        keys = np.asarray(self.keys, dtype=np.int64).reshape(self.n_states, -1)
        w, h = self.width, self.height
        cells = keys[:, 0]
        blocks = [cell_one_hot(cells % w, cells // w, w, h), one_hot(keys[:, 1], 4)]
        nd = len(self.door_cells)
        blocks += [one_hot(keys[:, 2 + j], len(DOOR_STATES)) for j in range(nd)]
        for j in range(2 + nd, keys.shape[1]):
            c = keys[:, j]
            on_grid = c >= 0
            blocks += [(~on_grid).astype(np.float32)[:, None],
                       cell_one_hot(np.where(on_grid, c % w, -1),
                                    np.where(on_grid, c // w, -1), w, h)]
        return np.concatenate(blocks, axis=1)

    def set_state(self, env: Any, i: int) -> None:
        """Put a live env of this layout into state ``i`` (agent, doors, objects; step count 0).

        Useful for exploring starts and for tests; MiniGrid's rendering is unaffected.

        Raises:
            AbshapeError: if ``i`` is out of range or the env's layout is not this model's.
        """
        self.state(i)
        base = getattr(env, "unwrapped", env)
        self._restore(base, self.keys[int(i)])
        base.step_count = 0

    # ------------------------------------------------------------------ internals
    def _describe_key(self, key: tuple[int, ...]) -> MiniGridState:
        w = self.width
        nd = len(self.door_cells)
        doors = tuple(((c % w, c // w), DOOR_STATES[s])
                      for c, s in zip(self.door_cells, key[2:2 + nd], strict=True))
        objects: list[tuple[str, str, tuple[int, int]]] = []
        carrying: tuple[str, str] | None = None
        pos = 2 + nd
        for (typ, color), n in zip(self.groups, self.group_sizes, strict=True):
            for c in key[pos:pos + n]:
                if c < 0:
                    carrying = (typ, color)
                else:
                    objects.append((typ, color, (c % w, c // w)))
            pos += n
        return MiniGridState((key[0] % w, key[0] // w), key[1], doors, tuple(objects), carrying)

    def _objects(self, base: Any) -> tuple[list[Any], list[list[Any]]]:
        """The env's door and movable objects, found again when its grid is a new one (a reset).

        The objects of the last few grids seen are kept (strong references, so that an ``id``
        is not reused while it is a key), for several envs indexed in turn.
        """
        cache = self._cache
        entry = cache.get(id(base.grid))
        if entry is None or entry[0] is not base.grid:
            layout = _scan(base)
            if layout.static != self.static or layout.door_cells != self.door_cells or \
                    layout.groups != self.groups or layout.group_sizes != self.group_sizes:
                raise AbshapeError(
                    f"{_env_name(base)}: the env's layout differs from the model's "
                    f"({self.env_id}, layout seed {self.layout_seed}); reset it with "
                    f"seed={self.layout_seed}"
                )
            if len(cache) >= _CACHED_GRIDS:
                del cache[next(iter(cache))]
            entry = cache[id(base.grid)] = (base.grid, layout.doors, layout.objs)
        return entry[1], entry[2]

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the cache of live objects (found again on first use)."""
        state = dict(self.__dict__)
        state["_cache"] = {}
        state["_codes"] = {}
        return state

    def _cell_of(self, base: Any, obj: Any) -> int:
        if base.carrying is obj:
            return -1
        p = obj.cur_pos
        cells = base.grid.grid
        if p is not None:
            c = int(p[0]) + self.width * int(p[1])
            if 0 <= c < len(cells) and cells[c] is obj:
                return c
        for c, o in enumerate(cells):  # cur_pos is stale: find it
            if o is obj:
                return c
        raise AbshapeError(f"{self.env_id}: a {obj.color} {obj.type} left the grid; the model "
                           "does not cover that")

    def _restore(self, base: Any, key: tuple[int, ...]) -> None:
        doors, objs = self._objects(base)
        w = self.width
        base.agent_pos = (key[0] % w, key[0] // w)
        base.agent_dir = key[1]
        pos = 2
        for d in doors:
            s = key[pos]
            d.is_open = s == 0
            d.is_locked = s == 2
            pos += 1
        cells = base.grid.grid
        for group in objs:  # lift every movable object off the grid
            for o in group:
                if base.carrying is not o:
                    c = self._cell_of(base, o)
                    cells[c] = None
        base.carrying = None
        for group in objs:
            for o, c in zip(group, key[pos:pos + len(group)], strict=True):
                if c < 0:
                    base.carrying = o
                    o.cur_pos = np.array([-1, -1])
                else:
                    cells[c] = o
                    o.cur_pos = (c % w, c // w)
            pos += len(group)


@dataclass(frozen=True)
class _Layout:
    static: tuple[tuple[str, str] | None, ...]
    door_cells: tuple[int, ...]
    doors: list[Any]
    groups: tuple[tuple[str, str], ...]
    group_sizes: tuple[int, ...]
    objs: list[list[Any]]


def _scan(base: Any) -> _Layout:
    """The fixed part of a layout and its mutable objects; refuses objects it cannot model."""
    cells = base.grid.grid
    w = base.grid.width
    static: list[tuple[str, str] | None] = []
    door_cells: list[int] = []
    doors: list[Any] = []
    by_group: dict[tuple[str, str], list[Any]] = {}
    for c, o in enumerate(cells):
        if o is None:
            static.append(None)
            continue
        typ = o.type
        if typ in STATIC_TYPES or typ == "door":
            static.append((typ, o.color))
            if typ == "door":
                door_cells.append(c)
                doors.append(o)
        elif typ in MOVABLE_TYPES:
            static.append(None)
            by_group.setdefault((typ, o.color), []).append(o)
        else:
            raise AbshapeError(
                f"{_env_name(base)}: MiniGrid object {typ!r} at ({c % w}, {c // w}) is not "
                f"supported; supported: {', '.join(sorted(STATIC_TYPES | MOVABLE_TYPES))}, door"
            )
    carried = base.carrying
    if carried is not None:
        if carried.type not in MOVABLE_TYPES:
            raise AbshapeError(f"{_env_name(base)}: the agent carries a {carried.type!r}, which "
                               "is not supported (keys and balls are)")
        by_group.setdefault((carried.type, carried.color), []).append(carried)
    groups = tuple(sorted(by_group))
    return _Layout(tuple(static), tuple(door_cells), doors, groups,
                   tuple(len(by_group[g]) for g in groups), [by_group[g] for g in groups])


def _region(base: Any, layout: _Layout) -> tuple[int, int]:
    """``(n_agent_cells, n_object_cells)``: cells the agent may reach, cells objects may lie on.

    Doors count as passable, goal and lava cells are entered but not left.
    """
    w, h = base.grid.width, base.grid.height
    start = int(base.agent_pos[0]) + w * int(base.agent_pos[1])
    seen = {start}
    todo = [start]
    free = 0
    while todo:
        c = todo.pop()
        s = layout.static[c]
        if s is None:
            free += 1
        if s is not None and s[0] in _END_TYPES:
            continue
        x, y = c % w, c // w
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < w and 0 <= ny < h:
                n = nx + w * ny
                t = layout.static[n]
                if n not in seen and (t is None or t[0] != "wall"):
                    seen.add(n)
                    todo.append(n)
    return len(seen), free


def _state_bound(base: Any, layout: _Layout) -> int:
    """An upper bound on the reachable states of a layout, cheap to compute.

    Agent cells x 4 directions x door states (2, or 3 if locked) x the ways to place each group
    of identical objects on the free cells or in the agent's hands.
    """
    n_agent, n_free = _region(base, layout)
    bound = n_agent * 4
    for d in layout.doors:
        bound *= 3 if d.is_locked else 2
    for n in layout.group_sizes:
        bound *= math.comb(n_free + 1, n)
    return bound


@dataclass(frozen=True)
class MiniGridModel:
    """An exact model of a pinned MiniGrid layout.

    Attributes:
        mdp: the deterministic :class:`TabularMDP` (7 actions, start state 0).
        index: the adapter between live envs and the model's states.
        enumerate_s: seconds the breadth-first search took.
        estimate: the upper bound on the state count checked before the search.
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


def minigrid_model(
    env: Any,
    layout_seed: int,
    gamma: float,
    *,
    goal_reward: float = 1.0,
    max_states: int = DEFAULT_MAX_STATES,
    env_kwargs: dict[str, Any] | None = None,
) -> MiniGridModel:
    """Enumerate the reachable states of one MiniGrid layout into an exact model.

    The env is reset with ``seed=layout_seed`` (the layout), its states are searched breadth
    first from the start by MiniGrid's own ``step``, and it is reset with that seed again at the
    end. Entering the Goal tile pays ``goal_reward`` and terminates (a goal); entering lava pays 0
    and terminates (a failure); every other step pays 0. States on the Goal tile or on lava are
    ends: their actions are terminating self-loops with reward 0, never taken.

    Args:
        env: a MiniGrid env (wrapped or not) or its id, e.g. ``"MiniGrid-DoorKey-8x8-v0"``.
        layout_seed: the seed of ``reset`` that builds the layout (and the start).
        gamma: the discount of the model.
        goal_reward: the constant reward on reaching the goal, > 0 (see the module docstring for
            why MiniGrid's own time-dependent reward cannot be a stationary one).
        max_states: refuse layouts whose state bound (agent cells x 4 directions x door states
            x object placements, computed before the search) exceeds this.
        env_kwargs: keyword arguments of ``gym.make`` when ``env`` is an id.

    Returns:
        The model, its index adapter, the search time and the state bound.

    Raises:
        AbshapeError: if minigrid is missing, the env is not a MiniGrid env with MiniGrid's own
            step, the layout holds objects other than walls, floor, goals, lava, doors, keys and
            balls, or its state bound exceeds ``max_states``.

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
        _minigrid_env_class()
        try:
            env = gym.make(env, **(env_kwargs or {}))
        except gym.error.Error as err:
            raise AbshapeError(f"cannot make {env!r}: {err}") from err
    elif env_kwargs:
        raise AbshapeError("env_kwargs is only for an env id; make the env with them yourself")
    base = _check_minigrid(env)

    base.reset(seed=layout_seed)
    name = _env_name(base)
    layout = _scan(base)
    bound = _state_bound(base, layout)
    if bound > max_states:
        raise AbshapeError(
            f"{name} (layout seed {layout_seed}) may have up to {bound} states, above "
            f"max_states={max_states}; raise max_states (about 0.1 ms a state) or pick a smaller "
            "layout"
        )
    index = MiniGridIndex(name, layout_seed, base.grid.width, base.grid.height,
                          int(base.max_steps), (), layout.door_cells, layout.groups,
                          layout.group_sizes, np.zeros(0, np.int8), layout.static, {})
    t0 = time.perf_counter()
    start = index._key(base)
    keys: list[tuple[int, ...]] = [start]
    ids: dict[tuple[int, ...], int] = {start: 0}
    nxt: list[int] = []
    kind: list[int] = []
    end_cell = [s is not None and s[0] in _END_TYPES for s in layout.static]
    queue = deque([0])
    base.gen_obs = _no_obs  # the view is not needed while searching
    try:
        while queue:
            i = queue.popleft()
            key = keys[i]
            if end_cell[key[0]]:
                nxt.extend([i] * N_ACTIONS)
                kind.extend([1 if _is_goal(layout.static[key[0]]) else 2] * N_ACTIONS)
                continue
            for a in range(N_ACTIONS):
                index._restore(base, key)
                base.step_count = 0
                _, _, terminated, _, _ = base.step(a)
                k2 = index._key(base)
                j = ids.get(k2)
                if j is None:
                    j = len(keys)
                    if j >= max_states:
                        raise AbshapeError(f"{name} (layout seed {layout_seed}) has more than "
                                           f"max_states={max_states} states; raise max_states")
                    ids[k2] = j
                    keys.append(k2)
                    queue.append(j)
                if bool(terminated) != end_cell[k2[0]]:
                    raise AbshapeError(
                        f"{name}: action {ACTION_NAMES[a]} from {index._describe_key(key)} "
                        f"{'ends' if terminated else 'does not end'} the episode, which this "
                        "model does not cover"
                    )
                nxt.append(j)
                kind.append(0 if not terminated else
                            (1 if _is_goal(layout.static[k2[0]]) else 2))
    finally:
        del base.gen_obs
        base.reset(seed=layout_seed)
    enumerate_s = time.perf_counter() - t0

    n = len(keys)
    kinds = np.array(kind, dtype=np.int8)
    kinds.setflags(write=False)
    next_state = np.array(nxt, dtype=np.int64)
    from_end = np.repeat([end_cell[k[0]] for k in keys], N_ACTIONS)
    # entries out of end states are terminating self-loops with reward 0 (never taken)
    terminated_arr = kinds != 0
    reward = np.where((kinds == 1) & ~from_end, goal_reward, 0.0)
    initial = np.zeros(n)
    initial[0] = 1.0
    mdp = TabularMDP(n, N_ACTIONS, np.arange(n * N_ACTIONS + 1), next_state,
                     np.ones(n * N_ACTIONS), reward, terminated_arr, initial, gamma,
                     action_names=ACTION_NAMES)
    final = MiniGridIndex(name, layout_seed, index.width, index.height, index.max_steps,
                          tuple(keys), layout.door_cells, layout.groups, layout.group_sizes,
                          kinds, layout.static, ids)
    return MiniGridModel(mdp, final, enumerate_s, bound)


def _is_goal(static: tuple[str, str] | None) -> bool:
    return static is not None and static[0] == "goal"


class PinnedLayout(gym.Wrapper):
    """A MiniGrid env that always resets into one layout: ``reset(seed=layout_seed)``.

    A seed passed to ``reset`` is ignored (the layout's dynamics are deterministic, so it has
    nothing to seed); ``step`` is the env's own, so :func:`~abshape.agents.loops.train_generic`
    may step past this wrapper with the rendering skipped. For the generic path with an exact
    model's :meth:`MiniGridIndex.obs_index`; :func:`minigrid_layout_env` builds one picklably.

    Args:
        env: a MiniGrid env.
        layout_seed: the seed of every reset.

    Example:
        >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
        >>> env = minigrid_layout_env("MiniGrid-DoorKey-5x5-v0", layout_seed=3)
        >>> a = env.reset(seed=1)[0]["image"]
        >>> b = env.reset(seed=2)[0]["image"]
        >>> bool((a == b).all())
        True
    """

    forwards_reset = True
    """Its ``reset`` returns the inner env's, unread (so the generic path may skip rendering)."""

    def __init__(self, env: gym.Env, layout_seed: int) -> None:
        if not isinstance(env.unwrapped, _minigrid_env_class()):
            raise AbshapeError(f"{_env_name(env.unwrapped)} is not a MiniGrid env "
                               "(minigrid.minigrid_env.MiniGridEnv); PinnedLayout pins MiniGrid "
                               "layouts")
        super().__init__(env)
        self.layout_seed = _check_count("layout_seed", layout_seed, 0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        """Reset into the pinned layout (``seed`` is ignored)."""
        return self.env.reset(seed=self.layout_seed, options=options)


def minigrid_layout_env(env_id: str, layout_seed: int, **kwargs: Any) -> PinnedLayout:
    """``PinnedLayout(gym.make(env_id, **kwargs), layout_seed)``: a picklable env recipe.

    For :class:`~abshape.agents.loops.EnvFactory` (worker processes need a module-level
    function): ``EnvFactory(minigrid_layout_env, {"env_id": ..., "layout_seed": 0})``.

    Raises:
        AbshapeError: if minigrid is missing, or the id is unknown or not a MiniGrid env.
    """
    _minigrid_env_class()
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as err:
        raise AbshapeError(f"cannot make {env_id!r}: {err}") from err
    return PinnedLayout(env, layout_seed)


_ALLOWED_WRAPPERS = ("OrderEnforcing", "PassiveEnvChecker", "TimeLimit")


class MiniGridIndexEnv(gym.Wrapper):
    """A pinned MiniGrid layout that returns the state index as its observation, unrendered.

    MiniGrid renders the agent's partial view (``gen_obs``) at every step and reset, which is
    most of a step's cost; MiniGrid's own ``ImgObsWrapper`` and ``FullyObsWrapper`` only reshape
    or replace that view after it is rendered. This wrapper steps the unwrapped env with the view
    switched off and observes ``index.index(env)``, in ``Discrete(index.n_states)``. Rewards,
    ``terminated`` and ``truncated`` are MiniGrid's own, so trajectories equal the plain env's.

    ``reset`` always starts the pinned layout: the first time by the env's
    ``reset(seed=index.layout_seed)``, later by putting the env back into the start state (the
    same state, without rebuilding the grid and rendering the view: 0.3-0.4 ms saved). The
    layout's dynamics are deterministic, so a seed passed to ``reset`` has nothing to seed and
    is ignored.
    Wrappers between this one and the MiniGrid env are bypassed, so only Gymnasium's standard ones
    (OrderEnforcing, PassiveEnvChecker, TimeLimit, whose limit is kept) are accepted there: put
    your own wrappers around this one.

    Args:
        env: a MiniGrid env of the index's layout (e.g. ``gym.make(index.env_id)``).
        index: the adapter of its :func:`minigrid_model`.

    Raises:
        AbshapeError: if the env is not a supported MiniGrid env, or a non-standard wrapper sits
            between it and this one.

    Example:
        In the empty 5x5 room, two steps forward from the start (1, 1) facing right.

        >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
        >>> model = minigrid_model("MiniGrid-Empty-5x5-v0", layout_seed=0, gamma=0.9)
        >>> env = MiniGridIndexEnv(gym.make("MiniGrid-Empty-5x5-v0"), model.index)
        >>> s, _ = env.reset()
        >>> for _ in range(2):
        ...     s, reward, terminated, truncated, _ = env.step(2)
        >>> str(model.index.state(s)), reward, terminated
        ('(3,1)>', 0, False)
    """

    def __init__(self, env: gym.Env, index: MiniGridIndex) -> None:
        base = _check_minigrid(env)
        limit: int | None = None
        inner: Any = env
        while inner is not base:
            kind = type(inner).__name__
            if kind not in _ALLOWED_WRAPPERS:
                raise AbshapeError(
                    f"{kind} sits between MiniGridIndexEnv and the MiniGrid env and would be "
                    f"bypassed; accepted there: {', '.join(_ALLOWED_WRAPPERS)}: wrap it around "
                    "MiniGridIndexEnv instead"
                )
            if kind == "TimeLimit":
                m = int(inner._max_episode_steps)
                limit = m if limit is None else min(limit, m)
            inner = inner.env
        super().__init__(env)
        self._base = base
        self._index = index
        self._limit = limit
        self._t = 0
        self._needs_reset = True
        self._grid: Any = None
        self.observation_space = spaces.Discrete(index.n_states)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Rebuild the pinned layout; returns ``(state index, {})``."""
        base = self._base
        if options is not None or self._grid is not base.grid:
            # through the wrappers below (their checks, TimeLimit's counter): renders once
            self.env.reset(seed=self._index.layout_seed, options=options)
            self._grid = base.grid
        else:  # the same start as MiniGrid's reset, without rebuilding the grid (~0.3 ms)
            self._index.set_state(base, 0)
        self._t = 0
        self._needs_reset = False
        return self._index.index(base), {}

    def step(self, action: int) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """MiniGrid's step without the view; observes the state index."""
        if self._needs_reset:
            raise AbshapeError("MiniGridIndexEnv.step called before reset, or after the episode "
                               "ended; call reset() first")
        base = self._base
        base.gen_obs = _no_obs
        try:
            _, reward, terminated, truncated, info = base.step(action)
        finally:
            del base.gen_obs
        self._t += 1
        if self._limit is not None and self._t >= self._limit:
            truncated = True
        if terminated or truncated:
            self._needs_reset = True
        return self._index.index(base), reward, bool(terminated), bool(truncated), info
