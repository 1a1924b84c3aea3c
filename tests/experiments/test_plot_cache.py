"""The plot cache: a figure drawn once is copied, byte for byte, wherever its inputs come back."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
from tests.experiments.test_plots import fake_summary

from abshape.experiments import plot_cache, plot_pool, plots
from abshape.experiments.experiment_config import load_config
from abshape.experiments.plot_pool import draw_plots, figure_jobs, job_key
from abshape.experiments.plots import FORMATS, plot_figure


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def fig3a() -> tuple[Any, dict[str, Any]]:
    c = load_config("fig3a")
    return c, fake_summary(c, {c.curve_names[0]: 50.0}, 3000, float(c.ground.time_limit))


class FakeDrawing:
    """``plots.draw_figure``/``save_figure`` replaced: files named by the figure, counted."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.drawn: list[str] = []
        monkeypatch.setattr(plots, "draw_figure", lambda c, s, kind: (c.name, kind, len(s)))
        monkeypatch.setattr(plots, "save_figure", self.save)

    def save(self, fig: Any, stem: Path) -> list[Path]:
        self.drawn.append(stem.name)
        stem.parent.mkdir(parents=True, exist_ok=True)
        for ext in FORMATS:
            stem.with_suffix(f".{ext}").write_text(f"{fig} {ext}")
        return [stem.with_suffix(f".{ext}") for ext in FORMATS]


def test_a_copy_is_the_drawn_bytes_and_nothing_is_drawn_again(tmp_path, monkeypatch, fig3a):
    """Real drawing: the copies (serially and with workers=2) are plot_figure's own bytes."""
    c, s = fig3a
    jobs = [j for j in figure_jobs(c, s, tmp_path / "a") if j.kind == "steps"]
    cache = tmp_path / "cache"
    plot_figure(c, s, tmp_path / "plain")  # drawn without the cache: the reference bytes
    first = [files for _, files in draw_plots(jobs, cache=cache)]
    assert sorted(p.name for p in cache.iterdir()) == [f"{job_key(jobs[0])}.{e}" for e in FORMATS]

    def no_drawing(*_: object) -> None:
        raise AssertionError("a cached figure was drawn")

    monkeypatch.setattr(plot_pool, "draw_job", no_drawing)
    for workers in (1, 2):  # no pool starts when every job is cached
        again = [files for _, files in draw_plots(
            [j for j in figure_jobs(c, s, tmp_path / f"b{workers}") if j.kind == "steps"],
            workers=workers, cache=cache)]
        assert [[p.name for p in f] for f in again] == [[p.name for p in f] for f in first]
        assert _files(tmp_path / f"b{workers}") == _files(tmp_path / "a") == {
            name: blob for name, blob in _files(tmp_path / "plain").items() if "steps" in name}


def test_changed_inputs_miss_and_a_half_entry_is_drawn_again(tmp_path, monkeypatch, fig3a):
    c, s = fig3a
    fake = FakeDrawing(monkeypatch)
    jobs = figure_jobs(c, s, tmp_path / "a")
    other = fake_summary(c, {}, 3000, float(c.ground.time_limit))
    keys = {job_key(j) for j in jobs} | {job_key(j) for j in figure_jobs(c, other, tmp_path)}
    keys |= {job_key(j) for j in figure_jobs(load_config("fig3b"), s, tmp_path)}
    assert len(keys) == 6  # another summary, kind or config: another key
    cache = tmp_path / "cache"
    list(draw_plots(jobs, cache=cache))
    list(draw_plots(figure_jobs(c, s, tmp_path / "b"), cache=cache))
    assert fake.drawn == ["fig3a_episodes", "fig3a_steps"]  # drawn once
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    key = job_key(jobs[0])
    (cache / f"{key}.svg").unlink()
    assert plot_cache.fetch(cache, key, tmp_path / "x", FORMATS) is None
    assert not (tmp_path / "x.png").exists()  # nothing written on a miss
    list(draw_plots(figure_jobs(c, s, tmp_path / "c"), cache=cache))
    assert fake.drawn[2:] == ["fig3a_episodes"] and (cache / f"{key}.svg").is_file()


def test_off_and_where(tmp_path, monkeypatch, fig3a):
    c, s = fig3a
    fake = FakeDrawing(monkeypatch)
    monkeypatch.setenv("ABSHAPE_PLOT_CACHE", "OFF")
    assert plot_cache.cache_dir() is None
    list(draw_plots(figure_jobs(c, s, tmp_path / "o")))
    list(draw_plots(figure_jobs(c, s, tmp_path / "o")))
    assert len(fake.drawn) == 4  # no cache: drawn each time
    monkeypatch.setenv("ABSHAPE_PLOT_CACHE", str(tmp_path / "c"))
    assert plot_cache.cache_dir() == tmp_path / "c"
    list(draw_plots(figure_jobs(c, s, tmp_path / "o"), cache=False))
    assert not (tmp_path / "c").exists()
    list(draw_plots(figure_jobs(c, s, tmp_path / "o")))  # the default: the variable's folder
    assert len(list((tmp_path / "c").iterdir())) == 2 * len(FORMATS)
    monkeypatch.delenv("ABSHAPE_PLOT_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert plot_cache.cache_dir() == tmp_path / "xdg" / "abshape" / "plots"


def test_a_matplotlibrc_is_part_of_the_key(tmp_path, monkeypatch, fig3a):
    c, s = fig3a
    job = figure_jobs(c, s, tmp_path)[0]
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path / "mpl"))
    before = job_key(job)
    (tmp_path / "mpl").mkdir()
    (tmp_path / "mpl" / "matplotlibrc").write_text("lines.linewidth: 3\n")
    assert job_key(job) != before


def test_an_unwritable_cache_is_skipped(tmp_path, monkeypatch, fig3a):
    c, s = fig3a
    FakeDrawing(monkeypatch)
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    made = [files for _, files in draw_plots(figure_jobs(c, s, tmp_path / "o"),
                                             cache=blocked / "cache")]
    assert len(made) == 2 and all(p.is_file() for files in made for p in files)


def test_prune_keeps_the_entries_used_last(tmp_path):
    for i in range(5):
        for ext in FORMATS:
            (tmp_path / f"k{i}.{ext}").write_bytes(b"x")
            os.utime(tmp_path / f"k{i}.{ext}", (1000 + i, 1000 + i))
    os.utime(tmp_path / "k0.png", (2000, 2000))  # k0 used last
    (tmp_path / ".k9.png.tmp").write_bytes(b"a writer at work")
    plot_cache._prune(tmp_path, keep=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".k9.png.tmp", "k0.png", "k0.svg", "k3.png", "k3.svg", "k4.png", "k4.svg"]
