"""An end mode per kind of episode end: ``end_mode`` at terminations, ``truncation_end_mode`` at
time limits (failures are terminations), on both paths and in the exact biased model."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from tabular_models import ModelEnv

from abshape.agents import TabularConfig, make_learner, train_generic, train_tabular
from abshape.agents.config import LATER_FIELDS
from abshape.agents.kernels import q_step
from abshape.analysis.quality import biased_horizon_policies, biased_mdp
from abshape.core import AbshapeError, Transition
from abshape.mdp import TabularMDP, value_iteration
from abshape.shaping import KEPT, ZEROED, end_mode_code, shaping_bonus
from abshape.shaping.bonus import shaping_bonus_array

GAMMA = 0.9
PHI = np.array([0.5, 0.8, 0.3, 0.4])  # start, corridor, goal, hole
MODES = ("kept", "zeroed")
COMBOS = list(itertools.product(MODES, (None, *MODES)))


def goal_and_hole() -> TabularMDP:
    """0 -a0-> 1 -a0-> goal 2 (reward 1); 0 -a1-> hole 3; 1 -a1-> 0. Goal and hole terminate."""
    return TabularMDP.from_transitions(4, 2, [
        (0, 0, 1, 1.0, 0.0, False), (0, 1, 3, 1.0, 0.0, True),
        (1, 0, 2, 1.0, 1.0, True), (1, 1, 0, 1.0, 0.0, False),
        (2, 0, 2, 1.0, 0.0, True), (2, 1, 2, 1.0, 0.0, True),
        (3, 0, 3, 1.0, 0.0, True), (3, 1, 3, 1.0, 0.0, True)], initial=[1, 0, 0, 0],
        gamma=GAMMA)


# (s, a, r, s', terminated, truncated): a goal, a failure and a truncation
GOAL = (1, 0, 1.0, 2, True, False)
HOLE = (0, 1, 0.0, 3, True, False)
TRUNCATION = (1, 1, 0.0, 0, False, True)


def hand_bonus(step: tuple, end_mode: str, truncation_end_mode: str | None) -> float:
    """F by hand: γ Φ(s') − Φ(s), or −Φ(s) where this kind of end is zeroed."""
    s, _, _, s2, terminated, _ = step
    mode = end_mode if terminated or truncation_end_mode is None else truncation_end_mode
    return -PHI[s] if mode == "zeroed" else GAMMA * PHI[s2] - PHI[s]


def test_hand_bonuses() -> None:
    """The values hand_bonus encodes, written out once (γ = 0.9)."""
    assert hand_bonus(GOAL, "kept", "zeroed") == pytest.approx(0.9 * 0.3 - 0.8)    # -0.53
    assert hand_bonus(HOLE, "zeroed", "kept") == pytest.approx(-0.5)
    assert hand_bonus(TRUNCATION, "kept", "zeroed") == pytest.approx(-0.8)
    assert hand_bonus(TRUNCATION, "zeroed", "kept") == pytest.approx(0.9 * 0.5 - 0.8)  # -0.35
    assert hand_bonus(TRUNCATION, "zeroed", None) == pytest.approx(-0.8)


@pytest.mark.parametrize(("end_mode", "truncation_end_mode"), COMBOS)
@pytest.mark.parametrize("step", [GOAL, HOLE, TRUNCATION], ids=["goal", "failure", "truncation"])
def test_the_bonus_on_every_path_equals_the_hand_computed_one(
        step: tuple, end_mode: str, truncation_end_mode: str | None) -> None:
    s, a, r, s2, terminated, truncated = step
    want = hand_bonus(step, end_mode, truncation_end_mode)
    code = end_mode_code(end_mode)
    t_code = -1 if truncation_end_mode is None else end_mode_code(truncation_end_mode)
    # the one definition, compiled and as numpy
    f = shaping_bonus(PHI[s], PHI[s2], GAMMA, terminated or truncated, code, truncated, t_code)
    assert f == pytest.approx(want, abs=1e-12)
    arr = shaping_bonus_array(PHI[[s]], PHI[[s2]], GAMMA, terminated or truncated, code,
                              truncated, t_code)
    assert arr.tolist() == [f]
    # the kernels' step on fresh tables, α = 1: the active table gets r + F (no bootstrap at
    # an end), the passive one r (+ γ·0 at the time limit)
    qa, qp = np.zeros((4, 2)), np.zeros((4, 2))
    t_resolved = code if truncation_end_mode is None else t_code
    got = q_step(qa, qp, True, s, a, r, s2, PHI[s], PHI[s2], terminated, truncated, 1.0, GAMMA,
                 code, False, True, t_resolved)
    assert got == f and qa[s, a] == pytest.approx(r + want, abs=1e-12) and qp[s, a] == r
    # the generic learner, fed the transition
    cfg = TabularConfig("active_passive", 10, 5, alpha_start=1.0, alpha_end=1.0,
                        end_mode=end_mode, truncation_end_mode=truncation_end_mode)
    learner = make_learner(cfg, 4, 2, GAMMA, 0, PHI)
    learner.update(Transition(s, a, r, s2, terminated, truncated))
    assert learner.q_active[s, a] == qa[s, a] and learner.q_passive[s, a] == r


def _eq4_expected(run, end_mode: str, truncation_end_mode: str | None) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Eq. 4 per episode: G + γ^n Φ(s_n) − Φ(s_0), Φ(s_n) := 0 where its kind of end is zeroed."""
    trunc_mode = end_mode if truncation_end_mode is None else truncation_end_mode
    mode = np.where(run.episode_terminated, end_mode, trunc_mode)
    last = np.where(mode == "kept", PHI[run.episode_last_state], 0.0)
    return run.episode_return + GAMMA ** run.episode_length * last - PHI[run.episode_start_state]


@pytest.mark.parametrize(("end_mode", "truncation_end_mode"), COMBOS)
def test_recorded_shaped_returns_follow_each_kind_of_end(end_mode: str,
                                                         truncation_end_mode: str | None) -> None:
    """Goal, failure and time-limit episodes of both paths satisfy Eq. 4 with their own mode."""
    mdp = goal_and_hole()
    for algorithm in ("active_passive", "q_learning"):
        cfg = TabularConfig(algorithm, total_steps=600, time_limit=3, epsilon_start=1.0,
                            epsilon_end=1.0, end_mode=end_mode,
                            truncation_end_mode=truncation_end_mode, eval_every=600,
                            eval_episodes=0)
        [compiled] = train_tabular(mdp, cfg, [1], potential=PHI)
        generic = train_generic(ModelEnv(mdp), cfg, 1, potential=PHI, gamma=GAMMA)
        for run in (compiled, generic):
            kinds = {(bool(t), int(last)) for t, last in
                     zip(run.episode_terminated, run.episode_last_state, strict=True)}
            assert {(True, 2), (True, 3)} <= kinds and any(not t for t, _ in kinds)
            np.testing.assert_allclose(run.episode_shaped_return,
                                       _eq4_expected(run, end_mode, truncation_end_mode),
                                       rtol=0, atol=1e-12)


def test_the_default_is_end_mode_bit_for_bit() -> None:
    """None, or the end mode given again, changes no bit of a run, and no key of the config."""
    assert LATER_FIELDS["truncation_end_mode"] is None
    mdp = goal_and_hole()
    for algorithm, mode in itertools.product(("active_passive", "q_learning"), MODES):
        cfg = TabularConfig(algorithm, total_steps=500, time_limit=3, epsilon_start=0.7,
                            end_mode=mode, eval_every=100, eval_episodes=2)
        assert "truncation_end_mode" not in cfg.to_dict()
        same = cfg.replace(truncation_end_mode=mode)
        assert same.to_dict()["truncation_end_mode"] == mode
        assert TabularConfig.from_dict(same.to_dict()) == same
        a, b = (train_tabular(mdp, c, [0, 1], potential=PHI) for c in (cfg, same))
        for ra, rb in zip(a, b, strict=True):
            for name in ("q_passive", "q_active", "episode_shaped_return", "exact_return"):
                np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name))
        ga, gb = (train_generic(ModelEnv(mdp), c, 3, potential=PHI, gamma=GAMMA)
                  for c in (cfg, same))
        np.testing.assert_array_equal(ga.q_active, gb.q_active)
        np.testing.assert_array_equal(ga.episode_shaped_return, gb.episode_shaped_return)
        for t in (None, 1, 3):
            plain = biased_mdp(mdp, PHI, t, mode)
            again = biased_mdp(mdp, PHI, t, mode, mode)
            for x, y in zip(plain.kernel_arrays(), again.kernel_arrays(), strict=True):
                np.testing.assert_array_equal(x, y)


def test_a_different_truncation_mode_changes_only_truncations() -> None:
    """Episodes that terminate (goal, hole) keep their shaped return bit for bit."""
    mdp = goal_and_hole()
    cfg = TabularConfig("q_learning", total_steps=400, time_limit=3, epsilon_start=1.0,
                        epsilon_end=1.0, eval_every=400, eval_episodes=0)
    [kept] = train_tabular(mdp, cfg, [2], potential=PHI)
    [cut] = train_tabular(mdp, cfg.replace(truncation_end_mode="zeroed"), [2], potential=PHI)
    # ε = 1: the same actions and episodes either way
    np.testing.assert_array_equal(kept.episode_length, cut.episode_length)
    t = kept.episode_terminated
    np.testing.assert_array_equal(kept.episode_shaped_return[t], cut.episode_shaped_return[t])
    assert (~t).any()
    np.testing.assert_allclose(kept.episode_shaped_return[~t] - cut.episode_shaped_return[~t],
                               GAMMA ** 3 * PHI[kept.episode_last_state[~t]], rtol=0, atol=1e-12)


def loiter() -> TabularMDP:
    """From 0: a0 goes to the goal 1 (reward 1, terminates), a1 stays (reward 0)."""
    return TabularMDP.from_transitions(2, 2, [
        (0, 0, 1, 1.0, 1.0, True), (0, 1, 0, 1.0, 0.0, False),
        (1, 0, 1, 1.0, 0.0, True), (1, 1, 1, 1.0, 0.0, True)], initial=[1, 0], gamma=GAMMA)


@pytest.mark.parametrize(("end_mode", "truncation_end_mode"), COMBOS)
def test_value_iteration_on_the_biased_model_matches_the_closed_form(
        end_mode: str, truncation_end_mode: str | None) -> None:
    """Φ(0) = 2 overrates the start: staying is paid at a kept time limit, not at a zeroed one.

    With h = 1/T, c = Φ(0), g = Φ(goal): Q(go) = 1 + γ g − c (kept at the goal) or 1 − c;
    V(stay) = ((1 − h)(γ c − c) + h F_T) / (1 − (1 − h) γ), F_T = γ c − c (kept at the time
    limit) or −c (zeroed).
    """
    c, g, T = 2.0, 0.5, 4
    h = 1.0 / T
    phi = np.array([c, g])
    q_go = 1.0 + (GAMMA * g - c if end_mode == "kept" else -c)
    t_mode = end_mode if truncation_end_mode is None else truncation_end_mode
    f_t = GAMMA * c - c if t_mode == "kept" else -c
    v_stay = ((1 - h) * (GAMMA * c - c) + h * f_t) / (1 - (1 - h) * GAMMA)
    sol = value_iteration(biased_mdp(loiter(), phi, T, end_mode, truncation_end_mode),
                          tol=1e-12)
    assert sol.values[0] == pytest.approx(max(q_go, v_stay), abs=1e-9)
    assert int(sol.policy[0]) == (0 if q_go > v_stay else 1)
    # the fixed time limit: staying pays only on the last step, and only where it is kept
    pol = biased_horizon_policies(loiter(), phi, T, end_mode,
                                  truncation_end_mode=truncation_end_mode)
    last_stay = GAMMA * c - c if t_mode == "kept" else -c
    assert int(pol[-1, 0]) == (0 if q_go > last_stay else 1)


def test_a_bad_truncation_end_mode_is_refused() -> None:
    with pytest.raises(AbshapeError, match="truncation_end_mode is 'cut'; use 'kept', 'zeroed'"):
        TabularConfig("q_learning", 10, 5, truncation_end_mode="cut")  # type: ignore[arg-type]
    assert (KEPT, ZEROED) == (0, 1)


def test_the_report_wording_names_both_modes_only_when_they_differ() -> None:
    from abshape.agents.registry import learner_spec

    words = learner_spec("active_passive").end_semantics
    base = TabularConfig("active_passive", 10, 5)
    assert words(base, True) == words(base.replace(truncation_end_mode="kept"), True)
    assert words(base.replace(truncation_end_mode="zeroed"), True).endswith(
        "shaping at terminations: last potential kept (biased), at time limits: last potential "
        "zeroed (return-invariant)")
