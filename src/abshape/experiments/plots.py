"""Figures in the paper's style (matplotlib, Agg): mean across runs with std shading.

Each length figure has two panels: the greedy rollouts (mean of 10 episodes per evaluation, the
paper's quantity) and the exact expected length E[min(τ, T)] of the same greedy policy (no
rollout noise). The dashed black line is the optimum. One version has training episodes on the
x axis (the paper's), one env steps. Fig. 4b draws the shaped training returns of the episodes
before the first goal: one faint line per run (run 0 drawn solid) and their mean.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from abshape.experiments.config import ExperimentConfig


def _arr(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def _style(config: ExperimentConfig, name: str, i: int) -> dict[str, Any]:
    c = config.curve(name)
    return {"color": c.color or f"C{i}", "linestyle": c.linestyle or "-", "label": c.label}


def length_figure(config: ExperimentConfig, summary: dict[str, Any], x: str = "episodes",
                  ) -> Figure:
    """Episode length against training episodes (``x="episodes"``) or env steps."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    # A fixed layout: constrained_layout costs more than the drawing itself.
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.12, top=0.86, wspace=0.06)
    optimal = None
    for i, name in enumerate(config.curve_names):
        s = summary[name]
        optimal = s["optimal_expected_length"]
        st = _style(config, name, i)
        for ax, key in zip(axes, ("rollout_length", "exact_length"), strict=True):
            if x == "episodes":
                cur = s["curve_episodes"][key]
                xs = np.asarray(cur["episode"], dtype=np.float64)
                mean, std = _arr(cur["mean"]), _arr(cur["std"])
            else:
                cur = s["curve_steps"]
                xs = np.asarray(cur["eval_step"], dtype=np.float64)
                mean, std = _arr(cur[f"{key}_mean"]), _arr(cur[f"{key}_std"])
            ax.plot(xs, mean, color=st["color"], linestyle=st["linestyle"], label=st["label"],
                    linewidth=1.6)
            ax.fill_between(xs, mean - std, mean + std, color=st["color"], alpha=0.18,
                            linewidth=0)
    for ax, title in zip(axes, ("greedy rollouts (10 episodes per point)",
                                "exact expected length E[min(τ, T)]"), strict=True):
        if optimal is not None:
            ax.axhline(optimal, color="black", linestyle="--", linewidth=1.0,
                       label=f"optimum ({optimal:.1f})")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("training episodes" if x == "episodes" else "env steps")
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
        if x == "episodes" and config.plot_max_episodes is not None:
            ax.set_xlim(0, config.plot_max_episodes)
    axes[0].set_ylabel("episode length")
    axes[1].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{config.title} ({summary[config.curve_names[0]]['runs']} runs, mean ± std)",
                 fontsize=11)
    return fig


def returns_before_goal_figure(config: ExperimentConfig, summary: dict[str, Any]) -> Figure:
    """Fig. 4b: shaped (discounted) training return of each episode before the first goal."""
    names = list(config.curve_names)
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4), squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.99, bottom=0.12, top=0.86, wspace=0.22)
    for i, name in enumerate(names):
        ax = axes[0, i]
        s = summary[name]
        st = _style(config, name, i)
        series = [np.asarray(ys, dtype=np.float64)
                  for ys in (s.get("returns_before_first_goal") or [])]
        for r, ys in enumerate(series):
            ax.plot(np.arange(ys.size), ys, color=st["color"], alpha=0.9 if r == 0 else 0.3,
                    linewidth=0.8, label="run 0 (other runs faint)" if r == 0 else None)
        n = min((ys.size for ys in series), default=0)
        if n > 0:
            # Only while every run is still before its first goal: the set of runs averaged
            # must not change along the x axis.
            mean = np.mean(np.stack([ys[:n] for ys in series]), axis=0)
            ax.plot(np.arange(n), mean, color="black", linewidth=1.4,
                    label=f"mean of the {len(series)} runs")
        ax.set_title(st["label"], fontsize=10)
        ax.set_xlabel("training episode (before the first goal)")
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=8)
    axes[0, 0].set_ylabel("shaped discounted return")
    fig.suptitle(config.title, fontsize=11)
    return fig


def save_figure(fig: Figure, stem: Path) -> list[Path]:
    """Save ``stem.png`` (150 dpi) and ``stem.svg``; closes the figure."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        p = stem.with_suffix(f".{ext}")
        tmp = p.with_name(f".{p.name}.tmp")
        fig.savefig(tmp, dpi=150, format=ext)
        tmp.replace(p)
        paths.append(p)
    plt.close(fig)
    return paths


def plot_figure(config: ExperimentConfig, summary: dict[str, Any], fig_dir: Path,
                ) -> dict[str, Path]:
    """Write every figure of one experiment; returns name -> PNG path."""
    out: dict[str, Path] = {}
    if config.plot == "returns_before_goal":
        out["returns"] = save_figure(returns_before_goal_figure(config, summary),
                                     fig_dir / f"{config.name}_returns")[0]
    out["episodes"] = save_figure(length_figure(config, summary, "episodes"),
                                  fig_dir / f"{config.name}_episodes")[0]
    out["steps"] = save_figure(length_figure(config, summary, "steps"),
                               fig_dir / f"{config.name}_steps")[0]
    return out
