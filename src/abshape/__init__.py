"""abshape: reward shaping from a hierarchy of abstract MDPs.

Implements Cipollone, De Giacomo, Favorito, Iocchi and Patrizi, "Exploiting Multiple Levels of
Abstractions in Episodic RL via Reward Shaping": the biased MDP (Def. 1, Eq. 3), active-passive
learning (Prop. 1), and the abstraction-quality quantities of Def. 3, Assumption 5 and Theorem 1.
"""

from abshape._registration import register_when_gymnasium_loads as _register_envs
from abshape.core import AbshapeError, Transition

__all__ = ["AbshapeError", "Transition", "__version__"]
__version__ = "0.1.0"

# The Gymnasium ids (abshape/Rooms8-v0, ...): registered by entry-point strings, so that
# gym.make works after any abshape import; no env module is imported until an env is made, and
# Gymnasium itself is not imported here (the ids are registered when it is).
_register_envs()
