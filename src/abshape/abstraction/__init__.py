"""Abstractions built for you: partitions of models and maps, abstract MDPs, coarser levels.

- :mod:`abshape.abstraction.blocks`: generic (any :class:`~abshape.mdp.TabularMDP` and a
  partition array): the "go to a neighbouring block" MDP, coarser levels from the block graph.
- :mod:`abshape.abstraction.rooms`: grid maps: rooms found from the walls, the map hierarchy.
- :mod:`abshape.abstraction.files`: the files ``abshape abstract --out`` writes and reads back.
"""

from abshape.abstraction.blocks import (
    block_graph_mdp,
    coarsen,
    coarsen_levels,
    parse_levels,
    partition_abstract_mdp,
    transition_adjacency,
)
from abshape.abstraction.files import (
    LEVELS_SUFFIX,
    load_abstraction,
    read_levels,
    write_abstraction,
)
from abshape.abstraction.rooms import MapAbstraction, find_rooms, map_abstraction

__all__ = [
    "LEVELS_SUFFIX",
    "MapAbstraction",
    "block_graph_mdp",
    "coarsen",
    "coarsen_levels",
    "find_rooms",
    "load_abstraction",
    "map_abstraction",
    "parse_levels",
    "partition_abstract_mdp",
    "read_levels",
    "transition_adjacency",
    "write_abstraction",
]
