"""The tabular update rules, exploration and random numbers: numba functions, one definition each.

Both execution paths call these very functions: the compiled engine
(:mod:`abshape.agents.engine`) inlines them into its whole-run kernels, and the Python learners
of :mod:`abshape.agents.generic` call them once per step. Names follow time as in rlax:
``q`` is the table being updated, ``s, a`` the pair, ``reward`` the target reward (raw, or raw
plus the shaping bonus F of Eq. 1), ``discount`` the factor on the successor's value (γ, or 0
where the step does not bootstrap), ``next_s`` the successor.

Random numbers come from a xoshiro256** generator whose 4-word state is a ``uint64`` array
seeded from :class:`numpy.random.SeedSequence`. Inside a kernel it costs a few nanoseconds
per draw, where ``np.random`` inside numba ran at about half the speed of a C loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from abshape.core import AbshapeError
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
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise AbshapeError(f"seed is {seed!r}; it must be a non-negative integer")
    words = np.random.SeedSequence(int(seed)).generate_state(4 * (stream + 1), dtype=np.uint64)
    state = np.ascontiguousarray(words[4 * stream:4 * stream + 4])
    if not state.any():  # xoshiro's one forbidden state; astronomically unlikely
        state[0] = np.uint64(0x9E3779B97F4A7C15)
    return state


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


@njit(cache=True, nogil=True)
def linear_schedule(start, end, step, duration):  # type: ignore[no-untyped-def]
    """Linear interpolation from ``start`` (step 0) to ``end`` (step ``duration``), then held.

    Example:
        >>> linear_schedule(1.0, 0.0, 5, 10), linear_schedule(1.0, 0.0, 20, 10)
        (0.5, 0.0)
    """
    return linear_value(start, linear_slope(start, end, duration), end, step, duration)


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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def shaped_q_update(q, s, a, reward, next_s, phi_s, phi_next, gamma, episode_end, end_mode,  # type: ignore[no-untyped-def]
                    discount, alpha):
    """Q-learning on the shaped reward r + F, F from :func:`abshape.shaping.shaping_bonus`.

    Args:
        q: the table.
        s: state.
        a: action.
        reward: raw reward r.
        next_s: successor.
        phi_s: Φ(s).
        phi_next: Φ(s').
        gamma: the level's γ (used by F).
        episode_end: s' ends the episode (terminated or truncated): the end mode applies.
        end_mode: ``KEPT`` or ``ZEROED``.
        discount: γ or 0 (no bootstrap), see :func:`q_update`.
        alpha: α.

    Returns:
        The bonus F.

    Example:
        >>> q = np.zeros((2, 1))
        >>> shaped_q_update(q, 0, 0, 0.0, 1, 0.5, 1.0, 0.9, False, 0, 0.0, 1.0)  # F = .9 - .5
        0.4
    """
    f = shaping_bonus(phi_s, phi_next, gamma, episode_end, end_mode)
    q_update(q, s, a, reward + f, discount, next_s, alpha)
    return f


@njit(cache=True, nogil=True)
def active_passive_update(q_active, q_passive, s, a, reward, next_s, phi_s, phi_next, gamma,  # type: ignore[no-untyped-def]
                          episode_end, end_mode, active_discount, passive_discount,
                          alpha):
    """Active-passive Q-learning on one transition (SPEC §2.3).

    The active table learns r + F (:func:`shaped_q_update`), the passive one learns r, from the
    same (s, a, s') with the same α; each has its own discount (bootstrap choice).

    Returns:
        The bonus F.

    Example:
        >>> qa, qp = np.zeros((2, 1)), np.zeros((2, 1))
        >>> active_passive_update(qa, qp, 0, 0, 1.0, 1, 0.5, 0.0, 0.9, True, 0, 0.0, 0.0, 1.0)
        -0.5
        >>> float(qa[0, 0]), float(qp[0, 0])
        (0.5, 1.0)
    """
    f = shaped_q_update(q_active, s, a, reward, next_s, phi_s, phi_next, gamma, episode_end,
                        end_mode, active_discount, alpha)
    q_update(q_passive, s, a, reward, passive_discount, next_s, alpha)
    return f


@njit(cache=True, nogil=True, inline="always")
def step_discount(terminated, truncated, bootstrap, gamma):  # type: ignore[no-untyped-def]
    """The factor on the successor's value: 0 if terminated, or truncated without bootstrap.

    SPEC §2.2: ``terminated`` never bootstraps; at a time limit each learner has its own
    choice (``bootstrap``).

    Example:
        >>> step_discount(False, True, False, 0.9), step_discount(False, True, True, 0.9)
        (0.0, 0.9)
    """
    return 0.0 if terminated or (truncated and not bootstrap) else gamma


# Layout of the ``consts`` array of :func:`q_learner_step`.
QC_GAMMA, QC_END_MODE, QC_BOOT_B, QC_BOOT_P = 0, 1, 2, 3
QC_ALPHA = 4  # start, slope, end, duration
QC_EPS = 8  # start, slope, end, duration
QC_SIZE = 12


@njit(cache=True, nogil=True)
def q_learner_step(q_active, q_passive, two_tables, s, a, reward, next_s, phi_s, phi_next,  # type: ignore[no-untyped-def]
                   terminated, truncated, step, consts, state):
    """One step of (active-passive) Q-learning for Python drivers, then the next action.

    The update of the compiled engine's step (:func:`step_discount`, :func:`linear_value`,
    :func:`active_passive_update` or :func:`shaped_q_update`) at time ``step`` (α at ``step``),
    then, unless the episode ended, the ε-greedy action from ``next_s`` at time ``step + 1``:
    what :func:`epsilon_greedy` would draw right after the update. One dispatch into numba per
    step instead of several (each costs ~0.3 µs from Python); the constants travel in one
    array (``QC_*`` layout: γ, end mode, the two bootstrap flags, α and ε schedules).

    Returns:
        ``(F, next action or -1)``; -1 (nothing drawn) when the episode ended.

    Example:
        >>> c = np.zeros(QC_SIZE); c[QC_GAMMA] = 0.9
        >>> c[QC_ALPHA:QC_ALPHA + 4] = [0.5, 0.0, 0.5, 10]; c[QC_EPS + 3] = 10
        >>> q = np.zeros((2, 2)); q[1, 1] = 1.0
        >>> q_learner_step(q, q, False, 0, 0, 0.0, 1, 0.0, 0.0, False, False, 0, c, seed_state(0))
        (0.0, 1)
        >>> float(q[0, 0])  # 0.5 * (0 + 0.9 * 1)
        0.45
    """
    gamma = consts[QC_GAMMA]
    end_mode = int(consts[QC_END_MODE])
    alpha = linear_value(consts[QC_ALPHA], consts[QC_ALPHA + 1], consts[QC_ALPHA + 2], step,
                         consts[QC_ALPHA + 3])
    end = terminated or truncated
    disc_b = step_discount(terminated, truncated, consts[QC_BOOT_B] != 0.0, gamma)
    if two_tables:
        disc_p = step_discount(terminated, truncated, consts[QC_BOOT_P] != 0.0, gamma)
        f = active_passive_update(q_active, q_passive, s, a, reward, next_s, phi_s, phi_next,
                                  gamma, end, end_mode, disc_b, disc_p, alpha)
    else:
        f = shaped_q_update(q_active, s, a, reward, next_s, phi_s, phi_next, gamma, end,
                            end_mode, disc_b, alpha)
    if end:
        return f, -1
    eps = linear_value(consts[QC_EPS], consts[QC_EPS + 1], consts[QC_EPS + 2], step + 1,
                       consts[QC_EPS + 3])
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
    if learn[s, a]:
        u[s, a] += reward + discounted_max_q(q, next_s, discount)
        count[s, a] += 1
        if count[s, a] < m:
            return DELAYED_SAMPLE, t_star
        mean = u[s, a] / m
        if q[s, a] - mean >= 2.0 * epsilon1:
            q[s, a] = mean + epsilon1
            t_star = now
            outcome = DELAYED_SUCCESS
        elif last_attempt[s, a] >= t_star:
            learn[s, a] = False
            outcome = DELAYED_FAIL_STOP
        else:
            outcome = DELAYED_FAIL
        last_attempt[s, a] = now
        u[s, a] = 0.0
        count[s, a] = 0
        return outcome, t_star
    if last_attempt[s, a] < t_star:
        learn[s, a] = True
        return DELAYED_RESUME, t_star
    return DELAYED_IDLE, t_star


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
def sample_state(cum, state):  # type: ignore[no-untyped-def]
    """A state drawn from a distribution given by its running sums (last entry 1)."""
    u = rng_uniform(state)
    s = 0
    last = cum.shape[0] - 1
    while s < last and u >= cum[s]:
        s += 1
    return s
