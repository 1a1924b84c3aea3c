"""Property test: random arrays fed to TabularMDP build a valid model or raise AbshapeError."""

from __future__ import annotations

import contextlib
import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from abshape.core import AbshapeError
from abshape.mdp import TabularMDP

floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, 0.25, 0.5, 1.0, -0.5, 1.0 + 1e-12]),
)


@st.composite
def models(draw):
    """Random CSR arrays: sometimes consistent, often broken in shape, range or value."""
    S = draw(st.integers(-1, 4))
    A = draw(st.integers(-1, 3))
    pairs = max(S, 0) * max(A, 0)
    if draw(st.booleans()):
        counts = draw(st.lists(st.integers(0, 3), min_size=pairs, max_size=pairs))
        ptr = np.concatenate([[0], np.cumsum(counts)]).tolist()
    else:
        ptr = draw(st.lists(st.integers(-2, 8), max_size=pairs + 3))
    nnz = ptr[-1] if ptr and draw(st.booleans()) else draw(st.integers(0, 8))
    nnz = max(int(nnz), 0)
    nxt = draw(st.lists(st.integers(-1, max(S, 1)), min_size=nnz, max_size=nnz + 1))
    if draw(st.booleans()) and ptr and len(ptr) == pairs + 1:
        # probabilities that sum to 1 per pair where possible
        prob = []
        for lo, hi in itertools.pairwise(ptr):
            k = max(hi - lo, 0)
            prob += [1.0 / k] * k if k else []
        prob = prob[:nnz] + [0.0] * max(0, nnz - len(prob))
    else:
        prob = draw(st.lists(floats, min_size=nnz, max_size=nnz + 1))
    reward = draw(st.lists(floats, min_size=len(nxt), max_size=len(nxt)))
    term = draw(st.lists(st.booleans(), min_size=len(nxt), max_size=len(nxt) + 1))
    initial = draw(st.lists(floats, min_size=max(S, 0), max_size=max(S, 0) + 1))
    if draw(st.booleans()) and S > 0:
        initial = [1.0] + [0.0] * (S - 1)
    gamma = draw(st.one_of(st.sampled_from([0.0, 0.9, 1.0]), floats, st.just("x")))
    return S, A, ptr, nxt, prob, reward, term, initial, gamma


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(models())
def test_random_models_build_or_raise_abshape_error(args):
    try:
        m = TabularMDP(*args)
    except AbshapeError:
        return
    # what builds is a valid model
    sums = np.add.reduceat(m.prob, m.ptr[:-1])
    assert np.allclose(sums, 1.0, atol=1e-9)
    assert m.next_state.min() >= 0 and m.next_state.max() < m.n_states
    assert abs(m.initial.sum() - 1.0) <= 1e-9 and 0.0 <= m.gamma <= 1.0


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 4), st.integers(1, 3), st.data())
def test_random_dense_models_build_or_raise(S, A, data):
    P = np.array(data.draw(st.lists(floats, min_size=S * A * S, max_size=S * A * S))).reshape(
        S, A, S)
    if data.draw(st.booleans()):
        P = np.abs(np.nan_to_num(P, nan=1.0, posinf=1.0, neginf=1.0)) + 1e-3
        P = P / P.sum(axis=2, keepdims=True)
    R = np.zeros((S, A))
    with contextlib.suppress(AbshapeError):
        TabularMDP.from_dense(P, R, None, np.full(S, 1.0 / S), 0.9)
