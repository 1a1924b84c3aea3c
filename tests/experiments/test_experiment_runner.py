"""Sweeps: one file per run, resume, changed configs, backends agree, SIGKILL mid-sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from exp_helpers import tiny, tiny_dict

from abshape.core import AbshapeError
from abshape.experiments.results import load_arrays, load_run, load_run_meta
from abshape.experiments.runner import run_sweep
from abshape.experiments.summary import summarize_figure
from abshape.experiments.tasks import make_tasks


def run_files(out: Path) -> list[Path]:
    return sorted(out.rglob("seed-*.npz"))


def arrays_equal(a: dict, b: dict) -> bool:
    skip = {"meta"}  # holds wall time and speed
    if set(a) != set(b):
        return False
    return all(np.array_equal(a[k], b[k]) for k in a if k not in skip and k != "experiment_meta")


def test_sweep_writes_one_file_per_run_and_resumes(tmp_path):
    c = tiny("fig3a")
    s1 = run_sweep([c], tmp_path, progress=False)
    assert (s1.trained, s1.skipped) == (8, 0)
    files = run_files(tmp_path)
    assert len(files) == 8
    assert {f.parent.name for f in files} == set(c.curve_names)
    keys = {t.key for t in make_tasks(c)}
    assert {load_run_meta(f)["key"] for f in files} == keys
    before = {f: f.stat().st_mtime_ns for f in files}
    summary1, _ = summarize_figure(c, tmp_path)
    s2 = run_sweep([c], tmp_path, progress=False)
    assert (s2.trained, s2.skipped) == (0, 8)
    assert {f: f.stat().st_mtime_ns for f in run_files(tmp_path)} == before
    summary2, _ = summarize_figure(c, tmp_path)
    assert summary1 == summary2
    # More runs later: only the new seeds train.
    s3 = run_sweep([c], tmp_path, runs=3, progress=False)
    assert (s3.trained, s3.skipped) == (4, 8)


def test_changed_config_is_an_error_or_rerun(tmp_path):
    run_sweep([tiny("fig3a", runs=1)], tmp_path, progress=False)
    changed = tiny_dict("fig3a", runs=1)
    changed["defaults"]["alpha_start"] = 0.2
    from abshape.experiments.experiment_config import from_dict

    c2 = from_dict(changed)
    with pytest.raises(AbshapeError, match="different config"):
        run_sweep([c2], tmp_path, progress=False)
    s = run_sweep([c2], tmp_path, progress=False, on_change="rerun")
    # delayed Q ignores alpha but its config dict changed too: every run is retrained.
    assert s.trained == 4
    assert load_run(run_files(tmp_path)[0]).config.alpha_start == 0.2


def test_thread_and_process_pools_and_worker_counts_agree(tmp_path):
    c = tiny("fig4a")
    run_sweep([c], tmp_path / "t1", workers=1, progress=False)
    run_sweep([c], tmp_path / "t2", workers=2, pool="thread", progress=False)
    run_sweep([c], tmp_path / "p2", workers=2, pool="process", progress=False)
    for f in run_files(tmp_path / "t1"):
        rel = f.relative_to(tmp_path / "t1")
        a = load_arrays(f)
        assert arrays_equal(a, load_arrays(tmp_path / "t2" / rel))
        assert arrays_equal(a, load_arrays(tmp_path / "p2" / rel))


def _sweep_cmd(cfg: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "abshape.cli", "reproduce", "--config", str(cfg), "--out",
            str(out), "--workers", "1", "--json", "--no-report"]


@pytest.mark.slow  # 12-37 s; resuming is also test_sweep_writes_one_file_per_run_and_resumes
def test_sigkill_midway_then_resume_equals_uninterrupted(tmp_path):
    # Runs long enough (8-rooms, 200k steps each) that the sweep can be killed between files.
    d = tiny_dict("fig4a", steps=200_000, abstract_steps=5000, eval_every=2000, runs=8)
    d["name"] = "killme"
    cfg = tmp_path / "killme.json"
    cfg.write_text(json.dumps(d))
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(_sweep_cmd(cfg, out), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if run_files(out):
                break
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    n_done = len(run_files(out))
    assert 1 <= n_done < 16, f"{n_done} files: the kill did not land mid-sweep"
    for f in run_files(out):  # every file under a final name is complete
        load_run(f)
    assert not (out / "killme" / "summary.json").exists()
    subprocess.run(_sweep_cmd(cfg, out), env=env, check=True, capture_output=True)
    from abshape.experiments.experiment_config import from_dict

    full = tmp_path / "full"
    run_sweep([from_dict(d)], full, workers=2, progress=False)
    uninterrupted, _ = summarize_figure(from_dict(d), full)
    assert json.loads((out / "killme" / "summary.json").read_text()) == \
        json.loads(json.dumps(uninterrupted))
    assert not list(out.rglob("*.tmp"))


def test_ray_equals_local(tmp_path):
    pytest.importorskip("ray")
    c = tiny("fig7", runs=2)
    run_sweep([c], tmp_path / "local", workers=2, progress=False)
    run_sweep([c], tmp_path / "ray", backend="ray", workers=2, progress=False)
    local = run_files(tmp_path / "local")
    assert len(local) == 6
    for f in local:
        g = tmp_path / "ray" / f.relative_to(tmp_path / "local")
        assert arrays_equal(load_arrays(f), load_arrays(g))
    assert summarize_figure(c, tmp_path / "local")[0] == summarize_figure(c, tmp_path / "ray")[0]


# Slow: starting Ray alone takes 10-20 s (60 s on a loaded machine); no faster check of Ray.
test_ray_equals_local = pytest.mark.slow(pytest.mark.ray(test_ray_equals_local))


def test_second_sweep_into_the_same_folder_fails_fast(tmp_path):
    from abshape.experiments.reproduce import reproduce
    from abshape.experiments.runner import out_lock

    with out_lock(tmp_path), pytest.raises(AbshapeError, match="another abshape sweep"):
        reproduce([tiny("fig3a", runs=1)], tmp_path, progress=False)
    reproduce([tiny("fig3a", runs=1)], tmp_path, progress=False, report=False)
    assert len(run_files(tmp_path)) == 4


def test_run_pending_honours_a_tasks_file_legacy_keys_and_scratch(tmp_path):
    # The machinery the success-rate experiments use: a task's own file name, older keys
    # (recorded as settings_hash) that still count as finished, and files removed once saved.
    import dataclasses

    from abshape.experiments.results import save_run
    from abshape.experiments.runner import finished, run_pending
    config = tiny("fig3a")
    scratch = tmp_path / "left_by_the_run.tmp"
    tasks = [dataclasses.replace(t, file=f"runs/{t.curve}_seed{t.seed}.npz",
                                 legacy_keys=("old-hash",), scratch=(str(scratch),))
             for t in make_tasks(config, 1)]
    scratch.write_text("x")
    stats = run_pending([(config.name, tasks)], tmp_path, workers=1, progress=False)
    assert stats.trained == len(tasks) and not scratch.exists()
    path = tmp_path / config.name / tasks[0].file
    meta = load_run_meta(path)
    assert (meta["key"], meta["settings_hash"]) == (tasks[0].key, "old-hash")
    # a file of before the key (settings_hash only) is finished by its legacy key alone ...
    arrays = load_arrays(path)
    arrays.pop("experiment_meta")
    save_run(path, arrays, {"settings_hash": "old-hash"})
    assert finished(path, tasks[0].key, "error", legacy_keys=("old-hash",))
    assert run_pending([(config.name, tasks)], tmp_path, progress=False).skipped == len(tasks)
    # ... and without it, it is another config's file
    with pytest.raises(AbshapeError, match="different config"):
        finished(path, tasks[0].key, "error")
    assert not finished(path, tasks[0].key, "rerun")


def test_a_tabular_figure_through_the_protocol_is_the_sweeps_figure(tmp_path):
    """run_experiment on the table's fig3a entry writes the runs and summary run_sweep does."""
    from abshape.experiments.catalog import get_experiment
    from abshape.experiments.protocol import RunContext
    from abshape.experiments.reproduce import reproduce
    from abshape.experiments.runner import run_experiment

    c = tiny("fig3a", runs=1)
    got = run_experiment(get_experiment("fig3a"), c, RunContext(tmp_path / "p", workers=1,
                                                                progress=False))
    reproduce([c], tmp_path / "s", workers=1, progress=False, report=False)
    ref = json.loads((tmp_path / "s" / "fig3a" / "summary.json").read_text())
    assert got == ref
    files = run_files(tmp_path / "p")
    assert [f.relative_to(tmp_path / "p") for f in files] == [
        f.relative_to(tmp_path / "s") for f in run_files(tmp_path / "s")]
    for f in files:
        twin = tmp_path / "s" / f.relative_to(tmp_path / "p")
        assert arrays_equal(load_arrays(f), load_arrays(twin))
        assert load_run_meta(f) == load_run_meta(twin)
    # its summary is typed: a CurveSummary per curve and the FigureAnalysis of analysis.json
    from abshape.experiments.report_parts import FigureAnalysis
    from abshape.experiments.runner import SweepStats
    from abshape.experiments.summary import CurveSummary

    run = get_experiment("fig3a").start(c, RunContext(tmp_path / "p", workers=1, progress=False))
    typed = run.summarize(SweepStats())  # the runs are on disk: summarised again, not trained
    assert set(typed.curves) == set(ref) and all(isinstance(v, CurveSummary)
                                                 for v in typed.curves.values())
    assert isinstance(typed.analysis, FigureAnalysis)
    assert typed.analysis.to_dict() == json.loads(
        (tmp_path / "p" / "fig3a" / "analysis.json").read_text())
    assert typed.to_dict() == ref


def _shared_pairs(out: Path) -> dict[str, list[Path]]:
    by_spec: dict[str, list[Path]] = {}
    for f in run_files(out):
        by_spec.setdefault(load_run_meta(f)["spec"], []).append(f)
    return {s: fs for s, fs in by_spec.items() if len(fs) > 1}


def test_the_same_run_in_two_figures_is_trained_once_and_equals_its_own_sweep(tmp_path):
    a, b = tiny("fig4a"), tiny("fig4b")
    alone = tmp_path / "alone"
    run_sweep([a], alone / a.name, progress=False)
    run_sweep([b], alone / b.name, progress=False)
    both = run_sweep([a, b], tmp_path / "both", progress=False)
    pairs = _shared_pairs(tmp_path / "both")
    assert pairs, "fig4b repeats fig4a's runs"
    shared = sum(len(fs) - 1 for fs in pairs.values())
    assert (both.trained, both.shared) == (both.tasks, shared)
    # every file, shared or not, equals the one its figure's own sweep trained
    for f in run_files(tmp_path / "both"):
        rel = f.relative_to(tmp_path / "both")
        solo = alone / rel.parts[0] / rel
        assert arrays_equal(load_arrays(f), load_arrays(solo))
        assert load_run_meta(f)["figure"] == rel.parts[0]
    # on resume, a figure whose runs another figure has on disk copies them
    run_sweep([a], tmp_path / "resume", progress=False)
    later = run_sweep([a, b], tmp_path / "resume", progress=False)
    assert later.shared == shared and later.skipped == len(make_tasks(a))
    for f in run_files(tmp_path / "resume"):
        rel = f.relative_to(tmp_path / "resume")
        assert arrays_equal(load_arrays(f), load_arrays(tmp_path / "both" / rel))
        meta, want = load_run_meta(f), load_run_meta(tmp_path / "both" / rel)
        assert {k: meta[k] for k in ("key", "figure", "curve", "index")} == {
            k: want[k] for k in ("key", "figure", "curve", "index")}


def test_on_figure_names_each_figure_once_with_all_its_files(tmp_path):
    from abshape.core import wait_written

    a, b = tiny("fig4a"), tiny("fig3a", runs=1)
    calls: list[tuple[str, list[Path], bool]] = []

    def seen(name: str, files: list[Path]) -> None:
        wait_written(files)
        calls.append((name, files, all(f.exists() for f in files)))

    stats = run_sweep([a, b], tmp_path, progress=False, on_figure=seen)
    assert stats.trained == len(make_tasks(a)) + len(make_tasks(b, 1))
    assert sorted(name for name, _, _ in calls) == ["fig3a", "fig4a"]
    assert all(ready for _, _, ready in calls), "every file is in place once waited for"
    for name, files, _ in calls:
        assert sorted(files) == run_files(tmp_path / name)
    # a figure with nothing to train is named before the others train
    calls.clear()
    run_sweep([a, b], tmp_path, progress=False, on_figure=seen)
    assert sorted(name for name, _, _ in calls) == ["fig3a", "fig4a"]


def test_figures_summarised_during_the_sweep_equal_those_summarised_after(tmp_path):
    from abshape.experiments import reproduce as rep

    configs = [tiny("fig4a"), tiny("fig3a", runs=1)]
    early: list[str] = []
    real = rep.EarlySummaries.close

    def close(self, stop=False):
        made = real(self, stop)
        early.extend(made)
        return made

    import unittest.mock

    with unittest.mock.patch.object(rep.EarlySummaries, "close", close):
        rep.reproduce(configs, tmp_path / "early", progress=False, report=False)
    assert sorted(early) == ["fig3a", "fig4a"], "both made on the summaries' thread"
    rep.reproduce(configs, tmp_path / "late", progress=False, report=False)
    for c in configs:  # made again after the sweep, with nothing made early
        for f in (*rep.SUMMARY_FILES, ".inputs.json"):
            (tmp_path / "late" / c.name / f).unlink()
    redone = {"summaries": 0, "plots": 0}
    rep.summarize_and_plot(configs, tmp_path / "late", None, redone, 1)
    assert redone["summaries"] == 2
    for c in configs:
        for f in rep.SUMMARY_FILES:
            assert ((tmp_path / "early" / c.name / f).read_bytes()
                    == (tmp_path / "late" / c.name / f).read_bytes())
