"""Exact solvers on :class:`~abshape.mdp.tabular.TabularMDP`: pure functions, sparse throughout.

- :func:`value_iteration`: V*, Q*, a greedy policy (Bellman optimality, to a tolerance).
- :func:`policy_evaluation`: V^π of any deterministic or stochastic policy, by a sparse solve.
- :func:`expected_steps`: E[τ] (no time limit) or E[min(τ, T)] (time limit T) under a policy.
- :func:`finite_horizon_evaluation`: value and expected length of episodes truncated at T.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from abshape.core import AbshapeError, FloatArray, IntArray
from abshape.mdp import kernels
from abshape.mdp.tabular import TabularMDP

if TYPE_CHECKING:
    import scipy.sparse as sp


def _sparse() -> tuple[Any, Any]:
    """``scipy.sparse`` and ``scipy.sparse.linalg``, imported where a sparse solve is asked for.

    Together they take 0.25-0.65 s to import, and value iteration, the figures' solver, needs
    neither.
    """
    import scipy.sparse
    import scipy.sparse.linalg

    return scipy.sparse, scipy.sparse.linalg


Policy = np.ndarray
"""A deterministic policy (int array of shape (S,)) or a stochastic one (float (S, A))."""


@dataclass(frozen=True)
class Solution:
    """Result of :func:`value_iteration`.

    Attributes:
        values: V*(s), shape (S,).
        q_values: Q*(s, a), shape (S, A).
        policy: a greedy deterministic policy (lowest index among ties), shape (S,).
        iterations: number of sweeps performed.
        residual: max |V_k - V_{k-1}| of the last sweep.
    """

    values: FloatArray
    q_values: FloatArray
    policy: IntArray
    iterations: int
    residual: float


def q_from_values(mdp: TabularMDP, values: FloatArray) -> FloatArray:
    """One Bellman backup: Q(s, a) = Σ_s' T(s, a, s') (R(s, a, s') + γ V(s')).

    Terminating transitions are not bootstrapped.

    Example:
        >>> from abshape.mdp.tabular import TabularMDP
        >>> m = TabularMDP.from_transitions(
        ...     2, 1, [(0, 0, 1, 1.0, 0.0, False), (1, 0, 1, 1.0, 1.0, True)], [1, 0], 0.5)
        >>> q_from_values(m, np.array([0.0, 1.0])).ravel().tolist()
        [0.5, 1.0]
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.shape != (mdp.n_states,):
        raise AbshapeError(f"values has shape {values.shape}, expected ({mdp.n_states},)")
    out = np.empty(mdp.n_states * mdp.n_actions)
    kernels.q_backup(*mdp.kernel_arrays(), mdp.gamma, values, out)
    return out.reshape(mdp.n_states, mdp.n_actions)


def value_iteration(
    mdp: TabularMDP,
    tol: float = 1e-10,
    max_iter: int = 1_000_000,
    method: Literal["gauss_seidel", "jacobi"] = "gauss_seidel",
) -> Solution:
    """Solve the Bellman optimality equation V = max_a Q(·, a) by value iteration.

    Gauss-Seidel sweeps (in place, alternating direction) are the default: they reach the same
    fixed point as synchronous (Jacobi) sweeps in far fewer iterations on grids.

    Args:
        mdp: the model.
        tol: stop when a sweep changes no value by more than ``tol``.
        max_iter: raise if not converged after this many sweeps.
        method: ``"gauss_seidel"`` or ``"jacobi"``.

    Returns:
        The :class:`Solution`.

    Raises:
        AbshapeError: for a bad tolerance or method, or if it does not converge (γ = 1 with
            policies that never terminate).

    Example:
        A chain 0 → 1 → 2 (goal, reward 1): V*(0) = γ, V*(1) = 1.

        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True)],
        ...     initial=[1, 0, 0], gamma=0.9)
        >>> np.round(value_iteration(m).values, 6).tolist()
        [0.9, 1.0, 0.0]
    """
    if not tol > 0:
        raise AbshapeError(f"tol is {tol}; it must be > 0")
    if method not in ("gauss_seidel", "jacobi"):
        raise AbshapeError(f"method is {method!r}; use 'gauss_seidel' or 'jacobi'")
    arrays = mdp.kernel_arrays()
    values = np.zeros(mdp.n_states)
    scratch = np.zeros(mdp.n_states)
    delta = np.inf
    it = 0
    while it < max_iter:
        it += 1
        if method == "jacobi":
            delta = kernels.vi_sweep_jacobi(*arrays, mdp.gamma, mdp.n_actions, values, scratch)
            values, scratch = scratch, values
        else:
            delta = kernels.vi_sweep_gauss_seidel(
                *arrays, mdp.gamma, mdp.n_actions, values, it % 2 == 1
            )
        if delta <= tol:
            break
    else:
        raise AbshapeError(
            f"value iteration did not converge in {max_iter} sweeps (last change {delta:.3g}); "
            "with gamma = 1 some policy may never terminate: use gamma < 1"
        )
    q = q_from_values(mdp, values)
    return Solution(values, q, np.argmax(q, axis=1).astype(np.int64), it, float(delta))


def greedy_policy(q_values: FloatArray, tol: float = 0.0) -> FloatArray:
    """Uniform over the actions within ``tol`` of the best, as an (S, A) stochastic policy.

    Unvisited states (all actions tied) thus act uniformly at random, as greedy rollouts with
    random tie-breaking do.

    Example:
        >>> greedy_policy(np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 1.0]])).tolist()
        [[0.5, 0.5, 0.0], [0.0, 1.0, 0.0]]
    """
    q = np.ascontiguousarray(q_values, dtype=np.float64)
    if q.ndim != 2:
        raise AbshapeError(f"q_values must have shape (S, A), got {q.shape}")
    out = np.empty_like(q)
    kernels.greedy_policy_into(q, float(tol), out)
    return out


def as_stochastic(mdp: TabularMDP, policy: Policy) -> FloatArray:
    """Validate a policy and return it as an (S, A) matrix of action probabilities."""
    pol = np.asarray(policy)
    S, A = mdp.n_states, mdp.n_actions
    if pol.ndim == 1:
        if pol.shape != (S,):
            raise AbshapeError(f"policy has shape {pol.shape}, expected ({S},) or ({S}, {A})")
        if not np.issubdtype(pol.dtype, np.integer):
            raise AbshapeError("a deterministic policy must hold integer actions")
        if pol.min() < 0 or pol.max() >= A:
            raise AbshapeError(f"policy holds actions outside [0, {A})")
        out = np.zeros((S, A))
        out[np.arange(S), pol] = 1.0
        return out
    if pol.shape != (S, A):
        raise AbshapeError(f"policy has shape {pol.shape}, expected ({S},) or ({S}, {A})")
    out = np.ascontiguousarray(pol, dtype=np.float64)
    if not np.all(np.isfinite(out)) or (out < 0).any():
        raise AbshapeError("policy probabilities must be finite and >= 0")
    bad = np.abs(out.sum(axis=1) - 1.0) > 1e-9
    if bad.any():
        raise AbshapeError(f"policy row {int(np.argmax(bad))} does not sum to 1")
    return out


def _policy_chain(mdp: TabularMDP, pi: FloatArray) -> tuple[sp.csr_matrix, FloatArray]:
    """(P_π restricted to non-terminating transitions, r_π)."""
    S, A = mdp.n_states, mdp.n_actions
    counts = np.diff(mdp.ptr)
    sa = np.repeat(np.arange(S * A), counts)
    w = pi.reshape(-1)[sa] * mdp.prob
    r_pi = np.bincount(sa // A, weights=w * mdp.reward, minlength=S)
    keep = ~mdp.terminated & (w > 0)
    sp, _ = _sparse()
    P = sp.csr_matrix((w[keep], (sa[keep] // A, mdp.next_state[keep])), shape=(S, S))
    return P, np.asarray(r_pi, dtype=np.float64)


def policy_evaluation(mdp: TabularMDP, policy: Policy) -> FloatArray:
    """Exact V^π: solve (I - γ P_π) V = r_π, terminating transitions not bootstrapped.

    Raises:
        AbshapeError: if the system is singular (γ = 1 and π does not terminate from some state).

    Example:
        >>> m = TabularMDP.from_transitions(2, 1, [
        ...     (0, 0, 0, 0.5, 0.0, False), (0, 0, 1, 0.5, 1.0, True), (1, 0, 1, 1.0, 0.0, True)],
        ...     initial=[1, 0], gamma=0.9)
        >>> round(float(policy_evaluation(m, np.array([0, 0]))[0]), 6)  # 0.5 / (1 - 0.45)
        0.909091
    """
    pi = as_stochastic(mdp, policy)
    P, r_pi = _policy_chain(mdp, pi)
    if mdp.gamma == 1.0:
        steps = expected_steps(mdp, pi)
        if not np.all(np.isfinite(steps)):
            raise AbshapeError(
                "with gamma = 1 the policy must terminate from every state; "
                f"state {int(np.argmax(~np.isfinite(steps)))} never terminates"
            )
    sp, spla = _sparse()
    A = sp.identity(mdp.n_states, format="csc") - mdp.gamma * P.tocsc()
    values = spla.spsolve(A, r_pi)
    return np.asarray(values, dtype=np.float64)


def expected_steps(
    mdp: TabularMDP, policy: Policy, time_limit: int | None = None
) -> FloatArray:
    """Expected number of steps until termination under ``policy``, from every state.

    Without a time limit this is E[τ], which is ``inf`` where termination is not certain. With a
    time limit T it is E[min(τ, T)], computed by T steps of backward induction.

    Example:
        A geometric wait: each step terminates with probability 1/2, so E[τ] = 2 and
        E[min(τ, 2)] = 1 + 1/2.

        >>> m = TabularMDP.from_transitions(2, 1, [
        ...     (0, 0, 0, 0.5, 0.0, False), (0, 0, 1, 0.5, 1.0, True), (1, 0, 1, 1.0, 0.0, True)],
        ...     initial=[1, 0], gamma=0.9)
        >>> expected_steps(m, np.array([0, 0]))[0], expected_steps(m, np.array([0, 0]), 2)[0]
        (np.float64(2.0), np.float64(1.5))
    """
    pi = as_stochastic(mdp, policy)
    if time_limit is not None:
        _, length = finite_horizon_evaluation(mdp, pi, time_limit)
        return length
    P, _ = _policy_chain(mdp, pi)
    S = mdp.n_states
    # States from which the chain can avoid termination forever: a state is safe iff every
    # state it can reach can reach termination. Compute the set that can reach termination.
    exit_mass = 1.0 - np.asarray(P.sum(axis=1)).ravel()
    can_terminate = exit_mass > 1e-12
    reverse = P.T.tocsr()
    can_terminate = _backward_closure(reverse, can_terminate)
    # A state that can reach one that cannot terminate does not terminate with probability 1.
    doomed = _backward_closure(reverse, ~can_terminate)
    steps = np.full(S, np.inf)
    ok = np.flatnonzero(~doomed)
    if ok.size:
        sub = P[ok][:, ok].tocsc()
        sp, spla = _sparse()
        steps[ok] = spla.spsolve(sp.identity(ok.size, format="csc") - sub, np.ones(ok.size))
    return steps


def _backward_closure(reverse: sp.csr_matrix, mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by every state that can reach it (``reverse`` is P transposed)."""
    mask = mask.copy()
    frontier = np.flatnonzero(mask)
    while frontier.size:
        preds = np.unique(reverse[frontier].indices)
        new = preds[~mask[preds]]
        mask[new] = True
        frontier = new
    return mask


def finite_horizon_evaluation(
    mdp: TabularMDP, policy: Policy, time_limit: int
) -> tuple[FloatArray, FloatArray]:
    """Expected discounted return and E[min(τ, T)] of episodes truncated at ``time_limit``.

    The return counts rewards up to the time limit and nothing after it, as a rollout does.
    Cost: at most S · T state updates; the backward induction stops, bit-identically, once a
    step changes no state's values (:func:`abshape.mdp.kernels.chain_horizon_into`), so a policy
    that reaches its goal from everywhere costs about its longest episode's steps, not T.

    Example:
        >>> m = TabularMDP.from_transitions(2, 1, [
        ...     (0, 0, 0, 0.5, 0.0, False), (0, 0, 1, 0.5, 1.0, True), (1, 0, 1, 1.0, 0.0, True)],
        ...     initial=[1, 0], gamma=1.0)
        >>> ret, length = finite_horizon_evaluation(m, np.array([0, 0]), 2)
        >>> float(ret[0]), float(length[0])  # P(goal within 2 steps) = 3/4
        (0.75, 1.5)
    """
    if int(time_limit) != time_limit or time_limit < 0:
        raise AbshapeError(f"time_limit is {time_limit}; it must be an integer >= 0")
    pi = as_stochastic(mdp, policy)
    ret, length = kernels.finite_horizon_evaluation(
        *mdp.kernel_arrays(), mdp.gamma, pi, int(time_limit)
    )
    return ret, length
