"""Summaries of a figure, computed from its run files only (the files are the source of truth).

``OUT/FIG/summary.json`` has one top-level key per curve (a public contract: ``q_learning``,
``delayed_q``, ``shaped``... as in the config) and nothing else. Each holds at least ``runs``,
``episodes_to_optimum`` (per run, null where never), ``steps_to_optimum``,
``final_expected_length`` (per run) and ``optimal_expected_length``, plus statistics, the
episode-end semantics of the curve, and the mean curves that the plots draw
(:class:`CurveSummary`).

The success-rate experiments (fig6's Dueling DQN curves and fig6-grid's tabular ones) measure a
curve by its greedy success rate instead: one :class:`SuccessCurveSummary` per curve, the whole
file a :class:`SuccessFigureSummary` (curves, ``verdict``, ``settings``, ``timing``, ``plot``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError
from abshape.experiments import metrics, stats
from abshape.experiments.experiment_config import ExperimentConfig
from abshape.experiments.results import atomic_write_json, load_arrays, meta_from_arrays
from abshape.experiments.stats import curve_mean_std
from abshape.experiments.summary_records import (
    SUCCESS_LEVEL,
    CurveSummary,
    SuccessCurveSummary,
    SuccessFigureSummary,
    SuccessVerdict,
    as_curve_summaries,
)
from abshape.experiments.tasks import RunTask, TaskSpec, ground_model, make_tasks
from abshape.experiments.verdicts import comparisons, evaluate_claims

CURVE_POINTS = 200
"""Points of the episode-axis curves in a summary (the step axis keeps every evaluation)."""


def end_semantics(cfg: Any, shaped: bool) -> str:
    """One sentence on how a curve's learner treats episode ends (for the report).

    The learner's registered wording (:class:`abshape.agents.registry.LearnerSpec`).

    Example:
        >>> from abshape.agents.config import TabularConfig
        >>> end_semantics(TabularConfig("q_learning", total_steps=10, time_limit=5), False)
        'terminated: no bootstrap; truncated (time limit): bootstrap'
    """
    from abshape.agents.registry import learner_spec

    return learner_spec(cfg.algorithm).end_semantics(cfg, shaped)


def _episode_grid_curve(ep: list[np.ndarray], ys: list[np.ndarray],
                        n_points: int = CURVE_POINTS) -> dict[str, list[float | None]]:
    """Mean/std across runs of a step function of training episodes.

    Each run's value at episode e is the value of its last evaluation with ``eval_episode <= e``;
    a run contributes only up to its final episode count, and a grid point is kept only while at
    least half the runs contribute.
    """
    last = np.array([float(e[-1]) for e in ep])
    x_max = float(np.median(last))
    grid = np.unique(np.linspace(0.0, max(x_max, 1.0), n_points).round())
    mat = np.full((len(ep), grid.size), np.nan)
    for r, (e, y) in enumerate(zip(ep, ys, strict=True)):
        idx = np.searchsorted(e, grid, side="right") - 1
        ok = (idx >= 0) & (grid <= e[-1])
        mat[r, ok] = y[idx[ok]]
    mean, std = stats.curve_mean_std(mat)
    return {"episode": grid.tolist(), "mean": _nan_list(mean), "std": _nan_list(std)}


def _nan_list(a: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(v) else float(v) for v in a]


def load_figure_runs(config: ExperimentConfig, fig_dir: Path, tasks: list[RunTask],
                     ) -> dict[str, list[dict[str, np.ndarray]]]:
    """The run files of every task, per curve, checked against the tasks' keys."""
    from abshape.experiments.tasks import run_relpath

    out: dict[str, list[dict[str, np.ndarray]]] = {c: [] for c in config.curve_names}
    for t in tasks:
        path = fig_dir / run_relpath(t.curve, t.index)
        if not path.exists():
            raise AbshapeError(f"{path} is missing; run the sweep first (abshape reproduce)")
        arrays = load_arrays(path)
        if meta_from_arrays(arrays, path).get("key") != t.key:
            raise AbshapeError(f"{path} belongs to another config; rerun the sweep")
        out[t.curve].append(arrays)
    return out


def _curve_summary(config: ExperimentConfig, c: Any, files: list[dict[str, np.ndarray]],
                   tasks: list[RunTask], optimal: float, seed: int) -> CurveSummary:
    """One curve's :class:`CurveSummary` from its run files' arrays."""
    from abshape.agents.results import RunResult

    tol = config.eval_tolerance
    results = [RunResult.from_arrays(a) for a in files]
    per_run = [metrics.RunMetrics.of(r, optimal, tol) for r in results]
    cfg = config.curve_config(c.name)
    e2o = [m.episodes_to_optimum for m in per_run]
    s2o = [m.steps_to_optimum for m in per_run]
    final = [m.final_expected_length for m in per_run]
    steps = results[0].eval_step
    exact = np.stack([r.exact_length for r in results])
    roll = np.stack([r.eval_length for r in results])
    ex_mean, ex_std = stats.curve_mean_std(exact)
    ro_mean, ro_std = stats.curve_mean_std(roll)
    ep = [r.eval_episode.astype(np.float64) for r in results]
    return CurveSummary(
        label=c.label,
        algorithm=cfg.algorithm,
        shaped=c.abstraction is not None,
        abstraction=c.abstraction,
        extra_edges=list(config.abstractions[c.abstraction]) if c.abstraction else [],
        middle=list(c.middle),
        middle_blocks=[config.middle[m].block for m in c.middle],
        potential_max=[float(np.max(a["potential"])) if "potential" in a else None
                       for a in files],
        end_mode=cfg.end_mode,
        active_bootstrap_on_truncation=cfg.active_bootstrap_on_truncation,
        passive_bootstrap_on_truncation=cfg.passive_bootstrap_on_truncation,
        delayed_mask_terminal=cfg.delayed_mask_terminal,
        episode_end_semantics=end_semantics(cfg, c.abstraction is not None),
        agent=cfg.to_dict(),
        runs=len(results),
        n_states=int(results[0].q_passive.shape[0]),
        n_actions=int(results[0].q_passive.shape[1]),
        gamma=config.ground.gamma,
        seeds=[int(t.seed) for t in tasks if t.curve == c.name],
        run_files=[str(t.relpath()) for t in tasks if t.curve == c.name],
        episodes_to_optimum=e2o,
        steps_to_optimum=s2o,
        final_expected_length=final,
        optimal_expected_length=optimal,
        tolerance=tol,
        n_reached=sum(v is not None for v in e2o),
        episodes_to_optimum_iqm=stats.iqm_ci(e2o, seed=seed),
        steps_to_optimum_iqm=stats.iqm_ci(s2o, seed=seed),
        episodes_to_optimum_mean_std=stats.mean_std(e2o),
        final_expected_length_mean_std=stats.mean_std(final),
        final_rollout_length=[m.final_rollout_length for m in per_run],
        auc_expected_length=[m.auc_expected_length for m in per_run],
        auc_expected_length_mean_std=stats.mean_std([m.auc_expected_length
                                                     for m in per_run]),
        training_episodes=[m.training_episodes for m in per_run],
        goal_episodes=[m.goal_episodes for m in per_run],
        final_relative_gap=[m.final_gap for m in per_run],
        first_goal_episode=[m.first_goal_episode for m in per_run],
        returns_before_first_goal_range=[m.returns_before_first_goal_range
                                         for m in per_run],
        curve_steps={
            "eval_step": [int(s) for s in steps],
            "exact_length_mean": _nan_list(ex_mean),
            "exact_length_std": _nan_list(ex_std),
            "rollout_length_mean": _nan_list(ro_mean),
            "rollout_length_std": _nan_list(ro_std),
            "eval_episode_mean": [float(v) for v in np.mean(np.stack(ep), axis=0)],
        },
        curve_episodes={
            "exact_length": _episode_grid_curve(ep, [r.exact_length for r in results]),
            "rollout_length": _episode_grid_curve(ep, [r.eval_length for r in results]),
        },
        returns_before_first_goal=([m.returns_before_first_goal for m in per_run]
                                   if config.plot == "returns_before_goal" else None),
    )


def summarize_figure(config: ExperimentConfig, out: str | Path, runs: int | None = None,
                     seed: int = 0, tasks: list[RunTask] | None = None,
                     ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Compute and write ``summary.json`` and ``analysis.json`` of one figure.

    ``tasks``: the figure's :func:`~abshape.experiments.tasks.make_tasks` with ``runs``, where
    the caller has them already (made here otherwise).

    Returns:
        (summary, analysis).
    """
    fig_dir = Path(out) / config.name
    tasks = make_tasks(config, runs) if tasks is None else tasks
    spec = TaskSpec.from_json(tasks[0].spec)
    optimal = metrics.optimal_expected_length(ground_model(spec), config.ground.time_limit)
    raw = load_figure_runs(config, fig_dir, tasks)
    curves: dict[str, CurveSummary] = {}
    for c in config.curves:
        curves[c.name] = _curve_summary(config, c, raw[c.name], tasks, optimal, seed)
    summary = {k: v.to_dict() for k, v in curves.items()}
    analysis = {
        "figure": config.name,
        "title": config.title,
        "config_hash": config.content_hash(),
        "runs": len(tasks) // len(config.curves),
        "optimal_expected_length": optimal,
        "comparisons": comparisons(curves, seed=seed),
        "claims": evaluate_claims(config, curves),
    }
    atomic_write_json(fig_dir / "summary.json", summary)
    atomic_write_json(fig_dir / "analysis.json", analysis)
    return summary, analysis


# ------------------------------------------------------------------ success-rate experiments
# fig6 (Dueling DQN on the robot) and fig6-grid (tabular) measure a curve by its greedy
# evaluation success rate (the robot has no exact model), so one record and one builder serve
# the deep and the tabular runs alike; the figure's whole summary.json is a
# SuccessFigureSummary.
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


def dqn_success_summary(runs: Sequence[Any], passive: bool = False) -> SuccessCurveSummary:
    """The curve of Dueling DQN runs (:class:`~abshape.agents.dqn.results.DQNRunResult`).

    ``passive``: the passive network's evaluations (``dqn_shaped_passive``). The cumulative
    training reward is the raw reward (the paper's y-axis) collected by each evaluation step.
    """
    success = "eval_success_passive" if passive else "eval_success"
    ret = "eval_return_passive" if passive else "eval_return"
    steps = runs[0].eval_step
    cum = np.stack([np.array([r.episode_return[r.episode_end_step <= x].sum() for x in steps])
                    for r in runs])
    return success_summary(
        [r.eval_step for r in runs], [getattr(r, success) for r in runs], cum,
        [r.training_success_rate() for r in runs], [r.wall_s for r in runs],
        {"return": np.stack([getattr(r, ret) for r in runs])},
        seeds=[r.seed for r in runs], steps_per_s=[r.steps_per_s for r in runs])


def tabular_success_summary(runs: Sequence[Any]) -> SuccessCurveSummary:
    """The curve of tabular runs (:class:`~abshape.agents.results.RunResult`) on a goal task.

    Goal reward 1: the cumulative training reward at step x is the number of successful
    training episodes that ended by x.
    """
    steps = runs[0].eval_step
    ends = [np.cumsum(r.episode_length) for r in runs]
    cum_reward = np.stack([
        np.array([r.episode_terminated[e <= x].sum() for x in steps], dtype=float)
        for r, e in zip(runs, ends, strict=True)])
    train_rate = [float(np.mean(r.episode_terminated)) if r.n_episodes else float("nan")
                  for r in runs]
    return success_summary(
        [r.eval_step for r in runs], [r.eval_success for r in runs], cum_reward, train_rate,
        [r.wall_s for r in runs], {"exact_return": np.stack([r.exact_return for r in runs])},
        final_exact_return=[float(r.exact_return[-1]) for r in runs])


__all__ = ["CURVE_POINTS", "SUCCESS_LEVEL", "CurveSummary", "SuccessCurveSummary",
           "SuccessFigureSummary", "SuccessVerdict", "as_curve_summaries", "dqn_success_summary",
           "end_semantics", "load_figure_runs", "steps_to_success", "success_summary",
           "summarize_figure", "tabular_success_summary"]
