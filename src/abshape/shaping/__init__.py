"""Potential-based shaping from abstract values: Φ = V_{i+1} ∘ φ_i (Eq. 3), F (Eq. 1)."""

from abshape.shaping.bonus import (
    KEPT,
    ZEROED,
    EndMode,
    end_mode_code,
    potential_value,
    shaping_bonus,
)
from abshape.shaping.mapping import (
    FunctionMapping,
    GoalConsistency,
    Mapping,
    TabularMapping,
    goal_consistency,
)
from abshape.shaping.wrapper import PotentialShaping

__all__ = [
    "KEPT",
    "ZEROED",
    "EndMode",
    "FunctionMapping",
    "GoalConsistency",
    "Mapping",
    "PotentialShaping",
    "TabularMapping",
    "end_mode_code",
    "goal_consistency",
    "potential_value",
    "shaping_bonus",
]
