"""The ground grid MDP M1 (SPEC §1.2): its exact model and its Gymnasium simulator.

Dynamics: the agent picks one of the 4 :data:`MOVES`. With probability ``fail_prob`` the
executed move is drawn uniformly from all 4 (it may equal the chosen one), otherwise it is the
chosen one. A move into a wall leaves the agent in place. Entering a goal cell gives reward 1 and
terminates (a Goal MDP, Def. 2); every action from a goal cell is a terminating self-loop with
reward 0, so V* = 0 on goals (Eq. 8). There is no time limit inside the model or the env: the
registered ids wrap :class:`gymnasium.wrappers.TimeLimit`.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from abshape.core import AbshapeError, FloatArray, IntArray
from abshape.envs.maps import GridMap, load_map
from abshape.envs.render import render_frame
from abshape.mdp import TabularMDP

MOVES: tuple[tuple[int, int], ...] = ((-1, 0), (0, -1), (1, 0), (0, 1))
"""(dx, dy) of each action: left, up, right, down (y grows downward)."""

ACTION_NAMES: tuple[str, ...] = ("left", "up", "right", "down")


def check_fail_prob(fail_prob: float) -> float:
    """Validate a failure probability.

    Example:
        >>> check_fail_prob(0.05)
        0.05
    """
    try:
        p = float(fail_prob)
    except (TypeError, ValueError) as err:
        raise AbshapeError(f"fail_prob is {fail_prob!r}; it must be a number in [0, 1]") from err
    if not 0.0 <= p <= 1.0:
        raise AbshapeError(f"fail_prob is {p}; it must be in [0, 1]")
    return p


def executed_action_probs(fail_prob: float, n_actions: int = 4) -> FloatArray:
    """P(executed b | chosen a) = (1 - f) [a = b] + f / n, as an (n, n) matrix.

    Example:
        >>> executed_action_probs(0.4, 2).tolist()
        [[0.8, 0.2], [0.2, 0.8]]
    """
    f = check_fail_prob(fail_prob)
    return (1.0 - f) * np.eye(n_actions) + f / n_actions


def grid_successors(grid: GridMap, fail_prob: float = 0.05) -> tuple[IntArray, FloatArray]:
    """Goal-free grid dynamics as 5 successor slots per cell: the 4 moves, then "stayed".

    Slot b < 4 holds the cell reached by executing move b (the cell itself if b runs into a
    wall, with probability 0 in that slot); slot 4 holds the cell itself with the summed
    probability of the blocked moves. The 4 neighbours of a cell are distinct cells, so the
    slots with positive probability never repeat a successor. Used by :func:`grid_mdp` and by
    product constructions with task automata.

    Returns:
        ``(next_cell, prob)``: next_cell of shape (n_cells, 5) (the same for every action) and
        prob of shape (n_cells, 4, 5), ``prob[c, a, k]`` the probability that chosen action a
        from cell c ends in ``next_cell[c, k]``.

    Example:
        >>> from abshape.envs.maps import GridMap
        >>> m = GridMap("corridor", ("####", "#ab#", "####"), (1, 1), ("b",))
        >>> nxt, p = grid_successors(m, 0.0)
        >>> nxt[0].tolist(), p[0, 2].tolist()     # right from 'a' reaches 'b'
        ([0, 0, 1, 0, 0], [0.0, 0.0, 1.0, 0.0, 0.0])
        >>> p[0, 0].tolist()                       # left is blocked: stays
        [0.0, 0.0, 0.0, 0.0, 1.0]
    """
    exec_p = executed_action_probs(fail_prob)  # (chosen a, executed b)
    nb = grid.neighbours  # (S, 4), -1 on walls
    S = grid.n_cells
    free = nb >= 0
    nxt = np.empty((S, 5), dtype=np.int64)
    nxt[:, 4] = np.arange(S)
    nxt[:, :4] = np.where(free, nb, nxt[:, 4:5])
    prob = np.empty((S, 4, 5))
    np.multiply(exec_p[None, :, :], free[:, None, :], out=prob[:, :, :4])
    # Staying collects the probability of every blocked executed move: Σ_b P(b | a) [b blocked].
    prob[:, :, 4] = (~free).astype(np.float64) @ exec_p.T
    return nxt, prob


def grid_mdp(grid: GridMap | str, fail_prob: float = 0.05, gamma: float = 0.95) -> TabularMDP:
    """The exact ground model M1 of a map (SPEC §1.2), built with numpy (no per-cell loops).

    States are cell indices (:attr:`GridMap.cells` order), actions :data:`MOVES`, the initial
    distribution is the start cell. Duplicate successors are merged (moves into walls collapse
    onto staying) and zero-probability entries dropped.

    Args:
        grid: the map, or a built-in name or path.
        fail_prob: probability that the executed move is uniform over the 4 (paper: 0.05).
        gamma: discount γ.

    Raises:
        AbshapeError: for a map without goal regions (give a ``goal:`` line, or build the goal
            from a task automaton), or a bad ``fail_prob`` / ``gamma``.

    Example:
        >>> from abshape.envs.maps import GridMap
        >>> m = grid_mdp(GridMap("corridor", ("#####", "#aab#", "#####"), (1, 1), ("b",)), 0.0)
        >>> from abshape.mdp import value_iteration
        >>> np.round(value_iteration(m).values, 4).tolist()    # V* = γ^(steps - 1)
        [0.95, 1.0, 0.0]
    """
    grid = load_map(grid)
    if not grid.goal_regions:
        raise AbshapeError(
            f"map {grid.name!r} has no goal regions, so its grid MDP has no reward; add a "
            "'goal: R' header line, or take the goal from a task automaton"
        )
    nxt, prob = grid_successors(grid, fail_prob)
    S = grid.n_cells
    goal = grid.is_goal_cell
    # Goal cells: one terminating self-loop per action (Eq. 8).
    prob[goal] = 0.0
    prob[goal, :, 4] = 1.0
    keep = prob > 0.0
    counts = keep.reshape(S * 4, 5).sum(axis=1)
    ptr = np.zeros(S * 4 + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    next_state = np.broadcast_to(nxt[:, None, :], keep.shape)[keep]
    p = prob[keep]
    terminated = goal[next_state]  # entering a goal, or looping on one
    reward = terminated.astype(np.float64)
    # Each goal pair holds its single self-loop at ptr[sa]: no reward there (Eq. 8).
    goal_pairs = (np.flatnonzero(goal)[:, None] * 4 + np.arange(4)).ravel()
    reward[ptr[goal_pairs]] = 0.0
    initial = np.zeros(S)
    initial[grid.start_cell] = 1.0
    names = None if S > 10_000 else [f"({x},{y})" for x, y in grid.cells.tolist()]
    return TabularMDP(S, 4, ptr, next_state, p, reward, terminated, initial, gamma,
                      state_names=names, action_names=ACTION_NAMES)


class GridEnv(gym.Env[int, int]):
    """Gymnasium simulator of the ground grid MDP; :meth:`to_mdp` is its exact model.

    Observations are cell indices (``Discrete(n_cells)``), actions :data:`MOVES`. Each step
    draws from ``self.np_random`` only: with probability ``fail_prob`` the executed move is
    uniform over the 4, else the chosen one (the same distribution as :func:`grid_mdp`).
    ``info`` holds the ``cell`` (x, y) and its ``region`` character.

    There is no internal time limit: use the registered ids (``abshape/Rooms8-v0``) or wrap
    :class:`gymnasium.wrappers.TimeLimit`.

    Args:
        grid: a :class:`GridMap`, a built-in name or a map path.
        fail_prob: failure probability (paper: 0.05).
        render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.

    Example:
        >>> env = GridEnv("rooms4")
        >>> obs, info = env.reset(seed=0)
        >>> obs == env.grid.start_cell, info["cell"], info["region"]
        (True, (1, 9), 'r')
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}  # noqa: RUF012

    def __init__(self, grid: GridMap | str = "rooms8", fail_prob: float = 0.05,
                 render_mode: str | None = None) -> None:
        self.grid = load_map(grid)
        if not self.grid.goal_regions:
            raise AbshapeError(
                f"map {self.grid.name!r} has no goal regions; GridEnv needs a 'goal:' line "
                "(tasks without one use the automaton product envs)"
            )
        self.fail_prob = check_fail_prob(fail_prob)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise AbshapeError(
                f"render_mode is {render_mode!r}; use None, 'ansi' or 'rgb_array'"
            )
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(self.grid.n_cells)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(4)  # type: ignore[assignment]
        self._neighbours = self.grid.neighbours
        self._goal = self.grid.is_goal_cell
        self._cell = self.grid.start_cell
        # The hot path works on Python objects only (a numpy scalar op costs ~100 ns): the cell
        # reached by each move (itself at a wall), goal flags, and each cell's info values.
        nb = self._neighbours
        cells = np.arange(self.grid.n_cells)[:, None]
        self._next: list[list[int]] = np.where(nb >= 0, nb, cells).tolist()
        self._goal_list: list[bool] = self._goal.tolist()
        self._info_cell: list[tuple[int, int]] = [(int(x), int(y))
                                                  for x, y in self.grid.cells.tolist()]
        self._info_region: list[str] = [self.grid.regions[r]
                                        for r in self.grid.cell_region.tolist()]
        # Uniforms from self.np_random drawn in blocks: one Generator call per step cost more
        # than the rest of the step. Cleared whenever the generator is reseeded.
        self._uniforms: list[float] = []
        self._uniforms_from: object = None

    def to_mdp(self, gamma: float = 0.95) -> TabularMDP:
        """The exact model with the same dynamics (:func:`grid_mdp`)."""
        return grid_mdp(self.grid, self.fail_prob, gamma)

    def _info(self) -> dict[str, Any]:
        c = self._cell
        return {"cell": self._info_cell[c], "region": self._info_region[c]}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Start an episode at the map's start cell."""
        super().reset(seed=seed)
        if seed is not None:
            self._uniforms = []
        self._cell = self.grid.start_cell
        return self._cell, self._info()

    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator (Gymnasium's); setting it drops the uniforms drawn ahead."""
        return gym.Env.np_random.fget(self)  # type: ignore[attr-defined]

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        gym.Env.np_random.fset(self, value)  # type: ignore[attr-defined]
        self._uniforms = []

    def _uniform(self) -> float:
        """The next uniform in [0, 1) of ``self.np_random`` (drawn 256 at a time)."""
        rng = self.np_random
        if not self._uniforms or self._uniforms_from is not rng:
            # reversed so that pop() hands them out in the generator's order
            self._uniforms = rng.random(256).tolist()[::-1]
            self._uniforms_from = rng
        return self._uniforms.pop()

    def step(self, action: int) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute one move; reward 1 and ``terminated`` on entering a goal cell.

        One uniform u from ``self.np_random`` per step: the move fails iff u < fail_prob, and a
        failed move is then ``int(4 u / fail_prob)``, uniform over the 4 because u given
        u < fail_prob is uniform on [0, fail_prob).
        """
        a = action if type(action) is int else int(action)
        if not 0 <= a < 4:
            raise AbshapeError(f"action {action!r} is not one of 0..3 (left, up, right, down)")
        cell = self._cell
        if self._goal_list[cell]:
            # Stepping past the end follows the model: a terminating self-loop with reward 0.
            return cell, 0.0, True, False, {"cell": self._info_cell[cell],
                                            "region": self._info_region[cell]}
        u = self._uniforms.pop() if self._uniforms else self._uniform()
        if u < self.fail_prob:
            a = min(int(4.0 * u / self.fail_prob), 3)  # min: u / p may round up to 1.0
        cell = self._next[cell][a]
        self._cell = cell
        info = {"cell": self._info_cell[cell], "region": self._info_region[cell]}
        if self._goal_list[cell]:
            return cell, 1.0, True, False, info
        return cell, 0.0, False, False, info

    def render(self) -> str | np.ndarray | None:
        """The map with the agent: a string (``"ansi"``) or an RGB array (``"rgb_array"``)."""
        return render_frame(self.render_mode, self.grid, self._cell)
