"""Per-run metrics: time to the optimum, area under the curve, returns before the first goal.

Definitions (the report states them too):

- **optimum**: the exact expected episode length E[min(τ, T)] from the initial distribution of
  the optimal policy of the ground MDP (value iteration, uniform among tied best actions, then
  :func:`~abshape.mdp.finite_horizon_evaluation` with the time limit T).
- **at the optimum** at an evaluation point: the exact expected length of the evaluated greedy
  policy lies within ``tol`` (relative, 5%) of the optimum.
- **episodes_to_optimum / steps_to_optimum**: the training episodes completed / env steps at the
  first evaluation point from which the run stays at the optimum up to the end of training
  (None if the last evaluation is not at the optimum).
- **auc**: the mean exact expected length over the run, the trapezoid area under the curve of
  exact length against env steps divided by the steps (lower is better; the optimum is a floor).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from abshape.core import TIE_TOL as CORE_TIE_TOL
from abshape.core import AbshapeError, FloatArray
from abshape.mdp import TabularMDP, finite_horizon_evaluation, greedy_policy, value_iteration

TIE_TOL = CORE_TIE_TOL
"""Actions whose Q* is within this of the best count as tied (uniform among them): the one
constant, :data:`abshape.core.TIE_TOL`."""


def optimal_expected_length(mdp: TabularMDP, time_limit: int) -> float:
    """E[min(τ, T)] from the initial distribution under the optimal policy of ``mdp``.

    Example:
        A chain 0 → 1 → 2 (goal): the optimal policy needs 2 steps; with T = 1 it is cut at 1.

        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True)],
        ...     initial=[1, 0, 0], gamma=0.9)
        >>> optimal_expected_length(m, 50), optimal_expected_length(m, 1)
        (2.0, 1.0)
    """
    if time_limit < 1:
        raise AbshapeError(f"time_limit is {time_limit}; it must be >= 1")
    q = value_iteration(mdp).q_values
    _, length = finite_horizon_evaluation(mdp, greedy_policy(q, TIE_TOL), time_limit)
    return float(np.dot(mdp.initial, length))


def first_stable_index(lengths: np.ndarray, optimal: float, tol: float = 0.05) -> int | None:
    """First index from which every length is within ``tol`` (relative) of ``optimal``.

    Example:
        >>> first_stable_index(np.array([50.0, 11.2, 30.0, 11.4, 11.0]), 11.0)
        3
        >>> first_stable_index(np.array([11.0, 20.0]), 11.0) is None
        True
    """
    arr = np.asarray(lengths, dtype=np.float64)
    if arr.ndim != 1:
        raise AbshapeError(f"lengths must be 1-D, got shape {arr.shape}")
    if not optimal > 0:
        raise AbshapeError(f"optimal length is {optimal}; it must be > 0")
    ok = np.abs(arr - optimal) <= tol * optimal
    if arr.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return 0 if bad.size == 0 else int(bad[-1]) + 1


def episodes_to_optimum(run: Any, optimal_length: float, tol: float = 0.05) -> int | None:
    """Training episodes completed at the first evaluation from which the run stays optimal.

    ``run`` is a :class:`~abshape.agents.results.RunResult` (``exact_length``, ``eval_episode``).
    """
    i = first_stable_index(run.exact_length, optimal_length, tol)
    return None if i is None else int(run.eval_episode[i])


def steps_to_optimum(run: Any, optimal_length: float, tol: float = 0.05) -> int | None:
    """Env steps at the first evaluation from which the run stays optimal (see above)."""
    i = first_stable_index(run.exact_length, optimal_length, tol)
    return None if i is None else int(run.eval_step[i])


def area_under_curve(steps: np.ndarray, lengths: np.ndarray) -> float:
    """Mean of ``lengths`` over env steps (trapezoid rule), i.e. normalised area under the curve.

    Example:
        >>> area_under_curve(np.array([0, 10, 20]), np.array([50.0, 10.0, 10.0]))
        20.0
    """
    x = np.asarray(steps, dtype=np.float64)
    y = np.asarray(lengths, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1 or x.size < 1:
        raise AbshapeError(f"steps and lengths must be equal-length 1-D arrays, got {x.shape}, "
                           f"{y.shape}")
    if x.size == 1 or x[-1] == x[0]:
        return float(y[0])
    return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def first_goal_episode(terminated: np.ndarray) -> int | None:
    """Index of the first training episode that terminated (reached the goal), or None.

    Example:
        >>> first_goal_episode(np.array([False, False, True, True]))
        2
    """
    hits = np.flatnonzero(np.asarray(terminated, dtype=bool))
    return int(hits[0]) if hits.size else None


def returns_before_first_goal(run: Any) -> FloatArray:
    """Shaped training returns (discounted) of the episodes before the first goal (Fig. 4b).

    All episodes if the goal was never reached.
    """
    k = first_goal_episode(run.episode_terminated)
    shaped = np.asarray(run.episode_shaped_return, dtype=np.float64)
    return shaped.copy() if k is None else shaped[:k].copy()


@dataclass(frozen=True)
class RunMetrics:
    """The per-run metrics (the definitions above), between the run files and the summary.

    Attributes:
        seed: the run's seed.
        episodes_to_optimum: training episodes at the first evaluation from which the run stays
            at the optimum (None: not at the end).
        steps_to_optimum: env steps at that evaluation (None: not at the end).
        final_expected_length: the last evaluation's exact expected length.
        final_rollout_length: the last evaluation's mean rollout length.
        final_expected_return: the last evaluation's exact expected return.
        auc_expected_length: the mean exact expected length over the run (:func:`area_under_curve`).
        training_episodes: training episodes completed.
        goal_episodes: training episodes that reached the goal.
        final_gap: final expected length relative to the optimum, minus 1.
        first_goal_episode: the first training episode that reached the goal (None: never).
        returns_before_first_goal: the shaped returns of the episodes before it.
    """

    seed: int
    episodes_to_optimum: int | None
    steps_to_optimum: int | None
    final_expected_length: float
    final_rollout_length: float
    final_expected_return: float
    auc_expected_length: float
    training_episodes: int
    goal_episodes: int
    final_gap: float
    first_goal_episode: int | None
    returns_before_first_goal: list[float]

    @classmethod
    def of(cls, run: Any, optimal_length: float, tol: float = 0.05) -> RunMetrics:
        """Measure one :class:`~abshape.agents.results.RunResult` against the optimum."""
        i = first_stable_index(run.exact_length, optimal_length, tol)
        before = returns_before_first_goal(run)
        return cls(
            seed=int(run.seed),
            episodes_to_optimum=None if i is None else int(run.eval_episode[i]),
            steps_to_optimum=None if i is None else int(run.eval_step[i]),
            final_expected_length=float(run.exact_length[-1]),
            final_rollout_length=float(run.eval_length[-1]),
            final_expected_return=float(run.exact_return[-1]),
            auc_expected_length=area_under_curve(run.eval_step, run.exact_length),
            training_episodes=len(run.episode_length),
            goal_episodes=int(np.count_nonzero(run.episode_terminated)),
            final_gap=float(run.exact_length[-1] / optimal_length - 1.0),
            first_goal_episode=first_goal_episode(run.episode_terminated),
            returns_before_first_goal=[float(x) for x in before],
        )

    @property
    def returns_before_first_goal_range(self) -> float | None:
        """The span (max - min) of the returns before the first goal; None without any."""
        r = self.returns_before_first_goal
        return (max(r) - min(r)) if r else None

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dict (field order)."""
        return dataclasses.asdict(self)


def run_metrics(run: Any, optimal_length: float, tol: float = 0.05) -> dict[str, Any]:
    """The per-run metrics as a JSON-ready dict (:meth:`RunMetrics.to_dict`)."""
    return RunMetrics.of(run, optimal_length, tol).to_dict()
