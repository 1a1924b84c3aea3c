"""Tiny envs with known optimal behaviour, for tests, doctests and benchmarks (no torch needed)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class CorridorEnv(gym.Env[np.ndarray, int]):
    """A corridor of cells 0..length; start at 0, reward 1 and termination on reaching ``length``.

    Actions: 0 left, 1 right. Observation: ``[position, head]`` where ``head`` is a fake
    automaton state (0 in the first half of the corridor, 1 in the second) so the head selection
    of a network can be exercised; the episode truncates after ``time_limit`` steps. The optimal
    policy always moves right and takes ``length`` steps.

    With ``hole=True`` cell -1, left of the start, is a hole: stepping into it terminates with
    reward 0, a failure end (the goal is the only positive reward, so
    :func:`abshape.shaping.failure_by_reward` tells them apart); the observation's position
    then ranges over [-1, length].

    Example:
        >>> env = CorridorEnv(length=3)
        >>> obs, _ = env.reset(seed=0)
        >>> [env.step(1)[1:3] for _ in range(3)]
        [(0.0, False), (0.0, False), (1.0, True)]
        >>> env = CorridorEnv(length=3, hole=True)
        >>> _ = env.reset(seed=0)
        >>> obs, reward, terminated, *_ = env.step(0)
        >>> obs.tolist(), reward, terminated
        ([-1.0, 0.0], 0.0, True)
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, length: int = 6, time_limit: int = 30, hole: bool = False) -> None:
        self.length = int(length)
        self.time_limit = int(time_limit)
        self.hole = bool(hole)
        self.observation_space = gym.spaces.Box(
            np.array([-1.0 if self.hole else 0.0, 0.0], dtype=np.float32),
            np.array([float(self.length), 1.0], dtype=np.float32), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)  # type: ignore[assignment]
        self._pos = 0
        self._t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self._pos, 2 * self._pos >= self.length], dtype=np.float32)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Back to cell 0."""
        super().reset(seed=seed)
        self._pos, self._t = 0, 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move one cell left or right (walls at both ends, or the hole left of the start)."""
        lowest = -1 if self.hole else 0
        self._pos = min(self.length, max(lowest, self._pos + (1 if int(action) == 1 else -1)))
        self._t += 1
        terminated = self._pos in (self.length, -1)
        truncated = not terminated and self._t >= self.time_limit
        return self._obs(), float(self._pos == self.length), terminated, truncated, {}
