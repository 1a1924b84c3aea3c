"""The finite-horizon induction that stops when the values settle (issue 25).

The reference is the full backward induction over every step, written out here; the compact
plan must give the same per-step policies, the same values and the same report keys, and a
time limit of 10**7 must cost neither T x S memory nor T steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from abshape.analysis.horizon import HorizonPlan, plan_values
from abshape.analysis.quality import (
    analyze,
    biased_horizon_plan,
    biased_horizon_policies,
    biased_mdp,
    nonstationary_values,
)
from abshape.core import AbshapeError
from abshape.envs import grid_mdp, load_map, region_mapping, room_mdp
from abshape.mdp import q_from_values, value_iteration


def _full_induction(mdp, potential, T, prefer, tie_tol=1e-9):
    middle, last = biased_mdp(mdp, potential, None, "kept"), biased_mdp(mdp, potential, 1)
    out = np.empty((T, mdp.n_states), dtype=np.int64)
    values, rows = np.zeros(mdp.n_states), np.arange(mdp.n_states)
    for t in range(T - 1, -1, -1):
        q = q_from_values(last if t == T - 1 else middle, values)
        best = q.max(axis=1)
        optimal = q >= best[:, None] - tie_tol
        pol = np.where(optimal[rows, prefer], prefer, np.argmax(optimal, axis=1))
        out[t], values = pol, best
    return out


def _rooms8():
    grid = load_map("rooms8")
    ground = grid_mdp(grid, 0.05, 0.95)
    phi = region_mapping(grid)
    potential = phi.potential(value_iteration(room_mdp(grid)).values)
    rho = value_iteration(ground).policy.astype(np.int64)
    return ground, room_mdp(grid), phi, potential, rho


@pytest.mark.parametrize("T", [1, 2, 40, 1500])
def test_the_plan_is_the_full_induction_bit_for_bit(T):
    ground, _, _, potential, rho = _rooms8()
    full = _full_induction(ground, potential, T, rho)
    assert np.array_equal(biased_horizon_policies(ground, potential, T, prefer=rho,
                                                  tie_tol=1e-9), full)
    plan = biased_horizon_plan(ground, potential, T, prefer=rho, tie_tol=1e-9)
    v = value_iteration(ground).values
    assert np.array_equal(plan_values(ground, plan, v), nonstationary_values(ground, full, v))


def test_a_huge_time_limit_settles_early_and_allocates_nothing_per_step(monkeypatch):
    from abshape import validation

    ground, abstract, phi, potential, rho = _rooms8()
    plan = biased_horizon_plan(ground, potential, 10 ** 7, prefer=rho)
    assert len(plan.tail) < 2000 and plan.n_stationary == 10 ** 7 - len(plan.tail)
    # the report from the plan equals the report of a limit just past the settling, shifted
    r_huge = analyze(ground, abstract, phi, time_limit=10 ** 7)
    r_small = analyze(ground, abstract, phi, time_limit=len(plan.tail) + 5)
    assert r_huge.horizon_value_loss == r_small.horizon_value_loss
    assert r_huge.horizon_differ_max == r_small.horizon_differ_max
    assert r_huge.horizon_steps_differ == r_small.horizon_steps_differ
    shift = 10 ** 7 - (len(plan.tail) + 5)
    assert r_huge.horizon_first_differing_step == r_small.horizon_first_differing_step + shift
    monkeypatch.setattr(validation, "memory_limit", lambda: 10 ** 9)
    with pytest.raises(AbshapeError, match=r"the \(10000000, 144\) per-step policies needs "
                                           r"about 12 GB"):
        plan.full()


def test_the_compact_plan_expands_in_order():
    p = HorizonPlan(np.array([2, 2]), np.array([[0, 1], [1, 1]]), 4)
    assert p.full().tolist() == [[2, 2], [2, 2], [0, 1], [1, 1]]
    stat, tail = p.differ(np.array([2, 1]))
    assert stat == 1 and tail.tolist() == [1, 1]
