"""A seeded fuzz of the abstraction surfaces: only AbshapeError escapes, and the invariants hold.

Each case draws, from its own seed, a map (generated or built in, then cells flipped between
wall and free), a levels file written for it and then damaged (labels changed, made huge,
negative, fractional or not numbers, parents cut, keys dropped), and direct calls with mutated
arguments (partitions, block graphs, actions). Whatever the input, the library either refuses
it with :class:`AbshapeError` or returns a result with the properties the rest of the code
assumes, checked here independently of the code under test:

- one block per free cell, blocks numbered 0..B-1;
- every block connected (4-neighbour flood fill over its own cells);
- no block mixing goal and non-goal cells (Assumption 4);
- levels nested (each block of level k inside one block of level k + 1) and coarser;
- the same V* with one action per neighbour as with one action per block.

The default run is fast (``N_FAST`` cases); ``N_SLOW`` cases run under ``-m slow``. A failing
case prints its seed: ``_case(seed)`` replays it.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from abshape.abstraction import (
    coarsen_levels,
    load_abstraction,
    map_abstraction,
    write_abstraction,
)
from abshape.abstraction.rooms import find_rooms
from abshape.core import AbshapeError
from abshape.envs import load_map, parse_map, partition_mdp
from abshape.envs.generate import generate_rooms_map
from abshape.envs.maps import GridMap
from abshape.mdp import value_iteration

N_FAST = 40
N_SLOW = 3000


def _components(grid: GridMap, members: np.ndarray) -> int:
    """4-neighbour connected components of a set of cells (a flood fill written here)."""
    cells = {(int(x), int(y)) for x, y in grid.cells[members]}
    seen: set[tuple[int, int]] = set()
    parts = 0
    for c in cells:
        if c in seen:
            continue
        parts += 1
        todo = [c]
        seen.add(c)
        while todo:
            x, y = todo.pop()
            for n in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if n in cells and n not in seen:
                    seen.add(n)
                    todo.append(n)
    return parts


def _check_partition(grid: GridMap, lab: np.ndarray, connected: bool = True) -> int:
    assert lab.shape == (grid.n_cells,) and lab.dtype == np.int64
    B = int(lab.max()) + 1
    assert set(np.unique(lab).tolist()) == set(range(B))  # 0..B-1, no gaps
    for b in range(B):
        members = lab == b
        goal = grid.is_goal_cell[members]
        assert goal.all() or not goal.any(), f"block {b} mixes goal and non-goal cells"
        if connected:
            assert _components(grid, members) == 1, f"block {b} is not connected"
    return B


def _check_hierarchy(a, connected: bool = True) -> None:
    sizes = [_check_partition(a.grid, lab, connected) for lab in a.cell_labels]
    for k in range(1, a.n_levels):
        below, above = a.cell_labels[k - 1], a.cell_labels[k]
        for b in range(sizes[k - 1]):  # nested: a block below lies in one block above
            assert np.unique(above[below == b]).size == 1
        assert sizes[k] < sizes[k - 1]  # coarser
    if not a.grid.goal_regions:
        return
    for k in range(a.n_levels):  # equal V* with neighbour actions
        v_blocks = value_iteration(a.level_mdp(k), tol=1e-12).values
        v_nbrs = value_iteration(a.level_mdp(k, actions="neighbours"), tol=1e-12).values
        np.testing.assert_allclose(v_blocks, v_nbrs, atol=1e-9)


def _base_map(rng: np.random.Generator) -> GridMap:
    if rng.random() < 0.2:
        return load_map(str(rng.choice(["rooms4", "rooms8"])))
    w, h = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    if w * h < 2:
        w = 2
    doors = str(rng.choice(["middle", "random"]))
    return generate_rooms_map(w, h, int(rng.integers(3, 5)), doors,
                              seed=int(rng.integers(0, 100)), extra_doors=float(rng.random()))


def _mutate_map(grid: GridMap, rng: np.random.Generator) -> str:
    """The map's text with a few inner cells flipped between wall and a region."""
    head, _, body = grid.to_text().partition("\n\n")
    rows = [list(r) for r in body.splitlines()]
    for _ in range(int(rng.integers(0, 4))):
        y = int(rng.integers(1, max(2, len(rows) - 1)))
        x = int(rng.integers(1, max(2, len(rows[0]) - 1)))
        if y < len(rows) - 1 and x < len(rows[0]) - 1:
            rows[y][x] = "#" if rows[y][x] != "#" else str(rng.choice(list("abG")))
    return head + "\n\n" + "\n".join("".join(r) for r in rows) + "\n"


_BAD_VALUES = [-1, 2 ** 70, 10 ** 9, 1.5, "a", None, [], True, 2 ** 63]


def _damage_levels(doc: dict, rng: np.random.Generator) -> None:
    levels = doc["levels"]
    kind = int(rng.integers(0, 8))
    lv = levels[int(rng.integers(0, len(levels)))]
    key = "cell_block" if "cell_block" in lv else "parent"
    arr = lv[key]
    if kind == 0 and arr:  # one label changed to another block
        arr[int(rng.integers(0, len(arr)))] = int(rng.integers(0, max(arr) + 2))
    elif kind == 1 and arr:  # a bad value
        arr[int(rng.integers(0, len(arr)))] = _BAD_VALUES[int(rng.integers(0, len(_BAD_VALUES)))]
    elif kind == 2:  # cut or lengthen
        lv[key] = arr[:-1] if rng.random() < 0.5 else [*arr, 0]
    elif kind == 3:
        del lv[key]
    elif kind == 4:
        lv[key] = _BAD_VALUES[int(rng.integers(0, len(_BAD_VALUES)))]
    elif kind == 5 and arr:  # shuffle the labels
        lv[key] = [int(v) for v in rng.permutation(arr)]
    elif kind == 6:
        doc["levels"] = levels[:int(rng.integers(0, len(levels) + 1))]
    else:
        lv["name"] = _BAD_VALUES[int(rng.integers(0, len(_BAD_VALUES)))]


def _random_labels(grid: GridMap, rng: np.random.Generator) -> object:
    n = grid.n_cells
    kind = int(rng.integers(0, 6))
    if kind == 0:
        return rng.integers(0, max(2, n // 3), size=n)
    if kind == 1:
        return find_rooms(grid)
    if kind == 2:  # a wrong length
        return rng.integers(0, 3, size=n + int(rng.choice([-1, 1])))
    if kind == 3:
        lab = find_rooms(grid).astype(object)
        lab[int(rng.integers(0, n))] = _BAD_VALUES[int(rng.integers(0, len(_BAD_VALUES)))]
        return lab.tolist()
    if kind == 4:
        return rng.random(n)
    return np.zeros(n, dtype=np.int64)  # one block: a goal mixed with the rest


def _case(seed: int, tmp_path) -> None:
    rng = np.random.default_rng(seed)
    try:
        grid = parse_map(_mutate_map(_base_map(rng), rng), name=f"fuzz{seed}")
    except AbshapeError:
        return
    # 1. the automatic hierarchy of the (mutated) map
    try:
        a = map_abstraction(grid, levels=str(rng.choice(["auto", "1", "2", "3"])),
                            factor=float(rng.choice([1.5, 2.0, 4.0])))
    except AbshapeError:
        a = None
    if a is not None:
        _check_hierarchy(a)
        # 2. its levels file, damaged: refused, or read back as a valid hierarchy
        map_file, lv_file = write_abstraction(a, tmp_path / f"m{seed}.txt")
        doc = json.loads(lv_file.read_text())
        _damage_levels(doc, rng)
        lv_file.write_text(json.dumps(doc))
        try:
            b = load_abstraction(str(map_file))
        except AbshapeError:
            b = None
        if b is not None:
            _check_hierarchy(b, connected=False)  # a file's blocks need not be connected
    # 3. direct calls with mutated arguments
    labels = _random_labels(grid, rng)
    actions = str(rng.choice(["blocks", "neighbours", "nope"]))
    try:
        m = partition_mdp(grid, labels, actions=actions)  # type: ignore[arg-type]
    except AbshapeError:
        m = None
    if m is not None and actions == "blocks":
        n = partition_mdp(grid, labels, actions="neighbours")
        np.testing.assert_allclose(value_iteration(m, tol=1e-12).values,
                                   value_iteration(n, tol=1e-12).values, atol=1e-9)
    n_blocks = int(rng.integers(1, 8))
    pairs = rng.integers(-1, n_blocks + 1, size=(int(rng.integers(0, 10)), 2)).tolist()
    sizes = rng.integers(0, 5, size=n_blocks + int(rng.integers(-1, 2))).tolist()
    try:
        parents = coarsen_levels(pairs, sizes, levels=str(rng.choice(["auto", "1", "2", "x"])),
                                 top=int(rng.integers(1, 4)))
    except AbshapeError:
        return
    below = len(sizes)
    for p in parents:  # each level maps every block below onto 0..G-1
        assert p.shape == (below,) and set(p.tolist()) == set(range(int(p.max()) + 1))
        below = int(p.max()) + 1


def _run(seeds: range, tmp_path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # split regions of mutated maps warn (MapWarning)
        for seed in seeds:
            try:
                _case(seed, tmp_path)
            except AbshapeError:
                pass
            except AssertionError:
                raise
            except Exception as err:  # anything else is a bug: name the case
                raise AssertionError(f"seed {seed}: {type(err).__name__}: {err}") from err


def test_the_abstraction_surfaces_fuzz_fast(tmp_path):
    _run(range(N_FAST), tmp_path)


@pytest.mark.slow
def test_the_abstraction_surfaces_fuzz_long(tmp_path):
    _run(range(N_FAST, N_FAST + N_SLOW), tmp_path)
