"""``abshape env ENV_ID``: the method, or a baseline, on a Gymnasium env you already use.

Toy-text (FrozenLake, Taxi, CliffWalking), abshape's grids and MiniGrid layouts have exact
models, so the greedy policy's success (reaching a goal, never any termination) is computed
exactly at every evaluation, and ``optimal_success_rate`` says what is reachable within the time
limit. The work is :func:`abshape.experiments.env_train.train_on_env` (planned by
:func:`abshape.experiments.env_plan.plan_env_run`); this module parses arguments and prints.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from abshape.cli.common import add_abstract_solver_flag, add_command, add_workers_flag, int_at_least
from abshape.validation import MAX_TIME_LIMIT


def _rate(steps_per_s: float) -> str:
    """A rate for people: ``12.3M steps/s`` from a million on, else ``4,567 steps/s``."""
    if steps_per_s >= 1e6:
        return f"{steps_per_s / 1e6:.2f}M steps/s"
    return f"{steps_per_s:,.0f} steps/s"


def _gamma(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--gamma is {text!r}; give a number in (0, 1)"
                                         ) from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"--gamma is {value}; give a number in (0, 1)")
    return value


def _goal_reward(text: str) -> float | str:
    from abshape.core import AbshapeError
    from abshape.envs.families.minigrid import parse_goal_reward

    try:
        value = parse_goal_reward(text)
    except AbshapeError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    assert value is not None
    return value


DESCRIPTION = ("Train a learner on a Gymnasium env with an exact model: {supported}. 'ours' "
               "learns the abstract MDP of the abstraction first, then shapes active-passive "
               "Q-learning on the env with its values. Success is reaching a goal within the "
               "time limit, computed exactly on the model for the greedy policy; "
               "optimal_success_rate is the best any policy reaches. Checks of the paper's "
               "assumptions (failure terminations, goal reward below the potential) are printed "
               "as warnings before training.")
"""The command's ``--help`` description (``{supported}``: the env families' ids)."""


def register(sub: Any) -> None:
    """Add the ``env`` command."""
    from abshape.cli.env_layouts import add_arguments as add_layout_arguments
    from abshape.envs.families import supported_text
    from abshape.experiments.env_choices import (
        ABSTRACT_MODELS,
        LAYOUT_LEARNERS,
        command_learners,
        env_learners,
    )

    learners = env_learners()

    p = add_command(sub, "env", run, "train on a Gymnasium env (toy-text, abshape, MiniGrid) "
                    "and measure success", DESCRIPTION.format(supported=supported_text()))
    p.add_argument("env_id", metavar="ENV_ID", help="a Gymnasium id, e.g. FrozenLake-v1, "
                   "Taxi-v4, abshape/Rooms8-v0, MiniGrid-DoorKey-8x8-v0")
    p.add_argument("--env-kwargs", metavar="JSON", default=None,
                   help="keyword arguments of gym.make, a JSON object, e.g. "
                        "'{\"map_name\": \"8x8\"}'")
    p.add_argument("--layout-seed", type=int_at_least(0, "--layout-seed"), default=None,
                   help="MiniGrid: the seed of the layout (default 0)")
    p.add_argument("--abstraction", metavar="auto|rooms|quadrants|objects|FILE",
                   default="auto",
                   help="rooms (from the walls), quadrants (of the grid; Taxi: taxi quadrant x "
                        "passenger), objects (MiniGrid: rooms x what is carried x each door "
                        "locked at the start x boxes opened x balls moved), or a file with one "
                        "block per state (JSON list or integers); auto (default): objects where "
                        "the agent can carry objects (MiniGrid), else rooms where "
                        "their potential carries direction (takes two values or more off the "
                        "goal), else quadrants; the choice and its reason are printed")
    p.add_argument("--abstract-model", choices=ABSTRACT_MODELS, default="neighbours",
                   help="the abstraction's abstract MDP: neighbours (default; 'go to a "
                        "neighbouring block', failure 0.1) or induced (induced from the ground "
                        "model: 'go to block j' runs the ground's option until it leaves the "
                        "block; refused where blocks² solves are too many)")
    p.add_argument("--learner", choices=command_learners(), default=None,
                   help=f"{', '.join(learners)}: ours (default), a tabular learner of the "
                        "registry (unshaped), or SB3 (shaped with ours' potential); with "
                        f"--layouts: {', '.join(LAYOUT_LEARNERS)} (default ppo, abshape's lean "
                        "PPO)")
    _add_training_options(p)
    _add_sb3_options(p)
    p.add_argument("--analyze-only", action="store_true",
                   help="print the checks (failure ends, reward scale against the potential, "
                        "success definition, optimal success) and stop: no training")
    p.add_argument("--max-states", type=int_at_least(1, "--max-states"), default=None,
                   metavar="N", help="MiniGrid: stop the search of reachable states past N "
                   "(default 300000; about 1 kB a state)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_layout_arguments(p)


def _add_training_options(p: Any) -> None:
    """The options of the training: budget, seeds, γ, time limit, evaluations, episode ends."""
    p.add_argument("--steps", type=int_at_least(1, "--steps"), default=200_000,
                   help="env steps per seed (default 200000)")
    p.add_argument("--seeds", type=int_at_least(1, "--seeds"), default=5,
                   help="number of seeds (default 5)")
    p.add_argument("--seed", type=int_at_least(0, "--seed"), default=0,
                   help="first seed (default 0); run i uses seed + i")
    p.add_argument("--gamma", type=_gamma, default=0.99, help="ground discount (default 0.99)")
    p.add_argument("--time-limit", type=int_at_least(1, "--time-limit", MAX_TIME_LIMIT),
                   default=None,
                   help="episode time limit (default: the env's; 200 where it has none)")
    p.add_argument("--eval-every", type=int_at_least(1, "--eval-every"), default=None,
                   help="steps between evaluations (default: steps / 50)")
    p.add_argument("--end-mode", choices=("kept", "zeroed"), default="kept",
                   help="the potential at episode ends for shaped learners (default kept, the "
                        "paper's)")
    p.add_argument("--failure-end-mode", choices=("zeroed", "kept"), default="zeroed",
                   help="the potential at failure ends (holes, lava) when --end-mode is kept: "
                        "zeroed (default: Φ = 0 at the states only failures enter, so dying is "
                        "never paid for) or kept (the paper's rule, which assumes every "
                        "termination is a goal)")
    p.add_argument("--truncation-end-mode", choices=("kept", "zeroed"), default=None,
                   help="ours and sb3-*: the potential at a truncation (the time limit), its own "
                        "end mode (default: --end-mode's)")
    p.add_argument("--potential-scale", choices=("auto", "scale", "goal", "none"),
                   default="auto",
                   help="keep the last step into the goal from being shaped below 0. scale: Φ "
                        "times the ground's smallest goal reward where it is below 1; goal: Φ = 1 "
                        "at the goal states (SB3, or ours with --goal-reward minigrid); auto "
                        "(default): goal for MiniGrid's own time-dependent reward, else scale; "
                        "none: Φ as the abstract MDP's goal reward of 1 gives it")
    p.add_argument("--goal-reward", type=_goal_reward, default=None, metavar="R|minigrid",
                   help="MiniGrid: the goal reward (default 1; MiniGrid pays "
                        "1 - 0.9 t / max_steps, which no stationary model has: 'minigrid' "
                        "trains on that reward, the tabular learners on the live env)")
    p.add_argument("--epsilon-decay-steps", type=int_at_least(1, "--epsilon-decay-steps"),
                   default=None, metavar="N",
                   help="tabular learners: ε decays linearly over the first N steps, then stays "
                        "at 0 (default: over the whole run)")
    add_abstract_solver_flag(p)
    add_workers_flag(p)


def _add_sb3_options(p: Any) -> None:
    """The options of the SB3 learners (and ``--no-shaping``, their unshaped baseline)."""
    from abshape.experiments.env_choices import LAYOUT_OBS
    from abshape.experiments.envs_sb3 import SB3_OBS, SB3_OBSERVATIONS

    p.add_argument("--no-shaping", action="store_true",
                   help="SB3 learners: train on the plain env, without PotentialShaping (their "
                        "unshaped baseline)")
    fixed = "; ".join(f"{o.name}{' (default)' if o.name == SB3_OBS[0] else ''}: {o.help}"
                      for o in SB3_OBSERVATIONS.values())
    p.add_argument("--sb3-obs", choices=(*SB3_OBS, *LAYOUT_OBS), default=None,
                   help=f"SB3 learners: what the network sees; {fixed}; with --layouts: "
                        f"{', '.join(LAYOUT_OBS)} (the default), MiniGrid's 7x7x3 view read by "
                        "its docs' CNN")
    p.add_argument("--sb3-envs", type=int_at_least(1, "--sb3-envs"), default=None, metavar="N",
                   help="SB3 learners: step N copies of the env at once (a DummyVecEnv), with "
                        "the same updates per env step (default 1; --layouts: 8)")
    p.add_argument("--bonus", choices=("none", "count"), default="none",
                   help="SB3 learners on MiniGrid: an exploration bonus; count: MiniGrid's "
                        "PositionBonus, scale/sqrt(visits of the cell), added outside the "
                        "shaping (reward r + F + b; default none)")
    p.add_argument("--bonus-scale", type=float, default=None, metavar="S",
                   help="the count bonus's scale (default 0.01)")


def run(args: argparse.Namespace) -> int:
    """Validate, warn, train, print (or, with ``--analyze-only``, print the checks)."""
    from abshape.cli.env_layouts import check_fixed, run_layouts
    from abshape.experiments.env_plan import parse_env_kwargs, plan_env_run
    from abshape.experiments.env_report import env_checks
    from abshape.experiments.env_train import train_on_env
    from abshape.experiments.envs_sb3 import SB3_OBS

    if args.layouts is not None:
        return run_layouts(args)
    args.learner = args.learner or "ours"
    check_fixed(args)
    plan = plan_env_run(
        args.env_id, env_kwargs=parse_env_kwargs(args.env_kwargs), layout_seed=args.layout_seed,
        abstraction=args.abstraction, learner=args.learner, steps=args.steps,
        seeds=range(args.seed, args.seed + args.seeds), gamma=args.gamma,
        time_limit=args.time_limit, eval_every=args.eval_every, end_mode=args.end_mode,
        workers=args.workers, failure_end_mode=args.failure_end_mode,
        goal_reward=args.goal_reward, potential_scale=args.potential_scale,
        shaping=not args.no_shaping, truncation_end_mode=args.truncation_end_mode,
        abstract_model=args.abstract_model, epsilon_decay_steps=args.epsilon_decay_steps,
        sb3_obs=args.sb3_obs or SB3_OBS[0], sb3_envs=args.sb3_envs or 1, bonus=args.bonus,
        bonus_scale=args.bonus_scale, max_states=args.max_states,
        abstract_solver=args.abstract_solver)
    choice = _say_choice(plan, args)
    if args.analyze_only:
        report = env_checks(plan)
        print(json.dumps({**report.to_dict(), "abstraction_choice": choice}, allow_nan=False)
              if args.json else report.to_text(), end="\n" if args.json else "")
        return 0
    said = _before_the_run(plan, args.json)
    result = train_on_env(plan)
    not_learnt = result.not_learnt()
    for line in not_learnt:
        print(f"abshape env: warning: {line}", file=sys.stderr)
    if args.json:
        d = result.to_dict()
        d["warnings"] = [*d["warnings"], *said, *not_learnt]
        d["abstraction_choice"] = choice
        print(json.dumps(d))
        return 0
    r = result
    reached = [s for s in r.steps_to_90pct_success if s is not None]
    out = sys.stdout
    bonus = "" if r.bonus is None else f" + count bonus {r.bonus.scale:g}"
    print(f"{r.env} ({r.n_states} states, {r.n_actions} actions), {r.learner}{bonus}, abstraction "
          f"{r.abstraction} ({r.abstract_states} blocks"
          f"{', induced model' if r.abstract_model == 'induced' else ''}): "
          f"{_count(len(r.seeds), 'seed')} x {r.steps} "
          f"steps in {r.wall_s:.2f} s ({_rate(r.steps_per_s)})", file=out)
    print(f"  success within {r.time_limit} steps (greedy, exact)  {r.success_rate:.3f} "
          f"(per seed {', '.join(f'{x:.3f}' for x in r.success_rate_per_seed)})", file=out)
    if r.optimal_success_rate is not None:
        print(f"  optimal success within {r.time_limit} steps      {r.optimal_success_rate:.3f}",
              file=out)
    print(f"  stays >= 90% success: {len(reached)}/{_count(len(r.seeds), 'seed')}"
          + (f", from step {min(reached)} to {max(reached)}" if reached else ""), file=out)
    if r.optimal_success_rate is not None and r.optimal_success_rate < 0.9:
        near = [s for s in r.steps_to_90pct_of_optimal if s is not None]
        print(f"  stays >= 90% of the optimum ({0.9 * r.optimal_success_rate:.3f}, the optimum "
              f"is below 0.9): {len(near)}/{_count(len(r.seeds), 'seed')}"
              + (f", from step {min(near)} to {max(near)}" if near else ""), file=out)
    return 0


def _say_choice(plan: Any, args: argparse.Namespace) -> dict[str, Any] | None:
    """``--abstraction auto``: say which abstraction was chosen and why (stderr, JSON)."""
    if args.abstraction != "auto":
        return None
    from abshape.experiments.abstraction_choice import choose_abstraction

    c = choose_abstraction(plan.model)
    if not args.json:
        print(f"abshape env: abstraction auto: {c.name} ({c.reason})", file=sys.stderr)
    return {"chosen": c.name, "reason": c.reason, "blocks": c.blocks}


def _before_the_run(plan: Any, quiet: bool) -> list[str]:
    """Say the learner's known traps before training (on stderr); return the warnings.

    Delayed Q: :func:`abshape.agents.traps.delayed_q_traps` (its budget and resolution
    against m, ε1, γ and the model's size). SB3: the first line says whether the run is shaped
    (and, below it, a progress bar over its evaluations).
    """
    from abshape.agents.traps import delayed_q_traps
    from abshape.experiments.env_plan import tabular_configs  # the run's own learner
    from abshape.mdp import value_iteration

    said: list[str] = []
    if plan.learner == "delayed_q":
        mdp = plan.model.mdp  # built with the run's γ
        v = value_iteration(mdp).values
        said = delayed_q_traps(mdp.n_states, mdp.n_actions, tabular_configs(plan)[1],
                               plan.gamma, float(mdp.initial @ v))
    for line in said:
        print(f"abshape env: warning: {line}", file=sys.stderr)
    if plan.learner.startswith("sb3-") and not quiet:
        how = (f"shaped by PotentialShaping (Φ from {plan.abstraction.name}, "
               f"{plan.abstraction.n_blocks} blocks)" if plan.shaped
               else "unshaped (--no-shaping: the plain env)")
        print(f"abshape env: {plan.learner} on {plan.model.env_id}, {how}; "
              f"{len(plan.seeds)} x {plan.steps} steps", file=sys.stderr)
    return said


def _count(n: int, noun: str) -> str:
    """``1 seed``, ``3 seeds``.

    Example:
        >>> _count(1, "seed"), _count(3, "seed")
        ('1 seed', '3 seeds')
    """
    return f"{n} {noun}{'s' * (n != 1)}"
