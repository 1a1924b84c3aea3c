"""Failure ends in the compiled kernel: ``failure_end_mode`` reaches it through per-entry flags.

A tiny MDP with a hole: 0 -> 1 (either action), then from 1 the hole (state 2, reward 0,
terminated: a failure) or the goal (state 3, reward 1, terminated). With α = 1, ε = 1 and
episodes of two steps, the active table ends at Q* of the biased MDP (r + F per entry, F of
Eq. 1 with each end's mode), which value iteration computes independently, and the hand values
below.
"""

from __future__ import annotations

import numpy as np
import pytest
from tabular_models import HOLE_EDGES

from abshape.agents import TabularConfig, train_tabular
from abshape.agents.ends import check_failure_entries, failure_entries, truncated_at, truncated_py
from abshape.core import AbshapeError
from abshape.hierarchy import Level, train_hierarchy
from abshape.mdp import TabularMDP, failure_states, value_iteration
from abshape.shaping import TabularMapping, zero_at_failures

GAMMA = 0.9
PHI = np.array([0.2, 0.5, 3.0, 0.4])
EDGES = HOLE_EDGES


def _mdp() -> TabularMDP:
    return TabularMDP.from_transitions(4, 2, EDGES, initial=[1, 0, 0, 0], gamma=GAMMA)


def _config(failure_end_mode: str) -> TabularConfig:
    return TabularConfig("active_passive", total_steps=4000, time_limit=10, alpha_start=1.0,
                         alpha_end=1.0, epsilon_start=1.0, epsilon_end=1.0, eval_every=1000,
                         eval_episodes=0, failure_end_mode=failure_end_mode)


def _biased_q(failure_end_mode: str) -> np.ndarray:
    """Q* of the biased MDP, built by hand: F kept at goals, the failure's mode at the hole."""
    rows = []
    for s, a, s2, p, r, term in EDGES:
        zeroed = term and s2 == 2 and failure_end_mode == "zeroed"
        f = -PHI[s] if zeroed else GAMMA * PHI[s2] - PHI[s]
        rows.append((s, a, s2, p, r + f, term))
    biased = TabularMDP.from_transitions(4, 2, rows, initial=[1, 0, 0, 0], gamma=GAMMA)
    return value_iteration(biased, tol=1e-14).q_values


def _run(mode: str, potential: np.ndarray = PHI, flag: bool = True):  # type: ignore[no-untyped-def]
    m = _mdp()
    fails = failure_entries(m, failure_states(m)) if flag else None
    [run] = train_tabular(m, _config(mode), [3], potential=potential, failures=fails)
    return run


@pytest.mark.parametrize("mode", ["kept", "zeroed"])
def test_failure_mode_reaches_the_kernel(mode: str) -> None:
    run = _run(mode)
    q = run.q_active
    assert q is not None
    np.testing.assert_allclose(q[:2], _biased_q(mode)[:2], rtol=0, atol=1e-12)
    # by hand: the goal's end is kept (end_mode): 1 + 0.9 * 0.4 - 0.5 = 0.86; the hole's is
    # 0.9 * 3.0 - 0.5 = 2.2 kept, -0.5 zeroed
    assert q[1, 1] == pytest.approx(0.86, abs=1e-12)
    assert q[1, 0] == pytest.approx(2.2 if mode == "kept" else -0.5, abs=1e-12)
    # the shaped policy at 1: the hole where its potential is kept, the goal where zeroed
    assert int(np.argmax(q[1])) == (0 if mode == "kept" else 1)


def test_kept_and_zeroed_differ_only_in_the_shaped_table() -> None:
    kept, zeroed = _run("kept"), _run("zeroed")
    assert kept.q_active is not None and zeroed.q_active is not None
    assert not np.array_equal(kept.q_active, zeroed.q_active)
    assert np.array_equal(kept.q_passive, zeroed.q_passive)  # ε = 1: the same transitions


def test_without_flags_every_termination_takes_end_mode() -> None:
    """No failures told apart: ``failure_end_mode`` changes nothing (the end mode, kept)."""
    a, b = _run("zeroed", flag=False), _run("kept", flag=False)
    assert a.q_active is not None and b.q_active is not None
    assert np.array_equal(a.q_active, b.q_active)
    assert a.q_active[1, 0] == pytest.approx(2.2, abs=1e-12)


def test_flagged_zeroed_end_is_phi_zero_at_the_failure_states_bit_for_bit() -> None:
    """The former way (Φ = 0 upstream at the states only failures enter) gives the same run."""
    m = _mdp()
    flagged = _run("zeroed")
    upstream = _run("kept", potential=zero_at_failures(PHI, failure_states(m)), flag=False)
    assert flagged.q_active is not None and upstream.q_active is not None
    assert np.array_equal(flagged.q_active, upstream.q_active)
    assert np.array_equal(flagged.q_passive, upstream.q_passive)
    assert np.array_equal(flagged.episode_shaped_return, upstream.episode_shaped_return)


@pytest.mark.parametrize("mode", ["kept", "zeroed"])
def test_level_failure_states_mask_reaches_the_kernel(mode: str) -> None:
    """``Level.failure_states`` as the mask ``abshape.mdp.failure_states`` returns."""
    m = _mdp()
    # one abstract state per ground state, with the values of Φ: V of the top level is its
    # exact value (potential_source="exact"), so Φ is V* of that level, not PHI; compare with
    # the biased MDP of the potential the hierarchy used
    top = TabularMDP.from_transitions(4, 2, EDGES, initial=[1, 0, 0, 0], gamma=GAMMA)
    levels = [Level("top", top, _config(mode)),
              Level("ground", m, _config(mode), mapping=TabularMapping(np.arange(4), 4),
                    potential_source="exact", failure_states=failure_states(m))]
    res = train_hierarchy(levels, [0])
    pot = res.potentials[-1][0]
    q = res.ground[0].q_active
    assert q is not None
    hole = GAMMA * pot[2] - pot[1] if mode == "kept" else -pot[1]
    assert q[1, 0] == pytest.approx(hole, abs=1e-12)


def test_bad_failure_flags_are_refused() -> None:
    m = _mdp()
    with pytest.raises(AbshapeError, match="one boolean per entry"):
        check_failure_entries(m, [True, False])
    live = np.zeros(m.nnz, bool)
    live[0] = True  # 0 -> 1 does not terminate
    with pytest.raises(AbshapeError, match="does not terminate"):
        train_tabular(m, _config("kept"), [0], potential=PHI, failures=live)
    with pytest.raises(AbshapeError, match="failure_end_mode is 'lost'"):
        _config("lost")


def test_the_default_failure_mode_leaves_config_dicts_and_keys_unchanged() -> None:
    """A later key: left out of ``to_dict`` at its default, so task keys stay what they were."""
    default = _config("zeroed").to_dict()
    assert "failure_end_mode" not in default
    assert _config("kept").to_dict()["failure_end_mode"] == "kept"
    assert TabularConfig.from_dict(_config("kept").to_dict()) == _config("kept")


def test_truncation_rule_is_one_function() -> None:
    for term in (False, True):
        for trunc in (False, True):
            for t in range(1, 5):
                expected = (not term) and (trunc or t >= 3)
                assert truncated_at(term, trunc, t, 3) == expected
                assert truncated_py(term, trunc, t, 3) == expected


def test_the_flags_kernel_is_taken_only_where_a_failure_has_its_own_mode() -> None:
    """``failures_told_apart`` picks the kernel; the flags kernel on all-false flags runs the
    plain kernel's run bit for bit (the flags compiled out change no number)."""
    from abshape.agents.engine import (
        RunSettings,
        _run_q_two_tables,
        _run_q_two_tables_failures,
        engine_arrays,
        failures_told_apart,
        q_params,
    )
    from abshape.agents.kernels import seed_state

    m = _mdp()
    plain = engine_arrays(m)
    flagged = plain._replace(fail=failure_entries(m, failure_states(m)))
    kept, zeroed = (q_params(_config(mode), GAMMA) for mode in ("kept", "zeroed"))
    assert not failures_told_apart(plain, zeroed)
    assert not failures_told_apart(flagged, kept)
    assert failures_told_apart(flagged, zeroed)
    none_fail = plain._replace(fail=np.zeros_like(flagged.fail))
    run = RunSettings.of(_config("zeroed"))
    a = _run_q_two_tables(plain, PHI, 0.0, seed_state(3, 0), seed_state(3, 1), zeroed, run)
    b = _run_q_two_tables_failures(none_fail, PHI, 0.0, seed_state(3, 0), seed_state(3, 1),
                                   zeroed, run)
    assert a[4] == b[4] > 0  # the episode logs are valid up to n_episodes
    for x, y in zip((*a[:3], a[3][:a[4]]), (*b[:3], b[3][:b[4]]), strict=True):
        assert np.array_equal(x, y, equal_nan=True)
