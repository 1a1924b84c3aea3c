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
from abshape.shaping.bonus import EndModes, FailureTest, end_mode_code, potential_value
from abshape.shaping.failures import failure_indices


class PotentialShaping(gym.Wrapper[Any, Any, Any, Any]):
    """Reward r + F with F = γ Φ(s') − Φ(s) (Eq. 1); raw reward and potentials go to ``info``.

    Args:
        env: the env to shape.
        potential: Φ, a function of the observation (e.g. ``lambda obs: values[phi(obs)]``), or
            an array with one value per observation of a Discrete observation space.
        gamma: discount of the learner (the bonus must use the learner's γ).
        end_mode: ``"kept"`` (biased, the paper's) or ``"zeroed"`` (return-invariant) potential
            at goal ends: every termination not told apart as a failure (and at truncations,
            unless ``truncation_end_mode`` says otherwise).
        potential_factory: ``potential_factory(env) -> Φ`` (a function of the observation, or
            an array as ``potential``), called after every reset with the wrapped env: Φ per
            episode, for layouts generated anew at each reset; give ``potential=None`` then.
        failure_end_mode: the potential at failure ends (default ``"zeroed"``: dying in a
            valuable state pays nothing for it). Applies only where failures are told apart,
            by ``failure_states`` or ``is_failure``; without either nothing is a failure.
        truncation_end_mode: the potential at truncations (the time limit reached without
            terminating); None (the default) is ``end_mode``.
        failure_states: for a Discrete observation space, the observations a termination
            fails in: a boolean mask with one entry per observation (what
            :func:`abshape.mdp.failure_states` returns for the env's model) or their indices.
        is_failure: ``is_failure(obs, reward, info) -> bool``, asked at every termination
            (:data:`~abshape.shaping.bonus.FailureTest`; e.g.
            :func:`~abshape.shaping.bonus.failure_by_reward`, goals being the only positive
            rewards, or a test of an ``info`` key the env sets).

    Raises:
        AbshapeError: for γ outside [0, 1], an unknown end mode, a potential array that does
            not fit the observation space or holds NaN, not exactly one of ``potential`` and
            ``potential_factory``, both ``failure_states`` and ``is_failure``, or failure
            states that do not fit the observation space.

    Each step's F is :meth:`abshape.shaping.bonus.EndModes.bonus` (:func:`shaping_bonus`, the
    one definition) with the mode of its kind of end, so the shaped discounted return of an
    episode is G + γ^n Φ(s_n)·[its kind of end kept] − Φ(s_0) (Eq. 4).

    ``info`` gains ``raw_reward``, ``potential`` (Φ(s')) and ``shaping_bonus`` (F).

    Example:
        >>> import gymnasium as gym
        >>> env = PotentialShaping(gym.make("FrozenLake-v1", is_slippery=False),
        ...                        potential=np.linspace(0, 1, 16), gamma=0.9)
        >>> _ = env.reset(seed=0)
        >>> _, r, *_, info = env.step(2)   # right: state 0 -> 1
        >>> round(r, 4), info["raw_reward"]
        (0.06, 0.0)

        FrozenLake's holes as failures (zeroed), its goal and time limit kept:

        >>> from abshape.mdp import TabularMDP, failure_states
        >>> lake = gym.make("FrozenLake-v1", is_slippery=False)
        >>> holes = failure_states(TabularMDP.from_gymnasium(lake, 0.9))
        >>> env = PotentialShaping(lake, np.linspace(0, 1, 16), 0.9, failure_states=holes)
        >>> _ = env.reset(seed=0)
        >>> _ = env.step(2); _, r, terminated, *_ = env.step(1)   # 1 -> 5, a hole
        >>> terminated, round(r, 4)                               # F = −Φ(1) = −1/15
        (True, -0.0667)
    """

    def __init__(self, env: gym.Env[Any, Any],
                 potential: Callable[[Any], float] | np.ndarray | None,
                 gamma: float, end_mode: str = "kept", *,
                 potential_factory: Callable[[gym.Env[Any, Any]], Any] | None = None,
                 failure_end_mode: str = "zeroed", truncation_end_mode: str | None = None,
                 failure_states: Any = None, is_failure: FailureTest | None = None) -> None:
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
        self.end_modes = EndModes.of(end_mode, failure_end_mode, truncation_end_mode)
        if failure_states is not None and is_failure is not None:
            raise AbshapeError("give failure_states or is_failure, not both")
        if is_failure is not None and not callable(is_failure):
            raise AbshapeError("is_failure must be a callable (obs, reward, info) -> bool")
        self._is_failure: FailureTest | None = (
            is_failure if failure_states is None
            else _state_failures(self.env.observation_space, failure_states))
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
        """Step and add the shaping bonus of this kind of end (goal, failure, time limit)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi_next = self._phi(obs)
        failure = (bool(terminated) and self._is_failure is not None
                   and bool(self._is_failure(obs, float(reward), info)))
        bonus = self.end_modes.bonus(self._last_potential, phi_next, self.gamma,
                                     bool(terminated), bool(truncated), failure)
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


def _state_failures(space: gym.Space[Any], states: Any) -> FailureTest:
    """A :data:`FailureTest` from failure states: a mask over ``space`` or observation indices."""
    if not isinstance(space, gym.spaces.Discrete):
        raise AbshapeError(
            f"failure_states needs a Discrete observation space, but the env's is {space}; "
            "pass is_failure, a callable (obs, reward, info) -> bool, instead")
    n, start = int(space.n), int(space.start)
    mask = np.zeros(n, dtype=bool)
    mask[list(failure_indices(states, n, start, unit="observations"))] = True
    return lambda obs, reward, info: bool(mask[int(obs) - start])
