"""MiniGrid's count bonus (PositionBonus) and its stacking with shaping, against hand counts.

Independent expectations: the bonus sequence scale / sqrt(n) counted by hand from the cells the
agent is in after each step (n the visits of that cell so far, over all episodes of the env),
and the env's own reward from a second, plain env stepped with the same actions.
"""

from __future__ import annotations

import math
import warnings
from importlib.util import find_spec

import gymnasium as gym
import pytest

from abshape.core import AbshapeError

pytestmark = pytest.mark.skipif(find_spec("minigrid") is None,
                                reason="minigrid is not installed: pip install 'abshape[minigrid]'")


def _make(env_id: str) -> gym.Env:
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id)


def test_minigrid_applies_the_scale_of_position_bonus() -> None:
    """Empty-5x5 from (1, 1) facing right; the counts run on across a reset."""
    from abshape.envs.exploration import count_bonus

    env = count_bonus(_make("MiniGrid-Empty-5x5-v0"), scale=0.25)
    env.reset(seed=0)
    # forward (2,1); forward (3,1); left (3,1); left (3,1); forward (2,1); reset; right (1,1)
    rewards = [float(env.step(a)[1]) for a in (2, 2, 0, 0, 2)]
    env.reset(seed=0)
    rewards.append(float(env.step(1)[1]))
    # visits after each step: (2,1):1, (3,1):1, (3,1):2, (3,1):3, (2,1):2, (1,1):1
    expected = [0.25 * n ** -0.5 for n in (1, 1, 2, 3, 2, 1)]
    assert rewards == pytest.approx(expected, abs=1e-12)


def test_count_bonus_with_shaping_pays_env_reward_plus_bonus_plus_f() -> None:
    """PositionBonus(PotentialShaping(env)): raw_reward is the env's own; reward = r + F + b."""
    from abshape.abstraction.minigrid_layout import layout_potential_factory
    from abshape.envs.exploration import explore_and_shape

    gamma, scale = 0.99, 0.1
    env = explore_and_shape(_make("MiniGrid-DoorKey-5x5-v0"), gamma,
                            potential_factory=layout_potential_factory(), scale=scale)
    plain = _make("MiniGrid-DoorKey-5x5-v0")
    counts: dict[tuple[int, int], int] = {}
    for seed in (0, 1):
        env.reset(seed=seed)
        plain.reset(seed=seed)
        last = None
        for a in (1, 2, 2, 3, 0, 2, 5, 2, 2, 1, 2, 2, 2):
            _, reward, terminated, truncated, info = env.step(a)
            _, r_env, term_env, _, _ = plain.step(a)
            pos = tuple(int(v) for v in plain.unwrapped.agent_pos)
            counts[pos] = counts.get(pos, 0) + 1
            b = scale / math.sqrt(counts[pos])
            assert info["raw_reward"] == r_env and terminated == term_env
            assert reward == pytest.approx(r_env + info["shaping_bonus"] + b, abs=1e-12)
            if last is not None:  # F = γΦ(s') − Φ(s) of the layout's potential
                assert info["shaping_bonus"] == pytest.approx(
                    gamma * info["potential"] - last, abs=1e-12)
            last = info["potential"]
            if terminated or truncated:
                break


def test_bonus_checks_refuse_bad_input() -> None:
    from abshape.envs.exploration import check_bonus, count_bonus

    with pytest.raises(AbshapeError, match="--bonus 'counts'"):
        check_bonus("counts")
    with pytest.raises(AbshapeError, match="finite number >= 0"):
        check_bonus("count", -1.0)
    with pytest.raises(AbshapeError, match="needs --bonus count"):
        check_bonus("none", 0.5)
    with pytest.raises(AbshapeError, match="not a MiniGrid env"):
        count_bonus(gym.make("FrozenLake-v1"))
