"""Runs saved by the 0.1.0 code resume under today's code with no retraining (issue 20, item 7).

``release_runs/`` holds three tiny configs and the run files that ``abshape reproduce`` wrote
for them at commit 52f08fa (``release_runs/make_fixture.py``; never edited by hand): a tabular
figure with middle levels, one with the truncation options, and fig6-grid (the office domain,
files named ``CURVE_seedN.npz`` that also record the older ``settings_hash``). A key transform
that drifts (:mod:`abshape.history`) makes these runs unfinished, and the tests fail.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from abshape.cli import main
from abshape.experiments.experiment_config import SuccessConfig, load_config
from abshape.experiments.fig6 import grid_tasks
from abshape.experiments.results import load_run_meta
from abshape.experiments.runner import run_path, task_finished
from abshape.experiments.tasks import make_tasks

HERE = Path(__file__).resolve().parent / "release_runs"
CONFIGS = sorted((HERE / "configs").glob("*.json"))
SAVED = sorted((HERE / "runs").rglob("*.npz"))


def _tasks(path: Path) -> list:
    if json.loads(path.read_text()).get("kind") == "success":
        return grid_tasks(load_config(path, SuccessConfig))
    return make_tasks(load_config(path))


def test_the_fixture_holds_every_run_of_its_configs() -> None:
    tasks = [t for path in CONFIGS for t in _tasks(path)]
    assert len(CONFIGS) == 3 and len(tasks) == len(SAVED) == 10
    assert sorted(run_path(HERE / "runs", t) for t in tasks) == SAVED


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_saved_run_is_finished_by_todays_keys(path: Path) -> None:
    for task in _tasks(path):
        # on_change="error": a file of another key raises, naming it
        assert task_finished(HERE / "runs", task, "error")
        meta = load_run_meta(run_path(HERE / "runs", task))
        assert meta["key"] == task.key and json.loads(meta["spec"]) == json.loads(task.spec)
        if task.legacy_keys:  # fig6-grid: the older key is recorded too
            assert meta["settings_hash"] == task.legacy_keys[0]


@pytest.mark.slow
def test_reproduce_resumes_the_saved_runs_without_training_one(tmp_path, capsys) -> None:
    out = tmp_path / "runs"
    shutil.copytree(HERE / "runs", out)
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*.npz")}
    for path in CONFIGS:
        argv = ["reproduce", "--config", str(path), "--out", str(out), "--workers", "1",
                "--no-report", "--json"]
        assert main(argv) == 0
        timing = json.loads(capsys.readouterr().out)["timing"]
        if "runs_trained" in timing:  # the tabular sweeps count them; fig6-grid does not
            assert timing["runs_trained"] == 0 and timing["runs_skipped"] == len(_tasks(path))
    # a retrained run would be a new file (written whole, then renamed over the old one)
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*.npz")} == before
