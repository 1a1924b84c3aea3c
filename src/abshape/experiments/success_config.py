"""The success-rate experiments' config schema (fig6, fig6-grid): :class:`SuccessConfig`.

``"kind": "success"`` configs, curves measured by greedy success rate; read by
:func:`success_from_dict` (and by :func:`abshape.experiments.experiment_config.load_config`, which
re-exports all of this).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from abshape.core import AbshapeError
from abshape.validation import (
    check_bool,
    check_choice,
    check_int,
    check_keys,
    check_name,
    check_number,
)

if TYPE_CHECKING:
    from abshape.agents.config import TabularConfig

from abshape.experiments.figure_config import (
    GRID_STARTS,
    POTENTIAL_VALUES,
    SUCCESS_CLAIM_CHECKS,
    ClaimSpec,
    NamedCurves,
    config_hash,
)

# ------------------------------------------------------------------ success-rate experiments
SUCCESS_KIND = "success"
"""The ``kind`` of a success-rate experiment config (fig6, fig6-grid); tabular figure configs
have no ``kind``."""
SUCCESS_CONFIGS = ("fig6", "fig6-grid")
"""The packaged success-rate experiment configs (``abshape reproduce fig6`` / ``fig6-grid``)."""
SUCCESS_TASKS = ("office-grid", "office-robot")
"""What a success-rate experiment's curves learn: the office grid level (tabular learners,
shaped from the room level) or the continuous robot (Dueling DQN, shaped from the grid level)."""

@dataclass(frozen=True)
class SuccessCurveSpec:
    """One curve of a success-rate experiment.

    Attributes:
        name: the curve's key in ``summary.json`` (``dqn_shaped``, ``q_learning``...).
        label: legend text.
        agent: the curve's learner fields over the config's ``defaults`` (TabularConfig fields
            for task ``office-grid``, DQNConfig fields for ``office-robot``).
        shaped: whether the level above shapes it (the room level for ``office-grid``, the
            grid level's values for ``office-robot``).
    """

    name: str
    label: str
    agent: Mapping[str, Any]
    shaped: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (without the name, which is its key)."""
        return {"label": self.label, "agent": dict(self.agent), "shaped": self.shaped}


@dataclass(frozen=True)
class SuccessConfig(NamedCurves[SuccessCurveSpec]):
    """A success-rate experiment: fig6 (Dueling DQN on the robot) or fig6-grid (tabular).

    The curves are measured by their greedy evaluation success rate (steps to 80%, final
    success, training reward; :class:`abshape.experiments.summary.SuccessCurveSummary`), not by
    episodes to the optimum. The learner of a curve is the task's learner at the budget
    ``steps`` (:meth:`curve_config`), updated by ``defaults`` then by the curve's ``agent``.

    Attributes:
        name: the experiment's name; also its output folder.
        title: the plot's title (the number of runs is appended).
        task: one of :data:`SUCCESS_TASKS`.
        runs: seeds per curve.
        seed: run i uses seed ``seed + i`` in every curve.
        steps: the budget: env steps of each curve's runs.
        rooms: the room level's learner (shapes the grid level).
        grid: the grid level's learner: for ``office-robot`` the level whose values make the
            robot's potential; for ``office-grid`` the template of the curves' learners (its
            schedule at ``steps``: :func:`grid_curve_config`).
        curves: the curves, in legend order.
        claims: the claim checked (the first one is the summary's ``verdict``).
        description: free text.
        defaults: learner fields changed in every curve (fig6's ``dqn_changes``).
        grid_starts: ``"start"`` or ``"uniform"`` (exploring starts) for the grid level
            (``office-robot`` only; the curves of ``office-grid`` start at the start cell).
        potential_values: ``"learned"`` or ``"exact"`` (``office-robot`` only).
        potential_time_scale: robot steps per grid cell for the potential, or None
            (``office-robot`` only).
        robot_time_limit: the robot's episode time limit (``office-robot`` only).
        source: where the config was read from (not part of the content).
    """

    name: str
    title: str
    task: str
    runs: int
    seed: int
    steps: int
    rooms: TabularConfig
    grid: TabularConfig
    curves: tuple[SuccessCurveSpec, ...]
    claims: tuple[ClaimSpec, ...]
    description: str = ""
    defaults: Mapping[str, Any] = field(default_factory=dict)
    grid_starts: str = "start"
    potential_values: str = "learned"
    potential_time_scale: float | None = None
    robot_time_limit: int = 200
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_name(f"{self.name}: name", self.name)
        check_choice(f"{self.name}: task", self.task, SUCCESS_TASKS)
        check_int(f"{self.name}: runs", self.runs, 1)
        check_int(f"{self.name}: seed", self.seed, 0)
        check_int(f"{self.name}: steps", self.steps, 1)
        check_choice(f"{self.name}: grid_starts", self.grid_starts, GRID_STARTS)
        check_choice(f"{self.name}: potential_values", self.potential_values, POTENTIAL_VALUES)
        if self.potential_time_scale is not None:
            check_number(f"{self.name}: potential_time_scale", self.potential_time_scale, 0,
                         lo_open=True)
        check_int(f"{self.name}: robot_time_limit", self.robot_time_limit, 1)
        if self.task == "office-grid":
            robot_only = {"grid_starts": (self.grid_starts, "start"),
                          "potential_values": (self.potential_values, "learned"),
                          "potential_time_scale": (self.potential_time_scale, None)}
            for key, (value, default) in robot_only.items():
                if value != default:
                    raise AbshapeError(f"{self.name}: {key} is {value!r}, but only task "
                                       "'office-robot' uses it; remove the key")
        names = [c.name for c in self.curves]
        if not names:
            raise AbshapeError(f"{self.name}: give at least one curve")
        if len(set(names)) != len(names):
            raise AbshapeError(f"{self.name}: curve names repeat: {names}")
        if not self.claims:
            raise AbshapeError(f"{self.name}: give one claim (the summary's verdict)")
        for i, claim in enumerate(self.claims):
            for cname in claim.curves:
                if cname not in names:
                    raise AbshapeError(
                        f"{self.name}: claims[{i}] names curve {cname!r}; curves are {names}")
        for c in self.curves:  # every learner now: a bad field fails at load time
            self.curve_config(c.name)

    def curve_config(self, name: str) -> Any:
        """The validated learner of curve ``name``: a TabularConfig or a DQNConfig."""
        c = self.curve(name)
        changes = {**self.defaults, **c.agent}
        where = f"{self.name}: curves.{name}.agent (over defaults)"
        try:
            if self.task == "office-grid":
                return grid_curve_config(self.grid, self.steps).replace(**changes)
            return robot_dqn_config(self.steps, **changes)
        except AbshapeError as err:
            raise AbshapeError(f"{where}: {err}") from err
        except (TypeError, ValueError) as err:
            raise AbshapeError(f"{where}: {err}") from err

    def with_runs(self, runs: int) -> SuccessConfig:
        """A copy with another number of runs."""
        return dataclasses.replace(self, runs=check_int("runs", runs, 1))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (round-trips through :func:`success_from_dict`)."""
        out: dict[str, Any] = {
            "kind": SUCCESS_KIND, "name": self.name, "title": self.title,
            "description": self.description, "task": self.task, "runs": self.runs,
            "seed": self.seed, "steps": self.steps, "rooms": self.rooms.to_dict(),
            "grid": self.grid.to_dict(), "defaults": dict(self.defaults),
            "curves": {c.name: c.to_dict() for c in self.curves},
            "claims": [c.to_dict() for c in self.claims]}
        if self.task == "office-robot":
            out.update(grid_starts=self.grid_starts, potential_values=self.potential_values,
                       potential_time_scale=self.potential_time_scale,
                       robot_time_limit=self.robot_time_limit)
        return out

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON (``source`` excluded)."""
        return config_hash(self.to_dict())


def grid_curve_config(grid: TabularConfig, steps: int) -> TabularConfig:
    """``grid``'s learner at a budget of ``steps``: ε decays over at most ``steps``.

    Example:
        >>> from abshape.agents.config import TabularConfig
        >>> c = grid_curve_config(TabularConfig("active_passive", 130_000, 70,
        ...                                     epsilon_decay_steps=100_000), 50_000)
        >>> c.total_steps, c.epsilon_decay_steps
        (50000, 50000)
    """
    return grid.replace(total_steps=int(steps),
                        epsilon_decay_steps=min(grid.epsilon_steps, int(steps)))


def robot_dqn_config(steps: int = 200_000, passive: bool = True, **changes: Any) -> Any:
    """The Dueling DQN of Fig. 6 at a budget of ``steps``, with ``changes`` applied last.

    SPEC §2.5; the reference: 3 x 64 ReLU, batch 64, γ .99. ``changes`` are DQNConfig fields;
    ``learning_starts`` (``steps // 20``, at most 5000) and ``eval_every`` (``steps // 20``)
    follow the budget.

    Example:
        >>> cfg = robot_dqn_config(10_000)
        >>> cfg.total_steps, cfg.hidden, cfg.train_freq, cfg.passive, cfg.learning_starts
        (10000, (64, 64, 64), 4, True, 500)
    """
    from abshape.agents.dqn.dqn_config import DQNConfig

    base: dict[str, Any] = {
        "total_steps": int(steps), "gamma": 0.99, "hidden": (64, 64, 64), "lr": 5e-4,
        "batch_size": 64, "buffer_size": 100_000,
        "learning_starts": min(5_000, max(1, steps // 20)), "train_freq": 4,
        "target_update_interval": 500, "epsilon_start": 1.0, "epsilon_end": 0.05,
        "epsilon_decay_fraction": 0.5, "passive": passive,
        "eval_every": max(1, steps // 20), "eval_episodes": 10}
    base.update(changes)
    if "hidden" in base and isinstance(base["hidden"], list):
        base["hidden"] = tuple(base["hidden"])
    return DQNConfig(**base)


_SUCCESS_REQUIRED = ("kind", "name", "title", "task", "runs", "seed", "steps", "rooms", "grid",
                     "curves", "claims")
_SUCCESS_OPTIONAL = ("description", "defaults", "grid_starts", "potential_values",
                     "potential_time_scale", "robot_time_limit")


def success_from_dict(d: Mapping[str, Any], source: str | None = None) -> SuccessConfig:
    """Validate a JSON object and build the :class:`SuccessConfig`.

    Raises:
        AbshapeError: naming the first unknown key or bad value (with its path).

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> d = load_config("fig6-grid", SuccessConfig).to_dict()
        >>> d["steps"] = 0
        >>> success_from_dict(d)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: fig6-grid: steps is 0; it must be >= 1
    """
    from abshape.agents.config import TabularConfig

    where = source or "config"
    check_keys(where, d, _SUCCESS_REQUIRED, _SUCCESS_OPTIONAL)
    name = check_name(f"{where}: name", d["name"])
    if d["kind"] != SUCCESS_KIND:
        raise AbshapeError(f"{name}: kind is {d['kind']!r}; a success-rate experiment has kind "
                           f"{SUCCESS_KIND!r} (a tabular figure config has no kind)")
    levels = {}
    for key in ("rooms", "grid"):
        if not isinstance(d[key], Mapping):
            raise AbshapeError(f"{name}: {key} must be a JSON object of TabularConfig fields")
        try:
            levels[key] = TabularConfig.from_dict(dict(d[key]))
        except (AbshapeError, TypeError, ValueError) as err:
            raise AbshapeError(f"{name}: {key}: {err}") from err
    curves_raw = d["curves"]
    if not isinstance(curves_raw, Mapping) or not curves_raw:
        raise AbshapeError(f"{name}: curves must be a non-empty object of curve name -> curve")
    curves = []
    for cname, c in curves_raw.items():
        cwhere = f"{name}: curves.{cname}"
        check_keys(cwhere, c, ("label", "agent"), ("shaped",))
        if not isinstance(c["label"], str):
            raise AbshapeError(f"{cwhere}.label must be a string")
        if not isinstance(c["agent"], Mapping):
            raise AbshapeError(f"{cwhere}.agent must be a JSON object of learner fields")
        curves.append(SuccessCurveSpec(check_name(f"{cwhere} (curve name)", cname), c["label"],
                                       dict(c["agent"]),
                                       check_bool(f"{cwhere}.shaped", c.get("shaped", False))))
    claims_raw = d["claims"]
    if not isinstance(claims_raw, list):
        raise AbshapeError(f"{name}: claims must be a list")
    claims = tuple(ClaimSpec.from_dict(c, f"{name}: claims[{i}]", SUCCESS_CLAIM_CHECKS)
                   for i, c in enumerate(claims_raw))
    defaults = d.get("defaults", {})
    if not isinstance(defaults, Mapping):
        raise AbshapeError(f"{name}: defaults must be a JSON object of learner fields")
    for key in ("title", "description"):
        if not isinstance(d.get(key, ""), str):
            raise AbshapeError(f"{name}: {key} must be a string")
    return SuccessConfig(
        name=name, title=d["title"], task=d["task"], runs=d["runs"], seed=d["seed"],
        steps=d["steps"], rooms=levels["rooms"], grid=levels["grid"], curves=tuple(curves),
        claims=claims, description=d.get("description", ""), defaults=dict(defaults),
        grid_starts=d.get("grid_starts", "start"),
        potential_values=d.get("potential_values", "learned"),
        potential_time_scale=d.get("potential_time_scale"),
        robot_time_limit=d.get("robot_time_limit", 200), source=source)


