"""The typed records between the pipeline's stages serialise to the same JSON as ever."""

from __future__ import annotations

import json

import pytest
from tests.experiments.exp_helpers import tiny

from abshape.core import AbshapeError
from abshape.experiments import verdicts
from abshape.experiments.experiment_config import CLAIM_CHECKS, FIGURES, ClaimSpec, load_config
from abshape.experiments.metrics import RunMetrics, run_metrics
from abshape.experiments.results import load_run
from abshape.experiments.runner import run_sweep
from abshape.experiments.summary import CurveSummary, summarize_figure
from abshape.experiments.tasks import TaskSpec, make_spec, make_task_spec, make_tasks


@pytest.mark.parametrize("name", FIGURES)
def test_task_spec_round_trips_and_matches_the_task(name: str) -> None:
    config = load_config(name)
    for task in make_tasks(config, runs=1):
        spec = make_task_spec(config, task.curve, task.seed)
        assert spec.to_json() == task.spec
        assert spec.key() == task.key
        assert TaskSpec.from_json(task.spec) == spec
        assert json.loads(task.spec) == make_spec(config, task.curve, task.seed)
        assert spec.total_steps == task.total_steps


def test_task_spec_counts_every_level_and_refuses_another_version() -> None:
    spec = make_task_spec(load_config("hierarchy"), "shaped_blocks4_2", 0)
    assert spec.shaping is not None
    levels = [spec.agent, spec.shaping.agent, *(m.agent for m in spec.shaping.middle)]
    assert spec.total_steps == sum(c.total_steps for c in levels)
    assert spec.level_names() == ["rooms", "blocks4", "blocks2", "grid"]
    old = dict(spec.to_dict(), version=0)
    with pytest.raises(AbshapeError, match="version 0"):
        TaskSpec.from_dict(old)


def test_curve_summary_writes_the_same_summary_json_and_reads_it_back(tmp_path) -> None:
    config = tiny("fig4b", runs=2)
    run_sweep([config], tmp_path, progress=False)
    summary, analysis = summarize_figure(config, tmp_path)
    on_disk = json.loads((tmp_path / config.name / "summary.json").read_text())
    assert on_disk == summary
    for entry in on_disk.values():
        typed = CurveSummary.from_dict(entry)
        assert list(typed.to_dict()) == list(entry)  # same keys, same order
        assert typed.to_dict() == entry
        assert typed.reached_fraction == entry["n_reached"] / entry["runs"]
        assert "returns_before_first_goal" in entry  # fig4b plots it
        # the per-run metrics the summary was made of, measured again from the run files
        runs = [load_run(tmp_path / config.name / f) for f in entry["run_files"]]
        measured = [RunMetrics.of(r, entry["optimal_expected_length"], entry["tolerance"])
                    for r in runs]
        assert [m.episodes_to_optimum for m in measured] == entry["episodes_to_optimum"]
        assert [m.returns_before_first_goal_range for m in measured] == \
            entry["returns_before_first_goal_range"]
        assert [m.to_dict() for m in measured] == [
            run_metrics(r, entry["optimal_expected_length"], entry["tolerance"]) for r in runs]
    assert analysis["claims"] == verdicts.evaluate_claims(config, on_disk)


def run_metrics_stub() -> dict:
    return {"seed": 0, "episodes_to_optimum": None, "steps_to_optimum": None,
            "final_expected_length": 1.0, "final_rollout_length": 1.0,
            "final_expected_return": 0.0, "auc_expected_length": 1.0, "training_episodes": 0,
            "goal_episodes": 0, "final_gap": 0.0, "first_goal_episode": None,
            "returns_before_first_goal": []}


def test_run_metrics_dict_is_the_dataclass() -> None:
    m = RunMetrics(**{**run_metrics_stub(), "returns_before_first_goal": [0.5, -0.25, 2.0]})
    assert m.returns_before_first_goal_range == 2.25
    assert RunMetrics(**run_metrics_stub()).returns_before_first_goal_range is None
    assert list(m.to_dict()) == list(run_metrics_stub())


def test_curve_summary_names_bad_keys() -> None:
    with pytest.raises(AbshapeError, match="missing keys"):
        CurveSummary.from_dict({"label": "x"})


def test_every_claim_kind_has_a_check() -> None:
    from abshape.experiments.experiment_config import SUCCESS_CLAIM_CHECKS
    assert set(verdicts.CHECKS) == set(CLAIM_CHECKS) | set(SUCCESS_CLAIM_CHECKS)


@pytest.mark.parametrize(("check", "reached", "expected"), [
    ("all_converge", [1, 2, 3, 4], verdicts.REPRODUCED),
    ("all_converge", [1, 2, None, None], verdicts.PARTLY),
    ("all_converge", [1, None, None, None], verdicts.NOT),
    ("never_converges", [None] * 4, verdicts.REPRODUCED),
    ("never_converges", [1, 2, None, None], verdicts.PARTLY),
    ("never_converges", [1, 2, 3, None], verdicts.NOT),
])
def test_convergence_checks_on_hand_made_counts(check: str, reached: list, expected: str) -> None:
    n_reached = sum(v is not None for v in reached)

    class Curve:  # only what the check reads
        runs = len(reached)
        final_relative_gap = [0.0] * len(reached)
        reached_fraction = n_reached / len(reached)

    claim = ClaimSpec.from_dict({"check": check, "curves": ["a"], "text": "t"}, "claim")
    Curve.n_reached = n_reached  # type: ignore[attr-defined]
    verdict, measured = verdicts.CHECKS[check](claim, {"a": Curve()})  # type: ignore[dict-item]
    assert verdict == expected
    assert f"{n_reached}/4 runs reach the optimum" in measured


def _success(steps: list[int | None], finals: list[float], cum: list[float]):
    from abshape.experiments.summary import SuccessCurveSummary

    return SuccessCurveSummary(
        runs=len(steps), final_success_rate=sum(finals) / len(finals),
        final_success_rate_per_run=finals, steps_to_80pct_success=steps,
        training_success_rate=0.0, training_success_rate_per_run=[0.0] * len(steps),
        final_cumulative_reward=cum, curves={}, wall_s=[0.0] * len(steps))


def test_success_summary_keeps_the_key_order_of_both_kinds_of_curve() -> None:
    import numpy as np

    from abshape.experiments.summary import success_summary

    steps = [np.array([0, 50, 100])] * 2
    succ = [np.array([0.0, 0.8, 1.0]), np.array([0.0, 0.2, 0.6])]
    cum = np.array([[0.0, 1.0, 3.0], [0.0, 0.0, 1.0]])
    dqn = success_summary(steps, succ, cum, [0.5, 0.1], [1.0, 2.0],
                          {"return": np.stack(succ)}, seeds=[0, 1], steps_per_s=[9.0, 9.0])
    assert list(dqn.to_dict()) == [
        "runs", "seeds", "final_success_rate", "final_success_rate_per_run",
        "steps_to_80pct_success", "training_success_rate", "training_success_rate_per_run",
        "final_cumulative_reward", "curves", "steps_per_s", "wall_s"]
    assert dqn.steps_to_80pct_success == [50, None] and dqn.final_success_rate == 0.8
    assert dqn.final_cumulative_reward == [3.0, 1.0]
    assert list(dqn.curves) == ["eval_step", "success_mean", "success_std", "return_mean",
                                "return_std", "cumulative_reward_mean", "cumulative_reward_std"]
    tab = success_summary(steps, succ, cum, [0.5, 0.1], [1.0, 2.0], {},
                          final_exact_return=[0.9, 0.4])
    assert list(tab.to_dict())[:5] == ["runs", "final_success_rate",
                                       "final_success_rate_per_run", "final_exact_return",
                                       "steps_to_80pct_success"]


def test_success_checks_on_hand_made_curves() -> None:
    budget = 1000  # never = 2000
    shaped = _success([100, 300, None], [1.0, 0.9, 0.5], [5.0, 5.0, 5.0])  # median 300
    plain = _success([500, None, None], [0.9, 0.2, 0.1], [1.0, 1.0, 1.0])  # median 2000
    holds, text = verdicts.check_faster_to_success({"s": shaped, "p": plain}, ("s", "p"), budget)
    assert holds and "shaped 300 vs plain never" in text
    holds, _ = verdicts.check_faster_to_success({"s": plain, "p": shaped}, ("s", "p"), budget)
    assert not holds
    holds, text = verdicts.check_fastest_and_best({"s": shaped, "p": plain}, ("s", "p"), budget)
    assert holds and text.startswith("median steps to 80% greedy success: p never, s 300")
    worse_final = _success([100, 300, None], [0.3, 0.3, 0.3], [5.0] * 3)  # ends worse: 0.3 < 0.4
    holds, _ = verdicts.check_fastest_and_best({"s": worse_final, "p": plain}, ("s", "p"),
                                               budget)
    assert not holds
    v = verdicts.success_verdict("faster_to_success", "c", {"s": shaped.to_dict(),
                                                            "p": plain.to_dict()}, ("s", "p"),
                                 budget)
    assert list(v) == ["claim", "holds", "verdict", "text"] and v["verdict"] == "holds"


def test_one_validation_helper_names_the_key_path() -> None:
    import numpy as np

    from abshape import validation as validate
    from abshape.experiments import fig6
    from abshape.experiments.runner import run_sweep as sweep

    assert validate.check_int("runs", np.int64(3), 1) == 3
    with pytest.raises(AbshapeError, match=r"^runs is True; it must be an integer$"):
        validate.check_int("runs", True, 1)
    with pytest.raises(AbshapeError, match=r"^run_fig6_grid: steps is 0; it must be >= 1$"):
        fig6.run_fig6_grid("unused", runs=1, steps=0, progress=False)
    with pytest.raises(AbshapeError, match=r"on_change is 'rerum'; .*did you mean 'rerun'"):
        sweep([], "unused", on_change="rerum")
    with pytest.raises(AbshapeError, match=r"^x: unknown key 'b'; allowed keys are a$"):
        validate.check_keys("x", {"a": 1, "b": 2}, ("a",))
