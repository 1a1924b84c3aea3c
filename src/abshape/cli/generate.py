"""``abshape maps generate``: regular tilings of rooms and random room mazes, at any scale.

``abshape maps`` alone still lists the built-in maps; ``abshape maps generate --rooms WxH
--room-size K [--doors middle|random] [--extra-doors F] [--seed S] [--out FILE]`` writes a
generated map (:func:`abshape.envs.generate.generate_rooms_map`): to ``FILE``, else to stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from typing import Any

from abshape.cli.common import add_command
from abshape.core import AbshapeError

DESCRIPTION = ("A map of W x H rooms of K x K cells. --doors middle: a door in the middle of every "
               "wall; random: a random spanning tree of the rooms plus a fraction of the other "
               "walls, each door at a random place. Start: the top-left cell; goal: the "
               "bottom-right room. Up to 93 rooms, each room is a region.")
"""The command's ``--help`` description."""


def register_generate(maps_parser: argparse.ArgumentParser) -> None:
    """Add the optional ``generate`` subcommand to the ``maps`` command."""
    sub = maps_parser.add_subparsers(dest="maps_command", metavar="generate", required=False)
    p = add_command(sub, "generate", cmd_generate,
                    "generate a map of WxH square rooms (regular or a random maze)", DESCRIPTION)
    p.add_argument("--rooms", required=True, metavar="WxH", help="rooms per row x per column")
    p.add_argument("--room-size", type=int, required=True, metavar="K",
                   help="side of a room in cells (>= 3)")
    p.add_argument("--doors", choices=("middle", "random"), default="middle",
                   help="door layout (default middle)")
    p.add_argument("--extra-doors", type=float, default=0.1, metavar="F",
                   help="random doors: fraction of the walls off the tree that get a door too "
                        "(default 0.1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random doors (default 0)")
    p.add_argument("--time-limit", default="auto", metavar="T|auto",
                   help="the map's time_limit: header: an integer >= 1, or auto (default): three "
                        "times the moves from the start to the goal, at least 100")
    p.add_argument("--name", default=None, help="the map's name (default: from the arguments)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write the map file here (default: print it)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (with the map text unless --out)")


def auto_time_limit(grid: Any) -> int:
    """Three times the moves from the start to the nearest goal, at least the default 100.

    With failures and exploration an episode needs more than the shortest path; the default
    limit of 100 alone is too short for large generated mazes (a 4x4-room map of 9x9 rooms is
    67 moves across).
    """
    from abshape.envs.maps import DEFAULT_TIME_LIMIT, goal_distance

    return max(DEFAULT_TIME_LIMIT, 3 * int(goal_distance(grid)))


def cmd_generate(args: argparse.Namespace) -> int:
    """Generate one map; write or print it."""
    from abshape.envs.generate import (
        check_generate_args,
        estimate_map_bytes,
        generate_rooms_map,
        parse_rooms,
        room_layout,
    )

    w, h = parse_rooms(args.rooms)
    check_generate_args(w, h, args.room_size, args.doors, args.extra_doors)
    limit_arg = str(args.time_limit)
    if limit_arg != "auto" and not (limit_arg.isdigit() and int(limit_arg) >= 1):
        raise AbshapeError(f"--time-limit is {limit_arg!r}; give an integer >= 1 or auto")
    if limit_arg != "auto":
        from abshape.validation import check_time_limit

        check_time_limit("--time-limit", int(limit_arg))
    if args.out is not None:
        if os.path.isdir(args.out):
            raise AbshapeError(f"--out {args.out!r} is a folder; give a file name")
        parent = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(parent):
            raise AbshapeError(f"--out {args.out!r}: the folder {parent} does not exist; "
                               "create it or choose another path")
    grid = generate_rooms_map(w, h, args.room_size, args.doors, args.seed, args.extra_doors,
                              name=args.name)
    layout = room_layout(w, h, args.room_size, args.doors, args.seed, args.extra_doors)
    grid = dataclasses.replace(grid, time_limit=auto_time_limit(grid) if limit_arg == "auto"
                               else int(limit_arg))
    text = grid.to_text()
    summary: dict[str, Any] = {
        "name": grid.name, "rooms": [w, h], "room_size": args.room_size, "doors": args.doors,
        "seed": args.seed, "extra_doors": args.extra_doors if args.doors == "random" else None,
        "width": grid.width, "height": grid.height, "cells": grid.n_cells,
        "n_rooms": layout.n_rooms, "n_doors": int(layout.doors.shape[0]),
        "tree_doors": layout.tree_doors, "rooms_are_regions": grid.n_regions > 2 or
        layout.n_rooms == 2, "estimated_model_bytes": estimate_map_bytes(grid.n_cells),
        "out": args.out, "time_limit": grid.time_limit,
    }
    if args.out is not None:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text)
    if args.json:
        if args.out is None:
            summary["text"] = text
        print(json.dumps(summary))
        return 0
    if args.out is None:
        print(text, end="")
        return 0
    print(f"wrote {args.out}: {grid.name}, {w}x{h} rooms of {args.room_size}x{args.room_size}, "
          f"{grid.n_cells} cells, {summary['n_doors']} doors ({layout.tree_doors} on the "
          f"spanning tree), goal {grid.goal_regions[0]!r}")
    return 0
