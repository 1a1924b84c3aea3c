"""Domains: grid maps, the ground grid env, abstract room MDPs, automaton tasks, a continuous robot.

The Gymnasium ids of :mod:`abshape.envs.registration` are registered by ``import abshape`` (any
import of abshape), so this package need not be imported before :func:`gymnasium.make`.

The names below are imported from their modules on first use, so that ``import
abshape.envs.maps`` (what ``abshape maps`` needs) does not import Gymnasium, numba or scipy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from abshape.core import lazy_exports

if TYPE_CHECKING:
    from abshape.envs.grid import ACTION_NAMES, MOVES, GridEnv, grid_mdp, grid_successors
    from abshape.envs.maps import (
        ABSTRACT_TIME_LIMIT,
        BUILTIN_MAPS,
        TIME_LIMITS,
        GridMap,
        load_map,
        parse_map,
        tiled_rooms_map,
    )
    from abshape.envs.registration import register_envs
    from abshape.envs.rooms import (
        RoomEnv,
        block_partition,
        check_goal_blocks,
        parse_edges,
        partition_adjacency,
        partition_edges,
        partition_mdp,
        region_mapping,
        room_mdp,
    )

_MODULES = {
    "abshape.envs.grid": ("ACTION_NAMES", "MOVES", "GridEnv", "grid_mdp", "grid_successors"),
    "abshape.envs.maps": ("ABSTRACT_TIME_LIMIT", "BUILTIN_MAPS", "TIME_LIMITS", "GridMap",
                          "load_map", "parse_map", "tiled_rooms_map"),
    "abshape.envs.registration": ("register_envs",),
    "abshape.envs.rooms": ("RoomEnv", "block_partition", "check_goal_blocks", "parse_edges",
                           "partition_adjacency", "partition_edges", "partition_mdp",
                           "region_mapping", "room_mdp"),
}
__getattr__ = lazy_exports(__name__, _MODULES)

__all__ = [
    "ABSTRACT_TIME_LIMIT",
    "ACTION_NAMES",
    "BUILTIN_MAPS",
    "MOVES",
    "TIME_LIMITS",
    "GridEnv",
    "GridMap",
    "RoomEnv",
    "block_partition",
    "check_goal_blocks",
    "grid_mdp",
    "grid_successors",
    "load_map",
    "parse_edges",
    "parse_map",
    "partition_adjacency",
    "partition_edges",
    "partition_mdp",
    "region_mapping",
    "register_envs",
    "room_mdp",
    "tiled_rooms_map",
]
