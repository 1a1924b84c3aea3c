"""Levels, validation and top-down training of a hierarchy."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.engine import train_tabular
from abshape.agents.registry import learner_spec
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, FloatArray, available_cores, check_seed
from abshape.core import derive_seed as _derive_seed
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import TabularMapping

PotentialSource = Literal["passive", "exact"]


@dataclass(frozen=True)
class Level:
    """One level M_k of the hierarchy.

    Attributes:
        name: a label (e.g. ``"rooms"``, ``"grid"``).
        mdp: the level's exact model; learners sample from it (a simulator would do; the model
            also gives exact evaluation).
        config: the learner of this level.
        mapping: φ from this level's states to the states of the level above; None for the
            most abstract level.
        potential_source: ``"passive"`` (V of the passive table learnt above: the paper's
            method) or ``"exact"`` (V* by value iteration on the level above's model).
        failure_states: states whose potential is set to 0, for the failure ends of envs that
            are not goal MDPs (:func:`abshape.mdp.failure_states`: holes, lava): with the
            potential kept at episode ends, a failure's end is then zeroed, so the shaping never
            pays for dying in a valuable block, while goal and truncation ends keep it.
    """

    name: str
    mdp: TabularMDP
    config: TabularConfig
    mapping: TabularMapping | None = None
    potential_source: PotentialSource = "passive"
    failure_states: tuple[int, ...] = ()


@dataclass(frozen=True)
class HierarchyResult:
    """What :func:`train_hierarchy` returns.

    Attributes:
        levels: the levels trained, most abstract first.
        seeds: the user's seeds, one per run.
        runs: ``runs[k][i]`` is the result of level k for seed i.
        potentials: per level, the (n_seeds, S_k) potentials used, or None (top level).
    """

    levels: tuple[Level, ...]
    seeds: tuple[int, ...]
    runs: tuple[tuple[RunResult, ...], ...]
    potentials: tuple[FloatArray | None, ...]

    @property
    def ground(self) -> tuple[RunResult, ...]:
        """The runs of the ground (last) level."""
        return self.runs[-1]


def derive_seed(seed: int, level: int) -> int:
    """The seed of level ``level`` for the user's ``seed``: independent streams per level.

    :func:`abshape.core.derive_seed` (the one scheme) with the level as key, 63 bits.

    Raises:
        AbshapeError: for a negative or non-integer seed or level.

    Example:
        >>> derive_seed(0, 1) == derive_seed(0, 1) != derive_seed(0, 2)
        True
    """
    return _derive_seed(seed, level, bits=63)


def validate_levels(levels: Sequence[Level]) -> None:
    """Check that the mappings chain the levels together.

    Raises:
        AbshapeError: naming the level whose mapping does not fit.
    """
    if len(levels) < 1:
        raise AbshapeError("a hierarchy needs at least one level")
    if levels[0].mapping is not None:
        raise AbshapeError(
            f"level {levels[0].name!r} is the most abstract one: it has no level above, so its "
            "mapping must be None"
        )
    for above, level in pairwise(levels):
        phi = level.mapping
        if phi is None:
            raise AbshapeError(
                f"level {level.name!r} needs a mapping to the level above ({above.name!r})"
            )
        if phi.n_ground != level.mdp.n_states:
            raise AbshapeError(
                f"the mapping of level {level.name!r} is defined on {phi.n_ground} states, but "
                f"the level has {level.mdp.n_states}"
            )
        if phi.n_abstract != above.mdp.n_states:
            raise AbshapeError(
                f"the mapping of level {level.name!r} targets {phi.n_abstract} states, but the "
                f"level above ({above.name!r}) has {above.mdp.n_states}"
            )
        bad = [s for s in level.failure_states if not 0 <= int(s) < level.mdp.n_states]
        if bad:
            raise AbshapeError(
                f"failure_states of level {level.name!r} holds {bad[0]}, out of range "
                f"[0, {level.mdp.n_states})"
            )
        if level.potential_source not in ("passive", "exact"):
            raise AbshapeError(
                f"potential_source of level {level.name!r} is {level.potential_source!r}; use "
                "'passive' or 'exact'"
            )
    # A shaped level whose learner keeps one table learns the shaped values, V - Φ (Eq. 4), not
    # V: passed down as the next potential, they pay the level below for standing still.
    for k in range(1, len(levels) - 1):
        level, below = levels[k], levels[k + 1]
        spec = learner_spec(level.config.algorithm)
        if spec.takes_potential and not spec.two_tables and below.potential_source == "passive":
            raise AbshapeError(
                f"level {level.name!r} is shaped by the level above and its values become the "
                f"potential of {below.name!r}, but {level.config.algorithm} keeps one table, "
                "which learns the shaped values V - Φ; use active_passive there (its passive "
                f"table learns V), or potential_source='exact' for {below.name!r}"
            )


def _values_above(level: Level, above: Level, runs_above: Sequence[RunResult]) -> FloatArray:
    """Per-seed V of the level above, shape (n_seeds, S_above)."""
    if level.potential_source == "exact":
        v = value_iteration(above.mdp).values
        return np.tile(v, (len(runs_above), 1))
    return np.stack([run.q_passive.max(axis=1) for run in runs_above])


def train_hierarchy(
    levels: Sequence[Level],
    seeds: Sequence[int],
    workers: int | None = None,
    on_level: Callable[[int, Level], None] | None = None,
) -> HierarchyResult:
    """Train every level top-down, each shaped by the values of the level above.

    Args:
        levels: most abstract first; each but the first has a mapping to the one before it.
        seeds: one independent run per seed (at every level).
        workers: threads for the seeds (the kernels release the GIL); default: all cores.
        on_level: called with (k, level) before level k is trained (progress reporting).

    Returns:
        The :class:`HierarchyResult`.

    Raises:
        AbshapeError: if the mappings do not chain the levels, or a config is invalid.
    """
    if isinstance(seeds, int | np.integer):
        raise AbshapeError(f"seeds is {seeds!r}; give a list of seeds, e.g. [{int(seeds)}]")
    seeds = tuple(check_seed(s) for s in seeds)
    if not seeds:
        raise AbshapeError("give at least one seed")
    validate_levels(levels)
    runs: list[tuple[RunResult, ...]] = []
    potentials: list[FloatArray | None] = []
    for k, level in enumerate(levels):
        if on_level is not None:
            on_level(k, level)
        level_seeds = [derive_seed(s, k) for s in seeds]
        if k == 0:
            potentials.append(None)
            runs.append(tuple(train_tabular(level.mdp, level.config, level_seeds,
                                            workers=workers)))
            continue
        phi = level.mapping
        assert phi is not None  # checked by validate_levels
        values = _values_above(level, levels[k - 1], runs[k - 1])
        pots = np.stack([phi.potential(v) for v in values])
        if level.failure_states:
            pots[:, list(level.failure_states)] = 0.0
        potentials.append(pots)

        def one(i: int, level: Level = level, pots: FloatArray = pots,
                level_seeds: list[int] = level_seeds) -> RunResult:
            return train_tabular(level.mdp, level.config, [level_seeds[i]],
                                 potential=pots[i], workers=1)[0]

        n_threads = max(1, min(len(seeds), workers or available_cores()))
        with ThreadPoolExecutor(n_threads) as pool:
            runs.append(tuple(pool.map(one, range(len(seeds)))))
    return HierarchyResult(tuple(levels), seeds, tuple(runs), tuple(potentials))

