"""``abshape env --bonus count``: MiniGrid's count bonus for the SB3 learners, outside shaping."""

from __future__ import annotations

import json
from importlib.util import find_spec

import pytest

from abshape.cli import main
from abshape.core import AbshapeError
from abshape.experiments import envs

needs = pytest.mark.skipif(find_spec("minigrid") is None or find_spec("stable_baselines3") is None,
                           reason="needs abshape[minigrid] and abshape[sb3]")


@needs
@pytest.mark.deep
def test_the_count_bonus_wraps_the_shaped_env_and_reaches_the_learner(monkeypatch, capsys):
    import abshape.envs.exploration as exploration
    from abshape.shaping import PotentialShaping

    seen: list[object] = []
    real = exploration.with_bonus

    def spy(env, bonus):
        seen.append((env, bonus))
        return real(env, bonus)

    monkeypatch.setattr(exploration, "with_bonus", spy)
    assert main(["env", "MiniGrid-Empty-5x5-v0", "--learner", "sb3-ppo", "--bonus", "count",
                 "--bonus-scale", "0.05", "--steps", "64", "--seeds", "1", "--eval-every",
                 "32", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bonus"] == {"kind": "count", "scale": 0.05}
    assert len(out["success_curves"][0]) == 3
    env, bonus = seen[0]
    assert isinstance(env, PotentialShaping)  # the bonus sits outside the shaping
    assert bonus == exploration.ExplorationBonus("count", 0.05)


def test_the_bonus_is_refused_where_it_cannot_apply() -> None:
    with pytest.raises(AbshapeError, match="for the SB3 learners on MiniGrid ids"):
        envs.plan_env_run("FrozenLake-v1", learner="q_learning", bonus="count")
    with pytest.raises(AbshapeError, match="needs --bonus count"):
        envs.plan_env_run("FrozenLake-v1", learner="sb3-ppo", bonus_scale=0.1)
