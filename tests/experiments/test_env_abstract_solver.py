"""``abshape env``'s abstract level: judged against its exact model, said when it did not learn.

A starved abstract level (a few steps of Q-learning) cannot learn; ``learn`` keeps it and says
so with the fix, ``auto`` retrains it and then replaces it by its exact values, and a run whose
every seed was replaced is the run of ``exact`` bit for bit (both shape the ground with Q*).
"""

from __future__ import annotations

import json

import pytest

from abshape.cli import main
from abshape.experiments import env_plan
from abshape.experiments.env_train import train_on_env

ENV = dict(env_kwargs={"is_slippery": False}, abstraction="quadrants", steps=3000,
           seeds=[0, 1])


@pytest.fixture
def starved(monkeypatch):
    """The abstract level gets 10 steps (its retrainings 40, then 160): it cannot learn."""
    monkeypatch.setattr(env_plan, "ABSTRACT_STEPS", 10)


def test_a_level_that_did_not_learn_is_said_with_the_fix(starved):
    r = train_on_env("FrozenLake-v1", abstract_solver="learn", **ENV)
    assert len(r.level_checks) == 2 and not any(c.learnt for c in r.level_checks)
    lines = r.not_learnt()
    assert "did not learn in 2/2 seeds" in lines[0] and "--abstract-solver auto" in lines[0]
    level = r.to_dict()["abstract_level"]
    assert level["learnt"] == [False, False] and level["action"][0].startswith("not learnt")


def test_auto_replaces_a_failed_level_by_its_exact_values_as_exact_does(starved):
    auto = train_on_env("FrozenLake-v1", abstract_solver="auto", **ENV)
    exact = train_on_env("FrozenLake-v1", abstract_solver="exact", **ENV)
    assert [c.action for c in auto.level_checks] == ["exact values"] * 2
    assert auto.success_curves == exact.success_curves
    assert auto.success_rate == 1.0  # shaped by V*, the 6-step path is found
    assert "replaced by the level's exact values" in auto.not_learnt()[0]


def test_a_learnt_level_says_nothing():
    r = train_on_env("FrozenLake-v1", learner="ours", **ENV)
    assert r.abstract_solver == "learn" and all(c.learnt for c in r.level_checks)
    assert r.success_rate == 1.0 and r.not_learnt() == []


def test_the_cli_defaults_to_auto_and_warns_on_stderr(starved, capsys):
    args = ["env", "FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--abstraction",
            "quadrants", "--steps", "3000", "--seeds", "2", "--json"]
    assert main(args) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["abstract_solver"] == "auto"
    assert out["abstract_level"]["action"] == ["exact values"] * 2
    assert "abshape env: warning: level 'abstract' did not learn" in captured.err
    assert any("did not learn" in w for w in out["warnings"])
    assert main([*args, "--abstract-solver", "learn"]) == 0
    learn = capsys.readouterr()
    assert json.loads(learn.out)["abstract_level"]["learnt"] == [False, False]
    assert "--abstract-solver auto retrains it" in learn.err


def test_an_unknown_solver_is_one_line_before_any_work():
    with pytest.raises(Exception, match="--abstract-solver 'fast'"):
        env_plan.plan_env_run("FrozenLake-v1", abstract_solver="fast")


def test_failure_kept_with_every_end_zeroed_is_refused_in_one_line():
    with pytest.raises(Exception, match="--failure-end-mode kept is for --end-mode kept"):
        env_plan.plan_env_run("FrozenLake-v1", end_mode="zeroed", failure_end_mode="kept")
