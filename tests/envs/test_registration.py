"""Every registered id passes Gymnasium's checker, is reproducible and carries its time limit."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import abshape.envs  # noqa: F401  (registers the ids)
from abshape.envs.registration import ENV_SPECS, register_envs

IDS = sorted(ENV_SPECS)
LIMITS = {"abshape/Rooms4-v0": 50, "abshape/Rooms8-v0": 100, "abshape/Rooms4Abstract-v0": 30,
          "abshape/Rooms8Abstract-v0": 30, "abshape/Rooms8AbstractB-v0": 30,
          "abshape/Rooms8AbstractC-v0": 30, "abshape/OfficeRooms-v0": 30,
          "abshape/OfficeGrid-v0": 70, "abshape/OfficeRobot-v0": 200}


def test_ids_and_limits():
    assert set(IDS) == set(LIMITS)
    for env_id, limit in LIMITS.items():
        assert gym.spec(env_id).max_episode_steps == limit
    assert register_envs() == tuple(ENV_SPECS)  # idempotent


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    """Gymnasium's checker on the raw env (as it recommends), with its warnings as errors."""
    for mode in (None, *gym.spec(env_id).make().metadata["render_modes"]):
        env = gym.make(env_id, render_mode=mode)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id):
    def rollout(seed: int) -> list:
        env = gym.make(env_id)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [("reset", np.asarray(obs).tolist())]
        for _ in range(400):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append((np.asarray(obs).tolist(), r, term, trunc))
            if term or trunc:
                out.append(("reset", np.asarray(env.reset()[0]).tolist()))
        return out

    a, b = rollout(42), rollout(42)
    assert a == b
    assert a != rollout(43)


@pytest.mark.parametrize("env_id", IDS)
def test_time_limit_truncates(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    # action 0 / "go region 0" never reaches the goal from the start of these maps quickly;
    # whatever happens, an episode ends by the limit and truncation is reported apart.
    t = 0
    for t in range(1, LIMITS[env_id] + 1):  # noqa: B007
        _, _, term, trunc, _ = env.step(0)
        if term:
            assert not trunc
            return
    assert trunc and t == LIMITS[env_id]


@pytest.mark.parametrize("env_id", IDS)
def test_render_modes(env_id):
    kinds = {"ansi": str, "rgb_array": np.ndarray}
    modes = gym.spec(env_id).make().metadata["render_modes"]
    assert modes and set(modes) <= set(kinds)
    for mode in modes:
        kind = kinds[mode]
        env = gym.make(env_id, render_mode=mode)
        env.reset(seed=0)
        assert isinstance(env.render(), kind)
