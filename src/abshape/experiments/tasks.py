"""Sweep tasks: one (figure, curve, seed) run, described by self-contained JSON.

A task's ``spec`` holds everything its result depends on: the map text itself (not a path, so a
Ray worker on another machine needs no files), every level's MDP settings (ground, rooms, and the
middle block levels if the curve has some), the extra edges of the abstraction, every learner
(full :class:`~abshape.agents.config.TabularConfig` dicts) and the seed. Its SHA-256 is the
task's ``key``, which the run file records: a sweep resumed into the same folder recognises a
finished run by its file *and* its key, so an edited config is never silently mixed with old
runs.

:func:`execute_spec` is the single worker function that every backend calls (the local pool and
Ray alike), so backends cannot differ in what they compute.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal, cast

import numpy as np

from abshape.core import AbshapeError, FloatArray
from abshape.experiments.domains import DEFAULT_DOMAIN, get_domain
from abshape.experiments.experiment_config import ExperimentConfig, LevelSpec, config_hash
from abshape.experiments.protocol import RunTask, TaskOutput, register_task_kind
from abshape.experiments.protocol import run_relpath as run_relpath  # its documented home
from abshape.history import SPEC_VERSION, without_later_defaults

if TYPE_CHECKING:
    from abshape.agents.config import TabularConfig
    from abshape.agents.dqn.results import DQNRunResult
    from abshape.agents.results import RunResult
    from abshape.mdp import TabularMDP

PotentialSource = Literal["passive", "exact"]
"""Where a level's potential comes from
(:data:`abshape.experiments.experiment_config.POTENTIAL_SOURCES`)."""

@dataclass(frozen=True)
class MiddleTaskLevel:
    """One middle (block) level of a task: its tiles, MDP settings, learner and potential source.

    Attributes:
        block: the tile size.
        level: the level's MDP settings.
        agent: its learner (the time limit is the level's).
        potential_source: ``"passive"`` or ``"exact"`` (where its potential comes from).
    """

    block: int
    level: LevelSpec
    agent: TabularConfig
    potential_source: PotentialSource

    def to_dict(self) -> dict[str, Any]:
        """The spec's JSON object of this level."""
        return {"block": self.block, **self.level.to_dict(), "agent": self.agent.to_dict(),
                "potential_source": self.potential_source}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MiddleTaskLevel:
        """Read back :meth:`to_dict`."""
        from abshape.agents.config import TabularConfig

        level = {k: d[k] for k in ("fail_prob", "gamma", "time_limit")}
        return cls(int(d["block"]), LevelSpec.from_dict(level, "task spec middle level"),
                   TabularConfig.from_dict(dict(d["agent"])),
                   _source(d["potential_source"]))


@dataclass(frozen=True)
class ShapingTaskSpec:
    """The levels above the ground of a shaped task.

    Attributes:
        abstract: the room level's MDP settings.
        extra_edges: the abstraction's extra edges (``"p-G"``...).
        agent: the room level's learner.
        potential_source: where the ground's potential comes from (``"passive"``/``"exact"``).
        middle: the middle levels, from the top (empty for two-level curves).
    """

    abstract: LevelSpec
    extra_edges: tuple[str, ...]
    agent: TabularConfig
    potential_source: PotentialSource
    middle: tuple[MiddleTaskLevel, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The spec's ``shaping`` object.

        ``middle`` only when there are middle levels, so that the specs of two-level curves keep
        their keys (:data:`abshape.history.LATER_KEYS`).
        """
        out: dict[str, Any] = {"abstract": self.abstract.to_dict(),
                               "extra_edges": list(self.extra_edges),
                               "agent": self.agent.to_dict(),
                               "potential_source": self.potential_source,
                               "middle": [m.to_dict() for m in self.middle]}
        return without_later_defaults("ShapingTaskSpec", out)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ShapingTaskSpec:
        """Read back :meth:`to_dict`."""
        from abshape.agents.config import TabularConfig

        return cls(LevelSpec.from_dict(d["abstract"], "task spec shaping.abstract"),
                   tuple(d["extra_edges"]), TabularConfig.from_dict(dict(d["agent"])),
                   _source(d["potential_source"]),
                   tuple(MiddleTaskLevel.from_dict(m) for m in d.get("middle", ())))


@dataclass(frozen=True)
class TaskSpec:
    """Everything one run depends on, typed.

    It serialises to the canonical JSON whose SHA-256 is the task's key (:meth:`to_json`,
    :meth:`key`): a public contract, the keys of saved runs.

    Attributes:
        map_name: the map's name.
        map_text: the map itself (text, so that a worker elsewhere needs no file).
        ground: the ground level's MDP settings.
        agent: the ground level's learner.
        seed: the run's seed.
        shaping: the levels above, or None for an unshaped curve.
        version: :data:`SPEC_VERSION`.
        domain: the registered domain that builds the levels
            (:mod:`abshape.experiments.domains`); recorded only when not ``gridworld``.
        seed_level: an unshaped run trains with the seed of hierarchy level ``seed_level``
            (:func:`abshape.hierarchy.derive_seed`) instead of level 0, so that its run i is
            paired with the ground level of a shaped curve's run i (fig6-grid's baselines:
            1); recorded only when not 0.
    """

    map_name: str
    map_text: str
    ground: LevelSpec
    agent: TabularConfig
    seed: int
    shaping: ShapingTaskSpec | None = None
    version: int = SPEC_VERSION
    domain: str = "gridworld"
    seed_level: int = 0

    def __post_init__(self) -> None:
        if self.seed_level and self.shaping is not None:
            raise AbshapeError("seed_level pairs an unshaped run with a shaped curve's ground; "
                               "a shaped spec takes its levels' seeds from the hierarchy")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: the same keys as ever.

        ``domain`` only when not ``gridworld``, ``seed_level`` only when not 0
        (:data:`abshape.history.LATER_KEYS`).
        """
        return without_later_defaults("TaskSpec", {
            "version": self.version, "map": {"name": self.map_name, "text": self.map_text},
            "ground": self.ground.to_dict(), "agent": self.agent.to_dict(),
            "seed": int(self.seed),
            "shaping": None if self.shaping is None else self.shaping.to_dict(),
            "domain": self.domain, "seed_level": int(self.seed_level)})

    def to_json(self) -> str:
        """The canonical JSON (sorted keys, no spaces): what the run file records."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def key(self) -> str:
        """SHA-256 of the canonical JSON: the task's key."""
        return config_hash(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskSpec:
        """Read back :meth:`to_dict`.

        Raises:
            AbshapeError: for a spec of another :data:`SPEC_VERSION`.
        """
        from abshape.agents.config import TabularConfig

        if d.get("version") != SPEC_VERSION:
            raise AbshapeError(f"task spec version {d.get('version')}, expected {SPEC_VERSION}")
        shaping = d.get("shaping")
        return cls(str(d["map"]["name"]), str(d["map"]["text"]),
                   LevelSpec.from_dict(d["ground"], "task spec ground"),
                   TabularConfig.from_dict(dict(d["agent"])), int(d["seed"]),
                   None if shaping is None else ShapingTaskSpec.from_dict(shaping),
                   int(d["version"]), str(d.get("domain", DEFAULT_DOMAIN)),
                   int(d.get("seed_level", 0)))

    @classmethod
    def from_json(cls, text: str) -> TaskSpec:
        """Read back :meth:`to_json`."""
        return cls.from_dict(json.loads(text))

    @property
    def total_steps(self) -> int:
        """Env steps of all the task's levels."""
        steps = self.agent.total_steps
        if self.shaping is not None:
            steps += self.shaping.agent.total_steps
            steps += sum(m.agent.total_steps for m in self.shaping.middle)
        return int(steps)

    def level_names(self) -> list[str]:
        """The levels it trains, from the top (:func:`level_names`)."""
        if self.shaping is None:
            return ["grid"]
        return ["rooms", *(f"blocks{m.block}" for m in self.shaping.middle), "grid"]


@dataclass(frozen=True)
class RobotTaskSpec:
    """Everything one Dueling DQN run of fig6 depends on: the deep curves' task spec.

    Like :class:`TaskSpec` it serialises to canonical JSON whose SHA-256 is the task's key
    (:meth:`key`); ``run`` holds what the worker needs that is no part of the result (where to
    checkpoint), left out of the key.

    Attributes:
        settings: the run's settings as fig6 has always hashed them: ``config`` (the
            DQNConfig dict), ``seed``, ``time_limit`` and ``v_grid`` (the grid level's values
            that make Φ, or None unshaped), plus ``potential_time_scale``,
            ``potential_values`` and ``grid_starts`` where they differ from the defaults.
        levels: the tabular levels that made ``v_grid`` (``rooms`` and ``grid`` TabularConfig
            dicts), None for an unshaped run (it does not depend on them).
        run: run-time fields outside the key: ``checkpoint`` (a path without suffix),
            ``checkpoint_every``, ``settings_hash`` (the tag of the checkpoints).
        version: :data:`SPEC_VERSION`.
    """

    settings: dict[str, Any]
    levels: dict[str, Any] | None = None
    run: dict[str, Any] = field(default_factory=dict)
    version: int = SPEC_VERSION

    KIND: ClassVar[str] = "dqn"

    def to_dict(self) -> dict[str, Any]:
        """The hashed JSON object (without ``run``)."""
        return {"version": self.version, "kind": self.KIND, "settings": self.settings,
                "levels": self.levels}

    def to_json(self) -> str:
        """What the worker gets: the canonical JSON, with ``run``."""
        return json.dumps({**self.to_dict(), "run": self.run}, sort_keys=True,
                          separators=(",", ":"))

    def key(self) -> str:
        """SHA-256 of the canonical JSON without ``run``: the task's key."""
        return config_hash(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RobotTaskSpec:
        """Read back :meth:`to_json`'s object.

        Raises:
            AbshapeError: for another kind or :data:`SPEC_VERSION`.
        """
        if d.get("kind") != cls.KIND or d.get("version") != SPEC_VERSION:
            raise AbshapeError(f"not a {cls.KIND} task spec of version {SPEC_VERSION}: kind "
                               f"{d.get('kind')!r}, version {d.get('version')!r}")
        return cls(dict(d["settings"]), d.get("levels"), dict(d.get("run", {})),
                   int(d["version"]))

    @property
    def total_steps(self) -> int:
        """Env steps of the run."""
        return int(self.settings["config"]["total_steps"])


def _source(value: Any) -> PotentialSource:
    if value not in ("passive", "exact"):
        raise AbshapeError(f"task spec potential_source is {value!r}; use 'passive' or 'exact'")
    return cast(PotentialSource, value)


def _as_spec(spec: TaskSpec | dict[str, Any]) -> TaskSpec:
    return spec if isinstance(spec, TaskSpec) else TaskSpec.from_dict(spec)


def make_task_spec(config: ExperimentConfig, curve: str, seed: int) -> TaskSpec:
    """The typed, self-contained description of one run of ``curve`` with ``seed``.

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> s = make_task_spec(load_config("fig7"), "shaped_m2b", 3)
        >>> s.seed, s.shaping.extra_edges, s.total_steps, TaskSpec.from_json(s.to_json()) == s
        (3, ('p-G',), 550000, True)
    """
    from abshape.envs.maps import load_map

    c = config.curve(curve)
    grid = load_map(config.map)
    shaping = None
    if c.abstraction is not None:
        middle = tuple(MiddleTaskLevel(config.middle[m].block, config.middle[m].level,
                                       config.middle_config(m),
                                       _source(config.middle[m].potential_source))
                       for m in c.middle)
        shaping = ShapingTaskSpec(config.abstract, tuple(config.abstractions[c.abstraction]),
                                  config.abstract_config(), _source(c.potential_source),
                                  middle)
    return TaskSpec(grid.name, grid.to_text(), config.ground, config.curve_config(curve),
                    int(seed), shaping, domain=config.domain)


def make_spec(config: ExperimentConfig, curve: str, seed: int) -> dict[str, Any]:
    """The self-contained description of one run of ``curve`` with ``seed``, as a JSON dict.

    The dict is :meth:`TaskSpec.to_dict` of :func:`make_task_spec`.
    """
    return make_task_spec(config, curve, seed).to_dict()


def make_tasks(config: ExperimentConfig, runs: int | None = None) -> list[RunTask]:
    """Every run of every curve of ``config`` (``runs`` overrides ``config.runs``).

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> tasks = make_tasks(load_config("fig4a"), runs=2)
        >>> [(t.curve[:8], t.index, t.seed) for t in tasks]
        [('shaped', 0, 0), ('shaped', 1, 1), ('shaped_r', 0, 0), ('shaped_r', 1, 1)]
        >>> tasks[0].total_steps, tasks[0].key == make_tasks(load_config("fig4a"), 2)[0].key
        (550000, True)
    """
    n = config.runs if runs is None else int(runs)
    if n < 1:
        raise AbshapeError(f"runs is {n}; give at least 1")
    tasks = []
    for c in config.curves:
        for i in range(n):
            seed = config.seed + i
            spec = make_task_spec(config, c.name, seed)
            tasks.append(RunTask(config.name, c.name, i, seed, spec.to_json(), spec.key(),
                                 spec.total_steps))
    return tasks


def ground_model(spec: TaskSpec | dict[str, Any]) -> TabularMDP:
    """The ground MDP of a spec, built by its domain (cached per process)."""
    t = _as_spec(spec)
    return get_domain(t.domain).ground(t)


def level_names(spec: TaskSpec | dict[str, Any]) -> list[str]:
    """The levels a spec trains, from the top: ``rooms``, ``blocksB`` per middle level, ``grid``.

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> level_names(make_spec(load_config("hierarchy"), "shaped_blocks4_2", 0))
        ['rooms', 'blocks4', 'blocks2', 'grid']
        >>> level_names(make_spec(load_config("fig3b"), "q_learning", 0))
        ['grid']
    """
    return _as_spec(spec).level_names()


def execute_spec(spec_json: str) -> tuple[RunResult, FloatArray | None]:
    """Train one run from its spec, top-down: the levels its domain builds, the ground last.

    The worker of the ``"tabular"`` task kind (:func:`execute_tabular`). A fig6 robot spec
    (``"kind": "dqn"``) is another kind's: :func:`abshape.experiments.protocol.execute_task`.

    Returns:
        The ground level's :class:`~abshape.agents.results.RunResult` and the potential Φ over
        ground states that shaped it (None when unshaped).
    """
    from abshape.hierarchy import train_hierarchy

    raw = json.loads(spec_json)
    if raw.get("kind") == RobotTaskSpec.KIND:
        raise AbshapeError("a dqn task spec is trained by its own task kind: "
                           "abshape.experiments.protocol.execute_task('dqn', spec)")
    spec = TaskSpec.from_dict(raw)
    levels = get_domain(spec.domain).levels(spec)
    if spec.seed_level:
        from abshape.agents.engine import train_tabular
        from abshape.hierarchy import derive_seed

        (level,) = levels
        if level.mdp is None:
            raise AbshapeError(f"domain {spec.domain!r} built a level without a model; "
                               "seed_level needs a tabular ground level")
        seed = derive_seed(spec.seed, spec.seed_level)
        return train_tabular(level.mdp, level.config, [seed], workers=1)[0], None
    result = train_hierarchy(levels, [spec.seed], workers=1)
    potential = result.potentials[-1]
    pot = None if potential is None else np.asarray(potential[0], dtype=np.float64)
    return result.ground[0], pot


def execute_tabular(spec_json: str) -> TaskOutput:
    """The ``"tabular"`` task kind's worker: :func:`execute_spec`, as a run file's arrays."""
    run, potential = execute_spec(spec_json)
    return TaskOutput(run_arrays(run, potential))


def run_arrays(run: RunResult | DQNRunResult, potential: FloatArray | None
               ) -> dict[str, np.ndarray]:
    """The arrays of a run file: the run's own arrays plus the potential that shaped it."""
    arrays = dict(run.to_arrays())
    if potential is not None:
        arrays["potential"] = np.asarray(potential, dtype=np.float64)
    return arrays


register_task_kind("tabular", execute_tabular)
