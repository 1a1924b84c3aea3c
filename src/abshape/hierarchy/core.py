"""Levels, validation and top-down training of a hierarchy.

A level is trained on its exact model by the compiled engine, or, where it has a Gymnasium env
(:class:`~abshape.agents.loops.GenericEnv`), on that env by the generic path
(:func:`~abshape.agents.loops.train_generic`, one worker process per seed); either way shaped by
the values of the level above through its mapping, with the same result records.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.ends import check_failure_states, failure_entries
from abshape.agents.engine import train_tabular
from abshape.agents.loops import GenericEnv, train_generic_seeds
from abshape.agents.memory import check_hierarchy_memory
from abshape.agents.registry import learner_spec
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, FloatArray, available_cores, check_seed
from abshape.core import derive_seed as _derive_seed
from abshape.hierarchy.checks import (
    ABSTRACT_SOLVERS,
    AbstractSolver,
    LevelCheck,
    check_run,
    exact_level,
    exact_run,
    retrain_budgets,
)
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import TabularMapping, end_edited_potential, failure_indices

PotentialSource = Literal["passive", "exact"]


@dataclass(frozen=True)
class Level:
    """One level M_k of the hierarchy.

    Attributes:
        name: a label (e.g. ``"rooms"``, ``"grid"``).
        mdp: the level's exact model; learners sample from it (a simulator would do; the model
            also gives exact evaluation). None for a level with an ``env`` and no model.
        config: the learner of this level.
        mapping: φ from this level's states to the states of the level above; None for the
            most abstract level.
        potential_source: ``"passive"`` (V of the passive table learnt above: the paper's
            method) or ``"exact"`` (V* by value iteration on the level above's model).
        failure_states: the states only failures enter, for the failure ends of envs that are
            not goal MDPs (:func:`abshape.mdp.failure_states`: holes, lava). The ends entering
            them take ``config.failure_end_mode`` (default ``"zeroed"``: the shaping never pays
            for dying in a valuable block, while goal and truncation ends keep ``end_mode``):
            on a compiled level the model's entries into them are flagged as failures
            (:func:`abshape.agents.ends.failure_entries`, read by the kernel); on an env level
            Φ is set to 0 there (:func:`abshape.shaping.zero_at_failures`, the same F) where
            the mode is zeroed. A boolean mask over the level's states (what
            :func:`abshape.mdp.failure_states` returns) or state indices; kept as the sorted
            indices.
        env: a Gymnasium env to train on instead of sampling ``mdp``: the generic path, with
            its state indices (``env.obs_index``) as this level's states; ``mdp``, if given, is
            the env's exact model (exact evaluation, γ, the state count).
        eval_mdp: the model of a compiled level's exact evaluation (``config.exact_eval``),
            None for ``mdp`` itself: :func:`~abshape.agents.engine.train_tabular`'s
            ``eval_mdp``, e.g. a success model (reward 1 on goal entries, γ 1).
    """

    name: str
    mdp: TabularMDP | None
    config: TabularConfig
    mapping: TabularMapping | None = None
    potential_source: PotentialSource = "passive"
    failure_states: tuple[int, ...] = ()
    env: GenericEnv | None = None
    eval_mdp: TabularMDP | None = None

    def __post_init__(self) -> None:
        n = (self.mdp.n_states if self.mdp is not None
             else self.env.n_states if self.env is not None else None)
        states = failure_indices(self.failure_states, None if n is None else int(n),
                                 name=f"failure_states of level {self.name!r}")
        object.__setattr__(self, "failure_states", states)

    @property
    def n_states(self) -> int:
        """The number of states of this level: its model's, else its env's ``n_states``.

        Raises:
            AbshapeError: if the level has neither.
        """
        if self.mdp is not None:
            return self.mdp.n_states
        if self.env is not None and self.env.n_states is not None:
            return int(self.env.n_states)
        raise AbshapeError(f"level {self.name!r} has no model, so its env needs n_states "
                           "(GenericEnv(..., n_states=...))")


@dataclass(frozen=True)
class HierarchyResult:
    """What :func:`train_hierarchy` returns.

    Attributes:
        levels: the levels trained, most abstract first.
        seeds: the user's seeds, one per run.
        runs: ``runs[k][i]`` is the result of level k for seed i.
        potentials: per level, the (n_seeds, S_k) potentials used, or None (top level).
        checks: per level, its runs judged against its exact model, one
            :class:`~abshape.hierarchy.checks.LevelCheck` per seed
            (:mod:`abshape.hierarchy.checks`); None for the ground and for a level without a
            model or with an env.
        abstract_solver: how the abstract levels' values were obtained.
    """

    levels: tuple[Level, ...]
    seeds: tuple[int, ...]
    runs: tuple[tuple[RunResult, ...], ...]
    potentials: tuple[FloatArray | None, ...]
    checks: tuple[tuple[LevelCheck, ...] | None, ...] = ()
    abstract_solver: str = "learn"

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
    for level in levels:
        _check_env_level(level)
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
        if phi.n_ground != level.n_states:
            raise AbshapeError(
                f"the mapping of level {level.name!r} is defined on {phi.n_ground} states, but "
                f"the level has {level.n_states}"
            )
        if phi.n_abstract != above.n_states:
            raise AbshapeError(
                f"the mapping of level {level.name!r} targets {phi.n_abstract} states, but the "
                f"level above ({above.name!r}) has {above.n_states}"
            )
        bad = [s for s in level.failure_states if not 0 <= int(s) < level.n_states]
        if bad:
            raise AbshapeError(
                f"failure_states of level {level.name!r} holds {bad[0]}, out of range "
                f"[0, {level.n_states})"
            )
        if level.failure_states and level.mdp is not None:
            check_failure_states(level.mdp, level.failure_states,
                                 f"failure_states of level {level.name!r}")
        if level.potential_source == "exact" and above.mdp is None:
            raise AbshapeError(
                f"potential_source='exact' of level {level.name!r} needs the model of the level "
                f"above ({above.name!r}), which has none; use 'passive'"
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


def _check_env_level(level: Level) -> None:
    """A level has a model or an env, and an env level's state count and γ are known."""
    if level.env is None:
        if level.mdp is None:
            raise AbshapeError(f"level {level.name!r} needs a model (mdp) or an env "
                               "(GenericEnv)")
        return
    if level.eval_mdp is not None:
        raise AbshapeError(f"level {level.name!r} trains on its env: give the model of its "
                           "exact evaluation as the level's mdp, not eval_mdp")
    if not isinstance(level.env, GenericEnv):
        raise AbshapeError(f"the env of level {level.name!r} must be a GenericEnv, got "
                           f"{type(level.env).__name__}")
    level.n_states  # noqa: B018  (raises without a state count)
    if level.mdp is None and level.env.gamma is None:
        raise AbshapeError(f"level {level.name!r} has no model, so its env needs gamma "
                           "(GenericEnv(..., gamma=...))")
    if (level.mdp is not None and level.env.n_states is not None
            and level.env.n_states != level.mdp.n_states):
        raise AbshapeError(f"the env of level {level.name!r} has n_states="
                           f"{level.env.n_states}, its model {level.mdp.n_states}")


def _train_env_level(level: Level, seeds: Sequence[int], potentials: Sequence[FloatArray | None],
                     workers: int | None) -> tuple[RunResult, ...]:
    """The runs of a level with an env: the generic path, one process per seed."""
    e = level.env
    assert e is not None
    return train_generic_seeds(
        e.env, level.config, seeds, potentials, workers, obs_index=e.obs_index, mdp=level.mdp,
        gamma=e.gamma, n_states=e.n_states if level.mdp is None else None,
        obs_index_sees_env=e.obs_index_sees_env, eval_env=e.eval_env,
        eval_time_limit=e.eval_time_limit, skip_render=e.skip_render,
        failure_states=level.failure_states or None)


def _values_above(level: Level, above: Level, tables_above: Sequence[FloatArray]) -> FloatArray:
    """Per-seed V of the level above, shape (n_seeds, S_above).

    ``tables_above``: per seed, the table the level above passes down (its passive table, or
    Q* where its check replaced it).
    """
    if level.potential_source == "exact":
        assert above.mdp is not None  # checked by validate_levels
        v = value_iteration(above.mdp).values
        return np.tile(v, (len(tables_above), 1))
    return np.stack([np.asarray(q).max(axis=1) for q in tables_above])


def level_potentials(level: Level, above: Level, tables_above: Sequence[FloatArray],
                     edit_failures: bool = True) -> FloatArray:
    """Per seed, ``level``'s Φ = V_above ∘ φ (Eq. 3), edited at its failure states.

    V_above is the level above's values (:attr:`Level.potential_source`: max over actions of
    the table it passes down, or V* of its model), φ is ``level.mapping``
    (:meth:`~abshape.shaping.TabularMapping.potential`), and Φ = 0 at ``level.failure_states``
    (:func:`~abshape.shaping.end_edited_potential`): the one composition of a level's potential,
    for the compiled levels and for callers that train a level elsewhere (``abshape env``'s
    live-env learners). Shape (n_seeds, S_level).

    ``edit_failures=False`` leaves Φ unedited: a compiled level's failure ends are told apart
    in the kernel instead (entries flagged by :func:`abshape.agents.ends.failure_entries`),
    which is how :func:`train_hierarchy` trains its model levels (:func:`_edits_failures`).
    """
    phi = level.mapping
    assert phi is not None  # checked by validate_levels
    values = _values_above(level, above, tables_above)
    pots = np.stack([phi.potential(v) for v in values])
    return end_edited_potential(pots, level.failure_states) if edit_failures else pots


def _edits_failures(level: Level) -> bool:
    """Whether ``level``'s Φ carries its zeroed failure ends (Φ = 0 there, the same F).

    Only an env level with ``failure_end_mode == "zeroed"`` (its Φ as it always was, so its
    recorded potentials stay; its learner tells the failures apart too, the same F there:
    :func:`abshape.agents.ends.failure_records`), while a model level's failure entries are
    flagged for the kernel.
    """
    return level.env is not None and level.config.failure_end_mode == "zeroed"


def _train_level(level: Level, config: TabularConfig, level_seeds: Sequence[int],
                 pots: FloatArray | None, workers: int | None) -> tuple[RunResult, ...]:
    """The runs of a level with a model, one per seed (``pots``: per-seed potentials)."""
    mdp = level.mdp
    assert mdp is not None  # checked by validate_levels
    if pots is None:
        return tuple(train_tabular(mdp, config, level_seeds, workers=workers,
                                    eval_mdp=level.eval_mdp))
    # the ends entering the failure states take config.failure_end_mode, in the kernel
    failures = failure_entries(mdp, level.failure_states) if level.failure_states else None

    def one(i: int) -> RunResult:
        return train_tabular(mdp, config, [level_seeds[i]], potential=pots[i], workers=1,
                             eval_mdp=level.eval_mdp, failures=failures)[0]

    n_threads = max(1, min(len(level_seeds), workers or available_cores()))
    with ThreadPoolExecutor(n_threads) as pool:
        return tuple(pool.map(one, range(len(level_seeds))))


def _check_level(level: Level, seeds: Sequence[int], level_seeds: Sequence[int],
                 runs: tuple[RunResult, ...], pots: FloatArray | None, solver: str,
                 workers: int | None
                 ) -> tuple[tuple[RunResult, ...], tuple[LevelCheck, ...], list[FloatArray]]:
    """Judge an abstract level's runs; under ``auto``, retrain or replace the failed ones.

    Returns the runs (retrained ones in place), the checks and, per seed, the table the level
    passes down (Q* where replaced).
    """
    mdp = level.mdp
    assert mdp is not None
    exact = exact_level(mdp, level.config.time_limit)
    if solver == "exact":
        checks = tuple(check_run(level.name, s, r, exact, mdp, "exact (not trained)")
                       for s, r in zip(seeds, runs, strict=True))
        return runs, checks, [exact.q] * len(runs)
    out = list(runs)
    checks_l = [check_run(level.name, s, r, exact, mdp) for s, r in zip(seeds, runs, strict=True)]
    if solver == "auto":
        for cfg in retrain_budgets(level.config):
            failed = [i for i, c in enumerate(checks_l) if not c.learnt]
            if not failed:
                break
            sub = None if pots is None else pots[failed]
            again = _train_level(level, cfg, [level_seeds[i] for i in failed], sub, workers)
            for i, run in zip(failed, again, strict=True):
                out[i] = run
                checks_l[i] = check_run(level.name, seeds[i], run, exact, mdp,
                                        f"retrained: {cfg.total_steps} steps")
        for i, c in enumerate(checks_l):
            if not c.learnt:
                checks_l[i] = dataclasses.replace(c, action="exact values")
    tables = [exact.q if c.replaced else r.q_passive for c, r in zip(checks_l, out, strict=True)]
    return tuple(out), tuple(checks_l), tables


def train_abstract_level(
    level: Level, seeds: Sequence[int], abstract_solver: AbstractSolver = "learn",
    workers: int | None = None, potentials: FloatArray | None = None, k: int = 0,
) -> tuple[tuple[RunResult, ...], tuple[LevelCheck, ...], list[FloatArray]]:
    """Train (or solve) an abstract level with a model, and judge it against that model.

    Level ``k`` of :func:`train_hierarchy` (its seeds are ``derive_seed(seed, k)``), alone:
    what ``abshape env`` uses to build Φ for learners outside the hierarchy (the live env,
    SB3).

    Args:
        level: an abstract level with a model (``level.mdp``).
        seeds: the hierarchy's seeds, one run each.
        abstract_solver: :func:`train_hierarchy`'s.
        workers: threads for the seeds.
        potentials: per seed, the level's own Φ (None: unshaped, the top level).
        k: the level's index in its hierarchy (0: the most abstract).

    Returns:
        (the runs, their checks, per seed the table the level passes down: Q passive, or Q*
        where the level was replaced by its exact values).
    """
    if level.mdp is None:
        raise AbshapeError(f"level {level.name!r} has no model to check it against")
    level_seeds = [derive_seed(s, k) for s in seeds]
    if abstract_solver == "exact":
        exact_q = value_iteration(level.mdp).q_values
        level_runs = tuple(exact_run(s, level.config, exact_q) for s in level_seeds)
    else:
        level_runs = _train_level(level, level.config, level_seeds, potentials, workers)
    return _check_level(level, seeds, level_seeds, level_runs, potentials, abstract_solver,
                        workers)


def train_hierarchy(
    levels: Sequence[Level],
    seeds: Sequence[int],
    workers: int | None = None,
    on_level: Callable[[int, Level], None] | None = None,
    abstract_solver: AbstractSolver = "learn",
) -> HierarchyResult:
    """Train every level top-down, each shaped by the values of the level above.

    Every abstract level with a model is checked against it after training
    (:mod:`abshape.hierarchy.checks`: learnt vs exact V(start), the greedy policy's exact
    success); ``abstract_solver`` says what is done with a level that did not learn.

    Args:
        levels: most abstract first; each but the first has a mapping to the one before it.
        seeds: one independent run per seed (at every level).
        workers: threads for the seeds (the kernels release the GIL), processes for a level
            with an env (the generic path holds it); default: all cores.
        on_level: called with (k, level) before level k is trained (progress reporting).
        abstract_solver: ``"learn"`` (the paper's method, the default: checks reported only),
            ``"auto"`` (a failed run is retrained with a larger budget, then replaced by the
            exact values) or ``"exact"`` (the abstract levels are solved by value iteration,
            not trained).

    Returns:
        The :class:`HierarchyResult`.

    Raises:
        AbshapeError: if the mappings do not chain the levels, or a config is invalid, or the
            runs of every level and seed cannot fit in memory
            (:func:`abshape.agents.memory.check_hierarchy_memory`, with the estimate).
    """
    if isinstance(seeds, int | np.integer):
        raise AbshapeError(f"seeds is {seeds!r}; give a list of seeds, e.g. [{int(seeds)}]")
    if abstract_solver not in ABSTRACT_SOLVERS:
        raise AbshapeError(f"abstract_solver is {abstract_solver!r}; use one of "
                           f"{', '.join(ABSTRACT_SOLVERS)}")
    seeds = tuple(check_seed(s) for s in seeds)
    if not seeds:
        raise AbshapeError("give at least one seed")
    validate_levels(levels)
    for level in levels:  # a probe env per env level: every refusal before any training
        if level.env is not None:
            level.env.check(level.config, level.mdp)
    # memory over every level and seed, before any training (agents.memory, a lower bound)
    check_hierarchy_memory(levels, len(seeds), workers)
    runs: list[tuple[RunResult, ...]] = []
    potentials: list[FloatArray | None] = []
    checks: list[tuple[LevelCheck, ...] | None] = []
    tables: list[FloatArray] = []  # what the level just trained passes down, per seed
    last = len(levels) - 1
    for k, level in enumerate(levels):
        if on_level is not None:
            on_level(k, level)
        level_seeds = [derive_seed(s, k) for s in seeds]
        pots = None if k == 0 else level_potentials(
            level, levels[k - 1], tables, edit_failures=_edits_failures(level))
        potentials.append(pots)
        if level.env is not None:
            runs.append(_train_env_level(level, level_seeds, [None] * len(seeds)
                                         if pots is None else list(pots), workers))
            checks.append(None)
            tables = [r.q_passive for r in runs[-1]]
            continue
        if k < last and level.mdp is not None:
            level_runs, level_checks, tables = train_abstract_level(
                level, seeds, abstract_solver, workers, pots, k)
            checks.append(level_checks)
        else:
            level_runs = _train_level(level, level.config, level_seeds, pots, workers)
            checks.append(None)
            tables = [r.q_passive for r in level_runs]
        runs.append(level_runs)
    return HierarchyResult(tuple(levels), seeds, tuple(runs), tuple(potentials), tuple(checks),
                           abstract_solver)

