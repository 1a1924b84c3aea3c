"""The success-rate experiments of Fig. 6 (``fig6``, ``fig6-grid``) as entries of the protocol.

Their options are a :class:`~abshape.experiments.experiment_config.SuccessConfig` (``--set
steps=4000``);
:func:`start_success` hands a run to :class:`abshape.experiments.fig6.SuccessRun`
(imported then: fig6's robot needs ``abshape[deep]``), and the report part is read from
``OUT/NAME/summary.json`` (:mod:`abshape.experiments.report_success`, no torch needed).
"""

from __future__ import annotations

import importlib
from functools import partial
from typing import Any

from abshape.core import AbshapeError
from abshape.experiments.entries import ExperimentEntry
from abshape.experiments.experiment_config import SUCCESS_CONFIGS, SuccessConfig, load_config
from abshape.experiments.protocol import (
    EXPERIMENTS,
    ExperimentRun,
    RunContext,
    register_experiment,
)
from abshape.experiments.report_success import DEEP_TITLES, deep_part


def start_success(options: SuccessConfig, ctx: RunContext) -> ExperimentRun:
    """A :class:`abshape.experiments.fig6.SuccessRun` of ``options`` (fig6 imported now)."""
    try:
        fig6: Any = importlib.import_module("abshape.experiments.fig6")
    except ImportError as err:
        raise AbshapeError(f"{options.name} needs abshape.experiments.fig6 and its "
                           f"dependencies (pip install 'abshape[deep]'): {err}") from err
    run: ExperimentRun = fig6.SuccessRun(options, ctx)
    return run


def success_entry(name: str, requires: str) -> ExperimentEntry:
    """A success-rate experiment's entry (fig6's kind).

    Args:
        name: ``fig6``, ``fig6-grid``, or the name of an edited copy of their configs; its
            default options are the packaged config of that name.
        requires: the pip extra of its task (``office-robot``: ``abshape[deep]``).
    """
    return ExperimentEntry(name, DEEP_TITLES.get(name, name), SuccessConfig, start_success,
                           requires, defaults=partial(load_config, name, SuccessConfig),
                           part=deep_part)


def success_experiment(name: str) -> ExperimentEntry:
    """The registered success-rate experiment ``name`` (an edited copy's is made now)."""
    found = EXPERIMENTS.get(name)
    if isinstance(found, ExperimentEntry) and found.options_type is SuccessConfig:
        return found
    return success_entry(name, "abshape[deep]")


for _name in SUCCESS_CONFIGS:
    register_experiment(success_entry(_name, "abshape[deep]" if _name == "fig6" else "abshape"))
