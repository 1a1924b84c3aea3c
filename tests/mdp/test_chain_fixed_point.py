"""The backward induction's early stop at a bitwise fixed point (mdp.kernels.chain_horizon_into).

Expectation: a plain-Python backward induction over every state and all ``horizon`` steps, with
the kernel's additions in the kernel's order (IEEE doubles either way), so equal means equal bits.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from abshape.mdp import TabularMDP
from abshape.mdp.kernels import (
    chain_buffers,
    chain_horizon_into,
    finite_horizon_evaluation,
    pad_rows,
    reachable_chain_into,
)


def _random_mdp(rng, n_states, n_actions, max_entries, p_end):
    """Random transitions; each pair ends (terminates) with probability ``p_end``."""
    rows = []
    for s in range(n_states):
        for a in range(n_actions):
            k = int(rng.integers(1, max_entries + 1))
            nxt = rng.choice(n_states, size=k, replace=False)
            w = rng.random(k) + 0.1
            w = (1.0 - p_end) * w / w.sum()
            for s2, p in zip(nxt, w, strict=True):
                rows.append((s, a, int(s2), float(p), float(rng.choice([0.0, 0.0, -0.5, 1.0])),
                             False))
            if p_end > 0:
                rows.append((s, a, 0, p_end, 1.0, True))
    init = np.zeros(n_states)
    init[int(rng.integers(n_states))] = 1.0
    return TabularMDP.from_transitions(n_states, n_actions, rows, initial=init, gamma=0.95)


def _chain(mdp, policy, initial):
    ptr, nxt, prob, rew, term = mdp.kernel_arrays()
    bufs = chain_buffers(mdp.n_states, nxt.shape[0])
    n, n_init, n_levels = reachable_chain_into(ptr, nxt, prob, rew, term, policy, initial,
                                               *bufs)
    row, succ, weight, r_pi, level_end = bufs[7], bufs[8], bufs[9], bufs[10], bufs[11]
    pad_rows(row, succ, weight, n)
    return row, succ, weight, r_pi, n, n_init, level_end[:n_levels].copy()


def _reference(row, succ, weight, r_pi, n, gamma, horizon):
    """All states, all steps, no stop; rows of exactly 4 summed pairwise as the kernel does."""
    four = all(row[s + 1] - row[s] == 4 for s in range(n)) and row[0] == 0
    cur = [(0.0, 0.0)] * n
    for _ in range(horizon):
        new = []
        for s in range(n):
            lo, hi = int(row[s]), int(row[s + 1])
            w = [float(weight[i]) for i in range(lo, hi)]
            c = [cur[int(succ[i])] for i in range(lo, hi)]
            if four:
                j = (w[0] * c[0][0] + w[1] * c[1][0]) + (w[2] * c[2][0] + w[3] * c[3][0])
                ln = (w[0] * c[0][1] + w[1] * c[1][1]) + (w[2] * c[2][1] + w[3] * c[3][1])
            else:
                j = ln = 0.0
                for wi, ci in zip(w, c, strict=True):
                    j += wi * ci[0]
                    ln += wi * ci[1]
            new.append((float(r_pi[s]) + gamma * j, 1.0 + ln))
        cur = new
    return np.array(cur)


@pytest.mark.parametrize("max_entries", [3, 6])  # rows padded to 4 (unrolled path), general
@pytest.mark.parametrize("p_end", [0.3, 0.0])    # a fixed point soon; lengths that never settle
def test_early_stop_is_bit_identical_to_every_step(max_entries, p_end):
    rng = np.random.default_rng(max_entries * 10 + int(p_end * 10))
    mdp = _random_mdp(rng, 30, 2, max_entries, p_end)
    policy = rng.random((30, 2))
    policy[rng.random((30, 2)) < 0.3] = 0.0
    policy[:, 0] += 1e-3
    policy /= policy.sum(axis=1, keepdims=True)
    horizon = 200
    row, succ, weight, r_pi, n, n_init, level_end = _chain(mdp, policy, mdp.initial)
    assert len(level_end) > 1  # the pruned steps are exercised too
    ref = _reference(row, succ, weight, r_pi, n, mdp.gamma, horizon)
    out = chain_horizon_into(row, succ, weight, r_pi, n, mdp.gamma, horizon, np.empty((n, 2)),
                             np.empty((n, 2)), level_end)
    assert np.array_equal(out[:n_init], ref[:n_init])
    # every state as a start: one level, every row valid
    j, ln = finite_horizon_evaluation(*mdp.kernel_arrays(), mdp.gamma, policy, horizon)
    row, succ, weight, r_pi, n, _, _ = _chain(mdp, policy, np.ones(30))
    ref = _reference(row, succ, weight, r_pi, n, mdp.gamma, horizon)
    assert np.array_equal(j, ref[:, 0]) and np.array_equal(ln, ref[:, 1])
    if p_end == 0.0:  # never terminates: E[min(τ, H)] = H (to rounding), every step was run
        assert ln == pytest.approx(np.full(30, float(horizon)), rel=1e-12)


def test_a_fixed_point_ends_the_backward_induction_early():
    """Episodes end with probability 0.3 per step: the values settle to the last bit within a
    few hundred steps, so a horizon of 1e9 steps (minutes of work without the stop) returns at
    once, with the bits of horizon 400 and of the reference."""
    rng = np.random.default_rng(7)
    mdp = _random_mdp(rng, 40, 2, 3, 0.3)
    policy = np.full((40, 2), 0.5)
    row, succ, weight, r_pi, n, n_init, level_end = _chain(mdp, policy, mdp.initial)
    ref = _reference(row, succ, weight, r_pi, n, mdp.gamma, 400)
    t = time.perf_counter()
    out = chain_horizon_into(row, succ, weight, r_pi, n, mdp.gamma, 10**9, np.empty((n, 2)),
                             np.empty((n, 2)), level_end)
    assert time.perf_counter() - t < 5.0
    assert np.array_equal(out[:n_init], ref[:n_init])
    j, ln = finite_horizon_evaluation(*mdp.kernel_arrays(), mdp.gamma, policy, 10**9)
    j4, ln4 = finite_horizon_evaluation(*mdp.kernel_arrays(), mdp.gamma, policy, 400)
    assert np.array_equal(j, j4) and np.array_equal(ln, ln4)
    assert ln.max() < 1 / 0.3 + 1e-9  # E[τ] of a geometric end, at most 1/0.3
