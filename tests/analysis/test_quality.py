"""Hand-worked MDPs for δ (Def. 3), ε (Assumption 5), Theorem 1's bound and the value loss."""

from __future__ import annotations

import numpy as np
import pytest

from abshape.analysis import (
    abstract_value_approximation,
    aligned_greedy,
    analyze,
    biased_horizon_policies,
    biased_mdp,
    exit_deviation,
    exit_probabilities,
    goal_mdp_violations,
    goal_states,
    greedy_value_loss,
    theorem1_bound,
    truncation_hazard,
    value_loss,
)
from abshape.core import AbshapeError
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import TabularMapping


def mixed_blocks(gamma: float) -> tuple[TabularMDP, TabularMapping]:
    """Block A = {0, 1}, block B = {2, 3}, goal block {4}.

    0 -> 2 and 1 -> 3 (action 0); 2 -> 4 (goal, reward 1); 3 -> 2. Action 1 stays everywhere.
    So V*(2) = 1, V*(3) = γ, V*(0) = γ, V*(1) = γ²: block B is entered at values 1 and γ.
    """
    t = [
        (0, 0, 2, 1.0, 0.0, False), (1, 0, 3, 1.0, 0.0, False),
        (2, 0, 4, 1.0, 1.0, True), (3, 0, 2, 1.0, 0.0, False),
        (4, 0, 4, 1.0, 0.0, True),
    ]
    t += [(s, 1, s, 1.0, 0.0, s == 4) for s in range(5)]
    m = TabularMDP.from_transitions(5, 2, t, initial=[1, 0, 0, 0, 0], gamma=gamma)
    return m, TabularMapping([0, 0, 1, 1, 2], 3)


def test_delta_of_blocks_that_mix_values() -> None:
    gamma = 0.5
    m, phi = mixed_blocks(gamma)
    v = value_iteration(m, tol=1e-13).values
    np.testing.assert_allclose(v, [gamma, gamma**2, 1.0, gamma, 0.0], atol=1e-12)
    va = abstract_value_approximation(m, phi, v)
    # A -> B reaches states 2 (value 1) and 3 (value γ): W = (1 + γ)/2, δ = (1 - γ)/2.
    assert va.delta == pytest.approx((1 - gamma) / 2)
    assert va.pair == (0, 1)
    assert va.witnesses == (3, 2)
    assert va.W[0, 1] == pytest.approx((1 + gamma) / 2)
    # B -> goal: the goal is entered by terminating transitions, value 0 (Eq. 8).
    assert va.W[1, 2] == 0.0 and va.low[1, 2] == va.high[1, 2] == 0.0
    # No transition from A into the goal, nor backwards: W is free there.
    assert np.isnan(va.W[0, 2]) and np.isnan(va.W[1, 0]) and np.isnan(va.W[0, 0])


def test_exact_abstraction_has_zero_delta_epsilon_and_loss() -> None:
    # Two states in one block, both move straight into the goal block: V* = 1 on both.
    # The abstraction is exact, and any potential leaves the optimal policy alone here.
    t = [(0, 0, 2, 1.0, 1.0, True), (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True),
         (0, 1, 1, 1.0, 0.0, False), (1, 1, 0, 1.0, 0.0, False), (2, 1, 2, 1.0, 0.0, True)]
    m = TabularMDP.from_transitions(3, 2, t, initial=[1, 0, 0], gamma=0.9)
    abstract = TabularMDP.from_transitions(
        2, 1, [(0, 0, 1, 1.0, 1.0, True), (1, 0, 1, 1.0, 0.0, True)], [1, 0], 0.9)
    r = analyze(m, abstract, TabularMapping([0, 0, 1], 2), time_limit=3)
    assert r.goal_consistent
    assert (r.delta, r.epsilon, r.bound, r.value_loss) == (0.0, 0.0, 0.0, 0.0)
    assert r.policies_differ == 0
    assert r.start_value == pytest.approx(1.0)


def loiter_case(q: float = 0.1) -> tuple[TabularMDP, TabularMDP, TabularMapping]:
    """s0 (block A) reaches the goal w.p. q per try (action 0) or moves to s1 (block B, action 1),
    a dead-end loop. The abstract model wrongly lets B reach the goal: Φ(A) = 0.5, Φ(B) = 1.
    """
    t = [(0, 0, 2, q, 1.0, True), (0, 0, 0, 1 - q, 0.0, False), (0, 1, 1, 1.0, 0.0, False),
         (1, 0, 1, 1.0, 0.0, False), (1, 1, 1, 1.0, 0.0, False),
         (2, 0, 2, 1.0, 0.0, True), (2, 1, 2, 1.0, 0.0, True)]
    ground = TabularMDP.from_transitions(3, 2, t, initial=[1, 0, 0], gamma=0.9)
    # Abstract: A -> G w.p. 1/3 (else stay), B -> G surely; γ_φ = 0.5 gives V(A) = 0.5, V(B) = 1.
    ta = [(0, 0, 2, 1 / 3, 1.0, True), (0, 0, 0, 2 / 3, 0.0, False),
          (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True)]
    abstract = TabularMDP.from_transitions(3, 1, ta, initial=[1, 0, 0], gamma=0.5)
    return ground, abstract, TabularMapping([0, 1, 2], 3)


def test_kept_potential_at_truncation_makes_the_biased_policy_loiter() -> None:
    ground, abstract, phi = loiter_case()
    np.testing.assert_allclose(value_iteration(abstract).values, [0.5, 1.0, 0.0], atol=1e-9)
    gamma, h, q = 0.9, 0.5, 0.1
    r = analyze(ground, abstract, phi, time_limit=2)
    # Biased values with U = V^b + Φ: loitering in B is worth γhΦ_B / (1 - γ(1-h)) = 9/11,
    # trying for the goal from A is worth (q + (1-q)γhΦ_A) / (1 - (1-q)γ(1-h)) = 0.3025/0.595.
    b = biased_mdp(ground, np.array([0.5, 1.0, 0.0]), time_limit=2)
    vb = value_iteration(b, tol=1e-13).values
    assert vb[1] + 1.0 == pytest.approx(gamma * h / (1 - gamma * (1 - h)))
    assert vb[0] + 0.5 == pytest.approx(gamma * h / (1 - gamma * (1 - h)))  # via s1
    assert vb[0] + 0.5 > 0.3025 / 0.595
    assert r.policy_optimal[0] == 0 and r.policy_biased[0] == 1
    v0 = q / (1 - gamma * (1 - q))                    # 10/19: keep trying for the goal
    assert r.start_value == pytest.approx(v0)
    assert r.value_loss == pytest.approx(v0)          # the loiterer never scores
    assert r.value_loss_state == 0
    # Exit from s0 under ρ*: into G at step k w.p. (1-q)^k q; under ρ^{b*}: into B at k = 0.
    assert r.epsilon == pytest.approx(1.0)
    assert (r.epsilon_state, r.epsilon_block, r.epsilon_k) == (0, 1, 0)
    assert r.delta == 0.0                             # every pair is entered at one state
    assert r.bound == pytest.approx((1 + gamma * 3 * 1) / (1 - gamma) ** 2)
    assert r.value_loss <= r.bound


def test_fixed_time_limit_gives_a_step_dependent_biased_policy() -> None:
    ground, abstract, phi = loiter_case()
    r = analyze(ground, abstract, phi, time_limit=2)
    # Last step from s0: goal try q(1 - Φ_A) + (1-q)(γΦ_A - Φ_A) = 0.005 < move to B
    # γΦ_B - Φ_A = 0.4. First step: 0.05 + 0.9 (-0.05 + 0.9 * 0.4) = 0.329 beats
    # 0.4 + 0.9 (γΦ_B - Φ_B) = 0.31. So ρ^{b*}_0(s0) = ρ*(s0), ρ^{b*}_1(s0) = B.
    steps = biased_horizon_policies(ground, np.array([0.5, 1.0, 0.0]), 2,
                                    prefer=r.policy_optimal)
    assert steps[:, 0].tolist() == [0, 1]
    # On M: try once (q), then move to the dead end: V = q, against V* = 10/19.
    assert r.horizon_value_loss == pytest.approx(10 / 19 - 0.1)
    assert (r.horizon_differ_first, r.horizon_differ_max, r.horizon_steps_differ,
            r.horizon_first_differing_step) == (0, 1, 1, 1)
    assert r.to_dict()["fixed_time_limit"]["first_differing_step"] == 1


def test_no_time_limit_or_zeroed_potential_keeps_the_optimal_policy() -> None:
    # Ng et al. (1999): with Φ(goal) = 0 and no truncation, shaping changes no optimal policy;
    # the zeroed (return-invariant) ends only add a discount here, which keeps action 0.
    ground, abstract, phi = loiter_case()
    for limit, mode in ((None, "kept"), (2, "zeroed")):
        r = analyze(ground, abstract, phi, time_limit=limit, end_mode=mode)
        assert r.policies_differ == 0
        assert r.epsilon == 0.0 and r.value_loss == 0.0


def test_shaped_values_without_truncation_are_values_minus_potential() -> None:
    # With no truncation and Φ = 0 at goals, V^b = V* − Φ exactly (Ng et al. 1999).
    m, _ = mixed_blocks(0.8)
    pot = np.array([0.3, 0.3, 0.9, 0.9, 0.0])
    vb = value_iteration(biased_mdp(m, pot, None), tol=1e-13).values
    v = value_iteration(m, tol=1e-13).values
    np.testing.assert_allclose(vb, v - pot, atol=1e-10)


def test_biased_mdp_splits_transitions_and_keeps_rows_stochastic() -> None:
    m, _ = mixed_blocks(0.9)
    b = biased_mdp(m, np.zeros(5), time_limit=4)
    assert b.nnz == m.nnz + int((~m.terminated).sum())
    assert truncation_hazard(4) == 0.25
    with pytest.raises(AbshapeError, match="time_limit"):
        truncation_hazard(0)


def test_exit_probabilities_are_a_geometric_wait() -> None:
    ground, _, phi = loiter_case(q=0.25)
    p = exit_probabilities(ground, phi, np.array([0, 0, 0]), 0)
    k = np.arange(p.shape[0])
    np.testing.assert_allclose(p[:, 2], 0.75**k * 0.25, atol=1e-15)
    assert p[:, [0, 1]].sum() == 0.0
    assert p.sum() == pytest.approx(1.0, abs=1e-11)
    assert 0.75 ** p.shape[0] < 1e-12 <= 0.75 ** (p.shape[0] - 1)


def test_exit_deviation_matches_the_full_recursion() -> None:
    m, phi = mixed_blocks(0.9)
    pol_a, pol_b = np.array([0, 0, 0, 0, 0]), np.array([0, 1, 0, 0, 0])
    dev = exit_deviation(m, phi, pol_a, pol_b)
    best = 0.0
    for s in range(m.n_states):
        pa = exit_probabilities(m, phi, pol_a, s)
        pb = exit_probabilities(m, phi, pol_b, s)
        n = max(len(pa), len(pb))
        pa = np.vstack([pa, np.zeros((n - len(pa), 3))])
        pb = np.vstack([pb, np.zeros((n - len(pb), 3))])
        best = max(best, float(np.abs(pa - pb).max()))
    # State 1 exits into B at once under pol_a and never under pol_b (it stays put).
    assert dev.epsilon == best == 1.0
    assert (dev.state, dev.block, dev.k) == (1, 1, 0)


def test_trapped_mass_does_not_stall_the_recursion() -> None:
    # Under "stay" nothing ever leaves: p = 0 for all k, and the recursion ends at once.
    m, phi = mixed_blocks(0.9)
    p = exit_probabilities(m, phi, np.ones(5, dtype=np.int64), 0)
    assert p.shape[0] == 1 and p.sum() == 0.0


def test_goal_states_and_goal_mdp_checks() -> None:
    m, _ = mixed_blocks(0.9)
    assert goal_states(m).tolist() == [False, False, False, False, True]
    assert goal_mdp_violations(m, goal_states(m)) == []
    assert "Eq. 7" in goal_mdp_violations(m, [False] * 5)[0]


def test_goal_inconsistency_is_reported_with_the_states() -> None:
    m, _ = mixed_blocks(0.9)
    abstract = TabularMDP.from_transitions(
        2, 1, [(0, 0, 1, 1.0, 1.0, True), (1, 0, 1, 1.0, 0.0, True)], [1, 0], 0.9)
    r = analyze(m, abstract, TabularMapping([0, 0, 0, 1, 1], 2), time_limit=None)
    assert not r.goal_consistent
    assert r.non_goals_inside == (3,)
    assert "Assumption 4" in r.goal_message
    assert r.to_dict()["non_goals_inside"] == ["3"]


def test_theorem1_bound_formula() -> None:
    eps, delta, gamma, n = 0.1, 0.2, 0.5, 3
    assert theorem1_bound(eps, delta, gamma, n) == pytest.approx(
        (0.1 + 0.5 * 3 * (0.1 + 0.02 + 0.4)) / 0.25)
    assert theorem1_bound(0.0, 0.0, 1.0, 3) == 0.0
    assert theorem1_bound(0.1, 0.0, 1.0, 3) == float("inf")


def test_value_loss_of_optimal_and_learned_tables() -> None:
    m, _ = mixed_blocks(0.5)
    sol = value_iteration(m, tol=1e-13)
    assert value_loss(m, sol.policy).loss == pytest.approx(0.0, abs=1e-10)
    assert greedy_value_loss(m, sol.q_values).loss == pytest.approx(0.0, abs=1e-10)
    # A table that prefers "stay" in state 0 loses all of V*(0) = γ there.
    q = sol.q_values.copy()
    q[0] = [0.0, 1.0]
    vl = greedy_value_loss(m, q)
    assert vl.state == 0 and vl.loss == pytest.approx(0.5)
    with pytest.raises(AbshapeError, match="shape"):
        greedy_value_loss(m, np.zeros((2, 2)))


def test_aligned_greedy_breaks_shared_ties_the_same_way() -> None:
    a, b = aligned_greedy(np.array([[1.0, 1.0, 0.0]]), np.array([[0.0, 5.0, 5.0]]))
    assert a.tolist() == b.tolist() == [1]
    a, b = aligned_greedy(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]))
    assert (a.tolist(), b.tolist()) == ([0], [1])


def test_report_is_json_ready_and_readable() -> None:
    import json

    ground, abstract, phi = loiter_case()
    r = analyze(ground, abstract, phi, time_limit=2, name="loiter")
    d = json.loads(json.dumps(r.to_dict(arrays=True), allow_nan=False))
    for key in ("goal_consistent", "delta", "epsilon", "bound", "value_loss", "delta_pair",
                "n_ground", "n_abstract", "gamma", "epsilon_at"):
        assert key in d
    assert d["epsilon_at"] == {"state": "0", "block": "1", "k": 0}
    assert len(d["values"]) == 3 and d["W"][0][0] is None
    md = r.to_markdown()
    assert md.startswith("### loiter") and "| ε (Assumption 5) | 1 " in md


def test_bad_inputs_are_named() -> None:
    m, phi = mixed_blocks(0.9)
    with pytest.raises(AbshapeError, match="mapping is defined on 2"):
        analyze(m, m, TabularMapping([0, 1], 2), time_limit=None)
    with pytest.raises(AbshapeError, match="abstract MDP has 5 states"):
        analyze(m, m, phi, time_limit=None)
    with pytest.raises(AbshapeError, match="potential"):
        biased_mdp(m, np.zeros(3), None)
