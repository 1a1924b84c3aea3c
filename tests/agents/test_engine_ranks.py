"""Sampling by rank from the model's own arrays (issue 12, setup at scale).

The engine samples through :class:`~abshape.agents.engine.EngineArrays`: one rank byte per
entry instead of sorted copies. The independent expectation throughout is the former way:
the entries sorted by ``np.lexsort`` (stable, decreasing probability) and
:func:`~abshape.agents.kernels.sample_entry` over their running sums
(:func:`~abshape.agents.kernels.cumulative_probs`).
"""

from __future__ import annotations

import numpy as np
import pytest

from abshape.agents import TabularConfig, train_tabular
from abshape.agents.engine import (
    EngineArrays,
    cached_engine_arrays,
    engine_arrays,
    model_arrays,
    rank_dtype,
    run_q_kernel,
)
from abshape.agents.kernels import (
    cumulative_probs,
    sample_entry,
    sample_ranked_entry,
    seed_state,
)
from abshape.agents.memory import estimate_training_bytes
from abshape.core import AbshapeError
from abshape.envs import grid_mdp
from abshape.mdp import TabularMDP


def _random_pairs(rng: np.random.Generator, n_pairs: int, widest: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``ptr, prob`` of pairs of 1 to ``widest`` entries, with ties and zeros."""
    sizes = rng.integers(1, widest + 1, size=n_pairs)
    sizes[0] = widest
    ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    prob = np.concatenate([rng.choice([0.0, 0.05, 0.1, 0.25, 0.5], size=n) for n in sizes])
    for sa in range(n_pairs):  # normalise the nonzero ones (a pair of zeros gets a 1)
        seg = prob[ptr[sa]:ptr[sa + 1]]
        seg[:] = seg / seg.sum() if seg.sum() > 0 else np.eye(1, seg.size, 0)[0]
    return ptr, prob


def _lexsort_ranks(ptr: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """The former order: per entry, the offset in its pair of the entry of that rank."""
    pair = np.repeat(np.arange(ptr.size - 1), np.diff(ptr))
    order = np.lexsort((-prob, pair))
    return order - ptr[pair]


@pytest.mark.parametrize("widest", [6, 300])  # uint8 ranks; int64 ranks (a pair over 256)
def test_ranks_are_the_lexsort_order_and_sampling_by_rank_picks_the_same_entries(widest):
    from abshape.agents.engine_model import _entry_ranks

    rng = np.random.default_rng(widest)
    ptr, prob = _random_pairs(rng, 60 if widest < 100 else 4, widest)
    rank = _entry_ranks(ptr, prob)
    assert rank.dtype == (np.uint8 if widest <= 256 else np.int64)
    assert np.array_equal(rank, _lexsort_ranks(ptr, prob))
    order = ptr[np.repeat(np.arange(ptr.size - 1), np.diff(ptr))] + rank
    cum = cumulative_probs(ptr, prob[order])  # the former sorted copies' running sums
    a, b = seed_state(11), seed_state(11)
    for sa in rng.integers(0, ptr.size - 1, size=4000):
        k = sample_ranked_entry(ptr, rank, prob, sa, a)
        assert k == order[sample_entry(ptr, cum, sa, b)]
    assert np.array_equal(a, b)  # one draw per sample, the same stream


def test_the_rank_dtype_follows_the_widest_pair():
    assert rank_dtype(np.array([0, 256])) is np.uint8
    assert rank_dtype(np.array([0, 1, 258])) is np.int64
    assert rank_dtype(np.array([0])) is np.uint8  # no pairs


def test_a_run_without_exact_evaluation_writes_only_the_ranks():
    """The model's own arrays, not copies; one byte per entry; empty sorted copies."""
    m = grid_mdp("rooms8", 0.05, 0.98)
    e = engine_arrays(m, exact=False)
    assert all(x is y for x, y in zip((e.ptr, e.nxt, e.prob, e.rew, e.term),
                                      m.kernel_arrays(), strict=True))
    assert e.rank.nbytes == m.nnz and not e.rank.flags.writeable
    assert all(a.size == 0 for a in (e.exact.cum, e.exact.nxt, e.exact.prob, e.exact.rew,
                                     e.exact.term))
    want = np.cumsum(m.initial)
    want[-1] = 1.0
    assert np.array_equal(e.init_cum, want)
    full = engine_arrays(m)
    assert all(np.array_equal(x, y) for x, y in zip(full.exact, model_arrays(m), strict=True))
    # cached: the ranks once per model, the sorted copies added by the first exact call
    c0 = cached_engine_arrays(m, exact=False)
    c1 = cached_engine_arrays(m)
    assert c0.rank is c1.rank and c0.exact.prob.size == 0 and c1.exact.prob.size == m.nnz


def _random_model(seed: int) -> TabularMDP:
    rng = np.random.default_rng(seed)
    rows = [(s, a, int(rng.integers(12)), float(p), float(rng.normal()), bool(rng.random() < .1))
            for s in range(12) for a in range(3)
            for p in rng.dirichlet(np.ones(int(rng.integers(1, 5))))]
    return TabularMDP.from_transitions(12, 3, rows, initial=rng.dirichlet(np.ones(12)),
                                       gamma=0.9)


def test_a_kernel_given_the_sorted_copies_runs_as_given_the_engine_arrays():
    """``run_q_kernel`` on a :class:`Model` (the former argument, as ``replay_q`` passes it) and
    on :class:`EngineArrays`: the same tables, logs and episodes, bit for bit."""
    from abshape.agents.engine import RunSettings, q_params

    m = _random_model(5)
    cfg = TabularConfig("active_passive", 3000, 20, eval_every=500, eval_episodes=3)
    phi = np.linspace(0.0, 1.0, m.n_states)

    def run(model):  # fresh generator states each time: the kernel advances them
        return run_q_kernel(model, phi, True, 0.0, seed_state(2, 0), seed_state(2, 1),
                            q_params(cfg, m.gamma), RunSettings.of(cfg))

    assert isinstance(engine_arrays(m), EngineArrays)
    old, new = run(model_arrays(m)), run(engine_arrays(m))
    for x, y in zip(old, new, strict=True):
        assert np.array_equal(x, y, equal_nan=True)
    assert not np.isnan(new[2][:, 5]).any()  # exact evaluation ran, on the sorted copies
    # and train_tabular's run is that run
    [res] = train_tabular(m, cfg, [2], potential=phi, workers=1)
    assert np.array_equal(res.q_passive, new[0])
    assert np.array_equal(res.exact_return, new[2][:, 5])
    with pytest.raises(AbshapeError, match="has no sorted prob"):
        run(model_arrays(m, exact=False))


def test_sampling_by_rank_follows_the_model_in_distribution():
    """Rollouts of a random model: the successor frequencies of a pair against its row."""
    m = _random_model(9)
    e = engine_arrays(m, exact=False)
    st = seed_state(0)
    sa = int(np.argmax(np.diff(m.ptr)))  # the widest pair
    n = 200_000
    ks = np.bincount([sample_ranked_entry(e.ptr, e.rank, e.prob, sa, st) - m.ptr[sa]
                      for _ in range(n)], minlength=int(np.diff(m.ptr)[sa]))
    p = m.prob[m.ptr[sa]:m.ptr[sa + 1]]
    assert np.all(np.abs(ks / n - p) < 5 * np.sqrt(p * (1 - p) / n) + 1e-12)


@pytest.mark.parametrize("exact", [False, True])
def test_the_estimate_counts_at_most_the_engine_arrays(exact):
    """The model part of the memory estimate is a lower bound on the engine's arrays (plus the
    model's ``ptr`` and start distribution), and equal to them with one-byte ranks."""
    m = grid_mdp("rooms8", 0.05, 0.98)
    e = engine_arrays(m, exact)
    got = (e.rank.nbytes + e.init_cum.nbytes + e.ptr.nbytes + e.exact.initial.nbytes
           + (sum(a.nbytes for a in e.exact[1:7]) if exact else 0))
    est = estimate_training_bytes(m.n_states, m.n_actions, m.nnz, 1000, 100, 1000,
                                  exact_eval=exact)
    assert est.model == got
