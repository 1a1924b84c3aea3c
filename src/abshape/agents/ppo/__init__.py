"""A lean PPO in PyTorch: SB3's algorithm and defaults, with less overhead per step.

:class:`PPOConfig` needs no torch; the learner (:class:`PPO`), its networks and the MiniGrid CNN
(for SB3 too: :class:`MinigridFeaturesExtractor`) are imported lazily on first use, as
:mod:`abshape.agents.dqn` does.
"""

from __future__ import annotations

import importlib
from typing import Any

from abshape.agents.ppo.ppo_config import PPOConfig, gae

_LAZY = {
    "ActorCritic": "abshape.agents.ppo.network",
    "MinigridCNN": "abshape.agents.ppo.network",
    "PPO": "abshape.agents.ppo.train",
    "VecEnvs": "abshape.agents.ppo.vec",
    "MinigridFeaturesExtractor": "abshape.agents.ppo.sb3_cnn",
}

__all__ = ["PPOConfig", "gae", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
