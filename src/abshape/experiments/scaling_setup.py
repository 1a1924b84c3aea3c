"""``abshape reproduce scaling``'s set-up: curves, budgets, domains, maps and tasks.

The settings (:class:`ScalingSettings`), the ``auto-rooms`` and ``auto-rooms-nb`` domains
registered here, the facts of each generated map (:func:`map_facts`), and one
:class:`ScalingTask` per run with its :class:`~abshape.experiments.tasks.TaskSpec`
(:func:`size_tasks`), executed by the ``"scaling"`` task kind (:func:`execute`). The experiment
itself is :mod:`abshape.experiments.scaling`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from abshape.core import AbshapeError
from abshape.experiments.domains import Domain, get_domain, grid_of, register_domain
from abshape.experiments.experiment_config import LevelSpec
from abshape.experiments.tasks import MiddleTaskLevel, ShapingTaskSpec, TaskSpec

if TYPE_CHECKING:

    from abshape.abstraction import MapAbstraction
    from abshape.agents.config import TabularConfig
    from abshape.envs.maps import GridMap
    from abshape.envs.rooms import BlockActions
    from abshape.experiments.experiment_config import ExperimentConfig
    from abshape.hierarchy import Level
    from abshape.mdp import TabularMDP

FIGURE = "scaling"
"""The experiment's name and output folder."""

DOMAIN = "auto-rooms"
"""The domain of the experiment's tasks (registered below)."""

DOMAIN_NB = "auto-rooms-nb"
"""The domain of the ``auto_nb`` curve: ``auto-rooms`` with neighbour actions at every abstract
level (registered below)."""

DOOR_MODES = ("middle", "random")


@dataclass(frozen=True)
class CurveInfo:
    """One curve: its key, legend label and colour."""

    name: str
    label: str
    color: str
    marker: str


CURVES = (
    CurveInfo("q_learning", "Q-learning", "tab:blue", "o"),
    CurveInfo("two_level", "two levels, rooms learnt (the paper's)", "tab:orange", "s"),
    CurveInfo("two_level_exact", "two levels, rooms solved exactly", "tab:green", "^"),
    CurveInfo("auto", "automatic hierarchy (learnt)", "tab:red", "D"),
    CurveInfo("auto_nb", "automatic hierarchy, neighbour moves (learnt)", "tab:purple", "v"),
)
CURVE_NAMES = tuple(c.name for c in CURVES)


@dataclass(frozen=True)
class ScalingSettings:
    """Every setting and budget of the experiment (the defaults are ``abshape reproduce scaling``).

    Attributes:
        sides: map sides n (n x n rooms), increasing; 20 gives 400 rooms, 33k cells.
        door_modes: ``"middle"`` (regular) and/or ``"random"``.
        room_size: cells per room side.
        extra_doors: random maps: the fraction of non-tree walls that also get a door.
        runs: seeds per size and curve.
        seed: run i uses seed ``seed + i`` (random maps: also the map's seed).
        ground_fail_prob: the ground's failure probability (a uniform random action instead).
        ground_gamma: the ground's discount.
        abstract_fail_prob: every abstract level's failure probability (stay instead).
        abstract_gamma: every abstract level's discount.
        abstract_min_time_limit: an abstract level of A actions (B "go to" actions for B
            blocks; ``auto_nb``: its most neighbours of a block) has the time limit
            ``max(this, hops * max(hops_factor, A // actions_per_move))`` (hops: start block
            to goal block): an episode must leave room to try about half of the actions in
            each block on the way (module docstring).
        hops_factor: see above; the ground's limit is ``max(100, hops_factor * distance)``
            (the rule of ``abshape maps generate --time-limit auto``).
        actions_per_move: see above.
        ground_min_steps: the ground budget is ``max(ground_min_steps, ground_steps_per_room *
            rooms)``.
        ground_steps_per_room: see above.
        abstract_min_steps: a learnt abstract level of S states and A actions gets
            ``max(abstract_min_steps, abstract_steps_per_pair * S * A)`` steps.
        abstract_steps_per_pair: see above.
        neighbour_steps_per_pair: ``auto_nb``'s levels (neighbour moves, A the most
            neighbours of a block): ``max(abstract_min_steps, this * S * A)`` steps. Its pairs
            all move (none of the B - degree pairs per block that stay), so each needs more
            tries than the blocks levels' 40 (module docstring).
        alpha_start: the ground learners' learning rate at the start (linear decay).
        alpha_end: and at the end.
        abstract_evals: evaluations per abstract level run.
        evals: exact evaluations per ground run up to ``large_cells`` cells.
        evals_large: above ``large_cells`` cells (each costs about S·T).
        large_cells: see above.
        stop_after: a curve is not run any more after failing at this many consecutive sizes.
        claim_factor: "within a small factor": the automatic hierarchy's median steps to the
            optimum at most this many times the exact-top two-level curve's.
    """

    sides: tuple[int, ...] = (2, 3, 4, 6, 8, 11, 20)
    door_modes: tuple[str, ...] = DOOR_MODES
    room_size: int = 9
    extra_doors: float = 0.1
    runs: int = 10
    seed: int = 0
    ground_fail_prob: float = 0.05
    ground_gamma: float = 0.99
    abstract_fail_prob: float = 0.1
    abstract_gamma: float = 0.9
    abstract_min_time_limit: int = 30
    hops_factor: int = 3
    actions_per_move: int = 2
    ground_min_steps: int = 800_000
    ground_steps_per_room: int = 10_000
    abstract_min_steps: int = 50_000
    abstract_steps_per_pair: int = 40
    neighbour_steps_per_pair: int = 200
    alpha_start: float = 0.2
    alpha_end: float = 0.02
    abstract_evals: int = 5
    evals: int = 40
    evals_large: int = 10
    large_cells: int = 6_000
    stop_after: int = 2
    claim_factor: float = 3.0

    def __post_init__(self) -> None:
        sides = list(self.sides)
        if not sides or any(not isinstance(s, int) or s < 2 for s in sides):
            raise AbshapeError(f"sides is {self.sides}; give map sides >= 2 (n x n rooms)")
        if sides != sorted(set(sides)):
            raise AbshapeError(f"sides is {self.sides}; list each side once, increasing")
        if not self.door_modes or any(d not in DOOR_MODES for d in self.door_modes):
            raise AbshapeError(f"door_modes is {self.door_modes}; use some of {DOOR_MODES}")
        for name in ("runs", "evals", "evals_large", "stop_after", "ground_min_steps",
                     "abstract_min_steps", "room_size", "abstract_evals", "actions_per_move",
                     "hops_factor", "neighbour_steps_per_pair"):
            if int(getattr(self, name)) < 1:
                raise AbshapeError(f"{name} is {getattr(self, name)}; it must be >= 1")
        if self.room_size < 3:
            raise AbshapeError(f"room_size is {self.room_size}; rooms need at least 3x3 cells")
        if self.seed < 0:
            raise AbshapeError(f"seed is {self.seed}; give a non-negative integer")

    def ground_steps(self, rooms: int) -> int:
        """The ground budget of a map with ``rooms`` rooms.

        Example:
            >>> s = ScalingSettings()
            >>> s.ground_steps(4), s.ground_steps(400)
            (800000, 4000000)
        """
        return max(self.ground_min_steps, self.ground_steps_per_room * rooms)

    def abstract_steps(self, blocks: int, actions: int | None = None) -> int:
        """The budget of a learnt abstract level of ``blocks`` blocks and ``actions`` actions.

        Args:
            blocks: its states.
            actions: None: one "go to block j" action per block, ``abstract_steps_per_pair``
                steps per pair; else the neighbour moves' actions, ``neighbour_steps_per_pair``.

        Example:
            >>> ScalingSettings().abstract_steps(8), ScalingSettings().abstract_steps(400)
            (50000, 6400000)
            >>> ScalingSettings().abstract_steps(400, 4)       # neighbour moves: 200 x 400 x 4
            320000
        """
        if actions is None:
            return max(self.abstract_min_steps, self.abstract_steps_per_pair * blocks * blocks)
        return max(self.abstract_min_steps, self.neighbour_steps_per_pair * blocks * actions)

    def abstract_time_limit(self, hops: int, actions: int) -> int:
        """The time limit of an abstract level of ``actions`` actions, ``hops`` from its goal.

        ``max(abstract_min_time_limit, hops * max(hops_factor, actions // actions_per_move))``:
        room to try about half of the actions in each block on the way.

        Example:
            >>> s = ScalingSettings()
            >>> s.abstract_time_limit(2, 4), s.abstract_time_limit(18, 400)
            (30, 3600)
        """
        per_hop = max(self.hops_factor, int(actions) // self.actions_per_move)
        return max(self.abstract_min_time_limit, int(hops) * per_hop)

    def n_evals(self, cells: int) -> int:
        """Exact evaluations of a ground run on a map of ``cells`` cells."""
        return self.evals if cells <= self.large_cells else self.evals_large

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (lists for tuples)."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}


# ---------------------------------------------------------------------- the domain
@lru_cache(maxsize=8)
def _ground(text: str, name: str, fail_prob: float, gamma: float) -> TabularMDP:
    from abshape.envs.grid import grid_mdp

    return grid_mdp(grid_of(text, name), fail_prob=fail_prob, gamma=gamma)


@lru_cache(maxsize=48)
def _abstraction(text: str, name: str, levels: int | str) -> MapAbstraction:
    """The map's automatic abstraction (``levels`` abstract levels, or ``"auto"``)."""
    from abshape.abstraction import map_abstraction

    return map_abstraction(grid_of(text, name), levels=levels)


def _domain_ground(spec: TaskSpec) -> TabularMDP:
    g = spec.ground
    return _ground(spec.map_text, spec.map_name, float(g.fail_prob), float(g.gamma))


def _domain_levels(spec: TaskSpec, actions: BlockActions = "blocks") -> list[Level]:
    """The levels of an ``auto-rooms`` task, from the top, the ground last.

    No shaping: the cells alone. No middle levels: the automatically found rooms above the
    cells. Middle levels: each one's ``block`` is its level in the map's automatic abstraction
    (0: the rooms, 1: the first groups, ...), listed from the top; the top (``shaping``'s own
    level and learner) is the level above the first of them. ``actions``: every abstract
    level's, ``"blocks"`` (``auto-rooms``) or ``"neighbours"`` (``auto-rooms-nb``).
    """
    from abshape.hierarchy import Level
    from abshape.hierarchy.auto import abstraction_levels

    ground = _domain_ground(spec)
    shaping = spec.shaping
    if shaping is None:
        return [Level("grid", ground, spec.agent)]
    n = len(shaping.middle) + 1
    expected = list(range(n - 2, -1, -1))
    if [m.block for m in shaping.middle] != expected:
        raise AbshapeError(f"an {DOMAIN} task with {n} abstract levels lists its middle levels "
                           f"by abstraction level from the top, {expected}; got "
                           f"{[m.block for m in shaping.middle]}")
    a = shaping.abstract
    for m in shaping.middle:
        if (m.level.fail_prob, m.level.gamma) != (a.fail_prob, a.gamma):
            raise AbshapeError(f"an {DOMAIN} task's abstract levels share one failure "
                               "probability and discount; give every middle level the "
                               "abstract level's")
    abstraction = _abstraction(spec.map_text, spec.map_name, n)
    configs = [shaping.agent, *(m.agent for m in shaping.middle)]
    levels = abstraction_levels(abstraction, ground, spec.agent, configs,
                                fail_prob=float(a.fail_prob), gamma=float(a.gamma),
                                potential_source="passive", actions=actions)
    if shaping.potential_source == "exact":  # only the ground's potential is exact
        levels[-1] = dataclasses.replace(levels[-1], potential_source="exact")
    return levels


def _domain_check(config: ExperimentConfig) -> None:
    for key, edges in config.abstractions.items():
        if edges:
            raise AbshapeError(f"{config.name}: abstractions.{key}: the {DOMAIN} domain finds "
                               "the rooms from the walls, which have no names for extra edges; "
                               "give an empty list")
    if config.middle:
        raise AbshapeError(f"{config.name}: middle: the {DOMAIN} domain builds its coarser "
                           "levels itself (abshape reproduce scaling); remove the key")


def _domain_levels_nb(spec: TaskSpec) -> list[Level]:
    """The levels of an ``auto-rooms-nb`` task: ``auto-rooms``' with neighbour actions."""
    return _domain_levels(spec, "neighbours")


AUTO_ROOMS = register_domain(Domain(
    name=DOMAIN,
    description="a grid map's cells, shaped from its rooms found from the walls (and, with "
                "middle levels, the map's automatic coarser levels)",
    ground=_domain_ground, levels=_domain_levels, check_config=_domain_check))

AUTO_ROOMS_NB = register_domain(Domain(
    name=DOMAIN_NB,
    description="auto-rooms with neighbour moves: every abstract level's action k is 'go to "
                "the k-th neighbouring block' (the same V*, fewer actions)",
    ground=_domain_ground, levels=_domain_levels_nb, check_config=_domain_check))


# ---------------------------------------------------------------------- maps and tasks
@dataclass(frozen=True)
class MapFacts:
    """One generated map of the experiment.

    Attributes:
        grid: the map.
        text: its text (what task specs hold).
        rooms: rooms found (n²).
        cells: free cells.
        time_limit: the ground's time limit.
        optimum: the optimal policy's expected episode length E[min(τ, T)].
        blocks: blocks per level of the automatic hierarchy, the rooms first.
        hops: per level, moves from the start's block to the goal's.
        neighbour_actions: per level, its actions with neighbour moves (the most neighbours
            of a non-goal block, :meth:`abshape.abstraction.MapAbstraction.n_actions`).
    """

    grid: GridMap
    text: str
    rooms: int
    cells: int
    time_limit: int
    optimum: float
    blocks: tuple[int, ...]
    hops: tuple[int, ...]
    neighbour_actions: tuple[int, ...]


@lru_cache(maxsize=32)
def map_facts(side: int, doors: str, map_seed: int, room_size: int, extra_doors: float,
              fail_prob: float, gamma: float, hops_factor: int) -> MapFacts:
    """Generate a map and measure what its tasks need (cached per process)."""
    from abshape.envs.generate import generate_rooms_map
    from abshape.envs.maps import DEFAULT_TIME_LIMIT, goal_distance
    from abshape.experiments.metrics import optimal_expected_length

    grid = generate_rooms_map(side, side, room_size, doors,  # type: ignore[arg-type]
                              seed=map_seed, extra_doors=extra_doors)
    text = grid.to_text()
    limit = max(DEFAULT_TIME_LIMIT, hops_factor * int(goal_distance(grid)))
    a = _abstraction(text, grid.name, "auto")
    hops = []
    for k in range(a.n_levels):
        h = a.hops(k)
        if h is None:  # generated maps are connected; kept as a guard
            raise AbshapeError(f"map {grid.name}: no goal block reachable at level {k}")
        hops.append(h)
    ground = _ground(text, grid.name, fail_prob, gamma)
    return MapFacts(grid, text, a.n_blocks(0), grid.n_cells, limit,
                    optimal_expected_length(ground, limit), a.blocks, tuple(hops),
                    tuple(a.n_actions(k, "neighbours") for k in range(a.n_levels)))


@dataclass(frozen=True)
class ScalingTask:
    """One run: a door mode, a size, a curve, a seed, and its spec.

    Attributes:
        doors: ``"middle"`` or ``"random"``.
        side: the map side n.
        curve: one of :data:`CURVE_NAMES`.
        index: the run's index (its file ``seed-INDEX.npz``).
        seed: the run's seed.
        facts: the map's facts.
        spec: the typed spec; its SHA-256 (``key``) is what resume compares.
        key: ``spec.key()``.
    """

    doors: str
    side: int
    curve: str
    index: int
    seed: int
    facts: MapFacts = field(repr=False)
    spec: TaskSpec = field(repr=False)
    key: str

    def relpath(self) -> Path:
        """``runs/DOORS/rooms-NNNN/CURVE/seed-IIII.npz``."""
        return (Path("runs") / self.doors / f"rooms-{self.side * self.side:04d}" / self.curve
                / f"seed-{self.index:04d}.npz")


def _learner(algorithm: str, steps: int, time_limit: int, alpha: tuple[float, float],
             epsilon_start: float, evals: int, eval_floor: int) -> TabularConfig:
    from abshape.agents.config import TabularConfig

    return TabularConfig(algorithm, total_steps=steps, time_limit=time_limit,  # type: ignore[arg-type]
                         alpha_start=alpha[0], alpha_end=alpha[1], epsilon_start=epsilon_start,
                         epsilon_end=0.0, eval_every=max(eval_floor, steps // evals),
                         eval_episodes=10)


def make_spec(settings: ScalingSettings, facts: MapFacts, curve: str, seed: int) -> TaskSpec:
    """The spec of one run of ``curve`` on the map of ``facts``.

    The ground learner: Q-learning (ε 1 → 0) unshaped, active-passive (ε 0.5 → 0, the paper's
    shaped learner) otherwise, both with ``alpha_start → alpha_end``. The abstract levels: the
    paper's (α 0.1 → 0.01, 10 "go to" failures in 100, γ 0.9), Q-learning at the top with
    ε 1 → 0, active-passive with ε 0.5 → 0 below it (its passive table is the next potential);
    their budgets and time limits count their own actions (``auto_nb``: neighbour moves).
    """
    s = settings
    if curve not in CURVE_NAMES:
        raise AbshapeError(f"unknown curve {curve!r}; use one of {', '.join(CURVE_NAMES)}")
    steps = s.ground_steps(facts.rooms)
    alpha = (s.alpha_start, s.alpha_end)
    evals = s.n_evals(facts.cells)
    ground = LevelSpec(s.ground_fail_prob, s.ground_gamma, facts.time_limit)
    if curve == "q_learning":
        agent = _learner("q_learning", steps, facts.time_limit, alpha, 1.0, evals, 1)
        return TaskSpec(facts.grid.name, facts.text, ground, agent, seed, None, domain=DOMAIN)
    agent = _learner("active_passive", steps, facts.time_limit, alpha, 0.5, evals, 1)

    neighbours = curve == "auto_nb"

    def n_actions(k: int) -> int:
        return facts.neighbour_actions[k] if neighbours else facts.blocks[k]

    def level(k: int) -> tuple[LevelSpec, int]:
        limit = s.abstract_time_limit(facts.hops[k], n_actions(k))
        return LevelSpec(s.abstract_fail_prob, s.abstract_gamma, limit), limit

    def learner(k: int, algorithm: str, epsilon: float, used: bool = True) -> TabularConfig:
        n_steps = (s.abstract_steps(facts.blocks[k], n_actions(k) if neighbours else None)
                   if used else s.abstract_min_steps)
        return _learner(algorithm, n_steps, level(k)[1], (0.1, 0.01), epsilon,
                        s.abstract_evals, 1)

    if curve in ("two_level", "two_level_exact"):
        exact = curve == "two_level_exact"
        shaping = ShapingTaskSpec(level(0)[0], (), learner(0, "q_learning", 1.0, not exact),
                                  "exact" if exact else "passive")
    else:
        top = len(facts.blocks) - 1
        middle = tuple(MiddleTaskLevel(k, level(k)[0], learner(k, "active_passive", 0.5),
                                       "passive") for k in range(top - 1, -1, -1))
        shaping = ShapingTaskSpec(level(top)[0], (), learner(top, "q_learning", 1.0), "passive",
                                  middle)
    return TaskSpec(facts.grid.name, facts.text, ground, agent, seed, shaping,
                    domain=DOMAIN_NB if neighbours else DOMAIN)


def size_tasks(settings: ScalingSettings, doors: str, side: int, curves: Sequence[str],
               runs: int) -> list[ScalingTask]:
    """The runs of ``curves`` at one size, grouped by map (run i: seed ``seed + i``)."""
    s = settings
    tasks = []
    for i in range(runs):
        seed = s.seed + i
        facts = map_facts(side, doors, seed if doors == "random" else 0, s.room_size,
                          s.extra_doors, s.ground_fail_prob, s.ground_gamma, s.hops_factor)
        for c in curves:
            spec = make_spec(s, facts, c, seed)
            tasks.append(ScalingTask(doors, side, c, i, seed, facts, spec, spec.key()))
    return tasks


# ---------------------------------------------------------------------- one run
def execute(spec: TaskSpec) -> dict[str, np.ndarray]:
    """Train one run top-down; its run file's arrays plus the wall time of every level.

    Beyond :func:`abshape.experiments.tasks.run_arrays`: ``level_names`` and ``level_wall_s``
    (from the top), ``level_final_success`` (each level's last greedy rollouts reaching the
    goal), ``setup_s`` (building the levels: the map's models are cached per process, so it is
    paid by the first run on a map) and ``run_wall_s`` (setup plus every level).
    """
    from abshape.experiments.tasks import run_arrays
    from abshape.hierarchy import train_hierarchy

    start = time.perf_counter()
    levels = get_domain(spec.domain).levels(spec)
    setup = time.perf_counter() - start
    result = train_hierarchy(levels, [spec.seed], workers=1)
    potential = result.potentials[-1]
    pot = None if potential is None else np.asarray(potential[0], dtype=np.float64)
    arrays = run_arrays(result.ground[0], pot)
    arrays["level_names"] = np.array([lv.name for lv in levels])
    arrays["level_wall_s"] = np.array([r[0].wall_s for r in result.runs], dtype=np.float64)
    arrays["level_final_success"] = np.array(
        [float(r[0].eval_success[-1]) if r[0].eval_success.size else math.nan
         for r in result.runs], dtype=np.float64)
    arrays["setup_s"] = np.array(setup, dtype=np.float64)
    arrays["run_wall_s"] = np.array(time.perf_counter() - start, dtype=np.float64)
    return arrays


