"""MiniGrid layouts as exact models: reachable states enumerated into a :class:`TabularMDP`.

A MiniGrid env (``minigrid==3.2.0``, the extra ``abshape[minigrid]``) rebuilds its grid at every
``reset``; pinned to one *layout seed* (``reset(seed=layout_seed)``) its dynamics are
deterministic (the Dynamic-Obstacles envs excepted: their obstacles move at random) and its state
is small: the agent's cell and direction, each door's state (open, closed, locked), the cell of
each key, ball and box, or which one the agent carries, whether a box still holds what it held,
and whether the episode ended there. This package enumerates the states reachable from the start
by breadth-first search over MiniGrid's 7 actions, stepping **the env's own** ``step`` from each
state (the env is restored to the state before each expansion; a subclass's ``step``, with its
mission, its object to fetch or its doors to open in order, is modelled as it is), into a
deterministic :class:`~abshape.mdp.TabularMDP` plus a :class:`MiniGridIndex` that maps a live
env to its state index and back. The compiled engine and the exact evaluation then apply to
MiniGrid. Modules: :mod:`~abshape.envs.minigrid.layout` (what a layout is made of, refusals),
:mod:`~abshape.envs.minigrid.index` (the adapter), :mod:`~abshape.envs.minigrid.search` (the
model), :mod:`~abshape.envs.minigrid.stepper` (one state's successors through the env's own
``step``), :mod:`~abshape.envs.minigrid.frontier` (the search over forked processes:
``minigrid_model(..., workers=n)``), :mod:`~abshape.envs.minigrid.wrappers` (pinned and
index-observing envs).

Restoring a state moves only what can change (agent, doors, keys, balls and boxes; walls, goals
and lava never change): 1-2 µs, against 130 µs (DoorKey-8x8) to 1 ms (MultiRoom, 25x25) to
rebuild the grid with ``Grid.decode`` of a stored encoding, or 0.2-0.7 ms to deep-copy it.
During the search MiniGrid's rendering of the agent's view (``gen_obs``, 0.12-0.16 ms, most of a
step's cost) is switched off: the search takes 0.1 ms a state or less (DoorKey-8x8, 9210 states:
about 1 s; ``benchmarks/bench_minigrid_model.py``).

Reward. MiniGrid pays ``1 - 0.9 * step_count / max_steps`` on reaching the goal and 0 otherwise.
The step count is not part of the state, so no stationary reward R(s, a, s') reproduces it: two
paths into the same goal transition are paid differently. It is a *linear* discount in time;
to first order it is a geometric discount with γ = 1 - 0.9 / max_steps (0.9986 on DoorKey-8x8,
``max_steps`` 640), but the two part at long episodes: at ``step_count = max_steps`` it pays 0.1
where that geometric discount pays e^-0.9 ≈ 0.41. Measured on the optimal paths of layout seed 0:
DoorKey-8x8, 17 steps, 0.9761 against 0.9764; FourRooms (``max_steps`` 100), 15 steps, 0.865
against 0.873; MultiRoom-N4-S5 (120), 36 steps, 0.730 against 0.763. The model pays a constant
``goal_reward`` (default 1) on arrival instead, and its own γ does the discounting. On a
deterministic layout both orderings prefer the shortest path, so the optimal policies coincide.
Its scale matters for shaping (issue 11): MiniGrid's goal reward lies in [0.1, 1] and can fall
below the potential of the room before the goal, so that the last step into the goal is shaped
negatively; with a constant ``goal_reward`` the potential's scale can be matched to it.

Ends. A termination with a positive reward (the Goal tile; the object to fetch picked up; the
right door opened) is a *goal*; any other (lava, the wrong object) is a *failure*;
:attr:`MiniGridIndex.entry_kind` says which for every transition. Truncation (MiniGrid's
``max_steps``) is outside the model, as for every :class:`TabularMDP`;
:attr:`MiniGridIndex.max_steps` gives the env's limit for training.

Fast stepping. :class:`MiniGridIndexEnv` steps the env without rendering the view and returns
the state index as the observation (a ``Discrete`` space): the same trajectories as the plain env,
about 25 times faster (DoorKey-8x8: 152k against 6.0k steps per CPU-second,
``benchmarks/bench_envs.py``).

The generic path. :func:`minigrid_layout_env` (a :class:`PinnedLayout`) is the plain env pinned
to one layout, and :meth:`MiniGridIndex.obs_index` the model's index as an
``obs_index(obs, env)``: with both, :func:`abshape.agents.loops.train_generic` reads the state
from the env and skips the rendering of the view itself (``skip_render``), also behind wrappers
that leave ``step`` alone; a level of :func:`abshape.hierarchy.train_hierarchy` trains on them
with ``GenericEnv``. There the state is read by :meth:`MiniGridIndex.reader` (found through
:meth:`MiniGridIndex.bind_reader`): the same index as :meth:`MiniGridIndex.index`, coded as one
integer, with the values that did not change since the last read not converted again.
"""

from abshape.envs.minigrid.index import MiniGridIndex, MiniGridState
from abshape.envs.minigrid.layout import (
    ACTION_NAMES,
    CARRIED,
    DOOR_STATES,
    END_KINDS,
    ENDED_FAILURE,
    ENDED_GOAL,
    GONE,
    INSIDE,
    MOVABLE_TYPES,
    N_ACTIONS,
    STATIC_TYPES,
)
from abshape.envs.minigrid.search import (
    BYTES_PER_STATE,
    DEFAULT_MAX_STATES,
    MiniGridModel,
    SearchProgress,
    default_max_states,
    memory_estimate,
    minigrid_model,
)
from abshape.envs.minigrid.wrappers import MiniGridIndexEnv, PinnedLayout, minigrid_layout_env

__all__ = [
    "ACTION_NAMES",
    "BYTES_PER_STATE",
    "CARRIED",
    "DEFAULT_MAX_STATES",
    "DOOR_STATES",
    "ENDED_FAILURE",
    "ENDED_GOAL",
    "END_KINDS",
    "GONE",
    "INSIDE",
    "MOVABLE_TYPES",
    "N_ACTIONS",
    "STATIC_TYPES",
    "MiniGridIndex",
    "MiniGridIndexEnv",
    "MiniGridModel",
    "MiniGridState",
    "PinnedLayout",
    "SearchProgress",
    "default_max_states",
    "memory_estimate",
    "minigrid_layout_env",
    "minigrid_model",
]
