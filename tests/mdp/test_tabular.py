"""TabularMDP construction: every bad input named in the foundation issue raises AbshapeError."""

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.mdp import TabularMDP


def _chain_kwargs(**over):
    kw = dict(
        n_states=2, n_actions=1, ptr=[0, 1, 2], next_state=[1, 1], prob=[1.0, 1.0],
        reward=[1.0, 0.0], terminated=[True, True], initial=[1.0, 0.0], gamma=0.9,
    )
    kw.update(over)
    return kw


def test_valid_model_builds_and_is_read_only():
    m = TabularMDP(**_chain_kwargs())
    assert m.nnz == 2 and m.start_state() == 0
    with pytest.raises(ValueError):
        m.prob[0] = 0.5


@pytest.mark.parametrize(
    ("over", "needle"),
    [
        ({"prob": [-0.5, 1.0], "next_state": [1, 1]}, "negative"),
        ({"prob": [0.7, 1.0]}, "sum to"),
        ({"prob": [np.nan, 1.0]}, "finite"),
        ({"reward": [np.inf, 0.0]}, "finite"),
        ({"initial": [np.nan, 1.0]}, "finite"),
        ({"reward": [1.0]}, "shape"),
        ({"ptr": [0, 2]}, "ptr has length"),
        ({"initial": [0.0, 0.0]}, "empty"),
        ({"initial": [1.0]}, "initial has shape"),
        ({"next_state": [1, 2]}, "out of range"),
        ({"next_state": [-1, 1]}, "out of range"),
        ({"ptr": [0, 0, 2], "next_state": [1, 1], "prob": [0.5, 0.5]}, "no transitions"),
        ({"gamma": 1.5}, "gamma"),
        ({"n_actions": 0}, "n_actions"),
        ({"next_state": [0.5, 1.0]}, "integers"),
    ],
)
def test_bad_input_raises_clear_error(over, needle):
    with pytest.raises(AbshapeError, match=needle):
        TabularMDP(**_chain_kwargs(**over))


def test_probability_tolerance_is_1e_9():
    TabularMDP(**_chain_kwargs(prob=[1.0 + 5e-10, 1.0]))
    with pytest.raises(AbshapeError):
        TabularMDP(**_chain_kwargs(prob=[1.0 + 5e-9, 1.0]))


def test_from_transitions_matches_dense_round_trip():
    rng = np.random.default_rng(0)
    S, A = 5, 3
    P = rng.random((S, A, S)) * (rng.random((S, A, S)) < 0.5)
    P[:, :, 0] += 1e-3
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(S, A, S))
    term = np.array([False, False, True, False, True])
    m = TabularMDP.from_dense(P, R, term, np.full(S, 1 / S), 0.8)
    np.testing.assert_allclose(m.dense_transitions(), P)
    expected_r = (P * R).sum(axis=2)
    np.testing.assert_allclose(m.expected_reward(), expected_r)
    rows = [(s, a, s2, P[s, a, s2], R[s, a, s2], term[s2])
            for s in range(S) for a in range(A) for s2 in range(S) if P[s, a, s2] > 0]
    rng.shuffle(rows)
    m2 = TabularMDP.from_transitions(S, A, rows, np.full(S, 1 / S), 0.8)
    np.testing.assert_allclose(m2.dense_transitions(), P)
    np.testing.assert_allclose(m2.expected_reward(), expected_r)


def test_sample_frequencies_match_probabilities():
    m = TabularMDP.from_transitions(
        3, 1, [(0, 0, 0, 0.2, 0.0, False), (0, 0, 1, 0.5, 0.0, False),
               (0, 0, 2, 0.3, 1.0, True), (1, 0, 1, 1.0, 0.0, True), (2, 0, 2, 1.0, 0.0, True)],
        initial=[1, 0, 0])
    rng = np.random.default_rng(1)
    n = 20_000
    counts = np.bincount([m.sample(0, 0, rng)[0] for _ in range(n)], minlength=3)
    p = np.array([0.2, 0.5, 0.3])
    # 5-sigma binomial band per outcome
    assert np.all(np.abs(counts / n - p) < 5 * np.sqrt(p * (1 - p) / n))
