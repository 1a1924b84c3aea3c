"""Figure 6: the interaction task in continuous space, Dueling DQN with and without shaping.

The hierarchy (SPEC §1.5, §2.5, §3): the room level (the room MDP with interact, times the task)
is learnt by tabular Q-learning; its passive values shape the grid level (the grid with
interact, times the task), learnt by active-passive Q-learning; the grid level's passive values
shape the continuous robot, learnt by Dueling DQN with Φ(obs) = V_grid(φ0(obs)),
V_grid = max_a Q_passive,grid (Eq. 3). The baseline is the same Dueling DQN without shaping.

The grid level that makes the potential starts in every (cell, q) and learns 3M steps
(:data:`POTENTIAL_GRID_CONFIG`, ``grid_starts="uniform"``): the reference grid level (130k
steps from the start cell) has values only along its own path, which left the robot without a
signal almost everywhere and shaping did not help (0.02 vs 0.08 greedy success, 5 seeds).

``fig6-grid`` is the same task one level up, tabular and fast: Q-learning, Delayed Q and
active-passive Q-learning shaped by the room level ("shaped").

Both are success-rate experiments of the common pipeline: a JSON config
(``abshape/experiments/configs/fig6.json`` and ``fig6-grid.json``, a
:class:`~abshape.experiments.experiment_config.SuccessConfig`: ``abshape config show fig6-grid``),
run by
:func:`run_success`. Every run is a task keyed by the SHA-256 of its spec (a
:class:`~abshape.experiments.tasks.TaskSpec` of the ``office`` domain for the tabular curves, a
:class:`~abshape.experiments.tasks.RobotTaskSpec` for the Dueling DQN ones), trained and resumed
by the runner (:func:`abshape.experiments.runner.run_pending`); the run files keep their names
``OUT/FIG/runs/CURVE_seedN.npz`` and also record the ``settings_hash`` they always had, so saved
runs resume. The summary ``OUT/FIG/summary.json`` is a
:class:`~abshape.experiments.summary.SuccessFigureSummary`, its verdict a check of
:data:`abshape.experiments.verdicts.CHECKS`; the plot ``OUT/FIG/FIG.png`` and ``.svg``.
:func:`run_fig6` and :func:`run_fig6_grid` run the packaged configs with keyword changes.
The exploring-starts grid level is :func:`abshape.envs.office.office_exploring_grid`, the
potential Φ = V_grid ∘ φ0 :meth:`abshape.shaping.FunctionMapping.potential`.

torch is imported only through :mod:`abshape.agents.dqn`, inside the functions that train.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.dqn.dqn_config import DQNConfig
from abshape.agents.dqn.results import DQNRunResult
from abshape.agents.results import RunResult
from abshape.core import AbshapeError
from abshape.envs.office import (
    OFFICE_FAIL_PROBS,
    OFFICE_GAMMAS,
    OFFICE_TIME_LIMITS,
    grid_to_rooms_mapping,
    make_office_env,
    office_exploring_grid,
    office_product,
    office_task,
)
from abshape.experiments.experiment_config import (
    GRID_STARTS,
    LevelSpec,
    SuccessConfig,
    grid_curve_config,
    load_config,
    robot_dqn_config,
)
from abshape.experiments.protocol import RunContext, Stage, TaskOutput, register_task_kind
from abshape.experiments.results import (
    META_KEY,
    atomic_write_json,
    load_arrays,
    load_run,
    remove_temporaries,
)
from abshape.experiments.runner import ON_CHANGE, SweepStats, run_experiment
from abshape.experiments.summary import (
    SuccessCurveSummary,
    SuccessFigureSummary,
    dqn_success_summary,
    tabular_success_summary,
)
from abshape.experiments.tasks import RobotTaskSpec, RunTask, ShapingTaskSpec, TaskSpec
from abshape.experiments.verdicts import decide_success_claim, median_steps, success_verdict
from abshape.hierarchy import Level, train_hierarchy
from abshape.history import (
    fig6_grid_settings_hash,
    fig6_robot_settings_hashes,
    moved_names,
    without_later_defaults,
)
from abshape.validation import check_choice, check_int

ROOMS_CONFIG = TabularConfig(
    "q_learning", total_steps=10_000, time_limit=OFFICE_TIME_LIMITS["rooms"], alpha_start=0.1,
    alpha_end=0.01, epsilon_start=1.0, epsilon_end=0.0, eval_every=1000, eval_episodes=10)
"""The room level [ref: 10k steps; SPEC §3 abstract levels: Q-learning, α .1→.01, ε 1→0]
(``rooms`` of ``fig6.json`` and ``fig6-grid.json``)."""

GRID_CONFIG = TabularConfig(
    "active_passive", total_steps=130_000, time_limit=OFFICE_TIME_LIMITS["grid"],
    alpha_start=0.1, alpha_end=0.05, epsilon_start=1.0, epsilon_end=0.1,
    epsilon_decay_steps=100_000, eval_every=2000, eval_episodes=10)
"""The grid level, shaped by the room level [ref office2-1sh: 130k steps, α .1→.05,
ε 1→.1 over 100k, γ .98, time limit 70]."""

POTENTIAL_GRID_CONFIG = GRID_CONFIG.replace(total_steps=3_000_000,
                                            epsilon_decay_steps=2_300_000, eval_every=100_000)
"""The grid level that makes fig6's potential (with exploring starts, ``grid_starts="uniform"``).

:data:`GRID_CONFIG` from the start cell learns values only along its own path: V_grid was 0 in
74% of the steps of a random robot, with cliffs of F ≈ −Φ at the path's edges, and shaped
Dueling DQN reached 0.03 greedy success (3 seeds). Started uniformly and trained 3M steps
(about 0.2 s per seed; the tabular kernels are fast) the learnt values match value iteration
(mean |V − V*| 0.007); shaped Dueling DQN then reached 0.82 final greedy success (5 seeds,
80% after a median 120k steps) against 0.08 unshaped."""

VARIANTS = ("dqn", "dqn_shaped")
GRID_VARIANTS = ("q_learning", "delayed_q", "shaped")
ROBOT_HEAD_INDEX = 5
"""The automaton state's entry in the robot product's observation."""
POTENTIAL_TIME_SCALE: float | None = None
"""Default robot steps per grid cell for fig6's potential (:func:`robot_potential`); None: the
paper's Φ = V_grid as learnt. Measured: a grid-guided robot needs k ≈ 3.3-3.7 steps per cell
(v = 0.6-0.4), and with V_grid exact at γ_grid = 0.98 crossing a cell at that pace is indeed
penalised (γ^k Φ(next) − Φ(cur) < 0 in 58-80% of the cells crossed); but k = 3.5 changed little
(3 seeds, greedy success 0.63 with vs 0.77 without, exact V_grid; 0.17 vs 0.03 with the
reference learnt V_grid), so the default leaves the values as learnt."""



def fig6_dqn_config(steps: int = 200_000, passive: bool = True,
                    **changes: Any) -> DQNConfig:
    """The Dueling DQN of Fig. 6 (SPEC §2.5; reference: 3 x 64 ReLU, batch 64, γ .99).

    :func:`abshape.experiments.experiment_config.robot_dqn_config`, the learner of fig6's curves.

    Example:
        >>> cfg = fig6_dqn_config(10_000)
        >>> cfg.total_steps, cfg.hidden, cfg.train_freq, cfg.passive
        (10000, (64, 64, 64), 4, True)
    """
    cfg: DQNConfig = robot_dqn_config(steps, passive=passive, **changes)
    return cfg


def make_robot_env(time_limit: int = OFFICE_TIME_LIMITS["robot"]
                   ) -> tuple[gym.Env[Any, Any], int]:
    """The continuous robot times the office task, with its time limit: (env, head index)."""
    env = gym.wrappers.TimeLimit(make_office_env("robot"), max_episode_steps=int(time_limit))
    return env, ROBOT_HEAD_INDEX


def rescale_discount(values: np.ndarray, gamma_from: float, gamma_to: float) -> np.ndarray:
    """Re-express goal-MDP values learnt at discount γ at another discount γ': V^(ln γ'/ln γ).

    In a goal MDP with reward 1 on reaching the goal, V(s) = E[γ^(τ-1)] (τ the steps to the
    goal, 0 where it is never reached), so for a deterministic τ the transform gives exactly
    γ'^(τ-1), the value at γ'; for a random τ it is an approximation (Jensen). Negative values
    (noise in learnt tables) are clipped to 0. This is the time-scale fix of fig6: the grid
    level's values (γ_grid = 0.98 per cell) become a potential for a robot that needs k
    steps of discount γ per cell, γ' = γ^k (:func:`robot_potential`, ``time_scale``).

    Example:
        >>> v = 0.98 ** np.arange(4.0)            # 0, 1, 2, 3 steps from the goal
        >>> np.allclose(rescale_discount(v, 0.98, 0.95), 0.95 ** np.arange(4.0))
        True
    """
    for name, g in (("gamma_from", gamma_from), ("gamma_to", gamma_to)):
        if not 0.0 < g < 1.0:
            raise AbshapeError(f"{name} is {g}; the discount transform needs 0 < γ < 1")
    power = np.log(gamma_to) / np.log(gamma_from)
    return np.asarray(np.clip(np.asarray(values, dtype=np.float64), 0.0, None) ** power)


def robot_potential(v_grid: np.ndarray, time_scale: float | None = None,
                    robot_gamma: float = 0.99, grid_gamma: float = OFFICE_GAMMAS["grid"]
                    ) -> Callable[[np.ndarray], float]:
    """Φ(obs) = V_grid(φ0(obs)) for robot-product observations (Eq. 3).

    Args:
        v_grid: the grid product's values (learnt at discount ``grid_gamma``).
        time_scale: robot steps per grid step k, or None (the paper's Φ, V_grid as learnt).
            With k, V_grid is re-expressed at the discount γ_robot^k
            (:func:`rescale_discount`), so that along a path the robot follows at k steps per
            cell, γ^k Φ(next) ≈ Φ(current): crossing a cell at the robot's pace is no longer
            penalised (measured in fig6: k ≈ 3.3-3.7 at v = 0.4-0.6; see SPEC §2.5).
        robot_gamma: the robot learner's discount γ.
        grid_gamma: the discount the grid values were learnt with.

    Example:
        >>> import math
        >>> from abshape.envs.office import office_product
        >>> n = office_product("grid").n_states
        >>> potential = robot_potential(np.full(n, 0.5), time_scale=2.0)
        >>> obs, _ = make_robot_env()[0].reset(seed=0)
        >>> abs(potential(obs) - 0.5 ** (2 * math.log(0.99) / math.log(0.98))) < 1e-12
        True
    """
    if time_scale is not None:
        if not time_scale > 0.0:
            raise AbshapeError(f"time_scale is {time_scale}; give robot steps per grid step > 0 "
                               "(or None for the untransformed values)")
        v_grid = rescale_discount(v_grid, grid_gamma, robot_gamma ** float(time_scale))
    from abshape.envs.robot import robot_grid_mapping

    phi = robot_grid_mapping(n_q=office_task().n_states)
    values = np.asarray(v_grid, dtype=np.float64)
    if values.shape != (phi.n_abstract,):
        raise AbshapeError(f"V_grid has shape {values.shape}; the grid product has "
                           f"{phi.n_abstract} states")
    return phi.potential(values)



def train_grid_levels(seeds: Sequence[int], grid_config: TabularConfig = GRID_CONFIG,
                      rooms_config: TabularConfig = ROOMS_CONFIG,
                      workers: int | None = None, grid_starts: str = "start"
                      ) -> tuple[list[RunResult], list[RunResult]]:
    """Rooms then grid (shaped by the rooms' passive values): (rooms runs, grid runs).

    ``grid_starts``: ``"start"`` (the map's start cell, the reference setting) or
    ``"uniform"`` (exploring starts: every cell with every automaton state but accept and sink,
    :func:`exploring_starts`), so that the grid level learns values where the robot goes and
    not only along its own path (see :func:`run_fig6`).
    """
    check_choice("grid_starts", grid_starts, GRID_STARTS)
    rooms = office_product("rooms")
    grid = office_exploring_grid() if grid_starts == "uniform" else office_product("grid")
    levels = [Level("rooms", rooms, rooms_config),
              Level("grid", grid, grid_config, mapping=grid_to_rooms_mapping())]
    result = train_hierarchy(levels, seeds, workers=workers)
    return list(result.runs[0]), list(result.runs[1])



CHECKPOINT_EVERY = 20_000
"""Env steps between the checkpoints of a fig6 DQN run (at the next episode end): an interrupted
run resumes from its last one, bit for bit, losing at most this many steps."""


def _checkpoint_base(run_path: Path) -> Path:
    """Where run file ``X.npz`` keeps its checkpoint while it trains: ``X_ckpt.pt/.json``."""
    return run_path.with_name(f"{run_path.stem}_ckpt")


def _remove_checkpoint(base: Path) -> None:
    for suffix in (".json", ".pt"):  # the JSON first: without it the checkpoint is incomplete
        base.with_suffix(suffix).unlink(missing_ok=True)



def _run_dqn_task(spec: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """One DQN run from fig6's settings dict: returns the run's arrays (:func:`_train_robot`)."""
    return _train_robot(spec).to_arrays()


def execute_robot_spec(spec: RobotTaskSpec) -> DQNRunResult:
    """Train the Dueling DQN run of a task spec, checkpointing as ``spec.run`` says.

    The runner's worker for fig6's runs, through :func:`abshape.experiments.tasks.execute_spec`.
    """
    return _train_robot({**spec.settings, **spec.run})


def _train_robot(spec: Mapping[str, Any]) -> DQNRunResult:
    """One DQN run: the settings (``config``, ``seed``, ``time_limit``, ``v_grid``...).

    With ``spec["checkpoint"]`` (a path without suffix) and ``spec["settings_hash"]`` the run
    checkpoints every ``spec["checkpoint_every"]`` steps (default :data:`CHECKPOINT_EVERY`) and,
    if a complete checkpoint with the same settings hash is there, resumes from it
    (bit-identical to an uninterrupted run).
    """
    from abshape.agents.dqn import load_checkpoint, save_checkpoint, set_torch_threads, train_dqn

    set_torch_threads(1)
    cfg = DQNConfig.from_dict(spec["config"])
    env, head = make_robot_env(spec["time_limit"])
    eval_env, _ = make_robot_env(spec["time_limit"])
    potential = None if spec["v_grid"] is None else robot_potential(
        np.asarray(spec["v_grid"]), time_scale=spec.get("potential_time_scale"),
        robot_gamma=cfg.gamma)
    ckpt = spec.get("checkpoint")
    key = spec.get("settings_hash")
    resume = None
    sink = None
    if ckpt is not None:
        base = Path(ckpt)
        if base.with_suffix(".json").exists() and base.with_suffix(".pt").exists():
            try:
                tensors, meta = load_checkpoint(base)
            except (AbshapeError, OSError, ValueError, RuntimeError):
                tensors, meta = {}, {}  # unreadable: start afresh, it is overwritten
            if meta.get("settings_hash") == key:
                resume = (tensors, meta)

        def sink(tensors: dict[str, Any], meta: dict[str, Any]) -> None:
            save_checkpoint(base, tensors, dict(meta, settings_hash=key))

    run = train_dqn(env, cfg, seed=spec["seed"], potential=potential, eval_env=eval_env,
                    head_index=head, n_heads=office_task().n_states,
                    checkpoint_every=(int(spec.get("checkpoint_every", CHECKPOINT_EVERY))
                                      if sink is not None else 0),
                    on_checkpoint=sink, resume=resume)
    return run



# ------------------------------------------------------------------------------- summaries
def _dqn_curve_summary(runs: list[DQNRunResult], passive: bool = False) -> dict[str, Any]:
    return dqn_success_summary(runs, passive).to_dict()


def _tabular_curve_summary(runs: list[RunResult]) -> dict[str, Any]:
    return tabular_success_summary(runs).to_dict()


def _median_steps(values: list[int | None], never: float) -> float:
    return median_steps(values, never)


def fig6_verdict(summary: dict[str, Any], total_steps: int) -> dict[str, Any]:
    """Does shaping speed up Dueling DQN (the paper's claim for Fig. 6)?

    Compares the median steps to 80% greedy success (never reaching it counts as beyond the
    budget) and the reward collected during training (check ``faster_to_success`` of
    :data:`abshape.experiments.verdicts.CHECKS`, fig6.json's claim).
    """
    return success_verdict("faster_to_success", "6: shaping speeds up Dueling DQN", summary,
                           ("dqn_shaped", "dqn"), total_steps)


PASSIVE_LABEL = "ours, passive network"
"""The legend of a shaped curve's passive network (``CURVE_passive``)."""


def _plot_fig6(summary: dict[str, Any], fig_dir: Path, curves: Sequence[str],
               title: str, labels: Mapping[str, str] | None = None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from abshape.experiments.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    labels = dict(labels or {})
    for name in curves:
        if name not in summary:
            continue
        c = summary[name]["curves"]
        x = np.asarray(c["eval_step"], dtype=float)
        for ax, key in ((axes[0], "cumulative_reward"), (axes[1], "success")):
            if key == "cumulative_reward" and name.endswith("passive"):
                continue  # the passive network learns from the active one's episodes
            m = np.asarray(c[f"{key}_mean"], dtype=float)
            s = np.asarray(c[f"{key}_std"], dtype=float)
            line = "--" if name.endswith("passive") else "-"
            ax.plot(x, m, line, label=labels.get(name, name))
            lo, hi = m - s, m + s
            if key == "success":  # a rate: keep the ± std band inside [0, 1]
                lo, hi = np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)
            ax.fill_between(x, lo, hi, alpha=0.2)
    axes[0].set_ylabel("cumulative training reward")
    axes[1].set_ylabel("greedy evaluation success rate")
    from matplotlib.ticker import FuncFormatter

    for ax in axes:
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k"))
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-0.05, 1.05)
    axes[1].legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    return [str(p) for p in save_figure(fig, fig_dir / fig_dir.name)]



# ------------------------------------------------------------------------------- the tasks
ROBOT_WORKERS = 2
"""Default parallel Dueling DQN runs (processes, one torch thread each)."""


def _run_file(curve: str, seed: int) -> str:
    """fig6's and fig6-grid's run file, relative to the figure's folder."""
    return f"runs/{curve}_seed{seed}.npz"


def grid_task_spec(config: SuccessConfig, curve: str, seed: int) -> TaskSpec:
    """The task spec of one run of an ``office-grid`` curve (fig6-grid): the office domain.

    A shaped curve trains the room level, then the grid level shaped by it (the hierarchy's
    level seeds); an unshaped one trains the grid level alone with the seed of the shaped
    curves' grid level (``seed_level=1``), so that run i of every curve is paired.

    Example:
        >>> c = load_config("fig6-grid", SuccessConfig)
        >>> s = grid_task_spec(c, "q_learning", 3)
        >>> s.domain, s.seed, s.seed_level, s.shaping is None, s.agent.algorithm
        ('office', 3, 1, True, 'q_learning')
    """
    from abshape.envs.maps import load_map

    grid = load_map("office")
    cfg = config.curve_config(curve)
    ground = LevelSpec(OFFICE_FAIL_PROBS["grid"], OFFICE_GAMMAS["grid"], cfg.time_limit)
    if not config.curve(curve).shaped:
        return TaskSpec(grid.name, grid.to_text(), ground, cfg, int(seed), domain="office",
                        seed_level=1)
    rooms = LevelSpec(OFFICE_FAIL_PROBS["rooms"], OFFICE_GAMMAS["rooms"],
                      config.rooms.time_limit)
    shaping = ShapingTaskSpec(rooms, (), config.rooms, "passive")
    return TaskSpec(grid.name, grid.to_text(), ground, cfg, int(seed), shaping, domain="office")


def grid_tasks(config: SuccessConfig, runs: int | None = None) -> list[RunTask]:
    """Every run of an ``office-grid`` config, keyed by its :class:`TaskSpec`'s key.

    Each also carries fig6-grid's older ``settings_hash`` (:func:`fig6_grid_keys`), so that its
    saved runs resume.
    """
    n = config.runs if runs is None else check_int("runs", runs, 1)
    tasks = []
    for c in config.curves:
        legacy = _grid_legacy_key(config.curve_config(c.name), config.rooms)
        for i in range(n):
            seed = config.seed + i
            spec = grid_task_spec(config, c.name, seed)
            tasks.append(RunTask(config.name, c.name, i, seed, spec.to_json(), spec.key(),
                                 spec.total_steps, file=_run_file(c.name, seed),
                                 legacy_keys=(legacy,)))
    return tasks


def robot_tasks(config: SuccessConfig, fig_dir: Path, v_grid: Sequence[np.ndarray],
                runs: int | None = None) -> list[RunTask]:
    """Every run of an ``office-robot`` config (fig6), keyed by its :class:`RobotTaskSpec`.

    ``v_grid``: per run, the grid level's values that make the shaped curves' potential. A run
    also carries the ``settings_hash`` fig6 has always recorded (the shaped runs' with the
    tabular levels; the plain runs' without, or with them as files keyed the older way did),
    which also tags its checkpoints (``fig_dir/runs/CURVE_seedN_ckpt.pt/.json``).
    """
    n = config.runs if runs is None else check_int("runs", runs, 1)
    levels = {"rooms": config.rooms.to_dict(), "grid": config.grid.to_dict()}
    tasks = []
    for c in config.curves:
        cfg = config.curve_config(c.name)
        for i in range(n):
            seed = config.seed + i
            settings: dict[str, Any] = {"config": cfg.to_dict(), "seed": seed,
                                        "time_limit": config.robot_time_limit,
                                        "v_grid": v_grid[i].tolist() if c.shaped else None}
            if c.shaped:
                scale = config.potential_time_scale
                settings.update(potential_time_scale=None if scale is None else float(scale),
                                potential_values=config.potential_values,
                                grid_starts=config.grid_starts)
            settings = without_later_defaults("RobotTaskSpec.settings", settings)
            legacy = fig6_robot_settings_hashes(settings, levels, c.shaped)
            file = _run_file(c.name, seed)
            base = _checkpoint_base(fig_dir / file)
            spec = RobotTaskSpec(settings, dict(levels) if c.shaped else None,
                                 {"checkpoint": str(base), "settings_hash": legacy[0],
                                  "checkpoint_every": CHECKPOINT_EVERY})
            tasks.append(RunTask(config.name, c.name, i, seed, spec.to_json(), spec.key(),
                                 spec.total_steps, file=file, legacy_keys=legacy,
                                 scratch=tuple(str(base.with_suffix(s))
                                               for s in (".json", ".pt")), kind="dqn"))
    return tasks


# ------------------------------------------------------------------------------- the driver
def run_success(config: SuccessConfig, out: str | os.PathLike[str] = "results",
                runs: int | None = None, workers: int | None = None, progress: bool = True,
                on_change: str = "error") -> dict[str, Any]:
    """Run a success-rate experiment (fig6, fig6-grid or an edited copy) into ``OUT/NAME``.

    Trains what is missing through the runner (resume, ``on_change``), then writes
    ``summary.json`` (a :class:`SuccessFigureSummary`), ``config.json`` and the plot: the
    generic driver (:func:`abshape.experiments.runner.run_experiment`) on a
    :class:`SuccessRun`.

    Args:
        config: the experiment (``load_config("fig6-grid", SuccessConfig)``).
        out: the results folder.
        runs: seeds per curve (default: the config's).
        workers: parallel runs (``office-robot``: processes, default :data:`ROBOT_WORKERS`;
            ``office-grid``: threads, default all cores).
        progress: show a progress bar.
        on_change: ``"error"`` or ``"rerun"`` for run files made with other settings.

    Returns:
        The summary dict (also ``OUT/NAME/summary.json``).
    """
    from abshape.experiments.success_experiment import success_experiment

    ctx = RunContext(Path(out), runs=runs, workers=workers, progress=progress,
                     on_change=on_change)
    return run_experiment(success_experiment(config.name), config, ctx)


class SuccessRun:
    """One run of a success-rate experiment: its stages and its summary (the protocol's run).

    ``office-grid``: one stage of tabular tasks (threads). ``office-robot``: the grid levels
    that make Φ are trained first, here, then one stage of Dueling DQN tasks (processes).
    """

    def __init__(self, config: SuccessConfig, ctx: RunContext) -> None:
        check_choice("on_change", ctx.on_change, ON_CHANGE)
        if ctx.workers is not None:
            check_int("workers", ctx.workers, 1)
        self.config = config if ctx.runs is None else config.with_runs(ctx.runs)
        self.ctx = ctx
        self.fig_dir = ctx.out / self.config.name
        self.t_start = time.perf_counter()
        self.tasks: list[RunTask] = []
        self.tabular_s = 0.0
        self.rooms_runs: list[RunResult] = []
        self.grid_runs: list[RunResult] = []

    @property
    def robot_workers(self) -> int:
        """Parallel DQN runs: the context's, or :data:`ROBOT_WORKERS`."""
        return self.ctx.workers or ROBOT_WORKERS

    def stages(self) -> Iterator[Stage]:
        """The experiment's one stage of tasks (after the grid levels, for the robot)."""
        config = self.config
        remove_temporaries(self.fig_dir)
        atomic_write_json(self.fig_dir / "config.json", config.to_dict())
        if config.task == "office-grid":
            self.tasks = grid_tasks(config)
            yield Stage(self.tasks, pool="thread", desc=config.name)
            return
        seeds = [config.seed + i for i in range(config.runs)]
        t0 = time.perf_counter()
        self.rooms_runs, self.grid_runs = train_grid_levels(
            seeds, config.grid, config.rooms, workers=self.robot_workers,
            grid_starts=config.grid_starts)
        self.tabular_s = time.perf_counter() - t0
        v_grid = [run.q_passive.max(axis=1) for run in self.grid_runs]
        if config.potential_values == "exact":
            from abshape.mdp import value_iteration
            exact = value_iteration(office_product("grid")).values
            v_grid = [exact for _ in self.grid_runs]
        self.tasks = robot_tasks(config, self.fig_dir, v_grid)
        yield Stage(self.tasks, pool="process", workers=self.robot_workers, desc=config.name)

    def summarize(self, stats: SweepStats) -> SuccessFigureSummary:
        """The :class:`SuccessFigureSummary` (also ``summary.json``, and the plot)."""
        summary = (self._grid_summary() if self.config.task == "office-grid"
                   else self._robot_summary(stats))
        atomic_write_json(self.fig_dir / "summary.json", summary.to_dict())
        return summary

    def _grid_summary(self) -> SuccessFigureSummary:
        config, fig_dir, tasks = self.config, self.fig_dir, self.tasks
        curves = {c.name: tabular_success_summary([load_run(fig_dir / t.relpath()) for t in tasks
                                                   if t.curve == c.name])
                  for c in config.curves}
        settings = {"runs": config.runs, "steps": config.steps,
                    **{c.name: config.curve_config(c.name).to_dict() for c in config.curves},
                    "rooms": config.rooms.to_dict()}
        summary = SuccessFigureSummary(curves, _decide(config, curves), settings,
                                       {"total_wall_s": 0.0})
        plot = _plot_fig6(summary.to_dict(), fig_dir, config.curve_names,
                          f"{config.title} ({config.runs} runs)", _labels(config))
        timing = {"total_wall_s": time.perf_counter() - self.t_start}
        return dataclasses.replace(summary, timing=timing, plot=plot)

    def _robot_summary(self, stats: SweepStats) -> SuccessFigureSummary:
        config, fig_dir = self.config, self.fig_dir
        loaded: dict[str, list[DQNRunResult]] = {c: [] for c in config.curve_names}
        for t in self.tasks:
            arrays = load_arrays(fig_dir / t.relpath())
            arrays.pop(META_KEY, None)
            loaded[t.curve].append(DQNRunResult.from_arrays(arrays))
        curves: dict[str, SuccessCurveSummary] = {}
        for name, runs in loaded.items():
            curves[name] = dqn_success_summary(runs)
        for name, runs in loaded.items():
            if all(r.config.get("passive") for r in runs):
                curves[f"{name}_passive"] = dqn_success_summary(runs, passive=True)
        grid_level = {
            "final_eval_success": [float(r.eval_success[-1]) for r in self.grid_runs],
            "final_exact_return": [float(r.exact_return[-1]) for r in self.grid_runs],
            "rooms_final_exact_return": [float(r.exact_return[-1]) for r in self.rooms_runs],
        }
        settings = {"runs": config.runs, "steps": config.steps, "workers": self.robot_workers,
                    **{c.name: config.curve_config(c.name).to_dict() for c in config.curves},
                    "grid": config.grid.to_dict(), "rooms": config.rooms.to_dict(),
                    "robot_time_limit": config.robot_time_limit,
                    "evaluated_network": "active",
                    "potential_time_scale": config.potential_time_scale,
                    "potential_values": config.potential_values,
                    "grid_starts": config.grid_starts}
        summary = SuccessFigureSummary(curves, _decide(config, curves), settings, {},
                                       grid_level=grid_level)
        plot = _plot_fig6(summary.to_dict(), fig_dir, tuple(curves),
                          f"{config.title} ({config.runs} runs)", _labels(config))
        timing = {"tabular_s": self.tabular_s, "dqn_s": stats.wall_s,
                  "runs_trained": stats.trained,
                  "total_wall_s": time.perf_counter() - self.t_start}
        return dataclasses.replace(summary, timing=timing, plot=plot)


def _decide(config: SuccessConfig, curves: Mapping[str, SuccessCurveSummary]) -> Any:
    claim = dataclasses.replace(config.claims[0], steps=config.steps)
    return decide_success_claim(claim, curves)


def _labels(config: SuccessConfig) -> dict[str, str]:
    labels = {c.name: c.label for c in config.curves}
    labels.update({f"{c.name}_passive": PASSIVE_LABEL for c in config.curves})
    return labels


def execute_dqn(spec_json: str) -> TaskOutput:
    """The ``"dqn"`` task kind's worker: a fig6 robot run (:func:`execute_robot_spec`)."""
    spec = RobotTaskSpec.from_dict(json.loads(spec_json))
    return TaskOutput(dict(execute_robot_spec(spec).to_arrays()))


register_task_kind("dqn", execute_dqn)


# ------------------------------------------------------------------------------- fig6
def run_fig6(out: str | os.PathLike[str] = "results", runs: int = 5, steps: int = 200_000,
             workers: int = ROBOT_WORKERS, progress: bool = True, on_change: str = "error",
             passive: bool = True, grid_config: TabularConfig = POTENTIAL_GRID_CONFIG,
             rooms_config: TabularConfig = ROOMS_CONFIG,
             out_dir: str | os.PathLike[str] | None = None,
             dqn_changes: dict[str, Any] | None = None,
             potential_time_scale: float | None = POTENTIAL_TIME_SCALE,
             potential_values: str = "learned",
             grid_starts: str = "uniform") -> dict[str, Any]:
    """Figure 6: ``runs`` seeds of Dueling DQN and of Dueling DQN shaped from the grid level.

    The packaged ``fig6.json`` (:func:`fig6_config`) with these changes, run by
    :func:`run_success`.

    Args:
        out: the results folder; writes ``OUT/fig6/`` (``out_dir`` is an alias).
        runs: seeds per curve (seeds 0..runs-1).
        steps: env steps per DQN run (the default budget: 200k).
        workers: parallel DQN runs (processes, one torch thread each).
        progress: show a progress bar.
        on_change: ``"error"`` or ``"rerun"`` for run files made with other settings.
        passive: also train the passive network in the shaped runs (measured, reported as
            ``dqn_shaped_passive``; the active network is what ``dqn_shaped`` evaluates).
        grid_config: the grid level's learner (default :data:`POTENTIAL_GRID_CONFIG`;
            :data:`GRID_CONFIG` with ``grid_starts="start"`` is the reference setting).
        rooms_config: the room level's learner.
        out_dir: alias of ``out``.
        dqn_changes: DQNConfig fields to change (e.g. ``{"passive_cql_alpha": 1.0}``).
        potential_time_scale: robot steps per grid cell k for the potential
            (:func:`robot_potential`): V_grid re-expressed at discount γ_robot^k; None uses
            V_grid as learnt (the paper's Φ). Default :data:`POTENTIAL_TIME_SCALE`.
        potential_values: where V_grid comes from: ``"learned"`` (the paper's method: the grid
            level's passive values, max_a Q_passive) or ``"exact"`` (value iteration on the
            grid product's model, a diagnostic oracle: what the shaping does with a potential
            that is right everywhere, not only where the grid learner went).
        grid_starts: the grid level's start states, ``"uniform"`` (exploring starts, the
            default: see :data:`POTENTIAL_GRID_CONFIG`) or ``"start"``
            (:func:`train_grid_levels`).

    Returns:
        The summary dict (also ``OUT/fig6/summary.json``).
    """
    for name, value in (("runs", runs), ("steps", steps), ("workers", workers)):
        check_int(f"run_fig6: {name}", value, 1)
    config = fig6_config(runs=runs, steps=steps, passive=passive, grid=grid_config,
                         rooms=rooms_config, defaults=dict(dqn_changes or {}),
                         potential_time_scale=potential_time_scale,
                         potential_values=potential_values, grid_starts=grid_starts)
    return run_success(config, out_dir if out_dir is not None else out, workers=workers,
                       progress=progress, on_change=on_change)


def fig6_config(passive: bool = True, **changes: Any) -> SuccessConfig:
    """The packaged ``fig6.json`` with fields changed (validated again).

    ``passive``: whether the shaped curve also trains its passive network.

    Example:
        >>> c = fig6_config(steps=4000, passive=False)
        >>> c.steps, c.curve_config("dqn_shaped").passive, c.curve_config("dqn").eval_every
        (4000, False, 200)
    """
    config = load_config("fig6", SuccessConfig)
    curves = tuple(dataclasses.replace(c, agent={**c.agent, "passive": passive})
                   if c.shaped else c for c in config.curves)
    return dataclasses.replace(config, curves=curves, **changes)


# ------------------------------------------------------------------------------- fig6-grid
def fig6_grid_configs(steps: int = GRID_CONFIG.total_steps) -> dict[str, TabularConfig]:
    """The learners of fig6-grid's curves at a budget of ``steps``.

    :data:`GRID_CONFIG`'s schedule (ε decays over at most ``steps``); ``shaped`` is
    active-passive, the baselines are Q-learning and Delayed Q.

    Example:
        >>> {k: (c.algorithm, c.epsilon_decay_steps) for k, c in fig6_grid_configs(50_000).items()}
        {'shaped': ('active_passive', 50000), 'q_learning': ('q_learning', 50000), \
'delayed_q': ('delayed_q', 50000)}
    """
    shaped = grid_curve_config(GRID_CONFIG, steps)
    return {"shaped": shaped, "q_learning": shaped.replace(algorithm="q_learning"),
            "delayed_q": shaped.replace(algorithm="delayed_q")}


def fig6_grid_keys(steps: int = GRID_CONFIG.total_steps) -> dict[str, str]:
    """The ``settings_hash`` per curve that fig6-grid's run files record beside their key.

    The hash they were resumed by before the runner keyed them by their task spec; still
    accepted (:attr:`abshape.experiments.tasks.RunTask.legacy_keys`).
    """
    return {v: _grid_legacy_key(c, ROOMS_CONFIG) for v, c in fig6_grid_configs(steps).items()}


def _grid_legacy_key(curve: TabularConfig, rooms: TabularConfig) -> str:
    """fig6-grid's ``settings_hash`` of a curve's runs: its learner and the room level's."""
    return fig6_grid_settings_hash(curve.to_dict(), rooms.to_dict())


def run_fig6_grid(out: str | os.PathLike[str] = "results", runs: int = 10,
                  steps: int = GRID_CONFIG.total_steps, workers: int | None = None,
                  progress: bool = True, on_change: str = "error",
                  out_dir: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The interaction task at the grid level: Q-learning, Delayed Q and ours (shaped).

    The packaged ``fig6-grid.json`` with ``runs`` and ``steps``, run by :func:`run_success`.
    All three use :data:`GRID_CONFIG`'s schedule (``steps`` env steps); "shaped" is
    active-passive Q-learning with Φ from the room level's passive values (Eq. 3), the two
    baselines are unshaped. Writes ``OUT/fig6-grid/summary.json`` (keys ``q_learning``,
    ``delayed_q``, ``shaped``), per-run files and a plot.
    """
    for name, value in (("runs", runs), ("steps", steps)):
        check_int(f"run_fig6_grid: {name}", value, 1)
    config = dataclasses.replace(load_config("fig6-grid", SuccessConfig), runs=runs,
                                 steps=steps)
    return run_success(config, out_dir if out_dir is not None else out, workers=workers,
                       progress=progress, on_change=on_change)


__all__ = ["CHECKPOINT_EVERY", "GRID_CONFIG", "GRID_STARTS", "GRID_VARIANTS",
           "POTENTIAL_GRID_CONFIG", "POTENTIAL_TIME_SCALE", "ROBOT_HEAD_INDEX", "ROOMS_CONFIG",
           "VARIANTS", "execute_robot_spec", "fig6_config", "fig6_dqn_config",
           "fig6_grid_configs", "fig6_grid_keys", "fig6_verdict", "grid_task_spec",
           "grid_tasks", "make_robot_env", "rescale_discount", "robot_potential",
           "robot_tasks", "run_fig6", "run_fig6_grid", "run_success", "train_grid_levels"]

__getattr__ = moved_names(__name__)  # exploring_starts, its import path before envs.office
