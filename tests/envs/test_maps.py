"""Map parsing, the built-in maps (SPEC §1.1) and every listed bad input."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.envs.maps import (
    BUILTIN_MAPS,
    TIME_LIMITS,
    GridMap,
    load_map,
    parse_map,
    tiled_rooms_map,
)


def bfs_distances(rows: list[str] | tuple[str, ...], start: tuple[int, int]) -> dict:
    """Plain-Python BFS over the map text: (x, y) -> steps from start (independent of the code)."""
    dist = {start: 0}
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        for dx, dy in ((-1, 0), (0, -1), (1, 0), (0, 1)):
            n = (x + dx, y + dy)
            if rows[n[1]][n[0]] != "#" and n not in dist:
                dist[n] = dist[(x, y)] + 1
                queue.append(n)
    return dist


def edge_set(grid: GridMap, spec: str) -> set[tuple[int, int]]:
    out = set()
    for e in spec.split(", "):
        i, j = grid.region_index(e[0]), grid.region_index(e[2])
        out.add((min(i, j), max(i, j)))
    return out


def test_builtin_counts_start_goal():
    r4, r8, office = load_map("rooms4"), load_map("rooms8"), load_map("office")
    assert (r4.width, r4.height, r4.n_cells) == (11, 11, 68)
    assert (r8.width, r8.height, r8.n_cells) == (25, 11, 144)
    assert (office.width, office.height) == (21, 11)
    assert r4.start == (1, 9) and r4.rows[9][1] == "r" and r4.goal_regions == ("y",)
    assert r8.start == (2, 3) and r8.rows[3][2] == "g" and r8.goal_regions == ("G",)
    assert office.start == (16, 6) and office.goal_regions == () and office.goal_cells.size == 0
    goal_xy = {tuple(c) for c in r8.cells[r8.goal_cells].tolist()}
    assert goal_xy == {(22, 6), (23, 6), (22, 7), (23, 7)}
    assert set(BUILTIN_MAPS) == {"rooms4", "rooms8", "office"}
    assert TIME_LIMITS == {"rooms4": 50, "rooms8": 100}


@pytest.mark.parametrize(("name", "optimum"), [("rooms4", 11), ("rooms8", 26)])
def test_bfs_optimum(name, optimum):
    grid = load_map(name)
    dist = bfs_distances(grid.rows, grid.start)
    goal_xy = [tuple(c) for c in grid.cells[grid.goal_cells].tolist()]
    assert min(dist[g] for g in goal_xy) == optimum


def test_connectivity_matches_spec():
    r4, r8 = load_map("rooms4"), load_map("rooms8")
    assert r4.region_edges() == edge_set(r4, "r-g, r-b, y-g, y-b")
    assert r8.region_edges() == edge_set(r8, "g-b, g-r, r-y, y-p, p-o, o-B, p-B, B-G")


def test_derived_arrays_consistent():
    grid = load_map("rooms8")
    for k, (x, y) in enumerate(grid.cells.tolist()):
        assert grid.cell_index[y, x] == k
        assert grid.regions[grid.cell_region[k]] == grid.rows[y][x]
    assert (grid.cell_index == -1).sum() == grid.width * grid.height - grid.n_cells
    # row-major order: y first, then x
    keys = grid.cells[:, 1] * grid.width + grid.cells[:, 0]
    assert np.all(np.diff(keys) > 0)
    assert grid.regions[0] == "g" and set(grid.regions) == set("gbopryBG")
    assert grid.start_cell == grid.cell_index[3, 2]
    assert grid.is_goal_cell.sum() == 4
    with pytest.raises(AbshapeError, match="no region 'z'"):
        grid.region_index("z")
    # neighbours point at the 4-neighbouring free cells
    for k, (x, y) in enumerate(grid.cells.tolist()):
        for a, (dx, dy) in enumerate(((-1, 0), (0, -1), (1, 0), (0, 1))):
            expect = grid.cell_index[y + dy, x + dx]
            assert grid.neighbours[k, a] == expect


def test_tiny_map_edges_by_hand():
    grid = parse_map("start: 1 1\ngoal: c\n\n######\n#aa#c#\n#abbc#\n######\n")
    assert grid.regions == ("a", "c", "b")
    # a touches b (row 2), b touches c (row 2); a never touches c
    assert grid.region_edges() == {(0, 2), (1, 2)}
    assert grid.region_edge_names() == ("a-b", "c-b")


def test_roundtrip_and_load_path(tmp_path):
    grid = load_map("rooms8")
    path = tmp_path / "my8.txt"
    path.write_text(grid.to_text())
    again = load_map(str(path))
    assert again.rows == grid.rows and again.start == grid.start
    assert again.goal_regions == grid.goal_regions and again.name == "my8"
    assert load_map(path).n_cells == 144  # PathLike works too
    assert load_map(grid) is grid


def test_header_comments_crlf_trailing_spaces():
    text = "% a comment\r\nstart: 1 1\r\ngoal: b\r\n\r\n#### \r\n#ab#\t\r\n####\r\n"
    grid = parse_map(text)
    assert grid.rows == ("####", "#ab#", "####") and grid.goal_cells.tolist() == [1]


def test_region_chars():
    grid = parse_map("start: 1 1\ngoal: ~\n\n######\n#.-1~#\n######\n")
    assert grid.regions == (".", "-", "1", "~")


BAD_MAPS = [
    # (text, pattern the message must contain)
    ("start: 1 1\ngoal: b\n\n#####\n#ab#\n#####\n", r"row 1 has 4 characters, expected 5"),
    ("goal: b\n\n####\n#ab#\n####\n", r"no start.*start: X Y"),
    ("start: 0 1\ngoal: b\n\n####\n#ab#\n####\n", r"start \(0, 1\) \(row 1, column 0\) is a wall"),
    ("start: 9 1\ngoal: b\n\n####\n#ab#\n####\n", r"outside the 4x3 grid"),
    ("start: 1 1\ngoal: z\n\n####\n#ab#\n####\n", r"goal region 'z' has no cells"),
    ("start: 1 1\ngoal: b\n\n#####\n#a#b#\n#####\n", r"reachable from the start"),
    ("start: 1 1\ngoal: b\n\n####\n#abb\n####\n", r"row 1, column 3 is a free cell 'b' on the"),
    ("start: 1 1\ngoal: b\n\n#a##\n#ab#\n####\n", r"row 0, column 1 .*enclose the map"),
    ("start: 1 1\ngoal: b\n\n#####\n#a b#\n#####\n", r"row 1, column 2 holds ' '"),
    ("start: 1 1\ngoal: b\n#####\n#ab##\n#####\n", r"line 3 .*blank line between"),
    ("start: 1 1\nstart: 1 1\n\n####\n#ab#\n####\n", r"line 2 repeats the 'start'"),
    ("start: one 1\n\n####\n#ab#\n####\n", r"line 1: start is 'one 1'"),
    ("start: 1 1\ngoal: bb\n\n####\n#ab#\n####\n", r"not one character"),
    ("start: 1 1\ngoal: a\n\n####\n#ab#\n####\n", r"lies in goal region 'a'"),
    ("start: 1 1\nfoo: 3\n\n####\n#ab#\n####\n", r"line 2 'foo: 3' is not a header"),
    ("start: 1 1\n\n", r"no grid"),
    ("start: 1 1\ngoal: b\n\n####\n#ab#\n\n####\n", r"row 2 of the grid is blank"),
    ("start: 1 1\ngoal: b b\n\n####\n#ab#\n####\n", r"repeat a region"),
    ("start: 1 1\ngoal: b\n\n####\n#aé#\n####\n", r"row 1, column 2 holds 'é'"),
]


@pytest.mark.parametrize(("text", "pattern"), BAD_MAPS)
def test_bad_maps_name_the_problem(text, pattern):
    with pytest.raises(AbshapeError, match=pattern):
        parse_map(text)


def test_gridmap_direct_validation():
    with pytest.raises(AbshapeError, match=r"row 1 has 2 characters"):
        GridMap("x", ("###", "#a"), (1, 1))
    with pytest.raises(AbshapeError, match="give two integers"):
        GridMap("x", ("###", "#a#", "###"), ("a", "b"))  # type: ignore[arg-type]


def test_load_map_errors(tmp_path):
    with pytest.raises(AbshapeError, match="neither a built-in map"):
        load_map(str(tmp_path / "missing.txt"))
    bad = tmp_path / "bin.txt"
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(AbshapeError, match="cannot read map file"):
        load_map(str(bad))
    with pytest.raises(AbshapeError, match="cannot read map file"):
        load_map(str(tmp_path))  # a directory


def test_unreachable_free_cells_allowed():
    grid = parse_map("start: 1 1\ngoal: b\n\n######\n#ab#c#\n######\n")
    assert grid.n_cells == 3


@pytest.mark.parametrize(("nx", "ny", "room"), [(2, 2, 3), (3, 2, 4), (4, 5, 2)])
def test_tiled_rooms_map(nx, ny, room):
    grid = tiled_rooms_map(nx, ny, room)
    doors = (nx - 1) * ny + (ny - 1) * nx
    assert grid.n_cells == nx * ny * room * room + doors
    assert grid.goal_cells.size == room * room
    dist = bfs_distances(grid.rows, grid.start)
    assert len(dist) == grid.n_cells  # every cell is reachable


def test_tiled_rooms_map_errors():
    with pytest.raises(AbshapeError):
        tiled_rooms_map(1, 1)
    with pytest.raises(AbshapeError):
        tiled_rooms_map(0, 3)


# --------------------------------------------------------------- time_limit header, split regions
TWO_ROOMS = ("% a comment\nstart: 1 1\n% another\ngoal: b\ntime_limit: 12\n\n"
             "######\n#aa#b#\n#aaab#\n######\n")


def test_time_limit_header_parses_roundtrips_and_feeds_map_time_limit():
    from abshape.envs.maps import DEFAULT_TIME_LIMIT, map_time_limit

    m = parse_map(TWO_ROOMS, "two")
    assert m.time_limit == 12 and map_time_limit(m) == 12
    assert parse_map(m.to_text(), "two") == m          # the header survives to_text
    plain = parse_map(TWO_ROOMS.replace("time_limit: 12\n", ""), "two")
    assert plain.time_limit is None and "time_limit" not in plain.to_text()
    assert map_time_limit(plain) == DEFAULT_TIME_LIMIT == 100
    assert map_time_limit(load_map("rooms4")) == TIME_LIMITS["rooms4"] == 50
    # a built-in map's text has no header: its to_text (hashed into run specs) is unchanged
    assert load_map("rooms8").time_limit is None
    assert "time_limit" not in load_map("rooms8").to_text()
    # the analysis of a map uses its header too
    from abshape.analysis import map_time_limit as analysis_limit

    assert analysis_limit(m) == 12 and analysis_limit(plain) == 100


@pytest.mark.parametrize(("value", "line"), [("0", 5), ("-3", 5), ("ten", 5), ("1.5", 5)])
def test_bad_time_limit_header_names_line_and_fix(value, line):
    with pytest.raises(AbshapeError) as info:
        parse_map(TWO_ROOMS.replace("time_limit: 12", f"time_limit: {value}"), "two")
    msg = str(info.value)
    assert f"line {line}: time_limit is {value!r}" in msg and "integer T >= 1" in msg


def test_time_limit_header_given_twice_and_gridmap_validation():
    with pytest.raises(AbshapeError, match="repeats the 'time_limit' header"):
        parse_map(TWO_ROOMS.replace("time_limit: 12", "time_limit: 12\ntime_limit: 9"))
    with pytest.raises(AbshapeError, match="time_limit is 0"):
        GridMap("x", ("####", "#ab#", "####"), (1, 1), ("b",), 0)


def test_misspelt_header_key_and_map_name_get_a_suggestion():
    with pytest.raises(AbshapeError, match=r"'time_limit: T'; did you mean 'time_limit'\?$"):
        parse_map(TWO_ROOMS.replace("time_limit: 12", "time_limt: 12"))
    with pytest.raises(AbshapeError, match=r"rooms4, rooms8, office.*did you mean 'rooms8'\?$"):
        load_map("room8")
    with pytest.raises(AbshapeError) as info:
        load_map("zzz-not-a-map")
    assert "did you mean" not in str(info.value)


def test_split_region_warns_with_its_parts():
    # region a: the 4-cell room on the left and 1 stray cell right of room b
    text = "start: 1 1\ngoal: b\n\n#######\n#aa#ba#\n#aabbb#\n#######\n"
    with pytest.warns(Warning) as caught:
        m = parse_map(text, "stray")
    from abshape.envs.maps import MapWarning

    (w,) = [w for w in caught if issubclass(w.category, MapWarning)]
    msg = str(w.message)
    assert "map 'stray': region 'a' is split into 2 disconnected parts" in msg
    assert "4 cells from (1, 1), 1 cell from (5, 1)" in msg
    assert m.split_regions() == {"a": ((4, (1, 1)), (1, (5, 1)))}
    # it is accepted: the room MDP has one state for both parts
    assert m.regions == ("a", "b") and m.n_cells == 9


def test_split_regions_match_a_flood_fill_and_builtins_are_whole():
    import warnings

    rng = np.random.default_rng(3)
    for _ in range(20):
        inner = rng.choice(list("ab#"), size=(6, 8), p=[0.4, 0.4, 0.2])
        inner[0, 0] = "a"
        rows = ["#" * 10] + ["#" + "".join(r) + "#" for r in inner] + ["#" * 10]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = GridMap("r", tuple(rows), (1, 1))
        expected = {}
        for ch in m.regions:
            cells = {(x, y) for y, row in enumerate(rows) for x, c in enumerate(row) if c == ch}
            parts = []
            while cells:
                seed = min(cells, key=lambda c: (c[1], c[0]))
                todo, part = [seed], set()
                while todo:
                    c = todo.pop()
                    if c in cells:
                        cells.discard(c)
                        part.add(c)
                        todo += [(c[0] + dx, c[1] + dy)
                                 for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))]
                parts.append((len(part), seed))
            if len(parts) > 1:
                expected[ch] = tuple(sorted(parts, key=lambda p: (-p[0], p[1][1], p[1][0])))
        assert m.split_regions() == expected
    for name in BUILTIN_MAPS:
        assert load_map(name).split_regions() == {}


def _partition(labels: np.ndarray) -> set[frozenset[int]]:
    return {frozenset(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels)}


@pytest.mark.parametrize("seed", range(4))
def test_cell_components_is_the_same_partition_with_and_without_scipy(monkeypatch, seed):
    """Small maps are labelled in Python (no scipy import), large ones by scipy: the same parts,
    on the free-cell graph and on each region's own graph."""
    import abshape.envs.maps as maps

    rng = np.random.default_rng(seed)
    inner = rng.choice(list("ab#"), size=(30, 40), p=[0.35, 0.35, 0.3])
    rows = tuple(["#" * 42] + ["#" + "".join(r) + "#" for r in inner] + ["#" * 42])
    m = GridMap("r", rows, tuple(int(v) + 1 for v in np.argwhere(inner != "#")[0][::-1]))
    nb = m.neighbours
    same = np.where((nb >= 0) & (m.cell_region[nb] == m.cell_region[:, None]), nb, -1)
    python = [maps.cell_components(t) for t in (nb, same)]
    monkeypatch.setattr(maps, "_SCIPY_COMPONENTS_FROM", 1)
    assert [_partition(maps.cell_components(t)) for t in (nb, same)] == [
        _partition(p) for p in python]
    assert len(_partition(python[1])) > len(_partition(python[0])) > 1  # the test can fail


@pytest.mark.parametrize("scipy_from", [1, 10**9])
def test_goal_reachability_on_both_paths(monkeypatch, scipy_from):
    import abshape.envs.maps as maps

    monkeypatch.setattr(maps, "_SCIPY_COMPONENTS_FROM", scipy_from)
    assert parse_map("start: 1 1\ngoal: b\n\n######\n#aa#b#\n#aabb#\n######\n").n_cells == 7
    with pytest.raises(AbshapeError, match="reachable from the start"):
        parse_map("start: 1 1\ngoal: b\n\n######\n#aa#b#\n#aa#b#\n######\n")
