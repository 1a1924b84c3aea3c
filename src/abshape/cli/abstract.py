"""``abshape abstract MAP``: the automatic hierarchy of a map, its quality per level, its files.

The rooms are found from the walls (:func:`abshape.abstraction.find_rooms`; ``--rooms regions``
takes the map's own regions instead), then coarser levels are grown from the room graph
(``--levels auto`` or K abstract levels in all). Per level it prints the blocks, whether
Assumption 4 holds, δ (Def. 3) and the exact value loss (Def. 4) of that level taken as the
abstraction of the ground cells (:func:`abshape.analysis.levels.analyze_levels`). ``--out FILE``
writes ``FILE`` (a map file whose regions are the rooms) and ``FILE.levels.json`` (every level's
partition), which every command that takes a map reads back (:mod:`abshape.abstraction.files`).
``--abstract-actions neighbours`` takes each level's MDP with one "go to the k-th neighbouring
block" action per neighbour instead of one per block (the same V*, hence the same δ and loss);
the JSON gives each level's ``actions`` either way.
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from abshape.cli.common import add_biased_model_flags, add_command
from abshape.core import AbshapeError

DESCRIPTION = ("Find a map's rooms from its walls, group neighbouring rooms into coarser levels, "
               "and print per level the blocks, δ and the exact value loss; --out writes the "
               "partitions.")
"""The command's ``--help`` description."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``abstract`` command."""
    p = add_command(subparsers, "abstract", cmd_abstract, "automatic hierarchy of a map: rooms, "
                    "groups of rooms, ...; δ and loss", DESCRIPTION)
    p.add_argument("map", metavar="MAP", help="built-in map name or path to a map file")
    p.add_argument("--levels", default="auto",
                   help="'auto' (coarsen until a level has at most 8 blocks) or K, the number "
                        "of abstract levels (1: the rooms only); default auto")
    p.add_argument("--rooms", choices=("auto", "regions"), default="auto",
                   help="rooms found from the walls (auto, default) or the map's own regions")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write FILE (the map, rooms as regions) and FILE.levels.json")
    p.add_argument("--gamma", type=float, default=None,
                   help="ground discount (default 0.99, that of 'abshape train --map FILE')")
    p.add_argument("--fail-prob", type=float, default=0.05,
                   help="ground failure probability (default 0.05)")
    add_biased_model_flags(
        p, "every abstract level", int,
        "mean time limit T of the biased MDP (default: 'abshape train --map FILE''s: the map's "
        "time_limit: header, else max(100, 3 x the moves from the start to the goal))",
        "no truncation in the biased MDP (then the loss is 0)")
    p.add_argument("--end-mode", choices=("kept", "zeroed"), default="kept",
                   help="potential at episode ends in the biased MDP (default kept)")
    p.add_argument("--model", choices=("neighbours", "induced"), default="neighbours",
                   help="each level's abstract MDP: 'go to a neighbouring block' with "
                        "--abstract-fail-prob (neighbours, default) or the model induced from "
                        "the ground, options run in each block (induced)")
    p.add_argument("--abstract-actions", choices=("blocks", "neighbours"), default="blocks",
                   help="each level's actions (--model neighbours): one 'go to block j' per "
                        "block (blocks, default) or one per neighbour (neighbours; the same "
                        "values, so the same δ and loss)")
    p.add_argument("--no-quality", action="store_true",
                   help="skip δ and the value loss (value iterations on the ground: seconds "
                        "from ~10k cells on)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _check(args: argparse.Namespace) -> None:
    from abshape.abstraction import parse_levels

    parse_levels(args.levels)
    if args.gamma is None:  # one default with train --map (abshape.experiments.map_defaults)
        from abshape.experiments.map_defaults import SETTINGS

        args.gamma = SETTINGS.ground_gamma
    for name in ("gamma", "abstract_gamma"):
        value = getattr(args, name)
        if not 0.0 <= value < 1.0:
            raise AbshapeError(f"--{name.replace('_', '-')} is {value}; it must be in [0, 1)")
    for name in ("fail_prob", "abstract_fail_prob"):
        value = getattr(args, name)
        if not 0.0 <= value <= 1.0:
            raise AbshapeError(f"--{name.replace('_', '-')} is {value}; it must be in [0, 1]")
    if args.time_limit is not None:
        from abshape.validation import check_time_limit

        check_time_limit("--time-limit", args.time_limit)
    if getattr(args, "abstract_actions", "blocks") != "blocks" and args.model == "induced":
        raise AbshapeError("--model induced has one 'go to block j' option per block; drop "
                           "--abstract-actions neighbours or use --model neighbours")
    if args.out is not None and os.path.isdir(args.out):
        raise AbshapeError(f"--out {args.out!r} is a directory; give a file name, e.g. "
                           f"{os.path.join(args.out, 'map.txt')}")


def abstract_summary(args: argparse.Namespace) -> dict[str, Any]:
    """Build the hierarchy, its quality and (with ``--out``) its files; the JSON-ready summary."""
    from abshape.abstraction import load_abstraction, write_abstraction
    from abshape.analysis.levels import analyze_levels
    from abshape.envs.rooms import MAX_BLOCKS, check_block_actions
    from abshape.experiments.map_defaults import ground_time_limit

    _check(args)
    actions = check_block_actions(getattr(args, "abstract_actions", "blocks"))
    a = load_abstraction(args.map, args.levels, args.rooms)
    grid = a.grid
    limit = (None if args.no_time_limit else
             args.time_limit if args.time_limit is not None else ground_time_limit(grid))
    note = None
    if args.no_quality:
        note = "skipped (--no-quality)"
    elif not grid.goal_regions:
        note = ("the map has no goal regions: δ and the value loss need a goal ('goal:' "
                "line)")
    elif actions == "blocks" and max(a.blocks) > MAX_BLOCKS:
        note = (f"a level has more than {MAX_BLOCKS} blocks (one action per block): skipped, "
                "use fewer, larger rooms")
    quality: list[dict[str, Any]]
    if note is None:
        quality = [q.to_dict() for q in analyze_levels(
            a, args.gamma, args.fail_prob, args.abstract_gamma, args.abstract_fail_prob, limit,
            args.end_mode, args.model, actions)]
    else:
        quality = [{"name": a.names[k], "blocks": a.n_blocks(k), "delta": None,
                    "value_loss": None, "goal_consistent": a.goal_consistency(k).ok}
                   for k in range(a.n_levels)]
    for k, q in enumerate(quality):
        q["actions"] = a.n_actions(k, actions)
    out: dict[str, Any] = {
        "map": grid.name, "cells": grid.n_cells, "rooms": a.rooms, "time_limit": limit,
        "gamma": args.gamma, "fail_prob": args.fail_prob, "abstract_gamma": args.abstract_gamma,
        "end_mode": args.end_mode, "model": args.model, "abstract_actions": actions,
        "levels": quality, "quality_note": note, "files": None,
    }
    if args.out is not None:
        files = write_abstraction(a, args.out, [
            {key: q[key] for key in ("delta", "value_loss") if q.get(key) is not None}
            for q in quality])
        out["files"] = [os.fspath(f) for f in files]
        out["rooms_are_regions"] = a.room_chars() is not None
    return out


def cmd_abstract(args: argparse.Namespace) -> int:
    """Print the automatic hierarchy of a map."""
    out = abstract_summary(args)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{out['map']}: {out['cells']} cells, {len(out['levels'])} abstract level(s), rooms "
          f"{'from the walls' if out['rooms'] == 'auto' else 'from the regions'}"
          + ("" if out["time_limit"] is None else f", biased time limit {out['time_limit']}")
          + f"; ground γ {out['gamma']}, failure {out['fail_prob']}, abstract γ "
            f"{out['abstract_gamma']}")
    print(f"  {'level':10s} {'blocks':>7s} {'actions':>7s} {'Assm. 4':>8s} {'delta':>10s} "
          f"{'value loss':>11s}")
    for q in out["levels"]:
        d = "-" if q["delta"] is None else f"{q['delta']:.4g}"
        v = "-" if q["value_loss"] is None else f"{q['value_loss']:.4g}"
        print(f"  {q['name']:10s} {q['blocks']:7d} {q['actions']:7d} "
              f"{'yes' if q['goal_consistent'] else 'NO':>8s} {d:>10s} {v:>11s}")
    if out["quality_note"]:
        print(f"  δ and value loss: {out['quality_note']}")
    if out["files"]:
        how = ("its regions are the rooms" if out["rooms_are_regions"] else
               "more than 93 rooms: its regions are the map's own, the rooms are in the levels "
               "file")
        print(f"wrote {out['files'][0]} ({how}) and {out['files'][1]}")
    return 0
