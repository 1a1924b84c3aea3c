"""The lean PPO: SB3's algorithm (:mod:`abshape.agents.ppo.ppo_config`) with less work per step.

What SB3 does and this does too, step for step: rollouts of ``n_steps`` x ``n_envs`` with
actions sampled from the policy, the reward of a truncated (not terminated) step plus
``γ V(last observation)``, GAE over the rollout, then ``n_epochs`` passes in shuffled
minibatches: the clipped surrogate, the value MSE, the entropy term, Adam, the gradient norm
clip. What it leaves out is SB3's machinery around it: distribution objects, buffer classes,
callbacks, loggers, the observation preprocessing of each minibatch (done once per rollout here),
and a zero entropy term's graph (``ent_coef`` 0, SB3's default: its gradient is 0).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch.nn import functional as fn

from abshape.agents.ppo.grad_step import GradStep
from abshape.agents.ppo.network import ActorCritic
from abshape.agents.ppo.ppo_config import PPOConfig, gae
from abshape.agents.ppo.vec import VecEnvs


def _adam(params: list[torch.nn.Parameter], lr: float) -> torch.optim.Optimizer:
    try:
        return torch.optim.Adam(params, lr=lr, eps=1e-5, fused=True)
    except (RuntimeError, TypeError):  # pragma: no cover - a torch without fused CPU Adam
        return torch.optim.Adam(params, lr=lr, eps=1e-5, foreach=True)


class PPO:
    """PPO on :class:`~abshape.agents.ppo.vec.VecEnvs` (module docstring).

    Args:
        envs: the training envs.
        config: the hyperparameters (SB3's defaults).
        seed: seeds the network's initialisation, the action samples and the minibatches;
            the envs are seeded by ``envs.seed``.

    Attributes:
        num_timesteps: env steps taken (all envs).
        updates: rollouts trained on.

    Example:
        >>> import gymnasium as gym
        >>> envs = VecEnvs([gym.make("CartPole-v1") for _ in range(2)], seed=0)
        >>> agent = PPO(envs, PPOConfig(n_steps=32, batch_size=16, n_epochs=2), seed=0)
        >>> agent.learn(64).num_timesteps, agent.updates
        (64, 1)
        >>> agent.act(np.zeros((3, 4), np.float32)).shape
        (3,)
    """

    def __init__(self, envs: VecEnvs, config: PPOConfig | None = None, seed: int = 0) -> None:
        self.envs = envs
        self.config = c = config if config is not None else PPOConfig()
        self.net = ActorCritic(envs.obs_shape, envs.n_actions, c.hidden, c.features_dim, seed)
        self.params = list(self.net.parameters())
        self.optimizer = _adam(self.params, c.learning_rate)
        self._step = GradStep(self.params, self.optimizer, c.max_grad_norm)
        self.gen = torch.Generator().manual_seed(int(seed))
        self.num_timesteps = 0
        self.updates = 0
        n, T = envs.n, c.n_steps
        self._obs = np.zeros((T, n, *envs.obs_shape), dtype=envs.obs_dtype)
        self._actions = np.zeros((T, n), dtype=np.int64)
        self._rewards = np.zeros((T, n), dtype=np.float32)
        self._starts = np.zeros((T, n), dtype=np.float32)
        self._values = np.zeros((T, n), dtype=np.float32)
        self._logp = np.zeros((T, n), dtype=np.float32)
        self._last_obs: np.ndarray | None = None
        self._last_starts = np.ones(n, dtype=np.float32)

    def _tensor(self, obs: np.ndarray) -> torch.Tensor:
        return self.net.prepare(torch.from_numpy(np.ascontiguousarray(obs)))

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions for a batch of observations: the most probable (``deterministic``) or sampled."""
        with torch.inference_mode():
            logits, _ = self.net(self._tensor(obs))
            if deterministic:
                return logits.argmax(-1).numpy()
            return torch.multinomial(fn.softmax(logits, -1), 1, generator=self.gen)[:, 0].numpy()

    def _collect(self, callback: Callable[[int], None] | None) -> np.ndarray:
        c, envs = self.config, self.envs
        if self._last_obs is None:
            self._last_obs = envs.reset()
        dones = np.zeros(envs.n, dtype=np.float32)
        for t in range(c.n_steps):
            obs = self._last_obs
            with torch.inference_mode():
                logits, v = self.net(self._tensor(obs))
                logp_all = fn.log_softmax(logits, -1)
                a = torch.multinomial(logp_all.exp(), 1, generator=self.gen)
                logp = logp_all.gather(1, a)[:, 0]
            actions = a[:, 0].numpy()
            new_obs, rewards, term, trunc, last = envs.step(actions)
            self.num_timesteps += envs.n
            if last:
                idx = sorted(last)
                with torch.inference_mode():
                    lv = self.net.values(self._tensor(np.stack([last[i] for i in idx]))).numpy()
                rewards[idx] += np.float32(c.gamma) * lv
            self._obs[t] = obs
            self._actions[t] = actions
            self._rewards[t] = rewards
            self._starts[t] = self._last_starts
            self._values[t] = v.numpy()
            self._logp[t] = logp.numpy()
            dones = (term | trunc).astype(np.float32)
            self._last_obs, self._last_starts = new_obs, dones
            if callback is not None:
                callback(self.num_timesteps)
        with torch.inference_mode():
            last_v = self.net.values(self._tensor(self._last_obs)).numpy()
        adv, returns = gae(self._rewards, self._values, self._starts, last_v, dones, c.gamma,
                           c.gae_lambda)
        return np.stack([adv, returns])

    def _update(self, adv_returns: np.ndarray) -> None:
        c = self.config
        N = c.n_steps * self.envs.n
        x = self._tensor(self._obs.reshape(N, *self.envs.obs_shape))
        rows = (torch.from_numpy(self._actions.reshape(N, 1)),
                torch.from_numpy(self._logp.reshape(N)),
                torch.from_numpy(adv_returns[0].reshape(N)),
                torch.from_numpy(adv_returns[1].reshape(N)))
        for _ in range(c.n_epochs):
            perm = torch.randperm(N, generator=self.gen)
            # one gather an epoch; each minibatch is a slice (a view) of it, the same rows in
            # the same layout as indexing each minibatch apart
            x_e = x[perm]
            a_e, logp_e, adv_e, ret_e = (t[perm] for t in rows)
            for start in range(0, N, c.batch_size):
                mb = slice(start, start + c.batch_size)
                self._minibatch(x_e[mb], a_e[mb], logp_e[mb], adv_e[mb], ret_e[mb])
        self.updates += 1

    def _minibatch(self, x: torch.Tensor, actions: torch.Tensor, old_logp: torch.Tensor,
                   adv: torch.Tensor, returns: torch.Tensor) -> None:
        """One gradient step on a minibatch: SB3's PPO loss, then the clipped Adam step."""
        c = self.config
        logits, v = self.net(x)
        logp_all = fn.log_softmax(logits, -1)
        logp = logp_all.gather(1, actions)[:, 0]
        if c.normalize_advantage and len(adv) > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        ratio = torch.exp(logp - old_logp)
        policy_loss = -torch.min(adv * ratio,
                                 adv * ratio.clamp(1.0 - c.clip_range, 1.0 + c.clip_range)).mean()
        loss = policy_loss + c.vf_coef * fn.mse_loss(returns, v)
        if c.ent_coef:
            entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
            loss = loss - c.ent_coef * entropy
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self._step()

    def learn(self, total_timesteps: int, callback: Callable[[int], None] | None = None
              ) -> PPO:
        """Collect and train until ``total_timesteps`` env steps (whole rollouts, as SB3).

        ``callback(num_timesteps)`` is called after every step of the envs.
        """
        while self.num_timesteps < total_timesteps:
            self._update(self._collect(callback))
        return self
