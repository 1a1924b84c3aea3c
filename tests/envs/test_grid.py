"""The ground grid MDP (SPEC §1.2): its exact model and the simulator that must agree with it."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from scipy import stats

from abshape.core import AbshapeError
from abshape.envs.grid import MOVES, GridEnv, grid_mdp
from abshape.envs.maps import load_map, parse_map
from abshape.mdp import expected_steps, value_iteration


def goal_distances(grid) -> np.ndarray:
    """Plain-Python multi-source BFS from the goal cells: steps to the nearest goal per cell."""
    dist = {tuple(c): 0 for c in grid.cells[grid.goal_cells].tolist()}
    queue = deque(dist)
    while queue:
        x, y = queue.popleft()
        for dx, dy in MOVES:
            n = (x + dx, y + dy)
            if grid.rows[n[1]][n[0]] != "#" and n not in dist:
                dist[n] = dist[(x, y)] + 1
                queue.append(n)
    return np.array([dist.get(tuple(c), np.inf) for c in grid.cells.tolist()])


def dense_reference(grid, fail_prob):
    """P[s, a, s'] and R[s, a, s'] written cell by cell from SPEC §1.2, loops and all."""
    S = grid.n_cells
    P = np.zeros((S, 4, S))
    R = np.zeros((S, 4, S))
    for s, (x, y) in enumerate(grid.cells.tolist()):
        for a in range(4):
            if grid.is_goal_cell[s]:
                P[s, a, s] = 1.0
                continue
            for b, (dx, dy) in enumerate(MOVES):
                pb = (1 - fail_prob) * (a == b) + fail_prob / 4
                nx, ny = x + dx, y + dy
                s2 = s if grid.rows[ny][nx] == "#" else grid.cell_index[ny, nx]
                P[s, a, s2] += pb
                R[s, a, s2] = 1.0 if grid.is_goal_cell[s2] else 0.0
    return P, R


@pytest.mark.parametrize("name", ["rooms4", "rooms8"])
@pytest.mark.parametrize("fail_prob", [0.0, 0.05, 1.0])
def test_model_matches_spec_written_out(name, fail_prob):
    grid = load_map(name)
    m = grid_mdp(grid, fail_prob, 0.9)
    P, R = dense_reference(grid, fail_prob)
    np.testing.assert_allclose(m.dense_transitions(), P, atol=1e-12)
    # rewards, per stored entry
    sa = np.repeat(np.arange(m.n_states * 4), np.diff(m.ptr))
    s, a = np.divmod(sa, 4)
    np.testing.assert_array_equal(m.reward, R[s, a, m.next_state])
    # terminated exactly on entering a goal or looping on one
    np.testing.assert_array_equal(m.terminated, grid.is_goal_cell[m.next_state])
    assert m.initial[grid.start_cell] == 1.0 and m.initial.sum() == 1.0


def test_duplicates_merged_and_zeros_dropped():
    grid = load_map("rooms8")
    for f in (0.0, 0.05):
        m = grid_mdp(grid, f)
        for sa in range(m.n_states * 4):
            nxt = m.next_state[m.ptr[sa]:m.ptr[sa + 1]]
            assert len(set(nxt.tolist())) == nxt.size
        assert (m.prob > 0).all()
    # a corner cell with fail 0.05: 2 free neighbours + staying = 3 entries per action
    corner = grid.cell_index[1, 1]
    assert np.all(np.diff(grid_mdp(grid, 0.05).ptr)[corner * 4:corner * 4 + 4] == 3)


@pytest.mark.parametrize(("name", "gamma"), [("rooms4", 0.95), ("rooms8", 0.98)])
def test_deterministic_values_are_discounted_bfs(name, gamma):
    """With fail 0, V*(s) = γ^(d(s) - 1), d the BFS distance to the goal; V* = 0 on goals."""
    grid = load_map(name)
    d = goal_distances(grid)
    sol = value_iteration(grid_mdp(grid, 0.0, gamma))
    expect = np.where(d > 0, gamma ** (d - 1), 0.0)
    np.testing.assert_allclose(sol.values, expect, atol=1e-9)
    steps = expected_steps(grid_mdp(grid, 0.0, gamma), sol.policy)
    assert steps[grid.start_cell] == pytest.approx(d[grid.start_cell])


def test_noise_lowers_values_and_lengthens_paths():
    grid = load_map("rooms8")
    v0 = value_iteration(grid_mdp(grid, 0.0, 0.98)).values[grid.start_cell]
    m = grid_mdp(grid, 0.05, 0.98)
    sol = value_iteration(m)
    assert sol.values[grid.start_cell] < v0
    assert expected_steps(m, sol.policy)[grid.start_cell] > 26


def test_no_goal_and_bad_parameters():
    with pytest.raises(AbshapeError, match="no goal regions"):
        grid_mdp("office")
    with pytest.raises(AbshapeError, match="no goal regions"):
        GridEnv("office")
    with pytest.raises(AbshapeError, match=r"fail_prob is 1\.5"):
        grid_mdp("rooms4", 1.5)
    with pytest.raises(AbshapeError, match="gamma"):
        grid_mdp("rooms4", 0.05, 1.5)
    with pytest.raises(AbshapeError, match="render_mode"):
        GridEnv("rooms4", render_mode="human")
    env = GridEnv("rooms4")
    env.reset(seed=0)
    with pytest.raises(AbshapeError, match="action 4"):
        env.step(4)


def test_env_deterministic_moves_and_goal():
    grid = parse_map("start: 1 1\ngoal: b\n\n#####\n#aab#\n#####\n")
    env = GridEnv(grid, fail_prob=0.0)
    obs, info = env.reset(seed=1)
    assert obs == 0 and info == {"cell": (1, 1), "region": "a"}
    assert env.step(0)[:4] == (0, 0.0, False, False)  # wall on the left: stay
    assert env.step(1)[:4] == (0, 0.0, False, False)  # wall above
    assert env.step(2)[:4] == (1, 0.0, False, False)
    obs, r, term, trunc, info = env.step(2)
    assert (obs, r, term, trunc, info["region"]) == (2, 1.0, True, False, "b")
    # past the end the env follows the model: terminating self-loop, reward 0
    assert env.step(0)[:4] == (2, 0.0, True, False)


def test_env_render_modes():
    env = GridEnv("rooms4", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.splitlines()[9][1] == "@" and text.count("@") == 1
    env = GridEnv("rooms4", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert GridEnv("rooms4").render() is None


def test_simulator_matches_model_statistically():
    """Sampled transition frequencies agree with the exported model.

    200k steps of a uniformly random policy on rooms4 with fail_prob 0.3 (so that failures are
    frequent), restarting at the goal. For every (s, a) pair and successor s' we compare the count
    with its binomial law given the pair's visits n: |count - n p| <= 5 sqrt(n p (1 - p)) + 1
    (5 sigma plus one for discreteness). Jointly, Pearson's chi-square over all pairs (successors
    with expected count >= 5) must have a p-value above 1e-6. The seed is fixed, so the test is
    deterministic; a correct simulator fails either bound with probability well below 1e-4.
    """
    grid = load_map("rooms4")
    fail = 0.3
    m = grid_mdp(grid, fail, 0.9)
    P = m.dense_transitions()
    env = GridEnv(grid, fail_prob=fail)
    rng = np.random.default_rng(123)
    actions = rng.integers(4, size=200_000)
    counts = np.zeros_like(P)
    s, _ = env.reset(seed=7)
    for a in actions.tolist():
        s2, _, term, _, _ = env.step(a)
        counts[s, a, s2] += 1
        s = env.reset()[0] if term else s2
    n = counts.sum(axis=2, keepdims=True)
    assert n.sum() == actions.size
    visited = n[..., 0] > 0
    assert visited[~grid.is_goal_cell].all()  # every non-goal pair was tried
    expect = n * P
    sigma = np.sqrt(n * P * (1 - P))
    assert np.all(np.abs(counts - expect) <= 5 * sigma + 1)
    assert np.all(counts[P == 0] == 0)  # never a transition the model forbids
    ok = expect >= 5
    chi2 = float(((counts - expect)[ok] ** 2 / expect[ok]).sum())
    dof = int(ok.sum() - (ok.sum(axis=2) > 0).sum())
    assert stats.chi2.sf(chi2, dof) > 1e-6


def test_same_seed_same_rollout():
    def rollout(seed):
        env = GridEnv("rooms8", fail_prob=0.5)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for t in range(300):
            obs, _, term, _, _ = env.step(t % 4)
            out.append(obs)
            if term:
                out.append(env.reset()[0])
        return out

    assert rollout(3) == rollout(3)
    assert rollout(3) != rollout(4)


def test_to_mdp_same_dynamics():
    env = GridEnv("rooms4", fail_prob=0.2)
    np.testing.assert_allclose(env.to_mdp(0.9).dense_transitions(),
                               grid_mdp("rooms4", 0.2, 0.9).dense_transitions())
    assert env.to_mdp(0.7).gamma == 0.7


def test_large_grid_builds():
    from abshape.envs.maps import tiled_rooms_map

    grid = tiled_rooms_map(20, 20, 9)
    m = grid_mdp(grid)
    assert m.n_states == grid.n_cells
    assert np.allclose(np.add.reduceat(m.prob, m.ptr[:-1]), 1.0)
