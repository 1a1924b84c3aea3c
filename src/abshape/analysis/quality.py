"""Abstraction quality: δ (Def. 3), ε (Assumption 5), the Theorem 1 bound and the value loss.

Every function here is pure and works on any triple (ground :class:`TabularMDP` M, abstract
:class:`TabularMDP` M_φ, :class:`TabularMapping` φ). The numbers mean:

- **Goal states** (Def. 2): the states entered by a terminating transition with reward 1.
  Assumption 4 (Eq. 9-11) is checked with :func:`abshape.shaping.goal_consistency`.
- **δ** (Def. 3, :func:`abstract_value_approximation`): for each ordered pair of distinct blocks
  (s_φ, s'_φ), the successors s' ∈ s'_φ reachable in one step, by any action, from some
  s ∈ s_φ. The smallest δ admits a W_δ per pair independently, so the minimiser is the
  midpoint of the range of the successor values and δ is the largest half-range.
- **ε** (Assumption 5, :func:`exit_deviation`): the largest difference between
  p(s'_φ, k | s, ρ*) and p(s'_φ, k | s, ρ^{b*}), the probability of staying k steps inside φ(s)
  and then entering s'_φ, computed exactly by the absorbing-chain recursion of each block.
- **The bound** of Theorem 1 (Eq. 17, :func:`theorem1_bound`).
- **The value loss** L(M, M_φ) = max_s |V*(s) − V^{ρ^{b*}}(s)| (Def. 4, Eq. 15,
  :func:`value_loss`): ρ^{b*} is executed on M, without shaping and without a time limit.

Conventions, decided here (see ``docs/analysis.md``):

- **Successor values.** Our models flag termination on transitions, not on states. The value
  that follows a transition k is u_k = (1 − terminated_k) V*(s'_k): a terminating transition is
  followed by nothing. δ approximates u, which is what multiplies γ in Eq. 12 and 18 under this
  convention. For the models of :mod:`abshape.envs` (and any Goal MDP whose terminating
  transitions enter goals) u_k = V*(s'_k), because V*(goal) = 0 by Eq. 8; so terminal
  transitions *do* count in δ, with the value 0 of the goal they enter.
- **Leaving a block.** A transition into another block counts as entering it at step k, whether
  it terminates or not (entering a goal terminates). A terminating transition that stays inside
  the block ends the option with nothing more: its mass enters no block.
- **The biased MDP M^b** (Def. 1, :func:`biased_mdp`). With Φ(goal) = 0 (abstract goals have
  V* = 0 by Eq. 8), episodes that *terminate* lose nothing, so a shaped MDP without a time limit
  has the same optimal policies as M (Ng et al. 1999) and ρ^{b*} = ρ*. The bias comes entirely
  from the **time limit**, which ends episodes in states with arbitrary potential (Eq. 4). A
  fixed limit T makes the optimal policy of M^b depend on the remaining time (non-stationary),
  and Assumption 5 and Def. 4 speak of one stationary ρ^{b*}. We therefore model the limit as
  **memoryless with the same mean**: after every step the episode is truncated with probability
  h = 1/T, the last potential kept (``end_mode="kept"``, the paper's) or zeroed. Its expected
  shaped return is exactly the biased objective E[G + γ^n Φ(s_n) − Φ(s_0)] for a geometric
  episode length of mean T, and its optimum ρ^{b*} is stationary and deterministic, so ε, δ
  and Theorem 1 apply as written. ``time_limit=None`` gives h = 0 (no truncation).
- **Ties.** Where ρ* and ρ^{b*} both have several optimal actions (within ``tie_tol``) and
  share some, both take the lowest shared one; otherwise each takes its lowest. This keeps
  spurious tie-breaking differences out of ε and the loss.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from abshape.analysis.horizon import HorizonPlan, horizon_plan, plan_values
from abshape.core import TIE_TOL as CORE_TIE_TOL
from abshape.core import AbshapeError, BoolArray, FloatArray, IntArray
from abshape.mdp import (
    TabularMDP,
    as_stochastic,
    greedy_policy,
    policy_evaluation,
    q_from_values,
    value_iteration,
)
from abshape.shaping import TabularMapping, end_mode_code, goal_consistency
from abshape.shaping.bonus import shaping_bonus_array
from abshape.validation import check_memory

VI_TOL = 1e-12
"""Value-iteration tolerance used by the analysis (ties are then resolved at ``TIE_TOL``)."""

TIE_TOL = CORE_TIE_TOL
"""Two Q-values closer than this count as tied (:data:`abshape.core.TIE_TOL`, the one constant)."""

EXIT_TOL = 1e-12
"""The exit recursion stops when the mass still inside the block is below this."""


# ---------------------------------------------------------------------------------- goals
def goal_states(mdp: TabularMDP) -> BoolArray:
    """The goal states G of a Goal MDP (Def. 2): entered by a terminating transition with reward 1.

    Example:
        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True)],
        ...     initial=[1, 0, 0])
        >>> goal_states(m).tolist()
        [False, False, True]
    """
    hit = mdp.terminated & np.isclose(mdp.reward, 1.0) & (mdp.prob > 0)
    goals = np.zeros(mdp.n_states, dtype=bool)
    goals[mdp.next_state[hit]] = True
    return goals


def goal_mdp_violations(mdp: TabularMDP, goals: Sequence[bool] | np.ndarray,
                        values: FloatArray | None = None) -> list[str]:
    """What keeps ``mdp`` from being a Goal MDP with goal set ``goals`` (Def. 2, Eq. 7-8).

    Args:
        mdp: the model.
        goals: boolean mask of G.
        values: V* if already computed (for Eq. 8).

    Returns:
        Readable problems; empty if Eq. 7 and Eq. 8 hold.

    Example:
        >>> m = TabularMDP.from_transitions(2, 1, [
        ...     (0, 0, 1, 1.0, 1.0, True), (1, 0, 1, 1.0, 0.0, True)], initial=[1, 0])
        >>> goal_mdp_violations(m, [False, True])
        []
        >>> goal_mdp_violations(m, [False, False])[0][:37]
        'Eq. 7: transition 0 (state 0, action '
    """
    g = _mask("goals", goals, mdp.n_states)
    src = _sources(mdp)
    expected = (~g[src] & g[mdp.next_state]).astype(np.float64)
    live = mdp.prob > 0
    bad = np.flatnonzero(live & ~np.isclose(mdp.reward, expected))
    out = []
    if bad.size:
        k = int(bad[0])
        out.append(
            f"Eq. 7: transition {k} (state {int(src[k])}, action "
            f"{_action_of(mdp, k)} -> state {int(mdp.next_state[k])}) has reward "
            f"{mdp.reward[k]:g}, expected {expected[k]:g}"
            + (f" (and {bad.size - 1} more)" if bad.size > 1 else "")
        )
    v = value_iteration(mdp, tol=VI_TOL).values if values is None else values
    nonzero = np.flatnonzero(g & (np.abs(v) > 1e-9))
    if nonzero.size:
        out.append(f"Eq. 8: V*(goal {int(nonzero[0])}) = {v[nonzero[0]]:.6g}, expected 0")
    return out


# ---------------------------------------------------------------------------------- δ
@dataclass(frozen=True)
class ValueApproximation:
    """δ of Definition 3 and a minimising W_δ.

    Attributes:
        delta: the smallest δ (0 when no transition crosses blocks).
        W: W_δ(s_φ, s'_φ), shape (n_abstract, n_abstract); NaN where no transition goes from
            s_φ to s'_φ (any value satisfies Eq. 13 there) and on the diagonal.
        low: min of the successor values per pair (NaN where none).
        high: max of the successor values per pair (NaN where none).
        pair: the ordered pair (s_φ, s'_φ) that sets δ, or None when δ = 0.
        witnesses: ground successors (s'_low, s'_high) of ``pair`` with the lowest and highest
            values, or None.
    """

    delta: float
    W: FloatArray
    low: FloatArray
    high: FloatArray
    pair: tuple[int, int] | None
    witnesses: tuple[int, int] | None


def successor_values(mdp: TabularMDP, values: FloatArray) -> FloatArray:
    """u_k = (1 − terminated_k) V(s'_k) for every stored transition k.

    A terminating transition is followed by nothing: its successor counts with value 0, which
    is V*(goal) by Eq. 8 when it enters a goal.

    Example:
        >>> m = TabularMDP.from_transitions(2, 1, [
        ...     (0, 0, 1, 1.0, 1.0, True), (1, 0, 0, 1.0, 0.0, False)], initial=[1, 0])
        >>> successor_values(m, np.array([0.5, 0.7])).tolist()
        [0.0, 0.5]
    """
    v = np.asarray(values, dtype=np.float64)
    return np.where(mdp.terminated, 0.0, v[mdp.next_state])


def abstract_value_approximation(mdp: TabularMDP, mapping: TabularMapping,
                                 values: FloatArray) -> ValueApproximation:
    """δ and W_δ of Definition 3 (Eq. 13), over the successor values u of :func:`successor_values`.

    For a pair (s_φ, s'_φ), s_φ ≠ s'_φ, Eq. 13 constrains W_δ(s_φ, s'_φ) only through the
    values of the successors s' ∈ s'_φ with p(s' | s, a) > 0 for some s ∈ s_φ and some a; the
    best choice is the midpoint of their range, and δ is the largest half-range.

    Args:
        mdp: the ground model M.
        mapping: φ from M's states to the abstract states.
        values: V* of M.

    Example:
        Two ground states in block 0 lead to block 1's states with values 0.2 and 0.6:

        >>> m = TabularMDP.from_transitions(4, 1, [
        ...     (0, 0, 2, 1.0, 0.0, False), (1, 0, 3, 1.0, 0.0, False),
        ...     (2, 0, 2, 1.0, 0.0, False), (3, 0, 3, 1.0, 0.0, False)], initial=[1, 0, 0, 0])
        >>> va = abstract_value_approximation(m, TabularMapping([0, 0, 1, 1], 2),
        ...                                   np.array([0.0, 0.0, 0.2, 0.6]))
        >>> round(va.delta, 6), round(float(va.W[0, 1]), 6), va.pair, va.witnesses
        (0.2, 0.4, (0, 1), (2, 3))
    """
    _check_mapping(mdp, mapping)
    v = _values("values", values, mdp.n_states)
    phi = mapping.phi
    src = _sources(mdp)
    u = successor_values(mdp, v)
    b_from, b_to = phi[src], phi[mdp.next_state]
    cross = (mdp.prob > 0) & (b_from != b_to)
    n = mapping.n_abstract
    check_memory(f"the ({n}, {n}) tables of W_δ (Def. 3)", 48.0 * n * n,
                 "skip δ (--no-quality), or take δ alone from analysis.frontier.frontier_delta")
    low = np.full(n * n, np.inf)
    high = np.full(n * n, -np.inf)
    key = b_from[cross] * n + b_to[cross]
    np.minimum.at(low, key, u[cross])
    np.maximum.at(high, key, u[cross])
    empty = ~np.isfinite(low)
    low[empty] = np.nan
    high[empty] = np.nan
    low2, high2 = low.reshape(n, n), high.reshape(n, n)
    half = np.where(empty.reshape(n, n), -1.0, (high2 - low2) / 2.0)
    W = (low2 + high2) / 2.0
    if not cross.any():
        return ValueApproximation(0.0, W, low2, high2, None, None)
    flat = int(np.argmax(half))
    if half.flat[flat] <= 0.0:
        return ValueApproximation(0.0, W, low2, high2, None, None)
    pair = (flat // n, flat % n)
    # The successors that realise the range, to point the user at the frontier at fault.
    idx = np.flatnonzero(cross & (b_from == pair[0]) & (b_to == pair[1]))
    s_lo = int(mdp.next_state[idx[np.argmin(u[idx])]])
    s_hi = int(mdp.next_state[idx[np.argmax(u[idx])]])
    return ValueApproximation(float(half[pair]), W, low2, high2, pair, (s_lo, s_hi))


# ---------------------------------------------------------------------------------- ε
def _block_chain(mdp: TabularMDP, mapping: TabularMapping, pi: FloatArray, block: IntArray
                 ) -> tuple[FloatArray, FloatArray]:
    """(M, E) of one block under a stochastic policy.

    M[i, j]: probability of moving from block state i to block state j without terminating;
    E[i, b]: probability of entering block b ≠ this one in one step (terminating or not). Mass
    on states that can reach no exit is dropped: it never contributes to any p(s'_φ, k).
    """
    n_b = block.size
    local = np.full(mdp.n_states, -1, dtype=np.int64)
    local[block] = np.arange(n_b)
    src = _sources(mdp)
    acts = _actions(mdp)
    w = pi[src, acts] * mdp.prob
    from_b = local[src] >= 0
    this = mapping.phi[block[0]]
    to_b = mapping.phi[mdp.next_state]
    inner = from_b & (to_b == this) & ~mdp.terminated & (w > 0)
    outer = from_b & (to_b != this) & (w > 0)
    M = np.zeros((n_b, n_b))
    np.add.at(M, (local[src[inner]], local[mdp.next_state[inner]]), w[inner])
    E = np.zeros((n_b, mapping.n_abstract))
    np.add.at(E, (local[src[outer]], to_b[outer]), w[outer])
    # States that can reach an exit through M (backward closure from the exiting states).
    alive = E.sum(axis=1) > 0
    while True:
        grown = alive | ((M > 0) & alive[None, :]).any(axis=1)
        if (grown == alive).all():
            break
        alive = grown
    M[:, ~alive] = 0.0
    return M, E


def exit_probabilities(mdp: TabularMDP, mapping: TabularMapping, policy: np.ndarray,
                       state: int, tol: float = EXIT_TOL, max_steps: int = 1_000_000
                       ) -> FloatArray:
    """p(s'_φ, k | s, ρ) for k = 0, 1, ... (the probabilities of Lemma 1 and Assumption 5).

    The probability of staying k steps inside φ(s) (s_1, ..., s_k ∈ φ(s)) and then entering
    s'_φ at step k + 1, by the absorbing-chain recursion x_{k+1} = x_k M, p_k = x_k E, until the
    mass that can still leave the block is below ``tol``.

    Args:
        mdp: the ground model.
        mapping: φ.
        policy: ρ, deterministic (S,) or stochastic (S, A).
        state: the start state s.
        tol: stop when the remaining mass is below this.
        max_steps: raise if the recursion needs more steps.

    Returns:
        Array (K, n_abstract); column φ(s) is zero.

    Example:
        Block {0, 1}: from 0 the action reaches 1; from 1 it leaves to block {2} w.p. 1/2.

        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 1, 0.5, 0.0, False),
        ...     (1, 0, 2, 0.5, 1.0, True), (2, 0, 2, 1.0, 0.0, True)], initial=[1, 0, 0])
        >>> p = exit_probabilities(m, TabularMapping([0, 0, 1], 2), np.array([0, 0, 0]), 0)
        >>> p[:4, 1].tolist()
        [0.0, 0.5, 0.25, 0.125]
    """
    _check_mapping(mdp, mapping)
    pi = as_stochastic(mdp, np.asarray(policy))
    if not 0 <= int(state) < mdp.n_states:
        raise AbshapeError(f"state {state} is out of range [0, {mdp.n_states})")
    block = mapping.block(mapping(int(state)))
    M, E = _block_chain(mdp, mapping, pi, block)
    x = np.zeros(block.size)
    x[int(np.searchsorted(block, int(state)))] = 1.0
    rows = []
    for _ in range(max_steps):
        rows.append(x @ E)
        x = x @ M
        if x.sum() < tol:
            return np.array(rows)
    raise AbshapeError(f"the exit recursion from state {state} needed more than {max_steps} steps")


@dataclass(frozen=True)
class ExitDeviation:
    """ε of Assumption 5 (Eq. 16) between two policies, and where it is attained.

    Attributes:
        epsilon: max over s, s'_φ ≠ φ(s), k of |p(s'_φ, k | s, ρ_1) − p(s'_φ, k | s, ρ_2)|.
        state: the ground state s that attains it (None if ε = 0).
        block: the block s'_φ (None if ε = 0).
        k: the step k (None if ε = 0).
        steps: the longest recursion run over all blocks.
    """

    epsilon: float
    state: int | None
    block: int | None
    k: int | None
    steps: int


def exit_deviation(mdp: TabularMDP, mapping: TabularMapping, policy_1: np.ndarray,
                   policy_2: np.ndarray, tol: float = EXIT_TOL, max_steps: int = 1_000_000
                   ) -> ExitDeviation:
    """ε of Assumption 5 for two policies (ρ* and ρ^{b*}), exactly.

    Each block runs the recursion of :func:`exit_probabilities` for all its states at once,
    under both policies. It stops when the mass still inside is below ``tol``, or earlier once
    that mass is at most the ε found so far: since p(s'_φ, k) never exceeds the mass inside at
    step k, no later step can raise ε, so the result is the same. Blocks where the two policies
    agree contribute 0 and are skipped.

    Example:
        From state 0 (block {0, 1}), policy 1 leaves at once, policy 2 goes through state 1:

        >>> m = TabularMDP.from_transitions(3, 2, [
        ...     (0, 0, 2, 1.0, 1.0, True), (0, 1, 1, 1.0, 0.0, False),
        ...     (1, 0, 2, 1.0, 1.0, True), (1, 1, 2, 1.0, 1.0, True),
        ...     (2, 0, 2, 1.0, 0.0, True), (2, 1, 2, 1.0, 0.0, True)], initial=[1, 0, 0])
        >>> d = exit_deviation(m, TabularMapping([0, 0, 1], 2), np.array([0, 0, 0]),
        ...                    np.array([1, 0, 0]))
        >>> d.epsilon, d.state, d.block, d.k
        (1.0, 0, 1, 0)
    """
    _check_mapping(mdp, mapping)
    pi_1 = as_stochastic(mdp, np.asarray(policy_1))
    pi_2 = as_stochastic(mdp, np.asarray(policy_2))
    best = 0.0
    where: tuple[int | None, int | None, int | None] = (None, None, None)
    longest = 0
    for b in range(mapping.n_abstract):
        block = mapping.block(b)
        if block.size == 0 or np.array_equal(pi_1[block], pi_2[block]):
            continue
        M1, E1 = _block_chain(mdp, mapping, pi_1, block)
        M2, E2 = _block_chain(mdp, mapping, pi_2, block)
        X1 = np.eye(block.size)
        X2 = np.eye(block.size)
        for k in range(max_steps):
            diff = np.abs(X1 @ E1 - X2 @ E2)
            i, j = np.unravel_index(int(np.argmax(diff)), diff.shape)
            if diff[i, j] > best:
                best, where = float(diff[i, j]), (int(block[i]), int(j), k)
            X1 = X1 @ M1
            X2 = X2 @ M2
            inside = max(float(X1.sum(axis=1).max()), float(X2.sum(axis=1).max()))
            if inside < tol or inside <= best:
                longest = max(longest, k + 1)
                break
        else:
            raise AbshapeError(
                f"the exit recursion of block {b} needed more than {max_steps} steps"
            )
    return ExitDeviation(best, where[0], where[1], where[2], longest)


# ---------------------------------------------------------------------------------- M^b
def truncation_hazard(time_limit: int | None) -> float:
    """The per-step truncation probability h = 1 / T of a memoryless time limit of mean T.

    Example:
        >>> truncation_hazard(100), truncation_hazard(None)
        (0.01, 0.0)
    """
    if time_limit is None:
        return 0.0
    if int(time_limit) != time_limit or time_limit < 1:
        raise AbshapeError(f"time_limit is {time_limit}; it must be an integer >= 1 or None")
    return 1.0 / float(time_limit)


def biased_mdp(mdp: TabularMDP, potential: FloatArray, time_limit: int | None,
               end_mode: str = "kept", truncation_end_mode: str | None = None) -> TabularMDP:
    """The biased MDP M^b of Definition 1 with its episode ends made explicit.

    Rewards are R + F, F = γ Φ(s') − Φ(s) (Eq. 1). After every step that does not terminate,
    the episode is truncated with probability h = 1/T (:func:`truncation_hazard`); at a
    truncation or termination the last potential is kept (F as above, the paper's biased
    shaping) or zeroed (F = −Φ(s), return-invariant). A truncation is a terminating transition
    of M^b: its successor is not bootstrapped. So each transition of M splits into a continuing
    entry (probability p (1 − h)) and a truncated one (p h).

    Args:
        mdp: the ground model M.
        potential: Φ over M's states (Eq. 3: V*_φ ∘ φ).
        time_limit: T, the mean episode length cap; None for no truncation.
        end_mode: ``"kept"`` or ``"zeroed"``: at terminations, and at truncations unless
            ``truncation_end_mode`` is given.
        truncation_end_mode: ``"kept"``, ``"zeroed"`` or None (``end_mode``): the potential
            at the truncated entries (:func:`abshape.shaping.shaping_bonus` with
            ``truncated``, as the learners of ``TabularConfig.truncation_end_mode``).

    Example:
        A state with a self-loop: kept potential 1 at truncation makes loitering worth
        Σ_t (γ(1-h))^t γ h Φ − Φ.

        >>> m = TabularMDP.from_transitions(1, 1, [(0, 0, 0, 1.0, 0.0, False)], [1], 0.5)
        >>> b = biased_mdp(m, np.array([1.0]), time_limit=2)
        >>> b.nnz, round(float(value_iteration(b).values[0]), 6)   # 0.25/0.75 - 1
        (2, -0.666667)
    """
    pot = _values("potential", potential, mdp.n_states)
    h = truncation_hazard(time_limit)
    mode = end_mode_code(end_mode)
    t_mode = mode if truncation_end_mode is None else end_mode_code(truncation_end_mode)
    gamma = mdp.gamma
    src = _sources(mdp)
    shaped = mdp.reward + shaping_bonus_array(pot[src], pot[mdp.next_state], gamma, False, mode)
    ended = mdp.reward + shaping_bonus_array(pot[src], pot[mdp.next_state], gamma, True, mode)
    cut = mdp.reward + shaping_bonus_array(pot[src], pot[mdp.next_state], gamma, True, mode,
                                           True, t_mode)
    term = mdp.terminated
    split = ~term & (h > 0)
    # Entry k becomes [continuing, truncated] when split, else one entry.
    copies = 1 + split.astype(np.int64)
    nxt = np.repeat(mdp.next_state, copies)
    first = np.cumsum(copies) - copies
    prob = np.repeat(mdp.prob, copies)
    rew = np.repeat(np.where(term, ended, shaped), copies)
    trm = np.repeat(term, copies)
    cont = first[split]
    prob[cont] *= 1.0 - h
    prob[cont + 1] *= h
    rew[cont + 1] = cut[split]
    trm[cont + 1] = True
    sa = np.repeat(np.arange(mdp.n_states * mdp.n_actions), np.diff(mdp.ptr))
    per_pair = np.bincount(sa, weights=copies, minlength=mdp.n_states * mdp.n_actions)
    ptr = np.concatenate([[0], np.cumsum(per_pair.astype(np.int64))])
    return TabularMDP(mdp.n_states, mdp.n_actions, ptr, nxt, prob, rew, trm, mdp.initial, gamma,
                      mdp.state_names, mdp.action_names)


def aligned_greedy(q_1: FloatArray, q_2: FloatArray, tie_tol: float = TIE_TOL
                   ) -> tuple[IntArray, IntArray]:
    """Deterministic greedy policies of two Q tables that agree wherever their ties allow.

    Per state: if the two sets of optimal actions (within ``tie_tol`` of the best) intersect,
    both take the lowest shared action; otherwise each takes its own lowest optimal action.

    Example:
        >>> a, b = aligned_greedy(np.array([[1.0, 1.0], [0.0, 1.0]]),
        ...                       np.array([[0.0, 2.0], [2.0, 2.0]]))
        >>> a.tolist(), b.tolist()
        ([1, 1], [1, 1])
    """
    opt_1 = q_1 >= q_1.max(axis=1, keepdims=True) - tie_tol
    opt_2 = q_2 >= q_2.max(axis=1, keepdims=True) - tie_tol
    both = opt_1 & opt_2
    shared = both.any(axis=1)
    p1 = np.where(shared, np.argmax(both, axis=1), np.argmax(opt_1, axis=1))
    p2 = np.where(shared, np.argmax(both, axis=1), np.argmax(opt_2, axis=1))
    return p1.astype(np.int64), p2.astype(np.int64)


def biased_horizon_policies(mdp: TabularMDP, potential: FloatArray, time_limit: int,
                            end_mode: str = "kept", prefer: IntArray | None = None,
                            tie_tol: float = TIE_TOL, truncation_end_mode: str | None = None
                            ) -> IntArray:
    """The optimal non-stationary policy of M^b under a *fixed* time limit T, by backward induction.

    This is the exact biased objective of episodes truncated after T steps (Eq. 4):
    E[G + γ^n Φ(s_n) − Φ(s_0)], n = min(τ, T), with Φ(s_n) zeroed at ends in ``"zeroed"`` mode.
    The last step uses the rewards of an episode end (:func:`biased_mdp` with T = 1), the
    others the shaped rewards without truncation. It complements the stationary model of
    :func:`biased_mdp`: here ρ^{b*}_t depends on the step t.

    Args:
        mdp: the ground model M.
        potential: Φ over M's states.
        time_limit: T.
        end_mode: ``"kept"`` or ``"zeroed"``.
        prefer: a policy (S,) to follow wherever its action is among the optimal ones (ρ*,
            to keep tie-breaking differences out of comparisons); else the lowest optimal action.
        tie_tol: Q-values within this are ties.
        truncation_end_mode: the end mode at the time limit (None: ``end_mode``).

    Returns:
        (T, S) int array: row t is the action taken t steps into an episode.

    Example:
        From state 0 (γ = 0.5) the goal pays 1 − Φ(0); staying until the time limit pays
        γ Φ(0) − Φ(0) on the last step. With Φ(0) = 1 the goal wins at every step; with
        Φ(0) = 3 (an abstraction that overrates the state) staying wins on the last step only.

        >>> m = TabularMDP.from_transitions(2, 2, [
        ...     (0, 0, 1, 1.0, 1.0, True), (0, 1, 0, 1.0, 0.0, False),
        ...     (1, 0, 1, 1.0, 0.0, True), (1, 1, 1, 1.0, 0.0, True)], initial=[1, 0], gamma=0.5)
        >>> biased_horizon_policies(m, np.array([1.0, 0.0]), 3)[:, 0].tolist()
        [0, 0, 0]
        >>> biased_horizon_policies(m, np.array([3.0, 0.0]), 3)[:, 0].tolist()
        [0, 0, 1]
    """
    return biased_horizon_plan(mdp, potential, time_limit, end_mode, prefer, tie_tol,
                               truncation_end_mode).full()


def biased_horizon_plan(mdp: TabularMDP, potential: FloatArray, time_limit: int,
                        end_mode: str = "kept", prefer: IntArray | None = None,
                        tie_tol: float = TIE_TOL, truncation_end_mode: str | None = None
                        ) -> HorizonPlan:
    """:func:`biased_horizon_policies` in compact form: the steps before the values settle.

    The induction stops, bit-identically, once a step repeats (:mod:`abshape.analysis.horizon`),
    so a time limit of 10⁷ costs what the settling costs.
    """
    if int(time_limit) != time_limit or time_limit < 1:
        raise AbshapeError(f"time_limit is {time_limit}; it must be an integer >= 1")
    middle = biased_mdp(mdp, potential, None, end_mode)
    last = biased_mdp(mdp, potential, 1, end_mode, truncation_end_mode)
    return horizon_plan(middle, last, int(time_limit), prefer, tie_tol)


def nonstationary_values(mdp: TabularMDP, policies: IntArray, tail_values: FloatArray
                         ) -> FloatArray:
    """V on M of following ``policies[0], policies[1], ...`` and then a tail worth ``tail_values``.

    Example:
        >>> m = TabularMDP.from_transitions(2, 1, [
        ...     (0, 0, 1, 1.0, 1.0, True), (1, 0, 1, 1.0, 0.0, True)], initial=[1, 0], gamma=0.5)
        >>> nonstationary_values(m, np.zeros((2, 2), dtype=np.int64), np.zeros(2)).tolist()
        [1.0, 0.0]
    """
    v = _values("tail_values", tail_values, mdp.n_states)
    rows = np.arange(mdp.n_states)
    for pol in np.asarray(policies)[::-1]:
        v = q_from_values(mdp, v)[rows, pol]
    return v


# ---------------------------------------------------------------------------------- bound, loss
def theorem1_bound(epsilon: float, delta: float, gamma: float, n_abstract: int) -> float:
    """The Theorem 1 bound (Eq. 17): (ε + γ |S_φ| (ε + εδ + 2δ)) / (1 − γ)².

    Example:
        >>> theorem1_bound(0.0, 0.0, 0.9, 4), round(theorem1_bound(0.1, 0.0, 0.5, 2), 6)
        (0.0, 0.8)
    """
    if not 0.0 <= gamma <= 1.0:
        raise AbshapeError(f"gamma is {gamma}; it must be in [0, 1]")
    num = epsilon + gamma * n_abstract * (epsilon + epsilon * delta + 2.0 * delta)
    if gamma == 1.0:
        return 0.0 if num == 0.0 else math.inf
    return float(num / (1.0 - gamma) ** 2)


@dataclass(frozen=True)
class ValueLoss:
    """max_s |V*(s) − V^ρ(s)| on M (Def. 4, Eq. 15) and the per-state gaps.

    Attributes:
        loss: the maximum gap.
        state: the state attaining it.
        gaps: V*(s) − V^ρ(s), shape (S,).
        policy_values: V^ρ on M, shape (S,).
    """

    loss: float
    state: int
    gaps: FloatArray
    policy_values: FloatArray


def value_loss(mdp: TabularMDP, policy: np.ndarray, values: FloatArray | None = None
               ) -> ValueLoss:
    """The loss of executing ``policy`` on M instead of an optimal one (Def. 4, Eq. 15).

    V^ρ is the exact infinite-horizon value on M (no shaping, no time limit), by a sparse solve.

    Args:
        mdp: the ground model M.
        policy: deterministic (S,) or stochastic (S, A).
        values: V* of M (computed if None).

    Example:
        >>> m = TabularMDP.from_transitions(2, 2, [
        ...     (0, 0, 1, 1.0, 1.0, True), (0, 1, 0, 1.0, 0.0, False),
        ...     (1, 0, 1, 1.0, 0.0, True), (1, 1, 1, 1.0, 0.0, True)], initial=[1, 0], gamma=0.9)
        >>> vl = value_loss(m, np.array([1, 0]))
        >>> vl.loss, vl.state
        (1.0, 0)
    """
    v = value_iteration(mdp, tol=VI_TOL).values if values is None else values
    v = _values("values", v, mdp.n_states)
    v_pi = policy_evaluation(mdp, np.asarray(policy))
    gaps = v - v_pi
    s = int(np.argmax(np.abs(gaps)))
    return ValueLoss(float(abs(gaps[s])), s, gaps, v_pi)


def greedy_value_loss(mdp: TabularMDP, q_values: FloatArray, values: FloatArray | None = None,
                      tie_tol: float = 0.0) -> ValueLoss:
    """The loss of the greedy policy of a learned Q table (e.g. ``RunResult.q_active``) on M.

    The greedy policy is uniform over tied best actions (:func:`abshape.mdp.greedy_policy`), as
    greedy rollouts with random tie-breaking act, so unvisited states count as a random walk.

    Example:
        >>> m = TabularMDP.from_transitions(2, 2, [
        ...     (0, 0, 1, 1.0, 1.0, True), (0, 1, 0, 1.0, 0.0, False),
        ...     (1, 0, 1, 1.0, 0.0, True), (1, 1, 1, 1.0, 0.0, True)], initial=[1, 0], gamma=0.5)
        >>> round(greedy_value_loss(m, np.zeros((2, 2))).loss, 6)   # 1 - 0.5 / (1 - 0.25)
        0.333333
    """
    q = np.asarray(q_values, dtype=np.float64)
    if q.shape != (mdp.n_states, mdp.n_actions):
        raise AbshapeError(
            f"the Q table has shape {q.shape}, expected ({mdp.n_states}, {mdp.n_actions})"
        )
    return value_loss(mdp, greedy_policy(q, tie_tol), values)


def learned_policy_check(mdp: TabularMDP, q_tables: dict[str, np.ndarray | None],
                         values: FloatArray | None = None) -> dict[str, float | None]:
    """Losses on M of the greedy policies of learned tables (the empirical check of Def. 4).

    For each named table (e.g. ``{"active": run.q_active, "passive": run.q_passive}``) gives
    ``<name>_loss`` (max over states, see :func:`greedy_value_loss`) and ``<name>_start_gap``
    (V* − V^ρ at the start state, None without a single start); None tables give None.

    Example:
        >>> m = TabularMDP.from_transitions(2, 2, [
        ...     (0, 0, 1, 1.0, 1.0, True), (0, 1, 0, 1.0, 0.0, False),
        ...     (1, 0, 1, 1.0, 0.0, True), (1, 1, 1, 1.0, 0.0, True)], initial=[1, 0], gamma=0.5)
        >>> check = learned_policy_check(m, {"active": np.array([[0.0, 1.0], [0.0, 0.0]]),
        ...                                  "passive": None})
        >>> check["active_loss"], check["active_start_gap"], check["passive_loss"]
        (1.0, 1.0, None)
    """
    if values is None:
        values = policy_evaluation(mdp, value_iteration(mdp, tol=VI_TOL).policy)
    v = values
    start = int(np.argmax(mdp.initial)) if np.count_nonzero(mdp.initial) == 1 else None
    out: dict[str, float | None] = {}
    for name, q in q_tables.items():
        if q is None:
            out[f"{name}_loss"] = out[f"{name}_start_gap"] = None
            continue
        vl = greedy_value_loss(mdp, q, v)
        out[f"{name}_loss"] = vl.loss
        out[f"{name}_start_gap"] = None if start is None else float(vl.gaps[start])
    return out


# ---------------------------------------------------------------------------------- report
@dataclass(frozen=True)
class AbstractionReport:
    """Everything the analysis computes for one (M, M_φ, φ), JSON-ready via :meth:`to_dict`.

    Scalars are the paper's quantities; arrays (per ground state) feed the figures and are left
    out of :meth:`to_dict` unless asked for. State and block fields hold indices; the ``*_name``
    fields their names where the models have them.
    """

    name: str
    gamma: float
    abstract_gamma: float
    n_ground: int
    n_abstract: int
    n_actions: int
    time_limit: int | None
    truncation_hazard: float
    end_mode: str
    goal_consistent: bool
    goal_message: str
    goals_outside: tuple[int, ...]
    non_goals_inside: tuple[int, ...]
    goal_mdp_problems: tuple[str, ...]
    delta: float
    delta_pair: tuple[int, int] | None
    delta_pair_names: tuple[str, str] | None
    delta_witnesses: tuple[int, int] | None
    epsilon: float
    epsilon_state: int | None
    epsilon_block: int | None
    epsilon_k: int | None
    bound: float
    value_loss: float
    value_loss_state: int | None
    policies_differ: int
    start_value: float | None
    start_value_biased_policy: float | None
    horizon_value_loss: float | None = None
    horizon_differ_first: int | None = None
    horizon_differ_max: int | None = None
    horizon_steps_differ: int | None = None
    horizon_first_differing_step: int | None = None
    state_names: tuple[str, ...] | None = None
    abstract_names: tuple[str, ...] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    values: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    potential: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    abstract_values: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    policy_optimal: IntArray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    policy_biased: IntArray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    gaps: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    W: FloatArray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)

    def state_name(self, s: int | None) -> str | None:
        """The name of ground state ``s`` (its index if unnamed)."""
        if s is None:
            return None
        return self.state_names[s] if self.state_names is not None else str(s)

    def block_name(self, b: int | None) -> str | None:
        """The name of abstract state ``b`` (its index if unnamed)."""
        if b is None:
            return None
        return self.abstract_names[b] if self.abstract_names is not None else str(b)

    def to_dict(self, arrays: bool = False) -> dict[str, Any]:
        """A JSON-ready dict (plain floats, ints, strings, lists; inf as the string "inf").

        Args:
            arrays: also include the per-state arrays and W (lists; NaN as None).
        """
        d: dict[str, Any] = {
            "name": self.name,
            "goal_consistent": self.goal_consistent,
            "delta": self.delta,
            "epsilon": self.epsilon,
            "bound": _json_float(self.bound),
            "value_loss": self.value_loss,
            "gamma": self.gamma,
            "abstract_gamma": self.abstract_gamma,
            "n_ground": self.n_ground,
            "n_abstract": self.n_abstract,
            "n_actions": self.n_actions,
            "time_limit": self.time_limit,
            "truncation_hazard": self.truncation_hazard,
            "end_mode": self.end_mode,
            "goal_message": self.goal_message,
            "goals_outside": [self.state_name(s) for s in self.goals_outside],
            "non_goals_inside": [self.state_name(s) for s in self.non_goals_inside],
            "goal_mdp_problems": list(self.goal_mdp_problems),
            "delta_pair": None if self.delta_pair is None else [
                self.block_name(self.delta_pair[0]), self.block_name(self.delta_pair[1])],
            "delta_witnesses": None if self.delta_witnesses is None else [
                self.state_name(s) for s in self.delta_witnesses],
            "epsilon_at": None if self.epsilon_state is None else {
                "state": self.state_name(self.epsilon_state),
                "block": self.block_name(self.epsilon_block),
                "k": self.epsilon_k,
            },
            "value_loss_state": self.state_name(self.value_loss_state),
            "policies_differ": self.policies_differ,
            "start_value": self.start_value,
            "start_value_biased_policy": self.start_value_biased_policy,
            "fixed_time_limit": None if self.horizon_value_loss is None else {
                "value_loss": self.horizon_value_loss,
                "policies_differ_first_step": self.horizon_differ_first,
                "policies_differ_max": self.horizon_differ_max,
                "steps_with_differences": self.horizon_steps_differ,
                "first_differing_step": self.horizon_first_differing_step,
            },
            **self.extra,
        }
        if arrays:
            d.update(
                values=_json_list(self.values), potential=_json_list(self.potential),
                abstract_values=_json_list(self.abstract_values),
                policy_optimal=self.policy_optimal.tolist(),
                policy_biased=self.policy_biased.tolist(), gaps=_json_list(self.gaps),
                W=[_json_list(row) for row in self.W],
            )
        return d

    def to_markdown(self) -> str:
        """A readable table of the quantities, with the states and blocks that set them."""
        rows = [
            ("goal consistent (Assumption 4)",
             "yes" if self.goal_consistent else f"**no**: {self.goal_message}"),
            ("δ (Def. 3)", f"{self.delta:.4g}" + (
                f" (pair {self.block_name(self.delta_pair[0])} → "
                f"{self.block_name(self.delta_pair[1])})" if self.delta_pair else "")),
            ("ε (Assumption 5)", f"{self.epsilon:.4g}" + (
                f" (from {self.state_name(self.epsilon_state)} into "
                f"{self.block_name(self.epsilon_block)} after k = {self.epsilon_k})"
                if self.epsilon_state is not None else "")),
            ("Theorem 1 bound (Eq. 17)", f"{self.bound:.4g}"),
            ("value loss L (Def. 4)", f"{self.value_loss:.4g}" + (
                f" (at {self.state_name(self.value_loss_state)})"
                if self.value_loss > 0 else "")),
            ("states where ρ* ≠ ρ^{b*}", str(self.policies_differ)),
            ("V*(start), V^{ρ^{b*}}(start)",
             "-" if self.start_value is None else
             f"{self.start_value:.4g}, {self.start_value_biased_policy:.4g}"),
            ("ground states, abstract states, actions",
             f"{self.n_ground}, {self.n_abstract}, {self.n_actions}"),
            ("γ, γ_φ", f"{self.gamma:g}, {self.abstract_gamma:g}"),
            ("biased episode ends", _ends_text(self.time_limit, self.end_mode)),
        ]
        if self.horizon_value_loss is not None:
            rows.append((
                f"fixed time limit {self.time_limit} (non-stationary ρ^{{b*}}_t)",
                f"loss {self.horizon_value_loss:.4g}; ρ^{{b*}}_0 ≠ ρ* in "
                f"{self.horizon_differ_first} states, at most {self.horizon_differ_max} at one "
                f"step, {self.horizon_steps_differ} of {self.time_limit} steps differ"
                + ("" if self.horizon_first_differing_step is None else
                   f" (from step {self.horizon_first_differing_step})")))
        if self.goal_mdp_problems:
            rows.append(("Goal MDP (Def. 2)", "; ".join(self.goal_mdp_problems)))
        lines = [f"### {self.name}", "", "| quantity | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in rows]
        return "\n".join(lines) + "\n"


def analyze(ground: TabularMDP, abstract: TabularMDP, mapping: TabularMapping,
            time_limit: int | None, end_mode: str = "kept",
            ground_goals: Sequence[bool] | np.ndarray | None = None,
            abstract_goals: Sequence[bool] | np.ndarray | None = None,
            name: str = "abstraction", tie_tol: float = TIE_TOL) -> AbstractionReport:
    """Goal consistency, δ, ε, the Theorem 1 bound and the value loss of one abstraction.

    Args:
        ground: M.
        abstract: M_φ.
        mapping: φ from M's states to M_φ's.
        time_limit: T of the biased MDP's episodes (see :func:`biased_mdp`); None: no limit.
        end_mode: ``"kept"`` (the paper's biased shaping) or ``"zeroed"``.
        ground_goals: mask of G (default: :func:`goal_states`).
        abstract_goals: mask of G_φ (default: :func:`goal_states` of M_φ).
        name: a label for the report.
        tie_tol: Q-values within this are ties (:func:`aligned_greedy`).

    Example:
        An exact abstraction of a chain 0 → 1 → 2 (goal), one state per block:

        >>> m = TabularMDP.from_transitions(3, 1, [
        ...     (0, 0, 1, 1.0, 0.0, False), (1, 0, 2, 1.0, 1.0, True), (2, 0, 2, 1.0, 0.0, True)],
        ...     initial=[1, 0, 0], gamma=0.9)
        >>> r = analyze(m, m, TabularMapping([0, 1, 2], 3), time_limit=10)
        >>> r.goal_consistent, r.delta, r.epsilon, r.bound, r.value_loss
        (True, 0.0, 0.0, 0.0, 0.0)
    """
    _check_mapping(ground, mapping)
    if abstract.n_states != mapping.n_abstract:
        raise AbshapeError(
            f"the abstract MDP has {abstract.n_states} states but the mapping targets "
            f"{mapping.n_abstract}"
        )
    g = goal_states(ground) if ground_goals is None else _mask(
        "ground_goals", ground_goals, ground.n_states)
    ga = goal_states(abstract) if abstract_goals is None else _mask(
        "abstract_goals", abstract_goals, abstract.n_states)
    consistency = goal_consistency(mapping, g, ga)

    sol = value_iteration(ground, tol=VI_TOL)
    abs_sol = value_iteration(abstract, tol=VI_TOL)
    potential = mapping.potential(abs_sol.values)
    biased = biased_mdp(ground, potential, time_limit, end_mode)
    b_sol = value_iteration(biased, tol=VI_TOL)
    rho, rho_b = aligned_greedy(sol.q_values, b_sol.q_values, tie_tol)
    # V* = V^{ρ*} by an exact solve, not value iteration's tolerance: where ρ^{b*} = ρ* the
    # loss is then exactly 0, and equal values at a block's frontier give exactly δ = 0.
    v_star = policy_evaluation(ground, rho)

    approx = abstract_value_approximation(ground, mapping, v_star)
    dev = exit_deviation(ground, mapping, rho, rho_b)
    loss = value_loss(ground, rho_b, v_star)
    bound = theorem1_bound(dev.epsilon, approx.delta, ground.gamma, mapping.n_abstract)
    horizon: dict[str, Any] = {}
    if time_limit is not None:
        plan = biased_horizon_plan(ground, potential, time_limit, end_mode, prefer=rho,
                                   tie_tol=tie_tol)
        horizon = _horizon_stats(plan, rho, plan_values(ground, plan, v_star), v_star)
    problems = [f"ground: {p}" for p in goal_mdp_violations(ground, g, v_star)]
    problems += [f"abstract: {p}" for p in goal_mdp_violations(abstract, ga, abs_sol.values)]

    start = int(np.argmax(ground.initial)) if np.count_nonzero(ground.initial) == 1 else None
    names = ground.state_names
    abs_names = abstract.state_names
    pair_names = None if approx.pair is None else (
        _name(abs_names, approx.pair[0]), _name(abs_names, approx.pair[1]))
    return AbstractionReport(
        name=name, gamma=ground.gamma, abstract_gamma=abstract.gamma,
        n_ground=ground.n_states, n_abstract=mapping.n_abstract, n_actions=ground.n_actions,
        time_limit=time_limit, truncation_hazard=truncation_hazard(time_limit),
        end_mode=end_mode, goal_consistent=consistency.ok,
        goal_message=consistency.message(names),
        goals_outside=tuple(int(s) for s in consistency.goals_outside),
        non_goals_inside=tuple(int(s) for s in consistency.non_goals_inside),
        goal_mdp_problems=tuple(problems),
        delta=approx.delta, delta_pair=approx.pair, delta_pair_names=pair_names,
        delta_witnesses=approx.witnesses,
        epsilon=dev.epsilon, epsilon_state=dev.state, epsilon_block=dev.block,
        epsilon_k=dev.k, bound=bound, value_loss=loss.loss,
        value_loss_state=loss.state if loss.loss > 0 else None,
        policies_differ=int(np.count_nonzero(rho != rho_b)),
        start_value=None if start is None else float(v_star[start]),
        start_value_biased_policy=None if start is None else float(loss.policy_values[start]),
        state_names=names, abstract_names=abs_names, **horizon,
        values=v_star, potential=potential, abstract_values=abs_sol.values,
        policy_optimal=rho, policy_biased=rho_b, gaps=loss.gaps, W=approx.W,
    )


# ---------------------------------------------------------------------------------- helpers
def _horizon_stats(plan: HorizonPlan, rho: IntArray, v_h: FloatArray, v_star: FloatArray
                   ) -> dict[str, Any]:
    """The report's horizon keys: where the per-step policies differ from ρ*, and the loss."""
    stat, tail = plan.differ(rho)
    nonzero = np.flatnonzero(tail)
    first = 0 if stat else (plan.n_stationary + int(nonzero[0]) if nonzero.size else None)
    return {
        "horizon_value_loss": float(np.abs(v_star - v_h).max()),
        "horizon_differ_first": stat,
        "horizon_differ_max": max(stat, int(tail.max()) if tail.size else 0),
        "horizon_steps_differ": (plan.n_stationary if stat else 0) + int(nonzero.size),
        "horizon_first_differing_step": first,
    }


def _ends_text(time_limit: int | None, end_mode: str) -> str:
    if time_limit is None:
        return f"no time limit ({end_mode} potential at goals)"
    return (f"memoryless time limit of mean {time_limit} (h = 1/{time_limit}), "
            f"{end_mode} potential")


def _name(names: tuple[str, ...] | None, i: int) -> str:
    return names[i] if names is not None else str(i)


def _json_float(x: float) -> float | str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x)


def _json_list(a: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(x) else float(x) for x in np.asarray(a, dtype=float)]


def _sources(mdp: TabularMDP) -> IntArray:
    sa = np.repeat(np.arange(mdp.n_states * mdp.n_actions), np.diff(mdp.ptr))
    return (sa // mdp.n_actions).astype(np.int64)


def _actions(mdp: TabularMDP) -> IntArray:
    sa = np.repeat(np.arange(mdp.n_states * mdp.n_actions), np.diff(mdp.ptr))
    return (sa % mdp.n_actions).astype(np.int64)


def _action_of(mdp: TabularMDP, k: int) -> int:
    return int(_actions(mdp)[k])


def _check_mapping(mdp: TabularMDP, mapping: TabularMapping) -> None:
    if not isinstance(mapping, TabularMapping):
        raise AbshapeError(
            f"the analysis needs a TabularMapping, got {type(mapping).__name__}"
        )
    if mapping.n_ground != mdp.n_states:
        raise AbshapeError(
            f"the mapping is defined on {mapping.n_ground} states but the ground MDP has "
            f"{mdp.n_states}"
        )


def _mask(name: str, values: Sequence[bool] | np.ndarray, n: int) -> BoolArray:
    m = np.asarray(values, dtype=bool)
    if m.shape != (n,):
        raise AbshapeError(f"{name} has shape {m.shape}, expected ({n},)")
    return m


def _values(name: str, values: Sequence[float] | np.ndarray, n: int) -> FloatArray:
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (n,):
        raise AbshapeError(f"{name} has shape {v.shape}, expected ({n},)")
    if not np.all(np.isfinite(v)):
        raise AbshapeError(f"{name} holds NaN or inf")
    return v
