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
exactly as a sequential run; ``obs_index(obs, env)`` may read the env (MiniGrid's observation
holds no position); evaluation may use its own env and time limit; a ``potential_factory``
builds Φ at every reset (procedurally generated layouts); and where the index reads the env,
MiniGrid's rendering of the view that nobody reads is skipped. :class:`GenericEnv` bundles
these for a level of :func:`abshape.hierarchy.train_hierarchy`.

Speed on MiniGrid (issue 11): with the rendering skipped, the fused loop steps the unwrapped
env itself (:func:`_fused_q_raw_loop`), reads the state with the index's own fast reader where
it offers one (``bind_reader``: :meth:`abshape.envs.minigrid.MiniGridIndex.reader`), resets
without rendering where nothing can read that view, and runs plain Q-learning through a
one-table kernel (:func:`abshape.agents.learners.q_one_table_step`): the same steps, bit for
bit, with less of the interpreter's work around MiniGrid's own ``step``.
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
from typing import Any, overload

import gymnasium as gym
import numpy as np

from abshape.agents.config import TabularConfig
from abshape.agents.engine import check_potential, eval_scratch, exact_greedy_value, model_arrays
from abshape.agents.episodes import EpisodeLog
from abshape.agents.learners import (
    FusedQ,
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

__all__ = ["EnvFactory", "GenericEnv", "run_loop", "train_generic", "train_generic_seeds"]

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
    limit = time_limit if time_limit is not None else -1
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
        truncated = (bool(truncated) or t_ep == limit) and not terminated
        tr: Transition = make(Transition, (obs, a, float(r), next_obs, terminated, truncated))
        update(tr)
        yield tr
        if terminated or truncated:
            obs, _ = reset()
            t_ep = 0
        else:
            obs = next_obs


def _lean_eval_env(env: gym.Env[Any, Any], time_limit: int) -> gym.Env[Any, Any]:
    """``env`` without the wrappers that cannot change a rollout of at most ``time_limit`` steps.

    The env checker and the order enforcer only check (the rollouts reset first), and a
    :class:`~gymnasium.wrappers.TimeLimit` of at least ``time_limit`` steps never fires before
    the rollout stops itself. Exact types only: a subclass may do more.
    """
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

    while True:
        kind = type(env)
        if kind is PassiveEnvChecker or kind is OrderEnforcing or (
                kind is TimeLimit and env._max_episode_steps >= time_limit):  # type: ignore[attr-defined]
            env = env.env  # type: ignore[attr-defined]
        else:
            return env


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
        skip_render: skip MiniGrid's rendering of the view (None: where safe; see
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


def _is_minigrid(base: Any) -> bool:
    """A MiniGrid env with MiniGrid's own ``step`` (without importing minigrid)."""
    for cls in type(base).__mro__:
        if cls.__name__ == "MiniGridEnv" and cls.__module__ == "minigrid.minigrid_env":
            return type(base).step is cls.step  # type: ignore[attr-defined]
    return False


def _step_bypass(env: gym.Env[Any, Any]) -> tuple[Any, int | None] | None:
    """``(unwrapped env, time limit)`` if stepping the unwrapped env skips nothing but checks.

    Each wrapper must leave ``step`` as it is (``gym.Wrapper.step``: e.g. MiniGrid's
    ``ReseedWrapper``, which only changes ``reset``), only check (the env checker, the order
    enforcer; training resets first), or be Gymnasium's ``TimeLimit``, whose truncation the
    caller repeats. Else None.
    """
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

    limit: int | None = None
    inner: Any = env
    while isinstance(inner, gym.Wrapper):
        kind = type(inner)
        if kind is TimeLimit:
            m = int(inner._max_episode_steps)  # type: ignore[attr-defined]
            limit = m if limit is None else min(limit, m)
        elif not (kind is OrderEnforcing or kind is PassiveEnvChecker
                  or kind.step is gym.Wrapper.step):
            return None
        inner = inner.env
    return inner, limit


def _no_obs() -> None:
    """Stands in for MiniGrid's ``gen_obs`` while its view is not read."""
    return None


def _skip_target(env: gym.Env[Any, Any], skip: bool | None, sees_env: bool,
                 what: str) -> tuple[Any, int | None] | None:
    """Where to skip the rendering: ``(unwrapped MiniGrid env, time limit)``, or None.

    Auto (``skip`` None): only where the index reads the env (so the observation is read by
    nobody: Φ callables get the state index there), on a MiniGrid env with MiniGrid's own step,
    behind wrappers that :func:`_step_bypass` may skip. ``True`` asks for it and says why not.
    """
    if skip is False:
        return None
    if skip is not None and skip is not True:
        raise AbshapeError(f"skip_render is {skip!r}; give True, False or None (where safe)")
    base = env.unwrapped
    why = None
    if not sees_env:
        why = "obs_index does not read the env, so the observation is needed"
    elif not (_is_minigrid(base) or (skip and hasattr(base, "gen_obs"))):
        why = "only MiniGrid envs (with MiniGrid's own step) can skip their rendering"
    elif "gen_obs" in vars(base):
        why = "its gen_obs is already replaced"
    found = _step_bypass(env) if why is None else None
    if why is None and found is None:
        why = ("a wrapper changes step (only TimeLimit, the env checker, the order enforcer and "
               "wrappers that leave step alone can be bypassed)")
    if why is not None:
        if skip:
            raise AbshapeError(f"skip_render=True cannot apply to the {what}: {why}; pass "
                               "skip_render=None or False")
        return None
    return found


def _bound_reader(index: EnvIndex, env: Any, n_states: int) -> Callable[[], int] | None:
    """The index's own reader of ``env`` (``index.__self__.bind_reader``), or None."""
    bind = getattr(getattr(index, "__self__", None), "bind_reader", None)
    if not callable(bind):
        return None
    fast: Callable[[], int] | None = bind(index, env, n_states)
    return fast


def _quiet_reset(env: gym.Env[Any, Any]) -> bool:
    """Whether every wrapper of ``env`` passes ``reset`` and its result through unread.

    Gymnasium's order enforcer and time limit, the env checker once it has checked its first
    reset, and wrappers that leave ``reset`` alone or declare ``forwards_reset = True`` (such
    as :class:`abshape.envs.minigrid.PinnedLayout`).
    """
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

    inner: Any = env
    while isinstance(inner, gym.Wrapper):
        kind = type(inner)
        if not (kind is OrderEnforcing or kind is TimeLimit
                or (kind is PassiveEnvChecker and inner.checked_reset)  # type: ignore[attr-defined]
                or kind.reset is gym.Wrapper.reset
                or getattr(kind, "forwards_reset", False) is True):
            return False
        inner = inner.env
    return True


def _state_reader(index: EnvIndex, env: Any, n_states: int,
                  of: Callable[[Any], int]) -> tuple[Callable[[], int], bool]:
    """``index(None, env)`` as a function of no arguments, checked: an ``int`` in range.

    An index that offers a fast reader of its env (``index.__self__.bind_reader(index, env,
    n_states)``, as :meth:`abshape.envs.minigrid.MiniGridIndex.obs_index` does: the same
    values, in range, read from the env alone) gives that; else the index is called and its
    value checked (``of``: the conversion and the error).

    Returns:
        The reader, and whether it is the index's own (which never reads an observation).
    """
    fast = _bound_reader(index, env, n_states)
    if fast is not None:
        return fast, True

    def read() -> int:
        s = index(None, env)
        if s.__class__ is not int or not 0 <= s < n_states:
            s = of(None)
        return s
    return read, False


class _IndexedEnv:
    """An env whose observations are state indices: ``index(obs, env)`` after reset and step.

    With ``skip`` (``(unwrapped MiniGrid env, time limit)``) each step calls the unwrapped env
    with its ``gen_obs`` switched off (``obs`` is then None), reads the state with a reader
    (:func:`_state_reader`: the index's own, or the index called and checked) and repeats the
    TimeLimit's truncation; resets go through the wrappers, rendered unless nothing can read
    the view (:meth:`reset`). :meth:`raw_parts` hands the step to a loop that does it itself.
    :meth:`close` switches the rendering back on.
    """

    def __init__(self, env: gym.Env[Any, Any], index: EnvIndex, n_states: int,
                 skip: tuple[Any, int | None] | None) -> None:
        self.env = env
        self._index = index
        self._n = n_states
        self._t = 0
        self._base: Any = None
        self._limit = -1
        self._read: Callable[[], int] | None = None
        self._read_ignores_obs = False
        if skip is not None:
            self._base, limit = skip
            self._limit = -1 if limit is None else limit
            self._base.gen_obs = _no_obs
            self._read, self._read_ignores_obs = _state_reader(index, env, n_states, self._of)
            step = self._step_skipped if limit is not None else self._unlimited_step()
            self.step = step  # type: ignore[method-assign,assignment]

    def raw_parts(self) -> tuple[Callable[[Any], Any], Callable[[], int], int | None] | None:
        """``(unwrapped step, state reader, TimeLimit's limit)`` where the rendering is skipped.

        What a loop needs to step the MiniGrid env itself, as :meth:`step` does (the reader
        gives the state index after a step, a checked ``int``); None where steps go through
        the wrappers.
        """
        if self._base is None or self._read is None:
            return None
        return self._base.step, self._read, None if self._limit < 0 else self._limit

    def close(self) -> None:
        """Give the env its rendering back."""
        base = self._base
        if base is not None and vars(base).get("gen_obs") is _no_obs:
            del base.gen_obs
        self._base = None

    def _of(self, obs: Any) -> int:
        s = self._index(obs, self.env)
        if s.__class__ is not int:
            try:
                s = int(s)  # numpy integers
            except (TypeError, ValueError):
                raise AbshapeError(f"obs_index returned {s!r}, not a state index") from None
        if not 0 <= s < self._n:
            raise AbshapeError(f"obs_index returned {s}, out of range [0, {self._n}); "
                               "check n_states")
        return s

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Reset through the wrappers, observe the state index.

        Rendered, unless nothing can read that observation: the index is a fast reader
        (``bind_reader``: it reads the env, not the observation) and every wrapper passes the
        reset through (:func:`_quiet_reset`; e.g. the env checker after its first check).
        """
        base = self._base
        if base is not None and self._read_ignores_obs and _quiet_reset(self.env):
            obs, info = self.env.reset(seed=seed, options=options)  # view not rendered: None
        elif base is not None:
            del base.gen_obs
            try:
                obs, info = self.env.reset(seed=seed, options=options)
            finally:
                base.gen_obs = _no_obs
        else:
            obs, info = self.env.reset(seed=seed, options=options)
        self._t = 0
        return self._of(obs), info

    def step(self, action: Any) -> tuple[int, Any, bool, bool, dict[str, Any]]:
        """Step through the wrappers, observe the state index."""
        obs, r, terminated, truncated, info = self.env.step(action)
        return self._of(obs), r, terminated, truncated, info

    def _unlimited_step(self) -> Callable[[Any], tuple[int, Any, bool, bool, dict[str, Any]]]:
        """:meth:`_step_skipped` without a TimeLimit to repeat, as a closure.

        No attribute lookups: this runs at every step.
        """
        base_step, read = self._base.step, self._read
        assert read is not None

        def step(action: Any) -> tuple[int, Any, bool, bool, dict[str, Any]]:
            _, r, terminated, truncated, info = base_step(action)
            return read(), r, terminated, truncated, info
        return step

    def _step_skipped(self, action: Any) -> tuple[int, Any, bool, bool, dict[str, Any]]:
        _, r, terminated, truncated, info = self._base.step(action)
        t = self._t = self._t + 1
        if t == self._limit:
            truncated = True
        assert self._read is not None
        return self._read(), r, terminated, truncated, info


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


@overload
def train_generic(env: EnvArg, config: TabularConfig, seed: int,
                  potential: np.ndarray | Sequence[float] | PotentialFn | None = None,
                  obs_index: ObsIndex | EnvIndex | None = None, mdp: TabularMDP | None = None,
                  gamma: float | None = None, n_states: int | None = None, *,
                  potential_factory: PotentialFactory | None = None,
                  obs_index_sees_env: bool | None = None, eval_env: EnvArg | None = None,
                  eval_time_limit: int | None = None, skip_render: bool | None = None,
                  workers: int | None = None) -> RunResult: ...


@overload
def train_generic(env: EnvArg, config: TabularConfig, seed: Sequence[int],
                  potential: np.ndarray | Sequence[float] | PotentialFn | None = None,
                  obs_index: ObsIndex | EnvIndex | None = None, mdp: TabularMDP | None = None,
                  gamma: float | None = None, n_states: int | None = None, *,
                  potential_factory: PotentialFactory | None = None,
                  obs_index_sees_env: bool | None = None, eval_env: EnvArg | None = None,
                  eval_time_limit: int | None = None, skip_render: bool | None = None,
                  workers: int | None = None) -> tuple[RunResult, ...]: ...


def train_generic(env: EnvArg, config: TabularConfig, seed: int | Sequence[int],
                  potential: np.ndarray | Sequence[float] | PotentialFn | None = None,
                  obs_index: ObsIndex | EnvIndex | None = None, mdp: TabularMDP | None = None,
                  gamma: float | None = None, n_states: int | None = None, *,
                  potential_factory: PotentialFactory | None = None,
                  obs_index_sees_env: bool | None = None, eval_env: EnvArg | None = None,
                  eval_time_limit: int | None = None, skip_render: bool | None = None,
                  workers: int | None = None) -> RunResult | tuple[RunResult, ...]:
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

    **An index that reads the env.** MiniGrid's observation holds no position; an
    ``obs_index(obs, env)`` with two required arguments (or ``obs_index_sees_env=True``) gets
    the env (as given) after every reset and step. The learner then observes the state
    indices, and a potential callable gets the state index.

    **Φ per episode.** ``potential_factory(env)`` is called after every reset of the training
    env and returns Φ for that episode: an array over the state indices, or a callable of the
    state index (e.g. from the layout that this reset generated). Learners that take a
    potential only (``q_learning``, ``active_passive``); not with ``potential``.

    **Rendering skipped.** MiniGrid renders the agent's view at every step (most of a step's
    cost); where the index reads the env, nothing reads that view, so by default
    (``skip_render=None``) each step calls the unwrapped env with MiniGrid's ``gen_obs``
    switched off (the observation passed to ``obs_index`` is then None), repeating a
    ``TimeLimit``'s truncation. Only where nothing else is skipped: MiniGrid's own ``step``, and
    wrappers that only check or leave ``step`` alone. Resets are rendered, except where the
    index is an exact model's :meth:`~abshape.envs.minigrid.MiniGridIndex.obs_index` (it reads
    the env, never the observation) and every wrapper passes the reset through unread
    (Gymnasium's order enforcer and time limit, the env checker after its first check,
    :class:`~abshape.envs.minigrid.PinnedLayout`). ``skip_render=True`` requires it, ``False``
    never skips.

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
        potential_factory: ``potential_factory(env) -> Φ``, a new Φ after every reset.
        obs_index_sees_env: whether ``obs_index`` takes the env (None: from its signature).
        eval_env: the env of the greedy rollouts (an env, id or factory; default: a deep copy
            of ``env``).
        eval_time_limit: the rollouts' time limit (default: ``config.time_limit``).
        skip_render: MiniGrid's rendering skipped: None where safe, True required, False never.
        workers: processes for a sequence of seeds (default: all cores, at most one per seed).

    Returns:
        The :class:`RunResult` (``episode_start_state``/``episode_last_state`` are -1 where the
        observation had no index), or a tuple of them, one per seed.

    Raises:
        AbshapeError: for a bad seed, a missing γ, a bad potential, an unsupported
            observation space, arguments that cannot go to worker processes; before any
            training.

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
    opts = _Options(obs_index, mdp, gamma, n_states, potential_factory, obs_index_sees_env,
                    eval_env, eval_time_limit, skip_render)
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
                        potentials: Sequence[np.ndarray | Sequence[float] | PotentialFn | None],
                        workers: int | None = None, options: _Options | None = None,
                        **kwargs: Any) -> tuple[RunResult, ...]:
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
        **kwargs: the keyword arguments of :func:`train_generic` (``obs_index``, ``mdp``,
            ``gamma``, ``n_states``, ``potential_factory``, ``obs_index_sees_env``,
            ``eval_env``, ``eval_time_limit``, ``skip_render``).

    Returns:
        One :class:`RunResult` per seed, in order.

    Raises:
        AbshapeError: for bad seeds or workers, any bad argument of a run (checked on a probe
            env before training), or arguments that do not pickle.
    """
    opts = options if options is not None else _Options(
        kwargs.pop("obs_index", None), kwargs.pop("mdp", None), kwargs.pop("gamma", None),
        kwargs.pop("n_states", None), kwargs.pop("potential_factory", None),
        kwargs.pop("obs_index_sees_env", None), kwargs.pop("eval_env", None),
        kwargs.pop("eval_time_limit", None), kwargs.pop("skip_render", None))
    if kwargs:
        raise AbshapeError(f"unknown argument(s) of train_generic: {', '.join(sorted(kwargs))}")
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
    index_mode = sees_env or (pf is not None and obs_index is not None)
    pot: np.ndarray | PotentialFn | None = (
        potential if potential is None or callable(potential) else check_potential(potential, S))
    _skip_target(env, opts.skip_render, sees_env, "training env")  # a refusal, before work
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
    opened: list[_IndexedEnv] = []
    train_env: Any = env
    learner_index: ObsIndex | None = opts.obs_index  # type: ignore[assignment]
    if p.index_mode:
        index = _env_index(opts.obs_index, p.sees_env)
        learner_index = None
        train_env = _IndexedEnv(env, index, S,
                                _skip_target(env, opts.skip_render, p.sees_env, "training env"))
        opened.append(train_env)
    learner = make_learner(config, S, A, gamma, seed, p.potential, learner_index)
    index_fn = obs_index_fn(learner_index, S)
    eval_env: Any = _lean_eval_env(eval_src, T_eval)
    if p.index_mode:
        eval_env = _IndexedEnv(eval_env, index, S,
                               _skip_target(eval_env, opts.skip_render, p.sees_env,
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
        _fused_q_loop(env, learner, fused, config.total_steps, seed, T, every, evaluate, log,
                      new_potential)
    else:
        start = -1
        next_eval = every
        loop = run_loop(env, learner, config.total_steps, seed, T)
        for step, (obs, _, r, next_obs, terminated, truncated) in enumerate(loop, start=1):
            if log.length == 0:
                start = _try_index(index, obs)
            log.step(r, r + learner.last_bonus)
            if terminated or truncated:
                log.end(terminated, start, _try_index(index, next_obs))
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


def _fused_q_loop(env: gym.Env[Any, Any], learner: QLearner, parts: FusedQ, total_steps: int,
                  seed: int, time_limit: int, every: int, evaluate: Callable[[int], None],
                  log: EpisodeLog, new_potential: Callable[[], Any] | None = None) -> None:
    """:func:`run_loop` of a :class:`QLearner` on state-index observations, and the log, fused.

    The same calls in the same order as ``run_loop`` + ``QLearner.act``/``update`` (so the
    same result, bit for bit; tests/agents/test_generic_fused_loop.py), without the generator,
    the transitions and the method calls: the interpreter's per-step overhead is most of the
    generic path's time. The learner's parts come from :meth:`QLearner.fused`; the episode log
    is the slow loop's :class:`~abshape.agents.episodes.EpisodeLog`. ``new_potential`` (a
    ``potential_factory``) gives Φ anew after every reset.
    """
    raw = env.raw_parts() if isinstance(env, _IndexedEnv) else None
    if raw is not None:
        assert isinstance(env, _IndexedEnv)
        _fused_q_raw_loop(env, raw, learner, parts, total_steps, seed, time_limit, every,
                          evaluate, log, new_potential)
        return
    env_step = env.step
    reset = env.reset
    qa, qp, two, params, record, rng, potential, fast, slow, explore, schedule = parts
    e0, de, e1, n_eps = (params.epsilon_start, params.epsilon_slope, params.epsilon_end,
                         params.epsilon_steps)
    rows_append = log.rows.append
    step0 = learner.steps
    limit = time_limit
    obs, _ = reset(seed=seed)
    if new_potential is not None:
        potential = new_potential()
    a = learner.take_pending(obs)
    bonus = learner.last_bonus
    t_ep = 0
    g_raw = g_shaped = 0.0
    disc = 1.0
    gamma = log.gamma
    start = -1
    next_eval = step0 + every
    for step in range(step0, step0 + total_steps):
        if t_ep == 0:
            start = _try_index(int, obs)
        if a < 0:
            a = explore(qa, obs, schedule(e0, de, e1, step, n_eps), rng)
        next_obs, r, terminated, truncated, _ = env_step(a)
        t_ep += 1
        terminated = bool(terminated)
        truncated = (bool(truncated) or t_ep == limit) and not terminated
        r = float(r)
        kernel = (fast if obs.__class__ is int and next_obs.__class__ is int
                  and a.__class__ is int else slow)
        bonus, a = kernel(qa, qp, two, obs, a, r, next_obs, potential[obs], potential[next_obs],
                          terminated, truncated, step, record, rng)
        # EpisodeLog.step and .end written out (the calls cost 2.5% of a step): the same
        # sums, the same rows
        g_raw += disc * r
        g_shaped += disc * (r + bonus)
        disc *= gamma
        if terminated or truncated:
            rows_append((t_ep, g_raw, g_shaped, terminated, start, _try_index(int, next_obs)))
            g_raw = g_shaped = 0.0
            disc = 1.0
            t_ep = 0
            obs, _ = reset()
            if new_potential is not None:
                potential = new_potential()
        else:
            obs = next_obs
        if step + 1 == next_eval:
            evaluate(step + 1 - step0)
            next_eval += every
    learner.finish_fused(total_steps, bonus, obs, a)


def _fused_q_raw_loop(env: _IndexedEnv,
                      raw: tuple[Callable[[Any], Any], Callable[[], int], int | None],
                      learner: QLearner, parts: FusedQ, total_steps: int, seed: int,
                      time_limit: int, every: int, evaluate: Callable[[int], None],
                      log: EpisodeLog, new_potential: Callable[[], Any] | None) -> None:
    """:func:`_fused_q_loop` stepping the unwrapped MiniGrid env itself (rendering skipped).

    What ``_fused_q_loop`` does through :meth:`_IndexedEnv.step`, with that step written out:
    MiniGrid's own ``step``, then the state read from the env (``raw``: see
    :meth:`_IndexedEnv.raw_parts`), the TimeLimit's truncation repeated. The same calls in the
    same order, so the same result, bit for bit (tests/agents/test_generic_speed_paths.py),
    minus a call and a tuple per step, and minus the checks that cannot fail here: the
    states are ``int`` (the reader's and the reset's), so is every action (the kernel's, the
    explorer's), so the kernel is chosen once per episode.
    """
    base_step, read, tl_limit = raw
    # the episode is cut at the first of the config's and the TimeLimit's limits, as the two
    # checks of the wrapped loop cut it (both count the steps since the last reset)
    limit = time_limit if tl_limit is None else min(time_limit, tl_limit)
    reset = env.reset
    qa, qp, two, params, record, rng, potential, fast, slow, explore, schedule = parts
    e0, de, e1, n_eps = (params.epsilon_start, params.epsilon_slope, params.epsilon_end,
                         params.epsilon_steps)
    rows_append = log.rows.append
    step0 = learner.steps
    obs, _ = reset(seed=seed)
    if new_potential is not None:
        potential = new_potential()
    # plain Q-learning: the same step with two arguments fewer to convert (the second table,
    # the flag), where the kernel is this learner's own and the action an int
    one_table = learner.one_table_step() if qa is learner.q_active else None
    a = learner.take_pending(obs)
    kernel = fast if a.__class__ is int else slow
    one = one_table if kernel is fast else None
    bonus = learner.last_bonus
    t_ep = 0
    g_raw = g_shaped = 0.0
    disc = 1.0
    gamma = log.gamma
    start = obs
    next_eval = step0 + every
    for step in range(step0, step0 + total_steps):
        if a < 0:  # an episode's first action (the kernel draws the others)
            a = explore(qa, obs, schedule(e0, de, e1, step, n_eps), rng)
            kernel = fast if a.__class__ is int else slow
            one = one_table if kernel is fast else None
        _, r, terminated, truncated, _ = base_step(a)
        s2 = read()
        t_ep += 1
        # bool(...) of each, as the wrapped loop computes them, minus the calls
        terminated = True if terminated else False  # noqa: SIM210
        truncated = False if terminated else (True if truncated or t_ep == limit  # noqa: SIM210
                                              else False)
        r = float(r)
        if one is not None:
            bonus, a = one(qa, obs, a, r, s2, potential[obs], potential[s2], terminated, truncated,
                           step, record, rng)
        else:
            bonus, a = kernel(qa, qp, two, obs, a, r, s2, potential[obs], potential[s2], terminated,
                              truncated, step, record, rng)
        g_raw += disc * r
        g_shaped += disc * (r + bonus)
        disc *= gamma
        if terminated or truncated:
            rows_append((t_ep, g_raw, g_shaped, terminated, start, s2))
            g_raw = g_shaped = 0.0
            disc = 1.0
            t_ep = 0
            obs, _ = reset()
            start = obs
            if new_potential is not None:
                potential = new_potential()
        else:
            obs = s2
        if step + 1 == next_eval:
            evaluate(step + 1 - step0)
            next_eval += every
    env._t = t_ep
    learner.finish_fused(total_steps, bonus, obs, a)


def _try_index(index: ObsIndex, obs: Any) -> int:
    try:
        return int(index(obs))
    except (TypeError, ValueError):
        return -1
