"""The product of a level with a task: tabular model, env wrapper, mappings."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from abshape.core import AbshapeError
from abshape.envs.automata import DFA
from abshape.envs.product import (
    Labeller,
    TaskProductEnv,
    product_function_mapping,
    product_index,
    product_mapping,
    product_mdp,
)
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import TabularMapping

GAMMA = 0.9


def chain(n=3, slip=0.0):
    """States 0..n-1 in a row; action 0 right (stays w.p. slip), action 1 left."""
    rows = []
    for s in range(n):
        right, left = min(s + 1, n - 1), max(s - 1, 0)
        rows += [(s, 0, right, 1.0 - slip, 0.0, False), (s, 1, left, 1.0, 0.0, False)]
        if slip:
            rows.append((s, 0, s, slip, 0.0, False))
    init = np.zeros(n)
    init[0] = 1.0
    return TabularMDP.from_transitions(n, 2, rows, init, GAMMA)


def a_then_b():
    return DFA(["q0", "q1", "ok"], ["a", "b"], "q0",
               [("q0", "a", "q1"), ("q0", "!a", "q0"), ("q1", "b", "ok"), ("q1", "!b", "q1"),
                ("ok", "true", "ok")], ["ok"])


def state_letters(level, per_state):
    """Deterministic labelling: each entry emits the letter of the state it reaches."""
    return np.asarray(per_state)[level.next_state]


def test_product_values_by_hand():
    # Chain 0-1-2 with 'a' at state 1 and 'b' at state 2: from (0, q0), right, right accepts at
    # the second step, so V* = γ; from (2, q0) one must go left to 1 and back: V* = γ.
    # From (1, q1): right accepts at once: V* = 1; so does (2, q1), as "right" at the end of the
    # chain stays in 2 and emits b again.
    level = chain()
    dfa = a_then_b()
    m = product_mdp(level, dfa, state_letters(level, [0, 1, 2]))
    assert m.n_states == 9 and m.start_state() == product_index(0, 0, 3)
    v = value_iteration(m).values
    expect = {(0, 0): GAMMA, (2, 0): GAMMA, (1, 1): 1.0, (2, 1): 1.0, (0, 1): GAMMA,
              (1, 0): GAMMA ** 2}
    for (s, q), want in expect.items():
        assert v[product_index(s, q, 3)] == pytest.approx(want, abs=1e-9), (s, q)
    # Accepting copies are terminating self-loops with reward 0.
    for s in range(3):
        ok = product_index(s, 2, 3)
        assert v[ok] == 0.0
        lo, hi = m.ptr[ok * 2], m.ptr[ok * 2 + 2]
        assert m.terminated[lo:hi].all() and (m.next_state[lo:hi] == ok).all()
    assert m.state_names[product_index(1, 1, 3)] == "1|q1"


def test_random_letters_mix_the_automaton_successors():
    # Entering state 1 emits 'a' only with probability 0.3.
    level = chain()
    letters = np.stack([np.zeros(level.nnz, int), state_letters(level, [0, 1, 2])], axis=1)
    probs = np.where(letters[:, 1:] == 1, [0.7, 0.3], [1.0, 0.0])
    m = product_mdp(level, a_then_b(), letters, probs)
    P = m.dense_transitions()
    s0 = product_index(0, 0, 3)
    assert P[s0, 0, product_index(1, 1, 3)] == pytest.approx(0.3)
    assert P[s0, 0, product_index(1, 0, 3)] == pytest.approx(0.7)
    assert np.allclose(P.sum(axis=2), 1.0)


def test_product_keeps_level_terminations_and_optional_level_reward():
    rows = [(0, 0, 1, 1.0, 5.0, True), (1, 0, 1, 1.0, 0.0, True)]
    level = TabularMDP.from_transitions(2, 1, rows, [1, 0], GAMMA)
    dfa = a_then_b()
    m = product_mdp(level, dfa, np.zeros(2, dtype=np.int64))
    k = m.ptr[product_index(0, 0, 3)]
    assert m.terminated[k] and m.reward[k] == 0.0
    m2 = product_mdp(level, dfa, np.zeros(2, dtype=np.int64), level_reward=True)
    assert m2.reward[m2.ptr[product_index(0, 0, 3)]] == 5.0


def test_product_input_errors():
    level = chain()
    dfa = a_then_b()
    with pytest.raises(AbshapeError, match="transition entries"):
        product_mdp(level, dfa, np.zeros(level.nnz + 1, dtype=np.int64))
    with pytest.raises(AbshapeError, match="integer masks"):
        product_mdp(level, dfa, np.full(level.nnz, 4))
    with pytest.raises(AbshapeError, match="not a distribution"):
        product_mdp(level, dfa, np.zeros((level.nnz, 2), dtype=np.int64),
                    np.full((level.nnz, 2), 0.6))
    accepting_start = DFA(["ok"], ["a"], "ok", [("ok", "true", "ok")], ["ok"])
    with pytest.raises(AbshapeError, match="accepts the empty trace"):
        product_mdp(level, accepting_start, np.zeros(level.nnz, dtype=np.int64))


def test_product_mapping_extends_phi():
    phi = TabularMapping([0, 0, 1], 2)
    ext = product_mapping(phi, 3)
    for s in range(3):
        for q in range(3):
            assert ext(product_index(s, q, 3)) == product_index(phi(s), q, 3)
    assert ext.n_abstract == 6
    fm = product_function_mapping(lambda o: o["cell"], lambda o: o["q"], 4, 3)
    assert fm({"cell": 3, "q": 2}) == 11


class ChainEnv(gym.Env):
    """The chain as an env, with a 1-D Box observation variant."""

    def __init__(self, box=False, slip=0.0):
        self.box = box
        self.slip = slip
        self.observation_space = (spaces.Box(0.0, 2.0, (1,), np.float32) if box
                                  else spaces.Discrete(3))
        self.action_space = spaces.Discrete(2)
        self.s = 0

    def _obs(self):
        return np.array([self.s], dtype=np.float32) if self.box else self.s

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self._obs(), {}

    def step(self, action):
        if action == 0 and self.np_random.random() >= self.slip:
            self.s = min(self.s + 1, 2)
        elif action == 1:
            self.s = max(self.s - 1, 0)
        return self._obs(), 0.0, False, False, {"state": self.s}


class StateLetter(Labeller):
    def __call__(self, obs, action, info):
        return [0, 1, 2][info["state"]]


def test_env_wrapper_discrete_obs_reward_and_termination():
    env = TaskProductEnv(ChainEnv(), a_then_b(), StateLetter())
    assert env.observation_space.n == 9
    obs, info = env.reset(seed=0)
    assert obs == product_index(0, 0, 3) and info["q"] == 0
    obs, r, term, trunc, info = env.step(0)
    assert (obs, r, term, info["q"]) == (product_index(1, 1, 3), 0.0, False, 1)
    obs, r, term, trunc, info = env.step(0)
    assert (obs, r, term, trunc) == (product_index(2, 2, 3), 1.0, True, False)


def test_env_wrapper_box_obs_index_and_onehot():
    env = TaskProductEnv(ChainEnv(box=True), a_then_b(), StateLetter())
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == [0.0, 0.0] and env.observation_space.contains(obs)
    obs, *_ = env.step(0)
    assert obs.tolist() == [1.0, 1.0]
    hot = TaskProductEnv(ChainEnv(box=True), a_then_b(), StateLetter(), automaton_obs="onehot")
    obs, _ = hot.reset(seed=0)
    assert obs.tolist() == [0.0, 1.0, 0.0, 0.0] and hot.observation_space.shape == (4,)
    obs, *_ = hot.step(0)
    assert obs.tolist() == [1.0, 0.0, 1.0, 0.0] and hot.observation_space.contains(obs)


def test_rejecting_sink_runs_to_the_time_limit():
    trap = DFA(["q", "ok", "dead"], ["a", "b"], "q",
               [("q", "b", "dead"), ("q", "a & !b", "ok"), ("q", "!a & !b", "q"),
                ("ok", "true", "ok"), ("dead", "true", "dead")], ["ok"], rejecting=["dead"])

    class BAtTwo(Labeller):
        def __call__(self, obs, action, info):
            return 2 if info["state"] == 1 else 0

    env = gym.wrappers.TimeLimit(TaskProductEnv(ChainEnv(), trap, BAtTwo()), max_episode_steps=7)
    env.reset(seed=0)
    steps, term, trunc = 0, False, False
    while not (term or trunc):
        _, r, term, trunc, info = env.step(0)
        steps += 1
        assert r == 0.0
    assert (steps, term, trunc, info["q"]) == (7, False, True, 2)


def test_env_matches_the_tabular_product_statistically():
    # Chain with a slipping right move: the env product and the tabular product must agree on
    # P((s', q') | (s, q), a). 40k random steps, 5 sigma per entry.
    slip = 0.25
    level, dfa = chain(slip=slip), a_then_b()
    m = product_mdp(level, dfa, state_letters(level, [0, 1, 2]))
    env = TaskProductEnv(ChainEnv(slip=slip), dfa, StateLetter())
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=1)
    counts = np.zeros((m.n_states, 2, m.n_states))
    for _ in range(40_000):
        a = int(rng.integers(2))
        nxt, _, term, _, _ = env.step(a)
        counts[obs, a, nxt] += 1
        obs = env.reset()[0] if term else nxt
    P = m.dense_transitions()
    n = counts.sum(axis=2, keepdims=True)
    seen = n[..., 0] > 200
    p_hat = counts / np.maximum(n, 1)
    sigma = np.sqrt(P * (1 - P) / np.maximum(n, 1))
    assert seen.sum() == 6   # (0, q0), (0, q1), (1, q1): the reachable non-final states
    assert (np.abs(p_hat - P)[seen] <= 5 * sigma[seen] + 1e-12).all()


def test_product_with_any_grid_level_visit_g_then_b():
    # rooms4 (goal region y ends the level's episode, reward 0 in the product): the task
    # "visit g, then b". With fail_prob 0, V* = γ^(L - 1), L the shortest path through a g cell
    # to a b cell avoiding y, by breadth-first search on the map.
    from collections import deque

    from abshape.envs.grid import GridEnv, grid_mdp
    from abshape.envs.maps import load_map
    from abshape.envs.product import StateLabeller, state_labelling

    grid = load_map("rooms4")
    dfa = DFA(["q0", "q1", "ok"], ["g", "b"], "q0",
              [("q0", "g", "q1"), ("q0", "!g", "q0"), ("q1", "b", "ok"), ("q1", "!b", "q1"),
               ("ok", "true", "ok")], ["ok"])
    bit = {"g": 1, "b": 2}
    letter_of_cell = np.array([bit.get(grid.regions[r], 0) for r in grid.cell_region])
    level = grid_mdp(grid, fail_prob=0.0, gamma=0.95)
    m = product_mdp(level, dfa, state_labelling(level, letter_of_cell))
    v = value_iteration(m).values

    def bfs(sources):
        dist = np.full(grid.n_cells, np.inf)
        queue = deque(sources)
        for s in sources:
            dist[s] = 0
        while queue:
            c = queue.popleft()
            for nb in grid.neighbours[c]:
                if nb >= 0 and not grid.is_goal_cell[nb] and dist[nb] == np.inf:
                    dist[nb] = dist[c] + 1
                    queue.append(nb)
        return dist

    region = np.array([grid.regions[r] for r in grid.cell_region])
    to_b = bfs(list(np.flatnonzero(region == "b")))
    from_start = bfs([grid.start_cell])
    length = min(from_start[c] + to_b[c] for c in np.flatnonzero(region == "g"))
    assert np.isfinite(length) and length > 0
    assert v[m.start_state()] == pytest.approx(0.95 ** (length - 1), abs=1e-9)
    # The same product as an env: obs = cell * 3 + q, q reaching 'ok' terminates with reward 1.
    env = TaskProductEnv(GridEnv(grid, fail_prob=0.0), dfa, StateLabeller(letter_of_cell))
    obs, _ = env.reset(seed=0)
    assert obs == m.start_state()
