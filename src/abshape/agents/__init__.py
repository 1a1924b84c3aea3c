"""Learners: tabular kernels and engine (Q-learning, active-passive, Delayed Q) and Dueling DQN.

- :class:`TabularConfig`: a learner's settings, validated.
- :func:`train_tabular`: compiled whole-run kernels over a :class:`~abshape.mdp.TabularMDP`,
  many seeds on all cores.
- :func:`train_generic`, :func:`run_loop`, :func:`make_learner`: the same rules on any
  Gymnasium env with finite observations.
- :class:`RunResult`: Q tables, evaluation curve, per-episode log; pure-array (de)serialisation.

The DQN learner lives in :mod:`abshape.agents.dqn` (needs torch) and is not imported here.
The names below are imported from their modules on first use, so that reading a config
(:mod:`abshape.agents.config`) does not import numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from abshape.core import lazy_exports

if TYPE_CHECKING:
    from abshape.agents.config import ALGORITHMS, TabularConfig
    from abshape.agents.engine import check_potential, train_tabular
    from abshape.agents.learners import DelayedQLearner, QLearner, make_learner
    from abshape.agents.loops import run_loop, train_generic
    from abshape.agents.results import RunResult

_MODULES = {
    "abshape.agents.config": ("ALGORITHMS", "TabularConfig"),
    "abshape.agents.engine": ("check_potential", "train_tabular"),
    "abshape.agents.learners": ("DelayedQLearner", "QLearner", "make_learner"),
    "abshape.agents.loops": ("run_loop", "train_generic"),
    "abshape.agents.results": ("RunResult",),
}
__getattr__ = lazy_exports(__name__, _MODULES)

__all__ = [
    "ALGORITHMS",
    "DelayedQLearner",
    "QLearner",
    "RunResult",
    "TabularConfig",
    "check_potential",
    "make_learner",
    "run_loop",
    "train_generic",
    "train_tabular",
]
