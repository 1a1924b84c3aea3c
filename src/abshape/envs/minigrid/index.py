"""The index adapter of a pinned MiniGrid layout: live env ↔ model state, both ways."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from abshape.core import AbshapeError, BoolArray
from abshape.envs.minigrid.codes import OFFSET as _OFFSET
from abshape.envs.minigrid.codes import KeyCodec, StateKeys
from abshape.envs.minigrid.layout import (
    CARRIED,
    DOOR_STATES,
    END_KINDS,
    END_TYPES,
    ENDED_FAILURE,
    ENDED_GOAL,
    GONE,
    INSIDE,
    N_ACTIONS,
    env_name,
    scan,
)

_CACHED_GRIDS = 8
_DIR_ARROWS = ">v<^"


def no_obs() -> None:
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



def _objects_coder(base: Any, entry: Callable[[Any], tuple[Any, Any, list[list[Any]],
                                                             dict[int, Any]]],
                   cell_of: Callable[[Any, Any], int], w: int, n: int
                   ) -> Callable[[int, Any], int]:
    """The objects' part of :meth:`MiniGridIndex.coder`: ``(code so far, grid) -> code``.

    Appends each key's, ball's and box's cell (or carried, inside, gone: ``cell_of``), the
    cells of identical objects sorted, to the code of the agent and the doors. An object's
    ``cur_pos`` is converted only when it is a new object (its cell then checked on the grid);
    the objects of a grid are found once per grid (``entry``), one object unrolled. An object
    off the grid whose box (coded before it) is not gone is inside it, as ``cell_of`` says
    (without asking it); the rest not at their ``cur_pos`` are found by ``cell_of``.
    """
    radix = n + _OFFSET
    grid: Any = _UNSEEN
    groups: list[list[Any]] = []
    single: Any = None
    # per object: the last cur_pos object seen, and its cell; its box's place in the key (or
    # -1), and its code in the current call
    seen: list[Any] = []
    cell: list[int] = []
    box_at: list[int] = []
    got: list[int] = []
    seen0: Any = _UNSEEN
    cell0 = 0

    def code_objects(code: int, g: Any) -> int:
        nonlocal grid, groups, single, seen, cell, box_at, got, seen0, cell0
        if g is not grid:
            _, _, objs, container = entry(base)
            groups, grid = [list(x) for x in objs], g
            flat = [o for group in groups for o in group]
            seen = [_UNSEEN] * len(flat)
            cell = [0] * len(seen)
            at = {id(o): k for k, o in enumerate(flat)}
            box_at = [at.get(id(container.get(id(o))), -1) for o in flat]
            got = [0] * len(seen)
            single = groups[0][0] if len(seen) == 1 else None
            seen0 = _UNSEEN
        if single is not None:  # the loop below, unrolled
            if base.carrying is single:
                return code * radix + CARRIED + _OFFSET
            q = single.cur_pos
            if q is seen0:
                c = cell0
            else:
                c = int(q[0]) + w * int(q[1]) if q is not None else -n - 1
                seen0, cell0 = q, c
            cells = g.grid
            if not (0 <= c < len(cells) and cells[c] is single):
                c = cell_of(base, single)
            return code * radix + c + _OFFSET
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
                        c = int(q[0]) + w * int(q[1]) if q is not None else -n - 1
                        seen[k], cell[k] = q, c
                    if not (0 <= c < len(cells) and cells[c] is o):
                        b = box_at[k]  # inside a box that is not gone: cell_of's answer
                        c = (INSIDE if q is None and b >= 0 and got[b] != GONE
                             else cell_of(base, o))
                got[k] = c
                k += 1
                found.append(c)
            if len(found) > 1:
                found.sort()
            for c in found:
                code = code * radix + c + _OFFSET
        return code

    return code_objects


@dataclass(frozen=True)
class MiniGridState:
    """One state of a pinned MiniGrid layout, as :meth:`MiniGridIndex.state` describes it.

    Attributes:
        pos: the agent's cell ``(x, y)`` (y grows downward).
        dir: the agent's direction: 0 right, 1 down, 2 left, 3 up (MiniGrid's).
        doors: ``((x, y), state)`` of each door, state one of :data:`DOOR_STATES`.
        objects: ``(type, color, (x, y))`` of each key, ball and box on the grid.
        carrying: ``(type, color)`` of the carried object, or None.
        inside: ``(type, color)`` of each object still inside a box.
        ended: for an end state that is not on a goal or lava tile (the env's own ``step``
            ended the episode there, e.g. on picking up the right object): ``"goal"`` or
            ``"failure"``; else None.
    """

    pos: tuple[int, int]
    dir: int
    doors: tuple[tuple[tuple[int, int], str], ...]
    objects: tuple[tuple[str, str, tuple[int, int]], ...]
    carrying: tuple[str, str] | None
    inside: tuple[tuple[str, str], ...] = ()
    ended: str | None = None

    def __str__(self) -> str:
        parts = [f"({self.pos[0]},{self.pos[1]}){_DIR_ARROWS[self.dir]}"]
        parts += [f"door({x},{y})={s}" for (x, y), s in self.doors]
        parts += [f"{c} {t}({x},{y})" for t, c, (x, y) in self.objects]
        parts += [f"{c} {t} in a box" for t, c in self.inside]
        if self.carrying is not None:
            parts.append(f"carrying {self.carrying[1]} {self.carrying[0]}")
        if self.ended is not None:
            parts.append(f"[ended: {self.ended}]")
        return " ".join(parts)


@dataclass(frozen=True, eq=False)
class MiniGridIndex:
    """The index adapter of a pinned MiniGrid layout: live env ↔ model state, both ways.

    A state's key is the tuple ``(agent cell, direction, door states..., object cells...)`` with
    cells coded ``x + width * y``, a carried object as -1 (:data:`CARRIED`), an object inside
    its box as -2 (:data:`INSIDE`), an opened box as -3 (:data:`GONE`), and the cells of
    identical objects (same type and colour, not told apart by the env) sorted, so that swapping
    them is the same state. An end state that is not on a goal or lava tile (the env's own
    ``step`` ended the episode, e.g. on picking up the object to fetch) has one more element,
    :data:`ENDED_GOAL` or :data:`ENDED_FAILURE`: the state the episode ended in, apart from the
    same cell, direction and objects met without an end.

    Attributes:
        env_id: the env's id (or class name).
        layout_seed: the seed of ``reset`` that builds the layout.
        width: grid width.
        height: grid height.
        max_steps: the env's own time limit (MiniGrid truncates there).
        keys: the key of each state, by index (a :class:`~abshape.envs.minigrid.codes.StateKeys`:
            kept as integer codes, decoded to tuples on access; ``keys.array()`` all at once).
        door_cells: the cell code of each door, in key order.
        groups: ``(type, color)`` of each group of identical keys, balls or boxes, in key
            order (a box, what it holds and an object the env refers to are groups of one).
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
    keys: StateKeys = field(repr=False)
    door_cells: tuple[int, ...]
    groups: tuple[tuple[str, str], ...]
    group_sizes: tuple[int, ...]
    entry_kind: np.ndarray = field(repr=False)
    static: tuple[tuple[str, str] | None, ...] = field(repr=False)
    _ids: dict[int, int] = field(repr=False)
    _cache: dict[int, Any] = field(default_factory=dict, repr=False)
    _codes: dict[str, dict[int, int] | None] = field(default_factory=dict, repr=False)

    @property
    def n_states(self) -> int:
        """Number of states of the model."""
        return len(self.keys)

    @property
    def codec(self) -> KeyCodec:
        """The coding of this layout's keys as integers (:mod:`~abshape.envs.minigrid.codes`)."""
        return KeyCodec(self.width * self.height, len(self.door_cells), sum(self.group_sizes))

    def index(self, env: Any) -> int:
        """The state index of a live env (wrapped or not), read from ``env.unwrapped``.

        MiniGrid's observation has no position, so the adapter reads the env itself: agent cell
        and direction, door states, where each key, ball and box is.

        Raises:
            AbshapeError: if the env's layout is not this model's (another layout seed or env) or
                its state is not one of the model's.
        """
        return self._lookup(self._key(getattr(env, "unwrapped", env)), "state")

    def _lookup(self, k: tuple[int, ...], what: str) -> int:
        code = self.codec.encode(k)
        i = None if code is None else self._ids.get(code)
        if i is None:
            raise AbshapeError(
                f"{self.env_id}: the env's {what} {self._describe_key(k)} is not in the model of "
                f"layout seed {self.layout_seed}; was it reset with that seed?"
            )
        return i

    def end_index(self, env: Any, reward: float) -> int:
        """The index of the end state a step that ended the episode left ``env`` in.

        On a goal or lava tile it is :meth:`index`; elsewhere (the env's own ``step`` ended the
        episode, e.g. on picking up the object to fetch) the end state of that cell, direction
        and objects, reached by a goal if ``reward`` > 0, else by a failure.

        Raises:
            AbshapeError: as :meth:`index`.
        """
        base = getattr(env, "unwrapped", env)
        k = self._key(base)
        tile = self.static[k[0]]
        if tile is None or tile[0] not in END_TYPES:
            k = (*k, ENDED_GOAL if float(reward) > 0 else ENDED_FAILURE)
        return self._lookup(k, "end state")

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
        code = self.codec.encode(self._key(base))
        i = None if code is None else self._ids.get(code)
        return self.index(env) if i is None else i  # (the error, from the one place)

    def reader(self, env: Any) -> Callable[[], int]:
        """:meth:`index` of ``env`` as a function of no arguments: the same index, 3-4x faster.

        For loops that read the state of one env after every step (the generic path's fused
        loop, :class:`MiniGridIndexEnv`). It reads what :meth:`index` reads, in the same order
        and with the same fallbacks, but codes the key as one integer (mixed radix: agent cell x
        4 directions, 3 states per door, code + 3 per object: :meth:`coder`) looked up in the
        model's own table of codes, instead of a tuple; and the agent's position and direction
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
            >>> import gymnasium as gym
            >>> from abshape.envs.minigrid import minigrid_model
            >>> m = minigrid_model("MiniGrid-DoorKey-5x5-v0", layout_seed=0, gamma=0.9)
            >>> env = gym.make("MiniGrid-DoorKey-5x5-v0"); _ = env.reset(seed=0)
            >>> read = m.index.reader(env)
            >>> _ = env.step(2); read() == m.index.index(env)
            True
        """
        base = getattr(env, "unwrapped", env)
        get = self._ids.get
        code = self.coder(base)

        def read() -> int:
            c = code()
            i = get(c) if c >= 0 else None
            return self.index(base) if i is None else i

        return read

    def coder(self, base: Any) -> Callable[[], int]:
        """The integer code of the unwrapped env ``base``'s state, as a function of no arguments.

        What :meth:`reader` looks up (and the search's key): the code of :meth:`index`'s key
        (:class:`~abshape.envs.minigrid.codes.KeyCodec`), or -1 where the agent's cell or
        direction lies outside the grid (not a state). See :meth:`reader` for what it
        converts only when it changed.
        """
        return self.coders(base)[0]

    def coders(self, base: Any) -> tuple[Callable[[], int], Callable[[Any, int], None]]:
        """:meth:`coder` and its ``seen(pos, cell * 4)``: the agent's position object, known.

        ``seen`` tells the coder that the position object ``pos`` (a tuple of two Python
        integers, which cannot change) is the cell whose code times 4 is given, so that it is
        not converted when it is read next: the search sets the position it restores once a
        state and tells the coder so.
        """
        w = self.width
        n = w * self.height
        objects = self._objects
        code_objects = _objects_coder(base, self._entry, self._cell_of, w, n)
        # the last grid seen, its doors (one door: unrolled) and whether it has objects
        grid: Any = _UNSEEN
        doors: list[Any] = []
        door: Any = None
        has_objects = False
        # the last agent position and direction objects seen, and their codes
        pos_seen: Any = _UNSEEN
        pos_code = 0
        dir_seen: Any = _UNSEEN
        dir_code = 0

        def code_of() -> int:
            nonlocal grid, doors, door, has_objects, pos_seen, pos_code, dir_seen, dir_code
            g = base.grid
            if g is not grid:
                found_doors, found_groups = objects(base)
                doors, grid = list(found_doors), g
                door = doors[0] if len(doors) == 1 else None
                has_objects = bool(found_groups)
            p = base.agent_pos
            if p is not pos_seen:
                c = int(p[0]) + w * int(p[1])
                if not 0 <= c < n:
                    return -1
                pos_code = c * 4
                pos_seen = p if p.__class__ is tuple and _immutable_pair(p) else _UNSEEN
            d = base.agent_dir
            if d is not dir_seen:
                dv = int(d)
                if not 0 <= dv < 4:
                    return -1
                dir_code = dv
                dir_seen = d if d.__class__ in _INT_TYPES else _UNSEEN
            code = pos_code + dir_code
            if door is not None:
                code = code * 3 + (0 if door.is_open else (2 if door.is_locked else 1))
            else:
                for o in doors:
                    code = code * 3 + (0 if o.is_open else (2 if o.is_locked else 1))
            return code_objects(code, g) if has_objects else code

        def seen(pos: Any, code4: int) -> None:
            nonlocal pos_seen, pos_code
            pos_seen, pos_code = pos, code4

        return code_of, seen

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
                    c = int(p[0]) + w * int(p[1]) if p is not None else -1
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
        direction (4), each door's state (3: open, closed, locked), and per object a "carried"
        flag (a box or what it holds: three flags, carried, inside, gone), its x and its y (all 0
        but a flag while it is off the grid), and, where some ends lie off the goal tiles, two
        flags for an end state reached by a goal or a failure. DoorKey-8x8
        has 40 columns where a one-hot of the state index has 9210. Distinct states have distinct
        rows (the blocks code the whole key), so a learner that reads them sees the full state;
        nearby cells share columns, which an index's one-hot does not. For
        Stable-Baselines3 through :class:`abshape.envs.features.IndexFeatures`.

        Example:
            >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
            >>> from abshape.envs.minigrid import minigrid_model
            >>> m = minigrid_model("MiniGrid-DoorKey-5x5-v0", layout_seed=0, gamma=0.9)
            >>> f = m.index.features()
            >>> f.shape[1] == 5 + 5 + 4 + 3 + (1 + 5 + 5), len({r.tobytes() for r in f}) == len(f)
            (True, True)
            >>> s = m.index.state(0); x, y = s.pos
            >>> bool(f[0, x] == f[0, 5 + y] == f[0, 10 + s.dir] == 1), float(f[0, :14].sum())
            (True, 3.0)
        """
        from abshape.envs.features import cell_one_hot, one_hot

        nd = len(self.door_cells)
        length = 2 + nd + sum(self.group_sizes)
        full = self.keys.array()
        keys = full[:, :length]
        w, h = self.width, self.height
        cells = keys[:, 0]
        blocks = [cell_one_hot(cells % w, cells // w, w, h), one_hot(keys[:, 1], 4)]
        blocks += [one_hot(keys[:, 2 + j], len(DOOR_STATES)) for j in range(nd)]
        for j in range(2 + nd, length):
            c = keys[:, j]
            on_grid = c >= 0
            flags = [c == CARRIED] if (c >= CARRIED).all() else [c == v for v in
                                                                  (CARRIED, INSIDE, GONE)]
            blocks += [np.stack(flags, axis=1).astype(np.float32),
                       cell_one_hot(np.where(on_grid, c % w, -1),
                                    np.where(on_grid, c // w, -1), w, h)]
        ended = full[:, length]
        if ended.any():
            blocks += [np.stack([ended == ENDED_GOAL, ended == ENDED_FAILURE],
                                axis=1).astype(np.float32)]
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
        inside: list[tuple[str, str]] = []
        carrying: tuple[str, str] | None = None
        pos = 2 + nd
        for (typ, color), n in zip(self.groups, self.group_sizes, strict=True):
            for c in key[pos:pos + n]:
                if c == CARRIED:
                    carrying = (typ, color)
                elif c == INSIDE:
                    inside.append((typ, color))
                elif c >= 0:
                    objects.append((typ, color, (c % w, c // w)))
            pos += n
        ended = END_KINDS[ENDED_GOAL - key[pos] + 1] if len(key) > pos else None
        return MiniGridState((key[0] % w, key[0] // w), key[1], doors, tuple(objects), carrying,
                             tuple(inside), ended)

    def _entry(self, base: Any) -> tuple[Any, list[Any], list[list[Any]], dict[int, Any]]:
        """The env's grid, doors, movable objects and boxes' contents (cached per grid).

        Found again when its grid is a new one (a reset).
        The objects of the last few grids seen are kept (strong references, so that an ``id``
        is not reused while it is a key), for several envs indexed in turn.
        """
        cache = self._cache
        entry = cache.get(id(base.grid))
        if entry is None or entry[0] is not base.grid:
            layout = scan(base)
            if layout.static != self.static or layout.door_cells != self.door_cells or \
                    layout.groups != self.groups or layout.group_sizes != self.group_sizes:
                raise AbshapeError(
                    f"{env_name(base)}: the env's layout differs from the model's "
                    f"({self.env_id}, layout seed {self.layout_seed}); reset it with "
                    f"seed={self.layout_seed}"
                )
            if len(cache) >= _CACHED_GRIDS:
                del cache[next(iter(cache))]
            entry = cache[id(base.grid)] = (base.grid, layout.doors, layout.objs,
                                            layout.container)
        return entry

    def _objects(self, base: Any) -> tuple[list[Any], list[list[Any]]]:
        """The env's doors and movable objects (see :meth:`_entry`)."""
        entry = self._entry(base)
        return entry[1], entry[2]

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the cache of live objects (found again on first use)."""
        state = dict(self.__dict__)
        state["_cache"] = {}
        state["_codes"] = {}
        return state

    def _cell_of(self, base: Any, obj: Any) -> int:
        """Where ``obj`` is: its cell, or :data:`CARRIED`, :data:`INSIDE`, :data:`GONE`."""
        if base.carrying is obj:
            return CARRIED
        p = obj.cur_pos
        cells = base.grid.grid
        if p is not None:
            c = int(p[0]) + self.width * int(p[1])
            if 0 <= c < len(cells) and cells[c] is obj:
                return c
        box = self._entry(base)[3].get(id(obj))
        if box is not None and p is None and self._cell_of(base, box) != GONE:
            return INSIDE  # (MiniGrid never sets the cur_pos of what a box holds)
        if type(obj).__eq__ is object.__eq__:  # (MiniGrid's: identity) a scan in C
            if obj in cells:
                return cells.index(obj)
        else:  # pragma: no cover - an object class that defines ==
            for c, o in enumerate(cells):  # cur_pos is stale: find it
                if o is obj:
                    return c
        if obj.type == "box" or box is not None:
            return GONE  # opened (MiniGrid put what it held in its place)
        raise AbshapeError(f"{self.env_id}: a {obj.color} {obj.type} left the grid; the model "
                           "does not cover that")

    def _restore(self, base: Any, key: tuple[int, ...], lift: list[int] | None = None) -> None:
        """Put the env into the state ``key`` (step count aside).

        ``lift``: the codes of the objects in the env's state now, in any order, if known (their
        cells are then cleared without looking for the objects on the grid).
        """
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
        if lift is None:
            lift = [self._cell_of(base, o) for group in objs for o in group]
        for c in lift:  # every movable object off the grid
            if c >= 0:
                cells[c] = None
        base.carrying = None
        for group in objs:
            for o, c in zip(group, key[pos:pos + len(group)], strict=True):
                if c >= 0:
                    cells[c] = o
                    o.cur_pos = (c % w, c // w)
                elif c == CARRIED:
                    base.carrying = o
                    o.cur_pos = np.array([-1, -1])
                else:
                    o.cur_pos = None
            pos += len(group)
