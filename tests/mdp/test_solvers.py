"""Solvers against closed forms and against each other."""

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.mdp import (
    TabularMDP,
    expected_steps,
    finite_horizon_evaluation,
    greedy_policy,
    policy_evaluation,
    q_from_values,
    value_iteration,
)


def chain(n: int, gamma: float, slip: float = 0.0) -> TabularMDP:
    """States 0..n; action 0 moves right (slips back to stay w.p. slip), action 1 stays.

    Entering n gives reward 1 and terminates.
    """
    rows = []
    for s in range(n):
        nxt = s + 1
        term = nxt == n
        if slip > 0:
            rows.append((s, 0, s, slip, 0.0, False))
        rows.append((s, 0, nxt, 1.0 - slip, 1.0 if term else 0.0, term))
        rows.append((s, 1, s, 1.0, 0.0, False))
    rows += [(n, 0, n, 1.0, 0.0, True), (n, 1, n, 1.0, 0.0, True)]
    init = np.zeros(n + 1)
    init[0] = 1.0
    return TabularMDP.from_transitions(n + 1, 2, rows, init, gamma)


@pytest.mark.parametrize("method", ["gauss_seidel", "jacobi"])
def test_chain_closed_form(method):
    n, g = 6, 0.9
    sol = value_iteration(chain(n, g), tol=1e-12, method=method)
    # V*(s) = γ^(n-1-s) for s < n, 0 at the goal
    expected = np.array([g ** (n - 1 - s) for s in range(n)] + [0.0])
    np.testing.assert_allclose(sol.values, expected, atol=1e-10)
    assert (sol.policy[:n] == 0).all()


def test_slippery_chain_closed_form():
    # Each move succeeds w.p. q: V(s) = (q γ / (1 - (1-q) γ))^(n-s) / γ, from the one-step
    # geometric equation V(s) = q (r + γ V(s+1)) + (1-q) γ V(s).
    n, g, slip = 4, 0.95, 0.3
    q = 1 - slip
    k = q * g / (1 - slip * g)
    sol = value_iteration(chain(n, g, slip), tol=1e-13)
    expected = [k ** (n - s) / g for s in range(n)] + [0.0]
    np.testing.assert_allclose(sol.values, expected, atol=1e-10)
    steps = expected_steps(chain(n, g, slip), sol.policy)
    np.testing.assert_allclose(steps[:n], [(n - s) / q for s in range(n)])


def test_two_state_mdp_closed_form():
    # State 0: action 0 stays with reward 1; action 1 goes to 1 with reward 0.
    # State 1: action 0 stays with reward 2; action 1 goes to 0 with reward 0.
    g = 0.8
    rows = [(0, 0, 0, 1.0, 1.0, False), (0, 1, 1, 1.0, 0.0, False),
            (1, 0, 1, 1.0, 2.0, False), (1, 1, 0, 1.0, 0.0, False)]
    m = TabularMDP.from_transitions(2, 2, rows, [1, 0], g)
    sol = value_iteration(m, tol=1e-13)
    v1 = 2 / (1 - g)
    np.testing.assert_allclose(sol.values, [max(1 / (1 - g), g * v1), v1], atol=1e-9)
    assert sol.policy.tolist() == [1, 0]


def random_mdp(seed: int, S: int = 8, A: int = 3, gamma: float = 0.9) -> TabularMDP:
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    R = rng.random((S, A, S))
    term = rng.random(S) < 0.2
    return TabularMDP.from_dense(P, R, term, np.full(S, 1 / S), gamma)


@pytest.mark.parametrize("seed", range(5))
def test_policy_evaluation_of_greedy_policy_equals_vi_values(seed):
    m = random_mdp(seed)
    sol = value_iteration(m, tol=1e-13)
    np.testing.assert_allclose(policy_evaluation(m, sol.policy), sol.values, atol=1e-9)
    # Bellman residual is tiny and VI's Q is consistent with its V
    np.testing.assert_allclose(sol.q_values.max(axis=1), sol.values, atol=1e-9)
    np.testing.assert_allclose(q_from_values(m, sol.values), sol.q_values)


@pytest.mark.parametrize("seed", range(3))
def test_stochastic_policy_evaluation_matches_dense_linear_algebra(seed):
    m = random_mdp(seed)
    rng = np.random.default_rng(100 + seed)
    pi = rng.random((m.n_states, m.n_actions))
    pi /= pi.sum(axis=1, keepdims=True)
    P = m.dense_transitions()
    term_into = np.zeros_like(P, dtype=bool)
    for sa in range(m.n_states * m.n_actions):
        for k in range(m.ptr[sa], m.ptr[sa + 1]):
            term_into[sa // m.n_actions, sa % m.n_actions, m.next_state[k]] = m.terminated[k]
    P_cont = np.einsum("sa,sat->st", pi, np.where(term_into, 0.0, P))
    r = np.einsum("sa,sa->s", pi, m.expected_reward())
    v = np.linalg.solve(np.eye(m.n_states) - m.gamma * P_cont, r)
    np.testing.assert_allclose(policy_evaluation(m, pi), v, atol=1e-10)
    # finite horizon converges to the infinite-horizon value as H grows
    ret, _ = finite_horizon_evaluation(m, pi, 400)
    np.testing.assert_allclose(ret, v, atol=1e-9)


def _dense_finite_horizon(m: TabularMDP, pi: np.ndarray, horizon: int):
    """J_0 and L_0 by backward induction on dense matrices: the independent reference."""
    P = np.zeros((m.n_states, m.n_actions, m.n_states))  # non-terminating mass only
    for sa in range(m.n_states * m.n_actions):
        for k in range(m.ptr[sa], m.ptr[sa + 1]):
            if not m.terminated[k]:
                P[sa // m.n_actions, sa % m.n_actions, m.next_state[k]] += m.prob[k]
    P_pi = np.einsum("sa,sat->st", pi, P)
    r_pi = np.einsum("sa,sa->s", pi, m.expected_reward())
    J = np.zeros(m.n_states)
    L = np.zeros(m.n_states)
    for _ in range(horizon):
        J, L = r_pi + m.gamma * P_pi @ J, 1.0 + P_pi @ L
    return J, L


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("ties", [False, True])
def test_finite_horizon_matches_dense_backward_induction(seed, ties):
    # random models (long rows: the general loop) and a slippery grid (rows of at most four
    # entries: the unrolled path), policies deterministic or uniform over random ties
    from abshape.envs.grid import grid_mdp
    from abshape.envs.maps import load_map

    rng = np.random.default_rng(seed)
    for m in (random_mdp(seed), grid_mdp(load_map("rooms4"), 0.2, 0.95)):
        q = rng.integers(0, 2 if ties else 10**6, size=(m.n_states, m.n_actions)).astype(float)
        pi = greedy_policy(q)
        for horizon in (1, 7, 60):
            ret, length = finite_horizon_evaluation(m, pi, horizon)
            want_ret, want_len = _dense_finite_horizon(m, pi, horizon)
            np.testing.assert_allclose(ret, want_ret, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(length, want_len, rtol=1e-12, atol=1e-12)


def test_expected_steps_infinite_when_termination_not_certain():
    m = chain(3, 0.9)
    stay = np.ones(4, dtype=np.int64)  # action 1: stay forever
    steps = expected_steps(m, stay)
    assert np.isinf(steps[:3]).all()
    assert steps[3] == 1.0  # from the goal, the self-loop terminates at once
    move = np.zeros(4, dtype=np.int64)
    np.testing.assert_allclose(expected_steps(m, move), [3, 2, 1, 1])
    # with a time limit: E[min(τ, T)]
    np.testing.assert_allclose(expected_steps(m, move, time_limit=2), [2, 2, 1, 1])
    np.testing.assert_allclose(expected_steps(m, stay, time_limit=5)[:3], [5, 5, 5])


def test_expected_steps_with_time_limit_geometric():
    # terminate w.p. q each step: E[min(τ, T)] = (1 - (1-q)^T) / q
    q, T = 0.3, 7
    m = TabularMDP.from_transitions(
        2, 1, [(0, 0, 0, 1 - q, 0.0, False), (0, 0, 1, q, 1.0, True), (1, 0, 1, 1.0, 0.0, True)],
        [1, 0], 1.0)
    pol = np.zeros(2, dtype=np.int64)
    assert expected_steps(m, pol, T)[0] == pytest.approx((1 - (1 - q) ** T) / q)
    ret, _ = finite_horizon_evaluation(m, pol, T)
    assert ret[0] == pytest.approx(1 - (1 - q) ** T)  # P(goal within T), γ = 1


def test_greedy_policy_ties_are_uniform():
    pi = greedy_policy(np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 3.0, 3.0, 2.0]]))
    np.testing.assert_allclose(pi, [[0.25] * 4, [0, 0.5, 0.5, 0]])


def test_gamma_one_needs_proper_policy():
    m = chain(2, 1.0)
    stay = np.ones(3, dtype=np.int64)
    with pytest.raises(AbshapeError, match="never terminates"):
        policy_evaluation(m, stay)
    np.testing.assert_allclose(policy_evaluation(m, np.zeros(3, dtype=np.int64)), [1, 1, 0])


def test_bad_policy_and_tolerance_rejected():
    m = chain(2, 0.9)
    with pytest.raises(AbshapeError):
        policy_evaluation(m, np.array([0, 0]))
    with pytest.raises(AbshapeError):
        policy_evaluation(m, np.array([0, 5, 0]))
    with pytest.raises(AbshapeError):
        policy_evaluation(m, np.full((3, 2), 0.7))
    with pytest.raises(AbshapeError):
        value_iteration(m, tol=0.0)
    with pytest.raises(AbshapeError):
        value_iteration(m, method="newton")  # type: ignore[arg-type]
