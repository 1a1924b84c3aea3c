"""The generic path: the same update rules, driven from Python on any Gymnasium env.

A learner is two methods (bsuite's shape): ``act(obs, explore) -> int`` and
``update(transition) -> None``. The updates call the numba functions of
:mod:`abshape.agents.kernels` (the very ones the compiled engine runs), so both paths share one
definition of each rule. :func:`run_loop` is the one interaction loop, a generator of
:class:`~abshape.core.Transition` (DQN Zoo's shape): the loop sees raw rewards, the learner
applies the shaping bonus inside. :func:`train_generic` adds the per-episode log and periodic
evaluation and returns the same :class:`~abshape.agents.results.RunResult` as the engine.

Observations must be state indices (a ``Discrete`` observation space), or be mapped to them by
an ``obs_index`` adapter. The potential is an array over state indices or any callable of the
raw observation.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.engine import check_potential, eval_scratch, exact_greedy_value, model_arrays
from abshape.agents.kernels import (
    DELAYED_FAIL,
    DELAYED_FAIL_STOP,
    DELAYED_SUCCESS,
    QC_ALPHA,
    QC_BOOT_B,
    QC_BOOT_P,
    QC_END_MODE,
    QC_EPS,
    QC_GAMMA,
    QC_SIZE,
    delayed_q_update,
    epsilon_greedy,
    greedy_action,
    linear_slope,
    linear_value,
    q_learner_step,
    seed_state,
)
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, Transition
from abshape.mdp.tabular import TabularMDP
from abshape.shaping.bonus import end_mode_code, potential_value

__all__ = [
    "DelayedQLearner",
    "Learner",
    "QLearner",
    "make_learner",
    "run_loop",
    "train_generic",
]

PotentialFn = Callable[[Any], float]
ObsIndex = Callable[[Any], int]

# The schedule is evaluated by the interpreter from the same source as the kernels' (numba's
# ``py_func``): a dispatch into numba would cost more than the arithmetic.
_schedule = linear_value.py_func


class Learner(Protocol):
    """What :func:`run_loop` drives."""

    def act(self, obs: Any, explore: bool = True) -> int:
        """The action for ``obs``: exploratory when ``explore``, else greedy (ties random)."""
        ...

    def update(self, transition: Transition) -> None:
        """Learn from one transition (raw reward; shaping is applied inside)."""
        ...


def _entry_point(kernel: Any, *sample_args: Any) -> Any:
    """The compiled entry of ``kernel`` for the types of ``sample_args``, or ``kernel`` itself.

    Calling a numba dispatcher from Python first resolves the argument types (~0.6 µs for the
    14 arguments of :func:`q_learner_step`, as long as the step itself); the entry point of one
    compiled signature skips that and only converts the arguments. Callers use it solely with
    arguments of exactly these types (checked on the hot path) and fall back to the dispatcher
    otherwise; any failure to find it falls back too.
    """
    try:
        import numba

        kernel(*sample_args)  # compile, or load from the disk cache
        key = tuple(numba.typeof(x) for x in sample_args)
        return kernel.overloads[key].entry_point
    except Exception:  # pragma: no cover - numba internals moved: stay correct, just slower
        return kernel


def _index_fn(obs_index: ObsIndex | None, n_states: int) -> ObsIndex:
    if obs_index is None:
        return int
    if not callable(obs_index):
        raise AbshapeError("obs_index must be a callable from an observation to a state index")
    return obs_index


class QLearner:
    """Q-learning (one table, shaped if a potential is given) or active-passive Q-learning.

    The same rules as the engine's kernel: ε-greedy on the active (or only) table, α and ε
    linear schedules over ``config.total_steps`` (ε over ``config.epsilon_steps``), the end mode
    and the per-table bootstrap choices of the config.

    Args:
        config: the learner (``q_learning`` or ``active_passive``).
        n_states: number of state indices.
        n_actions: number of actions.
        gamma: discount γ.
        seed: seeds the exploration stream (0) and the evaluation stream (1).
        potential: Φ: an array over state indices, a callable of the raw observation, or None.
        obs_index: observation to state index (default ``int``).

    Example:
        >>> cfg = TabularConfig("active_passive", total_steps=10, time_limit=5)
        >>> learner = QLearner(cfg, 2, 2, 0.9, seed=0, potential=np.array([0.5, 0.0]))
        >>> learner.update(Transition(0, 1, 1.0, 1, True, False))
        >>> round(float(learner.q_passive[0, 1]), 6), round(float(learner.q_active[0, 1]), 6)
        (0.1, 0.05)
    """

    def __init__(self, config: TabularConfig, n_states: int, n_actions: int, gamma: float,
                 seed: int, potential: np.ndarray | PotentialFn | None = None,
                 obs_index: ObsIndex | None = None) -> None:
        if config.algorithm not in ("q_learning", "active_passive"):
            raise AbshapeError(f"QLearner runs q_learning or active_passive, not "
                               f"{config.algorithm!r}; use make_learner")
        self.config = config
        self.gamma = float(gamma)
        self.two_tables = config.algorithm == "active_passive"
        self.q_active = np.full((n_states, n_actions), float(config.q_init))
        self.q_passive = (np.full((n_states, n_actions), float(config.q_init))
                          if self.two_tables else self.q_active)
        self.rng = seed_state(seed, 0)
        self.eval_rng = seed_state(seed, 1)
        self.steps = 0
        self.last_bonus = 0.0
        # Hot-path constants as plain attributes: this loop runs in the interpreter.
        self._index = obs_index if obs_index is None else _index_fn(obs_index, n_states)
        self._end_mode = end_mode_code(config.end_mode)
        self._boot_b = (config.active_bootstrap_on_truncation if self.two_tables
                        else config.passive_bootstrap_on_truncation)
        self._boot_p = config.passive_bootstrap_on_truncation
        self._alpha = (config.alpha_start,
                       linear_slope(config.alpha_start, config.alpha_end, config.total_steps),
                       config.alpha_end, config.total_steps)
        self._eps = (config.epsilon_start,
                     linear_slope(config.epsilon_start, config.epsilon_end, config.epsilon_steps),
                     config.epsilon_end, config.epsilon_steps)
        consts = np.zeros(QC_SIZE)
        consts[QC_GAMMA] = self.gamma
        consts[QC_END_MODE] = self._end_mode
        consts[QC_BOOT_B] = float(self._boot_b)
        consts[QC_BOOT_P] = float(self._boot_p)
        consts[QC_ALPHA:QC_ALPHA + 4] = self._alpha
        consts[QC_EPS:QC_EPS + 4] = self._eps
        self._consts = consts
        # entry points for these very arrays and Python scalars (see _entry_point)
        self._fast_tables = (self.q_active, self.q_passive, self.rng, self.eval_rng)
        self._fast_step = _entry_point(
            q_learner_step, self.q_active.copy(), self.q_passive.copy(), self.two_tables, 0, 0,
            0.0, 0, 0.0, 0.0, True, False, 0, consts, self.rng.copy())
        self._fast_greedy = _entry_point(greedy_action, self.q_passive.copy(), 0,
                                         self.eval_rng.copy())
        # The ε-greedy action for the successor of the last update, drawn in the same numba
        # call (one dispatch per step, not two): (state, action) for act at ``steps``.
        self._pending_s: Any = None
        self._pending_a = -1
        self._pending_step = -1
        self._phi_list: list[float] | None = None
        self._phi_fn: PotentialFn | None = None
        if potential is None or isinstance(potential, np.ndarray | list | tuple):
            self._phi_list = check_potential(potential, n_states).tolist()
        elif callable(potential):
            self._phi_fn = potential
        else:
            raise AbshapeError("potential must be an array over states or a callable of the obs")

    def _phi_of(self, obs: Any) -> float:
        assert self._phi_fn is not None
        return potential_value(self._phi_fn, obs)

    def act(self, obs: Any, explore: bool = True) -> int:
        """ε-greedy on the active table when exploring, else greedy on the passive one."""
        s = obs if self._index is None else self._index(obs)
        if explore:
            if self._pending_step == self.steps and self._pending_s == s:
                # drawn by the last update, from this table and generator state: the same
                # draw as below, made one call earlier
                self._pending_step = -1
                return self._pending_a
            e0, de, e1, n = self._eps
            eps = _schedule(e0, de, e1, self.steps, n)
            return epsilon_greedy(self.q_active, s, eps, self.rng)
        q = self.q_passive
        rng = self.eval_rng
        if s.__class__ is int and q is self._fast_tables[1] and rng is self._fast_tables[3]:
            return self._fast_greedy(q, s, rng)
        return greedy_action(q, s, rng)

    def update(self, transition: Transition) -> None:
        """One step of the rule; sets ``last_bonus`` to the F applied."""
        obs, a, r, next_obs, terminated, truncated = transition
        if self._index is None:
            s, s2 = obs, next_obs
        else:
            s, s2 = self._index(obs), self._index(next_obs)
        if self._phi_list is not None:
            phi_s = self._phi_list[s]
            phi_s2 = self._phi_list[s2]
        else:
            phi_s = self._phi_of(obs)
            phi_s2 = self._phi_of(next_obs)
        step = self.steps
        qa = self.q_active
        qp = self.q_passive
        rng = self.rng
        fast = self._fast_tables
        # the entry point converts scalars like the dispatcher (floats and flags from any
        # number); indices must be ints to be indices, the arrays exactly ours
        kernel = (self._fast_step
                  if qa is fast[0] and qp is fast[1] and rng is fast[2] and s.__class__ is int
                  and s2.__class__ is int and a.__class__ is int
                  else q_learner_step)
        self.last_bonus, next_a = kernel(qa, qp, self.two_tables, s, a, r, s2, phi_s, phi_s2,
                                         terminated, truncated, step, self._consts, rng)
        self.steps = step + 1
        if next_a >= 0:
            self._pending_s = s2
            self._pending_a = next_a
            self._pending_step = self.steps


class DelayedQLearner:
    """Delayed Q-learning (Strehl et al. 2006; SPEC §2.4) with :func:`delayed_q_update`.

    Attributes:
        attempts: attempted updates so far.
        successes: successful ones.

    Example:
        >>> cfg = TabularConfig("delayed_q", total_steps=10, time_limit=5, delayed_m=1)
        >>> learner = DelayedQLearner(cfg, 2, 1, 0.5, seed=0)
        >>> learner.update(Transition(0, 0, 1.0, 1, True, False))
        >>> float(learner.q_passive[0, 0]), learner.successes  # 1 + ε1
        (1.01, 1)
    """

    def __init__(self, config: TabularConfig, n_states: int, n_actions: int, gamma: float,
                 seed: int, obs_index: ObsIndex | None = None) -> None:
        if config.algorithm != "delayed_q":
            raise AbshapeError(f"DelayedQLearner runs delayed_q, not {config.algorithm!r}")
        if not gamma < 1.0:
            raise AbshapeError(f"delayed_q needs gamma < 1 (Q starts at 1/(1-gamma)); got {gamma}")
        self.config = config
        self.gamma = float(gamma)
        shape = (n_states, n_actions)
        self.q_passive = np.full(shape, 1.0 / (1.0 - self.gamma))
        self.q_active: np.ndarray | None = None
        self.u = np.zeros(shape)
        self.count = np.zeros(shape, np.int64)
        self.last_attempt = np.zeros(shape, np.int64)
        self.learn = np.ones(shape, np.bool_)
        self.t_star = 0
        self.steps = 0
        self.attempts = 0
        self.successes = 0
        self.last_bonus = 0.0
        self.last_outcome = 0
        self.rng = seed_state(seed, 0)
        self.eval_rng = seed_state(seed, 1)
        self._index = _index_fn(obs_index, n_states)
        # entry points for these very arrays (see _entry_point), used while they are ours
        self._masked_gamma = (0.0, self.gamma)
        self._fast_tables = (self.q_passive, self.u, self.count, self.last_attempt, self.learn,
                             self.rng, self.eval_rng)
        self._fast_update = _entry_point(
            delayed_q_update, self.q_passive.copy(), self.u.copy(), self.count.copy(),
            self.last_attempt.copy(), self.learn.copy(), 0, 0, 0.0, 0.0, 0, 1, 0,
            config.delayed_m, config.delayed_epsilon1)
        self._fast_greedy = _entry_point(greedy_action, self.q_passive.copy(), 0, self.rng.copy())

    def _ours(self) -> bool:
        f = self._fast_tables
        return (self.q_passive is f[0] and self.u is f[1] and self.count is f[2]
                and self.last_attempt is f[3] and self.learn is f[4] and self.rng is f[5]
                and self.eval_rng is f[6])

    def act(self, obs: Any, explore: bool = True) -> int:
        """Greedy (ties random); Delayed Q explores through optimism, not ε."""
        rng = self.rng if explore else self.eval_rng
        s = self._index(obs)
        if s.__class__ is int and self._ours():
            return int(self._fast_greedy(self.q_passive, s, rng))
        return int(greedy_action(self.q_passive, s, rng))

    def update(self, transition: Transition) -> None:
        """One step of the rule at time ``steps + 1``."""
        obs, a, r, next_obs, terminated, truncated = transition
        c = self.config
        masked = (terminated and c.delayed_mask_terminal) or \
            (truncated and not terminated and not c.passive_bootstrap_on_truncation)
        self.steps += 1
        s = self._index(obs)
        s2 = self._index(next_obs)
        a = int(a)
        kernel = (self._fast_update if s.__class__ is int and s2.__class__ is int
                  and self._ours() else delayed_q_update)
        outcome, self.t_star = kernel(
            self.q_passive, self.u, self.count, self.last_attempt, self.learn,
            s, a, float(r), self._masked_gamma[not masked],
            s2, self.steps, self.t_star, c.delayed_m, c.delayed_epsilon1)
        self.last_outcome = outcome = int(outcome)
        if outcome in (DELAYED_SUCCESS, DELAYED_FAIL, DELAYED_FAIL_STOP):
            self.attempts += 1
            self.successes += outcome == DELAYED_SUCCESS


def make_learner(config: TabularConfig, n_states: int, n_actions: int, gamma: float, seed: int,
                 potential: np.ndarray | PotentialFn | None = None,
                 obs_index: ObsIndex | None = None) -> QLearner | DelayedQLearner:
    """The learner of ``config.algorithm``.

    Example:
        >>> type(make_learner(TabularConfig("delayed_q", 10, 5), 3, 2, 0.9, 0)).__name__
        'DelayedQLearner'
    """
    if config.algorithm == "delayed_q":
        if potential is not None:
            raise AbshapeError("delayed_q does not use a potential; pass potential=None")
        return DelayedQLearner(config, n_states, n_actions, gamma, seed, obs_index)
    return QLearner(config, n_states, n_actions, gamma, seed, potential, obs_index)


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


def _greedy_fn(learner: Learner) -> Callable[[Any], int]:
    """``learner.act(obs, False)``, minus the method's checks where they cannot fail."""
    if isinstance(learner, QLearner) and learner._index is None:
        q = learner.q_passive
        rng = learner.eval_rng
        fast = learner._fast_greedy
        if q is learner._fast_tables[1] and rng is learner._fast_tables[3]:
            def greedy(obs: Any) -> int:
                return int(fast(q, obs, rng) if obs.__class__ is int
                           else greedy_action(q, obs, rng))
            return greedy
    if isinstance(learner, DelayedQLearner) and learner._index is int and learner._ours():
        qd = learner.q_passive
        rng_d = learner.eval_rng
        fast_d = learner._fast_greedy

        def greedy_d(obs: Any) -> int:
            return int(fast_d(qd, obs, rng_d) if obs.__class__ is int
                       else greedy_action(qd, int(obs), rng_d))
        return greedy_d
    return lambda obs: learner.act(obs, False)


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
        AbshapeError: for a missing γ, a bad potential, an unsupported observation space.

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
    index = _index_fn(obs_index, S)
    T = config.time_limit
    eval_env = _lean_eval_env(copy.deepcopy(env), T)
    eval_seed = int(np.random.SeedSequence(seed).generate_state(3, dtype=np.uint32)[2])
    eval_env.reset(seed=eval_seed)
    greedy = _greedy_fn(learner)

    ev: dict[str, list[float]] = {k: [] for k in (
        "step", "episode", "length", "return", "success", "exact_return", "exact_length")}

    # one row per training episode: (length, raw return, shaped return, terminated, start, last)
    episodes: list[tuple[int, float, float, bool, int, int]] = []

    exact_model = mdp if config.exact_eval else None
    if exact_model is not None:
        # the compiled engine's exact evaluation (one definition), with its reuse of the last
        # result while the greedy policy is unchanged where it matters
        m_ptr, _, m_nxt, m_prob, m_rew, m_term, _, m_init = model_arrays(exact_model)
        m_scratch = eval_scratch(S, A, m_nxt.shape[0])

    def evaluate(step: int) -> None:
        length, ret, succ = _rollouts(eval_env, greedy, config.eval_episodes, T, gamma)
        if exact_model is not None:
            er, el = exact_greedy_value(m_ptr, m_nxt, m_prob, m_rew, m_term, m_init,
                                        exact_model.gamma,
                                        np.ascontiguousarray(learner.q_passive, np.float64), T,
                                        m_scratch)
            exact = (float(er), float(el))
        else:
            exact = (float("nan"), float("nan"))
        for key, value in zip(ev, (step, len(episodes), length, ret, succ, *exact), strict=True):
            ev[key].append(value)

    t0 = time.perf_counter()
    evaluate(0)
    every = config.eval_every
    if isinstance(learner, QLearner) and learner._index is None and learner._phi_list is not None:
        _fast_q_loop(env, learner, config.total_steps, seed, T, gamma, every, evaluate, episodes)
    else:
        t_ep = 0
        g_raw = 0.0
        g_shaped = 0.0
        disc = 1.0
        start = -1
        next_eval = every
        loop = run_loop(env, learner, config.total_steps, seed, T)
        for step, (obs, _, r, next_obs, terminated, truncated) in enumerate(loop, start=1):
            if t_ep == 0:
                start = _try_index(index, obs)
            g_raw += disc * r
            g_shaped += disc * (r + learner.last_bonus)
            disc *= gamma
            t_ep += 1
            if terminated or truncated:
                episodes.append((t_ep, g_raw, g_shaped, terminated, start,
                                 _try_index(index, next_obs)))
                t_ep = 0
                g_raw = g_shaped = 0.0
                disc = 1.0
            if step == next_eval:
                evaluate(step)
                next_eval += every
    if config.total_steps % every:
        evaluate(config.total_steps)
    wall = time.perf_counter() - t0
    q_active = learner.q_active if config.algorithm == "active_passive" else None
    cols = list(zip(*episodes, strict=True)) if episodes else [()] * 6
    return RunResult(
        seed=int(seed), config=config, algorithm=config.algorithm,
        q_passive=learner.q_passive.copy(),
        q_active=None if q_active is None else q_active.copy(),
        eval_step=np.asarray(ev["step"], np.int64),
        eval_episode=np.asarray(ev["episode"], np.int64),
        eval_length=np.asarray(ev["length"]), eval_return=np.asarray(ev["return"]),
        eval_success=np.asarray(ev["success"]), exact_return=np.asarray(ev["exact_return"]),
        exact_length=np.asarray(ev["exact_length"]),
        episode_length=np.asarray(cols[0], np.int64),
        episode_return=np.asarray(cols[1], np.float64),
        episode_shaped_return=np.asarray(cols[2], np.float64),
        episode_terminated=np.asarray(cols[3], np.bool_),
        steps_per_s=config.total_steps / wall if wall > 0 else float("inf"), wall_s=wall,
        episode_start_state=np.asarray(cols[4], np.int64),
        episode_last_state=np.asarray(cols[5], np.int64),
    )


def _fast_q_loop(env: gym.Env[Any, Any], learner: QLearner, total_steps: int, seed: int,
                 time_limit: int, gamma: float, every: int, evaluate: Callable[[int], None],
                 episodes: list[tuple[int, float, float, bool, int, int]]) -> None:
    """:func:`run_loop` of a :class:`QLearner` on state-index observations, and the log, fused.

    The same calls in the same order as ``run_loop`` + ``QLearner.act``/``update`` (so the
    same result, bit for bit), without the generator, the transitions and the method calls:
    the interpreter's per-step overhead is most of the generic path's time.
    """
    env_step = env.step
    reset = env.reset
    qa = learner.q_active
    qp = learner.q_passive
    rng = learner.rng
    two = learner.two_tables
    consts = learner._consts
    phi = learner._phi_list
    assert phi is not None
    e0, de, e1, n_eps = learner._eps
    schedule = _schedule
    explore = epsilon_greedy
    slow = q_learner_step
    fast_tables = learner._fast_tables
    fast = (learner._fast_step if qa is fast_tables[0] and qp is fast_tables[1]
            and rng is fast_tables[2] else slow)
    step0 = learner.steps
    limit = time_limit
    obs, _ = reset(seed=seed)
    a = -1
    if learner._pending_step == step0 and learner._pending_s == obs:
        a = learner._pending_a
        learner._pending_step = -1
    bonus = learner.last_bonus
    t_ep = 0
    g_raw = 0.0
    g_shaped = 0.0
    disc = 1.0
    start = -1
    next_eval = step0 + every
    step = step0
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
                          terminated, truncated, step, consts, rng)
        g_raw += disc * r
        g_shaped += disc * (r + bonus)
        disc *= gamma
        if terminated or truncated:
            episodes.append((t_ep, g_raw, g_shaped, terminated, start,
                             _try_index(int, next_obs)))
            t_ep = 0
            g_raw = g_shaped = 0.0
            disc = 1.0
            obs, _ = reset()
        else:
            obs = next_obs
        if step + 1 == next_eval:
            evaluate(step + 1 - step0)
            next_eval += every
    learner.steps = step0 + total_steps
    learner.last_bonus = bonus
    if a >= 0:
        learner._pending_s = obs
        learner._pending_a = a
        learner._pending_step = learner.steps


def _try_index(index: ObsIndex, obs: Any) -> int:
    try:
        return int(index(obs))
    except (TypeError, ValueError):
        return -1
