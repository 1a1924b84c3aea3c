"""Statistics across runs: mean ± std, IQM with bootstrap CIs, probability of improvement.

"Never reached the optimum" is a real outcome, not missing data: it is ranked worse than every
finite value. Internally it becomes :data:`NEVER` (a huge finite number, so that sorting, trimming
and percentiles stay well defined) and any statistic at or above :data:`NEVER_THRESHOLD` is
reported as ``None`` ("not reached").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from abshape.core import AbshapeError


def trim_mean(a: np.ndarray, proportion: float, axis: int | None = 0) -> np.ndarray:
    """``scipy.stats.trim_mean(a, proportion, axis)``, bit for bit, without importing scipy.stats.

    ``int(proportion * n)`` values are cut from each end (found by the same ``np.partition``
    as scipy's), and the rest averaged by ``np.mean`` in the order the partition leaves them:
    importing ``scipy.stats`` costs 0.4-0.6 s, more than all the statistics of a report
    (tests/experiments/test_stats_scipy.py checks the equality on random and censored data).

    Example:
        >>> float(trim_mean(np.array([1.0, 2.0, 3.0, 4.0, 100.0, 200.0, 300.0, 400.0]), 0.25))
        76.75
    """
    arr = np.asarray(a, dtype=np.float64)
    if arr.size == 0:
        return np.asarray(np.nan)
    if axis is None:
        arr, axis = arr.ravel(), 0
    n = arr.shape[axis]
    low = int(proportion * n)
    high = n - low
    if low > high:
        raise AbshapeError(f"trim_mean: proportion {proportion} cuts more than the sample")
    part = np.partition(arr, (low, high - 1), axis)
    keep = [slice(None)] * part.ndim
    keep[axis] = slice(low, high)
    return np.asarray(np.mean(part[tuple(keep)], axis=axis))


def percentile_bootstrap(samples: Sequence[np.ndarray], statistic: Any, confidence: float,
                         n_resamples: int, rng: np.random.Generator) -> tuple[float, float]:
    """``scipy.stats.bootstrap(samples, statistic, method="percentile", vectorized=True)``'s CI.

    Bit for bit what scipy 1.17 computes for 1-D samples, unpaired, in one batch: each sample
    resampled with ``rng.integers(0, n, (n_resamples, n))`` in turn, the statistic over the
    last axis, and the ``(1 - confidence) / 2`` and ``1 - (1 - confidence) / 2`` quantiles of
    its distribution by scipy's ``quantile(method="linear")`` (Hyndman and Fan's type 7).
    Checked against scipy by tests/experiments/test_stats_scipy.py.

    Returns:
        The CI's low and high ends.
    """
    resampled = [s[..., rng.integers(0, s.shape[-1], (n_resamples, s.shape[-1]),
                                     dtype="int64")] for s in samples]
    dist = np.sort(np.asarray(statistic(*resampled, axis=-1), dtype=np.float64), axis=-1)
    alpha = np.float64((1 - confidence) / 2)
    p = np.stack([alpha, 1 - alpha])
    n = np.float64(dist.shape[-1])
    jg = p * n + (1 - p)
    jp1 = jg // 1
    j = jp1 - 1
    g = jg % 1
    g[j < 0] = 0
    j = np.clip(j, 0.0, n - 1)
    jp1 = np.clip(jp1, 0.0, n - 1)
    ci = (1 - g) * dist[j.astype(np.int64)] + g * dist[jp1.astype(np.int64)]
    return float(ci[0]), float(ci[1])


NEVER = 1e15
NEVER_THRESHOLD = 1e14


def censored(values: Sequence[float | int | None]) -> np.ndarray:
    """Values with None (never) replaced by :data:`NEVER`.

    Example:
        >>> censored([3, None]).tolist()
        [3.0, 1000000000000000.0]
    """
    return np.array([NEVER if v is None else float(v) for v in values], dtype=np.float64)


def _uncensor(x: float) -> float | None:
    return None if not np.isfinite(x) or x >= NEVER_THRESHOLD else float(x)


def iqm(values: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% (25% trimmed from each end).

    Here the middle four of eight values: (3 + 4 + 100 + 200) / 4.

    Example:
        >>> iqm(np.array([1.0, 2.0, 3.0, 4.0, 100.0, 200.0, 300.0, 400.0]))
        76.75
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        raise AbshapeError("iqm of an empty sample")
    return float(trim_mean(arr, 0.25, axis=None))


def _iqm_axis(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return trim_mean(x, 0.25, axis=axis)


def iqm_ci(values: Sequence[float | int | None], confidence: float = 0.95, n_resamples: int = 2000,
           seed: int = 0) -> dict[str, float | None]:
    """IQM and a percentile bootstrap CI (``scipy.stats.bootstrap``'s, seeded), censoring aware.

    The percentile method is used (not BCa) because censored values and identical samples make
    BCa's acceleration undefined.

    Returns:
        ``{"iqm", "ci_low", "ci_high"}``, None where the statistic is "not reached".

    Example:
        >>> r = iqm_ci([10, 10, 10, 10])
        >>> r["iqm"], r["ci_low"], r["ci_high"]
        (10.0, 10.0, 10.0)
        >>> iqm_ci([None, None, None, 5])["iqm"] is None
        True
    """
    x = censored(values)
    if x.size == 0:
        return {"iqm": None, "ci_low": None, "ci_high": None}
    point = iqm(x)
    if x.size < 2 or np.all(x == x[0]):
        return {"iqm": _uncensor(point), "ci_low": _uncensor(point), "ci_high": _uncensor(point)}
    low, high = percentile_bootstrap((x,), _iqm_axis, confidence, n_resamples,
                                     np.random.default_rng(seed))
    return {"iqm": _uncensor(point), "ci_low": _uncensor(low), "ci_high": _uncensor(high)}


def mean_std(values: Sequence[float | int | None]) -> dict[str, float | None]:
    """Mean and (population) std of the finite values; ``n`` counts them.

    Example:
        >>> mean_std([1, 3, None])
        {'mean': 2.0, 'std': 1.0, 'n': 2}
    """
    x = np.array([float(v) for v in values if v is not None], dtype=np.float64)
    if x.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std()), "n": int(x.size)}


def probability_of_improvement(x: Sequence[float | int | None], y: Sequence[float | int | None],
                               ) -> float:
    """P(X < Y) + ½ P(X = Y) for independent draws, lower being better (e.g. episodes).

    This is the Mann-Whitney U statistic divided by |X||Y| (Agarwal et al. 2021's probability
    of improvement); "never" ties with "never".

    Example:
        >>> probability_of_improvement([1, 2], [3, 4])
        1.0
        >>> probability_of_improvement([1, None], [1, None])
        0.5
    """
    a, b = censored(x), censored(y)
    if a.size == 0 or b.size == 0:
        raise AbshapeError("probability of improvement needs two non-empty samples")
    less = (a[:, None] < b[None, :]).sum()
    ties = (a[:, None] == b[None, :]).sum()
    return float((less + 0.5 * ties) / (a.size * b.size))


def probability_of_improvement_ci(x: Sequence[float | int | None],
                                  y: Sequence[float | int | None], confidence: float = 0.95,
                                  n_resamples: int = 2000, seed: int = 0,
                                  ) -> dict[str, float]:
    """Probability of improvement of X over Y with a percentile bootstrap CI (both resampled).

    Example:
        >>> probability_of_improvement_ci([1, 2, 3], [4, 5, 6])["p"]
        1.0
    """
    a, b = censored(x), censored(y)
    point = probability_of_improvement(list(a), list(b))
    if a.size < 2 or b.size < 2:
        return {"p": point, "ci_low": point, "ci_high": point}

    def stat(u: np.ndarray, v: np.ndarray, axis: int = -1) -> np.ndarray:
        uu = np.moveaxis(u, axis, -1)[..., :, None]
        vv = np.moveaxis(v, axis, -1)[..., None, :]
        return np.asarray(((uu < vv) + 0.5 * (uu == vv)).mean(axis=(-2, -1)))

    lo, hi = percentile_bootstrap((a, b), stat, confidence, n_resamples,
                                  np.random.default_rng(seed))
    if not np.isfinite(lo):
        lo = point
    if not np.isfinite(hi):
        hi = point
    return {"p": point, "ci_low": lo, "ci_high": hi}


def curve_mean_std(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std across runs (rows) at each point (columns), ignoring NaN (missing).

    Example:
        >>> m, s = curve_mean_std(np.array([[1.0, 2.0], [3.0, np.nan]]))
        >>> m.tolist(), s.tolist()
        ([2.0, 2.0], [1.0, 0.0])
    """
    arr = np.asarray(matrix, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        count = np.sum(~np.isnan(arr), axis=0)
        total = np.nansum(arr, axis=0)
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        dev = np.where(np.isnan(arr), 0.0, arr - mean)
        var = np.where(count > 0, np.sum(dev**2, axis=0) / np.maximum(count, 1), np.nan)
    return mean, np.sqrt(var)
