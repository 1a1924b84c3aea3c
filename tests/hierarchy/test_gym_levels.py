"""Levels backed by Gymnasium envs: trained on the generic path, shaped by the level above.

Independent expectations: Φ = V_above ∘ φ (Eq. 3) computed here from the run above; the same
run trained directly by ``train_generic`` on :class:`MiniGridIndexEnv` (another stepping of
MiniGrid: the state index as observation, resets by restoring the start state) with that Φ;
value iteration on the exact model for the optimum.
"""

from __future__ import annotations

from importlib.util import find_spec

import gymnasium as gym
import numpy as np
import pytest

from abshape.abstraction.blocks import partition_abstract_mdp
from abshape.agents import TabularConfig, train_generic
from abshape.agents.loops import EnvFactory, GenericEnv
from abshape.core import AbshapeError
from abshape.hierarchy import Level, derive_seed, train_hierarchy
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import TabularMapping

HAVE_MINIGRID = find_spec("minigrid") is not None
needs_minigrid = pytest.mark.skipif(
    not HAVE_MINIGRID, reason="minigrid is not installed (pip install 'abshape[minigrid]')")

DOORKEY = "MiniGrid-DoorKey-5x5-v0"
TOP = TabularConfig("q_learning", total_steps=3000, time_limit=30, eval_every=3000)


def _same_run(a, b) -> None:
    for name in ("q_passive", "q_active", "eval_step", "eval_length", "eval_return",
                 "eval_success", "exact_return", "exact_length", "episode_length",
                 "episode_return", "episode_shaped_return", "episode_terminated",
                 "episode_start_state", "episode_last_state"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _doorkey_levels(steps: int):
    from abshape.envs.minigrid import minigrid_layout_env, minigrid_model

    model = minigrid_model(DOORKEY, layout_seed=0, gamma=0.95)
    index = model.index
    door_x = index.door_cells[0] % index.width
    goal = index.goal_states()
    # rooms: left of the door's column, the door's column and right of it, the goal cell
    labels = np.array([2 if goal[s] else int(index.state(s).pos[0] >= door_x)
                       for s in range(model.mdp.n_states)])
    rooms = partition_abstract_mdp(model.mdp, labels, 0.1, 0.9, goals=goal)
    cfg = TabularConfig("active_passive", total_steps=steps, time_limit=100, alpha_start=0.5,
                        alpha_end=0.05, epsilon_start=0.5, eval_every=steps // 4,
                        eval_episodes=2)
    env = GenericEnv(EnvFactory(minigrid_layout_env, {"env_id": DOORKEY, "layout_seed": 0}),
                     obs_index=index.obs_index)
    levels = [Level("rooms", rooms, TOP),
              Level("cells", model.mdp, cfg, mapping=TabularMapping(labels, 3), env=env)]
    return model, labels, levels


@needs_minigrid
def test_a_minigrid_level_is_the_generic_run_shaped_by_the_level_above() -> None:
    from abshape.envs.minigrid import MiniGridIndexEnv

    model, labels, levels = _doorkey_levels(20_000)
    res = train_hierarchy(levels, seeds=[0], workers=1)
    assert len(res.ground) == 1
    for i, s in enumerate((0,)):
        v_above = res.runs[0][i].q_passive.max(axis=1)
        np.testing.assert_array_equal(res.potentials[1][i], v_above[labels])  # Eq. 3
        direct = train_generic(MiniGridIndexEnv(gym.make(DOORKEY), model.index),
                               levels[1].config, derive_seed(s, 1),
                               potential=v_above[labels], mdp=model.mdp)
        _same_run(res.ground[i], direct)
        assert res.ground[i].seed == derive_seed(s, 1)
    # it learns: the exact greedy return reaches the optimum (value iteration, T = 100 >> 10)
    v_star = float(value_iteration(model.mdp).values[0])
    assert float(res.ground[0].exact_return[-1]) == pytest.approx(v_star, abs=1e-9)
    assert float(res.ground[0].exact_return[0]) < 0.5 * v_star  # from far below


def _frozenlake() -> tuple[TabularMDP, np.ndarray]:
    mdp = TabularMDP.from_gymnasium(gym.make("FrozenLake-v1", is_slippery=False), gamma=0.95)
    quadrant = np.array([(s // 4 >= 2) * 2 + (s % 4 >= 2) for s in range(16)])
    quadrant[15] = 4  # the goal cell, a block of its own
    return mdp, quadrant


def _frozen_levels(workers_env: GenericEnv) -> list[Level]:
    mdp, quadrant = _frozenlake()
    goals = np.zeros(16, bool)
    goals[15] = True
    top = partition_abstract_mdp(mdp, quadrant, 0.1, 0.9, goals=goals)
    cfg = TabularConfig("active_passive", total_steps=4000, time_limit=30, alpha_start=0.5,
                        alpha_end=0.1, epsilon_start=0.5, eval_every=2000, eval_episodes=3)
    return [Level("quadrants", top, TOP),
            Level("cells", None, cfg, mapping=TabularMapping(quadrant, 5), env=workers_env)]


@pytest.mark.slow  # two processes: their start-up is ~4 s on 2 shared cores
def test_a_level_without_a_model_trains_in_processes_like_in_turn() -> None:
    env = GenericEnv(EnvFactory("FrozenLake-v1", {"is_slippery": False}), n_states=16,
                     gamma=0.95)
    levels = _frozen_levels(env)
    one = train_hierarchy(levels, seeds=[4, 5], workers=1)
    two = train_hierarchy(levels, seeds=[4, 5], workers=2)
    for a, b in zip(one.ground, two.ground, strict=True):
        _same_run(a, b)


def test_a_level_without_a_model_is_shaped_by_the_level_above() -> None:
    env = GenericEnv(EnvFactory("FrozenLake-v1", {"is_slippery": False}), n_states=16,
                     gamma=0.95)
    one = train_hierarchy(_frozen_levels(env), seeds=[4, 5], workers=1)
    run = one.ground[0]
    assert np.isnan(run.exact_return).all()  # no model: no exact evaluation
    assert run.q_passive.shape == (16, 4) and run.eval_step.tolist() == [0, 2000, 4000]
    # Eq. 3 with the passive values of the same seed above
    v = one.runs[0][1].q_passive.max(axis=1)
    np.testing.assert_array_equal(one.potentials[1][1], v[_frozenlake()[1]])
    # the shaped log satisfies Eq. 4 with that Φ (kept end mode, the config's default)
    phi = one.potentials[1][0]
    expected = (run.episode_return + 0.95 ** run.episode_length * phi[run.episode_last_state]
                - phi[run.episode_start_state])
    np.testing.assert_allclose(run.episode_shaped_return, expected, rtol=0, atol=1e-12)


def test_env_levels_are_refused_before_training() -> None:
    with pytest.raises(AbshapeError, match="n_states"):
        train_hierarchy(_frozen_levels(GenericEnv("FrozenLake-v1", gamma=0.9)), seeds=[0])
    with pytest.raises(AbshapeError, match="gamma"):
        train_hierarchy(_frozen_levels(GenericEnv("FrozenLake-v1", n_states=16)), seeds=[0])
    with pytest.raises(AbshapeError, match="defined on 16 states, but the level has 15"):
        train_hierarchy(_frozen_levels(GenericEnv("FrozenLake-v1", n_states=15, gamma=0.9)),
                        seeds=[0])
    levels = _frozen_levels(GenericEnv("FrozenLake-v1", n_states=16, gamma=0.9))
    with pytest.raises(AbshapeError, match=r"needs a model \(mdp\) or an env"):
        train_hierarchy([levels[0], Level("cells", None, levels[1].config,
                                          mapping=levels[1].mapping)], seeds=[0])
    top_env = Level("quadrants", None, TOP,
                    env=GenericEnv("FrozenLake-v1", n_states=5, gamma=0.9))
    with pytest.raises(AbshapeError, match="potential_source='exact'"):
        train_hierarchy([top_env, Level("cells", _frozenlake()[0], levels[1].config,
                                        mapping=levels[1].mapping,
                                        potential_source="exact")], seeds=[0])
    with pytest.raises(AbshapeError, match="n_states is 0"):
        GenericEnv("FrozenLake-v1", n_states=0)
    with pytest.raises(AbshapeError, match="cannot make"):
        train_hierarchy(_frozen_levels(GenericEnv("NoSuchEnv-v0", n_states=16, gamma=0.9)),
                        seeds=[0])
    with pytest.raises(AbshapeError, match="not an env"):
        GenericEnv(gym.make("FrozenLake-v1"), n_states=16)
