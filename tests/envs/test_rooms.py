"""Abstract room MDPs M2 (SPEC §1.3), partitions, φ and Assumption 4 (Eq. 9-11)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from abshape.core import AbshapeError
from abshape.envs.maps import load_map, parse_map
from abshape.envs.rooms import (
    RoomEnv,
    block_partition,
    check_goal_blocks,
    parse_edges,
    partition_adjacency,
    partition_mdp,
    region_mapping,
    room_mdp,
)
from abshape.mdp import value_iteration
from abshape.shaping import goal_consistency

G, F = 0.9, 0.1
# One hop from the goal: V1 = (1 - F) + F G V1;
# each further hop: V_{k+1} = (1 - F) G V_k + F G V_{k+1}.
V1 = (1 - F) / (1 - F * G)
HOP = (1 - F) * G / (1 - F * G)


def values_by_name(mdp) -> dict[str, float]:
    v = value_iteration(mdp).values
    return dict(zip(mdp.state_names, v.tolist(), strict=True))


def test_parse_edges():
    assert parse_edges("p-G,b-p") == (("p", "G"), ("b", "p"))
    assert parse_edges(" p-G , ") == (("p", "G"),)
    assert parse_edges(["p-G", ("b", "p")]) == (("p", "G"), ("b", "p"))
    assert parse_edges("") == () and parse_edges(()) == ()
    assert parse_edges("--a") == (("-", "a"),)
    for bad in ("pG", "p-GG", "p-p", "p_G"):
        with pytest.raises(AbshapeError, match="extra edge"):
            parse_edges(bad)
    with pytest.raises(AbshapeError, match="extra edge"):
        parse_edges([("p", "G", "x")])


def test_rooms4_values_closed_form():
    v = values_by_name(room_mdp("rooms4", F, G))
    assert v["y"] == 0.0
    assert v["g"] == pytest.approx(V1) and v["b"] == pytest.approx(V1)
    assert v["r"] == pytest.approx(V1 * HOP)


@pytest.mark.parametrize(("extra", "hops"), [
    ("", {"B": 1, "p": 2, "o": 2, "y": 3, "r": 4, "g": 5, "b": 6}),
    ("p-G", {"B": 1, "p": 1, "o": 2, "y": 2, "r": 3, "g": 4, "b": 5}),
    ("p-G,b-p", {"B": 1, "p": 1, "o": 2, "y": 2, "r": 3, "g": 3, "b": 2}),
])
def test_rooms8_values_closed_form(extra, hops):
    """M2, M2(b), M2(c): V* depends only on the hop count to G (BFS on the listed edges)."""
    v = values_by_name(room_mdp("rooms8", F, G, extra))
    assert v["G"] == 0.0
    for r, h in hops.items():
        assert v[r] == pytest.approx(V1 * HOP ** (h - 1)), r


def test_room_mdp_structure():
    m = room_mdp("rooms8")
    grid = load_map("rooms8")
    assert m.state_names == grid.regions and m.n_actions == m.n_states == 8
    P = m.dense_transitions()
    adj = partition_adjacency(grid, grid.cell_region)
    gi = grid.region_index("G")
    for i in range(8):
        for j in range(8):
            if i == gi:
                assert P[i, j, i] == 1.0
            elif adj[i, j]:
                assert P[i, j, j] == pytest.approx(0.9) and P[i, j, i] == pytest.approx(0.1)
            else:
                assert P[i, j, i] == 1.0
    # reward 1 and termination exactly on entering G
    sa = np.repeat(np.arange(64), np.diff(m.ptr))
    enters = (m.next_state == gi) & (sa // 8 != gi)
    np.testing.assert_array_equal(m.reward, enters.astype(float))
    np.testing.assert_array_equal(m.terminated, m.next_state == gi)
    assert m.start_state() == grid.region_index("g")


def test_fail_prob_extremes():
    assert value_iteration(room_mdp("rooms4", 1.0)).values.max() == 0.0
    v = values_by_name(room_mdp("rooms4", 0.0, G))
    assert v["g"] == pytest.approx(1.0) and v["r"] == pytest.approx(G)


def test_edge_errors():
    with pytest.raises(AbshapeError, match="no region 'p'"):
        room_mdp("rooms4", extra_edges="p-G")
    with pytest.raises(AbshapeError, match="no goal regions"):
        room_mdp("office")
    grid = load_map("rooms4")
    with pytest.raises(AbshapeError, match="two different blocks"):
        partition_adjacency(grid, grid.cell_region, [(0, 9)])


def test_region_mapping_and_assumption4():
    grid = load_map("rooms8")
    phi = region_mapping(grid)
    assert phi.n_ground == 144 and phi.n_abstract == 8
    v = value_iteration(room_mdp(grid)).values
    pot = phi.potential(v)
    for k, (x, y) in enumerate(grid.cells.tolist()):
        assert pot[k] == v[grid.region_index(grid.rows[y][x])]
    assert goal_consistency(phi, grid.is_goal_cell, grid.is_goal_region).ok
    assert check_goal_blocks(grid, grid.cell_region).ok


def test_partition_breaking_assumption4_is_an_error():
    grid = load_map("rooms8")
    labels = grid.cell_region.copy()
    # merge region G into B: one block now mixes goal and non-goal cells
    labels[labels == grid.region_index("G")] = grid.region_index("B")
    labels[labels > grid.region_index("G")] -= 1  # keep blocks numbered without gaps
    assert not check_goal_blocks(grid, labels).ok
    with pytest.raises(AbshapeError, match="Assumption 4"):
        partition_mdp(grid, labels)
    m = partition_mdp(grid, labels, allow_goal_mismatch=True)
    assert m.n_states == 7


def test_partition_label_errors():
    grid = load_map("rooms4")
    with pytest.raises(AbshapeError, match="shape"):
        partition_mdp(grid, np.zeros(3, dtype=int))
    with pytest.raises(AbshapeError, match="block 1 has no cells"):
        partition_mdp(grid, np.where(grid.cell_region == 0, 0, 2))
    with pytest.raises(AbshapeError, match="integer"):
        partition_mdp(grid, grid.cell_region.astype(float))


def test_block_partition_nests_and_solves():
    grid = load_map("rooms8")
    labels, up = block_partition(grid, 2)
    n_blocks = int(labels.max()) + 1
    assert up.n_ground == n_blocks
    # blocks nest in regions: φ_regions = up ∘ φ_blocks
    np.testing.assert_array_equal(up.phi[labels], grid.cell_region)
    # each block lies in one 2x2 tile
    for b in range(n_blocks):
        xy = grid.cells[labels == b]
        assert np.unique(xy // 2, axis=0).shape[0] == 1
    # first-appearance numbering
    _, first = np.unique(labels, return_index=True)
    assert np.all(np.diff(first) > 0)
    m = partition_mdp(grid, labels)
    sol = value_iteration(m)
    assert np.all(sol.values[up.phi == grid.region_index("G")] == 0.0)
    assert 0 < sol.values[m.start_state()] < 1
    with pytest.raises(AbshapeError, match="block is 0"):
        block_partition(grid, 0)


def test_block_partition_with_a_parent_maps_blocks_into_the_larger_tiles():
    grid = load_map("rooms8")
    fine, up = block_partition(grid, 2, parent=4)
    coarse, coarse_up = block_partition(grid, 4)
    assert up.n_ground == int(fine.max()) + 1 and up.n_abstract == int(coarse.max()) + 1
    # every 2x2 block lies in one 4x4 block, and φ sends it there: coarse = up ∘ fine
    np.testing.assert_array_equal(up.phi[fine], coarse)
    for b in range(up.n_ground):
        assert np.unique(coarse[fine == b]).size == 1
    # composing the two maps gives the regions: rooms -> 4x4 -> 2x2 -> cells is one hierarchy
    np.testing.assert_array_equal(coarse_up.phi[up.phi[fine]], grid.cell_region)
    for bad in (3, 2, 1):
        with pytest.raises(AbshapeError, match="larger multiple"):
            block_partition(grid, 2, parent=bad)
    for bad_size in (1.5, "2", True):
        with pytest.raises(AbshapeError, match="positive integer"):
            block_partition(grid, bad_size)  # type: ignore[arg-type]


def test_block_partition_size_one_is_the_ground_adjacency():
    grid = parse_map("start: 1 1\ngoal: c\n\n######\n#abbc#\n######\n")
    labels, up = block_partition(grid, 1)
    assert labels.tolist() == [0, 1, 2, 3] and up.phi.tolist() == [0, 1, 1, 2]
    v = value_iteration(partition_mdp(grid, labels, 0.0, 0.5)).values
    np.testing.assert_allclose(v, [0.25, 0.5, 1.0, 0.0])


def test_room_env_steps():
    env = RoomEnv("rooms4", fail_prob=0.0)
    grid = env.grid
    obs, info = env.reset(seed=0)
    assert obs == grid.region_index("r") and info == {"region": "r"}
    assert env.step(grid.region_index("y"))[:4] == (obs, 0.0, False, False)  # not connected
    assert env.step(obs)[:4] == (obs, 0.0, False, False)  # "go to itself" stays
    obs, r, term, trunc, info = env.step(grid.region_index("b"))
    assert info["region"] == "b" and (r, term, trunc) == (0.0, False, False)
    obs, r, term, trunc, info = env.step(grid.region_index("y"))
    assert (info["region"], r, term, trunc) == ("y", 1.0, True, False)
    with pytest.raises(AbshapeError, match="action 9"):
        env.step(9)


def test_room_env_render():
    env = RoomEnv("rooms4", render_mode="ansi")
    env.reset(seed=0)
    assert env.render().count("*") == 16 and "r" not in env.render()
    env = RoomEnv("rooms4", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape[2] == 3


def test_room_env_matches_model_statistically():
    """As for the grid: 100k random steps on M2(c), per-entry binomial 5-sigma bounds (+1) and a
    joint chi-square p-value above 1e-6 (fail_prob 0.3 so that both outcomes are frequent)."""
    env = RoomEnv("rooms8", fail_prob=0.3, extra_edges="p-G,b-p")
    P = env.to_mdp().dense_transitions()
    counts = np.zeros_like(P)
    rng = np.random.default_rng(5)
    s, _ = env.reset(seed=11)
    for a in rng.integers(8, size=100_000).tolist():
        s2, _, term, _, _ = env.step(a)
        counts[s, a, s2] += 1
        s = env.reset()[0] if term else s2
    n = counts.sum(axis=2, keepdims=True)
    expect = n * P
    assert np.all(np.abs(counts - expect) <= 5 * np.sqrt(n * P * (1 - P)) + 1)
    assert np.all(counts[P == 0] == 0)
    ok = expect >= 5
    chi2 = float(((counts - expect)[ok] ** 2 / expect[ok]).sum())
    dof = int(ok.sum() - (ok.sum(axis=2) > 0).sum())
    assert stats.chi2.sf(chi2, dof) > 1e-6
