"""The tabular figures as experiments of the protocol (``abshape reproduce fig3a``...).

Each built-in tabular config (:data:`abshape.experiments.experiment_config.FIGURES`) is one entry
of the table (:func:`tabular_figure`); its options are its
:class:`~abshape.experiments.experiment_config.ExperimentConfig` (``--set seed=3`` changes a
field of it).
``abshape reproduce all`` runs them together through
:func:`abshape.experiments.reproduce.reproduce`, every figure's tasks in one pool; their report
sections are the tabular report's (:func:`abshape.experiments.report.render_markdown`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from abshape.experiments.entries import ExperimentEntry
from abshape.experiments.experiment_config import FIGURES, ExperimentConfig, load_config
from abshape.experiments.protocol import ReportPart, RunContext, Stage, register_experiment
from abshape.experiments.report_parts import FigureAnalysis
from abshape.experiments.reproduce import summarize_and_plot
from abshape.experiments.runner import SweepStats, prepare_figure
from abshape.experiments.summary import CurveSummary, as_curve_summaries


@dataclass(frozen=True)
class FigureSummary:
    """What a tabular figure's run wrote: its curves' summaries, its analysis and plot paths.

    Attributes:
        name: the figure.
        curves: per curve, its :class:`~abshape.experiments.summary.CurveSummary`
            (``summary.json``).
        analysis: the claims and comparisons (``analysis.json``).
        plots: plot name -> path.
    """

    name: str
    curves: dict[str, CurveSummary]
    analysis: FigureAnalysis
    plots: dict[str, Path]

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s object."""
        return {name: c.to_dict() for name, c in self.curves.items()}


class TabularRun:
    """One tabular figure's run: one stage (every curve's seeds), then summary and plots."""

    def __init__(self, config: ExperimentConfig, ctx: RunContext) -> None:
        self.config = config
        self.ctx = ctx

    def stages(self) -> Iterator[Stage]:
        """The figure's tasks (its folder made ready first)."""
        yield Stage(prepare_figure(self.config, self.ctx.out, self.ctx.runs))

    def summarize(self, stats: SweepStats) -> FigureSummary:
        """Summary, analysis and plots, each rebuilt only where its inputs changed."""
        ((summary, analysis, plots),) = summarize_and_plot(
            [self.config], self.ctx.out, self.ctx.runs, {"summaries": 0, "plots": 0}, 1)
        return FigureSummary(self.config.name, as_curve_summaries(summary),
                             FigureAnalysis.from_dict(analysis), plots)


def tabular_part(out: Path, name: str) -> ReportPart | None:
    """None: the tabular report renders the figures itself (with the verdict table)."""
    return None


def tabular_figure(name: str) -> ExperimentEntry:
    """The built-in tabular figure ``name``'s entry: its packaged config is its options."""
    return ExperimentEntry(name, load_config(name).title, ExperimentConfig, TabularRun,
                           in_all=True, defaults=partial(load_config, name), part=tabular_part)


TABULAR_FIGURES = {name: register_experiment(tabular_figure(name)) for name in FIGURES}
"""The registered tabular figures, by name."""
