"""The choices of ``abshape env`` that its parser lists, apart from :mod:`abshape.experiments.envs`.

They live here, with no import beyond the standard library, so that building the command line
(``abshape --help``) does not import numba and scipy behind :mod:`abshape.experiments.envs`,
which re-exports them.
"""

from __future__ import annotations

LEARNERS: tuple[str, ...] = ("ours", "q_learning", "delayed_q", "sb3-dqn", "sb3-ppo")
"""The learners of ``abshape env``."""

ABSHAPE_IDS: tuple[str, ...] = ("abshape/Rooms4-v0", "abshape/Rooms8-v0")
"""The abshape ids with an exact model (the ground grids)."""

TOY_TEXT_IDS: tuple[str, ...] = ("FrozenLake-v1", "FrozenLake8x8-v1", "Taxi-v4", "CliffWalking-v1",
                                 "CliffWalkingSlippery-v1")
"""Gymnasium's toy-text ids whose env publishes its model (``env.unwrapped.P``)."""

SUPPORTED = (f"toy-text ({', '.join(TOY_TEXT_IDS)}), abshape ({', '.join(ABSHAPE_IDS)}) "
             "and MiniGrid layouts (MiniGrid-*, e.g. MiniGrid-DoorKey-8x8-v0; abshape[minigrid])")
"""The supported families, as error messages name them."""

ABSTRACT_MODELS: tuple[str, ...] = ("neighbours", "induced")
"""``--abstract-model``: the abstract MDP of the partition, ``neighbours`` ("go to a neighbouring
block", :func:`abshape.abstraction.partition_abstract_mdp`, the default) or ``induced`` (induced
from the ground model, :func:`abshape.abstraction.induced.induced_abstract_mdp`)."""
