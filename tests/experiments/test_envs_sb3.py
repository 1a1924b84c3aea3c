"""SB3 in ``abshape env`` leaves no ``$TMPDIR/SB3-<date>`` folder (issue 11, item 4)."""

from __future__ import annotations

import tempfile

import pytest

from abshape.experiments import envs


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """``tempfile.gettempdir()`` (where SB3's default logger makes its folder) is ``tmp_path``."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert tempfile.gettempdir() == str(tmp_path)
    return tmp_path


def sb3_folders(folder):
    """SB3's logger folders (torch may put its own caches there too)."""
    return sorted(folder.glob("SB3-*"))


@pytest.mark.deep
def test_sb3s_default_logger_makes_a_folder_and_ours_makes_none(private_tmp):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    plan = envs.plan_env_run("FrozenLake-v1", env_kwargs={"is_slippery": False},
                             learner="sb3-ppo", steps=16, seeds=[0], eval_every=8)
    # the litter exists: a bare learn() with SB3's defaults (verbose 0, no TensorBoard log)
    bare = PPO("MlpPolicy", plan.model.make_env(), n_steps=8, batch_size=8, device="cpu",
               verbose=0, seed=0)
    bare.learn(total_timesteps=8)
    litter = sb3_folders(private_tmp)
    assert len(litter) == 1
    litter[0].rmdir()  # it is empty
    # abshape env's SB3 run sets a logger with no outputs: nothing is created
    for learner in ("sb3-ppo", "sb3-dqn"):
        r = envs.train_on_env(envs.plan_env_run(
            "FrozenLake-v1", env_kwargs={"is_slippery": False}, learner=learner, steps=16,
            seeds=[0], eval_every=8))
        assert r.eval_steps == (0, 8, 16)
    assert sb3_folders(private_tmp) == []


@pytest.mark.deep
def test_the_silent_logger_has_no_outputs():
    pytest.importorskip("stable_baselines3")
    logger = envs.silent_sb3_logger()
    assert logger.dir is None and logger.output_formats == []
