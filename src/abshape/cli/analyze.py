"""``abshape analyze MAP``: δ, ε, the Theorem 1 bound and the exact value loss of a map's rooms.

γ and the failure probability apply to the ground level; the abstract (room) level keeps γ 0.9
and failure 0.1 unless set. ``--png DIR`` draws the heatmaps of
:func:`abshape.analysis.abstraction_figure` into ``DIR/analysis_<map>[_<edges>].png``.

The time limit is the map's (its ``time_limit:`` header, the paper's value for a built-in map,
else 100). With ``--run FILE``, γ, the failure probability and the time limit are those the run
was trained with (its file records them); a conflicting ``--gamma`` or ``--fail-prob`` is refused.
A run file that records none (saved by hand) is analysed at the flags' values, defaults 0.95 and
0.05, with a note on stderr. Each run's row shows the seed the user gave (``seed``: ``--seed`` + i
of ``abshape train``, or the config's ``seed`` + i of ``abshape reproduce``); ``rng_seed`` in the
JSON is the seed its generator was derived to.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Literal

from abshape.cli.common import add_biased_model_flags, add_command, check_output_dir, int_at_least
from abshape.core import AbshapeError
from abshape.envs.maps import DEFAULT_TIME_LIMIT, TIME_LIMITS, GridMap, load_map, parse_map
from abshape.validation import MAX_TIME_LIMIT

GROUND_DEFAULTS = {"gamma": 0.95, "fail_prob": 0.05}
"""γ and failure probability of the ground level when neither a flag nor a run gives them."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` command."""
    p = add_command(subparsers, "analyze", cmd_analyze,
                    "abstraction quality of a map's rooms: δ, ε, Theorem 1 bound, value loss")
    p.add_argument("map", metavar="MAP", help="built-in map name or path to a map file")
    p.add_argument("--extra-edges", default="",
                   help="abstract edges the grid lacks, e.g. p-G (M2(b)) or p-G,b-p (M2(c))")
    # Defaults None: an explicit flag is told from the default, and refused where it contradicts
    # the runs of --run.
    p.add_argument("--gamma", type=float, default=None,
                   help="ground discount (default: the runs' with --run, else 0.95)")
    p.add_argument("--fail-prob", type=float, default=None,
                   help="ground failure probability (default: the runs' with --run, else 0.05)")
    add_biased_model_flags(
        p, "the room level", int_at_least(1, "--time-limit", MAX_TIME_LIMIT),
        "mean time limit T of the biased MDP (default: the runs' with --run, else the map's: its "
        "time_limit: header, e.g. rooms8 100, else 100; modelled as truncation w.p. 1/T per step)",
        "no truncation in the biased MDP (then ρ^{b*} = ρ*)")
    p.add_argument("--end-mode", choices=("kept", "zeroed"), default="kept",
                   help="potential at episode ends in the biased MDP (default kept, the paper's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", metavar="DIR", help="write the heatmaps into this directory")
    p.add_argument("--run", metavar="FILE", nargs="+", default=[],
                   help="saved training runs (NPZ) on this map: also report the value loss of "
                        "their greedy active and passive tables (at the runs' γ)")
    env = p.add_argument_group("an env id instead of a map (δ and value loss of its abstraction; "
                               "its other checks are abshape env ID --analyze-only)")
    env.add_argument("--abstraction", metavar="rooms|quadrants|objects|FILE", default=None,
                     help="the env's abstraction, as abshape env's (default: its default)")
    env.add_argument("--layout-seed", type=int_at_least(0, "--layout-seed"), default=None,
                     help="MiniGrid: the seed of the layout (default 0)")
    env.add_argument("--max-states", type=int_at_least(1, "--max-states"), default=None,
                     metavar="N", help="MiniGrid: stop the search past N states")


def _analyze_env(args: argparse.Namespace) -> int:
    """``abshape analyze ENV_ID``: δ and the exact value loss of its abstraction."""
    from abshape.experiments.envs_quality import env_abstraction_quality

    for flag, given in (("--png", args.png), ("--run", args.run),
                        ("--extra-edges", args.extra_edges), ("--fail-prob", args.fail_prob)):
        if given:
            raise AbshapeError(f"{flag} is for maps; {args.map} is an env id")
    plan, q = env_abstraction_quality(
        args.map, abstraction=args.abstraction, layout_seed=args.layout_seed,
        gamma=0.99 if args.gamma is None else args.gamma, end_mode=args.end_mode,
        time_limit=args.time_limit, max_states=args.max_states)
    out = {"env": args.map, "n_states": plan.model.mdp.n_states, **q.to_dict(),
           "time_limit": plan.model.time_limit}
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        print(f"{args.map} ({out['n_states']} states), abstraction {q.name} ({q.blocks} blocks): "
              f"goal-consistent {'yes' if q.goal_consistent else 'no'}, delta {q.delta:.4g}, "
              f"exact value loss {q.value_loss:.4g} (V*(start) {q.start_value:.4f}, biased "
              f"policy {q.start_value_biased_policy:.4f}; T {plan.model.time_limit}, end mode "
              f"{args.end_mode})")
    return 0


def _run_setting(run_info: list[dict[str, Any]], key: str, flag: str,
                 given: float | None) -> float | None:
    """The runs' common value of ``key``; refuses runs that differ, or a flag that contradicts."""
    known = [(r["path"], r[key]) for r in run_info if r[key] is not None]
    values = sorted({v for _, v in known})
    if len(values) > 1:
        listing = ", ".join(f"{p} at {v}" for p, v in known)
        raise AbshapeError(f"the runs were trained at different {key}: {listing}; analyse each "
                           "group in its own command")
    if values and given is not None and given != values[0]:
        raise AbshapeError(f"{flag} {given} contradicts run {known[0][0]!r}, trained at {key} "
                           f"{values[0]}; drop {flag} (the runs' value is used)")
    return values[0] if values else given


def cmd_analyze(args: argparse.Namespace) -> int:
    """Run the analysis of one map and print it."""
    from abshape.analysis import analyze_map  # numba, scipy: this command's

    if args.png:
        check_output_dir(args.png, "--png")
    try:
        grid = load_map(args.map)
    except AbshapeError:
        from abshape.experiments.envs import is_env_id

        if is_env_id(args.map):  # δ and the value loss of its abstraction on its model
            return _analyze_env(args)
        raise
    run_info = [_run_info(path, grid) for path in args.run]
    gamma = _run_setting(run_info, "gamma", "--gamma", args.gamma)
    fail_prob = _run_setting(run_info, "fail_prob", "--fail-prob", args.fail_prob)
    run_limit = _run_setting(run_info, "time_limit", "--time-limit", None)
    unknown = [r["path"] for r in run_info if r["gamma"] is None]
    if unknown:
        print(f"abshape analyze: note: run {unknown[0]!r} records no γ or failure probability; "
              f"analysed at γ {GROUND_DEFAULTS['gamma'] if gamma is None else gamma} and failure "
              f"{GROUND_DEFAULTS['fail_prob'] if fail_prob is None else fail_prob} (--gamma, "
              "--fail-prob: those it was trained with)", file=sys.stderr)
    gamma = GROUND_DEFAULTS["gamma"] if gamma is None else gamma
    fail_prob = GROUND_DEFAULTS["fail_prob"] if fail_prob is None else fail_prob
    for name, value in (("gamma", gamma), ("abstract_gamma", args.abstract_gamma)):
        if not 0.0 <= value < 1.0:
            raise AbshapeError(f"--{name.replace('_', '-')} is {value}; it must be in [0, 1) "
                               "(the bound divides by (1 - γ)²)")
    if args.time_limit is not None and args.time_limit < 1:
        raise AbshapeError(f"--time-limit is {args.time_limit}; it must be >= 1")
    time_limit: int | Literal["map"] | None = (
        None if args.no_time_limit else args.time_limit if args.time_limit is not None
        else int(run_limit) if run_limit is not None else "map")
    report = analyze_map(grid, args.extra_edges, gamma=gamma, fail_prob=fail_prob,
                         abstract_gamma=args.abstract_gamma,
                         abstract_fail_prob=args.abstract_fail_prob,
                         time_limit=time_limit,
                         end_mode=args.end_mode)
    runs = [_run_check(info, grid, gamma, fail_prob) for info in run_info]
    written = None if not args.png else _write_heatmaps(args.png, grid, report)
    if args.json:
        d = report.to_dict()
        if written:
            d["png"] = written
        if runs:
            d["runs"] = runs
        print(json.dumps(d, allow_nan=False))
    else:
        print(report.to_markdown(), end="")
        if time_limit == "map" and grid.time_limit is None and grid.name not in TIME_LIMITS:
            print(f"\nTime limit {DEFAULT_TIME_LIMIT}: the default, as map {grid.name!r} has no "
                  "'time_limit:' header (give one, or --time-limit).")
        if run_info and any(r["gamma"] is not None for r in run_info):
            print(f"\nγ {gamma} and failure {fail_prob}: those the runs were trained with.")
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
                seed = "-" if row["seed"] is None else row["seed"]
                print(f"| {row['path']} | {seed} | {text} |")
        if written:
            print(f"\nheatmaps: {written}")
    return 0


def _write_heatmaps(folder: str, grid: GridMap, report: Any) -> str:
    """``--png``: the analysis heatmaps of a map into ``folder``; returns the file written."""
    from abshape.analysis import abstraction_figure

    os.makedirs(folder, exist_ok=True)
    edges = "_".join(report.extra.get("extra_edges", []))
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", f"analysis_{grid.name}" +
                  (f"_{edges}" if edges else ""))
    written = os.path.join(folder, stem + ".png")
    fig = abstraction_figure(grid, report)
    tmp = written + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, written)
    return written


def _user_seed(path: str, meta: dict[str, Any]) -> int | None:
    """The seed the user gave (``--seed`` + i), not the derived seed of the run's generator.

    From the run's metadata; for a file of ``abshape train --out`` saved before it recorded one,
    from ``train.json`` beside it; else None.
    """
    if isinstance(meta.get("seed"), int):
        return int(meta["seed"])
    match = re.fullmatch(r"seed-(\d+)\.npz", os.path.basename(path))
    summary = Path(path).parent / "train.json"
    if match and summary.is_file():
        try:
            seeds = json.loads(summary.read_text())["seeds"]
            return int(seeds[int(match.group(1))])
        except (ValueError, KeyError, IndexError, TypeError):
            return None
    return None


def _run_info(path: str, grid: GridMap) -> dict[str, Any]:
    """A saved run and the ground settings it records (None where it records none)."""
    from abshape.experiments.results import load_run, load_run_meta

    if not os.path.isfile(path):
        raise AbshapeError(f"run file {path!r} does not exist")
    run = load_run(path)
    meta = load_run_meta(path)
    spec = meta.get("spec")
    if isinstance(spec, str):  # the runner and abshape train store the spec's canonical JSON
        try:
            spec = json.loads(spec)
        except ValueError:
            spec = None
    if not isinstance(spec, dict):
        spec = None
    ground = spec.get("ground", {}) if spec else {}
    if spec and isinstance(spec.get("map"), dict):
        trained = parse_map(spec["map"]["text"], spec["map"].get("name", "run"))
        if trained.rows != grid.rows or trained.start != grid.start:
            raise AbshapeError(f"run {path!r} was trained on map {trained.name!r}, which is not "
                               f"map {grid.name!r}; analyse it on its own map")
    return {"path": path, "run": run, "seed": _user_seed(path, meta),
            "gamma": ground.get("gamma"), "fail_prob": ground.get("fail_prob"),
            "time_limit": ground.get("time_limit")}


def _run_check(info: dict[str, Any], grid: GridMap, gamma: float,
               fail_prob: float) -> dict[str, Any]:
    """Greedy-policy losses of one saved run's tables on the ground MDP (Def. 4)."""
    from abshape.analysis import learned_policy_check
    from abshape.envs import grid_mdp

    path, run = info["path"], info["run"]
    ground = grid_mdp(grid, fail_prob, gamma)
    if run.q_passive.shape != (ground.n_states, ground.n_actions):
        raise AbshapeError(
            f"run {path!r} has Q tables of shape {run.q_passive.shape}, but map {grid.name!r} "
            f"has ({ground.n_states}, {ground.n_actions}) states and actions"
        )
    check = learned_policy_check(ground, {"active": run.q_active, "passive": run.q_passive})
    return {"path": path, "seed": info["seed"], "rng_seed": int(run.seed),
            "algorithm": str(run.algorithm), "gamma": gamma, "fail_prob": fail_prob, **check}
