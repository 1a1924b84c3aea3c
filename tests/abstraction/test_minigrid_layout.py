"""The potential built at reset from a MiniGrid grid, against the fixed-layout exact abstraction.

Independent expectation: for a layout seed, ``abshape env``'s ``rooms`` abstraction of the exact
model of that layout (every reachable state enumerated through MiniGrid's step, the abstract
graph read off the model's transitions, :func:`build_abstraction`) gives Φ per state; the
potential built from the grid alone must give the same Φ in every one of those states.
"""

from __future__ import annotations

import warnings
from importlib.util import find_spec
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError

pytestmark = pytest.mark.skipif(find_spec("minigrid") is None,
                                reason="minigrid is not installed: pip install 'abshape[minigrid]'")

GAMMA = 0.99


def _make(env_id: str) -> gym.Env:
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    with warnings.catch_warnings():  # some ids are "out of date" (they are what we test)
        warnings.simplefilter("ignore")
        return gym.make(env_id)


def _exact_potential(env_id: str, seed: int) -> tuple[np.ndarray, Any]:
    """(Φ per state of the exact model of layout ``seed``, its index)."""
    from abshape.experiments.envs import build_abstraction, load_env_model

    model = load_env_model(env_id, layout_seed=seed, gamma=GAMMA)
    abstraction = build_abstraction(model, "rooms")
    from abshape.envs.minigrid import minigrid_model

    index = minigrid_model(env_id, seed, GAMMA).index  # the same enumeration: same state order
    assert index.n_states == model.mdp.n_states
    return abstraction.potential, index


def _layout_potential_per_state(env_id: str, seed: int, index: Any) -> np.ndarray:
    from abshape.abstraction.minigrid_layout import layout_abstraction

    env = _make(env_id)
    env.reset(seed=seed)
    layout = layout_abstraction(env)  # from the grid at reset, no model
    base = env.unwrapped
    out = np.empty(index.n_states)
    for s in range(index.n_states):
        index.set_state(base, s)
        out[s] = layout.potential(base)
    # the same Φ from the states' descriptions (what a learner on state indices uses)
    np.testing.assert_array_equal(layout.table(index), out)
    return out


FAST = [("MiniGrid-DoorKey-5x5-v0", (0, 1, 2, 3, 4)),
        ("MiniGrid-DoorKey-6x6-v0", (0, 1)),
        ("MiniGrid-MultiRoom-N2-S4-v0", (0, 1, 2)),
        ("MiniGrid-FourRooms-v0", (0, 1)),
        ("MiniGrid-LavaGapS5-v0", (0, 1)),
        ("MiniGrid-SimpleCrossingS9N2-v0", (0,))]
SLOW = [("MiniGrid-DoorKey-8x8-v0", (0, 1, 2)),
        ("MiniGrid-MultiRoom-N4-S5-v0", (0, 1)),
        ("MiniGrid-MultiRoom-N6-v0", (0, 1)),
        ("MiniGrid-LavaCrossingS9N2-v0", (0, 1))]


def _check_equal(env_id: str, seeds: tuple[int, ...]) -> None:
    for seed in seeds:
        exact, index = _exact_potential(env_id, seed)
        ours = _layout_potential_per_state(env_id, seed, index)
        np.testing.assert_allclose(ours, exact, rtol=0, atol=1e-9,
                                   err_msg=f"{env_id} layout seed {seed}")


@pytest.mark.parametrize(("env_id", "seeds"), FAST, ids=[e for e, _ in FAST])
def test_potential_at_reset_equals_the_fixed_layout_exact_abstraction(
        env_id: str, seeds: tuple[int, ...]) -> None:
    _check_equal(env_id, seeds)


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "seeds"), SLOW, ids=[e for e, _ in SLOW])
def test_potential_equals_the_exact_abstraction_on_larger_layouts(
        env_id: str, seeds: tuple[int, ...]) -> None:
    _check_equal(env_id, seeds)


def test_potential_follows_the_layout_at_every_reset() -> None:
    """One LayoutPotential across resets: rebuilt per layout, each time the exact Φ of it."""
    from abshape.abstraction.minigrid_layout import LayoutPotential

    env_id = "MiniGrid-FourRooms-v0"
    env = _make(env_id)
    phi = LayoutPotential(env)
    starts = {}
    for n, seed in enumerate((0, 1, 2, 3, 0)):
        env.reset(seed=seed)
        exact, index = _exact_potential(env_id, seed)
        assert index.index(env) == 0  # the model's start state
        starts[seed] = phi(None)
        assert phi.builds == n + 1  # rebuilt at each reset (a new grid), not at each call
        assert phi(None) == starts[seed] and phi.builds == n + 1
        assert starts[seed] == pytest.approx(exact[0], abs=1e-12)
        env.step(2)
        assert phi(None) == pytest.approx(exact[index.index(env)], abs=1e-12)
    assert len(set(starts.values())) > 1  # the layouts differ, so does Φ at their starts


def test_potential_changes_with_the_layout() -> None:
    """Layouts of DoorKey-8x8 put the wall, door and key elsewhere: the tables differ."""
    from abshape.abstraction.minigrid_layout import layout_abstraction

    env = _make("MiniGrid-DoorKey-8x8-v0")
    rooms = []
    for seed in (0, 1, 2, 3):
        env.reset(seed=seed)
        a = layout_abstraction(env)
        rooms.append((a.grid.rows, a.event_doors))
        assert a.mdp.n_states == 14  # 2 rooms x 3 door states x key carried or not, + goal x 2
    assert len(set(rooms)) > 1


def test_shaping_wrapper_with_the_layout_factory_pays_the_per_layout_bonus() -> None:
    """PotentialShaping(potential_factory=...): Φ(s_0) of each layout, F = γΦ(s') − Φ(s)."""
    from abshape.abstraction.minigrid_layout import layout_potential_factory
    from abshape.shaping import PotentialShaping

    env_id = "MiniGrid-DoorKey-5x5-v0"
    env = PotentialShaping(_make(env_id), None, GAMMA, potential_factory=layout_potential_factory())
    for seed in (1, 3):
        exact, index = _exact_potential(env_id, seed)
        _, info = env.reset(seed=seed)
        assert info["potential"] == pytest.approx(exact[0], abs=1e-12)
        last = exact[0]
        for action in (0, 2, 1, 2, 3, 5):
            _, reward, terminated, truncated, info = env.step(action)
            now = exact[index.index(env)]
            assert info["potential"] == pytest.approx(now, abs=1e-12)
            assert reward == pytest.approx(info["raw_reward"] + GAMMA * now - last, abs=1e-12)
            last = now
            if terminated or truncated:
                break


def test_key_corridor_goal_is_picking_up_the_ball() -> None:
    """KeyCorridor (its own step: success is carrying env.obj): goal blocks carry the ball."""
    from abshape.abstraction.minigrid_layout import layout_abstraction

    env = _make("MiniGrid-KeyCorridorS3R3-v0")
    env.reset(seed=0)
    a = layout_abstraction(env)
    assert a.goal_kind == "pickup"
    kinds = a.kinds
    target = [k for k, (_, _, is_target) in enumerate(kinds) if is_target]
    assert len(target) == 1 and kinds[target[0]][0] == "ball"
    goal_blocks = np.flatnonzero(a.goal_blocks)
    assert goal_blocks and all(a.blocks[b][1][1] == target[0] + 1 for b in goal_blocks)
    base = env.unwrapped
    start = a.potential(base)
    # holding the door's key near the locked door is worth more than the start
    key = next(o for o in base.grid.grid if o is not None and o.type == "key")
    base.grid.set(*key.cur_pos, None)
    base.carrying = key
    assert a.potential(base) > start > 0.0


def test_refuses_what_it_cannot_model() -> None:
    from abshape.abstraction.minigrid_layout import LayoutPotential, layout_abstraction

    with pytest.raises(AbshapeError, match="not a MiniGrid env"):
        LayoutPotential(gym.make("FrozenLake-v1"))
    env = _make("MiniGrid-Unlock-v0")
    env.reset(seed=0)
    with pytest.raises(AbshapeError, match=r"overrides MiniGridEnv\.step"):
        layout_abstraction(env)


def test_abshapes_own_generic_learner_trains_the_same_with_the_layout_factory() -> None:
    """train_generic with potential_factory=layout_potential_factory(index=...) (Φ rebuilt at
    every reset, as a table over the index's states) is the same run as with the fixed-layout
    exact potential table."""
    from abshape.abstraction.minigrid_layout import layout_potential_factory
    from abshape.agents.config import TabularConfig
    from abshape.agents.loops import train_generic
    from abshape.envs.minigrid import minigrid_layout_env

    env_id = "MiniGrid-DoorKey-5x5-v0"
    exact, index = _exact_potential(env_id, 0)
    cfg = TabularConfig("active_passive", total_steps=3000, time_limit=60, alpha_start=0.5,
                        alpha_end=0.05, epsilon_start=0.5, eval_every=1000, eval_episodes=1)
    table = train_generic(minigrid_layout_env(env_id, 0), cfg, 0, gamma=GAMMA,
                          potential=exact, obs_index=index.obs_index, n_states=index.n_states)
    factory = train_generic(minigrid_layout_env(env_id, 0), cfg, 0, gamma=GAMMA,
                            potential_factory=layout_potential_factory(index=index),
                            obs_index=index.obs_index, n_states=index.n_states)
    assert int(table.episode_length.size) > 1  # several episodes, so several rebuilds
    np.testing.assert_array_equal(factory.episode_shaped_return, table.episode_shaped_return)
    np.testing.assert_array_equal(factory.q_active, table.q_active)
    np.testing.assert_array_equal(factory.q_passive, table.q_passive)
