"""The office task's simulators: the grid and room levels as Gymnasium envs, ``make_office_env``.

Part of :mod:`abshape.envs.office` (which re-exports everything here).
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from abshape.core import AbshapeError
from abshape.envs.grid import check_fail_prob
from abshape.envs.maps import GridMap, load_map
from abshape.envs.office_task import (
    GRID_INTERACT,
    OFFICE_FAIL_PROBS,
    OFFICE_ROLES,
    OfficeFluents,
    OfficeLayout,
    office_task,
)
from abshape.envs.product import (
    TaskProductEnv,
)
from abshape.envs.render import grid_ansi, render_frame
from abshape.envs.rooms import partition_adjacency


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
