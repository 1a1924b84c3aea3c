"""Memory a tabular training call will take, estimated before it starts (pure functions).

:func:`abshape.agents.engine.train_tabular` allocates, per run, the evaluation log (one row of
:data:`~abshape.agents.engine.EVAL_COLUMNS` per evaluation, ``total_steps // eval_every + 2``
rows, allocated at once by ``_new_logs``), the episode log (one row of
:data:`~abshape.agents.engine.EPISODE_COLUMNS` per episode, doubled when full: the last doubling
holds the old and the new array, at least 1.5 times the final rows), the Q tables and the
exact evaluation's scratch (about ``S·A`` and ``nnz`` entries); the model's arrays exist once per
call, and every finished run keeps its logs and tables in its
:class:`~abshape.agents.results.RunResult`.

Episodes last at most ``time_limit`` steps, so a run has at least ``ceil(total_steps /
time_limit)`` of them: :func:`estimate_training_bytes` counts that many, which makes its total a
**lower bound** on what the logs need (shorter episodes need more). ``--steps 100000000000`` on
rooms8 (T = 100, an evaluation every 1000 steps) gives at least 48 GB of episode log (72 GB while
it grows) and 5.6 GB of evaluation log per seed: :func:`check_training_memory` refuses it before
any work.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

from abshape.core import AbshapeError

EVAL_ROW_BYTES = 7 * 8
"""One evaluation: the 7 float64 columns of ``EVAL_COLUMNS``."""

EPISODE_ROW_BYTES = 6 * 8
"""One episode: the 6 float64 columns of ``EPISODE_COLUMNS``."""

MEMORY_FRACTION = 0.8
"""Share of the physical memory a training call may plan to use."""


class MemoryEstimate(NamedTuple):
    """Bytes a training call needs, by part (a lower bound: see the module docstring).

    Attributes:
        model: the model's arrays, once per call.
        per_run: what one run holds while it runs (tables, scratch, logs while growing).
        kept_per_run: what each finished run keeps (its logs and tables).
        total: model + workers · per_run + (seeds − workers) · kept_per_run.
        episodes: the episodes per run counted (at least ``ceil(steps / time_limit)``).
        evaluations: the evaluations per run.
    """

    model: int
    per_run: int
    kept_per_run: int
    total: int
    episodes: int
    evaluations: int

    def describe(self) -> str:
        """One line: the total and its largest parts."""
        return (f"at least {self.total / 1e9:.3g} GB ({self.episodes:,} episodes and "
                f"{self.evaluations:,} evaluations logged per run, "
                f"{self.kept_per_run / 1e9:.3g} GB kept per seed)")


def estimate_training_bytes(n_states: int, n_actions: int, nnz: int, total_steps: int,
                            time_limit: int, eval_every: int, n_seeds: int = 1,
                            workers: int = 1, algorithm: str = "active_passive"
                            ) -> MemoryEstimate:
    """A lower bound on the bytes of ``train_tabular`` (module docstring).

    Args:
        n_states: S of the model.
        n_actions: A.
        nnz: stored transition entries of the model (``mdp.nnz``).
        total_steps: env steps per run.
        time_limit: the episodes' time limit T.
        eval_every: steps between evaluations.
        n_seeds: runs in the call.
        workers: runs at the same time.
        algorithm: ``"delayed_q"`` keeps more tables than the Q-learning family.

    Example:
        >>> e = estimate_training_bytes(144, 4, 1000, 10**11, 100, 1000)
        >>> e.episodes, e.evaluations, round(e.total / 1e9, 1)
        (1000000000, 100000002, 77.6)
    """
    for name, v in (("n_states", n_states), ("n_actions", n_actions), ("total_steps", total_steps),
                    ("time_limit", time_limit), ("eval_every", eval_every),
                    ("n_seeds", n_seeds), ("workers", workers)):
        if int(v) < 1:
            raise AbshapeError(f"{name} is {v}; it must be >= 1")
    S, A, K = int(n_states), int(n_actions), int(nnz)
    episodes = math.ceil(int(total_steps) / int(time_limit))
    evaluations = int(total_steps) // int(eval_every) + 2
    tables = (6 if algorithm == "delayed_q" else 2) * S * A * 8
    # Exact evaluation's scratch: two S x A policies, per-state buffers, per-entry chain copies.
    scratch = 2 * S * A * 8 + 12 * S * 8 + K * (5 * 8 + 1)
    logs = evaluations * EVAL_ROW_BYTES + episodes * EPISODE_ROW_BYTES
    growing = evaluations * EVAL_ROW_BYTES + (3 * episodes * EPISODE_ROW_BYTES) // 2
    model = K * (4 * 8 + 1) + (S * A + 1) * 8 + 2 * S * 8
    per_run = tables + scratch + growing
    kept = tables + logs
    w = min(int(workers), int(n_seeds))
    total = model + w * per_run + (int(n_seeds) - w) * kept
    return MemoryEstimate(model, per_run, kept, total, episodes, evaluations)


def physical_memory() -> int | None:
    """Physical memory in bytes (None where the platform does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - non-POSIX
        return None


def check_training_memory(estimate: MemoryEstimate, limit: int | None = None,
                          hint: str = "use fewer --steps or --seeds, or a larger eval_every"
                          ) -> None:
    """Refuse a training whose estimate exceeds ``limit`` (default: 80% of physical memory).

    Raises:
        AbshapeError: ``training needs at least X GB (...), more than the Y GB it may use; HINT``.

    Example:
        >>> check_training_memory(estimate_training_bytes(144, 4, 1000, 10**11, 100, 1000),
        ...                       limit=16 * 10**9)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: training needs at least 77.6 GB (...), more than the 16 GB ...
        >>> check_training_memory(estimate_training_bytes(144, 4, 1000, 10**6, 100, 1000))
    """
    if limit is None:
        phys = physical_memory()
        if phys is None:
            return
        limit = int(phys * MEMORY_FRACTION)
    if estimate.total > limit:
        raise AbshapeError(f"training needs {estimate.describe()}, more than the "
                           f"{limit / 1e9:.3g} GB it may use; {hint}")
