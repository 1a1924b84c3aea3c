"""The tabular learners of the generic path: the kernels' rules behind ``act`` / ``update``.

A learner is two methods (bsuite's shape): ``act(obs, explore) -> int`` and
``update(transition) -> None``. The updates call the numba functions of
:mod:`abshape.agents.kernels` (the very ones the compiled engine runs: :func:`~abshape.agents.
kernels.q_step` and :func:`~abshape.agents.kernels.delayed_q_update` with
:func:`~abshape.agents.kernels.masked_step_discount`), so both paths share one definition of
each rule. The loops that drive them live in :mod:`abshape.agents.loops`.

Observations must be state indices, or be mapped to them by an ``obs_index`` adapter. The
potential is an array over state indices or any callable of the raw observation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np
from numba import njit

from abshape.agents.config import TabularConfig
from abshape.agents.ends import failure_records
from abshape.agents.engine import DelayedParams, check_potential, q_params
from abshape.agents.kernels import (
    DELAYED_FAIL,
    DELAYED_FAIL_STOP,
    DELAYED_SUCCESS,
    QStepParams,
    delayed_q_update,
    epsilon_greedy,
    greedy_action,
    linear_value,
    masked_step_discount,
    q_learner_step,
    q_step_record,
    seed_state,
)
from abshape.agents.registry import learner_spec
from abshape.core import AbshapeError, Transition
from abshape.shaping.bonus import potential_value

__all__ = ["DelayedQLearner", "FusedQ", "Learner", "QLearner", "make_learner"]

PotentialFn = Callable[[Any], float]
ObsIndex = Callable[[Any], int]

# The schedule and the discount are evaluated by the interpreter from the same source as the
# kernels' (numba's ``py_func``): a dispatch into numba would cost more than the arithmetic.
_schedule = linear_value.py_func
_masked_discount = masked_step_discount.py_func


@njit(cache=True, nogil=True)
def q_one_table_step(q, s, a, reward, next_s, potential_s, potential_next, terminated,  # type: ignore[no-untyped-def]
                     truncated, step, params, state):
    """:func:`~abshape.agents.kernels.q_learner_step` of plain Q-learning: one table, q.

    ``q_learner_step(q, q, False, ...)``, the very same step (it is called here), with two
    arguments fewer to convert at each call from Python (the second table, the flag): ~0.1 µs
    of the ~0.6 µs a call costs. For loops that drive a one-table :class:`QLearner`
    (:meth:`QLearner.one_table_step`).

    Example:
        >>> from abshape.agents.kernels import q_step_params, q_step_record
        >>> p = q_step_record(q_step_params(0.9, 0, False, True, (0.5, 0.5, 10), (0.0, 0.0, 10)))
        >>> q = np.zeros((2, 2)); q[1, 1] = 1.0
        >>> q_one_table_step(q, 0, 0, 0.0, 1, 0.0, 0.0, False, False, 0, p, seed_state(0))
        (0.0, 1)
    """
    return q_learner_step(q, q, False, s, a, reward, next_s, potential_s, potential_next,
                          terminated, truncated, step, params, state)


class Learner(Protocol):
    """What :func:`~abshape.agents.loops.run_loop` drives."""

    def act(self, obs: Any, explore: bool = True) -> int:
        """The action for ``obs``: exploratory when ``explore``, else greedy (ties random)."""
        ...

    def update(self, transition: Transition) -> None:
        """Learn from one transition (raw reward; shaping is applied inside)."""
        ...


_ENTRY_POINTS: dict[tuple[Any, ...], Any] = {}


def _type_key(x: Any) -> Any:
    """What decides numba's type of ``x`` here: an array's dtype, rank and flags, else its type."""
    if isinstance(x, np.ndarray):
        f = x.flags
        return (x.dtype, x.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)
    return type(x)


def _entry_point(kernel: Any, *sample_args: Any) -> Any:
    """The compiled entry of ``kernel`` for the types of ``sample_args``, or ``kernel`` itself.

    Calling a numba dispatcher from Python first resolves the argument types (~0.6 µs for the
    14 arguments of :func:`q_learner_step`, as long as the step itself; ~100 µs for a record
    array); the entry point of one compiled signature skips that and only converts the
    arguments. Callers use it solely with arguments of exactly these types (checked on the hot
    path) and fall back to the dispatcher otherwise; any failure to find it falls back too.
    Found once per process and argument types (a learner's setup would otherwise pay numba's
    typing of the record, twice).
    """
    key = (kernel, *map(_type_key, sample_args))
    found = _ENTRY_POINTS.get(key)
    if found is not None:
        return found
    try:
        import numba

        kernel(*sample_args)  # compile, or load from the disk cache
        types = tuple(numba.typeof(x) for x in sample_args)
        found = _ENTRY_POINTS[key] = kernel.overloads[types].entry_point
        return found
    except Exception:  # pragma: no cover - numba internals moved: stay correct, just slower
        return kernel


def _as_index(x: Any) -> Any:
    """A numpy integer as the Python int numba would make of it; anything else unchanged."""
    return int(x) if isinstance(x, np.integer) else x


def obs_index_fn(obs_index: ObsIndex | None, n_states: int) -> ObsIndex:
    """The observation-to-state-index function: ``obs_index``, checked, or ``int``."""
    if obs_index is None:
        return int
    if not callable(obs_index):
        raise AbshapeError("obs_index must be a callable from an observation to a state index")
    return obs_index


class FusedQ(NamedTuple):
    """What a loop needs to run a :class:`QLearner`'s steps itself (:meth:`QLearner.fused`).

    The loop calls ``step`` (or ``slow_step`` where an index is not a plain ``int``) exactly as
    :meth:`QLearner.update` calls :func:`~abshape.agents.kernels.q_learner_step`, and draws the
    first action of an episode with ``explore``; then it hands the state back with
    :meth:`QLearner.finish_fused`.

    Attributes:
        q_active: the behaviour table.
        q_passive: the evaluated table (``q_active`` itself for plain Q-learning).
        two_tables: active-passive.
        params: the step's constants.
        record: ``params`` as :func:`~abshape.agents.kernels.q_step_record`.
        records: per state index, what ``step`` takes for a step into it:
            :func:`~abshape.agents.ends.failure_records` (``record``, or a failure's where
            failures are told apart).
        rng: the exploration stream.
        potential: Φ per state index, a list.
        step: the compiled entry of :func:`~abshape.agents.kernels.q_learner_step` for these
            arrays and ``int`` indices.
        slow_step: the same step for any index type (numpy integers converted).
        explore: :func:`~abshape.agents.kernels.epsilon_greedy`.
        schedule: :func:`~abshape.agents.kernels.linear_value` (interpreted).
    """

    q_active: np.ndarray
    q_passive: np.ndarray
    two_tables: bool
    params: QStepParams
    record: np.ndarray
    records: list[np.ndarray]
    rng: np.ndarray
    potential: list[float]
    step: Callable[..., tuple[float, int]]
    slow_step: Callable[..., tuple[float, int]]
    explore: Callable[..., int]
    schedule: Callable[..., float]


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
        failure_states: the state indices only failures enter (a mask or indices; None: no
            failures told apart): a termination into one ends in ``config.failure_end_mode``
            (:func:`~abshape.agents.ends.failure_records`), as the compiled engine ends the
            entries its ``failures`` flags.

    Example:
        >>> cfg = TabularConfig("active_passive", total_steps=10, time_limit=5)
        >>> learner = QLearner(cfg, 2, 2, 0.9, seed=0, potential=np.array([0.5, 0.0]))
        >>> learner.update(Transition(0, 1, 1.0, 1, True, False))
        >>> round(float(learner.q_passive[0, 1]), 6), round(float(learner.q_active[0, 1]), 6)
        (0.1, 0.05)
    """

    def __init__(self, config: TabularConfig, n_states: int, n_actions: int, gamma: float,
                 seed: int, potential: np.ndarray | PotentialFn | None = None,
                 obs_index: ObsIndex | None = None, failure_states: Any = None) -> None:
        spec = learner_spec(config.algorithm)
        if spec.generic != f"{__name__}:QLearner":
            raise AbshapeError(f"QLearner runs q_learning or active_passive, not "
                               f"{config.algorithm!r}; use make_learner")
        self.config = config
        self.gamma = float(gamma)
        self.two_tables = spec.two_tables
        self.q_active = np.full((n_states, n_actions), float(config.q_init))
        self.q_passive = (np.full((n_states, n_actions), float(config.q_init))
                          if self.two_tables else self.q_active)
        self.rng = seed_state(seed, 0)
        self.eval_rng = seed_state(seed, 1)
        self.steps = 0
        self.last_bonus = 0.0
        # Hot-path constants as plain attributes: this loop runs in the interpreter.
        self._index = obs_index if obs_index is None else obs_index_fn(obs_index, n_states)
        self._params = p = q_params(config, self.gamma)
        self._record = q_step_record(p)
        self._records = failure_records(self._record, n_states, failure_states)
        self._eps = (p.epsilon_start, p.epsilon_slope, p.epsilon_end, p.epsilon_steps)
        # entry points for these very arrays and Python scalars (see _entry_point)
        self._fast_tables = (self.q_active, self.q_passive, self.rng, self.eval_rng)
        self._fast_step = _entry_point(
            q_learner_step, self.q_active.copy(), self.q_passive.copy(), self.two_tables, 0, 0,
            0.0, 0, 0.0, 0.0, True, False, 0, self._record.copy(), self.rng.copy())
        self._fast_greedy = _entry_point(greedy_action, self.q_passive.copy(), 0,
                                         self.eval_rng.copy())
        # The ε-greedy action for the successor of the last update, drawn in the same numba
        # call (one dispatch per step, not two): (state, action) for act at ``steps``.
        self._pending_s: Any = None
        self._pending_a = -1
        self._pending_step = -1
        self._potential_list: list[float] | None = None
        self._potential_fn: PotentialFn | None = None
        if potential is None or isinstance(potential, np.ndarray | list | tuple):
            self._potential_list = check_potential(potential, n_states).tolist()
        elif callable(potential):
            self._potential_fn = potential
        else:
            raise AbshapeError("potential must be an array over states or a callable of the obs")

    def _potential_of(self, obs: Any) -> float:
        assert self._potential_fn is not None
        return potential_value(self._potential_fn, obs)

    def _ours(self) -> bool:
        f = self._fast_tables
        return self.q_active is f[0] and self.q_passive is f[1] and self.rng is f[2]

    def _slow_step(self, qa: np.ndarray, qp: np.ndarray, two: bool, s: Any, a: Any, r: float,
                   s2: Any, potential_s: float, potential_s2: float, terminated: bool,
                   truncated: bool, step: int, record: np.ndarray, rng: np.ndarray
                   ) -> tuple[float, int]:
        """:func:`q_learner_step` for indices that are not all Python ints.

        Numpy integers are converted (to the values numba would use), so the entry point
        applies: the dispatcher's typing of the record array costs ~100 µs per call.
        """
        s, a, s2 = _as_index(s), _as_index(a), _as_index(s2)
        if (s.__class__ is int and a.__class__ is int and s2.__class__ is int and self._ours()
                and qa is self.q_active and qp is self.q_passive and rng is self.rng
                and record is self._records[s2]):
            step_fn = self._fast_step
        else:
            step_fn = q_learner_step
        out: tuple[float, int] = step_fn(qa, qp, two, s, a, r, s2, potential_s, potential_s2,
                                         terminated, truncated, step, record, rng)
        return out

    def take_pending(self, obs: Any) -> int:
        """The action already drawn for ``obs`` at the current step (by the last update), or -1.

        Taking it clears it: the draw :meth:`act` would make next, made one call earlier.
        """
        if self._pending_step == self.steps and self._pending_s == obs:
            self._pending_step = -1
            return self._pending_a
        return -1

    def fused(self) -> FusedQ | None:
        """The parts a fused loop runs (:class:`FusedQ`), or None where it cannot.

        A fused loop needs state-index observations and a potential given as an array; with an
        ``obs_index`` or a potential function, drive the learner through ``act``/``update``.
        """
        if self._index is not None or self._potential_list is None:
            return None
        return FusedQ(self.q_active, self.q_passive, self.two_tables, self._params,
                      self._record, self._records, self.rng,
                      self._potential_list, self._fast_step if self._ours() else self._slow_step,
                      self._slow_step, epsilon_greedy, _schedule)

    def one_table_step(self) -> Callable[..., tuple[float, int]] | None:
        """The compiled entry of :func:`q_one_table_step` for this learner's arrays, or None.

        A fused loop may call it instead of :class:`FusedQ`'s ``step`` as
        ``step(q_active, s, a, r, s2, potential_s, potential_s2, terminated, truncated, steps,
        records[s2], rng)``, with ``int`` indices: the same update. None for active-passive (two
        tables) or where the tables are no longer this learner's own.
        """
        if self.two_tables or not self._ours() or self.q_active is not self.q_passive:
            return None
        step: Callable[..., tuple[float, int]] = _entry_point(
            q_one_table_step, self.q_active.copy(), 0, 0, 0.0, 0, 0.0, 0.0, True, False, 0,
            self._record.copy(), self.rng.copy())
        return step

    def finish_fused(self, steps: int, last_bonus: float, obs: Any, pending: int) -> None:
        """Take back the state after a fused loop ran ``steps`` steps (see :class:`FusedQ`).

        ``pending``: the action the last update drew for ``obs``, or -1 (the episode ended).
        """
        self.steps += steps
        self.last_bonus = last_bonus
        if pending >= 0:
            self._pending_s = obs
            self._pending_a = pending
            self._pending_step = self.steps

    def greedy_fn(self) -> Callable[[Any], int]:
        """``act(obs, False)`` as a function, minus the checks where they cannot fail."""
        q = self.q_passive
        rng = self.eval_rng
        if self._index is None and q is self._fast_tables[1] and rng is self._fast_tables[3]:
            fast = self._fast_greedy

            def greedy(obs: Any) -> int:
                return int(fast(q, obs, rng) if obs.__class__ is int
                           else greedy_action(q, obs, rng))
            return greedy
        return lambda obs: self.act(obs, False)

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
        if self._potential_list is not None:
            potential_s = self._potential_list[s]
            potential_s2 = self._potential_list[s2]
        else:
            potential_s = self._potential_of(obs)
            potential_s2 = self._potential_of(next_obs)
        if s.__class__ is not int or s2.__class__ is not int or a.__class__ is not int:
            # numpy integers as the ints numba would make of them: then the entry point
            # applies (the dispatcher's typing of the record array costs ~100 µs per call)
            s, s2, a = _as_index(s), _as_index(s2), _as_index(a)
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
        self.last_bonus, next_a = kernel(qa, qp, self.two_tables, s, a, r, s2, potential_s,
                                         potential_s2, terminated, truncated, step,
                                         self._records[s2], rng)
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
        if learner_spec(config.algorithm).generic != f"{__name__}:DelayedQLearner":
            raise AbshapeError(f"DelayedQLearner runs delayed_q, not {config.algorithm!r}")
        if not gamma < 1.0:
            raise AbshapeError(f"delayed_q needs gamma < 1 (Q starts at 1/(1-gamma)); got {gamma}")
        self.config = config
        self.gamma = float(gamma)
        self._params = DelayedParams.of(config, self.gamma)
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
        self._index = obs_index_fn(obs_index, n_states)
        # entry points for these very arrays (see _entry_point), used while they are ours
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

    def greedy_fn(self) -> Callable[[Any], int]:
        """``act(obs, False)`` as a function, minus the checks where they cannot fail."""
        if self._index is int and self._ours():
            q = self.q_passive
            rng = self.eval_rng
            fast = self._fast_greedy

            def greedy(obs: Any) -> int:
                return int(fast(q, obs, rng) if obs.__class__ is int
                           else greedy_action(q, int(obs), rng))
            return greedy
        return lambda obs: self.act(obs, False)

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
        p = self._params
        discount = _masked_discount(terminated, truncated, p.mask_terminal, p.bootstrap,
                                    self.gamma)
        self.steps += 1
        s = self._index(obs)
        s2 = self._index(next_obs)
        a = int(a)
        kernel = (self._fast_update if s.__class__ is int and s2.__class__ is int
                  and self._ours() else delayed_q_update)
        outcome, self.t_star = kernel(
            self.q_passive, self.u, self.count, self.last_attempt, self.learn,
            s, a, float(r), discount, s2, self.steps, self.t_star, p.m, p.epsilon1)
        self.last_outcome = outcome = int(outcome)
        if outcome in (DELAYED_SUCCESS, DELAYED_FAIL, DELAYED_FAIL_STOP):
            self.attempts += 1
            self.successes += outcome == DELAYED_SUCCESS


def make_learner(config: TabularConfig, n_states: int, n_actions: int, gamma: float, seed: int,
                 potential: np.ndarray | PotentialFn | None = None,
                 obs_index: ObsIndex | None = None,
                 failure_states: Any = None) -> QLearner | DelayedQLearner:
    """The learner of ``config.algorithm`` (its registered generic class).

    ``failure_states`` reaches the learners that take a potential (their failures' end mode:
    :class:`QLearner`); one without a potential has no end modes, so it ignores them.

    Example:
        >>> type(make_learner(TabularConfig("delayed_q", 10, 5), 3, 2, 0.9, 0)).__name__
        'DelayedQLearner'
    """
    spec = learner_spec(config.algorithm)
    cls = spec.generic_class()
    if not spec.takes_potential:
        if potential is not None:
            raise AbshapeError(f"{spec.name} does not use a potential; pass potential=None")
        learner = cls(config, n_states, n_actions, gamma, seed, obs_index)
    else:
        # only where given: a registered class of an older signature keeps working
        extra = {} if failure_states is None else {"failure_states": failure_states}
        learner = cls(config, n_states, n_actions, gamma, seed, potential, obs_index, **extra)
    assert isinstance(learner, QLearner | DelayedQLearner)
    return learner
