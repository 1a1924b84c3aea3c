"""Draw many figures at once: a process pool over plot jobs, matplotlib imported once per worker.

A figure costs about 0.45 s of CPU (its PNG and its SVG are each drawn in full), and
``reproduce all`` draws 15 of them: serially, that was most of its time after training. Here
each :class:`PlotJob` (one figure of one experiment) is drawn by a worker process;
:func:`draw_plots` takes the jobs as an iterable and hands each to the pool as soon as it is
made, so the caller can compute the next figure's summary while the workers draw.

The workers are forked (they start at once, with abshape and numpy already imported, and do not
import the caller's main module; ``forkserver`` where other threads run, see :func:`_context`),
and each imports matplotlib (Agg) once, before its first job. A figure's bytes do not depend on
the process that draws it (:func:`abshape.experiments.plots.save_figure`): the pool writes the
same files as a serial loop, which is what ``workers=1`` runs.

A figure drawn before from the same inputs is copied from the plot cache instead
(:mod:`abshape.experiments.plot_cache`; ``ABSHAPE_PLOT_CACHE=off`` turns it off): when every
figure is cached, no worker starts and matplotlib is not imported.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import sys
import threading
from collections.abc import Iterable, Iterator, Mapping
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from abshape.experiments.experiment_config import ExperimentConfig


@dataclass(frozen=True)
class PlotJob:
    """One figure to draw: which experiment, from which summary, which kind, where.

    Attributes:
        config: the experiment.
        summary: its ``summary.json`` (curve name -> curve summary dict).
        kind: ``returns``, ``episodes`` or ``steps``
            (:func:`~abshape.experiments.plots.draw_figure`).
        stem: the output path without suffix (each format of
            :data:`abshape.experiments.plots.FORMATS` is written next to it).
    """

    config: ExperimentConfig
    summary: Mapping[str, Any]
    kind: str
    stem: Path
    summary_digest: str | None = field(default=None, compare=False)


def figure_jobs(config: ExperimentConfig, summary: Mapping[str, Any], fig_dir: Path,
                ) -> list[PlotJob]:
    """The jobs of every figure of one experiment (:func:`~abshape.experiments.plots.plot_stems`).

    Example:
        >>> from abshape.experiments.experiment_config import load_config
        >>> [(j.kind, j.stem.name) for j in figure_jobs(load_config("fig3a"), {}, Path("o"))]
        [('episodes', 'fig3a_episodes'), ('steps', 'fig3a_steps')]
    """
    from abshape.experiments.plot_cache import summary_digest
    from abshape.experiments.plots import plot_stems

    digest = summary_digest(summary)  # once for the experiment's figures (the cache's key)
    return [PlotJob(config, summary, kind, stem, digest)
            for kind, stem in plot_stems(config, fig_dir).items()]


def draw_job(job: PlotJob, store_as: tuple[Path, str] | None = None) -> list[Path]:
    """Draw and save one job's figure; returns the files written (PNG first).

    ``store_as``: ``(cache folder, key)`` to keep a copy of the files in the plot cache
    (:func:`abshape.experiments.plot_cache.store`).
    """
    from abshape.experiments import plots

    files = plots.save_figure(plots.draw_figure(job.config, dict(job.summary), job.kind),
                              job.stem)
    if store_as is not None:
        from abshape.experiments.plot_cache import store

        store(*store_as, files)
    return files


def job_key(job: PlotJob) -> str:
    """The plot cache's key of a job (:func:`abshape.experiments.plot_cache.plot_key`)."""
    from abshape.experiments.plot_cache import plot_key
    from abshape.experiments.plots import FORMATS

    return plot_key(job.kind, job.config.to_dict(), job.summary, FORMATS, job.summary_digest)


def _cached(job: PlotJob, root: Path | None) -> tuple[tuple[Path, str] | None, list[Path] | None]:
    """``(where to store the job's files, the files copied from the cache or None)``."""
    if root is None:
        return None, None
    from abshape.experiments.plot_cache import fetch
    from abshape.experiments.plots import FORMATS

    key = job_key(job)
    return (root, key), fetch(root, key, job.stem, FORMATS)


def _warm_worker(umask: int) -> None:
    """Take the caller's umask and import matplotlib (Agg) before the first job, once per worker.

    The umask: a forkserver worker would otherwise keep the server's, the one of the first pool
    this process made, and write its images with another mode than the caller's other files.
    """
    import os

    from abshape.experiments import plots

    os.umask(umask)
    plots._pyplot()


def current_umask() -> int:
    """This process's umask, read without changing it where Linux shows it (else set and reset).

    Example:
        >>> 0 <= current_umask() <= 0o777
        True
    """
    import os

    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:  # pragma: no cover - not Linux
        pass
    mask = os.umask(0o022)  # pragma: no cover - not Linux
    os.umask(mask)  # pragma: no cover - not Linux
    return mask  # pragma: no cover - not Linux


def _other_threads() -> list[threading.Thread]:
    """The threads besides this one that a fork could copy in the middle of their work.

    tqdm's monitor thread (it lives on once a progress bar has been made, in ``reproduce`` and in
    a test session) is not one of them while no bar is open: it then only waits on an event
    and takes tqdm's own lock, which the workers never use.
    """
    monitor = getattr(sys.modules.get("tqdm._monitor"), "TMonitor", ())
    return [t for t in threading.enumerate() if t is not threading.current_thread() and not (
        isinstance(t, monitor) and not getattr(t.tqdm_cls, "_instances", True))]


def _context() -> Any:
    """``fork`` where this process runs no other thread, else ``forkserver`` (or ``spawn``).

    A forked worker starts at once and imports nothing again, and it does not import the
    caller's main module (``forkserver`` and ``spawn`` workers do, so an unguarded script
    calling ``reproduce`` would run again in each). With other threads alive (a Ray client),
    forking could copy a lock some thread holds: then ``forkserver`` starts clean workers.
    An idle tqdm monitor does not count (:func:`_other_threads`).
    """
    methods = mp.get_all_start_methods()
    if "fork" in methods and not _other_threads() and "ray" not in sys.modules:
        return mp.get_context("fork")
    if "forkserver" not in methods:  # pragma: no cover - Windows
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])  # no effect once the server runs
    return ctx


def draw_plots(jobs: Iterable[PlotJob], workers: int = 1, cache: Path | bool = True,
               ) -> Iterator[tuple[PlotJob, list[Path]]]:
    """Draw every job, ``workers`` at a time; yields ``(job, files)`` in the jobs' order.

    ``jobs`` is read lazily: with a pool, each job is submitted as soon as the iterable yields
    it (the caller's work between two jobs overlaps the drawing). ``workers=1`` draws in this
    process, one job after the other. ``cache``: the plot cache's folder; True (the default)
    for :func:`abshape.experiments.plot_cache.cache_dir`, False for none. A cached job is
    copied in this process; the pool starts at the first job that must be drawn.

    Example:
        >>> list(draw_plots([], workers=2))
        []
    """
    from abshape.experiments.plot_cache import cache_dir

    root = cache_dir() if cache is True else cache or None
    if workers <= 1:
        for job in jobs:
            store_as, hit = _cached(job, root)
            yield job, hit if hit is not None else draw_job(job, store_as)
        return
    pending: list[tuple[PlotJob, Future[list[Path]] | list[Path]]] = []
    with contextlib.ExitStack() as stack:
        pool: ProcessPoolExecutor | None = None
        for job in jobs:
            store_as, hit = _cached(job, root)
            if hit is not None:
                pending.append((job, hit))
                continue
            if pool is None:
                pool = stack.enter_context(ProcessPoolExecutor(
                    max_workers=workers, mp_context=_context(), initializer=_warm_worker,
                    initargs=(current_umask(),)))
            pending.append((job, pool.submit(draw_job, job, store_as)))
        for job, made in pending:
            yield job, made if isinstance(made, list) else made.result()


def plot_workers(workers: int | None = None) -> int:
    """Worker processes for :func:`draw_plots`: ``workers``, by default every available core.

    Example:
        >>> plot_workers(3)
        3
    """
    from abshape.core import available_cores

    return max(1, workers if workers is not None else available_cores())
