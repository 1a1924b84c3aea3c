"""The breadth-first search over processes: workers step the states, the main process numbers them.

Where ``minigrid_model(..., workers=n)`` asks for ``n > 1`` processes (and the platform can
``fork``), the search runs its first :data:`PARALLEL_AFTER` expansions itself, then forks ``n``
workers, each with its own copy of the env (and of its
:class:`~abshape.envs.minigrid.stepper.Stepper`). The main process sends them the codes of
the next states of its queue, in chunks of :data:`CHUNK`; a worker restores each state into
its env, steps the 7 actions through the env's own ``step`` and sends back the successors'
codes and end kinds (:meth:`Stepper.expand <abshape.envs.minigrid.stepper.Stepper.expand>`);
the main process takes the chunks back in the order it sent them and numbers the new states
as the sequential search does (:class:`~abshape.envs.minigrid.search.Found`). The model is the
same, state for state: the same expansions, numbered in the same order. A refusal met in a
worker (a step the model does not cover) is raised where the sequential search would raise
it, after the states before it are numbered; the bound on the states likewise.

Each worker watches its own steps (:class:`~abshape.envs.minigrid.stepper.Watch`), one in
:data:`~abshape.envs.minigrid.stepper.WATCH_EVERY`, after the main process watched the first
:data:`~abshape.envs.minigrid.stepper.WATCH_ALL`.
"""

from __future__ import annotations

import multiprocessing as mp
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import TYPE_CHECKING

from abshape.core import AbshapeError
from abshape.envs.minigrid.layout import N_ACTIONS
from abshape.envs.minigrid.stepper import Stepper

if TYPE_CHECKING:
    from abshape.envs.minigrid.search import Found

PARALLEL_AFTER = 4096
"""Expansions the main process makes itself before it forks the workers (a small model never
forks; the first steps are all watched in the main process)."""

CHUNK = 2048
"""States a worker expands per message (some 50-100 ms of stepping)."""

_STEPPER: Stepper | None = None
"""The stepper a forked worker expands with (set in the main process just before the fork)."""


def can_fork() -> bool:
    """Whether this platform starts processes by ``fork`` (the workers share the env so)."""
    return "fork" in mp.get_all_start_methods()


def _expand_chunk(codes: list[int]) -> tuple[list[int], str | None]:
    """In a worker: the successors of these states, flat, and the refusal met (or None).

    On a refusal, the successors of the states before it, and its message.
    """
    stepper = _STEPPER
    assert stepper is not None  # (set before the fork)
    out: list[int] = []
    try:
        for code in codes:
            out += stepper.expand(code)
    except AbshapeError as err:
        return out, str(err)
    return out, None


def expand_parallel(stepper: Stepper, found: Found, i: int, workers: int,
                    expanded: Callable[[int], None]) -> None:
    """Expand the states of ``found`` from index ``i`` on, over ``workers`` forked processes.

    Args:
        stepper: the main process's stepper (each worker forks a copy, with the env).
        found: the states found so far; the new ones are numbered into it, in order.
        i: the first state not expanded yet.
        workers: the number of worker processes.
        expanded: called with the number of states expanded after each one.

    Raises:
        AbshapeError: the refusal a worker met, or the bound on the states.
    """
    global _STEPPER
    _STEPPER = stepper
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("fork"))
    try:
        _drain(pool, found, i, workers, expanded)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        _STEPPER = None
    pool.shutdown()


def _drain(pool: ProcessPoolExecutor, found: Found, i: int, workers: int,
           expanded: Callable[[int], None]) -> None:
    """:func:`expand_parallel`'s loop: keep ``2 * workers`` chunks out, take them back in order."""
    codes, end_of = found.codes, found.end_of
    pending: deque[tuple[int, int, Future[tuple[list[int], str | None]]]] = deque()
    sent = i
    while True:
        while len(pending) < 2 * workers and (len(codes) - sent >= CHUNK
                                              or (not pending and sent < len(codes))):
            hi = min(len(codes), sent + CHUNK)
            todo = [codes[s] for s in range(sent, hi) if not end_of[s]]
            pending.append((sent, hi, pool.submit(_expand_chunk, todo)))
            sent = hi
        if not pending:
            return
        lo, hi, future = pending.popleft()
        flat, refusal = future.result()
        at = 0
        for s in range(lo, hi):
            if end_of[s]:
                found.add_end(s)
            else:
                if at >= len(flat):
                    raise AbshapeError(refusal)  # (the worker stopped at this state)
                found.add(flat, at)
                at += 2 * N_ACTIONS
            expanded(s + 1)
