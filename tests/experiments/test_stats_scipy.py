"""Our trim_mean and percentile bootstrap against scipy.stats, bit for bit.

abshape's statistics no longer import scipy.stats (0.4-0.6 s, more than a report's statistics
take); these tests hold them to scipy's own results, float for float, on random, tied,
censored and small samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from abshape.experiments import stats


def _samples(seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for n in (2, 3, 4, 5, 7, 10, 20, 33):
        out.append(rng.normal(size=n) * 10 ** rng.integers(0, 6))
        out.append(rng.integers(0, 4, size=n).astype(np.float64))  # ties
        x = rng.exponential(1000.0, size=n)
        x[rng.random(n) < 0.3] = stats.NEVER  # censored: "never reached"
        out.append(x)
    return out


@pytest.mark.parametrize("seed", range(3))
def test_trim_mean_equals_scipy(seed: int) -> None:
    for x in _samples(seed):
        for cut in (0.0, 0.1, 0.25, 0.4):
            assert stats.trim_mean(x, cut, axis=None) == sps.trim_mean(x, cut, axis=None)
    m = np.random.default_rng(seed).normal(size=(2000, 10))
    assert np.array_equal(stats.trim_mean(m, 0.25, axis=-1), sps.trim_mean(m, 0.25, axis=-1))


@pytest.mark.parametrize("seed", range(3))
def test_iqm_ci_equals_scipy_bootstrap(seed: int) -> None:
    for i, x in enumerate(_samples(seed)):
        if np.all(x == x[0]):
            continue
        res = sps.bootstrap((x,), lambda v, axis=-1: sps.trim_mean(v, 0.25, axis=axis),
                            confidence_level=0.95, n_resamples=500, method="percentile",
                            vectorized=True, rng=np.random.default_rng(i))
        got = stats.iqm_ci(list(x), n_resamples=500, seed=i)
        want = [stats._uncensor(float(v)) for v in (res.confidence_interval.low,
                                                      res.confidence_interval.high)]
        assert [got["ci_low"], got["ci_high"]] == want


def test_probability_of_improvement_ci_equals_scipy_bootstrap() -> None:
    samples = _samples(7)
    for i, (a, b) in enumerate(zip(samples[::2], samples[1::2], strict=False)):
        def stat(u: np.ndarray, v: np.ndarray, axis: int = -1) -> np.ndarray:
            uu = np.moveaxis(u, axis, -1)[..., :, None]
            vv = np.moveaxis(v, axis, -1)[..., None, :]
            return np.asarray(((uu < vv) + 0.5 * (uu == vv)).mean(axis=(-2, -1)))

        res = sps.bootstrap((a, b), stat, confidence_level=0.9, n_resamples=300,
                            method="percentile", vectorized=True, paired=False,
                            rng=np.random.default_rng(i))
        got = stats.probability_of_improvement_ci(list(a), list(b), confidence=0.9,
                                                  n_resamples=300, seed=i)
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        assert (got["ci_low"], got["ci_high"]) == (lo, hi)


def test_statistics_do_not_import_scipy_stats() -> None:
    import subprocess
    import sys

    code = ("import sys; from abshape.experiments import stats; "
            "stats.iqm_ci([1, 2, 3, None]); stats.probability_of_improvement_ci([1, 2], [3, 4]); "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
