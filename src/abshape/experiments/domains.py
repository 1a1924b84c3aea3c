"""Domains: how a task builds the levels it trains, one registered entry per domain.

A :class:`Domain` turns a :class:`~abshape.experiments.tasks.TaskSpec` into its ground MDP and
its hierarchy of :class:`~abshape.hierarchy.Level` (from the top, ground last), and checks
before any training that an :class:`~abshape.experiments.experiment_config.ExperimentConfig` asks
only for
what it can build. :func:`~abshape.experiments.tasks.execute_spec` (every backend's worker)
asks the registry, so a new domain in ``abshape reproduce`` is one module that calls
:func:`register_domain` (imported here, at the bottom) plus a config with ``"domain": NAME``.

Built in:

- ``gridworld`` (the default; a spec or config without ``domain`` is one): a grid map's cells,
  shaped from its rooms (:func:`abshape.envs.rooms.room_mdp` with the abstraction's extra edges)
  through optional middle levels of square blocks (:func:`abshape.envs.rooms.partition_mdp`).
  Figures 3, 4 and 7 and ``hierarchy``.
- ``office`` (:mod:`abshape.envs.office`): the interaction task of Fig. 5 on the office map,
  the grid level times the task shaped from the room level times the task (SPEC §1.5); no
  extra edges, no middle levels. The tabular part of Fig. 6.

A domain name is recorded in a task spec only when it is not ``gridworld``, so the specs of the
built-in figures, and the keys of their saved runs, are those of before the registry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

from abshape.core import AbshapeError, EntryPoints, IntArray, registered

if TYPE_CHECKING:
    from abshape.envs.maps import GridMap
    from abshape.experiments.figure_config import ExperimentConfig
    from abshape.experiments.tasks import TaskSpec
    from abshape.hierarchy import Level
    from abshape.mdp import TabularMDP
    from abshape.shaping import TabularMapping

DEFAULT_DOMAIN = "gridworld"
"""The domain of a spec or config that names none."""


@dataclass(frozen=True)
class Domain:
    """One registered domain.

    Attributes:
        name: the ``domain`` value of configs and specs.
        description: one line for listings and errors.
        ground: ``(spec) -> TabularMDP``, the ground level's exact model (the optimum of the
            summaries is computed on it).
        levels: ``(spec) -> [Level, ...]``, the levels to train, from the top, ground last.
        check_config: ``(config) -> None``, raises AbshapeError for a config the domain cannot
            build (checked when the config is loaded); None: any config.
    """

    name: str
    description: str
    ground: Callable[[TaskSpec], TabularMDP]
    levels: Callable[[TaskSpec], list[Level]]
    check_config: Callable[[ExperimentConfig], None] | None = None


DOMAINS: dict[str, Domain] = {}
"""Every registered domain, by name."""


def register_domain(domain: Domain) -> Domain:
    """Add ``domain`` to :data:`DOMAINS` (a name registered twice is an error).

    Returns:
        The domain (so that a module can keep it as a constant).
    """
    if domain.name in DOMAINS and DOMAINS[domain.name] is not domain:
        raise AbshapeError(f"a domain named {domain.name!r} is already registered; pick another "
                           "name")
    DOMAINS[domain.name] = domain
    return domain


ENTRY_POINT_GROUP = "abshape.domains"
"""Entry-point group through which an installed package adds domains: each entry point names a
module (or an object) whose import registers them (``register_domain``)."""

ENTRY_POINTS = EntryPoints(ENTRY_POINT_GROUP)
"""The group's plug-ins (domains), imported once per process."""


def load_entry_point_domains() -> None:
    """Import every installed package's ``abshape.domains`` entry points (once per process).

    A third-party package declares, in its ``pyproject.toml``::

        [project.entry-points."abshape.domains"]
        frozenlake = "mypackage.abshape_domain"

    and its module calls :func:`register_domain` when imported; ``"domain": "frozenlake"`` in a
    config then works in ``abshape reproduce`` and in every worker process.

    Raises:
        AbshapeError: naming an entry point that fails to import.
    """
    ENTRY_POINTS.load()


def get_domain(name: str) -> Domain:
    """The registered domain ``name`` (looking at installed entry points if it is unknown).

    Raises:
        AbshapeError: for an unknown name, listing the known ones.

    Example:
        >>> get_domain("office").name
        'office'
        >>> get_domain("ofice")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: unknown domain 'ofice'; use one of gridworld, office...
    """
    if isinstance(name, str) and name not in DOMAINS:
        load_entry_point_domains()
    return registered(DOMAINS, name, "domain")


# ---------------------------------------------------------------------- shared caches
@lru_cache(maxsize=16)
def grid_of(text: str, name: str) -> GridMap:
    """The map of a spec, parsed once per process."""
    from abshape.envs.maps import parse_map

    return parse_map(text, name)


# ---------------------------------------------------------------------- gridworld
@lru_cache(maxsize=32)
def _ground_mdp(text: str, name: str, fail_prob: float, gamma: float) -> TabularMDP:
    from abshape.envs.grid import grid_mdp

    return grid_mdp(grid_of(text, name), fail_prob=fail_prob, gamma=gamma)


@lru_cache(maxsize=32)
def _abstract_mdp(text: str, name: str, fail_prob: float, gamma: float,
                  extra_edges: tuple[str, ...]) -> TabularMDP:
    from abshape.envs.edges import parse_edges
    from abshape.envs.rooms import room_mdp

    edges = parse_edges(list(extra_edges)) if extra_edges else ()
    return room_mdp(grid_of(text, name), fail_prob=fail_prob, gamma=gamma, extra_edges=edges)


@lru_cache(maxsize=32)
def _block_level(text: str, name: str, block: int, parent: int | None, fail_prob: float,
                 gamma: float) -> tuple[TabularMDP, IntArray, TabularMapping]:
    from abshape.envs.rooms import block_partition, partition_mdp

    grid = grid_of(text, name)
    labels, up = block_partition(grid, block, parent)
    return partition_mdp(grid, labels, fail_prob=fail_prob, gamma=gamma), labels, up


def _gridworld_ground(spec: TaskSpec) -> TabularMDP:
    g = spec.ground
    return _ground_mdp(spec.map_text, spec.map_name, float(g.fail_prob), float(g.gamma))


def _gridworld_levels(spec: TaskSpec) -> list[Level]:
    from abshape.envs.rooms import region_mapping
    from abshape.hierarchy import Level
    from abshape.shaping import TabularMapping

    ground = _gridworld_ground(spec)
    names = spec.level_names()
    shaping = spec.shaping
    if shaping is None:
        return [Level(names[0], ground, spec.agent)]
    text, name = spec.map_text, spec.map_name
    a = shaping.abstract
    abstract = _abstract_mdp(text, name, float(a.fail_prob), float(a.gamma),
                             tuple(shaping.extra_edges))
    levels = [Level(names[0], abstract, shaping.agent)]
    mapping = region_mapping(grid_of(text, name))  # the ground's map to the level above
    parent = None
    for level_name, m in zip(names[1:-1], shaping.middle, strict=True):
        mdp, labels, up = _block_level(text, name, m.block, parent, float(m.level.fail_prob),
                                       float(m.level.gamma))
        levels.append(Level(level_name, mdp, m.agent, mapping=up,
                            potential_source=m.potential_source))
        mapping = TabularMapping(labels, up.n_ground)
        parent = m.block
    levels.append(Level(names[-1], ground, spec.agent, mapping=mapping,
                        potential_source=shaping.potential_source))
    return levels


GRIDWORLD = register_domain(Domain(
    name="gridworld",
    description="a grid map's cells, shaped from its rooms (and optional block levels)",
    ground=_gridworld_ground, levels=_gridworld_levels))


# ---------------------------------------------------------------------- office
@lru_cache(maxsize=8)
def _office_product(text: str, name: str, level: str, fail_prob: float, gamma: float
                    ) -> TabularMDP:
    from abshape.envs.office import office_grid_level, office_room_level

    build = office_grid_level if level == "grid" else office_room_level
    return build(grid_of(text, name), fail_prob=fail_prob, gamma=gamma).product()


def _office_ground(spec: TaskSpec) -> TabularMDP:
    g = spec.ground
    return _office_product(spec.map_text, spec.map_name, "grid", float(g.fail_prob),
                           float(g.gamma))


def _office_levels(spec: TaskSpec) -> list[Level]:
    from abshape.envs.office import grid_to_rooms_mapping
    from abshape.hierarchy import Level

    ground = _office_ground(spec)
    shaping = spec.shaping
    if shaping is None:
        return [Level("grid", ground, spec.agent)]
    a = shaping.abstract
    rooms = _office_product(spec.map_text, spec.map_name, "rooms", float(a.fail_prob),
                            float(a.gamma))
    mapping = grid_to_rooms_mapping(grid_of(spec.map_text, spec.map_name))
    return [Level("rooms", rooms, shaping.agent),
            Level("grid", ground, spec.agent, mapping=mapping,
                  potential_source=shaping.potential_source)]


def _office_check(config: ExperimentConfig) -> None:
    for key, edges in config.abstractions.items():
        if edges:
            raise AbshapeError(f"{config.name}: abstractions.{key}: the office domain's room "
                               "level has no extra edges; give an empty list")
    if config.middle:
        raise AbshapeError(f"{config.name}: middle: the office domain has no block levels; "
                           "remove the key")


OFFICE = register_domain(Domain(
    name="office",
    description="the interaction task (Fig. 5): grid x task shaped from rooms x task",
    ground=_office_ground, levels=_office_levels, check_config=_office_check))
