"""Gymnasium ids of the built-in domains, registered on import of :mod:`abshape.envs`.

Ground grids carry the paper's time limits (:data:`abshape.envs.maps.TIME_LIMITS`); abstract room
levels carry 30 steps [ref]. ``...AbstractB`` and ``...AbstractC`` are the modelling-error variants
M2(b) (extra edge p-G) and M2(c) (p-G and b-p) of Fig. 7.

Every id is registered with ``disable_env_checker=True``: :func:`gymnasium.make` adds no
:class:`~gymnasium.wrappers.PassiveEnvChecker` (the envs pass Gymnasium's ``check_env`` in the
test suite, and the wrapper costs a call per step). The ground grids
(``abshape/Rooms4-v0``, ``abshape/Rooms8-v0``, the hot loop of the generic learners) also use
``order_enforce=False``: no :class:`~gymnasium.wrappers.OrderEnforcing` (15% of the generic
learner's time on 8-rooms). A user-visible change: ``step`` before the first ``reset`` raises a
``TypeError`` from :class:`~gymnasium.wrappers.TimeLimit` instead of Gymnasium's
``ResetNeeded``, and ``render`` before ``reset`` draws the start cell instead of raising. Pass
``disable_env_checker=False`` to :func:`gymnasium.make` to get the checker back; wrap
:class:`~gymnasium.wrappers.OrderEnforcing` yourself to get the order check.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from abshape.envs.maps import ABSTRACT_TIME_LIMIT, TIME_LIMITS
from abshape.envs.office import OFFICE_TIME_LIMITS

ENV_SPECS: dict[str, dict[str, Any]] = {
    "abshape/Rooms4-v0": {
        "entry_point": "abshape.envs.grid:GridEnv",
        "kwargs": {"grid": "rooms4", "fail_prob": 0.05},
        "max_episode_steps": TIME_LIMITS["rooms4"],
        "order_enforce": False,
    },
    "abshape/Rooms8-v0": {
        "entry_point": "abshape.envs.grid:GridEnv",
        "kwargs": {"grid": "rooms8", "fail_prob": 0.05},
        "max_episode_steps": TIME_LIMITS["rooms8"],
        "order_enforce": False,
    },
    "abshape/Rooms4Abstract-v0": {
        "entry_point": "abshape.envs.rooms:RoomEnv",
        "kwargs": {"grid": "rooms4", "fail_prob": 0.1},
        "max_episode_steps": ABSTRACT_TIME_LIMIT,
    },
    "abshape/Rooms8Abstract-v0": {
        "entry_point": "abshape.envs.rooms:RoomEnv",
        "kwargs": {"grid": "rooms8", "fail_prob": 0.1},
        "max_episode_steps": ABSTRACT_TIME_LIMIT,
    },
    "abshape/Rooms8AbstractB-v0": {
        "entry_point": "abshape.envs.rooms:RoomEnv",
        "kwargs": {"grid": "rooms8", "fail_prob": 0.1, "extra_edges": "p-G"},
        "max_episode_steps": ABSTRACT_TIME_LIMIT,
    },
    "abshape/Rooms8AbstractC-v0": {
        "entry_point": "abshape.envs.rooms:RoomEnv",
        "kwargs": {"grid": "rooms8", "fail_prob": 0.1, "extra_edges": "p-G,b-p"},
        "max_episode_steps": ABSTRACT_TIME_LIMIT,
    },
    # The interaction task (Fig. 5) at its three levels: room MDP, grid, continuous robot.
    "abshape/OfficeRooms-v0": {"entry_point": "abshape.envs.office:make_office_rooms_env",
                               "max_episode_steps": OFFICE_TIME_LIMITS["rooms"]},
    "abshape/OfficeGrid-v0": {"entry_point": "abshape.envs.office:make_office_grid_env",
                              "max_episode_steps": OFFICE_TIME_LIMITS["grid"]},
    "abshape/OfficeRobot-v0": {"entry_point": "abshape.envs.office:make_office_robot_env",
                               "max_episode_steps": OFFICE_TIME_LIMITS["robot"]},
}
"""The registered ids and their :func:`gymnasium.register` arguments (:func:`register_envs` adds
``disable_env_checker=True`` unless a spec says otherwise)."""


def register_envs() -> tuple[str, ...]:
    """Register every id of :data:`ENV_SPECS` that is not registered yet; returns all ids.

    Idempotent, so importing :mod:`abshape.envs` twice (or the Gymnasium plugin hook) is
    harmless.

    Example:
        >>> import gymnasium as gym
        >>> "abshape/Rooms8-v0" in register_envs() and "abshape/Rooms8-v0" in gym.registry
        True
    """
    for env_id, spec in ENV_SPECS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **{"disable_env_checker": True, **spec})
    return tuple(ENV_SPECS)
