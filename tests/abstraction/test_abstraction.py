"""Automatic abstractions: rooms from walls, the generic partition MDP, coarser levels, files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from abshape.abstraction import (
    block_graph_mdp,
    coarsen_levels,
    find_rooms,
    load_abstraction,
    map_abstraction,
    partition_abstract_mdp,
    read_levels,
    transition_adjacency,
    write_abstraction,
)
from abshape.abstraction.files import levels_path
from abshape.agents.config import TabularConfig
from abshape.analysis import analyze
from abshape.analysis.levels import analyze_levels, level_quality
from abshape.core import AbshapeError
from abshape.envs import (
    block_partition,
    grid_mdp,
    load_map,
    parse_map,
    partition_mdp,
    room_mdp,
)
from abshape.envs.generate import generate_rooms_map
from abshape.hierarchy import train_hierarchy
from abshape.hierarchy.auto import abstraction_levels
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import TabularMapping, goal_consistency


def relabelling(a: np.ndarray, b: np.ndarray) -> dict[int, int] | None:
    """The bijection a-block -> b-block if the partitions are equal up to naming, else None."""
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    if len(pairs) != a.max() + 1 or len(pairs) != b.max() + 1:
        return None
    return dict(pairs)


def blocks_connected(grid, labels) -> bool:
    from scipy import ndimage

    for k in range(int(labels.max()) + 1):
        mask = np.zeros(grid.free_mask.shape, bool)
        mask[grid.free_mask] = labels == k
        if ndimage.label(mask)[1] != 1:
            return False
    return True


# ---------------------------------------------------------------------------- rooms
def test_rooms4_automatic_rooms_are_the_hand_drawn_ones():
    m = load_map("rooms4")
    assert np.array_equal(find_rooms(m), m.cell_region)


def test_rooms8_same_rooms_up_to_the_doorways():
    m = load_map("rooms8")
    auto = find_rooms(m)
    hand = m.cell_region
    # Doorways: the cells of 1-cell gaps in the walls (8 on rooms8, one per room edge).
    xs, ys = m.cells[:, 0], m.cells[:, 1]
    wall = ~m.free_mask
    door = (wall[ys, xs - 1] & wall[ys, xs + 1]) | (wall[ys - 1, xs] & wall[ys + 1, xs])
    assert door.sum() == len(m.region_edges()) == 8
    inside = ~door
    rel = relabelling(auto[inside], hand[inside])
    assert rel is not None and len(rel) == 8          # the rooms, up to naming
    # Each doorway lies in one of the two rooms it joins (the hand drawing's or the other one).
    for c in np.flatnonzero(door):
        joined = {int(hand[n]) for n in m.neighbours[c] if n >= 0 and not door[n]}
        assert rel[int(auto[c])] in joined and len(joined) == 2
    # Same room graph, same room MDP: V* per room equal under the relabelling.
    edges = {tuple(sorted((rel[i], rel[j]))) for i, j in m.label_edges(auto)}
    assert edges == set(m.region_edges())
    v_auto = value_iteration(partition_mdp(m, auto)).values
    v_hand = value_iteration(room_mdp(m)).values
    assert np.allclose([v_auto[i] for i in sorted(rel)], [v_hand[rel[i]] for i in sorted(rel)])
    moved = np.array([rel[int(b)] for b in auto]) != hand
    assert moved.sum() == 4 and door[moved].all()   # 4 of the 8 doorways drawn the other way


def doorway_owners(m) -> list[tuple[str, str]]:
    """(room the doorway is drawn in, the other room it joins), for each free-choice doorway."""
    xs, ys = m.cells[:, 0], m.cells[:, 1]
    wall = ~m.free_mask
    door = (wall[ys, xs - 1] & wall[ys, xs + 1]) | (wall[ys - 1, xs] & wall[ys + 1, xs])
    hand = m.cell_region
    out = []
    for c in np.flatnonzero(door):
        joined = {int(hand[n]) for n in m.neighbours[c] if n >= 0 and not door[n]
                  and m.is_goal_cell[n] == m.is_goal_cell[c]}
        if len(joined) == 2:  # a doorway beside a goal room has one room of its class: forced
            other = (joined - {int(hand[c])}).pop()
            out.append((m.regions[hand[c]], m.regions[other]))
    return out


def has_cycle(edges: list[tuple[str, str]]) -> list[str] | None:
    """A directed cycle of the graph (depth-first search), or None."""
    nbrs: dict[str, list[str]] = {}
    for a, b in edges:
        nbrs.setdefault(a, []).append(b)
    state: dict[str, int] = {}

    def visit(u: str, path: list[str]) -> list[str] | None:
        state[u] = 1
        for v in nbrs.get(u, []):
            if state.get(v) == 1:
                return [*path[path.index(v):], u]
            if v not in state and (cyc := visit(v, [*path, u])) is not None:
                return cyc
        state[u] = 2
        return None

    for u in list(nbrs):
        if u not in state and (cyc := visit(u, [])) is not None:
            return cyc
    return None


def test_no_rule_ranking_the_rooms_draws_rooms8s_doorways():
    """Why find_rooms cannot equal rooms8's hand drawing by any rule that ranks the rooms.

    Orient each doorway from the room it is drawn in to the other room it joins. A rule of the
    form "a doorway joins the better of its two rooms", for any score of a room (goal or start
    distance, size, letter, value...), orients every edge down one total order: no cycle. The
    hand-drawn rooms8 has one (o owns the o|B door, B the p|B door, p the p|o door); rooms4 has
    none, and find_rooms' rule (fewer rooms from a goal room, then the first) reproduces it.
    """
    m8 = load_map("rooms8")
    owners = doorway_owners(m8)
    assert len(owners) == 7                     # the B|G door is forced (G holds goal cells)
    cycle = has_cycle(owners)
    assert cycle is not None and set(cycle) == {"o", "p", "B"}
    assert {("o", "B"), ("B", "p"), ("p", "o")} <= set(owners)
    m4 = load_map("rooms4")
    assert has_cycle(doorway_owners(m4)) is None
    assert np.array_equal(find_rooms(m4), m4.cell_region)


def test_rooms_of_generated_mazes_are_connected_and_goal_consistent():
    for seed in range(4):
        m = generate_rooms_map(5, 4, 3 + seed, "random", seed=seed)
        lab = find_rooms(m)
        assert blocks_connected(m, lab)
        gb = np.zeros(lab.max() + 1, bool)
        gb[lab[m.is_goal_cell]] = True
        assert goal_consistency(TabularMapping(lab, lab.max() + 1), m.is_goal_cell, gb).ok


def test_office_automatic_against_hand_regions():
    """The documented comparison (docs/guide.md): office with goal y, hand vs automatic."""
    text = load_map("office").to_text().replace("start: 16 6\n", "start: 16 6\ngoal: y\n")
    g = parse_map(text, "office_y")
    hand = analyze_levels(map_abstraction(g, 1, rooms="regions"))[0]
    auto = analyze_levels(map_abstraction(g, 1))[0]
    assert (hand.blocks, auto.blocks) == (5, 4)
    # the automatic rooms: the three top rooms and the corridor, each 2-cell door in the corridor
    assert auto.delta < hand.delta and hand.value_loss == auto.value_loss == 0.0
    assert round(hand.delta, 4) == 0.0415 and round(auto.delta, 4) == 0.0176


# ---------------------------------------------------------------------------- generic MDP
@pytest.mark.parametrize("partition", ["regions", "blocks2", "blocks5"])
def test_partition_abstract_mdp_is_partition_mdp_on_grids(partition):
    m = load_map("rooms8")
    labels = m.cell_region if partition == "regions" else block_partition(
        m, int(partition[-1]))[0]
    a = partition_abstract_mdp(grid_mdp(m), labels, 0.1, 0.9, goals=m.is_goal_cell)
    b = partition_mdp(m, labels, 0.1, 0.9)
    for field in ("ptr", "next_state", "prob", "reward", "terminated", "initial"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_partition_abstract_mdp_directed_and_checked():
    # 0 -> 1 -> 2 (goal), and 1 -> 0 back; blocks {0}, {1}, {2}: directed adjacency
    m = TabularMDP.from_transitions(3, 2, [
        (0, 0, 1, 1.0, 0.0, False), (0, 1, 0, 1.0, 0.0, False),
        (1, 0, 2, 1.0, 1.0, True), (1, 1, 0, 1.0, 0.0, False),
        (2, 0, 2, 1.0, 0.0, True), (2, 1, 2, 1.0, 0.0, True)], initial=[1, 0, 0], gamma=0.9)
    assert transition_adjacency(m, [0, 1, 2]).astype(int).tolist() == [
        [0, 1, 0], [1, 0, 1], [0, 0, 0]]
    v = value_iteration(partition_abstract_mdp(m, [0, 1, 2], fail_prob=0.0)).values
    assert np.allclose(v, [0.9, 1.0, 0.0])
    with pytest.raises(AbshapeError, match="Assumption 4"):
        partition_abstract_mdp(m, [0, 1, 1])
    with pytest.raises(AbshapeError, match="no goal"):
        partition_abstract_mdp(m, [0, 1, 1], goals=[False] * 3)
    with pytest.raises(AbshapeError, match="block 1 has no state"):
        partition_abstract_mdp(m, [0, 2, 2])


def test_block_graph_mdp_refuses_too_many_blocks():
    with pytest.raises(AbshapeError, match="at most 4096"):
        block_graph_mdp(np.zeros((5000, 5000), bool), np.zeros(5000, bool), np.ones(5000))


# ---------------------------------------------------------------------------- coarser levels
@pytest.mark.parametrize("seed", [0, 5])
def test_levels_nest_stay_connected_and_satisfy_assumption4(seed):
    m = generate_rooms_map(8, 8, 3, "random", seed=seed)
    a = map_abstraction(m)
    assert a.blocks[0] == 64 and a.blocks[-1] <= 8 and len(a.blocks) >= 3
    assert all(x > y for x, y in zip(a.blocks, a.blocks[1:], strict=False))
    for k in range(a.n_levels):
        lab = a.cell_labels[k]
        assert blocks_connected(m, lab)
        assert a.goal_consistency(k).ok
        assert a.goal_blocks(k).sum() == 1           # the goal room is never merged
        if k + 1 < a.n_levels:                        # φ_{k+1} ∘ φ_k: nesting
            assert np.array_equal((a.mapping_up(k) @ a.cell_mapping(k)).phi, a.cell_labels[k + 1])


def test_hops_per_level():
    m = generate_rooms_map(5, 1, 3)                 # a corridor of 5 rooms, goal at the end
    a = map_abstraction(m, 2, factor=2)
    assert a.hops(0) == 4 and a.blocks == (5, 3) and a.hops(1) == 2
    assert map_abstraction("office").hops(0) is None


def test_levels_k_and_refusals():
    m = generate_rooms_map(4, 4, 3)
    assert map_abstraction(m, 1).blocks == (16,)
    assert map_abstraction(m, 2).blocks == (16, 3)      # the goal room and two halves
    assert map_abstraction(m, 3).blocks == (16, 3, 2)
    with pytest.raises(AbshapeError, match="use at most --levels 3"):
        map_abstraction(m, 4)
    for bad in (0, "x", -2):
        with pytest.raises(AbshapeError, match="'auto' or a number"):
            map_abstraction(m, bad)
    path = [(i, i + 1) for i in range(3)]
    assert [p.tolist() for p in coarsen_levels(path, [1, 1, 1, 1], [0, 0, 0, 1], 2,
                                               factor=2)] == [[0, 0, 0, 1]]  # goal 3 alone


# ---------------------------------------------------------------------------- files
def test_files_round_trip(tmp_path):
    m = generate_rooms_map(6, 6, 4, "random", seed=1)
    goal = m.goal_regions[0]
    rows = ["".join("#" if c == "#" else "G" if c == goal else "." for c in r) for r in m.rows]
    plain = parse_map("start: 1 1\ngoal: G\n\n" + "\n".join(rows), "maze")
    a = map_abstraction(plain)
    out = tmp_path / "maze.txt"
    map_file, lv_file = write_abstraction(a, out, [{"delta": 0.5}] * a.n_levels)
    assert lv_file == levels_path(out) and lv_file.name == "maze.txt.levels.json"
    reread = load_map(str(map_file))                 # a plain map file, rooms as regions
    assert reread.n_regions == a.n_blocks(0)
    assert np.array_equal(reread.cell_region, a.cell_labels[0])
    back = read_levels(str(map_file))
    assert back is not None and back.names == a.names
    assert all(np.array_equal(x, y) for x, y in zip(back.cell_labels, a.cell_labels, strict=True))
    assert json.loads(lv_file.read_text())["levels"][1]["delta"] == 0.5
    assert load_abstraction(str(map_file), 1).blocks == a.blocks[:1]
    with pytest.raises(AbshapeError, match="holds"):
        load_abstraction(str(map_file), a.n_levels + 1)
    # a levels file beside another layout is refused
    other = tmp_path / "other.txt"
    other.write_text(generate_rooms_map(6, 6, 4, "random", seed=2).to_text())
    (tmp_path / "other.txt.levels.json").write_text(lv_file.read_text())
    with pytest.raises(AbshapeError, match="another layout"):
        load_abstraction(str(other))
    (tmp_path / "other.txt.levels.json").write_text("{not json")
    with pytest.raises(AbshapeError, match="cannot be read"):
        load_abstraction(str(other))
    assert read_levels("rooms4") is None


# ---------------------------------------------------------------------------- quality, training
def test_level_quality_is_analyze():
    a = map_abstraction(generate_rooms_map(3, 3, 3, "random", seed=4), 2, factor=2)
    ground = grid_mdp(a.grid)
    for k, q in enumerate(analyze_levels(a, time_limit=40)):
        r = analyze(ground, a.level_mdp(k), a.cell_mapping(k), 40,
                    ground_goals=a.grid.is_goal_cell, abstract_goals=a.goal_blocks(k))
        assert (q.blocks, q.delta, q.value_loss) == (r.n_abstract, r.delta, r.value_loss)
        assert q.start_value == r.start_value and q.goal_consistent == r.goal_consistent
    assert level_quality(ground, a.level_mdp(0), a.cell_mapping(0), None).value_loss == 0.0


def test_abstraction_levels_train():
    a = map_abstraction("rooms8", 2, factor=2)
    cfg = TabularConfig("active_passive", total_steps=2000, time_limit=30, eval_every=1000,
                        eval_episodes=0)
    levels = abstraction_levels(a, grid_mdp("rooms8"), cfg, cfg)
    assert [lv.name for lv in levels] == ["groups1", "rooms", "grid"]
    assert levels[1].mapping is not None and np.array_equal(levels[1].mapping.phi, a.parents[0])
    result = train_hierarchy(levels, [0], workers=1)
    assert [len(r) for r in result.runs] == [1, 1, 1]
    assert result.potentials[2] is not None and result.potentials[2].shape == (1, 144)
    with pytest.raises(AbshapeError, match="one abstract config, or 2"):
        abstraction_levels(a, grid_mdp("rooms8"), cfg, [cfg])

