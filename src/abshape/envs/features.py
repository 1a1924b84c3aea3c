"""State features for function approximation: an index observation shown as a short vector.

Stable-Baselines3 feeds a ``Discrete(n)`` observation to its networks as a one-hot vector of n
columns: 9210 on MiniGrid's DoorKey-8x8. Its first layer then costs most of each gradient step
(PPO ran at 250 steps/s there on one core) and no two states share an input. A model that knows
what its states are made of can do better: :meth:`abshape.envs.minigrid.MiniGridIndex.features`
codes a state as one-hot blocks of its parts (agent x, y, direction, doors, objects), 40 columns
on DoorKey-8x8. :class:`IndexFeatures` shows such a table's row instead of the index.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from abshape.core import AbshapeError

__all__ = ["IndexFeatures", "cell_one_hot", "one_hot"]


def one_hot(values: np.ndarray, n: int) -> np.ndarray:
    """``(len(values), n)`` float32 rows with a 1 at each value; a negative value gives a 0 row.

    Example:
        >>> one_hot(np.array([2, -1, 0]), 3)
        array([[0., 0., 1.],
               [0., 0., 0.],
               [1., 0., 0.]], dtype=float32)
    """
    v = np.asarray(values, dtype=np.int64)
    if v.size and int(v.max()) >= n:
        raise AbshapeError(f"one_hot: value {int(v.max())} is out of range [0, {n})")
    out = np.zeros((v.size, n), dtype=np.float32)
    rows = np.flatnonzero(v >= 0)
    out[rows, v[rows]] = 1.0
    return out


def cell_one_hot(x: np.ndarray, y: np.ndarray, width: int, height: int) -> np.ndarray:
    """Grid cells as two one-hot blocks, x then y: ``(len(x), width + height)``.

    A negative x and y (no cell) give a 0 row.

    Example:
        >>> cell_one_hot(np.array([1, -1]), np.array([0, -1]), 2, 2)
        array([[0., 1., 1., 0.],
               [0., 0., 0., 0.]], dtype=float32)
    """
    return np.concatenate([one_hot(x, width), one_hot(y, height)], axis=1)


class IndexFeatures(gym.ObservationWrapper[np.ndarray, Any, Any]):
    """Observe ``table[s]`` where the env observes the state index ``s``.

    Put it outside the wrappers that read the index (e.g.
    :class:`~abshape.shaping.PotentialShaping`): ``IndexFeatures(PotentialShaping(env, ...),
    table)``. The observation space is a ``Box`` over the table's range.

    Args:
        env: an env with a ``Discrete(n)`` observation space.
        table: ``(n, d)``, one row per state; distinct states should have distinct rows.

    Raises:
        AbshapeError: if the env's observations are not ``Discrete(n)`` for the table's n, or
            the table is not 2-D.

    Example:
        >>> env = IndexFeatures(gym.make("FrozenLake-v1", map_name="4x4"),
        ...                     np.eye(16, dtype=np.float32))
        >>> obs, _ = env.reset(seed=0)
        >>> obs.shape, int(obs.argmax())
        ((16,), 0)
    """

    def __init__(self, env: gym.Env[Any, Any], table: np.ndarray) -> None:
        super().__init__(env)
        space = env.observation_space
        table = np.ascontiguousarray(table, dtype=np.float32)
        if table.ndim != 2:
            raise AbshapeError(f"IndexFeatures: the table must be 2-D (states x features), not "
                               f"of shape {table.shape}")
        if not isinstance(space, gym.spaces.Discrete) or int(space.n) != table.shape[0]:
            raise AbshapeError(f"IndexFeatures: the env observes {space}, not Discrete("
                               f"{table.shape[0]}) state indices for a table of "
                               f"{table.shape[0]} rows")
        self.table = table
        self.observation_space = gym.spaces.Box(float(table.min()), float(table.max()),
                                                (table.shape[1],), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        """The table's row of the state index."""
        return self.table[int(observation)]
