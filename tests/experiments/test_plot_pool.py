"""The plot pool: the same files as the serial loop, in the jobs' order, read lazily."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from tests.experiments.test_plots import fake_summary

from abshape.experiments.experiment_config import load_config
from abshape.experiments.plot_pool import PlotJob, draw_plots, figure_jobs, plot_workers
from abshape.experiments.plots import FORMATS, plot_figure


@pytest.fixture(autouse=True)
def _no_plot_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every figure here is drawn (by a worker where the test says so), none copied."""
    monkeypatch.setenv("ABSHAPE_PLOT_CACHE", "off")


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_pool_writes_the_bytes_of_the_serial_loop(tmp_path):
    """Two workers draw fig4b's three figures (each kind once): the files of plot_figure."""
    jobs: list[PlotJob] = []
    for name in ("fig4b",):  # the three kinds: returns, episodes, steps
        c = load_config(name)
        s = fake_summary(c, {c.curve_names[0]: 50.0}, 3000, float(c.ground.time_limit))
        if name == "fig4b":
            for curve in s.values():
                curve["returns_before_first_goal"] = [[-1.0, -2.0, -1.5], [-0.5, -1.0]]
        plot_figure(c, s, tmp_path / "serial" / name)
        jobs += figure_jobs(c, s, tmp_path / "pool" / name)
    made = list(draw_plots(iter(jobs), workers=2))
    assert [job for job, _ in made] == jobs  # the jobs' order
    assert [[p.suffix for p in files] for _, files in made] == [[f".{e}" for e in FORMATS]] * 3
    serial, pool = _files(tmp_path / "serial"), _files(tmp_path / "pool")
    assert len(serial) == 2 * 3 and serial == pool


def test_jobs_are_submitted_as_they_are_made(tmp_path):
    """The iterable is consumed while the pool draws; one worker draws in this process."""
    c = load_config("fig3a")
    s = fake_summary(c, {}, 1000, float(c.ground.time_limit))
    seen: list[str] = []

    def jobs():
        for job in figure_jobs(c, s, tmp_path):
            seen.append(job.kind)
            yield job

    out = draw_plots(jobs(), workers=1)
    assert seen == []  # lazy
    first = next(out)
    assert seen == ["episodes"] and first[1][0].exists()
    assert [j.kind for j, _ in out] == ["steps"]


def test_unknown_kind_and_workers():
    c = load_config("fig3a")
    with pytest.raises(ValueError, match="unknown figure kind 'bars'"):
        list(draw_plots([PlotJob(c, {}, "bars", Path("x"))]))
    assert plot_workers(1) == 1 and plot_workers() >= 1


def test_workers_fork_unless_other_threads_run(monkeypatch):
    """Forked workers do not import the caller's main module; with a thread alive: forkserver."""
    import multiprocessing as mp
    import sys
    import threading

    from abshape.experiments.plot_pool import _context, _other_threads

    # the pool's own rule for other threads: an idle tqdm monitor, which a test of a progress
    # bar earlier in this process leaves alive, is none (test_an_idle_progress_bar_monitor...)
    if "fork" not in mp.get_all_start_methods() or _other_threads():
        pytest.skip("needs fork and no other thread")
    monkeypatch.delitem(sys.modules, "ray", raising=False)  # a Ray test earlier in the session
    assert _context().get_start_method() == "fork"
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert _context().get_start_method() == "forkserver"
    finally:
        stop.set()
        other.join()


@pytest.mark.parametrize("start", ["fork", "forkserver"])
def test_workers_write_with_the_callers_umask(tmp_path, monkeypatch, start):
    """Images get 0o666 less the caller's umask, whichever way the workers start."""
    import multiprocessing as mp
    import os

    from abshape.experiments import plot_pool

    if start not in mp.get_all_start_methods():
        pytest.skip(f"no {start}")
    monkeypatch.setattr(plot_pool, "_context", lambda: mp.get_context(start))
    c = load_config("fig3a")
    s = fake_summary(c, {}, 1000, float(c.ground.time_limit))
    old = os.umask(0o077)
    try:
        assert plot_pool.current_umask() == 0o077
        made = [p for _, files in draw_plots(figure_jobs(c, s, tmp_path), workers=2)
                for p in files]
    finally:
        os.umask(old)
    assert {oct(p.stat().st_mode & 0o777) for p in made} == {oct(0o600)}


def test_an_idle_progress_bar_monitor_still_forks():
    """tqdm's monitor thread lives on after a bar closes: it is no reason for forkserver."""
    import multiprocessing as mp
    import threading

    from tqdm import tqdm

    from abshape.experiments.plot_pool import _context, _other_threads

    others = [t for t in threading.enumerate()[1:] if t.name != "tqdm_monitor"]
    if "fork" not in mp.get_all_start_methods() or others:
        pytest.skip("needs fork and no other thread")
    with open(os.devnull, "w") as sink, tqdm(total=1, file=sink) as bar:
        assert tqdm.monitor is not None and tqdm.monitor.is_alive()
        assert _other_threads() == [tqdm.monitor]  # a bar is open: the monitor may write
        bar.update(1)
    assert tqdm.monitor.is_alive() and _other_threads() == []
    assert _context().get_start_method() == "fork"
