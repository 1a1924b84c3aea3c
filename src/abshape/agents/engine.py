"""The compiled engine: whole training runs over a :class:`~abshape.mdp.TabularMDP` in numba.

One kernel per family runs a complete training: sampling from the model, the schedules, the
updates of :mod:`abshape.agents.kernels`, the per-episode log and the periodic evaluation (greedy
rollouts on the unshaped MDP and an exact evaluation of the greedy policy from the model).
:func:`train_tabular` runs one kernel per seed, spread over threads (the kernels release the
GIL), so a 10-seed curve uses both cores.

Exact evaluation (:func:`exact_greedy_value`) runs the finite-horizon backup only on the
states reachable from the start, pruned by distance, and reuses the last result while the greedy
policy is unchanged on those states: bit-identical to evaluating the whole model, and free
whenever the policy did not move.

Randomness: each seed gets two xoshiro256** streams from ``SeedSequence(seed)``: stream 0 drives
training (exploration, ties, transitions, starts), stream 1 the evaluation rollouts. Evaluation
therefore never perturbs training, and a seed gives bit-identical results whatever ``workers``.

Caveat for developers: numba's disk cache keys a kernel on its own source file only. These
kernels inline functions of :mod:`abshape.agents.kernels`, :mod:`abshape.mdp.kernels` and
:mod:`abshape.shaping.bonus`; after editing one of those, delete the ``*.nbi``/``*.nbc`` files
in ``src/abshape/agents/__pycache__`` or the old inlined code keeps running.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from abshape.agents.config import TabularConfig
from abshape.agents.kernels import (
    active_passive_update,
    cumulative_probs,
    delayed_q_update,
    epsilon_greedy,
    greedy_action,
    linear_slope,
    linear_value,
    sample_entry,
    sample_state,
    seed_state,
    shaped_q_update,
)
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, available_cores, check_finite
from abshape.mdp.kernels import (
    chain_buffers,
    chain_horizon_into,
    greedy_policy_into,
    pad_rows,
    reachable_chain_into,
)
from abshape.mdp.tabular import TabularMDP
from abshape.shaping.bonus import end_mode_code

__all__ = ["ModelArrays", "check_potential", "eval_scratch", "exact_greedy_value",
           "model_arrays", "train_tabular"]

ModelArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                    np.ndarray, np.ndarray]


def model_arrays(mdp: TabularMDP) -> ModelArrays:
    """``(ptr, cum, next_state, prob, reward, terminated, initial_cum, initial)`` for kernels.

    The entries of each pair are reordered by decreasing probability and ``cum`` holds their
    running sums, so sampling is a scan that usually stops at the first entry: a predictable
    branch (unsorted, the scan length is random and mispredictions tripled the step time).
    The order changes nothing but which uniform number picks which entry.
    """
    ptr, nxt, prob, rew, term = mdp.kernel_arrays()
    pair = np.repeat(np.arange(ptr.shape[0] - 1), np.diff(ptr))
    order = np.lexsort((-prob, pair))
    nxt, prob, rew, term = nxt[order], prob[order], rew[order], term[order]
    cum = cumulative_probs(ptr, prob)
    init_cum = np.cumsum(mdp.initial)
    init_cum[-1] = 1.0
    return ptr, cum, nxt, prob, rew, term, init_cum, np.ascontiguousarray(mdp.initial)


# --------------------------------------------------------------------------- evaluation
@njit(cache=True, nogil=True)
def exact_greedy_value(ptr, nxt, prob, rew, term, initial, gamma, q, time_limit, scratch):  # type: ignore[no-untyped-def]
    """Expected discounted return and E[min(τ, T)] from the start of the greedy policy of ``q``.

    The greedy policy is uniform over exact ties (:func:`abshape.mdp.kernels.greedy_policy_into`,
    tol 0), evaluated by :func:`abshape.mdp.kernels.chain_horizon_into` over ``time_limit``
    steps on its chain restricted to the states reachable from the start
    (:func:`abshape.mdp.kernels.reachable_chain_into`, the chain
    :func:`~abshape.mdp.finite_horizon_evaluation` builds over all states). The result is reused
    when the greedy policy is unchanged on the states the last evaluation reached (the reachable
    set, and so the result, is then the same: exact, and nearly free late in training).
    ``scratch``: :func:`eval_scratch`, one per run (it remembers the last evaluation).

    Returns:
        (expected return, expected length).

    Example:
        A chain 0 -> 1 -> goal with one action: return γ = 0.9 and length 2 from state 0.

        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True)],
        ...     initial=[1, 0, 0], gamma=0.9)
        >>> ptr, _, nxt, prob, rew, term, _, init = model_arrays(m)
        >>> q = np.zeros((3, 1))
        >>> exact_greedy_value(ptr, nxt, prob, rew, term, init, 0.9, q, 10,
        ...                    eval_scratch(3, 1, nxt.shape[0]))
        (0.9, 2.0)
    """
    (policy, last_policy, last_exact, n_last, last_reach, local, reach, slot, c_nxt, c_prob,
     c_rew, c_term, row, succ, weight, r_pi, b1, b2, level_end) = scratch
    n_actions = q.shape[1]
    greedy_policy_into(q, 0.0, policy)
    same = n_last[0] >= 0
    if same:
        for i in range(n_last[0]):
            s = last_reach[i]
            for j in range(n_actions):
                if policy[s, j] != last_policy[s, j]:
                    same = False
                    break
            if not same:
                break
    if not same:
        n, n_init, n_levels = reachable_chain_into(ptr, nxt, prob, rew, term, policy, initial,
                                                   local, reach, slot, c_nxt, c_prob, c_rew,
                                                   c_term, row, succ, weight, r_pi, level_end)
        pad_rows(row, succ, weight, n)
        out = chain_horizon_into(row, succ, weight, r_pi, n, gamma, time_limit, b1, b2,
                                 level_end[:n_levels])
        er = 0.0
        el = 0.0
        for i in range(n_init):
            w = initial[reach[i]]
            er += w * out[i, 0]
            el += w * out[i, 1]
        last_exact[0] = er
        last_exact[1] = el
        n_last[0] = n
        for i in range(n):
            s = reach[i]
            last_reach[i] = s
            for j in range(n_actions):
                last_policy[s, j] = policy[s, j]
    return last_exact[0], last_exact[1]


@njit(cache=True, nogil=True)
def evaluate_greedy(ptr, cum, nxt, prob, rew, term, init_cum, initial, gamma, q, time_limit,  # type: ignore[no-untyped-def]
                    n_episodes, eval_rng, scratch, exact=True):
    """Greedy rollouts on the unshaped model and the exact value of the greedy policy.

    Rollouts pick argmax Q with random ties (from ``eval_rng``); the exact evaluation uses the
    greedy policy uniform over exact ties (:func:`abshape.mdp.kernels.greedy_policy_into`, tol
    0) from the start, by :func:`exact_greedy_value`.

    Array names as in :func:`model_arrays`: ``ptr, cum, nxt, prob, rew, term`` the model (entries
    sorted, ``cum`` their running sums), ``init_cum`` and ``initial`` its start distribution;
    ``q`` the evaluated table, ``n_episodes`` the rollouts, ``scratch`` the buffers of
    :func:`eval_scratch`.

    Returns:
        (mean length, mean discounted return, success fraction, exact return, exact length);
        the rollout figures are NaN when ``n_episodes`` is 0.
    """
    n_actions = q.shape[1]
    tot_len = 0.0
    tot_ret = 0.0
    successes = 0.0
    for _ in range(n_episodes):
        s = sample_state(init_cum, eval_rng)
        g = 0.0
        disc = 1.0
        steps = 0
        while steps < time_limit:
            a = greedy_action(q, s, eval_rng)
            k = sample_entry(ptr, cum, s * n_actions + a, eval_rng)
            g += disc * rew[k]
            disc *= gamma
            steps += 1
            if term[k]:
                successes += 1.0
                break
            s = nxt[k]
        tot_len += steps
        tot_ret += g
    if n_episodes > 0:
        mean_len = tot_len / n_episodes
        mean_ret = tot_ret / n_episodes
        success = successes / n_episodes
    else:
        mean_len = np.nan
        mean_ret = np.nan
        success = np.nan
    if exact:
        er, el = exact_greedy_value(ptr, nxt, prob, rew, term, initial, gamma, q, time_limit,
                                    scratch)
    else:
        er = np.nan
        el = np.nan
    return mean_len, mean_ret, success, er, el


@njit(cache=True, nogil=True)
def eval_scratch(n_states, n_actions, nnz):  # type: ignore[no-untyped-def]
    """Buffers for :func:`evaluate_greedy`, allocated once per run.

    The greedy policy, the last evaluation (its policy, result, number of reached states and
    which), the chain (:func:`abshape.mdp.kernels.chain_buffers`) and the two backward-induction
    buffers.
    """
    (local, reach, slot, c_nxt, c_prob, c_rew, c_term, row, succ, weight, r_pi,
     level_end) = chain_buffers(n_states, nnz)
    return (np.zeros((n_states, n_actions)), np.full((n_states, n_actions), -1.0), np.zeros(2),
            np.full(1, -1, np.int64), np.zeros(n_states, np.int64), local, reach, slot, c_nxt,
            c_prob, c_rew, c_term, row, succ, weight, r_pi, np.zeros((n_states, 2)),
            np.zeros((n_states, 2)), level_end)


# --------------------------------------------------------------------------- episode log
# Logs are 2-D float arrays (one row per episode / evaluation) so both whole-run kernels share
# one definition of what is recorded; the Python front splits the columns.
EPISODE_COLUMNS = ("length", "return", "shaped_return", "terminated", "start_state", "last_state")
EVAL_COLUMNS = ("step", "episode", "length", "return", "success", "exact_return", "exact_length")


@njit(cache=True, nogil=True)
def _new_logs(total_steps, eval_every, n_states, n_actions, nnz):  # type: ignore[no-untyped-def]
    """(evaluation log, episode log, evaluation scratch) of a run."""
    return (np.zeros((_n_evaluations(total_steps, eval_every), len(EVAL_COLUMNS))),
            np.zeros((1024, len(EPISODE_COLUMNS))), eval_scratch(n_states, n_actions, nnz))


@njit(cache=True, nogil=True)
def _log_episode(log, n, length, ret, shaped, done, start, last):  # type: ignore[no-untyped-def]
    """Write episode ``n`` (growing the log when full); returns the log."""
    if n == log.shape[0]:
        grown = np.empty((2 * n, log.shape[1]))
        grown[:n] = log
        log = grown
    log[n, 0] = length
    log[n, 1] = ret
    log[n, 2] = shaped
    log[n, 3] = 1.0 if done else 0.0
    log[n, 4] = start
    log[n, 5] = last
    return log


@njit(cache=True, nogil=True)
def _log_evaluation(log, i, step, n_episodes_done, model, gamma, q, time_limit, eval_episodes,  # type: ignore[no-untyped-def]
                    eval_rng, scratch, exact):
    """Evaluate the greedy policy of ``q`` (:func:`evaluate_greedy`) into row ``i``.

    ``model`` is the tuple of :func:`model_arrays`; returns ``i + 1``, the next row.
    """
    ptr, cum, nxt, prob, rew, term, init_cum, initial = model
    res = evaluate_greedy(ptr, cum, nxt, prob, rew, term, init_cum, initial, gamma, q,
                          time_limit, eval_episodes, eval_rng, scratch, exact)
    log[i, 0] = step
    log[i, 1] = n_episodes_done
    log[i, 2], log[i, 3], log[i, 4], log[i, 5], log[i, 6] = res
    return i + 1


@njit(cache=True, nogil=True)
def _n_evaluations(total_steps, eval_every):  # type: ignore[no-untyped-def]
    return total_steps // eval_every + 1 + (1 if total_steps % eval_every != 0 else 0)


# --------------------------------------------------------------------------- Q / active-passive
@njit(cache=True, nogil=True)
def run_q_kernel(ptr, cum, nxt, prob, rew, term, init_cum, initial, gamma, n_states, n_actions,  # type: ignore[no-untyped-def]
                 potential, two_tables, rng, eval_rng, total_steps, time_limit, alpha_start,
                 alpha_end, epsilon_start, epsilon_end, epsilon_steps, end_mode, boot_behaviour,
                 boot_passive, eval_every, eval_episodes, q_init, exact_eval):
    """A whole run of Q-learning (``two_tables`` False) or active-passive Q-learning (True).

    The behaviour table (the active one, or the only one) learns r + F (F of Eq. 1 from
    ``potential``, end mode ``end_mode`` at terminated and truncated ends alike) and drives
    ε-greedy exploration; it bootstraps at a time limit iff ``boot_behaviour``. The passive table
    learns r from the same transitions with the same α and bootstraps at a time limit iff
    ``boot_passive``. Terminated steps never bootstrap. The evaluated table is the passive one
    (for plain Q-learning, the only one); ``exact_eval`` False leaves the exact evaluation out
    (NaN in its columns).

    With 4 actions (grids) the tables are allocated with a literal width, so the compiler
    unrolls every loop over actions (argmax, max, the greedy policy): the same numbers, 1.08x
    faster on 8-rooms (1.06x with evaluation).

    Returns:
        (q_passive, q_active, evaluation log (one row per evaluation, columns
        :data:`EVAL_COLUMNS`), episode log (columns :data:`EPISODE_COLUMNS`, over-allocated and
        valid up to ``n_episodes``), n_episodes).
    """
    if n_actions == 4:  # two inlined copies of the body: one sees the literal width
        q4 = np.full((n_states, 4), q_init)
        return _q_run(q4, np.full((n_states, 4), q_init) if two_tables else q4, ptr, cum, nxt,
                      prob, rew, term, init_cum, initial, gamma, potential, two_tables, rng,
                      eval_rng, total_steps, time_limit, alpha_start, alpha_end, epsilon_start,
                      epsilon_end, epsilon_steps, end_mode, boot_behaviour, boot_passive,
                      eval_every, eval_episodes, exact_eval)
    q = np.full((n_states, n_actions), q_init)
    return _q_run(q, np.full((n_states, n_actions), q_init) if two_tables else q, ptr, cum, nxt,
                  prob, rew, term, init_cum, initial, gamma, potential, two_tables, rng,
                  eval_rng, total_steps, time_limit, alpha_start, alpha_end, epsilon_start,
                  epsilon_end, epsilon_steps, end_mode, boot_behaviour, boot_passive, eval_every,
                  eval_episodes, exact_eval)


@njit(cache=True, nogil=True, inline="always")
def _q_run(q_b, q_p, ptr, cum, nxt, prob, rew, term, init_cum, initial, gamma, potential,  # type: ignore[no-untyped-def]
           two_tables, rng, eval_rng, total_steps, time_limit, alpha_start, alpha_end,
           epsilon_start, epsilon_end, epsilon_steps, end_mode, boot_behaviour, boot_passive,
           eval_every, eval_episodes, exact_eval):
    """The body of :func:`run_q_kernel` on its freshly allocated tables."""
    n_states, n_actions = q_b.shape
    ev, ep, scratch = _new_logs(total_steps, eval_every, n_states, n_actions, nxt.shape[0])
    n_ep = 0

    model = (ptr, cum, nxt, prob, rew, term, init_cum, initial)
    ei = _log_evaluation(ev, 0, 0, 0, model, gamma, q_p, time_limit, eval_episodes, eval_rng,
                         scratch, exact_eval)

    s = sample_state(init_cum, rng)
    s0 = s
    phi_s = potential[s]
    t_ep = 0
    g_raw = 0.0
    g_shaped = 0.0
    disc = 1.0
    alpha_slope = linear_slope(alpha_start, alpha_end, total_steps)
    epsilon_slope = linear_slope(epsilon_start, epsilon_end, epsilon_steps)
    for block in range(0, total_steps, eval_every):  # the steps up to an evaluation
        stop = min(block + eval_every, total_steps)
        for t in range(block, stop):
            alpha = linear_value(alpha_start, alpha_slope, alpha_end, t, total_steps)
            eps = linear_value(epsilon_start, epsilon_slope, epsilon_end, t, epsilon_steps)
            a = epsilon_greedy(q_b, s, eps, rng)
            k = sample_entry(ptr, cum, s * n_actions + a, rng)
            s2 = nxt[k]
            r = rew[k]
            done = term[k]
            t_ep += 1
            trunc = (not done) and t_ep >= time_limit
            end = done or trunc
            phi_s2 = potential[s2]
            disc_b = 0.0 if done or (trunc and not boot_behaviour) else gamma
            if two_tables:
                disc_p = 0.0 if done or (trunc and not boot_passive) else gamma
                f = active_passive_update(q_b, q_p, s, a, r, s2, phi_s, phi_s2, gamma, end,
                                          end_mode, disc_b, disc_p, alpha)
            else:
                f = shaped_q_update(q_b, s, a, r, s2, phi_s, phi_s2, gamma, end, end_mode, disc_b,
                                    alpha)
            g_raw += disc * r
            g_shaped += disc * (r + f)
            disc *= gamma
            if end:
                ep = _log_episode(ep, n_ep, t_ep, g_raw, g_shaped, done, s0, s2)
                n_ep += 1
                s = sample_state(init_cum, rng)
                s0 = s
                phi_s = potential[s]
                t_ep = 0
                g_raw = 0.0
                g_shaped = 0.0
                disc = 1.0
            else:
                s = s2
                phi_s = phi_s2
        ei = _log_evaluation(ev, ei, stop, n_ep, model, gamma, q_p, time_limit, eval_episodes,
                             eval_rng, scratch, exact_eval)
    return q_p, q_b, ev, ep, n_ep


# --------------------------------------------------------------------------- Delayed Q
@njit(cache=True, nogil=True)
def run_delayed_q_kernel(ptr, cum, nxt, prob, rew, term, init_cum, initial, gamma, n_states,  # type: ignore[no-untyped-def]
                         n_actions, rng, eval_rng, total_steps, time_limit, boot_truncated,
                         mask_terminal, m, epsilon1, eval_every, eval_episodes, exact_eval):
    """A whole run of Delayed Q-learning (Strehl et al. 2006; SPEC §2.4).

    Greedy actions (random ties) on Q initialised at 1/(1-γ). A terminated step uses 0 for
    max Q(s') iff ``mask_terminal``; a truncated step bootstraps iff ``boot_truncated`` (the time
    limit lies outside the MDP).

    Returns:
        Like :func:`run_q_kernel` (q_active is the same table), then the counts of attempted and
        successful updates.
    """
    q = np.full((n_states, n_actions), 1.0 / (1.0 - gamma))
    u = np.zeros((n_states, n_actions))
    count = np.zeros((n_states, n_actions), np.int64)
    last_attempt = np.zeros((n_states, n_actions), np.int64)
    learn = np.ones((n_states, n_actions), np.bool_)
    t_star = 0
    attempts = 0
    successes = 0

    ev, ep, scratch = _new_logs(total_steps, eval_every, n_states, n_actions, nxt.shape[0])
    n_ep = 0
    n_eval = ev.shape[0]

    model = (ptr, cum, nxt, prob, rew, term, init_cum, initial)
    ei = _log_evaluation(ev, 0, 0, 0, model, gamma, q, time_limit, eval_episodes, eval_rng,
                         scratch, exact_eval)
    next_eval = eval_every

    # The episode start is written out here and at each episode end, in both kernels: the same
    # lines through an inlined helper returning the tuple made this kernel 25% slower (measured).
    s = sample_state(init_cum, rng)
    s0 = s
    t_ep = 0
    g_raw = 0.0
    disc = 1.0
    for t in range(total_steps):  # one flat loop: the per-evaluation blocks of run_q_kernel
        # made this kernel 2-3% slower (measured)
        a = greedy_action(q, s, rng)
        k = sample_entry(ptr, cum, s * n_actions + a, rng)
        s2 = nxt[k]
        r = rew[k]
        done = term[k]
        t_ep += 1
        trunc = (not done) and t_ep >= time_limit
        # one inlined copy of the update, not one per branch
        discount = 0.0 if (done and mask_terminal) or (trunc and not boot_truncated) else gamma
        outcome, t_star = delayed_q_update(q, u, count, last_attempt, learn, s, a, r, discount,
                                           s2, t + 1, t_star, m, epsilon1)
        if outcome >= 2 and outcome <= 4:
            attempts += 1
            if outcome == 2:
                successes += 1
        g_raw += disc * r
        disc *= gamma
        if done or trunc:
            ep = _log_episode(ep, n_ep, t_ep, g_raw, g_raw, done, s0, s2)
            n_ep += 1
            s = sample_state(init_cum, rng)
            s0 = s
            t_ep = 0
            g_raw = 0.0
            disc = 1.0
        else:
            s = s2
        if t + 1 == next_eval:
            ei = _log_evaluation(ev, ei, t + 1, n_ep, model, gamma, q, time_limit,
                                 eval_episodes, eval_rng, scratch, exact_eval)
            next_eval += eval_every
    if ei < n_eval:
        _log_evaluation(ev, ei, total_steps, n_ep, model, gamma, q, time_limit, eval_episodes,
                        eval_rng, scratch, exact_eval)
    return q, q, ev, ep, n_ep, attempts, successes


# --------------------------------------------------------------------------- Python front
def check_potential(potential: np.ndarray | Sequence[float] | None, n_states: int) -> np.ndarray:
    """Validate Φ over the states: shape (S,), finite; None gives zeros.

    Raises:
        AbshapeError: for a wrong shape or NaN/inf entries.

    Example:
        >>> check_potential(None, 3).tolist()
        [0.0, 0.0, 0.0]
        >>> check_potential([0.0, 1.0], 3)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: potential has shape (2,), expected (3,): one value per state
    """
    if potential is None:
        return np.zeros(n_states)
    try:
        phi = np.ascontiguousarray(np.asarray(potential, dtype=np.float64))
    except (TypeError, ValueError) as err:
        raise AbshapeError(f"potential must be an array of numbers: {err}") from err
    if phi.shape != (n_states,):
        raise AbshapeError(
            f"potential has shape {phi.shape}, expected ({n_states},): one value per state"
        )
    check_finite("potential", phi)
    return phi


def _check_seeds(seeds: Iterable[int] | int) -> list[int]:
    if isinstance(seeds, int | np.integer):
        raise AbshapeError(f"seeds is {seeds!r}; give a list of seeds, e.g. range({int(seeds)})")
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0:
            raise AbshapeError(f"seed {s!r} is not a non-negative integer")
        out.append(int(s))
    if not out:
        raise AbshapeError("seeds is empty; give at least one seed")
    return out


def _check_model(mdp: TabularMDP, config: TabularConfig, phi_given: bool) -> None:
    if not isinstance(mdp, TabularMDP):
        raise AbshapeError(f"mdp must be a TabularMDP, got {type(mdp).__name__}")
    if not isinstance(config, TabularConfig):
        raise AbshapeError(
            f"config must be a TabularConfig, got {type(config).__name__}; "
            "use TabularConfig.from_dict for dicts"
        )
    if config.algorithm == "delayed_q":
        if phi_given:
            raise AbshapeError("delayed_q does not use a potential; pass potential=None")
        if not mdp.gamma < 1.0:
            raise AbshapeError(
                f"delayed_q needs gamma < 1 (Q starts at 1/(1-gamma)); the MDP has {mdp.gamma}"
            )
        if mdp.nnz and (mdp.reward.min() < 0.0 or mdp.reward.max() > 1.0):
            raise AbshapeError(
                "delayed_q assumes rewards in [0, 1] (its optimistic start 1/(1-gamma)); "
                f"the MDP's rewards span [{mdp.reward.min()}, {mdp.reward.max()}]"
            )


def _run_one(arrays: ModelArrays, mdp: TabularMDP, config: TabularConfig, seed: int,
             phi: np.ndarray) -> RunResult:
    ptr, cum, nxt, prob, rew, term, init_cum, initial = arrays
    rng = seed_state(seed, 0)
    eval_rng = seed_state(seed, 1)
    S, A = mdp.n_states, mdp.n_actions
    t0 = time.perf_counter()
    if config.algorithm == "delayed_q":
        out = run_delayed_q_kernel(
            ptr, cum, nxt, prob, rew, term, init_cum, initial, mdp.gamma, S, A, rng, eval_rng,
            config.total_steps, config.time_limit, config.passive_bootstrap_on_truncation,
            config.delayed_mask_terminal, config.delayed_m, config.delayed_epsilon1,
            config.eval_every, config.eval_episodes, config.exact_eval)
    else:
        two = config.algorithm == "active_passive"
        boot_b = (config.active_bootstrap_on_truncation if two
                  else config.passive_bootstrap_on_truncation)
        out = run_q_kernel(
            ptr, cum, nxt, prob, rew, term, init_cum, initial, mdp.gamma, S, A, phi, two, rng,
            eval_rng, config.total_steps, config.time_limit, config.alpha_start,
            config.alpha_end, config.epsilon_start, config.epsilon_end, config.epsilon_steps,
            end_mode_code(config.end_mode), boot_b, config.passive_bootstrap_on_truncation,
            config.eval_every, config.eval_episodes, config.q_init, config.exact_eval)
    wall = time.perf_counter() - t0
    q_p, q_b, ev, ep_log, n_ep = out[:5]
    ep = ep_log[:int(n_ep)]
    return RunResult(
        seed=seed, config=config, algorithm=config.algorithm, q_passive=q_p,
        q_active=q_b if config.algorithm == "active_passive" else None,
        eval_step=ev[:, 0].astype(np.int64), eval_episode=ev[:, 1].astype(np.int64),
        eval_length=ev[:, 2].copy(), eval_return=ev[:, 3].copy(), eval_success=ev[:, 4].copy(),
        exact_return=ev[:, 5].copy(), exact_length=ev[:, 6].copy(),
        episode_length=ep[:, 0].astype(np.int64), episode_return=ep[:, 1].copy(),
        episode_shaped_return=ep[:, 2].copy(), episode_terminated=ep[:, 3] != 0.0,
        steps_per_s=config.total_steps / wall if wall > 0 else float("inf"), wall_s=wall,
        episode_start_state=ep[:, 4].astype(np.int64),
        episode_last_state=ep[:, 5].astype(np.int64),
    )


def train_tabular(mdp: TabularMDP, config: TabularConfig, seeds: Iterable[int],
                  potential: np.ndarray | Sequence[float] | None = None,
                  workers: int | None = None) -> list[RunResult]:
    """Train one learner on a tabular model, one compiled run per seed, seeds spread on threads.

    Args:
        mdp: the model to learn in (sampled by the kernel; γ is the model's).
        config: the learner (``config.algorithm``).
        seeds: one run per seed (non-negative integers).
        potential: Φ over the MDP's states, shape (S,) (None: zeros). Active-passive's active
            table learns r + F (Eq. 1); plain Q-learning with a potential is a single shaped
            table; Delayed Q takes none.
        workers: threads (default: all cores, at most ``len(seeds)``). Results do not depend on
            it: each seed's run is bit-identical whatever ``workers``.

    Returns:
        One :class:`RunResult` per seed, in the order of ``seeds``.

    Raises:
        AbshapeError: for a bad model, potential, seed list or worker count, before training.

    Example:
        A two-state chain: the passive table learns Q(0, 0) = 1, whatever the potential.

        >>> m = TabularMDP.from_transitions(
        ...     2, 1, [(0, 0, 1, 1.0, 1.0, True), (1, 0, 1, 1.0, 0.0, True)], initial=[1, 0],
        ...     gamma=0.9)
        >>> cfg = TabularConfig("active_passive", total_steps=200, time_limit=5, alpha_end=0.1)
        >>> [run] = train_tabular(m, cfg, seeds=[0], potential=[5.0, 0.0])
        >>> round(float(run.q_passive[0, 0]), 6), run.n_episodes, float(run.exact_length[-1])
        (1.0, 200, 1.0)
    """
    _check_model(mdp, config, potential is not None)
    seed_list = _check_seeds(seeds)
    phi = check_potential(potential, mdp.n_states)
    if workers is None:
        workers = available_cores()
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise AbshapeError(f"workers is {workers!r}; it must be an integer >= 1")
    workers = min(int(workers), len(seed_list))
    arrays = model_arrays(mdp)
    if workers == 1:
        return [_run_one(arrays, mdp, config, s, phi) for s in seed_list]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda s: _run_one(arrays, mdp, config, s, phi), seed_list))
