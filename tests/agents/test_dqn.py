"""Dueling DQN: network heads, double-DQN targets, hand-written gradients, learning, resume."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from abshape.agents.dqn import (  # noqa: E402
    CorridorEnv,
    DQNAgent,
    DQNConfig,
    DuelingNetwork,
    double_q_targets,
    train_dqn,
)
from abshape.core import AbshapeError  # noqa: E402

pytestmark = pytest.mark.deep


def test_head_selection_picks_the_block_of_the_automaton_state() -> None:
    # One linear layer (hidden=()) with hand-set weights: head q's block is (V, A1, A2) = (q, q, 0)
    # plus the feature; Q = V + A - mean A.
    net = DuelingNetwork(1, 2, n_heads=3, hidden=(), dueling=True)
    with torch.no_grad():
        net.weight0.zero_()
        net.bias0.copy_(torch.tensor([0, 0, 0, 1, 1, 0, 2, 2, 0.0]).view(1, 1, 9))
        net.weight0[0, 0, 1] = 1.0  # head 0's A1 += x
    x = torch.tensor([[3.0], [3.0], [3.0]])
    q = net(x, torch.tensor([0, 1, 2]))[0].detach()
    # head 0: V=0, A=(3, 0) -> Q = (1.5, -1.5); head 1: V=1, A=(1, 0) -> (1.5, 0.5);
    # head 2: V=2, A=(2, 0) -> (3, 1)
    assert q.tolist() == [[1.5, -1.5], [1.5, 0.5], [3.0, 1.0]]
    for i, head in enumerate([0, 1, 2]):
        np.testing.assert_allclose(net.q_single(np.array([3.0], np.float32), head), q[i].numpy())


def test_double_q_target_on_a_hand_computed_batch() -> None:
    online = torch.tensor([[0.0, 1.0, 0.5], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]])
    target = torch.tensor([[5.0, 4.0, 9.0], [1.0, 7.0, 2.0], [6.0, 6.0, -1.0]])
    reward = torch.tensor([[1.0], [0.0], [2.0]])
    discount = torch.tensor([[0.9], [0.9], [0.0]])  # the third transition terminated
    y, a = double_q_targets(online, target, reward, discount)
    # online argmax: 1, 0, 2 -> target values 4, 1, -1
    assert a.flatten().tolist() == [1, 0, 2]
    np.testing.assert_allclose(y.flatten().numpy(), [1 + 0.9 * 4, 0.9 * 1, 2.0])
    y_plain, _ = double_q_targets(online, target, reward, discount, double_q=False)
    np.testing.assert_allclose(y_plain.flatten().numpy(), [1 + 0.9 * 9, 0.9 * 7, 2.0])


def _filled_agent(cfg: DQNConfig, shaped: bool, seed: int = 0) -> DQNAgent:
    agent = DQNAgent(cfg, 3, 4, n_heads=3, seed=seed, shaped=shaped)
    rng = np.random.default_rng(seed)
    for _ in range(200):
        f, f2 = rng.normal(size=3).astype(np.float32), rng.normal(size=3).astype(np.float32)
        agent.buffer.add(f, int(rng.integers(3)), int(rng.integers(4)), float(rng.normal()),
                         float(rng.normal()), f2, int(rng.integers(3)),
                         bool(rng.random() < 0.2), bool(rng.random() < 0.2))
    with torch.no_grad():  # a target net different from the online one
        for p in agent.target.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=torch.Generator().manual_seed(1)))
    return agent


@pytest.mark.parametrize(("passive", "cql", "shaped"),
                         [(False, 0.0, False), (False, 0.0, True), (True, 0.0, True),
                          (True, 0.7, True)])
def test_hand_written_gradients_match_autograd(passive: bool, cql: float, shaped: bool) -> None:
    cfg = DQNConfig(hidden=(8, 8), batch_size=16, passive=passive, passive_cql_alpha=cql,
                    huber_delta=0.5)
    agent = _filled_agent(cfg, shaped)
    rows = agent.buffer.sample(16, torch.Generator().manual_seed(3))
    manual = agent.gradients(rows)
    agent.online.zero_grad()
    agent.loss(rows).backward()
    auto = [p.grad for p in agent.online.weights()] + [p.grad for p in agent.online.biases()]
    assert len(manual) == len(auto)
    for m, a in zip(manual, auto, strict=True):
        np.testing.assert_allclose(m.reshape(a.shape).numpy(), a.numpy(), rtol=1e-4, atol=1e-6)


def test_fused_adam_matches_torch_adam() -> None:
    from abshape.agents.dqn.agent import FusedAdam
    w1 = torch.nn.Parameter(torch.randn(4, 3, generator=torch.Generator().manual_seed(0)))
    w2 = w1.detach().clone()
    ref = torch.optim.Adam([w1], lr=0.01)
    ours = FusedAdam([w2], lr=0.01)
    for i in range(5):
        g = torch.randn(4, 3, generator=torch.Generator().manual_seed(i + 1))
        w1.grad = g.clone()
        ref.step()
        ours.step([g])
    np.testing.assert_allclose(w2.numpy(), w1.detach().numpy(), rtol=1e-5, atol=1e-7)


def test_dqn_learns_the_corridor() -> None:
    torch.set_num_threads(1)
    env = CorridorEnv(length=6, time_limit=30)
    cfg = DQNConfig(total_steps=4_000, learning_starts=500, hidden=(32, 32), lr=2e-3,
                    train_freq=1, target_update_interval=100, epsilon_decay_fraction=0.5,
                    eval_every=1000, eval_episodes=3, gamma=0.9)
    run = train_dqn(env, cfg, seed=0, head_index=1)
    # The optimal greedy policy walks right: 6 steps, success every time.
    assert run.eval_success[-1] == 1.0
    assert run.eval_length[-1] == 6
    assert run.eval_step.tolist() == [0, 1000, 2000, 3000, 4000]
    assert run.episode_end_step[-1] <= 4000 and len(run.episode_end_step) > 10


def test_shaping_bonus_and_raw_reward_are_both_stored() -> None:
    # Φ = position; with the kept end mode every stored transition has
    # shaped − raw = F = γ Φ(s') − Φ(s) (Eq. 1), and the raw reward is 1 only at the goal.
    env = CorridorEnv(length=4, time_limit=10)
    cfg = DQNConfig(total_steps=60, learning_starts=1000, hidden=(4,), eval_every=0,
                    eval_episodes=1, gamma=0.5)
    saved = {}

    def sink(tensors, meta):  # type: ignore[no-untyped-def]
        saved["buffer"] = tensors["buffer"].numpy()

    run = train_dqn(env, cfg, seed=1, potential=lambda obs: float(obs[0]), head_index=1,
                    on_checkpoint=sink, stop_at=40)
    assert run.shaped
    buf = saved["buffer"]
    pos, pos_next = (buf[:, 0] + 1) * 2, (buf[:, 1] + 1) * 2   # undo the [-1, 1] scaling
    shaped, raw = buf[:, 5], buf[:, 6]   # layout: s, s', head, head', a, shaped, raw, term, trunc
    np.testing.assert_allclose(shaped - raw, 0.5 * pos_next - pos, atol=1e-6)
    np.testing.assert_array_equal(raw, (pos_next == 4).astype(np.float32))
    np.testing.assert_array_equal(buf[:, 7], raw)   # terminated exactly at the goal


@pytest.mark.parametrize("hidden", ["64", 64, [64.5], [True], []])
def test_hidden_must_be_a_list_of_integers(hidden) -> None:  # type: ignore[no-untyped-def]
    # "64" used to become two layers of 6 and 4 units
    with pytest.raises(AbshapeError, match="list of integers"):
        DQNConfig(hidden=hidden)
    assert DQNConfig(hidden=np.array([8, 4])).hidden == (8, 4)


def test_bad_config_names_the_field() -> None:
    with pytest.raises(AbshapeError, match="batch_size"):
        DQNConfig(batch_size=0)
    with pytest.raises(AbshapeError, match="passive"):
        DQNConfig(evaluate="passive")
    with pytest.raises(AbshapeError, match="unknown DQNConfig keys"):
        DQNConfig.from_dict({"learning_rate": 1.0})


def test_resume_from_a_checkpoint_is_bit_identical(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from abshape.agents.dqn import load_checkpoint, save_checkpoint
    torch.set_num_threads(1)
    env = CorridorEnv(length=5, time_limit=20)
    cfg = DQNConfig(total_steps=1_500, learning_starts=200, hidden=(16,), train_freq=2,
                    target_update_interval=50, eval_every=500, eval_episodes=2, passive=True)
    full = train_dqn(env, cfg, seed=4, head_index=1)

    def sink(tensors, meta):  # type: ignore[no-untyped-def]
        save_checkpoint(tmp_path / "ckpt", tensors, meta)

    train_dqn(CorridorEnv(length=5, time_limit=20), cfg, seed=4, head_index=1,
              on_checkpoint=sink, stop_at=700)
    tensors, meta = load_checkpoint(tmp_path / "ckpt")
    assert 700 <= meta["step"] < 1_500
    resumed = train_dqn(CorridorEnv(length=5, time_limit=20), cfg, seed=4, head_index=1,
                        resume=(tensors, meta))
    for name in ("eval_step", "eval_success", "eval_return", "eval_success_passive",
                 "episode_end_step", "episode_return", "episode_shaped_return"):
        np.testing.assert_array_equal(getattr(resumed, name), getattr(full, name), err_msg=name)
    assert resumed.gradient_steps == full.gradient_steps


def test_logger_receives_training_and_evaluation_metrics() -> None:
    seen: dict[str, list[tuple[float, int]]] = {}

    def logger(tag: str, value: float, step: int) -> None:
        seen.setdefault(tag, []).append((value, step))

    cfg = DQNConfig(total_steps=400, learning_starts=100, hidden=(8,), eval_every=200,
                    eval_episodes=1, log_every=100)
    train_dqn(CorridorEnv(), cfg, seed=0, head_index=1, logger=logger)
    assert [s for _, s in seen["eval/success"]] == [0, 200, 400]
    assert [s for _, s in seen["train/loss"]] == [200, 300, 400]
    assert all(np.isfinite(v) for v, _ in seen["train/loss"])


def test_tensorboard_logger_needs_tensorboard_or_says_so(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from abshape.agents.dqn import tensorboard_logger
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        with pytest.raises(AbshapeError, match="abshape\\[tb\\]"):
            tensorboard_logger(tmp_path)
        return
    log = tensorboard_logger(tmp_path)
    log("x", 1.0, 0)
    log.writer.flush()  # type: ignore[attr-defined]
    assert any(tmp_path.iterdir())


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "high"])
def test_a_potential_that_is_not_a_finite_number_stops_training(bad) -> None:  # type: ignore[no-untyped-def]
    cfg = DQNConfig(total_steps=300, learning_starts=100, hidden=(8,), eval_every=0,
                    eval_episodes=1)
    with pytest.raises(AbshapeError, match="potential of observation"):
        train_dqn(CorridorEnv(), cfg, seed=0, potential=lambda obs: bad)
