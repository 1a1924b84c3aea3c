"""The record of one DQN run, as plain arrays (no torch needed to load or plot results)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from abshape.core import derive_seed as _derive_seed


def derive_seed(seed: int, *keys: int) -> int:
    """A 32-bit seed for a sub-stream (episode, evaluation) of run ``seed``.

    :func:`abshape.core.derive_seed` (the one scheme) with its defaults; kept here for its
    import path.

    Example:
        >>> derive_seed(0, 1, 5) == derive_seed(0, 1, 5) != derive_seed(0, 1, 6)
        True
    """
    return _derive_seed(seed, *keys)


@dataclass
class DQNRunResult:
    """What one DQN run records (tidy per-evaluation and per-episode arrays).

    Attributes:
        seed: the run seed.
        config: the DQNConfig as a dict.
        shaped: whether a potential shaped the active network.
        eval_step: env steps at each greedy evaluation.
        eval_success: fraction of evaluation episodes that terminated (reached the goal /
            accepting state) under the evaluated network (``config.evaluate``).
        eval_return: mean undiscounted raw return of those episodes.
        eval_length: mean length.
        eval_success_passive: the same for the passive network (NaN without one).
        eval_return_passive: likewise.
        episode_end_step: env step at which each training episode ended.
        episode_length: its length.
        episode_return: its undiscounted raw return.
        episode_shaped_return: its undiscounted shaped return (= raw when unshaped).
        episode_terminated: whether it terminated (success for a goal task).
        gradient_steps: gradient steps taken.
        steps_per_s: env steps per second of training (evaluation excluded).
        wall_s: wall time of the whole run.
    """

    seed: int
    config: dict[str, Any]
    shaped: bool
    eval_step: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    eval_success: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_return: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_success_passive: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_return_passive: np.ndarray = field(default_factory=lambda: np.zeros(0))
    episode_end_step: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    episode_length: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    episode_return: np.ndarray = field(default_factory=lambda: np.zeros(0))
    episode_shaped_return: np.ndarray = field(default_factory=lambda: np.zeros(0))
    episode_terminated: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    gradient_steps: int = 0
    steps_per_s: float = float("nan")
    wall_s: float = float("nan")

    _ARRAYS = ("eval_step", "eval_success", "eval_return", "eval_length",
               "eval_success_passive", "eval_return_passive", "episode_end_step",
               "episode_length", "episode_return", "episode_shaped_return",
               "episode_terminated")

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (metadata as JSON in a 0-d unicode array): NPZ without pickle.

        Example:
            >>> run = DQNRunResult(seed=3, config={}, shaped=True)
            >>> DQNRunResult.from_arrays(run.to_arrays()).seed
            3
        """
        meta = {"seed": self.seed, "config": self.config, "shaped": self.shaped,
                "gradient_steps": self.gradient_steps, "steps_per_s": self.steps_per_s,
                "wall_s": self.wall_s}
        out = {name: np.asarray(getattr(self, name)) for name in self._ARRAYS}
        out["meta"] = np.array(json.dumps(meta))
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> DQNRunResult:
        """Inverse of :meth:`to_arrays`."""
        meta: dict[str, Any] = json.loads(str(arrays["meta"]))
        meta.update({name: np.asarray(arrays[name]) for name in cls._ARRAYS})
        return cls(**meta)

    def training_success_rate(self) -> float:
        """Fraction of training episodes that terminated (NaN with no episode)."""
        n = len(self.episode_terminated)
        return float(np.mean(self.episode_terminated)) if n else float("nan")

    def steps_to_success(self, level: float = 0.8) -> int | None:
        """Env steps at the first evaluation whose success rate is >= ``level`` (None: never)."""
        hit = np.flatnonzero(self.eval_success >= level)
        return int(self.eval_step[hit[0]]) if hit.size else None
