"""``abshape reproduce minigrid``: the method in the setting MiniGrid papers report.

Random layouts (a new one every episode), the agent's 7x7x3 view through MiniGrid's docs' CNN,
PPO (abshape's lean PPO, SB3's algorithm; :data:`~abshape.experiments.envs_layouts.MINIGRID_PPO`,
the SB3 zoo's MiniGrid settings), and four curves per env (:data:`VARIANTS`): PPO, PPO + shaping
(Φ per layout, built at reset), PPO + count (MiniGrid's ``PositionBonus``), PPO + shaping +
count. Success is the greedy policy's on 50 held-out layouts (exact: one rollout per layout of
a deterministic env and policy) at each evaluation.

The experiment is three parts, as the one protocol wants them:

- **tasks** from a config: :meth:`MinigridConfig.tasks` (env x variant x seed), given to the
  protocol as tasks (:class:`~abshape.experiments.protocol.RunTask`) of the kind
  :data:`TASK_KIND` (``"ppo-layouts"``, :meth:`MinigridRun.stages`);
- **execute** one task: :func:`execute` (a run file's content, keyed by the task's spec),
  registered as that kind's worker (:func:`execute_ppo_layouts`), so that
  :func:`abshape.experiments.runner.run_pending` trains and resumes them, on the local pool or
  Ray, as it does every experiment's;
- **summarise**: :func:`summarise`, from :meth:`MinigridRun.summarize` (per env and variant:
  the mean held-out success at each evaluation with its 95% bootstrap CI, frames to
  :data:`THRESHOLD` success per seed, "never" kept as an outcome; P(faster) of each shaped
  curve against each unshaped one with its CI; across envs, rliable's IQM sample-efficiency
  curves with stratified-bootstrap CIs), then a plot per env and the report section
  (:func:`section_markdown`), which states the budget and sets the published numbers beside
  ours.

:func:`run_minigrid` runs it (``abshape reproduce minigrid [--frames N] [--seeds K]``, the
table's entry :mod:`abshape.experiments.minigrid_experiment`) through the protocol's driver
(:func:`abshape.experiments.runner.drive`): it resumes finished runs (one file per task,
``OUT/minigrid/ENV/VARIANT/seed-NNNN.npz``, written atomically; ``on_change`` as for every
experiment).

**Budget.** The default, :data:`FRAMES` frames per run x 5 envs x 4 curves x 5 seeds, fits in
90 minutes on two cores (two runs at once: about 42 minutes of CPU a core, measured in
docs/design.md). That is far below the 10^6-10^8 frames of the published numbers: the default
shows the start of learning, not its end, and the section says so.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError, available_cores
from abshape.envs.exploration import COUNT_SCALE
from abshape.experiments.experiment_config import config_hash
from abshape.experiments.protocol import (
    RunContext,
    RunTask,
    RunTiming,
    Stage,
    SweepStats,
    TaskOutput,
    register_task_kind,
)
from abshape.experiments.results import atomic_write_json, atomic_write_text, remove_temporaries
from abshape.experiments.runner import ON_CHANGE, drive
from abshape.validation import check_choice, check_int

ENVS: tuple[str, ...] = ("MiniGrid-DoorKey-8x8-v0", "MiniGrid-MultiRoom-N4-S5-v0",
                         "MiniGrid-KeyCorridorS3R3-v0", "MiniGrid-FourRooms-v0",
                         "MiniGrid-ObstructedMaze-1Dl-v0")
"""The five envs (ObstructedMaze-1Dl: one locked door, its key in sight, the ball behind it;
MultiRoom-N4-S5-v0 is the SB3 zoo's version)."""

VARIANTS: dict[str, tuple[bool, bool]] = {
    "PPO": (False, False), "PPO + shaping": (True, False),
    "PPO + count": (False, True), "PPO + shaping + count": (True, True)}
"""The four curves: name -> (shaped by Φ per layout, MiniGrid's count bonus)."""

FRAMES = 40_960
"""Default env steps per run (40 PPO updates of 8 envs x 128 steps); module docstring."""

SEEDS = 5
"""Default seeds per curve."""

EVALUATIONS = 8
"""Evaluations on the held-out layouts per run, after the one at frame 0."""

THRESHOLD = 0.5
"""The held-out success whose first frame P(faster) compares ("never" where not reached)."""

FIGURE = "minigrid"
"""The experiment's name and folder (``OUT/minigrid``)."""

TASK_KIND = "ppo-layouts"
"""The kind of its tasks (:func:`execute_ppo_layouts` executes them)."""

VERSION = 1
"""Bumped when a run's meaning changes (a new key: finished runs are retrained)."""


@dataclass(frozen=True)
class MinigridTask:
    """One run: an env, a curve, a seed (:meth:`spec` keys its run file)."""

    env: str
    variant: str
    seed: int
    frames: int
    eval_every: int
    learner: str
    n_heldout: int
    bonus_scale: float

    def spec(self) -> dict[str, Any]:
        """The task's settings, JSON-ready (its key is their hash)."""
        return {"experiment": "minigrid", "version": VERSION, **dataclasses.asdict(self)}

    def path(self, fig_dir: Path) -> Path:
        """``FIG_DIR/ENV/VARIANT/seed-NNNN.npz``."""
        return fig_dir / _slug(self.env) / _slug(self.variant) / f"seed-{self.seed:04d}.npz"


def _slug(text: str) -> str:
    """A file name of ``text``: lower case, ``-`` for anything but letters and digits.

    Example:
        >>> _slug("PPO + shaping + count"), _slug("MiniGrid-DoorKey-8x8-v0")
        ('ppo-shaping-count', 'minigrid-doorkey-8x8-v0')
    """
    out = "".join(c.lower() if c.isalnum() else "-" for c in text)
    while "--" in out:
        out = out.replace("--", "-")
    return out.strip("-")


@dataclass(frozen=True)
class MinigridConfig:
    """What ``reproduce minigrid`` runs (module docstring).

    Attributes:
        envs: MiniGrid ids (default :data:`ENVS`).
        frames: env steps per run.
        seeds: seeds per curve (0 .. seeds - 1).
        learner: ``ppo`` (abshape's) or ``sb3-ppo``.
        evaluations: held-out evaluations after frame 0.
        n_heldout: held-out layouts (>= 50).
        bonus_scale: the count bonus's scale.

    Example:
        >>> c = MinigridConfig(envs=("MiniGrid-FourRooms-v0",), frames=2048, seeds=2)
        >>> [(t.variant, t.seed) for t in c.tasks()][:3]
        [('PPO', 0), ('PPO', 1), ('PPO + shaping', 0)]
        >>> c.tasks()[0].eval_every
        256
    """

    envs: tuple[str, ...] = ENVS
    frames: int = FRAMES
    seeds: int = SEEDS
    learner: str = "ppo"
    evaluations: int = EVALUATIONS
    n_heldout: int = 50
    bonus_scale: float = COUNT_SCALE

    def __post_init__(self) -> None:
        from abshape.experiments.env_choices import LAYOUT_LEARNERS

        check_int("reproduce minigrid: --frames", self.frames, 1)
        check_int("reproduce minigrid: --seeds", self.seeds, 1)
        check_int("reproduce minigrid: evaluations", self.evaluations, 1)
        check_int("reproduce minigrid: n_heldout", self.n_heldout, 50)
        check_choice("reproduce minigrid: learner", self.learner, LAYOUT_LEARNERS)
        if not self.envs or any(not e.startswith("MiniGrid-") for e in self.envs):
            raise AbshapeError(f"reproduce minigrid: envs {list(self.envs)}: give MiniGrid ids")

    def tasks(self) -> list[MinigridTask]:
        """Every run, env by env, curve by curve, seed by seed."""
        every = max(1, self.frames // self.evaluations)
        return [MinigridTask(env, variant, seed, self.frames, every, self.learner,
                             self.n_heldout, self.bonus_scale)
                for env in self.envs for variant in VARIANTS for seed in range(self.seeds)]


def execute(task: MinigridTask) -> dict[str, Any]:
    """Train one task; its result (held-out success curve, kind, costs), JSON-ready."""
    from abshape.experiments.envs_layouts import plan_layouts_run, run_layouts_seed

    shaped, count = VARIANTS[task.variant]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = plan_layouts_run(task.env, layouts="random", learner=task.learner,
                                steps=task.frames, seeds=[task.seed], shaping=shaped,
                                bonus="count" if count else "none",
                                bonus_scale=task.bonus_scale if count else None,
                                eval_every=task.eval_every, n_heldout=task.n_heldout)
        run = run_layouts_seed(plan, task.seed)
    return {"eval_steps": list(plan.eval_points), **dataclasses.asdict(run)}


def task_from_spec(spec: Mapping[str, Any]) -> MinigridTask:
    """The :class:`MinigridTask` of its :meth:`~MinigridTask.spec` (the inverse).

    Example:
        >>> t = MinigridConfig(envs=("MiniGrid-FourRooms-v0",), frames=64, seeds=1).tasks()[1]
        >>> task_from_spec(json.loads(json.dumps(t.spec()))) == t
        True
    """
    names = {f.name for f in dataclasses.fields(MinigridTask)}
    return MinigridTask(**{k: v for k, v in spec.items() if k in names})


def execute_ppo_layouts(spec_json: str) -> TaskOutput:
    """The ``"ppo-layouts"`` task kind's worker: :func:`execute`, as a run file's content.

    The arrays are the held-out success curve (``success``) at its frames (``eval_steps``);
    the metadata's ``result`` is :func:`execute`'s whole result.
    """
    result = execute(task_from_spec(json.loads(spec_json)))
    return TaskOutput({"eval_steps": np.asarray(result["eval_steps"], dtype=np.int64),
                       "success": np.asarray(result["curve"], dtype=np.float64)},
                      {"result": result})


register_task_kind(TASK_KIND, execute_ppo_layouts)


def run_task(task: MinigridTask) -> RunTask:
    """The protocol's task of one run: kind :data:`TASK_KIND`, its file under ``OUT/minigrid``.

    Its key is the SHA-256 of :meth:`MinigridTask.spec` (the key the run files record).
    """
    spec = task.spec()
    return RunTask(FIGURE, f"{_slug(task.env)}/{_slug(task.variant)}", task.seed, task.seed,
                   json.dumps(spec), config_hash(spec), task.frames,
                   file=str(task.path(Path())), kind=TASK_KIND, meta={"spec": spec})


def _load(path: Path) -> dict[str, Any]:
    from abshape.experiments.results import load_run_meta

    result: dict[str, Any] = load_run_meta(path)["result"]
    return result


def frames_to(eval_steps: list[int], curve: list[float], threshold: float = THRESHOLD
              ) -> int | None:
    """The first evaluation's frame with held-out success >= ``threshold`` (None: never).

    Example:
        >>> frames_to([0, 10, 20], [0.0, 0.6, 0.4]), frames_to([0, 10], [0.0, 0.2])
        (10, None)
    """
    for step, s in zip(eval_steps, curve, strict=True):
        if s >= threshold:
            return int(step)
    return None


def _mean_ci(curves: np.ndarray, reps: int) -> tuple[list[float], list[list[float]]]:
    """Mean over seeds at each point, and its 95% percentile-bootstrap CI (seeds resampled)."""
    from abshape.experiments.aggregate import get_interval_estimates

    def mean(s: np.ndarray) -> np.ndarray:  # (batch, runs, tasks, points) -> (batch, points)
        return np.asarray(s.mean(axis=(-3, -2)))

    point, cis = get_interval_estimates({"x": curves[:, None, :]}, mean, reps=reps,
                                        vectorized=True)
    ci = np.asarray(cis["x"], dtype=float)
    return ([float(v) for v in np.ravel(point["x"])],
            [[float(a), float(b)] for a, b in zip(ci[0], ci[1], strict=True)])


@dataclass(frozen=True)
class MinigridCurveSummary:
    """One curve of one env (``summary.json``: ``envs.ENV.curves.CURVE``; its keys in order).

    Attributes:
        eval_steps: the frames of the evaluations.
        success_mean: the held-out success at each, mean over seeds.
        success_ci95: its 95% bootstrap CI at each, ``[low, high]``.
        final_success: each seed's final held-out success.
        final: their mean and std.
        frames_to_threshold: per seed, the frames to :data:`THRESHOLD` (None: never).
        heldout_kind: ``exact`` or ``rollouts``.
        train_s: seconds of the training, all seeds.
        eval_s: seconds of the evaluations, all seeds.
        potential_builds: Φ built (one per layout).
        potential_s: seconds of those builds.
    """

    eval_steps: list[int]
    success_mean: list[float]
    success_ci95: list[list[float]]
    final_success: list[float]
    final: dict[str, float | None]
    frames_to_threshold: list[int | None]
    heldout_kind: str
    train_s: float
    eval_s: float
    potential_builds: int
    potential_s: float

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


@dataclass(frozen=True)
class MinigridEnvSummary:
    """One env's curves and comparisons (``summary.json``: ``envs.ENV``).

    Attributes:
        env: the MiniGrid id.
        curves: per variant, its summary.
        p_faster: per comparison (``"SHAPED vs BASE"``), P(faster) with its 95% CI.
        shaping_wins: whether a shaped variant is faster than both unshaped ones.
    """

    env: str
    curves: dict[str, MinigridCurveSummary]
    p_faster: dict[str, dict[str, float]]
    shaping_wins: bool

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return {"env": self.env, "curves": {k: c.to_dict() for k, c in self.curves.items()},
                "p_faster": self.p_faster, "shaping_wins": self.shaping_wins}


@dataclass(frozen=True)
class MinigridRuns:
    """The summary of the run files: per env, across envs (:func:`summarise_runs`).

    Attributes:
        envs: per env, its summary.
        aggregate: the IQM curves across envs with their CIs.
        shaping_wins: the envs where shaping wins.
        threshold: :data:`THRESHOLD`.
    """

    envs: tuple[MinigridEnvSummary, ...]
    aggregate: dict[str, Any]
    shaping_wins: int
    threshold: float

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (``envs`` by env id, ``aggregate``, ``shaping_wins``, ``threshold``)."""
        return {"envs": {e.env: e.to_dict() for e in self.envs}, "aggregate": self.aggregate,
                "shaping_wins": self.shaping_wins, "threshold": self.threshold}


def summarise_runs(config: MinigridConfig,
                   results: dict[tuple[str, str, int], dict[str, Any]],
                   reps: int = 2000) -> MinigridRuns:
    """Per env and curve: success vs frames with CIs, frames to success, P(faster); across envs.

    Args:
        config: the experiment.
        results: ``(env, variant, seed) -> execute()``'s result, for every task.
        reps: bootstrap replications.
    """
    from abshape.experiments.stats import mean_std, probability_of_improvement_ci

    envs: list[MinigridEnvSummary] = []
    for env in config.envs:
        curves: dict[str, MinigridCurveSummary] = {}
        for variant in VARIANTS:
            rs = [results[(env, variant, s)] for s in range(config.seeds)]
            steps = list(rs[0]["eval_steps"])
            matrix = np.array([r["curve"] for r in rs], dtype=float)
            mean, ci = _mean_ci(matrix, reps)
            final = [float(r["curve"][-1]) for r in rs]
            curves[variant] = MinigridCurveSummary(
                steps, mean, ci, final, mean_std(final),
                [frames_to(steps, r["curve"]) for r in rs], rs[0]["kind"],
                sum(r["train_s"] for r in rs), sum(r["eval_s"] for r in rs),
                sum(r["potential_builds"] for r in rs), sum(r["potential_s"] for r in rs))
        faster: dict[str, Any] = {}
        for shaped in ("PPO + shaping", "PPO + shaping + count"):
            for base in ("PPO", "PPO + count"):
                faster[f"{shaped} vs {base}"] = probability_of_improvement_ci(
                    curves[shaped].frames_to_threshold, curves[base].frames_to_threshold,
                    n_resamples=reps)
        wins = any(all(faster[f"{s} vs {b}"]["ci_low"] > 0.5 for b in ("PPO", "PPO + count"))
                   for s in ("PPO + shaping", "PPO + shaping + count"))
        envs.append(MinigridEnvSummary(env, curves, faster, wins))
    return MinigridRuns(tuple(envs), _aggregate(config, results, reps),
                        sum(e.shaping_wins for e in envs), THRESHOLD)


def summarise(config: MinigridConfig, results: dict[tuple[str, str, int], dict[str, Any]],
              reps: int = 2000) -> dict[str, Any]:
    """:func:`summarise_runs` as ``summary.json``'s object (its ``envs`` ... ``threshold``)."""
    return summarise_runs(config, results, reps).to_dict()


def _aggregate(config: MinigridConfig, results: dict[tuple[str, str, int], dict[str, Any]],
               reps: int) -> dict[str, Any]:
    """Rliable's IQM sample-efficiency curves over seeds x envs, stratified bootstrap CIs."""
    from abshape.experiments.aggregate import iqm_sample_efficiency

    scores = {v: np.array([[results[(e, v, s)]["curve"] for e in config.envs]
                           for s in range(config.seeds)], dtype=float) for v in VARIANTS}
    iqm, cis = iqm_sample_efficiency(scores, reps=reps)
    return {"iqm_success": {v: [float(x) for x in np.ravel(iqm[v])] for v in VARIANTS},
            "iqm_ci95": {v: np.asarray(cis[v], dtype=float).tolist() for v in VARIANTS}}


def plot_env(entry: dict[str, Any], fig_dir: Path) -> list[str]:
    """Held-out success vs frames, the four curves with their 95% CIs: ``FIG_DIR/ENV.png|svg``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from abshape.experiments.plots import save_figure

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, c in entry["curves"].items():
        x = np.asarray(c["eval_steps"], dtype=float)
        ci = np.asarray(c["success_ci95"], dtype=float)
        ax.plot(x, c["success_mean"], label=name)
        ax.fill_between(x, ci[:, 0], ci[:, 1], alpha=0.2)
    ax.set_xlabel("frames (env steps)")
    ax.set_ylabel("success on 50 held-out layouts (greedy, exact)")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{entry['env']}: mean, 95% bootstrap CI", fontsize=9)
    fig.tight_layout()
    return [str(p) for p in save_figure(fig, fig_dir / _slug(entry["env"]))]


PUBLISHED: tuple[tuple[str, str, str, str], ...] = (
    ("MiniGrid-MultiRoom-N4-S5-v0", "SB3 zoo PPO: marked \"Unsolved\" at 10M steps",
     "FlatObsWrapper + MLP, normalised, 8 envs, n_steps 128, lr 2.5e-4 (minigrid-defaults)",
     "rl_zoo3 2.0 hyperparams/ppo.yml"),
    ("MiniGrid-FourRooms-v0", "SB3 zoo PPO: 0.57 ± 0.31 (mean episode return) at 5M steps",
     "as above, n_steps 512", "the SB3 zoo's benchmark table, as issue 23 quotes it (not "
     "re-checked in this session); budget 5e6 in rl_zoo3 2.0 hyperparams/ppo.yml"),
    ("MiniGrid-ObstructedMaze-2Dlh-v0", "SB3 zoo PPO: marked \"Unsolved\" at 10M steps "
     "(a harder maze than our 1Dl)", "as for MultiRoom", "rl_zoo3 2.0 hyperparams/ppo.yml"),
    ("MiniGrid-KeyCorridorS3R1-v0", "SB3 zoo PPO budget 5e5 steps (no score given there; our "
     "S3R3 has 3 rooms a side)", "as for MultiRoom", "rl_zoo3 2.0 hyperparams/ppo.yml"),
    ("the 12 hardest MiniGrid tasks", "BeBold (count-difference intrinsic reward) solves all "
     "12 with 120M env steps; the previous state of the art solved half",
     "IMPALA-style actor-critic, procedurally generated layouts",
     "Zhang et al., BeBold: Exploration Beyond the Boundary of Explored Regions, "
     "arXiv:2012.08621"),
)
"""Published MiniGrid numbers set beside ours: (env, number, setting, source)."""


def _fmt_frames(values: list[int | None]) -> str:
    reached = [v for v in values if v is not None]
    return (f"{len(reached)}/{len(values)}" + (f", median {int(np.median(reached)):,}"
                                                 if reached else ""))


def section_markdown(summary: dict[str, Any]) -> str:
    """The report section: the budget, our numbers, P(faster), the published numbers."""
    s = summary["settings"]
    lines = [
        "## MiniGrid as papers run it (`reproduce minigrid`)", "",
        f"Random layouts (a new one every episode), the 7x7x3 view through MiniGrid's docs' CNN, "
        f"{s['learner']} with the SB3 zoo's MiniGrid settings, {s['frames']:,} frames per run, "
        f"{s['seeds']} seeds per curve, success of the greedy policy on {s['n_heldout']} "
        f"held-out layouts (seeds disjoint from training; exact). Budget: "
        f"{s['runs']} runs, {summary['timing']['train_wall_s'] / 60:.1f} min of wall time on "
        f"{s['workers']} workers. Published numbers below are at 10^6-10^8 frames: our budget "
        "shows the start of learning, not its end.", "",
        "| env | curve | final held-out success (mean ± std) | 95% CI of the mean | "
        f"reached {summary['threshold']:g} (seeds, median frames) |",
        "|---|---|---|---|---|"]
    for env, e in summary["envs"].items():
        for name, c in e["curves"].items():
            f = c["final"]
            ci = c["success_ci95"][-1]
            lines.append(f"| {env} | {name} | {f['mean']:.3f} ± {f['std']:.3f} | "
                         f"[{ci[0]:.3f}, {ci[1]:.3f}] | {_fmt_frames(c['frames_to_threshold'])} |")
    lines += [""] + [f"![{env}]({_slug(env)}.png)" for env in summary["envs"]]
    lines += ["", f"P(faster) to {summary['threshold']:g} held-out success (\"never\" ranked "
              "last), with its 95% bootstrap CI:", "",
              "| env | comparison | P(faster) | 95% CI |", "|---|---|---|---|"]
    for env, e in summary["envs"].items():
        for name, p in e["p_faster"].items():
            lines.append(f"| {env} | {name} | {p['p']:.2f} | [{p['ci_low']:.2f}, "
                         f"{p['ci_high']:.2f}] |")
    n = len(summary["envs"])
    lines += ["", f"Shaping (alone or with count) is faster than both PPO and PPO + count "
              f"(CI above 0.5) on {summary['shaping_wins']} of {n} envs."
              + ("" if summary["shaping_wins"] >= min(3, n) else
                 " Where it is not, no curve reached the threshold often enough to tell them "
                 "apart within this budget (see the table), or the curves are close."), "",
              "Published numbers, with their settings (not the same setting as ours: see "
              "each):", "", "| env | number | setting | source |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in PUBLISHED]
    return "\n".join(lines) + "\n"


def minigrid_config(*, frames: int | None = None, seeds: int | None = None,
                    runs: int | None = None, envs: Sequence[str] | None = None,
                    learner: str = "ppo") -> MinigridConfig:
    """The :class:`MinigridConfig` of the command's options (None: the defaults).

    Raises:
        AbshapeError: ``runs`` and ``seeds`` both given and different, or a bad value.
    """
    if runs is not None and seeds is not None and runs != seeds:
        raise AbshapeError(f"--runs {runs} and --seeds {seeds} disagree; give one")
    return MinigridConfig(envs=tuple(envs) if envs else ENVS,
                          frames=FRAMES if frames is None else frames,
                          seeds=seeds or runs or SEEDS, learner=learner)


@dataclass(frozen=True)
class MinigridResult:
    """The summary of a run of ``abshape reproduce minigrid`` (``OUT/minigrid/summary.json``).

    Attributes:
        runs: per env and across envs (``envs``, ``aggregate``, ``shaping_wins``,
            ``threshold``).
        config: the experiment's config.
        n_runs: its runs (``settings.runs``).
        workers: runs at once.
        timing: the invocation's timing.
        plots: per env, its plot files.
    """

    runs: MinigridRuns
    config: MinigridConfig
    n_runs: int
    workers: int
    timing: RunTiming
    plots: dict[str, list[str]]

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s object."""
        settings = {**dataclasses.asdict(self.config), "runs": self.n_runs,
                    "workers": self.workers, "variants": list(VARIANTS)}
        return {**self.runs.to_dict(), "settings": settings, "timing": self.timing.to_dict(),
                "plots": self.plots}

    def section(self) -> str:
        """Its section of the report (``section.md``: :func:`section_markdown`)."""
        return section_markdown(self.to_dict())


class MinigridRun:
    """One run of the experiment (:class:`~abshape.experiments.protocol.ExperimentRun`).

    One stage of every task (processes, ``ctx.workers`` at once, default all cores), then
    :meth:`summarize`. Every env, its extras and its Φ are checked when it is made, before any
    training.
    """

    def __init__(self, config: MinigridConfig, ctx: RunContext) -> None:
        from abshape.experiments.envs_layouts import plan_layouts_run

        self.t_start = time.perf_counter()
        check_choice("on_change", ctx.on_change, ON_CHANGE)
        if ctx.workers is not None:
            check_int("reproduce minigrid: workers", ctx.workers, 1)
        for env in config.envs:
            plan_layouts_run(env, layouts="random", learner=config.learner, steps=1, seeds=[0])
        self.config, self.ctx = config, ctx
        self.workers = int(ctx.workers or available_cores())
        self.fig_dir = ctx.out / FIGURE
        self.tasks = config.tasks()

    def stages(self) -> Iterator[Stage]:
        """All runs at once, in processes, env by env, curve by curve, seed by seed."""
        remove_temporaries(self.fig_dir)
        tasks = [run_task(t) for t in self.tasks]
        rank = {t.key: i for i, t in enumerate(tasks)}
        yield Stage(tasks, pool="process", workers=self.workers, order=lambda t: rank[t.key],
                    desc=FIGURE, unit="run")

    def summarize(self, stats: SweepStats) -> MinigridResult:
        """Write ``OUT/minigrid/summary.json``, a plot per env and ``section.md``."""
        config, fig_dir = self.config, self.fig_dir
        results = {(t.env, t.variant, t.seed): _load(t.path(fig_dir)) for t in self.tasks}
        runs = summarise_runs(config, results)
        envs = runs.to_dict()["envs"]
        train_s = sum(c["train_s"] + c["eval_s"] for e in envs.values()
                      for c in e["curves"].values())
        plots = {env: plot_env(e, fig_dir) for env, e in envs.items()}
        timing = RunTiming.of(stats, train_s, time.perf_counter() - self.t_start)
        result = MinigridResult(runs, config, len(self.tasks), self.workers, timing, plots)
        atomic_write_json(fig_dir / "summary.json", result.to_dict())
        atomic_write_text(fig_dir / "section.md", result.section())
        return result


def run_minigrid(out: str | os.PathLike[str] = "results", runs: int | None = None,
                 workers: int | None = None, progress: bool = True, on_change: str = "error",
                 *, frames: int | None = None, seeds: int | None = None,
                 envs: tuple[str, ...] | list[str] | None = None,
                 learner: str = "ppo", backend: str = "local",
                 address: str | None = None) -> dict[str, Any]:
    """Run (or resume) the experiment; write ``OUT/minigrid/``: runs, summary, plots, section.

    The protocol's driver (:func:`abshape.experiments.runner.drive`) on a
    :class:`MinigridRun` of :func:`minigrid_config`'s config.

    Args:
        out: the results folder.
        runs: seeds per curve (``--runs``; ``seeds`` is the same, ``--seeds``).
        workers: runs at once (processes; default: all cores); 1 runs in this process.
        progress: a progress bar over runs on stderr.
        on_change: ``"error"`` or ``"rerun"`` for run files of other settings.
        frames: env steps per run (default :data:`FRAMES`).
        seeds: seeds per curve (default :data:`SEEDS`).
        envs: the envs (default :data:`ENVS`).
        learner: ``ppo`` or ``sb3-ppo``.
        backend: ``"local"`` or ``"ray"`` (each Ray worker needs ``abshape[minigrid,deep]``).
        address: the Ray cluster's address.

    Returns:
        The summary (also ``OUT/minigrid/summary.json``).

    Raises:
        AbshapeError: for bad arguments (before any training), or a run file of other
            settings with ``on_change="error"``.
    """
    check_choice("on_change", on_change, ON_CHANGE)
    config = minigrid_config(frames=frames, seeds=seeds, runs=runs, envs=envs, learner=learner)
    ctx = RunContext(Path(out), workers=workers, progress=progress, on_change=on_change,
                     backend=backend, address=address)
    return drive(FIGURE, MinigridRun(config, ctx), ctx)
