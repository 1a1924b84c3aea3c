"""The abstract model induced from the ground: exact (options' exit distributions) and sampled."""

from __future__ import annotations

import numpy as np
import pytest

from abshape.abstraction import partition_abstract_mdp
from abshape.abstraction.induced import (
    TransitionSamples,
    estimate_abstract_mdp,
    induced_abstract_mdp,
    option_policies,
    sample_options,
)
from abshape.core import AbshapeError
from abshape.envs import grid_mdp, load_map
from abshape.mdp import TabularMDP, value_iteration

GAMMA = 0.9


def hand_model() -> TabularMDP:
    """Blocks A = {0, 1}, B = {2}, C = {3} (goal); actions 0, 1.

    0: a0 -> 1; a1 -> 2 (0.5) or stays (0.5).   1: a0 -> 2 (0.8) or the goal (0.2); a1 -> 0.
    2: a0 -> the goal (0.9) or stays (0.1); a1 -> 0.   3: the goal, terminating self-loops.
    """
    return TabularMDP.from_transitions(4, 2, [
        (0, 0, 1, 1.0, 0.0, False), (0, 1, 2, 0.5, 0.0, False), (0, 1, 0, 0.5, 0.0, False),
        (1, 0, 2, 0.8, 0.0, False), (1, 0, 3, 0.2, 1.0, True), (1, 1, 0, 1.0, 0.0, False),
        (2, 0, 3, 0.9, 1.0, True), (2, 0, 2, 0.1, 0.0, False), (2, 1, 0, 1.0, 0.0, False),
        (3, 0, 3, 1.0, 0.0, True), (3, 1, 3, 1.0, 0.0, True)], initial=[1, 0, 0, 0],
        gamma=0.95)


LABELS = [0, 0, 1, 2]
MU = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])  # 0: a1, 1: a0, 2: a0


def entries(m: TabularMDP, i: int, j: int) -> list[tuple[int, float, float, bool]]:
    lo, hi = m.ptr[i * m.n_actions + j], m.ptr[i * m.n_actions + j + 1]
    return sorted((int(m.next_state[k]), round(float(m.prob[k]), 12),
                   round(float(m.reward[k]), 12), bool(m.terminated[k])) for k in range(lo, hi))


def test_induced_model_by_hand():
    a = induced_abstract_mdp(hand_model(), LABELS, GAMMA, policies=MU)
    # A, started uniformly on {0, 1}: from 0 the option leaves to B surely (geometric), from 1
    # to B w.p. 0.8 and into the goal w.p. 0.2: 0.5 * 1 + 0.5 * 0.8 = 0.9 to B, 0.1 to C.
    for j in (1, 2):
        assert entries(a, 0, j) == [(1, 0.9, 0.0, False), (2, 0.1, 1.0, True)]
        assert entries(a, 1, [0, 2][j - 1]) == [(2, 1.0, 1.0, True)]   # B: 0.1 loops, then C
        assert entries(a, 2, [0, 1][j - 1]) == [(2, 1.0, 0.0, True)]   # the goal block ends
    assert entries(a, 0, 0) == [(0, 1.0, 0.0, False)]                  # "go to A" in A: stay
    assert entries(a, 2, 2) == [(2, 1.0, 0.0, True)]                   # goal block: terminates
    v = value_iteration(a).values
    assert np.allclose(v, [0.9 * GAMMA * 1.0 + 0.1 * 1.0, 1.0, 0.0])  # 0.91, 1, 0
    assert a.initial.tolist() == [1.0, 0.0, 0.0]


def test_weights_and_options_that_never_leave():
    m = hand_model()
    a = induced_abstract_mdp(m, LABELS, GAMMA, policies=MU, weights=[1, 0, 1, 1])
    assert entries(a, 0, 1) == [(1, 1.0, 0.0, False)]     # started in 0 only: to B surely
    loop = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])  # 0 -> 1 -> 0 -> ...
    a = induced_abstract_mdp(m, LABELS, GAMMA, policies=loop)
    assert entries(a, 0, 1) == [(0, 1.0, 0.0, False)]     # never leaves A: stays
    # half the runs start in 1 but a1 at 1 goes back into the trap: stays too; B still exits
    assert entries(a, 1, 2) == [(2, 1.0, 1.0, True)]


def test_default_options_head_for_their_block():
    m = hand_model()
    mu = option_policies(m, LABELS)
    assert mu[1, 0].tolist() == [0.0, 1.0]   # to reach B from 0: a1 (a0 only reaches 1)
    assert mu[0, 2].tolist() == [0.0, 1.0]   # to reach A from 2: a1
    # to reach C from 0 (ground γ 0.95): a0 to 1, then a0 there (0.2 into C, 0.8 into B):
    # V(0) = max(γ V(1), 0.5 γ V(2) / (1 - 0.5 γ)) with V(2) = 0.9 / (1 - 0.1 γ), V(1) =
    # 0.2 + 0.8 γ V(2): 0.908 against 0.900
    assert mu[2, 0].tolist() == [1.0, 0.0] and mu[2, 1].tolist() == [1.0, 0.0]
    a = induced_abstract_mdp(m, LABELS, GAMMA)
    assert entries(a, 1, 0) == [(0, 1.0, 0.0, False)]     # "go to A" from B arrives
    assert entries(a, 0, 2) == [(1, 0.8, 0.0, False), (2, 0.2, 1.0, True)]
    assert value_iteration(a).values[0] == pytest.approx(0.8 * GAMMA + 0.2)  # go to C: 0.92


def test_samples_converge_to_the_exact_model():
    m = hand_model()
    exact = induced_abstract_mdp(m, LABELS, GAMMA, policies=MU)
    goal = np.array([False, False, True])
    errors = []
    for n in (50, 5000):
        s = sample_options(m, LABELS, n, seed=3, policies=MU)
        assert s.state.size == n * 6                      # 3 blocks x 2 targets each
        est = estimate_abstract_mdp(s, LABELS, min_count=1, gamma=GAMMA, initial=m.initial,
                                    goal_blocks=goal)
        errors.append(np.abs(est.dense_transitions() - exact.dense_transitions()).max())
        assert np.array_equal(est.initial, exact.initial)
    assert errors[1] < 0.02 and errors[1] < errors[0]
    v_est = value_iteration(est).values
    assert np.allclose(v_est, value_iteration(exact).values, atol=0.01)
    assert np.allclose(est.expected_reward(), exact.expected_reward(), atol=0.02)


def test_samples_on_rooms4_converge_to_the_induced_model():
    g = load_map("rooms4")
    ground = grid_mdp(g)
    exact = induced_abstract_mdp(ground, g.cell_region, GAMMA)
    s = sample_options(ground, g.cell_region, 300, seed=0)
    goal = np.array([r in g.goal_regions for r in g.regions])
    est = estimate_abstract_mdp(s, g.cell_region, min_count=20, gamma=GAMMA,
                                initial=ground.initial, goal_blocks=goal)
    assert np.abs(est.dense_transitions() - exact.dense_transitions()).max() < 0.06
    v_exact, v_est = value_iteration(exact).values, value_iteration(est).values
    assert np.allclose(v_est, v_exact, atol=0.01)
    # the options reach the goal room (y) from its neighbours (g, b) almost surely
    y = g.regions.index("y")
    assert v_exact[g.regions.index("g")] > 0.99 and v_exact[y] == 0.0


def test_min_count_and_fallback():
    m = hand_model()
    s = sample_options(m, LABELS, 5, seed=0, policies=MU)
    goal = np.array([False, False, True])
    est = estimate_abstract_mdp(s, LABELS, min_count=6, gamma=GAMMA, goal_blocks=goal)
    for i in range(3):
        for j in range(3):
            assert entries(est, i, j) == [(i, 1.0, 0.0, i == 2)]   # all short: stay
    fb = partition_abstract_mdp(m, LABELS, 0.1, GAMMA)
    est = estimate_abstract_mdp(s, LABELS, min_count=6, gamma=GAMMA, fallback=fb)
    assert np.array_equal(est.dense_transitions(), fb.dense_transitions())
    est = estimate_abstract_mdp(s, LABELS, min_count=5, gamma=GAMMA, fallback=fb)
    assert entries(est, 1, 0) == [(2, 1.0, 1.0, True)]               # 5 samples: estimated


def test_bad_input_is_refused():
    m = hand_model()
    with pytest.raises(AbshapeError, match="policies has shape"):
        induced_abstract_mdp(m, LABELS, policies=np.ones((4, 3)) / 3)
    with pytest.raises(AbshapeError, match="action probabilities"):
        induced_abstract_mdp(m, LABELS, policies=np.ones((4, 2)))
    with pytest.raises(AbshapeError, match="weights"):
        induced_abstract_mdp(m, LABELS, weights=[1, -1, 1, 1])
    s = TransitionSamples.of([(0, 3, 0.0, 1, False)])
    with pytest.raises(AbshapeError, match="action is out of range"):
        estimate_abstract_mdp(s, LABELS)
    with pytest.raises(AbshapeError, match="min_count"):
        estimate_abstract_mdp(TransitionSamples.of([]), LABELS, min_count=0)
    with pytest.raises(AbshapeError, match="per_pair"):
        sample_options(m, LABELS, 0)


def test_abstract_cli_with_the_induced_model(capsys):
    import json

    from abshape.abstraction import map_abstraction
    from abshape.analysis.levels import level_quality
    from abshape.cli import main

    assert main(["abstract", "rooms8", "--levels", "2", "--model", "induced", "--gamma", "0.95",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"] == "induced"
    a = map_abstraction("rooms8", 2)
    ground = grid_mdp(a.grid, 0.05, 0.95)
    for k, lv in enumerate(d["levels"]):
        direct = level_quality(ground, induced_abstract_mdp(ground, a.cell_labels[k], 0.9),
                               a.cell_mapping(k), 100)
        assert (lv["blocks"], lv["delta"], lv["value_loss"], lv["start_value_biased_policy"]) \
            == (direct.blocks, direct.delta, direct.value_loss,
                direct.start_value_biased_policy)
    with pytest.raises(AbshapeError, match="ground model"):
        a.level_mdp(0, model="induced")
