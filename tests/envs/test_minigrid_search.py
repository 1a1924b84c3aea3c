"""The search's fast paths and its parallel frontier build the model a plain search builds.

Independent expectation: a breadth-first search written here in the plainest way (every
action from a full restore of the state's key tuple, ``MiniGridIndex._restore`` with no known
current state; the successor read as a key tuple by ``MiniGridIndex._key``, MiniGrid's view
rendered as usual), numbering states in the order found. The model of
:func:`minigrid_model` must have the same states in the same order, the same successors and
the same end kinds, whether it is searched in one process or over forked workers (whose
thresholds are lowered here so that small layouts go parallel, in many chunks).
"""

from __future__ import annotations

from importlib.util import find_spec
from typing import Any

import numpy as np
import pytest

from abshape.core import AbshapeError

pytestmark = pytest.mark.skipif(
    find_spec("minigrid") is None,
    reason="minigrid is not installed (pip install 'abshape[minigrid]')")

IDS = ("MiniGrid-DoorKey-5x5-v0", "MiniGrid-KeyCorridorS3R1-v0", "MiniGrid-Fetch-6x6-N2-v0",
       "MiniGrid-PutNear-6x6-N2-v0", "MiniGrid-LavaGapS6-v0", "box room")
SLOW_IDS = ("MiniGrid-ObstructedMaze-1Dl-v0", "MiniGrid-ObstructedMaze-1Dlh-v0",
            "MiniGrid-KeyCorridorS3R2-v0", "MiniGrid-DoorKey-8x8-v0")


def _make(env_id: str) -> Any:
    """The env of an id; "box room": a 3x2 room and a box that holds a key."""
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the ids)

    if env_id != "box room":
        return gym.make(env_id)
    from minigrid.core.grid import Grid
    from minigrid.core.mission import MissionSpace
    from minigrid.core.world_object import Box, Key
    from minigrid.minigrid_env import MiniGridEnv

    class BoxRoom(MiniGridEnv):
        def __init__(self) -> None:
            super().__init__(MissionSpace(mission_func=lambda: "open the box"), width=5,
                             height=4, max_steps=50)

        def _gen_grid(self, width: int, height: int) -> None:
            self.grid = Grid(width, height)
            self.grid.wall_rect(0, 0, width, height)
            self.put_obj(Box("red", Key("blue")), 3, 1)
            self.agent_pos, self.agent_dir = (1, 1), 0

    return BoxRoom()


def plain_search(env_id: str, layout_seed: int, index: Any) -> tuple[list[tuple[int, ...]],
                                                                      list[int], list[int]]:
    """States (key tuples, in the order found), successors and end kinds, the plain way."""
    from abshape.envs.minigrid.layout import END_TYPES, ENDED_FAILURE, ENDED_GOAL

    base = _make(env_id).unwrapped
    base.reset(seed=layout_seed)
    keys = [index._key(base)]
    ids = {keys[0]: 0}
    ends = [0]
    nxt: list[int] = []
    kinds: list[int] = []
    for i in range(10**9):
        if i == len(keys):
            break
        if ends[i]:
            nxt += [i] * 7
            kinds += [ends[i]] * 7
            continue
        for a in range(7):
            index._restore(base, keys[i])
            base.step_count = 0
            _, reward, terminated, _, _ = base.step(a)
            key, kind = index._key(base), 0
            if terminated:
                kind = 1 if float(reward) > 0 else 2
                tile = index.static[key[0]]
                if tile is None or tile[0] not in END_TYPES:
                    key = (*key, ENDED_GOAL if kind == 1 else ENDED_FAILURE)
            j = ids.setdefault(key, len(keys))
            if j == len(keys):
                keys.append(key)
                ends.append(kind)
            nxt.append(j)
            kinds.append(kind)
    return keys, nxt, kinds


@pytest.fixture
def parallel_soon(monkeypatch: pytest.MonkeyPatch) -> None:
    """The parallel frontier after 40 expansions, in chunks of 32 states."""
    from abshape.envs.minigrid import frontier

    monkeypatch.setattr(frontier, "PARALLEL_AFTER", 40)
    monkeypatch.setattr(frontier, "CHUNK", 32)


def _check_against_plain(env_id: str, layout_seed: int) -> None:
    from abshape.envs.minigrid import minigrid_model

    one = minigrid_model(_make(env_id), layout_seed, 0.9)
    keys, nxt, kinds = plain_search(env_id, layout_seed, one.index)
    assert one.mdp.n_states == len(keys) > 40
    assert list(one.index.keys) == keys
    assert one.mdp.next_state.tolist() == nxt
    assert one.index.entry_kind.tolist() == kinds
    two = minigrid_model(_make(env_id), layout_seed, 0.9, workers=2)
    assert list(two.index.keys.codes) == list(one.index.keys.codes)
    for a, b in ((two.mdp.next_state, one.mdp.next_state), (two.mdp.reward, one.mdp.reward),
                 (two.mdp.terminated, one.mdp.terminated),
                 (two.index.entry_kind, one.index.entry_kind)):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("env_id", IDS)
def test_sequential_and_parallel_models_are_the_plain_search(env_id: str,
                                                             parallel_soon: None) -> None:
    for layout_seed in (0, 1):
        _check_against_plain(env_id, layout_seed)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", SLOW_IDS)
def test_bigger_models_are_the_plain_search(env_id: str, parallel_soon: None) -> None:
    for layout_seed in (0, 1):
        _check_against_plain(env_id, layout_seed)


def test_the_parallel_search_refuses_and_reports_where_the_sequential_one_does(
        parallel_soon: None, monkeypatch: pytest.MonkeyPatch) -> None:
    from minigrid.envs.empty import EmptyEnv

    from abshape.envs.minigrid import SearchProgress, minigrid_model, search

    monkeypatch.setattr(search, "PROGRESS_EVERY", 64)

    class PaysAtACell(EmptyEnv):
        """Pays 0.5 without ending the episode on entering (9, 9): deep in the search."""

        def step(self, action: Any) -> Any:
            obs, reward, terminated, truncated, info = super().step(action)
            if tuple(int(v) for v in self.agent_pos) == (9, 9) and not terminated:
                reward = 0.5
            return obs, reward, terminated, truncated, info

    messages = []
    for workers in (1, 2):
        with pytest.raises(AbshapeError) as err:
            minigrid_model(PaysAtACell(size=16), 0, 0.9, workers=workers)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "pays 0.5 without ending the episode" in messages[0]
    for workers in (1, 2):
        with pytest.raises(AbshapeError, match="more than 300 reachable states"):
            minigrid_model("MiniGrid-DoorKey-6x6-v0", 0, 0.9, max_states=300, workers=workers)
    seen: list[list[SearchProgress]] = [[], []]
    for workers in (1, 2):
        m = minigrid_model("MiniGrid-DoorKey-6x6-v0", 0, 0.9, workers=workers,
                           progress=seen[workers - 1].append)
    assert [p[:2] for p in seen[0]] == [p[:2] for p in seen[1]]
    assert seen[0][-1].expanded == 1280 and m.mdp.n_states == 1294
    with pytest.raises(AbshapeError, match="workers is 0; it must be an integer >= 1"):
        minigrid_model("MiniGrid-DoorKey-5x5-v0", 0, 0.9, workers=0)
