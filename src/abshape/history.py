"""History in one place: every key transform of abshape's saved formats, and its moved names.

Saved work is found again by keys. A run file records its task's key, the SHA-256 of the
canonical JSON of its task spec, which holds the learners' config dicts
(:meth:`abshape.experiments.tasks.TaskSpec.key`); a figure's summary records its config's
content hash; fig6's and fig6-grid's run files also record the older ``settings_hash`` they were
resumed by before the runner keyed them. A refactor that changes one of these keys silently
retrains every saved run of every user, so each transform that keeps an old key stable is
written here, once, and nowhere else:

- **Later keys** (:data:`LATER_KEYS`): a key added to a hashed record after the record's first
  version is left out of its dict while it holds its default, so the dicts of the records that
  do not use it, and every hash of them, stay what they were. A record builds its full dict
  and passes it through :func:`without_later_defaults`.
- **Legacy run keys**: the ``settings_hash`` of fig6's and fig6-grid's run files
  (:func:`short_hash`, :func:`fig6_grid_settings_hash`, :func:`fig6_robot_settings_hashes`),
  written beside the task key (:func:`legacy_meta`) and accepted in its place
  (:func:`legacy_key_matches`).
- **Spec versions** (:data:`SPEC_VERSION`): bumped when the meaning of a task spec changes, so
  that run files made under the old meaning are not resumed.
- **Moved names** (:data:`MOVED`): a module kept only to re-export names that moved, or a name
  kept under its former spelling, resolves them through :func:`moved_names`, with a
  :class:`DeprecationWarning` that names the new import path.

No JSON key has been renamed so far; a rename would be read here too (its old spelling mapped to
the new one before the record's ``from_dict``), and its key transform tested by
``tests/test_history.py``, which freezes this table, with ``tests/experiments/test_task_keys.py``
(the keys of the built-in experiments) and ``tests/experiments/test_release_runs.py`` (runs
written by the 0.1.0 code resume with no retraining).

This module imports only the standard library, so every layer may use it.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

SPEC_VERSION = 1
"""Bumped whenever the meaning of a task spec changes, so that old run files are not resumed."""

RELEASES = ("0.1.0", "unreleased")
"""abshape's releases, oldest first; a :class:`LaterKey` names the one that added it."""


class LaterKey(NamedTuple):
    """A key added to a hashed record after the record's first version.

    Attributes:
        name: the key.
        default: its value in the record's dict (the JSON form) at which it is left out: the
            value every record made before the key had.
        since: the release that added it (:data:`RELEASES`).
    """

    name: str
    default: Any
    since: str


LATER_KEYS: dict[str, tuple[LaterKey, ...]] = {
    "TabularConfig": (LaterKey("exact_eval", True, "0.1.0"),
                      LaterKey("truncation_end_mode", None, "unreleased"),
                      LaterKey("failure_end_mode", "zeroed", "unreleased")),
    "DQNConfig": (LaterKey("failure_end_mode", "zeroed", "unreleased"),
                  LaterKey("truncation_end_mode", None, "unreleased")),
    "ExperimentConfig": (LaterKey("plot_max_episodes", None, "0.1.0"),
                         LaterKey("middle", {}, "0.1.0"),
                         LaterKey("domain", "gridworld", "unreleased")),
    "CurveConfig": (LaterKey("middle", [], "0.1.0"),),
    "ShapingTaskSpec": (LaterKey("middle", [], "0.1.0"),),
    "TaskSpec": (LaterKey("domain", "gridworld", "unreleased"),
                 LaterKey("seed_level", 0, "unreleased")),
    "RobotTaskSpec.settings": (LaterKey("potential_time_scale", None, "0.1.0"),
                               LaterKey("potential_values", "learned", "0.1.0"),
                               LaterKey("grid_starts", "start", "0.1.0")),
    "GridMap.text": (LaterKey("time_limit", None, "unreleased"),),
}
"""Per hashed record, the keys it leaves out at their defaults (``RobotTaskSpec.settings``:
fig6's run settings, whose three keys concern the shaped curves only; ``GridMap.text``: the
header lines of a map file, which task specs hold)."""


def later_defaults(record: str) -> dict[str, Any]:
    """``{key: default}`` of a record's later keys (:data:`LATER_KEYS`).

    Example:
        >>> later_defaults("TaskSpec")
        {'domain': 'gridworld', 'seed_level': 0}
    """
    return {k.name: k.default for k in LATER_KEYS[record]}


def is_later_default(record: str, name: str, value: Any) -> bool:
    """Whether ``value`` of the record's key ``name`` is left out: a later key at its default.

    Example:
        >>> is_later_default("GridMap.text", "time_limit", None)
        True
        >>> is_later_default("GridMap.text", "time_limit", 70)
        False
        >>> is_later_default("TaskSpec", "seed", 0)  # not a later key
        False
    """
    defaults = later_defaults(record)
    return name in defaults and _same(value, defaults[name])


def without_later_defaults(record: str, d: Mapping[str, Any]) -> dict[str, Any]:
    """``d`` (a record's full JSON dict) without its later keys that hold their defaults.

    The dict every hash of the record is taken of; the order of the other keys is kept.

    Example:
        >>> without_later_defaults("TaskSpec", {"seed": 3, "domain": "gridworld", "seed_level": 1})
        {'seed': 3, 'seed_level': 1}
    """
    defaults = later_defaults(record)
    return {k: v for k, v in d.items() if not (k in defaults and _same(v, defaults[k]))}


def _same(value: Any, default: Any) -> bool:
    return bool(value == default)


# ----------------------------------------------------------------------------- legacy run keys
SETTINGS_HASH = "settings_hash"
"""The run-file metadata field of fig6's and fig6-grid's older key."""


def short_hash(obj: Any) -> str:
    """The first 16 hex digits of the SHA-256 of ``json.dumps(obj, sort_keys=True, default=str)``.

    The settings hash that fig6's and fig6-grid's run files have always recorded
    (``settings_hash``): kept beside their task key (the SHA-256 of the spec, like every
    run's), so that runs saved before the runner keyed them still resume.

    Example:
        >>> short_hash({"b": 1, "a": 2}) == short_hash({"a": 2, "b": 1}), len(short_hash([]))
        (True, 16)
    """
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def fig6_grid_settings_hash(curve: Mapping[str, Any], rooms: Mapping[str, Any]) -> str:
    """fig6-grid's ``settings_hash`` of a curve's runs (its and the rooms' config dicts)."""
    return short_hash({"config": dict(curve), "rooms": dict(rooms)})


def fig6_robot_settings_hashes(settings: Mapping[str, Any], levels: Mapping[str, Any],
                               shaped: bool) -> tuple[str, ...]:
    """The ``settings_hash`` values a fig6 run file may record, the one to write first.

    A shaped run's hash covers its settings and the tabular levels that made its potential; a
    plain run's covers its settings alone, and plain files keyed the shaped way are accepted
    too (an older fig6 hashed every run with the levels).
    """
    with_levels = short_hash({"spec": dict(settings), **levels})
    return (with_levels,) if shaped else (short_hash({"spec": dict(settings)}), with_levels)


def legacy_meta(legacy_keys: Sequence[str]) -> dict[str, str]:
    """The run-file metadata that records a task's older key (none when it has none)."""
    return {SETTINGS_HASH: legacy_keys[0]} if legacy_keys else {}


def legacy_key_matches(meta: Mapping[str, Any], legacy_keys: Sequence[str]) -> bool:
    """Whether a run file's metadata records one of a task's older keys.

    Example:
        >>> legacy_key_matches({"settings_hash": "ab"}, ("ab",)), legacy_key_matches({}, ())
        (True, False)
    """
    return bool(legacy_keys) and meta.get(SETTINGS_HASH) in tuple(legacy_keys)


# --------------------------------------------------------------------------------- moved names
MOVED: dict[str, dict[str, str]] = {
    "abshape.agents.generic": {
        **{name: "abshape.agents.learners" for name in
           ("DelayedQLearner", "FusedQ", "Learner", "ObsIndex", "PotentialFn", "QLearner",
            "make_learner")},
        "run_loop": "abshape.agents.loops", "train_generic": "abshape.agents.loops"},
    "abshape.agents.engine": {"ModelArrays": "abshape.agents.engine:Model"},
    "abshape.experiments.success": {
        name: "abshape.experiments.summary" for name in
        ("SUCCESS_LEVEL", "SuccessCurveSummary", "steps_to_success", "success_summary")},
    "abshape.experiments.validate": {
        name: "abshape.validation" for name in
        ("check_bool", "check_choice", "check_int", "check_keys", "check_name", "check_number")},
    "abshape.experiments.config": {
        "short_hash": "abshape.history",
        **{name: "abshape.validation" for name in
           ("check_bool", "check_choice", "check_int", "check_keys", "check_name",
            "check_number")}},
    "abshape.experiments.fig6": {"exploring_starts": "abshape.envs.office"},
    "abshape.experiments.envs_experiment": {
        "CurveSummary": "abshape.experiments.envs_experiment:EnvCurveSummary",
        "Comparison": "abshape.experiments.envs_experiment:EnvComparison"},
}
"""Per module, its deprecated names and where each lives now (``module`` or ``module:name``)."""

MOVED_MODULES: dict[str, str] = {
    "abshape.experiments.config": "abshape.experiments.experiment_config",
    "abshape.agents.dqn.config": "abshape.agents.dqn.dqn_config",
    "abshape.agents.ppo.config": "abshape.agents.ppo.ppo_config",
}
"""Modules renamed for their role (issue 20: no four ``config.py``): each public name of the old
module resolves, with a :class:`DeprecationWarning`, to the same name of the new one (after the
module's own :data:`MOVED` entries)."""


def moved_target(module: str, name: str) -> tuple[str, str] | None:
    """Where ``module.name`` lives now, ``(module, name)``, or None if it did not move.

    Example:
        >>> moved_target("abshape.experiments.validate", "check_int")
        ('abshape.validation', 'check_int')
    """
    target = MOVED.get(module, {}).get(name)
    if target is None:
        return None
    new_module, _, new_name = target.partition(":")
    return new_module, new_name or name


def moved_names(module: str) -> Callable[[str], Any]:
    """A module ``__getattr__`` that serves the module's moved names (:data:`MOVED`).

    Each use of a moved name warns (:class:`DeprecationWarning`, naming its new import path)
    and returns the object from its new module, imported then.

    Example:
        >>> import warnings
        >>> getattr_ = moved_names("abshape.experiments.validate")
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     check = getattr_("check_int")
        >>> check.__module__, caught[0].category.__name__
        ('abshape.validation', 'DeprecationWarning')
        >>> getattr_("check_it")
        Traceback (most recent call last):
        AttributeError: module 'abshape.experiments.validate' has no attribute 'check_it'
    """

    def moved_getattr(name: str) -> Any:
        target = moved_target(module, name)
        renamed = MOVED_MODULES.get(module)
        if target is None and renamed is not None and not name.startswith("_") and hasattr(
                importlib.import_module(renamed), name):
            target = (renamed, name)
        if target is None:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        new_module, new_name = target
        where = new_module if new_name == name else f"{new_module}.{new_name}"
        warnings.warn(f"{module}.{name} is deprecated: it is {where} now; import it from there",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(new_module), new_name)

    return moved_getattr
