"""reproduce redoes a figure's summary and plots only where their inputs changed."""

from __future__ import annotations

import json
import os
import shutil
import time

import pytest
from exp_helpers import tiny

from abshape.experiments import freshness
from abshape.experiments.reproduce import reproduce


def _files(fig_dir):
    return {p.name: (p.read_bytes(), freshness.file_identity(p))
            for p in sorted(fig_dir.iterdir()) if p.is_file()}


def _rebuilt(result):
    t = result["timing"]
    return t["summaries_rebuilt"], t["plots_rebuilt"]


@pytest.fixture(scope="module")
def produced(tmp_path_factory):
    out = tmp_path_factory.mktemp("fresh")
    configs = [tiny("fig4b", runs=1, steps=2000)]  # three plots, one of them its own kind
    first = reproduce(configs, out, progress=False, report=False)
    assert _rebuilt(first) == (1, 1)
    return configs, out, first


@pytest.fixture
def work(produced, tmp_path):
    configs, out, _ = produced
    shutil.copytree(out, tmp_path / "out")  # times kept: the copy is up to date
    return configs, tmp_path / "out"


def _again(configs, out):
    return reproduce(configs, out, progress=False, report=False)


def test_a_second_run_rewrites_nothing_and_returns_the_same(produced, work):
    _, out, first = produced
    configs, copy = work
    before = _files(copy / "fig4b")
    again = _again(configs, copy)
    assert _rebuilt(again) == (0, 0)
    assert _files(copy / "fig4b") == before  # not one file rewritten (config.json included)
    assert json.dumps(again["figures"]).replace(str(copy), "OUT") == json.dumps(
        first["figures"]).replace(str(out), "OUT")


def test_a_deleted_plot_or_a_rewritten_run_file_is_rebuilt(work):
    configs, copy = work
    fig = copy / "fig4b"
    (fig / "fig4b_steps.svg").unlink()
    assert _rebuilt(_again(configs, copy)) == (0, 1)
    assert (fig / "fig4b_steps.svg").exists()
    run = next((fig / "runs").rglob("*.npz"))
    summary, png = (fig / "summary.json").read_bytes(), (fig / "fig4b_steps.png").read_bytes()
    time.sleep(0.01)
    run.write_bytes(run.read_bytes())  # the same content, a new time: read it again
    assert _rebuilt(_again(configs, copy)) == (1, 0)  # the same summary: no plot to redraw
    assert (fig / "summary.json").read_bytes() == summary
    assert (fig / "fig4b_steps.png").read_bytes() == png


def test_an_unreadable_record_only_costs_a_rebuild(work):
    configs, copy = work
    (copy / "fig4b" / freshness.RECORD).write_text("{not json", encoding="utf-8")
    assert _rebuilt(_again(configs, copy)) == (1, 1)
    assert _rebuilt(_again(configs, copy)) == (0, 0)


def test_new_code_or_new_inputs_make_a_new_digest(work, monkeypatch):
    _, copy = work
    fig = copy / "fig4b"
    stage = json.loads((fig / freshness.RECORD).read_text(encoding="utf-8"))["plots"]
    assert freshness.is_fresh(fig, "plots", stage["inputs"])
    assert not freshness.is_fresh(fig, "plots", freshness.digest("something else"))
    same = freshness.digest("plots", {"a": 1})
    assert freshness.digest("plots", {"a": 1}) == same != freshness.digest("plots", {"a": 2})
    monkeypatch.setattr(freshness, "code_digest", lambda: "another version")
    assert freshness.digest("plots", {"a": 1}) != same


def test_file_identity_follows_the_file(tmp_path):
    p = tmp_path / "f"
    p.write_text("a")
    ident = freshness.file_identity(p)
    p.rename(tmp_path / "g")
    (tmp_path / "g").rename(p)
    assert freshness.file_identity(p) == ident  # renaming keeps the file
    time.sleep(0.01)
    (tmp_path / "q").write_text("a")
    os.replace(tmp_path / "q", p)
    assert freshness.file_identity(p) != ident  # a new file under the name does not
    assert freshness.file_identity(tmp_path / "none") is None
