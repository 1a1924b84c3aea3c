"""``abshape analyze MAP``: δ, ε, the Theorem 1 bound and the exact value loss of a map's rooms.

γ and the failure probability apply to the ground level; the abstract (room) level keeps γ 0.9
and failure 0.1 unless set. ``--png DIR`` draws the heatmaps of
:func:`abshape.analysis.abstraction_figure` into ``DIR/analysis_<map>[_<edges>].png``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from typing import Any, Literal

from abshape.analysis import abstraction_figure, analyze_map, learned_policy_check
from abshape.core import AbshapeError
from abshape.envs import GridMap, grid_mdp, load_map


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` command."""
    p = subparsers.add_parser(
        "analyze", help="abstraction quality of a map's rooms: δ, ε, Theorem 1 bound, value loss")
    p.add_argument("map", metavar="MAP", help="built-in map name or path to a map file")
    p.add_argument("--extra-edges", default="",
                   help="abstract edges the grid lacks, e.g. p-G (M2(b)) or p-G,b-p (M2(c))")
    p.add_argument("--gamma", type=float, default=0.95, help="ground discount (default 0.95)")
    p.add_argument("--fail-prob", type=float, default=0.05,
                   help="ground failure probability (default 0.05)")
    p.add_argument("--abstract-gamma", type=float, default=0.9,
                   help="room-level discount (default 0.9)")
    p.add_argument("--abstract-fail-prob", type=float, default=0.1,
                   help="room-level failure probability (default 0.1)")
    limit = p.add_mutually_exclusive_group()
    limit.add_argument("--time-limit", type=int, default=None,
                       help="mean time limit T of the biased MDP (default: the map's, e.g. "
                            "rooms8 100; modelled as truncation w.p. 1/T per step)")
    limit.add_argument("--no-time-limit", action="store_true",
                       help="no truncation in the biased MDP (then ρ^{b*} = ρ*)")
    p.add_argument("--end-mode", choices=("kept", "zeroed"), default="kept",
                   help="potential at episode ends in the biased MDP (default kept, the paper's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", metavar="DIR", help="write the heatmaps into this directory")
    p.add_argument("--run", metavar="FILE", nargs="+", default=[],
                   help="saved training runs (NPZ) on this map: also report the value loss of "
                        "their greedy active and passive tables (use the run's --gamma)")
    p.set_defaults(func=cmd_analyze)


def cmd_analyze(args: argparse.Namespace) -> int:
    """Run the analysis of one map and print it."""
    for name in ("gamma", "abstract_gamma"):
        value = getattr(args, name)
        if not 0.0 <= value < 1.0:
            raise AbshapeError(f"--{name.replace('_', '-')} is {value}; it must be in [0, 1) "
                               "(the bound divides by (1 - γ)²)")
    if args.time_limit is not None and args.time_limit < 1:
        raise AbshapeError(f"--time-limit is {args.time_limit}; it must be >= 1")
    grid = load_map(args.map)
    time_limit: int | Literal["map"] | None = (None if args.no_time_limit else
                                    args.time_limit if args.time_limit is not None else "map")
    report = analyze_map(grid, args.extra_edges, gamma=args.gamma, fail_prob=args.fail_prob,
                         abstract_gamma=args.abstract_gamma,
                         abstract_fail_prob=args.abstract_fail_prob,
                         time_limit=time_limit,
                         end_mode=args.end_mode)
    runs = [_run_check(path, grid, args) for path in args.run]
    written = None
    if args.png:
        os.makedirs(args.png, exist_ok=True)
        edges = "_".join(report.extra.get("extra_edges", []))
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", f"analysis_{grid.name}" +
                      (f"_{edges}" if edges else ""))
        written = os.path.join(args.png, stem + ".png")
        fig = abstraction_figure(grid, report)
        tmp = written + ".tmp.png"
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, written)
    if args.json:
        d = report.to_dict()
        if written:
            d["png"] = written
        if runs:
            d["runs"] = runs
        print(json.dumps(d, allow_nan=False))
    else:
        print(report.to_markdown(), end="")
        if math.isfinite(report.bound) and report.bound >= 1.0:
            print("\nThe bound is at least 1, the largest possible loss in a Goal MDP: "
                  "vacuous here.")
        if runs:
            print("\n| run | seed | active loss | active start gap | passive loss | "
                  "passive start gap |\n|---|---|---|---|---|---|")
            for row in runs:
                cells = [row["active_loss"], row["active_start_gap"], row["passive_loss"],
                         row["passive_start_gap"]]
                text = " | ".join("-" if c is None else f"{c:.4g}" for c in cells)
                print(f"| {row['path']} | {row['seed']} | {text} |")
        if written:
            print(f"\nheatmaps: {written}")
    return 0


def _run_check(path: str, grid: GridMap, args: argparse.Namespace) -> dict[str, Any]:
    """Greedy-policy losses of one saved run's tables on the ground MDP (Def. 4)."""
    from abshape.experiments.results import load_run

    if not os.path.isfile(path):
        raise AbshapeError(f"run file {path!r} does not exist")
    run = load_run(path)
    ground = grid_mdp(grid, args.fail_prob, args.gamma)
    if run.q_passive.shape != (ground.n_states, ground.n_actions):
        raise AbshapeError(
            f"run {path!r} has Q tables of shape {run.q_passive.shape}, but map {grid.name!r} "
            f"has ({ground.n_states}, {ground.n_actions}) states and actions"
        )
    check = learned_policy_check(ground, {"active": run.q_active, "passive": run.q_passive})
    return {"path": path, "seed": int(run.seed), "algorithm": str(run.algorithm), **check}
