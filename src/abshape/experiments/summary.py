"""Summaries of a figure, computed from its run files only (the files are the source of truth).

``OUT/FIG/summary.json`` has one top-level key per curve (a public contract: ``q_learning``,
``delayed_q``, ``shaped``... as in the config) and nothing else. Each holds at least ``runs``,
``episodes_to_optimum`` (per run, null where never), ``steps_to_optimum``,
``final_expected_length`` (per run) and ``optimal_expected_length``, plus statistics, the
episode-end semantics of the curve, and the mean curves that the plots draw.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError
from abshape.experiments import metrics, stats
from abshape.experiments.config import ExperimentConfig
from abshape.experiments.results import atomic_write_json, load_arrays, meta_from_arrays
from abshape.experiments.tasks import RunTask, TaskSpec, ground_model, make_tasks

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


@dataclass(frozen=True)
class CurveSummary:
    """One curve of ``summary.json``: what the verdicts, the report and the plots read.

    The fields are the JSON keys, in their order (a public contract: none is ever renamed);
    :meth:`to_dict` writes them, :meth:`from_dict` reads a summary back. Per-run lists hold one
    entry per run, in seed order; ``None`` stands for "never" (not at the optimum at the end,
    no goal reached). ``returns_before_first_goal`` is written only for the figures that plot
    it (``plot: "returns_before_goal"``).
    """

    label: str
    algorithm: str
    shaped: bool
    abstraction: str | None
    extra_edges: list[str]
    middle: list[str]
    middle_blocks: list[int]
    potential_max: list[float | None]
    end_mode: str
    active_bootstrap_on_truncation: bool
    passive_bootstrap_on_truncation: bool
    delayed_mask_terminal: bool
    episode_end_semantics: str
    agent: dict[str, Any]
    runs: int
    n_states: int
    n_actions: int
    gamma: float
    seeds: list[int]
    run_files: list[str]
    episodes_to_optimum: list[int | None]
    steps_to_optimum: list[int | None]
    final_expected_length: list[float]
    optimal_expected_length: float
    tolerance: float
    n_reached: int
    episodes_to_optimum_iqm: dict[str, Any]
    steps_to_optimum_iqm: dict[str, Any]
    episodes_to_optimum_mean_std: dict[str, Any]
    final_expected_length_mean_std: dict[str, Any]
    final_rollout_length: list[float]
    auc_expected_length: list[float]
    auc_expected_length_mean_std: dict[str, Any]
    training_episodes: list[int]
    goal_episodes: list[int]
    final_relative_gap: list[float]
    first_goal_episode: list[int | None]
    returns_before_first_goal_range: list[float | None]
    curve_steps: dict[str, Any]
    curve_episodes: dict[str, Any]
    returns_before_first_goal: list[list[float]] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``summary.json`` (``returns_before_first_goal`` only when set)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if out["returns_before_first_goal"] is None:
            del out["returns_before_first_goal"]
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CurveSummary:
        """Read one curve of a ``summary.json`` back.

        Raises:
            AbshapeError: naming the missing or unknown keys.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        missing = sorted(names - set(d) - {"returns_before_first_goal"})
        unknown = sorted(set(d) - names)
        if missing or unknown:
            raise AbshapeError(f"not a curve summary: missing keys {missing}, unknown {unknown}; "
                               "recompute it with abshape reproduce")
        return cls(**dict(d))

    @property
    def reached_fraction(self) -> float:
        """The fraction of runs that end at the optimum."""
        return self.n_reached / self.runs


def as_curve_summaries(summary: Mapping[str, CurveSummary | Mapping[str, Any]]
                       ) -> dict[str, CurveSummary]:
    """A figure's summary (``summary.json``'s dict or typed) as :class:`CurveSummary` per curve."""
    return {k: v if isinstance(v, CurveSummary) else CurveSummary.from_dict(v)
            for k, v in summary.items()}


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


def summarize_figure(config: ExperimentConfig, out: str | Path, runs: int | None = None,
                     seed: int = 0) -> tuple[dict[str, Any], dict[str, Any]]:
    """Compute and write ``summary.json`` and ``analysis.json`` of one figure.

    Returns:
        (summary, analysis).
    """
    from abshape.agents.results import RunResult
    from abshape.experiments.verdicts import comparisons, evaluate_claims

    fig_dir = Path(out) / config.name
    tasks = make_tasks(config, runs)
    spec = TaskSpec.from_json(tasks[0].spec)
    optimal = metrics.optimal_expected_length(ground_model(spec), config.ground.time_limit)
    raw = load_figure_runs(config, fig_dir, tasks)
    tol = config.eval_tolerance
    curves: dict[str, CurveSummary] = {}
    for c in config.curves:
        files = raw[c.name]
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
        curves[c.name] = CurveSummary(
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
