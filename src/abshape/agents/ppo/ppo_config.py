"""PPO's hyperparameters (SB3's defaults) and GAE, without torch.

:class:`PPOConfig`'s defaults are those of ``stable_baselines3.PPO`` 2.x: a rollout of
``n_steps`` per env, ``n_epochs`` passes over it in shuffled minibatches of ``batch_size``, the
clipped surrogate objective (``clip_range``), advantages by GAE(``gae_lambda``) normalised per
minibatch, value loss weight ``vf_coef``, entropy weight ``ent_coef``, gradients clipped to norm
``max_grad_norm``, Adam at a constant ``learning_rate`` (eps 1e-5). :meth:`PPOConfig.sb3_kwargs`
gives the same settings to SB3, so the two learners run one configuration.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from abshape.core import AbshapeError


@dataclass(frozen=True)
class PPOConfig:
    """PPO's settings; the defaults are SB3's (module docstring).

    Attributes:
        learning_rate: Adam's step size (constant).
        n_steps: steps per env in one rollout.
        batch_size: minibatch size.
        n_epochs: passes over each rollout.
        gamma: discount.
        gae_lambda: GAE's λ.
        clip_range: the ratio's clip ε.
        ent_coef: entropy bonus weight.
        vf_coef: value loss weight.
        max_grad_norm: gradient norm clip.
        normalize_advantage: normalise advantages per minibatch.
        hidden: the policy's and the value's hidden layers (tanh; SB3's ``[64, 64]`` each).
        features_dim: the CNN's output features (MiniGrid's docs: 128).

    Example:
        >>> PPOConfig().n_steps, PPOConfig(n_steps=128).sb3_kwargs()["n_steps"]
        (2048, 128)
    """

    learning_rate: float = 3e-4
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    hidden: tuple[int, ...] = (64, 64)
    features_dim: int = 128

    def __post_init__(self) -> None:
        for name in ("n_steps", "batch_size", "n_epochs", "features_dim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise AbshapeError(f"PPOConfig.{name} is {v!r}; give an integer >= 1")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise AbshapeError(f"gamma {self.gamma} / gae_lambda {self.gae_lambda}: give "
                               "gamma in (0, 1] and gae_lambda in [0, 1]")
        if self.learning_rate <= 0 or self.clip_range <= 0:
            raise AbshapeError("learning_rate and clip_range must be > 0")

    def sb3_kwargs(self) -> dict[str, Any]:
        """The same settings as ``stable_baselines3.PPO`` keyword arguments."""
        d = asdict(self)
        del d["hidden"], d["features_dim"]
        return d


def gae(rewards: np.ndarray, values: np.ndarray, starts: np.ndarray, last_values: np.ndarray,
        last_dones: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(λ) advantages and λ-returns of a rollout, as SB3's ``RolloutBuffer`` computes them.

    Args:
        rewards: (T, n) rewards (a truncated step already holds ``+ γ V(terminal obs)``).
        values: (T, n) V(s_t).
        starts: (T, n) 1 where s_t began an episode.
        last_values: (n,) V of the observation after the rollout.
        last_dones: (n,) 1 where the rollout's last step ended an episode.
        gamma: discount.
        lam: GAE's λ.

    Returns:
        (advantages, returns = advantages + values).

    Example:
        One env, one step to a termination: A = r − V.

        >>> a, r = gae(np.array([[1.0]]), np.array([[0.25]]), np.array([[1.0]]),
        ...            np.array([9.0]), np.array([1.0]), 0.9, 0.95)
        >>> float(a[0, 0]), float(r[0, 0])
        (0.75, 1.0)
    """
    T = rewards.shape[0]
    adv = np.zeros_like(rewards)
    last = np.zeros_like(last_values)
    for t in reversed(range(T)):
        if t == T - 1:
            nonterminal, next_v = 1.0 - last_dones, last_values
        else:
            nonterminal, next_v = 1.0 - starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_v * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv, adv + values
