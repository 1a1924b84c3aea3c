"""Statistics across runs, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from abshape.experiments import stats


def test_iqm_by_hand():
    # 12 values: trim 3 at each end, mean of the middle 6.
    x = np.arange(1.0, 13.0)
    assert stats.iqm(x) == pytest.approx(np.mean([4, 5, 6, 7, 8, 9]))


def test_iqm_ci_brackets_and_is_seeded():
    vals = [10, 12, 14, 15, 17, 20, 22, 30, 31, 40]
    a = stats.iqm_ci(vals, seed=3)
    b = stats.iqm_ci(vals, seed=3)
    assert a == b
    assert a["ci_low"] <= a["iqm"] <= a["ci_high"]
    assert min(vals) <= a["ci_low"] and a["ci_high"] <= max(vals)


def test_iqm_with_never():
    # 2 of 10 never: trimmed away, the IQM is finite; 5 of 10 never: it is not.
    some = [1, 2, 3, 4, 5, 6, 7, 8, None, None]
    assert stats.iqm_ci(some)["iqm"] == pytest.approx(np.mean([3, 4, 5, 6, 7, 8]))
    assert stats.iqm_ci(some)["ci_high"] is None or stats.iqm_ci(some)["ci_high"] > 0
    assert stats.iqm_ci([1, 2, 3, 4, 5, None, None, None, None, None])["iqm"] is None


def test_probability_of_improvement_by_hand():
    # pairs (1,2) (1,4) (3,2) (3,4): X < Y in 3 of 4.
    assert stats.probability_of_improvement([1, 3], [2, 4]) == 0.75
    # ties count half; never is worse than anything and ties with never.
    assert stats.probability_of_improvement([5], [5]) == 0.5
    assert stats.probability_of_improvement([100], [None]) == 1.0
    assert stats.probability_of_improvement([None, 1], [None, None]) == 0.75
    ci = stats.probability_of_improvement_ci([1, 2, 3, 4], [2, 3, 4, 5], seed=0)
    assert ci["ci_low"] <= ci["p"] <= ci["ci_high"]


def test_mean_std_ignores_never():
    assert stats.mean_std([2, 4, None]) == {"mean": 3.0, "std": 1.0, "n": 2}
    assert stats.mean_std([None]) == {"mean": None, "std": None, "n": 0}


def test_curve_mean_std_with_missing():
    m, s = stats.curve_mean_std(np.array([[1.0, 4.0, np.nan], [3.0, 4.0, np.nan]]))
    assert m[:2].tolist() == [2.0, 4.0] and np.isnan(m[2])
    assert s[:2].tolist() == [1.0, 0.0]
