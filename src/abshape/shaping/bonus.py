"""The shaping bonus F (Eq. 1) and its episode-end variants: the one definition in abshape.

``F(s, s') = γ Φ(s') − Φ(s)``. At the last step of an episode (terminated *or* truncated) the
potential of the last state is either

- **kept** (``KEPT``, the paper's biased shaping, Def. 1): F = γ Φ(s_n) − Φ(s_{n-1}), so that the
  shaped return of an episode is G + γ^n Φ(s_n) − Φ(s_0) (Eq. 4);
- **zeroed** (``ZEROED``, return-invariant, Grzes 2017): Φ(s_n) := 0, so F = −Φ(s_{n-1}) and the
  shaped return is G − Φ(s_0).

One end mode serves every end unless a truncation (the time limit reached without terminating)
is given its own (``truncation_end_mode``); failures are terminations, whose states get Φ = 0
upstream (``Level.failure_states``).

The function is compiled with numba so the training kernels call this very definition; it is an
ordinary callable from Python too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

from numba import njit

from abshape.core import AbshapeError

KEPT = 0
ZEROED = 1

EndMode = Literal["kept", "zeroed"]
_MODES = {"kept": KEPT, "zeroed": ZEROED}


@njit(cache=True, nogil=True, inline="always")
def shaping_bonus(potential_tm1: float, potential_t: float, gamma: float, episode_end: bool,
                  end_mode: int, truncated: bool = False, truncation_end_mode: int = -1
                  ) -> float:
    """F = γ Φ(s_t) − Φ(s_{t-1}) (Eq. 1), with Φ(s_t) := 0 at an episode end in zeroed mode.

    The end mode is ``end_mode`` at a termination, and at a truncation ``truncation_end_mode``
    where it is given (>= 0), else ``end_mode`` too. Inlined into its callers
    (``inline="always"``; see :func:`abshape.agents.kernels.q_step`); from Python it is an
    ordinary compiled function.

    Args:
        potential_tm1: Φ(s_{t-1}), the potential of the state the action was taken in.
        potential_t: Φ(s_t), the potential of the state reached.
        gamma: the level's discount γ.
        episode_end: whether s_t ends the episode (terminated or truncated).
        end_mode: ``KEPT`` (0) or ``ZEROED`` (1).
        truncated: the episode ended at its time limit without terminating (an episode that
            terminates at its last allowed step terminated: ``end_mode`` applies).
        truncation_end_mode: ``KEPT``, ``ZEROED`` or -1 (the default: ``end_mode``).

    Example:
        >>> round(shaping_bonus(0.5, 0.8, 0.9, False, KEPT), 6)
        0.22
        >>> shaping_bonus(0.5, 0.8, 0.9, True, ZEROED)
        -0.5
        >>> round(shaping_bonus(0.5, 0.8, 0.9, True, ZEROED, True, KEPT), 6)  # a time limit
        0.22
    """
    mode = truncation_end_mode if truncated and truncation_end_mode >= 0 else end_mode
    if episode_end and mode == ZEROED:
        return -potential_tm1
    return gamma * potential_t - potential_tm1


def shaping_bonus_array(potential_tm1: Any, potential_t: Any, gamma: float,
                        episode_end: bool, end_mode: int, truncated: bool = False,
                        truncation_end_mode: int = -1) -> Any:
    """:func:`shaping_bonus` over arrays of transitions (numpy), from the very same source.

    ``potential_tm1`` and ``potential_t`` are arrays (one entry per transition) and
    ``episode_end`` (and ``truncated``) one flag for all of them; the arithmetic is
    :func:`shaping_bonus`'s own (its Python source), so a model-level computation (e.g. the
    biased MDP of Def. 1) adds to each reward the same F, bit for bit, as the learners do per
    step.

    Example:
        >>> import numpy as np
        >>> shaping_bonus_array(np.array([0.5, 1.0]), np.array([0.8, 0.0]), 0.9, False, KEPT)
        array([ 0.22, -1.  ])
    """
    return shaping_bonus.py_func(potential_tm1, potential_t, gamma, episode_end, end_mode,
                                 truncated, truncation_end_mode)


def end_mode_code(mode: str) -> int:
    """Map ``"kept"``/``"zeroed"`` to the kernel constant.

    Example:
        >>> end_mode_code("zeroed")
        1
    """
    try:
        return _MODES[mode]
    except KeyError:
        raise AbshapeError(
            f"unknown potential end mode {mode!r}; use 'kept' (biased, the paper's) or "
            "'zeroed' (return-invariant)"
        ) from None


def potential_value(potential: Callable[[Any], Any], obs: Any) -> float:
    """Φ(obs) from a potential given as a function of the observation, checked.

    The one check every caller of a user's potential function makes (the wrapper, the generic
    learners, the DQN): a value that is not a finite number stops training at once, naming the
    observation, instead of spreading NaN through the learner.

    Raises:
        AbshapeError: if Φ(obs) is not a number, or is NaN or infinite.

    Example:
        >>> potential_value(lambda obs: obs / 2, 3)
        1.5
    """
    raw = potential(obs)
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise AbshapeError(
            f"the potential of observation {obs!r} is {raw!r}, not a number") from None
    if not math.isfinite(value):
        raise AbshapeError(f"the potential of observation {obs!r} is {value}; it must be finite")
    return value
