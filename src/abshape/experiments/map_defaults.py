"""Settings derived from the map for ``abshape train --map FILE`` (issue 21, item 2).

The settings that work from 4 to 400 rooms are those of ``abshape reproduce scaling``
(:class:`~abshape.experiments.scaling.ScalingSettings`, whose module docstring tells how each
was measured). ``train --map FILE`` without a preset or config takes them from there, as one
definition, applied to the user's map:

- **ground**: γ ``ground_gamma`` (0.99), failure 0.05, learning rate ``alpha_start →
  alpha_end`` (0.2 → 0.02), budget :meth:`~ScalingSettings.ground_steps` of the map's rooms
  (``max(800k, 10k · rooms)``: the cap of ``--steps auto``,
  :mod:`abshape.experiments.converge`), time limit the map's ``time_limit:`` header, else
  ``max(100, 3 · moves from the start to the goal)`` (the rule of ``maps generate``), exact
  evaluations :meth:`~ScalingSettings.n_evals` times per run;
- **abstraction** (without ``--levels``): the map's regions when they are at least as many as
  the rooms found from its walls (:func:`abshape.abstraction.find_rooms`), else those rooms
  (a generated map of more than 93 rooms names only a few regions, which carry no direction);
- **actions** of every abstract level: "go to block j" up to :data:`NEIGHBOUR_BLOCKS` blocks,
  neighbour moves ("go to the k-th neighbouring block") above (a level of B blocks has B
  actions, most of which stay put; at 400 rooms the scaling experiment's learnt blocks levels
  reached the optimum in 4/10 runs, the neighbour ones in 9/10);
- **abstract budgets and time limits**: :meth:`~ScalingSettings.abstract_steps` (``max(50k,
  40 · S · A)`` for "go to" actions, ``max(50k, 200 · S · A)`` for neighbour moves) and
  :meth:`~ScalingSettings.abstract_time_limit` (``max(30, hops · max(3, A // 2))``), the
  paper's learner otherwise (Q-learning at the top, α 0.1 → 0.01, γ 0.9, failure 0.1).

A preset or config named explicitly keeps its own settings.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from abshape.core import AbshapeError
from abshape.experiments.scaling import DOMAIN, DOMAIN_NB, ScalingSettings

if TYPE_CHECKING:
    from abshape.abstraction import MapAbstraction
    from abshape.envs.maps import GridMap
    from abshape.experiments.experiment_config import ExperimentConfig

SETTINGS = ScalingSettings()
"""The scaling experiment's settings: the one definition the map's defaults come from."""

NEIGHBOUR_BLOCKS = 16
"""An abstract level of more blocks than this gets neighbour moves instead of "go to" actions."""


def block_actions(blocks: int) -> str:
    """The actions of an abstract level of ``blocks`` blocks (module docstring).

    Example:
        >>> block_actions(8), block_actions(64)
        ('blocks', 'neighbours')
    """
    return "blocks" if int(blocks) <= NEIGHBOUR_BLOCKS else "neighbours"


def ground_time_limit(grid: GridMap) -> int:
    """The ground's time limit: the map's header, else ``max(100, 3 · start-goal moves)``.

    100 where no goal can be reached (the callers refuse such a map).

    Example:
        >>> from abshape.envs.maps import load_map
        >>> ground_time_limit(load_map("rooms8"))     # no header: max(100, 3 x 26)
        100
    """
    from abshape.envs.maps import DEFAULT_TIME_LIMIT, goal_distance

    if grid.time_limit is not None:
        return int(grid.time_limit)
    d = goal_distance(grid)
    if d == float("inf"):  # no goal to reach: the callers say so
        return DEFAULT_TIME_LIMIT
    return max(DEFAULT_TIME_LIMIT, SETTINGS.hops_factor * int(d))


@dataclass(frozen=True)
class MapDefaults:
    """The settings ``train --map FILE`` derives from the map (module docstring).

    Attributes:
        rooms: blocks of the room level.
        abstraction: ``"regions"`` (the map's) or ``"rooms"`` (found from the walls).
        reason: why, in words.
        domain: the task domain that builds the levels (``gridworld`` for regions,
            ``auto-rooms`` / ``auto-rooms-nb`` for rooms from the walls).
        actions: the room level's actions, ``"blocks"`` or ``"neighbours"``.
        hops: moves from the start's room to the goal's.
        time_limit: the ground's.
        ground_steps: the ground's budget (the cap of ``--steps auto``).
        abstract_steps: the room level's budget.
        abstract_time_limit: the room level's time limit.
        evals: exact evaluations per ground run.
    """

    rooms: int
    abstraction: str
    reason: str
    domain: str
    actions: str
    hops: int
    time_limit: int
    ground_steps: int
    abstract_steps: int
    abstract_time_limit: int
    evals: int

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return dict(self.__dict__)


def room_abstraction(grid: GridMap) -> tuple[MapAbstraction, str]:
    """The room level of ``train --map FILE``: the map's regions or its rooms, and why."""
    from abshape.abstraction import find_rooms, map_abstraction

    found = int(find_rooms(grid).max()) + 1
    if grid.n_regions >= found:
        return (map_abstraction(grid, levels=1, rooms="regions"),
                f"the map's {grid.n_regions} regions (at least the {found} rooms its walls make)")
    return (map_abstraction(grid, levels=1, rooms="auto"),
            f"the {found} rooms found from the walls (the map names only {grid.n_regions} "
            "regions)")


def map_defaults(grid: GridMap) -> MapDefaults:
    """The settings derived from ``grid`` (module docstring).

    Example:
        >>> from abshape.envs.maps import load_map
        >>> d = map_defaults(load_map("rooms8"))
        >>> d.abstraction, d.domain, d.actions, d.ground_steps, d.abstract_steps
        ('regions', 'gridworld', 'blocks', 800000, 50000)
    """
    a, reason = room_abstraction(grid)
    hops = a.hops(0)
    if hops is None:
        raise AbshapeError(f"map {grid.name!r}: no goal room can be reached from the start's "
                           "room; check the map's doors and goal")
    blocks = a.n_blocks(0)
    actions = block_actions(blocks)
    n_actions = a.n_actions(0, actions)  # type: ignore[arg-type]
    if a.rooms == "regions" and actions == "blocks":
        domain = "gridworld"
    else:
        domain = DOMAIN if actions == "blocks" else DOMAIN_NB
    return MapDefaults(
        rooms=blocks, abstraction="regions" if a.rooms == "regions" else "rooms",
        reason=reason, domain=domain, actions=actions,
        hops=int(hops), time_limit=ground_time_limit(grid),
        ground_steps=SETTINGS.ground_steps(blocks),
        abstract_steps=SETTINGS.abstract_steps(blocks,
                                               n_actions if actions == "neighbours" else None),
        abstract_time_limit=SETTINGS.abstract_time_limit(hops, n_actions),
        evals=SETTINGS.n_evals(grid.n_cells))


def level_defaults(a: MapAbstraction, k: int) -> tuple[str, int, int]:
    """``--levels``: abstraction level k's actions, budget and time limit (module docstring).

    The actions are one kind for every level (:func:`abshape.hierarchy.auto.abstraction_levels`
    takes one): neighbour moves when the rooms exceed :data:`NEIGHBOUR_BLOCKS`.
    """
    actions = block_actions(a.n_blocks(0))
    n_actions = a.n_actions(k, actions)  # type: ignore[arg-type]
    hops = a.hops(k) or 1
    steps = SETTINGS.abstract_steps(a.n_blocks(k),
                                    n_actions if actions == "neighbours" else None)
    return actions, steps, SETTINGS.abstract_time_limit(hops, n_actions)


def with_map_defaults(config: ExperimentConfig, curve: str, defaults: MapDefaults,
                      levels: bool = False) -> ExperimentConfig:
    """``config`` (narrowed to ``curve``, its map already set) with the map's defaults.

    ``levels``: the automatic hierarchy replaces the room level (its domain stays the
    config's; the levels' own settings come from :func:`level_defaults`).
    """
    from abshape.experiments.experiment_config import from_dict

    s = SETTINGS
    d = config.to_dict()
    d["ground"] = {"fail_prob": s.ground_fail_prob, "gamma": s.ground_gamma,
                   "time_limit": defaults.time_limit}
    d["abstract"] = {"fail_prob": s.abstract_fail_prob, "gamma": s.abstract_gamma,
                     "time_limit": defaults.abstract_time_limit}
    d["abstract_agent"] = {**d["abstract_agent"], "total_steps": defaults.abstract_steps,
                           "eval_every": max(1, defaults.abstract_steps // s.abstract_evals)}
    d["defaults"] = {**d["defaults"], "total_steps": defaults.ground_steps,
                     "alpha_start": s.alpha_start, "alpha_end": s.alpha_end,
                     "eval_every": max(1, defaults.ground_steps // defaults.evals)}
    for c in d["curves"].values():
        for key in ("total_steps", "alpha_start", "alpha_end", "eval_every"):
            c["agent"].pop(key, None)
    if not levels:
        d["domain"] = defaults.domain
    return from_dict(d, config.source)
