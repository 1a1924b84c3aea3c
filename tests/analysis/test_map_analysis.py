"""The analysis of grid maps' room abstractions, checked against hand-derived values."""

from __future__ import annotations

import numpy as np
import pytest

from abshape.analysis import abstraction_figure, analyze_map, cell_image, report_section
from abshape.core import AbshapeError
from abshape.envs import load_map, parse_map

# Two rooms that touch along a whole wall: room b is entered from a at 4 cells of distinct value.
TWO_ROOMS = """start: 1 1
goal: G

#######
#aaaaG#
#abbbb#
#######
"""


def test_delta_of_rooms_that_touch_along_a_wall() -> None:
    grid = parse_map(TWO_ROOMS, "two")
    gamma = 0.9
    r = analyze_map(grid, gamma=gamma, fail_prob=0.0)
    # Deterministic moves: V*(cell) = γ^(d-1), d the BFS distance to G. From b, a is entered at
    # (1,2) d=5, (2,1) d=3, (3,1) d=2 and (4,1) d=1: half-range (1 - γ⁴)/2. From a, b is
    # entered at (2,2) d=4, (3,2) d=3, (4,2) d=2: half-range (γ - γ³)/2, smaller.
    assert r.delta == pytest.approx((1 - gamma**4) / 2)
    assert r.to_dict()["delta_pair"] == ["b", "a"]
    assert set(r.to_dict()["delta_witnesses"]) == {"(1,2)", "(4,1)"}
    assert r.goal_consistent


@pytest.mark.parametrize("name", ["rooms4", "rooms8"])
def test_room_maps_have_single_door_cells_so_delta_is_zero(name: str) -> None:
    # In both maps each pair of neighbouring rooms meets at one door cell that belongs to one
    # of them, so every block is entered at a single cell: δ = 0 for any γ and failure rate.
    for gamma in (0.9, 0.98):
        assert analyze_map(name, gamma=gamma).delta == 0.0


@pytest.mark.parametrize("edges", ["", "p-G", "p-G,b-p"])
def test_without_time_limit_shaping_changes_no_policy(edges: str) -> None:
    # Φ(goal) = 0, so with no truncation the biased MDP is potential-based shaping with a zero
    # terminal potential: ρ^{b*} = ρ* (Ng et al. 1999) whatever the modelling errors.
    r = analyze_map("rooms8", edges, time_limit=None)
    assert r.policies_differ == 0 and r.epsilon == 0.0 and r.value_loss == 0.0
    assert r.bound == 0.0


def test_modelling_error_is_reported_with_its_edges() -> None:
    r = analyze_map("rooms8", "p-G")
    d = r.to_dict()
    assert d["extra_edges"] == ["p-G"] and d["map"] == "rooms8" and d["time_limit"] == 100
    assert d["goal_consistent"] and 0.0 <= d["value_loss"] <= 1.0
    assert d["value_loss"] <= d["bound"]
    # Where the policies agree everywhere the loss is 0; where they differ, the loss is the
    # largest gap, attained at a cell where they differ.
    if r.policies_differ:
        s = r.value_loss_state
        assert s is not None and r.policy_optimal[s] != r.policy_biased[s]


def test_figure_has_six_readable_panels() -> None:
    grid = load_map("rooms4")
    fig = abstraction_figure(grid, analyze_map(grid))
    assert len(fig.axes) >= 6 and all(ax.images for ax in fig.axes[:6])
    img = cell_image(grid, np.ones(grid.n_cells))
    assert np.isnan(img).sum() == grid.height * grid.width - grid.n_cells
    with pytest.raises(AbshapeError, match="cells"):
        abstraction_figure(load_map("rooms8"), analyze_map(grid))


def test_report_section_lists_each_abstraction() -> None:
    reports = {"M2": analyze_map("rooms8"), "M2(b)": analyze_map("rooms8", "p-G")}
    text = report_section(reports, {"M2(b)": {"episodes to optimum": 420.0}})
    assert text.startswith("## Abstraction quality")
    rows = [line for line in text.splitlines() if line.startswith("| M2")]
    assert len(rows) == 2 and rows[0].endswith("| - |") and rows[1].endswith("| 420 |")
    header = next(line for line in text.splitlines() if line.startswith("| abstraction"))
    assert header.count("|") == rows[0].count("|")
