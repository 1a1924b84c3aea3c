"""Dueling DQN in PyTorch with one head per automaton state, optionally active-passive.

The optional extra ``abshape[deep]`` (``torch==2.13.0``). :class:`DQNConfig` and the test envs
need no torch; everything else is imported lazily on first use, so ``import
abshape.agents.dqn`` works without torch and only the learner needs it.
"""

from __future__ import annotations

import importlib
from typing import Any

from abshape.agents.dqn.dqn_config import DQNConfig

_LAZY = {
    "DuelingNetwork": "abshape.agents.dqn.network",
    "dueling_matrix": "abshape.agents.dqn.network",
    "select_heads": "abshape.agents.dqn.network",
    "DQNAgent": "abshape.agents.dqn.agent",
    "ObsEncoder": "abshape.agents.dqn.agent",
    "ReplayBuffer": "abshape.agents.dqn.agent",
    "double_q_targets": "abshape.agents.dqn.agent",
    "DQNRunResult": "abshape.agents.dqn.results",
    "train_dqn": "abshape.agents.dqn.train",
    "evaluate_greedy": "abshape.agents.dqn.train",
    "derive_seed": "abshape.agents.dqn.results",
    "save_checkpoint": "abshape.agents.dqn.checkpoint",
    "load_checkpoint": "abshape.agents.dqn.checkpoint",
    "tensorboard_logger": "abshape.agents.dqn.checkpoint",
    "CorridorEnv": "abshape.agents.dqn.testing",
    "set_torch_threads": "abshape.agents.dqn.threads",
}

__all__ = ["DQNConfig", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
