"""The tabular update rules, exploration and random numbers: numba functions, one definition each.

Both execution paths call these very functions: the compiled engine
(:mod:`abshape.agents.engine`) inlines them into its whole-run kernels, and the Python learners
of :mod:`abshape.agents.learners` call them once per step. Names follow time as in rlax:
``q`` is the table being updated, ``s, a`` the pair, ``reward`` the target reward (raw, or raw
plus the shaping bonus F of Eq. 1), ``discount`` the factor on the successor's value (γ, or 0
where the step does not bootstrap), ``next_s`` the successor.

Random numbers come from a xoshiro256** generator whose 4-word state is a ``uint64`` array
seeded from :class:`numpy.random.SeedSequence`. Inside a kernel it costs a few nanoseconds
per draw, where ``np.random`` inside numba ran at about half the speed of a C loop.
"""

from __future__ import annotations

from typing import NamedTuple, get_type_hints

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from abshape.core import seed_words
from abshape.shaping.bonus import shaping_bonus

_U53 = 1.0 / 9007199254740992.0  # 2**-53: 53 random bits to a float in [0, 1)


# --------------------------------------------------------------------------- random numbers
def seed_state(seed: int, stream: int = 0) -> np.ndarray:
    """A xoshiro256** state (4 ``uint64``) for ``seed``, one independent stream per ``stream``.

    Stream 0 drives training, stream 1 the evaluation rollouts, so evaluation never perturbs
    the training stream (changing ``eval_every`` leaves training bit-identical).

    Args:
        seed: a non-negative integer.
        stream: which independent stream of this seed.

    Raises:
        AbshapeError: for a negative or non-integer seed.

    Example:
        >>> st = seed_state(7)
        >>> st.dtype, st.shape, bool((st == seed_state(7)).all())
        (dtype('uint64'), (4,), True)
    """
    words = seed_words(seed, n=4 * (stream + 1), dtype=np.uint64)
    state = np.ascontiguousarray(words[4 * stream:4 * stream + 4])
    if not state.any():  # xoshiro's one forbidden state; astronomically unlikely
        state[0] = np.uint64(0x9E3779B97F4A7C15)
    return state


@intrinsic
def stack_state(typingctx, state):  # type: ignore[no-untyped-def]
    """A copy of the 4-word generator ``state`` in the stack frame of the compiled caller.

    For a kernel's own loop: the copy lives in the frame of the function being compiled (an
    ``alloca`` in its entry block) and is used only there, so LLVM keeps the four words in
    registers across the loop instead of loading and storing them at every draw (it cannot
    do that for ``state`` itself, which may alias the tables the loop writes). The same
    numbers come out: the same generator on the same words. The copy is valid only inside
    that compiled function: never return it or keep it; where the caller's stream must
    advance, write it back into ``state`` before returning (:func:`write_state`). Measured
    on 8-rooms active-passive: 20 instructions per step fewer (docs/design.md "The compiled
    engine").
    """
    from numba.np.arrayobj import make_array, populate_array  # compile time only (0.1 s)

    if not (isinstance(state, types.Array) and state.dtype == types.uint64
            and state.ndim == 1 and state.layout == "C"):
        return None  # numba refuses the call: the state is 4 contiguous words (seed_state)
    copy_type = types.Array(types.uint64, 1, "C")

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        src = make_array(sig.args[0])(context, builder, args[0])
        word = context.get_value_type(types.uint64)
        data = builder.bitcast(cgutils.alloca_once(builder, ir.ArrayType(word, 4)),
                               word.as_pointer())
        for i in range(4):
            offset = context.get_constant(types.intp, i)
            builder.store(builder.load(builder.gep(src.data, [offset])),
                          builder.gep(data, [offset]))
        copy = make_array(copy_type)(context, builder)
        populate_array(copy, data=data, shape=[context.get_constant(types.intp, 4)],
                       strides=[context.get_constant(types.intp, 8)],
                       itemsize=context.get_constant(types.intp, 8), meminfo=None)
        return copy._getvalue()

    return copy_type(state), codegen


@njit(cache=True, nogil=True, inline="always")
def write_state(state, copy):  # type: ignore[no-untyped-def]
    """Write the generator's words ``copy`` (a :func:`stack_state`) back into ``state``.

    Word by word: a slice copy (``state[:] = copy``) tests the two arrays for overlap through
    memory, so the copy escapes its registers (measured: 199.5 instead of 183.7 instructions
    per step).
    """
    for i in range(4):
        state[i] = copy[i]


@njit(cache=True, nogil=True, inline="always")
def _rotl(x, k):  # type: ignore[no-untyped-def]
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(cache=True, nogil=True)
def rng_next(state):  # type: ignore[no-untyped-def]
    """Next 64-bit output of xoshiro256** (Blackman and Vigna 2018); advances ``state``."""
    s0 = state[0]
    s1 = state[1]
    s2 = state[2]
    s3 = state[3]
    result = _rotl(s1 * np.uint64(5), 7) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    state[0] = s0
    state[1] = s1
    state[2] = s2
    state[3] = s3
    return result


@njit(cache=True, nogil=True)
def rng_uniform(state):  # type: ignore[no-untyped-def]
    """A float in [0, 1) with 53 random bits.

    Example:
        >>> st = seed_state(0)
        >>> 0.0 <= rng_uniform(st) < 1.0
        True
    """
    # via int64: a signed conversion is one instruction, an unsigned one is several
    return float(np.int64(rng_next(state) >> np.uint64(11))) * _U53


@njit(cache=True, nogil=True)
def rng_below(state, n):  # type: ignore[no-untyped-def]
    """An integer uniform in [0, n) (bias below 2**-53 for the small n used here)."""
    return int(rng_uniform(state) * n)


# --------------------------------------------------------------------------- schedules
@njit(cache=True, nogil=True)
def linear_slope(start, end, duration):  # type: ignore[no-untyped-def]
    """The per-step change of :func:`linear_value`, computed once per run."""
    return (end - start) / duration


@njit(cache=True, nogil=True)
def linear_value(start, slope, end, step, duration):  # type: ignore[no-untyped-def]
    """``start + slope * step`` until ``step`` reaches ``duration``, then ``end``.

    With ``slope = linear_slope(start, end, duration)`` this is the linear α and ε schedule
    (SPEC §2.3): start at step 0, end from step ``duration`` on. The slope is a separate
    argument so a step costs a multiply, not a division.

    Example:
        >>> linear_value(1.0, linear_slope(1.0, 0.0, 10), 0.0, 5, 10)
        0.5
    """
    if step >= duration:
        return end
    return start + slope * step


# --------------------------------------------------------------------------- action selection
@njit(cache=True, nogil=True)
def greedy_action(q, s, state):  # type: ignore[no-untyped-def]
    """argmax_a Q(s, a), ties broken uniformly at random (reservoir sampling over the ties).

    The generator is consulted only on a tie, so a table without ties draws nothing. (Measured:
    this single pass compiles to selects and beats two-pass "max then count ties" variants 5x.)

    Example:
        >>> q = np.array([[0.0, 2.0, 1.0]])
        >>> greedy_action(q, 0, seed_state(0))
        1
    """
    n_actions = q.shape[1]
    best = q[s, 0]
    choice = 0
    ties = 1
    for a in range(1, n_actions):
        v = q[s, a]
        if v > best:
            best = v
            choice = a
            ties = 1
        elif v == best:
            ties += 1
            if rng_below(state, ties) == 0:
                choice = a
    return choice


@njit(cache=True, nogil=True, inline="always")
def epsilon_greedy(q, s, epsilon, state):  # type: ignore[no-untyped-def]
    """With probability ε a uniform action, else :func:`greedy_action`.

    Both candidates are always drawn and one is selected without a branch: the coin is
    unpredictable by design, and the mispredicted branch of "if coin: random else greedy" cost
    half of a whole training step (measured on 8-rooms). Each call thus draws two numbers plus
    one per tie.

    Example:
        >>> q = np.array([[0.0, 2.0, 1.0]])
        >>> epsilon_greedy(q, 0, 0.0, seed_state(0))
        1
    """
    coin = rng_uniform(state)
    explore = rng_below(state, q.shape[1])
    greedy = greedy_action(q, s, state)
    return explore if coin < epsilon else greedy


# --------------------------------------------------------------------------- update rules
@njit(cache=True, nogil=True, inline="always")
def discounted_max_q(q, s, discount):  # type: ignore[no-untyped-def]
    """γ-discounted max_b Q(s, b): ``discount * max Q(s, ·)``, exactly 0 when discount is 0."""
    if discount == 0.0:
        return 0.0
    best = q[s, 0]
    for b in range(1, q.shape[1]):
        v = q[s, b]
        best = v if v > best else best
    return discount * best


@njit(cache=True, nogil=True, inline="always")
def q_update(q, s, a, reward, discount, next_s, alpha):  # type: ignore[no-untyped-def]
    """One Q-learning step: Q(s,a) += α (r + discount · max_a' Q(s', a') − Q(s, a)).

    ``discount`` is γ when the step bootstraps and 0 when it does not (a terminated step, or a
    truncated one for a learner that treats the time limit as the end of its episode, SPEC
    §2.2). For a shaped learner ``reward`` is r + F with F from
    :func:`abshape.shaping.shaping_bonus`.

    Returns:
        The TD error before the step.

    Example:
        >>> q = np.zeros((2, 2)); q[1] = [1.0, 3.0]
        >>> q_update(q, 0, 1, 0.5, 0.9, 1, 0.1)  # target 0.5 + 0.9 * 3
        3.2
        >>> round(float(q[0, 1]), 6)
        0.32
    """
    td = reward + discounted_max_q(q, next_s, discount) - q[s, a]
    q[s, a] += alpha * td
    return td


@njit(cache=True, nogil=True, inline="always")
def shaped_q_update(q, s, a, reward, next_s, potential_s, potential_next, gamma, episode_end,  # type: ignore[no-untyped-def]
                    end_mode, discount, alpha, truncated=False, truncation_end_mode=-1):
    """Q-learning on the shaped reward r + F, F from :func:`abshape.shaping.shaping_bonus`.

    Args:
        q: the table.
        s: state.
        a: action.
        reward: raw reward r.
        next_s: successor.
        potential_s: Φ(s).
        potential_next: Φ(s').
        gamma: the level's γ (used by F).
        episode_end: s' ends the episode (terminated or truncated): the end mode applies.
        end_mode: ``KEPT`` or ``ZEROED``.
        discount: γ or 0 (no bootstrap), see :func:`q_update`.
        alpha: α.
        truncated: the episode ended at its time limit without terminating.
        truncation_end_mode: the end mode there (-1: ``end_mode``).

    Returns:
        The bonus F.

    Example:
        >>> q = np.zeros((2, 1))
        >>> shaped_q_update(q, 0, 0, 0.0, 1, 0.5, 1.0, 0.9, False, 0, 0.0, 1.0)  # F = .9 - .5
        0.4
    """
    f = shaping_bonus(potential_s, potential_next, gamma, episode_end, end_mode, truncated,
                      truncation_end_mode)
    q_update(q, s, a, reward + f, discount, next_s, alpha)
    return f


@njit(cache=True, nogil=True, inline="always")
def active_passive_update(q_active, q_passive, s, a, reward, next_s, potential_s, potential_next,  # type: ignore[no-untyped-def]
                          gamma, episode_end, end_mode, active_discount, passive_discount,
                          alpha, truncated=False, truncation_end_mode=-1):
    """Active-passive Q-learning on one transition (SPEC §2.3).

    The active table learns r + F (:func:`shaped_q_update`), the passive one learns r, from the
    same (s, a, s') with the same α; each has its own discount (bootstrap choice).
    ``truncated`` and ``truncation_end_mode`` as in :func:`shaped_q_update`.

    Returns:
        The bonus F.

    Example:
        >>> qa, qp = np.zeros((2, 1)), np.zeros((2, 1))
        >>> active_passive_update(qa, qp, 0, 0, 1.0, 1, 0.5, 0.0, 0.9, True, 0, 0.0, 0.0, 1.0)
        -0.5
        >>> float(qa[0, 0]), float(qp[0, 0])
        (0.5, 1.0)
    """
    f = shaped_q_update(q_active, s, a, reward, next_s, potential_s, potential_next, gamma,
                        episode_end, end_mode, active_discount, alpha, truncated,
                        truncation_end_mode)
    q_update(q_passive, s, a, reward, passive_discount, next_s, alpha)
    return f


@njit(cache=True, nogil=True, inline="always")
def step_discount(terminated, truncated, bootstrap, gamma):  # type: ignore[no-untyped-def]
    """The factor on the successor's value: 0 if terminated, or truncated without bootstrap.

    SPEC §2.2: ``terminated`` never bootstraps; at a time limit each learner has its own
    choice (``bootstrap``). The one episode-end rule of the Q-learning family, on both paths.

    Example:
        >>> step_discount(False, True, False, 0.9), step_discount(False, True, True, 0.9)
        (0.0, 0.9)
    """
    return 0.0 if terminated or (truncated and not bootstrap) else gamma


@njit(cache=True, nogil=True, inline="always")
def masked_step_discount(terminated, truncated, mask_terminal, bootstrap, gamma):  # type: ignore[no-untyped-def]
    """:func:`step_discount` of Delayed Q: a terminated step is masked only if ``mask_terminal``.

    The authors' unmasked variant (``mask_terminal`` False) bootstraps a terminal successor
    from its (optimistic) table value; a truncated step that did not terminate bootstraps iff
    ``bootstrap`` (SPEC §2.4).

    Example:
        >>> masked_step_discount(True, False, False, True, 0.9)  # unmasked terminal
        0.9
        >>> masked_step_discount(True, False, True, True, 0.9)  # masked terminal
        0.0
        >>> masked_step_discount(False, True, True, False, 0.9)  # truncated, no bootstrap
        0.0
    """
    if terminated:
        return 0.0 if mask_terminal else gamma
    return 0.0 if truncated and not bootstrap else gamma


class QStepParams(NamedTuple):
    """The constants of a (active-passive) Q-learning step: a record numba passes by value.

    Attributes:
        gamma: the level's γ.
        end_mode: ``KEPT`` or ``ZEROED`` (:func:`abshape.shaping.bonus.end_mode_code`), at
            terminations (and at truncations where ``truncation_end_mode`` is -1).
        boot_behaviour: the behaviour table (active, or the only one) bootstraps at a time limit.
        boot_passive: the passive table bootstraps at a time limit.
        alpha_start: α at step 0.
        alpha_slope: α's per-step change (:func:`linear_slope`).
        alpha_end: α from ``alpha_steps`` on.
        alpha_steps: the steps of α's decay (the run's length).
        epsilon_start: ε at step 0.
        epsilon_slope: ε's per-step change.
        epsilon_end: ε from ``epsilon_steps`` on.
        epsilon_steps: the steps of ε's decay.
        truncation_end_mode: the end mode at a truncation (an episode that reached its time
            limit without terminating); -1: ``end_mode``.
        failure_end_mode: the end mode at a failure (a termination the compiled model flags:
            :attr:`abshape.agents.engine.EngineArrays.fail`); -1: ``end_mode``.
    """

    gamma: float
    end_mode: int
    boot_behaviour: bool
    boot_passive: bool
    alpha_start: float
    alpha_slope: float
    alpha_end: float
    alpha_steps: int
    epsilon_start: float
    epsilon_slope: float
    epsilon_end: float
    epsilon_steps: int
    truncation_end_mode: int = -1
    failure_end_mode: int = -1


Q_STEP_DTYPE = np.dtype([(name, {float: np.float64, int: np.int64, bool: np.bool_}[kind])
                         for name, kind in get_type_hints(QStepParams).items()])
""":class:`QStepParams` as a numpy record (the same named fields): what :func:`q_learner_step`
takes from Python, where converting a 12-field tuple on every call cost 5% of a generic step."""


def q_step_record(params: QStepParams) -> np.ndarray:
    """``params`` as a one-element array of :data:`Q_STEP_DTYPE` (for :func:`q_learner_step`).

    Example:
        >>> r = q_step_record(q_step_params(0.9, 0, False, True, (1.0, 0.0, 10), (0.5, 0.5, 4)))
        >>> float(r[0]["gamma"]), int(r[0]["alpha_steps"]), bool(r[0]["boot_passive"])
        (0.9, 10, True)
    """
    return np.array([tuple(params)], dtype=Q_STEP_DTYPE)


def q_step_params(gamma: float, end_mode: int, boot_behaviour: bool, boot_passive: bool,
                  alpha: tuple[float, float, int], epsilon: tuple[float, float, int],
                  truncation_end_mode: int | None = None,
                  failure_end_mode: int | None = None) -> QStepParams:
    """A :class:`QStepParams`, slopes computed (``alpha``/``epsilon``: start, end, steps).

    ``truncation_end_mode`` and ``failure_end_mode`` None (the default) are ``end_mode``: one
    end mode for every end.

    Example:
        >>> q_step_params(0.9, 0, False, True, (1.0, 0.0, 10), (0.5, 0.5, 4)).alpha_slope
        -0.1
    """
    a0, a1, na = alpha
    e0, e1, ne = epsilon
    return QStepParams(float(gamma), int(end_mode), bool(boot_behaviour), bool(boot_passive),
                       float(a0), float(linear_slope(a0, a1, na)), float(a1), int(na),
                       float(e0), float(linear_slope(e0, e1, ne)), float(e1), int(ne),
                       int(end_mode if truncation_end_mode is None else truncation_end_mode),
                       int(end_mode if failure_end_mode is None else failure_end_mode))


@njit(cache=True, nogil=True, inline="always")
def q_step(q_b, q_p, two_tables, s, a, reward, next_s, potential_s, potential_next, terminated,  # type: ignore[no-untyped-def]
           truncated, alpha, gamma, end_mode, boot_behaviour, boot_passive,
           truncation_end_mode):
    """The update of one (active-passive) Q-learning step: the one definition.

    Each table's discount (:func:`step_discount`), then :func:`active_passive_update`
    (``two_tables``) or :func:`shaped_q_update` (the behaviour table ``q_b`` alone), with α
    already taken from its schedule; F at an episode end takes ``end_mode`` at a termination
    and ``truncation_end_mode`` at a truncation (a time limit reached without terminating).
    The compiled engine's kernel (:func:`abshape.agents.engine.run_q_kernel`) and
    :func:`q_learner_step` (the generic path) both run this function. The constants are
    scalars, not the :class:`QStepParams` record, so callers read the record once.

    How it stays as fast as the written-out lines it replaced in the kernel (measured on
    8-rooms, docs/design.md "The compiled engine"): the kernel is compiled once per value of
    ``two_tables``, so the branch below folds away; and the update rules are inlined into
    this function (``inline="always"``), so no call stands between the copies of the tables
    that numba's inlining makes and their release, and LLVM removes the reference counting
    (a call in between kept it alive: 13-18% slower).

    Returns:
        The bonus F.

    Example:
        >>> q = np.zeros((2, 1)); qp = np.zeros((2, 1))
        >>> q_step(q, qp, True, 0, 0, 1.0, 1, 0.5, 2.0, False, True, 1.0, 0.9, 0, False, True,
        ...        1)  # truncated, zeroed there: F = -0.5
        -0.5
        >>> float(q[0, 0]), float(qp[0, 0])  # active 1 - 0.5, passive 1 + 0.9 * 0
        (0.5, 1.0)
    """
    end = terminated or truncated
    disc_b = step_discount(terminated, truncated, boot_behaviour, gamma)
    if two_tables:
        disc_p = step_discount(terminated, truncated, boot_passive, gamma)
        return active_passive_update(q_b, q_p, s, a, reward, next_s, potential_s, potential_next,
                                     gamma, end, end_mode, disc_b, disc_p, alpha, truncated,
                                     truncation_end_mode)
    return shaped_q_update(q_b, s, a, reward, next_s, potential_s, potential_next, gamma, end,
                           end_mode, disc_b, alpha, truncated, truncation_end_mode)


@njit(cache=True, nogil=True)
def q_learner_step(q_active, q_passive, two_tables, s, a, reward, next_s, potential_s,  # type: ignore[no-untyped-def]
                   potential_next, terminated, truncated, step, params, state):
    """One step of (active-passive) Q-learning for Python drivers, then the next action.

    :func:`q_step` (the compiled engine's step) with α at time ``step``, then, unless the episode
    ended, the ε-greedy action from ``next_s`` at time ``step + 1``: what
    :func:`epsilon_greedy` would draw right after the update. One dispatch into numba per step
    instead of several (each costs ~0.3 µs from Python); the constants travel in one
    record, ``params``: :class:`QStepParams` as a :data:`Q_STEP_DTYPE` array
    (:func:`q_step_record`), read by field name.

    Returns:
        ``(F, next action or -1)``; -1 (nothing drawn) when the episode ended.

    Example:
        >>> p = q_step_record(q_step_params(0.9, 0, False, True, (0.5, 0.5, 10), (0.0, 0.0, 10)))
        >>> q = np.zeros((2, 2)); q[1, 1] = 1.0
        >>> q_learner_step(q, q, False, 0, 0, 0.0, 1, 0.0, 0.0, False, False, 0, p, seed_state(0))
        (0.0, 1)
        >>> float(q[0, 0])  # 0.5 * (0 + 0.9 * 1)
        0.45
    """
    p = params[0]
    alpha = linear_value(p.alpha_start, p.alpha_slope, p.alpha_end, step, p.alpha_steps)
    f = q_step(q_active, q_passive, two_tables, s, a, reward, next_s, potential_s, potential_next,
               terminated, truncated, alpha, p.gamma, p.end_mode, p.boot_behaviour,
               p.boot_passive, p.truncation_end_mode)
    if terminated or truncated:
        return f, -1
    eps = linear_value(p.epsilon_start, p.epsilon_slope, p.epsilon_end, step + 1,
                       p.epsilon_steps)
    return f, epsilon_greedy(q_active, next_s, eps, state)


# Outcomes of delayed_q_update, for logs and tests.
DELAYED_IDLE = 0
"""LEARN(s, a) is false and stays false: nothing happens."""
DELAYED_SAMPLE = 1
"""A sample was added to U(s, a); fewer than m so far."""
DELAYED_SUCCESS = 2
"""An attempted update succeeded: Q(s, a) = U/m + ε1 and t* = now."""
DELAYED_FAIL = 3
"""An attempted update failed; LEARN(s, a) stays true (some Q changed since t(s, a))."""
DELAYED_FAIL_STOP = 4
"""An attempted update failed and LEARN(s, a) was switched off (no Q changed since t(s, a))."""
DELAYED_RESUME = 5
"""LEARN(s, a) was switched back on because some Q changed after t(s, a)."""


@njit(cache=True, nogil=True, inline="always")
def delayed_q_update(q, u, count, last_attempt, learn, s, a, reward, discount, next_s, now,  # type: ignore[no-untyped-def]
                     t_star, m, epsilon1):
    """One step of Delayed Q-learning (Strehl et al. 2006, SPEC §2.4).

    If LEARN(s, a): U += r + discount · max Q(s'); l += 1; at l = m an update is attempted:
    if Q(s, a) − U/m ≥ 2 ε1 then Q(s, a) = U/m + ε1 and t* = now, else if t(s, a) ≥ t* then
    LEARN(s, a) = false; either way t(s, a) = now, U = 0, l = 0. Else, if t(s, a) < t*,
    LEARN(s, a) = true. Note t(s, a) is compared with t* *before* it is set to ``now`` (the
    reference code sets it first, which switches learning off after every failed attempt).

    Args:
        q: Q table (S, A), initialised at 1/(1-γ).
        u: accumulated targets U (S, A).
        count: samples since the last attempt, l (S, A) int.
        last_attempt: time of the last attempt, t (S, A) int.
        learn: LEARN flags (S, A) bool.
        s: state.
        a: action.
        reward: r.
        discount: γ, or 0 where the successor is not bootstrapped (a masked terminal).
        next_s: successor state.
        now: the global time step (1 for the first step).
        t_star: time of the most recent successful update, t*.
        m: samples per attempted update.
        epsilon1: the bonus ε1.

    Returns:
        ``(outcome, t_star)``: one of the ``DELAYED_*`` codes and the new t*.

    Example:
        With m = 1 the first sample is an attempt; Q = 10 - 0 ≥ 2 ε1, so it succeeds.

        >>> q = np.full((1, 1), 10.0); u = np.zeros((1, 1)); l = np.zeros((1, 1), np.int64)
        >>> t = np.zeros((1, 1), np.int64); learn = np.ones((1, 1), np.bool_)
        >>> delayed_q_update(q, u, l, t, learn, 0, 0, 1.0, 0.0, 0, 1, 0, 1, 0.1)
        (2, 1)
        >>> float(q[0, 0])
        1.1
    """
    # Each exit reads the tables, decides on scalars and then writes, all its table accesses
    # in one block (a table written with its own value, unchanged, where the rule leaves it):
    # inlined into the engine's kernel, each exit then releases the tables together and
    # numba's reference-count pruning drops the counts on them (8 calls per step otherwise)
    if learn[s, a]:
        u[s, a] += reward + discounted_max_q(q, next_s, discount)
        count[s, a] += 1
        if count[s, a] < m:
            return DELAYED_SAMPLE, t_star
        mean = u[s, a] / m
        q_sa = q[s, a]
        success = q_sa - mean >= 2.0 * epsilon1
        attempted_since = last_attempt[s, a] >= t_star  # no success since t(s, a)
        keep = success or not attempted_since
        outcome = (DELAYED_SUCCESS if success else
                   DELAYED_FAIL if keep else DELAYED_FAIL_STOP)
        new_q = mean + epsilon1 if success else q_sa
        t_star = now if success else t_star
        q[s, a] = new_q
        learn[s, a] = keep
        last_attempt[s, a] = now
        u[s, a] = 0.0
        count[s, a] = 0
        return outcome, t_star
    resume = last_attempt[s, a] < t_star
    learn[s, a] = resume
    return (DELAYED_RESUME if resume else DELAYED_IDLE), t_star


# --------------------------------------------------------------------------- model sampling
@njit(cache=True, nogil=True)
def cumulative_probs(ptr, prob):  # type: ignore[no-untyped-def]
    """Per-pair running sums of ``prob`` (the last entry of each pair set to exactly 1).

    Example:
        >>> cumulative_probs(np.array([0, 2, 3]), np.array([0.25, 0.75, 1.0])).tolist()
        [0.25, 1.0, 1.0]
    """
    cum = np.empty(prob.shape[0])
    for sa in range(ptr.shape[0] - 1):
        acc = 0.0
        for k in range(ptr[sa], ptr[sa + 1]):
            acc += prob[k]
            cum[k] = acc
        if ptr[sa + 1] > ptr[sa]:
            cum[ptr[sa + 1] - 1] = 1.0
    return cum


@njit(cache=True, nogil=True)
def sample_entry(ptr, cum, sa, state):  # type: ignore[no-untyped-def]
    """Index k of a transition of pair ``sa``, drawn with the model's probabilities."""
    u = rng_uniform(state)
    k = ptr[sa]
    last = ptr[sa + 1] - 1
    while k < last and u >= cum[k]:
        k += 1
    return k


@njit(cache=True, nogil=True)
def sample_ranked_entry(ptr, rank, prob, sa, state):  # type: ignore[no-untyped-def]
    """Index k of a transition of pair ``sa`` in the model's own order, drawn by rank.

    ``rank[ptr[sa] + j]`` is the offset within the pair of its entry of rank ``j``: the pair's
    entries by decreasing probability, equal ones in their order. The scan walks the ranks and
    adds up their probabilities on the way: :func:`sample_entry` over the entries sorted into
    that order, with ``cum`` their :func:`cumulative_probs` (the same additions in the same
    order, and the last rank is taken without a comparison, as there), so the same uniform
    number picks the same entry, bit for bit, from the model's arrays instead of sorted copies.

    Example:
        >>> ptr, prob = np.array([0, 3]), np.array([0.25, 0.5, 0.25])
        >>> rank = np.array([1, 0, 2], np.uint8)  # 0.5 first, then the two 0.25 in order
        >>> cum = cumulative_probs(ptr, prob[rank])
        >>> a, b = seed_state(4), seed_state(4)
        >>> all(sample_ranked_entry(ptr, rank, prob, 0, a) == rank[sample_entry(ptr, cum, 0, b)]
        ...     for _ in range(200))
        True
    """
    # the entries' indices are read unsigned (they are >= 0 in every model): no negative-index
    # wraparound per read; an unsigned ``sa`` (the engine's) reads ptr unsigned as well
    u = rng_uniform(state)
    lo = ptr[sa]
    last = ptr[sa + np.uint64(1)] - 1
    j = lo
    k = lo + rank[np.uint64(j)]
    acc = prob[np.uint64(k)]  # = 0.0 + prob[k], the first running sum
    while j < last and u >= acc:
        j += 1
        k = lo + rank[np.uint64(j)]
        acc += prob[np.uint64(k)]
    return k


@njit(cache=True, nogil=True)
def sample_state(cum, state):  # type: ignore[no-untyped-def]
    """A state drawn from a distribution given by its running sums (last entry 1)."""
    u = rng_uniform(state)
    s = 0
    last = cum.shape[0] - 1
    while s < last and u >= cum[s]:
        s += 1
    return s
