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

Per-run files (``OUT/FIG/runs/*.npz``) are written atomically through
:func:`abshape.experiments.results.save_run`; a rerun skips the runs already on disk whose
settings match (``on_change="rerun"`` retrains the others, ``"error"`` refuses): the tabular
sweeps' rule, :func:`abshape.experiments.runner.finished`, on the ``settings_hash``
(:func:`abshape.experiments.config.short_hash`) that fig6's run files have always recorded.
The summary is ``OUT/FIG/summary.json``, one
:class:`~abshape.experiments.success.SuccessCurveSummary` per curve (DQN and tabular curves
alike), its verdict a rule of
:data:`abshape.experiments.verdicts.SUCCESS_CHECKS`; the plot ``OUT/FIG/fig6.png`` and ``.svg``.
The exploring-starts grid level is :func:`abshape.envs.office.office_exploring_grid`, the
potential Φ = V_grid ∘ φ0 :meth:`abshape.shaping.FunctionMapping.potential`.

torch is imported only through :mod:`abshape.agents.dqn`, inside the functions that train.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.dqn.config import DQNConfig
from abshape.agents.dqn.results import DQNRunResult
from abshape.agents.engine import train_tabular
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, progress_bar
from abshape.envs.office import (
    OFFICE_GAMMAS,
    OFFICE_TIME_LIMITS,
    exploring_starts,  # noqa: F401 (re-exported: its import path before envs.office)
    grid_to_rooms_mapping,
    make_office_env,
    office_exploring_grid,
    office_product,
    office_task,
)
from abshape.experiments.config import short_hash
from abshape.experiments.results import (
    META_KEY,
    atomic_write_json,
    load_arrays,
    save_run,
)
from abshape.experiments.runner import ON_CHANGE, finished
from abshape.experiments.success import success_summary
from abshape.experiments.validate import check_choice, check_int
from abshape.experiments.verdicts import median_steps, success_verdict
from abshape.hierarchy import Level, train_hierarchy

ROOMS_CONFIG = TabularConfig(
    "q_learning", total_steps=10_000, time_limit=OFFICE_TIME_LIMITS["rooms"], alpha_start=0.1,
    alpha_end=0.01, epsilon_start=1.0, epsilon_end=0.0, eval_every=1000, eval_episodes=10)
"""The room level [ref: 10k steps; SPEC §3 abstract levels: Q-learning, α .1→.01, ε 1→0]."""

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

    Example:
        >>> cfg = fig6_dqn_config(10_000)
        >>> cfg.total_steps, cfg.hidden, cfg.train_freq, cfg.passive
        (10000, (64, 64, 64), 4, True)
    """
    base: dict[str, Any] = {
        "total_steps": int(steps), "gamma": 0.99, "hidden": (64, 64, 64), "lr": 5e-4,
        "batch_size": 64, "buffer_size": 100_000,
        "learning_starts": min(5_000, max(1, steps // 20)), "train_freq": 4,
        "target_update_interval": 500, "epsilon_start": 1.0, "epsilon_end": 0.05,
        "epsilon_decay_fraction": 0.5, "passive": passive,
        "eval_every": max(1, steps // 20), "eval_episodes": 10}
    base.update(changes)
    return DQNConfig(**base)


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
        >>> phi = robot_potential(np.full(n, 0.5), time_scale=2.0)
        >>> obs, _ = make_robot_env()[0].reset(seed=0)
        >>> abs(phi(obs) - 0.5 ** (2 * math.log(0.99) / math.log(0.98))) < 1e-12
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


GRID_STARTS = ("start", "uniform")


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


def _hash(obj: Any) -> str:
    return short_hash(obj)


def _existing(path: Path, key: str, on_change: str, also: Sequence[str] = ()) -> bool:
    """Whether a finished run with settings hash ``key`` (or one of ``also``) is on disk."""
    return finished(path, (key, *also), on_change, key_field="settings_hash")


CHECKPOINT_EVERY = 20_000
"""Env steps between the checkpoints of a fig6 DQN run (at the next episode end): an interrupted
run resumes from its last one, bit for bit, losing at most this many steps."""


def _checkpoint_base(run_path: Path) -> Path:
    """Where run file ``X.npz`` keeps its checkpoint while it trains: ``X_ckpt.pt/.json``."""
    return run_path.with_name(f"{run_path.stem}_ckpt")


def _remove_checkpoint(base: Path) -> None:
    for suffix in (".json", ".pt"):  # the JSON first: without it the checkpoint is incomplete
        base.with_suffix(suffix).unlink(missing_ok=True)


def _run_dqn_task(spec: dict[str, Any]) -> dict[str, np.ndarray]:
    """One DQN run (a process-pool task): returns the run's arrays.

    With ``spec["checkpoint"]`` (a path without suffix) and ``spec["settings_hash"]`` the run
    checkpoints every ``spec["checkpoint_every"]`` steps (default :data:`CHECKPOINT_EVERY`) and,
    if a complete checkpoint with the same settings hash is there, resumes from it
    (bit-identical to an uninterrupted run).
    """
    import torch

    from abshape.agents.dqn import load_checkpoint, save_checkpoint, train_dqn

    torch.set_num_threads(1)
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
    return run.to_arrays()


def _pool(workers: int) -> ProcessPoolExecutor:
    # spawn: no fork of a process that already holds torch/numba threads.
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context("spawn"))


def _progress_bar(total: int, enabled: bool, desc: str) -> Any:
    if not enabled:
        return None
    return progress_bar(total, desc, "run")


# ------------------------------------------------------------------------------- summaries
def _dqn_curve_summary(runs: list[DQNRunResult], passive: bool = False) -> dict[str, Any]:
    success = "eval_success_passive" if passive else "eval_success"
    ret = "eval_return_passive" if passive else "eval_return"
    steps = runs[0].eval_step
    # Cumulative raw training reward (the paper's y-axis) at each evaluation step.
    cum = np.stack([np.array([r.episode_return[r.episode_end_step <= x].sum() for x in steps])
                    for r in runs])
    return success_summary(
        [r.eval_step for r in runs], [getattr(r, success) for r in runs], cum,
        [r.training_success_rate() for r in runs], [r.wall_s for r in runs],
        {"return": np.stack([getattr(r, ret) for r in runs])},
        seeds=[r.seed for r in runs], steps_per_s=[r.steps_per_s for r in runs]).to_dict()


def _median_steps(values: list[int | None], never: float) -> float:
    return median_steps(values, never)


def fig6_verdict(summary: dict[str, Any], total_steps: int) -> dict[str, Any]:
    """Does shaping speed up Dueling DQN (the paper's claim for Fig. 6)?

    Compares the median steps to 80% greedy success (never reaching it counts as beyond the
    budget) and the reward collected during training
    (:func:`abshape.experiments.verdicts.check_faster_to_success`).
    """
    return success_verdict("faster_to_success", "6: shaping speeds up Dueling DQN", summary,
                           ("dqn_shaped", "dqn"), total_steps)


def _plot_fig6(summary: dict[str, Any], fig_dir: Path, curves: Sequence[str],
               title: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from abshape.experiments.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    labels = {"dqn": "Dueling DQN", "dqn_shaped": "Dueling DQN + shaping (ours)",
              "dqn_shaped_passive": "ours, passive network", "q_learning": "Q-learning",
              "delayed_q": "Delayed Q", "shaped": "ours (active-passive, shaped)"}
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


# ------------------------------------------------------------------------------- fig6
def run_fig6(out: str | os.PathLike[str] = "results", runs: int = 5, steps: int = 200_000,
             workers: int = 2, progress: bool = True, on_change: str = "error",
             passive: bool = True, grid_config: TabularConfig = POTENTIAL_GRID_CONFIG,
             rooms_config: TabularConfig = ROOMS_CONFIG,
             out_dir: str | os.PathLike[str] | None = None,
             dqn_changes: dict[str, Any] | None = None,
             potential_time_scale: float | None = POTENTIAL_TIME_SCALE,
             potential_values: str = "learned",
             grid_starts: str = "uniform") -> dict[str, Any]:
    """Figure 6: ``runs`` seeds of Dueling DQN and of Dueling DQN shaped from the grid level.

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
    t_start = time.perf_counter()
    out_path = Path(out_dir if out_dir is not None else out)
    for name, value in (("runs", runs), ("steps", steps), ("workers", workers)):
        check_int(f"run_fig6: {name}", value, 1)
    check_choice("on_change", on_change, ON_CHANGE)
    check_choice("potential_values", potential_values, ("learned", "exact"))
    check_choice("grid_starts", grid_starts, GRID_STARTS)
    fig_dir = out_path / "fig6"
    seeds = list(range(runs))
    changes = dict(dqn_changes or {})
    configs = {"dqn": fig6_dqn_config(steps, passive=False, **changes),
               "dqn_shaped": fig6_dqn_config(steps, passive=passive, **changes)}

    t0 = time.perf_counter()
    rooms_runs, grid_runs = train_grid_levels(seeds, grid_config, rooms_config, workers=workers,
                                              grid_starts=grid_starts)
    tabular_s = time.perf_counter() - t0
    v_grid = [run.q_passive.max(axis=1) for run in grid_runs]
    if potential_values == "exact":
        from abshape.mdp import value_iteration
        exact = value_iteration(office_product("grid")).values
        v_grid = [exact for _ in grid_runs]
    time_limit = OFFICE_TIME_LIMITS["robot"]

    tasks: list[tuple[Path, dict[str, Any], dict[str, Any]]] = []
    for variant in VARIANTS:
        for i, seed in enumerate(seeds):
            spec: dict[str, Any] = {"config": configs[variant].to_dict(), "seed": seed,
                                    "time_limit": time_limit,
                                    "v_grid": None if variant == "dqn" else v_grid[i].tolist()}
            if variant != "dqn" and potential_time_scale is not None:
                # Only when set, so that runs made before the option keep their hash.
                spec["potential_time_scale"] = float(potential_time_scale)
            if variant != "dqn" and potential_values != "learned":
                spec["potential_values"] = potential_values
            if variant != "dqn" and grid_starts != "start":
                spec["grid_starts"] = grid_starts
            levels_key = _hash({"spec": spec, "rooms": rooms_config.to_dict(),
                                "grid": grid_config.to_dict()})
            # The plain runs do not depend on the tabular levels; files keyed the older way
            # (with the levels) still count when the levels match.
            key = _hash({"spec": spec}) if variant == "dqn" else levels_key
            meta = {"figure": "fig6", "curve": variant, "seed": seed, "settings_hash": key}
            path = fig_dir / "runs" / f"{variant}_seed{seed}.npz"
            if not _existing(path, key, on_change, also=(levels_key,)):
                # checkpoint settings travel beside the spec, outside the hashed settings
                task = dict(spec, checkpoint=str(_checkpoint_base(path)), settings_hash=key,
                            checkpoint_every=CHECKPOINT_EVERY)
                tasks.append((path, task, meta))

    t0 = time.perf_counter()
    bar = _progress_bar(len(tasks), progress, "fig6")
    if tasks:
        with _pool(min(workers, len(tasks))) as pool:
            futures: list[tuple[Future[dict[str, np.ndarray]], Path, dict[str, Any]]] = [
                (pool.submit(_run_dqn_task, spec), path, meta) for path, spec, meta in tasks]
            for fut, path, meta in futures:
                save_run(path, fut.result(), meta)
                _remove_checkpoint(_checkpoint_base(path))
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    dqn_s = time.perf_counter() - t0

    loaded: dict[str, list[DQNRunResult]] = {v: [] for v in VARIANTS}
    for variant in VARIANTS:
        for seed in seeds:
            arrays = load_arrays(fig_dir / "runs" / f"{variant}_seed{seed}.npz")
            arrays.pop(META_KEY, None)
            loaded[variant].append(DQNRunResult.from_arrays(arrays))
    summary: dict[str, Any] = {v: _dqn_curve_summary(loaded[v]) for v in VARIANTS}
    if all(r.config.get("passive") for r in loaded["dqn_shaped"]):
        summary["dqn_shaped_passive"] = _dqn_curve_summary(loaded["dqn_shaped"], passive=True)
    summary["grid_level"] = {
        "final_eval_success": [float(r.eval_success[-1]) for r in grid_runs],
        "final_exact_return": [float(r.exact_return[-1]) for r in grid_runs],
        "rooms_final_exact_return": [float(r.exact_return[-1]) for r in rooms_runs],
    }
    summary["verdict"] = fig6_verdict(summary, steps)
    summary["settings"] = {"runs": runs, "steps": steps, "workers": workers,
                           "dqn": configs["dqn"].to_dict(),
                           "dqn_shaped": configs["dqn_shaped"].to_dict(),
                           "grid": grid_config.to_dict(), "rooms": rooms_config.to_dict(),
                           "robot_time_limit": time_limit, "evaluated_network": "active",
                           "potential_time_scale": potential_time_scale,
                           "potential_values": potential_values, "grid_starts": grid_starts}
    summary["timing"] = {"tabular_s": tabular_s, "dqn_s": dqn_s, "runs_trained": len(tasks),
                         "total_wall_s": time.perf_counter() - t_start}
    summary["plot"] = _plot_fig6(summary, fig_dir, ("dqn", "dqn_shaped", "dqn_shaped_passive"),
                                 f"Fig. 6: interaction task, continuous robot ({runs} runs)")
    atomic_write_json(fig_dir / "summary.json", summary)
    return summary


# ------------------------------------------------------------------------------- fig6-grid
def _tabular_curve_summary(runs: list[RunResult]) -> dict[str, Any]:
    steps = runs[0].eval_step
    # Goal reward 1: the cumulative training reward at step x is the number of successful
    # training episodes that ended by x.
    ends = [np.cumsum(r.episode_length) for r in runs]
    cum_reward = np.stack([
        np.array([r.episode_terminated[e <= x].sum() for x in steps], dtype=float)
        for r, e in zip(runs, ends, strict=True)])
    train_rate = [float(np.mean(r.episode_terminated)) if r.n_episodes else float("nan")
                  for r in runs]
    return success_summary(
        [r.eval_step for r in runs], [r.eval_success for r in runs], cum_reward, train_rate,
        [r.wall_s for r in runs], {"exact_return": np.stack([r.exact_return for r in runs])},
        final_exact_return=[float(r.exact_return[-1]) for r in runs]).to_dict()


def fig6_grid_configs(steps: int = GRID_CONFIG.total_steps) -> dict[str, TabularConfig]:
    """The learners of fig6-grid's curves at a budget of ``steps``.

    :data:`GRID_CONFIG`'s schedule (ε decays over at most ``steps``); ``shaped`` is
    active-passive, the baselines are Q-learning and Delayed Q.

    Example:
        >>> {k: (c.algorithm, c.epsilon_decay_steps) for k, c in fig6_grid_configs(50_000).items()}
        {'shaped': ('active_passive', 50000), 'q_learning': ('q_learning', 50000), \
'delayed_q': ('delayed_q', 50000)}
    """
    shaped = GRID_CONFIG.replace(total_steps=int(steps),
                                 epsilon_decay_steps=min(GRID_CONFIG.epsilon_steps, int(steps)))
    return {"shaped": shaped, "q_learning": shaped.replace(algorithm="q_learning"),
            "delayed_q": shaped.replace(algorithm="delayed_q")}


def fig6_grid_keys(steps: int = GRID_CONFIG.total_steps) -> dict[str, str]:
    """The settings hash per curve that fig6-grid's run files record (their resume key)."""
    return {v: _hash({"config": c.to_dict(), "rooms": ROOMS_CONFIG.to_dict()})
            for v, c in fig6_grid_configs(steps).items()}


def run_fig6_grid(out: str | os.PathLike[str] = "results", runs: int = 10,
                  steps: int = GRID_CONFIG.total_steps, workers: int | None = None,
                  progress: bool = True, on_change: str = "error",
                  out_dir: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The interaction task at the grid level: Q-learning, Delayed Q and ours (shaped).

    All three use :data:`GRID_CONFIG`'s schedule (``steps`` env steps); "shaped" is
    active-passive Q-learning with Φ from the room level's passive values (Eq. 3), the two
    baselines are unshaped. Writes ``OUT/fig6-grid/summary.json`` (keys ``q_learning``,
    ``delayed_q``, ``shaped``), per-run files and a plot.
    """
    t_start = time.perf_counter()
    out_path = Path(out_dir if out_dir is not None else out)
    for name, value in (("runs", runs), ("steps", steps)):
        check_int(f"run_fig6_grid: {name}", value, 1)
    check_choice("on_change", on_change, ON_CHANGE)
    fig_dir = out_path / "fig6-grid"
    seeds = list(range(runs))
    configs = fig6_grid_configs(steps)
    shaped_cfg = configs["shaped"]
    results: dict[str, list[RunResult]] = {}
    paths = {v: [fig_dir / "runs" / f"{v}_seed{s}.npz" for s in seeds] for v in GRID_VARIANTS}
    keys = fig6_grid_keys(steps)
    todo = {v: [i for i, s in enumerate(seeds) if not _existing(paths[v][i], keys[v], on_change)]
            for v in GRID_VARIANTS}
    if todo["shaped"]:
        picked = [seeds[i] for i in todo["shaped"]]
        _, grid_runs = train_grid_levels(picked, shaped_cfg, ROOMS_CONFIG, workers=workers)
        for i, run in zip(todo["shaped"], grid_runs, strict=True):
            save_run(paths["shaped"][i], run, {"figure": "fig6-grid", "curve": "shaped",
                                               "seed": seeds[i],
                                               "settings_hash": keys["shaped"]})
    grid = office_product("grid")
    for v in ("q_learning", "delayed_q"):
        if todo[v]:
            # Same seed derivation as the hierarchy's grid level, so seed i is comparable.
            from abshape.hierarchy.core import derive_seed
            picked = [derive_seed(seeds[i], 1) for i in todo[v]]
            for i, run in zip(todo[v], train_tabular(grid, configs[v], picked, workers=workers),
                              strict=True):
                save_run(paths[v][i], run, {"figure": "fig6-grid", "curve": v, "seed": seeds[i],
                                            "settings_hash": keys[v]})
    from abshape.experiments.results import load_run
    for v in GRID_VARIANTS:
        results[v] = [load_run(p) for p in paths[v]]
    summary: dict[str, Any] = {v: _tabular_curve_summary(results[v]) for v in GRID_VARIANTS}
    summary["verdict"] = success_verdict(
        "fastest_and_best",
        "fig6-grid: shaping from the room level speeds up learning at the grid level", summary,
        ("shaped", "q_learning", "delayed_q"), steps)
    summary["settings"] = {"runs": runs, "steps": steps,
                           **{v: configs[v].to_dict() for v in GRID_VARIANTS},
                           "rooms": ROOMS_CONFIG.to_dict()}
    summary["timing"] = {"total_wall_s": time.perf_counter() - t_start}
    summary["plot"] = _plot_fig6(summary, fig_dir, GRID_VARIANTS,
                                 f"Interaction task, grid level ({runs} runs)")
    atomic_write_json(fig_dir / "summary.json", summary)
    return summary
