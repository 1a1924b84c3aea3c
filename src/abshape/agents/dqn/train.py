"""The DQN training loop: ε-greedy collection, shaping (Eq. 1), greedy evaluation, checkpoints.

Every episode is reset with a seed derived from (run seed, episode index) and every evaluation
episode likewise, so a run is a pure function of its seed and can be resumed bit-identically from
a checkpoint taken at an episode boundary (see :func:`train_dqn`'s ``resume``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from abshape.agents.dqn.agent import DQNAgent, ObsEncoder
from abshape.agents.dqn.dqn_config import DQNConfig
from abshape.agents.dqn.results import DQNRunResult, derive_seed
from abshape.agents.episodes import EpisodeLog
from abshape.core import AbshapeError, check_seed
from abshape.shaping.bonus import EndModes, FailureTest, potential_value

Potential = Callable[[np.ndarray], float]
Logger = Callable[[str, float, int], None]
CheckpointSink = Callable[[dict[str, Any], dict[str, Any]], None]


def evaluate_greedy(agent: DQNAgent, env: gym.Env[Any, Any], encoder: ObsEncoder,
                    episodes: int, seed: int, network: int = 0,
                    max_steps: int = 100_000) -> tuple[float, float, float]:
    """(success rate, mean raw return, mean length) of greedy episodes of one network.

    The env must end episodes itself (a time limit); ``max_steps`` is only a safety net.
    """
    successes = returns = lengths = 0.0
    for ep in range(episodes):
        obs, _ = env.reset(seed=derive_seed(seed, ep))
        total, steps, terminated = 0.0, 0, False
        while steps < max_steps:
            feats, head = encoder(obs)
            obs, reward, terminated, truncated, _ = env.step(agent.act(feats, head, 0.0, network))
            total += float(reward)
            steps += 1
            if terminated or truncated:
                break
        successes += float(terminated)
        returns += total
        lengths += steps
    return successes / episodes, returns / episodes, lengths / episodes


def _n_heads_of(env: gym.Env[Any, Any], head_index: int | None) -> int:
    if head_index is None:
        return 1
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box)
    high = float(np.asarray(space.high).ravel()[head_index])
    if not np.isfinite(high):
        raise AbshapeError("the automaton-state entry of the observation has no finite upper "
                           "bound; pass n_heads")
    return round(high) + 1


def train_dqn(env: gym.Env[Any, Any], config: DQNConfig, seed: int,
              potential: Potential | None = None, eval_env: gym.Env[Any, Any] | None = None,
              head_index: int | None = None, n_heads: int | None = None,
              logger: Logger | None = None, checkpoint_every: int = 0,
              on_checkpoint: CheckpointSink | None = None,
              resume: tuple[dict[str, Any], dict[str, Any]] | None = None,
              stop_at: int | None = None,
              progress: Callable[[int], None] | None = None,
              is_failure: FailureTest | None = None) -> DQNRunResult:
    """Train Dueling DQN on ``env`` (optionally shaped by Φ, Eq. 1), evaluating greedily.

    Args:
        env: the training env (Box observation, Discrete actions; it applies its time limit).
        config: the run's settings.
        seed: the run seed.
        potential: Φ as a function of the raw observation; None trains plain Dueling DQN. The
            active network learns r + F, F = γ Φ(s') − Φ(s) (Eq. 1), with Φ(s') kept or zeroed
            at an episode end by the mode of its kind: ``config.end_mode`` at goals,
            ``config.failure_end_mode`` at failures, ``config.truncation_end_mode`` at
            truncations (:class:`abshape.shaping.EndModes`).
        eval_env: the unshaped env for greedy evaluations (default: ``env``, which is reset
            between evaluations, so prefer a separate instance).
        head_index: the observation entry holding the automaton state (None: one head).
        n_heads: number of automaton states (default: the Box's upper bound of that entry + 1).
        logger: ``logger(tag, value, step)`` for training metrics (e.g.
            :func:`abshape.agents.dqn.tensorboard_logger`).
        checkpoint_every: env steps between checkpoints (taken at the next episode end; 0: none).
        on_checkpoint: receives ``(tensors, meta)``; tensors go to ``torch.save``, meta to JSON.
        resume: a ``(tensors, meta)`` checkpoint to continue from.
        stop_at: stop (after a checkpoint) at the first episode end at or after this step,
            without the final evaluation (for splitting a run; None: run to the end).
        progress: called with the number of env steps done since the last call.
        is_failure: ``is_failure(obs, reward, info) -> bool``, asked at every termination of a
            shaped run: which ones are failures (a hole, lava; e.g.
            :func:`abshape.shaping.failure_by_reward`, or a test of an ``info`` key). None:
            none is, and every termination takes ``config.end_mode``.

    Returns:
        The run's record.

    Example:
        >>> from abshape.agents.dqn.testing import CorridorEnv
        >>> cfg = DQNConfig(total_steps=300, learning_starts=100, hidden=(16,), eval_every=0,
        ...                 eval_episodes=2)
        >>> run = train_dqn(CorridorEnv(), cfg, seed=0)
        >>> run.eval_step.tolist(), run.gradient_steps
        ([300], 50)
    """
    cfg = config
    seed = check_seed(seed)
    start_wall = time.perf_counter()
    space, n_actions = _checked_spaces(env, is_failure)
    heads = n_heads if n_heads is not None else _n_heads_of(env, head_index)
    encoder = ObsEncoder(space, head_index, cfg.normalize_obs,
                         onehot_heads=heads if cfg.head_in_input else 0)
    shaped = potential is not None
    agent = DQNAgent(cfg, encoder.n_features, n_actions, heads, seed=seed, shaped=shaped)
    parts = _RunParts(env, env if eval_env is None else eval_env, agent, encoder, cfg, seed,
                      potential, is_failure, logger, progress)
    run = DQNRunResult(seed=int(seed), config=cfg.to_dict(), shaped=shaped)
    hist, step, episode, train_time = _resumed(agent, resume)
    step, train_time = _train_loop(parts, hist, step, episode, train_time, checkpoint_every,
                                   on_checkpoint, stop_at)
    _set_histories(run, hist)
    run.gradient_steps = agent.gradient_steps
    run.steps_per_s = step / train_time if train_time > 0 else float("nan")
    run.wall_s = time.perf_counter() - start_wall
    return run


class _RunParts(NamedTuple):
    """What a DQN run is made of (fixed for the run): :func:`train_dqn`'s arguments, built."""

    env: gym.Env[Any, Any]
    eval_env: gym.Env[Any, Any]
    agent: DQNAgent
    encoder: ObsEncoder
    cfg: DQNConfig
    seed: int
    potential: Potential | None
    is_failure: FailureTest | None
    logger: Logger | None
    progress: Callable[[int], None] | None


def _resumed(agent: DQNAgent, resume: tuple[dict[str, Any], dict[str, Any]] | None
             ) -> tuple[dict[str, list[Any]], int, int, float]:
    """``(history, step, episode, train_time)`` of a fresh run, or of ``resume`` (loaded)."""
    hist: dict[str, list[Any]] = {name: [] for name in DQNRunResult._ARRAYS}
    step = episode = 0
    train_time = 0.0
    if resume is not None:
        tensors, meta = resume
        agent.load_state(tensors, meta["agent"])
        step, episode = int(meta["step"]), int(meta["episode"])
        hist = {name: list(values) for name, values in meta["history"].items()}
        train_time = float(meta["train_time"])
    return hist, step, episode, train_time


def _train_loop(parts: _RunParts, hist: dict[str, list[Any]], step: int, episode: int,
                train_time: float, checkpoint_every: int, on_checkpoint: CheckpointSink | None,
                stop_at: int | None) -> tuple[int, float]:
    """Train from ``step`` to the end (or ``stop_at``) into ``hist``: ``(step, train_time)``."""
    env, eval_env, agent, encoder, cfg, seed, potential, is_failure, logger, progress = parts
    shaped = potential is not None
    end_modes = EndModes.of(cfg.end_mode, cfg.failure_end_mode, cfg.truncation_end_mode)
    gamma = cfg.gamma
    next_eval = (step // cfg.eval_every + 1) * cfg.eval_every if cfg.eval_every else cfg.total_steps
    next_ckpt = (step // checkpoint_every + 1) * checkpoint_every if checkpoint_every else -1

    def do_eval(at: int) -> None:
        _record_eval(hist, agent, eval_env, encoder, cfg, seed, at, logger)

    if step == 0 and cfg.eval_every:
        do_eval(0)
    obs, _ = env.reset(seed=derive_seed(seed, 1, episode))
    feats, head = encoder(obs)
    potential_s = potential_value(potential, obs) if shaped else 0.0  # type: ignore[arg-type]
    # undiscounted sums (γ = 1): the generic loops' episode log
    log = EpisodeLog(1.0)
    t0 = time.perf_counter()
    reported = step
    eps_start, eps_steps = cfg.epsilon_start, cfg.epsilon_decay_steps
    eps_delta = cfg.epsilon_end - cfg.epsilon_start
    while step < cfg.total_steps:
        eps = eps_start + min(1.0, step / eps_steps) * eps_delta
        action = agent.act(feats, head, eps)
        obs, reward, terminated, truncated, info = env.step(action)
        r = float(reward)
        ended = bool(terminated or truncated)
        next_feats, next_head = encoder(obs)
        if shaped:
            potential_next = potential_value(potential, obs)  # type: ignore[arg-type]
            failure = (bool(terminated) and is_failure is not None
                       and bool(is_failure(obs, r, info)))
            shaped_r = r + end_modes.bonus(potential_s, potential_next, gamma, bool(terminated),
                                           bool(truncated), failure)
            potential_s = potential_next
        else:
            shaped_r = r
        agent.buffer.add(feats, head, action, shaped_r, r, next_feats, next_head,
                         bool(terminated), bool(truncated))
        step += 1
        log.step(r, shaped_r)
        feats, head = next_feats, next_head
        if step > cfg.learning_starts and step % cfg.train_freq == 0:
            _gradient_steps(agent, cfg, step, logger)
        if step >= next_eval and cfg.eval_every:
            train_time += time.perf_counter() - t0
            do_eval(step)
            next_eval += cfg.eval_every
            t0 = time.perf_counter()
        if ended:
            _record_episode(hist, log, bool(terminated), step, logger)
            episode += 1
            obs, _ = env.reset(seed=derive_seed(seed, 1, episode))
            feats, head = encoder(obs)
            potential_s = potential_value(potential, obs) if shaped else 0.0  # type: ignore[arg-type]
            stopping = stop_at is not None and step >= stop_at
            if on_checkpoint is not None and (stopping or (next_ckpt > 0 and step >= next_ckpt)):
                train_time += time.perf_counter() - t0
                on_checkpoint(*_snapshot(agent, cfg, seed, step, episode, train_time, hist))
                t0 = time.perf_counter()
                while next_ckpt > 0 and next_ckpt <= step:
                    next_ckpt += checkpoint_every
            if stopping:
                break
        if progress is not None and step - reported >= 1000:
            progress(step - reported)
            reported = step
    train_time += time.perf_counter() - t0
    finished = step >= cfg.total_steps
    if finished and (not cfg.eval_every or not hist["eval_step"]
                     or hist["eval_step"][-1] != step):
        do_eval(step)
    if progress is not None and step > reported:
        progress(step - reported)
    return step, train_time


def _checked_spaces(env: gym.Env[Any, Any], is_failure: FailureTest | None
                    ) -> tuple[gym.spaces.Box, int]:
    """The env's Box observation space and number of actions (refusing bad spaces)."""
    if is_failure is not None and not callable(is_failure):
        raise AbshapeError("is_failure must be a callable (obs, reward, info) -> bool")
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise AbshapeError(f"the action space is {env.action_space}; DQN needs Discrete actions")
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box):
        raise AbshapeError(f"the observation space is {space}; DQN needs a 1-D Box")
    return space, int(env.action_space.n)


def _record_eval(hist: dict[str, list[Any]], agent: DQNAgent, eval_env: gym.Env[Any, Any],
                 encoder: ObsEncoder, cfg: DQNConfig, seed: int, at: int,
                 logger: Logger | None) -> None:
    """Evaluate greedily at step ``at`` (active and/or passive network) into ``hist``."""
    index = at // cfg.eval_every if cfg.eval_every else 0
    eval_seed = derive_seed(seed, 2, index)
    nan = (float("nan"), float("nan"), float("nan"))
    active = (evaluate_greedy(agent, eval_env, encoder, cfg.eval_episodes, eval_seed, 0)
              if cfg.evaluate == "active" else nan)
    passive = (evaluate_greedy(agent, eval_env, encoder, cfg.eval_episodes, eval_seed, 1)
               if cfg.passive else nan)
    main = passive if cfg.evaluate == "passive" else active
    hist["eval_step"].append(at)
    hist["eval_success"].append(main[0])
    hist["eval_return"].append(main[1])
    hist["eval_length"].append(main[2])
    hist["eval_success_passive"].append(passive[0])
    hist["eval_return_passive"].append(passive[1])
    if logger is not None:
        logger("eval/success", main[0], at)
        logger("eval/return", main[1], at)
        if cfg.passive:
            logger("eval/success_passive", passive[0], at)


def _gradient_steps(agent: DQNAgent, cfg: DQNConfig, step: int, logger: Logger | None) -> None:
    """The ``cfg.gradient_steps`` updates of one training step (the loss logged every so often)."""
    for g in range(cfg.gradient_steps):
        log_now = logger is not None and g == 0 and step % cfg.log_every < cfg.train_freq
        agent.train_step(compute_loss=log_now)
        if log_now:
            assert logger is not None
            logger("train/loss", agent.last_loss, step)
            logger("train/epsilon", cfg.epsilon(step), step)


def _record_episode(hist: dict[str, list[Any]], log: EpisodeLog, terminated: bool, step: int,
                    logger: Logger | None) -> None:
    """Close the episode of ``log`` at ``step`` into ``hist`` (and the logger)."""
    ep_len, ep_ret, ep_shaped, ep_terminated = log.end(terminated)
    hist["episode_end_step"].append(step)
    hist["episode_length"].append(ep_len)
    hist["episode_return"].append(ep_ret)
    hist["episode_shaped_return"].append(ep_shaped)
    hist["episode_terminated"].append(ep_terminated)
    if logger is not None:
        logger("train/episode_return", ep_ret, step)


def _snapshot(agent: DQNAgent, cfg: DQNConfig, seed: int, step: int, episode: int,
              train_time: float, hist: dict[str, list[Any]]
              ) -> tuple[dict[str, Any], dict[str, Any]]:
    """A checkpoint ``(tensors, meta)`` of the run so far (``resume`` continues from it)."""
    meta = {"step": step, "episode": episode, "train_time": train_time,
            "agent": agent.state_meta(), "config": cfg.to_dict(), "seed": int(seed),
            "history": {k: [v.item() if hasattr(v, "item") else v for v in vals]
                        for k, vals in hist.items()}}
    return agent.state_tensors(), meta


def _set_histories(run: DQNRunResult, hist: dict[str, list[Any]]) -> None:
    """The run's history arrays from the lists of ``hist``, each in its dtype."""
    for name in DQNRunResult._ARRAYS:
        dtype = (np.int64 if name in ("eval_step", "episode_end_step", "episode_length")
                 else bool if name == "episode_terminated" else np.float64)
        setattr(run, name, np.asarray(hist[name], dtype=dtype))
