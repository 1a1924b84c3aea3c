"""Statistics across envs as the field reads them (Agarwal et al. 2021; their library rliable).

*Deep RL at the Edge of the Statistical Precipice* aggregates runs x tasks (here: seeds x envs)
with a **stratified bootstrap** (runs resampled with replacement within each task, tasks kept),
reports the **interquartile mean** (IQM) with its 95% CI, **performance profiles** (the fraction
of runs whose score clears each threshold τ) and **sample-efficiency curves** (the IQM at each
point of training, with CIs). The names, the array layout and the defaults here are rliable's:

- ``scores``: an array ``(num_runs, num_tasks)``, or ``(num_runs, num_tasks, num_points)`` for
  curves; a ``score_dict`` maps each algorithm to one;
- :func:`aggregate_mean`, :func:`aggregate_median`, :func:`aggregate_iqm`,
  :func:`aggregate_optimality_gap` (``gamma=1``), :func:`probability_of_improvement`;
- :func:`get_interval_estimates` (percentile bootstrap, ``reps=50000``,
  ``confidence_interval_size=0.95``, ``task_bootstrap=False``), :func:`create_performance_profile`
  (``reps=2000``, ``use_score_distribution=True``), :func:`iqm_sample_efficiency`.

Two things are the project's own, as in :mod:`abshape.experiments.stats`:

- **Lower is better where it says so.** rliable's scores are higher-is-better. Steps to success
  are lower-is-better: :func:`probability_of_improvement` and :func:`create_performance_profile`
  take ``lower_is_better`` (then P(X < Y) + ½ P(X = Y), and the fraction of runs with score
  <= τ: "reached within τ steps"). Aggregates (IQM, mean, median) do not depend on the direction.
- **"Never reached" is an outcome, not missing data.** ``None`` (or ``inf``) in ``scores``
  becomes :data:`~abshape.experiments.stats.NEVER`, ranked worse than every finite value, so a
  run that never succeeded counts against its algorithm in every statistic; an IQM or a CI bound
  that falls on it is reported as ``None`` (not reached). Use it for lower-is-better scores only.

Departures from rliable. The bootstrap draws run indices per task and keeps each run's curve
whole across points (rliable draws an index per array element); every point's interval has the
same bootstrap distribution either way. The seeded generator is ``numpy.random.default_rng``, not
``RandomState``, so our intervals match rliable's in distribution, not draw for draw. rliable
itself is not a dependency (1.2.0 pins ``arch<8``, which fails to import under pandas 3); a
developer test checks :func:`aggregate_iqm` and :func:`probability_of_improvement` against
``rliable.metrics`` (``tests/experiments/test_aggregate.py`` says how to run it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps

from abshape.core import AbshapeError
from abshape.experiments.stats import NEVER, NEVER_THRESHOLD

REPS = 50_000
"""rliable's ``get_interval_estimates`` default number of bootstrap replications."""

PROFILE_REPS = 2_000
"""rliable's ``create_performance_profile`` default."""

_CHUNK_ELEMENTS = 4_000_000  # resampled values held at once (32 MB of float64)


def as_scores(scores: Any) -> np.ndarray:
    """``scores`` as a float array ``(num_runs, num_tasks[, num_points])``, never -> NEVER.

    ``None``, NaN and ``+inf`` are "never reached" (lower-is-better scores).

    Raises:
        AbshapeError: for fewer than 2 dimensions, no runs or no tasks, or ``-inf``.

    Example:
        >>> as_scores([[3, None], [4, 5]]).tolist()
        [[3.0, 1000000000000000.0], [4.0, 5.0]]
    """
    raw = np.array(scores, dtype=object)
    if raw.ndim not in (2, 3) or raw.shape[0] < 1 or raw.shape[1] < 1:
        raise AbshapeError(f"scores have shape {raw.shape}; give (num_runs, num_tasks) or "
                           "(num_runs, num_tasks, num_points), at least one run and one task")
    flat = [NEVER if v is None else float(v) for v in raw.ravel()]
    out = np.array(flat, dtype=np.float64).reshape(raw.shape)
    if np.isneginf(out).any():
        raise AbshapeError("scores hold -inf; give finite scores, or None for never reached")
    out[np.isnan(out) | np.isposinf(out)] = NEVER
    return out


def _report(x: Any) -> Any:
    """NEVER-valued results as None (element-wise for arrays, into lists)."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 0:
        v = float(arr)
        return None if v >= NEVER_THRESHOLD else v
    return [_report(v) for v in arr]


# ------------------------------------------------------------------------------- aggregates
def aggregate_mean(scores: Any) -> float:
    """Mean over tasks of the mean over runs (rliable's ``aggregate_mean``).

    Example:
        >>> aggregate_mean([[1, 10], [3, 20]])
        8.5
    """
    return float(np.mean(np.mean(as_scores(scores), axis=0), axis=0))


def aggregate_median(scores: Any) -> float:
    """Median over tasks of the mean over runs (rliable's ``aggregate_median``).

    Example:
        >>> aggregate_median([[1, 10, 5], [3, 20, 5]])
        5.0
    """
    return float(np.median(np.mean(as_scores(scores), axis=0), axis=0))


def aggregate_iqm(scores: Any) -> float:
    """Interquartile mean of all runs and tasks together: the mean of the middle 50%.

    rliable's ``aggregate_iqm`` (``scipy.stats.trim_mean(scores, 0.25, axis=None)``). With
    never-reached runs it may be NEVER (report it through :func:`get_interval_estimates`).

    Example:
        >>> aggregate_iqm([[1, 2], [3, 4], [100, 200], [300, 400]])   # (3 + 4 + 100 + 200) / 4
        76.75
    """
    return float(sps.trim_mean(as_scores(scores), 0.25, axis=None))


def aggregate_optimality_gap(scores: Any, gamma: float = 1.0) -> float:
    """``gamma`` minus the mean of the scores clipped at ``gamma`` (higher-is-better scores).

    Example:
        >>> aggregate_optimality_gap([[0.5, 1.5], [1.0, 0.0]])       # 1 - (0.5 + 1 + 1 + 0) / 4
        0.375
    """
    return float(gamma - np.mean(np.minimum(as_scores(scores), gamma)))


def probability_of_improvement(scores_x: Any, scores_y: Any, lower_is_better: bool = True
                               ) -> float:
    """P(X beats Y) per task, averaged over tasks; ties count ½ (rliable's, Mann-Whitney U).

    Per task m: P(X_m < Y_m) + ½ P(X_m = Y_m) for ``lower_is_better`` (steps: the project's
    convention, :func:`abshape.experiments.stats.probability_of_improvement`), else
    P(X_m > Y_m) + ½ P(X_m = Y_m) (rliable's). X and Y may have different numbers of runs, not
    of tasks. Never-reached runs lose to every finite value and tie with each other.

    Example:
        >>> probability_of_improvement([[1, 5]], [[2, 5]])            # task 1: 1.0, task 2: 0.5
        0.75
        >>> probability_of_improvement([[1, 5]], [[2, 5]], lower_is_better=False)
        0.25
    """
    x, y = as_scores(scores_x), as_scores(scores_y)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise AbshapeError(f"probability_of_improvement needs (runs, tasks) arrays with the same "
                           f"tasks; got {x.shape} and {y.shape}")
    return float(np.mean(_poi(x, y, lower_is_better)))


def _poi(x: np.ndarray, y: np.ndarray, lower_is_better: bool) -> np.ndarray:
    """Per task (last axis but the runs' first), P(X beats Y) + ½ P(tie); leading axes batch."""
    a = np.moveaxis(x, -2, -1)[..., :, None]  # (..., tasks, runs_x, 1)
    b = np.moveaxis(y, -2, -1)[..., None, :]
    wins = (a < b) if lower_is_better else (a > b)
    return np.asarray((wins + 0.5 * (a == b)).mean(axis=(-2, -1)))


# ------------------------------------------------------------------------------- bootstrap
def _resample(x: np.ndarray, n: int, rng: np.random.Generator, task_bootstrap: bool
              ) -> np.ndarray:
    """``n`` stratified resamples of ``x``: ``(n, runs, tasks, ...)``, runs drawn per task."""
    runs, tasks = x.shape[0], x.shape[1]
    idx = rng.integers(0, runs, size=(n, runs, tasks))
    cols = (rng.integers(0, tasks, size=(n, 1, tasks)) if task_bootstrap
            else np.arange(tasks)[None, None, :])
    return x[idx, cols]


def _interval(stats: np.ndarray, size: float) -> np.ndarray:
    """Percentile interval ``(2, ...)``: rows lower and upper bound."""
    tail = (1.0 - size) / 2.0
    return np.percentile(stats, [100 * tail, 100 * (1 - tail)], axis=0)


def _bootstrap(func: Callable[..., Any], arrays: Sequence[np.ndarray], reps: int, size: float,
               seed: int, task_bootstrap: bool, vectorized: bool = False) -> np.ndarray:
    """The percentile interval of ``func`` over ``reps`` stratified resamples of ``arrays``.

    Each array is resampled independently (rliable's ``StratifiedIndependentBootstrap`` for
    several, ``StratifiedBootstrap`` for one). ``func`` is applied to one resample at a time, or
    with ``vectorized`` to a batch (a leading axis of resamples, returning ``(batch, k)``).
    """
    if not 0.0 < size < 1.0:
        raise AbshapeError(f"confidence_interval_size is {size}; give a number in (0, 1)")
    if isinstance(reps, bool) or int(reps) < 1:
        raise AbshapeError(f"reps is {reps}; give an integer >= 1")
    rng = np.random.default_rng(seed)
    per = max(1, _CHUNK_ELEMENTS // max(1, sum(a.size for a in arrays)))
    out: list[np.ndarray] = []
    done = 0
    while done < reps:
        n = min(per, reps - done)
        samples = [_resample(a, n, rng, task_bootstrap) for a in arrays]
        if vectorized:
            out.append(np.asarray(func(*samples), dtype=np.float64).reshape(n, -1))
        else:
            out.append(np.stack([np.atleast_1d(np.asarray(func(*(s[i] for s in samples)),
                                                          dtype=np.float64))
                                 for i in range(n)]))
        done += n
    return _interval(np.concatenate(out), size)


def get_interval_estimates(score_dict: Mapping[str, Any], func: Callable[..., Any],
                           method: str = "percentile", task_bootstrap: bool = False,
                           reps: int = REPS, confidence_interval_size: float = 0.95,
                           seed: int = 0, vectorized: bool = False
                           ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Point estimates and stratified-bootstrap CIs of ``func`` per algorithm (rliable's).

    Args:
        score_dict: algorithm -> scores ``(runs, tasks[, points])``, or a list of such arrays
            (each resampled independently, e.g. ``[x, y]`` for a probability of improvement).
        func: the aggregate, from the score array(s) to a number or a 1-D array, e.g.
            ``lambda s: np.array([aggregate_iqm(s)])``.
        method: ``percentile`` (rliable's default; the only one here).
        task_bootstrap: also resample the tasks (rliable's option).
        reps: bootstrap replications (rliable's default 50000).
        confidence_interval_size: coverage (0.95).
        seed: the generator's seed.
        vectorized: ``func`` takes a batch of resamples (a leading axis) and returns
            ``(batch, k)``: much faster than one call per resample.

    Returns:
        ``(point_estimates, interval_estimates)``: per algorithm the point value(s) and the
        ``[lower, upper]`` bounds (each a list over ``func``'s outputs), never-reached values
        as None.

    Example:
        >>> pts, cis = get_interval_estimates({"a": [[1.0, 2.0], [1.0, 2.0]]},
        ...                                   lambda s: np.array([aggregate_iqm(s)]), reps=50)
        >>> pts["a"], cis["a"]
        ([1.5], [[1.5], [1.5]])
    """
    if method != "percentile":
        raise AbshapeError(f"method {method!r}: only 'percentile' (rliable's default) is "
                           "supported; censored values make the others undefined")
    points: dict[str, Any] = {}
    intervals: dict[str, Any] = {}
    for key, scores in score_dict.items():
        arrays = ([as_scores(s) for s in scores] if isinstance(scores, list | tuple)
                  and scores and np.ndim(scores[0]) >= 2 else [as_scores(scores)])
        point = (np.asarray(func(*(a[None] for a in arrays)), dtype=np.float64).reshape(-1)
                 if vectorized else np.atleast_1d(np.asarray(func(*arrays), dtype=np.float64)))
        ci = _bootstrap(func, arrays, reps, confidence_interval_size, seed, task_bootstrap,
                        vectorized)
        points[key] = _report(point)
        intervals[key] = [_report(ci[0]), _report(ci[1])]
    return points, intervals


# ------------------------------------------------------------------------------- profiles
def create_performance_profile(score_dict: Mapping[str, Any], tau_list: Sequence[float],
                               use_score_distribution: bool = True,
                               reps: int = PROFILE_REPS, confidence_interval_size: float = 0.95,
                               lower_is_better: bool = False, task_bootstrap: bool = False,
                               seed: int = 0) -> tuple[dict[str, Any], dict[str, Any]]:
    """Performance profiles with stratified-bootstrap CIs (rliable's, and lower-is-better).

    The profile at τ is the fraction of runs (all tasks together; with
    ``use_score_distribution=False`` of the tasks' mean scores) above τ, or for
    ``lower_is_better`` at or below τ: for steps to success, the fraction of runs that reached
    it within τ steps (never-reached runs never do).

    Returns:
        ``(profiles, profile_cis)``: per algorithm the profile over ``tau_list`` and its
        ``[lower, upper]`` bounds.

    Example:
        Steps to success of 4 runs on one env, one never reached:

        >>> p, _ = create_performance_profile({"a": [[10], [20], [30], [None]]}, [5, 25, 1e9],
        ...                                   lower_is_better=True, reps=20)
        >>> p["a"]
        [0.0, 0.5, 0.75]
    """
    taus = np.asarray(tau_list, dtype=np.float64)

    def profile(scores: np.ndarray) -> np.ndarray:  # a batch (n, runs, tasks)
        s = scores if use_score_distribution else np.mean(scores, axis=1, keepdims=True)
        flat = s.reshape(s.shape[0], -1)[:, :, None]
        hit = flat <= taus[None, None, :] if lower_is_better else flat > taus[None, None, :]
        return np.asarray(hit.mean(axis=1))

    return get_interval_estimates(score_dict, profile, task_bootstrap=task_bootstrap, reps=reps,
                                  confidence_interval_size=confidence_interval_size, seed=seed,
                                  vectorized=True)


# ------------------------------------------------------------------------------- curves
def iqm_sample_efficiency(score_dict: Mapping[str, Any], reps: int = REPS,
                          confidence_interval_size: float = 0.95, seed: int = 0
                          ) -> tuple[dict[str, Any], dict[str, Any]]:
    """IQM sample-efficiency curves: the IQM over runs x tasks at each point, with CIs.

    rliable's recipe (``get_interval_estimates`` of the per-point IQM of ``(runs, tasks,
    points)`` scores, e.g. success at each evaluation of each env), the runs resampled per task
    and each run's curve kept whole.

    Returns:
        ``(iqm, cis)``: per algorithm the IQM at each point and its ``[lower, upper]`` bounds.

    Example:
        Two envs, two runs, evaluated at three points:

        >>> s = np.array([[[0, 0.5, 1.0], [0, 0, 1.0]], [[0, 1.0, 1.0], [0, 0.5, 1.0]]])
        >>> iqm, cis = iqm_sample_efficiency({"ours": s}, reps=100)
        >>> iqm["ours"]
        [0.0, 0.5, 1.0]
    """
    def per_point(scores: np.ndarray) -> np.ndarray:  # a batch (n, runs, tasks, points)
        flat = scores.reshape(scores.shape[0], -1, scores.shape[-1])
        return np.asarray(sps.trim_mean(flat, 0.25, axis=1))

    for key, scores in score_dict.items():
        if as_scores(scores).ndim != 3:
            raise AbshapeError(f"{key}: sample-efficiency scores are (runs, tasks, points); got "
                               f"shape {np.shape(scores)}")
    return get_interval_estimates(score_dict, per_point, reps=reps,
                                  confidence_interval_size=confidence_interval_size, seed=seed,
                                  vectorized=True)
