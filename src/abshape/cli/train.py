"""``abshape train PRESET|CONFIG``: one configuration through its whole hierarchy, N seeds."""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError, available_cores, progress_bar

PRESETS: dict[str, tuple[str, str]] = {
    "rooms8-shaped": ("fig3b", "shaped"),
    "rooms8-q": ("fig3b", "q_learning"),
    "rooms8-delayedq": ("fig3b", "delayed_q"),
    "rooms8-delayedq-unmasked": ("fig3b", "delayed_q_unmasked"),
    "rooms8-zeroed": ("fig4a", "shaped_return_invariant"),
    "rooms8-m2b": ("fig7", "shaped_m2b"),
    "rooms8-m2c": ("fig7", "shaped_m2c"),
    "rooms8-blocks4": ("hierarchy", "shaped_blocks4"),
    "rooms8-blocks4-2": ("hierarchy", "shaped_blocks4_2"),
    "rooms4-shaped": ("fig3a", "shaped"),
    "rooms4-q": ("fig3a", "q_learning"),
    "rooms4-delayedq": ("fig3a", "delayed_q"),
}
"""Preset name → (experiment config, curve): the paper's settings for one curve."""


def register(sub: Any) -> None:
    """Add the ``train`` command."""
    p = sub.add_parser(
        "train",
        help="train one configuration through its hierarchy",
        description="Train one curve of an experiment (a preset, or a config file and --curve) "
                    "through its whole hierarchy: the abstract level first, then any middle "
                    "levels, then the ground, each shaped by the passive values of the level "
                    "above. Presets: " + ", ".join(PRESETS),
    )
    p.add_argument("config", metavar="PRESET|CONFIG",
                   help="a preset name, a built-in experiment (fig3b) or an experiment JSON file")
    p.add_argument("--curve", help="the curve of the experiment config (not needed for presets)")
    p.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    p.add_argument("--seed", type=int, default=None,
                   help="first seed (default: the config's); run i uses seed + i")
    p.add_argument("--steps", type=int, default=None, help="ground-level env steps per seed")
    p.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    p.add_argument("--out", type=Path, default=None,
                   help="also save each run as OUT/seed-NNNN.npz and OUT/train.json")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _resolve(config_arg: str, curve: str | None) -> tuple[Any, str]:
    from abshape.experiments.config import load_config

    if config_arg in PRESETS:
        fig, preset_curve = PRESETS[config_arg]
        if curve is not None and curve != preset_curve:
            raise AbshapeError(f"preset {config_arg!r} is curve {preset_curve!r}; drop --curve")
        return load_config(fig), preset_curve
    config = load_config(config_arg)
    if curve is None:
        if len(config.curves) != 1:
            raise AbshapeError(
                f"{config.name} has curves {', '.join(config.curve_names)}; pick one with --curve"
            )
        curve = config.curves[0].name
    config.curve(curve)  # raises for an unknown curve
    return config, curve


def _with_steps(config: Any, curve: str, steps: int) -> Any:
    from abshape.experiments.config import from_dict

    if steps < 1:
        raise AbshapeError(f"--steps is {steps}; it must be >= 1")
    d = config.to_dict()
    d["defaults"]["total_steps"] = steps
    d["curves"][curve]["agent"].pop("total_steps", None)
    d["curves"] = {curve: d["curves"][curve]}
    d["claims"] = []
    return from_dict(d, config.source)


def run(args: argparse.Namespace) -> int:
    """Train, then print the summary."""
    from abshape.experiments.metrics import optimal_expected_length, run_metrics
    from abshape.experiments.results import atomic_write_json, save_run
    from abshape.experiments.tasks import execute_spec, ground_model, level_names, make_spec

    if args.seeds < 1:
        raise AbshapeError(f"--seeds is {args.seeds}; give at least 1")
    if args.workers is not None and args.workers < 1:
        raise AbshapeError(f"--workers is {args.workers}; it must be >= 1")
    config, curve = _resolve(args.config, args.curve)
    if args.steps is not None:
        config = _with_steps(config, curve, args.steps)
    first = config.seed if args.seed is None else args.seed
    seeds = [first + i for i in range(args.seeds)]
    specs = [make_spec(config, curve, s) for s in seeds]
    texts = [json.dumps(s, sort_keys=True, separators=(",", ":")) for s in specs]
    ground = ground_model(specs[0])
    time_limit = config.ground.time_limit
    optimal = optimal_expected_length(ground, time_limit)

    workers = args.workers or min(len(seeds), available_cores())
    progress = None
    if not args.json:
        progress = progress_bar(len(seeds), f"train {curve}", "run", leave=False)
    t0 = time.perf_counter()
    results = []
    with ThreadPoolExecutor(max(1, workers)) as pool:
        for res in pool.map(execute_spec, texts):
            results.append(res)
            if progress is not None:
                progress.update(1)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress.close()

    cfg = config.curve_config(curve)
    ground_steps = cfg.total_steps * len(seeds)
    metrics = [run_metrics(run, optimal, config.eval_tolerance) for run, _ in results]
    summary: dict[str, Any] = {
        "config": args.config,
        "experiment": config.name,
        "curve": curve,
        "algorithm": cfg.algorithm,
        "map": config.map,
        "seeds": seeds,
        "steps": cfg.total_steps,
        "optimal_expected_length": optimal,
        "final_expected_length": float(np.mean([m["final_expected_length"] for m in metrics])),
        "final_expected_lengths": [m["final_expected_length"] for m in metrics],
        "episodes_to_optimum": [m["episodes_to_optimum"] for m in metrics],
        "steps_to_optimum": [m["steps_to_optimum"] for m in metrics],
        "steps_per_s": ground_steps / wall,
        "wall_s": wall,
        "workers": workers,
        "learner": cfg.to_dict(),
        "levels": level_names(specs[0]),
    }
    if args.out is not None:
        out = Path(args.out)
        for i, (run_result, _) in enumerate(results):
            save_run(out / f"seed-{i:04d}.npz", run_result)
        atomic_write_json(out / "train.json", summary)
    if args.json:
        print(json.dumps(summary))
        return 0
    reached = [e for e in summary["episodes_to_optimum"] if e is not None]
    print(f"{config.name}/{curve} ({cfg.algorithm}) on {config.map}: {len(seeds)} seeds x "
          f"{cfg.total_steps} steps in {wall:.2f} s ({summary['steps_per_s'] / 1e6:.1f}M "
          "ground steps/s)")
    print(f"  levels, from the top             {' -> '.join(summary['levels'])}")
    print(f"  optimal expected episode length  {optimal:.2f}")
    print(f"  final expected length (mean)     {summary['final_expected_length']:.2f}")
    print(f"  reached the optimum (within {config.eval_tolerance:.0%}): "
          f"{len(reached)}/{len(seeds)} seeds"
          + (f", median {int(np.median(reached))} episodes" if reached else ""))
    if args.out is not None:
        print(f"  runs saved in {args.out}")
    return 0

