"""``abshape reproduce minigrid`` as an entry of the table (:mod:`abshape.experiments.catalog`).

Its options are :class:`MinigridOptions` (``--set frames=N``; ``--frames``, ``--seeds`` and
``--envs`` are aliases). Its run is :class:`abshape.experiments.minigrid_papers.MinigridRun`
(imported when it starts: it needs ``abshape[minigrid,deep]``): one stage of ``"ppo-layouts"``
tasks trained and resumed by :func:`abshape.experiments.runner.run_pending`, then its summary.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from abshape.core import AbshapeError
from abshape.experiments.entries import ExperimentEntry
from abshape.experiments.protocol import (
    RunContext,
    Stage,
    Summary,
    SweepStats,
    register_experiment,
)


@dataclass(frozen=True)
class MinigridOptions:
    """The options of ``abshape reproduce minigrid`` (None: the driver's default).

    Attributes:
        frames: env steps per run.
        seeds: seeds per curve (``runs`` is the same).
        runs: seeds per curve.
        envs: the MiniGrid ids.
        learner: ``ppo`` or ``sb3-ppo``.
    """

    frames: int | None = None
    seeds: int | None = None
    runs: int | None = None
    envs: tuple[str, ...] | None = None
    learner: str = "ppo"


class MinigridLazyRun:
    """A run of the experiment, handed to ``minigrid_papers.MinigridRun`` (imported at start).

    Its config is made of the options (``runs``: theirs, else ``--runs``) and checked here,
    before any training.

    Raises:
        AbshapeError: for bad options, or without ``abshape[minigrid,deep]``.
    """

    def __init__(self, options: MinigridOptions, ctx: RunContext) -> None:
        try:
            module: Any = importlib.import_module("abshape.experiments.minigrid_papers")
        except ImportError as err:
            raise AbshapeError("minigrid needs abshape.experiments.minigrid_papers and its "
                               f"dependencies (pip install 'abshape[minigrid,deep]'): {err}"
                               ) from err
        o = self.options = options
        self.ctx = ctx
        config = module.minigrid_config(frames=o.frames, seeds=o.seeds,
                                        runs=o.runs if o.runs is not None else ctx.runs,
                                        envs=o.envs, learner=o.learner)
        self.run: Any = module.MinigridRun(config, ctx)

    def stages(self) -> Iterator[Stage]:
        """Its one stage (every run, in processes)."""
        stages: Iterator[Stage] = self.run.stages()
        return stages

    def summarize(self, stats: SweepStats) -> Summary:
        """Its summary, plots and section (``OUT/minigrid/``)."""
        summary: Summary = self.run.summarize(stats)
        return summary


MINIGRID = register_experiment(ExperimentEntry(
    "minigrid", "MiniGrid as the papers run it (PPO on the image view)", MinigridOptions,
    MinigridLazyRun, requires="abshape[minigrid,deep]"))
"""``abshape reproduce minigrid``: the table's entry (options: :class:`MinigridOptions`)."""
