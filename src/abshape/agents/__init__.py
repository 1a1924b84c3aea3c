"""Learners: tabular kernels and engine (Q-learning, active-passive, Delayed Q) and Dueling DQN.

- :class:`TabularConfig`: a learner's settings, validated.
- :func:`train_tabular`: compiled whole-run kernels over a :class:`~abshape.mdp.TabularMDP`,
  many seeds on all cores.
- :func:`train_generic`, :func:`run_loop`, :func:`make_learner`: the same rules on any
  Gymnasium env with finite observations.
- :class:`RunResult`: Q tables, evaluation curve, per-episode log; pure-array (de)serialisation.

The DQN learner lives in :mod:`abshape.agents.dqn` (needs torch) and is not imported here.
"""

from abshape.agents.config import ALGORITHMS, TabularConfig
from abshape.agents.engine import check_potential, train_tabular
from abshape.agents.learners import DelayedQLearner, QLearner, make_learner
from abshape.agents.loops import run_loop, train_generic
from abshape.agents.results import RunResult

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
