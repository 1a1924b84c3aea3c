"""The analysis of a grid map's room abstraction: M1 (cells), M2 (rooms), φ (cell → room)."""

from __future__ import annotations

import dataclasses
from typing import Literal

from abshape.analysis.quality import AbstractionReport, analyze
from abshape.envs import (
    TIME_LIMITS,
    GridMap,
    grid_mdp,
    load_map,
    parse_edges,
    region_mapping,
    room_mdp,
)
from abshape.envs.rooms import EdgeSpec

DEFAULT_TIME_LIMIT = 100
"""The biased MDP's time limit for maps without an entry in :data:`abshape.envs.TIME_LIMITS`."""


def map_time_limit(grid: GridMap) -> int:
    """The ground time limit of a map: its ``time_limit:`` header, its [ref] value, else 100.

    Example:
        >>> map_time_limit(load_map("rooms4"))
        50
    """
    if grid.time_limit is not None:
        return grid.time_limit
    return TIME_LIMITS.get(grid.name, DEFAULT_TIME_LIMIT)


def analyze_map(grid_or_name: GridMap | str, extra_edges: EdgeSpec = (), gamma: float = 0.95,
                fail_prob: float = 0.05, abstract_gamma: float = 0.9,
                abstract_fail_prob: float = 0.1,
                time_limit: int | Literal["map"] | None = "map",
                end_mode: str = "kept") -> AbstractionReport:
    """Analyse the room abstraction of a map (SPEC §1.2-1.3) with :func:`analyze`.

    Args:
        grid_or_name: a :class:`GridMap`, a built-in name or a map path.
        extra_edges: abstract edges the grid does not have (``"p-G,b-p"``: the modelling errors
            of Fig. 7, M2(b) and M2(c)).
        gamma: γ of the ground MDP (and of the shaping).
        fail_prob: the ground failure probability.
        abstract_gamma: γ of the room MDP (its V* is the potential).
        abstract_fail_prob: the room MDP's failure probability.
        time_limit: the biased MDP's time limit: ``"map"`` (the map's, :func:`map_time_limit`),
            an integer, or None (no limit: then ρ^{b*} = ρ*).
        end_mode: ``"kept"`` (the paper's) or ``"zeroed"`` potential at episode ends.

    Example:
        >>> r = analyze_map("rooms4")
        >>> r.goal_consistent, r.n_ground, r.n_abstract, r.delta
        (True, 68, 4, 0.0)
    """
    grid = load_map(grid_or_name)
    edges = parse_edges(extra_edges)
    ground = grid_mdp(grid, fail_prob, gamma)
    abstract = room_mdp(grid, abstract_fail_prob, abstract_gamma, edges)
    limit = map_time_limit(grid) if time_limit == "map" else time_limit
    edge_text = ",".join(f"{a}-{b}" for a, b in edges)
    report = analyze(
        ground, abstract, region_mapping(grid), limit, end_mode,
        ground_goals=grid.is_goal_cell, abstract_goals=grid.is_goal_region,
        name=grid.name + (f" +{edge_text}" if edge_text else ""),
    )
    return dataclasses.replace(report, extra={
        "map": grid.name, "extra_edges": [f"{a}-{b}" for a, b in edges],
        "fail_prob": fail_prob, "abstract_fail_prob": abstract_fail_prob})
