"""The tabular figures' config schema: :class:`ExperimentConfig` and its parts, validated.

The records of a figure config (:class:`LevelSpec`, :class:`MiddleLevelSpec`,
:class:`CurveSpec`, :class:`ClaimSpec`, :class:`ExperimentConfig`), the hashes of a config
(:func:`config_hash`) and :func:`from_dict`. Loading by name or path is
:mod:`abshape.experiments.experiment_config` (which re-exports all of this).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar

from abshape.core import AbshapeError, did_you_mean
from abshape.envs.edges import parse_edges
from abshape.history import without_later_defaults
from abshape.validation import check_choice, check_int, check_keys, check_name, check_number

if TYPE_CHECKING:
    from abshape.agents.config import TabularConfig

CLAIM_CHECKS = (
    "all_converge",
    "never_converges",
    "converges_within",
    "faster",
    "ordered",
    "flat_before_goal",
    "varies_before_goal",
)
"""Kinds of claim a config can state; :mod:`abshape.experiments.verdicts` evaluates them."""

SUCCESS_CLAIM_CHECKS = ("faster_to_success", "fastest_and_best")
"""The claim kinds of success-rate experiments (:data:`abshape.experiments.verdicts.CHECKS`)."""
GRID_STARTS = ("start", "uniform")
"""Where the grid level's episodes start: the map's start cell, or every (cell, q) alike."""
POTENTIAL_VALUES = ("learned", "exact")
"""Where fig6's V_grid comes from: the grid level's passive values, or value iteration."""
PLOTS = ("length", "returns_before_goal")
POTENTIAL_SOURCES = ("passive", "exact")
FIGURES = ("fig3a", "fig3b", "fig4a", "fig4b", "fig7", "truncation", "hierarchy")
"""The built-in experiment configs, in report order."""
EXTRA_CONFIGS = ("office-grid",)
"""Packaged configs that are not among the paper's tabular figures (not in ``reproduce all``):
``office-grid``, the office domain's grid level (``abshape reproduce --config office-grid``)."""



def _potential_source(where: str, d: Mapping[str, Any]) -> str:
    return check_choice(f"{where}.potential_source", d.get("potential_source", "passive"),
                        POTENTIAL_SOURCES)


@dataclass(frozen=True)
class LevelSpec:
    """The MDP settings of one level.

    Attributes:
        fail_prob: probability that an action fails (ground: uniform random action; abstract:
            stay in place).
        gamma: the level's discount γ.
        time_limit: episodes are truncated after this many steps.
    """

    fail_prob: float
    gamma: float
    time_limit: int

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str) -> LevelSpec:
        """Validate and build from a JSON object."""
        check_keys(where, d, ("fail_prob", "gamma", "time_limit"), ())
        return cls(
            fail_prob=check_number(f"{where}.fail_prob", d["fail_prob"], 0.0, 1.0, hi_open=True),
            gamma=check_number(f"{where}.gamma", d["gamma"], 0.0, 1.0, lo_open=True, hi_open=True),
            time_limit=check_int(f"{where}.time_limit", d["time_limit"], 1),
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return {"fail_prob": self.fail_prob, "gamma": self.gamma, "time_limit": self.time_limit}


@dataclass(frozen=True)
class MiddleLevelSpec:
    """A level between the rooms and the cells: the "go to block j" MDP over square tiles.

    Its states are the ``block`` x ``block`` tiles of each region
    (:func:`abshape.envs.rooms.block_partition`, tiles aligned on the map so that they nest), its
    model :func:`abshape.envs.rooms.partition_mdp`. A curve lists the middle levels it trains,
    from the top; each is shaped by the level above it and shapes the level below.

    Attributes:
        block: the tile size (>= 2; the level above, if a middle level too, must use a multiple).
        level: its MDP settings (``fail_prob``: a move between connected blocks stays instead).
        agent: its learner (without time limit: it comes from ``level``).
        potential_source: where *its* potential comes from: ``"passive"`` (the passive table of
            the level above) or ``"exact"`` (value iteration on the level above).
    """

    block: int
    level: LevelSpec
    agent: Mapping[str, Any]
    potential_source: str = "passive"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str) -> MiddleLevelSpec:
        """Validate and build from a JSON object (learner fields are checked later)."""
        check_keys(where, d, ("block", "fail_prob", "gamma", "time_limit", "agent"),
                   ("potential_source",))
        agent = d["agent"]
        if not isinstance(agent, Mapping):
            raise AbshapeError(f"{where}.agent must be a JSON object of learner fields")
        if "time_limit" in agent:
            raise AbshapeError(f"{where}.agent.time_limit: the time limit belongs to the level; "
                               "set the level's own time_limit instead")
        source = _potential_source(where, d)
        level = {k: d[k] for k in ("fail_prob", "gamma", "time_limit")}
        return cls(block=check_int(f"{where}.block", d["block"], 2),
                   level=LevelSpec.from_dict(level, where), agent=dict(agent),
                   potential_source=source)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        out: dict[str, Any] = {"block": self.block, **self.level.to_dict(),
                               "agent": dict(self.agent)}
        if self.potential_source != "passive":
            out["potential_source"] = self.potential_source
        return out


@dataclass(frozen=True)
class CurveSpec:
    """One curve of a figure: a learner on the ground level, optionally shaped.

    Attributes:
        name: the curve's key in summaries (``shaped``, ``q_learning``...).
        label: legend text.
        agent: the learner's overrides of the config's ``defaults``.
        abstraction: name of the abstraction that shapes it, or None (no shaping).
        potential_source: ``"passive"`` (the passive table of the level above: the paper) or
            ``"exact"`` (value iteration on the level above).
        middle: names of the config's middle levels trained between the abstraction and the
            ground, from the top (empty: the abstraction shapes the ground directly).
        color: optional matplotlib colour.
        linestyle: optional matplotlib line style.
    """

    name: str
    label: str
    agent: Mapping[str, Any]
    abstraction: str | None = None
    potential_source: str = "passive"
    color: str | None = None
    linestyle: str | None = None
    middle: tuple[str, ...] = ()

    @classmethod
    def from_dict(cls, name: str, d: Mapping[str, Any], where: str) -> CurveSpec:
        """Validate and build from a JSON object (learner fields are checked later)."""
        check_keys(where, d, ("label", "agent"),
                   ("abstraction", "potential_source", "color", "linestyle", "middle"))
        if not isinstance(d["label"], str):
            raise AbshapeError(f"{where}.label must be a string")
        agent = d["agent"]
        if not isinstance(agent, Mapping):
            raise AbshapeError(f"{where}.agent must be a JSON object")
        if "time_limit" in agent:
            raise AbshapeError(
                f"{where}.agent.time_limit: the time limit belongs to the level; set "
                "ground.time_limit instead"
            )
        source = _potential_source(where, d)
        abstraction = d.get("abstraction")
        if abstraction is not None and not isinstance(abstraction, str):
            raise AbshapeError(f"{where}.abstraction must be an abstraction name or null")
        for key in ("color", "linestyle"):
            if d.get(key) is not None and not isinstance(d[key], str):
                raise AbshapeError(f"{where}.{key} must be a string")
        middle = d.get("middle", [])
        if not isinstance(middle, list) or not all(isinstance(m, str) for m in middle):
            raise AbshapeError(f"{where}.middle must be a list of middle level names")
        if middle and abstraction is None:
            raise AbshapeError(f"{where}: middle levels sit below an abstraction; give the "
                               "curve an abstraction too")
        return cls(name=check_name(f"{where} (curve name)", name), label=d["label"],
                   agent=dict(agent), abstraction=abstraction, potential_source=source,
                   color=d.get("color"), linestyle=d.get("linestyle"), middle=tuple(middle))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (without the name, which is its key)."""
        out: dict[str, Any] = {"label": self.label, "agent": dict(self.agent)}
        if self.abstraction is not None:
            out["abstraction"] = self.abstraction
        if self.potential_source != "passive":
            out["potential_source"] = self.potential_source
        if self.color is not None:
            out["color"] = self.color
        if self.linestyle is not None:
            out["linestyle"] = self.linestyle
        out["middle"] = list(self.middle)
        return without_later_defaults("CurveConfig", out)


@dataclass(frozen=True)
class ClaimSpec:
    """A claim of the paper and the check that decides it on the measured runs.

    Attributes:
        text: the claim, as the paper states it.
        check: one of :data:`CLAIM_CHECKS`.
        curves: the curves the check reads (order matters for ``faster`` and ``ordered``:
            first = expected fastest).
        episodes: the bound of ``converges_within``.
        steps: the step budget of the success-rate checks (:data:`SUCCESS_CLAIM_CHECKS`): not
            a JSON key, set from the experiment's ``steps`` when the claim is decided.
    """

    text: str
    check: str
    curves: tuple[str, ...]
    episodes: int | None = None
    steps: int | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str,
                  checks: Sequence[str] = CLAIM_CHECKS) -> ClaimSpec:
        """Validate and build from a JSON object (``checks``: the kinds allowed here)."""
        check_keys(where, d, ("text", "check", "curves"), ("episodes",))
        if d["check"] not in checks:
            raise AbshapeError(f"{where}.check is {d['check']!r}; use one of {tuple(checks)}")
        curves = d["curves"]
        if not isinstance(curves, list) or not curves or not all(isinstance(c, str)
                                                                 for c in curves):
            raise AbshapeError(f"{where}.curves must be a non-empty list of curve names")
        need_two = d["check"] in ("faster", "ordered", *SUCCESS_CLAIM_CHECKS)
        if need_two and len(curves) < 2:
            raise AbshapeError(f"{where}: check {d['check']!r} needs at least two curves")
        episodes = None
        if d["check"] == "converges_within":
            if "episodes" not in d:
                raise AbshapeError(f"{where}: check 'converges_within' needs 'episodes'")
            episodes = check_int(f"{where}.episodes", d["episodes"], 1)
        elif "episodes" in d:
            raise AbshapeError(f"{where}.episodes is only used by check 'converges_within'")
        return cls(text=str(d["text"]), check=d["check"], curves=tuple(curves),
                   episodes=episodes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        out: dict[str, Any] = {"text": self.text, "check": self.check, "curves": list(self.curves)}
        if self.episodes is not None:
            out["episodes"] = self.episodes
        return out


class _NamedCurve(Protocol):
    @property
    def name(self) -> str: ...


_Curve = TypeVar("_Curve", bound=_NamedCurve)


class NamedCurves(Generic[_Curve]):
    """The curve look-ups of an experiment config with a ``name`` and named ``curves``.

    Shared by :class:`ExperimentConfig` and
    :class:`~abshape.experiments.success_config.SuccessConfig` (a base without fields: the
    dataclass fields stay the config's own).
    """

    name: str
    curves: tuple[_Curve, ...]

    @property
    def curve_names(self) -> tuple[str, ...]:
        """The curve names in order."""
        return tuple(c.name for c in self.curves)

    def curve(self, name: str) -> _Curve:
        """The curve called ``name``."""
        for c in self.curves:
            if c.name == name:
                return c
        raise AbshapeError(f"{self.name} has no curve {name!r}; curves: {list(self.curve_names)}"
                           f"{did_you_mean(name, self.curve_names)}")


@dataclass(frozen=True)
class ExperimentConfig(NamedCurves[CurveSpec]):
    """One figure: a map, two levels, abstractions, curves, claims.

    Attributes:
        name: the figure's name (``fig3b``); also its output folder.
        title: a one-line title for plots and the report.
        map: a built-in map name or a path to a map file (relative to the config file).
        runs: number of seeds per curve (the paper: 10).
        seed: run i uses seed ``seed + i``, the same for every curve (paired comparisons).
        ground: the ground level's MDP settings.
        abstract: the abstract level's MDP settings.
        abstract_agent: the abstract level's learner (without time limit).
        abstractions: name -> extra edges (``"p-G"``) added to the derived room connectivity.
        defaults: learner fields shared by every curve.
        middle: name -> a middle level (block MDP) that curves may train between their
            abstraction and the ground.
        curves: the curves, in legend order.
        claims: the paper's claims checked in the report.
        plot: ``"length"`` (episode length curves) or ``"returns_before_goal"`` (Fig. 4b).
        plot_max_episodes: the x range of the length-per-episode plot, from 0 (None: the
            whole run).
        eval_tolerance: relative tolerance of "at the optimum" (0.05: within 5%).
        description: free text for the report (what the figure shows, caveats).
        domain: the registered domain that builds each run's levels
            (:mod:`abshape.experiments.domains`: ``gridworld``, the default, or ``office``).
        source: where the config was read from (not part of the content).
    """

    name: str
    title: str
    map: str
    runs: int
    seed: int
    ground: LevelSpec
    abstract: LevelSpec
    abstract_agent: Mapping[str, Any]
    abstractions: Mapping[str, tuple[str, ...]]
    defaults: Mapping[str, Any]
    curves: tuple[CurveSpec, ...]
    claims: tuple[ClaimSpec, ...] = ()
    plot: str = "length"
    plot_max_episodes: int | None = None
    eval_tolerance: float = 0.05
    description: str = ""
    middle: Mapping[str, MiddleLevelSpec] = field(default_factory=dict)
    domain: str = "gridworld"
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        names = [c.name for c in self.curves]
        if not names:
            raise AbshapeError(f"{self.name}: give at least one curve")
        if len(set(names)) != len(names):
            raise AbshapeError(f"{self.name}: curve names repeat: {names}")
        for c in self.curves:
            if c.abstraction is not None and c.abstraction not in self.abstractions:
                raise AbshapeError(
                    f"{self.name}: curves.{c.name}.abstraction is {c.abstraction!r}; defined "
                    f"abstractions: {sorted(self.abstractions) or 'none'}"
                )
            self._check_middle(c)
        for i, claim in enumerate(self.claims):
            for cname in claim.curves:
                if cname not in names:
                    raise AbshapeError(
                        f"{self.name}: claims[{i}] names curve {cname!r}; curves are {names}"
                    )
        if self.plot not in PLOTS:
            raise AbshapeError(f"{self.name}: plot is {self.plot!r}; use one of {PLOTS}")
        from abshape.experiments.domains import get_domain

        try:
            domain = get_domain(self.domain)
        except AbshapeError as err:
            raise AbshapeError(f"{self.name}: domain: {err}") from err
        if domain.check_config is not None:
            domain.check_config(self)
        # Validate every learner now, so a bad value fails at load time, not mid-sweep.
        self.abstract_config()
        for name in self.middle:
            self.middle_config(name)
        for c in self.curves:
            self.curve_config(c.name)

    def _check_middle(self, c: CurveSpec) -> None:
        """A curve's middle levels exist and nest: each tile size divides the one above."""
        where = f"{self.name}: curves.{c.name}.middle"
        above = None
        for name in c.middle:
            if name not in self.middle:
                raise AbshapeError(f"{where} names {name!r}; defined middle levels: "
                                   f"{sorted(self.middle) or 'none'}")
            block = self.middle[name].block
            if above is not None and (block >= above or above % block):
                raise AbshapeError(
                    f"{where}: {name!r} (block {block}) lies below a level of block {above}; "
                    "list the levels from the top, each block size a divisor of the one above")
            above = block

    def abstract_config(self) -> TabularConfig:
        """The abstract level's validated learner config."""
        return _tabular_config(
            {**self.abstract_agent, "time_limit": self.abstract.time_limit},
            f"{self.name}: abstract_agent",
        )

    def middle_config(self, name: str) -> TabularConfig:
        """The validated learner config of middle level ``name``."""
        m = self.middle[name]
        return _tabular_config({**m.agent, "time_limit": m.level.time_limit},
                               f"{self.name}: middle.{name}.agent")

    def curve_config(self, name: str) -> TabularConfig:
        """The validated learner config of curve ``name`` (defaults + overrides + time limit)."""
        c = self.curve(name)
        merged = {**self.defaults, **c.agent, "time_limit": self.ground.time_limit}
        return _tabular_config(merged, f"{self.name}: curves.{name}.agent (over defaults)")

    def with_runs(self, runs: int) -> ExperimentConfig:
        """A copy with another number of runs."""
        return from_dict({**self.to_dict(), "runs": check_int("runs", runs, 1)}, self.source)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (round-trips through :func:`from_dict`)."""
        out: dict[str, Any] = {
            "name": self.name,
            "title": self.title,
            "description": self.description,
            "map": self.map,
            "runs": self.runs,
            "seed": self.seed,
            "ground": self.ground.to_dict(),
            "abstract": self.abstract.to_dict(),
            "abstract_agent": dict(self.abstract_agent),
            "abstractions": {k: list(v) for k, v in self.abstractions.items()},
            "defaults": dict(self.defaults),
            "curves": {c.name: c.to_dict() for c in self.curves},
            "claims": [c.to_dict() for c in self.claims],
            "plot": self.plot,
            "eval_tolerance": self.eval_tolerance,
            "plot_max_episodes": self.plot_max_episodes,
            "middle": {k: v.to_dict() for k, v in self.middle.items()},
            "domain": self.domain,
        }
        return without_later_defaults("ExperimentConfig", out)

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON (``source`` excluded)."""
        return config_hash(self.to_dict())


def config_hash(obj: Any) -> str:
    """SHA-256 hex digest of the canonical JSON of ``obj`` (sorted keys, no spaces).

    Example:
        >>> config_hash({"b": 1, "a": [1, 2]}) == config_hash({"a": [1, 2], "b": 1})
        True
    """
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _tabular_config(d: Mapping[str, Any], where: str) -> TabularConfig:
    from abshape.agents.config import TabularConfig

    try:
        config = TabularConfig.from_dict(dict(d))
    except AbshapeError as err:
        raise AbshapeError(f"{where}: {err}") from err
    except (TypeError, ValueError) as err:
        raise AbshapeError(f"{where}: {err}") from err
    if not config.exact_eval:
        raise AbshapeError(
            f"{where}: exact_eval is false, but the experiments measure episodes to the optimum "
            "on the exact evaluation; remove the key")
    return config


_TOP_REQUIRED = ("name", "title", "map", "runs", "seed", "ground", "abstract", "abstract_agent",
                 "abstractions", "defaults", "curves")
_TOP_OPTIONAL = ("claims", "plot", "plot_max_episodes", "eval_tolerance", "description",
                 "middle", "domain")


def _abstractions(name: str, abstractions_raw: Any) -> dict[str, tuple[str, ...]]:
    """A config's ``abstractions`` object: name -> its extra edges, each parsed once."""
    if not isinstance(abstractions_raw, Mapping):
        raise AbshapeError(f"{name}: abstractions must map names to lists of extra edges")
    abstractions: dict[str, tuple[str, ...]] = {}
    for key, edges in abstractions_raw.items():
        check_name(f"{name}: abstractions key", key)
        if not isinstance(edges, list) or not all(isinstance(e, str) for e in edges):
            raise AbshapeError(
                f"{name}: abstractions.{key} must be a list of edges like \"p-G\" (may be empty)"
            )
        try:  # the one edge grammar (abshape.envs.parse_edges)
            parse_edges(edges)
        except AbshapeError as err:
            raise AbshapeError(f"{name}: abstractions.{key}: {err}") from None
        abstractions[key] = tuple(edges)
    return abstractions


def from_dict(d: Mapping[str, Any], source: str | None = None) -> ExperimentConfig:
    """Validate a JSON object and build the :class:`ExperimentConfig`.

    Raises:
        AbshapeError: naming the first unknown key or bad value (with its path).

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> d = load_config("fig3a").to_dict()
        >>> d["ground"]["gamma"] = 1.5
        >>> from_dict(d)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: fig3a: ground.gamma is 1.5; it must lie in (0.0, 1.0)
    """
    where = source or "config"
    check_keys(where, d, _TOP_REQUIRED, _TOP_OPTIONAL)
    name = check_name(f"{where}: name", d["name"])
    if not isinstance(d["map"], str) or not d["map"]:
        raise AbshapeError(f"{name}: map must be a built-in map name or a map file path")
    abstractions = _abstractions(name, d["abstractions"])
    curves_raw = d["curves"]
    if not isinstance(curves_raw, Mapping) or not curves_raw:
        raise AbshapeError(f"{name}: curves must be a non-empty object of curve name -> curve")
    curves = tuple(CurveSpec.from_dict(k, v, f"{name}: curves.{k}") for k, v in curves_raw.items())
    claims_raw = d.get("claims", [])
    if not isinstance(claims_raw, list):
        raise AbshapeError(f"{name}: claims must be a list")
    claims = tuple(ClaimSpec.from_dict(c, f"{name}: claims[{i}]") for i, c in enumerate(claims_raw))
    for key in ("abstract_agent", "defaults"):
        if not isinstance(d[key], Mapping):
            raise AbshapeError(f"{name}: {key} must be a JSON object of learner fields")
        if "time_limit" in d[key]:
            raise AbshapeError(
                f"{name}: {key}.time_limit: the time limit belongs to the level; set "
                f"{'abstract' if key == 'abstract_agent' else 'ground'}.time_limit instead"
            )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise AbshapeError(f"{name}: description must be a string")
    middle_raw = d.get("middle", {})
    if not isinstance(middle_raw, Mapping):
        raise AbshapeError(f"{name}: middle must map level names to middle levels")
    middle = {check_name(f"{name}: middle key", k):
              MiddleLevelSpec.from_dict(v, f"{name}: middle.{k}") for k, v in middle_raw.items()}
    return ExperimentConfig(
        name=name,
        title=str(d["title"]),
        map=d["map"],
        runs=check_int(f"{name}: runs", d["runs"], 1),
        seed=check_int(f"{name}: seed", d["seed"], 0),
        ground=LevelSpec.from_dict(d["ground"], f"{name}: ground"),
        abstract=LevelSpec.from_dict(d["abstract"], f"{name}: abstract"),
        abstract_agent=dict(d["abstract_agent"]),
        abstractions=abstractions,
        defaults=dict(d["defaults"]),
        curves=curves,
        claims=claims,
        plot=d.get("plot", "length"),
        plot_max_episodes=(None if d.get("plot_max_episodes") is None
                           else check_int(f"{name}: plot_max_episodes", d["plot_max_episodes"], 1)),
        eval_tolerance=check_number(f"{name}: eval_tolerance", d.get("eval_tolerance", 0.05),
                                    0.0, 1.0, lo_open=True, hi_open=True),
        description=description,
        middle=middle,
        domain=check_name(f"{name}: domain", d.get("domain", "gridworld")),
        source=source,
    )


