"""Top-down training across a hierarchy of abstractions M_n, ..., M_0 (the paper's "Framework").

Levels are listed from the most abstract to the ground. Level k is trained on its biased MDP
(Def. 1) with potential Φ_k = V_{k-1} ∘ φ_k (Eq. 3), where V_{k-1} = max_a of the passive table
learnt at the level above (the paper's method) or, optionally, V* by value iteration on the level
above's model. Seeds stay independent: seed i of level k uses seed i of level k-1.
"""

from abshape.hierarchy.core import (
    HierarchyResult,
    Level,
    derive_seed,
    level_potentials,
    train_abstract_level,
    train_hierarchy,
)

__all__ = ["HierarchyResult", "Level", "derive_seed", "level_potentials",
           "train_abstract_level", "train_hierarchy"]
