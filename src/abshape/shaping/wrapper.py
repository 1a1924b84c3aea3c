"""A Gymnasium wrapper that applies the biased shaping to any env, for third-party learners.

abshape's own learners apply the bonus internally (the loop keeps seeing raw rewards); this
wrapper is for learners that only see ``env.step``'s reward, such as Stable-Baselines3's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from abshape.core import AbshapeError, check_finite
from abshape.shaping.bonus import end_mode_code, potential_value, shaping_bonus


class PotentialShaping(gym.Wrapper[Any, Any, Any, Any]):
    """Reward r + F with F = γ Φ(s') − Φ(s) (Eq. 1); raw reward and potentials go to ``info``.

    Args:
        env: the env to shape.
        potential: Φ, a function of the observation (e.g. ``lambda obs: values[phi(obs)]``), or
            an array with one value per observation of a Discrete observation space.
        gamma: discount of the learner (the bonus must use the learner's γ).
        end_mode: ``"kept"`` (biased, the paper's) or ``"zeroed"`` (return-invariant) potential
            at episode ends, terminated or truncated alike.

    Raises:
        AbshapeError: for γ outside [0, 1], an unknown end mode, or a potential array that does
            not fit the observation space or holds NaN.

    ``info`` gains ``raw_reward``, ``potential`` (Φ(s')) and ``shaping_bonus`` (F).

    Example:
        >>> import gymnasium as gym
        >>> env = PotentialShaping(gym.make("FrozenLake-v1", is_slippery=False),
        ...                        potential=np.linspace(0, 1, 16), gamma=0.9)
        >>> _ = env.reset(seed=0)
        >>> _, r, *_, info = env.step(2)   # right: state 0 -> 1
        >>> round(r, 4), info["raw_reward"]
        (0.06, 0.0)
    """

    def __init__(self, env: gym.Env[Any, Any], potential: Callable[[Any], float] | np.ndarray,
                 gamma: float, end_mode: str = "kept") -> None:
        super().__init__(env)
        if not 0.0 <= gamma <= 1.0:
            raise AbshapeError(f"gamma is {gamma}; it must be in [0, 1]")
        if callable(potential):
            self._potential: Callable[[Any], float] = potential
        else:
            self._potential = _table_potential(env.observation_space, potential)
        self.gamma = float(gamma)
        self.end_mode = end_mode_code(end_mode)
        self._last_potential = 0.0

    def _phi(self, obs: Any) -> float:
        return potential_value(self._potential, obs)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset and remember Φ(s_0)."""
        obs, info = self.env.reset(**kwargs)
        self._last_potential = self._phi(obs)
        info["potential"] = self._last_potential
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and add the shaping bonus to the reward."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi_next = self._phi(obs)
        bonus = shaping_bonus(self._last_potential, phi_next, self.gamma,
                              bool(terminated or truncated), self.end_mode)
        self._last_potential = phi_next
        info = dict(info, raw_reward=float(reward), potential=phi_next, shaping_bonus=bonus)
        return obs, float(reward) + bonus, terminated, truncated, info


def _table_potential(space: gym.Space[Any], potential: Any) -> Callable[[Any], float]:
    """Φ as a lookup in an array with one finite value per observation of ``space``."""
    try:
        table = np.asarray(potential, dtype=np.float64)
    except (TypeError, ValueError):
        raise AbshapeError(
            "potential must be a callable of the observation or an array of numbers, got "
            f"{type(potential).__name__}") from None
    if not isinstance(space, gym.spaces.Discrete):
        raise AbshapeError(
            f"a potential array needs a Discrete observation space, but the env's is {space}; "
            "pass a callable of the observation instead")
    n, start = int(space.n), int(space.start)
    if table.shape != (n,):
        raise AbshapeError(
            f"the potential array has shape {table.shape}, but the env has {n} observations: "
            f"give one value per observation, shape ({n},)")
    check_finite("potential", table)
    return lambda obs: float(table[int(obs) - start])
