"""The lean PPO (abshape.agents.ppo): GAE, bootstrapping at truncations, the CNN, learning."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from abshape.agents.ppo import PPOConfig, gae
from abshape.core import AbshapeError

torch = pytest.importorskip("torch")


def test_gae_by_hand() -> None:
    r = np.array([[1.0], [2.0], [3.0]], np.float32)
    v = np.full((3, 1), 0.5, np.float32)
    no_starts = np.zeros((3, 1), np.float32)
    last_v, not_done = np.array([1.0], np.float32), np.array([0.0], np.float32)
    # λ = 1: discounted returns to go, bootstrapped from V(s_3) = 1
    _, ret = gae(r, v, no_starts, last_v, not_done, 0.9, 1.0)
    assert ret[:, 0].tolist() == pytest.approx([1 + 0.9 * (2 + 0.9 * 3.9), 2 + 0.9 * 3.9, 3.9])
    # λ = 0: one-step targets r + γ V(s')
    _, ret = gae(r, v, no_starts, last_v, not_done, 0.9, 0.0)
    assert ret[:, 0].tolist() == pytest.approx([1.45, 2.45, 3.9])
    # an episode starting at t = 1 cuts the return of t = 0; a done last step cuts the bootstrap
    starts = np.array([[1.0], [1.0], [0.0]], np.float32)
    adv, ret = gae(r, v, starts, last_v, np.array([1.0], np.float32), 0.9, 1.0)
    assert ret[:, 0].tolist() == pytest.approx([1.0, 2 + 0.9 * 3, 3.0])
    assert adv[:, 0].tolist() == pytest.approx((ret[:, 0] - 0.5).tolist())


def test_gae_matches_sb3_rollout_buffer() -> None:
    """The same advantages and returns as SB3's RolloutBuffer on random data."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.buffers import RolloutBuffer

    rng = np.random.default_rng(0)
    T, n = 16, 3
    buf = RolloutBuffer(T, gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(2), "cpu",
                        gamma=0.97, gae_lambda=0.9, n_envs=n)
    rewards = rng.normal(size=(T, n)).astype(np.float32)
    values = rng.normal(size=(T, n)).astype(np.float32)
    starts = (rng.random((T, n)) < 0.2).astype(np.float32)
    for t in range(T):
        buf.add(np.zeros((n, 2), np.float32), np.zeros((n, 1)), rewards[t], starts[t],
                torch.from_numpy(values[t]), torch.zeros(n))
    last_v = rng.normal(size=n).astype(np.float32)
    dones = np.array([1.0, 0.0, 1.0], np.float32)
    buf.compute_returns_and_advantage(torch.from_numpy(last_v), dones)
    adv, ret = gae(rewards, values, starts, last_v, dones, 0.97, 0.9)
    np.testing.assert_allclose(adv, buf.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ret, buf.returns, rtol=1e-5, atol=1e-6)


class _OneStep(gym.Env[np.ndarray, int]):
    """One-step episodes: obs [x], reward = action; truncated (a time limit) or terminated."""

    def __init__(self, truncate: bool) -> None:
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.truncate = truncate
        self.x = 0.0

    def reset(self, *, seed: int | None = None, options: Any = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-1, 1))
        return np.array([self.x], np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        last = np.array([-self.x], np.float32)
        return last, float(action), not self.truncate, self.truncate, {}


@pytest.mark.parametrize("truncate", [True, False])
def test_truncation_bootstraps_from_the_last_observation(truncate: bool) -> None:
    from abshape.agents.ppo import PPO, VecEnvs

    v = VecEnvs([_OneStep(truncate), _OneStep(truncate)], seed=3)
    agent = PPO(v, PPOConfig(n_steps=4, batch_size=4, n_epochs=1, gamma=0.9), seed=0)
    agent._collect(None)
    obs = agent._obs.reshape(8, 1)
    with torch.inference_mode():
        v_last = agent.net.values(torch.from_numpy(-obs)).numpy().reshape(4, 2)
    expected = agent._actions.astype(np.float32) + (0.9 * v_last if truncate else 0.0)
    np.testing.assert_allclose(agent._rewards, expected, rtol=1e-5, atol=1e-6)
    assert agent._starts.tolist() == [[1.0, 1.0]] * 4  # every step starts an episode


def test_vec_envs_seed_rule_and_reset_on_end() -> None:
    from abshape.agents.ppo import VecEnvs

    v = VecEnvs([_OneStep(True), _OneStep(True)], seed=7)
    first = v.reset()
    fresh = [_OneStep(True).reset(seed=7 + i)[0] for i in range(2)]  # SB3's seed + i
    np.testing.assert_array_equal(first, np.stack(fresh))
    obs, r, term, trunc, last = v.step(np.array([1, 0]))
    assert r.tolist() == [1.0, 0.0] and trunc.all() and not term.any()
    np.testing.assert_array_equal(np.stack([last[0], last[1]]), -first)  # the ended episodes'
    assert not np.array_equal(obs, first)  # ... and the new episodes' first observations
    with pytest.raises(AbshapeError, match="distinct"):
        env = _OneStep(True)
        VecEnvs([env, env])


def test_ppo_learns_the_better_action() -> None:
    """Action 1 pays 1, action 0 pays 0: a few updates make 1 the greedy action everywhere."""
    from abshape.agents.ppo import PPO, VecEnvs

    v = VecEnvs([_OneStep(False) for _ in range(4)], seed=0)
    agent = PPO(v, PPOConfig(n_steps=32, batch_size=32, n_epochs=4, learning_rate=3e-3), seed=1)
    agent.learn(1024)
    grid = np.linspace(-1, 1, 21, dtype=np.float32)[:, None]
    assert agent.act(grid).tolist() == [1] * 21
    assert agent.updates == 8 and agent.num_timesteps == 1024


def test_minigrid_cnn_is_the_docs_network() -> None:
    from abshape.agents.ppo import MinigridCNN

    net = MinigridCNN(3, 7, 7, features_dim=128)
    convs = [m for m in net.cnn if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size) for c in convs] == [
        (3, 16, (2, 2)), (16, 32, (2, 2)), (32, 64, (2, 2))]
    assert net.linear[0].in_features == 64 * 4 * 4 and net.linear[0].out_features == 128


def test_sb3_extractor_runs_in_sb3_cnn_policy() -> None:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("minigrid")
    from minigrid.wrappers import ImgObsWrapper
    from stable_baselines3 import PPO as SB3PPO

    from abshape.agents.ppo.sb3_cnn import sb3_image_policy_kwargs

    env = ImgObsWrapper(gym.make("MiniGrid-Empty-5x5-v0"))
    agent = SB3PPO("CnnPolicy", env, policy_kwargs=sb3_image_policy_kwargs(), n_steps=16,
                   batch_size=16, device="cpu", seed=0)
    assert agent.policy.features_extractor.features_dim == 128
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(np.stack([obs, obs]), deterministic=True)
    assert action.shape == (2,)


def test_config_is_checked() -> None:
    with pytest.raises(AbshapeError, match="n_steps"):
        PPOConfig(n_steps=0)
    assert PPOConfig().sb3_kwargs() == {
        "learning_rate": 3e-4, "n_steps": 2048, "batch_size": 64, "n_epochs": 10,
        "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
        "vf_coef": 0.5, "max_grad_norm": 0.5, "normalize_advantage": True}


def test_defaults_are_sb3s() -> None:
    """PPOConfig's defaults are the defaults of stable_baselines3.PPO itself."""
    pytest.importorskip("stable_baselines3")
    import inspect

    from stable_baselines3 import PPO as SB3PPO

    params = inspect.signature(SB3PPO.__init__).parameters
    for name, value in PPOConfig().sb3_kwargs().items():
        assert params[name].default == value, name


class _Twins:
    """Two equal networks: ``ref`` stepped by torch (clip_grad_norm_, fused Adam.step),
    ``fast`` by GradStep."""

    def __init__(self) -> None:
        from abshape.agents.ppo import ActorCritic
        from abshape.agents.ppo.grad_step import GradStep

        self.ref, self.fast = ActorCritic((7, 7, 3), 7, seed=0), ActorCritic((7, 7, 3), 7, seed=0)
        self.p_ref = list(self.ref.parameters())
        p_fast = list(self.fast.parameters())
        self.opt_ref = torch.optim.Adam(self.p_ref, lr=1e-3, eps=1e-5, fused=True)
        self.opt_fast = torch.optim.Adam(p_fast, lr=1e-3, eps=1e-5, fused=True)
        self.step = GradStep(p_fast, self.opt_fast, max_norm=0.5)

    def train(self, obs: Any, scale: float = 1.0) -> bool:
        """One step of both on the same loss; whether their weights are equal."""
        for net in (self.ref, self.fast):
            net.zero_grad(set_to_none=True)
            logits, v = net(net.prepare(obs))
            (scale * (logits.square().sum() + v.sum())).backward()
        torch.nn.utils.clip_grad_norm_(self.p_ref, 0.5, foreach=True)
        self.opt_ref.step()
        self.step()
        return _equal_states(self.ref, self.fast)


def _equal_states(a: Any, b: Any) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_grad_step_is_clip_then_fused_adam_bit_for_bit() -> None:
    """GradStep's direct kernel calls give torch's clip_grad_norm_ + Adam.step exactly."""
    twins = _Twins()
    gen = torch.Generator().manual_seed(1)
    for i in range(6):
        x = torch.randint(0, 11, (16, 7, 7, 3), dtype=torch.uint8, generator=gen)
        assert twins.train(x, 10.0 if i % 2 else 1e-3), i  # clipped and not clipped
    assert twins.step.fast  # the steps after the first were the direct kernel calls
    s_ref, s_fast = twins.opt_ref.state_dict()["state"], twins.opt_fast.state_dict()["state"]
    assert all(torch.equal(s_ref[k][m], s_fast[k][m]) for k in s_ref for m in s_ref[k])


def test_grad_step_falls_back_to_the_optimizer() -> None:
    """Unfused Adam, or a parameter without a gradient: every step is the optimizer's own."""
    from abshape.agents.ppo.grad_step import GradStep

    net = torch.nn.Linear(3, 2)
    params = list(net.parameters())
    step = GradStep(params, torch.optim.Adam(params, lr=0.1, foreach=True), max_norm=1.0)
    for _ in range(2):
        net.zero_grad(set_to_none=True)
        net(torch.ones(1, 3)).sum().backward()
        step()
    assert not step.fast
    w0 = net.weight.detach().clone()
    net.zero_grad(set_to_none=True)
    net.weight.sum().backward()  # the bias gets no gradient
    GradStep(params, torch.optim.Adam(params, lr=0.1, fused=True), max_norm=1.0)()
    assert not torch.equal(net.weight, w0) and net.bias.grad is None


def test_grad_step_follows_a_loaded_optimizer_state() -> None:
    """After ``load_state_dict`` (new moment tensors, new groups) the steps use the new ones."""
    import copy

    twins = _Twins()
    x = torch.randint(0, 11, (8, 7, 7, 3), dtype=torch.uint8)
    for i in range(4):
        if i == 2:
            for st in twins.opt_ref.state.values():  # a state unlike the one the steps had
                st["exp_avg"].mul_(0.5)
            # a deep copy: no tensor shared with opt_ref
            twins.opt_fast.load_state_dict(copy.deepcopy(twins.opt_ref.state_dict()))
            twins.opt_fast.param_groups[0]["lr"] = twins.opt_ref.param_groups[0]["lr"] = 5e-3
        assert twins.train(x) and twins.step.fast, i


def _reference_update(agent: Any, adv_returns: np.ndarray) -> None:
    """The PPO update as first written: index each minibatch, torch's clip and Adam.step."""
    from torch.nn import functional as fn

    c = agent.config
    N = c.n_steps * agent.envs.n
    x = agent._tensor(agent._obs.reshape(N, *agent.envs.obs_shape))
    actions = torch.from_numpy(agent._actions.reshape(N, 1))
    old_logp = torch.from_numpy(agent._logp.reshape(N))
    adv_all = torch.from_numpy(adv_returns[0].reshape(N))
    ret_all = torch.from_numpy(adv_returns[1].reshape(N))
    lo, hi = 1.0 - c.clip_range, 1.0 + c.clip_range
    for _ in range(c.n_epochs):
        perm = torch.randperm(N, generator=agent.gen)
        for start in range(0, N, c.batch_size):
            idx = perm[start:start + c.batch_size]
            logits, v = agent.net(x[idx])
            logp_all = fn.log_softmax(logits, -1)
            logp = logp_all.gather(1, actions[idx])[:, 0]
            adv = adv_all[idx]
            if c.normalize_advantage and len(idx) > 1:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            ratio = torch.exp(logp - old_logp[idx])
            policy_loss = -torch.min(adv * ratio, adv * ratio.clamp(lo, hi)).mean()
            loss = policy_loss + c.vf_coef * fn.mse_loss(ret_all[idx], v)
            if c.ent_coef:
                entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
                loss = loss - c.ent_coef * entropy
            agent.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(agent.params, c.max_grad_norm, foreach=True)
            agent.optimizer.step()
    agent.updates += 1


@pytest.mark.parametrize("ent_coef", [0.0, 0.01])
def test_update_is_the_plain_update_bit_for_bit(ent_coef: float) -> None:
    """Per-epoch gathers and the direct Adam calls change no bit of the weights (image view;
    a last minibatch shorter than the others)."""
    pytest.importorskip("minigrid")
    from minigrid.wrappers import ImgObsWrapper

    from abshape.agents.ppo import PPO, VecEnvs

    def agent() -> Any:
        envs = VecEnvs([ImgObsWrapper(gym.make("MiniGrid-Empty-Random-5x5-v0"))
                        for _ in range(3)], seed=4)
        return PPO(envs, PPOConfig(n_steps=30, batch_size=16, n_epochs=3, ent_coef=ent_coef),
                   seed=2)

    ours, ref = agent(), agent()
    for _ in range(3):
        ours._update(ours._collect(None))
        _reference_update(ref, ref._collect(None))
        assert _equal_states(ours.net, ref.net)
        np.testing.assert_array_equal(ours._obs, ref._obs)  # so the rollouts agree too
    assert ours._step.fast  # the direct kernel calls were the ones compared
