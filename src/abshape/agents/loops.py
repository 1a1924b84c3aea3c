"""The loops of the generic path: the same rules, driven from Python on any Gymnasium env.

:func:`run_loop` is the one interaction loop, a generator of :class:`~abshape.core.Transition`
(DQN Zoo's shape): the loop sees raw rewards, the learner (:mod:`abshape.agents.learners`)
applies the shaping bonus inside. :func:`train_generic` adds the per-episode log
(:class:`~abshape.agents.episodes.EpisodeLog`) and periodic evaluation and returns the same
:class:`~abshape.agents.results.RunResult` as the engine (:meth:`RunResult.from_logs`). For a
:class:`~abshape.agents.learners.QLearner` on state-index observations it runs the same steps
fused into one loop (:meth:`QLearner.fused`): the same numbers, without the generator.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.engine import check_potential, eval_scratch, exact_greedy_value, model_arrays
from abshape.agents.episodes import EpisodeLog
from abshape.agents.learners import (
    FusedQ,
    Learner,
    ObsIndex,
    PotentialFn,
    QLearner,
    make_learner,
    obs_index_fn,
)
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, Transition, check_seed, derive_seed
from abshape.mdp.tabular import TabularMDP

__all__ = ["run_loop", "train_generic"]


def run_loop(env: gym.Env[Any, Any], learner: Learner, total_steps: int, seed: int,
             time_limit: int | None = None) -> Iterator[Transition]:
    """The interaction loop: act, step, update, yield, for ``total_steps`` steps.

    The first episode starts with ``env.reset(seed=seed)``, later ones continue the env's own
    generator. An episode ends when the env terminates or truncates, or after ``time_limit``
    steps (a truncation).

    Yields:
        Each :class:`~abshape.core.Transition` (raw reward), after the learner learned from it.

    Example:
        >>> env = gym.make("FrozenLake-v1", is_slippery=False)
        >>> learner = make_learner(TabularConfig("q_learning", 5, 3), 16, 4, 0.9, seed=0)
        >>> [t.truncated for t in run_loop(env, learner, 3, seed=0, time_limit=1)]
        [True, True, True]
    """
    limit = time_limit if time_limit is not None else -1
    obs, _ = env.reset(seed=seed)
    t_ep = 0
    act = learner.act
    update = learner.update
    step = env.step
    reset = env.reset
    make = tuple.__new__  # what Transition(...) does, minus a Python-level call
    for _ in range(total_steps):
        a = act(obs, True)
        next_obs, r, terminated, truncated, _ = step(a)
        t_ep += 1
        terminated = bool(terminated)
        truncated = (bool(truncated) or t_ep == limit) and not terminated
        tr: Transition = make(Transition, (obs, a, float(r), next_obs, terminated, truncated))
        update(tr)
        yield tr
        if terminated or truncated:
            obs, _ = reset()
            t_ep = 0
        else:
            obs = next_obs


def _lean_eval_env(env: gym.Env[Any, Any], time_limit: int) -> gym.Env[Any, Any]:
    """``env`` without the wrappers that cannot change a rollout of at most ``time_limit`` steps.

    The env checker and the order enforcer only check (the rollouts reset first), and a
    :class:`~gymnasium.wrappers.TimeLimit` of at least ``time_limit`` steps never fires before
    the rollout stops itself. Exact types only: a subclass may do more.
    """
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

    while True:
        kind = type(env)
        if kind is PassiveEnvChecker or kind is OrderEnforcing or (
                kind is TimeLimit and env._max_episode_steps >= time_limit):  # type: ignore[attr-defined]
            env = env.env  # type: ignore[attr-defined]
        else:
            return env


def _rollouts(env: gym.Env[Any, Any], greedy: Callable[[Any], int], episodes: int,
              time_limit: int, gamma: float) -> tuple[float, float, float]:
    if episodes == 0:
        return float("nan"), float("nan"), float("nan")
    lengths = 0.0
    returns = 0.0
    successes = 0.0
    step = env.step
    reset = env.reset
    for _ in range(episodes):
        obs, _ = reset()
        g = 0.0
        disc = 1.0
        steps = 0
        terminated = False
        while steps < time_limit:
            obs, r, terminated, truncated, _ = step(greedy(obs))
            g += disc * float(r)
            disc *= gamma
            steps += 1
            if terminated or truncated:
                break
        lengths += steps
        returns += g
        successes += bool(terminated)
    return lengths / episodes, returns / episodes, successes / episodes


def _n_states(env: gym.Env[Any, Any], obs_index: ObsIndex | None, mdp: TabularMDP | None,
              n_states: int | None) -> int:
    if n_states is not None:
        return int(n_states)
    if mdp is not None:
        return mdp.n_states
    space = env.observation_space
    if isinstance(space, gym.spaces.Discrete):
        if obs_index is not None:
            raise AbshapeError("with obs_index, give n_states (or mdp) too")
        return int(space.n)
    raise AbshapeError(
        f"the observation space is {space}, not Discrete; pass obs_index (observation to state "
        "index) and n_states (or mdp)"
    )


def train_generic(env: gym.Env[Any, Any], config: TabularConfig, seed: int,
                  potential: np.ndarray | Sequence[float] | PotentialFn | None = None,
                  obs_index: ObsIndex | None = None, mdp: TabularMDP | None = None,
                  gamma: float | None = None, n_states: int | None = None) -> RunResult:
    """Train one learner on a Gymnasium env; the same result type as the compiled engine.

    Evaluation every ``config.eval_every`` steps (and at steps 0 and the end) runs
    ``config.eval_episodes`` greedy rollouts on a deep copy of ``env`` (so training episodes are
    not disturbed), seeded once from the run's seed, and, if ``mdp`` is given (and
    ``config.exact_eval``), the exact evaluation of the greedy policy (uniform ties) from its
    initial distribution; else the exact fields are NaN.

    Args:
        env: a Gymnasium env with a Discrete observation space (or any, with ``obs_index``).
        config: the learner.
        seed: seeds the env (``reset(seed=seed)``) and the learner's streams.
        potential: Φ over state indices (array) or a callable of the raw observation.
        obs_index: observation to state index.
        mdp: the env's exact model, for exact evaluation (also gives γ and n_states).
        gamma: discount γ (needed when no ``mdp`` is given).
        n_states: number of state indices (default: the Discrete space's n, or the mdp's).

    Returns:
        The :class:`RunResult` (``episode_start_state``/``episode_last_state`` are -1 where the
        observation had no index).

    Raises:
        AbshapeError: for a bad seed, a missing γ, a bad potential, an unsupported
            observation space.

    Example:
        >>> env = gym.make("FrozenLake-v1", is_slippery=False)
        >>> cfg = TabularConfig("q_learning", total_steps=2000, time_limit=30, alpha_start=0.5,
        ...                     alpha_end=0.5, eval_every=1000, eval_episodes=2)
        >>> run = train_generic(env, cfg, seed=0, gamma=0.9)
        >>> run.eval_step.tolist(), bool(np.isnan(run.exact_return).all())
        ([0, 1000, 2000], True)
    """
    if not isinstance(config, TabularConfig):
        raise AbshapeError(f"config must be a TabularConfig, got {type(config).__name__}")
    seed = check_seed(seed)
    if gamma is None:
        if mdp is None:
            raise AbshapeError("train_generic needs gamma (or mdp, whose gamma is used)")
        gamma = mdp.gamma
    if not 0.0 <= gamma <= 1.0:
        raise AbshapeError(f"gamma is {gamma}; it must be in [0, 1]")
    S = _n_states(env, obs_index, mdp, n_states)
    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete):
        raise AbshapeError(f"the action space is {space}; tabular learners need Discrete")
    A = int(space.n)
    if mdp is not None and (mdp.n_states, mdp.n_actions) != (S, A):
        raise AbshapeError(
            f"mdp has {mdp.n_states} states and {mdp.n_actions} actions, the env "
            f"{S} and {A}"
        )
    pot: np.ndarray | PotentialFn | None = (
        potential if potential is None or callable(potential) else check_potential(potential, S))
    learner = make_learner(config, S, A, gamma, seed, pot, obs_index)
    index = obs_index_fn(obs_index, S)
    T = config.time_limit
    eval_env = _lean_eval_env(copy.deepcopy(env), T)
    eval_env.reset(seed=derive_seed(seed, word=2))
    greedy = learner.greedy_fn()

    # one row per evaluation: step, episode, length, return, success, exact return and length
    ev: list[tuple[float, ...]] = []
    # one row per training episode: length, raw return, shaped return, terminated, start, last
    log = EpisodeLog(gamma)

    exact_model = mdp if config.exact_eval else None
    if exact_model is not None:
        # the compiled engine's exact evaluation (one definition), with its reuse of the last
        # result while the greedy policy is unchanged where it matters
        m = model_arrays(exact_model)
        m_scratch = eval_scratch(S, A, m.nxt.shape[0])

    def evaluate(step: int) -> None:
        length, ret, succ = _rollouts(eval_env, greedy, config.eval_episodes, T, gamma)
        if exact_model is not None:
            er, el = exact_greedy_value(m.ptr, m.nxt, m.prob, m.rew, m.term, m.initial,
                                        exact_model.gamma,
                                        np.ascontiguousarray(learner.q_passive, np.float64), T,
                                        m_scratch)
            exact = (float(er), float(el))
        else:
            exact = (float("nan"), float("nan"))
        ev.append((step, len(log.rows), length, ret, succ, *exact))

    t0 = time.perf_counter()
    evaluate(0)
    every = config.eval_every
    fused = learner.fused() if isinstance(learner, QLearner) else None
    if fused is not None:
        assert isinstance(learner, QLearner)
        _fused_q_loop(env, learner, fused, config.total_steps, seed, T, every, evaluate, log)
    else:
        start = -1
        next_eval = every
        loop = run_loop(env, learner, config.total_steps, seed, T)
        for step, (obs, _, r, next_obs, terminated, truncated) in enumerate(loop, start=1):
            if log.length == 0:
                start = _try_index(index, obs)
            log.step(r, r + learner.last_bonus)
            if terminated or truncated:
                log.end(terminated, start, _try_index(index, next_obs))
            if step == next_eval:
                evaluate(step)
                next_eval += every
    if config.total_steps % every:
        evaluate(config.total_steps)
    wall = time.perf_counter() - t0
    q_active = learner.q_active
    return RunResult.from_logs(
        seed, config, learner.q_passive.copy(), None if q_active is None else q_active.copy(),
        np.asarray(ev, np.float64), log.array(), wall)


def _fused_q_loop(env: gym.Env[Any, Any], learner: QLearner, parts: FusedQ, total_steps: int,
                  seed: int, time_limit: int, every: int, evaluate: Callable[[int], None],
                  log: EpisodeLog) -> None:
    """:func:`run_loop` of a :class:`QLearner` on state-index observations, and the log, fused.

    The same calls in the same order as ``run_loop`` + ``QLearner.act``/``update`` (so the
    same result, bit for bit; tests/agents/test_generic_fused_loop.py), without the generator,
    the transitions and the method calls: the interpreter's per-step overhead is most of the
    generic path's time. The learner's parts come from :meth:`QLearner.fused`; the episode log
    is the slow loop's :class:`~abshape.agents.episodes.EpisodeLog`.
    """
    env_step = env.step
    reset = env.reset
    qa, qp, two, params, record, rng, phi, fast, slow, explore, schedule = parts
    e0, de, e1, n_eps = (params.epsilon_start, params.epsilon_slope, params.epsilon_end,
                         params.epsilon_steps)
    rows_append = log.rows.append
    step0 = learner.steps
    limit = time_limit
    obs, _ = reset(seed=seed)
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
            start = _try_index(int, obs)
        if a < 0:
            a = explore(qa, obs, schedule(e0, de, e1, step, n_eps), rng)
        next_obs, r, terminated, truncated, _ = env_step(a)
        t_ep += 1
        terminated = bool(terminated)
        truncated = (bool(truncated) or t_ep == limit) and not terminated
        r = float(r)
        kernel = (fast if obs.__class__ is int and next_obs.__class__ is int
                  and a.__class__ is int else slow)
        bonus, a = kernel(qa, qp, two, obs, a, r, next_obs, phi[obs], phi[next_obs],
                          terminated, truncated, step, record, rng)
        # EpisodeLog.step and .end written out (the calls cost 2.5% of a step): the same
        # sums, the same rows
        g_raw += disc * r
        g_shaped += disc * (r + bonus)
        disc *= gamma
        if terminated or truncated:
            rows_append((t_ep, g_raw, g_shaped, terminated, start, _try_index(int, next_obs)))
            g_raw = g_shaped = 0.0
            disc = 1.0
            t_ep = 0
            obs, _ = reset()
        else:
            obs = next_obs
        if step + 1 == next_eval:
            evaluate(step + 1 - step0)
            next_eval += every
    learner.finish_fused(total_steps, bonus, obs, a)


def _try_index(index: ObsIndex, obs: Any) -> int:
    try:
        return int(index(obs))
    except (TypeError, ValueError):
        return -1
