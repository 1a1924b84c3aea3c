"""Every abstract level checked against its exact model after it trains (issue 21, item 1).

An abstract level has an exact model, so what its learner passes down can be judged exactly:
its learnt V at the start against value iteration's, and its greedy policy's probability of
reaching the goal within the level's time limit against the optimal policy's. The rule
(:func:`did_learn`):

    a level **learnt** iff its greedy policy reaches the goal within the time limit with at
    least :data:`SUCCESS_FRACTION` (0.9) of the probability of value iteration's greedy
    policy, its learnt V(start) is at least :data:`VALUE_FRACTION` (0.5) of V*(start), and
    in at least :data:`COVERAGE_FRACTION` (0.9) of its states with V* > 0 the learnt V is at
    least :data:`VALUE_FRACTION` of V* (the *coverage*).

The first part catches a table whose greedy policy loops; the second a table that is nearly
zero (V ≡ 0: every action tied, a random walk that may still reach a small level's goal), whose
potential carries no direction; the third a table learnt only along the level's own route from
its start: the blocks off it keep V ≈ 0, and the level below, shaped away from them, settles on
a longer route where the shortest one crosses them (a generated 4x4-room map: 5 of 15 rooms at
V ≈ 0, the ground at 56.3 steps against the optimum's 51.7 in 8 of 10 seeds; with the exact
values, 10 of 10 at the optimum). A level whose V* is 0 everywhere (no goal reachable)
trivially learnt.

What is done with a level that did not learn is the *abstract solver*
(:data:`AbstractSolver`), per seed:

- ``"learn"``: nothing (the paper's method; every paper config is bit-identical); the check
  is only reported.
- ``"auto"``: retrain that seed's run with :data:`RETRAIN_FACTOR` times the budget (and the
  same number of evaluations), at most :data:`RETRAIN_TRIES` times and never beyond
  :data:`RETRAIN_CAP_STEPS` steps; if it still did not learn, its values are replaced by the
  exact ones (V* by value iteration), with a warning. A level that learnt is left exactly as
  trained.
- ``"exact"``: the abstract levels are not trained; each passes down V* (the ``exact``
  potential source of every level).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, FloatArray
from abshape.mdp import TabularMDP, finite_horizon_evaluation, goal_entries, greedy_policy

AbstractSolver = Literal["learn", "exact", "auto"]
"""How the abstract levels' values are obtained: learnt only, exact only, or learnt and checked."""

ABSTRACT_SOLVERS: tuple[str, ...] = ("learn", "exact", "auto")

SUCCESS_FRACTION = 0.9
"""A learnt greedy policy reaches the goal with at least this fraction of the exact policy's
probability (both within the level's time limit)."""

VALUE_FRACTION = 0.5
"""A learnt V(start) is at least this fraction of V*(start)."""

COVERAGE_FRACTION = 0.9
"""At least this fraction of the states with V* > 0 have a learnt V of VALUE_FRACTION x V*."""

RETRAIN_FACTOR = 4
"""``auto``: a failed run is retrained with this many times its previous budget."""

RETRAIN_TRIES = 2
"""``auto``: at most this many retrainings (so up to 16x the configured budget)."""

RETRAIN_CAP_STEPS = 10_000_000
"""``auto``: no retraining beyond this many steps (then the exact values replace the table)."""


@dataclass(frozen=True)
class LevelCheck:
    """One abstract level's run for one seed, judged against its exact model.

    Attributes:
        level: the level's name.
        seed: the user's seed (not the level's derived one).
        learnt_v_start: V(start) of the learnt (passive) table, over the initial distribution.
        exact_v_start: V*(start) by value iteration.
        greedy_success: P(goal within the time limit) of the learnt greedy policy (uniform
            over ties, as the engine's exact evaluation).
        exact_success: the same for value iteration's greedy policy.
        coverage: the fraction of states with V* > 0 whose learnt V is at least
            :data:`VALUE_FRACTION` of V*.
        learnt: :func:`did_learn`.
        action: what was done: ``"kept"`` (learnt), ``"not learnt (kept: --abstract-solver
            learn)"``, ``"retrained: N steps"`` (learnt after retraining), ``"exact values"``
            (still failed, replaced), ``"exact (not trained)"`` (solver ``exact``).
        steps: the budget of the run whose table is reported.
    """

    level: str
    seed: int
    learnt_v_start: float
    exact_v_start: float
    greedy_success: float
    exact_success: float
    coverage: float
    learnt: bool
    action: str
    steps: int

    @property
    def replaced(self) -> bool:
        """Whether the level passes down V* instead of its learnt values."""
        return self.action.startswith("exact")

    def to_dict(self) -> dict[str, object]:
        """The JSON object."""
        return dataclasses.asdict(self)


def did_learn(learnt_v: float, exact_v: float, greedy_success: float,
              exact_success: float, coverage: float = 1.0) -> bool:
    """The rule of the module docstring: did a level learn?

    Example:
        >>> did_learn(0.40, 0.44, 0.97, 1.0), did_learn(0.0, 0.44, 0.95, 1.0)
        (True, False)
        >>> did_learn(0.43, 0.44, 0.30, 1.0), did_learn(0.0, 0.0, 0.0, 0.0)
        (False, True)
        >>> did_learn(0.55, 0.55, 1.0, 1.0, coverage=10 / 15)
        False
    """
    return (greedy_success >= SUCCESS_FRACTION * exact_success - 1e-12
            and learnt_v >= VALUE_FRACTION * exact_v - 1e-12
            and coverage >= COVERAGE_FRACTION - 1e-12)


def coverage(learnt_values: FloatArray, exact_values: FloatArray) -> float:
    """The fraction of states with V* > 0 whose learnt V is at least VALUE_FRACTION x V*.

    Example:
        >>> coverage(np.array([0.5, 0.0, 0.3, 0.0]), np.array([0.6, 0.5, 0.4, 0.0]))
        0.6666666666666666
    """
    live = np.asarray(exact_values) > 0
    if not live.any():
        return 1.0
    ok = np.asarray(learnt_values)[live] >= VALUE_FRACTION * np.asarray(exact_values)[live]
    return float(np.mean(ok))


def success_mdp(mdp: TabularMDP) -> TabularMDP:
    """``mdp`` with reward 1 on goal entries (:func:`abshape.mdp.goal_entries`), 0 else, γ 1.

    Its value within T steps is the probability of reaching a goal within T.
    """
    return TabularMDP(mdp.n_states, mdp.n_actions, mdp.ptr, mdp.next_state, mdp.prob,
                      goal_entries(mdp).astype(np.float64), mdp.terminated, mdp.initial, 1.0)


@dataclass(frozen=True)
class ExactLevel:
    """What a level's check compares with: its exact solution, computed once per level.

    Attributes:
        q: Q* (S, A) by value iteration.
        values: V* (S,).
        v_start: V*(start).
        success: P(goal within the time limit) of Q*'s greedy policy.
        success_model: :func:`success_mdp` of the level.
        time_limit: the level's time limit.
    """

    q: FloatArray
    values: FloatArray
    v_start: float
    success: float
    success_model: TabularMDP
    time_limit: int


def exact_level(mdp: TabularMDP, time_limit: int) -> ExactLevel:
    """The exact solution a level is checked against (:class:`ExactLevel`)."""
    from abshape.mdp import value_iteration

    sol = value_iteration(mdp)
    model = success_mdp(mdp)
    return ExactLevel(sol.q_values, sol.values, float(mdp.initial @ sol.values),
                      greedy_success(model, sol.q_values, time_limit), model, int(time_limit))


def greedy_success(success: TabularMDP, q: FloatArray, time_limit: int) -> float:
    """P(goal within ``time_limit``) of ``q``'s greedy policy (uniform over exact ties)."""
    ret, _ = finite_horizon_evaluation(success, greedy_policy(q), time_limit)
    return float(success.initial @ ret)


def check_run(name: str, seed: int, run: RunResult, exact: ExactLevel, mdp: TabularMDP,
              action: str | None = None) -> LevelCheck:
    """Judge one run of a level (``action``: default ``"kept"`` or ``"not learnt"``)."""
    q = np.asarray(run.q_passive, dtype=np.float64)
    if q.shape != exact.q.shape:
        raise AbshapeError(f"level {name!r}: the run's table has shape {q.shape}, the level's "
                           f"model {exact.q.shape}")
    v = q.max(axis=1)
    learnt_v = float(mdp.initial @ v)
    success = greedy_success(exact.success_model, q, exact.time_limit)
    cov = coverage(v, exact.values)
    ok = did_learn(learnt_v, exact.v_start, success, exact.success, cov)
    if action is None:
        action = "kept" if ok else "not learnt (kept: --abstract-solver learn)"
    return LevelCheck(name, int(seed), learnt_v, exact.v_start, success, exact.success, cov,
                      ok, action, int(run.config.total_steps))


def retrain_budgets(config: TabularConfig) -> list[TabularConfig]:
    """The configs of ``auto``'s retrainings of a failed run, in order (maybe none).

    Each has :data:`RETRAIN_FACTOR` times the previous budget, capped at
    :data:`RETRAIN_CAP_STEPS`, and ``eval_every`` scaled alike (the same number of
    evaluations); a budget that would not grow is dropped.

    Example:
        >>> cfg = TabularConfig("q_learning", total_steps=50_000, time_limit=30)
        >>> [c.total_steps for c in retrain_budgets(cfg)]
        [200000, 800000]
        >>> [c.total_steps for c in retrain_budgets(cfg.replace(total_steps=6_400_000))]
        [10000000]
    """
    out: list[TabularConfig] = []
    steps = int(config.total_steps)
    for _ in range(RETRAIN_TRIES):
        new = min(steps * RETRAIN_FACTOR, RETRAIN_CAP_STEPS)
        if new <= steps:
            break
        every = max(1, int(config.eval_every) * new // int(config.total_steps))
        out.append(config.replace(total_steps=new, eval_every=every))
        steps = new
    return out


def exact_run(seed: int, config: TabularConfig, q: FloatArray) -> RunResult:
    """The record of a level not trained (solver ``exact``): its table is Q*, no logs."""
    return RunResult.from_logs(seed, config, np.array(q, dtype=np.float64), None,
                               np.zeros((0, 7)), np.zeros((0, 6)), 0.0)


def check_summary(checks: tuple[LevelCheck, ...]) -> str:
    """One line for a level's checks over its seeds.

    Example:
        >>> c = LevelCheck("rooms", 0, 0.0, 0.44, 0.2, 1.0, 0.0, False, "exact values", 50_000)
        >>> print(check_summary((c,)))  # doctest: +NORMALIZE_WHITESPACE
        level 'rooms': learnt V(start) 0 vs exact 0.44, greedy success 0.2 vs 1, coverage 0;
        0/1 seeds learnt; exact values: 1
    """
    if not checks:
        return ""
    name = checks[0].level
    learnt = sum(c.learnt for c in checks)
    actions: dict[str, int] = {}
    for c in checks:
        key = c.action.split(":")[0] if c.action.startswith("retrained") else c.action
        actions[key] = actions.get(key, 0) + 1
    v = float(np.mean([c.learnt_v_start for c in checks]))
    s = float(np.mean([c.greedy_success for c in checks]))
    cov = float(np.mean([c.coverage for c in checks]))
    what = ", ".join(f"{k}: {n}" for k, n in actions.items())
    return (f"level {name!r}: learnt V(start) {v:.3g} vs exact {checks[0].exact_v_start:.3g}, "
            f"greedy success {s:.3g} vs {checks[0].exact_success:.3g}, coverage {cov:.3g}; "
            f"{learnt}/{len(checks)} seeds learnt; {what}")


def level_checks_json(checks: Sequence[LevelCheck]) -> dict[str, Any]:
    """An abstract level's checks, one per seed (at least one), as JSON.

    Keys: ``name``, ``exact_v_start``, ``exact_success``, ``learnt_v_start``,
    ``greedy_success``, ``coverage``, ``learnt``, ``action``, ``steps`` (the last six one per
    seed): ``abshape train``'s ``abstract_levels`` entries and ``abshape env``'s
    ``abstract_level``.
    """
    return {"name": checks[0].level, "exact_v_start": checks[0].exact_v_start,
            "exact_success": checks[0].exact_success,
            "learnt_v_start": [c.learnt_v_start for c in checks],
            "greedy_success": [c.greedy_success for c in checks],
            "coverage": [c.coverage for c in checks], "learnt": [c.learnt for c in checks],
            "action": [c.action for c in checks], "steps": [c.steps for c in checks]}


def not_learnt_line(checks: Sequence[LevelCheck], solver: str) -> str | None:
    """The warning an abstract level's checks call for (None: it learnt in every seed).

    One line, ``abshape train``'s and ``abshape env``'s: in how many seeds it did not learn
    (or learnt only when retrained), how far off it was, the rule, and what was done, with the
    fix under ``learn``. ``exact`` levels are solved, not learnt: None.
    """
    bad = [c for c in checks if not c.learnt or c.action.startswith("retrained")]
    if not bad or solver == "exact":
        return None
    if solver == "learn":
        what = ("kept as learnt (--abstract-solver learn); --abstract-solver auto "
                "retrains it, then uses its exact values")
    else:
        replaced = sum(c.replaced for c in checks)
        retrained = sum(c.action.startswith("retrained") and c.learnt for c in checks)
        what = (f"{retrained} learnt after retraining with a larger budget, {replaced} "
                "replaced by the level's exact values (value iteration)")
    c0 = checks[0]
    return (f"level {c0.level!r} did not learn in {len(bad)}/{len(checks)} seeds "
            f"(learnt V(start) down to {min(c.learnt_v_start for c in bad):.3g}, exact "
            f"{c0.exact_v_start:.3g}; coverage down to {min(c.coverage for c in bad):.3g}; "
            f"rule: greedy success >= {SUCCESS_FRACTION:g} x exact, V(start) >= "
            f"{VALUE_FRACTION:g} x exact, coverage >= {COVERAGE_FRACTION:g}): {what}")
