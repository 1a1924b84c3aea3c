"""``abshape reproduce``: any experiment of the table (:mod:`abshape.experiments.catalog`).

``all`` is the paper's tabular figures, run in one pool; any other experiment (fig6, fig6-grid,
scaling, envs, or one registered from outside) runs alone through the generic driver
(:func:`abshape.experiments.runner.run_experiment`). ``--set KEY=VALUE`` changes a field of the
experiment's options dataclass (:mod:`abshape.experiments.options`); ``--sb3-long-*`` are
aliases of ``--set sb3_long_*`` for envs.

Examples::

    abshape reproduce all                        # every figure, 10 runs, into results/
    abshape reproduce fig3b --runs 3 --out /tmp/r
    abshape reproduce --config my_fig7.json      # an edited copy of a built-in config
    abshape reproduce all --backend ray --workers 8
    abshape reproduce envs --set envs=Taxi-v4 --set runs=2
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from abshape.cli.common import add_command, check_output_dir, int_at_least, looks_like_map_file
from abshape.core import AbshapeError, did_you_mean

SB3_LONG_FLAGS = {"--sb3-long-steps": "sb3_long_steps", "--sb3-long-seeds": "sb3_long_seeds",
                  "--sb3-long-envs": "sb3_long_envs", "--sb3-long-obs": "sb3_long_obs"}
"""Today's flags of ``envs``, kept as aliases of ``--set KEY=VALUE`` (flag -> option key)."""

MINIGRID_FLAGS = {"--frames": "frames", "--seeds": "seeds", "--envs": "envs"}
"""Today's flags of ``minigrid``, aliases of ``--set KEY=VALUE`` likewise."""

_FLAGS = {**{f: ("envs", k) for f, k in SB3_LONG_FLAGS.items()},
          **{f: ("minigrid", k) for f, k in MINIGRID_FLAGS.items()}}


def _choices() -> tuple[str, ...]:
    """Every experiment's name, then ``all``: the table (:mod:`abshape.experiments.catalog`)."""
    from abshape.experiments.catalog import names

    return (*names(), "all")


DESCRIPTION = ("Train every curve of a figure for N seeds (resuming finished runs), then write "
               "OUT/FIG/summary.json, plots and OUT/report.md/.html. Any experiment of the table "
               "(fig6, fig6-grid, scaling, envs, ...) runs alone; --set KEY=VALUE changes one of "
               "its options.")
"""The command's ``--help`` description."""


def register(subparsers: Any) -> None:
    """Add the ``reproduce`` command."""
    p = add_command(subparsers, "reproduce", handle,
                    "reproduce the paper's figures: sweep, statistics, plots, report", DESCRIPTION)
    # No argparse choices: with nargs="*" Python 3.11 rejects an empty list against them.
    p.add_argument("figures", nargs="*", metavar="NAME",
                   help=f"one or more of {', '.join(_choices())} ('all' = the tabular "
                   "figures)")
    p.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="an experiment config JSON file (copy one with 'abshape config show "
                   "FIG > mine.json'); repeatable")
    p.add_argument("--runs", type=int_at_least(1, "--runs"), default=None, metavar="N",
                   help="seeds per curve (default: the config's, 10)")
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (results)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--workers", type=int_at_least(1, "--workers"), default=None, metavar="K",
                   help="parallel runs (default: all cores)")
    p.add_argument("--pool", choices=("thread", "process"), default=None,
                   help="local backend: threads (default; the kernels release the GIL) or "
                   "processes")
    p.add_argument("--address", default=None,
                   help="ray backend: cluster address (default: start a local Ray)")
    p.add_argument("--on-change", choices=("error", "rerun"), default="error",
                   help="what to do with run files made by a different config (default: error)")
    p.add_argument("--sb3-long-steps", type=int_at_least(1, "--sb3-long-steps"), default=None,
                   metavar="N", help="envs only: also the SB3 curves of the four MiniGrid envs "
                   "at N steps (state features, several envs at once), summarised apart "
                   "(default: no such stage)")
    p.add_argument("--sb3-long-seeds", type=int_at_least(1, "--sb3-long-seeds"), default=None,
                   metavar="K", help="envs only: seeds per curve of that stage (default 10)")
    p.add_argument("--sb3-long-envs", default=None, metavar="ID,ID",
                   help="envs only: that stage's MiniGrid ids, comma-separated (default: "
                   "LavaGapS7 and FourRooms, whose one-hot index is small)")
    p.add_argument("--sb3-long-obs", choices=("index", "features"), default=None,
                   help="envs only: what that stage's SB3 learners see: the state index "
                   "(default, as the main curves) or its feature row (4-7x faster on DoorKey)")
    p.add_argument("--frames", type=int_at_least(1, "--frames"), default=None, metavar="N",
                   help="minigrid only: env steps per run (default 40960)")
    p.add_argument("--seeds", type=int_at_least(1, "--seeds"), default=None, metavar="K",
                   help="minigrid only: seeds per curve (default 5; the same as --runs)")
    p.add_argument("--envs", default=None, metavar="ID,ID",
                   help="minigrid only: the MiniGrid ids, comma-separated (default: DoorKey-8x8, "
                        "MultiRoom-N4-S5, KeyCorridorS3R3, FourRooms, ObstructedMaze-1Dl)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                   help="change an option of the experiment (a field of its config or options "
                   "dataclass, parsed by its type: --set runs=3 --set envs=Taxi-v4); "
                   "repeatable; an unknown key lists the valid ones")
    p.add_argument("--no-report", action="store_true", help="skip report.md/report.html")
    p.add_argument("--json", action="store_true",
                   help="print the result as JSON on stdout; no progress bar")


def _flag_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The experiment options given by today's flags (``--sb3-long-*``), typed."""
    out: dict[str, Any] = {}
    for _, key in _FLAGS.values():
        value = getattr(args, key)
        if value is not None:
            out[key] = (tuple(e.strip() for e in value.split(",") if e.strip())
                        if key in ("sb3_long_envs", "envs") else value)
    return out


def _options(experiment: Any, base: Any, args: argparse.Namespace) -> Any:
    """``base`` (the experiment's options) with the flags' and ``--set``'s changes."""
    from abshape.experiments.options import apply_settings, option_types

    flags = _flag_settings(args)
    for flag, (owner, key) in _FLAGS.items():
        if key in flags and experiment.name != owner:
            raise AbshapeError(f"{flag} is for abshape reproduce {owner} (alone)")
    if any(k in flags for k in SB3_LONG_FLAGS.values()) and "sb3_long_steps" not in flags:
        first = next(f for f, k in SB3_LONG_FLAGS.items() if k in flags)
        raise AbshapeError(f"{first} needs --sb3-long-steps N (the stage's budget)")
    if args.runs is not None and "runs" in option_types(experiment.options_type):
        flags["runs"] = args.runs  # --runs N: an alias of --set runs=N
    return apply_settings(apply_settings(base, flags), args.settings)


def _run_own(name: str, config: Any, args: argparse.Namespace) -> int:
    """Run one experiment beyond ``all`` (fig6, scaling, envs, ...), then the report.

    ``config``: the options of an edited copy of a success-rate config (``--config``), run as
    the success-rate experiment of its name; None: the experiment ``name``'s defaults.
    """
    from abshape.experiments.catalog import get_experiment, in_all
    from abshape.experiments.experiment_config import load_config
    from abshape.experiments.options import option_types
    from abshape.experiments.protocol import RunContext
    from abshape.experiments.runner import run_experiment

    if config is not None:
        from abshape.experiments.success_experiment import success_experiment

        experiment: Any = success_experiment(name)
    else:
        experiment = get_experiment(name)
    base = config if config is not None else experiment.default_options()
    options = _options(experiment, base, args)
    runs = None if "runs" in option_types(experiment.options_type) else args.runs
    ctx = RunContext(Path(args.out), runs=runs, backend=args.backend, workers=args.workers,
                     pool=args.pool, address=args.address, progress=not args.json,
                     on_change=args.on_change, command=_command())
    result = run_experiment(experiment, options, ctx)
    if not args.no_report:
        from abshape.experiments.report import write_report

        present = [load_config(n) for n in in_all()
                   if (Path(args.out) / n / "summary.json").exists()]
        timing_path = Path(args.out) / "timing.json"
        timing = json.loads(timing_path.read_text()) if timing_path.exists() else None
        write_report(present, args.out, timing)
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        print(f"{name}: done; results under {args.out}")
    return 0


def _command() -> str:
    return "abshape " + " ".join(sys.argv[1:]) if sys.argv[1:] else "abshape reproduce"


def _check(args: argparse.Namespace) -> None:
    """The checks of the arguments that need no config (before any work)."""
    from abshape.experiments.catalog import load_entry_point_experiments

    load_entry_point_experiments()  # installed packages' experiments are names too
    choices = _choices()
    if args.runs is not None and args.runs < 1:
        raise AbshapeError(f"--runs is {args.runs}; give at least 1")
    if args.workers is not None and args.workers < 1:
        raise AbshapeError(f"--workers is {args.workers}; give at least 1")
    if not args.figures and not args.config:
        raise AbshapeError("name a figure (" + ", ".join(choices) + ") or give --config FILE")
    for f in args.figures:
        if f not in choices:
            raise AbshapeError(f"unknown figure {f!r}; choose from {', '.join(choices)}"
                               f"{did_you_mean(f, choices)}")
    for c in args.config:
        if looks_like_map_file(c):
            raise AbshapeError(f"--config {c} looks like a map file, not an experiment config; "
                               "set it as the \"map\" of a config (abshape config show fig3b), "
                               f"or train on it with abshape train --map {c}")
    check_output_dir(args.out, "--out")
    for flag, (owner, key) in _FLAGS.items():
        if getattr(args, key) is not None and args.figures != [owner]:
            raise AbshapeError(f"{flag} is for abshape reproduce {owner} (alone)")


def handle(args: argparse.Namespace) -> int:
    """Run the command: ``all`` and the tabular figures in one sweep, any other alone."""
    from abshape.experiments.backends import DEFAULT_POOL
    from abshape.experiments.catalog import get_experiment, in_all
    from abshape.experiments.experiment_config import (
        ExperimentConfig,
        SuccessConfig,
        load_any_config,
        load_config,
    )
    from abshape.experiments.options import apply_settings
    from abshape.experiments.reproduce import reproduce

    _check(args)
    loaded = [load_any_config(p) for p in args.config]
    success = [c for c in loaded if isinstance(c, SuccessConfig)]
    if success and (len(loaded) > 1 or args.figures):
        raise AbshapeError(f"run the success-rate experiment {success[0].name} on its own (no "
                           "figure, no other --config)")
    own = [f for f in args.figures if f != "all" and not get_experiment(f).in_all]
    if own and (len(own) != len(args.figures) or len(own) > 1 or args.config):
        raise AbshapeError(f"run {own[0]} on its own (no other figure, no --config)")
    if own or success:
        return _run_own(success[0].name if success else own[0],
                        success[0] if success else None, args)
    names: list[str] = []
    for f in args.figures:
        for n in in_all() if f == "all" else (f,):
            if n not in names:
                names.append(n)
    configs = [apply_settings(c, args.settings)
               for c in [load_config(n) for n in names]
               + [c for c in loaded if isinstance(c, ExperimentConfig)]]
    seen: set[str] = set()
    for c in configs:
        if c.name in seen:
            raise AbshapeError(f"two configs are named {c.name!r}; give each a distinct name")
        seen.add(c.name)
    command = _command()
    result = reproduce(configs, args.out, runs=args.runs, backend=args.backend,
                       workers=args.workers, pool=args.pool or DEFAULT_POOL,
                       address=args.address, progress=not args.json,
                       on_change=args.on_change, command=command, report=not args.no_report)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    t = result["timing"]
    shared = (f"; {t['runs_shared']} the same run as another figure's, trained once"
              if t.get("runs_shared") else "")
    print(f"trained {t['runs_trained']} runs ({t['runs_skipped']} already done{shared}) in "
          f"{t['train_wall_s']:.1f} s; total {t['total_wall_s']:.1f} s")
    for name, fig in result["figures"].items():
        for v in fig["verdicts"]:
            print(f"  {name}: {v['verdict']}: {v['text']}")
    if "report" in result:
        print(f"report: {result['report']['markdown']} and {result['report']['html']}")
    return 0
