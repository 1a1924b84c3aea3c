"""Theorem 1 on random Goal MDPs: the exact value loss never exceeds the bound (Eq. 17)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from abshape.analysis import analyze
from abshape.mdp import TabularMDP
from abshape.shaping import TabularMapping


def random_goal_mdp(rng: np.random.Generator, goals: np.ndarray, n_actions: int, gamma: float,
                    dead_end_p: float) -> TabularMDP:
    """A Goal MDP (Def. 2): reward 1 exactly on entering a goal, which terminates; goals are
    terminating zero-reward self-loops (Eq. 8); some transitions may terminate in dead ends."""
    n = goals.size
    rows = []
    for s in range(n):
        for a in range(n_actions):
            if goals[s]:
                rows.append((s, a, s, 1.0, 0.0, True))
                continue
            k = int(rng.integers(1, min(3, n) + 1))
            succ = rng.choice(n, size=k, replace=False)
            p = rng.dirichlet(np.ones(k))
            for s2, pk in zip(succ, p, strict=True):
                dead = (not goals[s2]) and rng.random() < dead_end_p
                rows.append((s, a, int(s2), float(pk), float(goals[s2]), bool(goals[s2] or dead)))
    initial = np.zeros(n)
    initial[int(np.flatnonzero(~goals)[0]) if (~goals).any() else 0] = 1.0
    return TabularMDP.from_transitions(n, n_actions, rows, initial, gamma)


@st.composite
def abstraction_cases(draw: st.DrawFn) -> tuple:
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n_goal_blocks = draw(st.integers(1, 2))
    n_other_blocks = draw(st.integers(1, 3))
    n_blocks = n_goal_blocks + n_other_blocks
    # Each block gets at least one ground state; goal blocks hold exactly the goals (Eq. 9-11).
    extra = draw(st.integers(0, 4))
    phi = np.concatenate([np.arange(n_blocks), rng.integers(0, n_blocks, size=extra)])
    rng.shuffle(phi)
    abstract_goals = np.arange(n_blocks) < n_goal_blocks
    goals = abstract_goals[phi]
    gamma = draw(st.sampled_from([0.5, 0.8, 0.9, 0.95]))
    ground = random_goal_mdp(rng, goals, draw(st.integers(1, 3)), gamma,
                             draw(st.sampled_from([0.0, 0.2])))
    abstract = random_goal_mdp(rng, abstract_goals, draw(st.integers(1, 3)),
                               draw(st.sampled_from([0.5, 0.9])), 0.0)
    time_limit = draw(st.sampled_from([None, 1, 2, 5, 20]))
    return ground, abstract, TabularMapping(phi, n_blocks), time_limit, goals, abstract_goals


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(abstraction_cases(), st.sampled_from(["kept", "zeroed"]))
def test_value_loss_never_exceeds_the_theorem1_bound(case: tuple, end_mode: str) -> None:
    ground, abstract, phi, time_limit, goals, abstract_goals = case
    # Goal masks are explicit: a random goal may be unreachable, so not detectable by Def. 2.
    r = analyze(ground, abstract, phi, time_limit=time_limit, end_mode=end_mode,
                ground_goals=goals, abstract_goals=abstract_goals)
    assert r.goal_consistent
    assert 0.0 <= r.epsilon <= 1.0 and r.delta >= 0.0
    assert r.value_loss <= r.bound + 1e-9, r.to_dict()
    if r.policies_differ == 0:
        assert r.value_loss == 0.0 and r.epsilon == 0.0
    # Without truncation the shaped return is G + γ^n Φ(s_n) − Φ(s_0) with Φ(s_n) = 0 at goals
    # (and at every end when zeroed): potential-based shaping, so ρ^{b*} = ρ* (Ng et al. 1999).
    # Dead ends keep Φ(s_n) ≠ 0 in kept mode, so they are excluded there.
    src = np.repeat(np.arange(ground.n_states), np.diff(ground.ptr).reshape(
        ground.n_states, ground.n_actions).sum(axis=1))
    dead_ends = bool((ground.terminated & ~goals[ground.next_state] & ~goals[src]).any())
    if time_limit is None and (end_mode == "zeroed" or not dead_ends):
        assert r.policies_differ == 0 and r.value_loss == 0.0


def dense_exit_deviation(mdp: TabularMDP, phi: np.ndarray, pol_1: np.ndarray,
                         pol_2: np.ndarray, steps: int = 200) -> float:
    """ε by brute force on dense full-space matrices, for a fixed number of steps."""
    S, A = mdp.n_states, mdp.n_actions
    sa = np.repeat(np.arange(S * A), np.diff(mdp.ptr))
    src, act = sa // A, sa % A
    chains = []
    for pol in (pol_1, pol_2):
        w = (act == pol[src]) * mdp.prob
        full = np.zeros((S, S))
        np.add.at(full, (src, mdp.next_state), w)
        cont = np.zeros((S, S))
        np.add.at(cont, (src, mdp.next_state), w * ~mdp.terminated)
        chains.append((full, cont))
    best = 0.0
    for s in range(S):
        inside = phi == phi[s]
        xs = [np.eye(S)[s], np.eye(S)[s]]
        for _ in range(steps):
            ps = [x @ full for x, (full, _) in zip(xs, chains, strict=True)]
            for b in set(phi.tolist()) - {int(phi[s])}:
                d = abs(ps[0][phi == b].sum() - ps[1][phi == b].sum())
                best = max(best, float(d))
            xs = [(x @ cont) * inside for x, (_, cont) in zip(xs, chains, strict=True)]
    return best


@settings(max_examples=20, deadline=None)
@given(abstraction_cases(), st.integers(0, 2**32 - 1))
def test_exit_deviation_matches_brute_force(case: tuple, seed: int) -> None:
    from abshape.analysis import exit_deviation

    ground, _, phi, *_ = case
    rng = np.random.default_rng(seed)
    pol_1 = rng.integers(0, ground.n_actions, size=ground.n_states)
    pol_2 = rng.integers(0, ground.n_actions, size=ground.n_states)
    got = exit_deviation(ground, phi, pol_1, pol_2).epsilon
    assert got == pytest.approx(dense_exit_deviation(ground, phi.phi, pol_1, pol_2), abs=1e-9)
