"""Sweep tasks: one (figure, curve, seed) run, described by self-contained JSON.

A task's ``spec`` holds everything its result depends on: the map text itself (not a path, so a
Ray worker on another machine needs no files), every level's MDP settings (ground, rooms, and the
middle block levels if the curve has some), the extra edges of the abstraction, every learner
(full :class:`~abshape.agents.config.TabularConfig` dicts) and the seed. Its SHA-256 is the
task's ``key``, which the run file records: a sweep resumed into the same folder recognises a
finished run by its file *and* its key, so an edited config is never silently mixed with old
runs.

:func:`execute_spec` is the single worker function that every backend calls (the local pool and
Ray alike), so backends cannot differ in what they compute.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from abshape.core import AbshapeError, FloatArray, IntArray
from abshape.experiments.config import ExperimentConfig, config_hash

if TYPE_CHECKING:
    from abshape.agents.results import RunResult
    from abshape.envs.maps import GridMap
    from abshape.mdp import TabularMDP
    from abshape.shaping import TabularMapping

SPEC_VERSION = 1
"""Bumped whenever the meaning of a spec changes, so that old run files are not resumed."""


@dataclass(frozen=True)
class RunTask:
    """One run of one curve.

    Attributes:
        figure: the experiment's name.
        curve: the curve's name.
        index: the run's index (0-based); the file is ``runs/CURVE/seed-INDEX.npz``.
        seed: the run's seed.
        spec: canonical JSON of everything the run depends on.
        key: SHA-256 of ``spec``.
        total_steps: env steps of the run's levels (for progress reporting).
    """

    figure: str
    curve: str
    index: int
    seed: int
    spec: str
    key: str
    total_steps: int

    def relpath(self) -> Path:
        """The run file relative to the figure's folder."""
        return run_relpath(self.curve, self.index)


def run_relpath(curve: str, index: int) -> Path:
    """``runs/CURVE/seed-0003.npz``.

    Example:
        >>> str(run_relpath("shaped", 3))
        'runs/shaped/seed-0003.npz'
    """
    return Path("runs") / curve / f"seed-{index:04d}.npz"


def make_spec(config: ExperimentConfig, curve: str, seed: int) -> dict[str, Any]:
    """The self-contained description of one run of ``curve`` with ``seed``."""
    from abshape.envs.maps import load_map

    c = config.curve(curve)
    grid = load_map(config.map)
    spec: dict[str, Any] = {
        "version": SPEC_VERSION,
        "map": {"name": grid.name, "text": grid.to_text()},
        "ground": config.ground.to_dict(),
        "agent": config.curve_config(curve).to_dict(),
        "seed": int(seed),
        "shaping": None,
    }
    if c.abstraction is not None:
        spec["shaping"] = {
            "abstract": config.abstract.to_dict(),
            "extra_edges": list(config.abstractions[c.abstraction]),
            "agent": config.abstract_config().to_dict(),
            "potential_source": c.potential_source,
        }
        if c.middle:  # only then: the specs of two-level curves keep their keys
            spec["shaping"]["middle"] = [
                {"block": config.middle[m].block, **config.middle[m].level.to_dict(),
                 "agent": config.middle_config(m).to_dict(),
                 "potential_source": config.middle[m].potential_source}
                for m in c.middle]
    return spec


def make_tasks(config: ExperimentConfig, runs: int | None = None) -> list[RunTask]:
    """Every run of every curve of ``config`` (``runs`` overrides ``config.runs``).

    Example:
        >>> from abshape.experiments.config import load_config
        >>> tasks = make_tasks(load_config("fig4a"), runs=2)
        >>> [(t.curve[:8], t.index, t.seed) for t in tasks]
        [('shaped', 0, 0), ('shaped', 1, 1), ('shaped_r', 0, 0), ('shaped_r', 1, 1)]
        >>> tasks[0].total_steps, tasks[0].key == make_tasks(load_config("fig4a"), 2)[0].key
        (550000, True)
    """
    n = config.runs if runs is None else int(runs)
    if n < 1:
        raise AbshapeError(f"runs is {n}; give at least 1")
    tasks = []
    for c in config.curves:
        for i in range(n):
            seed = config.seed + i
            spec = make_spec(config, c.name, seed)
            text = json.dumps(spec, sort_keys=True, separators=(",", ":"))
            steps = int(spec["agent"]["total_steps"])
            if spec["shaping"] is not None:
                steps += int(spec["shaping"]["agent"]["total_steps"])
                steps += sum(int(m["agent"]["total_steps"])
                             for m in spec["shaping"].get("middle", ()))
            tasks.append(RunTask(config.name, c.name, i, seed, text, config_hash(spec), steps))
    return tasks


@lru_cache(maxsize=16)
def _grid(text: str, name: str) -> GridMap:
    from abshape.envs.maps import parse_map

    return parse_map(text, name)


@lru_cache(maxsize=32)
def _ground_mdp(text: str, name: str, fail_prob: float, gamma: float) -> TabularMDP:
    from abshape.envs.grid import grid_mdp

    return grid_mdp(_grid(text, name), fail_prob=fail_prob, gamma=gamma)


@lru_cache(maxsize=32)
def _abstract_mdp(text: str, name: str, fail_prob: float, gamma: float,
                  extra_edges: tuple[str, ...]) -> TabularMDP:
    from abshape.envs.rooms import parse_edges, room_mdp

    edges = parse_edges(list(extra_edges)) if extra_edges else ()
    return room_mdp(_grid(text, name), fail_prob=fail_prob, gamma=gamma, extra_edges=edges)


@lru_cache(maxsize=32)
def _block_level(text: str, name: str, block: int, parent: int | None, fail_prob: float,
                 gamma: float) -> tuple[TabularMDP, IntArray, TabularMapping]:
    from abshape.envs.rooms import block_partition, partition_mdp

    grid = _grid(text, name)
    labels, up = block_partition(grid, block, parent)
    return partition_mdp(grid, labels, fail_prob=fail_prob, gamma=gamma), labels, up


def ground_model(spec: dict[str, Any]) -> TabularMDP:
    """The ground MDP of a spec (cached per process)."""
    g = spec["ground"]
    return _ground_mdp(spec["map"]["text"], spec["map"]["name"], float(g["fail_prob"]),
                       float(g["gamma"]))


def level_names(spec: dict[str, Any]) -> list[str]:
    """The levels a spec trains, from the top: ``rooms``, ``blocksB`` per middle level, ``grid``.

    Example:
        >>> from abshape.experiments.config import load_config
        >>> level_names(make_spec(load_config("hierarchy"), "shaped_blocks4_2", 0))
        ['rooms', 'blocks4', 'blocks2', 'grid']
        >>> level_names(make_spec(load_config("fig3b"), "q_learning", 0))
        ['grid']
    """
    shaping = spec["shaping"]
    if shaping is None:
        return ["grid"]
    return ["rooms", *(f"blocks{m['block']}" for m in shaping.get("middle", ())), "grid"]


def execute_spec(spec_json: str) -> tuple[RunResult, FloatArray | None]:
    """Train one run from its spec, top-down: rooms and middle levels if shaped, then the ground.

    Returns:
        The ground level's :class:`~abshape.agents.results.RunResult` and the potential Φ over
        ground states that shaped it (None when unshaped).
    """
    from abshape.agents.config import TabularConfig
    from abshape.hierarchy import Level, train_hierarchy

    spec = json.loads(spec_json)
    if spec.get("version") != SPEC_VERSION:
        raise AbshapeError(f"task spec version {spec.get('version')}, expected {SPEC_VERSION}")
    ground = ground_model(spec)
    agent = TabularConfig.from_dict(spec["agent"])
    seed = int(spec["seed"])
    shaping = spec["shaping"]
    names = level_names(spec)
    if shaping is None:
        result = train_hierarchy([Level(names[0], ground, agent)], [seed], workers=1)
        return result.ground[0], None
    from abshape.envs.rooms import region_mapping
    from abshape.shaping import TabularMapping

    text, name = spec["map"]["text"], spec["map"]["name"]
    a = shaping["abstract"]
    abstract = _abstract_mdp(text, name, float(a["fail_prob"]), float(a["gamma"]),
                             tuple(shaping["extra_edges"]))
    levels = [Level(names[0], abstract, TabularConfig.from_dict(shaping["agent"]))]
    mapping = region_mapping(_grid(text, name))  # the ground's map to the level above
    parent = None
    for level_name, m in zip(names[1:-1], shaping.get("middle", ()), strict=True):
        mdp, labels, up = _block_level(text, name, int(m["block"]), parent,
                                       float(m["fail_prob"]), float(m["gamma"]))
        levels.append(Level(level_name, mdp, TabularConfig.from_dict(m["agent"]),
                            mapping=up, potential_source=m["potential_source"]))
        mapping = TabularMapping(labels, up.n_ground)
        parent = int(m["block"])
    levels.append(Level(names[-1], ground, agent, mapping=mapping,
                        potential_source=shaping["potential_source"]))
    result = train_hierarchy(levels, [seed], workers=1)
    potential = result.potentials[-1]
    pot = None if potential is None else np.asarray(potential[0], dtype=np.float64)
    return result.ground[0], pot


def run_arrays(run: RunResult, potential: FloatArray | None) -> dict[str, np.ndarray]:
    """The arrays of a run file: the run's own arrays plus the potential that shaped it."""
    arrays = dict(run.to_arrays())
    if potential is not None:
        arrays["potential"] = np.asarray(potential, dtype=np.float64)
    return arrays
