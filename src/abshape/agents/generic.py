"""The generic path: the same update rules, driven from Python on any Gymnasium env.

This module re-exports the two halves it used to hold (import paths are kept):

- :mod:`abshape.agents.learners`: the learners, two methods each (bsuite's shape):
  ``act(obs, explore) -> int`` and ``update(transition) -> None``, on the numba functions of
  :mod:`abshape.agents.kernels` (the very ones the compiled engine runs);
- :mod:`abshape.agents.loops`: :func:`run_loop`, the one interaction loop, a generator of
  :class:`~abshape.core.Transition` (DQN Zoo's shape), and :func:`train_generic`, which adds the
  per-episode log and periodic evaluation and returns the same
  :class:`~abshape.agents.results.RunResult` as the engine.

Observations must be state indices (a ``Discrete`` observation space), or be mapped to them by
an ``obs_index`` adapter. The potential is an array over state indices or any callable of the
raw observation.
"""

from __future__ import annotations

from abshape.agents.learners import (
    DelayedQLearner,
    FusedQ,
    Learner,
    ObsIndex,
    PotentialFn,
    QLearner,
    make_learner,
)
from abshape.agents.loops import run_loop, train_generic

__all__ = [
    "DelayedQLearner",
    "FusedQ",
    "Learner",
    "ObsIndex",
    "PotentialFn",
    "QLearner",
    "make_learner",
    "run_loop",
    "train_generic",
]
