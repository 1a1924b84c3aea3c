"""abshape: reward shaping from a hierarchy of abstract MDPs.

Implements Cipollone, De Giacomo, Favorito, Iocchi and Patrizi, "Exploiting Multiple Levels of
Abstractions in Episodic RL via Reward Shaping": the biased MDP (Def. 1, Eq. 3), active-passive
learning (Prop. 1), and the abstraction-quality quantities of Def. 3, Assumption 5 and Theorem 1.
"""

from abshape.core import AbshapeError, Transition

__all__ = ["AbshapeError", "Transition", "__version__"]
__version__ = "0.1.0"
