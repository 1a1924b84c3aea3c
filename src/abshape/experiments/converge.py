"""``--steps auto``: train the ground until its exact evaluation says it converged (issue 21).

The rule: a run **converged** when its last :data:`CONVERGED_EVALS` (3) exact evaluations all
lie within the tolerance (the config's ``eval_tolerance``, 5%) of the optimal expected episode
length, i.e. :func:`abshape.experiments.metrics.first_stable_index` is at least that many
evaluations before the end. The engine's schedules (α and ε decay linearly over the whole run)
make a run's budget part of its learner, so "train until" is done by budgets: the first run
gets ``cap // START_DIVISOR`` steps; a run that did not converge is trained again, from
scratch with the same seed, with twice the budget, until it converges or reached the cap
(``cap // 4, cap // 2, cap``: at most 1.75 x cap steps in all). Every attempt keeps the
number of exact evaluations (``eval_every`` scales with the budget). The steps of the run
that is kept are reported (``steps_used``), and its steps to the optimum as always.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.results import RunResult
from abshape.core import available_cores
from abshape.experiments.metrics import first_stable_index
from abshape.mdp import TabularMDP

CONVERGED_EVALS = 3
"""A run converged when this many last exact evaluations are within the tolerance."""

START_DIVISOR = 4
"""The first budget of ``--steps auto`` is the cap divided by this."""


def converged(run: RunResult, optimal: float, tol: float) -> bool:
    """The rule of the module docstring.

    Example:
        >>> r = RunResult.empty_for_doc()
        >>> r.exact_length = np.array([50.0, 11.2, 11.1, 11.0])
        >>> converged(r, 11.0, 0.05), converged(r, 10.0, 0.05)
        (True, False)
    """
    lengths = np.asarray(run.exact_length, dtype=np.float64)
    if lengths.size < CONVERGED_EVALS or not np.all(np.isfinite(lengths[-CONVERGED_EVALS:])):
        return False
    i = first_stable_index(lengths, optimal, tol)
    return i is not None and lengths.size - i >= CONVERGED_EVALS


def auto_budgets(cap: int) -> list[int]:
    """The budgets tried in turn by ``--steps auto`` under ``cap``.

    Example:
        >>> auto_budgets(800_000), auto_budgets(6)
        ([200000, 400000, 800000], [1, 2, 4, 6])
    """
    first = max(1, int(cap) // START_DIVISOR)
    out = [first]
    while out[-1] < cap:
        out.append(min(int(cap), out[-1] * 2))
    return out


def budget_config(config: TabularConfig, steps: int, evals: int) -> TabularConfig:
    """``config`` with ``steps`` steps and ``evals`` evaluations (``eval_every`` scaled)."""
    return config.replace(total_steps=int(steps), eval_every=max(1, int(steps) // evals))


def train_until_converged(mdp: TabularMDP, config: TabularConfig, cap: int,
                          runs: Sequence[RunResult], potentials: np.ndarray | None,
                          optimal: float, tol: float, workers: int | None = None
                          ) -> list[RunResult]:
    """Retrain, with growing budgets, the runs that did not converge (module docstring).

    Args:
        mdp: the ground's model.
        config: the ground learner of ``runs`` (their budget is the first of
            :func:`auto_budgets` of ``cap``).
        cap: the largest budget.
        runs: the first runs, one per seed (each retrained with its own ``seed``).
        potentials: (n_seeds, S) the potentials that shaped them, or None (unshaped).
        optimal: the optimal expected episode length.
        tol: the tolerance.
        workers: threads.

    Returns:
        The runs kept, one per seed (each run's ``config.total_steps`` is its steps used).
    """
    from abshape.agents.engine import train_tabular

    out = list(runs)
    evals = max(1, int(config.total_steps) // int(config.eval_every))
    for steps in auto_budgets(cap):
        if steps <= config.total_steps:
            continue
        todo = [i for i, r in enumerate(out) if not converged(r, optimal, tol)]
        if not todo:
            break
        cfg = budget_config(config, steps, evals)

        def one(i: int, cfg: TabularConfig = cfg) -> RunResult:
            pot = None if potentials is None else potentials[i]
            return train_tabular(mdp, cfg, [out[i].seed], potential=pot, workers=1)[0]

        with ThreadPoolExecutor(max(1, min(len(todo), workers or available_cores()))) as pool:
            for i, run in zip(todo, pool.map(one, todo), strict=True):
                out[i] = run
    return out
