"""rliable-style statistics across envs: hand-computed values, invariances, and rliable itself.

The comparison with rliable is a developer test: rliable 1.2.0 cannot be installed beside
pandas 3 (it pins ``arch<8``), but its ``metrics`` module needs only numpy and scipy. To run it::

    mkdir -p /tmp/rliable && tar xzf rliable-1.2.0.tar.gz -C /tmp/rliable   # the PyPI sdist
    ABSHAPE_RLIABLE_METRICS=/tmp/rliable/rliable-1.2.0/rliable/metrics.py pytest \\
        tests/experiments/test_aggregate.py

(that path is also the default); the test is skipped where the file is absent.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.experiments import aggregate as agg
from abshape.experiments.stats import iqm_ci

RLIABLE_METRICS = Path(os.environ.get("ABSHAPE_RLIABLE_METRICS",
                                      "/tmp/rliable/rliable-1.2.0/rliable/metrics.py"))


def _rliable_metrics():
    if not RLIABLE_METRICS.is_file():
        pytest.skip(f"rliable's metrics.py not found at {RLIABLE_METRICS} (dev-only test; see "
                    "this module's docstring)")
    spec = importlib.util.spec_from_file_location("rliable_metrics", RLIABLE_METRICS)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_iqm_and_probability_of_improvement_match_rliable_on_uncensored_data():
    metrics = _rliable_metrics()
    rng = np.random.default_rng(3)
    for runs_x, runs_y, tasks in ((10, 10, 5), (7, 12, 3), (5, 5, 1)):
        x = rng.normal(size=(runs_x, tasks))
        y = rng.normal(0.3, 1.0, size=(runs_y, tasks))
        y[:2, 0] = x[:2, 0]  # some ties
        assert agg.aggregate_iqm(x) == pytest.approx(metrics.aggregate_iqm(x), abs=1e-12)
        assert agg.aggregate_mean(x) == pytest.approx(metrics.aggregate_mean(x), abs=1e-12)
        assert agg.aggregate_median(x) == pytest.approx(metrics.aggregate_median(x), abs=1e-12)
        assert agg.aggregate_optimality_gap(x, 0.5) == pytest.approx(
            metrics.aggregate_optimality_gap(x, 0.5), abs=1e-12)
        # rliable: higher is better
        assert agg.probability_of_improvement(x, y, lower_is_better=False) == pytest.approx(
            metrics.probability_of_improvement(x, y), abs=1e-12)
        # ours on steps (lower is better) is rliable's on negated steps
        steps_x, steps_y = np.round(np.exp(x) * 1000), np.round(np.exp(y) * 1000)
        assert agg.probability_of_improvement(steps_x, steps_y) == pytest.approx(
            metrics.probability_of_improvement(-steps_x, -steps_y), abs=1e-12)
    same = rng.normal(size=(4, 2))
    assert agg.probability_of_improvement(same, same) == metrics.probability_of_improvement(
        same, same) == 0.5


def test_probability_of_improvement_by_hand_and_the_never_reached():
    # task 1: X 1,2 vs Y 3 -> 1; task 2: X 5,None vs Y None -> (1 + 0.5) / 2
    assert agg.probability_of_improvement([[1, 5], [2, None]], [[3, None]]) == (1 + 0.75) / 2
    with pytest.raises(AbshapeError, match="same tasks"):
        agg.probability_of_improvement([[1, 2]], [[1]])


def test_iqm_of_never_reached_runs_is_not_reached():
    pts, cis = agg.get_interval_estimates(
        {"one never": [[10], [20], [30], [None]], "two never": [[10], [20], [None], [None]]},
        lambda s: np.array([agg.aggregate_iqm(s)]), reps=200)
    assert pts["one never"] == [25.0]           # the middle two of 10, 20, 30, never
    assert pts["two never"] == [None]           # the middle two include a never
    assert cis["two never"][1] == [None]        # so does the upper bound


def test_the_bootstrap_is_stratified_over_envs():
    """Resamples draw runs within each env: env 0's statistic never sees env 1's values."""
    rng = np.random.default_rng(0)
    scores = np.stack([rng.uniform(0, 1, 8), rng.uniform(100, 101, 8)], axis=1)
    _, cis = agg.get_interval_estimates(
        {"a": scores}, lambda s: np.array([s[:, 0].max(), s[:, 1].min()]), reps=500)
    lo, hi = cis["a"]
    assert 0 <= lo[0] <= hi[0] <= scores[:, 0].max()
    assert scores[:, 1].min() <= lo[1] <= hi[1] <= 101
    # constant envs: no spread at all, whatever the number of reps
    _, flat = agg.get_interval_estimates({"c": np.array([[1.0, 5.0]] * 6)},
                                         lambda s: np.array([agg.aggregate_iqm(s)]), reps=300)
    assert flat["c"] == [[3.0], [3.0]]


def test_one_env_intervals_agree_with_scipys_bootstrap():
    """An independent percentile bootstrap of the IQM (scipy's) on one env, many reps."""
    x = np.random.default_rng(1).normal(size=20)

    def batched_iqm(s):  # (batch, runs, tasks) -> (batch, 1)
        from scipy.stats import trim_mean

        return trim_mean(s.reshape(s.shape[0], -1), 0.25, axis=1)[:, None]

    _, cis = agg.get_interval_estimates({"a": x[:, None]}, batched_iqm, reps=20000,
                                        vectorized=True)
    _, loop = agg.get_interval_estimates({"a": x[:, None]},
                                         lambda s: np.array([agg.aggregate_iqm(s)]), reps=300)
    _, same = agg.get_interval_estimates({"a": x[:, None]}, batched_iqm, reps=300,
                                         vectorized=True)
    assert loop == same  # one resample at a time or in a batch: the same resamples
    ref = iqm_ci(list(x), n_resamples=20000)
    assert cis["a"][0][0] == pytest.approx(ref["ci_low"], abs=0.03)
    assert cis["a"][1][0] == pytest.approx(ref["ci_high"], abs=0.03)


def test_performance_profile_counts_runs_reached_within_tau():
    steps = {"ours": [[10, 40], [20, None]], "base": [[30, None], [None, None]]}
    taus = [0, 15, 25, 45]
    prof, cis = agg.create_performance_profile(steps, taus, lower_is_better=True, reps=300)
    assert prof["ours"] == [0.0, 0.25, 0.5, 0.75]
    assert prof["base"] == [0.0, 0.0, 0.0, 0.25]
    for key in prof:
        lo, hi = cis[key]
        assert all(a <= p <= b for a, p, b in zip(lo, prof[key], hi, strict=True))
    up, _ = agg.create_performance_profile({"s": [[0.2, 0.9], [0.6, 1.0]]}, [0.5], reps=10)
    assert up["s"] == [0.75]  # higher is better: scores above τ


def test_iqm_curves_are_the_per_point_iqm():
    rng = np.random.default_rng(2)
    s = rng.uniform(size=(6, 3, 4))
    iqm, cis = agg.iqm_sample_efficiency({"a": s}, reps=400)
    expected = [agg.aggregate_iqm(s[:, :, t]) for t in range(4)]
    assert iqm["a"] == pytest.approx(expected, abs=1e-12)
    lo, hi = cis["a"]
    assert all(a <= e <= b for a, e, b in zip(lo, expected, hi, strict=True))
    with pytest.raises(AbshapeError, match="runs, tasks, points"):
        agg.iqm_sample_efficiency({"a": s[:, :, 0]})


def test_bad_input_is_refused_in_one_line():
    with pytest.raises(AbshapeError, match="shape"):
        agg.as_scores([1, 2, 3])
    with pytest.raises(AbshapeError, match="percentile"):
        agg.get_interval_estimates({"a": [[1.0]]}, agg.aggregate_iqm, method="bca")
    with pytest.raises(AbshapeError, match=r"in \(0, 1\)"):
        agg.get_interval_estimates({"a": [[1.0]]}, agg.aggregate_iqm,
                                   confidence_interval_size=95)
