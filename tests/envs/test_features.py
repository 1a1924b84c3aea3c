"""State features for SB3: MiniGrid's one-hot blocks, grid cells, and the IndexFeatures wrapper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.envs.features import IndexFeatures, one_hot
from abshape.envs.minigrid import DOOR_STATES


def test_one_hot_rows_and_the_zero_row():
    assert one_hot(np.array([1, -1]), 2).tolist() == [[0.0, 1.0], [0.0, 0.0]]
    assert one_hot(np.array([], dtype=np.int64), 3).shape == (0, 3)
    with pytest.raises(AbshapeError, match="out of range"):
        one_hot(np.array([3]), 3)


def _decode(row: np.ndarray, w: int, h: int, n_doors: int, n_objects: int) -> tuple:
    """The state a feature row codes, read back block by block (the layout the docstring gives)."""
    at = 0

    def block(n: int) -> np.ndarray:
        nonlocal at
        b = row[at:at + n]
        at += n
        return b

    x, y, d = (int(block(n).argmax()) for n in (w, h, 4))
    doors = tuple(DOOR_STATES[int(block(3).argmax())] for _ in range(n_doors))
    objects = []
    for _ in range(n_objects):
        carried, ox, oy = block(1), block(w), block(h)
        objects.append(None if carried[0] == 1 else (int(ox.argmax()), int(oy.argmax())))
        assert (carried[0] == 1) == (ox.sum() == oy.sum() == 0)
    assert at == len(row)
    return (x, y), d, doors, tuple(objects)


@pytest.mark.parametrize("env_id", ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"])
def test_minigrid_features_code_every_state_as_the_index_describes_it(env_id):
    pytest.importorskip("minigrid")
    from abshape.envs.minigrid import minigrid_model

    index = minigrid_model(env_id, layout_seed=0, gamma=0.9).index
    f = index.features()
    n_doors = len(index.door_cells)
    n_objects = sum(index.group_sizes)
    assert f.dtype == np.float32 and f.shape == (
        index.n_states, index.width + index.height + 4 + 3 * n_doors
        + n_objects * (1 + index.width + index.height))
    assert len({r.tobytes() for r in f}) == index.n_states  # distinct states, distinct rows
    for i in range(index.n_states):
        s = index.state(i)  # the index's own description, decoded independently
        pos, d, doors, objects = _decode(f[i], index.width, index.height, n_doors, n_objects)
        assert (pos, d) == (s.pos, s.dir)
        assert doors == tuple(state for _, state in s.doors)
        on_grid = sorted(o for o in objects if o is not None)
        assert on_grid == sorted(xy for _, _, xy in s.objects)
        assert (None in objects) == (s.carrying is not None)


def test_index_features_observes_the_tables_row_and_leaves_the_rest_alone():
    table = np.arange(16 * 3, dtype=np.float32).reshape(16, 3)
    plain = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    wrapped = IndexFeatures(gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True), table)
    assert wrapped.observation_space == gym.spaces.Box(0.0, 47.0, (3,), np.float32)
    s, _ = plain.reset(seed=3)
    o, _ = wrapped.reset(seed=3)
    for a in [1, 2, 2, 1, 0, 3, 2, 1] * 3:
        s, r, term, trunc, _ = plain.step(a)
        o, r2, term2, trunc2, _ = wrapped.step(a)
        assert np.array_equal(o, table[s]) and (r, term, trunc) == (r2, term2, trunc2)
        if term or trunc:
            s, _ = plain.reset()
            o, _ = wrapped.reset()


def test_index_features_refuses_a_table_that_does_not_fit():
    env = gym.make("FrozenLake-v1", map_name="4x4")
    with pytest.raises(AbshapeError, match=r"not Discrete\(15\)"):
        IndexFeatures(env, np.zeros((15, 2)))
    with pytest.raises(AbshapeError, match="2-D"):
        IndexFeatures(env, np.zeros(16))
    with pytest.raises(AbshapeError, match="not Discrete"):
        IndexFeatures(gym.make("CartPole-v1"), np.zeros((4, 2)))
