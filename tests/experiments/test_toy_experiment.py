"""The "how to add an experiment" recipe of docs/design.md, proved from outside the package.

Everything the toy experiment needs is in this file, which stands for the recipe's one module:
its options dataclass, its task kind's worker (``register_task_kind``), its run (stages and
summary) and its entry (``register_experiment``). No file of abshape is touched; the test then
runs it end to end through ``abshape reproduce toy`` (the CLI's main, in process) and checks its
run files, summary and report section against values computed here by hand.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from abshape.cli import main
from abshape.experiments.entries import ExperimentEntry
from abshape.experiments.experiment_config import config_hash
from abshape.experiments.protocol import (
    EXPERIMENTS,
    RunContext,
    RunTask,
    Stage,
    SweepStats,
    TaskOutput,
    register_experiment,
    register_task_kind,
)
from abshape.experiments.results import atomic_write_json, atomic_write_text, load_arrays


# ------------------------------------------------------------------ the recipe's one module
@dataclass(frozen=True)
class ToyOptions:
    """The toy's options: ``--set runs=N --set steps=N --set scale=X``."""

    runs: int = 3
    steps: int = 4
    scale: float = 1.0


def execute_toy(spec_json: str) -> TaskOutput:
    """The worker: a "run" is the sequence scale * (seed + t), t = 0..steps-1."""
    spec = json.loads(spec_json)
    t = np.arange(spec["steps"], dtype=np.float64)
    return TaskOutput({"values": spec["scale"] * (spec["seed"] + t)}, {"note": "toy"})


register_task_kind("toy", execute_toy)


@dataclass(frozen=True)
class ToySummary:
    """The toy's typed summary: the mean of the runs' last values."""

    runs: int
    mean_last: float
    trained: int

    def to_dict(self) -> dict[str, Any]:
        return {"runs": self.runs, "mean_last": self.mean_last, "trained": self.trained}


class ToyRun:
    def __init__(self, options: ToyOptions, ctx: RunContext) -> None:
        self.options, self.ctx = options, ctx
        self.fig_dir = ctx.out / "toy"

    def _tasks(self) -> list[RunTask]:
        out = []
        for seed in range(self.options.runs):
            spec = {"seed": seed, "steps": self.options.steps, "scale": self.options.scale}
            out.append(RunTask("toy", "walk", seed, seed, json.dumps(spec), config_hash(spec),
                               self.options.steps, kind="toy"))
        return out

    def stages(self) -> Iterator[Stage]:
        self.tasks = self._tasks()
        yield Stage(self.tasks, pool="thread")

    def summarize(self, stats: SweepStats) -> ToySummary:
        last = [float(load_arrays(self.fig_dir / t.relpath())["values"][-1]) for t in self.tasks]
        summary = ToySummary(len(last), float(np.mean(last)), stats.trained)
        atomic_write_json(self.fig_dir / "summary.json", summary.to_dict())
        atomic_write_text(self.fig_dir / "section.md",
                          f"## Toy\n\nMean last value: {summary.mean_last:.3f} over "
                          f"{summary.runs} runs.\n")
        return summary


def toy_experiment(title: str = "a toy experiment") -> ExperimentEntry:
    """The entry: its options ``ToyOptions()``, its section ``OUT/toy/section.md``."""
    return ExperimentEntry("toy", title, ToyOptions, ToyRun)


# ------------------------------------------------------------------ the test
@pytest.fixture
def toy(monkeypatch):
    """The toy registered for this test only (the registry is left as it was)."""
    monkeypatch.setitem(EXPERIMENTS, "toy", toy_experiment())
    yield EXPERIMENTS["toy"]


def test_register_experiment_refuses_a_second_experiment_under_a_taken_name(toy):
    from abshape.core import AbshapeError

    assert register_experiment(toy) is toy  # the same object again: fine
    with pytest.raises(AbshapeError, match="'toy' is already registered"):
        register_experiment(toy_experiment(title="another"))


def test_a_toy_experiment_runs_end_to_end_through_abshape_reproduce(toy, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["reproduce", "toy", "--out", str(out), "--set", "scale=2.5", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    # by hand: last value of run s is 2.5 * (s + 3), s = 0, 1, 2: mean 2.5 * 4 = 10
    assert result == {"runs": 3, "mean_last": 10.0, "trained": 3}
    run = out / "toy" / "runs" / "walk" / "seed-0002.npz"
    np.testing.assert_array_equal(load_arrays(run)["values"], [5.0, 7.5, 10.0, 12.5])
    from abshape.experiments.results import load_run_meta

    meta = load_run_meta(run)
    assert meta["note"] == "toy" and meta["seed"] == 2 and len(meta["key"]) == 64
    # its section is in the report, after the (absent) tabular figures
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Toy\n\nMean last value: 10.000 over 3 runs." in report
    assert "## Verdicts" not in report  # a part beyond the paper: no verdict row
    # resumed: nothing retrained, the same summary
    assert main(["reproduce", "toy", "--out", str(out), "--set", "scale=2.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"runs": 3, "mean_last": 10.0, "trained": 0}
    # other options: a run file of another spec is refused, not silently mixed
    assert main(["reproduce", "toy", "--out", str(out), "--json"]) == 2
    assert "different config" in capsys.readouterr().err
    assert main(["reproduce", "toy", "--out", str(out), "--on-change", "rerun", "--runs", "1",
                 "--set", "runs=2", "--json"]) == 0
    # --runs is an alias of --set runs; a later --set wins. By hand: (3 + 4) / 2
    assert json.loads(capsys.readouterr().out) == {"runs": 2, "mean_last": 3.5, "trained": 2}
    assert main(["reproduce", "toy", "--out", str(out), "--runs", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"runs": 1, "mean_last": 3.0, "trained": 0}


def test_the_toy_experiments_options_are_checked_before_any_work(toy, tmp_path, capsys):
    assert main(["reproduce", "toy", "--out", str(tmp_path), "--set", "speed=2"]) == 2
    err = capsys.readouterr().err
    assert "ToyOptions has no option 'speed'; valid keys: runs, steps, scale" in err
    assert main(["reproduce", "toy", "--out", str(tmp_path), "--set", "steps=four"]) == 2
    assert "'four' is not an int" in capsys.readouterr().err
    assert not (tmp_path / "toy").exists()
