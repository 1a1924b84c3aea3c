"""Exact tabular models and their solvers."""

from abshape.mdp.solvers import (
    Solution,
    as_stochastic,
    expected_steps,
    finite_horizon_evaluation,
    greedy_policy,
    policy_evaluation,
    q_from_values,
    value_iteration,
)
from abshape.mdp.tabular import TabularMDP, failure_states, goal_entries

__all__ = [
    "Solution",
    "TabularMDP",
    "as_stochastic",
    "expected_steps",
    "failure_states",
    "finite_horizon_evaluation",
    "goal_entries",
    "greedy_policy",
    "policy_evaluation",
    "q_from_values",
    "value_iteration",
]
