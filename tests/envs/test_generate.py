"""Generated maps: valid, solvable, the right rooms and doors, deterministic, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import ndimage

from abshape.abstraction import find_rooms
from abshape.cli import main
from abshape.core import AbshapeError
from abshape.envs import GridMap, grid_mdp, load_map, tiled_rooms_map
from abshape.envs.generate import (
    ROOM_CHARS,
    generate_rooms_map,
    parse_rooms,
    room_layout,
)
from abshape.mdp import expected_steps, value_iteration


def n_components(grid: GridMap) -> int:
    return ndimage.label(grid.free_mask)[1]


def room_graph(grid: GridMap) -> tuple[int, frozenset[tuple[int, int]]]:
    lab = find_rooms(grid)
    return int(lab.max()) + 1, grid.label_edges(lab)


def connected(n: int, edges) -> bool:
    seen, todo = {0}, [0]
    nbrs: dict[int, list[int]] = {i: [] for i in range(n)}
    for i, j in edges:
        nbrs[i].append(j)
        nbrs[j].append(i)
    while todo:
        for j in nbrs[todo.pop()]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    return len(seen) == n


@pytest.mark.parametrize("w,h,k", [(2, 2, 3), (4, 3, 5), (5, 5, 4)])
def test_middle_doors_tile_every_wall(w, h, k):
    m = generate_rooms_map(w, h, k)
    n_doors = (w - 1) * h + w * (h - 1)
    assert m.n_cells == w * h * k * k + n_doors
    assert (m.width, m.height) == (w * (k + 1) + 1, h * (k + 1) + 1)
    assert n_components(m) == 1                       # every cell reachable
    n, edges = room_graph(m)
    assert n == w * h and len(edges) == n_doors       # the grid graph of the rooms
    # the same cells and goal as the existing tiled benchmark map
    t = tiled_rooms_map(w, h, k)
    assert np.array_equal(m.free_mask, t.free_mask)
    assert np.array_equal(m.is_goal_cell, t.is_goal_cell) and m.start == t.start


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_random_tree_connects_the_rooms(seed):
    m = generate_rooms_map(5, 4, 3, "random", seed=seed, extra_doors=0.0)
    n, edges = room_graph(m)
    assert n == 20 and len(edges) == 19 and connected(n, edges)   # a spanning tree
    assert n_components(m) == 1 and m.n_cells == 20 * 9 + 19
    steps = expected_steps(grid_mdp(m), value_iteration(grid_mdp(m)).policy)
    assert np.isfinite(steps[m.start_cell])          # solvable


def test_extra_doors_add_loops():
    w, h = 6, 5
    walls = (w - 1) * h + w * (h - 1)
    lay = room_layout(w, h, 4, "random", seed=3, extra_doors=0.5)
    assert lay.tree_doors == w * h - 1
    assert lay.doors.shape[0] == w * h - 1 + round(0.5 * (walls - (w * h - 1)))
    m = generate_rooms_map(w, h, 4, "random", seed=3, extra_doors=0.5)
    _, edges = room_graph(m)
    assert len(edges) == lay.doors.shape[0]
    room = [ROOM_CHARS.index(r) for r in m.regions]  # block (first appearance) -> row-major room
    assert {tuple(e) for e in lay.doors.tolist()} == {
        (min(room[i], room[j]), max(room[i], room[j])) for i, j in edges}


def test_determinism_by_seed():
    a = generate_rooms_map(6, 6, 5, "random", seed=11)
    b = generate_rooms_map(6, 6, 5, "random", seed=11)
    c = generate_rooms_map(6, 6, 5, "random", seed=12)
    assert a.rows == b.rows and a.rows != c.rows


def test_rooms_are_regions_and_find_rooms_recovers_them():
    for doors in ("middle", "random"):
        m = generate_rooms_map(7, 5, 4, doors, seed=2)
        assert m.n_regions == 35 and set(m.regions) == set(ROOM_CHARS[:35])
        counts = np.bincount(m.cell_region)
        assert counts.min() >= 16                    # K² cells plus the doors they hold
        assert m.goal_regions == (ROOM_CHARS[34],)
        assert counts[m.region_index(m.goal_regions[0])] == 16  # the goal room takes no door
        goal = m.goal_regions[0]
        plain = GridMap("plain", tuple("".join(ch if ch in "#" + goal else "." for ch in row)
                                       for row in m.rows), m.start, (goal,))
        assert np.array_equal(find_rooms(plain), m.cell_region)   # the same rule, exactly


def test_many_rooms_are_one_region():
    m = generate_rooms_map(10, 10, 3)
    assert m.regions == (".", "G") and m.goal_regions == ("G",) and m.goal_cells.size == 9


def test_parse_rooms_and_refusals():
    assert parse_rooms("3x4") == (3, 4)
    for bad in ("3", "axb", "0x3", "3x-1"):
        with pytest.raises(AbshapeError, match="--rooms"):
            parse_rooms(bad)
    with pytest.raises(AbshapeError, match="at least 3x3"):
        generate_rooms_map(3, 3, 2)
    with pytest.raises(AbshapeError, match="one room"):
        generate_rooms_map(1, 1, 5)
    with pytest.raises(AbshapeError, match="'middle' or 'random'"):
        generate_rooms_map(2, 2, 3, "diagonal")  # type: ignore[arg-type]
    with pytest.raises(AbshapeError, match=r"in \[0, 1\]"):
        generate_rooms_map(2, 2, 3, "random", extra_doors=1.5)
    with pytest.raises(AbshapeError, match="GB"):
        generate_rooms_map(20, 20, 9, memory=10_000_000)


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_cli_generate(capsys, tmp_path):
    status, out, _ = run(capsys, "maps")
    assert status == 0 and out.split()[0] == "rooms4"           # still lists the maps
    status, out, _ = run(capsys, "maps", "generate", "--rooms", "3x2", "--room-size", "3")
    assert status == 0 and out.startswith("start: 1 1\ngoal: f\n")
    path = tmp_path / "maze.txt"
    status, out, _ = run(capsys, "maps", "generate", "--rooms", "4x4", "--room-size", "5",
                         "--doors", "random", "--seed", "3", "--out", str(path), "--json")
    s = json.loads(out)
    m = load_map(str(path))
    assert m.rows == generate_rooms_map(4, 4, 5, "random", seed=3).rows
    assert s["cells"] == m.n_cells and s["n_rooms"] == 16 and s["tree_doors"] == 15
    assert s["n_doors"] == 15 + round(0.1 * (24 - 15)) and "text" not in s
    for argv, msg in ((["--rooms", "2x2", "--room-size", "2"], "--room-size is 2"),
                      (["--rooms", "2", "--room-size", "3"], "--rooms is '2'"),
                      (["--rooms", "2x2", "--room-size", "3", "--out", str(tmp_path)],
                       "is a folder")):
        status, out, err = run(capsys, "maps", "generate", *argv)
        assert status == 2 and out == "" and len(err.strip().splitlines()) == 1 and msg in err


def test_generated_maps_get_a_time_limit_the_goal_fits_in(tmp_path, capsys):
    from abshape.envs.maps import goal_distance

    out = tmp_path / "row.txt"
    assert main(["maps", "generate", "--rooms", "10x1", "--room-size", "3", "--out",
                 str(out)]) == 0
    grid = load_map(str(out))
    # one move down to the doorway row, then 36 to the right, into the last room's first cell
    assert goal_distance(grid) == 37
    assert grid.time_limit == 3 * 37
    # short mazes keep the default limit of 100; an explicit limit is written as given
    assert main(["maps", "generate", "--rooms", "2x2", "--room-size", "3", "--out",
                 str(out)]) == 0
    assert load_map(str(out)).time_limit == 100
    assert main(["maps", "generate", "--rooms", "2x2", "--room-size", "3", "--time-limit",
                 "40", "--out", str(out)]) == 0
    assert load_map(str(out)).time_limit == 40
    capsys.readouterr()
    assert main(["maps", "generate", "--rooms", "2x2", "--room-size", "3", "--time-limit",
                 "soon"]) == 2
    assert "--time-limit is 'soon'; give an integer >= 1 or auto" in capsys.readouterr().err


@pytest.mark.parametrize(("w", "h", "doors"), [(1, 2, "middle"), (1, 5, "middle"),
                                               (1, 4, "random"), (5, 1, "random"),
                                               (3, 1, "middle")])
def test_one_room_wide_or_high_maps_are_built(w, h, doors):
    """With one room per row, rooms one above the other once looked side by side (issue 25)."""
    k = 3
    m = generate_rooms_map(w, h, k, doors, seed=2)
    assert m.n_cells == w * h * k * k + (w * h - 1)   # a path of rooms: W H - 1 doors
    assert n_components(m) == 1
    n, edges = room_graph(m)
    assert n == w * h and len(edges) == w * h - 1 and connected(n, edges)
    for x, y in room_layout(w, h, k, doors, seed=2).door_cells.tolist():
        assert 0 < x < m.width - 1 and 0 < y < m.height - 1  # never in the border wall


def test_a_negative_seed_is_one_line(capsys):
    for doors in ("middle", "random"):
        with pytest.raises(AbshapeError, match=r"--seed is -1; give an integer >= 0"):
            generate_rooms_map(2, 2, 3, doors, seed=-1)
    assert main(["maps", "generate", "--rooms", "2x2", "--room-size", "3", "--seed=-1"]) == 2
    assert capsys.readouterr().err.strip() == "abshape maps: error: --seed is -1; give an " \
                                              "integer >= 0"
