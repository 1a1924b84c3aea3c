"""The continuous robot M0 of the interaction task (SPEC §1.4), and φ0 to the grid level.

State (x, y, θ, v) on a grid map; cell centres are at integer coordinates and the cell of
(x, y) is (round(x), round(y)), rounding halves up (``floor(u + 0.5)``). Actions [ref]:
turn left (θ += 40°), turn right (θ -= 40°), accelerate (v += 0.2), decelerate (v -= 0.2),
interact, no-op; v is clipped to [0, 0.6]; then x += v cos θ, y -= v sin θ (y grows downward,
so θ = 90° points up the map). Entering a wall cell leaves (x, y) unchanged and sets v = 0
(only the cell reached is tested, so a diagonal step may clip a wall corner). With
probability ``fail_prob`` (3%) a uniformly random action is executed instead. The episode
starts at the map's start cell centre, θ = 0 (facing +x), v = 0.

θ only ever changes by ±40°, so it is kept as a heading index k (θ = 40° k, k mod 9) and v as
a speed level (v = 0.2 l, l in 0..3): both exact, so runs are bit-reproducible.

Observation (``Box``, float32): [x, y, v, cos θ, sin θ] (the paper's features). With
``normalize=True`` (the default) x and y are mapped linearly from [0, width - 1] and
[0, height - 1] to [-1, 1] and v from [0, 0.6] to [-1, 1]; cos θ and sin θ are unchanged.
Raw map units (``normalize=False``) learned nothing with DQN (SPEC §2.5). The task product
(:func:`abshape.envs.office.make_office_env` with level ``"robot"``, id
``abshape/OfficeRobot-v0``) appends the automaton state q as a 6th float (or a one-hot block).

``info``: ``cell_index`` (the grid cell, exact) and ``interacted`` (interact was executed).
There is no internal time limit (200 steps in the registered id).
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from abshape.core import AbshapeError, IntArray
from abshape.envs.grid import check_fail_prob
from abshape.envs.maps import GridMap, load_map
from abshape.envs.render import grid_rgb
from abshape.shaping import FunctionMapping

ROBOT_ACTION_NAMES: tuple[str, ...] = ("turn_left", "turn_right", "accelerate", "decelerate",
                                       "interact", "noop")
ROBOT_INTERACT = 4
"""Index of the interact action."""
TURN_DEG = 40
N_HEADINGS = 9
"""360° / 40°: the headings the robot can face."""
SPEED_STEP = 0.2
N_SPEEDS = 4
"""Speed levels 0, 0.2, 0.4, 0.6."""
V_MAX = SPEED_STEP * (N_SPEEDS - 1)

_COS = tuple(math.cos(math.radians(TURN_DEG * k)) for k in range(N_HEADINGS))
_SIN = tuple(math.sin(math.radians(TURN_DEG * k)) for k in range(N_HEADINGS))


def pose_cell(grid: GridMap, x: float, y: float) -> int:
    """The cell index of position (x, y): (round(x), round(y)) with halves rounded up; -1 on walls.

    Example:
        >>> g = load_map("office")
        >>> pose_cell(g, 16.0, 6.0) == g.start_cell, pose_cell(g, 16.49, 5.51) == g.start_cell
        (True, True)
        >>> pose_cell(g, 7.0, 2.0)     # (7, 2) is a wall
        -1
    """
    cx, cy = math.floor(x + 0.5), math.floor(y + 0.5)
    if not (0 <= cx < grid.width and 0 <= cy < grid.height):
        return -1
    return int(grid.cell_index[cy, cx])


class RobotEnv(gym.Env[np.ndarray, int]):
    """The continuous robot dynamics on a map (module docstring); no task, no reward.

    Args:
        grid: a :class:`GridMap`, a built-in name or a map path (default ``office``).
        fail_prob: probability of executing a uniformly random action (3%).
        normalize: observations in about [-1, 1] (module docstring).
        render_mode: ``None`` or ``"rgb_array"``.

    Example:
        >>> env = RobotEnv()
        >>> obs, info = env.reset(seed=0)
        >>> env.pose, info["cell_index"] == env.grid.start_cell
        ((16.0, 6.0, 0.0, 0.0), True)
        >>> _ = env.step(2); _ = env.step(5)      # accelerate, then coast (if no failure)
        >>> [round(u, 6) for u in env.pose]
        [16.4, 6.0, 0.0, 0.2]
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(self, grid: GridMap | str = "office", fail_prob: float = 0.03,
                 normalize: bool = True, render_mode: str | None = None) -> None:
        self.grid = load_map(grid)
        self.fail_prob = check_fail_prob(fail_prob)
        self.normalize = bool(normalize)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise AbshapeError(f"render_mode is {render_mode!r}; use None or 'rgb_array'")
        self.render_mode = render_mode
        W, H = self.grid.width, self.grid.height
        if self.normalize:
            self.observation_space = spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
        else:
            self.observation_space = spaces.Box(
                np.array([0.0, 0.0, 0.0, -1.0, -1.0], dtype=np.float32),
                np.array([W - 1, H - 1, V_MAX, 1.0, 1.0], dtype=np.float32), dtype=np.float32)
        self.action_space = spaces.Discrete(len(ROBOT_ACTION_NAMES))  # type: ignore[assignment]
        self._cells = self.grid.cell_index.tolist()
        # obs = feature * scale + shift
        if self.normalize:
            self._scale = (2.0 / (W - 1), 2.0 / (H - 1), 2.0 / V_MAX)
            self._shift = (-1.0, -1.0, -1.0)
        else:
            self._scale, self._shift = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
        self._x0, self._y0 = float(self.grid.start[0]), float(self.grid.start[1])
        self._x, self._y, self._k, self._l = self._x0, self._y0, 0, 0
        self._cell = self.grid.start_cell

    # ------------------------------------------------------------------ state
    @property
    def pose(self) -> tuple[float, float, float, float]:
        """(x, y, θ in radians, v)."""
        return (self._x, self._y, math.radians(TURN_DEG * self._k), SPEED_STEP * self._l)

    @property
    def cell(self) -> int:
        """The grid cell index of the current position."""
        return self._cell

    def set_pose(self, x: float, y: float, heading: int = 0, speed_level: int = 0) -> None:
        """Place the robot (for tests and demonstrations).

        Raises:
            AbshapeError: for a position on a wall or out of the map, or bad levels.
        """
        cell = pose_cell(self.grid, x, y)
        if cell < 0:
            raise AbshapeError(f"pose ({x}, {y}) lies on a wall or off the map")
        if not 0 <= heading < N_HEADINGS or not 0 <= speed_level < N_SPEEDS:
            raise AbshapeError(f"heading must be in 0..{N_HEADINGS - 1} (x 40°) and speed_level "
                               f"in 0..{N_SPEEDS - 1} (x 0.2)")
        self._x, self._y, self._k, self._l, self._cell = float(x), float(y), heading, \
            speed_level, cell

    def _obs(self) -> npt.NDArray[np.float32]:
        sx, sy, sv = self._scale
        hx, hy, hv = self._shift
        return np.array([self._x * sx + hx, self._y * sy + hy, SPEED_STEP * self._l * sv + hv,
                         _COS[self._k], _SIN[self._k]], dtype=np.float32)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Start at the map's start cell centre, facing +x, at rest."""
        super().reset(seed=seed)
        self._x, self._y, self._k, self._l = self._x0, self._y0, 0, 0
        self._cell = self.grid.start_cell
        return self._obs(), {"cell_index": self._cell, "interacted": False}

    def step(self, action: int) -> tuple[npt.NDArray[np.float32], SupportsFloat, bool, bool,
                                         dict[str, Any]]:
        """Apply the action (or, w.p. fail_prob, a random one), then move by v along θ."""
        a = int(action)
        if not 0 <= a < 6:
            raise AbshapeError(f"action {action!r} is not one of 0..5 "
                               f"({', '.join(ROBOT_ACTION_NAMES)})")
        rng = self.np_random
        if rng.random() < self.fail_prob:
            a = int(rng.integers(6))
        if a == 0:
            self._k = (self._k + 1) % N_HEADINGS
        elif a == 1:
            self._k = (self._k - 1) % N_HEADINGS
        elif a == 2:
            self._l = min(self._l + 1, N_SPEEDS - 1)
        elif a == 3:
            self._l = max(self._l - 1, 0)
        if self._l:
            v = SPEED_STEP * self._l
            nx = self._x + v * _COS[self._k]
            ny = self._y - v * _SIN[self._k]
            cell = self._cells[math.floor(ny + 0.5)][math.floor(nx + 0.5)]
            if cell < 0:
                self._l = 0
            else:
                self._x, self._y, self._cell = nx, ny, cell
        return self._obs(), 0.0, False, False, {"cell_index": self._cell,
                                                "interacted": a == ROBOT_INTERACT}

    def render(self, cell_px: int = 16) -> npt.NDArray[np.uint8] | None:
        """An RGB image of the map with the robot (a black disc and a white heading tick)."""
        if self.render_mode != "rgb_array":
            return None
        img = grid_rgb(self.grid, cell_px=cell_px)
        h, w = img.shape[:2]
        cx, cy = (self._x + 0.5) * cell_px, (self._y + 0.5) * cell_px
        yy, xx = np.mgrid[0:h, 0:w]
        r = 0.35 * cell_px
        img[(xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= r * r] = (0, 0, 0)
        for t in np.linspace(0.0, r, max(2, cell_px)):
            px = int(cx + t * _COS[self._k])
            py = int(cy - t * _SIN[self._k])
            if 0 <= px < w and 0 <= py < h:
                img[py, px] = (255, 255, 255)
        return img


def _nearest_free_cell(grid: GridMap, x: float, y: float) -> int:
    best = (math.inf, -1)
    for cx in (math.floor(x), math.floor(x) + 1):
        for cy in (math.floor(y), math.floor(y) + 1):
            if 0 <= cx < grid.width and 0 <= cy < grid.height and grid.cell_index[cy, cx] >= 0:
                best = min(best, ((cx - x) ** 2 + (cy - y) ** 2, int(grid.cell_index[cy, cx])))
    if best[1] < 0:
        raise AbshapeError(f"position ({x}, {y}) is not near any free cell")
    return best[1]


def _check_automaton_obs(automaton_obs: str) -> bool:
    if automaton_obs not in ("index", "onehot"):
        raise AbshapeError(f"automaton_obs is {automaton_obs!r}; use 'index' or 'onehot'")
    return automaton_obs == "onehot"


def robot_grid_mapping(grid: GridMap | str = "office", n_q: int = 10, normalize: bool = True,
                       automaton_obs: str = "index") -> FunctionMapping:
    """φ0: a robot-product observation -> the grid-level product state ``cell * n_q + q``.

    The observation is that of the task product (:class:`RobotEnv` features plus q). The cell
    is recomputed from the float32 (and, with ``normalize``, rescaled) x and y, so it can differ
    from the env's exact ``info["cell_index"]`` only within ~1e-5 map units of a cell boundary;
    a position that then rounds onto a wall is given the nearest free cell of the four around
    it. :func:`robot_grid_states` is the same map on a batch of observations.

    Args:
        grid: the map (as the env's).
        n_q: number of automaton states (10 for the office task).
        normalize: whether the observations are normalised (as the env's).
        automaton_obs: ``"index"`` (q is obs[5]) or ``"onehot"`` (obs[5:5 + n_q]).

    Example:
        >>> phi = robot_grid_mapping()
        >>> g = load_map("office")
        >>> obs = np.array([2 * 16.3 / 20 - 1, 2 * 5.6 / 10 - 1, -1, 1, 0, 3], dtype=np.float32)
        >>> divmod(phi(obs), 10) == (int(g.cell_index[6, 16]), 3)
        True
    """
    g = load_map(grid)
    onehot = _check_automaton_obs(automaton_obs)
    W, H = g.width, g.height
    cells = g.cell_index.tolist()
    hx, hy = ((W - 1) / 2.0, (H - 1) / 2.0) if normalize else (1.0, 1.0)
    ox = 1.0 if normalize else 0.0

    def fn(obs: Any) -> int:
        v = obs.tolist() if isinstance(obs, np.ndarray) else list(obs)
        x, y = (v[0] + ox) * hx, (v[1] + ox) * hy
        cx, cy = math.floor(x + 0.5), math.floor(y + 0.5)
        cell = cells[cy][cx] if 0 <= cx < W and 0 <= cy < H else -1
        if cell < 0:
            cell = _nearest_free_cell(g, x, y)
        if onehot:
            block = v[5:5 + n_q]
            q = block.index(max(block))
        else:
            q = round(v[5])
        return int(cell * n_q + q)

    return FunctionMapping(fn, g.n_cells * n_q)


def robot_grid_states(obs: np.ndarray, grid: GridMap | str = "office", n_q: int = 10,
                      normalize: bool = True, automaton_obs: str = "index") -> IntArray:
    """:func:`robot_grid_mapping` on a batch of observations, shape (N, D) -> (N,).

    Example:
        >>> obs = np.array([[0.6, 0.2, -1, 1, 0, 0], [0.6, 0.2, -1, 1, 0, 9]], dtype=np.float32)
        >>> robot_grid_states(obs).tolist() == [robot_grid_mapping()(o) for o in obs]
        True
    """
    g = load_map(grid)
    onehot = _check_automaton_obs(automaton_obs)
    arr = np.asarray(obs, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < (5 + n_q if onehot else 6):
        raise AbshapeError(f"observations have shape {arr.shape}; expected (N, 6) with q at "
                           f"column 5, or (N, {5 + n_q}) with a one-hot q")
    x, y = arr[:, 0], arr[:, 1]
    if normalize:
        x, y = (x + 1.0) * (g.width - 1) / 2.0, (y + 1.0) * (g.height - 1) / 2.0
    cx = np.clip(np.floor(x + 0.5).astype(np.int64), 0, g.width - 1)
    cy = np.clip(np.floor(y + 0.5).astype(np.int64), 0, g.height - 1)
    cell = g.cell_index[cy, cx].copy()
    for i in np.flatnonzero(cell < 0):
        cell[i] = _nearest_free_cell(g, float(x[i]), float(y[i]))
    q = np.argmax(arr[:, 5:5 + n_q], axis=1) if onehot else np.rint(arr[:, 5]).astype(np.int64)
    return np.asarray(cell * n_q + q, dtype=np.int64)
