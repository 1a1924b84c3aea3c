"""``abshape reproduce envs``: a tiny run, its summary against its run files, and resume."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.experiments import envs_experiment as ex
from abshape.experiments.results import load_arrays, meta_from_arrays
from abshape.experiments.stats import iqm_ci

TINY = {"runs": 2, "workers": 1, "progress": False, "tabular_steps": 1000,
        "envs": ["FrozenLake-v1"]}


def _run_files(out):
    root = out / "envs" / "runs"
    return sorted(p for p in root.rglob("*.npz"))


def test_the_curves_are_the_issues_matrix():
    curves = ex.experiment_curves()
    by_env: dict[str, list[str]] = {}
    for c in curves:
        by_env.setdefault(c.env, []).append(c.name)
    sb3 = ["sb3-ppo", "sb3-ppo_shaped", "sb3-dqn", "sb3-dqn_shaped"]
    for env in ex.MINIGRID_ENVS:
        assert by_env[env] == ["q_learning", "q_learning_eps_short", "ours", "ours_scaled",
                               "ours_unscaled", *sb3]
    assert by_env["FrozenLake-v1"] == by_env["Taxi-v4"] == [
        "q_learning", "ours_kept", "ours_zeroed", "ours_per_kind"]
    opts = {(c.env, c.name): dict(c.options) for c in curves}
    assert opts["MiniGrid-DoorKey-8x8-v0", "sb3-ppo"]["shaping"] is False
    assert "shaping" not in opts["MiniGrid-DoorKey-8x8-v0", "sb3-ppo_shaped"]
    assert all(opts[e, n]["goal_reward"] == "minigrid" for e in ex.MINIGRID_ENVS
               for n in by_env[e])
    # the shorter ε decay: a tenth of the run, the whole-run curve's options otherwise
    short = opts["MiniGrid-LavaGapS7-v0", "q_learning_eps_short"]
    assert short == {**opts["MiniGrid-LavaGapS7-v0", "q_learning"],
                     "epsilon_decay_steps": ex.TABULAR_STEPS // 10}
    assert opts["FrozenLake-v1", "ours_kept"] == {"end_mode": "kept", "failure_end_mode": "kept"}
    assert opts["FrozenLake-v1", "ours_zeroed"] == {"end_mode": "zeroed"}
    assert opts["FrozenLake-v1", "ours_per_kind"]["failure_end_mode"] == "zeroed"
    with pytest.raises(AbshapeError, match="not in the experiment"):
        ex.experiment_curves(envs=["CartPole-v1"])


def test_a_tiny_run_summarises_its_run_files_and_resumes(tmp_path):
    summary = ex.run_envs(tmp_path, **TINY)
    files = _run_files(tmp_path)
    assert len(files) == 4 * 2  # four curves x two seeds, one file each
    entry = summary["envs"]["FrozenLake-v1"]
    # FrozenLake 8x8 slippery: no policy reaches 0.9, so the threshold is 90% of the optimum
    assert entry["metric"] == "steps_to_90pct_of_optimal"
    assert entry["threshold"] == pytest.approx(0.9 * entry["optimal_success_rate"])
    # every statistic is the run files' own numbers
    for name, c in entry["curves"].items():
        results = []
        for seed in (0, 1):
            arrays = load_arrays(tmp_path / "envs" / "runs" / "FrozenLake-v1" / name
                                 / f"seed-{seed:04d}.npz")
            meta = meta_from_arrays(arrays)
            assert meta["spec"]["seed"] == seed and meta["spec"]["steps"] == 1000
            results.append(meta["result"])
            assert arrays["success"].tolist() == meta["result"]["success_curves"][0]
        finals = [r["success_rate"] for r in results]
        assert c["final_success_per_seed"] == finals
        assert c["final_success"]["mean"] == pytest.approx(np.mean(finals))
        reach = [r["steps_to_90pct_of_optimal"][0] for r in results]
        assert c["steps_to_threshold"] == reach
        assert c["steps_to_threshold_iqm"] == iqm_ci(reach)
        curves = np.array([r["success_curves"][0] for r in results])
        np.testing.assert_allclose(c["success_mean"], curves.mean(axis=0))
    # summary.json's keys, as they have always been (typed records inside, same JSON)
    assert set(summary) == {"envs", "missing", "settings", "timing", "plots"}
    assert list(entry) == ["env", "env_kwargs", "n_states", "abstract_states", "time_limit",
                           "optimal_success_rate", "metric", "threshold", "goal_reward_range",
                           "curves", "comparisons"]
    assert list(entry["curves"]["q_learning"]) == [
        "label", "learner", "steps", "options", "baseline", "seeds", "final_success",
        "final_success_per_seed", "steps_to_threshold", "reached", "steps_to_threshold_iqm",
        "steps_per_s", "train_s", "eval_s", "potential_scale", "warnings", "eval_steps",
        "success_mean", "success_std"]
    assert [list(c) for c in entry["comparisons"]] == [
        ["shaped", "baseline", "verdict", "probability_of_improvement", "text"]] * 3
    section = (tmp_path / "envs" / "section.md").read_text()
    assert "### Where shaping does not help" in section and "FrozenLake-v1" in section
    assert (tmp_path / "envs" / "FrozenLake-v1.png").exists()
    assert json.loads((tmp_path / "envs" / "summary.json").read_text())["envs"].keys() == \
        summary["envs"].keys()

    # resume: nothing is retrained, no file is rewritten, the summary is the same
    stamps = {p: os.stat(p).st_mtime_ns for p in files}
    again = ex.run_envs(tmp_path, **TINY)
    assert (again["timing"]["runs_trained"], again["timing"]["runs_skipped"]) == (0, 8)
    assert {p: os.stat(p).st_mtime_ns for p in files} == stamps
    assert again["envs"] == summary["envs"]


@pytest.mark.slow
def test_an_interrupted_run_resumes_and_other_settings_are_refused(tmp_path):
    summary = ex.run_envs(tmp_path, **TINY)
    files = _run_files(tmp_path)
    # an interrupted run (one file missing): only that run is trained, to the same numbers
    files[3].unlink()
    third = ex.run_envs(tmp_path, **TINY)
    assert (third["timing"]["runs_trained"], third["timing"]["runs_skipped"]) == (1, 7)
    for name, c in third["envs"]["FrozenLake-v1"]["curves"].items():
        old = summary["envs"]["FrozenLake-v1"]["curves"][name]
        assert (c["success_mean"], c["steps_to_threshold"]) == (
            old["success_mean"], old["steps_to_threshold"])
    # other settings into the same folder: refused by default, retrained on request
    with pytest.raises(AbshapeError, match="different config"):
        ex.run_envs(tmp_path, **{**TINY, "tabular_steps": 1200})
    changed = ex.run_envs(tmp_path, **{**TINY, "tabular_steps": 1200, "on_change": "rerun"})
    assert changed["timing"]["runs_trained"] == 8


def test_the_sb3_stage_steps_several_envs_and_may_observe_features():
    index = ex.sb3_long_curves(50_000, ["MiniGrid-DoorKey-8x8-v0"])
    features = ex.sb3_long_curves(50_000, ["MiniGrid-DoorKey-8x8-v0"], "features")
    main = {c.name: c for c in ex.experiment_curves(sb3_steps=50_000,
                                                    envs=["MiniGrid-DoorKey-8x8-v0"])}
    for c, f in zip(index, features, strict=True):
        base = main[c.name.removesuffix("_50000")]
        assert dict(c.options) == {**dict(base.options), "sb3_envs": 8 if "ppo" in c.name else 4}
        assert dict(f.options) == {**dict(c.options), "sb3_obs": "features"}
        assert f.name == c.name + "_features" and f.label.endswith("(features)")
        # three different runs: three different keys
        keys = {ex.config_hash(x.spec(0)) for x in (base, c, f)}
        assert len(keys) == 3
    with pytest.raises(AbshapeError, match="sb3_long_obs is 'pixels'"):
        ex.sb3_long_curves(50_000, obs="pixels")


def test_bad_arguments_are_refused_before_any_work(tmp_path):
    with pytest.raises(AbshapeError, match="runs"):
        ex.run_envs(tmp_path, runs=0)
    with pytest.raises(AbshapeError, match="on_change"):
        ex.run_envs(tmp_path, on_change="maybe")
    assert not (tmp_path / "envs").exists()


@pytest.mark.slow
@pytest.mark.deep
def test_the_sb3_stage_at_its_own_budget_is_summarised_apart(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("minigrid")
    lava = "MiniGrid-LavaGapS7-v0"
    tiny = {"runs": 1, "workers": 1, "progress": False, "tabular_steps": 200, "sb3_steps": 16,
            "envs": [lava]}
    plain = ex.run_envs(tmp_path / "a", **tiny)
    assert "sb3_long" not in plain
    summary = ex.run_envs(tmp_path / "b", **tiny, sb3_long_steps=32, sb3_long_seeds=2)
    long = summary["sb3_long"]
    assert (long["steps"], long["runs"], list(long["envs"]), long["missing"]) == (
        32, 2, [lava], [])
    curves = long["envs"][lava]["curves"]
    assert list(curves) == ["sb3-ppo_32", "sb3-ppo_shaped_32", "sb3-dqn_32", "sb3-dqn_shaped_32"]
    assert all(c["steps"] == 32 and c["seeds"] == [0, 1] for c in curves.values())
    assert [(c["shaped"], c["baseline"]) for c in long["envs"][lava]["comparisons"]] == [
        ("sb3-ppo_shaped_32", "sb3-ppo_32"), ("sb3-dqn_shaped_32", "sb3-dqn_32")]
    # the main curves are the same runs with or without the stage
    assert summary["envs"][lava]["curves"]["ours"]["success_mean"] == \
        plain["envs"][lava]["curves"]["ours"]["success_mean"]
    section = (tmp_path / "b" / "envs" / "section.md").read_text()
    assert "### SB3 at 32 steps (2 seeds): a separate budget" in section
    assert (tmp_path / "b" / "envs" / "runs" / lava / "sb3-dqn_shaped_32" / "seed-0001.npz"
            ).exists()
    with pytest.raises(AbshapeError, match="sb3_long_envs"):
        ex.run_envs(tmp_path / "c", **tiny, sb3_long_steps=32, sb3_long_envs=["Taxi-v4"])


def test_the_summary_is_a_typed_record_of_summary_json(tmp_path):
    from abshape.experiments.envs_summary import EnvsSettings, RunsSummary
    from abshape.experiments.protocol import RunContext, RunTiming
    from abshape.experiments.runner import SweepStats

    written = ex.run_envs(tmp_path, **TINY)
    options = ex.EnvsOptions(runs=2, tabular_steps=1000, envs=("FrozenLake-v1",))
    run = ex.ENVS.start(options, RunContext(tmp_path, workers=1, progress=False))
    typed = run.summarize(SweepStats())  # the runs are on disk: summarised again
    assert isinstance(typed, ex.EnvsResult) and typed.sb3_long is None
    assert isinstance(typed.runs, RunsSummary) and isinstance(typed.settings, EnvsSettings)
    assert isinstance(typed.timing, RunTiming) and typed.timing.runs_trained == 0
    assert [e.env for e in typed.runs.envs] == ["FrozenLake-v1"] == list(typed.settings.envs)
    assert (typed.settings.runs, typed.settings.tabular_steps) == (2, 1000)
    again = json.loads((tmp_path / "envs" / "summary.json").read_text())
    assert again == json.loads(json.dumps(typed.to_dict()))  # (its tuples are JSON lists)
    # the same summary as the first invocation's but for the timing
    assert {k: v for k, v in again.items() if k != "timing"} == {
        k: v for k, v in json.loads(json.dumps(written)).items() if k != "timing"}
    assert (tmp_path / "envs" / "section.md").read_text() == typed.section()
