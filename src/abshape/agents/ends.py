"""Episode ends of the tabular learners: the truncation rule and the failure flags, once.

An episode ends in one of three ways (:class:`abshape.shaping.EndModes`): a *goal* (a
termination not known to be a failure), a *failure* (a termination in a hole or in lava) and a
*truncation* (the time limit reached without terminating). This module writes down

- the truncation rule, :func:`truncated_at`: a numba function the compiled kernels inline, and
  its own Python source (:data:`truncated_py`) for the Python loops;
- which entries of a model are failures, :func:`failure_entries` (from failure states) and
  :func:`check_failure_entries` (a mask given per entry): the per-entry flag the compiled model
  carries beside its terminal flag (:attr:`abshape.agents.engine.EngineArrays.fail`), so the
  kernel gives a failure's end the config's ``failure_end_mode``;
- the mode of a failure's end, :func:`failure_mode` (a numba function the compiled kernel
  inlines; :data:`failure_mode_py` for Python), and the generic path's step constants per
  state, :func:`failure_records`: the failure's where a termination enters a failure state,
  so a live env's failures end as the kernel ends the flagged entries;
- the :class:`abshape.shaping.EndModes` of a config, :func:`config_end_modes`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from abshape.core import AbshapeError, BoolArray
from abshape.shaping.bonus import EndModes
from abshape.shaping.failures import failure_indices

if TYPE_CHECKING:
    from abshape.agents.config import TabularConfig
    from abshape.mdp.tabular import TabularMDP

__all__ = [
    "NO_FAILURES",
    "NO_TIME_LIMIT",
    "check_failure_entries",
    "check_failure_states",
    "config_end_modes",
    "failure_entries",
    "failure_mode",
    "failure_mode_py",
    "failure_records",
    "truncated_at",
    "truncated_py",
]

NO_TIME_LIMIT = 2**62
"""The time limit of a loop that has none (:func:`truncated_at` never fires before it)."""

NO_FAILURES = np.empty(0, np.bool_)
"""The failure flags of a model without failures (nothing is read from it)."""


@njit(cache=True, nogil=True, inline="always")
def truncated_at(terminated, truncated, t_ep, time_limit):  # type: ignore[no-untyped-def]
    """Whether a step truncates its episode: the one rule.

    Not terminated, and either the env truncated it (``truncated``) or the episode reached its
    ``time_limit`` (``t_ep`` steps since its start, counted with this step). An episode that
    terminates at its last allowed step terminated.

    Example:
        >>> truncated_at(False, False, 5, 5), truncated_at(True, False, 5, 5)
        (True, False)
        >>> truncated_at(False, True, 2, 5), truncated_at(False, False, 4, 5)
        (True, False)
    """
    return (not terminated) and (truncated or t_ep >= time_limit)


truncated_py = truncated_at.py_func
""":func:`truncated_at`'s own Python source, for the Python loops (no dispatch into numba)."""


@njit(cache=True, nogil=True, inline="always")
def failure_mode(end_mode, failure_end_mode):  # type: ignore[no-untyped-def]
    """The end mode of a failure: ``failure_end_mode``, or ``end_mode`` where it is -1.

    The one reading of :attr:`~abshape.agents.kernels.QStepParams.failure_end_mode`: the
    compiled kernel's at the entries it flags, :func:`failure_records`' on the generic path.

    Example:
        >>> failure_mode(0, 1), failure_mode(0, -1)
        (1, 0)
    """
    return failure_end_mode if failure_end_mode >= 0 else end_mode


failure_mode_py = failure_mode.py_func
""":func:`failure_mode`'s own Python source (no dispatch into numba)."""


def failure_records(record: np.ndarray, n_states: int, failure_states: Any) -> list[np.ndarray]:
    """Per state, the step constants of a step into it: ``record``, or a failure's.

    ``record``: a one-element :data:`~abshape.agents.kernels.Q_STEP_DTYPE` array
    (:func:`~abshape.agents.kernels.q_step_record`). Where ``failure_states`` (a mask or
    indices: :func:`abshape.shaping.failure_indices`) is given and a failure's mode
    (:func:`failure_mode`) differs from the goal's, each failure state gets a copy whose
    ``end_mode`` is the failure's: a step that terminates there ends as a failure, as the
    compiled kernel ends a flagged entry (:func:`failure_entries`), and every other step,
    truncations included (their own ``truncation_end_mode``), is unchanged. Elsewhere (and
    for every state without failures told apart) the very ``record``.

    Example:
        >>> from abshape.agents.kernels import q_step_params, q_step_record
        >>> r = q_step_record(q_step_params(0.9, 1, False, True, (1., 1., 1), (1., 1., 1),
        ...                                 failure_end_mode=0))
        >>> rs = failure_records(r, 3, [2])
        >>> rs[0] is r, int(rs[2][0]["end_mode"]), int(rs[2][0]["truncation_end_mode"])
        (True, 0, 1)
    """
    goal = int(record[0]["end_mode"])
    mode = int(failure_mode_py(goal, int(record[0]["failure_end_mode"])))
    out = [record] * int(n_states)
    if failure_states is None or mode == goal:
        return out
    failed = record.copy()
    failed[0]["end_mode"] = mode
    trunc = int(record[0]["truncation_end_mode"])
    failed[0]["truncation_end_mode"] = goal if trunc < 0 else trunc
    for s in failure_indices(failure_states, int(n_states)):
        out[s] = failed
    return out


def failure_entries(mdp: TabularMDP, failure_states: Any) -> BoolArray:
    """The entries of ``mdp`` that terminate in one of ``failure_states``: the failure flags.

    ``failure_states``: a boolean mask over the states (what :func:`abshape.mdp.failure_states`
    returns) or state indices (:func:`abshape.shaping.failure_indices`).

    Example:
        >>> from abshape.mdp import TabularMDP, failure_states
        >>> m = TabularMDP.from_transitions(3, 1, [(0, 0, 1, .5, 0.0, True),
        ...     (0, 0, 2, .5, 1.0, True), (1, 0, 1, 1., 0., True), (2, 0, 2, 1., 0., True)],
        ...     initial=[1, 0, 0])
        >>> failure_entries(m, failure_states(m)).tolist()
        [True, False, True, False]
    """
    states = np.zeros(mdp.n_states, np.bool_)
    states[list(failure_indices(failure_states, mdp.n_states))] = True
    return np.ascontiguousarray(mdp.terminated & states[mdp.next_state])


def check_failure_states(mdp: TabularMDP, failure_states: Any, what: str = "failure_states"
                         ) -> None:
    """Refuse failure states that a transition enters without terminating.

    A failure state is one only failures enter (:func:`abshape.mdp.failure_states`): its ends
    are flagged (:func:`failure_entries`), and a continuing transition into it would be
    neither a failure nor told apart.

    Raises:
        AbshapeError: naming the first such state and the entry's pair.

    Example:
        >>> from abshape.mdp import TabularMDP
        >>> m = TabularMDP.from_transitions(2, 1, [(0, 0, 1, 1., 0., False), (1, 0, 1, 1., 0.,
        ...     True)], initial=[1, 0])
        >>> check_failure_states(m, [1])
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: failure_states holds state 1, which state 0 action 0 \
enters without terminating; give states only failures enter (abshape.mdp.failure_states)
    """
    states = np.zeros(mdp.n_states, np.bool_)
    states[list(failure_indices(failure_states, mdp.n_states, name=what))] = True
    bad = np.flatnonzero(states[mdp.next_state] & ~mdp.terminated & (mdp.prob > 0.0))
    if bad.size:
        k = int(bad[0])
        sa = int(np.searchsorted(mdp.ptr, k, side="right")) - 1
        raise AbshapeError(
            f"{what} holds state {int(mdp.next_state[k])}, which state {sa // mdp.n_actions} "
            f"action {sa % mdp.n_actions} enters without terminating; give states only failures "
            "enter (abshape.mdp.failure_states)")


def check_failure_entries(mdp: TabularMDP, failures: Any) -> np.ndarray:
    """The compiled model's failure flags from a mask over ``mdp``'s entries, checked.

    None or a mask without a flag gives :data:`NO_FAILURES`; else a fresh (writeable) copy,
    so every run compiles one kernel type.

    Raises:
        AbshapeError: for a mask of another shape, or one that flags entries that do not
            terminate (a failure is a termination).

    Example:
        >>> from abshape.mdp import TabularMDP
        >>> m = TabularMDP.from_transitions(2, 1, [(0, 0, 1, 1., 0., True), (1, 0, 1, 1., 0.,
        ...     False)], initial=[1, 0])
        >>> check_failure_entries(m, [True, False]).tolist(), check_failure_entries(m, None).size
        ([True, False], 0)
        >>> check_failure_entries(m, [False, True])
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: failures flags 1 entry that does not terminate (entry 1); \
a failure is a termination: flag terminated entries only
    """
    if failures is None:
        return NO_FAILURES
    mask = np.array(failures, copy=True)
    if mask.dtype != np.bool_ or mask.shape != (mdp.nnz,):
        raise AbshapeError(f"failures has shape {mask.shape} and dtype {mask.dtype}; give one "
                           f"boolean per entry of the model, shape ({mdp.nnz},) "
                           "(abshape.agents.ends.failure_entries builds it from states)")
    live = np.flatnonzero(mask & ~mdp.terminated)
    if live.size:
        raise AbshapeError(f"failures flags {live.size} entr{'y' if live.size == 1 else 'ies'} "
                           f"that do{'es' if live.size == 1 else ''} not terminate (entry "
                           f"{int(live[0])}); a failure is a termination: flag terminated "
                           "entries only")
    return mask if mask.any() else NO_FAILURES


def config_end_modes(config: TabularConfig) -> EndModes:
    """The :class:`~abshape.shaping.EndModes` of a tabular ``config`` (goal, failure, truncation).

    Example:
        >>> from abshape.agents.config import TabularConfig
        >>> config_end_modes(TabularConfig("active_passive", 10, 5, failure_end_mode="kept"))
        EndModes(goal=0, failure=0, truncation=0)
    """
    return EndModes.of(config.end_mode, config.failure_end_mode, config.truncation_end_mode)
