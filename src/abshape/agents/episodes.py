"""The per-episode bookkeeping of a Python-driven training loop: one definition.

:class:`EpisodeLog` keeps an episode's length and its raw and shaped returns (discounted by γ,
or plain sums with γ = 1) and records one row per completed episode. The generic tabular loops
(:mod:`abshape.agents.loops`, both the :func:`~abshape.agents.loops.run_loop` driver and the
fused Q-learning loop) and the DQN loop (:mod:`abshape.agents.dqn.train`) all use it; the
compiled engine keeps the same columns (:data:`abshape.agents.engine.EPISODE_COLUMNS`) inside
its kernels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["EpisodeLog"]


class EpisodeLog:
    """Running sums of the current episode and the rows of the completed ones.

    Per step, :meth:`step` adds ``disc · r`` and ``disc · (r + F)`` and multiplies ``disc`` by
    γ (the compiled engine's order of operations, so both paths give the same bits); with
    γ = 1 the returns are plain sums (``disc`` stays exactly 1). :meth:`end` records the row
    ``(length, return, shaped return, terminated, *extra)`` and starts the next episode.

    Attributes:
        gamma: the discount of the returns.
        rows: one tuple per completed episode.
        length: steps of the current episode so far.
        g_raw: its (discounted) raw return so far.
        g_shaped: its (discounted) shaped return so far.
        disc: γ^length.

    Example:
        >>> log = EpisodeLog(0.5)
        >>> log.step(1.0, 1.5); log.step(2.0, 2.0)
        >>> log.end(True, 0, 4)
        (2, 2.0, 2.5, True, 0, 4)
        >>> log.length, log.g_raw, log.disc, len(log.rows)
        (0, 0.0, 1.0, 1)
    """

    __slots__ = ("disc", "g_raw", "g_shaped", "gamma", "length", "rows")

    def __init__(self, gamma: float) -> None:
        self.gamma = float(gamma)
        self.rows: list[tuple[Any, ...]] = []
        self.length = 0
        self.g_raw = 0.0
        self.g_shaped = 0.0
        self.disc = 1.0

    def step(self, reward: float, shaped_reward: float) -> None:
        """Add one step's raw reward r and shaped reward r + F."""
        disc = self.disc
        self.g_raw += disc * reward
        self.g_shaped += disc * shaped_reward
        self.disc = disc * self.gamma
        self.length += 1

    def end(self, terminated: bool, *extra: Any) -> tuple[Any, ...]:
        """Record the episode (``extra``: further columns, e.g. its first and last state)."""
        row = (self.length, self.g_raw, self.g_shaped, terminated, *extra)
        self.rows.append(row)
        self.length = 0
        self.g_raw = self.g_shaped = 0.0
        self.disc = 1.0
        return row

    def array(self, n_columns: int = 6) -> np.ndarray:
        """The rows as an ``(episodes, n_columns)`` float array (booleans as 0/1).

        Example:
            >>> log = EpisodeLog(1.0); log.step(1.0, 1.0); _ = log.end(False, 3, 4)
            >>> log.array().tolist()
            [[1.0, 1.0, 1.0, 0.0, 3.0, 4.0]]
        """
        if not self.rows:
            return np.zeros((0, n_columns))
        return np.asarray(self.rows, dtype=np.float64).reshape(-1, n_columns)
