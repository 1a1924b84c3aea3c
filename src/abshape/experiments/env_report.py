"""What ``abshape env`` reports: a run's result (:class:`EnvResult`) and the checks alone.

:class:`EnvResult` is ``abshape env --json`` (:meth:`EnvResult.to_dict`); :func:`env_checks`
and its :class:`EnvChecksReport` are ``abshape env --analyze-only`` (every check of a run,
without training).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from abshape.experiments.env_checks import ModelChecks
from abshape.experiments.env_plan import EnvPlan, plan_env_run
from abshape.experiments.env_success import (
    SUCCESS_THRESHOLD,
    optimal_success_probability,
    success_definition,
    success_mdp,
)
from abshape.hierarchy.checks import level_checks_json, not_learnt_line


@dataclass(frozen=True)
class EnvResult:
    """What :func:`~abshape.experiments.env_train.train_on_env` returns (``abshape env --json``).

    Attributes:
        env: the env id.
        env_kwargs: its ``gym.make`` keyword arguments.
        layout_seed: MiniGrid's layout seed (None elsewhere).
        learner: the learner's name (:func:`.env_choices.env_learners`).
        abstraction: the abstraction's name (its potential shapes ``ours`` and SB3).
        abstract_model: its abstract MDP, ``neighbours`` or ``induced`` (:data:`ABSTRACT_MODELS`).
        epsilon_decay_steps: the tabular learners' ε decay length (None: the whole run).
        bonus: the SB3 learners' exploration bonus
            (:class:`abshape.envs.exploration.ExplorationBonus`), or None.
        seeds: the seeds, one run each.
        steps: ground env steps per seed.
        time_limit: the ground time limit.
        gamma: the ground learner's discount.
        end_mode: the potential at episode ends (shaped learners).
        failure_end_mode: the potential at failure ends (``zeroed``: Φ = 0 at the states only
            failures enter, :func:`abshape.mdp.failure_states`; ``kept``; ``none`` unshaped).
        failure_states: how many states got Φ = 0 for it.
        potential_scale: the factor of Φ (:func:`.env_plan.potential_scale_for`).
        goal_reward_range: :attr:`EnvModel.goal_reward_range` (MiniGrid's own reward), or None.
        n_states: the exact model's states.
        n_actions: its actions.
        abstract_states: the abstract MDP's states.
        eval_steps: the steps of the evaluations.
        success_curves: per seed, the greedy policy's exact success at each evaluation.
        success_rate: the final success, mean over seeds.
        success_rate_per_seed: the final success of each seed.
        steps_to_90pct_success: per seed, the first evaluation from which success stays >= 0.9
            to the end (None: never).
        steps_to_90pct_of_optimal: the same for success >= 0.9 x ``optimal_success_rate`` (for
            envs where no policy reaches 0.9, such as slippery FrozenLake).
        optimal_success_rate: the best success any policy reaches within the time limit.
        steps_per_s: ground training steps per second (all seeds; evaluation excluded).
        wall_s: seconds of the training.
        eval_s: seconds spent evaluating after training (SB3); the tabular learners evaluate
            inside their runs, counted in ``wall_s``.
        warnings: the broken assumptions (:class:`~abshape.experiments.env_checks.ModelChecks`).
        checks: the measured checks.
        success_definition: what counts as success.
        abstract_solver: what was done with an abstract level that did not learn
            (:func:`abshape.hierarchy.train_hierarchy`'s ``abstract_solver``).
        level_checks: per seed, the abstract level's check against its exact model
            (:class:`abshape.hierarchy.checks.LevelCheck`; empty for unshaped learners).
    """

    env: str
    env_kwargs: dict[str, Any]
    layout_seed: int | None
    learner: str
    abstraction: str
    seeds: tuple[int, ...]
    steps: int
    time_limit: int
    gamma: float
    end_mode: str
    n_states: int | None
    n_actions: int
    abstract_states: int
    eval_steps: tuple[int, ...]
    success_curves: tuple[tuple[float, ...], ...]
    success_rate: float
    success_rate_per_seed: tuple[float, ...]
    steps_to_90pct_success: tuple[int | None, ...]
    steps_to_90pct_of_optimal: tuple[int | None, ...]
    optimal_success_rate: float | None
    steps_per_s: float
    wall_s: float
    eval_s: float
    warnings: tuple[str, ...]
    checks: ModelChecks
    success_definition: str
    failure_end_mode: str = "none"
    failure_states: int = 0
    potential_scale: float = 1.0
    goal_reward_range: tuple[float, float] | None = None
    abstract_model: str = "neighbours"
    epsilon_decay_steps: int | None = None
    bonus: Any = None
    abstract_solver: str = "learn"
    level_checks: tuple[Any, ...] = ()

    TIMING_KEYS = ("steps_per_s", "wall_s", "eval_s")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``abshape env --json``."""
        c = self.checks
        return {
            "env": self.env, "env_kwargs": self.env_kwargs, "layout_seed": self.layout_seed,
            "learner": self.learner, "abstraction": self.abstraction,
            "abstract_model": self.abstract_model,
            "epsilon_decay_steps": self.epsilon_decay_steps,
            "bonus": None if self.bonus is None else self.bonus.to_dict(),
            "seeds": list(self.seeds), "steps": self.steps, "time_limit": self.time_limit,
            "gamma": self.gamma, "end_mode": self.end_mode,
            "failure_end_mode": self.failure_end_mode, "failure_states": self.failure_states,
            "potential_scale": self.potential_scale,
            "goal_reward_range": (None if self.goal_reward_range is None
                                  else list(self.goal_reward_range)),
            "n_states": self.n_states,
            "n_actions": self.n_actions, "abstract_states": self.abstract_states,
            "success_rate": self.success_rate,
            "success_rate_per_seed": list(self.success_rate_per_seed),
            "steps_to_90pct_success": list(self.steps_to_90pct_success),
            "steps_to_90pct_of_optimal": list(self.steps_to_90pct_of_optimal),
            "optimal_success_rate": self.optimal_success_rate,
            "steps_per_s": self.steps_per_s, "wall_s": self.wall_s, "eval_s": self.eval_s,
            "warnings": list(self.warnings),
            "failure_terminations": {"transitions": c.failure_terminations,
                                     "max_potential_at_failure": c.failure_potential_max},
            "goal_reward_vs_potential": {
                "min_goal_reward": c.goal_reward_min,
                "max_potential_before_goal": c.potential_before_goal_max,
                "min_last_step_shaped_reward": c.last_step_shaped_min},
            "success_definition": self.success_definition,
            "eval_steps": list(self.eval_steps),
            "success_curves": [list(c) for c in self.success_curves],
            "abstract_solver": self.abstract_solver,
            "abstract_level": (level_checks_json(self.level_checks) if self.level_checks
                               else None),
        }

    def not_learnt(self) -> list[str]:
        """What says this run did not learn, in words, with the fix (empty: it did).

        One line for an abstract level that did not learn in some seed (and what was done),
        and one where the final success is below 0.9 of the optimum's.
        """
        level = not_learnt_line(self.level_checks, self.abstract_solver)
        lines = [] if level is None else [level]
        opt = self.optimal_success_rate
        if opt is not None and opt > 0 and self.success_rate < SUCCESS_THRESHOLD * opt:
            fix = ("--abstract-solver auto, or more --steps" if level is not None and
                   self.abstract_solver == "learn" else "more --steps")
            lines.append(f"{self.learner} ends at {self.success_rate:.3f} success against the "
                         f"optimum's {opt:.3f} within {self.time_limit} steps (per seed "
                         f"{', '.join(f'{s:.3f}' for s in self.success_rate_per_seed)}): it "
                         f"did not learn the task in this budget; try {fix}")
        return lines



@dataclass(frozen=True)
class EnvChecksReport:
    """Every check of an env's run, without training (``abshape env ... --analyze-only``).

    Attributes:
        env: the env id.
        learner: the learner the plan is for (the checks of shaping apply to shaped ones).
        n_states: the exact model's states.
        abstraction: the abstraction's name.
        abstract_states: its blocks.
        end_mode: the potential at episode ends (shaped learners; ``none`` unshaped).
        failure_end_mode: the potential at failure ends (``zeroed``, ``kept``; ``none``).
        checks: the measured checks (:class:`.env_checks.ModelChecks`), on the potential the
            run uses.
        failure_states: states given Φ = 0 because only failures enter them.
        potential_scale: the factor of Φ (:func:`.env_plan.potential_scale_for`).
        goal_reward_range: the time-dependent goal reward's range (MiniGrid's own), or None.
        goal_transitions: transitions that count as a success.
        success_definition: what counts as success.
        optimal_success_rate: the best success any policy reaches within the time limit.
    """

    env: str
    learner: str
    n_states: int
    abstraction: str
    abstract_states: int
    end_mode: str
    failure_end_mode: str
    checks: ModelChecks
    failure_states: int
    potential_scale: float
    goal_reward_range: tuple[float, float] | None
    goal_transitions: int
    success_definition: str
    optimal_success_rate: float

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``abshape env ... --analyze-only --json``."""
        c = self.checks
        return {
            "env": self.env, "learner": self.learner, "n_states": self.n_states,
            "abstraction": self.abstraction, "abstract_states": self.abstract_states,
            "end_mode": self.end_mode, "failure_end_mode": self.failure_end_mode,
            "failure_ends": {"transitions": c.failure_terminations,
                             "max_potential_at_failure": c.failure_potential_max,
                             "zeroed_states": self.failure_states},
            "reward_scale": {
                "min_goal_reward": c.goal_reward_min,
                "goal_reward_range": (None if self.goal_reward_range is None
                                      else list(self.goal_reward_range)),
                "max_potential_before_goal": c.potential_before_goal_max,
                "min_last_step_shaped_reward": c.last_step_shaped_min,
                "potential_scale": self.potential_scale},
            "success": {"definition": self.success_definition,
                        "goal_transitions": self.goal_transitions,
                        "optimal_success_rate": self.optimal_success_rate},
            "warnings": list(c.warnings),
        }

    def to_text(self) -> str:
        """The checks as lines, each ``ok`` or ``WARNING``, then the warnings in full."""
        c = self.checks
        shaped = self.end_mode != "none"
        fail_ok = not any("terminates in failure" in w for w in c.warnings)
        scale_ok = not any("goal reward" in w for w in c.warnings)
        rng = ("" if self.goal_reward_range is None else
               f" (time-dependent: {self.goal_reward_range[0]:.3g} to "
               f"{self.goal_reward_range[1]:.3g})")
        fail_potential = ("-" if c.failure_potential_max is None
                    else f"{c.failure_potential_max:.3g}")
        lines = [
            f"{self.env} ({self.n_states} states), {self.learner}, abstraction "
            f"{self.abstraction} ({self.abstract_states} blocks), end mode {self.end_mode}, "
            f"failure end mode {self.failure_end_mode}",
            f"  failure ends   {'ok' if fail_ok else 'WARNING'}: {c.failure_terminations} "
            f"failure transitions, max Φ at a failure {fail_potential}, {self.failure_states} "
            "states zeroed",
            f"  reward scale   {'ok' if scale_ok else 'WARNING'}: min goal reward "
            f"{c.goal_reward_min:.3g}{rng}, max Φ before the goal "
            f"{c.potential_before_goal_max:.3g} (scale {self.potential_scale:.3g}), min "
            f"last-step shaped reward {c.last_step_shaped_min:.3g}",
            f"  success        ok: {self.success_definition}; {self.goal_transitions} goal "
            f"transitions; optimal {self.optimal_success_rate:.3f}",
        ]
        if not shaped:
            lines.append("  (an unshaped learner: the shaping checks do not apply to it)")
        lines += [f"  warning: {w}" for w in c.warnings]
        return "\n".join(lines) + "\n"


def env_checks(plan_or_id: EnvPlan | str, **kwargs: Any) -> EnvChecksReport:
    """Every check of a run (:func:`.env_checks.model_checks`, success), without training.

    Example:
        FrozenLake 4x4 ends in holes; the default zeroes Φ where only holes lead, so the
        failure check passes:

        >>> r = env_checks("FrozenLake-v1")
        >>> r.checks.failure_terminations > 0, r.failure_states, r.checks.warnings
        (True, 4, ())
        >>> env_checks("FrozenLake-v1", failure_end_mode="kept").checks.warnings[0][:45]
        'FrozenLake-v1 terminates in failure (27 trans'
    """
    plan = plan_or_id if isinstance(plan_or_id, EnvPlan) else plan_env_run(plan_or_id, **kwargs)
    model = plan.model
    success = success_mdp(model)
    return EnvChecksReport(
        model.env_id, plan.learner, model.mdp.n_states, plan.abstraction.name,
        plan.abstraction.n_blocks, plan.end_mode if plan.failure_end_mode != "none" else "none",
        plan.failure_end_mode, plan.checks, len(plan.failure_states), plan.potential_scale,
        model.goal_reward_range, int((model.goal & (model.mdp.prob > 0)).sum()),
        success_definition(model), optimal_success_probability(success, model.time_limit))
