"""The learner registry: one entry per learner, and everything that names a learner asks it."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest

from abshape.agents import ALGORITHMS, TabularConfig, make_learner, train_tabular
from abshape.agents.config import Algorithm
from abshape.agents.engine import run_delayed_q_kernel, run_q_kernel
from abshape.agents.learners import DelayedQLearner, QLearner
from abshape.agents.registry import LEARNERS, LearnerSpec, learner_spec
from abshape.core import AbshapeError
from abshape.mdp import TabularMDP


def _chain(gamma: float = 0.9, reward: float = 1.0) -> TabularMDP:
    return TabularMDP.from_transitions(
        2, 1, [(0, 0, 1, 1.0, reward, True), (1, 0, 1, 1.0, 0.0, True)], [1, 0], gamma)


def test_the_config_accepts_exactly_the_registered_learners() -> None:
    assert ALGORITHMS == ("q_learning", "active_passive", "delayed_q") == tuple(LEARNERS)
    assert typing.get_args(Algorithm) == ALGORITHMS  # the type checkers' list follows
    with pytest.raises(AbshapeError, match="use one of q_learning, active_passive, delayed_q"):
        TabularConfig("sarsa", 10, 5)  # type: ignore[arg-type]


def test_each_entry_names_its_kernel_class_and_fields() -> None:
    expected = {"q_learning": (run_q_kernel, QLearner, False, True),
                "active_passive": (run_q_kernel, QLearner, True, True),
                "delayed_q": (run_delayed_q_kernel, DelayedQLearner, False, False)}
    config_fields = {f.name for f in dataclasses.fields(TabularConfig)}
    for name, (kernel, cls, two, takes_phi) in expected.items():
        spec = learner_spec(name)
        assert isinstance(spec, LearnerSpec) and spec.name == name
        module, _, attr = spec.kernel.partition(":")
        assert getattr(__import__(module, fromlist=[attr]), attr) is kernel
        assert spec.generic_class() is cls
        assert (spec.two_tables, spec.takes_potential) == (two, takes_phi)
        assert set(spec.config_fields) <= config_fields, name
        assert callable(spec.runner_function())


def test_the_generic_class_and_the_result_follow_the_registry() -> None:
    for name in LEARNERS:
        cfg = TabularConfig(name, total_steps=20, time_limit=5, eval_every=10)  # type: ignore[arg-type]
        assert type(make_learner(cfg, 2, 1, 0.9, 0)) is learner_spec(name).generic_class()
        [run] = train_tabular(_chain(), cfg, [0], workers=1)
        assert (run.q_active is not None) == learner_spec(name).two_tables
        assert run.algorithm == name


def test_a_learner_without_potential_refuses_one_and_checks_its_model() -> None:
    cfg = TabularConfig("delayed_q", total_steps=20, time_limit=5)
    with pytest.raises(AbshapeError, match="delayed_q does not use a potential"):
        train_tabular(_chain(), cfg, [0], potential=[0.0, 0.0])
    with pytest.raises(AbshapeError, match="delayed_q does not use a potential"):
        make_learner(cfg, 2, 1, 0.9, 0, potential=np.zeros(2))
    with pytest.raises(AbshapeError, match="rewards in"):
        train_tabular(_chain(reward=2.0), cfg, [0])
    with pytest.raises(AbshapeError, match="gamma < 1"):
        train_tabular(_chain(gamma=1.0), cfg, [0])


def test_unknown_names_are_refused_with_the_known_ones() -> None:
    with pytest.raises(AbshapeError, match="unknown learner 'dqn'; use one of q_learning"):
        learner_spec("dqn")


def test_report_wording_and_episode_end_semantics() -> None:
    ap = TabularConfig("active_passive", 10, 5, end_mode="zeroed")
    assert learner_spec("active_passive").end_semantics(ap, True) == (
        "terminated: no bootstrap; truncated: passive bootstrap, active no bootstrap; "
        "shaping at every episode end: last potential zeroed (return-invariant)")
    assert learner_spec("active_passive").end_semantics(ap, False).endswith(
        "(no potential given: zero shaping)")
    dq = TabularConfig("delayed_q", 10, 5, delayed_mask_terminal=False,
                       passive_bootstrap_on_truncation=False)
    assert learner_spec("delayed_q").end_semantics(dq, False) == (
        "terminated: no bootstrap; truncated (time limit): no bootstrap; goal unmasked "
        "(bootstraps from its optimistic 1/(1-γ), the authors' code)")
    q = TabularConfig("q_learning", 10, 5, alpha_start=0.5, alpha_end=0.1)
    assert learner_spec("q_learning").describe(q.to_dict()) == "q_learning (α 0.5→0.1, ε 1.0→0.0)"
    assert learner_spec("delayed_q").describe(dq.to_dict()) == (
        "delayed_q (m 30, ε1 0.01, δ 0.1)")


def test_the_registry_wording_is_the_reports() -> None:
    """The experiments' sentence (experiments/summary.end_semantics) is the registry's."""
    summary = pytest.importorskip("abshape.experiments.summary")
    for cfg in (TabularConfig("q_learning", 10, 5),
                TabularConfig("active_passive", 10, 5, active_bootstrap_on_truncation=True),
                TabularConfig("active_passive", 10, 5, end_mode="zeroed"),
                TabularConfig("delayed_q", 10, 5),
                TabularConfig("delayed_q", 10, 5, delayed_mask_terminal=False)):
        for shaped in (False, True):
            assert learner_spec(cfg.algorithm).end_semantics(cfg, shaped) == \
                summary.end_semantics(cfg, shaped)
