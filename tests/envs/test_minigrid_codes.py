"""The integer codes of MiniGrid states, the default search bound and the search's progress.

Independent expectations: the key tuples read from live envs (``MiniGridIndex._key`` on random
walks) and their decoding one by one; a hand-made codec whose codes pass 2**62; the physical
memory (monkeypatched) divided by the bytes a state.
"""

from __future__ import annotations

from importlib.util import find_spec

import numpy as np
import pytest

from abshape.core import AbshapeError

HAVE_MINIGRID = find_spec("minigrid") is not None
needs_minigrid = pytest.mark.skipif(
    not HAVE_MINIGRID, reason="minigrid is not installed (pip install 'abshape[minigrid]')")


def test_codes_round_trip_and_decode_all_agrees_with_one_by_one() -> None:
    from abshape.envs.minigrid.codes import KeyCodec, StateKeys
    from abshape.envs.minigrid.layout import ENDED_FAILURE, ENDED_GOAL, GONE

    rng = np.random.default_rng(0)
    for codec in (KeyCodec(64, 1, 1), KeyCodec(625, 6, 9)):  # the second passes 2**62
        keys = []
        for _ in range(200):
            k = [int(rng.integers(codec.n_cells)), int(rng.integers(4)),
                 *(int(x) for x in rng.integers(0, 3, codec.n_doors)),
                 *(int(x) for x in rng.integers(GONE, codec.n_cells, codec.n_objects))]
            end = rng.integers(3)
            keys.append(tuple(k) if end == 0 else (*k, ENDED_GOAL if end == 1 else
                                                   ENDED_FAILURE))
        codes = [codec.encode(k) for k in keys]
        assert all(c is not None for c in codes) and len(set(codes)) == len(set(keys))
        assert [codec.decode(c) for c in codes] == keys  # type: ignore[arg-type]
        assert all((c < 0) == (len(k) > codec.length)  # type: ignore[operator]
                   for c, k in zip(codes, keys, strict=True))
        sk = StateKeys(codes, codec)  # type: ignore[arg-type]
        rows = sk.array()
        for k, row in zip(keys, rows, strict=True):
            assert tuple(int(x) for x in row[:codec.length]) == k[:codec.length]
            assert int(row[-1]) == (k[-1] if len(k) > codec.length else 0)
        assert list(sk) == keys and sk == keys and sk[3] == keys[3]
    assert max(abs(c) for c in codes) >= 2**62  # type: ignore[type-var]
    codec = KeyCodec(64, 1, 1)
    assert codec.encode((64, 0, 0, 0)) is None and codec.encode((0, 0, 3, 0)) is None
    assert codec.encode((0, 0, 0, GONE - 1)) is None and codec.encode((0, 0, 0)) is None


@needs_minigrid
@pytest.mark.parametrize("env_id", ["MiniGrid-DoorKey-6x6-v0", "MiniGrid-ObstructedMaze-1Dlh-v0",
                                    "MiniGrid-KeyCorridorS3R1-v0"])
def test_the_codes_are_the_keys_of_live_states(env_id: str) -> None:
    import gymnasium as gym

    from abshape.envs.minigrid import minigrid_model

    m = minigrid_model(env_id, 0, 0.99)
    index = m.index
    env = gym.make(env_id)
    env.reset(seed=0)
    code = index.coder(env.unwrapped)
    rng = np.random.default_rng(1)
    for _ in range(400):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(7)))
        key = index._key(env.unwrapped)  # the tuple, read from the env
        c = index.codec.encode(key)
        assert c == code() and index.codec.decode(c) == key
        if not terminated:
            assert index.keys[index.index(env)] == key
        if terminated or truncated:
            env.reset(seed=0)
    arr = index.keys.array()
    assert arr.shape == (m.mdp.n_states, index.codec.length + 1)
    for i in range(0, m.mdp.n_states, 97):
        k = index.keys[i]
        assert tuple(int(x) for x in arr[i, :len(k)]) == k


def test_the_default_bound_is_half_the_physical_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    import abshape.validation as validation
    from abshape.envs.minigrid import (
        BYTES_PER_STATE,
        DEFAULT_MAX_STATES,
        default_max_states,
        memory_estimate,
    )

    monkeypatch.setattr(validation, "physical_memory", lambda: 2 * 1000 * BYTES_PER_STATE)
    assert default_max_states() == 1000
    monkeypatch.setattr(validation, "physical_memory", lambda: None)
    assert default_max_states() == DEFAULT_MAX_STATES
    assert memory_estimate(2**20 // BYTES_PER_STATE * 3) == "~3 MiB"


@needs_minigrid
def test_the_refusal_over_the_bound_gives_the_estimate_and_progress_is_reported(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from abshape.envs.minigrid import BYTES_PER_STATE, SearchProgress, minigrid_model, search

    monkeypatch.setattr(search, "PROGRESS_EVERY", 1000)

    with pytest.raises(AbshapeError, match=rf"more than 100 reachable states .* ~0 MiB \(about "
                                           rf"{BYTES_PER_STATE} bytes a state\).*--max-states"):
        minigrid_model("MiniGrid-DoorKey-6x6-v0", 0, 0.9, max_states=100)
    seen: list[SearchProgress] = []
    m = minigrid_model("MiniGrid-DoorKey-8x8-v0", 0, 0.9, progress=seen.append)
    assert seen[0].found == 1 and seen[0].expanded == 0 and seen[0].bound == m.estimate
    assert [p.expanded for p in seen[1:]] == [1000 * (i + 1) for i in range(9)]
    assert m.mdp.n_states == 9210
    assert all(p.found <= m.mdp.n_states for p in seen)
