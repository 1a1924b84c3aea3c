"""MiniGrid layouts as exact models, checked against MiniGrid's own simulator.

Independent expectations: random walks in the real (rendering) env step by step against the
model; shortest goal distances from a plain breadth-first search over the real env's dynamics
(states restored with MiniGrid's own ``Grid.decode``, not with the model's restore); state counts
and distances counted by hand on tiny layouts.
"""

from __future__ import annotations

import math
import sys
import warnings
from collections import deque
from importlib.util import find_spec
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.mdp import goal_entries, value_iteration

HAVE_MINIGRID = find_spec("minigrid") is not None
needs_minigrid = pytest.mark.skipif(
    not HAVE_MINIGRID, reason="minigrid is not installed (pip install 'abshape[minigrid]')")

if HAVE_MINIGRID:
    from abshape.envs.minigrid import MiniGridIndexEnv, minigrid_model

SEED = 3
ENVS = ["MiniGrid-FourRooms-v0", "MiniGrid-MultiRoom-N4-S5-v0", "MiniGrid-DoorKey-8x8-v0",
        "MiniGrid-LavaGapS7-v0"]


def _make(env_id: str, **kwargs: Any) -> gym.Env:
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    with warnings.catch_warnings():  # MultiRoom-N4-S5-v0 is "out of date" (it is what we test)
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make(env_id, **kwargs)


def _real_kind(env: gym.Env, terminated: bool) -> str:
    if not terminated:
        return "none"
    base = env.unwrapped
    cell = base.grid.get(*base.agent_pos)
    return "goal" if cell is not None and cell.type == "goal" else "failure"


def _real_goal_distance(env: gym.Env, seed: int) -> int | None:
    """Fewest actions from the start to the goal, by BFS over the real env's dynamics.

    Each state is stored as MiniGrid's own encoding (grid, agent, carried object) and restored
    with ``Grid.decode`` before every expansion; nothing of abshape's model is used.
    """
    from minigrid.core.grid import Grid
    from minigrid.core.world_object import WorldObj

    env.reset(seed=seed)
    base = env.unwrapped

    def snapshot() -> tuple[bytes, tuple[int, int], int, tuple[int, ...] | None]:
        carry = None if base.carrying is None else tuple(base.carrying.encode())
        pos = (int(base.agent_pos[0]), int(base.agent_pos[1]))
        return base.grid.encode().tobytes(), pos, int(base.agent_dir), carry

    shape = base.grid.encode().shape
    start = snapshot()
    depth = {start: 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        for a in range(7):
            base.grid, _ = Grid.decode(np.frombuffer(s[0], dtype=np.uint8).reshape(shape))
            base.agent_pos, base.agent_dir = s[1], s[2]
            base.carrying = None if s[3] is None else WorldObj.decode(*s[3])
            base.step_count = 0
            _, reward, terminated, _, _ = base.step(a)
            if terminated:
                if float(reward) > 0:
                    return depth[s] + 1
                continue
            s2 = snapshot()
            if s2 not in depth:
                depth[s2] = depth[s] + 1
                queue.append(s2)
    return None


def _tiny_env_class() -> Any:
    from minigrid.core.grid import Grid
    from minigrid.core.mission import MissionSpace
    from minigrid.core.world_object import Box, Door, Goal, Key
    from minigrid.minigrid_env import MiniGridEnv

    class Tiny(MiniGridEnv):
        """A corridor ``agent | door | goal`` (5x3), optionally with a key or a box."""

        def __init__(self, door: str = "closed", extra: str | None = None, **kw: Any) -> None:
            self.door, self.extra = door, extra
            super().__init__(MissionSpace(mission_func=lambda: "reach the goal"),
                             width=5 if extra is None else 6, height=3, max_steps=50, **kw)

        def _gen_grid(self, width: int, height: int) -> None:
            self.grid = Grid(width, height)
            self.grid.wall_rect(0, 0, width, height)
            off = 0 if self.extra is None else 1
            self.put_obj(Door("yellow", is_locked=self.door == "locked"), 2 + off, 1)
            self.put_obj(Goal(), 3 + off, 1)
            if self.extra == "key":
                self.put_obj(Key("yellow"), 1, 1)
            elif self.extra == "box":
                self.put_obj(Box("red"), 1, 1)
            self.agent_pos, self.agent_dir = (1 + off, 1), 0

    return Tiny


# ---------------------------------------------------------------------------- tiny layouts
@needs_minigrid
def test_empty_room_counted_by_hand() -> None:
    m = minigrid_model("MiniGrid-Empty-5x5-v0", layout_seed=0, gamma=0.9)
    # 3x3 inside, goal at (3, 3): 8 cells x 4 directions, plus the goal entered facing right
    # (from (2, 3)) or down (from (3, 2))
    assert m.mdp.n_states == 8 * 4 + 2
    assert m.mdp.n_actions == 7 and m.mdp.nnz == 34 * 7
    assert m.index.state(0).pos == (1, 1) and m.index.state(0).dir == 0
    goal = {(s.pos, s.dir) for s in map(m.index.state, range(34)) if s.pos == (3, 3)}
    assert goal == {((3, 3), 0), ((3, 3), 1)}
    # forward, forward, right, forward, forward: the 5th action enters the goal, reward 1
    assert value_iteration(m.mdp).values[0] == pytest.approx(0.9 ** 4, abs=1e-9)
    assert _real_goal_distance(_make("MiniGrid-Empty-5x5-v0"), 0) == 5


@needs_minigrid
def test_closed_door_counted_by_hand() -> None:
    env = _tiny_env_class()()
    m = minigrid_model(env, layout_seed=0, gamma=0.9)
    # before the door: 4 directions x door open/closed; on the (open) door: 4 directions;
    # on the goal: entered facing right
    assert m.mdp.n_states == 4 * 2 + 4 + 1
    # toggle, forward, forward
    assert value_iteration(m.mdp).values[0] == pytest.approx(0.9 ** 2, abs=1e-9)
    doors = {m.index.state(i).doors for i in range(m.mdp.n_states)}
    assert doors == {(((2, 1), "closed"),), (((2, 1), "open"),)}


@needs_minigrid
def test_locked_door_and_key_counted_by_hand() -> None:
    env = _tiny_env_class()(door="locked", extra="key")
    m = minigrid_model(env, layout_seed=0, gamma=0.9)
    # corridor x = 1..4 at y = 1: key on 1, agent on 2, door on 3, goal on 4. A cell holds the
    # agent or the key, never both; the key can lie on 1 or 2 (not on the door or the goal) or
    # be carried; the goal is entered facing right.
    # Door locked: key on 1, agent on 2; key carried, agent on 1 or 2; key on 2, agent on 1:
    #   (1 + 2 + 1) x 4 = 16.
    # Door closed (unlocked, closed again): the same 16.
    # Door open: key carried, agent on 1, 2 or the door: 12, + goal 1; key on 1, agent on 2 or
    #   the door: 8, + goal 1; key on 2 (dropped from 1 or from the door), agent on 1 or the
    #   door: 8, + goal 1: 31.
    assert m.mdp.n_states == 16 + 16 + 31
    # left, left (face the key), pickup, right, right, toggle (unlock), forward, forward
    assert value_iteration(m.mdp).values[0] == pytest.approx(0.9 ** 7, abs=1e-9)
    carried = [m.index.state(i).carrying for i in range(m.mdp.n_states)]
    assert carried.count(("key", "yellow")) == 8 + 8 + 13
    assert _real_goal_distance(_tiny_env_class()(door="locked", extra="key"), 0) == 8


# ---------------------------------------------------------------------------- the four envs
@pytest.fixture(scope="module")
def models() -> dict[str, Any]:
    return {env_id: minigrid_model(_make(env_id), SEED, gamma=0.99) for env_id in ENVS}


@needs_minigrid
@pytest.mark.parametrize("env_id", ENVS)
def test_random_walks_follow_the_simulator(env_id: str, models: dict[str, Any]) -> None:
    model = models[env_id]
    mdp, index = model.mdp, model.index
    greedy = value_iteration(mdp).q_values.argmax(axis=1)
    env = _make(env_id)  # the plain env, rendering its view, not the one the model was built on
    env.reset(seed=SEED)
    rng = np.random.default_rng(0)
    s = index.index(env)
    assert s == mdp.start_state() == 0
    kinds = {"none": 0, "goal": 0, "failure": 0}
    doors_seen, carried_seen = set(), set()
    for _ in range(1500):
        # half the steps follow the optimal policy, so that keys, doors and goals are reached
        a = int(greedy[s]) if rng.random() < 0.5 else int(rng.integers(7))
        _, reward, terminated, truncated, _ = env.step(a)
        s2 = index.index(env)
        k = s * 7 + a
        assert mdp.next_state[k] == s2, (env_id, index.state(s), a)
        assert bool(mdp.terminated[k]) == terminated
        kind = _real_kind(env, terminated)
        assert index.end_kind(s, a) == kind
        assert (float(reward) > 0) == (kind == "goal")
        assert (mdp.reward[k] == 1.0) == (kind == "goal")
        kinds[kind] += 1
        doors_seen.add(index.state(s2).doors)
        carried_seen.add(index.state(s2).carrying)
        s = s2
        if terminated or truncated:
            env.reset(seed=SEED)
            s = index.index(env)
            assert s == 0
    assert kinds["goal"] > 0
    if env_id == "MiniGrid-LavaGapS7-v0":
        assert kinds["failure"] > 0
    if env_id == "MiniGrid-DoorKey-8x8-v0":  # the key was carried and the door unlocked
        assert ("key", "yellow") in carried_seen and len(doors_seen) >= 2


@needs_minigrid
@pytest.mark.parametrize("env_id", ENVS)
def test_goal_entries_are_the_goal_kind(env_id: str, models: dict[str, Any]) -> None:
    mdp, index = models[env_id].mdp, models[env_id].index
    from_goal = np.repeat(index.goal_states(), 7)
    np.testing.assert_array_equal(goal_entries(mdp), (index.entry_kind == 1) & ~from_goal)
    assert mdp.terminated.tolist() == (index.entry_kind != 0).tolist()
    assert np.all(mdp.prob == 1.0)


@needs_minigrid
def test_lava_gap_value_by_real_bfs(models: dict[str, Any]) -> None:
    m = models["MiniGrid-LavaGapS7-v0"]
    d = _real_goal_distance(_make("MiniGrid-LavaGapS7-v0"), SEED)
    assert d is not None
    assert value_iteration(m.mdp).values[0] == pytest.approx(0.99 ** (d - 1), abs=1e-9)


@needs_minigrid
@pytest.mark.parametrize("env_id", ENVS)
def test_optimal_path_replays_in_the_real_env(env_id: str, models: dict[str, Any]) -> None:
    """The model's optimal value γ^(d-1) is achieved in the real env in exactly d steps."""
    m = models[env_id]
    sol = value_iteration(m.mdp)
    d = 1 + round(math.log(sol.values[0]) / math.log(0.99))
    assert sol.values[0] == pytest.approx(0.99 ** (d - 1), abs=1e-9)
    env = _make(env_id)
    env.reset(seed=SEED)
    s = 0
    for step in range(1, d + 1):
        _, reward, terminated, _, _ = env.step(int(sol.q_values[s].argmax()))
        s = m.index.index(env)
        assert terminated == (step == d)
    assert _real_kind(env, True) == "goal" and float(reward) > 0


@needs_minigrid
@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENVS)
def test_value_is_the_real_bfs_distance(env_id: str, models: dict[str, Any]) -> None:
    d = _real_goal_distance(_make(env_id), SEED)
    assert d is not None
    v = value_iteration(models[env_id].mdp).values[0]
    assert v == pytest.approx(0.99 ** (d - 1), abs=1e-9)


# ---------------------------------------------------------------------------- fast stepping
@needs_minigrid
@pytest.mark.parametrize(("env_id", "kwargs"), [
    ("MiniGrid-DoorKey-8x8-v0", {"max_steps": 40}),          # MiniGrid's own truncation
    ("MiniGrid-LavaGapS7-v0", {"max_episode_steps": 25}),   # a TimeLimit wrapper
    ("MiniGrid-MultiRoom-N4-S5-v0", {}),
])
def test_fast_env_gives_the_plain_trajectories(env_id: str, kwargs: dict, models: dict) -> None:
    index = models[env_id].index
    plain = _make(env_id, **kwargs)
    fast = MiniGridIndexEnv(_make(env_id, **kwargs), index)
    assert fast.observation_space == gym.spaces.Discrete(index.n_states)
    rng = np.random.default_rng(1)
    plain.reset(seed=SEED)
    obs, _ = fast.reset(seed=123)  # the seed is ignored: the layout is pinned
    assert obs == 0
    ends = 0
    for _ in range(600):
        a = int(rng.integers(7))
        _, r1, te1, tr1, _ = plain.step(a)
        obs, r2, te2, tr2, _ = fast.step(a)
        pb, fb = plain.unwrapped, fast.unwrapped
        assert (tuple(map(int, pb.agent_pos)), int(pb.agent_dir)) == \
            (tuple(map(int, fb.agent_pos)), int(fb.agent_dir))
        assert (r1, te1, tr1) == (r2, te2, tr2)
        assert obs == index.index(plain)
        if te1 or tr1:
            ends += 1
            plain.reset(seed=SEED)
            assert fast.reset()[0] == index.index(plain) == 0
    assert ends >= 3
    with pytest.raises(AbshapeError, match="before reset"):
        MiniGridIndexEnv(_make(env_id, **kwargs), index).step(0)


@needs_minigrid
def test_training_env_with_minigrids_own_reward_is_the_model() -> None:
    """``--goal-reward minigrid``: the live training env, transition by transition, is the model.

    Random episodes through the fast reset (``set_state(base, 0)``), lava, the goal and the time
    limit: s' and ``terminated`` are the exact model's, the reward is MiniGrid's formula
    1 - 0.9 t / max_steps on the goal entries (t counted from the reset) and 0 elsewhere, and
    ``truncated`` holds exactly at t = T. (The generic path's Q-learning collapse on LavaGapS7
    with this reward is Q-learning's, not the env's: no transition differs.)
    """
    from abshape.experiments.envs import load_env_model

    model = load_env_model("MiniGrid-LavaGapS7-v0", goal_reward="minigrid")
    mdp, T = model.mdp, model.time_limit
    max_steps = 4 * 7 * 7  # LavaGapEnv's own limit, 4 size^2
    assert T == max_steps == 196
    greedy = value_iteration(mdp).q_values.argmax(axis=1)
    env = model.make_env()
    rng = np.random.default_rng(0)
    ends = {"goal": 0, "lava": 0, "limit": 0}
    for episode in range(60):
        s, _ = env.reset(seed=episode)
        assert s == 0
        kind = episode % 3  # 0: never forward (to the limit); 1: half optimal; 2: random
        for t in range(1, T + 1):
            a = int(rng.choice([0, 1, 3, 4, 5, 6])) if kind == 0 else \
                int(greedy[s]) if kind == 1 and rng.random() < 0.5 else int(rng.integers(7))
            s2, r, terminated, truncated, _ = env.step(a)
            k = s * 7 + a
            assert (s2, terminated) == (int(mdp.next_state[k]), bool(mdp.terminated[k]))
            goal = bool(model.goal[k])
            assert float(r) == pytest.approx(1 - 0.9 * t / max_steps if goal else 0.0, abs=1e-12)
            assert truncated == (t == T)
            if terminated or truncated:
                ends["goal" if goal else "lava" if terminated else "limit"] += 1
                break
            s = s2
    assert min(ends.values()) > 0, ends


# ---------------------------------------------------------------------------- errors
@needs_minigrid
@pytest.mark.parametrize("env_id", ["MiniGrid-DoorKey-8x8-v0", "MiniGrid-MultiRoom-N4-S5-v0"])
def test_set_state_round_trip_on_another_env(env_id: str, models: dict[str, Any]) -> None:
    """Every state put into a fresh env reads back as itself; a real step from it is the model's."""
    mdp, index = models[env_id].mdp, models[env_id].index
    env = _make(env_id)
    env.reset(seed=SEED)
    rng = np.random.default_rng(2)
    for i in range(index.n_states):
        index.set_state(env, i)
        assert index.index(env) == i
    for i in rng.integers(index.n_states, size=300):
        if index.goal_states()[i]:
            continue
        a = int(rng.integers(7))
        index.set_state(env, int(i))
        _, _, terminated, _, _ = env.step(a)
        assert index.index(env) == mdp.next_state[i * 7 + a]
        assert terminated == bool(mdp.terminated[i * 7 + a])


@needs_minigrid
def test_index_pickles_without_its_live_objects(models: dict[str, Any]) -> None:
    import pickle

    m = models["MiniGrid-DoorKey-8x8-v0"]
    env = _make("MiniGrid-DoorKey-8x8-v0")
    env.reset(seed=SEED)
    m.index.set_state(env, 1234)
    back = pickle.loads(pickle.dumps(m))
    assert back.index._cache == {} and back.index.keys == m.index.keys
    assert back.index.index(env) == m.index.index(env) == 1234
    np.testing.assert_array_equal(back.mdp.next_state, m.mdp.next_state)


@needs_minigrid
def test_refusals(models: dict[str, Any]) -> None:
    with pytest.raises(AbshapeError, match=r"more than 1,000 reachable states .* bound before "
                       r"it was 11,160\); .* raise --max-states"):
        minigrid_model("MiniGrid-DoorKey-8x8-v0", 0, 0.9, max_states=1000)
    with pytest.raises(AbshapeError, match="obstacles move at random"):
        minigrid_model("MiniGrid-Dynamic-Obstacles-5x5-v0", 0, 0.9)
    with pytest.raises(AbshapeError, match="not a MiniGrid env"):
        minigrid_model(gym.make("CartPole-v1"), 0, 0.9)
    with pytest.raises(AbshapeError, match="goal_reward is 0"):
        minigrid_model("MiniGrid-Empty-5x5-v0", 0, 0.9, goal_reward=0)
    with pytest.raises(AbshapeError, match="layout_seed is 'a'; it must be an integer >= 0"):
        minigrid_model("MiniGrid-Empty-5x5-v0", "a", 0.9)
    with pytest.raises(AbshapeError, match=r"gamma is 1.5; it must be in \[0, 1\]"):
        minigrid_model("MiniGrid-Empty-5x5-v0", 0, 1.5)
    with pytest.raises(AbshapeError, match="cannot make 'MiniGrid-Nope-v0'"):
        minigrid_model("MiniGrid-Nope-v0", 0, 0.9)
    m = models["MiniGrid-DoorKey-8x8-v0"]
    other = _make("MiniGrid-DoorKey-8x8-v0")
    other.reset(seed=SEED + 1)
    with pytest.raises(AbshapeError, match="layout differs from the model's"):
        m.index.index(other)
    other.reset(seed=SEED)
    other.unwrapped.agent_pos = (0, 0)  # inside the wall: no state of the model
    with pytest.raises(AbshapeError, match=r"state \(0,0\)\S door.* is not in the model"):
        m.index.index(other)
    with pytest.raises(AbshapeError, match="state 9999999 is out of range"):
        m.index.state(9999999)
    wrapped = gym.wrappers.RecordEpisodeStatistics(_make("MiniGrid-DoorKey-8x8-v0"))
    with pytest.raises(AbshapeError, match="RecordEpisodeStatistics sits between"):
        MiniGridIndexEnv(wrapped, m.index)


def test_missing_minigrid_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from abshape.envs import minigrid as mg

    monkeypatch.setitem(sys.modules, "minigrid.minigrid_env", None)  # import fails
    with pytest.raises(AbshapeError, match=r"pip install 'abshape\[minigrid\]'"):
        mg.minigrid_model("MiniGrid-Empty-5x5-v0", 0, 0.9)


# ------------------------------------------------- the generic path on MiniGrid (issue 11)
FOUR_ROOMS = "MiniGrid-FourRooms-v0"
FR_SIZE = 19


def cell_dir(obs: Any, env: Any) -> int:
    """A state index read from the env: agent cell and direction (any FourRooms layout)."""
    base = env.unwrapped
    x, y = base.agent_pos
    return (int(x) + FR_SIZE * int(y)) * 4 + int(base.agent_dir)


def _distances(walls: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Steps from every cell to ``goal`` through non-wall cells (repeated relaxation)."""
    d = np.full(walls.shape, np.inf)
    d[goal] = 0.0
    while True:
        pad = np.pad(d, 1, constant_values=np.inf)
        near = np.minimum.reduce([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
        new = np.where(walls, np.inf, np.minimum(d, near + 1.0))
        if np.array_equal(new, d):
            return d
        d = new


class _Layouts:
    """A potential factory that builds Φ = 0.9^(BFS distance to the goal) from each layout."""

    def __init__(self) -> None:
        self.layouts: list[tuple[np.ndarray, tuple[int, int]]] = []

    def __call__(self, env: Any) -> np.ndarray:
        base = env.unwrapped
        walls = base.grid.encode()[:, :, 0] == 2  # (x, y), 2: wall
        goal = next((x, y) for x in range(FR_SIZE) for y in range(FR_SIZE)
                    if (c := base.grid.get(x, y)) is not None and c.type == "goal")
        self.layouts.append((walls.copy(), goal))
        dist = np.full((FR_SIZE, FR_SIZE), np.inf)
        dist[goal] = 0
        queue = deque([goal])
        while queue:
            x, y = queue.popleft()
            for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if not walls[nx, ny] and dist[nx, ny] == np.inf:
                    dist[nx, ny] = dist[x, y] + 1
                    queue.append((nx, ny))
        phi = np.where(np.isfinite(dist), 0.9 ** np.where(np.isfinite(dist), dist, 0), 0.0)
        return np.repeat(phi.T.reshape(-1), 4)  # index (x + 19 y) * 4 + dir


@needs_minigrid
def test_a_potential_rebuilt_at_every_reset_matches_each_layout() -> None:
    """FourRooms without a fixed seed: a new layout per episode, Φ built from it (Eq. 4)."""
    from abshape.agents import TabularConfig, train_generic

    cfg = TabularConfig("active_passive", total_steps=3000, time_limit=100, epsilon_start=0.5,
                        eval_every=3000, eval_episodes=1)
    factory = _Layouts()
    run = train_generic(_make(FOUR_ROOMS), cfg, 0, potential_factory=factory,
                        obs_index=cell_dir, n_states=FR_SIZE ** 2 * 4, gamma=0.9)
    n = run.episode_length.size
    assert n >= 10 and len(factory.layouts) in (n, n + 1)
    assert len({goal for _, goal in factory.layouts}) > 1  # the layouts do change
    assert len({w.tobytes() for w, _ in factory.layouts}) > 1
    gamma = 0.9
    for k in range(n):
        walls, goal = factory.layouts[k]
        d = _distances(walls, goal).T.reshape(-1)  # independent of the factory's BFS

        def phi(s: int, d: np.ndarray = d) -> float:
            return float(0.9 ** d[s // 4]) if np.isfinite(d[s // 4]) else 0.0

        start, last = int(run.episode_start_state[k]), int(run.episode_last_state[k])
        expected = (run.episode_return[k] + gamma ** run.episode_length[k] * phi(last)
                    - phi(start))  # the default end mode keeps Φ at the end
        assert run.episode_shaped_return[k] == pytest.approx(expected, abs=1e-12), k
        if run.episode_terminated[k]:
            assert last // 4 == goal[0] + FR_SIZE * goal[1]  # ended on this layout's goal


@needs_minigrid
def test_rendering_is_skipped_where_the_index_reads_the_env(
        count_renders: Any, models: dict[str, Any]) -> None:
    from minigrid.wrappers import ImgObsWrapper

    from abshape.agents import TabularConfig, train_generic
    from abshape.envs.minigrid import minigrid_layout_env

    env_id = "MiniGrid-DoorKey-8x8-v0"
    m = models[env_id]
    cfg = TabularConfig("q_learning", total_steps=2000, time_limit=200, eval_every=1000,
                        eval_episodes=2)
    renders = count_renders

    def run(env: gym.Env, **kw: Any) -> Any:
        renders.n = 0
        out = train_generic(env, cfg, 1, obs_index=m.index.obs_index, mdp=m.mdp, **kw)
        assert "gen_obs" not in vars(env.unwrapped)  # given back
        return out, renders.n

    # max_episode_steps=150: a TimeLimit below the config's, repeated when it is bypassed
    def pinned() -> gym.Env:
        return minigrid_layout_env(env_id, SEED, max_episode_steps=150)

    skipped, n_skipped = run(pinned())
    rendered, n_rendered = run(pinned(), skip_render=False)
    for name in ("q_passive", "episode_length", "episode_return", "episode_last_state",
                 "eval_length", "exact_return"):
        np.testing.assert_array_equal(getattr(skipped, name), getattr(rendered, name))
    assert 150 in skipped.episode_length.tolist()  # the TimeLimit truncated there
    episodes = skipped.episode_length.size
    resets = 2 + episodes + 3 * cfg.eval_episodes  # training (+1 open), eval (+1 seeding)
    assert n_skipped <= resets + 1 and n_rendered >= cfg.total_steps
    # a wrapper that reads the observation: not skipped by default, refused if asked
    img = ImgObsWrapper(minigrid_layout_env(env_id, SEED))
    _, n_img = run(img)
    assert n_img >= cfg.total_steps
    with pytest.raises(AbshapeError, match=r"skip_render=True cannot apply.*a wrapper changes"):
        run(ImgObsWrapper(minigrid_layout_env(env_id, SEED)), skip_render=True)
    with pytest.raises(AbshapeError, match="does not read the env"):
        train_generic(pinned(), cfg, 1, obs_index=lambda obs: 0, mdp=m.mdp, skip_render=True)


@needs_minigrid
def test_the_shaping_wrapper_rebuilds_its_potential_at_every_reset() -> None:
    from abshape.shaping import PotentialShaping

    layouts = _Layouts()

    def factory(env: Any) -> Any:
        table = layouts(env)
        return lambda obs: float(table[cell_dir(obs, env)])

    env = PotentialShaping(_make(FOUR_ROOMS), None, gamma=0.9, potential_factory=factory)
    rng = np.random.default_rng(0)
    for episode in range(3):
        _, info = env.reset(seed=None if episode else 0)
        walls, goal = layouts.layouts[-1]
        d = _distances(walls, goal)
        base = env.unwrapped
        x, y = (int(v) for v in base.agent_pos)
        assert info["potential"] == pytest.approx(0.9 ** d[x, y])  # this layout's Φ(s_0)
        before = info["potential"]
        _, r, _, _, info = env.step(int(rng.integers(3)))
        x, y = (int(v) for v in base.agent_pos)
        assert info["potential"] == pytest.approx(0.9 ** d[x, y])
        assert r == pytest.approx(info["raw_reward"] + 0.9 * info["potential"] - before)
    assert len({g for _, g in layouts.layouts}) > 1
    with pytest.raises(AbshapeError, match="exactly one"):
        PotentialShaping(_make(FOUR_ROOMS), None, gamma=0.9)
