"""Neighbour actions of the block graph MDP: "go to the k-th neighbouring block" (issue 12).

The variant keeps every possible move of the "go to block j" MDP and drops only the actions that
stay, so V* must be the same state for state; the tests check it against value iteration of the
blocks variant, against a closed form on a chain, and its transitions against the neighbour table.
"""

from __future__ import annotations

import numpy as np
import pytest

from abshape.abstraction import (
    block_graph_mdp,
    block_neighbours,
    map_abstraction,
    partition_abstract_mdp,
)
from abshape.agents.config import TabularConfig
from abshape.core import AbshapeError
from abshape.envs import grid_mdp, load_map, partition_adjacency, partition_mdp, room_mdp
from abshape.envs.generate import generate_rooms_map
from abshape.hierarchy.auto import abstraction_levels
from abshape.mdp import TabularMDP, value_iteration

TOL = 1e-12


def _vi(mdp: TabularMDP) -> np.ndarray:
    return value_iteration(mdp, tol=TOL).values


def _maps() -> list:
    return [load_map("rooms4"), load_map("rooms8"),
            generate_rooms_map(3, 3, 5, "middle"),
            generate_rooms_map(4, 4, 5, "random", seed=1, extra_doors=0.1),
            generate_rooms_map(6, 6, 3, "random", seed=2, extra_doors=0.2)]


@pytest.mark.parametrize("index", range(5))
def test_neighbour_actions_keep_v_star_state_for_state_on_every_level(index):
    grid = _maps()[index]
    a = map_abstraction(grid, levels="auto", top=2)  # every level down to 2 blocks
    for k in range(a.n_levels):
        for fail_prob, gamma in ((0.1, 0.9), (0.3, 0.99), (0.0, 0.5)):
            blocks = a.level_mdp(k, fail_prob, gamma)
            nb = a.level_mdp(k, fail_prob, gamma, actions="neighbours")
            assert nb.n_states == blocks.n_states
            assert nb.n_actions == a.n_actions(k, "neighbours") < blocks.n_actions or (
                a.n_blocks(k) <= 2)
            assert np.allclose(_vi(nb), _vi(blocks), atol=1e-10, rtol=0)
            assert np.array_equal(nb.initial, blocks.initial)


def test_the_hand_drawn_rooms_too():
    for name in ("rooms4", "rooms8"):
        grid = load_map(name)
        blocks = room_mdp(grid)
        nb = partition_mdp(grid, grid.cell_region, actions="neighbours",
                           state_names=grid.regions)
        assert np.allclose(_vi(nb), _vi(blocks), atol=1e-10, rtol=0)
        assert nb.state_names == blocks.state_names


def test_q_values_are_the_blocks_variants_on_the_neighbour_table():
    """Q_nb(i, k) = Q_blocks(i, table[i, k]) (a stay slot: Q_blocks(i, i))."""
    grid = generate_rooms_map(4, 4, 5, "random", seed=3, extra_doors=0.1)
    a = map_abstraction(grid)
    lab = a.cell_labels[0]
    table = block_neighbours(partition_adjacency(grid, lab), a.goal_blocks(0))
    qb = value_iteration(a.level_mdp(0), tol=TOL).q_values
    qn = value_iteration(a.level_mdp(0, actions="neighbours"), tol=TOL).q_values
    rows = np.arange(table.shape[0])[:, None]
    assert np.allclose(qn, qb[rows, table], atol=1e-10, rtol=0)


def test_closed_form_on_a_chain_of_blocks():
    """Blocks 0 - 1 - ... - n-1 (goal n-1): V(n-2) = p / (1 - γ f), V(i) = γ p V(i+1) / (1 - γ f).

    p = 1 - f. Going back is never better, so the chain's closed form is V*.
    """
    n, f, gamma = 7, 0.2, 0.9
    adj = np.zeros((n, n), bool)
    for i in range(n - 1):
        adj[i, i + 1] = adj[i + 1, i] = True
    goal = np.zeros(n, bool)
    goal[-1] = True
    init = np.eye(n)[0]
    expected = np.zeros(n)
    expected[n - 2] = (1 - f) / (1 - gamma * f)
    for i in range(n - 3, -1, -1):
        expected[i] = gamma * (1 - f) * expected[i + 1] / (1 - gamma * f)
    for actions in ("blocks", "neighbours"):
        m = block_graph_mdp(adj, goal, init, f, gamma, actions=actions)  # type: ignore[arg-type]
        assert np.allclose(_vi(m), expected, atol=1e-12, rtol=0), actions
    nb = block_graph_mdp(adj, goal, init, f, gamma, actions="neighbours")
    assert nb.n_actions == 2  # the inner blocks' two neighbours


def test_transitions_follow_the_neighbour_table():
    grid = load_map("rooms8")
    adj = partition_adjacency(grid, grid.cell_region)
    goal = grid.is_goal_region
    table = block_neighbours(adj, goal)
    # hand-checked on rooms8: each row lists the room's doors in increasing room order
    for i in range(grid.n_regions):
        moves = [int(j) for j in np.flatnonzero(adj[i])] if not goal[i] else []
        assert table[i, :len(moves)].tolist() == moves
        assert (table[i, len(moves):] == i).all()
    assert table.shape[1] == max(int(adj[i].sum()) for i in range(8) if not goal[i])
    f = 0.1
    m = partition_mdp(grid, grid.cell_region, f, actions="neighbours")
    for i in range(m.n_states):
        for k in range(m.n_actions):
            lo, hi = m.ptr[i * m.n_actions + k], m.ptr[i * m.n_actions + k + 1]
            out = dict(zip(m.next_state[lo:hi].tolist(), m.prob[lo:hi].tolist(), strict=True))
            j = int(table[i, k])
            if j == i:
                assert out == {i: 1.0}
                assert bool(m.terminated[lo]) == bool(goal[i]) and m.reward[lo] == 0.0
            else:
                assert out == pytest.approx({j: 1 - f, i: f})
                entered = m.reward[lo:hi][m.next_state[lo:hi] == j]
                assert entered.tolist() == [1.0 if goal[j] else 0.0]


def test_action_names():
    grid = load_map("rooms8")
    nb = partition_mdp(grid, grid.cell_region, state_names=grid.regions, actions="neighbours")
    assert nb.action_names == tuple(f"go to neighbour {k}" for k in range(nb.n_actions))
    blocks = room_mdp(grid)
    assert blocks.action_names == tuple(f"go {r}" for r in grid.regions)
    unnamed = block_graph_mdp(np.array([[0, 1], [1, 0]], bool), np.array([False, True]),
                              np.array([1.0, 0.0]), actions="neighbours")
    assert unnamed.action_names == ("go to neighbour 0",) and unnamed.state_names is None


def test_generic_partitions_with_directed_moves():
    # 0 -> 1 -> 2 (goal), 1 -> 0 back, 0 -> 2 never: directed adjacency [[0,1,0],[1,0,1],[0,0,0]]
    m = TabularMDP.from_transitions(3, 2, [
        (0, 0, 1, 1.0, 0.0, False), (0, 1, 0, 1.0, 0.0, False),
        (1, 0, 2, 1.0, 1.0, True), (1, 1, 0, 1.0, 0.0, False),
        (2, 0, 2, 1.0, 0.0, True), (2, 1, 2, 1.0, 0.0, True)], initial=[1, 0, 0], gamma=0.9)
    nb = partition_abstract_mdp(m, [0, 1, 2], fail_prob=0.0, actions="neighbours")
    assert nb.n_actions == 2  # block 1 has two moves, block 0 one
    assert np.allclose(_vi(nb), [0.9, 1.0, 0.0])
    assert np.allclose(_vi(nb), _vi(partition_abstract_mdp(m, [0, 1, 2], fail_prob=0.0)))
    ground = grid_mdp("rooms8")
    g = load_map("rooms8")
    a = partition_abstract_mdp(ground, g.cell_region, goals=g.is_goal_cell, actions="neighbours")
    b = partition_mdp(g, g.cell_region, actions="neighbours")
    for name in ("ptr", "next_state", "prob", "reward", "terminated", "initial"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_neighbour_actions_take_more_blocks_than_the_blocks_limit():
    n = 5000  # over MAX_BLOCKS = 4096, a chain: 2 actions
    adj = np.zeros((n, n), bool)
    idx = np.arange(n - 1)
    adj[idx, idx + 1] = adj[idx + 1, idx] = True
    goal = np.zeros(n, bool)
    goal[-1] = True
    m = block_graph_mdp(adj, goal, np.eye(1, n, 0).ravel(), 0.1, 0.9, actions="neighbours")
    assert (m.n_states, m.n_actions) == (n, 2)
    with pytest.raises(AbshapeError, match=r"at most 4096.*actions='neighbours'"):
        block_graph_mdp(adj, goal, np.eye(1, n, 0).ravel())


def test_the_hierarchy_levels_take_neighbour_actions():
    a = map_abstraction(generate_rooms_map(4, 4, 5, "random", seed=1, extra_doors=0.1))
    cfg = TabularConfig("active_passive", total_steps=1000, time_limit=30)
    ground = grid_mdp(a.grid)
    blocks = abstraction_levels(a, ground, cfg, cfg)
    nb = abstraction_levels(a, ground, cfg, cfg, actions="neighbours")
    assert [lv.name for lv in nb] == [lv.name for lv in blocks]
    for lb, ln in zip(blocks, nb, strict=True):
        assert lb.mdp is not None and ln.mdp is not None
        assert ln.mdp.n_states == lb.mdp.n_states
        assert np.allclose(_vi(ln.mdp), _vi(lb.mdp), atol=1e-10, rtol=0)
        if lb.mapping is not None:
            assert ln.mapping is not None and np.array_equal(ln.mapping.phi, lb.mapping.phi)
    assert [lv.mdp.n_actions for lv in nb[:-1]] == [  # type: ignore[union-attr]
        a.n_actions(k, "neighbours") for k in reversed(range(a.n_levels))]
    assert nb[-1].mdp is ground


def test_bad_actions_are_refused():
    grid = load_map("rooms4")
    with pytest.raises(AbshapeError, match="actions is 'moves'; use 'blocks'"):
        partition_mdp(grid, grid.cell_region, actions="moves")  # type: ignore[arg-type]
    with pytest.raises(AbshapeError, match="actions is 'moves'"):
        block_graph_mdp(np.zeros((2, 2), bool), np.array([False, True]), np.ones(2),
                        actions="moves")  # type: ignore[arg-type]
    with pytest.raises(AbshapeError, match="actions is 'moves'"):
        partition_abstract_mdp(grid_mdp(grid), grid.cell_region, goals=grid.is_goal_cell,
                               actions="moves")  # type: ignore[arg-type]
    a = map_abstraction(grid)
    with pytest.raises(AbshapeError, match="actions is 'moves'"):
        a.n_actions(0, "moves")  # type: ignore[arg-type]
    with pytest.raises(AbshapeError, match="actions='blocks' with model='induced'"):
        a.level_mdp(0, model="induced", ground=grid_mdp(grid), actions="neighbours")
    cfg = TabularConfig("q_learning", total_steps=100, time_limit=10)
    with pytest.raises(AbshapeError, match="actions is 'moves'"):
        abstraction_levels(a, grid_mdp(grid), cfg, cfg, actions="moves")  # type: ignore[arg-type]


@pytest.mark.parametrize("index", range(5))
def test_the_sparse_path_builds_the_dense_paths_mdp_array_for_array(index, monkeypatch):
    """partition_mdp(actions='neighbours') from edges equals block_graph_mdp of the matrix."""
    from abshape.envs import rooms

    grid = _maps()[index]
    a = map_abstraction(grid)
    for k in range(a.n_levels):
        lab = a.cell_labels[k]
        goal = a.goal_blocks(k)
        initial = np.zeros(a.n_blocks(k))
        initial[lab[grid.start_cell]] = 1.0
        dense = block_graph_mdp(partition_adjacency(grid, lab), goal, initial,
                                actions="neighbours")
        with monkeypatch.context() as m:  # the sparse path never builds the (B, B) matrix
            m.setattr(rooms, "partition_adjacency", lambda *a, **k: pytest.fail("dense"))
            sparse = partition_mdp(grid, lab, actions="neighbours")
        for name in ("ptr", "next_state", "prob", "reward", "terminated", "initial"):
            assert np.array_equal(getattr(dense, name), getattr(sparse, name)), name
        assert a.n_actions(k, "neighbours") == sparse.n_actions


def test_the_dense_adjacency_is_refused_above_the_memory_budget(monkeypatch):
    from abshape import validation

    grid = generate_rooms_map(40, 40, 3, "random", seed=0)  # 1,600 rooms
    lab = map_abstraction(grid).cell_labels[0]
    monkeypatch.setattr(validation, "memory_limit", lambda: 1_000_000)  # 1 MB: 1,000 blocks
    with pytest.raises(AbshapeError, match=r"the \(1600, 1600\) adjacency .* needs about "
                                           r"0.0026 GB, more than the 0.001 GB allowed"):
        partition_adjacency(grid, lab)
    mdp = partition_mdp(grid, lab, actions="neighbours")  # sparse: (B, 4)-sized, passes
    assert mdp.n_states == 1600 and mdp.n_actions <= 4
