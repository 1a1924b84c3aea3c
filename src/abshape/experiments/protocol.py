"""The experiment protocol: task kinds, stages, runs and summaries, imported by no figure.

Every experiment of ``abshape reproduce`` (the tabular figures, fig6, fig6-grid, ``scaling``,
``envs``, and any registered from outside) is one :class:`Experiment`:

1. its options are a dataclass (:attr:`Experiment.options_type`), read by one generic CLI path
   (``abshape reproduce NAME --set key=value``, :mod:`abshape.experiments.options`);
2. :meth:`Experiment.start` makes a run of it (an :class:`ExperimentRun`) whose
   :meth:`~ExperimentRun.stages` give its tasks in batches (:class:`Stage`); the one resume and
   pool loop (:func:`abshape.experiments.runner.run_pending`) trains each batch before the next
   is asked for, so a later batch may depend on an earlier one's results (fig6's potential,
   scaling's stop rule);
3. each task names its :attr:`~abshape.experiments.tasks.RunTask.kind`, and the worker executes
   it through the :data:`TASK_KINDS` registry (:func:`execute_task`), so the generic executor
   imports no figure;
4. :meth:`ExperimentRun.summarize` turns the runs into a typed summary (:class:`Summary`) that
   writes its own files (``summary.json``, plots, ``section.md``), and
   :meth:`Experiment.report_part` gives the report its section.

The table of experiments is :mod:`abshape.experiments.catalog`; a new experiment is one module
that calls :func:`register_experiment` (and :func:`register_task_kind` for its worker).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, runtime_checkable

from abshape.core import AbshapeError, registered
from abshape.history import legacy_meta

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class RunTask:
    """One run of one curve.

    Attributes:
        figure: the experiment's name.
        curve: the curve's name.
        index: the run's index (0-based); the file is ``runs/CURVE/seed-INDEX.npz``.
        seed: the run's seed.
        spec: canonical JSON of everything the run depends on.
        key: SHA-256 of the spec's hashed part (all of ``spec`` for a :class:`TaskSpec`; a
            :class:`RobotTaskSpec`'s run-time fields, its checkpoint path, are left out).
        total_steps: env steps of the run's levels (for progress reporting).
        file: the run file relative to the figure's folder, where it is not the standard
            :func:`run_relpath` (fig6's and fig6-grid's ``runs/CURVE_seedN.npz``).
        legacy_keys: older keys a finished run file may record as ``settings_hash`` (fig6's and
            fig6-grid's hash before the runner keyed them; the first is written too), so that
            their saved runs still resume.
        scratch: files the run leaves while it trains (a DQN checkpoint), removed by the runner
            once the run file is saved.
        kind: the worker that executes it (:data:`abshape.experiments.protocol.TASK_KINDS`):
            ``"tabular"`` (:func:`execute_spec`), ``"dqn"`` (fig6's robot), ``"scaling"``,
            ``"envs"``, or one registered from outside.
        meta: the run file's metadata (``key`` is added); None: the standard fields
            (:meth:`file_meta`).
    """

    figure: str
    curve: str
    index: int
    seed: int
    spec: str
    key: str
    total_steps: int
    file: str | None = None
    legacy_keys: tuple[str, ...] = ()
    scratch: tuple[str, ...] = ()
    kind: str = "tabular"
    meta: Mapping[str, Any] | None = field(default=None, compare=False)

    def relpath(self) -> Path:
        """The run file relative to the figure's folder."""
        return Path(self.file) if self.file is not None else run_relpath(self.curve, self.index)

    def file_meta(self) -> dict[str, Any]:
        """The metadata its run file records (before the worker's own fields)."""
        if self.meta is not None:
            return {"key": self.key, **self.meta}
        return {"key": self.key, "figure": self.figure, "curve": self.curve,
                "index": self.index, "seed": self.seed, "spec": self.spec,
                **legacy_meta(self.legacy_keys)}


def run_relpath(curve: str, index: int) -> Path:
    """``runs/CURVE/seed-0003.npz``.

    Example:
        >>> str(run_relpath("shaped", 3))
        'runs/shaped/seed-0003.npz'
    """
    return Path("runs") / curve / f"seed-{index:04d}.npz"


@dataclass
class SweepStats:
    """What a sweep did.

    Attributes:
        tasks: runs in the sweep.
        skipped: runs already on disk with the same key.
        trained: run files written now (trained, or shared with an identical run).
        shared: of those, the runs written from an identical run of the same sweep
            (:func:`abshape.experiments.runner.shared_runs`), not trained again.
        steps: env steps trained now (all levels; a shared run's once).
        wall_s: wall-clock seconds of the training part.
        per_figure: figure -> number of runs.
    """

    tasks: int = 0
    skipped: int = 0
    trained: int = 0
    shared: int = 0
    steps: int = 0
    wall_s: float = 0.0
    per_figure: dict[str, int] = field(default_factory=dict)

    def add(self, other: SweepStats) -> None:
        """Add another sweep's counts (an experiment's stages, one after the other)."""
        self.tasks += other.tasks
        self.skipped += other.skipped
        self.trained += other.trained
        self.shared += other.shared
        self.steps += other.steps
        self.wall_s += other.wall_s
        for name, n in other.per_figure.items():
            self.per_figure[name] = self.per_figure.get(name, 0) + n



@dataclass(frozen=True)
class RunTiming:
    """A summary's ``timing``: what an invocation trained, in how long (no result depends on it).

    Attributes:
        runs_trained: runs trained by this invocation.
        runs_skipped: runs already on disk.
        train_wall_s: wall seconds of the training.
        train_s: the runs' own seconds (training and evaluation).
        total_wall_s: wall seconds of the whole invocation.
        history: the earlier invocations' counts and ``total_wall_s``; None: not kept (no
            ``history`` key).
    """

    runs_trained: int
    runs_skipped: int
    train_wall_s: float
    train_s: float
    total_wall_s: float
    history: tuple[dict[str, Any], ...] | None = None

    @classmethod
    def of(cls, stats: SweepStats, train_s: float, total_wall_s: float,
           history: tuple[dict[str, Any], ...] | None = None) -> RunTiming:
        """The timing of a sweep's ``stats``."""
        return cls(stats.trained, stats.skipped, stats.wall_s, train_s, total_wall_s, history)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (its fields in order; ``history`` only where kept)."""
        d: dict[str, Any] = {f: getattr(self, f) for f in self.__dataclass_fields__}
        if self.history is None:
            del d["history"]
        else:
            d["history"] = list(self.history)
        return d

class TaskOutput(NamedTuple):
    """What a worker returns for one task: the run file's arrays and metadata to add.

    Attributes:
        arrays: the arrays of the run file.
        meta: fields added to the run file's metadata (beside the task's own).
    """

    arrays: Mapping[str, np.ndarray]
    meta: Mapping[str, Any] = {}


@dataclass(frozen=True)
class TaskKind:
    """How the workers execute the tasks of one kind.

    Attributes:
        name: the :attr:`~abshape.experiments.tasks.RunTask.kind`.
        execute: ``(spec JSON) -> TaskOutput``; a module-level function, so that a process
            pool can send it by reference (its module is imported in the worker).
    """

    name: str
    execute: Callable[[str], TaskOutput]


TASK_KINDS: dict[str, TaskKind] = {}
"""Every registered task kind, by name."""


def register_task_kind(name: str, execute: Callable[[str], TaskOutput]) -> TaskKind:
    """Register the worker function of the tasks of kind ``name`` (twice: the last wins).

    Returns:
        The :class:`TaskKind`.
    """
    kind = TaskKind(name, execute)
    TASK_KINDS[name] = kind
    return kind


def get_task_kind(name: str) -> TaskKind:
    """The registered kind ``name``.

    Raises:
        AbshapeError: for a kind no imported module registered (import its experiment's
            module first).
    """
    return registered(TASK_KINDS, name, "task kind")


def execute_task(kind: str, spec: str) -> TaskOutput:
    """Execute one task of ``kind`` in this process (its registered worker function)."""
    return get_task_kind(kind).execute(spec)


def task_call(kind: str, spec: str) -> Callable[[], TaskOutput]:
    """A call of ``kind``'s worker on ``spec``, resolved here and picklable by reference.

    What the backends send: a process pool or a Ray worker imports the worker's module when it
    unpickles the call, so a kind registered in this process needs no registration there.
    """
    return partial(get_task_kind(kind).execute, spec)


def call(work: Callable[[], TaskOutput]) -> TaskOutput:
    """Run a :func:`task_call` (a module-level function, for the pools)."""
    return work()


@dataclass(frozen=True)
class Stage:
    """One batch of tasks, trained together by :func:`~abshape.experiments.runner.run_pending`.

    Attributes:
        tasks: the tasks (finished ones are skipped).
        pool: ``"thread"`` or ``"process"``; None: the run's choice.
        workers: parallel runs; None: the run's choice.
        order: the sort key of the pending tasks (default: the longest first).
        desc: the progress bar's label (default: the experiment's name).
        unit: what the progress bar counts, ``"step"`` or ``"run"``.
    """

    tasks: Sequence[RunTask]
    pool: str | None = None
    workers: int | None = None
    order: Callable[[RunTask], Any] | None = None
    desc: str | None = None
    unit: str = "step"


@dataclass(frozen=True)
class RunContext:
    """The settings every experiment runs with (the common flags of ``abshape reproduce``).

    Attributes:
        out: the results folder.
        runs: seeds per curve (None: the experiment's own default).
        backend: ``"local"`` or ``"ray"``.
        workers: parallel runs (None: the experiment's default).
        pool: ``"thread"`` or ``"process"`` (None: the experiment's default).
        address: the Ray cluster's address.
        progress: show progress bars.
        on_change: ``"error"`` or ``"rerun"`` for run files of another config.
        command: the command line recorded in the provenance.
    """

    out: Path
    runs: int | None = None
    backend: str = "local"
    workers: int | None = None
    pool: str | None = None
    address: str | None = None
    progress: bool = True
    on_change: str = "error"
    command: str = "abshape reproduce"


@runtime_checkable
class Summary(Protocol):
    """An experiment's typed summary: its JSON form and the files it writes."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (what ``summary.json`` holds)."""
        ...


class ExperimentRun(Protocol):
    """One run of an experiment with its options: its stages, then its summary."""

    def stages(self) -> Iterator[Stage]:
        """The batches of tasks; each is trained before the next is asked for."""
        ...

    def summarize(self, stats: SweepStats) -> Summary:
        """Summarise the runs (``stats``: what the stages trained), write the files."""
        ...


@dataclass(frozen=True)
class ReportPart:
    """An experiment's part of the report.

    Attributes:
        name: the experiment.
        lines: its section's markdown lines (images relative to the results folder).
        verdicts: rows of the report's verdict table (``(claim, measured, verdict)``).
        paper: a part of the paper's reproduction (placed after the tabular figures and
            counted in the verdict table) rather than an experiment beyond it (placed last).
    """

    name: str
    lines: list[str]
    verdicts: tuple[tuple[str, str, str], ...] = ()
    paper: bool = False


class Experiment(Protocol):
    """One entry of the table of experiments (:mod:`abshape.experiments.catalog`).

    Attributes:
        name: ``abshape reproduce NAME``.
        title: one line for listings.
        requires: the pip extra it needs (``abshape`` for none).
        in_all: part of ``abshape reproduce all`` (the tabular figures, one pool).
        options_type: the dataclass of its options (``--set key=value``).
    """

    @property
    def name(self) -> str:
        """``abshape reproduce NAME``."""
        ...

    @property
    def title(self) -> str:
        """One line for listings."""
        ...

    @property
    def requires(self) -> str:
        """The pip extra it needs."""
        ...

    @property
    def in_all(self) -> bool:
        """Part of ``abshape reproduce all``."""
        ...

    @property
    def options_type(self) -> type:
        """The dataclass of its options."""
        ...

    def default_options(self) -> Any:
        """The options it runs with unless told otherwise."""
        ...

    def start(self, options: Any, ctx: RunContext) -> ExperimentRun:
        """Check the options (before any work) and make a run of them."""
        ...

    def report_part(self, out: Path) -> ReportPart | None:
        """Its section of the report from the files under ``out`` (None: nothing there)."""
        ...


EXPERIMENTS: dict[str, Experiment] = {}
"""The table of experiments, by name, in registration order (the report's order)."""


def register_experiment(experiment: Experiment) -> Experiment:
    """Add ``experiment`` to :data:`EXPERIMENTS` (a name taken by another is an error).

    Returns:
        The experiment.
    """
    old = EXPERIMENTS.get(experiment.name)
    if old is not None and old is not experiment:
        raise AbshapeError(f"an experiment named {experiment.name!r} is already registered; "
                           "pick another name")
    EXPERIMENTS[experiment.name] = experiment
    return experiment


__all__ = [
    "EXPERIMENTS",
    "TASK_KINDS",
    "Experiment",
    "ExperimentRun",
    "ReportPart",
    "RunContext",
    "RunTask",
    "RunTiming",
    "Stage",
    "Summary",
    "SweepStats",
    "TaskKind",
    "TaskOutput",
    "call",
    "execute_task",
    "get_task_kind",
    "register_experiment",
    "register_task_kind",
    "run_relpath",
    "task_call",
]

