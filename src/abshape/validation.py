"""The one validation helper of every config layer: keys, types, ranges, choices, flags.

The learner configs (:class:`abshape.agents.config.TabularConfig`,
:class:`abshape.agents.dqn.dqn_config.DQNConfig`), the experiment configs
(:mod:`abshape.experiments.experiment_config`), the runner's options and fig6's arguments all check
their
fields through these functions. Each check names the value's key path (``fig3b: ground.gamma``,
``DQNConfig.lr``, ``alpha_start``), the bad value and what would be right, in one line, raising
:class:`~abshape.core.AbshapeError` before any work starts.

It sits at the bottom of the layers, beside :mod:`abshape.core` (which is all it imports), so
that every layer may use it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

from abshape.core import AbshapeError, did_you_mean


def check_keys(where: str, d: Any, required: Sequence[str], optional: Sequence[str] = ()
               ) -> None:
    """``d`` is a JSON object with every ``required`` key and no key beyond ``optional``.

    Example:
        >>> check_keys("ground", {"gamma": 0.9, "gama": 1}, ("gamma",))
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: ground: unknown key 'gama'; allowed keys are gamma
    """
    if not isinstance(d, Mapping):
        raise AbshapeError(f"{where} must be a JSON object, got {type(d).__name__}")
    allowed = set(required) | set(optional)
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise AbshapeError(
            f"{where}: unknown key {unknown[0]!r}; allowed keys are {', '.join(sorted(allowed))}"
        )
    missing = [k for k in required if k not in d]
    if missing:
        raise AbshapeError(f"{where}: missing key {missing[0]!r}")


def _bound(lo: float, hi: float, lo_open: bool, hi_open: bool, verb: str) -> str:
    """The allowed range in words: ``lie in (0.0, 1.0)``, ``be in [0, 1]``, ``be > 0``."""
    if math.isinf(hi):
        return f"be {'>' if lo_open else '>='} {lo}"
    return f"{verb} {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"


def check_number(where: str, value: Any, lo: float = -math.inf, hi: float = math.inf,
                 lo_open: bool = False, hi_open: bool = False, *, finite: bool = False,
                 verb: str = "lie in") -> float:
    """A real number (not a bool) in the range from ``lo`` to ``hi``, as a float.

    Args:
        where: the value's name or key path, first word of the message.
        value: the value to check.
        lo: the lower bound (``-inf``: none).
        hi: the upper bound (``inf``: none; the message then reads ``must be > lo``).
        lo_open: whether ``lo`` itself is excluded.
        hi_open: whether ``hi`` itself is excluded.
        finite: refuse NaN and infinities as "not a finite number" before the range check
            (the learner configs' wording); otherwise NaN fails the range check.
        verb: the range's verb, ``"lie in"`` (experiment configs) or ``"be in"`` (learners).
            The bounds are printed as given: ``0`` and ``1`` give ``[0, 1]``.

    Example:
        >>> check_number("gamma", 1.5, 0.0, 1.0, lo_open=True, hi_open=True)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: gamma is 1.5; it must lie in (0.0, 1.0)
        >>> check_number("alpha_start", -0.1, 0, 1, lo_open=True, finite=True, verb="be in")
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: alpha_start is -0.1; it must be in (0, 1]
        >>> check_number("DQNConfig.lr", 0.0, 0, lo_open=True)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: DQNConfig.lr is 0.0; it must be > 0
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        kind = "a finite number" if finite else "a number"
        raise AbshapeError(f"{where} is {value!r}; it must be {kind}")
    v = float(value)
    if finite and not math.isfinite(v):
        raise AbshapeError(f"{where} is {value!r}; it must be a finite number")
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi or v != v:
        bound = _bound(lo, hi, lo_open, hi_open, verb)
        raise AbshapeError(f"{where} is {value!r}; it must {bound}")
    return v


def check_int(where: str, value: Any, lo: int, *, compact: bool = False) -> int:
    """An integer (a Python or numpy integer, not a bool) of at least ``lo``, as an ``int``.

    ``compact``: one message for both faults, ``X is V; it must be an integer >= lo`` (the
    learner configs' wording); otherwise ``it must be an integer`` or ``it must be >= lo``.

    Example:
        >>> check_int("runs", 0, 1)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: runs is 0; it must be >= 1
        >>> check_int("DQNConfig.batch_size", 0.5, 1, compact=True)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: DQNConfig.batch_size is 0.5; it must be an integer >= 1
    """
    integral = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if compact and (not integral or value < lo):
        raise AbshapeError(f"{where} is {value!r}; it must be an integer >= {lo}")
    if not integral:
        raise AbshapeError(f"{where} is {value!r}; it must be an integer")
    if value < lo:
        raise AbshapeError(f"{where} is {value}; it must be >= {lo}")
    return int(value)


def check_bool(where: str, value: Any) -> bool:
    """A JSON boolean (``True``/``False``; not 0 or 1).

    Example:
        >>> check_bool("exact_eval", 1)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: exact_eval is 1; it must be true or false
    """
    if not isinstance(value, bool):
        raise AbshapeError(f"{where} is {value!r}; it must be true or false")
    return value


def check_name(where: str, value: Any) -> str:
    """A non-empty name of letters, digits, ``_`` and ``-`` (a folder name, a curve's key)."""
    if not isinstance(value, str) or not value or not all(c.isalnum() or c in "_-" for c in value):
        raise AbshapeError(
            f"{where} is {value!r}; use a non-empty name of letters, digits, '_' and '-'"
        )
    return value


def check_choice(where: str, value: Any, choices: Sequence[str]) -> str:
    """One of ``choices``, with a suggestion for a near miss.

    Example:
        >>> check_choice("on_change", "rerum", ("error", "rerun"))  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: on_change is 'rerum'; use 'error' or 'rerun'; did you mean...
    """
    if value not in choices:
        options = " or ".join(repr(c) for c in choices) if len(choices) <= 2 else \
            "one of " + ", ".join(repr(c) for c in choices)
        raise AbshapeError(f"{where} is {value!r}; use {options}"
                           f"{did_you_mean(str(value), tuple(choices))}")
    return str(value)


INT64_MAX = 2 ** 63 - 1
"""The largest integer numba's (and numpy's) int64 holds."""

MAX_TIME_LIMIT = 10 ** 18
"""The largest time limit accepted anywhere: numba's kernels count steps in int64 (up to about
9.2 x 10^18), and sums of a few limits must still fit."""


def check_time_limit(where: str, value: Any) -> int:
    """``value`` as a time limit: an integer in [1, :data:`MAX_TIME_LIMIT`].

    Example:
        >>> check_time_limit("--time-limit", 100)
        100
        >>> check_time_limit("--time-limit", 10 ** 20)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: --time-limit is 100000000000000000000; give an integer in \
[1, 10**18] (the kernels count steps in 64-bit integers)
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not (
            1 <= int(value) <= MAX_TIME_LIMIT):
        raise AbshapeError(f"{where} is {value!r}; give an integer in [1, 10**18] (the kernels "
                           "count steps in 64-bit integers)")
    return int(value)


def physical_memory() -> int | None:
    """Physical memory in bytes (None where the platform does not say); the one reading of it."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - non-POSIX
        return None


def memory_limit() -> int | None:
    """Bytes one allocation may take: half the physical memory (None where it is unknown)."""
    phys = physical_memory()
    return None if phys is None else phys // 2


def check_memory(what: str, need: float, fix: str, limit: int | None = None) -> None:
    """Refuse, before it is allocated, work estimated to need more than ``limit`` bytes.

    Args:
        what: the work, for the message (``"the (B, B) adjacency of 90,000 blocks"``).
        need: its estimated bytes.
        fix: the flag or argument that changes it.
        limit: the budget (default :func:`memory_limit`, half the physical memory).

    Raises:
        AbshapeError: ``WHAT needs about X GB, more than the Y GB allowed; FIX``.

    Example:
        >>> check_memory("a (90000, 90000) matrix", 90000 ** 2, "use fewer blocks",
        ...              limit=10 ** 9)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: a (90000, 90000) matrix needs about 8.1 GB, more than the 1 \
GB allowed (half the memory); use fewer blocks
        >>> check_memory("a (10, 10) matrix", 100, "use fewer blocks", limit=10 ** 9)
    """
    budget = memory_limit() if limit is None else limit
    if budget is not None and need > budget:
        raise AbshapeError(f"{what} needs about {need / 1e9:.2g} GB, more than the "
                           f"{budget / 1e9:.3g} GB allowed (half the memory); {fix}")
