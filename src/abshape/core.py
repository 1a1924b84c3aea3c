"""Shared vocabulary of abshape: the error type, array aliases and the transition record.

Everything here is dependency-free (numpy only) so that every layer can import it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


class AbshapeError(ValueError):
    """Raised for bad input: the message says what is wrong and how to fix it.

    It subclasses ``ValueError`` so that generic callers can catch it as one.
    """


class Transition(NamedTuple):
    """One step of experience, as every learner and loop sees it.

    The reward is always the *raw* reward of the MDP: shaping is applied inside learners (and by
    the :class:`~abshape.shaping.PotentialShaping` wrapper, which keeps the raw reward in ``info``),
    so loops, logs and evaluation always see true rewards.

    Attributes:
        obs: state index (tabular) or observation before the step.
        action: the action taken.
        reward: raw reward r_{t+1}.
        next_obs: state index or observation after the step.
        terminated: the MDP reached a terminal state (goal or dead end): never bootstrap.
        truncated: the episode was cut by a time limit, outside the MDP: bootstrapping is a
            per-learner choice.
    """

    obs: int | np.ndarray
    action: int
    reward: float
    next_obs: int | np.ndarray
    terminated: bool
    truncated: bool


def check_finite(name: str, values: np.ndarray) -> None:
    """Raise :class:`AbshapeError` if ``values`` holds NaN or inf.

    Args:
        name: what the array is, for the message.
        values: the array to check.

    Raises:
        AbshapeError: naming the first bad index and value.

    Example:
        >>> check_finite("potential", np.array([0.0, 1.0]))
        >>> check_finite("potential", np.array([0.0, np.nan]))
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: potential[1] is nan; every entry must be a finite number
    """
    bad = ~np.isfinite(values)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = ", ".join(str(int(i)) for i in idx)
        raise AbshapeError(
            f"{name}[{where}] is {values[tuple(idx)]}; every entry must be a finite number"
        )


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one).

    Example:
        >>> available_cores() >= 1
        True
    """
    import os

    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


LOG_REFRESH_S = 30.0
"""Seconds between progress lines when stderr is not a terminal (a log file, a batch job)."""


def progress_bar(total: int, desc: str, unit: str, **kwargs: Any) -> Any:
    """A tqdm bar on stderr: live on a terminal, one line every :data:`LOG_REFRESH_S` in a log.

    tqdm redraws up to ten times a second; written to a file, every redraw is a line, so a
    sweep's log would fill with thousands of them.

    Example:
        >>> with progress_bar(3, "demo", "run", disable=True) as bar:
        ...     bar.update(3)
    """
    import sys

    from tqdm import tqdm

    live = sys.stderr.isatty()
    kwargs.setdefault("mininterval", 0.1 if live else LOG_REFRESH_S)
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=live,
                **kwargs)
