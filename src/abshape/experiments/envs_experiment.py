"""``abshape reproduce envs``: the method on envs users bring, against the learners they use.

The experiment of issue 11 (item 6), built on :func:`abshape.experiments.envs.train_on_env`
(the exact models, abstractions, checks and exact success of ``abshape env``):

- **MiniGrid** FourRooms, MultiRoom-N4-S5, DoorKey-8x8 and LavaGapS7 (layout seed 0), with
  MiniGrid's own goal reward 1 - 0.9 t / max_steps (``goal_reward="minigrid"``: the tabular
  learners train on the live env, the generic path): Q-learning, with ε decayed over the whole
  run and (``q_learning_eps_short``) over its first tenth (:data:`SHORT_EPSILON_FRACTION`: the
  collapse of Q-learning under MiniGrid's reward needs a late ε); ``ours`` (active-passive
  shaped by the room abstraction, ``--potential-scale auto``: Φ = 1 at the goal states);
  ``ours, scale`` (Φ times MiniGrid's smallest goal reward, 0.1) and ``ours, Φ unscaled``
  (``none``): the reward-scale check measured; SB3 PPO and DQN without and with
  :class:`~abshape.shaping.PotentialShaping` (Φ of ours' abstract level, ``auto``).
- **Toy-text** FrozenLake 8x8 (slippery) and Taxi, with Q-learning and ``ours`` with the
  potential kept at every end (the paper's rule), zeroed at every end, and per kind (kept at
  the goal, zeroed at failures, truncation on its own mode: :data:`PER_KIND_TRUNCATION`).

Every curve runs :data:`SEEDS` seeds. Success is exact (the greedy policy's probability of
reaching a goal within the time limit, computed on the model) at every evaluation; the CI is a
bootstrap 95% CI of the IQM of the steps to 90% success (:func:`abshape.experiments.stats.iqm_ci`;
a seed that never stays at 90% counts as worse than any that does), or to 90% of the optimal
success where no policy reaches 0.9 (slippery FrozenLake).

Resume: one file per run, ``OUT/envs/runs/ENV/CURVE/seed-NNNN.npz``, written atomically by
:func:`abshape.experiments.results.save_run`, its metadata holding the SHA-256 of the run's
settings (``key``: env, learner, options, steps, seed). A rerun skips every run whose file
holds the same key, by :func:`abshape.experiments.runner.finished` (the tabular sweeps' rule:
``on_change="error"`` refuses a file of other settings, ``"rerun"`` retrains it).

Optional SB3 stage (``run_envs(..., sb3_long_steps=N)``, ``abshape reproduce envs
--sb3-long-steps N``, :func:`sb3_long_curves`): the SB3 curves of :data:`SB3_LONG_DEFAULT_ENVS`
(any of :data:`SB3_LONG_ENVS` with ``sb3_long_envs``) at N steps and :data:`SB3_LONG_SEEDS`
seeds, where SB3 can learn, with several envs stepped at once (:data:`SB3_LONG_OPTIONS`);
summarised apart (``summary.json``: ``sb3_long``; the section: a table of its own).

The stages pass typed records (:class:`RunRecord` per run file, :class:`EnvCurveSummary`,
:class:`EnvComparison`, :class:`EnvSummary`, :class:`RunsSummary`); ``to_dict`` gives
summary.json's objects, the same keys and bytes as before the records.

Outputs: ``OUT/envs/summary.json``, one plot per env (``OUT/envs/ENV.png``/``.svg``: success
against steps, mean ± std band per curve) and ``OUT/envs/section.md``, the report's section.

SB3's budget (:data:`SB3_STEPS`). Stable-Baselines3 ran at 200-900 steps/s per core on these
envs (measured on the shared 2-core machine, :data:`SB3_MEASURED_STEPS_PER_S`): its one-hot
input of a Discrete observation has 1040 (FourRooms) to 9210 (DoorKey) columns, and its
per-step overhead is about 1-2 ms even on LavaGap's 90 states. 4 envs x 4 SB3 curves x 10 seeds
= 160 runs: at those rates 3000 steps per run take about 24 minutes of one core, and the whole
experiment about 35 minutes; the tabular learners get 200k steps.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError, available_cores
from abshape.experiments.entries import ExperimentEntry
from abshape.experiments.envs_curves import (
    EVALUATIONS,
    MINIGRID_ENVS,
    PER_KIND_TRUNCATION,
    SB3_EVALUATIONS,
    SB3_FEATURES_STEPS_PER_S,
    SB3_LONG_DEFAULT_ENVS,
    SB3_LONG_ENVS,
    SB3_LONG_OBS,
    SB3_LONG_OPTIONS,
    SB3_LONG_SEEDS,
    SB3_MEASURED_STEPS_PER_S,
    SB3_STEPS,
    SEEDS,
    SHORT_EPSILON_FRACTION,
    TABULAR_STEPS,
    TOY_TEXT_ENVS,
    VERSION,
    Curve,
    curve_run_path,
    experiment_curves,
    run_cost,
    run_one,
    sb3_long_curves,
    slug,
)
from abshape.experiments.envs_summary import (
    EXTRA_COMPARISONS,
    EnvComparison,
    EnvCurveSummary,
    EnvsResult,
    EnvsSettings,
    EnvSummary,
    RunRecord,
    RunsSummary,
    Sb3LongSummary,
    Stat,
    section_markdown,
    summarize,
    summarize_runs,
)
from abshape.experiments.envs_summary import _plot_env as plot_env
from abshape.experiments.experiment_config import config_hash
from abshape.experiments.protocol import (
    RunContext,
    RunTiming,
    Stage,
    TaskOutput,
    register_experiment,
    register_task_kind,
)
from abshape.experiments.results import atomic_write_json, atomic_write_text, remove_temporaries
from abshape.experiments.runner import ON_CHANGE, SweepStats, drive
from abshape.experiments.tasks import RunTask
from abshape.history import moved_names
from abshape.validation import check_choice, check_int

FIGURE = "envs"
"""The experiment's name and folder (``OUT/envs``)."""


@dataclass(frozen=True)
class EnvsOptions:
    """The options of ``abshape reproduce envs`` (``--set key=value``; :func:`run_envs`' args).

    Attributes:
        runs: seeds per curve (seeds 0..runs-1).
        tabular_steps: env steps of a tabular run.
        sb3_steps: env steps of an SB3 run.
        envs: only these env ids (None: all six).
        sb3_long_steps: with a budget, also the optional SB3 stage (:func:`sb3_long_curves`),
            summarised apart under ``sb3_long``; None: no such stage.
        sb3_long_seeds: seeds per curve of that stage.
        sb3_long_envs: that stage's envs (of :data:`SB3_LONG_ENVS`).
        sb3_long_obs: what that stage's SB3 learners observe (:data:`SB3_LONG_OBS`).
    """

    runs: int = SEEDS
    tabular_steps: int = TABULAR_STEPS
    sb3_steps: int = SB3_STEPS
    envs: tuple[str, ...] | None = None
    sb3_long_steps: int | None = None
    sb3_long_seeds: int = SB3_LONG_SEEDS
    sb3_long_envs: tuple[str, ...] = SB3_LONG_DEFAULT_ENVS
    sb3_long_obs: str = "index"

    def __post_init__(self) -> None:
        check_int("run_envs: runs", self.runs, 1)
        check_int("run_envs: tabular_steps", self.tabular_steps, 1)
        check_int("run_envs: sb3_steps", self.sb3_steps, 1)
        if self.sb3_long_steps is not None:
            check_int("run_envs: sb3_long_steps", self.sb3_long_steps, 1)
            check_int("run_envs: sb3_long_seeds", self.sb3_long_seeds, 1)
        for e in self.sb3_long_envs:
            if e not in SB3_LONG_ENVS:
                raise AbshapeError(f"sb3_long_envs (--sb3-long-envs): {e!r} is not one of "
                                   f"{', '.join(SB3_LONG_ENVS)}")
        check_choice("sb3_long_obs", self.sb3_long_obs, SB3_LONG_OBS)


def execute_envs(spec_json: str) -> TaskOutput:
    """The ``"envs"`` task kind's worker: :func:`run_one`, as a run file's arrays and result."""
    result = run_one(json.loads(spec_json))
    arrays = {"eval_steps": np.asarray(result["eval_steps"], dtype=np.int64),
              "success": np.asarray(result["success_curves"][0], dtype=np.float64)}
    return TaskOutput(arrays, {"result": result})


register_task_kind("envs", execute_envs)


def _history(path: Path) -> list[dict[str, Any]]:
    """The timings of the earlier invocations into this folder (from its last summary)."""
    import json

    try:
        old = json.loads(path.read_text())["timing"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    earlier = list(old.pop("history", []))
    return [*earlier, {k: old[k] for k in ("runs_trained", "runs_skipped", "total_wall_s")
                       if k in old}]




class EnvsRun:
    """One run of the experiment: one stage (the cheapest curves first), then the summary."""

    def __init__(self, options: EnvsOptions, ctx: RunContext) -> None:
        if ctx.workers is not None:
            check_int("run_envs: workers", ctx.workers, 1)
        check_choice("on_change", ctx.on_change, ON_CHANGE)
        o = options
        self.options, self.ctx = o, ctx
        self.t_start = time.perf_counter()
        self.curves = experiment_curves(o.tabular_steps, o.sb3_steps, o.envs)
        wanted = [e for e in o.sb3_long_envs if o.envs is None or e in o.envs]
        self.long_curves = (() if o.sb3_long_steps is None
                            else sb3_long_curves(o.sb3_long_steps, wanted, o.sb3_long_obs))
        if any(c.learner.startswith("sb3-") for c in (*self.curves, *self.long_curves)):
            from abshape.experiments.envs_sb3 import sb3_installed

            if not sb3_installed():
                raise AbshapeError("reproduce envs needs Stable-Baselines3 and MiniGrid: pip "
                                   "install 'abshape[minigrid,sb3]'")
        self.workers = int(ctx.workers or available_cores())
        self.seeds = list(range(o.runs))
        self.fig_dir = ctx.out / FIGURE

    def _tasks(self) -> tuple[list[RunTask], dict[str, tuple[float, int, int]]]:
        """Every run's task, and each task's rank (by key): cost, curve, seed."""
        tasks, rank = [], {}
        long_seeds = list(range(self.options.sb3_long_seeds))
        for i, (c, c_seeds) in enumerate([*((c, self.seeds) for c in self.curves),
                                          *((c, long_seeds) for c in self.long_curves)]):
            for s in c_seeds:
                spec = c.spec(s)
                key = config_hash(spec)
                path = curve_run_path(self.fig_dir, c, s).relative_to(self.fig_dir)
                tasks.append(RunTask(FIGURE, c.name, s, s, json.dumps(spec), key, c.steps,
                                     file=str(path), kind="envs", meta={"spec": spec}))
                rank[key] = (run_cost(c), i, s)
        return tasks, rank

    def stages(self) -> Iterator[Stage]:
        """All runs at once, in processes (SB3 and the generic loop hold the GIL).

        The cheapest curves first, each curve's seeds together: an interrupted experiment has
        as many complete curves as it can (the summary shows those; a rerun resumes).
        """
        remove_temporaries(self.fig_dir)
        tasks, rank = self._tasks()
        yield Stage(tasks, pool="process", workers=self.workers, order=lambda t: rank[t.key],
                    desc=FIGURE, unit="run")

    def summarize(self, stats: SweepStats) -> EnvsResult:
        """``OUT/envs/summary.json``, the plots and ``section.md``."""
        o, curves = self.options, self.curves
        runs = summarize_runs(self.fig_dir, curves, self.seeds)
        envs = runs.to_dict()["envs"]
        settings = EnvsSettings(
            o.runs, o.tabular_steps, o.sb3_steps, self.workers, SB3_MEASURED_STEPS_PER_S,
            PER_KIND_TRUNCATION, sum(o.runs for c in curves if c.learner.startswith("sb3-")),
            sum(o.runs * run_cost(c) for c in curves if c.learner.startswith("sb3-")),
            tuple(envs))
        history = tuple(_history(self.fig_dir / "summary.json"))
        plots = {env: plot_env(e, self.fig_dir) for env, e in envs.items()}
        long = None
        if self.long_curves:
            long = Sb3LongSummary(o.sb3_long_steps, o.sb3_long_seeds, o.sb3_long_obs,
                                  {k: dict(v) for k, v in SB3_LONG_OPTIONS.items()},
                                  summarize_runs(self.fig_dir, self.long_curves,
                                                 list(range(o.sb3_long_seeds))))
        train_s = sum(c["train_s"] + c["eval_s"] for e in envs.values()
                      for c in e["curves"].values())
        timing = RunTiming.of(stats, train_s, time.perf_counter() - self.t_start, history)
        result = EnvsResult(runs, settings, timing, plots, long)
        atomic_write_json(self.fig_dir / "summary.json", result.to_dict())
        atomic_write_text(self.fig_dir / "section.md", result.section())
        return result


ENVS = register_experiment(ExperimentEntry(
    FIGURE, "The method on envs users bring (MiniGrid, toy-text) against their learners",
    EnvsOptions, EnvsRun, requires="abshape[minigrid,sb3]"))
"""``abshape reproduce envs``: the table's entry (options: :class:`EnvsOptions`)."""


def run_envs(out: str | os.PathLike[str] = "results", runs: int = SEEDS,
             workers: int | None = None, progress: bool = True, on_change: str = "error",
             *, tabular_steps: int = TABULAR_STEPS, sb3_steps: int = SB3_STEPS,
             envs: Sequence[str] | None = None, sb3_long_steps: int | None = None,
             sb3_long_seeds: int = SB3_LONG_SEEDS,
             sb3_long_envs: Sequence[str] = SB3_LONG_DEFAULT_ENVS,
             sb3_long_obs: str = "index") -> dict[str, Any]:
    """Run (or resume) the experiment and write ``OUT/envs/``: summary, plots, section.

    The generic driver (:func:`abshape.experiments.runner.run_experiment`) on
    :class:`EnvsOptions` made of these arguments (see its fields).

    Args:
        out: the results folder.
        runs: seeds per curve (seeds 0..runs-1).
        workers: parallel runs (processes; default: all cores); 1 runs in this process.
        progress: show a progress bar on stderr.
        on_change: ``"error"`` or ``"rerun"`` for run files made with other settings.
        tabular_steps: env steps of a tabular run.
        sb3_steps: env steps of an SB3 run.
        envs: only these env ids (default: all six).
        sb3_long_steps: with a budget, also the optional SB3 stage (:func:`sb3_long_curves`:
            the SB3 curves of :data:`SB3_LONG_ENVS` at this many steps, ``sb3_long_seeds``
            seeds), summarised apart under ``sb3_long`` and in its own table of the section;
            None (default): no such stage, and no ``sb3_long`` key.
        sb3_long_seeds: seeds per curve of that stage (0..sb3_long_seeds-1).
        sb3_long_envs: that stage's envs (of :data:`SB3_LONG_ENVS`; default
            :data:`SB3_LONG_DEFAULT_ENVS`).
        sb3_long_obs: what that stage's SB3 learners observe (:data:`SB3_LONG_OBS`).

    Returns:
        The summary (also ``OUT/envs/summary.json``).

    Raises:
        AbshapeError: for bad arguments (before any training), or a run file of other
            settings with ``on_change="error"``.
    """
    options = EnvsOptions(runs, tabular_steps, sb3_steps,
                          None if envs is None else tuple(envs), sb3_long_steps,
                          sb3_long_seeds, tuple(sb3_long_envs), sb3_long_obs)
    ctx = RunContext(Path(out), workers=workers, progress=progress, on_change=on_change)
    return drive(FIGURE, EnvsRun(options, ctx), ctx)


__getattr__ = moved_names(__name__)  # CurveSummary, Comparison: the records' former names

__all__ = [
    "ENVS",
    "EVALUATIONS",
    "EXTRA_COMPARISONS",
    "FIGURE",
    "MINIGRID_ENVS",
    "PER_KIND_TRUNCATION",
    "SB3_EVALUATIONS",
    "SB3_FEATURES_STEPS_PER_S",
    "SB3_LONG_DEFAULT_ENVS",
    "SB3_LONG_ENVS",
    "SB3_LONG_OBS",
    "SB3_LONG_OPTIONS",
    "SB3_LONG_SEEDS",
    "SB3_MEASURED_STEPS_PER_S",
    "SB3_STEPS",
    "SEEDS",
    "SHORT_EPSILON_FRACTION",
    "TABULAR_STEPS",
    "TOY_TEXT_ENVS",
    "VERSION",
    "Curve",
    "EnvComparison",
    "EnvCurveSummary",
    "EnvSummary",
    "EnvsOptions",
    "EnvsResult",
    "EnvsRun",
    "EnvsSettings",

    "RunRecord",
    "RunsSummary",
    "Sb3LongSummary",
    "Stat",
    "execute_envs",
    "experiment_curves",
    "run_envs",
    "run_one",
    "sb3_long_curves",
    "section_markdown",
    "slug",
    "summarize",
    "summarize_runs",
]
