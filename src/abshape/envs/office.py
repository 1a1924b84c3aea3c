"""The office map and the paper's interaction task at three levels (SPEC §1.5, Fig. 5, 6).

Map ``office`` (21 x 11, start (16, 6)): corridor ``G``; room 1 has entrance ``r`` (fluent
``out1``) and inside ``g`` (``in1``); room 2 has entrance ``b`` (``out2``) and inside ``y``
(``in2``). Each episode each room's door is closed with probability 1/2 and holds a person with
probability 1/2, independently. The fluents after each step: the location of the agent
(``out1``, ``in1``, ``out2``, ``in2`` or none in the corridor), ``closed`` at an entrance whose
door is closed, ``person`` inside a room with a person, and ``bip`` when the *executed* action
was interact. Doors do not block movement [ref]: "closed" is only a perception.

The task (:func:`office_task`, the file ``tasks/office.json``, 10 states) reads those letters:
W1 -(out1 & closed)-> W2, W1 -(out1 & !closed)-> E1, E1 -(in1 & !person)-> N1,
E1 -(in1 & person)-> P1, N1 -(bip)-> sink else W2, P1 -(bip)-> W2 else sink, and the same for
room 2 with "W3" = accept. :func:`office_ltlf` is the same task as an LTLf formula.

Levels (the product with the task is each level's Goal MDP; actions end with interact):

- rooms (M2): states are the 5 regions (``GridMap.regions`` order: g G y r b), actions
  "go j" per region (reach j w.p. 1 - fail_prob if the regions touch, else stay) and interact
  (stay, emits bip). fail_prob 0.1, γ 0.9, time limit 30 [ref].
- grid (M1): states are cells, actions left, up, right, down, interact; with probability
  fail_prob (0.05) the executed action is uniform over all 5; interact stays and emits bip.
  Time limit 70 [ref].
- robot (M0): :mod:`abshape.envs.robot`, time limit 200.

φ between levels: cell -> region (grid to rooms), pose -> cell (robot to grid), each extended
to (·, q) -> (φ(·), q) with the same automaton (:func:`abshape.envs.product.product_mapping`).

**Why the tabular products are Markov in (s, q).** The true state is (s, q, h) with the hidden
h = (door 1, person 1, door 2, person 2); the learners observe (s, q) only. The automaton
consults each hidden bit in exactly one state (door k in Wk, person k in Ek), at most once per
run: either value of the bit leaves that state, never to return (:func:`check_single_exposure`
verifies this on the automaton). Before that step no transition of (s, q) depended on the bit,
so given any history of (s, q) it is still a fair coin. The exact model of the process the
learner sees therefore draws ``closed`` (at an entrance) and ``person`` (inside a room) afresh,
with probability 1/2, at every step: the same distribution over (s, q)-trajectories as the
simulator with per-episode hidden variables, under any policy of the (s, q)-history. The
simulators (:class:`OfficeGridEnv`, :class:`OfficeRoomEnv`, and the robot) do draw h once per
episode; tests check the product model against them statistically.

The code lives in three modules, one idea each, all re-exported here (the import path of every
name is ``abshape.envs.office``): :mod:`abshape.envs.office_task` (the task, the map, its layout
and fluents), :mod:`abshape.envs.office_models` (the exact level models and products, with
exploring starts) and :mod:`abshape.envs.office_sims` (the simulators).
"""

from __future__ import annotations

from abshape.envs.office_models import (
    LevelModel,
    exploring_starts,
    grid_to_rooms_mapping,
    office_exploring_grid,
    office_grid_level,
    office_product,
    office_room_level,
)
from abshape.envs.office_sims import (
    OfficeGridEnv,
    OfficeRoomEnv,
    make_office_env,
    make_office_grid_env,
    make_office_robot_env,
    make_office_rooms_env,
)
from abshape.envs.office_task import (
    GRID_ACTION_NAMES,
    GRID_INTERACT,
    OFFICE_FAIL_PROBS,
    OFFICE_GAMMAS,
    OFFICE_PROPOSITIONS,
    OFFICE_ROLES,
    OFFICE_TIME_LIMITS,
    OfficeFluents,
    OfficeLayout,
    check_single_exposure,
    office_ltlf,
    office_map,
    office_task,
)

__all__ = [
    "GRID_ACTION_NAMES",
    "GRID_INTERACT",
    "OFFICE_FAIL_PROBS",
    "OFFICE_GAMMAS",
    "OFFICE_PROPOSITIONS",
    "OFFICE_ROLES",
    "OFFICE_TIME_LIMITS",
    "LevelModel",
    "OfficeFluents",
    "OfficeGridEnv",
    "OfficeLayout",
    "OfficeRoomEnv",
    "check_single_exposure",
    "exploring_starts",
    "grid_to_rooms_mapping",
    "make_office_env",
    "make_office_grid_env",
    "make_office_robot_env",
    "make_office_rooms_env",
    "office_exploring_grid",
    "office_grid_level",
    "office_ltlf",
    "office_map",
    "office_product",
    "office_room_level",
    "office_task",
]
