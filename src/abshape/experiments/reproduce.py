"""``reproduce``: sweep, summarise, plot and report, in one call.

Example::

    from abshape.experiments.experiment_config import load_config
    reproduce([load_config("fig3a")], "results", runs=10)
"""

from __future__ import annotations

import contextlib
import json
import queue
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from abshape.core import AbshapeError, available_cores, wait_written, written_at_once
from abshape.experiments import freshness
from abshape.experiments import provenance as prov
from abshape.experiments.backends import DEFAULT_POOL
from abshape.experiments.experiment_config import ExperimentConfig
from abshape.experiments.plot_pool import PlotJob, draw_plots, figure_jobs, plot_workers
from abshape.experiments.plots import FORMATS, plot_stems
from abshape.experiments.report import warm_report, write_report
from abshape.experiments.results import atomic_write_json
from abshape.experiments.runner import out_lock, run_sweep
from abshape.experiments.summary import summarize_figure
from abshape.experiments.tasks import make_tasks

SUMMARY_FILES = ("summary.json", "analysis.json")
"""What :func:`abshape.experiments.summary.summarize_figure` writes in a figure's folder."""


Summarized = tuple[dict[str, Any], dict[str, Any], list[PlotJob], dict[str, Path]]
"""What :func:`_summarize` returns for one figure."""


def _summarize(config: ExperimentConfig, out: Path, runs: int | None, redone: dict[str, int],
               ) -> Summarized:
    """A figure's summary, rebuilt only where its inputs changed, and its stale plots' jobs.

    :mod:`abshape.experiments.freshness` decides; ``redone`` counts the stages rebuilt. Returns
    (summary, analysis, the plot jobs to draw, name -> PNG path of every plot).
    """
    fig_dir = out / config.name
    tasks = make_tasks(config, runs)
    inputs = freshness.digest("summary", config.to_dict(), len(tasks), freshness.run_files_identity(
        fig_dir, {str(t.relpath()): t.key for t in tasks}))
    if freshness.is_fresh(fig_dir, "summary", inputs):
        summary, analysis = (json.loads((fig_dir / f).read_text(encoding="utf-8"))
                             for f in SUMMARY_FILES)
    else:
        summary, analysis = summarize_figure(config, out, runs, tasks=tasks)
        freshness.record(fig_dir, "summary", inputs, SUMMARY_FILES)
        redone["summaries"] += 1
    stems = plot_stems(config, fig_dir)
    plots = {name: stem.with_suffix(f".{FORMATS[0]}") for name, stem in stems.items()}
    inputs = _plot_inputs(config, fig_dir)
    jobs = [] if freshness.is_fresh(fig_dir, "plots", inputs) else figure_jobs(
        config, summary, fig_dir)
    return summary, analysis, jobs, plots


def _plot_inputs(config: ExperimentConfig, fig_dir: Path) -> str:
    """The digest of what a figure's plots are drawn from (code, config, ``summary.json``)."""
    return freshness.digest("plots", config.to_dict(),
                            (fig_dir / SUMMARY_FILES[0]).read_text(encoding="utf-8"))


class EarlySummaries:
    """Figures summarised on a thread of their own as soon as their runs are written.

    The sweep trains figure after figure in one pool, longest runs first, so most figures have
    all their run files well before the last run ends (in ``reproduce all``, the hierarchy
    figure a third of the way through). :meth:`submit` (the sweep's ``on_figure``) queues a
    figure; the thread waits for its files to have their names
    (:func:`abshape.core.wait_written`), then makes its summary exactly as
    :func:`summarize_and_plot` would after the sweep, with its files written at once
    (:func:`abshape.core.written_at_once`). :meth:`close` returns what was made; a figure
    whose summary failed is left to be made again after the sweep, where its error surfaces.
    With ``report``, the thread first makes what the report needs from the configs alone
    (:func:`abshape.experiments.report.warm_report`).
    """

    def __init__(self, configs: Sequence[ExperimentConfig], out: Path, runs: int | None,
                 redone: dict[str, int], report: bool = False) -> None:
        self.configs = {c.name: c for c in configs}
        self.out, self.runs, self.redone = out, runs, redone
        self.report = report
        self.made: dict[str, Summarized] = {}
        self.queue: queue.SimpleQueue[tuple[str, list[Path]] | None] = queue.SimpleQueue()
        self.stopping = False
        self.thread = threading.Thread(target=self._work, name="abshape-summaries",
                                       daemon=True)
        self.thread.start()

    def submit(self, name: str, files: list[Path]) -> None:
        """Summarise figure ``name`` once its run ``files`` are in place."""
        if name in self.configs:
            self.queue.put((name, files))

    def _work(self) -> None:
        if self.report:
            with contextlib.suppress(Exception):  # the report raises it, after the sweep
                warm_report(list(self.configs.values()))
        with written_at_once():
            while (item := self.queue.get()) is not None:
                if self.stopping:
                    continue
                name, files = item
                try:
                    wait_written(files)
                    self.made[name] = _summarize(self.configs[name], self.out, self.runs,
                                                 self.redone)
                except Exception:  # made again after the sweep, which raises it
                    pass

    def close(self, stop: bool = False) -> dict[str, Summarized]:
        """Wait for the queued figures (``stop``: only the one being made); what was made."""
        self.stopping = stop
        self.queue.put(None)
        self.thread.join()
        return self.made


def summarize_and_plot(configs: Sequence[ExperimentConfig], out: Path, runs: int | None,
                        redone: dict[str, int], workers: int,
                        made: dict[str, Summarized] | None = None,
                        ) -> list[tuple[dict[str, Any], dict[str, Any], dict[str, Path]]]:
    """Every figure's summary (in this process) and stale plots (a pool of ``workers``).

    The plot jobs of a figure go to the pool as soon as its summary is made, so the summaries
    of the next figures overlap the drawing (:func:`abshape.experiments.plot_pool.draw_plots`).
    ``made``: the figures already summarised during the sweep (:class:`EarlySummaries`).
    """
    done: list[tuple[dict[str, Any], dict[str, Any], dict[str, Path]]] = []
    stale: dict[str, ExperimentConfig] = {}
    made = made or {}

    def jobs() -> Iterator[PlotJob]:
        for c in configs:
            summary, analysis, todo, plots = made.get(c.name) or _summarize(c, out, runs,
                                                                            redone)
            done.append((summary, analysis, plots))
            if todo:
                stale[c.name] = c
            yield from todo

    for _ in draw_plots(jobs(), workers):
        pass
    for name, c in stale.items():
        fig_dir = out / name
        freshness.record(fig_dir, "plots", _plot_inputs(c, fig_dir), [
            stem.with_suffix(f".{ext}") for stem in plot_stems(c, fig_dir).values()
            for ext in FORMATS])
        redone["plots"] += 1
    return done


_summarize_and_plot = summarize_and_plot  # its name in benchmarks/bench_reproduce.py


def reproduce(configs: Sequence[ExperimentConfig], out: str | Path, runs: int | None = None,
              backend: str = "local", workers: int | None = None, pool: str = DEFAULT_POOL,
              address: str | None = None, progress: bool = True, on_change: str = "error",
              command: str = "abshape reproduce", report: bool = True) -> dict[str, Any]:
    """Train what is missing, then write every summary, plot and the report.

    Besides the figures' folders it writes ``OUT/timing.json`` and ``OUT/provenance.json``
    (versions, git commit, machine, command line: :mod:`abshape.experiments.provenance`).

    Returns:
        A JSON-ready dict: timing, per-figure summary paths and verdicts, report paths, and the
        provenance.
    """
    if not configs:
        raise AbshapeError("nothing to reproduce: give at least one experiment")
    out = Path(out)
    with out_lock(out):
        return _reproduce(configs, out, runs, backend, workers, pool, address, progress,
                          on_change, command, report)


def _reproduce(configs: Sequence[ExperimentConfig], out: Path, runs: int | None, backend: str,
               workers: int | None, pool: str, address: str | None, progress: bool,
               on_change: str, command: str, report: bool) -> dict[str, Any]:
    t0 = time.perf_counter()
    provenance = prov.collect(command)
    redone = {"summaries": 0, "plots": 0}
    early = EarlySummaries(configs, out, runs, redone, report)
    try:
        stats = run_sweep(configs, out, runs, backend, workers, pool, address, progress,
                          on_change, on_figure=early.submit)
    except BaseException:
        early.close(stop=True)
        raise
    t_train = time.perf_counter()
    made = early.close()
    summaries: dict[str, dict[str, Any]] = {}
    figures: dict[str, Any] = {}
    done = summarize_and_plot(configs, out, runs, redone, plot_workers(workers), made)
    for c, (summary, analysis, plots) in zip(configs, done, strict=True):
        summaries[c.name] = summary
        figures[c.name] = {
            "summary": str(out / c.name / "summary.json"),
            "plots": {k: str(v) for k, v in plots.items()},
            "verdicts": [{"text": cl["text"], "verdict": cl["verdict"]}
                         for cl in analysis["claims"]],
            "episodes_to_optimum_iqm": {k: v["episodes_to_optimum_iqm"]["iqm"]
                                        for k, v in summary.items()},
        }
    timing = {
        "command": command,
        "backend": backend,
        "workers": workers or available_cores(),
        "pool": pool if backend == "local" else None,
        "runs_trained": stats.trained,
        "runs_skipped": stats.skipped,
        "runs_shared": stats.shared,
        "env_steps_trained": stats.steps,
        "train_wall_s": stats.wall_s,
        "summaries_plots_s": 0.0,
        "total_wall_s": 0.0,
        "figures": len(configs),
        "summaries_rebuilt": redone["summaries"],
        "plots_rebuilt": redone["plots"],
    }
    timing["summaries_plots_s"] = time.perf_counter() - t_train
    timing["total_wall_s"] = time.perf_counter() - t0
    result: dict[str, Any] = {"out": str(out), "timing": timing, "figures": figures,
                              "provenance": provenance}
    if report:
        md, html_path = write_report(configs, out, timing, provenance=provenance)
        timing["total_wall_s"] = time.perf_counter() - t0
        result["report"] = {"markdown": str(md), "html": str(html_path)}
    else:
        atomic_write_json(out / "provenance.json", provenance)
    atomic_write_json(out / "timing.json", timing)
    return result
