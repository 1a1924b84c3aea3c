"""The shaping bonus F (Eq. 1) and its episode-end variants: the one definition in abshape.

``F(s, s') = γ Φ(s') − Φ(s)``. At the last step of an episode (terminated *or* truncated) the
potential of the last state is either

- **kept** (``KEPT``, the paper's biased shaping, Def. 1): F = γ Φ(s_n) − Φ(s_{n-1}), so that the
  shaped return of an episode is G + γ^n Φ(s_n) − Φ(s_0) (Eq. 4);
- **zeroed** (``ZEROED``, return-invariant, Grzes 2017): Φ(s_n) := 0, so F = −Φ(s_{n-1}) and the
  shaped return is G − Φ(s_0).

One end mode serves every end unless a truncation (the time limit reached without terminating)
is given its own (``truncation_end_mode``); failures are terminations, whose states get Φ = 0
upstream (``Level.failure_states``). Where a learner sees the env step by step (the DQN, the
:class:`~abshape.shaping.PotentialShaping` wrapper), :class:`EndModes` gives each kind of end,
goal, failure and truncation, its own mode (failures told apart by a :data:`FailureTest` or a
failure-state set; zeroed by default) and still calls :func:`shaping_bonus` for F.

The function is compiled with numba so the training kernels call this very definition; it is an
ordinary callable from Python too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal, NamedTuple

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


FailureTest = Callable[[Any, float, dict[str, Any]], bool]
"""``is_failure(obs, reward, info)``: whether a termination that reached ``obs`` (with that
reward and ``info``) is a failure (a hole, lava) rather than a goal. Asked at terminations only."""


def failure_by_reward(obs: Any, reward: float, info: dict[str, Any]) -> bool:
    """The goal rule of :func:`abshape.mdp.goal_entries`: a termination paying reward <= 0 failed.

    A :data:`FailureTest` for envs whose goal is the only positive reward (FrozenLake, MiniGrid).

    Example:
        >>> failure_by_reward(5, 0.0, {}), failure_by_reward(15, 1.0, {})
        (True, False)
    """
    return not float(reward) > 0.0


class EndModes(NamedTuple):
    """The end mode of each kind of episode end, as kernel codes (:data:`KEPT`, :data:`ZEROED`).

    The three kinds of end: a *goal* (a termination not known to be a failure: every
    termination where failures are not told apart), a *failure* (a termination in a hole or in
    lava) and a *truncation* (the time limit reached without terminating; an episode that
    terminates at its last allowed step terminated). A kept end pays γ Φ(s_n) on the last step
    (the paper's biased shaping, Def. 1), a zeroed one Φ(s_n) := 0 (return-invariant); the
    shaped return of an episode is G + γ^n Φ(s_n)·[kept] − Φ(s_0) (Eq. 4).

    Build one with :meth:`of`; :meth:`bonus` is F (Eq. 1) of one step through
    :func:`shaping_bonus`, the one definition.

    Attributes:
        goal: the mode at goal terminations (``end_mode``).
        failure: the mode at failure terminations (``failure_end_mode``).
        truncation: the mode at truncations (``truncation_end_mode``).
    """

    goal: int
    failure: int
    truncation: int

    @classmethod
    def of(cls, end_mode: str = "kept", failure_end_mode: str = "zeroed",
           truncation_end_mode: str | None = None) -> EndModes:
        """The modes from their names; ``truncation_end_mode`` None is ``end_mode``.

        ``failure_end_mode`` applies only where failures are told apart (a failure-state set
        or a :data:`FailureTest`); without one every termination takes ``end_mode``, so the
        default ``"zeroed"`` changes nothing there.

        Raises:
            AbshapeError: for a mode other than ``"kept"`` and ``"zeroed"``, naming it.

        Example:
            >>> EndModes.of("kept", truncation_end_mode="zeroed")
            EndModes(goal=0, failure=1, truncation=1)
        """
        named = {"end_mode": end_mode, "failure_end_mode": failure_end_mode,
                 "truncation_end_mode": end_mode if truncation_end_mode is None
                 else truncation_end_mode}
        for name, mode in named.items():
            if mode not in _MODES:
                raise AbshapeError(f"{name} is {mode!r}; use 'kept' (biased, the paper's) or "
                                   "'zeroed' (return-invariant)"
                                   + (" or None (as end_mode)"
                                      if name == "truncation_end_mode" else ""))
        return cls(*(_MODES[m] for m in named.values()))

    def at(self, terminated: bool, truncated: bool, failure: bool = False) -> int:
        """The mode of this kind of end (``goal``'s on a step that ends nothing).

        Example:
            >>> m = EndModes.of("kept", "zeroed", "zeroed")
            >>> m.at(True, False), m.at(True, False, failure=True), m.at(False, True)
            (0, 1, 1)
        """
        if terminated:
            return self.failure if failure else self.goal
        return self.truncation if truncated else self.goal

    def bonus(self, potential_tm1: float, potential_t: float, gamma: float,
              terminated: bool, truncated: bool, failure: bool = False) -> float:
        """F of one step (Eq. 1) with this kind of end's mode: :func:`shaping_bonus`'s value.

        Args:
            potential_tm1: Φ(s_{t-1}).
            potential_t: Φ(s_t).
            gamma: the learner's discount γ.
            terminated: s_t terminates the episode.
            truncated: the time limit ended it (ignored where it terminated).
            failure: the termination is a failure.

        Example:
            >>> m = EndModes.of("kept")          # failures zeroed, goals and time limits kept
            >>> round(m.bonus(0.5, 0.8, 0.9, True, False), 6), m.bonus(0.5, 0.8, 0.9, True,
            ...                                                         False, failure=True)
            (0.22, -0.5)
        """
        mode = self.at(terminated, truncated, failure)
        return float(shaping_bonus(potential_tm1, potential_t, gamma,
                                   bool(terminated or truncated), mode))
