"""The shaping bonus (Eq. 1), Eq. 4's return identity through the wrapper, and mappings."""

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.shaping import (
    KEPT,
    ZEROED,
    FunctionMapping,
    PotentialShaping,
    TabularMapping,
    end_mode_code,
    goal_consistency,
    shaping_bonus,
)


def test_bonus_by_hand():
    assert shaping_bonus(0.2, 0.5, 0.9, False, KEPT) == pytest.approx(0.9 * 0.5 - 0.2)
    assert shaping_bonus(0.2, 0.5, 0.9, False, ZEROED) == pytest.approx(0.9 * 0.5 - 0.2)
    assert shaping_bonus(0.2, 0.5, 0.9, True, KEPT) == pytest.approx(0.9 * 0.5 - 0.2)
    assert shaping_bonus(0.2, 0.5, 0.9, True, ZEROED) == pytest.approx(-0.2)
    with pytest.raises(AbshapeError, match="kept"):
        end_mode_code("biased")


@pytest.mark.parametrize("mode", ["kept", "zeroed"])
def test_wrapper_returns_obey_eq4(mode):
    """G(shaped) = G + γ^n Φ(s_n) − Φ(s_0), Φ(s_n) = 0 in zeroed mode (Eq. 4)."""
    gamma = 0.9
    potential = np.random.default_rng(0).random(16)
    env = PotentialShaping(
        gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=12), potential, gamma, mode
    )
    rng = np.random.default_rng(1)
    for ep in range(30):
        obs, info = env.reset(seed=ep)
        s0 = obs
        g_raw = g_shaped = 0.0
        t = 0
        while True:
            obs, r, term, trunc, info = env.step(int(rng.integers(4)))
            g_raw += gamma**t * info["raw_reward"]
            g_shaped += gamma**t * r
            t += 1
            if term or trunc:
                break
        last = potential[obs] if mode == "kept" else 0.0
        assert g_shaped == pytest.approx(g_raw + gamma**t * last - potential[s0], abs=1e-12)


def test_wrapper_rejects_bad_potentials():
    env = gym.make("FrozenLake-v1")
    with pytest.raises(AbshapeError):
        PotentialShaping(env, np.array([np.nan] * 16), 0.9)
    with pytest.raises(AbshapeError):
        PotentialShaping(env, np.zeros(16), 1.5)
    shaped = PotentialShaping(env, lambda obs: float("inf"), 0.9)
    with pytest.raises(AbshapeError):
        shaped.reset(seed=0)
    with pytest.raises(AbshapeError, match=r"shape \(3,\).*16 observations"):
        PotentialShaping(env, np.zeros(3), 0.9)
    with pytest.raises(AbshapeError, match=r"potential\[5\] is nan"):
        PotentialShaping(env, np.where(np.arange(16) == 5, np.nan, 0.0), 0.9)
    with pytest.raises(AbshapeError, match="Discrete observation space"):
        PotentialShaping(gym.make("CartPole-v1"), np.zeros(4), 0.9)
    with pytest.raises(AbshapeError, match="callable of the observation or an array"):
        PotentialShaping(env, "not a potential", 0.9)


def test_wrapper_takes_a_list_and_honours_the_space_start():
    class Shifted(gym.Env):  # observations 10..12, as gym.spaces.Discrete(3, start=10)
        observation_space = gym.spaces.Discrete(3, start=10)
        action_space = gym.spaces.Discrete(1)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self._s = 10
            return self._s, {}

        def step(self, action):
            self._s += 1
            return self._s, 0.0, self._s == 12, False, {}

    env = PotentialShaping(Shifted(), [0.0, 1.0, 2.0], gamma=0.5)
    _, info = env.reset(seed=0)
    assert info["potential"] == 0.0
    _, r, *_ = env.step(0)
    assert r == pytest.approx(0.5 * 1.0 - 0.0)  # Φ(11) = table[1]


def test_mapping_potential_and_composition():
    phi = TabularMapping([0, 0, 1, 2, 2], 3)
    np.testing.assert_allclose(phi.potential([0.1, 0.5, 0.9]), [0.1, 0.1, 0.5, 0.9, 0.9])
    top = TabularMapping([0, 1, 1], 2)
    assert (top @ phi).phi.tolist() == [0, 0, 1, 1, 1]
    with pytest.raises(AbshapeError, match="compose"):
        _ = phi @ top
    with pytest.raises(AbshapeError, match="abstract values have shape"):
        phi.potential([0.1, 0.2])
    with pytest.raises(AbshapeError, match="finite"):
        phi.potential([0.1, np.nan, 0.2])
    with pytest.raises(AbshapeError, match="not an abstract state"):
        TabularMapping([0, 3], 3)
    with pytest.raises(AbshapeError, match="no ground state"):
        TabularMapping([0, 0], 2, require_surjective=True)
    f = FunctionMapping(lambda x: int(x > 1), 2).then(TabularMapping([1, 0], 2))
    assert f(0.5) == 1 and f(2.0) == 0
    with pytest.raises(AbshapeError):
        FunctionMapping(lambda x: 5, 2)(0)


def test_goal_consistency_reports_offenders():
    phi = TabularMapping([0, 0, 1, 1], 2)
    res = goal_consistency(phi, [False, False, True, False], [False, True])
    assert not res.ok and res.non_goals_inside.tolist() == [3] and res.goals_outside.size == 0
    assert "non-goal ground states" in res.message()
    assert goal_consistency(phi, [False, False, True, True], [False, True]).ok


def test_function_mapping_potential_is_the_values_at_phi():
    from abshape.shaping.mapping import FunctionMapping

    phi = FunctionMapping(lambda obs: int(obs[0] * 3), 3)
    potential = phi.potential([0.5, 0.25, 0.125])
    assert [potential(np.array([x])) for x in (0.0, 0.4, 0.9)] == [0.5, 0.25, 0.125]
    with pytest.raises(AbshapeError, match="one value each"):
        phi.potential([1.0, 2.0])
