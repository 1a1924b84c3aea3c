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


def _sps() -> Any:
    """``scipy.stats``, imported on first use (0.3-0.5 s).

    A report whose summaries are all up to date needs none of it.
    """
    from scipy import stats

    return stats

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
    return float(_sps().trim_mean(arr, 0.25, axis=None))


def _iqm_axis(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.asarray(_sps().trim_mean(x, 0.25, axis=axis))


def iqm_ci(values: Sequence[float | int | None], confidence: float = 0.95, n_resamples: int = 2000,
           seed: int = 0) -> dict[str, float | None]:
    """IQM and a percentile bootstrap CI (``scipy.stats.bootstrap``, seeded), censoring aware.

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
    res = _sps().bootstrap((x,), _iqm_axis, confidence_level=confidence, n_resamples=n_resamples,
                        method="percentile", vectorized=True,
                        rng=np.random.default_rng(seed))
    return {"iqm": _uncensor(point), "ci_low": _uncensor(float(res.confidence_interval.low)),
            "ci_high": _uncensor(float(res.confidence_interval.high))}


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

    res = _sps().bootstrap((a, b), stat, confidence_level=confidence, n_resamples=n_resamples,
                        method="percentile", vectorized=True, paired=False,
                        rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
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
