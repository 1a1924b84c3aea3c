"""The Dueling Q-network with one output block per automaton state (the paper's appendix, Fig. 6).

Three dense ReLU layers read the (normalised) features ``[x, y, v, cos θ, sin θ]``; the final
linear layer outputs one block of ``1 + |A|`` values (V and the advantages A) per automaton state
and the automaton state of each sample selects its block. The dueling aggregation
(Wang et al. 2016) is

    Q(s, q, a) = V_q(s) + A_q(s, a) − mean_a' A_q(s, a'),

which is linear in the block: ``Q = block @ M`` with the fixed matrix :func:`dueling_matrix`.

Several networks of the same shape (the active and the passive one) are stored *stacked* along a
leading axis K, so one batched matrix product trains all of them: the cost of the tiny network is
dominated by op dispatch, not arithmetic, so two stacked networks cost little more than one.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import torch
from numba import njit
from torch import nn


def dueling_matrix(n_actions: int, dueling: bool = True) -> torch.Tensor:
    """M with ``Q = block @ M``: row 0 adds V, rows 1.. add A − mean A (identity if not dueling).

    Example:
        >>> dueling_matrix(2)
        tensor([[ 1.0000,  1.0000],
                [ 0.5000, -0.5000],
                [-0.5000,  0.5000]])
    """
    if not dueling:
        return torch.eye(n_actions)
    m = torch.zeros(1 + n_actions, n_actions)
    m[0] = 1.0
    m[1:] = torch.eye(n_actions) - 1.0 / n_actions
    return m


class DuelingNetwork(nn.Module):
    """K stacked Dueling MLPs with one output block per head (automaton state).

    Parameters are ``weight{l}`` of shape (K, in, out) and ``bias{l}`` of shape (K, 1, out),
    so ``state_dict()`` holds plain tensors only (loadable with ``weights_only=True``).

    Args:
        n_features: length of the feature vector.
        n_actions: |A|.
        n_heads: number of output blocks (automaton states; 1 for a plain task).
        hidden: hidden layer sizes.
        n_networks: K, networks stacked side by side (active, passive).
        dueling: dueling aggregation, else a plain Q block of |A| values.
        seed: seed of the initialisation (PyTorch's nn.Linear rule, U(±1/√fan_in)).

    Example:
        >>> net = DuelingNetwork(5, 6, n_heads=10, hidden=(64, 64, 64), n_networks=2)
        >>> q = net(torch.zeros(3, 5), torch.tensor([0, 4, 9]))
        >>> tuple(q.shape)
        (2, 3, 6)
    """

    aggregate: torch.Tensor

    def __init__(self, n_features: int, n_actions: int, n_heads: int = 1,
                 hidden: tuple[int, ...] = (64, 64, 64), n_networks: int = 1,
                 dueling: bool = True, seed: int = 0) -> None:
        super().__init__()
        self.n_features = int(n_features)
        self.n_actions = int(n_actions)
        self.n_heads = int(n_heads)
        self.hidden = tuple(int(h) for h in hidden)
        self.n_networks = int(n_networks)
        self.dueling = bool(dueling)
        self.block = self.n_actions + 1 if dueling else self.n_actions
        sizes = (self.n_features, *self.hidden, self.n_heads * self.block)
        self.n_layers = len(sizes) - 1
        gen = torch.Generator().manual_seed(int(seed))
        for layer, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            bound = 1.0 / math.sqrt(fan_in)
            w = (torch.rand(self.n_networks, fan_in, fan_out, generator=gen) * 2 - 1) * bound
            b = (torch.rand(self.n_networks, 1, fan_out, generator=gen) * 2 - 1) * bound
            self.register_parameter(f"weight{layer}", nn.Parameter(w))
            self.register_parameter(f"bias{layer}", nn.Parameter(b))
        self.register_buffer("aggregate", dueling_matrix(self.n_actions, dueling), persistent=False)
        self._numpy_views: list[tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]] | None = None

    def weights(self) -> list[torch.Tensor]:
        """The weight tensors, input layer first."""
        return [getattr(self, f"weight{layer}") for layer in range(self.n_layers)]

    def biases(self) -> list[torch.Tensor]:
        """The bias tensors, input layer first."""
        return [getattr(self, f"bias{layer}") for layer in range(self.n_layers)]

    def forward(self, features: torch.Tensor, heads: torch.Tensor) -> torch.Tensor:
        """Q values (K, N, |A|) of N samples; ``heads`` (N,) selects each sample's block.

        ``features`` is (N, d), shared by the K networks, or (K, N, d).
        """
        x = features if features.dim() == 3 else features.expand(self.n_networks, -1, -1)
        weights, biases = self.weights(), self.biases()
        for layer in range(self.n_layers - 1):
            x = torch.relu(torch.baddbmm(biases[layer], x, weights[layer]))
        out = torch.baddbmm(biases[-1], x, weights[-1])
        return select_heads(out, heads, self.block) @ self.aggregate

    def numpy_views(self) -> list[tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]]:
        """Per network: numpy views (no copy) of its weights and biases.

        The views share memory with the parameters, which the optimiser updates in place, so they
        always hold the current weights; acting on one observation through them avoids the
        per-op dispatch cost of torch for a single 5-feature input.
        """
        if self._numpy_views is None:
            views = []
            for k in range(self.n_networks):
                ws = tuple(w.detach()[k].numpy() for w in self.weights())
                bs = tuple(b.detach()[k, 0].numpy() for b in self.biases())
                views.append((ws, bs))
            self._numpy_views = views
        return self._numpy_views

    def q_single(self, features: np.ndarray, head: int, network: int = 0) -> np.ndarray:
        """Q values (|A|,) of one observation from network ``network``, compiled (for acting).

        Example:
            >>> net = DuelingNetwork(2, 3, n_heads=2, hidden=(4,))
            >>> x = np.array([0.1, -0.2], dtype=np.float32)
            >>> ref = net(torch.from_numpy(x)[None], torch.tensor([1]))[0, 0].detach().numpy()
            >>> bool(np.allclose(net.q_single(x, 1), ref, atol=1e-6))
            True
        """
        ws, bs = self.numpy_views()[network]
        return q_single_kernel(ws, bs, features, int(head), self.block, self.dueling)

    def _apply(self, fn, recurse=True):  # type: ignore[no-untyped-def]
        # ``.to()``/``load_state_dict`` may move storage: drop the cached numpy views.
        self._numpy_views = None
        return super()._apply(fn, recurse)


def select_heads(out: torch.Tensor, heads: torch.Tensor, block: int) -> torch.Tensor:
    """Pick each sample's block: out (..., N, n_heads * block), heads (N,) -> (..., N, block).

    Example:
        >>> out = torch.arange(12.0).reshape(1, 2, 6)   # 2 samples, 3 heads of 2 values
        >>> select_heads(out, torch.tensor([2, 0]), 2).tolist()
        [[[4.0, 5.0], [6.0, 7.0]]]
    """
    *prefix, n, width = out.shape
    n_heads = width // block
    flat = torch.arange(n, device=out.device) * n_heads + heads
    return out.reshape(*prefix, n * n_heads, block).index_select(-2, flat)


@njit(cache=True, nogil=True)
def q_single_kernel(ws, bs, x, head, block, dueling):  # type: ignore[no-untyped-def]
    """Q(s, ·) of one feature vector through dense ReLU layers ``ws, bs`` and head ``head``.

    The same function as :meth:`DuelingNetwork.forward` for one sample and one network, in
    numba: a torch call costs ~50 µs of dispatch for this, the kernel ~2 µs.
    """
    h = x.astype(np.float32)
    n_layers = len(ws)
    for layer in range(n_layers - 1):
        w = ws[layer]
        out = bs[layer].copy()
        for i in range(w.shape[0]):
            hi = h[i]
            if hi != 0.0:
                for j in range(w.shape[1]):
                    out[j] += hi * w[i, j]
        for j in range(out.shape[0]):
            if out[j] < 0.0:
                out[j] = 0.0
        h = out
    w = ws[n_layers - 1]
    lo = head * block
    o = bs[n_layers - 1][lo:lo + block].copy()
    for i in range(w.shape[0]):
        hi = h[i]
        if hi != 0.0:
            for j in range(block):
                o[j] += hi * w[i, lo + j]
    if not dueling:
        return o
    n_actions = block - 1
    mean_adv = 0.0
    for a in range(n_actions):
        mean_adv += o[1 + a]
    mean_adv /= n_actions
    q = np.empty(n_actions, np.float32)
    for a in range(n_actions):
        q[a] = o[0] + o[1 + a] - mean_adv
    return q
