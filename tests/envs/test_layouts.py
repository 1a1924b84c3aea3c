"""Training and held-out MiniGrid layouts: disjoint seeds, the pool's draws, held-out success.

Independent expectations: the optimal policy of each held-out layout's exact model (value
iteration on :func:`minigrid_model`) succeeds on every layout; a policy that only turns never
does; layouts compared by MiniGrid's own grid encoding.
"""

from __future__ import annotations

import warnings
from importlib.util import find_spec

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.envs.layouts import (
    HELDOUT_BASE,
    LayoutSplit,
    TrainingLayouts,
    heldout_success,
    parse_layouts,
    shared_layouts,
)

needs_minigrid = pytest.mark.skipif(
    find_spec("minigrid") is None, reason="minigrid is not installed: abshape[minigrid]")


def _make(env_id: str) -> gym.Env:
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id)


def test_training_and_heldout_seeds_are_disjoint_and_reproducible():
    for train in ("random", 1, 7):
        split = LayoutSplit(train, seed=3, n_heldout=60)
        held = split.heldout()
        assert len(held) == len(set(held)) == 60 and min(held) >= HELDOUT_BASE
        pool = split.pool()
        assert len(pool) == len(set(pool)) == (0 if train == "random" else train)
        assert all(0 <= s < HELDOUT_BASE for s in pool)
        rng = np.random.default_rng(0)
        draws = [split.draw(rng) for _ in range(200)]
        assert max(draws) < HELDOUT_BASE
        if pool:
            assert set(draws) == set(pool)  # 200 draws cover a pool of <= 7
        else:
            assert len(set(draws)) == 200  # a new layout every time
    assert LayoutSplit(4, seed=1).pool() == LayoutSplit(4, seed=1).pool()
    assert LayoutSplit(4, seed=1).pool() != LayoutSplit(4, seed=2).pool()


def test_bad_splits_are_refused():
    with pytest.raises(AbshapeError, match="at least 50"):
        LayoutSplit("random", n_heldout=10)
    with pytest.raises(AbshapeError, match="random"):
        parse_layouts("all")
    with pytest.raises(AbshapeError, match=">= 1"):
        parse_layouts("0")


@needs_minigrid
def test_training_layouts_reset_into_the_pool_only():
    split = LayoutSplit(3, seed=5)
    env = TrainingLayouts(_make("MiniGrid-DoorKey-5x5-v0"), split)
    seen = [env.reset()[1]["layout_seed"] for _ in range(30)]
    assert set(seen) == set(split.pool())
    again = TrainingLayouts(_make("MiniGrid-DoorKey-5x5-v0"), split)
    assert [again.reset()[1]["layout_seed"] for _ in range(30)] == seen  # seeded by the split
    plain = _make("MiniGrid-DoorKey-5x5-v0")
    env.reset(seed=11)
    s = env.reset()[1]["layout_seed"]
    plain.reset(seed=s)
    assert np.array_equal(env.unwrapped.grid.encode(), plain.unwrapped.grid.encode())


@needs_minigrid
def test_heldout_success_is_exact_for_the_optimal_policy_and_zero_for_turning():
    from abshape.envs.minigrid import minigrid_model
    from abshape.mdp import value_iteration

    env_id = "MiniGrid-DoorKey-5x5-v0"
    seeds = LayoutSplit("random").heldout()[:4]
    policies = {}
    for s in seeds:
        model = minigrid_model(env_id, s, 0.99)
        policies[s] = (model.index, value_iteration(model.mdp).policy)
    current = {"seed": None}
    env = _make(env_id)

    def optimal(obs, env):
        index, policy = policies[current["seed"]]
        return int(policy[index.index(env)])

    results = []
    for s in seeds:  # one layout at a time, so the policy knows its model
        current["seed"] = s
        results.append(heldout_success(env, optimal, [s]))
    assert all(r.per_layout == (1.0,) and r.kind == "exact" for r in results)
    turning = heldout_success(env, lambda obs, env: 0, seeds)
    assert turning.rate == 0.0 and turning.kind == "exact" and len(turning.per_layout) == 4
    noisy = heldout_success(env, lambda obs, env: int(np.random.default_rng().integers(3)),
                            seeds[:2], deterministic=False, episodes=3)
    assert noisy.kind == "rollouts" and noisy.episodes == 3
    with pytest.raises(AbshapeError, match="training seed"):
        heldout_success(env, lambda obs, env: 0, [5])


@needs_minigrid
def test_shared_layouts_counts_heldout_layouts_equal_to_a_pool_layout():
    env = _make("MiniGrid-DoorKey-5x5-v0")
    split = LayoutSplit(20, seed=0)

    def key(s):
        env.reset(seed=s)
        b = env.unwrapped
        return (b.grid.encode().tobytes(), tuple(int(v) for v in b.agent_pos), int(b.agent_dir))

    train = {key(s) for s in split.pool()}
    expected = sum(key(s) in train for s in split.heldout())
    assert shared_layouts(env, split) == expected
    assert shared_layouts(env, LayoutSplit("random")) == 0
