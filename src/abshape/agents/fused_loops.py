"""The fused loop of the generic path: :func:`~abshape.agents.loops.run_loop` and the log in one.

For a :class:`~abshape.agents.learners.QLearner` on state-index observations,
:func:`~abshape.agents.loops.train_generic` runs the same steps as the generator loop and the
learner's ``act``/``update`` written out in one loop (:func:`fused_q_loop`). Where the env's
rendering is skipped (:mod:`abshape.agents.fast_lane`), the same loop steps the unwrapped env
itself (:func:`fused_q_raw_loop`: the env's own ``step``, then the state reader, without
:meth:`~abshape.agents.fast_lane.IndexedEnv.step`'s call and tuple): the same numbers, bit for
bit (tests/agents/test_generic_fused_loop.py, tests/agents/test_generic_speed_paths.py). One
loop serves both: the raw lane differs only in its step and its time limit (the parts of
:meth:`~abshape.agents.fast_lane.IndexedEnv.raw_parts`), so the episode ends, the log and the
evaluations are written once.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from abshape.agents.ends import truncated_py
from abshape.agents.episodes import EpisodeLog
from abshape.agents.fast_lane import IndexedEnv, RawParts
from abshape.agents.learners import FusedQ, ObsIndex, QLearner

__all__ = ["fused_q_loop", "fused_q_raw_loop", "try_index"]


def fused_q_loop(env: gym.Env[Any, Any], learner: QLearner, parts: FusedQ, total_steps: int,
                  seed: int, time_limit: int, every: int, evaluate: Callable[[int], None],
                  log: EpisodeLog, new_potential: Callable[[], Any] | None = None) -> None:
    """:func:`run_loop` of a :class:`QLearner` on state-index observations, and the log, fused.

    The same calls in the same order as ``run_loop`` + ``QLearner.act``/``update`` (so the
    same result, bit for bit; tests/agents/test_generic_fused_loop.py), without the generator,
    the transitions and the method calls: the interpreter's per-step overhead is most of the
    generic path's time. The learner's parts come from :meth:`QLearner.fused`; the episode log
    is the slow loop's :class:`~abshape.agents.episodes.EpisodeLog`. ``new_potential`` (a
    ``potential_factory``) gives Φ anew after every reset. An :class:`IndexedEnv` whose
    rendering is skipped runs as :func:`fused_q_raw_loop`.
    """
    raw = env.raw_parts() if isinstance(env, IndexedEnv) else None
    _loop(env, raw, learner, parts, total_steps, seed, time_limit, every, evaluate, log,
          new_potential)


def fused_q_raw_loop(env: IndexedEnv,
                      raw: RawParts,
                      learner: QLearner, parts: FusedQ, total_steps: int, seed: int,
                      time_limit: int, every: int, evaluate: Callable[[int], None],
                      log: EpisodeLog, new_potential: Callable[[], Any] | None) -> None:
    """:func:`fused_q_loop` stepping the unwrapped env itself (rendering skipped).

    What :func:`fused_q_loop` does through :meth:`IndexedEnv.step`, with that step written
    out: the env's own ``step``, then the state read from the env (``raw``: see
    :meth:`IndexedEnv.raw_parts`), the TimeLimit's truncation repeated. The same calls in the
    same order, so the same result, bit for bit (tests/agents/test_generic_speed_paths.py),
    minus a call and a tuple per step.
    """
    _loop(env, raw, learner, parts, total_steps, seed, time_limit, every, evaluate, log,
          new_potential)


def _loop(env: gym.Env[Any, Any] | IndexedEnv, raw: RawParts | None, learner: QLearner,
          parts: FusedQ, total_steps: int, seed: int, time_limit: int, every: int,
          evaluate: Callable[[int], None], log: EpisodeLog,
          new_potential: Callable[[], Any] | None) -> None:
    """The one fused loop: through ``env.step``, or (``raw``) the unwrapped env's and a reader.

    Each step's kernel, for ``int`` indices and action: plain Q-learning's one-table step (two
    arguments fewer to convert), else the learner's compiled step; else its step for any index.
    """
    env_step: Callable[[int], tuple[Any, ...]] = env.step
    read: Callable[[], int] | None = None
    limit = time_limit
    if raw is not None:
        env_step, read, tl_limit = raw
        # the episode is cut at the first of the config's and the TimeLimit's limits, as the
        # two checks of the wrapped loop cut it (both count the steps since the last reset)
        limit = time_limit if tl_limit is None else min(time_limit, tl_limit)
    reset = env.reset
    qa, qp, two, params, _, records, rng, potential, fast, slow, explore, schedule = parts
    e0, de, e1, n_eps = (params.epsilon_start, params.epsilon_slope, params.epsilon_end,
                         params.epsilon_steps)
    rows_append = log.rows.append
    step0 = learner.steps
    obs, _ = reset(seed=seed)
    if new_potential is not None:
        potential = new_potential()
    one = learner.one_table_step() if qa is learner.q_active else None
    a = learner.take_pending(obs)
    bonus = learner.last_bonus
    t_ep = 0
    g_raw = g_shaped = 0.0
    disc = 1.0
    gamma = log.gamma
    start = -1
    next_eval = step0 + every
    for step in range(step0, step0 + total_steps):
        if t_ep == 0:
            start = try_index(int, obs)
        if a < 0:  # an episode's first action (the kernel draws the others)
            a = explore(qa, obs, schedule(e0, de, e1, step, n_eps), rng)
        s2, r, terminated, truncated, _ = env_step(a)
        if read is not None:
            s2 = read()
        t_ep += 1
        terminated = True if terminated else False  # noqa: SIM210  (bool(), minus the call)
        truncated = truncated_py(terminated, True if truncated else False, t_ep,  # noqa: SIM210
                                 limit)
        r = float(r)
        if obs.__class__ is not int or s2.__class__ is not int or a.__class__ is not int:
            bonus, a = slow(qa, qp, two, obs, a, r, s2, potential[obs], potential[s2],
                            terminated, truncated, step, records[s2], rng)
        elif one is not None:
            bonus, a = one(qa, obs, a, r, s2, potential[obs], potential[s2], terminated,
                           truncated, step, records[s2], rng)
        else:
            bonus, a = fast(qa, qp, two, obs, a, r, s2, potential[obs], potential[s2],
                            terminated, truncated, step, records[s2], rng)
        # EpisodeLog.step and .end written out (the calls cost 2.5% of a step): the same
        # sums, the same rows
        g_raw += disc * r
        g_shaped += disc * (r + bonus)
        disc *= gamma
        if terminated or truncated:
            rows_append((t_ep, g_raw, g_shaped, terminated, start, try_index(int, s2)))
            g_raw = g_shaped = 0.0
            disc = 1.0
            t_ep = 0
            obs, _ = reset()
            if new_potential is not None:
                potential = new_potential()
        else:
            obs = s2
        if step + 1 == next_eval:
            evaluate(step + 1 - step0)
            next_eval += every
    if raw is not None:
        assert isinstance(env, IndexedEnv)
        env._t = t_ep
    learner.finish_fused(total_steps, bonus, obs, a)


def try_index(index: ObsIndex, obs: Any) -> int:
    """``index(obs)`` as an ``int``, or -1 where the observation has no index."""
    try:
        return int(index(obs))
    except (TypeError, ValueError):
        return -1
