"""PotentialShaping with a third-party learner: Stable-Baselines3's DQN on a shaped corridor."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
sb3 = pytest.importorskip("stable_baselines3")

from abshape.agents.dqn.testing import CorridorEnv  # noqa: E402
from abshape.shaping import PotentialShaping  # noqa: E402

pytestmark = pytest.mark.deep

GAMMA = 0.9
LENGTH = 8


class Recorder(gym.Wrapper[Any, Any, Any, Any]):
    """Keeps (obs, next obs, reward, info) of every step SB3 takes."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.steps: list[tuple[float, float, float, float, bool]] = []
        self._last = 0.0

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self._last = float(obs[0])
        return obs, info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps.append((self._last, float(obs[0]), float(reward), info["raw_reward"],
                           bool(terminated)))
        self._last = float(obs[0])
        return obs, reward, terminated, truncated, info


def greedy_length(model: Any, env: gym.Env[Any, Any], limit: int = 40) -> int | None:
    obs, _ = env.reset(seed=123)
    for t in range(1, limit + 1):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated:
            return t
        if truncated:
            return None
    return None


# Slow (about 15 s of torch and SB3 on a quiet machine, 40 s loaded); the fast test of SB3
# through PotentialShaping is tests/cli/test_env.py::test_sb3_learners_run_and_reproduce, the
# wrapper's rewards are tests/shaping/test_wrapper_end_modes.py's.
@pytest.mark.slow
def test_sb3_dqn_learns_through_the_shaping_wrapper() -> None:
    import torch
    torch.set_num_threads(1)
    # Φ(s) = position: every step to the right earns F = γ (p + 1) − p > 0 (Eq. 1), so the
    # shaped corridor makes the optimal action obvious; the unshaped one pays only at the end.
    env = Recorder(PotentialShaping(CorridorEnv(LENGTH, time_limit=40),
                                    potential=lambda obs: float(obs[0]), gamma=GAMMA))
    model = sb3.DQN("MlpPolicy", env, learning_rate=2e-3, buffer_size=5000, learning_starts=200,
                    batch_size=32, train_freq=1, target_update_interval=100, gamma=GAMMA,
                    exploration_fraction=0.4, exploration_final_eps=0.05,
                    policy_kwargs={"net_arch": [32, 32]}, seed=0, device="cpu")
    model.learn(total_timesteps=2500)

    # The wrapper's rewards are r + F with the raw reward kept in info (kept end mode).
    steps = np.array(env.steps)
    pos, pos_next, reward, raw, terminated = steps.T
    np.testing.assert_allclose(reward - raw, GAMMA * pos_next - pos, atol=1e-9)
    np.testing.assert_array_equal(raw, (pos_next == LENGTH).astype(float))
    np.testing.assert_array_equal(terminated, raw)

    # SB3's greedy policy walks straight to the goal on the *unshaped* corridor.
    assert greedy_length(model, CorridorEnv(LENGTH, time_limit=40)) == LENGTH
