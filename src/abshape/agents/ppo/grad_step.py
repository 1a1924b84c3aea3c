"""PPO's gradient step (norm clip, then Adam) without torch's per-call Python machinery.

:class:`GradStep` does what ``torch.nn.utils.clip_grad_norm_(params, max_norm, foreach=True)``
followed by ``torch.optim.Adam(params, fused=True).step()`` do, with the same tensor operations
in the same order, so the weights and Adam's moments come out bit for bit the same (tested).
What it leaves out is the work around them that is the same at every call: listing and grouping
the gradients by device and dtype, the optimizer's state lookups and hooks. On a minibatch of 64
MiniGrid views that work was a tenth of the step (docs/design.md, "MiniGrid as papers run it").

The optimizer object stays the owner of the state (its ``state_dict`` is the usual one): the
first step is the optimizer's own, which creates the moments; later steps call the fused kernel
on them directly (the next one is the optimizer's own again after its ``load_state_dict``,
which replaces them). Where the kernel is missing (a torch without ``_fused_adam_`` on the
CPU), or a parameter has no gradient, the step is the optimizer's own.
"""

from __future__ import annotations

import torch


class GradStep:
    """Clip the gradients' global norm to ``max_norm``, then one Adam step (module docstring).

    Args:
        params: the parameters (all on one device, one dtype; every one gets a gradient).
        optimizer: a ``torch.optim.Adam`` over exactly ``params`` (one group, no AMSGrad,
            no weight decay, not maximising), fused or not.
        max_norm: the gradient norm clip.

    Example:
        >>> net = torch.nn.Linear(2, 1)
        >>> params = list(net.parameters())
        >>> step = GradStep(params, torch.optim.Adam(params, lr=0.1), max_norm=0.5)
        >>> net(torch.ones(1, 2)).sum().backward()
        >>> step(); step.fast
        False
    """

    def __init__(self, params: list[torch.nn.Parameter], optimizer: torch.optim.Optimizer,
                 max_norm: float) -> None:
        self.params = params
        self.optimizer = optimizer
        self.max_norm = float(max_norm)
        (group,) = optimizer.param_groups
        self._kernel = (getattr(torch, "_fused_adam_", None)
                        if group.get("fused") and not group.get("amsgrad")
                        and not group.get("maximize") and not group.get("weight_decay")
                        and not group.get("differentiable") else None)
        self._moments: tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]] | None
        self._moments = None
        self._state: object = None  # the optimizer's state the moments are from

    @property
    def fast(self) -> bool:
        """Whether steps now call the fused kernel directly (after the first, fused Adam)."""
        return self._moments is not None

    def clip(self) -> torch.Tensor:
        """Scale the gradients to a global norm of at most ``max_norm``; the norm before."""
        grads = [p.grad for p in self.params if p.grad is not None]
        with torch.no_grad():
            norms = torch._foreach_norm(grads, 2.0)
            total = torch.linalg.vector_norm(torch.stack(norms), 2.0)
            clip_coef = self.max_norm / (total + 1e-6)
            torch._foreach_mul_(grads, torch.clamp(clip_coef, max=1.0))
        return total

    def __call__(self) -> None:
        """Clip, then step (module docstring)."""
        self.clip()
        grads = [p.grad for p in self.params]
        if (self._moments is None or self.optimizer.state is not self._state
                or any(g is None for g in grads)):
            self.optimizer.step()
            self._remember()
            return
        exp_avgs, exp_avg_sqs, steps = self._moments
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        with torch.no_grad():
            torch._foreach_add_(steps, 1)
            self._kernel(self.params, grads, exp_avgs, exp_avg_sqs, [], steps,  # type: ignore[misc]
                         amsgrad=False, lr=group["lr"], beta1=float(beta1), beta2=float(beta2),
                         weight_decay=0.0, eps=group["eps"], maximize=False, grad_scale=None,
                         found_inf=None)

    def _remember(self) -> None:
        """Keep the optimizer's moment tensors for the direct calls (fused Adam only)."""
        if self._kernel is None or any(p.grad is None for p in self.params):
            return
        state = [self.optimizer.state[p] for p in self.params]
        if not all({"exp_avg", "exp_avg_sq", "step"} <= s.keys() for s in state):
            return  # pragma: no cover - a torch whose Adam names its state otherwise
        if isinstance(self.optimizer.param_groups[0]["lr"], torch.Tensor):
            return  # pragma: no cover - a tensor learning rate: the optimizer's own path
        self._moments = ([s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state],
                         [s["step"] for s in state])
        self._state = self.optimizer.state
