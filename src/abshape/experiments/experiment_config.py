"""Experiment configs: typed, frozen, validated; one JSON file per figure.

A config names a map, the ground level (failure probability, γ, time limit), the abstract level
(its MDP settings and its learner), the abstractions (the room MDP with optional extra edges,
Fig. 7's modelling errors), optional middle levels (block MDPs between the rooms and the cells),
the curves (a learner, optionally shaped from one abstraction through some middle levels) and the
claims to check. The built-in configs live in ``abshape/experiments/configs/*.json``;
copy one, edit it and pass it with ``abshape reproduce --config FILE``.

The success-rate experiments (fig6, fig6-grid: ``"kind": "success"``, curves measured by greedy
success rate) have their own schema, :class:`SuccessConfig`, read by the same loader
(``load_config(name, SuccessConfig)``, or :func:`load_any_config` for either kind).

The learner of each curve is ``defaults`` updated by the curve's ``agent`` dict, then validated by
:class:`~abshape.agents.config.TabularConfig`; the time limit comes from the level, never from the
learner dict, so a level has a single time limit.

Every unknown key and every bad value is an :class:`~abshape.core.AbshapeError` naming it, with
the path of the key (``curves.shaped.agent.alpha_start``).
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path
from typing import Any, overload

from abshape.core import AbshapeError, did_you_mean
from abshape.experiments.figure_config import (
    CLAIM_CHECKS,
    EXTRA_CONFIGS,
    FIGURES,
    GRID_STARTS,
    PLOTS,
    POTENTIAL_SOURCES,
    POTENTIAL_VALUES,
    SUCCESS_CLAIM_CHECKS,
    ClaimSpec,
    CurveSpec,
    ExperimentConfig,
    LevelSpec,
    MiddleLevelSpec,
    config_hash,
    from_dict,
)
from abshape.experiments.success_config import (
    SUCCESS_CONFIGS,
    SUCCESS_KIND,
    SUCCESS_TASKS,
    SuccessConfig,
    SuccessCurveSpec,
    grid_curve_config,
    robot_dqn_config,
    success_from_dict,
)
from abshape.history import moved_names


def builtin_names() -> tuple[str, ...]:
    """Names of the built-in configs, in report order.

    Example:
        >>> builtin_names()[:2]
        ('fig3a', 'fig3b')
    """
    return FIGURES


def builtin_path(name: str) -> Path:
    """The packaged JSON file of a built-in config (a figure or one of :data:`EXTRA_CONFIGS`)."""
    known = (*FIGURES, *EXTRA_CONFIGS, *SUCCESS_CONFIGS)
    if name not in known:
        raise AbshapeError(f"no built-in experiment {name!r}; choose one of {', '.join(known)}"
                           f"{did_you_mean(name, known)}")
    return Path(str(resources.files("abshape.experiments") / "configs" / f"{name}.json"))


def _read_config(name_or_path: str | os.PathLike[str]) -> tuple[Path, Any]:
    """The path and parsed JSON of a built-in config name or a config file."""
    text_name = os.fspath(name_or_path)
    known = (*FIGURES, *EXTRA_CONFIGS, *SUCCESS_CONFIGS)
    path = builtin_path(text_name) if text_name in known else Path(text_name)
    if not path.is_file():
        raise AbshapeError(
            f"{text_name} is neither a built-in experiment ({', '.join(known)}) nor a file"
            f"{did_you_mean(text_name, known)}"
        )
    try:
        return path, json.loads(path.read_text())
    except json.JSONDecodeError as err:
        # json's messages "Unterminated string starting at" and others end in " at": the
        # position follows, which we give as line and column.
        msg = err.msg[:-3] + " here" if err.msg.endswith(" at") else err.msg
        raise AbshapeError(f"{path}: invalid JSON at line {err.lineno}, column {err.colno}: "
                           f"{msg}") from err


def _experiment_from_data(path: Path, data: Any) -> ExperimentConfig:
    if isinstance(data, dict) and isinstance(data.get("map"), str):
        m = data["map"]
        if ("/" in m or m.endswith(".txt")) and not os.path.isabs(m):
            data["map"] = str((path.parent / m).resolve())
    return from_dict(data, str(path))


@overload
def load_config(name_or_path: str | os.PathLike[str]) -> ExperimentConfig: ...


@overload
def load_config(name_or_path: str | os.PathLike[str], kind: type[ExperimentConfig]
                ) -> ExperimentConfig: ...


@overload
def load_config(name_or_path: str | os.PathLike[str], kind: type[SuccessConfig]
                ) -> SuccessConfig: ...


def load_config(name_or_path: str | os.PathLike[str],
                kind: type[ExperimentConfig] | type[SuccessConfig] = ExperimentConfig
                ) -> ExperimentConfig | SuccessConfig:
    """A built-in config by name (``"fig3b"``) or a JSON config file by path.

    ``kind`` says which schema: :class:`ExperimentConfig` (the tabular figures, the default) or
    :class:`SuccessConfig` (``"kind": "success"``: fig6, fig6-grid).
    :func:`load_any_config` takes either. A relative map path inside a config file is resolved
    against the file's directory.

    Raises:
        AbshapeError: for an unknown name, unreadable file, bad JSON, an invalid config or one
            of the other kind.

    Example:
        >>> c = load_config("fig7")
        >>> c.curve_names, c.abstractions["m2c"], c.curve_config("shaped_m2").total_steps
        (('shaped_m2', 'shaped_m2b', 'shaped_m2c'), ('p-G', 'b-p'), 500000)
        >>> load_config("fig6-grid", SuccessConfig).curve_names
        ('q_learning', 'delayed_q', 'shaped')
    """
    path, data = _read_config(name_or_path)
    success = isinstance(data, dict) and "kind" in data
    if kind is SuccessConfig:
        if not success:
            raise AbshapeError(f"{path} is a tabular figure config (no \"kind\"), not a "
                               "success-rate experiment")
        return success_from_dict(data, str(path))
    if success:
        raise AbshapeError(f"{path} is a success-rate experiment (\"kind\": "
                           f"{data['kind']!r}); run it with abshape reproduce --config, or load "
                           "it with load_config(path, SuccessConfig)")
    return _experiment_from_data(path, data)


def load_any_config(name_or_path: str | os.PathLike[str]) -> ExperimentConfig | SuccessConfig:
    """A built-in config or a JSON config file of either kind.

    A tabular figure (:class:`ExperimentConfig`) or a success-rate experiment
    (:class:`SuccessConfig`, ``"kind": "success"``).

    Example:
        >>> [type(load_any_config(n)).__name__ for n in ("fig6-grid", "fig3a")]
        ['SuccessConfig', 'ExperimentConfig']
    """
    path, data = _read_config(name_or_path)
    if isinstance(data, dict) and "kind" in data:
        return success_from_dict(data, str(path))
    return _experiment_from_data(path, data)


__all__ = [  # the schema modules' names, re-exported: the documented import path
    "CLAIM_CHECKS",
    "EXTRA_CONFIGS",
    "FIGURES",
    "GRID_STARTS",
    "PLOTS",
    "POTENTIAL_SOURCES",
    "POTENTIAL_VALUES",
    "SUCCESS_CLAIM_CHECKS",
    "SUCCESS_CONFIGS",
    "SUCCESS_KIND",
    "SUCCESS_TASKS",
    "ClaimSpec",
    "CurveSpec",
    "ExperimentConfig",
    "LevelSpec",
    "MiddleLevelSpec",
    "SuccessConfig",
    "SuccessCurveSpec",
    "builtin_names",
    "builtin_path",
    "config_hash",
    "from_dict",
    "grid_curve_config",
    "load_any_config",
    "load_config",
    "robot_dqn_config",
    "success_from_dict",
]

__getattr__ = moved_names(__name__)  # short_hash (abshape.history), the checks (validation)
