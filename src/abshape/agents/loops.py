"""The loops of the generic path: the same rules, driven from Python on any Gymnasium env.

:func:`run_loop` is the one interaction loop, a generator of :class:`~abshape.core.Transition`
(DQN Zoo's shape): the loop sees raw rewards, the learner (:mod:`abshape.agents.learners`)
applies the shaping bonus inside. :func:`train_generic` adds the per-episode log
(:class:`~abshape.agents.episodes.EpisodeLog`) and periodic evaluation and returns the same
:class:`~abshape.agents.results.RunResult` as the engine (:meth:`RunResult.from_logs`). For a
:class:`~abshape.agents.learners.QLearner` on state-index observations it runs the same steps
fused into one loop (:meth:`QLearner.fused`): the same numbers, without the generator.

Beyond one env and one seed (issue 11): ``train_generic`` trains a list of seeds in worker
processes (the Python loop holds the GIL) from an :class:`EnvFactory` (or an env id), each seed
exactly as a sequential run; ``obs_index(obs, env)`` may read the env (an observation that
holds no position); evaluation may use its own env and time limit; a ``potential_factory``
builds Φ at every reset (procedurally generated layouts); and where the index reads the env,
an env family's rendering of the observation that nobody reads is skipped (its fast lane,
:mod:`abshape.agents.fast_lane`). :class:`GenericEnv` bundles these for a level of
:func:`abshape.hierarchy.train_hierarchy`.

Speed (issue 11): with the rendering skipped, the fused loop steps the unwrapped env itself
(:func:`~abshape.agents.fused_loops.fused_q_raw_loop`), reads the state with the index's own
fast reader where it offers one (``bind_reader``), resets without rendering where nothing can
read that view, and runs plain Q-learning through a one-table kernel
(:func:`abshape.agents.learners.q_one_table_step`): the same steps, bit for bit, with less of
the interpreter's work around the env's own ``step``.

**Rendering skipped.** Some env families render an observation at every step (most of a
step's cost); where the index reads the env, nothing reads it, so by default
(``skip_render=None``) each step calls the unwrapped env with its rendering switched off by
its family's fast lane (:mod:`abshape.agents.fast_lane`; the observation passed to
``obs_index`` is then None), repeating a ``TimeLimit``'s truncation. Only where nothing
else is skipped: the family's own ``step``, and wrappers that only check or leave ``step``
alone. Resets are rendered, except where the index offers its own reader of the env
(``bind_reader``: it never reads the observation) and every wrapper passes the reset
through unread (Gymnasium's order enforcer and time limit, the env checker after its
first check, wrappers with ``forwards_reset``). ``skip_render=True`` requires it,
``False`` never skips.
"""

from __future__ import annotations

import copy
import inspect
import multiprocessing as mp
import pickle
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypedDict, Unpack, overload

import gymnasium as gym
import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.ends import NO_TIME_LIMIT, truncated_py
from abshape.agents.engine import check_potential, eval_scratch, exact_greedy_value, model_arrays
from abshape.agents.episodes import EpisodeLog
from abshape.agents.fast_lane import IndexedEnv, lean_eval_env, skip_target
from abshape.agents.fused_loops import fused_q_loop, try_index
from abshape.agents.learners import (
    Learner,
    ObsIndex,
    PotentialFn,
    QLearner,
    make_learner,
    obs_index_fn,
)
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, Transition, available_cores, check_seed, derive_seed
from abshape.mdp.tabular import TabularMDP
from abshape.shaping.bonus import potential_value
from abshape.shaping.failures import failure_indices

__all__ = ["EnvFactory", "GenericEnv", "RunOptions", "SeedsOptions", "run_loop", "train_generic",
           "train_generic_seeds"]

EnvIndex = Callable[[Any, Any], int]
"""``obs_index(obs, env) -> state index``: an index that reads the env (its unwrapped state)."""

PotentialFactory = Callable[[Any], "np.ndarray | Sequence[float] | Callable[[int], float]"]
"""``potential_factory(env) -> Φ``, called after every reset of the training env: Φ over the
state indices (an array) or a callable of the state index."""


def run_loop(env: gym.Env[Any, Any], learner: Learner, total_steps: int, seed: int,
             time_limit: int | None = None) -> Iterator[Transition]:
    """The interaction loop: act, step, update, yield, for ``total_steps`` steps.

    The first episode starts with ``env.reset(seed=seed)``, later ones continue the env's own
    generator. An episode ends when the env terminates or truncates, or after ``time_limit``
    steps (a truncation).

    Yields:
        Each :class:`~abshape.core.Transition` (raw reward), after the learner learned from it.

    Example:
        >>> env = gym.make("FrozenLake-v1", is_slippery=False)
        >>> learner = make_learner(TabularConfig("q_learning", 5, 3), 16, 4, 0.9, seed=0)
        >>> [t.truncated for t in run_loop(env, learner, 3, seed=0, time_limit=1)]
        [True, True, True]
    """
    limit = time_limit if time_limit is not None else NO_TIME_LIMIT
    obs, _ = env.reset(seed=seed)
    t_ep = 0
    act = learner.act
    update = learner.update
    step = env.step
    reset = env.reset
    make = tuple.__new__  # what Transition(...) does, minus a Python-level call
    for _ in range(total_steps):
        a = act(obs, True)
        next_obs, r, terminated, truncated, _ = step(a)
        t_ep += 1
        terminated = bool(terminated)
        truncated = truncated_py(terminated, bool(truncated), t_ep, limit)
        tr: Transition = make(Transition, (obs, a, float(r), next_obs, terminated, truncated))
        update(tr)
        yield tr
        if terminated or truncated:
            obs, _ = reset()
            t_ep = 0
        else:
            obs = next_obs


def _rollouts(env: gym.Env[Any, Any], greedy: Callable[[Any], int], episodes: int,
              time_limit: int, gamma: float) -> tuple[float, float, float]:
    if episodes == 0:
        return float("nan"), float("nan"), float("nan")
    lengths = 0.0
    returns = 0.0
    successes = 0.0
    step = env.step
    reset = env.reset
    for _ in range(episodes):
        obs, _ = reset()
        g = 0.0
        disc = 1.0
        steps = 0
        terminated = False
        while steps < time_limit:
            obs, r, terminated, truncated, _ = step(greedy(obs))
            g += disc * float(r)
            disc *= gamma
            steps += 1
            if terminated or truncated:
                break
        lengths += steps
        returns += g
        successes += bool(terminated)
    return lengths / episodes, returns / episodes, successes / episodes


def _n_states(env: gym.Env[Any, Any], obs_index: Any, mdp: TabularMDP | None,
              n_states: int | None) -> int:
    if n_states is not None:
        return int(n_states)
    if mdp is not None:
        return mdp.n_states
    space = env.observation_space
    if isinstance(space, gym.spaces.Discrete):
        if obs_index is not None:
            raise AbshapeError("with obs_index, give n_states (or mdp) too")
        return int(space.n)
    raise AbshapeError(
        f"the observation space is {space}, not Discrete; pass obs_index (observation to state "
        "index) and n_states (or mdp)"
    )


@dataclass(frozen=True)
class EnvFactory:
    """A picklable recipe for a Gymnasium env: ``gym.make(env, **kwargs)`` or ``env(**kwargs)``.

    What :func:`train_generic` needs to train seeds in worker processes: each seed gets a fresh
    env from it, so a seed's run is the same in any process.

    Attributes:
        env: a registered env id, or a callable returning an env (a module-level function or a
            class, so that it pickles).
        kwargs: its keyword arguments.

    Example:
        >>> EnvFactory("FrozenLake-v1", {"is_slippery": False}).make().observation_space
        Discrete(16)
    """

    env: str | Callable[..., gym.Env[Any, Any]]
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.env, str) or callable(self.env)):
            raise AbshapeError(f"EnvFactory needs an env id or a callable, got "
                               f"{type(self.env).__name__}")
        if not isinstance(self.kwargs, Mapping) or not all(isinstance(k, str)
                                                           for k in self.kwargs):
            raise AbshapeError("EnvFactory kwargs must be a mapping of keyword names to values")
        object.__setattr__(self, "kwargs", dict(self.kwargs))

    def make(self) -> gym.Env[Any, Any]:
        """A fresh env.

        Raises:
            AbshapeError: if the id is unknown or the callable does not return a Gymnasium env.
        """
        if isinstance(self.env, str):
            try:
                env = gym.make(self.env, **self.kwargs)
            except gym.error.Error as err:
                raise AbshapeError(f"cannot make {self.env!r}: {err}") from err
            except Exception as err:  # the env's own checks (assert, KeyError, ...): one line
                raise AbshapeError(f"cannot make {self.env!r} with {self.kwargs!r}: "
                                   f"{type(err).__name__}: {err}") from err
        else:
            env = self.env(**self.kwargs)
        if not isinstance(env, gym.Env):
            raise AbshapeError(f"EnvFactory({self.env!r}) returned a {type(env).__name__}, not a "
                               "Gymnasium env")
        return env


EnvArg = gym.Env[Any, Any] | str | EnvFactory


def _factory(env: str | EnvFactory) -> EnvFactory:
    return env if isinstance(env, EnvFactory) else EnvFactory(env)


@dataclass(frozen=True)
class GenericEnv:
    """A Gymnasium env as a level of :func:`abshape.hierarchy.train_hierarchy`: the generic path.

    The arguments of :func:`train_generic` beyond the learner, the seeds and the potential (which
    the hierarchy computes from the level above); see there.

    Attributes:
        env: the training env, an id or an :class:`EnvFactory` (one fresh env per seed).
        n_states: number of state indices (default: the level's model's, else the Discrete
            space's).
        obs_index: observation to state index, ``obs_index(obs)`` or ``obs_index(obs, env)``.
        obs_index_sees_env: whether ``obs_index`` takes the env (None: from its signature).
        gamma: the learner's discount (default: the level's model's).
        eval_env: the evaluation env (default: a copy of each seed's training env).
        eval_time_limit: the evaluation rollouts' time limit (default: the config's).
        skip_render: skip the env's rendering of its observation (None: where safe; see
            :func:`train_generic`).
    """

    env: str | EnvFactory
    n_states: int | None = None
    obs_index: ObsIndex | EnvIndex | None = None
    obs_index_sees_env: bool | None = None
    gamma: float | None = None
    eval_env: str | EnvFactory | None = None
    eval_time_limit: int | None = None
    skip_render: bool | None = None

    def check(self, config: TabularConfig, mdp: TabularMDP | None = None) -> None:
        """Every check of a run on a probe env (made here), before any training.

        Raises:
            AbshapeError: what :func:`train_generic` would raise for these arguments.
        """
        assert isinstance(self.env, EnvFactory)
        opts = _Options(self.obs_index, mdp, self.gamma, self.n_states if mdp is None else None,
                        None, self.obs_index_sees_env, self.eval_env, self.eval_time_limit,
                        self.skip_render)
        _prepare(self.env.make(), config, None, opts)

    def __post_init__(self) -> None:
        for name in ("env", "eval_env"):
            if isinstance(getattr(self, name), gym.Env):
                raise AbshapeError(f"GenericEnv {name} must be an env id or an EnvFactory (a "
                                   "picklable recipe: each seed gets a fresh env), not an env")
        object.__setattr__(self, "env", _factory(self.env))
        if self.eval_env is not None:
            object.__setattr__(self, "eval_env", _factory(self.eval_env))
        if self.n_states is not None and (isinstance(self.n_states, bool) or int(self.n_states)
                                          != self.n_states or self.n_states < 1):
            raise AbshapeError(f"n_states is {self.n_states!r}; it must be an integer >= 1")


class RunOptions(TypedDict, total=False):
    """The keyword-only options of :func:`train_generic` (and of :func:`train_generic_seeds`).

    The one list of them (see :func:`train_generic` for each): ``potential_factory``,
    ``obs_index_sees_env``, ``eval_env``, ``eval_time_limit``, ``skip_render``,
    ``failure_states``.
    """

    potential_factory: PotentialFactory | None
    obs_index_sees_env: bool | None
    eval_env: EnvArg | None
    eval_time_limit: int | None
    skip_render: bool | None
    failure_states: Any


class SeedsOptions(RunOptions, total=False):
    """The keyword arguments of :func:`train_generic_seeds`.

    :class:`RunOptions`, and the index, model, γ and state count that :func:`train_generic`
    also takes by position.
    """

    obs_index: ObsIndex | EnvIndex | None
    mdp: TabularMDP | None
    gamma: float | None
    n_states: int | None


@dataclass(frozen=True)
class _Options:
    """The arguments of one run beyond env, config, seed and potential (picklable)."""

    obs_index: ObsIndex | EnvIndex | None
    mdp: TabularMDP | None
    gamma: float | None
    n_states: int | None
    potential_factory: PotentialFactory | None
    obs_index_sees_env: bool | None
    eval_env: EnvArg | None
    eval_time_limit: int | None
    skip_render: bool | None
    failure_states: Any = None

    @classmethod
    def of(cls, obs_index: ObsIndex | EnvIndex | None, mdp: TabularMDP | None,
           gamma: float | None, n_states: int | None, options: Mapping[str, Any]) -> _Options:
        """The options of a call: its index, model, γ and state count, then ``options``.

        Raises:
            AbshapeError: for a name that is not one of :class:`RunOptions`.
        """
        unknown = set(options) - set(RunOptions.__annotations__)
        if unknown:
            raise AbshapeError(f"unknown argument(s) of train_generic: "
                               f"{', '.join(sorted(unknown))}")
        return cls(obs_index, mdp, gamma, n_states, *(options.get(name) for name in
                                                      RunOptions.__annotations__))


def _sees_env(obs_index: Any, flag: bool | None) -> bool:
    """Whether ``obs_index`` takes ``(obs, env)``: ``flag``, else its required positionals."""
    if flag is not None:
        if not isinstance(flag, bool):
            raise AbshapeError(f"obs_index_sees_env is {flag!r}; give True, False or None")
        return flag
    if obs_index is None:
        return False
    try:
        sig = inspect.signature(obs_index)
    except (TypeError, ValueError):  # builtins such as int
        return False
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    required = [p for p in sig.parameters.values()
                if p.kind in kinds and p.default is inspect.Parameter.empty]
    if len(required) > 2:
        raise AbshapeError(f"obs_index takes {len(required)} required arguments; give "
                           "obs_index(obs) or obs_index(obs, env)")
    return len(required) == 2


class _IndexPotential:
    """Φ as a callable of the state index, indexable like the fused loop's list."""

    __slots__ = ("fn",)

    def __init__(self, fn: Callable[[int], float]) -> None:
        self.fn = fn

    def __getitem__(self, s: int) -> float:
        return potential_value(self.fn, s)


def _episode_potential(raw: Any, n_states: int) -> Any:
    """What ``potential_factory`` returned, as the fused loop's Φ (list or indexable)."""
    if callable(raw):
        return _IndexPotential(raw)
    try:
        return check_potential(raw, n_states).tolist()
    except AbshapeError as err:
        raise AbshapeError(f"potential_factory returned a bad potential: {err}") from None


def _make(env: EnvArg) -> gym.Env[Any, Any]:
    if isinstance(env, gym.Env):
        return env
    if isinstance(env, str | EnvFactory):
        return _factory(env).make()
    raise AbshapeError(f"env must be a Gymnasium env, an env id or an EnvFactory, got "
                       f"{type(env).__name__}")


PotentialArg = np.ndarray | Sequence[float] | PotentialFn | None
"""Φ as :func:`train_generic` takes it: over the state indices, a callable, or None."""


@overload
def train_generic(env: EnvArg, config: TabularConfig, seed: int, potential: PotentialArg = None,
                  obs_index: ObsIndex | EnvIndex | None = None, mdp: TabularMDP | None = None,
                  gamma: float | None = None, n_states: int | None = None, *,
                  workers: int | None = None, **options: Unpack[RunOptions]) -> RunResult: ...


@overload
def train_generic(env: EnvArg, config: TabularConfig, seed: Sequence[int],
                  potential: PotentialArg = None, obs_index: ObsIndex | EnvIndex | None = None,
                  mdp: TabularMDP | None = None, gamma: float | None = None,
                  n_states: int | None = None, *, workers: int | None = None,
                  **options: Unpack[RunOptions]) -> tuple[RunResult, ...]: ...


def train_generic(env: EnvArg, config: TabularConfig, seed: int | Sequence[int],
                  potential: PotentialArg = None, obs_index: ObsIndex | EnvIndex | None = None,
                  mdp: TabularMDP | None = None, gamma: float | None = None,
                  n_states: int | None = None, *, workers: int | None = None,
                  **options: Unpack[RunOptions]) -> RunResult | tuple[RunResult, ...]:
    """Train a learner on a Gymnasium env; the same result type as the compiled engine.

    Evaluation every ``config.eval_every`` steps (and at steps 0 and the end) runs
    ``config.eval_episodes`` greedy rollouts of at most ``eval_time_limit`` steps on
    ``eval_env`` (default: a deep copy of ``env``, so training episodes are not disturbed),
    seeded once from the run's seed, and, if ``mdp`` is given (and ``config.exact_eval``), the
    exact evaluation of the greedy policy (uniform ties) from its initial distribution; else the
    exact fields are NaN.

    **Many seeds.** With a sequence of seeds, each seed is one run, in ``workers`` processes
    (default: all cores; the Python loop holds the GIL, so threads would not help). Each run
    builds its env (and ``eval_env``) from ``env`` given as an id or an :class:`EnvFactory`, so
    it is the same run, bit for bit, as ``train_generic(factory.make(), config, s, ...)`` alone;
    the arguments must then pickle (module-level functions, not lambdas). An env *instance*
    with several seeds runs them one after another, each on a deep copy.

    **An index that reads the env.** Some observations hold no position; an
    ``obs_index(obs, env)`` with two required arguments (or ``obs_index_sees_env=True``) gets
    the env (as given) after every reset and step. The learner then observes the state
    indices, and a potential callable gets the state index.

    Args:
        env: a Gymnasium env with a Discrete observation space (or any, with ``obs_index``), an
            env id, or an :class:`EnvFactory`.
        config: the learner.
        seed: seeds the env (``reset(seed=seed)``) and the learner's streams; a sequence of
            seeds trains one run per seed.
        potential: Φ over state indices (array) or a callable of the raw observation (of the
            state index, where ``obs_index`` reads the env).
        obs_index: observation to state index, ``obs_index(obs)`` or ``obs_index(obs, env)``.
        mdp: the env's exact model, for exact evaluation (also gives γ and n_states).
        gamma: discount γ (needed when no ``mdp`` is given).
        n_states: number of state indices (default: the Discrete space's n, or the mdp's).
        potential_factory: ``potential_factory(env) -> Φ``, a new Φ after every reset of
            the training env: an array over the state indices or a callable of the state
            index (e.g. from the layout the reset made); ``q_learning`` and
            ``active_passive`` only, not with ``potential``.
        obs_index_sees_env: whether ``obs_index`` takes the env (None: from its signature).
        eval_env: the env of the greedy rollouts (an env, id or factory; default: a deep copy
            of ``env``).
        eval_time_limit: the rollouts' time limit (default: ``config.time_limit``).
        skip_render: the env's rendering skipped where the index reads the env (the module
            docstring says where and how): None where safe, True required, False never.
        failure_states: the states only failures enter (a mask or indices; None: none): a
            termination there ends in ``config.failure_end_mode``, as ``train_tabular``'s
            ``failures`` (:func:`abshape.agents.ends.failure_records`).
        workers: processes for a sequence of seeds (default: all cores, at most one per seed).

    Returns:
        The :class:`RunResult` (``episode_start_state``/``episode_last_state`` are -1 where the
        observation had no index), or a tuple of them, one per seed.

    Raises:
        AbshapeError: for a bad seed, a missing γ, a bad potential, an unsupported observation
            space, arguments that cannot go to worker processes; before any training.

    Example:
        >>> env = gym.make("FrozenLake-v1", is_slippery=False)
        >>> cfg = TabularConfig("q_learning", total_steps=2000, time_limit=30, alpha_start=0.5,
        ...                     alpha_end=0.5, eval_every=1000, eval_episodes=2)
        >>> run = train_generic(env, cfg, seed=0, gamma=0.9)
        >>> run.eval_step.tolist(), bool(np.isnan(run.exact_return).all())
        ([0, 1000, 2000], True)
        >>> runs = train_generic(EnvFactory("FrozenLake-v1", {"is_slippery": False}), cfg,
        ...                      [0, 1], gamma=0.9, workers=1)
        >>> np.array_equal(runs[0].q_passive, run.q_passive)
        True
    """
    opts = _Options.of(obs_index, mdp, gamma, n_states, options)
    if isinstance(seed, Sequence) and not isinstance(seed, str):
        return train_generic_seeds(env, config, seed, [potential] * len(seed), workers, opts)
    if workers is not None:
        _check_workers(workers)
    return _train_one(_make(env), config, seed, potential, opts)


def _check_workers(workers: Any) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise AbshapeError(f"workers is {workers!r}; give an integer >= 1")
    return int(workers)


def train_generic_seeds(env: EnvArg, config: TabularConfig, seeds: Sequence[int],
                        potentials: Sequence[PotentialArg], workers: int | None = None,
                        options: _Options | None = None, **kwargs: Unpack[SeedsOptions]
                        ) -> tuple[RunResult, ...]:
    """One :func:`train_generic` run per seed, with its own potential, in worker processes.

    What ``train_generic(env, config, seeds, ...)`` does (there, one potential for all seeds);
    :func:`abshape.hierarchy.train_hierarchy` gives each seed the values of its own run above.

    Args:
        env: an env id or :class:`EnvFactory` (an env instance runs the seeds in turn, each on
            a deep copy).
        config: the learner.
        seeds: one run per seed.
        potentials: Φ of each seed's run (same length as ``seeds``).
        workers: processes (default: all cores, at most one per seed); 1 runs in this process.
        options: internal.
        **kwargs: the keyword arguments of :func:`train_generic` (:class:`SeedsOptions`:
            ``obs_index``, ``mdp``, ``gamma``, ``n_states`` and the :class:`RunOptions`).

    Returns:
        One :class:`RunResult` per seed, in order.

    Raises:
        AbshapeError: for bad seeds or workers, any bad argument of a run (checked on a probe
            env before training), or arguments that do not pickle.
    """
    if options is None:
        rest: dict[str, Any] = dict(kwargs)
        options = _Options.of(rest.pop("obs_index", None), rest.pop("mdp", None),
                              rest.pop("gamma", None), rest.pop("n_states", None), rest)
    opts = options
    if isinstance(seeds, int | np.integer):
        raise AbshapeError(f"seeds is {seeds!r}; give a list of seeds, e.g. [{int(seeds)}]")
    seeds = tuple(check_seed(s) for s in seeds)
    if not seeds:
        raise AbshapeError("give at least one seed")
    if len(potentials) != len(seeds):
        raise AbshapeError(f"{len(potentials)} potentials for {len(seeds)} seeds")
    n = len(seeds) if workers is None else _check_workers(workers)
    n = min(n, len(seeds), available_cores() if workers is None else n)
    if isinstance(env, gym.Env):
        if workers is not None and workers > 1:
            raise AbshapeError("to train seeds in parallel processes, give the env as an id or "
                               "an EnvFactory (a picklable recipe), not an env instance")
        return tuple(_train_one(copy.deepcopy(env), config, s, p, opts)
                     for s, p in zip(seeds, potentials, strict=True))
    factory = _make_factory(env)
    # every check of a run, on a probe env, before any training
    _prepare(factory.make(), config, potentials[0], opts)
    jobs = [(factory, config, s, p, opts) for s, p in zip(seeds, potentials, strict=True)]
    if n <= 1:
        return tuple(_seed_job(job) for job in jobs)
    try:
        pickle.dumps(jobs)
    except (pickle.PicklingError, AttributeError, TypeError) as err:
        raise AbshapeError(
            f"the arguments cannot go to worker processes ({err}); use module-level functions "
            "(not lambdas or local functions) for the env factory, obs_index and potentials, or "
            "workers=1") from None
    with ProcessPoolExecutor(max_workers=n, mp_context=_mp_context()) as pool:
        return tuple(pool.map(_seed_job, jobs))


def _mp_context() -> Any:
    """Forkserver where there is one, else spawn.

    Forkserver children start clean (no inherited threads or locks); this module is preloaded
    in the server, so each child skips importing numba and gymnasium.
    """
    if "forkserver" not in mp.get_all_start_methods():  # pragma: no cover - Windows
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])  # no effect once the server runs
    return ctx


def _make_factory(env: Any) -> EnvFactory:
    if isinstance(env, str | EnvFactory):
        return _factory(env)
    raise AbshapeError(f"env must be a Gymnasium env, an env id or an EnvFactory, got "
                       f"{type(env).__name__}")


def _seed_job(job: tuple[EnvFactory, TabularConfig, int, Any, _Options]) -> RunResult:
    """One seed's run in a worker process: a fresh env from the factory."""
    factory, config, seed, potential, opts = job
    return _train_one(factory.make(), config, seed, potential, opts)


@dataclass(frozen=True)
class _Prepared:
    """The checked quantities of one run."""

    gamma: float
    n_states: int
    n_actions: int
    potential: np.ndarray | PotentialFn | None
    sees_env: bool
    index_mode: bool


def _prepare(env: gym.Env[Any, Any], config: TabularConfig, potential: Any,
             opts: _Options) -> _Prepared:
    """Every check of a run that needs no training; raises :class:`AbshapeError`."""
    if not isinstance(config, TabularConfig):
        raise AbshapeError(f"config must be a TabularConfig, got {type(config).__name__}")
    mdp, gamma, obs_index = opts.mdp, opts.gamma, opts.obs_index
    if gamma is None:
        if mdp is None:
            raise AbshapeError("train_generic needs gamma (or mdp, whose gamma is used)")
        gamma = mdp.gamma
    if not 0.0 <= gamma <= 1.0:
        raise AbshapeError(f"gamma is {gamma}; it must be in [0, 1]")
    if obs_index is not None and not callable(obs_index):
        raise AbshapeError("obs_index must be a callable from an observation to a state index")
    sees_env = _sees_env(obs_index, opts.obs_index_sees_env)
    if sees_env and obs_index is None:
        raise AbshapeError("obs_index_sees_env=True needs an obs_index(obs, env)")
    S = _n_states(env, obs_index, mdp, opts.n_states)
    obs_space = env.observation_space
    if (obs_index is None and isinstance(obs_space, gym.spaces.Discrete)
            and int(obs_space.start) + int(obs_space.n) > S):
        raise AbshapeError(f"the env observes {obs_space}, more than the {S} state indices; "
                           "give n_states (or an mdp) that covers them, or an obs_index")
    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete):
        raise AbshapeError(f"the action space is {space}; tabular learners need Discrete")
    A = int(space.n)
    if mdp is not None and (mdp.n_states, mdp.n_actions) != (S, A):
        raise AbshapeError(
            f"mdp has {mdp.n_states} states and {mdp.n_actions} actions, the env "
            f"{S} and {A}"
        )
    pf = opts.potential_factory
    if pf is not None:
        if not callable(pf):
            raise AbshapeError("potential_factory must be a callable of the env returning Φ")
        if potential is not None:
            raise AbshapeError("give potential or potential_factory, not both")
        from abshape.agents.registry import learner_spec

        if not learner_spec(config.algorithm).takes_potential or learner_spec(
                config.algorithm).generic != "abshape.agents.learners:QLearner":
            raise AbshapeError(f"{config.algorithm} does not use a potential; drop "
                               "potential_factory")
    if opts.eval_time_limit is not None and (
            isinstance(opts.eval_time_limit, bool)
            or not isinstance(opts.eval_time_limit, int | np.integer)
            or opts.eval_time_limit < 1):
        raise AbshapeError(f"eval_time_limit is {opts.eval_time_limit!r}; give an integer >= 1")
    if opts.eval_env is not None and not isinstance(opts.eval_env, gym.Env | str | EnvFactory):
        raise AbshapeError(f"eval_env must be a Gymnasium env, an env id or an EnvFactory, got "
                           f"{type(opts.eval_env).__name__}")
    if opts.failure_states is not None:
        failure_indices(opts.failure_states, S)  # a refusal (bad mask or index), before work
    index_mode = sees_env or (pf is not None and obs_index is not None)
    pot: np.ndarray | PotentialFn | None = (
        potential if potential is None or callable(potential) else check_potential(potential, S))
    skip_target(env, opts.skip_render, sees_env, "training env")  # a refusal, before work
    return _Prepared(float(gamma), S, A, pot, sees_env, index_mode)


def _env_index(obs_index: Any, sees_env: bool) -> EnvIndex:
    if sees_env:
        return obs_index
    return lambda obs, env: obs_index(obs)


def _train_one(env: gym.Env[Any, Any], config: TabularConfig, seed: int, potential: Any,
               opts: _Options) -> RunResult:
    """One run of :func:`train_generic` on the env instance ``env``."""
    seed = check_seed(seed)
    p = _prepare(env, config, potential, opts)
    S, A, gamma = p.n_states, p.n_actions, p.gamma
    T = config.time_limit
    T_eval = T if opts.eval_time_limit is None else int(opts.eval_time_limit)
    if opts.eval_env is None:
        eval_src = copy.deepcopy(env)
    elif isinstance(opts.eval_env, gym.Env):
        eval_src = copy.deepcopy(opts.eval_env)
    else:
        eval_src = _make(opts.eval_env)
    opened: list[IndexedEnv] = []
    train_env: Any = env
    learner_index: ObsIndex | None = opts.obs_index  # type: ignore[assignment]
    if p.index_mode:
        index = _env_index(opts.obs_index, p.sees_env)
        learner_index = None
        train_env = IndexedEnv(env, index, S,
                                skip_target(env, opts.skip_render, p.sees_env, "training env"))
        opened.append(train_env)
    learner = make_learner(config, S, A, gamma, seed, p.potential, learner_index,
                           opts.failure_states)
    index_fn = obs_index_fn(learner_index, S)
    eval_env: Any = lean_eval_env(eval_src, T_eval)
    if p.index_mode:
        eval_env = IndexedEnv(eval_env, index, S,
                               skip_target(eval_env, opts.skip_render, p.sees_env,
                                            "evaluation env"))
        opened.append(eval_env)
    try:
        return _run(train_env, eval_env, env, learner, index_fn, config, seed, gamma, S, A,
                    T, T_eval, opts)
    finally:
        for e in opened:
            e.close()


def _run(env: Any, eval_env: Any, user_env: gym.Env[Any, Any], learner: QLearner | Any,
         index: ObsIndex, config: TabularConfig, seed: int, gamma: float, S: int, A: int,
         T: int, T_eval: int, opts: _Options) -> RunResult:
    """The training loop with its evaluations (``env`` and ``eval_env`` ready to step)."""
    mdp = opts.mdp
    eval_env.reset(seed=derive_seed(seed, word=2))
    greedy = learner.greedy_fn()

    # one row per evaluation: step, episode, length, return, success, exact return and length
    ev: list[tuple[float, ...]] = []
    # one row per training episode: length, raw return, shaped return, terminated, start, last
    log = EpisodeLog(gamma)

    exact_model = mdp if config.exact_eval else None
    if exact_model is not None:
        # the compiled engine's exact evaluation (one definition), with its reuse of the last
        # result while the greedy policy is unchanged where it matters
        m = model_arrays(exact_model)
        m_scratch = eval_scratch(S, A, m.nxt.shape[0])

    def evaluate(step: int) -> None:
        length, ret, succ = _rollouts(eval_env, greedy, config.eval_episodes, T_eval, gamma)
        if exact_model is not None:
            er, el = exact_greedy_value(m.ptr, m.nxt, m.prob, m.rew, m.term, m.initial,
                                        exact_model.gamma,
                                        np.ascontiguousarray(learner.q_passive, np.float64), T,
                                        m_scratch)
            exact = (float(er), float(el))
        else:
            exact = (float("nan"), float("nan"))
        ev.append((step, len(log.rows), length, ret, succ, *exact))

    pf = opts.potential_factory
    new_potential = None if pf is None else (lambda: _episode_potential(pf(user_env), S))
    t0 = time.perf_counter()
    evaluate(0)
    every = config.eval_every
    fused = learner.fused() if isinstance(learner, QLearner) else None
    if new_potential is not None and fused is None:  # pragma: no cover - _prepare refuses these
        raise AbshapeError("potential_factory needs q_learning or active_passive")
    if fused is not None:
        assert isinstance(learner, QLearner)
        fused_q_loop(env, learner, fused, config.total_steps, seed, T, every, evaluate, log,
                      new_potential)
    else:
        start = -1
        next_eval = every
        loop = run_loop(env, learner, config.total_steps, seed, T)
        for step, (obs, _, r, next_obs, terminated, truncated) in enumerate(loop, start=1):
            if log.length == 0:
                start = try_index(index, obs)
            log.step(r, r + learner.last_bonus)
            if terminated or truncated:
                log.end(terminated, start, try_index(index, next_obs))
            if step == next_eval:
                evaluate(step)
                next_eval += every
    if config.total_steps % every:
        evaluate(config.total_steps)
    wall = time.perf_counter() - t0
    q_active = learner.q_active
    return RunResult.from_logs(
        seed, config, learner.q_passive.copy(), None if q_active is None else q_active.copy(),
        np.asarray(ev, np.float64), log.array(), wall)
