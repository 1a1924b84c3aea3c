"""Property tests: any map text either parses or raises AbshapeError, never anything else."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from abshape.core import AbshapeError
from abshape.envs.grid import grid_mdp
from abshape.envs.maps import GridMap, parse_map
from abshape.envs.rooms import block_partition, partition_mdp, room_mdp

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def map_texts(draw):
    """Mostly well-formed headers and grids, each kind of damage mixed in now and then."""
    h = draw(st.integers(1, 6))
    w = draw(st.integers(1, 7))
    rows = [draw(st.text(st.sampled_from("##aaabbG."), min_size=w, max_size=w))
            for _ in range(h)]
    damage = draw(st.integers(0, 9))
    if damage == 0:  # a character that is neither wall nor region
        y, x = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
        rows[y] = rows[y][:x] + draw(st.sampled_from(" \té\x00")) + rows[y][x + 1:]
    elif damage == 1:  # a ragged row
        y = draw(st.integers(0, h - 1))
        rows[y] = rows[y] + "a" if draw(st.booleans()) else rows[y][:-1]
    if damage != 2:  # enclose it, unless testing the border rule
        rows = ["#" * (w + 2)] + ["#" + r + "#" for r in rows] + ["#" * (w + 2)]
    head = []
    if damage != 3:
        x, y = draw(st.integers(0, w + 1)), draw(st.integers(0, h + 1))
        head.append(f"start: {x} {y}" if damage != 4 else f"start: {x}")
    if draw(st.integers(0, 3)):
        head.append("goal: " + " ".join(draw(st.lists(st.sampled_from("abGGz"), max_size=2))))
    if damage == 5:
        head.append(draw(st.text(max_size=10)))
    sep = "\n" if damage == 6 else draw(st.sampled_from(["\n\n", "\r\n\r\n"]))
    return "\n".join(head) + sep + "\n".join(rows) + draw(st.sampled_from(["", "\n", "\n\n"]))


# random regions are often split: the MapWarning is expected and tested in test_maps.py
@pytest.mark.filterwarnings("ignore::abshape.envs.maps.MapWarning")
@SETTINGS
@given(map_texts())
def test_structured_map_texts_build_or_raise_abshape_error(text):
    try:
        grid = parse_map(text)
    except AbshapeError:
        return
    assert isinstance(grid, GridMap) and grid.n_cells >= 1
    assert grid.rows[grid.start[1]][grid.start[0]] != "#"
    # a map that parses gives working models (or a clear error for a goal-less map)
    try:
        mdp = grid_mdp(grid)
        rooms = room_mdp(grid)
        labels, _ = block_partition(grid, 2)
        partition_mdp(grid, labels)
    except AbshapeError as err:
        assert not grid.goal_regions, err
        return
    assert mdp.n_states == grid.n_cells and rooms.n_states == grid.n_regions


@pytest.mark.filterwarnings("ignore::abshape.envs.maps.MapWarning")
@SETTINGS
@given(st.text(max_size=80))
def test_arbitrary_text_builds_or_raises_abshape_error(text):
    with contextlib.suppress(AbshapeError):
        parse_map(text)
