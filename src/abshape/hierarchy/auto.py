"""The levels of an automatic hierarchy, ready for :func:`abshape.hierarchy.train_hierarchy`.

:func:`abstraction_levels` turns a :class:`~abshape.abstraction.MapAbstraction` (rooms, groups of
rooms, ...) and the ground model into :class:`~abshape.hierarchy.Level` objects, most abstract
first: each abstract level is its "go to a neighbouring block" MDP
(:meth:`~abshape.abstraction.MapAbstraction.level_mdp`; one action per block, or with
``actions="neighbours"`` one per neighbour, the same V*), mapped to the level above by the
abstraction's parent arrays; the ground is mapped to the rooms.
"""

from __future__ import annotations

from collections.abc import Sequence

from abshape.abstraction.rooms import MapAbstraction
from abshape.agents.config import TabularConfig
from abshape.core import AbshapeError
from abshape.envs.rooms import BlockActions, check_block_actions
from abshape.hierarchy.core import Level, PotentialSource
from abshape.mdp import TabularMDP


def abstraction_levels(
    abstraction: MapAbstraction,
    ground: TabularMDP,
    ground_config: TabularConfig,
    abstract_config: TabularConfig | Sequence[TabularConfig],
    fail_prob: float = 0.1,
    gamma: float = 0.9,
    potential_source: PotentialSource = "passive",
    ground_name: str = "grid",
    actions: BlockActions = "blocks",
) -> list[Level]:
    """The hierarchy's levels, most abstract first, the ground last.

    Args:
        abstraction: the partitions (e.g. :func:`abshape.abstraction.load_abstraction`).
        ground: the ground model over the map's cells (e.g. :func:`abshape.envs.grid_mdp`).
        ground_config: the ground learner.
        abstract_config: one learner for every abstract level, or one per abstract level in
            the returned order (most abstract first).
        fail_prob: every abstract level's failure probability.
        gamma: every abstract level's discount.
        potential_source: of every level below the top (``"passive"``, the paper's, or
            ``"exact"``).
        ground_name: the ground level's name.
        actions: every abstract level's actions: ``"blocks"`` ("go to block j", B actions) or
            ``"neighbours"`` ("go to the k-th neighbouring block", as many as the most
            neighbours of a block; the same V*, a smaller table to learn).

    Raises:
        AbshapeError: for a ground model that is not over the map's cells, the wrong number
            of abstract configs, or a bad ``actions``.

    Example:
        >>> from abshape.abstraction import map_abstraction
        >>> from abshape.envs import grid_mdp
        >>> a = map_abstraction("rooms8", levels=2, factor=2)
        >>> cfg = TabularConfig("active_passive", total_steps=1000, time_limit=30)
        >>> levels = abstraction_levels(a, grid_mdp("rooms8"), cfg, cfg)
        >>> [(lv.name, lv.mdp.n_states) for lv in levels]
        [('groups1', 4), ('rooms', 8), ('grid', 144)]
    """
    n = abstraction.n_levels
    kind = check_block_actions(actions)
    if ground.n_states != abstraction.grid.n_cells:
        raise AbshapeError(
            f"the ground model has {ground.n_states} states, but map "
            f"{abstraction.grid.name!r} has {abstraction.grid.n_cells} cells")
    configs = ([abstract_config] * n if isinstance(abstract_config, TabularConfig)
               else list(abstract_config))
    if len(configs) != n:
        raise AbshapeError(f"give one abstract config, or {n} (one per abstract level, most "
                           f"abstract first); got {len(configs)}")
    levels: list[Level] = []
    for i, k in enumerate(range(n - 1, -1, -1)):  # k: the abstraction's level, finest = 0
        mapping = None if k == n - 1 else abstraction.mapping_up(k)
        mdp = abstraction.level_mdp(k, fail_prob, gamma, actions=kind)
        levels.append(Level(abstraction.names[k], mdp, configs[i], mapping=mapping,
                            potential_source="passive" if mapping is None else potential_source))
    levels.append(Level(ground_name, ground, ground_config, mapping=abstraction.cell_mapping(0),
                        potential_source=potential_source))
    return levels
