"""TabularMDP.from_gymnasium against Gymnasium's own toy-text simulators and closed forms."""

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.mdp import TabularMDP, finite_horizon_evaluation, goal_entries, value_iteration

ENVS = [
    ("FrozenLake-v1", {"map_name": "8x8", "is_slippery": True}),
    ("FrozenLake-v1", {"is_slippery": False}),
    ("Taxi-v4", {}),
    ("CliffWalking-v1", {"is_slippery": True}),
]


def _empirical(env: gym.Env, s: int, a: int, n: int) -> dict[int, float]:
    base = env.unwrapped
    counts: dict[int, float] = {}
    for _ in range(n):
        base.s = s
        s2, *_ = base.step(a)
        counts[int(s2)] = counts.get(int(s2), 0.0) + 1.0 / n
    return counts


@pytest.mark.parametrize(("env_id", "kwargs"), ENVS)
def test_model_matches_the_simulator(env_id: str, kwargs: dict) -> None:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    m = TabularMDP.from_gymnasium(env, gamma=0.99)
    base = env.unwrapped
    assert (m.n_states, m.n_actions) == (base.observation_space.n, base.action_space.n)
    np.testing.assert_allclose(m.initial, base.initial_state_distrib)
    P = m.dense_transitions()
    rng = np.random.default_rng(1)
    for _ in range(40):
        s, a = int(rng.integers(m.n_states)), int(rng.integers(m.n_actions))
        emp = _empirical(env, s, a, 600)
        for s2 in set(emp) | set(np.flatnonzero(P[s, a]).tolist()):
            # binomial sd at n = 600 is at most 0.02: 0.1 is five of them
            assert abs(emp.get(s2, 0.0) - P[s, a, s2]) < 0.1, (env_id, s, a, s2)


def test_deterministic_frozenlake_closed_form() -> None:
    m = TabularMDP.from_gymnasium(gym.make("FrozenLake-v1", is_slippery=False), gamma=0.9)
    # 6 moves to the goal, reward 1 on the last one: γ^5
    assert value_iteration(m).values[0] == pytest.approx(0.9 ** 5, abs=1e-9)


def test_cliff_walking_closed_form() -> None:
    m = TabularMDP.from_gymnasium(gym.make("CliffWalking-v1"), gamma=0.95)
    start = m.start_state()
    # the path along the cliff: 13 moves of reward -1 each
    expected = -sum(0.95 ** k for k in range(13))
    assert value_iteration(m).values[start] == pytest.approx(expected, abs=1e-9)


def test_greedy_policy_return_in_the_real_env() -> None:
    env = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True)
    m = TabularMDP.from_gymnasium(env, gamma=0.99)
    sol = value_iteration(m)
    policy = sol.q_values.argmax(axis=1)
    returns = []
    for ep in range(3000):
        s, _ = env.reset(seed=ep)
        g, disc, done = 0.0, 1.0, False
        while not done:
            s, r, term, trunc, _ = env.step(int(policy[s]))
            g += disc * float(r)
            disc *= 0.99
            done = term or trunc
        returns.append(g)
    # FrozenLake-v1 truncates at 200 steps: the exact value of the policy over that horizon
    exact, _ = finite_horizon_evaluation(m, policy, env.spec.max_episode_steps)
    mean, se = float(np.mean(returns)), float(np.std(returns)) / np.sqrt(len(returns))
    assert abs(mean - exact[m.start_state()]) < 5 * se
    assert exact[m.start_state()] < sol.values[m.start_state()]


def test_goal_entries_separate_holes_from_the_goal() -> None:
    m = TabularMDP.from_gymnasium(gym.make("FrozenLake-v1", is_slippery=False), gamma=0.9)
    goal = goal_entries(m)
    # the goal, cell 15, is entered from 11 (down) and 14 (right), deterministically
    entered = sorted({int(m.next_state[k]) for k in np.flatnonzero(goal)})
    assert entered == [15]
    holes = {5, 7, 11, 12}
    failures = {int(m.next_state[k]) for k in np.flatnonzero(m.terminated & ~goal)}
    assert holes <= failures


def test_errors() -> None:
    with pytest.raises(AbshapeError, match="publishes no model"):
        TabularMDP.from_gymnasium(gym.make("CartPole-v1"), gamma=0.9)
    with pytest.raises(AbshapeError, match="fickle_passenger"):
        TabularMDP.from_gymnasium(gym.make("Taxi-v4", fickle_passenger=True), gamma=0.9)


def test_failure_states_are_the_holes_of_the_map() -> None:
    from abshape.mdp import failure_states

    env = gym.make("FrozenLake-v1", map_name="8x8")
    holes = [i for i, c in enumerate(b"".join(env.unwrapped.desc.ravel())) if c == ord("H")]
    m = TabularMDP.from_gymnasium(env, gamma=0.99)
    assert np.flatnonzero(failure_states(m)).tolist() == holes
    # the goal is entered by a goal transition, never a failure one: not a failure state
    assert not failure_states(m)[63]
