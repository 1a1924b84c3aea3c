"""The update rules on hand-computed values and fixed transition streams."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError

from abshape.agents.kernels import (
    DELAYED_FAIL,
    DELAYED_FAIL_STOP,
    DELAYED_IDLE,
    DELAYED_RESUME,
    DELAYED_SAMPLE,
    DELAYED_SUCCESS,
    active_passive_update,
    cumulative_probs,
    delayed_q_update,
    epsilon_greedy,
    greedy_action,
    linear_slope,
    linear_value,
    q_update,
    rng_below,
    rng_next,
    rng_uniform,
    sample_entry,
    seed_state,
    shaped_q_update,
    stack_state,
)
from abshape.core import AbshapeError
from abshape.shaping import KEPT, ZEROED, shaping_bonus


def test_q_update_hand_values() -> None:
    q = np.zeros((3, 2))
    q[1] = [0.5, 2.0]
    td = q_update(q, 0, 1, 1.0, 0.5, 1, 0.25)  # target 1 + 0.5 * 2 = 2
    assert td == 2.0
    assert q[0, 1] == 0.5
    td = q_update(q, 0, 1, 1.0, 0.0, 1, 0.5)  # no bootstrap: target 1
    assert td == 0.5 and q[0, 1] == 0.75
    assert q[1].tolist() == [0.5, 2.0] and q[2].tolist() == [0.0, 0.0]


def test_active_passive_update_splits_rewards() -> None:
    qa, qp = np.zeros((2, 2)), np.zeros((2, 2))
    qa[1], qp[1] = [1.0, 0.0], [0.0, 4.0]
    f = active_passive_update(qa, qp, 0, 0, 0.5, 1, 0.25, 0.75, 0.5, False, KEPT, 0.5, 0.5, 1.0)
    assert f == 0.5 * 0.75 - 0.25
    assert qa[0, 0] == 0.5 + f + 0.5 * 1.0  # active: r + F + γ max Qa(s')
    assert qp[0, 0] == 0.5 + 0.5 * 4.0      # passive: r + γ max Qp(s')


def test_rng_is_seeded_and_uniform() -> None:
    a, b = seed_state(3), seed_state(3)
    xs = [rng_uniform(a) for _ in range(5)]
    assert xs == [rng_uniform(b) for _ in range(5)]
    assert xs != [rng_uniform(seed_state(4)) for _ in range(5)]
    assert not np.array_equal(seed_state(3, 0), seed_state(3, 1))
    st = seed_state(0)
    n = 60_000
    counts = np.bincount([rng_below(st, 6) for _ in range(n)], minlength=6)
    chi2 = float(((counts - n / 6) ** 2 / (n / 6)).sum())
    assert chi2 < 25.0  # 5 dof: P(chi2 > 25) < 1e-4
    with pytest.raises(AbshapeError, match="seed"):
        seed_state(-1)


@njit
def _draws_from_a_stack_copy(state, n):  # type: ignore[no-untyped-def]
    local = stack_state(state)
    out = np.empty(n, np.uint64)
    for i in range(n):
        out[i] = rng_next(local)
    for i in range(4):
        state[i] = local[i]
    return out


def test_a_stack_copy_of_the_state_draws_the_same_stream() -> None:
    """The engine's generator on its stack copy: the draws of the array itself, bit for bit,
    and the state written back is the array's after as many draws."""
    on_array, on_stack = seed_state(5), seed_state(5)
    expected = [rng_next(on_array) for _ in range(40)]
    assert _draws_from_a_stack_copy(on_stack, 40).tolist() == expected
    assert on_stack.tolist() == on_array.tolist() != seed_state(5).tolist()
    with pytest.raises(TypingError):  # 4 contiguous words only: a strided view is refused
        _draws_from_a_stack_copy(np.zeros(8, np.uint64)[::2], 1)


def test_greedy_ties_are_uniform_and_argmax_is_exact() -> None:
    q = np.array([[1.0, 3.0, 3.0, 0.0, 3.0]])
    st = seed_state(1)
    picks = np.bincount([greedy_action(q, 0, st) for _ in range(30_000)], minlength=5)
    assert picks[0] == picks[3] == 0
    assert np.all(np.abs(picks[[1, 2, 4]] / 30_000 - 1 / 3) < 0.015)
    # without ties nothing is drawn: the generator state is left untouched
    st2 = seed_state(1)
    before = st2.copy()
    assert greedy_action(np.array([[0.0, -1.0, 2.0]]), 0, st2) == 2
    assert np.array_equal(st2, before)


def test_epsilon_greedy_frequencies() -> None:
    q = np.array([[0.0, 1.0, 0.5, 0.2]])
    st = seed_state(2)
    n = 40_000
    picks = np.bincount([epsilon_greedy(q, 0, 0.4, st) for _ in range(n)], minlength=4)
    expected = np.array([0.1, 0.7, 0.1, 0.1])  # ε/|A| each, plus 1 - ε on the greedy one
    assert np.all(np.abs(picks / n - expected) < 0.01)


def test_linear_schedule() -> None:
    def schedule(start: float, end: float, step: int, duration: int) -> float:
        return float(linear_value(start, linear_slope(start, end, duration), end, step,
                                  duration))

    assert schedule(1.0, 0.0, 0, 4) == 1.0
    assert schedule(1.0, 0.0, 1, 4) == 0.75
    assert schedule(1.0, 0.0, 4, 4) == 0.0
    assert schedule(0.5, 0.1, 100, 4) == 0.1
    slope = linear_slope(0.02, 0.002, 10)
    assert linear_value(0.02, slope, 0.002, 5, 10) == pytest.approx(0.011)
    assert linear_value(0.02, slope, 0.002, 10, 10) == 0.002
    # the interpreted source (the generic path) and the compiled one agree bit for bit
    assert linear_value.py_func(0.02, slope, 0.002, 7, 10) == linear_value(0.02, slope, 0.002,
                                                                           7, 10)


def test_sampling_matches_probabilities() -> None:
    ptr = np.array([0, 3, 4])
    prob = np.array([0.2, 0.5, 0.3, 1.0])
    cum = cumulative_probs(ptr, prob)
    assert cum[2] == 1.0 and cum[3] == 1.0
    st = seed_state(5)
    n = 50_000
    ks = np.bincount([sample_entry(ptr, cum, 0, st) for _ in range(n)], minlength=4)
    assert ks[3] == 0
    assert np.all(np.abs(ks[:3] / n - prob[:3]) < 0.01)
    assert {sample_entry(ptr, cum, 1, st) for _ in range(100)} == {3}


def _recorded_stream(rng: np.random.Generator, n_states: int, n_actions: int, n: int,
                     time_limit: int) -> list[tuple[int, int, float, int, bool, bool]]:
    """A fixed stream of transitions with terminations and truncations (any behaviour)."""
    out = []
    s, t = 0, 0
    for _ in range(n):
        a = int(rng.integers(n_actions))
        s2 = int(rng.integers(n_states))
        term = s2 == n_states - 1
        r = float(term)
        t += 1
        trunc = (not term) and t == time_limit
        out.append((s, a, r, s2, term, trunc))
        if term or trunc:
            s, t = int(rng.integers(n_states - 1)), 0
        else:
            s = s2
    return out


@pytest.mark.parametrize("dyadic", [True, False])
def test_wiewiora_equivalence_on_a_fixed_stream(dyadic: bool) -> None:
    """Wiewiora (2003): shaped Q-learning from Q0 and unshaped Q-learning from Q0 + Φ make
    identical updates when the potential is zeroed at termination and truncation bootstraps
    (there the kept F = γΦ(s') − Φ(s) plus γ max Q(s') is Q0 + Φ's bootstrap)."""
    rng = np.random.default_rng(0)
    S, A, gamma = 6, 3, (0.5 if dyadic else 0.93)
    if dyadic:  # every quantity a short dyadic fraction: floating point is exact
        phi = rng.integers(-8, 9, S) / 8.0
        n, alpha = 12, 0.5
    else:
        phi = rng.normal(size=S)
        n, alpha = 3000, 0.3
    q_shaped = np.zeros((S, A))
    q_init = np.zeros((S, A)) + phi[:, None]
    stream = _recorded_stream(rng, S, A, n, time_limit=4)
    assert any(tr[5] for tr in stream) and any(tr[4] for tr in stream)
    for s, a, r, s2, term, _trunc in stream:
        f = shaping_bonus(phi[s], phi[s2], gamma, term, ZEROED)  # zeroed at termination only
        disc = 0.0 if term else gamma  # truncation bootstraps
        td_shaped = q_update(q_shaped, s, a, r + f, disc, s2, alpha)
        td_init = q_update(q_init, s, a, r, disc, s2, alpha)
        if dyadic:
            assert td_shaped == td_init
            assert np.array_equal(q_shaped + phi[:, None], q_init)
        else:
            assert td_shaped == pytest.approx(td_init, abs=1e-12)
    np.testing.assert_allclose(q_shaped + phi[:, None], q_init, rtol=0, atol=1e-12)


def test_wiewiora_fails_if_truncation_does_not_bootstrap() -> None:
    """The counterpart: the active learner's default (no bootstrap at the time limit) is not a
    mere re-initialisation, so the identity must break on a stream with truncations."""
    rng = np.random.default_rng(1)
    S, A, gamma, alpha = 5, 2, 0.9, 0.5
    phi = rng.normal(size=S)
    q_shaped = np.zeros((S, A))
    q_init = phi[:, None] + np.zeros((S, A))
    for s, a, r, s2, term, trunc in _recorded_stream(rng, S, A, 500, time_limit=3):
        end = term or trunc
        shaped_q_update(q_shaped, s, a, r, s2, phi[s], phi[s2], gamma, end, KEPT,
                        0.0 if end else gamma, alpha)
        q_update(q_init, s, a, r, 0.0 if term else gamma, s2, alpha)
    assert np.abs(q_shaped + phi[:, None] - q_init).max() > 1e-3


def test_delayed_q_hand_worked_two_states() -> None:
    """Strehl et al. (2006) on a scripted 2-state stream, γ = 0.5 (Q starts at 2), m = 2,
    ε1 = 0.1; each expected outcome worked out by hand from the rule in SPEC §2.4."""
    S, A, gamma, m, eps1 = 2, 2, 0.5, 2, 0.1
    q = np.full((S, A), 1.0 / (1.0 - gamma))
    u = np.zeros((S, A))
    count = np.zeros((S, A), np.int64)
    last = np.zeros((S, A), np.int64)
    learn = np.ones((S, A), np.bool_)
    # (s, a, r, s', terminal) with the expected outcome, t* after, and Q(s, a) after
    script = [
        (0, 0, 0.0, 1, False, DELAYED_SAMPLE, 0, 2.0),      # U = .5 * 2
        (0, 0, 0.0, 1, False, DELAYED_SUCCESS, 2, 1.1),     # 2 - 1 >= .2: Q = 1 + .1
        (1, 0, 1.0, 1, True, DELAYED_SAMPLE, 2, 2.0),       # terminal: U = 1
        (1, 0, 1.0, 1, True, DELAYED_SUCCESS, 4, 1.1),      # 2 - 1 >= .2
        (0, 1, 0.0, 1, False, DELAYED_SAMPLE, 4, 2.0),      # max Q(1) = Q(1, 1) = 2
        (0, 1, 0.0, 1, False, DELAYED_SUCCESS, 6, 1.1),
        (0, 0, 0.0, 1, False, DELAYED_SAMPLE, 6, 1.1),
        # 1.1 - 1 < .2 fails; t(0,0) = 2 < t* = 6 so LEARN stays on (the reference code, which
        # sets t(s,a) = now first, would switch it off here)
        (0, 0, 0.0, 1, False, DELAYED_FAIL, 6, 1.1),
        (0, 0, 0.0, 1, False, DELAYED_SAMPLE, 6, 1.1),
        (0, 0, 0.0, 1, False, DELAYED_FAIL_STOP, 6, 1.1),   # t(0,0) = 8 >= t* = 6: LEARN off
        (0, 0, 0.0, 1, False, DELAYED_IDLE, 6, 1.1),        # t(0,0) = 10 >= t*: stays off
        (1, 1, 0.0, 1, False, DELAYED_SAMPLE, 6, 2.0),      # U(1,1) = .5 * max(1.1, 2)
        (1, 1, 0.0, 1, False, DELAYED_SUCCESS, 13, 1.1),    # 2 - 1 >= .2
        (0, 0, 0.0, 1, False, DELAYED_RESUME, 13, 1.1),     # t(0,0) = 10 < t* = 13
        (0, 0, 0.0, 1, False, DELAYED_SAMPLE, 13, 1.1),     # U = .5 * 1.1
        (0, 0, 0.0, 1, False, DELAYED_SUCCESS, 16, 0.65),   # 1.1 - .55 >= .2: Q = .55 + .1
    ]
    t_star = 0
    for now, (s, a, r, s2, terminal, outcome, t_star_after, q_after) in enumerate(script, 1):
        got, t_star = delayed_q_update(q, u, count, last, learn, s, a, r,
                                       0.0 if terminal else gamma, s2, now, t_star, m, eps1)
        assert (now, got) == (now, outcome)
        assert t_star == t_star_after
        assert q[s, a] == pytest.approx(q_after, abs=1e-12)
    assert learn.all()
    assert last[0, 0] == 16 and last[1, 1] == 13 and last[0, 1] == 6 and last[1, 0] == 4
