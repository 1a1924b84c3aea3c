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
        potential_factory: ``potential_factory(env) -> Φ`` (a function of the observation, or
            an array as ``potential``), called after every reset with the wrapped env: Φ per
            episode, for layouts generated anew at each reset; give ``potential=None`` then.

    Raises:
        AbshapeError: for γ outside [0, 1], an unknown end mode, a potential array that does
            not fit the observation space or holds NaN, or not exactly one of ``potential`` and
            ``potential_factory``.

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

    def __init__(self, env: gym.Env[Any, Any],
                 potential: Callable[[Any], float] | np.ndarray | None,
                 gamma: float, end_mode: str = "kept", *,
                 potential_factory: Callable[[gym.Env[Any, Any]], Any] | None = None) -> None:
        super().__init__(env)
        if not 0.0 <= gamma <= 1.0:
            raise AbshapeError(f"gamma is {gamma}; it must be in [0, 1]")
        if (potential is None) == (potential_factory is None):
            raise AbshapeError("give potential or potential_factory (with potential=None), "
                               "exactly one")
        if potential_factory is not None and not callable(potential_factory):
            raise AbshapeError("potential_factory must be a callable of the env returning Φ")
        self._factory = potential_factory
        self._potential: Callable[[Any], float] = _no_potential
        if potential is not None:
            self._potential = self._as_potential(potential)
        self.gamma = float(gamma)
        self.end_mode = end_mode_code(end_mode)
        self._last_potential = 0.0

    def _as_potential(self, potential: Any) -> Callable[[Any], float]:
        if callable(potential):
            return potential
        return _table_potential(self.env.observation_space, potential)

    def _phi(self, obs: Any) -> float:
        return potential_value(self._potential, obs)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset (and build this episode's Φ, with a ``potential_factory``); remember Φ(s_0)."""
        obs, info = self.env.reset(**kwargs)
        if self._factory is not None:
            self._potential = self._as_potential(self._factory(self.env))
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


def _no_potential(obs: Any) -> float:
    """Φ before the first reset of a wrapper with a ``potential_factory``."""
    raise AbshapeError("PotentialShaping with a potential_factory: call reset() first")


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
