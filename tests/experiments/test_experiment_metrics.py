"""Per-run metrics: optimum (against BFS and closed forms), time to optimum, AUC."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from abshape.envs.grid import grid_mdp
from abshape.envs.maps import load_map
from abshape.experiments import metrics
from abshape.mdp import TabularMDP


def test_optimum_without_noise_is_the_bfs_distance():
    # SPEC §1.1: BFS optimum 11 steps (4-rooms) and 26 steps (8-rooms).
    assert metrics.optimal_expected_length(grid_mdp(load_map("rooms4"), 0.0, 0.95), 50) == \
        pytest.approx(11.0)
    assert metrics.optimal_expected_length(grid_mdp(load_map("rooms8"), 0.0, 0.98), 100) == \
        pytest.approx(26.0)


def test_optimum_with_noise_is_longer_and_capped_by_the_limit():
    m = grid_mdp(load_map("rooms8"), 0.05, 0.98)
    assert 26.0 < metrics.optimal_expected_length(m, 100) < 26.0 * 1.1
    assert metrics.optimal_expected_length(m, 10) == pytest.approx(10.0)


def test_optimum_geometric_closed_form():
    # Each step ends the episode w.p. 1/2: E[min(τ, 3)] = 1 + 1/2 + 1/4.
    m = TabularMDP.from_transitions(2, 1, [
        (0, 0, 0, 0.5, 0.0, False), (0, 0, 1, 0.5, 1.0, True), (1, 0, 1, 1.0, 0.0, True)],
        initial=[1, 0], gamma=0.9)
    assert metrics.optimal_expected_length(m, 3) == pytest.approx(1.75)


def fake_run(lengths, episodes, steps):
    return SimpleNamespace(exact_length=np.array(lengths, dtype=float),
                           eval_episode=np.array(episodes), eval_step=np.array(steps))


def test_episodes_and_steps_to_optimum():
    run = fake_run([50, 10.4, 13, 10.2, 9.6, 10.0], [0, 5, 9, 14, 20, 30],
                   [0, 100, 200, 300, 400, 500])
    # within 5% of 10: [9.5, 10.5]; 13 breaks the first streak, so the stable start is index 3.
    assert metrics.episodes_to_optimum(run, 10.0) == 14
    assert metrics.steps_to_optimum(run, 10.0) == 300
    assert metrics.episodes_to_optimum(fake_run([10, 20], [0, 3], [0, 9]), 10.0) is None
    assert metrics.episodes_to_optimum(fake_run([10, 10], [0, 3], [0, 9]), 10.0) == 0


def test_auc_by_hand():
    # trapezoid: (50+10)/2*10 + 10*10 = 400 over 20 steps.
    assert metrics.area_under_curve(np.array([0, 10, 20]), np.array([50.0, 10.0, 10.0])) == 20.0


def test_returns_before_first_goal():
    run = SimpleNamespace(episode_terminated=np.array([False, False, True, False]),
                          episode_shaped_return=np.array([-0.5, -0.4, 0.9, 1.0]))
    assert metrics.returns_before_first_goal(run).tolist() == [-0.5, -0.4]
    never = SimpleNamespace(episode_terminated=np.zeros(2, bool),
                            episode_shaped_return=np.array([-1.0, -2.0]))
    assert metrics.returns_before_first_goal(never).tolist() == [-1.0, -2.0]
