"""The one validation helper of the experiment layers: keys, types, ranges, choices.

Every check names the value's key path (``fig3b: ground.gamma``, ``run_fig6: steps``), the bad
value and what would be right, in one line, raising :class:`~abshape.core.AbshapeError` before
any work starts. The configs (:mod:`abshape.experiments.config`), the runner's options and
fig6's arguments all validate through these functions.
"""

from __future__ import annotations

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


def check_number(where: str, value: Any, lo: float, hi: float, lo_open: bool = False,
                 hi_open: bool = False) -> float:
    """A real number in the interval from ``lo`` to ``hi`` (open ends as asked), as a float.

    Example:
        >>> check_number("gamma", 1.5, 0.0, 1.0, lo_open=True, hi_open=True)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: gamma is 1.5; it must lie in (0.0, 1.0)
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise AbshapeError(f"{where} is {value!r}; it must be a number")
    v = float(value)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi or v != v:
        lb = "(" if lo_open else "["
        hb = ")" if hi_open else "]"
        raise AbshapeError(f"{where} is {value!r}; it must lie in {lb}{lo}, {hi}{hb}")
    return v


def check_int(where: str, value: Any, lo: int) -> int:
    """An integer (a Python or numpy integer, not a bool) of at least ``lo``, as an ``int``.

    Example:
        >>> check_int("runs", 0, 1)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: runs is 0; it must be >= 1
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise AbshapeError(f"{where} is {value!r}; it must be an integer")
    if value < lo:
        raise AbshapeError(f"{where} is {value}; it must be >= {lo}")
    return int(value)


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
