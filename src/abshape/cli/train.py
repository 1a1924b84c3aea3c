"""``abshape train PRESET|CONFIG``: one configuration through its whole hierarchy, N seeds.

``abshape train --map FILE`` trains on your own map with the settings of preset
``rooms8-shaped`` (Fig. 3b, 8-rooms: ground γ 0.98, failure 0.05, 500k steps, active-passive
Q-learning shaped by the room MDP; room MDP γ 0.9, failure 0.1, time limit 30, Q-learning for 50k
steps). The ground time limit is the map's: its ``time_limit:`` header, else 100 (8-rooms').
``abshape train --map FILE --curve q_learning`` trains another curve of fig3b, ``abshape train
PRESET --map FILE`` takes another preset's settings (and ``CONFIG --map FILE`` a config file's);
``--steps`` and the seed flags apply as usual. The map must have goal regions that the ground
episode can reach within its time limit (checked before any training).

``abshape train --map FILE --levels auto|K`` trains the map's automatic hierarchy instead of its
regions (:func:`abshape.abstraction.load_abstraction`: the levels file beside ``FILE`` written by
``abshape abstract --out``, else rooms found from the walls and coarser groups of rooms), top-down
(:func:`abshape.hierarchy.auto.abstraction_levels`): every abstract level with the preset's
abstract learner and its failure and discount, each with a time limit that can reach its goal
block (:func:`level_time_limit`); the ground with the curve's learner. The JSON has the keys of
``abshape train`` (``levels``: the level names from the top) plus ``levels_detail``: per level,
its states, hops, time limit, steps, wall time, and δ and the exact value loss of the level
taken as the abstraction of the ground (for ground models up to :data:`QUALITY_MAX_STATES`).
``--abstract-actions neighbours`` gives every abstract level one action per neighbour ("go to the
k-th neighbouring block", :func:`abshape.envs.rooms.block_graph_mdp`) instead of one per block:
the same V*, far fewer actions on levels of many blocks (``levels_detail`` has each level's
``actions``; the JSON's ``abstract_actions`` says which). A level whose exact evaluations may
cost more than :data:`abshape.agents.engine.EXACT_EVAL_BUDGET` state-steps (S · T per
evaluation) trains without them, with a one-line note on stderr and in ``exact_eval_note``
(:func:`_exact_eval_rule`).

Before it solves or trains anything, a training whose runs cannot fit in memory (over all seeds,
and over every level with ``--levels``) is refused with the estimate (:func:`_check_memory`).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from abshape.cli.common import (
    add_abstract_solver_flag,
    add_command,
    add_workers_flag,
    check_output_dir,
    int_at_least,
    looks_like_map_file,
)
from abshape.cli.train_checks import (
    checks_json,
    print_checks,
    save_level_tables,
    warn_failed_levels,
)
from abshape.core import AbshapeError, available_cores, did_you_mean, progress_bar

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

MAP_PRESET = "rooms8-shaped"
"""The preset whose settings ``abshape train --map FILE`` uses when no preset or config is named."""

DESCRIPTION = ("Train one curve of an experiment (a preset, or a config file and --curve) through "
               "its whole hierarchy: the abstract level first, then any middle levels, then the "
               "ground, each shaped by the passive values of the level above. Presets: "
               f"{', '.join(PRESETS)}. Your own map: --map FILE (the settings of {MAP_PRESET}: "
               "Fig. 3b, 8-rooms, 500k steps; the ground time limit from the map's time_limit: "
               "header, else a built-in map's, else 100). See 'abshape config list' and "
               "'abshape config show NAME' for the configs.")
"""The command's ``--help`` description."""

HOPS_FACTOR = 3
"""An abstract level's time limit is at least this many times its hops (start block to goal)."""

QUALITY_MAX_STATES = 50_000
"""``--levels``: δ and the value loss per level (value iterations on the ground) up to this many
ground states; above, ``levels_detail`` has None for them (seconds per level from ~100k cells)."""


def level_time_limit(configured: int, hops: int) -> int:
    """An abstract level's time limit: the configured one, raised to reach its goal block.

    An episode needs ``hops`` moves from the start's block to a goal block, more with failures
    and exploration; the limit is ``max(configured, HOPS_FACTOR * hops)``.

    Example:
        >>> level_time_limit(30, 2), level_time_limit(30, 18)
        (30, 54)
    """
    return max(int(configured), HOPS_FACTOR * int(hops))


def _steps_arg(text: str) -> int | str:
    """``--steps``: an integer >= 1, or ``auto``."""
    if text == "auto":
        return "auto"
    return int_at_least(1, "--steps")(text)


def register(sub: Any) -> None:
    """Add the ``train`` command."""
    p = add_command(sub, "train", run, "train one configuration through its hierarchy",
                    DESCRIPTION)
    p.add_argument("config", metavar="PRESET|CONFIG", nargs="?", default=None,
                   help="a preset name, a built-in experiment (fig3b) or an experiment JSON file "
                        f"(optional with --map: then {MAP_PRESET})")
    p.add_argument("--map", metavar="FILE", default=None,
                   help="train on this map file (or built-in map) instead of the config's, with "
                        f"the settings of PRESET|CONFIG (default {MAP_PRESET}: Fig. 3b's) and "
                        "the map's time limit (its time_limit: header, else 100)")
    p.add_argument("--levels", metavar="auto|K", default=None,
                   help="with --map: train the map's automatic hierarchy (its levels file "
                        "beside FILE, else rooms from the walls and coarser groups of rooms): "
                        "auto or K abstract levels (1: the rooms only)")
    p.add_argument("--abstract-actions", choices=("blocks", "neighbours"), default=None,
                   help="with --levels: every abstract level's actions, one 'go to block j' per "
                        "block (blocks) or one 'go to the k-th neighbouring block' per "
                        "neighbour (neighbours: the same values, far fewer actions); default: "
                        "with --map alone, neighbours when the rooms are more than 16, else "
                        "blocks")
    add_abstract_solver_flag(p)
    p.add_argument("--curve", help="the curve of the experiment config (not needed for presets; "
                                   "with --map alone, a curve of fig3b: default shaped)")
    p.add_argument("--seeds", type=int_at_least(1, "--seeds"), default=10,
                   help="number of seeds (default 10)")
    p.add_argument("--seed", type=int_at_least(0, "--seed"), default=None,
                   help="first seed, >= 0 (default: the config's); run i uses seed + i")
    p.add_argument("--steps", type=_steps_arg, default=None, metavar="N|auto",
                   help="ground-level env steps per seed, or auto: train until the exact "
                        "evaluation says converged (the last 3 evaluations within the "
                        "tolerance of the optimum), budgets cap/4, cap/2, cap with the cap "
                        "the configured budget (default with --map alone; else the config's)")
    add_workers_flag(p)
    p.add_argument("--out", type=Path, default=None,
                   help="also save each run as OUT/seed-NNNN.npz and OUT/train.json")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _resolve(config_arg: str, curve: str | None) -> tuple[Any, str]:
    from abshape.experiments.experiment_config import FIGURES, load_config

    if config_arg in PRESETS:
        fig, preset_curve = PRESETS[config_arg]
        if curve is not None and curve != preset_curve:
            raise AbshapeError(f"preset {config_arg!r} is curve {preset_curve!r}; drop --curve")
        return load_config(fig), preset_curve
    if os.path.isfile(config_arg) and looks_like_map_file(config_arg):
        raise AbshapeError(f"{config_arg} looks like a map file, not an experiment config; use "
                           f"--map FILE: abshape train --map {config_arg}")
    if config_arg not in FIGURES and not os.path.exists(config_arg):
        raise AbshapeError(
            f"{config_arg!r} is neither a preset, a built-in experiment nor a file; presets: "
            f"{', '.join(PRESETS)}; experiments: {', '.join(FIGURES)}"
            f"{did_you_mean(config_arg, [*PRESETS, *FIGURES])}")
    config = load_config(config_arg)
    if curve is None:
        if len(config.curves) != 1:
            raise AbshapeError(
                f"{config.name} has curves {', '.join(config.curve_names)}; pick one with --curve"
            )
        curve = config.curves[0].name
    config.curve(curve)  # raises for an unknown curve
    return config, curve


def _with_steps(config: Any, curve: str, steps: int, evals: int | None = None) -> Any:
    """``config`` narrowed to ``curve`` with ``steps`` ground steps.

    ``evals``: and ``steps // evals`` steps between evaluations (None: the config's
    ``eval_every``).
    """
    from abshape.experiments.experiment_config import from_dict

    if steps < 1:
        raise AbshapeError(f"--steps is {steps}; it must be >= 1")
    d = config.to_dict()
    d["defaults"]["total_steps"] = steps
    d["curves"][curve]["agent"].pop("total_steps", None)
    if evals is not None:
        d["defaults"]["eval_every"] = max(1, steps // evals)
        d["curves"][curve]["agent"].pop("eval_every", None)
    d["curves"] = {curve: d["curves"][curve]}
    d["claims"] = []
    return from_dict(d, config.source)


def _shortest(n: int, src: Any, dst: Any, start: int) -> Any:
    """Unweighted shortest-path lengths from ``start`` in an undirected graph (inf: unreached)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    graph = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    return shortest_path(graph, directed=False, unweighted=True, indices=start)


def _check_goals(grid: Any) -> None:
    """Refuse a map without goal regions (one line, with the fix)."""
    if not grid.goal_regions:
        raise AbshapeError(f"map {grid.name!r} has no goal regions; add a header line "
                           "'goal: R' naming the goal region(s)")


def _with_map(config: Any, curve: str, map_arg: str, room_level: bool = True,
              time_limit: int | None = None) -> Any:
    """``config`` narrowed to ``curve``, on the map ``map_arg`` with the map's time limit.

    ``time_limit``: the ground's (default :func:`abshape.envs.maps.map_time_limit`).

    Refuses, before any training, a map without goals, a goal the ground episode cannot reach
    within its time limit, or (``room_level``: the config's room level over the map's regions is
    trained) a goal room the room level cannot reach within its own.
    """
    from abshape.envs.edges import parse_edges
    from abshape.envs.maps import BUILTIN_MAPS, goal_distance, load_map, map_time_limit
    from abshape.envs.rooms import room_mdp
    from abshape.experiments.experiment_config import from_dict

    grid = load_map(map_arg)
    _check_goals(grid)
    limit = map_time_limit(grid) if time_limit is None else int(time_limit)
    nearest = goal_distance(grid)
    if nearest >= limit:
        raise AbshapeError(
            f"map {grid.name!r}: the nearest goal cell is {nearest:.0f} moves from the start, but "
            f"the ground time limit is {limit}; add a header line 'time_limit: T' with T above "
            f"{nearest:.0f} (e.g. {int(3 * nearest)}) to the map file")
    c = config.curve(curve)
    edges = () if c.abstraction is None else config.abstractions[c.abstraction]
    if not room_level:
        edges = ()
    room_mdp(grid, config.abstract.fail_prob, config.abstract.gamma, edges)  # edges exist?
    pairs = [*grid.region_edges(),
             *((grid.region_index(a), grid.region_index(b)) for a, b in parse_edges(edges))]
    rooms = _shortest(grid.n_regions, [i for i, _ in pairs], [j for _, j in pairs],
                      int(grid.cell_region[grid.start_cell]))
    hops = float(rooms[grid.is_goal_region].min())
    if room_level and c.abstraction is not None and hops >= config.abstract.time_limit:
        raise AbshapeError(
            f"map {grid.name!r}: the goal room is {hops:.0f} rooms from the start, but the room "
            f"level's time limit is {config.abstract.time_limit}; copy the settings with "
            "'abshape config show fig3b > mine.json', raise abstract.time_limit, set map, and "
            "train mine.json")
    d = config.to_dict()
    d["map"] = grid.name if map_arg in BUILTIN_MAPS else os.path.abspath(map_arg)
    d["ground"]["time_limit"] = limit
    d["curves"] = {curve: d["curves"][curve]}
    d["claims"] = []
    return from_dict(d, config.source)


def _check_levels(args: argparse.Namespace, config: Any, curve: str) -> None:
    """Refuse, before any work, ``--levels`` where it cannot apply (one line, with the fix)."""
    from abshape.abstraction import parse_levels

    parse_levels(args.levels)
    if args.map is None:
        raise AbshapeError(f"--levels {args.levels} needs --map FILE (the map whose hierarchy "
                           f"is trained), e.g. abshape train --map FILE --levels {args.levels}")
    c = config.curve(curve)
    if c.abstraction is None:
        raise AbshapeError(f"--levels trains a shaped hierarchy, but curve {curve!r} of "
                           f"{config.name} has no abstraction; use a shaped curve (e.g. --curve "
                           "shaped) or drop --levels")
    if c.middle or config.abstractions[c.abstraction]:
        raise AbshapeError(f"curve {curve!r} of {config.name} has its own extra edges or middle "
                           "levels, which --levels replaces; use curve shaped (e.g. preset "
                           "rooms8-shaped) or drop --levels")


def _auto_levels(args: argparse.Namespace, config: Any, curve: str, ground: Any,
                 defaults: Any = None) -> Any:
    """The levels of the automatic hierarchy (abstract ones first) and their facts.

    ``defaults`` (``--map`` alone, :class:`~abshape.experiments.map_defaults.MapDefaults`):
    every level's actions, budget and time limit from its size
    (:func:`abshape.experiments.map_defaults.level_defaults`); else the config's learner and
    :func:`level_time_limit`, with ``--abstract-actions`` (default blocks).

    Returns ``(abstraction, levels, facts)``: the
    :class:`~abshape.abstraction.MapAbstraction`, the :class:`~abshape.hierarchy.Level` list and,
    per level in the same order, a dict with ``name``, ``states``, ``blocks`` (None for the
    ground), ``hops``, ``time_limit``, ``steps`` and ``algorithm``. Refuses, before any
    training, a level whose goal block the start's cannot reach.
    """
    import dataclasses

    from abshape.abstraction import load_abstraction
    from abshape.envs.rooms import check_block_actions
    from abshape.experiments.map_defaults import SETTINGS, level_defaults
    from abshape.hierarchy.auto import abstraction_levels

    a = load_abstraction(args.map, args.levels)
    actions = check_block_actions(args.abstract_actions or (
        "blocks" if defaults is None else level_defaults(a, 0)[0]))
    n = a.n_levels
    cfg = config.curve_config(curve)
    top = config.abstract_config()
    # Shaped levels below the top learn by active-passive (as the hierarchy experiment's middle
    # levels): their passive table learns the unshaped values that shape the level below. A
    # shaped Q-learning table would pass V - Φ down, whose negative potential pays for staying.
    middle = dataclasses.replace(top, algorithm="active_passive",
                                 epsilon_start=cfg.epsilon_start, epsilon_end=cfg.epsilon_end,
                                 end_mode=cfg.end_mode)
    configs = []
    facts: list[dict[str, Any]] = []
    for k in range(n - 1, -1, -1):  # most abstract first
        hops = a.hops(k)
        if hops is None:
            raise AbshapeError(f"map {a.grid.name!r}: at level {a.names[k]!r} no goal block is "
                               "reachable from the start's block; check the map's doors and goal")
        limit = level_time_limit(config.abstract.time_limit, hops)
        base = top if k == n - 1 else middle
        if defaults is not None:
            _, steps, limit = level_defaults(a, k)
            base = base.replace(total_steps=steps,
                                eval_every=max(1, steps // SETTINGS.abstract_evals))
        configs.append(base if limit == base.time_limit
                       else dataclasses.replace(base, time_limit=limit))
        facts.append({"name": a.names[k], "states": a.n_blocks(k), "blocks": a.n_blocks(k),
                      "hops": hops, "time_limit": limit, "steps": base.total_steps,
                      "algorithm": base.algorithm, "actions": a.n_actions(k, actions)})
    levels = abstraction_levels(a, ground, cfg, configs, fail_prob=config.abstract.fail_prob,
                                gamma=config.abstract.gamma,
                                potential_source=config.curve(curve).potential_source,
                                actions=actions)
    facts.append({"name": levels[-1].name, "states": ground.n_states, "blocks": None,
                  "hops": None, "time_limit": cfg.time_limit, "steps": cfg.total_steps,
                  "algorithm": cfg.algorithm, "actions": int(ground.n_actions)})
    return a, levels, facts


def _level_quality(a: Any, levels: Any, facts: list[dict[str, Any]], ground: Any,
                   time_limit: int, end_mode: str) -> str | None:
    """Add ``delta``, ``value_loss`` and ``goal_consistent`` to each abstract level's facts.

    Returns a note when δ and the loss are skipped (a ground model over
    :data:`QUALITY_MAX_STATES` states), else None.
    """
    from abshape.analysis.levels import level_quality

    n = a.n_levels
    big = ground.n_states > QUALITY_MAX_STATES
    for i, k in enumerate(range(n - 1, -1, -1)):
        facts[i]["goal_consistent"] = a.goal_consistency(k).ok
        facts[i]["delta"] = facts[i]["value_loss"] = None
        if not big:
            q = level_quality(ground, levels[i].mdp, a.cell_mapping(k), time_limit, end_mode,
                              a.names[k])
            facts[i]["delta"], facts[i]["value_loss"] = q.delta, q.value_loss
    for key in ("goal_consistent", "delta", "value_loss"):
        facts[-1][key] = None
    if big:
        return (f"delta and value_loss skipped: the ground has {ground.n_states} states, more "
                f"than {QUALITY_MAX_STATES} (abshape abstract MAP computes them)")
    return None


def _exact_eval_rule(levels: Any, say: bool = True) -> tuple[Any, str | None]:
    """The levels, the ground's without exact evaluation where it would cost too much.

    The rule: a level whose exact evaluations may cost more than
    :data:`abshape.agents.engine.EXACT_EVAL_BUDGET` state-steps
    (:func:`abshape.agents.engine.exact_eval_cost`: S · T per evaluation, the worst case) trains
    with ``exact_eval`` off; its exact lengths are then NaN and the episodes to the optimum
    None. Returns the levels and the one-line note (also written to stderr when ``say``), or
    None when every level keeps it.
    """
    import dataclasses
    import sys

    from abshape.agents.engine import EXACT_EVAL_BUDGET, exact_eval_cost

    out, notes = [], []
    for lv in levels:
        c = lv.config
        if lv.mdp is not None and c.exact_eval:
            cost = exact_eval_cost(lv.mdp.n_states, c.time_limit, c.total_steps, c.eval_every)
            if cost > EXACT_EVAL_BUDGET:
                notes.append(f"level {lv.name!r}: exact evaluation skipped, it may cost "
                             f"{cost:.3g} state-steps ({lv.mdp.n_states} states x time limit "
                             f"{c.time_limit} x {c.total_steps // c.eval_every + 2} "
                             f"evaluations), more than {EXACT_EVAL_BUDGET:.0e}; use a larger "
                             "eval_every to keep it")
                lv = dataclasses.replace(lv, config=c.replace(exact_eval=False))
        out.append(lv)
    note = "; ".join(notes) or None
    if note is not None and say:
        print(f"abshape train: {note}", file=sys.stderr)
    return out, note


def _check_memory(levels: Any, ground: Any, cfg: Any, n_seeds: int, workers: int) -> None:
    """Refuse, before any work, a training whose runs cannot fit in memory, with the estimate.

    ``levels`` (the automatic hierarchy, or None): every level's runs over all seeds
    (:func:`abshape.agents.memory.check_hierarchy_memory`); else the ground's runs over all
    seeds (:func:`abshape.agents.memory.estimate_training_bytes`, a lower bound: the levels
    above are small).
    """
    from abshape.agents.config import TabularConfig
    from abshape.agents.memory import (
        check_hierarchy_memory,
        check_training_memory,
        estimate_training_bytes,
    )

    if levels is not None:
        check_hierarchy_memory(levels, n_seeds, workers)
    elif isinstance(cfg, TabularConfig) and hasattr(ground, "nnz"):
        check_training_memory(estimate_training_bytes(
            ground.n_states, ground.n_actions, ground.nnz, cfg.total_steps, cfg.time_limit,
            cfg.eval_every, n_seeds, workers, cfg.algorithm, cfg.exact_eval))


def _seed_meta(config: Any, curve: str, index: int, seed: int, spec: str) -> dict[str, Any]:
    """What a saved run records beside its arrays, as the runner's: enough for ``analyze --run``.

    ``spec`` is the run's task spec as canonical JSON text, as :mod:`abshape.experiments.runner`
    stores it.
    """
    return {"figure": config.name, "curve": curve, "index": index, "seed": seed, "spec": spec,
            "command": "abshape train"}


def _resolve_args(args: argparse.Namespace) -> tuple[Any, str, Any]:
    """Validate the flags and build the config: ``(config, curve, map_defaults or None)``.

    ``--map`` without a preset or config takes the settings derived from the map
    (:mod:`abshape.experiments.map_defaults`); a preset or config keeps its own.
    """
    if args.seeds < 1:
        raise AbshapeError(f"--seeds is {args.seeds}; give at least 1")
    if args.workers is not None and args.workers < 1:
        raise AbshapeError(f"--workers is {args.workers}; it must be >= 1")
    if args.seed is not None and args.seed < 0:
        raise AbshapeError(f"--seed is {args.seed}; give an integer >= 0")
    if args.out is not None:
        check_output_dir(args.out, "--out")
    if args.config is None and args.map is None:
        raise AbshapeError("name a preset or config (e.g. rooms8-shaped), or give --map FILE")
    if args.abstract_actions not in (None, "blocks") and args.levels is None:
        raise AbshapeError(f"--abstract-actions {args.abstract_actions} applies to the automatic "
                           "hierarchy; add --levels auto (and --map FILE)")
    if args.config is None:  # --map alone: Fig. 3b's learners, settings from the map
        config, curve = _resolve(PRESETS[MAP_PRESET][0], args.curve or PRESETS[MAP_PRESET][1])
    else:
        config, curve = _resolve(args.config, args.curve)
    if args.levels is not None:
        _check_levels(args, config, curve)
        if args.map is not None:  # a bad levels file is refused before the ground's solve
            from abshape.abstraction import read_levels

            read_levels(args.map)
    defaults = None
    if args.map is not None:
        if args.config is None:
            from abshape.envs.maps import load_map
            from abshape.experiments.map_defaults import map_defaults, with_map_defaults

            grid = load_map(args.map)
            _check_goals(grid)
            defaults = map_defaults(grid)
            config = _with_map(config, curve, args.map, room_level=False,
                               time_limit=defaults.time_limit)
            config = with_map_defaults(config, curve, defaults, levels=args.levels is not None)
        else:
            config = _with_map(config, curve, args.map, room_level=args.levels is None)
    if isinstance(args.steps, int):
        cfg = config.curve_config(curve)
        evals = max(1, cfg.total_steps // cfg.eval_every) if defaults is not None else None
        config = _with_steps(config, curve, args.steps, evals)
    return config, curve, defaults


def _build_levels(args: argparse.Namespace, config: Any, curve: str, seeds: list[int],
                  spec: Any, ground: Any, workers: int, defaults: Any = None
                  ) -> tuple[Any, list[dict[str, Any]] | None, Any, str | None]:
    """The hierarchy's levels, memory-checked: ``(levels, facts, abstraction, exact_note)``.

    ``--levels``: the map's automatic hierarchy (``facts`` per level); else the levels the
    spec's domain builds (the paper's two levels, ``facts`` None). Before any other work,
    a training whose runs cannot fit in memory is refused (:func:`_check_memory`).
    """
    from abshape.experiments.domains import get_domain

    facts = abstraction = exact_note = None
    if args.levels is not None:
        abstraction, levels, facts = _auto_levels(args, config, curve, ground, defaults)
        levels, exact_note = _exact_eval_rule(levels)
    else:
        levels = get_domain(spec.domain).levels(spec)
    _check_memory(levels, ground, config.curve_config(curve), len(seeds), workers)
    return levels, facts, abstraction, exact_note


def _train_levels(args: argparse.Namespace, levels: Any, seeds: list[int], workers: int,
                  facts: list[dict[str, Any]] | None, progress: Any) -> Any:
    """Train the hierarchy (the abstract levels checked, :mod:`abshape.hierarchy.checks`)."""
    from abshape.hierarchy import train_hierarchy

    started: list[float] = []

    def on_level(k: int, level: Any) -> None:
        started.append(time.perf_counter())
        if progress is not None and k:
            progress.update(1)

    hres = train_hierarchy(levels, seeds, workers=workers, on_level=on_level,
                           abstract_solver=args.abstract_solver)
    if facts is not None:
        ends = [*started[1:], time.perf_counter()]
        for f, begin, end in zip(facts, started, ends, strict=True):
            f["wall_s"] = end - begin
    if progress is not None:
        progress.update(1)
    return hres


def run(args: argparse.Namespace) -> int:
    """Train, then print the summary."""
    from abshape.experiments.converge import train_until_converged
    from abshape.experiments.metrics import optimal_expected_length, run_metrics
    from abshape.experiments.tasks import TaskSpec, ground_model, level_names, make_spec

    config, curve, defaults = _resolve_args(args)
    steps_auto = args.steps == "auto" or (args.steps is None and defaults is not None)
    cap = config.curve_config(curve).total_steps
    if steps_auto:  # the configured budget is the cap; the first runs get a quarter of it
        from abshape.experiments.converge import auto_budgets

        config = _with_steps(config, curve, auto_budgets(cap)[0],
                             max(1, cap // config.curve_config(curve).eval_every))
    first = config.seed if args.seed is None else args.seed
    seeds = [first + i for i in range(args.seeds)]
    specs = [make_spec(config, curve, s) for s in seeds]
    texts = [json.dumps(s, sort_keys=True, separators=(",", ":")) for s in specs]
    ground = ground_model(specs[0])
    time_limit = config.ground.time_limit
    cfg = config.curve_config(curve)
    names = level_names(specs[0])
    workers = args.workers or min(len(seeds), available_cores())
    tabular = specs[0].get("kind") != "dqn"
    hres = facts = abstraction = quality_note = exact_note = levels = None
    if tabular:
        levels, facts, abstraction, exact_note = _build_levels(
            args, config, curve, seeds, TaskSpec.from_dict(specs[0]), ground, workers, defaults)
    else:
        _check_memory(None, ground, cfg, len(seeds), workers)
    optimal = optimal_expected_length(ground, time_limit)
    traps = _say_traps(ground, cfg)
    progress = None
    if not args.json:
        progress = progress_bar(len(names) if tabular else len(seeds), f"train {curve}",
                                "level" if tabular else "run", leave=False)
    t0 = time.perf_counter()
    results: list[Any]
    if tabular:
        hres = _train_levels(args, levels, seeds, workers, facts, progress)
        names = [lv.name for lv in hres.levels]
        pots = hres.potentials[-1]
        ground_runs = list(hres.ground)
        if steps_auto:
            ground_runs = train_until_converged(ground, cfg, cap, ground_runs, pots, optimal,
                                                config.eval_tolerance, workers)
        results = [(r, None if pots is None else pots[i]) for i, r in enumerate(ground_runs)]
    else:
        results = _run_specs(texts, workers, progress)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress.close()
    if facts is not None:
        assert hres is not None
        quality_note = _level_quality(abstraction, hres.levels, facts, ground, time_limit,
                                      cfg.end_mode)
    warnings = [*traps, *([] if hres is None else warn_failed_levels(hres, args.abstract_solver))]
    steps_used = [int(r.config.total_steps) for r, _ in results]
    metrics = [run_metrics(run, optimal, config.eval_tolerance) for run, _ in results]
    summary = _summary(args, config, curve, cfg, seeds, names, facts, optimal, metrics, wall,
                       workers, steps_used)
    summary.update({"steps_auto": steps_auto, "steps_cap": cap if steps_auto else None,
                    "steps_used": steps_used, "map_defaults":
                    None if defaults is None else defaults.to_dict(),
                    "abstract_solver": args.abstract_solver,
                    "abstract_levels": [] if hres is None else checks_json(hres),
                    "warnings": warnings})
    if facts is not None:
        summary["levels_arg"] = str(args.levels)
        summary["abstract_actions"] = _actions_of(args, defaults)
        summary["quality_note"] = quality_note
        summary["exact_eval_note"] = exact_note
    if args.out is not None:
        _write_runs(Path(args.out), config, curve, [r for r, _ in results], seeds, texts,
                    summary, None if facts is None else names, hres)
    if args.json:
        print(json.dumps(summary))
        return 0
    _print_summary(args, config, curve, cfg, summary, facts, hres, wall, optimal)
    return 0


def _run_specs(texts: list[str], workers: int, progress: Any) -> list[Any]:
    """Each spec's run (the deep curves: one DQN run per seed), ``workers`` at a time."""
    from abshape.experiments.tasks import execute_spec

    results = []
    with ThreadPoolExecutor(max(1, workers)) as pool:
        for res in pool.map(execute_spec, texts):
            results.append(res)
            if progress is not None:
                progress.update(1)
    return results


def _write_runs(out: Path, config: Any, curve: str, runs: list[Any], seeds: list[int],
                texts: list[str], summary: dict[str, Any], hierarchy: list[str] | None,
                hres: Any) -> None:
    """``--out``: a run file per seed, the level tables of a hierarchy, and ``train.json``.

    ``hierarchy``: the levels trained (None unshaped); a run file then records them, as the
    spec's shaping is the regions'.
    """
    from abshape.experiments.results import atomic_write_json, save_run

    for i, run_result in enumerate(runs):
        meta = _seed_meta(config, curve, i, seeds[i], texts[i])
        if hierarchy is not None:
            meta["hierarchy"] = hierarchy
            meta["levels_arg"] = summary["levels_arg"]
            meta["abstract_actions"] = summary["abstract_actions"]
        save_run(out / f"seed-{i:04d}.npz", run_result, meta)
    if hres is not None:
        save_level_tables(out, hres, seeds)
    atomic_write_json(out / "train.json", summary)


def _say_traps(ground: Any, cfg: Any) -> list[str]:
    """The learner's known traps, said on stderr before training.

    Delayed Q's budget and resolution (:func:`abshape.agents.traps.delayed_q_traps`).
    """
    import sys

    from abshape.agents.config import TabularConfig
    from abshape.agents.traps import delayed_q_traps
    from abshape.mdp import value_iteration

    if not isinstance(cfg, TabularConfig) or cfg.algorithm != "delayed_q":
        return []
    v = value_iteration(ground).values
    said = delayed_q_traps(ground.n_states, ground.n_actions, cfg, ground.gamma,
                           float(ground.initial @ v))
    for line in said:
        print(f"abshape train: warning: {line}", file=sys.stderr)
    return said


def _actions_of(args: argparse.Namespace, defaults: Any) -> str:
    """The abstract levels' actions of ``--levels``: the flag's, else the map's default."""
    if args.abstract_actions is not None:
        return str(args.abstract_actions)
    return "blocks" if defaults is None else str(defaults.actions)


def _summary(args: argparse.Namespace, config: Any, curve: str, cfg: Any, seeds: list[int],
             names: list[str], facts: Any, optimal: float, metrics: list[dict[str, Any]],
             wall: float, workers: int, steps_used: list[int]) -> dict[str, Any]:
    """The JSON summary's keys of before issue 21."""
    return {
        "config": args.config if args.config is not None else PRESETS[MAP_PRESET][0],
        "experiment": config.name,
        "curve": curve,
        "algorithm": cfg.algorithm,
        "map": config.map,
        "seeds": seeds,
        "steps": max(steps_used),
        "optimal_expected_length": optimal,
        "final_expected_length": float(np.mean([m["final_expected_length"] for m in metrics])),
        "final_expected_lengths": [m["final_expected_length"] for m in metrics],
        "episodes_to_optimum": [m["episodes_to_optimum"] for m in metrics],
        "steps_to_optimum": [m["steps_to_optimum"] for m in metrics],
        "steps_per_s": sum(steps_used) / wall,
        "wall_s": wall,
        "workers": workers,
        "learner": cfg.to_dict(),
        "levels": names,
        "ground": config.ground.to_dict(),
        "map_file": args.map,
        "levels_detail": facts,
    }


def _print_summary(args: argparse.Namespace, config: Any, curve: str, cfg: Any,
                   summary: dict[str, Any], facts: Any, hres: Any, wall: float,
                   optimal: float) -> None:
    """The human summary."""
    seeds = summary["seeds"]
    n = len(seeds)
    reached = [e for e in summary["episodes_to_optimum"] if e is not None]
    used = summary["steps_used"]
    span = f"{min(used)}" if min(used) == max(used) else f"{min(used)}-{max(used)}"
    budget = (f"{span} steps (--steps auto: until converged, cap {summary['steps_cap']})"
              if summary["steps_auto"] else f"{cfg.total_steps} steps")
    print(f"{config.name}/{curve} ({cfg.algorithm}) on {config.map}: {n} seed{'s' * (n != 1)} "
          f"x {budget} in {wall:.2f} s ({summary['steps_per_s'] / 1e6:.1f}M ground steps/s)")
    if summary["map_defaults"] is not None:
        d = summary["map_defaults"]
        print(f"  settings from the map            room level: {d['reason']}, {d['actions']} "
              f"actions, {d['abstract_steps']} steps; ground budget {d['ground_steps']}")
    print(f"  levels, from the top             {' -> '.join(summary['levels'])}")
    for f in facts or []:
        q = ("" if f.get("delta") is None else
             f", δ {f['delta']:.3g}, value loss {f['value_loss']:.3g} "
             f"(ground γ {config.ground.gamma})")
        print(f"    {f['name']:10s} {f['states']:>8d} states, {f['actions']} actions, time "
              f"limit {f['time_limit']}, {f['steps']} steps, {f['wall_s']:.2f} s{q}")
    if hres is not None:
        print_checks(hres)
    print(f"  ground γ, failure, time limit    {config.ground.gamma}, {config.ground.fail_prob}, "
          f"{config.ground.time_limit}")
    print(f"  optimal expected episode length  {optimal:.2f}")
    print(f"  final expected length (mean)     {summary['final_expected_length']:.2f}")
    print(f"  reached the optimum (within {config.eval_tolerance:.0%}): "
          f"{len(reached)}/{n} seed{'s' * (n != 1)}"
          + (f", median {int(np.median(reached))} episodes" if reached else ""))
    if args.out is not None:
        print(f"  runs saved in {args.out} (abstract levels' tables in {args.out}/levels)")
