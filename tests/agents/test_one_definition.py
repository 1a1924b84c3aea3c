"""The single definitions of issue 13: seeds, episode-end discounts, the step record, the logs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from abshape.agents import TabularConfig
from abshape.agents.dqn.results import derive_seed as dqn_seed
from abshape.agents.episodes import EpisodeLog
from abshape.agents.kernels import (
    QStepParams,
    masked_step_discount,
    q_learner_step,
    q_step_params,
    q_step_record,
    seed_state,
    step_discount,
)
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, check_seed, derive_seed
from abshape.hierarchy import derive_seed as level_seed


def test_derive_seed_reproduces_each_former_scheme() -> None:
    """The formulas the four schemes used, written out independently."""
    for seed in (0, 3, 2**31 + 5, 2**62):
        for level in (0, 1, 4):
            w = np.random.SeedSequence([seed, level]).generate_state(2, np.uint32)
            assert level_seed(seed, level) == int(w[0]) << 31 | int(w[1]) >> 1
            assert derive_seed(seed, level, bits=63) == level_seed(seed, level)
        for keys in ((1, 0), (2, 7), (5,)):
            expected = int(np.random.SeedSequence([seed, *keys]).generate_state(1)[0])
            assert derive_seed(seed, *keys) == dqn_seed(seed, *keys) == expected
        assert derive_seed(seed, word=2) == int(
            np.random.SeedSequence(seed).generate_state(3, dtype=np.uint32)[2])
        words = np.random.SeedSequence(seed).generate_state(8, dtype=np.uint64)
        assert seed_state(seed, 1).tolist() == words[4:].tolist()


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True, None])
def test_bad_seeds_are_refused_with_one_message(bad: object) -> None:
    message = f"seed must be a non-negative integer, got {bad!r}"
    for call in (lambda: check_seed(bad), lambda: derive_seed(bad, 1),  # type: ignore[arg-type]
                 lambda: seed_state(bad), lambda: level_seed(bad, 1)):  # type: ignore[arg-type]
        with pytest.raises(AbshapeError) as err:
            call()
        assert str(err.value) == message
    with pytest.raises(AbshapeError, match="a seed key must be a non-negative integer, got -2"):
        derive_seed(0, -2)
    with pytest.raises(AbshapeError, match="bits=16"):
        derive_seed(0, bits=16)


def test_the_episode_end_discounts() -> None:
    gamma = 0.9
    for term, trunc, boot, mask in itertools.product((False, True), repeat=4):
        if term and trunc:
            continue  # a step is one or the other (truncated means "not terminated")
        # SPEC §2.2: terminated never bootstraps; a time limit bootstraps iff asked
        expected = 0.0 if term or (trunc and not boot) else gamma
        assert step_discount(term, trunc, boot, gamma) == expected
        # Delayed Q: an unmasked terminal bootstraps from its table value
        expected_dq = (0.0 if mask else gamma) if term else (0.0 if trunc and not boot else gamma)
        assert masked_step_discount(term, trunc, mask, boot, gamma) == expected_dq
        assert masked_step_discount.py_func(term, trunc, mask, boot, gamma) == expected_dq


def test_the_step_record_and_q_learner_step() -> None:
    p = q_step_params(0.5, 0, False, True, (0.5, 0.1, 4), (1.0, 0.0, 2))
    assert isinstance(p, QStepParams)
    assert (p.alpha_slope, p.epsilon_slope, p.alpha_steps) == (-0.1, -0.5, 4)
    qa, qp = np.zeros((2, 1)), np.zeros((2, 1))
    qa[1, 0] = qp[1, 0] = 2.0
    # step 2: α = 0.5 - 0.2 = 0.3. Truncated: the active table (boot_behaviour False) takes
    # r + F = 1 + (0.5·4 - 1) = 2; the passive one bootstraps: 1 + 0.5·2 = 2.
    record = q_step_record(p)
    assert record.dtype.names == QStepParams._fields
    assert tuple(record[0].tolist()) == tuple(p)
    f, a = q_learner_step(qa, qp, True, 0, 0, 1.0, 1, 1.0, 4.0, False, True, 2, record,
                          seed_state(0))
    assert (f, a) == (1.0, -1)
    assert qa[0, 0] == pytest.approx(0.6) and qp[0, 0] == pytest.approx(0.6)


def test_episode_log_by_hand() -> None:
    log = EpisodeLog(0.5)
    for r, shaped in ((1.0, 2.0), (0.0, -1.0), (4.0, 4.0)):
        log.step(r, shaped)
    assert log.end(False, 7, 9) == (3, 1.0 + 0.25 * 4.0, 2.0 - 0.5 + 0.25 * 4.0, False, 7, 9)
    log.step(1.0, 1.0)
    log.end(True, 0, 1)
    np.testing.assert_array_equal(log.array(), [[3, 2.0, 2.5, 0, 7, 9], [1, 1.0, 1.0, 1, 0, 1]])
    assert EpisodeLog(1.0).array().shape == (0, 6)


def test_from_logs_splits_the_columns() -> None:
    cfg = TabularConfig("active_passive", total_steps=10, time_limit=5)
    ev = np.array([[0, 0, 5, 0.0, 0, 1.0, 5], [10, 3, 2, 0.8, 1, 0.9, 2]])
    ep = np.array([[4, 0.5, 0.7, 1, 0, 3], [5, 0.0, 0.1, 0, 2, 2]])
    qa = np.ones((4, 2))
    run = RunResult.from_logs(2, cfg, np.zeros((4, 2)), qa, ev, ep, 2.0)
    assert run.q_active is qa and run.steps_per_s == 5.0 and run.n_episodes == 2
    assert run.eval_step.dtype == np.int64 and run.eval_step.tolist() == [0, 10]
    assert run.episode_terminated.tolist() == [True, False]
    assert run.episode_last_state.tolist() == [3, 2]
    assert run.exact_length.tolist() == [5.0, 2.0]
    q_only = RunResult.from_logs(0, cfg.replace(algorithm="q_learning"), qa, qa, ev, ep[:0], 0.0)
    assert q_only.q_active is None and q_only.n_episodes == 0
    assert q_only.steps_per_s == float("inf")



def test_numpy_integer_states_learn_exactly_like_ints() -> None:
    """Numpy integers take the compiled entry point after conversion: the same updates."""
    from abshape.agents.learners import QLearner
    from abshape.core import Transition

    cfg = TabularConfig("active_passive", total_steps=500, time_limit=5, epsilon_start=0.5)
    phi = np.linspace(0.0, 1.0, 6)
    a, b = (QLearner(cfg, 6, 2, 0.9, seed=3, potential=phi) for _ in range(2))
    rng = np.random.default_rng(0)
    for _ in range(300):
        s, s2 = rng.integers(6, size=2)
        act, r, term = int(rng.integers(2)), float(rng.random()), bool(rng.random() < 0.2)
        a.update(Transition(int(s), act, r, int(s2), term, False))
        b.update(Transition(s, np.int64(act), r, s2, term, False))
        assert a.act(int(s2)) == b.act(s2)
    np.testing.assert_array_equal(a.q_active, b.q_active)
    np.testing.assert_array_equal(a.q_passive, b.q_passive)


@pytest.mark.parametrize("end_mode", ["kept", "zeroed"])
def test_biased_mdp_adds_the_learners_bonus_bit_for_bit(end_mode: str) -> None:
    """Def. 1's rewards are r + F with F from the numba function the learners call per step."""
    from tabular_models import random_mdp

    from abshape.analysis import biased_mdp
    from abshape.shaping.bonus import end_mode_code, shaping_bonus

    mdp = random_mdp(5, n_states=5, n_actions=2, gamma=0.9)
    phi = np.random.default_rng(1).random(mdp.n_states) * 3.0
    b = biased_mdp(mdp, phi, None, end_mode)  # no time limit: one entry per transition
    assert b.nnz == mdp.nnz
    mode = end_mode_code(end_mode)
    src = np.repeat(np.arange(mdp.n_states * mdp.n_actions) // mdp.n_actions, np.diff(mdp.ptr))
    for k in range(mdp.nnz):
        f = shaping_bonus(phi[src[k]], phi[mdp.next_state[k]], mdp.gamma,
                          bool(mdp.terminated[k]), mode)
        assert b.reward[k] == mdp.reward[k] + f
