"""Failure ends on the live-env path: ``failure_end_mode`` reaches the generic learners.

The tiny MDP of test_failure_ends.py: 0 -> 1, then from 1 the hole (state 2, reward 0,
terminated: a failure) or the goal (state 3, reward 1, terminated). With α = 1 and ε = 1 the
active table ends at Q* of the biased MDP (r + F per entry, each end with its own mode), which
value iteration computes independently; the compiled kernel on the exact model, its failure
entries flagged, must end at the same table. Every pair of modes, ``end_mode`` zeroed with
failures kept included (before, the live env ended every termination in ``end_mode``).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from tabular_models import HOLE_EDGES, ModelEnv

from abshape.agents import TabularConfig, train_generic, train_tabular
from abshape.agents.ends import failure_entries
from abshape.agents.loops import EnvFactory, GenericEnv
from abshape.core import AbshapeError
from abshape.hierarchy import Level, train_hierarchy
from abshape.mdp import TabularMDP, failure_states, value_iteration
from abshape.shaping import TabularMapping

GAMMA = 0.9
PHI = np.array([0.2, 0.5, 3.0, 0.4])
EDGES = HOLE_EDGES
MODES = list(itertools.product(("kept", "zeroed"), repeat=2))


def _mdp() -> TabularMDP:
    return TabularMDP.from_transitions(4, 2, EDGES, initial=[1, 0, 0, 0], gamma=GAMMA)


def _env() -> ModelEnv:
    return ModelEnv(_mdp())


def _config(end_mode: str, failure_end_mode: str) -> TabularConfig:
    return TabularConfig("active_passive", total_steps=3000, time_limit=10, alpha_start=1.0,
                         alpha_end=1.0, epsilon_start=1.0, epsilon_end=1.0, eval_every=1000,
                         eval_episodes=0, end_mode=end_mode, failure_end_mode=failure_end_mode)


def _biased_q(end_mode: str, failure_end_mode: str, phi: np.ndarray = PHI) -> np.ndarray:
    """Q* of the biased MDP, by hand: the goal's end in ``end_mode``, the hole's in the other."""
    rows = []
    for s, a, s2, p, r, term in EDGES:
        mode = failure_end_mode if s2 == 2 else end_mode
        f = -phi[s] if term and mode == "zeroed" else GAMMA * phi[s2] - phi[s]
        rows.append((s, a, s2, p, r + f, term))
    biased = TabularMDP.from_transitions(4, 2, rows, initial=[1, 0, 0, 0], gamma=GAMMA)
    return value_iteration(biased, tol=1e-14).q_values


@pytest.mark.parametrize(("end_mode", "failure_end_mode"), MODES)
@pytest.mark.parametrize("loop", ["fused", "run_loop"])
def test_each_kind_of_end_takes_its_mode_on_the_live_env(end_mode: str, failure_end_mode: str,
                                                         loop: str) -> None:
    m = _mdp()
    cfg = _config(end_mode, failure_end_mode)
    # an array Φ runs the fused loop; a callable one the generator loop and QLearner.update
    potential = PHI if loop == "fused" else (lambda obs: float(PHI[obs]))
    run = train_generic(ModelEnv(m), cfg, 3, potential=potential, gamma=GAMMA,
                        failure_states=failure_states(m))
    q = run.q_active
    assert q is not None
    np.testing.assert_allclose(q[:2], _biased_q(end_mode, failure_end_mode)[:2], rtol=0,
                               atol=1e-12)
    # by hand: the goal 1 + 0.9 * 0.4 - 0.5 = 0.86 kept, 1 - 0.5 zeroed; the hole
    # 0.9 * 3.0 - 0.5 = 2.2 kept, -0.5 zeroed
    assert q[1, 1] == pytest.approx(0.86 if end_mode == "kept" else 0.5, abs=1e-12)
    assert q[1, 0] == pytest.approx(2.2 if failure_end_mode == "kept" else -0.5, abs=1e-12)
    # the compiled kernel on the exact model, its failure entries flagged: the same table
    [compiled] = train_tabular(m, cfg, [3], potential=PHI,
                               failures=failure_entries(m, failure_states(m)))
    assert compiled.q_active is not None
    np.testing.assert_allclose(q[:2], compiled.q_active[:2], rtol=0, atol=1e-12)


@pytest.mark.parametrize(("end_mode", "failure_end_mode"), MODES)
def test_without_failure_states_every_termination_takes_end_mode(end_mode: str,
                                                                 failure_end_mode: str) -> None:
    run = train_generic(_env(), _config(end_mode, failure_end_mode), 3, potential=PHI,
                        gamma=GAMMA)
    q = run.q_active
    assert q is not None
    np.testing.assert_allclose(q[:2], _biased_q(end_mode, end_mode)[:2], rtol=0, atol=1e-12)


def test_failure_states_with_the_goals_mode_change_no_bit() -> None:
    """Failures told apart in the goal's own mode: the run of no failure states, bit for bit."""
    cfg = _config("kept", "kept")
    a = train_generic(_env(), cfg, 5, potential=PHI, gamma=GAMMA)
    b = train_generic(_env(), cfg, 5, potential=PHI, gamma=GAMMA, failure_states=[2])
    for name in ("q_active", "q_passive", "episode_shaped_return"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


def test_an_env_level_tells_its_failures_apart() -> None:
    """``Level.failure_states`` of a level on the live env: goals zeroed, the hole kept.

    Φ is V* of the level above (``potential_source="exact"``, one block per state), where the
    hole is worth 5 (a non-terminal loop paying 0.5), so its kept end (γ·5 − Φ(1)) is not the
    zeroed one (−Φ(1)).
    """
    m = _mdp()
    cfg = _config("zeroed", "kept")
    top_edges = [e for e in EDGES if e[0] != 2] + [(2, 0, 2, 1.0, 0.5, False),
                                                  (2, 1, 2, 1.0, 0.5, False)]
    top = TabularMDP.from_transitions(4, 2, top_edges, initial=[1, 0, 0, 0], gamma=GAMMA)
    levels = [Level("top", top, cfg),
              Level("ground", m, cfg, mapping=TabularMapping(np.arange(4), 4),
                    potential_source="exact", failure_states=failure_states(m),
                    env=GenericEnv(EnvFactory(_env), gamma=GAMMA))]
    res = train_hierarchy(levels, [0], workers=1)
    pot = res.potentials[-1][0]
    q = res.ground[0].q_active
    assert q is not None
    np.testing.assert_allclose(q[:2], _biased_q("zeroed", "kept", pot)[:2], rtol=0, atol=1e-12)
    assert pot[2] == pytest.approx(5.0) and pot[1] == pytest.approx(1.0)
    assert q[1, 0] == pytest.approx(GAMMA * 5.0 - 1.0, abs=1e-9)


def test_bad_failure_states_are_refused_before_training() -> None:
    with pytest.raises(AbshapeError, match="failure_states holds 7"):
        train_generic(_env(), _config("kept", "zeroed"), 0, potential=PHI, gamma=GAMMA,
                      failure_states=[7])
    with pytest.raises(AbshapeError, match="unknown argument"):
        train_generic(_env(), _config("kept", "zeroed"), 0, gamma=GAMMA,
                      failure_state=[2])  # type: ignore[call-arg]
