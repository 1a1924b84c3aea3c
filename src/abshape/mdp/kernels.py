"""Numba kernels over the CSR layout of :class:`~abshape.mdp.tabular.TabularMDP`.

These are the single definition of the Bellman backups; the solvers and the compiled training
engine (which evaluates greedy policies exactly during training) both call them. They live at
module level with ``cache=True`` so that every process reuses the compiled code from disk.

Array names follow the model: ``ptr`` (pair offsets), ``nxt`` (next states), ``prob``, ``rew``,
``term`` (the transition terminates inside the MDP, so its successor is not bootstrapped).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def q_backup(ptr, nxt, prob, rew, term, gamma, values, out_q):  # type: ignore[no-untyped-def]
    """Q(s, a) = Σ_k p_k (r_k + γ (1 - term_k) V(s'_k)), written into flat ``out_q[sa]``."""
    n_pairs = ptr.shape[0] - 1
    for sa in range(n_pairs):
        acc = 0.0
        for k in range(ptr[sa], ptr[sa + 1]):
            boot = 0.0 if term[k] else values[nxt[k]]
            acc += prob[k] * (rew[k] + gamma * boot)
        out_q[sa] = acc


@njit(cache=True, nogil=True, inline="always")
def _best_q(ptr, nxt, prob, rew, term, gamma, n_actions, values, s):  # type: ignore[no-untyped-def]
    """max_a Q(s, a) under ``values`` (the Bellman optimality backup of one state)."""
    best = -np.inf
    for a in range(n_actions):
        sa = s * n_actions + a
        acc = 0.0
        for k in range(ptr[sa], ptr[sa + 1]):
            boot = 0.0 if term[k] else values[nxt[k]]
            acc += prob[k] * (rew[k] + gamma * boot)
        if acc > best:
            best = acc
    return best


@njit(cache=True, nogil=True)
def vi_sweep_jacobi(ptr, nxt, prob, rew, term, gamma, n_actions, values, new_values):  # type: ignore[no-untyped-def]
    """One synchronous Bellman optimality backup; returns max |ΔV|."""
    delta = 0.0
    for s in range(values.shape[0]):
        best = _best_q(ptr, nxt, prob, rew, term, gamma, n_actions, values, s)
        delta = max(delta, abs(best - values[s]))
        new_values[s] = best
    return delta


@njit(cache=True, nogil=True)
def vi_sweep_gauss_seidel(ptr, nxt, prob, rew, term, gamma, n_actions, values, forward):  # type: ignore[no-untyped-def]
    """One in-place (Gauss-Seidel) Bellman optimality sweep; returns max |ΔV|.

    Alternating ``forward`` between sweeps propagates values both ways along state indices,
    which on grids cuts the number of sweeps by orders of magnitude.
    """
    n_states = values.shape[0]
    delta = 0.0
    for i in range(n_states):
        s = i if forward else n_states - 1 - i
        best = _best_q(ptr, nxt, prob, rew, term, gamma, n_actions, values, s)
        delta = max(delta, abs(best - values[s]))
        values[s] = best
    return delta


@njit(cache=True, nogil=True)
def chain_horizon_into(row, succ, weight, r_pi, n_states, gamma, horizon, cur, new, level_end):  # type: ignore[no-untyped-def]
    """Backward induction over ``horizon`` steps on a policy's chain, in the given buffers.

    The one definition of the finite-horizon backup used by :func:`finite_horizon_evaluation`
    and by the training engine (which runs it on the states reachable from the start only).
    States ``0..n_states-1`` of the chain: state s's non-terminating successors are
    ``succ[row[s]:row[s + 1]]`` with weights π(a|s) p_k (``weight``), ``r_pi[s]`` its expected
    reward. With J_H = L_H = 0,

        J_t(s) = r_π(s) + γ Σ_i w_i J_{t+1}(succ_i)
        L_t(s) = 1 + Σ_i w_i L_{t+1}(succ_i)

    ``cur`` and ``new`` are (at least ``n_states``, 2) buffers, overwritten: J and L of a state
    side by side, so each successor costs one cache line, not two (measured 1.3x faster). Rows
    may be padded with zero weights (the engine pads them to one length, so the inner loop's
    trip count is predictable): adding 0.0 leaves every sum bit-identical.

    ``level_end`` limits the work to what the values at the chain's first states need:
    backward step t (computing J_t) updates only states ``0..level_end[min(t, len - 1)] - 1``.
    With the states in breadth-first order from the start and ``level_end[d]`` the number of
    states at distance <= d, J_0 of the start states is exact (a state at distance d <= t
    reads successors at distance <= d + 1, updated at step t + 1) and the early backward steps
    skip the states the start cannot reach in time. ``level_end = [n_states]`` updates all.

    Returns:
        The buffer holding (J_0, L_0) in its columns 0 and 1 (``cur`` or ``new`` depending on
        the parity of ``horizon``), valid on its first ``n_states`` rows for a single level
        (else on the start states).
    """
    for s in range(n_states):
        cur[s, 0] = 0.0
        cur[s, 1] = 0.0
    four = row[0] == 0
    for s in range(n_states):
        if row[s + 1] != 4 * (s + 1):
            four = False
            break
    last_level = level_end.shape[0] - 1
    if four:
        # Every row holds exactly 4 entries (grids, padded by the engine): the same sums
        # without the inner loop, which measured 2.3x faster. Starting from the first product
        # instead of 0.0 + it changes no bits: the only difference would be the sign of a zero,
        # and r_π(s) + γ·(-0.0) equals r_π(s) + γ·0.0.
        for t in range(horizon - 1, -1, -1):
            m = level_end[t] if t < last_level else level_end[last_level]
            for s in range(m):
                i = 4 * s
                w0 = weight[i]
                w1 = weight[i + 1]
                w2 = weight[i + 2]
                w3 = weight[i + 3]
                x0 = succ[i]
                x1 = succ[i + 1]
                x2 = succ[i + 2]
                x3 = succ[i + 3]
                j = w0 * cur[x0, 0]
                j += w1 * cur[x1, 0]
                j += w2 * cur[x2, 0]
                j += w3 * cur[x3, 0]
                ln = w0 * cur[x0, 1]
                ln += w1 * cur[x1, 1]
                ln += w2 * cur[x2, 1]
                ln += w3 * cur[x3, 1]
                new[s, 0] = r_pi[s] + gamma * j
                new[s, 1] = 1.0 + ln
            cur, new = new, cur
        return cur
    for t in range(horizon - 1, -1, -1):
        m = level_end[t] if t < last_level else level_end[last_level]
        for s in range(m):
            j = 0.0
            ln = 0.0
            for i in range(row[s], row[s + 1]):
                w = weight[i]
                x = succ[i]
                j += w * cur[x, 0]
                ln += w * cur[x, 1]
            new[s, 0] = r_pi[s] + gamma * j
            new[s, 1] = 1.0 + ln
        cur, new = new, cur
    return cur


@njit(cache=True, nogil=True)
def finite_horizon_evaluation(ptr, nxt, prob, rew, term, gamma, policy, horizon):  # type: ignore[no-untyped-def]
    """Exact value and expected length of a stochastic policy over ``horizon`` steps.

    Backward induction on the absorbing chain (:func:`chain_horizon_into`): with
    J_H = L_H = 0,

        J_t(s) = Σ_a π(a|s) Σ_k p_k (r_k + γ (1 - term_k) J_{t+1}(s'_k))
        L_t(s) = 1 + Σ_a π(a|s) Σ_k p_k (1 - term_k) L_{t+1}(s'_k)

    so ``J_0`` is the expected discounted return of an episode truncated at ``horizon`` steps and
    ``L_0(s) = E[min(τ, horizon)]``, τ the termination time. The policy's chain (r_π and the
    non-terminating entries weighted by π(a|s) p_k) is built once, so each of the ``horizon``
    backward steps is two branch-free multiply-adds per entry.

    Args:
        ptr: pair offsets of the model.
        nxt: next state of each transition.
        prob: probability of each transition.
        rew: reward of each transition.
        term: whether each transition terminates.
        gamma: discount γ.
        policy: (S, A) array of action probabilities.
        horizon: the time limit H (number of steps).

    Returns:
        (J_0, L_0), each of shape (S,).
    """
    n_states, n_actions = policy.shape
    count = 0
    for s in range(n_states):
        for a in range(n_actions):
            if policy[s, a] != 0.0:
                sa = s * n_actions + a
                count += ptr[sa + 1] - ptr[sa]
    row = np.zeros(n_states + 1, np.int64)
    weight = np.empty(count)
    succ = np.empty(count, np.int64)
    r_pi = np.zeros(n_states)
    c = 0
    for s in range(n_states):
        for a in range(n_actions):
            w = policy[s, a]
            if w == 0.0:
                continue
            sa = s * n_actions + a
            for k in range(ptr[sa], ptr[sa + 1]):
                pk = w * prob[k]
                r_pi[s] += pk * rew[k]
                if not term[k]:
                    weight[c] = pk
                    succ[c] = nxt[k]
                    c += 1
        row[s + 1] = c
    out = chain_horizon_into(row, succ, weight, r_pi, n_states, gamma, horizon,
                             np.empty((n_states, 2)), np.empty((n_states, 2)),
                             np.full(1, n_states, np.int64))
    return out[:, 0].copy(), out[:, 1].copy()


@njit(cache=True, nogil=True)
def greedy_policy_into(q, tol, out):  # type: ignore[no-untyped-def]
    """Uniform distribution over the actions within ``tol`` of max_a Q(s, a), per state."""
    n_states, n_actions = q.shape
    for s in range(n_states):
        best = -np.inf
        for a in range(n_actions):
            if q[s, a] > best:
                best = q[s, a]
        count = 0
        for a in range(n_actions):
            if q[s, a] >= best - tol:
                count += 1
        for a in range(n_actions):
            out[s, a] = 1.0 / count if q[s, a] >= best - tol else 0.0
