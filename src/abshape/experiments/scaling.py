"""``abshape reproduce scaling``: depth at scale, from 4 to 400 rooms (issue 12, item 3).

Maps of ``n x n`` rooms of 9x9 cells (:func:`abshape.envs.generate.generate_rooms_map`), regular
(doors in the middle of every wall) and random (a random spanning tree of the rooms plus 10% of
the other walls, each door anywhere along its wall; run i of a size gets the random map of seed
``seed + i``, so the random curves average over layouts), goal the far corner room. Four curves
per map, all on the ground level's cells (5% failure, γ 0.99):

- ``q_learning``: Q-learning, unshaped;
- ``two_level``: the paper's two levels: the rooms' "go to room j" MDP learnt by Q-learning, its
  passive values Φ = V ∘ φ (Eq. 3) shaping an active-passive learner on the cells;
- ``two_level_exact``: the same with the rooms solved exactly (value iteration);
- ``auto``: the automatic many-level hierarchy (:func:`abshape.abstraction.map_abstraction`:
  rooms, then groups of about 4 rooms, ..., until a level has at most 8 blocks), its top learnt
  by Q-learning, every level below shaped by the passive values of the one above (active-passive
  in between, :func:`abshape.hierarchy.auto.abstraction_levels`);
- ``auto_nb``: the same hierarchy with neighbour moves: every abstract level's action k is "go
  to the k-th neighbouring block" (``actions="neighbours"``,
  :func:`abshape.envs.rooms.block_graph_mdp`), as many actions as the most neighbours of a
  block (at most 7 here, 4 at the room level) instead of one per block; the same moves, so the
  same V* and the same potentials once learnt, with S·A pairs to learn instead of S².

Each run is one :class:`~abshape.experiments.tasks.TaskSpec` (the map text, every level's
settings and learner, the seed) of the ``auto-rooms`` domain registered here (``auto_nb``: of the
``auto-rooms-nb`` domain, the same levels with neighbour actions): rooms found from
the walls (:func:`abshape.abstraction.find_rooms`: on maps of up to 93 rooms they are the map's
regions), never from region letters, so maps of any size work. Runs are resumed by the runner's
rule (:func:`abshape.experiments.runner.finished` on the spec's SHA-256) and written atomically
(:func:`abshape.experiments.results.save_run`) under ``OUT/scaling/runs/DOORS/rooms-NNNN/CURVE/``.

**Budgets** (:class:`ScalingSettings`, every choice a field): the issue's 400k·n² ground steps
would be 160M steps per run at 400 rooms; here the ground gets ``max(800k, 10k·n²)`` (half of
it at 4 rooms, where Q-learning then reaches the optimum as in the issue's table and fails at
9 rooms, also as there; 200k left it at 2 of 10 runs at 4 rooms; 1/40 of it, 4M, at 400 rooms,
where the exact-top curve converged after about 1.2-1.6M) with a learning rate 0.2 → 0.02 (ten
times the paper's 0.02 → 0.002: with it, and 3M steps, the exact-top curve did not converge at
400 rooms, nor did it in 2M steps at 36 rooms where α 0.2 took 150k). The
learnt abstract levels get ``max(50k, 40·S·A)`` steps (S blocks, A = S "go to" actions: the
paper's 50k up to 35 blocks) and a time limit of ``max(30, hops · max(3, A/2))``: the "go to
block j" levels have one action per block, only a few of which move, and a shaped level of 121
rooms (random doors) was solved in 0 of 4 runs with the paper's limit (3 x hops) and 10·S·A or
40·S·A steps, in 1 of 4 with ``A/2`` and 20·S·A, in 4 of 4 with ``A/2`` and 40·S·A. The
``auto_nb`` levels count their own actions (A: the most neighbours of a block, 4 at the rooms):
time limit by the same rule (3 x hops here), budget ``max(50k, 200·S·A)`` (every pair moves, so
each needs more tries; at 400 rooms with random doors, 10 seeds, 40·S·A solved the room level in
0 of 2 runs, 100·S·A gave 7 of 10 runs at the optimum, 200·S·A and 400·S·A 9 of 10, as many as
the exact-top curve, the same seed failing in all three). They are evaluated 5 times per run
(their greedy rollouts cost up to 10·T steps of A actions each; only the ground's evaluations
enter the metrics). The two-level exact curve's room learner is
trained with the smallest budget (its values are not used: its potential is value iteration).
Exact evaluation (S·T per evaluation) runs 40 times per ground run up to 6k cells (64 rooms),
10 times above (at 400 rooms one evaluation took about 1 s). The sizes are 4, 9, 16, 36, 64, 121 and
400 rooms (196 left out: about 4 minutes of the 2 cores). Sizes run in increasing order, and a
curve is not run any more once it failed at two consecutive sizes of a door mode (the stopping
rule, :attr:`ScalingSettings.stop_after`).

**Convergence**: :mod:`abshape.experiments.metrics` (within 5% of the optimal expected episode
length from some evaluation to the end). A curve *converges at a size* when more than half of
its runs do (its median episodes to the optimum is finite); medians come with 95% percentile
bootstrap CIs, "never" ranked worst (:mod:`abshape.experiments.stats`).

Outputs: ``OUT/scaling/summary.json`` (:class:`ScalingSummary`), ``scaling_episodes`` and
``scaling_steps`` plots (PNG and PDF), ``OUT/scaling/section.md`` (the report's section).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError, available_cores
from abshape.experiments.domains import get_domain
from abshape.experiments.entries import ExperimentEntry
from abshape.experiments.protocol import (
    RunContext,
    Stage,
    TaskOutput,
    register_experiment,
    register_task_kind,
)
from abshape.experiments.results import atomic_write_json, atomic_write_text, remove_temporaries
from abshape.experiments.runner import ON_CHANGE, SweepStats, drive
from abshape.experiments.scaling_report import scaling_figure, section_markdown, write_plots
from abshape.experiments.scaling_setup import (
    AUTO_ROOMS,
    AUTO_ROOMS_NB,
    CURVE_NAMES,
    CURVES,
    DOMAIN,
    DOMAIN_NB,
    DOOR_MODES,
    FIGURE,
    CurveInfo,
    MapFacts,
    ScalingSettings,
    ScalingTask,
    execute,
    make_spec,
    map_facts,
    size_tasks,
)
from abshape.experiments.scaling_summary import (
    CLAIM,
    ClaimVerdict,
    CurvePoint,
    CurveStop,
    Estimate,
    ScalingSummary,
    SizePoint,
    _not_run,
    curve_point,
    curve_stops,
    judge_claim,
    median_ci,
)
from abshape.experiments.tasks import RunTask, TaskSpec
from abshape.validation import check_choice


# ---------------------------------------------------------------------- the driver
def execute_scaling(spec_json: str) -> TaskOutput:
    """The ``"scaling"`` task kind's worker: :func:`execute` of the spec."""
    return TaskOutput(execute(TaskSpec.from_json(spec_json)))


register_task_kind("scaling", execute_scaling)


def _run_task(t: ScalingTask) -> RunTask:
    """The runner's task of a :class:`ScalingTask` (its run file's metadata as ever)."""
    spec = t.spec.to_json()
    return RunTask(FIGURE, t.curve, t.index, t.seed, spec, t.key, t.spec.total_steps,
                   file=str(t.relpath()), kind="scaling",
                   meta={"figure": FIGURE, "curve": t.curve, "index": t.index, "seed": t.seed,
                         "doors": t.doors, "side": t.side, "spec": spec})


def _load_avg() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


class ScalingRun:
    """One run of the experiment: a stage per map size, smallest first, then the summary.

    After each size the curves are measured from their run files; a curve that failed at
    :attr:`ScalingSettings.stop_after` consecutive sizes of a door mode is not run any more.
    """

    def __init__(self, settings: ScalingSettings, ctx: RunContext, plots: bool = True,
                 on_size: Callable[[SizePoint], None] | None = None) -> None:
        check_choice("on_change", ctx.on_change, ON_CHANGE)
        s = settings
        if ctx.runs is not None:
            if int(ctx.runs) < 1:
                raise AbshapeError(f"runs is {ctx.runs}; give at least 1")
            s = dataclasses.replace(s, runs=int(ctx.runs))
        if ctx.workers is not None and int(ctx.workers) < 1:
            raise AbshapeError(f"workers is {ctx.workers}; give at least 1")
        self.settings = s
        self.ctx = ctx
        self.plots = plots
        self.on_size = on_size
        self.workers = int(ctx.workers) if ctx.workers is not None else available_cores()
        self.fig_dir = ctx.out / FIGURE
        self.t0 = time.perf_counter()
        self.load_before = _load_avg()
        self.sizes: list[SizePoint] = []

    def stages(self) -> Iterator[Stage]:
        """One stage per size: the runs of the curves still running, in both door modes."""
        s = self.settings
        remove_temporaries(self.fig_dir)
        atomic_write_json(self.fig_dir / "settings.json", s.to_dict())
        failures = {(d, c): 0 for d in s.door_modes for c in CURVE_NAMES}
        for side in s.sides:
            by_mode: dict[str, list[ScalingTask]] = {}
            for doors in s.door_modes:
                active = [c for c in CURVE_NAMES if failures[(doors, c)] < s.stop_after]
                by_mode[doors] = size_tasks(s, doors, side, active, s.runs)
            tasks = [_run_task(t) for ts in by_mode.values() for t in ts]
            yield Stage(tasks, pool="thread", workers=self.workers,
                        desc=f"{FIGURE} {side * side} rooms", unit="run")
            for doors, ts in by_mode.items():
                point = _size_point(self.fig_dir, s, doors, side, ts)
                for c in point.curves:
                    if c.status == "fails":
                        failures[(doors, c.curve)] += 1
                    elif c.status == "converges":
                        failures[(doors, c.curve)] = 0
                self.sizes.append(point)
                if self.on_size is not None:
                    self.on_size(point)

    def _summary(self, stats: SweepStats) -> ScalingSummary:
        s, sizes = self.settings, self.sizes
        total = sum(c.run_wall_s_total for p in sizes for c in p.curves)
        return ScalingSummary(s.to_dict(), tuple(sizes), curve_stops(sizes, s.door_modes),
                              judge_claim(sizes, s.door_modes, s.claim_factor), stats.trained,
                              stats.skipped, total, time.perf_counter() - self.t0, stats.wall_s,
                              self.load_before, _load_avg(), available_cores(),
                              judge_claim(sizes, s.door_modes, s.claim_factor, "auto_nb"))

    def summarize(self, stats: SweepStats) -> ScalingResult:
        """The summary, plots and section (``OUT/scaling/``)."""
        figures = write_plots(self._summary(stats), self.fig_dir) if self.plots else {}
        summary = self._summary(stats)
        atomic_write_json(self.fig_dir / "summary.json", summary.to_dict())
        atomic_write_text(self.fig_dir / "section.md", section_markdown(summary))
        return ScalingResult(summary, self.fig_dir, figures)


@dataclasses.dataclass(frozen=True)
class ScalingResult:
    """A :class:`ScalingSummary` with where its files went (what :func:`run_scaling` returns)."""

    summary: ScalingSummary
    fig_dir: Path
    plots: dict[str, str]

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s dict plus ``paths`` (summary, section, plots)."""
        result = self.summary.to_dict()
        result["paths"] = {"summary": str(self.fig_dir / "summary.json"),
                           "section": str(self.fig_dir / "section.md"), "plots": self.plots}
        return result


SCALING = register_experiment(ExperimentEntry(FIGURE, "Depth at scale: 4 to 400 rooms",
                                              ScalingSettings, ScalingRun))
"""``abshape reproduce scaling``: the table's entry (options: :class:`ScalingSettings`)."""


def run_scaling(out: str | os.PathLike[str] = "results", runs: int | None = None,
                workers: int | None = None, progress: bool = True, on_change: str = "error",
                settings: ScalingSettings | None = None,
                on_size: Callable[[SizePoint], None] | None = None, plots: bool = True
                ) -> dict[str, Any]:
    """Run (or resume) the experiment into ``OUT/scaling``; write the summary, plots, section.

    Args:
        out: the output folder.
        runs: seeds per size and curve (default: ``settings.runs``, 10).
        workers: parallel runs (threads; default: all cores).
        progress: a progress bar on stderr.
        on_change: ``"error"`` or ``"rerun"`` for run files made by other settings
            (:func:`abshape.experiments.runner.finished`).
        settings: the budgets (default :class:`ScalingSettings`).
        on_size: called with each size's :class:`SizePoint` once measured.
        plots: write the plots (False: summary and section only).

    Returns:
        ``summary.json``'s dict plus ``paths`` (summary, section, plots).

    Raises:
        AbshapeError: for bad arguments (before any work), or run files of other settings
            with ``on_change="error"``.
    """
    ctx = RunContext(Path(out), runs=runs, workers=workers, progress=progress,
                     on_change=on_change)
    run = ScalingRun(settings or ScalingSettings(), ctx, plots=plots, on_size=on_size)
    return drive(FIGURE, run, ctx)


def _size_point(fig_dir: Path, s: ScalingSettings, doors: str, side: int,
                tasks: Sequence[ScalingTask]) -> SizePoint:
    facts = [t.facts for t in tasks]
    if not facts:  # every curve stopped: the map's facts are still reported
        facts = [map_facts(side, doors, s.seed if doors == "random" else 0, s.room_size,
                           s.extra_doors, s.ground_fail_prob, s.ground_gamma, s.hops_factor)]
    first = facts[0]
    curves = []
    for c in CURVE_NAMES:
        ts = [t for t in tasks if t.curve == c]
        curves.append(curve_point(fig_dir, ts) if ts else
                      _not_run(c, s.ground_steps(first.rooms)))
    return SizePoint(doors, side, first.rooms, int(np.median([f.cells for f in facts])),
                     int(np.median([f.time_limit for f in facts])),
                     float(np.median([f.optimum for f in facts])), first.blocks, tuple(curves))


__all__ = ["AUTO_ROOMS", "AUTO_ROOMS_NB", "CLAIM", "CURVES", "CURVE_NAMES", "DOMAIN", "DOMAIN_NB",
           "DOOR_MODES", "FIGURE", "SCALING", "ClaimVerdict", "CurveInfo", "CurvePoint",
           "CurveStop", "Estimate", "MapFacts", "ScalingResult",
           "ScalingRun", "ScalingSettings", "ScalingSummary", "ScalingTask", "SizePoint",
           "curve_point", "curve_stops", "execute", "execute_scaling", "get_domain",
           "judge_claim", "make_spec", "map_facts", "median_ci", "run_scaling",
           "scaling_figure", "section_markdown", "size_tasks", "write_plots"]
