"""Figures in the paper's style (matplotlib, Agg): mean across runs with std shading.

Each length figure has two panels: the greedy rollouts (mean of 10 episodes per evaluation, the
paper's quantity) and the exact expected length E[min(τ, T)] of the same greedy policy (no
rollout noise). The dashed black line is the optimum; the ± std bands are clipped to the
length's range [0, T]. One version has training episodes on the x axis (the paper's), one env
steps; the episode version gains a second row zoomed on the first episodes when the fast curves
converge within a small part of the axis (:func:`zoom_episodes`). Fig. 4b draws the shaped
training returns of the episodes before the first goal: one faint line per run (run 0 drawn
solid) and their mean.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from abshape.core import atomic_path
from abshape.experiments.experiment_config import ExperimentConfig

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend, imported on first drawing (0.3 s).

    So a ``reproduce`` whose plots are all up to date (:mod:`abshape.experiments.freshness`)
    never imports matplotlib.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _arr(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def _style(config: ExperimentConfig, name: str, i: int) -> dict[str, Any]:
    c = config.curve(name)
    return {"color": c.color or f"C{i}", "linestyle": c.linestyle or "-", "label": c.label}


def nice_ceil(x: float) -> int:
    """The smallest number of the series 1, 2, 3, 5, 10, 20, 30, 50, ... at or above ``x``.

    Example:
        >>> nice_ceil(181), nice_ceil(750), nice_ceil(2514), nice_ceil(0.3)
        (200, 1000, 3000, 1)
    """
    if x <= 1:
        return 1
    scale = 10 ** math.floor(math.log10(x))
    return next(m * scale for m in (1, 2, 3, 5, 10) if m * scale >= x)


ZOOM_MARGIN = 2.0
"""The zoomed panels cover this much beyond the slowest converging curve (or claim bound)."""

ZOOM_MIN_RATIO = 2.5
"""A zoomed row is drawn only when the full episode axis is this many times wider."""


def zoom_episodes(config: ExperimentConfig, summary: dict[str, Any]) -> int | None:
    """The x range of the zoomed episode panels, or None when they would show nothing new.

    The range covers, with a margin of :data:`ZOOM_MARGIN`, every episode bound of a
    ``converges_within`` claim (Fig. 3b's 500) and the IQM episodes-to-optimum of every curve
    that converges early (within 1/:data:`ZOOM_MIN_RATIO` of the axis), rounded up by
    :func:`nice_ceil`.
    None when ``plot_max_episodes`` already limits the axis, when no curve converges early, or
    when the range is not narrower than the axis by :data:`ZOOM_MIN_RATIO`.

    Example (Fig. 3b: ours at 121 episodes, the claim 500, the axis 11.6k episodes):
        >>> from abshape.experiments.experiment_config import load_config
        >>> s = {"shaped": {"episodes_to_optimum_iqm": {"iqm": 121.0},
        ...                 "curve_episodes": {"rollout_length": {"episode": [0, 11636]}}},
        ...      "q_learning": {"episodes_to_optimum_iqm": {"iqm": None},
        ...                     "curve_episodes": {"rollout_length": {"episode": [0, 5000]}}}}
        >>> zoom_episodes(load_config("fig3b"), s)
        1000
    """
    if config.plot_max_episodes is not None:
        return None
    x_max = max((max(s["curve_episodes"]["rollout_length"]["episode"], default=0)
                 for s in summary.values()), default=0)
    if x_max <= 0:
        return None
    marks = [float(c.episodes) for c in config.claims
             if c.check == "converges_within" and c.episodes is not None]
    early = [float(s["episodes_to_optimum_iqm"]["iqm"]) for s in summary.values()
             if s["episodes_to_optimum_iqm"]["iqm"] is not None
             and s["episodes_to_optimum_iqm"]["iqm"] <= x_max / ZOOM_MIN_RATIO]
    if not early:
        return None
    zoom = nice_ceil(ZOOM_MARGIN * max(marks + early))
    return zoom if zoom * ZOOM_MIN_RATIO <= x_max else None


def band(mean: np.ndarray, std: np.ndarray, low: float, high: float,
         ) -> tuple[np.ndarray, np.ndarray]:
    """The shaded band mean ± std, clipped to the metric's range [low, high].

    An episode length lies in [0, T]: a band beyond it would show values no run can take.

    Example:
        >>> lo, hi = band(np.array([2.0, 99.0]), np.array([3.0, 3.0]), 0.0, 100.0)
        >>> lo.tolist(), hi.tolist()
        ([0.0, 96.0], [5.0, 100.0])
    """
    return np.clip(mean - std, low, high), np.clip(mean + std, low, high)


def length_figure(config: ExperimentConfig, summary: dict[str, Any], x: str = "episodes",
                  ) -> Figure:
    """Episode length against training episodes (``x="episodes"``) or env steps.

    The ± std bands are clipped to [0, T] (T the ground time limit). On the episode axis a
    second row zooms on the first :func:`zoom_episodes` episodes, where the fast curves
    converge (Fig. 3b's "< 500 episodes" would otherwise sit in the left edge of a 12k axis).
    """
    zoom = zoom_episodes(config, summary) if x == "episodes" else None
    rows = 1 if zoom is None else 2
    fig, grid = _pyplot().subplots(rows, 2, figsize=(11, 4 if rows == 1 else 6.8), sharey=True,
                             squeeze=False, gridspec_kw={"height_ratios": [1.0] * rows
                                                         if rows == 1 else [1.0, 0.8]})
    # A fixed layout: constrained_layout costs more than the drawing itself.
    if rows == 1:
        fig.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.86, wspace=0.06)
    else:
        fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.91, wspace=0.06,
                            hspace=0.36)
    limit = float(config.ground.time_limit)
    optimal = None
    for i, name in enumerate(config.curve_names):
        s = summary[name]
        optimal = s["optimal_expected_length"]
        st = _style(config, name, i)
        for col, key in enumerate(("rollout_length", "exact_length")):
            if x == "episodes":
                cur = s["curve_episodes"][key]
                xs = np.asarray(cur["episode"], dtype=np.float64)
                mean, std = _arr(cur["mean"]), _arr(cur["std"])
            else:
                cur = s["curve_steps"]
                xs = np.asarray(cur["eval_step"], dtype=np.float64)
                mean, std = _arr(cur[f"{key}_mean"]), _arr(cur[f"{key}_std"])
            lo, hi = band(mean, std, 0.0, limit)
            for row in range(rows):
                ax = grid[row, col]
                # The zoomed row gets only its points (and the first one past its edge):
                # drawing and the SVG then cost little more than without it.
                k = xs.size if zoom is None or row == 0 else int(
                    np.searchsorted(xs, zoom, side="right")) + 1
                ax.plot(xs[:k], mean[:k], color=st["color"], linestyle=st["linestyle"],
                        label=st["label"], linewidth=1.6)
                ax.fill_between(xs[:k], lo[:k], hi[:k], color=st["color"], alpha=0.18,
                                linewidth=0)
    titles = ("greedy rollouts (10 episodes per point)", "exact expected length E[min(τ, T)]")
    marks = sorted({c.episodes for c in config.claims
                    if c.check == "converges_within" and c.episodes is not None})
    for row in range(rows):
        for col, title in enumerate(titles):
            ax = grid[row, col]
            if optimal is not None:
                ax.axhline(optimal, color="black", linestyle="--", linewidth=1.0,
                           label=f"optimum ({optimal:.1f})")
            if row == 1:
                assert zoom is not None
                ax.set_xlim(0, zoom)
                for m in marks:
                    ax.axvline(m, color="grey", linestyle=":", linewidth=1.0,
                               label=f"{m} episodes (a claim's bound)")
                title = f"first {zoom} episodes: {title}"
            elif x == "episodes" and config.plot_max_episodes is not None:
                ax.set_xlim(0, config.plot_max_episodes)
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("training episodes" if x == "episodes" else "env steps")
            ax.grid(alpha=0.3)
            ax.set_ylim(0, limit * 1.04)
        grid[row, 0].set_ylabel("episode length")
    grid[0, 1].legend(fontsize=8, loc="upper right")
    if rows == 2 and marks:
        handles, labels = grid[1, 1].get_legend_handles_labels()
        keep = [i for i, lab in enumerate(labels) if lab.endswith("(a claim's bound)")]
        grid[1, 1].legend([handles[i] for i in keep], [labels[i] for i in keep], fontsize=8,
                          loc="center right")
    fig.suptitle(f"{config.title} ({summary[config.curve_names[0]]['runs']} runs, mean ± std "
                 "clipped to [0, T])", fontsize=11)
    return fig


def returns_before_goal_figure(config: ExperimentConfig, summary: dict[str, Any]) -> Figure:
    """Fig. 4b: shaped (discounted) training return of each episode before the first goal."""
    names = list(config.curve_names)
    fig, axes = _pyplot().subplots(1, len(names), figsize=(5.5 * len(names), 4), squeeze=False)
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


STABLE_METADATA: dict[str, dict[str, None]] = {"svg": {"Date": None},
                                               "pdf": {"CreationDate": None}}
"""What :func:`save_figure` leaves out of each format's metadata: the time it was written."""

SVG_HASHSALT = "abshape"
"""The fixed salt of an SVG's element ids (matplotlib draws them at random by default)."""


def save_figure(fig: Figure, stem: Path, formats: tuple[str, ...] | None = None) -> list[Path]:
    """Save ``stem.png`` (150 dpi) and ``stem.svg`` (or each of ``formats``); closes the figure.

    The bytes are a function of the figure alone: no date in an SVG or PDF, and SVG ids from
    :data:`SVG_HASHSALT`, so rerunning a figure writes the same files.
    """
    import matplotlib

    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    with matplotlib.rc_context({"svg.hashsalt": SVG_HASHSALT}):
        for ext in formats or FORMATS:
            p = stem.with_suffix(f".{ext}")
            with atomic_path(p) as tmp:
                fig.savefig(tmp, dpi=150, format=ext, metadata=STABLE_METADATA.get(ext))
            paths.append(p)
    _pyplot().close(fig)
    return paths


FORMATS = ("png", "svg")
"""The formats :func:`save_figure` writes, each figure in both."""


def plot_stems(config: ExperimentConfig, fig_dir: Path) -> dict[str, Path]:
    """The figures of one experiment: name -> file path without its suffix.

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> {k: v.name for k, v in plot_stems(load_config("fig4b"), Path("out")).items()}
        {'returns': 'fig4b_returns', 'episodes': 'fig4b_episodes', 'steps': 'fig4b_steps'}
    """
    names = (("returns",) if config.plot == "returns_before_goal" else ()) + ("episodes", "steps")
    return {name: fig_dir / f"{config.name}_{name}" for name in names}


def draw_figure(config: ExperimentConfig, summary: dict[str, Any], kind: str) -> Figure:
    """The figure of one kind of :func:`plot_stems` (``returns``, ``episodes`` or ``steps``)."""
    if kind == "returns":
        return returns_before_goal_figure(config, summary)
    if kind in ("episodes", "steps"):
        return length_figure(config, summary, kind)
    raise ValueError(f"unknown figure kind {kind!r}; one of returns, episodes, steps")


def plot_figure(config: ExperimentConfig, summary: dict[str, Any], fig_dir: Path,
                ) -> dict[str, Path]:
    """Write every figure of one experiment; returns name -> PNG path.

    Serial; :func:`abshape.experiments.plot_pool.draw_plots` draws many figures in parallel.
    """
    return {name: save_figure(draw_figure(config, summary, name), stem)[0]
            for name, stem in plot_stems(config, fig_dir).items()}
