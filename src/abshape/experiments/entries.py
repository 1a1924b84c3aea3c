"""An entry of the table of experiments made of its parts: :class:`ExperimentEntry`.

Every built-in experiment (the tabular figures, fig6 and fig6-grid, ``scaling``, ``envs``,
``minigrid``) is one :class:`ExperimentEntry`: the protocol's attributes
(:class:`abshape.experiments.protocol.Experiment`: name, title, requires, in_all, options type)
as values, its run type, and where it differs from an experiment beyond the paper, its default
options and its report part. An experiment from outside the package may use it too, or any
class with the protocol's attributes.

Example:
    >>> from abshape.experiments.catalog import get_experiment
    >>> scaling = get_experiment("scaling")
    >>> isinstance(scaling, ExperimentEntry), scaling.in_all, scaling.requires
    (True, False, 'abshape')
    >>> type(scaling.default_options()).__name__
    'ScalingSettings'
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from abshape.experiments.protocol import ExperimentRun, ReportPart, RunContext
from abshape.experiments.report_parts import section_file


def own_section(out: Path, name: str) -> ReportPart | None:
    """``OUT/NAME/section.md`` as an experiment beyond the paper's part (None: not written)."""
    lines = section_file(out, name)
    return None if lines is None else ReportPart(name, lines)


@dataclass(frozen=True)
class ExperimentEntry:
    """One entry of the table of experiments (an :class:`~.protocol.Experiment`).

    Attributes:
        name: ``abshape reproduce NAME``.
        title: one line for listings.
        options_type: the dataclass of its options (``--set key=value``).
        run: makes a run of the options, ``run(options, ctx)`` (checking them first): the run
            type, or a function that imports it.
        requires: the pip extra it needs (``abshape`` for none).
        in_all: part of ``abshape reproduce all`` (the tabular figures).
        defaults: its default options, ``defaults()``; None: ``options_type()``.
        part: its part of the report, ``part(out, name)`` (default :func:`own_section`).
    """

    name: str
    title: str
    options_type: type
    run: Callable[[Any, RunContext], ExperimentRun]
    requires: str = "abshape"
    in_all: bool = False
    defaults: Callable[[], Any] | None = None
    part: Callable[[Path, str], ReportPart | None] = own_section

    def default_options(self) -> Any:
        """The options it runs with unless told otherwise."""
        return self.options_type() if self.defaults is None else self.defaults()

    def start(self, options: Any, ctx: RunContext) -> ExperimentRun:
        """A run of ``options`` (checked before any work)."""
        return self.run(options, ctx)

    def report_part(self, out: Path) -> ReportPart | None:
        """Its section of the report from the files under ``out`` (None: nothing there)."""
        return self.part(out, self.name)


__all__ = ["ExperimentEntry", "own_section"]
