"""The memory estimate of a training call: exact arithmetic, a lower bound, the refusal."""

from __future__ import annotations

import numpy as np
import pytest

from abshape.agents.config import TabularConfig
from abshape.core import AbshapeError
from abshape.envs import grid_mdp


def test_memory_estimate_is_a_lower_bound_and_refuses():
    from abshape.agents.engine import train_tabular
    from abshape.agents.memory import check_training_memory, estimate_training_bytes

    m = grid_mdp("rooms4")
    # 4M steps, T = 2: at least 2M episodes of 48 bytes, 4001 + 2 evaluations of 56
    e = estimate_training_bytes(m.n_states, m.n_actions, m.nnz, 4_000_000, 2, 1000)
    assert e.episodes == 2_000_000 and e.evaluations == 4002
    assert e.kept_per_run == 2 * 68 * 4 * 8 + 4002 * 56 + 2_000_000 * 48
    [run] = train_tabular(m, TabularConfig("q_learning", 4_000_000, 2, eval_every=1000,
                                           eval_episodes=0, exact_eval=False), [0], workers=1)
    assert run.n_episodes >= e.episodes           # the episodes counted are a lower bound
    assert run.episode_length.max() <= 2 and run.episode_length.size == run.n_episodes
    with pytest.raises(AbshapeError, match=r"at least 77\.6 GB"):
        check_training_memory(estimate_training_bytes(144, 4, 1000, 10**11, 100, 1000),
                              limit=16 * 10**9)


def test_train_tabular_refuses_what_cannot_fit_before_any_allocation(monkeypatch):
    """``total_steps=10**11`` on rooms8 (T 100, an evaluation every 1000 steps): at least 1e9
    episodes of 48 bytes, 1.5x while the log grows, plus 1e8 evaluations of 56 bytes: 77.6 GB."""
    import resource
    import time

    import abshape.agents.memory as memory
    from abshape.agents.engine import train_tabular

    monkeypatch.setattr(memory, "physical_memory", lambda: 32 * 10**9)  # any machine: 25.6 GB
    m = grid_mdp("rooms8", 0.05, 0.98)
    cfg = TabularConfig("active_passive", 10**11, 100, eval_every=1000)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    with pytest.raises(AbshapeError) as err:
        train_tabular(m, cfg, [0], workers=1)
    assert time.perf_counter() - t < 1.0
    assert (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss) < 200_000  # kB: nothing
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith("training needs at least 77.6 GB (1,000,000,000 episodes and "
                          "100,000,002 evaluations logged per run")
    assert "more than the 25.6 GB it may use; use fewer --steps" in msg
    # what fits trains as before
    [run] = train_tabular(m, TabularConfig("active_passive", 2000, 100), [0], workers=1)
    assert run.n_episodes >= 20  # 2000 steps, episodes of at most 100


def test_a_model_is_converted_once_and_reused_across_seeds_and_calls(monkeypatch):
    import gc

    import abshape.agents.engine as engine

    calls = []
    real = engine.model_arrays
    monkeypatch.setattr(engine, "model_arrays", lambda mdp: calls.append(1) or real(mdp))
    m = grid_mdp("rooms4", 0.05, 0.95)
    cfg = TabularConfig("q_learning", 3000, 50)
    first = engine.train_tabular(m, cfg, [0, 1, 2], workers=2)
    again = engine.train_tabular(m, cfg, [1], workers=1)
    assert len(calls) == 1
    assert engine.cached_model_arrays(m) is engine.cached_model_arrays(m)
    # the cached conversion trains exactly as a fresh one: a copy of the model, new arrays
    copy = grid_mdp("rooms4", 0.05, 0.95)
    [fresh] = engine.train_tabular(copy, cfg, [1], workers=1)
    assert len(calls) == 2
    assert np.array_equal(fresh.q_passive, again[0].q_passive)
    assert np.array_equal(fresh.q_passive, first[1].q_passive)
    # gone with its model
    keys = [tuple(id(a) for a in (*x.kernel_arrays(), x.initial)) for x in (m, copy)]
    assert all(k in engine._MODEL_CACHE for k in keys)
    del m, copy, first, again, fresh
    gc.collect()
    assert not any(k in engine._MODEL_CACHE for k in keys)


def test_the_engines_entry_order_is_lexsorts():
    """Entries of each pair by decreasing probability, ties (and zeros) in their order."""
    from abshape.agents.engine import _sorted_entries

    rng = np.random.default_rng(0)
    for _ in range(50):
        sizes = rng.integers(0, 7, size=40)
        ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        n = int(ptr[-1])
        prob = rng.choice([0.0, 0.05, 0.1, 0.25, 0.5], size=n)
        nxt, rew = rng.integers(0, 99, size=n), rng.normal(size=n)
        term = rng.random(n) < 0.3
        order = np.lexsort((-prob, np.repeat(np.arange(40), sizes)))
        got = _sorted_entries(ptr, nxt, prob, rew, term)
        for a, b in zip(got, (nxt[order], prob[order], rew[order], term[order]), strict=True):
            assert np.array_equal(a, b) and a.dtype == b.dtype


def test_runs_without_exact_evaluation_train_the_same():
    """No evaluation scratch without exact evaluation; evaluation never perturbs training."""
    from abshape.agents.engine import train_tabular

    m = grid_mdp("rooms4", 0.05, 0.95)
    for algo in ("active_passive", "delayed_q"):
        on, off = (train_tabular(m, TabularConfig(algo, 4000, 50, eval_every=500,
                                                  exact_eval=flag), [3], workers=1)[0]
                   for flag in (True, False))
        assert np.array_equal(on.q_passive, off.q_passive)
        assert np.array_equal(on.eval_length, off.eval_length)
        assert np.isnan(off.exact_length).all() and not np.isnan(on.exact_length).any()
