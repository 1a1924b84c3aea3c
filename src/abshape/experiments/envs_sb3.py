"""``abshape env --learner sb3-dqn|sb3-ppo``: Stable-Baselines3 on the live env, scored exactly.

The experiments' one module that imports ``stable_baselines3`` (an import-linter contract in
pyproject.toml names it, and :mod:`abshape.agents.ppo.sb3_cnn`, MiniGrid's CNN as SB3's features
extractor; torch comes with it, its threads set through
:func:`abshape.agents.dqn.set_torch_threads`). ``--layouts``' ``sb3-ppo`` is :func:`image_ppo`
(the run itself is :mod:`abshape.experiments.envs_layouts`'). Each seed trains one agent on the
env of the run's model (:attr:`~abshape.envs.families.model.EnvModel.make_env`), shaped by
:class:`~abshape.shaping.PotentialShaping` with that seed's Φ where the run is shaped, with the
count bonus outside the shaping (r + F + b); at every evaluation point the deterministic policy
is read on every state and its success computed exactly on the success model
(:func:`abshape.experiments.env_success.policy_success`), or, on a deterministic model with one
start, by walking it (:func:`walk_success`).

What the network sees is an *observation* of :data:`SB3_OBSERVATIONS` (``--sb3-obs``): how the
live env's observations are wrapped and what the policy is asked on each state. A new
observation is one :class:`Sb3Observation` added to that table (its name is then a
``--sb3-obs`` choice). This module imports only numpy and the standard library when loaded
(the command line reads :data:`SB3_OBS`); SB3 is imported when a run starts.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from abshape.agents.ppo.ppo_config import PPOConfig
    from abshape.envs.families.model import EnvModel
    from abshape.mdp import TabularMDP


@dataclass(frozen=True)
class Sb3Observation:
    """One choice of ``--sb3-obs``: what the SB3 learners observe.

    Attributes:
        name: the choice's name.
        help: one line for ``--help`` and the docs.
        refusal: ``(model) -> str | None``: why the model cannot give this observation (the
            one-line refusal, before any work), or None where it can.
        build: ``(model) -> (wrap, states)``: ``wrap(env)`` makes the live env's observations
            this one (None: the env's own, its state index); ``states`` is what the policy is
            asked on, one row per state of the model, in state order.
    """

    name: str
    help: str
    refusal: Callable[[EnvModel], str | None]
    build: Callable[[EnvModel], tuple[Callable[[Any], Any] | None, np.ndarray]]


def _index(model: EnvModel) -> tuple[Callable[[Any], Any] | None, np.ndarray]:
    return None, np.arange(model.mdp.n_states)


def _features(model: EnvModel) -> tuple[Callable[[Any], Any] | None, np.ndarray]:
    from abshape.envs.features import IndexFeatures

    assert model.features is not None  # refused before (_no_features)
    table = model.features()
    return (lambda env: IndexFeatures(env, table)), table


def _no_features(model: EnvModel) -> str | None:
    if model.features is not None:
        return None
    return (f"--sb3-obs features: {model.env_id} has no state features (MiniGrid layouts and "
            "grids whose cells are the states have); use --sb3-obs index")


SB3_OBSERVATIONS: dict[str, Sb3Observation] = {o.name: o for o in (
    Sb3Observation("index", "the state index (Discrete, one-hot encoded by SB3: one column per "
                            "state)", lambda model: None, _index),
    Sb3Observation("features", "the model's feature row of the state (EnvModel.features: a few "
                               "one-hot blocks, e.g. 40 columns on DoorKey-8x8 against "
                               "9210, 4-7x faster there)",
                   _no_features, _features),
)}
"""The observations of the SB3 learners, by name (``--sb3-obs``)."""

SB3_OBS: tuple[str, ...] = tuple(SB3_OBSERVATIONS)
"""``--sb3-obs``: the names of :data:`SB3_OBSERVATIONS`. ``index``: the state index
(``Discrete``, which SB3 one-hot encodes: one column per state); ``features``: the model's
feature row of the state (:attr:`EnvModel.features`: a few one-hot blocks, e.g. 40 columns on
DoorKey-8x8 against 9210)."""


@dataclass(frozen=True, eq=False)
class Sb3Run:
    """What the SB3 curves need of a planned run (``abshape env``'s plan, Φ per seed).

    Attributes:
        model: the env's model (its live env, its states).
        learner: ``sb3-dqn`` or ``sb3-ppo``.
        steps: env steps per seed.
        seeds: one agent each.
        gamma: the agent's discount (and the shaping's).
        end_mode: the potential at episode ends.
        truncation_end_mode: the potential at truncations (None: ``end_mode``'s).
        observation: a name of :data:`SB3_OBSERVATIONS`.
        n_envs: envs stepped at once (a ``DummyVecEnv`` above 1).
        bonus: the count bonus (:class:`abshape.envs.exploration.ExplorationBonus`) or None.
        potentials: per seed, its Φ over the states (None: unshaped).
        points: the steps of the evaluations.
    """

    model: EnvModel
    learner: str
    steps: int
    seeds: tuple[int, ...]
    gamma: float
    end_mode: str
    truncation_end_mode: str | None
    observation: str
    n_envs: int
    bonus: Any
    potentials: Sequence[np.ndarray | None]
    points: Sequence[int]


def sb3_installed() -> bool:
    """Whether Stable-Baselines3 (and so torch) can be imported (``abshape[sb3]``)."""
    try:
        import stable_baselines3  # noqa: F401  (it needs torch)
    except ImportError:
        return False
    return True


def sb3_train_schedule(algorithm: str, n_envs: int, steps: int) -> dict[str, int]:
    """SB3's rollout and update settings for ``n_envs`` parallel envs: the same updates per step.

    PPO collects ``min(512, steps)`` (at least 8) transitions per rollout, split over the envs;
    DQN makes one gradient step per 4 transitions (``train_freq`` counts steps of all envs at
    once in SB3, so it shrinks, and ``gradient_steps`` grows, with the envs). With one env these
    are the settings the SB3 curves always had.

    Example:
        >>> sb3_train_schedule("dqn", 1, 50_000), sb3_train_schedule("dqn", 8, 50_000)
        ({'train_freq': 4, 'gradient_steps': 1}, {'train_freq': 1, 'gradient_steps': 2})
        >>> sb3_train_schedule("ppo", 1, 50_000), sb3_train_schedule("ppo", 8, 50_000)
        ({'n_steps': 512, 'batch_size': 64}, {'n_steps': 64, 'batch_size': 64})
    """
    if algorithm == "dqn":
        return {"train_freq": max(1, 4 // n_envs), "gradient_steps": max(1, n_envs // 4)}
    n_steps = max(1, max(8, min(512, steps)) // n_envs)
    return {"n_steps": n_steps, "batch_size": min(64, n_steps * n_envs)}


def silent_sb3_logger() -> Any:
    """An SB3 logger with no outputs, for ``model.set_logger`` before ``learn()``.

    Without one, every ``learn()`` configures SB3's default logger, which creates an empty
    folder ``$TMPDIR/SB3-<date>`` even with ``verbose=0`` and no TensorBoard log; this one
    writes nothing and creates nothing (tests/experiments/test_envs_sb3.py).
    """
    from stable_baselines3.common.logger import Logger

    return Logger(folder=None, output_formats=[])


def make_agent(run: Sb3Run, env: Any, seed: int) -> Any:
    """The SB3 agent of ``run`` for one seed: DQN or PPO, an MLP of 64 x 64, on the CPU."""
    from stable_baselines3 import DQN, PPO

    schedule: dict[str, Any] = dict(sb3_train_schedule(run.learner[4:], run.n_envs, run.steps))
    if run.learner == "sb3-dqn":
        agent: Any = DQN("MlpPolicy", env, gamma=run.gamma, learning_rate=1e-3,
                         buffer_size=min(50_000, run.steps), learning_starts=min(
                             1000, run.steps // 10), batch_size=64,
                         target_update_interval=500, exploration_fraction=0.5,
                         exploration_final_eps=0.05, policy_kwargs={"net_arch": [64, 64]},
                         seed=seed, device="cpu", verbose=0, **schedule)
    else:
        agent = PPO("MlpPolicy", env, gamma=run.gamma,
                    policy_kwargs={"net_arch": [64, 64]}, seed=seed, device="cpu",
                    verbose=0, **schedule)
    agent.set_logger(silent_sb3_logger())
    return agent


def _env_maker(run: Sb3Run, potential: np.ndarray | None,
               wrap: Callable[[Any], Any] | None) -> Callable[[], Any]:
    """A maker of the live env one seed trains on: shaped, bonus outside, observation last."""
    from abshape.envs.exploration import with_bonus
    from abshape.shaping import PotentialShaping

    def make() -> Any:
        env = run.model.make_env()
        if potential is not None:
            env = PotentialShaping(env, potential=potential, gamma=run.gamma,
                                   end_mode=run.end_mode,
                                   truncation_end_mode=run.truncation_end_mode)
        env = with_bonus(env, run.bonus)  # outside the shaping: r + F + b
        return env if wrap is None else wrap(env)
    return make


def steps_callback(fn: Callable[[int], None]) -> Any:
    """An SB3 callback that calls ``fn(num_timesteps)`` after every step (of all envs at once)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Steps(BaseCallback):
        def _on_step(self) -> bool:
            fn(self.num_timesteps)
            return True

    return Steps()


def _evaluations_callback(points: Sequence[int], curve: list[float], spent: list[float],
                          bar: Any, evaluate: Callable[[], float]) -> Any:
    """An SB3 callback that evaluates at each point the steps pass (``spent``: its seconds)."""

    def at(num_timesteps: int) -> None:
        # a step of n envs may pass several points: each gets the policy of now
        while len(curve) < len(points) and num_timesteps >= points[len(curve)]:
            t = time.perf_counter()
            curve.append(evaluate())
            spent[0] += time.perf_counter() - t
            bar.update(1)

    return steps_callback(at)


def sb3_curves(run: Sb3Run, success: TabularMDP) -> tuple[list[list[float]], float, float]:
    """(success curves, training seconds, evaluation seconds) of the SB3 learner, per seed."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from abshape.agents.dqn import set_torch_threads
    from abshape.core import progress_bar
    from abshape.experiments.env_success import policy_success

    T = run.model.time_limit
    S = run.model.mdp.n_states
    points = list(run.points)
    wrap, states = SB3_OBSERVATIONS[run.observation].build(run.model)
    set_torch_threads(1)
    curves: list[list[float]] = []
    train_s = 0.0
    eval_s = 0.0
    walk = deterministic_start(success)

    def evaluate(agent: Any) -> float:
        if walk is not None:  # follow the policy from the start: at most T predictions
            return walk_success(success, walk,
                                lambda s: int(agent.predict(states[s:s + 1],
                                                            deterministic=True)[0][0]), T)
        actions, _ = agent.predict(states, deterministic=True)
        return policy_success(success, np.asarray(actions, dtype=np.int64).reshape(S), T)

    for seed, potential in zip(run.seeds, run.potentials, strict=True):
        make = _env_maker(run, potential, wrap)
        env = make() if run.n_envs == 1 else DummyVecEnv([make] * run.n_envs)
        curve: list[float] = []
        spent = [0.0]
        agent = make_agent(run, env, seed)
        bar = progress_bar(len(points), f"{run.learner} seed {seed}", "eval", leave=False)
        t0 = time.perf_counter()
        curve.append(evaluate(agent))
        spent[0] = time.perf_counter() - t0
        agent.learn(total_timesteps=run.steps,
                    callback=_evaluations_callback(points, curve, spent, bar,
                                                   partial(evaluate, agent)))
        total = time.perf_counter() - t0
        while len(curve) < len(points):  # PPO collects whole rollouts: evaluate what is left
            curve.append(evaluate(agent))
        bar.close()
        curves.append(curve)
        eval_s += spent[0]
        train_s += total - spent[0]
    return curves, train_s, eval_s


def image_ppo(envs: Sequence[Any], config: PPOConfig, seed: int
              ) -> tuple[Callable[[int, Callable[[int], None]], int],
                         Callable[[np.ndarray], np.ndarray]]:
    """SB3's PPO on ``envs`` side by side (``abshape env --layouts``' ``sb3-ppo``).

    Its policy is ``CnnPolicy`` with MiniGrid's docs' CNN
    (:func:`abshape.agents.ppo.sb3_cnn.sb3_image_policy_kwargs`) on the image view, its settings
    ``config``'s (:meth:`~abshape.agents.ppo.PPOConfig.sb3_kwargs`), on the CPU.

    Returns:
        ``(learn, act)``: ``learn(total, callback)`` trains ``total`` env steps, calling
        ``callback(num_timesteps)`` after every step, and returns the steps done (whole
        rollouts); ``act(obs)`` is the greedy action of each observation of a batch.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from abshape.agents.ppo.sb3_cnn import sb3_image_policy_kwargs

    agent = PPO("CnnPolicy", DummyVecEnv([_constant(e) for e in envs]),
                policy_kwargs=sb3_image_policy_kwargs(config.features_dim), seed=seed,
                device="cpu", verbose=0, **config.sb3_kwargs())
    agent.set_logger(silent_sb3_logger())

    def learn(total: int, callback: Callable[[int], None]) -> int:
        agent.learn(total_timesteps=total, callback=steps_callback(callback))
        return int(agent.num_timesteps)

    return learn, lambda obs: agent.predict(obs, deterministic=True)[0]


def _constant(env: Any) -> Callable[[], Any]:
    """``lambda: env`` (SB3's ``DummyVecEnv`` takes env makers)."""
    return lambda: env


def deterministic_start(success: TabularMDP) -> int | None:
    """The start state of a deterministic model with one start, else None."""
    S, A = success.n_states, success.n_actions
    starts = np.flatnonzero(success.initial > 0)
    if success.next_state.size != S * A or starts.size != 1 or not np.all(success.prob == 1.0):
        return None
    return int(starts[0])


def walk_success(success: TabularMDP, start: int, act: Callable[[int], int],
                 time_limit: int) -> float:
    """:func:`~abshape.experiments.env_success.policy_success` of a deterministic policy, walked.

    From ``start``, follow ``act`` for at most ``time_limit`` steps: 1.0 on a goal transition,
    0.0 on any other termination, at the limit, or on a state seen before (the walk is then a
    loop). Only the states on the path are asked for an action.

    Example:
        A corridor 0 -> 1 -> goal; action 0 moves right, action 1 stays.

        >>> from abshape.mdp import TabularMDP
        >>> m = TabularMDP.from_transitions(3, 2, [(0, 0, 1, 1., 0., False),
        ...     (0, 1, 0, 1., 0., False), (1, 0, 2, 1., 1., True), (1, 1, 1, 1., 0., False),
        ...     (2, 0, 2, 1., 0., True), (2, 1, 2, 1., 0., True)], initial=[1, 0, 0], gamma=1.)
        >>> walk_success(m, 0, lambda s: 0, 2), walk_success(m, 0, lambda s: 0, 1), \
walk_success(m, 0, lambda s: 1, 9)
        (1.0, 0.0, 0.0)
    """
    A = success.n_actions
    s = start
    seen = {s}
    for _ in range(int(time_limit)):
        e = s * A + int(act(s))
        if success.terminated[e]:
            return 1.0 if success.reward[e] > 0 else 0.0
        s = int(success.next_state[e])
        if s in seen:
            return 0.0
        seen.add(s)
    return 0.0
