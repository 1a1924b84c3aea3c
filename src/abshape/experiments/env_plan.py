"""``abshape env``'s plan: every input checked, model, abstraction and checks built; no training.

:func:`plan_env_run` validates the arguments (each refusal one line, before any work), loads the
env's exact model through its family (:func:`abshape.envs.families.loader.load_env_model`),
builds the abstraction (:func:`abshape.abstraction.env_partitions.build_abstraction`), edits Φ
at the episode ends (:func:`abshape.shaping.end_edited_potential`) and measures the checks
(:func:`abshape.experiments.env_checks.model_checks`), into an :class:`EnvPlan` that
:func:`abshape.experiments.env_train.train_on_env` trains.

The learners: ``ours`` (the abstract level learnt by Q-learning, then active-passive on the
ground shaped by its passive values), every other tabular learner of
:data:`abshape.agents.registry.LEARNERS` by its name (``q_learning``, ``delayed_q``, and any
learner registered there: the compiled engine, unshaped), and ``sb3-dqn``/``sb3-ppo``
(:mod:`abshape.experiments.envs_sb3`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from abshape.abstraction.env_partitions import (
    EnvAbstraction,
    build_abstraction,
    check_abstract_model,
)
from abshape.core import AbshapeError, available_cores, did_you_mean
from abshape.envs.families.loader import load_env_model
from abshape.envs.families.minigrid import is_minigrid_id
from abshape.envs.families.model import EnvModel
from abshape.experiments.env_checks import ModelChecks, model_checks
from abshape.experiments.env_choices import env_learners, is_sb3
from abshape.experiments.envs_sb3 import SB3_OBS, SB3_OBSERVATIONS, sb3_installed
from abshape.hierarchy.checks import ABSTRACT_SOLVERS
from abshape.shaping.failures import end_edited_potential

ABSTRACT_TIME_LIMIT = 30
ABSTRACT_STEPS = 50_000
"""The abstract level: the paper's room MDP (failure 0.1, γ 0.9, time limit 30), learnt by
Q-learning for 50k steps (Fig. 3b's)."""

DEFAULT_EVALUATIONS = 50
"""Evaluations per run when no evaluation interval is given."""

LEARNER_SETTINGS: dict[str, dict[str, Any]] = {"delayed_q": {"delayed_epsilon1": 0.005}}
"""``abshape env``'s own settings of a registered tabular learner, beside ``TabularConfig``'s
defaults (Delayed Q's ε1 for models of thousands of states); a learner without an entry runs
with the defaults."""


@dataclass(frozen=True, eq=False)
class EnvPlan:
    """Everything :func:`train_on_env` checked before training (:func:`plan_env_run`)."""

    model: EnvModel
    abstraction: EnvAbstraction
    checks: ModelChecks
    learner: str
    steps: int
    seeds: tuple[int, ...]
    eval_every: int
    gamma: float
    end_mode: str
    workers: int
    failure_end_mode: str = "zeroed"
    failure_states: tuple[int, ...] = ()
    potential_scale: float = 1.0
    shaped: bool = True
    goal_potential: float | None = None
    truncation_end_mode: str | None = None
    epsilon_decay_steps: int | None = None
    sb3_obs: str = "index"
    sb3_envs: int = 1
    bonus: Any = None  # abshape.envs.exploration.ExplorationBonus | None
    abstract_solver: str = "learn"


POTENTIAL_SCALES: tuple[str, ...] = ("auto", "scale", "goal", "none")
"""``--potential-scale``: ``auto`` is ``goal`` for a time-dependent goal reward (MiniGrid's
own), else ``scale``."""


def resolve_potential_scale(model: EnvModel, spec: str) -> str:
    """``auto`` resolved: ``goal`` where the goal reward depends on time, else ``scale``.

    Measured (MiniGrid's own reward, ours, 200k steps, seeds 0-4, runs whose final greedy
    success is 1): ``goal`` 17 of 20 runs on FourRooms, MultiRoom-N4-S5, DoorKey-8x8 and
    LavaGapS7 (2, 5, 5, 5), ``scale`` 8 (0, 3, 5, 0), ``none`` 11 (5, 1, 4, 1).

    Example:
        >>> from abshape.envs.families.loader import load_env_model
        >>> resolve_potential_scale(load_env_model("FrozenLake-v1"), "auto")
        'scale'
    """
    if spec not in POTENTIAL_SCALES:
        raise AbshapeError(f"--potential-scale {spec!r}: use {', '.join(POTENTIAL_SCALES)} "
                           f"(auto, the default){did_you_mean(spec, POTENTIAL_SCALES)}")
    if spec != "auto":
        return spec
    return "goal" if model.goal_reward_range is not None else "scale"


def potential_scale_for(model: EnvModel, spec: str) -> float:
    """The factor of Φ: ``scale`` = the ground's smallest goal reward (when it is in (0, 1)).

    The abstract MDP pays 1 at its goal (Def. 2), so Φ = V*_abstract ∘ φ is on the scale of a
    goal worth 1. Where the ground's goal pays r < 1, the last step into the goal is shaped to
    r - Φ(s) < 0 once Φ(s) > r, and the active learner learns to stay out of the goal. Scaled by
    r, Φ(s) = r V*_abstract(φ(s)) < r, since V*_abstract < 1 with γ < 1, so that step keeps a
    positive shaped reward. Goal rewards of 1 or more leave Φ as it is, ``none`` always does;
    ``auto`` is :func:`resolve_potential_scale`'s choice.

    ``goal`` leaves Φ's scale as it is and sets Φ = 1 (the abstract goal reward) at the goal
    states instead, kept at the goal's end: the last step is then shaped to
    r + γ - Φ(s) > r - 0.011 >= 0 (the generic path and SB3 only: :func:`plan_env_run`).

    A goal reward that depends on time (MiniGrid's own, ``--goal-reward minigrid``:
    :attr:`EnvModel.goal_reward_range`) is not the model's: with ``scale``, its smallest value
    within the time limit, 1 - 0.9 min(T, max_steps) / max_steps (0.1 at MiniGrid's own
    limit), is the scale, so that the last step stays positive for an arrival at any step; but
    so small a Φ hurt (see :func:`resolve_potential_scale`), so ``auto`` is ``goal`` there.

    Example:
        >>> from abshape.envs.families.loader import load_env_model
        >>> potential_scale_for(load_env_model("FrozenLake-v1"), "auto")
        1.0
    """
    if resolve_potential_scale(model, spec) in ("none", "goal"):
        return 1.0
    low = goal_reward_min(model)
    return low if 0.0 < low < 1.0 else 1.0


def goal_reward_min(model: EnvModel) -> float:
    """The smallest goal reward the live env pays within the time limit (the worst case).

    The model's smallest goal-transition reward, or the low end of
    :attr:`EnvModel.goal_reward_range` where the reward depends on time.
    """
    if model.goal_reward_range is not None:
        return float(model.goal_reward_range[0])
    r_goal = model.mdp.reward[model.goal & (model.mdp.prob > 0)]
    return float(r_goal.min()) if r_goal.size else 1.0


def parse_env_kwargs(text: str | None) -> dict[str, Any]:
    """The ``--env-kwargs`` JSON object.

    Raises:
        AbshapeError: for text that is not JSON (naming the line, column and character
            position) or JSON that is not an object.

    Example:
        >>> parse_env_kwargs('{"map_name": "8x8"}')
        {'map_name': '8x8'}
        >>> parse_env_kwargs('{"map_name": 8x8}')
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: --env-kwargs is not valid JSON: Expecting ',' delimiter at \
line 1, column 15 (char 14); give an object such as '{"map_name": "8x8", "is_slippery": false}'
    """
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise AbshapeError(
            f"--env-kwargs is not valid JSON: {err.msg} at line {err.lineno}, column "
            f"{err.colno} (char {err.pos}); give an object such as "
            "'{\"map_name\": \"8x8\", \"is_slippery\": false}'") from None
    if not isinstance(value, dict):
        raise AbshapeError(f"--env-kwargs must be a JSON object ({{...}}), got "
                           f"{type(value).__name__}: {text}")
    return value


def _check_sb3_options(learner: str, env_id: str, sb3_obs: str, sb3_envs: int, bonus: str,
                       bonus_scale: float | None) -> Any:
    """The SB3 learners' options checked; returns the bonus record (or None)."""
    from abshape.envs.exploration import check_bonus

    bonus_record = check_bonus(bonus, bonus_scale)
    if bonus_record is not None and (not is_sb3(learner) or not is_minigrid_id(env_id)):
        raise AbshapeError(f"--bonus {bonus} is for the SB3 learners on MiniGrid ids (it counts "
                           f"MiniGrid cells); not for {learner} on {env_id}")
    if sb3_obs not in SB3_OBS:
        raise AbshapeError(f"--sb3-obs {sb3_obs!r}: use {' or '.join(SB3_OBS)}"
                           f"{did_you_mean(sb3_obs, SB3_OBS)}")
    if isinstance(sb3_envs, bool) or not isinstance(sb3_envs, int | np.integer) or sb3_envs < 1:
        raise AbshapeError(f"--sb3-envs is {sb3_envs!r}; give an integer >= 1")
    if (sb3_obs != "index" or sb3_envs != 1) and not is_sb3(learner):
        raise AbshapeError(f"--sb3-obs and --sb3-envs are for the SB3 learners; {learner} is "
                           "tabular")
    return bonus_record


def _check_learner(learner: str, shaping: bool, truncation_end_mode: str | None, end_mode: str,
                   failure_end_mode: str) -> None:
    """The learner's name (:func:`~abshape.experiments.env_choices.env_learners`) and end modes."""
    learners = env_learners()
    if learner not in learners:
        raise AbshapeError(f"--learner {learner!r} is not one of {', '.join(learners)}"
                           f"{did_you_mean(learner, learners)}")
    if not shaping and not is_sb3(learner):
        raise AbshapeError(f"--no-shaping is for the SB3 learners; {learner} is "
                           + ("shaped by definition: its unshaped baseline is q_learning"
                              if learner == "ours" else "never shaped"))
    if truncation_end_mode not in (None, "kept", "zeroed"):
        raise AbshapeError(f"--truncation-end-mode {truncation_end_mode!r}: use kept or zeroed "
                           "(default: --end-mode's)")
    if end_mode not in ("kept", "zeroed"):
        raise AbshapeError(f"--end-mode {end_mode!r}: use kept (the paper's) or zeroed")
    if failure_end_mode not in ("kept", "zeroed"):
        raise AbshapeError(f"--failure-end-mode {failure_end_mode!r}: use zeroed (the "
                           "default) or kept")
    if end_mode == "zeroed" and failure_end_mode == "kept":
        raise AbshapeError("--failure-end-mode kept is for --end-mode kept: with --end-mode "
                           "zeroed every end, failures included, is zeroed; use --end-mode kept "
                           "--failure-end-mode kept (the paper's rule at every end) or drop "
                           "--failure-end-mode")


def _check_budget(learner: str, gamma: float, steps: int, epsilon_decay_steps: int | None,
                  seeds: Sequence[int]) -> tuple[int, ...]:
    """γ, the steps, the ε decay and the seeds checked; returns the seeds."""
    if not 0.0 < gamma < 1.0:
        raise AbshapeError(f"--gamma is {gamma}; it must be in (0, 1)")
    if isinstance(steps, bool) or int(steps) < 1:
        raise AbshapeError(f"--steps is {steps}; give an integer >= 1")
    if epsilon_decay_steps is not None:
        if is_sb3(learner):
            tabular = ", ".join(n for n in env_learners() if not is_sb3(n))
            raise AbshapeError(f"--epsilon-decay-steps is for the tabular learners ({tabular}); "
                               f"{learner} has its own exploration")
        if isinstance(epsilon_decay_steps, bool) or int(epsilon_decay_steps) < 1:
            raise AbshapeError(f"--epsilon-decay-steps is {epsilon_decay_steps}; give an "
                               "integer >= 1")
    seed_list = tuple(int(s) for s in seeds)
    if not seed_list or min(seed_list) < 0:
        raise AbshapeError("give at least one seed, each >= 0")
    if is_sb3(learner) and not sb3_installed():
        raise AbshapeError(f"--learner {learner} needs Stable-Baselines3; install abshape[sb3]")
    return seed_list


def ground_algorithm(learner: str) -> str | None:
    """The registered tabular learner that trains the ground (``ours``: active-passive; SB3: None).

    Example:
        >>> ground_algorithm("ours"), ground_algorithm("delayed_q"), ground_algorithm("sb3-dqn")
        ('active_passive', 'delayed_q', None)
    """
    if is_sb3(learner):
        return None
    return "active_passive" if learner == "ours" else learner


def _check_model_fits(learner: str, model: EnvModel) -> None:
    """The learner's own model check (:attr:`abshape.agents.registry.LearnerSpec.check_model`)."""
    from abshape.agents.registry import learner_spec

    algorithm = ground_algorithm(learner)
    check = None if algorithm is None else learner_spec(algorithm).check_model
    if check is None:
        return
    try:
        check(model.mdp)
    except AbshapeError as err:
        raise AbshapeError(f"--learner {learner} on {model.env_id}: {err}; use another learner"
                           ) from None


def _end_edits(model: EnvModel, learner: str, shaped: bool, end_mode: str,
               failure_end_mode: str, potential_scale: str) -> tuple[tuple[int, ...],
                                                                      float | None]:
    """(the failure states given Φ = 0, the goal states' Φ or None) of the run."""
    failing: tuple[int, ...] = ()
    if shaped and end_mode == "kept" and failure_end_mode == "zeroed":
        from abshape.mdp import failure_states

        failing = tuple(int(x) for x in np.flatnonzero(failure_states(model.mdp, model.goal)))
    goal_potential = None
    if resolve_potential_scale(model, potential_scale) == "goal" and shaped:
        if learner == "ours" and model.goal_reward_range is None:
            raise AbshapeError("--potential-scale goal is for the live-env learners: SB3, or "
                               "ours with --goal-reward minigrid; use auto or none")
        goal_potential = 1.0
    return failing, goal_potential


def _abstraction_of(model: EnvModel, abstraction: str | None, scale: float,
                    abstract_model: str) -> EnvAbstraction:
    """The run's abstraction (``None``/``auto``: the one choice, :mod:`.abstraction_choice`)."""
    if abstraction is None or abstraction == "auto":
        from abshape.experiments.abstraction_choice import default_abstraction

        abstraction = default_abstraction(model, abstraction)
    return build_abstraction(model, abstraction, scale, abstract_model)


def plan_env_run(env_id: str, *, env_kwargs: dict[str, Any] | None = None,
                 layout_seed: int | None = None, abstraction: str | None = None,
                 learner: str = "ours", steps: int = 200_000, seeds: Sequence[int] = range(5),
                 gamma: float = 0.99, time_limit: int | None = None,
                 eval_every: int | None = None, end_mode: str = "kept",
                 workers: int | None = None, failure_end_mode: str = "zeroed",
                 goal_reward: float | str | None = None,
                 potential_scale: str = "auto", shaping: bool = True,
                 truncation_end_mode: str | None = None,
                 abstract_model: str = "neighbours",
                 epsilon_decay_steps: int | None = None, sb3_obs: str = "index",
                 sb3_envs: int = 1, bonus: str = "none",
                 bonus_scale: float | None = None, max_states: int | None = None,
                 abstract_solver: str = "learn") -> EnvPlan:
    """Validate everything and build the model, abstraction and checks; no training.

    ``abstraction`` None: ``rooms`` where the env has walls (abshape, MiniGrid), else
    ``quadrants``. ``shaping`` False: the SB3 learners on the plain env, without
    :class:`~abshape.shaping.PotentialShaping` (their baseline; ``ours`` is shaped by
    definition, its unshaped baseline is ``q_learning``). ``truncation_end_mode``: the potential
    at a truncation (``kept``, ``zeroed``; None: ``end_mode``'s), ``ours`` on the compiled path
    (:attr:`abshape.agents.config.TabularConfig.truncation_end_mode`). ``abstract_model``: the
    abstract MDP, ``neighbours`` (default) or ``induced`` (:func:`build_abstraction`; its rewards
    are the ground's, so ``--potential-scale scale`` leaves it as it is: factor 1).
    ``epsilon_decay_steps``: the tabular ground learners' ε decays linearly over this many steps
    and then stays at its end value 0 (None: over the whole run, the default;
    :attr:`abshape.agents.config.TabularConfig.epsilon_decay_steps`). ``sb3_obs``: what the
    SB3 learners observe (:data:`~abshape.experiments.envs_sb3.SB3_OBS`); ``sb3_envs``: how
    many envs they step at once (a ``DummyVecEnv``;
    :func:`~abshape.experiments.envs_sb3.sb3_train_schedule` keeps the updates per step).
    ``bonus``: ``count``, the SB3 learners on MiniGrid with MiniGrid's count bonus of
    ``bonus_scale`` (:mod:`abshape.envs.exploration`: reward r + F + b). ``max_states``:
    MiniGrid's search stops past this many states (:func:`load_env_model`).
    ``abstract_solver``: what is done with an abstract level that did not learn
    (:func:`abshape.hierarchy.train_hierarchy`'s: ``learn``, the paper's method and this
    function's default, keeps it and reports it; ``auto``, ``abshape env``'s default,
    retrains it, then uses its exact values; ``exact`` solves it by value iteration).

    Raises:
        AbshapeError: for any bad input (see :func:`load_env_model`, :func:`build_abstraction`).
    """
    check_abstract_model(abstract_model)
    if abstract_solver not in ABSTRACT_SOLVERS:
        raise AbshapeError(f"--abstract-solver {abstract_solver!r}: use one of "
                           f"{', '.join(ABSTRACT_SOLVERS)}")
    bonus_record = _check_sb3_options(learner, env_id, sb3_obs, sb3_envs, bonus, bonus_scale)
    _check_learner(learner, shaping, truncation_end_mode, end_mode, failure_end_mode)
    seed_list = _check_budget(learner, gamma, steps, epsilon_decay_steps, seeds)
    model = load_env_model(env_id, env_kwargs, layout_seed, gamma, time_limit, goal_reward,
                           max_states)
    refusal = SB3_OBSERVATIONS[sb3_obs].refusal(model)
    if refusal is not None:
        raise AbshapeError(refusal)
    scale = potential_scale_for(model, potential_scale)
    _check_model_fits(learner, model)
    if abstract_model == "induced":
        scale = 1.0  # the induced model pays the ground's own rewards
    abst = _abstraction_of(model, abstraction, scale, abstract_model)
    shaped = (learner == "ours" or is_sb3(learner)) and shaping
    failing, goal_potential = _end_edits(model, learner, shaped, end_mode, failure_end_mode,
                                         potential_scale)
    potential = end_edited_potential(abst.potential, failing, model.goal_states, goal_potential)
    checks = model_checks(model, potential, gamma, end_mode, shaped)
    every = max(1, math.ceil(steps / DEFAULT_EVALUATIONS)) if eval_every is None else eval_every
    if isinstance(every, bool) or int(every) < 1:
        raise AbshapeError(f"--eval-every is {every}; give an integer >= 1")
    return EnvPlan(model, abst, checks, learner, int(steps), seed_list, int(every), gamma,
                   end_mode, int(workers or available_cores()),
                   "none" if not shaped else "zeroed" if end_mode == "zeroed" else failure_end_mode,
                   failing, scale, shaped, goal_potential,
                   truncation_end_mode if learner == "ours" or is_sb3(learner) else None,
                   None if epsilon_decay_steps is None else int(epsilon_decay_steps),
                   sb3_obs, int(sb3_envs), bonus_record, abstract_solver)


def eval_points(steps: int, every: int) -> list[int]:
    """The steps of a run's evaluations: every ``every`` steps from 0, and the last step.

    Example:
        >>> eval_points(10, 4)
        [0, 4, 8, 10]
    """
    pts = list(range(0, steps + 1, every))
    if pts[-1] != steps:
        pts.append(steps)
    return pts


def tabular_configs(plan: EnvPlan) -> tuple[Any, Any]:
    """(the abstract level's config, the ground learner's config) of a tabular run.

    The ground learner is :func:`ground_algorithm`'s, with :data:`LEARNER_SETTINGS`; the ground
    runs evaluate exactly, on the success model, inside the run.
    """
    from abshape.agents.config import TabularConfig

    T = plan.model.time_limit
    abstract = TabularConfig("q_learning", ABSTRACT_STEPS, ABSTRACT_TIME_LIMIT,
                             eval_every=1000, eval_episodes=0, exact_eval=False)
    ground = TabularConfig("q_learning", plan.steps, T, eval_every=plan.eval_every,
                           eval_episodes=0, exact_eval=True,
                           epsilon_decay_steps=plan.epsilon_decay_steps)
    if plan.learner == "ours":
        ground = ground.replace(algorithm="active_passive", epsilon_start=0.5,
                                end_mode=plan.end_mode,
                                truncation_end_mode=plan.truncation_end_mode,
                                failure_end_mode=plan.failure_end_mode
                                if plan.failure_end_mode in ("kept", "zeroed") else "zeroed")
    elif plan.learner != "q_learning" and not is_sb3(plan.learner):
        ground = ground.replace(algorithm=plan.learner,
                                **LEARNER_SETTINGS.get(plan.learner, {}))
    return abstract, ground
