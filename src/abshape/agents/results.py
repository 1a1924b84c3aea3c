"""The result of one training run: Q tables, evaluation curve and per-episode training log.

:meth:`RunResult.to_arrays` and :meth:`RunResult.from_arrays` convert to and from a flat dict of
plain arrays (metadata as JSON in a 0-d unicode array), which ``np.savez`` writes and
``np.load(..., allow_pickle=False)`` reads back. File I/O itself lives in
``abshape.experiments.results``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.registry import learner_spec
from abshape.core import AbshapeError

FORMAT = "abshape.RunResult/1"

_ARRAY_FIELDS: dict[str, Any] = {
    "q_passive": np.float64,
    "eval_step": np.int64,
    "eval_episode": np.int64,
    "eval_length": np.float64,
    "eval_return": np.float64,
    "eval_success": np.float64,
    "exact_return": np.float64,
    "exact_length": np.float64,
    "episode_length": np.int64,
    "episode_return": np.float64,
    "episode_shaped_return": np.float64,
    "episode_terminated": np.bool_,
    "episode_start_state": np.int64,
    "episode_last_state": np.int64,
}


def _empty_int() -> np.ndarray:
    return np.zeros(0, dtype=np.int64)


@dataclass
class RunResult:
    """One run of one learner with one seed.

    Attributes:
        seed: the run's seed.
        config: the learner's configuration.
        algorithm: ``config.algorithm``.
        q_passive: (S, A) the evaluated table: the passive one, or the only one.
        q_active: (S, A) the active table of active-passive learning, else None.
        eval_step: training steps at each evaluation (0, K, 2K, ..., and the end).
        eval_episode: training episodes completed at each evaluation.
        eval_length: mean length of the greedy rollouts (time limit applied, ties random).
        eval_return: their mean discounted return on the unshaped MDP.
        eval_success: fraction of them that terminated.
        exact_return: exact expected discounted return of the greedy policy (uniform over
            ties) from the initial distribution, episodes truncated at the time limit.
        exact_length: its exact E[min(τ, T)].
        episode_length: per completed training episode, its length.
        episode_return: its discounted raw return.
        episode_shaped_return: its discounted shaped return (Eq. 4; = raw when unshaped).
        episode_terminated: whether it terminated (else it was truncated).
        steps_per_s: training speed of the run (evaluation included).
        wall_s: wall-clock seconds of the run.
        episode_start_state: per episode, s_0 (-1 where unknown).
        episode_last_state: per episode, s_n (-1 where unknown); with the two, Eq. 4 can be
            checked on the log.
    """

    seed: int
    config: TabularConfig
    algorithm: str
    q_passive: np.ndarray
    q_active: np.ndarray | None
    eval_step: np.ndarray
    eval_episode: np.ndarray
    eval_length: np.ndarray
    eval_return: np.ndarray
    eval_success: np.ndarray
    exact_return: np.ndarray
    exact_length: np.ndarray
    episode_length: np.ndarray
    episode_return: np.ndarray
    episode_shaped_return: np.ndarray
    episode_terminated: np.ndarray
    steps_per_s: float
    wall_s: float
    episode_start_state: np.ndarray = field(default_factory=_empty_int)
    episode_last_state: np.ndarray = field(default_factory=_empty_int)

    @property
    def n_episodes(self) -> int:
        """Completed training episodes."""
        return int(self.episode_length.shape[0])

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays only (no objects), for ``np.savez`` and ``allow_pickle=False``.

        Example:
            >>> from abshape.agents.config import TabularConfig
            >>> r = RunResult.empty_for_doc()
            >>> back = RunResult.from_arrays(r.to_arrays())
            >>> back.config == r.config and back.q_active is None
            True
        """
        out: dict[str, np.ndarray] = {
            name: np.ascontiguousarray(getattr(self, name), dtype=dtype)
            for name, dtype in _ARRAY_FIELDS.items()
        }
        if self.q_active is not None:
            out["q_active"] = np.ascontiguousarray(self.q_active, dtype=np.float64)
        meta = {
            "format": FORMAT,
            "seed": int(self.seed),
            "algorithm": self.algorithm,
            "config": self.config.to_dict(),
            "steps_per_s": float(self.steps_per_s),
            "wall_s": float(self.wall_s),
        }
        out["meta"] = np.array(json.dumps(meta))
        return out

    @classmethod
    def from_arrays(cls, d: dict[str, np.ndarray] | Any) -> RunResult:
        """Inverse of :meth:`to_arrays` (also takes an ``np.load`` result).

        Raises:
            AbshapeError: if the metadata or an array is missing or of another format.
        """
        try:
            meta = json.loads(str(np.asarray(d["meta"])[()]))
        except (KeyError, ValueError, TypeError) as err:
            raise AbshapeError(f"not a RunResult: its metadata is missing or bad ({err})") from err
        if meta.get("format") != FORMAT:
            raise AbshapeError(f"RunResult format is {meta.get('format')!r}, expected {FORMAT}")
        keys = set(d.keys()) if hasattr(d, "keys") else set()
        missing = [n for n in _ARRAY_FIELDS if n not in keys]
        if missing:
            raise AbshapeError(f"RunResult arrays missing: {', '.join(missing)}")
        arrays = {name: np.asarray(d[name], dtype=dtype) for name, dtype in _ARRAY_FIELDS.items()}
        q_active = np.asarray(d["q_active"], dtype=np.float64) if "q_active" in keys else None
        return cls(seed=int(meta["seed"]), config=TabularConfig.from_dict(meta["config"]),
                   algorithm=str(meta["algorithm"]), q_active=q_active,
                   steps_per_s=float(meta["steps_per_s"]), wall_s=float(meta["wall_s"]),
                   **arrays)

    @classmethod
    def from_logs(cls, seed: int, config: TabularConfig, q_passive: np.ndarray,
                  q_active: np.ndarray | None, eval_log: np.ndarray, episode_log: np.ndarray,
                  wall_s: float) -> RunResult:
        """The result of a run from its logs: the one builder of both execution paths.

        Args:
            seed: the run's seed.
            config: its learner.
            q_passive: the evaluated table (kept, not copied).
            q_active: the behaviour table; kept only for ``active_passive`` (not copied).
            eval_log: one row per evaluation, columns ``step, episode, length, return,
                success, exact_return, exact_length``.
            episode_log: one row per completed episode, columns ``length, return,
                shaped_return, terminated, start_state, last_state`` (0/1 for terminated).
            wall_s: the run's wall-clock seconds.

        Example:
            >>> cfg = TabularConfig("q_learning", total_steps=4, time_limit=2)
            >>> r = RunResult.from_logs(3, cfg, np.zeros((2, 1)), None,
            ...                         np.array([[0, 0, 2, 0.5, 1, np.nan, np.nan]]),
            ...                         np.array([[2, 1.0, 1.0, 1, 0, 1]]), 0.5)
            >>> r.episode_length.tolist(), r.episode_terminated.tolist(), r.steps_per_s
            ([2], [True], 8.0)
        """
        ev = np.asarray(eval_log, np.float64).reshape(-1, 7)
        ep = np.asarray(episode_log, np.float64).reshape(-1, 6)
        return cls(
            seed=int(seed), config=config, algorithm=config.algorithm, q_passive=q_passive,
            q_active=q_active if learner_spec(config.algorithm).two_tables else None,
            eval_step=ev[:, 0].astype(np.int64), eval_episode=ev[:, 1].astype(np.int64),
            eval_length=ev[:, 2].copy(), eval_return=ev[:, 3].copy(),
            eval_success=ev[:, 4].copy(), exact_return=ev[:, 5].copy(),
            exact_length=ev[:, 6].copy(),
            episode_length=ep[:, 0].astype(np.int64), episode_return=ep[:, 1].copy(),
            episode_shaped_return=ep[:, 2].copy(), episode_terminated=ep[:, 3] != 0.0,
            steps_per_s=config.total_steps / wall_s if wall_s > 0 else float("inf"),
            wall_s=wall_s, episode_start_state=ep[:, 4].astype(np.int64),
            episode_last_state=ep[:, 5].astype(np.int64),
        )

    @classmethod
    def empty_for_doc(cls) -> RunResult:
        """A tiny run with no episodes (for examples and tests of consumers)."""
        cfg = TabularConfig("q_learning", total_steps=1, time_limit=1)
        z = np.zeros(0)
        one = np.zeros(1)
        return cls(seed=0, config=cfg, algorithm=cfg.algorithm, q_passive=np.zeros((1, 1)),
                   q_active=None, eval_step=np.zeros(1, np.int64),
                   eval_episode=np.zeros(1, np.int64), eval_length=one, eval_return=one,
                   eval_success=one, exact_return=one, exact_length=one,
                   episode_length=np.zeros(0, np.int64), episode_return=z,
                   episode_shaped_return=z, episode_terminated=np.zeros(0, np.bool_),
                   steps_per_s=0.0, wall_s=0.0)
