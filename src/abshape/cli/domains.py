"""Commands on the domains: ``abshape maps``, ``abshape show MAP``, ``abshape solve MAP``.

Wherever a command takes ``MAP``, a built-in name (``rooms4``, ``rooms8``, ``office``) or a path to
a map file works. ``solve`` uses (and prints) the map's time limit: its ``time_limit:`` header, the
paper's value of a built-in map, else 100; the room level's is 30.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np

from abshape.cli.common import add_command, check_output_file
from abshape.core import AbshapeError
from abshape.envs.maps import (
    ABSTRACT_TIME_LIMIT,
    BUILTIN_MAPS,
    TIME_LIMITS,
    GridMap,
    load_map,
    map_time_limit,
)

DEFAULTS = {"ground": {"gamma": 0.95, "fail_prob": 0.05},
            "abstract": {"gamma": 0.9, "fail_prob": 0.1}}
"""Default γ and failure probability per level (the paper's 4-rooms settings [ref])."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``maps``, ``show`` and ``solve`` commands."""
    p = add_command(subparsers, "maps", cmd_maps, "list the built-in maps")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    from abshape.cli.generate import register_generate

    register_generate(p)  # ``abshape maps generate ...``

    p = add_command(subparsers, "show", cmd_show,
                    "print a map with its regions; optionally draw a PNG")
    p.add_argument("map", metavar="MAP", help="built-in map name or path to a map file")
    p.add_argument("--png", metavar="FILE", help="also draw the map into this PNG file")

    p = add_command(subparsers, "solve", cmd_solve,
                    "solve one level of a map exactly (value iteration)")
    p.add_argument("map", metavar="MAP", help="built-in map name or path to a map file")
    p.add_argument("--level", choices=("ground", "abstract"), default="ground",
                   help="the grid MDP (ground) or the room MDP (abstract); default ground")
    p.add_argument("--gamma", type=float, default=None,
                   help="discount (default: ground 0.95, abstract 0.9)")
    p.add_argument("--fail-prob", type=float, default=None,
                   help="failure probability (default: ground 0.05, abstract 0.1)")
    p.add_argument("--extra-edges", default="",
                   help="abstract level only: extra room edges, e.g. p-G,b-p (M2(b), M2(c))")
    p.add_argument("--tol", type=float, default=1e-10, help="value iteration tolerance")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _map_summary(grid: GridMap) -> dict[str, Any]:
    counts = np.bincount(grid.cell_region, minlength=grid.n_regions)
    return {
        "name": grid.name,
        "width": grid.width,
        "height": grid.height,
        "cells": grid.n_cells,
        "start": list(grid.start),
        "start_region": grid.regions[grid.cell_region[grid.start_cell]],
        "goal_regions": list(grid.goal_regions),
        "goal_cells": int(grid.goal_cells.size),
        "regions": {r: int(c) for r, c in zip(grid.regions, counts.tolist(), strict=True)},
        "edges": list(grid.region_edge_names()),
        "time_limit": grid.time_limit if grid.time_limit is not None
        else TIME_LIMITS.get(grid.name),
    }


def cmd_maps(args: argparse.Namespace) -> int:
    """List the built-in maps."""
    summaries = [_map_summary(load_map(name)) for name in BUILTIN_MAPS]
    if args.json:
        print(json.dumps({"maps": summaries}))
        return 0
    for s in summaries:
        goal = " ".join(s["goal_regions"]) or "(none: task automaton)"
        limit = s["time_limit"] if s["time_limit"] is not None else "-"
        print(f"{s['name']:8s} {s['width']}x{s['height']}, {s['cells']} cells, regions "
              f"{''.join(s['regions'])}, start {tuple(s['start'])}, goal {goal}, "
              f"time limit {limit}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    """Print a map, its regions and connectivity; draw it as a PNG with ``--png``."""
    if args.png:
        check_output_file(args.png, "--png", "PNG")
    grid = load_map(args.map)
    s = _map_summary(grid)
    # Draw first, so that an unwritable path fails before anything is printed.
    if args.png:
        from abshape.envs.render import map_figure

        fig = map_figure(grid)
        try:
            fig.savefig(args.png, dpi=120)
        except (OSError, ValueError) as err:
            raise AbshapeError(f"cannot write PNG {args.png!r}: {err}") from err
    print(f"map {grid.name}: {grid.width}x{grid.height}, {grid.n_cells} free cells")
    print("\n".join(grid.rows))
    print(f"start: {tuple(grid.start)} in region {s['start_region']!r}")
    goal = ", ".join(f"{g!r}" for g in grid.goal_regions) or "none (the goal comes from a task)"
    print(f"goal regions: {goal} ({s['goal_cells']} cells)")
    print("regions: " + ", ".join(f"{r} ({c} cells)" for r, c in s["regions"].items()))
    print("connectivity: " + (" ".join(s["edges"]) or "none"))
    print(f"time limit: {map_time_limit(grid)} ({_limit_source(grid)})")
    if args.png:
        print(f"wrote {os.fspath(args.png)}")
    return 0


def _limit_source(grid: GridMap) -> str:
    """Where the ground time limit of :func:`map_time_limit` comes from, in words."""
    if grid.time_limit is not None:
        return "the map's time_limit: header"
    if grid.name in TIME_LIMITS:
        return "the paper's, for this built-in map"
    return "the default: the map has no time_limit: header"


def _finite_or_none(x: float) -> float | None:
    """JSON has no infinity: a goal never reached (expected steps inf) prints as null."""
    return float(x) if np.isfinite(x) else None


def solve_level(grid: GridMap, level: str, gamma: float, fail_prob: float,
                extra_edges: str = "", tol: float = 1e-10) -> dict[str, Any]:
    """Solve one level exactly and describe the solution as a JSON-ready dict."""
    # Here, not at the top: numba and scipy (0.6 s) are for this command only.
    from abshape.envs import grid_mdp, parse_edges, room_mdp
    from abshape.mdp import expected_steps, finite_horizon_evaluation, value_iteration

    t0 = time.perf_counter()
    if level == "ground":
        if parse_edges(extra_edges):
            raise AbshapeError("--extra-edges applies to the abstract level; add --level abstract")
        mdp = grid_mdp(grid, fail_prob, gamma)
    else:
        mdp = room_mdp(grid, fail_prob, gamma, extra_edges)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = value_iteration(mdp, tol=tol)
    solve_s = time.perf_counter() - t0
    start = mdp.start_state()
    steps = expected_steps(mdp, sol.policy)
    out: dict[str, Any] = {
        "map": grid.name,
        "level": level,
        "states": mdp.n_states,
        "actions": mdp.n_actions,
        "transitions": mdp.nnz,
        "gamma": mdp.gamma,
        "fail_prob": fail_prob,
        "v_start": float(sol.values[start]),
        "optimal_expected_steps": _finite_or_none(steps[start]),
    }
    limit = map_time_limit(grid) if level == "ground" else ABSTRACT_TIME_LIMIT
    _, length = finite_horizon_evaluation(mdp, sol.policy, limit)
    out["time_limit"] = limit
    out["time_limit_source"] = (_limit_source(grid) if level == "ground"
                                else "the paper's, for the room level")
    out["expected_steps_with_time_limit"] = float(length[start])
    if level == "abstract":
        names = mdp.state_names or ()
        out["extra_edges"] = [f"{a}-{b}" for a, b in parse_edges(extra_edges)]
        out["edges"] = list(grid.region_edge_names())
        out["start_region"] = names[start]
        out["values"] = {n: float(v) for n, v in zip(names, sol.values, strict=True)}
        out["policy"] = {n: names[int(a)] for n, a, g in
                         zip(names, sol.policy, grid.is_goal_region, strict=True) if not g}
    else:
        out["start"] = list(grid.start)
    out["iterations"] = sol.iterations
    out["residual"] = sol.residual
    out["build_s"] = round(build_s, 6)
    out["solve_s"] = round(solve_s, 6)
    return out


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve a map's ground or abstract level; print a summary or one JSON object."""
    grid = load_map(args.map)
    gamma = DEFAULTS[args.level]["gamma"] if args.gamma is None else args.gamma
    fail = DEFAULTS[args.level]["fail_prob"] if args.fail_prob is None else args.fail_prob
    out = solve_level(grid, args.level, gamma, fail, args.extra_edges, args.tol)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{out['map']} {out['level']} level: {out['states']} states, gamma {out['gamma']}, "
          f"fail_prob {out['fail_prob']}")
    if args.level == "abstract":
        extra = ", ".join(out["extra_edges"]) or "none"
        print(f"edges: {' '.join(out['edges'])}; extra edges: {extra}")
        for r, v in out["values"].items():
            go = f" -> go {out['policy'][r]}" if r in out["policy"] else " (goal)"
            print(f"  V*({r}) = {v:.6f}{go}")
    print(f"V*(start) = {out['v_start']:.6f}")
    steps = out["optimal_expected_steps"]
    print("expected steps to the goal (greedy optimal policy, no time limit): "
          + ("never reached" if steps is None else f"{steps:.4f}"))
    print(f"  with the time limit {out['time_limit']} ({out['time_limit_source']}): "
          f"{out['expected_steps_with_time_limit']:.4f}")
    print(f"value iteration: {out['iterations']} sweeps, {out['solve_s']:.3f} s")
    return 0
