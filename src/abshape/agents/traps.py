"""Known traps of a learner, said before the run (issue 21, item 4): Delayed Q's budget.

Delayed Q-learning (Strehl et al. 2006, SPEC §2.4) starts optimistic, Q = 1/(1 − γ), acts
greedily, and lowers Q(s, a) only after m visits of (s, a), to the mean target plus ε1, and only
when that lowers it by at least 2 ε1. Two estimates follow from m, ε1, γ and the model's size,
and :func:`delayed_q_traps` warns when the run's settings cannot meet them:

- **Steps** (:func:`delayed_q_steps_estimate`): each successful update brings a pair's Q about
  a factor γ closer to its fixed point (an asynchronous value-iteration sweep, paid with m
  visits of the pair), from 1/(1 − γ) until it is within 2 ε1 / (1 − γ), where updates stop:
  ``ln(1 / (2 ε1)) / (1 − γ)`` rounds per pair, so about
  ``S · A · m · ln(1 / (2 ε1)) / (1 − γ)`` steps if every pair is visited alike. It is an
  estimate, not a bound: on deterministic FrozenLake 4x4 (m 30, ε1 0.005) it gives 88k steps at
  γ 0.9, where the runs succeeded at 28k, and 884k at γ 0.99.
- **Resolution** (:func:`delayed_q_resolution`): updates stop once Q is within 2 ε1 / (1 − γ)
  of its target, so values are only known to about that; when it exceeds half of V*(start), the
  greedy policy cannot tell the way to the goal from a loop (γ 0.99, ε1 0.005: 1.0 against
  FrozenLake's V*(start) 0.95: its greedy action loops in a corner, 0 successes in 2M steps;
  γ 0.9: 0.1 against 0.59, solved at 28k).
"""

from __future__ import annotations

import math

from abshape.agents.config import TabularConfig


def delayed_q_steps_estimate(n_states: int, n_actions: int, m: int, epsilon1: float,
                             gamma: float) -> int:
    """About how many steps Delayed Q needs to settle every pair (module docstring).

    Example:
        >>> delayed_q_steps_estimate(16, 4, 30, 0.005, 0.99)   # FrozenLake 4x4
        884193
        >>> delayed_q_steps_estimate(16, 4, 30, 0.005, 0.9)
        88420
    """
    rounds = math.log(1.0 / (2.0 * epsilon1)) / (1.0 - gamma) if epsilon1 < 0.5 else 1.0
    return math.ceil(n_states * n_actions * m * max(1.0, rounds))


def delayed_q_resolution(epsilon1: float, gamma: float) -> float:
    """2 ε1 / (1 − γ): how close to their targets Delayed Q's values get (module docstring).

    Example:
        >>> round(delayed_q_resolution(0.005, 0.99), 6), round(delayed_q_resolution(0.005, 0.9), 6)
        (1.0, 0.1)
    """
    return 2.0 * epsilon1 / (1.0 - gamma)


def delayed_q_traps(n_states: int, n_actions: int, config: TabularConfig, gamma: float,
                    v_start: float) -> list[str]:
    """The warnings of a Delayed Q run (none for another learner), each with its fix.

    Args:
        n_states: the model's states S.
        n_actions: its actions A.
        config: the learner (``total_steps``, ``delayed_m``, ``delayed_epsilon1``).
        gamma: the discount.
        v_start: V*(start) of the model (value iteration).

    Example:
        >>> cfg = TabularConfig("delayed_q", total_steps=2_000_000, time_limit=100,
        ...                     delayed_epsilon1=0.005)
        >>> [w[:35] for w in delayed_q_traps(16, 4, cfg, 0.99, 0.95)]
        ['Delayed Q cannot resolve the values']
        >>> delayed_q_traps(16, 4, cfg.replace(total_steps=200_000), 0.9, 0.59)
        []
    """
    if config.algorithm != "delayed_q":
        return []
    m, e1 = int(config.delayed_m), float(config.delayed_epsilon1)
    out = []
    need = delayed_q_steps_estimate(n_states, n_actions, m, e1, gamma)
    res = delayed_q_resolution(e1, gamma)
    alt = 0.9 if gamma > 0.9 else None
    fix = "; fix: a smaller ε1 or γ"
    if alt is not None:
        alt_need = delayed_q_steps_estimate(n_states, n_actions, m, e1, alt)
        fix = (f"; fix: a smaller γ ({alt:g}: about {alt_need:,} steps, resolution "
               f"{delayed_q_resolution(e1, alt):.3g}) or ε1")
    if res > 0.5 * v_start:
        out.append(f"Delayed Q cannot resolve the values: updates stop within 2 ε1 / (1 − γ) = "
                   f"{res:.3g} of their targets (ε1 {e1:g}, γ {gamma:g}), more than half of "
                   f"V*(start) {v_start:.3g}, so its greedy policy may loop instead of reaching "
                   f"the goal{fix}")
    if config.total_steps < need:
        out.append(f"Delayed Q may need about {need:,} steps to settle (S·A·m·ln(1/(2ε1))/(1−γ)"
                   f" with S {n_states}, A {n_actions}, m {m}, ε1 {e1:g}, γ {gamma:g}), more "
                   f"than the budget of {config.total_steps:,}; fix: --steps {need}"
                   + (fix.replace("; fix:", " or") if alt is not None else ""))
    return out
