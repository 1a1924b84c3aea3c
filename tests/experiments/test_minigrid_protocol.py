"""``abshape reproduce minigrid`` on the protocol: resume, ``--on-change``, ``--set``, run files.

The training (:func:`minigrid_papers.execute`) is replaced by a recording fake whose held-out
curve is a function of the task (so a retrained run and a resumed one are told apart by the
calls, and the summary is checked against the fake's own numbers); everything else is the real
path: the CLI, :func:`~abshape.experiments.runner.run_pending` with the ``"ppo-layouts"`` task
kind, the atomic run files, the summary. One slow test trains for real on the process pool and
checks it against one worker.
"""

from __future__ import annotations

import json
import os
import stat
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from abshape.cli import main
from abshape.experiments import minigrid_papers
from abshape.experiments.minigrid_papers import VARIANTS, MinigridTask

ENV = "MiniGrid-FourRooms-v0"
ARGS = ["--set", "frames=1024", "--set", "seeds=2", "--set", f"envs={ENV}", "--workers", "1",
        "--json"]


class _Fake:
    """``execute``: records its tasks; a curve that reaches 0.5 at a frame set by the task."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.calls: list[MinigridTask] = []
        self.fail_after = fail_after

    def __call__(self, task: MinigridTask) -> dict[str, Any]:
        if self.fail_after is not None and len(self.calls) == self.fail_after:
            raise KeyboardInterrupt  # the sweep is interrupted here
        self.calls.append(task)
        steps = list(range(0, task.frames + 1, task.eval_every))
        reach = 1 + (task.seed + list(VARIANTS).index(task.variant)) % (len(steps) - 1)
        curve = [0.0 if i < reach else 0.75 for i in range(len(steps))]
        return {"eval_steps": steps, "curve": curve, "kind": "exact", "seed": task.seed,
                "steps_done": task.frames, "train_s": 1.0, "eval_s": 0.5,
                "potential_builds": 3, "potential_s": 0.01}


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> _Fake:
    from abshape.experiments import envs_layouts

    f = _Fake()
    monkeypatch.setattr(minigrid_papers, "execute", f)
    # the check of each env before training (needs abshape[minigrid,deep]): not what is tested
    monkeypatch.setattr(envs_layouts, "plan_layouts_run", lambda *a, **k: None)
    return f


def _run(out: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, Any]:
    assert main(["reproduce", "minigrid", "--out", str(out), *ARGS, *extra]) == 0
    capsys.readouterr()
    summary: dict[str, Any] = json.loads((out / "minigrid" / "summary.json").read_text())
    return summary


def _files(out: Path) -> list[Path]:
    return sorted((out / "minigrid").rglob("seed-*.npz"))


def test_set_reaches_the_options_and_each_task_is_one_readable_run_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fake: _Fake) -> None:
    old = os.umask(0o022)
    try:
        s = _run(tmp_path, capsys)
    finally:
        os.umask(old)
    assert {(t.env, t.frames, t.eval_every) for t in fake.calls} == {(ENV, 1024, 128)}
    assert sorted((t.variant, t.seed) for t in fake.calls) == sorted(
        (v, i) for v in VARIANTS for i in range(2))
    assert s["settings"]["frames"] == 1024 and s["settings"]["seeds"] == 2
    assert s["settings"]["envs"] == [ENV] and s["timing"]["runs_trained"] == 8
    files = _files(tmp_path)
    assert len(files) == 8
    for path in files:  # no pickle, and readable by others as the umask allows
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["experiment_meta"]))
            task = minigrid_papers.task_from_spec(meta["spec"])
            assert path == task.path(tmp_path / "minigrid")
            assert list(z["success"]) == fake(task)["curve"]
    # the summary is the fake's numbers: seed 0 of PPO reaches 0.5 at the first evaluation
    c = s["envs"][ENV]["curves"]["PPO"]
    assert c["frames_to_threshold"] == [128, 256] and c["final_success"] == [0.75, 0.75]



def test_the_summary_is_a_typed_record_of_summary_json(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fake: _Fake) -> None:
    from abshape.experiments.protocol import RunContext
    from abshape.experiments.runner import SweepStats

    _run(tmp_path, capsys)
    config = minigrid_papers.minigrid_config(frames=1024, seeds=2, envs=(ENV,))
    run = minigrid_papers.MinigridRun(config, RunContext(tmp_path, workers=1, progress=False))
    typed = run.summarize(SweepStats())  # the runs are on disk: summarised again
    assert isinstance(typed, minigrid_papers.MinigridResult) and typed.config == config
    (env,) = typed.runs.envs
    assert env.env == ENV and list(env.curves) == list(VARIANTS)
    ppo = env.curves["PPO"]
    assert isinstance(ppo, minigrid_papers.MinigridCurveSummary)
    assert ppo.frames_to_threshold == [128, 256] and ppo.final_success == [0.75, 0.75]
    assert typed.timing.runs_trained == 0 and typed.n_runs == 8
    written = json.loads((tmp_path / "minigrid" / "summary.json").read_text())
    assert written == json.loads(json.dumps(typed.to_dict()))
    assert (tmp_path / "minigrid" / "section.md").read_text() == typed.section()

def test_an_interrupted_sweep_redoes_nothing_finished(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fake: _Fake) -> None:
    fake.fail_after = 3
    assert main(["reproduce", "minigrid", "--out", str(tmp_path), *ARGS]) != 0
    assert "interrupted" in capsys.readouterr().err
    done = {(t.variant, t.seed) for t in fake.calls}
    assert len(done) == 3 and len(_files(tmp_path)) == 3
    assert not list((tmp_path / "minigrid").rglob("*.tmp*"))
    fake.calls.clear()
    fake.fail_after = None
    s = _run(tmp_path, capsys)
    again = {(t.variant, t.seed) for t in fake.calls}
    assert len(again) == 5 and not again & done
    assert (s["timing"]["runs_trained"], s["timing"]["runs_skipped"]) == (5, 3)
    fake.calls.clear()
    assert _run(tmp_path, capsys)["timing"]["runs_trained"] == 0 and not fake.calls


def test_a_run_file_of_other_settings_is_refused_or_retrained_on_change(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fake: _Fake) -> None:
    _run(tmp_path, capsys)
    fake.calls.clear()
    changed = [a.replace("frames=1024", "frames=2048") for a in ARGS]
    assert main(["reproduce", "minigrid", "--out", str(tmp_path), *changed]) == 2
    err = capsys.readouterr().err
    assert "different config" in err and "--on-change rerun" in err and not fake.calls
    assert main(["reproduce", "minigrid", "--out", str(tmp_path), *changed,
                 "--on-change", "rerun"]) == 0
    assert len(fake.calls) == 8 and {t.frames for t in fake.calls} == {2048}


def test_run_minigrid_is_the_same_run_as_the_command(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fake: _Fake) -> None:
    s = minigrid_papers.run_minigrid(tmp_path / "a", frames=1024, seeds=2, envs=[ENV],
                                     workers=1, progress=False)
    t = _run(tmp_path / "b", capsys)
    assert s["envs"] == t["envs"] and s["aggregate"] == t["aggregate"]
    assert [p.relative_to(tmp_path / "a") for p in _files(tmp_path / "a")] == [
        p.relative_to(tmp_path / "b") for p in _files(tmp_path / "b")]


@pytest.mark.slow
@pytest.mark.skipif(find_spec("minigrid") is None or find_spec("torch") is None,
                    reason="needs abshape[minigrid,deep]")
def test_the_process_pool_gives_the_runs_of_one_worker(tmp_path: Path) -> None:
    kw: dict[str, Any] = {"frames": 256, "seeds": 1, "envs": ["MiniGrid-Empty-5x5-v0"],
                          "progress": False}
    one = minigrid_papers.run_minigrid(tmp_path / "one", workers=1, **kw)
    two = minigrid_papers.run_minigrid(tmp_path / "two", workers=2, **kw)
    assert two["settings"]["workers"] == 2 and two["timing"]["runs_trained"] == 4
    for a, b in zip(_files(tmp_path / "one"), _files(tmp_path / "two"), strict=True):
        with np.load(a, allow_pickle=False) as x, np.load(b, allow_pickle=False) as y:
            assert np.array_equal(x["success"], y["success"])
    for v in VARIANTS:
        a, b = (r["envs"]["MiniGrid-Empty-5x5-v0"]["curves"][v] for r in (one, two))
        assert a["success_mean"] == b["success_mean"]
