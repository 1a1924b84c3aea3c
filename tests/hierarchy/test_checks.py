"""Every abstract level checked against its exact model (issue 21, item 1)."""

import dataclasses

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.experiments.domains import get_domain
from abshape.experiments.experiment_config import load_config
from abshape.experiments.tasks import make_task_spec
from abshape.hierarchy import train_hierarchy
from abshape.hierarchy.checks import did_learn, exact_level, retrain_budgets
from abshape.mdp import value_iteration


def _levels(fig="fig3a", steps=None, ground_steps=2000):
    levels = get_domain("gridworld").levels(make_task_spec(load_config(fig), "shaped", 0))
    top, ground = levels
    if steps is not None:
        top = dataclasses.replace(top, config=top.config.replace(
            total_steps=steps, eval_every=max(1, steps // 5)))
    ground = dataclasses.replace(ground, config=ground.config.replace(
        total_steps=ground_steps, eval_every=ground_steps))
    return [top, ground]


def test_the_rule_needs_both_the_success_and_the_value():
    assert did_learn(0.40, 0.44, 0.95, 1.0)
    assert not did_learn(0.0, 0.44, 1.0, 1.0)  # V ≡ 0: a random walk that reaches the goal
    assert not did_learn(0.44, 0.44, 0.5, 1.0)  # the greedy policy loops half the time
    assert did_learn(0.0, 0.0, 0.0, 0.0)  # nothing to learn


def test_exact_level_matches_value_iteration_and_a_hand_computed_success():
    top = _levels()[0]
    ex = exact_level(top.mdp, top.config.time_limit)
    sol = value_iteration(top.mdp)
    assert ex.v_start == pytest.approx(float(top.mdp.initial @ sol.values))
    # 4-rooms' room MDP: 2 moves to the goal room, each succeeds w.p. 0.9 (else stays), so
    # within 30 steps the goal is all but certain: 1 - P(< 2 successes in 30 tries)
    p_fail = 0.1 ** 30 + 30 * 0.9 * 0.1 ** 29
    assert ex.success == pytest.approx(1 - p_fail)


def test_a_learnt_level_is_kept_bit_identically_by_auto():
    levels = _levels()  # Fig. 3a's room level: 10k steps, learns
    learn = train_hierarchy(levels, [0, 1], workers=1)
    auto = train_hierarchy(levels, [0, 1], workers=1, abstract_solver="auto")
    assert [c.action for c in auto.checks[0]] == ["kept", "kept"]
    assert auto.checks[1] is None  # the ground has no check
    for a, b in zip(learn.runs, auto.runs, strict=True):
        for ra, rb in zip(a, b, strict=True):
            assert np.array_equal(ra.q_passive, rb.q_passive)
    assert np.array_equal(learn.potentials[1], auto.potentials[1])
    c = learn.checks[0][0]
    assert c.learnt and c.learnt_v_start == pytest.approx(
        float(levels[0].mdp.initial @ learn.runs[0][0].q_passive.max(axis=1)))


def test_a_level_that_learnt_nothing_is_named_retrained_then_replaced_by_exact_values():
    levels = _levels(steps=3)  # 3 steps: the table stays (nearly) 0
    learn = train_hierarchy(levels, [0], workers=1)
    c = learn.checks[0][0]
    assert not c.learnt and c.action.startswith("not learnt")
    assert retrain_budgets(levels[0].config)[-1].total_steps == 48
    auto = train_hierarchy(levels, [0], workers=1, abstract_solver="auto")
    c = auto.checks[0][0]
    assert c.action == "exact values" and c.replaced and c.steps == 48  # retrained 12, 48
    # the ground's potential is V* ∘ φ, the exact values
    v = value_iteration(levels[0].mdp).values
    assert np.allclose(auto.potentials[1][0], levels[1].mapping.potential(v))


def test_exact_solver_trains_no_abstract_level_and_passes_v_star_down():
    levels = _levels(steps=3)
    res = train_hierarchy(levels, [0, 1], workers=1, abstract_solver="exact")
    assert all(r.n_episodes == 0 for r in res.runs[0])
    assert [c.action for c in res.checks[0]] == ["exact (not trained)"] * 2
    exact_src = [levels[0], dataclasses.replace(levels[1], potential_source="exact")]
    ref = train_hierarchy(exact_src, [0, 1], workers=1)
    assert np.allclose(res.potentials[1], ref.potentials[1])
    assert res.checks[0][0].greedy_success == pytest.approx(res.checks[0][0].exact_success)


def test_a_bad_solver_is_refused():
    with pytest.raises(AbshapeError, match="abstract_solver is 'magic'; use one of learn"):
        train_hierarchy(_levels(), [0], abstract_solver="magic")
