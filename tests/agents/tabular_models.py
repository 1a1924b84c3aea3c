"""Small models and a model-backed Gymnasium env for the tabular engine's tests (a helper
module, imported by name: pytest puts this folder on sys.path)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from abshape.mdp import TabularMDP


class ModelEnv(gym.Env[int, int]):
    """A Gymnasium env that samples a TabularMDP with ``self.np_random`` (independent of the
    engine's own sampler, so generic-vs-compiled comparisons are in distribution only)."""

    def __init__(self, mdp: TabularMDP) -> None:
        self.mdp = mdp
        self.observation_space = gym.spaces.Discrete(mdp.n_states)
        self.action_space = gym.spaces.Discrete(mdp.n_actions)
        self._s = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._s = int(self.np_random.choice(self.mdp.n_states, p=self.mdp.initial))
        return self._s, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        s2, r, term = self.mdp.sample(self._s, int(action), self.np_random)
        self._s = s2
        return s2, r, term, False, {}


def slippery_chain(n: int = 5, slip: float = 0.2, gamma: float = 0.9,
                   uniform_start: bool = False) -> TabularMDP:
    """States 0..n-1, goal n-1 (reward 1 on entry, terminates; self-loop there).

    Action 1 moves right, action 0 left; with prob ``slip`` the move goes the other way.
    """
    rows = []
    goal = n - 1
    for s in range(n):
        if s == goal:
            rows += [(s, 0, s, 1.0, 0.0, True), (s, 1, s, 1.0, 0.0, True)]
            continue
        for a, d in ((0, -1), (1, +1)):
            for p, step in ((1.0 - slip, d), (slip, -d)):
                s2 = min(max(s + step, 0), n - 1)
                rows.append((s, a, s2, p, 1.0 if s2 == goal else 0.0, s2 == goal))
    initial = np.zeros(n)
    if uniform_start:
        initial[:goal] = 1.0 / goal
    else:
        initial[0] = 1.0
    return TabularMDP.from_transitions(n, 2, rows, initial, gamma)


def random_mdp(seed: int, n_states: int = 6, n_actions: int = 3, gamma: float = 0.9
               ) -> TabularMDP:
    """A dense random MDP with rewards in [0, 1] and some terminating transitions."""
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(n_states), size=(n_states, n_actions))
    R = rng.random((n_states, n_actions, n_states))
    terminal = np.zeros(n_states, bool)
    terminal[-1] = True
    initial = np.full(n_states, 1.0 / n_states)
    return TabularMDP.from_dense(P, R, terminal, initial, gamma)


HOLE_EDGES = [  # (s, a, s', p, r, terminated)
    (0, 0, 1, 1.0, 0.0, False), (0, 1, 1, 1.0, 0.0, False),
    (1, 0, 2, 1.0, 0.0, True), (1, 1, 3, 1.0, 1.0, True),
    (2, 0, 2, 1.0, 0.0, True), (2, 1, 2, 1.0, 0.0, True),
    (3, 0, 3, 1.0, 0.0, True), (3, 1, 3, 1.0, 0.0, True),
]
"""A tiny MDP with a hole: 0 -> 1 (either action), then from 1 the hole (state 2, reward 0,
terminated: a failure) or the goal (state 3, reward 1, terminated)."""
