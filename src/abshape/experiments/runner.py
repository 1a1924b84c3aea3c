"""Run sweeps with resume: every finished run is one file, written atomically.

Layout of an output folder::

    OUT/FIG/config.json               the resolved config of the last sweep
    OUT/FIG/runs/CURVE/seed-0003.npz  one run (RunResult arrays + potential + metadata)
    OUT/FIG/summary.json              per-curve metrics (see abshape.experiments.summary)
    OUT/FIG/analysis.json             claims, verdicts, comparisons
    OUT/FIG/FIG_episodes.png|svg, FIG_steps.png|svg
    OUT/report.md, OUT/report.html

Resume: a run whose file exists and records the same task key (the SHA-256 of its full spec) is
skipped. A file with another key was made by a different config: by default that is an error
naming the file (``on_change="error"``), because mixing runs of two configs in one summary would
be silent corruption; ``on_change="rerun"`` retrains and overwrites those runs instead.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from abshape.core import AbshapeError, flushed_in_background, progress_bar
from abshape.experiments.backends import DEFAULT_POOL, run_tasks
from abshape.experiments.experiment_config import ExperimentConfig
from abshape.experiments.protocol import Experiment, ExperimentRun, RunContext, Stage
from abshape.experiments.protocol import SweepStats as SweepStats  # its documented home
from abshape.experiments.results import (
    META_KEY,
    atomic_write_json,
    load_arrays,
    load_run_meta,
    remove_temporaries,
    save_run,
)
from abshape.experiments.tasks import RunTask, make_tasks
from abshape.history import legacy_key_matches
from abshape.validation import check_choice

ON_CHANGE = ("error", "rerun")


@contextlib.contextmanager
def out_lock(out: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``OUT/.lock`` (released by the OS even on SIGKILL).

    Two sweeps writing into one folder would delete each other's temporaries; the second one
    fails fast instead.
    """
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".lock", "a") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as err:
            raise AbshapeError(
                f"another abshape sweep is writing into {out}; wait for it or use another --out"
            ) from err
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def run_path(out: Path, task: RunTask) -> Path:
    """Where a task's run file lives."""
    return out / task.figure / task.relpath()


def finished(path: Path, keys: str | Sequence[str], on_change: str, key_field: str = "key",
             legacy_keys: Sequence[str] = ()) -> bool:
    """Whether ``path`` holds a finished run made with one of ``keys``: the one resume rule.

    Every pipeline resumes by it (:func:`run_pending`): the tabular sweeps, fig6 and fig6-grid
    with ``key`` (the task spec's SHA-256); the run files fig6 and fig6-grid wrote before
    recorded only ``settings_hash`` (:func:`abshape.history.short_hash`), accepted
    through ``legacy_keys`` (:func:`abshape.history.legacy_key_matches`).

    Args:
        path: the run file.
        keys: the key (or keys) a finished run of the current config may record.
        on_change: ``"error"``: a file with another key, or an unreadable one, is an error
            naming it; ``"rerun"``: such a file is not finished (it is retrained, overwritten).
        key_field: the metadata field that holds the key.
        legacy_keys: older keys of the same settings, recorded as ``settings_hash``.

    Raises:
        AbshapeError: with ``on_change="error"``, for a file of another config.
    """
    accepted = (keys,) if isinstance(keys, str) else tuple(keys)
    if not path.exists():
        return False
    try:
        meta = load_run_meta(path)
    except AbshapeError:
        # Only complete files ever get the final name; an unreadable one was damaged afterwards.
        if on_change == "rerun":
            return False
        raise
    if meta.get(key_field) in accepted or legacy_key_matches(meta, legacy_keys):
        return True
    if on_change == "rerun":
        return False
    raise AbshapeError(
        f"{path} was trained with a different config (key {str(meta.get(key_field))[:12]}..., "
        f"the current config gives {accepted[0][:12]}...); use a fresh --out, delete the old "
        "runs, or pass --on-change rerun to retrain the changed runs"
    )


def task_finished(out: Path, task: RunTask, on_change: str) -> bool:
    """Whether ``task``'s run file under ``out`` is finished (:func:`finished`, its keys)."""
    return finished(run_path(out, task), task.key, on_change, legacy_keys=task.legacy_keys)


def run_sweep(configs: Sequence[ExperimentConfig], out: str | Path, runs: int | None = None,
              backend: str = "local", workers: int | None = None, pool: str = DEFAULT_POOL,
              address: str | None = None, progress: bool = True, on_change: str = "error",
              on_figure: Callable[[str, list[Path]], None] | None = None) -> SweepStats:
    """Train every missing run of ``configs`` into ``out``, longest runs first.

    All figures share one pool, so both cores stay busy to the end of the whole sweep.

    Args:
        configs: the experiments.
        out: the output folder.
        runs: seeds per curve (default: each config's ``runs``).
        backend: ``"local"`` or ``"ray"``.
        workers: parallel runs, one pool for all the figures (default: all cores).
        pool: ``"thread"`` or ``"process"`` for the local backend.
        address: Ray cluster address (ray backend).
        progress: show a tqdm bar on stderr.
        on_change: ``"error"`` or ``"rerun"`` for run files made by another config.
        on_figure: called with a figure's name and run files once they are all written
            (:func:`run_pending`).

    Returns:
        The :class:`SweepStats`.
    """
    check_choice("on_change", on_change, ON_CHANGE)
    out = Path(out)
    figures = [(config.name, prepare_figure(config, out, runs)) for config in configs]
    return run_pending(figures, out, backend, workers, pool, address, progress, on_change,
                       on_figure=on_figure)


def prepare_figure(config: ExperimentConfig, out: Path, runs: int | None) -> list[RunTask]:
    """A tabular figure's tasks, its folder made ready: temporaries gone, ``config.json``."""
    tasks = make_tasks(config, runs)
    fig_dir = out / config.name
    remove_temporaries(fig_dir)
    atomic_write_json(fig_dir / "config.json", {**config.to_dict(), "runs": len(tasks)
                                                // len(config.curves)}, keep_if_same=True)
    return tasks


def run_pending(figures: Sequence[tuple[str, Sequence[RunTask]]], out: str | Path,
                backend: str = "local", workers: int | None = None, pool: str = DEFAULT_POOL,
                address: str | None = None, progress: bool = True, on_change: str = "error",
                desc: str = "reproduce", order: Callable[[RunTask], Any] | None = None,
                unit: str = "step", on_figure: Callable[[str, list[Path]], None] | None = None,
                ) -> SweepStats:
    """Train the tasks whose run files are not finished (:func:`task_finished`), longest first.

    The one resume-and-train loop of every experiment (:mod:`abshape.experiments.protocol`):
    the tabular figures (:func:`run_sweep`), fig6 and fig6-grid, ``scaling`` and ``envs``, each
    task executed by its kind's worker. Each result is written atomically as soon as it
    arrives, with the task's metadata (:meth:`RunTask.file_meta`) and the worker's; the task's
    ``scratch`` files are removed after. Tasks that are the same run (:func:`shared_runs`)
    are trained once and written for each.

    Args:
        figures: (figure name, its tasks) pairs.
        out: the output folder.
        backend: ``"local"`` or ``"ray"``.
        workers: parallel runs (default: all cores).
        pool: ``"thread"`` or ``"process"`` for the local backend.
        address: Ray cluster address (ray backend).
        progress: show a tqdm bar on stderr.
        on_change: ``"error"`` or ``"rerun"`` for run files made by another config.
        desc: the progress bar's label.
        order: the sort key of the pending tasks (default: the most env steps first).
        unit: what the progress bar counts: ``"step"`` (env steps) or ``"run"`` (runs, for
            experiments whose runs differ in speed more than in steps: ``envs``' SB3 curves).
        on_figure: called ``(figure name, its run files)`` in this thread as soon as every
            run file of a figure is written or was finished before, while the other figures
            train on. Its files may still be on their way to their names: read them after
            :func:`abshape.core.wait_written`.

    Returns:
        The :class:`SweepStats`.
    """
    check_choice("on_change", on_change, ON_CHANGE)
    out = Path(out)
    stats = SweepStats()
    pending: list[RunTask] = []
    done: dict[tuple[str, str], RunTask] = {}
    for name, tasks in figures:
        stats.per_figure[name] = stats.per_figure.get(name, 0) + len(tasks)
        for t in tasks:
            stats.tasks += 1
            if task_finished(out, t, on_change):
                stats.skipped += 1
                if not t.scratch:
                    done.setdefault((t.kind, t.spec), t)
            else:
                pending.append(t)
    pending = _copy_finished(out, pending, done, stats)
    pending.sort(key=order or (lambda t: -t.total_steps))
    unique, copies = shared_runs(pending)
    complete = _Completion(figures, pending, out, on_figure)
    start = time.perf_counter()
    bar = _bar(unique, stats, desc, unit) if progress and unique else None
    saved_scratch: list[str] = []
    try:
        with flushed_in_background():  # each file still lands only once on disk
            for task, output in run_tasks(unique, backend, workers, pool, address):
                same = copies.get(task, [])
                for each in (task, *same):
                    _save(out, each, output.arrays, output.meta)
                    complete.saved(each)
                stats.trained += 1 + len(same)
                stats.shared += len(same)
                saved_scratch.extend(task.scratch)
                stats.steps += task.total_steps
                if bar is not None:
                    bar.update(task.total_steps if unit == "step" else 1)
                    bar.set_postfix_str(f"runs {stats.skipped + stats.trained}/{stats.tasks}",
                                        refresh=False)
    finally:
        for scratch in saved_scratch:  # only once the run files are in place
            Path(scratch).unlink(missing_ok=True)
        stats.wall_s = time.perf_counter() - start
        if bar is not None:
            bar.close()
    return stats


class _Completion:
    """Which figures of a sweep have all their run files; tells ``on_figure`` when one does."""

    def __init__(self, figures: Sequence[tuple[str, Sequence[RunTask]]],
                 pending: Sequence[RunTask], out: Path,
                 on_figure: Callable[[str, list[Path]], None] | None) -> None:
        self.on_figure = on_figure
        self.owner: dict[int, str] = {}
        self.files: dict[str, list[Path]] = {}
        self.left: dict[str, int] = {}
        if on_figure is None:
            return
        waiting = {id(t) for t in pending}
        for name, tasks in figures:
            self.files.setdefault(name, []).extend(run_path(out, t) for t in tasks)
            self.left.setdefault(name, 0)
            for t in tasks:
                if id(t) in waiting:
                    self.owner[id(t)] = name
                    self.left[name] += 1
        for name, left in self.left.items():
            if left == 0:
                on_figure(name, self.files[name])

    def saved(self, task: RunTask) -> None:
        """``task``'s run file is written."""
        name = self.owner.pop(id(task), None)
        if name is None or self.on_figure is None:
            return
        self.left[name] -= 1
        if self.left[name] == 0:
            self.on_figure(name, self.files[name])


def _save(out: Path, task: RunTask, arrays: Any, worker_meta: Mapping[str, Any]) -> None:
    """Write ``task``'s run file: the arrays, its metadata and the worker's (the one format)."""
    save_run(run_path(out, task), arrays, meta={**task.file_meta(), **worker_meta})


def _copy_finished(out: Path, pending: Sequence[RunTask], done: dict[tuple[str, str], RunTask],
                   stats: SweepStats) -> list[RunTask]:
    """Write each pending task that is the same run as a finished one from its file; the rest.

    The resume of :func:`shared_runs`: ``reproduce fig3b`` then ``reproduce all`` into one
    folder reads fig3b's shaped runs for the hierarchy figure instead of training them again.
    """
    left: list[RunTask] = []
    for t in pending:
        source = None if t.scratch else done.get((t.kind, t.spec))
        if source is None:
            left.append(t)
            continue
        arrays = load_arrays(run_path(out, source))
        old = json.loads(str(arrays.pop(META_KEY)))
        own = source.file_meta()
        _save(out, t, arrays, {k: v for k, v in old.items() if k not in own})
        stats.trained += 1
        stats.shared += 1
    return left


def shared_runs(tasks: Sequence[RunTask]) -> tuple[list[RunTask], dict[RunTask, list[RunTask]]]:
    """The tasks to train, and for each the other tasks that are the same run.

    Two tasks of one kind with the same spec are the same computation (a worker reads nothing
    but its kind and spec, and every run's randomness comes from its spec's seed), so the result
    of the first is written for both: ``reproduce all`` trains 170 distinct runs for its 220
    files (fig3b's shaped curve is the hierarchy figure's, fig4b's curves are fig4a's and
    fig7's). A task that leaves scratch files trains on its own.

    Example:
        >>> from abshape.experiments.protocol import RunTask
        >>> a, b = (RunTask(f, "c", 0, 0, '{"x":1}', "k", 10) for f in ("f1", "f2"))
        >>> unique, copies = shared_runs([a, b])
        >>> [t.figure for t in unique], [t.figure for t in copies[a]]
        (['f1'], ['f2'])
    """
    first: dict[tuple[str, str], RunTask] = {}
    unique: list[RunTask] = []
    copies: dict[RunTask, list[RunTask]] = {}
    for t in tasks:
        same = None if t.scratch else first.setdefault((t.kind, t.spec), t)
        if same is None or same is t:
            unique.append(t)
        else:
            copies.setdefault(same, []).append(t)
    return unique, copies


def _bar(pending: Sequence[RunTask], stats: SweepStats, desc: str, unit: str) -> Any:
    if unit == "run":
        return progress_bar(len(pending), desc, "run")
    bar = progress_bar(sum(t.total_steps for t in pending), desc, "step", unit_scale=True,
                       smoothing=0.1)
    bar.set_postfix_str(f"runs {stats.skipped}/{stats.tasks}", refresh=False)
    return bar


def run_stages(name: str, stages: Iterable[Stage], ctx: RunContext) -> SweepStats:
    """Train each stage's pending tasks (:func:`run_pending`), one stage after the other.

    A stage's own ``pool``, ``workers`` and ``order`` win over ``ctx``'s; the stats add up.
    """
    stats = SweepStats()
    for stage in stages:
        stats.add(run_pending([(name, stage.tasks)], ctx.out, ctx.backend,
                              stage.workers or ctx.workers, stage.pool or ctx.pool or DEFAULT_POOL,
                              ctx.address, ctx.progress, ctx.on_change, stage.desc or name,
                              stage.order, stage.unit))
    return stats


def run_experiment(experiment: Experiment, options: Any, ctx: RunContext) -> dict[str, Any]:
    """Run (or resume) one experiment into ``ctx.out``: its stages, then its summary.

    The generic driver of :mod:`abshape.experiments.protocol`: the options are checked
    (:meth:`~abshape.experiments.protocol.Experiment.start`) before any work, then
    :func:`drive` runs it.

    Returns:
        The summary's JSON object.
    """
    check_choice("on_change", ctx.on_change, ON_CHANGE)
    return drive(experiment.name, experiment.start(options, ctx), ctx)


def drive(name: str, run: ExperimentRun, ctx: RunContext) -> dict[str, Any]:
    """Train ``run``'s stages (:func:`run_stages`) and summarise it, ``ctx.out`` locked.

    Returns:
        The summary's JSON object.
    """
    with out_lock(ctx.out):
        stats = run_stages(name, run.stages(), ctx)
        return run.summarize(stats).to_dict()
