"""Numba kernels over the CSR layout of :class:`~abshape.mdp.tabular.TabularMDP`.

These are the single definition of the Bellman backups and of a policy's chain; the solvers and
the compiled training engine (which evaluates greedy policies exactly during training) both call
them. They live at module level with ``cache=True`` so that every process reuses the compiled
code from disk.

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
def chain_buffers(n_states, nnz):  # type: ignore[no-untyped-def]
    """Scratch of :func:`reachable_chain_into` for a model with ``nnz`` transition entries.

    ``local`` and ``slot`` start at -1 (read before written); the others are left
    uninitialised (``np.empty``): :func:`reachable_chain_into` writes every entry it (and
    :func:`pad_rows`, :func:`chain_horizon_into`) later reads, so a chain of n states touches
    only the pages it fills, not the whole model's (16M entries at 1e6 cells: 0.6 GB).

    Returns:
        ``(local, reach, slot, c_nxt, c_prob, c_rew, c_term, row, succ, weight, r_pi,
        level_end)`` in the order :func:`reachable_chain_into` takes them.
    """
    return (np.full(n_states, -1, np.int64), np.empty(n_states, np.int64),
            np.full(n_states, -1, np.int64), np.empty(nnz, np.int64), np.empty(nnz),
            np.empty(nnz), np.empty(nnz, np.bool_), np.empty(n_states + 1, np.int64),
            np.empty(nnz, np.int64), np.empty(nnz), np.empty(n_states),
            np.empty(n_states + 1, np.int64))


@njit(cache=True, nogil=True)
def reachable_chain_into(ptr, nxt, prob, rew, term, policy, initial, local, reach, slot, c_nxt,  # type: ignore[no-untyped-def]
                         c_prob, c_rew, c_term, row, succ, weight, r_pi, level_end):
    """The chain of a stochastic policy on the states reachable from the start, renumbered.

    Breadth-first from the support of ``initial`` (in state order) along the policy's
    non-terminating transitions: reachable state ``reach[i]`` becomes chain state i, its
    successors ``succ[row[i]:row[i + 1]]`` (chain numbers) with weights ``weight``, and
    ``r_pi[i]`` its expected reward, the input of :func:`chain_horizon_into`. Only these states
    influence the values at the start, so evaluating this chain gives the start's values of the
    whole model exactly. With every state in the support (as :func:`finite_horizon_evaluation`
    does) the chain is the whole model and keeps the states' numbers.

    Per state, entries with the same (s', reward, terminated) are merged first (summed weight
    Σ_a π(a|s) p_k): tied actions, every unvisited state early in training, share their
    successors, and zero-weight actions cost nothing.

    ``local`` (S, filled with -1) and ``slot`` (S, -1) are scratch, left as found; ``c_*`` hold
    one state's merged entries; :func:`chain_buffers` allocates all of them.

    ``level_end[d]`` receives the number of states at distance <= d from the start (BFS
    order: distances never decrease along ``reach``), for the pruned backward induction of
    :func:`chain_horizon_into`.

    Returns:
        (number of reachable states n, number of them in the initial support, number of
        distance levels).
    """
    n_states, n_actions = policy.shape
    n = 0
    for s in range(n_states):
        if initial[s] > 0.0:
            local[s] = n
            reach[n] = s
            n += 1
    n_init = n
    c_all = 0
    row[0] = 0
    i = 0
    n_levels = 0
    level_stop = n  # states 0..level_stop-1 are at distance <= n_levels
    while i < n:
        if i == level_stop:
            level_end[n_levels] = level_stop
            n_levels += 1
            level_stop = n
        s = reach[i]
        c = 0
        for a in range(n_actions):
            w = policy[s, a]
            if w == 0.0:
                continue
            sa = s * n_actions + a
            for k in range(ptr[sa], ptr[sa + 1]):
                s2 = nxt[k]
                j = slot[s2]
                if j >= 0 and c_rew[j] == rew[k] and c_term[j] == term[k]:
                    c_prob[j] += w * prob[k]
                else:
                    slot[s2] = c
                    c_nxt[c] = s2
                    c_prob[c] = w * prob[k]
                    c_rew[c] = rew[k]
                    c_term[c] = term[k]
                    c += 1
        acc = 0.0
        for j in range(c):
            s2 = c_nxt[j]
            slot[s2] = -1
            pk = c_prob[j]
            acc += pk * c_rew[j]
            if not c_term[j]:
                if local[s2] < 0:
                    local[s2] = n
                    reach[n] = s2
                    n += 1
                weight[c_all] = pk
                succ[c_all] = local[s2]
                c_all += 1
        r_pi[i] = acc
        i += 1
        row[i] = c_all
    level_end[n_levels] = n
    n_levels += 1
    for i in range(n):
        local[reach[i]] = -1
    return n, n_init, n_levels


@njit(cache=True, nogil=True)
def whole_chain_is_four(ptr, nxt, prob, rew, term, policy, local, reach, slot, c_nxt, c_prob,  # type: ignore[no-untyped-def]
                        c_rew, c_term, row, succ, weight, r_pi, level_end):
    """Whether :func:`finite_horizon_evaluation` sums ``policy``'s chain on the 4-entry path.

    The path of :func:`chain_horizon_into` for rows padded to 4 (:func:`pad_rows`). It
    builds the whole model's chain (every state a start), as that function does, in the
    buffers of :func:`chain_buffers` (overwritten), and applies :func:`pad_rows`' rule: rows of
    at most 4 entries, padded where 4 per state fit the buffers. A chain on fewer states
    (:func:`reachable_chain_into` from the start) with ``allow_four`` set to this sums its
    start states' values as the whole chain does, bit for bit.
    """
    n_states = policy.shape[0]
    n, _, _ = reachable_chain_into(ptr, nxt, prob, rew, term, policy, np.ones(n_states), local,
                                   reach, slot, c_nxt, c_prob, c_rew, c_term, row, succ, weight,
                                   r_pi, level_end)
    exactly_four = True
    for s in range(n):
        d = row[s + 1] - row[s]
        if d > 4:
            return False
        exactly_four = exactly_four and d == 4
    return exactly_four or 4 * n <= succ.shape[0]


@njit(cache=True, nogil=True)
def pad_rows(row, succ, weight, n):  # type: ignore[no-untyped-def]
    """Pad the first ``n`` rows of a chain in place to one length D (weight 0, own successor).

    A fixed trip count keeps the inner loop of :func:`chain_horizon_into` predictable, and rows
    of 4 (D <= 4 is padded to 4; grids have 3.8 entries per state on average) take its unrolled
    path; the added zero terms leave every sum bit-identical. Skipped where padding would add
    more than ``nnz + 4 n`` entries or overflow the buffers.
    """
    nnz = row[n]
    deg = 0
    for s in range(n):
        deg = max(deg, row[s + 1] - row[s])
    if deg <= 4:
        deg = 4  # the unrolled 4-entry path of chain_horizon_into
    if deg * n == nnz or deg * n > 2 * nnz + 4 * n or deg * n > succ.shape[0]:
        return
    end = nnz
    for s in range(n - 1, -1, -1):
        start = row[s]
        dst = s * deg
        length = end - start
        for i in range(length - 1, -1, -1):  # dst >= start: copy from the top down
            succ[dst + i] = succ[start + i]
            weight[dst + i] = weight[start + i]
        for i in range(length, deg):
            succ[dst + i] = s
            weight[dst + i] = 0.0
        row[s + 1] = dst + deg
        end = start


@njit(cache=True, nogil=True)
def _chain_horizon4(succ, weight, r_pi, gamma, horizon, cur, new, level_end):  # type: ignore[no-untyped-def]
    """:func:`chain_horizon_into` for chains whose rows all hold exactly 4 entries.

    The same sums without the inner loop, and added pairwise, (w0 c0 + w1 c1) + (w2 c2 + w3 c3),
    which halves the chain of dependent additions; the buffers are read as flat arrays with
    unsigned indices, which leaves the loop without sign fix-ups and stride multiplies (49 to 45
    µs per 100 steps on 8-rooms' chain). A function of its own: inside
    :func:`chain_horizon_into` the same loop ran 1.4x slower (measured), and adding in turn
    1.4x slower again. Rows with fewer than four real entries (the rest padded with zeros) get
    the same bits as the general loop; full rows may differ from it in rounding.
    """
    last_level = level_end.shape[0] - 1
    one = np.uint64(1)
    for t in range(horizon - 1, -1, -1):
        m = level_end[t] if t < last_level else level_end[last_level]
        c = cur.reshape(-1)  # flat (J, L) pairs, unsigned indices: no sign or stride fix-ups
        o = new.reshape(-1)
        changed = False
        for s in range(m):
            i = 4 * s
            w0 = weight[i]
            w1 = weight[i + 1]
            w2 = weight[i + 2]
            w3 = weight[i + 3]
            x0 = np.uint64(2 * succ[i])
            x1 = np.uint64(2 * succ[i + 1])
            x2 = np.uint64(2 * succ[i + 2])
            x3 = np.uint64(2 * succ[i + 3])
            j = (w0 * c[x0] + w1 * c[x1]) + (w2 * c[x2] + w3 * c[x3])
            ln = (w0 * c[x0 + one] + w1 * c[x1 + one]) + (w2 * c[x2 + one] + w3 * c[x3 + one])
            y = np.uint64(2 * s)
            jv = r_pi[s] + gamma * j
            lv = 1.0 + ln
            changed |= (jv != c[y]) | (lv != c[y + one])
            o[y] = jv
            o[y + one] = lv
        cur, new = new, cur
        if not changed:  # a bitwise fixed point: every later step repeats it
            break
    return cur


@njit(cache=True, nogil=True)
def chain_horizon_into(row, succ, weight, r_pi, n_states, gamma, horizon, cur, new, level_end,  # type: ignore[no-untyped-def]
                       allow_four=True):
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
    may be padded with zero weights (:func:`pad_rows` makes them one length, so the inner loop's
    trip count is predictable): adding 0.0 leaves every sum bit-identical.

    ``level_end`` limits the work to what the values at the chain's first states need:
    backward step t (computing J_t) updates only states ``0..level_end[min(t, len - 1)] - 1``.
    With the states in breadth-first order from the start and ``level_end[d]`` the number of
    states at distance <= d, J_0 of the start states is exact (a state at distance d <= t
    reads successors at distance <= d + 1, updated at step t + 1) and the early backward steps
    skip the states the start cannot reach in time. ``level_end = [n_states]`` updates all.

    Early stop at a bitwise fixed point: when a backward step leaves every state it updates
    exactly as the step before left it (J_t = J_{t+1} and L_t = L_{t+1} on the states
    ``0..m-1`` of step t), every later step computes the same numbers from the same inputs (the
    states of step t - 1 read only successors among those ``m``), so the loop stops there and
    the result is bit-identical to running all ``horizon`` steps. The test is ``!=`` on floats:
    no computed value is -0.0 (a sum r_π + γ Σ ... whose first term, a running sum from +0.0, is
    never -0.0, and 1 + Σ ...), so equal values are equal bits, and a NaN never stops it. A
    policy whose chain reaches its goal soon from everywhere stops after about its longest
    episode plus the steps its values need to settle to the last bit (γ^k below 2^-53 of them);
    one that loops (L_t grows by 1 per step) runs all ``horizon`` steps, as before.

    ``allow_four`` False keeps a chain of 4-entry rows on the general loop, whose sums are
    those of a chain that has longer rows (:func:`whole_chain_is_four`).

    Returns:
        The buffer holding (J_0, L_0) in its columns 0 and 1 (``cur`` or ``new`` depending on
        the parity of the number of steps run), valid on its first ``n_states`` rows for a
        single level (else on the start states).
    """
    for s in range(n_states):
        cur[s, 0] = 0.0
        cur[s, 1] = 0.0
    four = allow_four and row[0] == 0
    for s in range(n_states if four else 0):
        if row[s + 1] != 4 * (s + 1):
            four = False
            break
    last_level = level_end.shape[0] - 1
    if four:  # grids, padded by pad_rows
        return _chain_horizon4(succ, weight, r_pi, gamma, horizon, cur, new, level_end)
    for t in range(horizon - 1, -1, -1):
        m = level_end[t] if t < last_level else level_end[last_level]
        changed = False
        for s in range(m):
            j = 0.0
            ln = 0.0
            for i in range(row[s], row[s + 1]):
                w = weight[i]
                x = succ[i]
                j += w * cur[x, 0]
                ln += w * cur[x, 1]
            jv = r_pi[s] + gamma * j
            lv = 1.0 + ln
            changed |= (jv != cur[s, 0]) | (lv != cur[s, 1])
            new[s, 0] = jv
            new[s, 1] = lv
        cur, new = new, cur
        if not changed:  # a bitwise fixed point: every later step repeats it
            break
    return cur


@njit(cache=True, nogil=True)
def finite_horizon_evaluation(ptr, nxt, prob, rew, term, gamma, policy, horizon):  # type: ignore[no-untyped-def]
    """Exact value and expected length of a stochastic policy over ``horizon`` steps.

    Backward induction on the absorbing chain (:func:`chain_horizon_into`): with
    J_H = L_H = 0,

        J_t(s) = Σ_a π(a|s) Σ_k p_k (r_k + γ (1 - term_k) J_{t+1}(s'_k))
        L_t(s) = 1 + Σ_a π(a|s) Σ_k p_k (1 - term_k) L_{t+1}(s'_k)

    so ``J_0`` is the expected discounted return of an episode truncated at ``horizon`` steps and
    ``L_0(s) = E[min(τ, horizon)]``, τ the termination time. The policy's chain is the one the
    training engine evaluates (:func:`reachable_chain_into`), built once with every state as a
    start, so its states keep their numbers and every state gets its values.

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
    n_states = policy.shape[0]
    (local, reach, slot, c_nxt, c_prob, c_rew, c_term, row, succ, weight, r_pi,
     level_end) = chain_buffers(n_states, nxt.shape[0])
    n, _, n_levels = reachable_chain_into(ptr, nxt, prob, rew, term, policy,
                                          np.ones(n_states), local, reach, slot, c_nxt, c_prob,
                                          c_rew, c_term, row, succ, weight, r_pi, level_end)
    pad_rows(row, succ, weight, n)
    out = chain_horizon_into(row, succ, weight, r_pi, n, gamma, horizon, np.empty((n, 2)),
                             np.empty((n, 2)), level_end[:n_levels])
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
