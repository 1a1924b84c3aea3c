"""The Dueling DQN learner: replay buffer, observation encoder, double-DQN update (Adam, Huber).

The gradient step is written out by hand (forward, backward, fused Adam) rather than through
autograd: for a 64-unit network on a batch of 64 the cost is op dispatch, not arithmetic, and the
explicit step needs about half the ops (one forward over ``[s; s']`` serves both Q(s, ·) and the
double-DQN argmax, and the dueling aggregation is one fixed matrix). ``tests/agents/test_dqn.py``
checks these gradients against autograd on the same loss.

Networks are stacked (see :mod:`abshape.agents.dqn.network`): network 0 is the *active* one (on
shaped rewards r + F when a potential is given, Eq. 1), network 1 the optional *passive* one on
raw rewards r from the same samples (active-passive learning, SPEC §2.3, §2.5).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from abshape.agents.dqn.dqn_config import DQNConfig
from abshape.agents.dqn.network import DuelingNetwork
from abshape.core import AbshapeError


def double_q_targets(q_next_online: torch.Tensor, q_next_target: torch.Tensor,
                     reward: torch.Tensor, discount: torch.Tensor,
                     double_q: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """Double-DQN targets y = r + discount · Q_target(s', argmax_a Q_online(s', a)).

    With ``double_q=False`` the target network also picks the action (plain DQN). ``discount`` is
    γ for a bootstrapped step and 0 where the episode ended without bootstrap.

    Args:
        q_next_online: (..., N, |A|) online Q(s', ·).
        q_next_target: (..., N, |A|) target Q(s', ·).
        reward: (..., N, 1).
        discount: (..., N, 1).
        double_q: double-DQN (True) or plain max targets.

    Returns:
        (targets (..., N, 1), chosen next actions (..., N, 1)).

    Example:
        >>> online = torch.tensor([[1.0, 2.0], [5.0, 0.0]])
        >>> target = torch.tensor([[10.0, 20.0], [30.0, 40.0]])
        >>> y, a = double_q_targets(online, target, torch.tensor([[1.0], [0.0]]),
        ...                         torch.tensor([[0.5], [0.5]]))
        >>> y.flatten().tolist(), a.flatten().tolist()
        ([11.0, 15.0], [1, 0])
    """
    picker = q_next_online if double_q else q_next_target
    a_star = picker.argmax(-1, keepdim=True)
    return reward + discount * q_next_target.gather(-1, a_star), a_star


class ObsEncoder:
    """Observation -> (normalised float32 features, head index).

    The head is the automaton state, read from entry ``head_index`` of the observation (None: a
    single head). Every other entry is a feature; bounded ones are mapped affinely from the Box's
    [low, high] to [-1, 1] (SPEC §2.5), unbounded ones are passed through. With
    ``onehot_heads=n`` the head is also appended to the features as a one-hot block of n.

    Example:
        >>> low, high = np.array([0, -1, 0], np.float32), np.array([10, 1, 9], np.float32)
        >>> space = gym.spaces.Box(low, high)
        >>> enc = ObsEncoder(space, head_index=2)
        >>> f, q = enc(np.array([5.0, 1.0, 3.0]))
        >>> f.tolist(), q
        ([0.0, 1.0], 3)
    """

    def __init__(self, space: gym.spaces.Box, head_index: int | None = None,
                 normalize: bool = True, onehot_heads: int = 0) -> None:
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise AbshapeError(f"the observation space is {space}; DQN needs a 1-D Box")
        dim = space.shape[0]
        if head_index is not None and not -dim <= head_index < dim:
            raise AbshapeError(f"head_index {head_index} is outside the {dim} observation entries")
        self.head_index = None if head_index is None else head_index % dim
        keep = [i for i in range(dim) if i != self.head_index]
        self.feature_index = np.asarray(keep, dtype=np.int64)
        low = np.asarray(space.low, dtype=np.float64)[keep]
        high = np.asarray(space.high, dtype=np.float64)[keep]
        bounded = np.isfinite(low) & np.isfinite(high) & (high > low) & normalize
        self.center = np.where(bounded, (low + high) / 2, 0.0).astype(np.float32)
        self.scale = np.where(bounded, 2.0 / np.where(bounded, high - low, 1.0), 1.0)
        self.scale = self.scale.astype(np.float32)
        self.onehot_heads = int(onehot_heads) if self.head_index is not None else 0
        self.n_features = len(keep) + self.onehot_heads
        self._n_plain = len(keep)
        # Fast path (e.g. an env that normalises itself): features are a slice, no arithmetic.
        self._identity = bool(np.all(self.center == 0) and np.all(self.scale == 1))
        contiguous = keep == list(range(keep[0], keep[0] + len(keep))) if keep else False
        self._slice = slice(keep[0], keep[0] + len(keep)) if contiguous else None

    def __call__(self, obs: np.ndarray) -> tuple[np.ndarray, int]:
        """Encode one observation."""
        x = np.asarray(obs)
        if self._identity and self._slice is not None:
            feats = np.array(x[self._slice], dtype=np.float32)
        else:
            feats = (x[self.feature_index].astype(np.float32) - self.center) * self.scale
        head = 0 if self.head_index is None else round(float(x[self.head_index]))
        if self.onehot_heads:
            out = np.zeros(self.n_features, dtype=np.float32)
            out[:self._n_plain] = feats
            out[self._n_plain + head] = 1.0
            return out, head
        return feats, head


class ReplayBuffer:
    """A ring buffer of transitions in one preallocated float32 tensor (one gather per batch).

    Row layout: ``s (d) | s' (d) | head | head' | action | shaped reward | raw reward |
    terminated | truncated | 1 - terminated | 1 - (terminated or truncated)``; the last two are
    the bootstrap masks of a learner that does / does not bootstrap at truncation (SPEC §2.2).
    Rows are written through a numpy view of the same memory (no per-step torch dispatch) and
    sampled with a seeded ``torch.Generator``.

    Example:
        >>> buf = ReplayBuffer(capacity=4, n_features=2)
        >>> z = np.zeros(2, dtype=np.float32)
        >>> for i in range(6):
        ...     buf.add(z, 0, i % 3, 1.0 + i, float(i), z, 0, False, False)
        >>> len(buf), buf.data[:, buf.col_raw].tolist()   # rows 0, 1 overwritten by steps 4, 5
        (4, [4.0, 5.0, 2.0, 3.0])
    """

    def __init__(self, capacity: int, n_features: int) -> None:
        d = int(n_features)
        self.capacity = int(capacity)
        self.n_features = d
        self.col_head, self.col_head_next, self.col_action = 2 * d, 2 * d + 1, 2 * d + 2
        self.col_shaped, self.col_raw = 2 * d + 3, 2 * d + 4
        self.col_terminated, self.col_truncated = 2 * d + 5, 2 * d + 6
        self.col_continue_boot, self.col_continue_noboot = 2 * d + 7, 2 * d + 8
        self.width = 2 * d + 9
        self.data = torch.zeros(self.capacity, self.width)
        self._np = self.data.numpy()
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, feats: np.ndarray, head: int, action: int, shaped_reward: float,
            raw_reward: float, next_feats: np.ndarray, next_head: int, terminated: bool,
            truncated: bool) -> None:
        """Store one transition with both its shaped and its raw reward."""
        row = self._np[self.pos]
        d = self.n_features
        row[:d] = feats
        row[d:2 * d] = next_feats
        row[2 * d:] = (head, next_head, action, shaped_reward, raw_reward, terminated, truncated,
                       not terminated, not (terminated or truncated))
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> torch.Tensor:
        """(batch, width) rows drawn uniformly with replacement."""
        idx = torch.randint(self.size, (batch_size,), generator=generator)
        return self.data.index_select(0, idx)

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """The filled part of the buffer, for a checkpoint."""
        return {"buffer": self.data[: self.size].clone()}

    def load(self, data: torch.Tensor, pos: int) -> None:
        """Restore from :meth:`state_tensors` and the write position."""
        if data.shape[1] != self.width or data.shape[0] > self.capacity:
            raise AbshapeError(f"checkpoint buffer has shape {tuple(data.shape)}; expected at "
                               f"most ({self.capacity}, {self.width})")
        self.data.zero_()
        self.data[: data.shape[0]] = data
        self.size = int(data.shape[0])
        self.pos = int(pos) % self.capacity


class FusedAdam:
    """Adam (Kingma and Ba 2015) over a fixed list of tensors, one fused kernel per step.

    ``torch.optim.Adam(fused=True)`` spends most of its ~0.25 ms per step in Python bookkeeping
    for this network; calling the fused CPU kernel directly costs ~0.03 ms. The math is
    PyTorch's Adam (bias-corrected, no weight decay). Falls back to plain tensor ops where the
    fused kernel is missing.

    Example:
        >>> w = torch.zeros(3)
        >>> opt = FusedAdam([w], lr=0.1)
        >>> opt.step([torch.tensor([1.0, -2.0, 0.0])])
        >>> [round(v, 6) for v in w.tolist()]   # a first Adam step moves by lr * sign(g)
        [-0.1, 0.1, 0.0]
    """

    def __init__(self, params: list[torch.Tensor], lr: float, betas: tuple[float, float] = (
                 0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = params
        self.lr, self.betas, self.eps = float(lr), (float(betas[0]), float(betas[1])), float(eps)
        self.exp_avg = [torch.zeros_like(p) for p in params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in params]
        self.step_count = torch.zeros(())
        self._steps = [self.step_count] * len(params)  # one shared counter tensor
        self.fused = hasattr(torch, "_fused_adam_")

    def step(self, grads: list[torch.Tensor]) -> None:
        """Apply one update with the given gradients (in place on the parameters)."""
        self.step_count.add_(1.0)
        b1, b2 = self.betas
        if self.fused:
            torch._fused_adam_(self.params, grads, self.exp_avg, self.exp_avg_sq, [],
                               self._steps, lr=self.lr, beta1=b1, beta2=b2, weight_decay=0.0,
                               eps=self.eps, amsgrad=False, maximize=False)
            return
        t = float(self.step_count)
        for p, g, m, v in zip(self.params, grads, self.exp_avg, self.exp_avg_sq, strict=True):
            m.mul_(b1).add_(g, alpha=1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            denom = (v / (1 - b2**t)).sqrt_().add_(self.eps)
            p.addcdiv_(m, denom, value=-self.lr / (1 - b1**t))

    def state_dict(self) -> dict[str, Any]:
        """Moments and step count, tensors only."""
        return {"exp_avg": [m.clone() for m in self.exp_avg],
                "exp_avg_sq": [v.clone() for v in self.exp_avg_sq],
                "step": self.step_count.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` in place."""
        for dst, src in zip(self.exp_avg + self.exp_avg_sq,
                            list(state["exp_avg"]) + list(state["exp_avg_sq"]), strict=True):
            dst.copy_(src)
        self.step_count.copy_(state["step"])


class DQNAgent:
    """Dueling double DQN with one head per automaton state, optionally active-passive.

    Args:
        config: the run's settings.
        n_features: feature vector length (after the encoder removed the head entry).
        n_actions: |A|.
        n_heads: number of automaton states (1 for a plain task).
        seed: seeds the initialisation, the batch sampler and ε-greedy.
        shaped: whether network 0 learns shaped rewards (the active network). Unshaped, it is a
            plain learner on raw rewards and bootstraps at truncation like the passive one.

    Example:
        >>> agent = DQNAgent(DQNConfig(hidden=(8,), batch_size=4), 2, 3, n_heads=2, seed=0)
        >>> agent.act(np.zeros(2, dtype=np.float32), 1, epsilon=0.0) in (0, 1, 2)
        True
    """

    def __init__(self, config: DQNConfig, n_features: int, n_actions: int, n_heads: int = 1,
                 seed: int = 0, shaped: bool = False) -> None:
        cfg = config
        self.config = cfg
        self.n_features, self.n_actions, self.n_heads = n_features, n_actions, n_heads
        self.shaped = bool(shaped)
        k = cfg.n_networks
        self.online = DuelingNetwork(n_features, n_actions, n_heads, cfg.hidden, k,
                                     cfg.dueling, seed=seed)
        self.target = DuelingNetwork(n_features, n_actions, n_heads, cfg.hidden, k,
                                     cfg.dueling, seed=seed)
        self.target.load_state_dict(self.online.state_dict())
        for p in self.target.parameters():
            p.requires_grad_(False)
        # Work on views of the parameters: 2-D ones when K = 1 (mm/addmm are cheaper than their
        # batched forms), 3-D otherwise. They share memory with the nn.Parameters.
        self._flat = k == 1
        def views(net: DuelingNetwork) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
            pick = (lambda t: t.detach()[0]) if self._flat else (lambda t: t.detach())
            return [pick(w) for w in net.weights()], [pick(b) for b in net.biases()]
        self._w, self._b = views(self.online)
        self._w_t = [w.mT for w in self._w]  # transposed views, in sync with the in-place updates
        self._tw, self._tb = views(self.target)
        self.optimizer = FusedAdam(self._w + self._b, lr=cfg.lr, eps=cfg.adam_eps)
        self.buffer = ReplayBuffer(cfg.buffer_size, n_features)
        self.generator = torch.Generator().manual_seed(int(seed) + 1)
        self.rng = np.random.default_rng([int(seed), 7])
        self.gradient_steps = 0
        self.last_loss = float("nan")
        buf = self.buffer
        # Network 0 reads the shaped reward when shaped; a passive network always reads raw r.
        reward_cols = [buf.col_shaped if self.shaped else buf.col_raw] + [buf.col_raw] * (k - 1)
        boot0 = (cfg.active_bootstrap_on_truncation if self.shaped
                 else cfg.passive_bootstrap_on_truncation)
        boots = [boot0] + [cfg.passive_bootstrap_on_truncation] * (k - 1)
        # Terminated never bootstraps; truncated does per learner (SPEC §2.2).
        cont_cols = [buf.col_continue_boot if b else buf.col_continue_noboot for b in boots]
        self._reward_cols = torch.tensor(reward_cols + cont_cols)
        prefix = () if self._flat else (k,)
        alphas = [0.0] + [cfg.passive_cql_alpha] * (k - 1)
        # The 1/N of the batch mean is folded into the backward aggregation matrix.
        self._cql = torch.tensor(alphas).view(*prefix, 1, 1)
        self._aggregate_t = (self.online.aggregate.t() / cfg.batch_size).contiguous()
        self._use_cql = any(a > 0 for a in alphas)
        self._offsets = (torch.arange(2 * cfg.batch_size, dtype=torch.float32)
                         * n_heads).view(2, cfg.batch_size)
        self._shift = cfg.batch_size * n_heads
        self._threshold_backward = torch.ops.aten.threshold_backward

    # -- acting ------------------------------------------------------------------------------
    def q_values(self, feats: np.ndarray, head: int, network: int = 0) -> np.ndarray:
        """Q(s, ·) of one encoded observation from network ``network`` (0 active, 1 passive)."""
        return self.online.q_single(feats, head, network)

    def act(self, feats: np.ndarray, head: int, epsilon: float, network: int = 0) -> int:
        """ε-greedy action of network ``network`` (ties: the first maximum)."""
        if epsilon > 0.0 and self.rng.random() < epsilon:
            # random() * n rather than integers(n): the same uniform draw at a tenth of the cost
            return min(int(self.rng.random() * self.n_actions), self.n_actions - 1)
        return int(np.argmax(self.online.q_single(feats, head, network)))

    # -- learning ----------------------------------------------------------------------------
    def train_step(self, compute_loss: bool = False) -> None:
        """One gradient step of every stacked network on one shared batch (Huber, Adam)."""
        # inference_mode rather than no_grad: the manual backward needs no autograd state, and
        # skipping view and version-counter tracking saves ~12% of this dispatch-bound step.
        # In-place updates of the (normal) parameters and Adam moments are allowed in it; the
        # tensors it creates (batch, gradients) never reach autograd.
        with torch.inference_mode():
            self._train_step(compute_loss)

    def _forward(self, ws: list[torch.Tensor], bs: list[torch.Tensor], x: torch.Tensor,
                 heads: torch.Tensor, keep: list[torch.Tensor] | None = None) -> torch.Tensor:
        """Q of a batch through weight views ``ws, bs``; hidden outputs appended to ``keep``.

        ``heads`` are flat block indices ``i * n_heads + head_i`` (see :func:`select_heads`).
        """
        lin = torch.addmm if self._flat else torch.baddbmm
        h = x
        for layer in range(len(ws) - 1):
            h = lin(bs[layer], h, ws[layer]).relu_()
            if keep is not None:
                keep.append(h)
        out = lin(bs[-1], h, ws[-1])
        block = self.online.block
        picked = out.reshape(*out.shape[:-2], -1, block).index_select(-2, heads)
        return picked @ self.online.aggregate

    def _train_step(self, compute_loss: bool) -> None:
        cfg = self.config
        n = cfg.batch_size
        buf = self.buffer
        d = self.n_features
        k = cfg.n_networks
        net = self.online
        flat = self._flat
        mm = torch.mm if flat else torch.bmm
        rows = buf.sample(n, self.generator)
        # Flat block indices i * n_heads + head_i of the rows [s; s'] (exact in float32).
        heads = (self._offsets + rows[:, buf.col_head:buf.col_head + 2].t()).reshape(-1).long()
        actions = rows[:, buf.col_action:buf.col_action + 1].long()           # (N, 1)
        x = torch.cat([rows[:, :d], rows[:, d:2 * d]])
        if not flat:
            x = x.expand(k, 2 * n, d)
            actions = actions.expand(k, n, 1)

        acts = [x]
        q_all = self._forward(self._w, self._b, x, heads, keep=acts)          # (.., 2N, A)
        q_now, q_next = q_all[..., :n, :], q_all[..., n:, :]
        q_next_target = self._forward(self._tw, self._tb, x[..., n:, :],
                                      heads[n:] - self._shift)

        # Per network: its reward column, then its bootstrap mask (1 - done).
        picked = rows.index_select(1, self._reward_cols)                      # (N, 2K)
        if flat:
            reward, discount = picked[:, :1], picked[:, 1:].mul(cfg.gamma)
        else:
            picked = picked.t().unsqueeze(2)                                  # (2K, N, 1)
            reward, discount = picked[:k], picked[k:].mul(cfg.gamma)
        target_y, _ = double_q_targets(q_next, q_next_target, reward, discount, cfg.double_q)
        delta = q_now.gather(-1, actions) - target_y
        # d/dQ of the mean Huber loss: clamp(δ, ±κ) / N (one mean per network; the 1/N is in
        # _aggregate_t).
        g_sa = delta.clamp(-cfg.huber_delta, cfg.huber_delta)
        g_q = torch.zeros_like(q_now).scatter_(-1, actions, g_sa)
        if self._use_cql:
            # CQL(H): α (logsumexp_a Q(s,a) − Q(s,a_data)); its gradient is α (softmax − onehot).
            g_q.add_(torch.softmax(q_now, -1).mul_(self._cql))
            g_q.scatter_add_(-1, actions, -self._cql.expand_as(g_sa))
        g_block = g_q @ self._aggregate_t
        g_out = torch.zeros(*g_block.shape[:-2], n * net.n_heads, net.block)
        g_h = g_out.index_copy_(-2, heads[:n], g_block).view(*g_block.shape[:-2], n, -1)

        n_layers = len(self._w)
        grads: list[torch.Tensor] = [torch.empty(0)] * (2 * n_layers)
        for layer in range(n_layers - 1, -1, -1):
            inp = acts[layer][..., :n, :]
            grads[layer] = mm(inp.mT, g_h)
            grads[n_layers + layer] = g_h.sum(-2, keepdim=True)
            if layer > 0:
                g_h = self._threshold_backward(mm(g_h, self._w_t[layer]), inp, 0.0)
        if cfg.max_grad_norm is not None:
            norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
            torch._foreach_mul_(grads, (cfg.max_grad_norm / (norm + 1e-6)).clamp_(max=1.0))
        self.optimizer.step(grads)
        self.gradient_steps += 1
        if self.gradient_steps % cfg.target_update_interval == 0:
            self.sync_target()
        if compute_loss:
            abs_d = delta.abs()
            quad = abs_d.clamp(max=cfg.huber_delta)
            huber = 0.5 * quad**2 + cfg.huber_delta * (abs_d - quad)
            self.last_loss = float(huber.mean())

    def gradients(self, rows: torch.Tensor) -> list[torch.Tensor]:
        """The hand-written gradients of one batch (weights then biases), without stepping.

        For tests: compare with ``torch.autograd`` on :meth:`loss`.
        """
        captured: list[torch.Tensor] = []
        opt_step, sample = self.optimizer.step, self.buffer.sample
        self.optimizer.step = lambda grads: captured.extend(g.clone() for g in grads)  # type: ignore[method-assign]
        self.buffer.sample = lambda *_: rows  # type: ignore[method-assign]
        count = self.gradient_steps
        try:
            self.train_step()
        finally:
            self.optimizer.step = opt_step  # type: ignore[method-assign]
            self.buffer.sample = sample  # type: ignore[method-assign]
            self.gradient_steps = count
        return captured

    def sync_target(self) -> None:
        """Hard copy of the online weights into the target network."""
        with torch.no_grad():
            for t, o in zip(self.target.parameters(), self.online.parameters(), strict=True):
                t.copy_(o)

    def loss(self, rows: torch.Tensor) -> torch.Tensor:
        """The summed (over networks) mean Huber TD loss of a batch, through autograd.

        A plain restatement of the objective (module forward, ``huber_loss``, ``logsumexp``) that
        the hand-written gradient of :meth:`train_step` is tested against.
        """
        cfg = self.config
        buf = self.buffer
        d, k, n = self.n_features, cfg.n_networks, rows.shape[0]
        heads = rows[:, buf.col_head].long()
        heads_next = rows[:, buf.col_head_next].long()
        actions = rows[:, buf.col_action].long().view(1, n, 1).expand(k, n, 1)
        q_now = self.online(rows[:, :d], heads)
        losses = []
        for net in range(k):
            active = net == 0 and self.shaped
            reward = rows[:, buf.col_shaped if active else buf.col_raw]
            boot = (cfg.active_bootstrap_on_truncation if active
                    else cfg.passive_bootstrap_on_truncation)
            done = rows[:, buf.col_terminated]
            if not boot:
                done = done + rows[:, buf.col_truncated]
            with torch.no_grad():
                q_next = self.online(rows[:, d:2 * d], heads_next)[net]
                q_next_t = self.target(rows[:, d:2 * d], heads_next)[net]
                picker = q_next if cfg.double_q else q_next_t
                best = q_next_t.gather(1, picker.argmax(1, keepdim=True)).squeeze(1)
                y = reward + cfg.gamma * (1.0 - done) * best
            q_sa = q_now[net].gather(1, actions[net]).squeeze(1)
            loss = torch.nn.functional.huber_loss(q_sa, y, delta=cfg.huber_delta)
            if net > 0 and cfg.passive_cql_alpha > 0:
                cql = (torch.logsumexp(q_now[net], 1) - q_sa).mean()
                loss = loss + cfg.passive_cql_alpha * cql
            losses.append(loss)
        return torch.stack(losses).sum()

    # -- checkpoints -------------------------------------------------------------------------
    def state_tensors(self) -> dict[str, Any]:
        """Tensors (in dicts and lists) for ``torch.save``, loadable with ``weights_only=True``.

        Online, target and optimiser state, buffer and the batch sampler's state.
        """
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            **self.buffer.state_tensors(),
        }

    def state_meta(self) -> dict[str, Any]:
        """JSON-ready counters and the numpy generator state."""
        return {
            "gradient_steps": self.gradient_steps,
            "buffer_pos": self.buffer.pos,
            "rng": self.rng.bit_generator.state,
            "n_features": self.n_features,
            "n_actions": self.n_actions,
            "n_heads": self.n_heads,
            "shaped": self.shaped,
        }

    def load_state(self, tensors: dict[str, Any], meta: dict[str, Any]) -> None:
        """Restore from :meth:`state_tensors` and :meth:`state_meta`."""
        for key in ("n_features", "n_actions", "n_heads", "shaped"):
            if meta[key] != getattr(self, key):
                raise AbshapeError(f"checkpoint has {key}={meta[key]!r}, this agent "
                                   f"{getattr(self, key)!r}; build the agent to match")
        self.online.load_state_dict(tensors["online"])
        self.target.load_state_dict(tensors["target"])
        self.optimizer.load_state_dict(tensors["optimizer"])
        self.generator.set_state(tensors["generator"])
        self.buffer.load(tensors["buffer"], meta["buffer_pos"])
        self.gradient_steps = int(meta["gradient_steps"])
        self.rng.bit_generator.state = meta["rng"]
