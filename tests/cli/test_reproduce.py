"""The ``abshape reproduce`` command."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from exp_helpers import tiny_dict

from abshape.cli import main


def test_config_file_json_output(tmp_path, capsys):
    d = tiny_dict("fig3a", runs=2)
    d["name"] = "mine"
    cfg = tmp_path / "mine.json"
    cfg.write_text(json.dumps(d))
    assert main(["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o"), "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert result["timing"]["runs_trained"] == 8
    assert captured.err == ""  # no progress bar with --json
    summary = json.loads((tmp_path / "o" / "mine" / "summary.json").read_text())
    assert set(summary) == {"q_learning", "delayed_q", "delayed_q_unmasked", "shaped"}
    # rerun: everything resumed
    assert main(["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["timing"]["runs_skipped"] == 8


@pytest.mark.parametrize("argv, message", [
    (["reproduce"], "name a figure"),
    (["reproduce", "fig3a", "--runs", "0"], "--runs is 0"),
    (["reproduce", "fig3a", "--workers", "0"], "--workers is 0"),
    (["reproduce", "--config", "/nonexistent.json"], "neither a built-in"),
    (["reproduce", "fig3a", "--sb3-long-steps", "100"], "--sb3-long-steps is for abshape "
     "reproduce envs"),
    (["reproduce", "envs", "--sb3-long-seeds", "3"], "--sb3-long-seeds needs --sb3-long-steps"),
    (["reproduce", "envs", "--sb3-long-obs", "features"], "--sb3-long-obs needs"),
    (["reproduce", "envs", "--sb3-long-steps", "0"], "--sb3-long-steps"),
])
def test_bad_input_exits_2(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_unwritable_output_exits_2_with_one_line(tmp_path, capsys):
    d = tiny_dict("fig3a", runs=1)
    cfg = tmp_path / "mine.json"
    cfg.write_text(json.dumps(d))
    blocker = tmp_path / "a_file"
    blocker.write_text("")  # --out below a regular file cannot be created, even by root
    assert main(["reproduce", "--config", str(cfg), "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(blocker) in err and "check the path" in err


def test_bad_config_value_exits_2(tmp_path, capsys):
    d = tiny_dict("fig3a")
    d["curves"]["shaped"]["agent"]["epsilon_strat"] = 0.5
    cfg = tmp_path / "bad.json"
    cfg.write_text(json.dumps(d))
    assert main(["reproduce", "--config", str(cfg), "--out", str(tmp_path)]) == 2
    assert "epsilon_strat" in capsys.readouterr().err


def test_progress_bar_on_stderr(tmp_path, capsys):
    d = tiny_dict("fig4a", runs=1)
    d["name"] = "bar"
    cfg = tmp_path / "bar.json"
    cfg.write_text(json.dumps(d))
    assert main(["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o"),
                 "--no-report"]) == 0
    captured = capsys.readouterr()
    assert "runs 2/2" in captured.err and "step/s" in captured.err
    assert "trained 2 runs" in captured.out


def test_fig6_dispatch_passes_only_accepted_arguments(tmp_path, capsys, monkeypatch):
    import types

    calls = {}

    def run_fig6(out="results", runs=5, progress=True):
        calls.update(out=out, runs=runs, progress=progress)
        return {"ok": True}

    fake = types.ModuleType("abshape.experiments.fig6")
    fake.run_fig6 = run_fig6
    monkeypatch.setitem(sys.modules, "abshape.experiments.fig6", fake)
    assert main(["reproduce", "fig6", "--out", str(tmp_path), "--runs", "2", "--workers", "3",
                 "--json"]) == 0
    assert calls == {"out": str(tmp_path), "runs": 2, "progress": False}
    assert json.loads(capsys.readouterr().out) == {"ok": True}


def test_unknown_figure(capsys):
    assert main(["reproduce", "fig9"]) == 2
    assert "unknown figure 'fig9'" in capsys.readouterr().err


def test_envs_dispatch_passes_the_sb3_stage(tmp_path, capsys, monkeypatch):
    import types

    calls = {}

    def run_envs(out="results", runs=10, progress=True, *, sb3_long_steps=None,
                 sb3_long_seeds=10, sb3_long_envs=(), sb3_long_obs="index"):
        calls.update(out=out, sb3_long_steps=sb3_long_steps, sb3_long_seeds=sb3_long_seeds,
                     sb3_long_envs=sb3_long_envs, sb3_long_obs=sb3_long_obs)
        return {"ok": True}

    fake = types.ModuleType("abshape.experiments.envs_experiment")
    fake.run_envs = run_envs
    monkeypatch.setitem(sys.modules, "abshape.experiments.envs_experiment", fake)
    assert main(["reproduce", "envs", "--out", str(tmp_path), "--sb3-long-steps", "5000",
                 "--sb3-long-envs", "MiniGrid-DoorKey-8x8-v0, MiniGrid-LavaGapS7-v0",
                 "--sb3-long-obs", "features", "--json"]) == 0
    assert calls == {"out": str(tmp_path), "sb3_long_steps": 5000, "sb3_long_seeds": 10,
                     "sb3_long_envs": ["MiniGrid-DoorKey-8x8-v0", "MiniGrid-LavaGapS7-v0"],
                     "sb3_long_obs": "features"}
    calls.clear()
    assert main(["reproduce", "envs", "--out", str(tmp_path), "--json"]) == 0
    assert calls["sb3_long_steps"] is None and calls["sb3_long_obs"] == "index"  # defaults
