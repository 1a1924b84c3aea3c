"""Gymnasium wrappers of a pinned MiniGrid layout: pinned resets, and the state index observed."""

from __future__ import annotations

import types
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from abshape.core import AbshapeError
from abshape.envs.minigrid.index import MiniGridIndex, no_obs
from abshape.envs.minigrid.layout import check_minigrid, env_name, minigrid_env_class
from abshape.envs.minigrid.search import _check_count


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
        >>> from abshape.envs.minigrid import minigrid_layout_env
        >>> env = minigrid_layout_env("MiniGrid-DoorKey-5x5-v0", layout_seed=3)
        >>> a = env.reset(seed=1)[0]["image"]
        >>> b = env.reset(seed=2)[0]["image"]
        >>> bool((a == b).all())
        True
    """

    forwards_reset = True
    """Its ``reset`` returns the inner env's, unread (so the generic path may skip rendering)."""

    def __init__(self, env: gym.Env, layout_seed: int) -> None:
        if not isinstance(env.unwrapped, minigrid_env_class()):
            raise AbshapeError(f"{env_name(env.unwrapped)} is not a MiniGrid env "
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
    minigrid_env_class()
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
        >>> from abshape.envs.minigrid import minigrid_model
        >>> model = minigrid_model("MiniGrid-Empty-5x5-v0", layout_seed=0, gamma=0.9)
        >>> env = MiniGridIndexEnv(gym.make("MiniGrid-Empty-5x5-v0"), model.index)
        >>> s, _ = env.reset()
        >>> for _ in range(2):
        ...     s, reward, terminated, truncated, _ = env.step(2)
        >>> str(model.index.state(s)), reward, terminated
        ('(3,1)>', 0, False)
    """

    def __init__(self, env: gym.Env, index: MiniGridIndex) -> None:
        base = check_minigrid(env)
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
        base.gen_obs = no_obs
        try:
            _, reward, terminated, truncated, info = base.step(action)
        finally:
            del base.gen_obs
        self._t += 1
        if self._limit is not None and self._t >= self._limit:
            truncated = True
        if terminated or truncated:
            self._needs_reset = True
        index = self._index
        s = index.end_index(base, float(reward)) if terminated else index.index(base)
        return s, reward, bool(terminated), bool(truncated), info


def _view_cells(direction: int, size: int) -> tuple[tuple[int, int], ...]:
    """Where each cell of the agent's view comes from in the unrotated slice of the grid.

    For each cell ``(a, b)`` of the view, row ``a`` major: its ``(i, j)`` in the slice
    (MiniGrid's ``gen_obs_grid``: the slice, then ``direction + 1`` turns of
    ``Grid.rotate_left``, which puts old ``(i, j)`` at new ``(j, size - 1 - i)``).

    Example:
        Facing right (0), the cell in front of the agent (3, 5) is (1, 3) of the slice.

        >>> _view_cells(0, 7)[3 * 7 + 5]
        (1, 3)
    """
    cells = [[(i, j) for j in range(size)] for i in range(size)]  # cells[a][b] = slice (i, j)
    for _ in range(direction + 1):
        turned = [[(0, 0)] * size for _ in range(size)]
        for i in range(size):
            for j in range(size):
                turned[j][size - 1 - i] = cells[i][j]
        cells = turned
    return tuple(c for row in cells for c in row)


_VIEW_CELLS: dict[tuple[int, int], tuple[tuple[int, int], ...]] = {}


def _visible(cells: list[Any], size: int) -> list[bool]:
    """MiniGrid's ``Grid.process_vis`` on a view's objects (``cells[a * size + b]``), unchanged.

    Light spreads from the agent's cell ``(size // 2, size - 1)`` row by row, stopped by cells
    that cannot be seen behind.
    """
    mask = [False] * (size * size)
    mask[(size // 2) * size + size - 1] = True
    for j in reversed(range(size)):
        for i in range(size - 1):
            cell = cells[i * size + j]
            if not mask[i * size + j] or (cell and not cell.see_behind()):
                continue
            mask[(i + 1) * size + j] = True
            if j > 0:
                mask[(i + 1) * size + j - 1] = mask[i * size + j - 1] = True
        for i in reversed(range(1, size)):
            cell = cells[i * size + j]
            if not mask[i * size + j] or (cell and not cell.see_behind()):
                continue
            mask[(i - 1) * size + j] = True
            if j > 0:
                mask[(i - 1) * size + j - 1] = mask[i * size + j - 1] = True
    return mask


def view_obs(base: Any) -> dict[str, Any]:
    """MiniGrid's ``gen_obs()`` of ``base`` (a MiniGrid env), the same arrays, built directly.

    MiniGrid builds the view as grids of objects: a slice of the grid (a fresh ``Wall`` for
    every cell outside it), one to four rotated copies, a visibility pass, then the encoding.
    This reads each of the view's cells once from the grid, runs the same visibility pass on
    them and encodes the visible ones: the same image, about a third of the work (tested equal
    to ``gen_obs`` along random walks of several env families).
    """
    from minigrid.core.constants import OBJECT_TO_IDX
    from minigrid.core.world_object import Wall

    size = base.agent_view_size
    key = (base.agent_dir, size)
    view = _VIEW_CELLS.get(key)
    if view is None:
        view = _VIEW_CELLS[key] = _view_cells(*key)
    top_x, top_y, _, _ = base.get_view_exts()
    grid = base.grid
    width, height, objects = grid.width, grid.height, grid.grid
    wall = Wall()
    cells = [objects[(top_y + j) * width + top_x + i]
             if 0 <= top_x + i < width and 0 <= top_y + j < height else wall for i, j in view]
    mask = ([True] * (size * size) if base.see_through_walls else _visible(cells, size))
    cells[(size // 2) * size + size - 1] = base.carrying if base.carrying else None
    image = np.zeros((size, size, 3), dtype="uint8")
    flat = image.reshape(size * size, 3)
    empty = OBJECT_TO_IDX["empty"]
    for k, cell in enumerate(cells):
        if mask[k]:
            if cell is None:
                flat[k, 0] = empty
            else:
                flat[k] = cell.encode()
    return {"image": image, "direction": base.agent_dir, "mission": base.mission}


def fast_view(env: Any) -> Any:
    """``env`` with its MiniGrid env rendering the view by :func:`view_obs`; ``env`` returned.

    Only where the env renders MiniGrid's own view (its class overrides neither ``gen_obs`` nor
    ``gen_obs_grid``); any other env is returned untouched. The observations are the same
    arrays, so training on them is unchanged bit for bit.

    Example:
        >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
        >>> env = fast_view(gym.make("MiniGrid-DoorKey-5x5-v0"))
        >>> obs, _ = env.reset(seed=0)
        >>> bool((obs["image"] == type(env.unwrapped).gen_obs(env.unwrapped)["image"]).all())
        True
    """
    base = getattr(env, "unwrapped", env)
    cls = type(base)
    minigrid_cls = minigrid_env_class()
    if (isinstance(base, minigrid_cls) and cls.gen_obs is minigrid_cls.gen_obs
            and cls.gen_obs_grid is minigrid_cls.gen_obs_grid
            and cls.get_view_exts is minigrid_cls.get_view_exts):
        base.gen_obs = types.MethodType(gen_obs, base)
    return env


def gen_obs(self: Any) -> dict[str, Any]:
    """:func:`view_obs` as the method :func:`fast_view` installs.

    A copy or an unpickled env keeps a working view: ``copy.deepcopy`` rebinds it, ``pickle``
    restores it by name.
    """
    return view_obs(self)
