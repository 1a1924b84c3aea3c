"""The direct view (abshape.envs.minigrid.wrappers.view_obs) is MiniGrid's gen_obs, exactly."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("minigrid")

from abshape.envs.minigrid.wrappers import fast_view, view_obs  # noqa: E402

ENVS = [("MiniGrid-DoorKey-8x8-v0", {}), ("MiniGrid-MultiRoom-N4-S5-v0", {}),
        ("MiniGrid-KeyCorridorS3R3-v0", {}), ("MiniGrid-FourRooms-v0", {}),
        ("MiniGrid-ObstructedMaze-1Dl-v0", {}), ("MiniGrid-LavaGapS7-v0", {}),
        ("MiniGrid-DoorKey-6x6-v0", {"agent_view_size": 5}),
        ("MiniGrid-DoorKey-8x8-v0", {"see_through_walls": True})]


def _minigrid_view(base: Any) -> dict[str, Any]:
    out: dict[str, Any] = type(base).gen_obs(base)  # the class's own, not the instance's
    return out


@pytest.mark.parametrize(("env_id", "kwargs"), ENVS)
def test_view_is_gen_obs_along_random_walks(env_id: str, kwargs: dict[str, Any]) -> None:
    kwargs = dict(kwargs)
    """Every action (pickups, drops, toggles, doors opened), every direction, grid edges."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        see_through = kwargs.pop("see_through_walls", False)
        env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    base.see_through_walls = see_through
    rng = np.random.default_rng(0)
    checked = 0
    for episode in range(4):
        env.reset(seed=episode)
        for _ in range(150):
            mine, theirs = view_obs(base), _minigrid_view(base)
            np.testing.assert_array_equal(mine["image"], theirs["image"])
            assert mine["image"].dtype == theirs["image"].dtype
            assert (mine["direction"], mine["mission"]) == (theirs["direction"],
                                                            theirs["mission"])
            checked += 1
            _, _, term, trunc, _ = env.step(int(rng.integers(base.action_space.n)))
            if term or trunc:
                break
    assert checked > 100


def test_fast_view_env_steps_as_the_plain_env() -> None:
    plain = gym.make("MiniGrid-KeyCorridorS3R3-v0")
    fast = fast_view(gym.make("MiniGrid-KeyCorridorS3R3-v0"))
    assert "gen_obs" in vars(fast.unwrapped) and "gen_obs" not in vars(plain.unwrapped)
    a, _ = plain.reset(seed=3)
    b, _ = fast.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(300):
        np.testing.assert_array_equal(a["image"], b["image"])
        act = int(rng.integers(7))
        a, ra, ta, ua, _ = plain.step(act)
        b, rb, tb, ub, _ = fast.step(act)
        assert (ra, ta, ua) == (rb, tb, ub)
        if ta or ua:
            a, _ = plain.reset(seed=4)
            b, _ = fast.reset(seed=4)


def test_fast_view_leaves_other_views_alone() -> None:
    """An env class with its own gen_obs keeps it; a non-MiniGrid env is returned untouched."""
    from minigrid.envs import EmptyEnv

    class OwnView(EmptyEnv):  # type: ignore[misc]
        def gen_obs(self) -> dict[str, Any]:
            return {"image": np.zeros((7, 7, 3), np.uint8), "direction": 0, "mission": ""}

    own = OwnView()
    assert "gen_obs" not in vars(fast_view(own))
    cart = gym.make("CartPole-v1")
    assert fast_view(cart) is cart and "gen_obs" not in vars(cart.unwrapped)


def test_fast_view_survives_copies() -> None:
    import copy
    import pickle

    env = fast_view(gym.make("MiniGrid-DoorKey-8x8-v0"))
    env.reset(seed=5)
    twin = copy.deepcopy(env)
    env.step(2)  # the original moves; the copy's view must stay its own
    for other in (twin, pickle.loads(pickle.dumps(twin))):
        base = other.unwrapped
        np.testing.assert_array_equal(base.gen_obs()["image"], _minigrid_view(base)["image"])
    assert not np.array_equal(twin.unwrapped.gen_obs()["image"], env.unwrapped.gen_obs()["image"])


def test_layouts_envs_render_the_view_directly() -> None:
    """``abshape env --layouts`` and ``reproduce minigrid`` train and evaluate on the direct
    view, whose observations are MiniGrid's own."""
    pytest.importorskip("torch")
    from abshape.experiments.envs_layouts import heldout_envs, plan_layouts_run, training_env

    plan = plan_layouts_run("MiniGrid-DoorKey-5x5-v0", layouts="random", steps=10, seeds=[0],
                            bonus="count")
    env = training_env(plan, 0, 0)
    held, _ = heldout_envs(plan)
    for e in (env, held[0]):
        assert "gen_obs" in vars(e.unwrapped)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        np.testing.assert_array_equal(obs, _minigrid_view(env.unwrapped)["image"])
        obs = env.step(2)[0]
