"""Partitions and levels files checked for what the code assumes (issue 25).

Each bad input is refused with one AbshapeError before its work: goal and non-goal cells in one
block, labels beyond int64 or far beyond the cell count (checked without an allocation of the
label's size), shapes in coarsen_levels; and the goal-mismatch message names cells, which
are the partition's states, not blocks.
"""

from __future__ import annotations

import json
import resource

import numpy as np
import pytest

from abshape.abstraction import map_abstraction, write_abstraction
from abshape.abstraction.blocks import coarsen, coarsen_levels
from abshape.abstraction.files import load_abstraction
from abshape.cli import main
from abshape.core import AbshapeError
from abshape.envs import load_map, partition_mdp
from abshape.envs.rooms import check_labels


def _levels_file(tmp_path, edit):
    map_file, lv_file = write_abstraction(map_abstraction("rooms8"), tmp_path / "m.txt")
    doc = json.loads(lv_file.read_text())
    edit(doc["levels"])
    lv_file.write_text(json.dumps(doc))
    return map_file


def _goal_cell_and_other(grid):
    goal = int(np.flatnonzero(grid.is_goal_cell)[0])
    other = int(np.flatnonzero(~grid.is_goal_cell)[0])
    return goal, other


def test_a_block_mixing_goal_and_non_goal_cells_is_refused_naming_the_cell():
    grid = load_map("rooms4")
    lab = grid.cell_region.copy()
    goal, other = _goal_cell_and_other(grid)
    lab[other] = lab[goal]
    x, y = grid.cells[other]
    names = ["g", "y", "r", "b"]  # block names: 4, while the bad states are cells (68)
    with pytest.raises(AbshapeError, match=rf"non-goal ground states .*: cell \({x}, {y}\)"):
        partition_mdp(grid, lab, state_names=names)
    assert partition_mdp(grid, lab, state_names=names, allow_goal_mismatch=True).state_names \
        == tuple(names)


@pytest.mark.parametrize("command", [["abstract"], ["train", "--steps", "100", "--seeds", "1",
                                                    "--levels", "auto", "--map"]])
def test_a_levels_file_mixing_goal_cells_is_one_line(tmp_path, capsys, command):
    grid = load_map("rooms8")
    goal, other = _goal_cell_and_other(grid)

    def mix(levels):
        cb = levels[0]["cell_block"]
        cb[other] = cb[goal]

    map_file = _levels_file(tmp_path, mix)
    assert main([*command, str(map_file)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "mixing goal and non-goal cells" in err


@pytest.mark.parametrize(("label", "match"), [
    (2 ** 70, "malformed"), (10 ** 9, "block .* has no cells"), (-1, "blocks are >= 0")])
def test_bad_labels_in_a_levels_file_are_refused_without_allocating(tmp_path, label, match):
    def bad(levels):
        levels[0]["cell_block"][3] = label

    map_file = _levels_file(tmp_path, bad)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(AbshapeError, match=match):
        load_abstraction(str(map_file))
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kb < 500_000  # an arange of 10**9 labels would be 8 GB


def test_check_labels_refuses_huge_and_overflowing_labels():
    with pytest.raises(AbshapeError, match=r"label 1180591620717411303424 is beyond 64-bit"):
        check_labels([0, 2 ** 70], 2)
    with pytest.raises(AbshapeError, match=r"block 1 has no states \(the largest label is "
                                           r"1000000000"):
        check_labels(np.array([0, 10 ** 9]), 2)
    assert check_labels([1, 0, 1], 3)[1] == 2


@pytest.mark.parametrize(("adjacency", "sizes", "classes", "match"), [
    ([(0, 1)], [1, 1, 1], [0, 0], r"classes has shape \(2,\)"),
    (np.ones((3, 3), bool), [1, 1], None, r"adjacency has shape \(3, 3\), expected \(2, 2\)"),
    ([(0, 5)], [1, 1], None, r"adjacency pair \(0, 5\) joins a block outside"),
    ([[0, 1, 2]], [1, 1, 1], None, r"pairs have shape \(1, 3\)"),
    ([(0, 1)], [[1, 1]], None, r"sizes has shape \(1, 2\)"),
    ([(0, 1)], [1, float("nan")], None, "finite size"),
    ([(0, 2 ** 70)], [1, 1], None, "matrix or"),
    ([], [], None, r"sizes has shape \(0,\)"),
])
def test_coarsen_checks_shapes(adjacency, sizes, classes, match):
    for f in (coarsen, coarsen_levels):
        with pytest.raises(AbshapeError, match=match):
            f(adjacency, sizes, classes)


def test_coarsen_keeps_taking_a_matrix_and_pairs():
    path = [(i, i + 1) for i in range(7)]
    adj = np.zeros((8, 8), bool)
    for i, j in path:
        adj[i, j] = True
    a = coarsen_levels(path, [1] * 8, levels=3, factor=2)
    b = coarsen_levels(adj, [1] * 8, levels=3, factor=2)
    c = coarsen_levels(np.array(path), [1] * 8, levels=3, factor=2)
    assert [p.tolist() for p in a] == [p.tolist() for p in b] == [p.tolist() for p in c] == [
        [0, 0, 1, 1, 2, 2, 3, 3], [0, 0, 1, 1]]
