"""Success-rate curves: the summary of fig6's deep curves and fig6-grid's tabular ones.

Both figures measure a curve by its greedy evaluation success rate (not by episodes to the
optimum: the robot has no exact model), so one record, :class:`SuccessCurveSummary`, and one
builder, :func:`success_summary`, serve the Dueling DQN runs and the tabular runs alike. The
record serialises to the keys ``summary.json`` has always had, in their order (a public
contract); the fields only one kind of run has (``seeds``, ``steps_per_s`` for DQN runs,
``final_exact_return`` for tabular ones) are written only when set.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from abshape.experiments.stats import curve_mean_std

SUCCESS_LEVEL = 0.8
"""The greedy success rate whose first crossing is a run's "steps to success"."""


@dataclass(frozen=True)
class SuccessCurveSummary:
    """One curve of a success-rate figure (fig6, fig6-grid).

    Attributes:
        runs: number of runs.
        final_success_rate: mean over runs of the last evaluation's greedy success rate.
        final_success_rate_per_run: that rate per run.
        steps_to_80pct_success: per run, the env steps of the first evaluation with success
            >= :data:`SUCCESS_LEVEL` (None: never).
        training_success_rate: mean over runs of the fraction of training episodes that reached
            the goal.
        training_success_rate_per_run: that fraction per run.
        final_cumulative_reward: per run, the raw training reward collected by the end.
        curves: the mean/std curves the plot draws (``eval_step``, ``success_mean``... ).
        wall_s: per run, its wall-clock seconds.
        seeds: the runs' seeds (DQN curves; None: not written).
        final_exact_return: per run, the last exact expected return (tabular curves; None: not
            written).
        steps_per_s: per run, its training speed (DQN curves; None: not written).
    """

    runs: int
    final_success_rate: float
    final_success_rate_per_run: list[float]
    steps_to_80pct_success: list[int | None]
    training_success_rate: float
    training_success_rate_per_run: list[float]
    final_cumulative_reward: list[float]
    curves: dict[str, list[Any]]
    wall_s: list[float]
    seeds: list[int] | None = None
    final_exact_return: list[float] | None = None
    steps_per_s: list[float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON object, in ``summary.json``'s key order."""
        order = ("runs", "seeds", "final_success_rate", "final_success_rate_per_run",
                 "final_exact_return", "steps_to_80pct_success", "training_success_rate",
                 "training_success_rate_per_run", "final_cumulative_reward", "curves",
                 "steps_per_s", "wall_s")
        return {k: getattr(self, k) for k in order if getattr(self, k) is not None}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SuccessCurveSummary:
        """Read one curve of such a ``summary.json`` back."""
        return cls(**dict(d))


def steps_to_success(eval_step: np.ndarray, success: np.ndarray,
                     level: float = SUCCESS_LEVEL) -> int | None:
    """The env steps of the first evaluation whose success rate is >= ``level`` (None: never).

    Example:
        >>> steps_to_success(np.array([0, 100, 200]), np.array([0.0, 0.9, 0.5]))
        100
        >>> steps_to_success(np.array([0, 100]), np.array([0.1, 0.7])) is None
        True
    """
    hit = np.flatnonzero(np.asarray(success) >= level)
    return int(eval_step[hit[0]]) if hit.size else None


def success_summary(eval_steps: Sequence[np.ndarray], success: Sequence[np.ndarray],
                    cumulative_reward: np.ndarray, training_rates: list[float],
                    wall_s: list[float], extra_curves: Mapping[str, np.ndarray],
                    **only_some: Any) -> SuccessCurveSummary:
    """Summarise the runs of one curve from their evaluation logs.

    Args:
        eval_steps: per run, the env steps of its evaluations (the first run's are the x axis).
        success: per run, the greedy success rate at each evaluation.
        cumulative_reward: (runs, evaluations): the raw training reward collected by each
            evaluation's step.
        training_rates: per run, the fraction of training episodes that reached the goal.
        wall_s: per run, its wall-clock seconds.
        extra_curves: name -> (runs, evaluations) values whose mean and std the plot draws
            besides success (``return`` for DQN runs, ``exact_return`` for tabular ones).
        **only_some: ``seeds``, ``final_exact_return``, ``steps_per_s`` where the runs have them.

    Example:
        >>> steps = [np.array([0, 10]), np.array([0, 10])]
        >>> s = success_summary(steps, [np.array([0.0, 1.0]), np.array([0.0, 0.5])],
        ...                     np.array([[0.0, 2.0], [0.0, 1.0]]), [0.5, 0.25], [1.0, 1.0], {})
        >>> s.final_success_rate, s.steps_to_80pct_success, s.curves["success_mean"]
        (0.75, [10, None], [0.0, 0.75])
    """
    succ = np.stack(list(success))
    m, s = curve_mean_std(succ)
    curves: dict[str, list[Any]] = {"eval_step": eval_steps[0].tolist(),
                                    "success_mean": m.tolist(), "success_std": s.tolist()}
    for name, values in extra_curves.items():
        em, es = curve_mean_std(np.asarray(values))
        curves[f"{name}_mean"] = em.tolist()
        curves[f"{name}_std"] = es.tolist()
    cm, cs = curve_mean_std(cumulative_reward)
    curves["cumulative_reward_mean"] = cm.tolist()
    curves["cumulative_reward_std"] = cs.tolist()
    finals = [float(row[-1]) for row in success]
    return SuccessCurveSummary(
        runs=len(finals),
        final_success_rate=float(np.mean(finals)),
        final_success_rate_per_run=finals,
        steps_to_80pct_success=[steps_to_success(x, y)
                                for x, y in zip(eval_steps, success, strict=True)],
        training_success_rate=float(np.mean(training_rates)),
        training_success_rate_per_run=list(training_rates),
        final_cumulative_reward=cumulative_reward[:, -1].tolist(),
        curves=curves,
        wall_s=list(wall_s),
        **only_some,
    )
