"""``abshape env``'s training: a planned run trained, its success measured inside the run.

:func:`train_on_env` trains the plan's learner on every seed and returns the
:class:`~abshape.experiments.env_report.EnvResult`:

- ``ours``: the hierarchy (:func:`abshape.hierarchy.train_hierarchy`): the abstract level
  learnt by Q-learning, then active-passive on the ground shaped by its passive values;
- every other registered tabular learner (``q_learning``, ``delayed_q``, ...): the compiled
  engine (:func:`abshape.agents.engine.train_tabular`), unshaped;
- a time-dependent goal reward (MiniGrid's own) is no model's: the tabular learners then train
  on the live env (:func:`abshape.agents.loops.train_generic`, the generic path);
- ``sb3-dqn``/``sb3-ppo``: :func:`abshape.experiments.envs_sb3.sb3_curves`.

Success is measured inside each run: the engine and the generic path evaluate the greedy policy
exactly at every evaluation on the success model (``eval_mdp`` / ``mdp``), whose exact return
at γ = 1 is the probability of success. ``ours``' two levels are built once (:func:`levels`);
each seed's Φ on the live-env paths is the hierarchy's composition for the ground level
(:func:`abshape.hierarchy.level_potentials`: the abstract values through φ,
:meth:`abshape.shaping.TabularMapping.potential`, with the end edits of
:func:`abshape.shaping.end_edited_potential`), as the compiled path's is.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

from abshape.core import FloatArray
from abshape.experiments.env_plan import EnvPlan, eval_points, plan_env_run, tabular_configs
from abshape.experiments.env_report import EnvResult
from abshape.experiments.env_success import (
    SUCCESS_THRESHOLD,
    optimal_success_probability,
    steps_to_success,
    success_definition,
    success_mdp,
)
from abshape.experiments.envs_sb3 import Sb3Run, sb3_curves
from abshape.mdp import TabularMDP
from abshape.shaping import TabularMapping, end_edited_potential


def levels(plan: EnvPlan, ground_config: Any, success: TabularMDP | None = None) -> list[Any]:
    """The two levels of ``ours``: the abstract MDP learnt by Q-learning, then the ground.

    The ground level maps each state to its block (φ, the abstraction's labels) and zeroes Φ at
    the plan's failure states; ``success``: its exact evaluation's model (the compiled path).
    """
    from abshape.hierarchy import Level

    a = plan.abstraction
    abstract_cfg, _ = tabular_configs(plan)
    return [Level("abstract", a.mdp, abstract_cfg),
            Level("ground", plan.model.mdp, ground_config,
                  mapping=TabularMapping(a.labels, a.n_blocks, require_surjective=True),
                  failure_states=plan.failure_states, eval_mdp=success)]


def seed_potentials(plan: EnvPlan) -> list[FloatArray | None]:
    """Per seed, the live-env learners' Φ, or None for unshaped runs (:func:`abstract_values`)."""
    return abstract_values(plan)[0]


def abstract_values(plan: EnvPlan) -> tuple[list[FloatArray | None], tuple[Any, ...]]:
    """Per seed, the live-env learners' Φ (None for unshaped runs), and the abstract level's checks.

    The abstract level is trained as the hierarchy's top level (its seeds, its config, its
    checks and ``plan.abstract_solver``: :func:`abshape.hierarchy.train_abstract_level`), and
    each seed's Φ is the hierarchy's own composition for the ground level
    (:func:`abshape.hierarchy.level_potentials`: V = max Q passive of the abstract level, or
    its exact values where the solver replaced it, through φ, 0 at the failure states), then
    the goal's Φ where the plan asks for one (:func:`abshape.shaping.end_edited_potential`).
    """
    from abshape.hierarchy import level_potentials, train_abstract_level

    if not plan.shaped:
        return [None] * len(plan.seeds), ()
    _, ground_cfg = tabular_configs(plan)
    abstract, ground = levels(plan, ground_cfg)
    _, checks, tables = train_abstract_level(abstract, plan.seeds, plan.abstract_solver,  # type: ignore[arg-type]
                                             min(plan.workers, len(plan.seeds)))
    pots = level_potentials(ground, abstract, tables)
    if plan.goal_potential is not None:
        pots = end_edited_potential(pots, (), plan.model.goal_states, plan.goal_potential)
    return list(pots), checks


def _compiled_curves(plan: EnvPlan, success: TabularMDP
                     ) -> tuple[list[list[float]], float, tuple[Any, ...]]:
    """(success curves, training seconds, the abstract level's checks): the compiled runs."""
    from abshape.agents.engine import train_tabular
    from abshape.hierarchy import train_hierarchy

    _, ground_cfg = tabular_configs(plan)
    t0 = time.perf_counter()
    checks: tuple[Any, ...] = ()
    if plan.learner == "ours":
        result = train_hierarchy(levels(plan, ground_cfg, success), plan.seeds,
                                 workers=plan.workers,
                                 abstract_solver=plan.abstract_solver)  # type: ignore[arg-type]
        runs = list(result.ground)
        checks = result.checks[0] or ()
    else:
        runs = train_tabular(plan.model.mdp, ground_cfg, plan.seeds, workers=plan.workers,
                             eval_mdp=success)
    wall = time.perf_counter() - t0
    # the exact return on the success model (γ 1) is the probability of success
    return [[float(x) for x in r.exact_return] for r in runs], wall, checks


def _generic_curves(plan: EnvPlan, success: TabularMDP
                    ) -> tuple[list[list[float]], float, float, tuple[Any, ...]]:
    """The tabular learners on the live env (the generic path), for a reward the model lacks.

    :func:`abshape.agents.loops.train_generic` on :attr:`EnvModel.make_env` (MiniGrid's own
    time-dependent reward), evaluated exactly on the success model at every evaluation (the
    engine's greedy policy, ties uniform); the seeds and the potential are those of the
    compiled path (``ours``: the ground level's seed of the hierarchy, Φ from the abstract
    level's passive values with Φ = 0 at the failure states).
    """
    from abshape.agents.loops import train_generic
    from abshape.hierarchy import derive_seed

    _, cfg = tabular_configs(plan)
    ours = plan.learner == "ours"
    potentials, checks = abstract_values(plan)
    curves: list[list[float]] = []
    train_s = 0.0
    t0 = time.perf_counter()
    for seed, potential in zip(plan.seeds, potentials, strict=True):
        run = train_generic(plan.model.make_env(), cfg, derive_seed(seed, 1) if ours else seed,
                            potential=potential, mdp=success, gamma=plan.gamma)
        curves.append([float(x) for x in run.exact_return])
        train_s += float(run.wall_s)
    # the evaluations are inside the runs' wall time; report them together as training
    return curves, train_s, time.perf_counter() - t0 - train_s, checks


def tabular_curves(plan: EnvPlan, success: TabularMDP
                   ) -> tuple[list[list[float]], float, float, tuple[Any, ...]]:
    """(success curves, training seconds, seconds after training, the abstract level's checks).

    Each curve is exact, inside its run.
    """
    if plan.model.goal_reward_range is not None:
        return _generic_curves(plan, success)
    curves, wall, checks = _compiled_curves(plan, success)
    return curves, wall, 0.0, checks


def sb3_run(plan: EnvPlan, potentials: list[FloatArray | None] | None = None) -> Sb3Run:
    """The SB3 learners' view of ``plan``: its settings and each seed's Φ (None: built here)."""
    return Sb3Run(plan.model, plan.learner, plan.steps, plan.seeds, plan.gamma, plan.end_mode,
                  plan.truncation_end_mode, plan.sb3_obs, plan.sb3_envs, plan.bonus,
                  seed_potentials(plan) if potentials is None else potentials,
                  eval_points(plan.steps, plan.eval_every))


def train_on_env(plan_or_id: EnvPlan | str, **kwargs: Any) -> EnvResult:
    """Train a learner on an env and measure its greedy success exactly (module docstring).

    Args:
        plan_or_id: an :class:`EnvPlan` (from :func:`plan_env_run`) or an env id.
        **kwargs: with an env id, :func:`plan_env_run`'s keyword arguments.

    Returns:
        The :class:`EnvResult`. The plan's warnings are issued (:func:`warnings.warn`, one
        each) before training.

    Example:
        Deterministic FrozenLake 4x4: Q-learning finds the 6-step path within 5k steps.

        >>> r = train_on_env("FrozenLake-v1", env_kwargs={"is_slippery": False},
        ...                  learner="q_learning", steps=5000, seeds=[0, 1])
        >>> r.success_rate, r.optimal_success_rate, r.n_states, r.abstract_states
        (1.0, 1.0, 16, 5)
    """
    plan = plan_or_id if isinstance(plan_or_id, EnvPlan) else plan_env_run(plan_or_id, **kwargs)
    for message in plan.checks.warnings:
        warnings.warn(message, stacklevel=2)
    model = plan.model
    success = success_mdp(model)
    if plan.learner.startswith("sb3-"):
        potentials, checks = abstract_values(plan)
        curves, wall, eval_s = sb3_curves(sb3_run(plan, potentials), success)
    else:
        curves, wall, eval_s, checks = tabular_curves(plan, success)
    points = eval_points(plan.steps, plan.eval_every)
    finals = tuple(float(c[-1]) for c in curves)
    shaped = plan.shaped
    optimal = optimal_success_probability(success, model.time_limit)
    return EnvResult(
        env=model.env_id, env_kwargs=model.env_kwargs, layout_seed=model.layout_seed,
        learner=plan.learner, abstraction=plan.abstraction.name, seeds=plan.seeds,
        steps=plan.steps, time_limit=model.time_limit, gamma=plan.gamma,
        end_mode=plan.end_mode if shaped else "none", n_states=model.mdp.n_states,
        n_actions=model.mdp.n_actions, abstract_states=plan.abstraction.n_blocks,
        eval_steps=tuple(points), success_curves=tuple(tuple(float(x) for x in c)
                                                       for c in curves),
        success_rate=float(np.mean(finals)), success_rate_per_seed=finals,
        steps_to_90pct_success=tuple(steps_to_success(points, c) for c in curves),
        steps_to_90pct_of_optimal=tuple(
            steps_to_success(points, c, SUCCESS_THRESHOLD * optimal - 1e-12) for c in curves),
        optimal_success_rate=optimal,
        steps_per_s=plan.steps * len(plan.seeds) / wall if wall > 0 else math.inf,
        wall_s=wall, eval_s=eval_s, warnings=plan.checks.warnings, checks=plan.checks,
        success_definition=success_definition(model),
        failure_end_mode=plan.failure_end_mode, potential_scale=plan.potential_scale,
        failure_states=len(plan.failure_states), goal_reward_range=model.goal_reward_range,
        abstract_model=plan.abstraction.model, epsilon_decay_steps=plan.epsilon_decay_steps,
        bonus=plan.bonus, abstract_solver=plan.abstract_solver, level_checks=tuple(checks))
