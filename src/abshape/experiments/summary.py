"""Summaries of a figure, computed from its run files only (the files are the source of truth).

``OUT/FIG/summary.json`` has one top-level key per curve (a public contract: ``q_learning``,
``delayed_q``, ``shaped``... as in the config) and nothing else. Each holds at least ``runs``,
``episodes_to_optimum`` (per run, null where never), ``steps_to_optimum``,
``final_expected_length`` (per run) and ``optimal_expected_length``, plus statistics, the
episode-end semantics of the curve, and the mean curves that the plots draw.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError
from abshape.experiments import metrics, stats
from abshape.experiments.config import ExperimentConfig
from abshape.experiments.results import atomic_write_json, load_arrays, meta_from_arrays
from abshape.experiments.tasks import RunTask, ground_model, make_tasks

CURVE_POINTS = 200
"""Points of the episode-axis curves in a summary (the step axis keeps every evaluation)."""


def end_semantics(cfg: Any, shaped: bool) -> str:
    """One sentence on how a curve's learner treats episode ends (for the report).

    Example:
        >>> from abshape.agents.config import TabularConfig
        >>> end_semantics(TabularConfig("q_learning", total_steps=10, time_limit=5), False)
        'terminated: no bootstrap; truncated (time limit): bootstrap'
    """
    boot = "bootstrap" if cfg.passive_bootstrap_on_truncation else "no bootstrap"
    if cfg.algorithm == "active_passive":
        active = "bootstrap" if cfg.active_bootstrap_on_truncation else "no bootstrap"
        pot = ("last potential kept (biased)" if cfg.end_mode == "kept"
               else "last potential zeroed (return-invariant)")
        text = (f"terminated: no bootstrap; truncated: passive {boot}, active {active}; "
                f"shaping at every episode end: {pot}")
        return text if shaped else text + " (no potential given: zero shaping)"
    text = f"terminated: no bootstrap; truncated (time limit): {boot}"
    if cfg.algorithm == "delayed_q":
        goal = ("goal masked (worth 0, Strehl)" if cfg.delayed_mask_terminal
                else "goal unmasked (bootstraps from its optimistic 1/(1-γ), the authors' code)")
        text += f"; {goal}"
    return text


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
    spec = json.loads(tasks[0].spec)
    optimal = metrics.optimal_expected_length(ground_model(spec), config.ground.time_limit)
    raw = load_figure_runs(config, fig_dir, tasks)
    tol = config.eval_tolerance
    summary: dict[str, Any] = {}
    for c in config.curves:
        files = raw[c.name]
        results = [RunResult.from_arrays(a) for a in files]
        per_run = [metrics.run_metrics(r, optimal, tol) for r in results]
        cfg = config.curve_config(c.name)
        e2o = [m["episodes_to_optimum"] for m in per_run]
        s2o = [m["steps_to_optimum"] for m in per_run]
        final = [m["final_expected_length"] for m in per_run]
        steps = results[0].eval_step
        exact = np.stack([r.exact_length for r in results])
        roll = np.stack([r.eval_length for r in results])
        ex_mean, ex_std = stats.curve_mean_std(exact)
        ro_mean, ro_std = stats.curve_mean_std(roll)
        ep = [r.eval_episode.astype(np.float64) for r in results]
        entry: dict[str, Any] = {
            "label": c.label,
            "algorithm": cfg.algorithm,
            "shaped": c.abstraction is not None,
            "abstraction": c.abstraction,
            "extra_edges": list(config.abstractions[c.abstraction]) if c.abstraction else [],
            "middle": list(c.middle),
            "middle_blocks": [config.middle[m].block for m in c.middle],
            "potential_max": [float(np.max(a["potential"])) if "potential" in a else None
                              for a in files],
            "end_mode": cfg.end_mode,
            "active_bootstrap_on_truncation": cfg.active_bootstrap_on_truncation,
            "passive_bootstrap_on_truncation": cfg.passive_bootstrap_on_truncation,
            "delayed_mask_terminal": cfg.delayed_mask_terminal,
            "episode_end_semantics": end_semantics(cfg, c.abstraction is not None),
            "agent": cfg.to_dict(),
            "runs": len(results),
            "n_states": int(results[0].q_passive.shape[0]),
            "n_actions": int(results[0].q_passive.shape[1]),
            "gamma": config.ground.gamma,
            "seeds": [int(t.seed) for t in tasks if t.curve == c.name],
            "run_files": [str(t.relpath()) for t in tasks if t.curve == c.name],
            "episodes_to_optimum": e2o,
            "steps_to_optimum": s2o,
            "final_expected_length": final,
            "optimal_expected_length": optimal,
            "tolerance": tol,
            "n_reached": sum(v is not None for v in e2o),
            "episodes_to_optimum_iqm": stats.iqm_ci(e2o, seed=seed),
            "steps_to_optimum_iqm": stats.iqm_ci(s2o, seed=seed),
            "episodes_to_optimum_mean_std": stats.mean_std(e2o),
            "final_expected_length_mean_std": stats.mean_std(final),
            "final_rollout_length": [m["final_rollout_length"] for m in per_run],
            "auc_expected_length": [m["auc_expected_length"] for m in per_run],
            "auc_expected_length_mean_std": stats.mean_std([m["auc_expected_length"]
                                                            for m in per_run]),
            "training_episodes": [m["training_episodes"] for m in per_run],
            "goal_episodes": [m["goal_episodes"] for m in per_run],
            "final_relative_gap": [m["final_gap"] for m in per_run],
            "first_goal_episode": [m["first_goal_episode"] for m in per_run],
            "returns_before_first_goal_range": [
                (max(m["returns_before_first_goal"]) - min(m["returns_before_first_goal"]))
                if m["returns_before_first_goal"] else None for m in per_run],
            "curve_steps": {
                "eval_step": [int(s) for s in steps],
                "exact_length_mean": _nan_list(ex_mean),
                "exact_length_std": _nan_list(ex_std),
                "rollout_length_mean": _nan_list(ro_mean),
                "rollout_length_std": _nan_list(ro_std),
                "eval_episode_mean": [float(v) for v in np.mean(np.stack(ep), axis=0)],
            },
            "curve_episodes": {
                "exact_length": _episode_grid_curve(ep, [r.exact_length for r in results]),
                "rollout_length": _episode_grid_curve(ep, [r.eval_length for r in results]),
            },
        }
        if config.plot == "returns_before_goal":
            entry["returns_before_first_goal"] = [m["returns_before_first_goal"]
                                                  for m in per_run]
        summary[c.name] = entry
    analysis = {
        "figure": config.name,
        "title": config.title,
        "config_hash": config.content_hash(),
        "runs": len(tasks) // len(config.curves),
        "optimal_expected_length": optimal,
        "comparisons": comparisons(summary, seed=seed),
        "claims": evaluate_claims(config, summary),
    }
    atomic_write_json(fig_dir / "summary.json", summary)
    atomic_write_json(fig_dir / "analysis.json", analysis)
    return summary, analysis
