"""The table of experiments: every ``abshape reproduce NAME``, one entry each.

One table serves the CLI (the names it accepts, ``all``), the drivers and the report (the order
of its sections). An entry names the module that defines and registers the experiment
(:func:`abshape.experiments.protocol.register_experiment`); the module is imported only when the
experiment is used, so that listing the names (``abshape reproduce --help``) imports no numba,
torch or MiniGrid.

A new built-in experiment is one module plus one line in :data:`CATALOG`; an experiment from
outside the package is one module that calls ``register_experiment`` when imported (then
:func:`get_experiment` and ``abshape reproduce NAME`` find it, after the built-ins), imported by
the caller or named by an installed package's ``abshape.experiments`` entry point
(:func:`load_entry_point_experiments`).

Example:
    >>> names()[:3], "scaling" in names(), in_all()[-1]
    (('fig3a', 'fig3b', 'fig4a'), True, 'hierarchy')
    >>> get_experiment("fig3b").in_all, get_experiment("envs").requires
    (True, 'abshape[minigrid,sb3]')
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from abshape.core import AbshapeError, EntryPoints, did_you_mean
from abshape.experiments.experiment_config import FIGURES
from abshape.experiments.protocol import EXPERIMENTS, Experiment


@dataclass(frozen=True)
class CatalogEntry:
    """One built-in experiment of the table.

    Attributes:
        name: ``abshape reproduce NAME``.
        module: the module that registers it (imported on first use).
        in_all: part of ``abshape reproduce all``.
        requires: the pip extra its module needs (named when its import fails).
    """

    name: str
    module: str
    in_all: bool = False
    requires: str = "abshape"


CATALOG: tuple[CatalogEntry, ...] = (
    *(CatalogEntry(n, "abshape.experiments.tabular_experiment", in_all=True) for n in FIGURES),
    CatalogEntry("fig6", "abshape.experiments.success_experiment", requires="abshape[deep]"),
    CatalogEntry("fig6-grid", "abshape.experiments.success_experiment"),
    CatalogEntry("scaling", "abshape.experiments.scaling"),
    CatalogEntry("envs", "abshape.experiments.envs_experiment",
                 requires="abshape[minigrid,sb3]"),
    CatalogEntry("minigrid", "abshape.experiments.minigrid_experiment",
                 requires="abshape[minigrid,deep]"),
)
"""The built-in experiments, in the report's order: the tabular figures (``all``), the
success-rate experiments of Fig. 6, then the experiments beyond the paper."""

_BY_NAME = {e.name: e for e in CATALOG}


def names() -> tuple[str, ...]:
    """Every experiment's name: the built-ins, then those registered from outside."""
    return (*_BY_NAME, *(n for n in EXPERIMENTS if n not in _BY_NAME))


def in_all() -> tuple[str, ...]:
    """The experiments of ``abshape reproduce all`` (the tabular figures)."""
    return tuple(e.name for e in CATALOG if e.in_all)


ENTRY_POINT_GROUP = "abshape.experiments"
"""Entry-point group through which an installed package adds experiments: each entry point
names a module whose import registers them (``register_experiment``), as
``abshape.domains`` does for domains."""

ENTRY_POINTS = EntryPoints(ENTRY_POINT_GROUP)
"""The group's plug-ins, imported once per process."""


def load_entry_point_experiments() -> None:
    """Import every installed package's ``abshape.experiments`` entry points (once per process).

    Raises:
        AbshapeError: naming an entry point that fails to import.
    """
    ENTRY_POINTS.load()


def get_experiment(name: str) -> Experiment:
    """The experiment ``name``, its module imported (and so registered) on first use.

    Raises:
        AbshapeError: for an unknown name, or a module whose dependencies are missing.
    """
    if name not in EXPERIMENTS and name not in _BY_NAME:
        load_entry_point_experiments()
    if name not in EXPERIMENTS:
        entry = _BY_NAME.get(name)
        if entry is None:
            raise AbshapeError(f"unknown experiment {name!r}; choose from "
                               f"{', '.join(names())}{did_you_mean(name, names())}")
        try:
            importlib.import_module(entry.module)
        except ImportError as err:
            raise AbshapeError(f"{name} needs {entry.module} and its dependencies (pip install "
                               f"'{entry.requires}'): {err}") from err
        if name not in EXPERIMENTS:
            raise AbshapeError(f"internal: {entry.module} registers no experiment {name!r}")
    return EXPERIMENTS[name]


def experiments_beyond_all() -> list[Experiment]:
    """The experiments that are not part of ``all``, in table order (each imported).

    A built-in whose module cannot be imported (its extra not installed) is left out: its
    results cannot be in a folder this installation made.
    """
    found = []
    for name in names():
        entry = _BY_NAME.get(name)
        if entry is not None and entry.in_all:
            continue
        try:
            found.append(get_experiment(name))
        except AbshapeError:
            continue
    return found


__all__ = ["CATALOG", "ENTRY_POINT_GROUP", "CatalogEntry", "experiments_beyond_all",
           "get_experiment", "in_all", "load_entry_point_experiments", "names"]
