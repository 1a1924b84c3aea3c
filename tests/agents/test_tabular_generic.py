"""The generic (Python-driven) path: same rules as the kernels, agreement in distribution."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from tabular_models import ModelEnv, slippery_chain

from abshape.agents import TabularConfig, make_learner, run_loop, train_generic, train_tabular
from abshape.agents.kernels import DELAYED_SUCCESS
from abshape.core import AbshapeError, Transition
from abshape.mdp import finite_horizon_evaluation, greedy_policy, value_iteration


def test_generic_and_compiled_agree_in_distribution() -> None:
    """Mean exact-length curves of 16 seeds each lie within each other's confidence bands."""
    mdp = slippery_chain(n=6, slip=0.15, gamma=0.9)
    phi = value_iteration(mdp).values * 0.5
    cfg = TabularConfig("active_passive", total_steps=1500, time_limit=15, alpha_start=0.3,
                        alpha_end=0.05, epsilon_start=0.6, eval_every=300, eval_episodes=2)
    seeds = list(range(16))
    comp = np.array([r.exact_length for r in train_tabular(mdp, cfg, seeds, potential=phi)])
    gen = np.array([train_generic(ModelEnv(mdp), cfg, s, potential=phi, mdp=mdp).exact_length
                    for s in seeds])
    assert comp.shape == gen.shape == (16, 6)
    se = np.sqrt(comp.var(axis=0, ddof=1) / 16 + gen.var(axis=0, ddof=1) / 16)
    diff = np.abs(comp.mean(axis=0) - gen.mean(axis=0))
    assert np.all(diff <= 4.0 * se + 1e-9), (comp.mean(axis=0), gen.mean(axis=0), se)
    # both learn: the final curves sit well below the random-walk start
    assert gen[:, -1].mean() < 0.8 * gen[:, 0].mean()
    assert comp[:, -1].mean() < 0.8 * comp[:, 0].mean()


@pytest.mark.parametrize("end_mode", ["kept", "zeroed"])
def test_generic_log_satisfies_eq4(end_mode: str) -> None:
    mdp = slippery_chain(n=5, slip=0.3, gamma=0.8)
    phi = np.array([0.3, -1.0, 2.0, 0.5, 0.7])
    cfg = TabularConfig("active_passive", total_steps=800, time_limit=6, end_mode=end_mode,
                        eval_every=800, eval_episodes=1)
    run = train_generic(ModelEnv(mdp), cfg, 0, potential=lambda obs: phi[obs], gamma=0.8)
    assert run.episode_terminated.any() and (~run.episode_terminated).any()
    last = phi[run.episode_last_state] if end_mode == "kept" else 0.0
    expected = run.episode_return + 0.8 ** run.episode_length * last - \
        phi[run.episode_start_state]
    np.testing.assert_allclose(run.episode_shaped_return, expected, rtol=0, atol=1e-12)
    assert np.isnan(run.exact_return).all()


def test_learners_follow_the_kernel_rules_on_a_stream() -> None:
    """Fed the same transitions, the generic Q-learner's table equals a hand loop."""
    cfg = TabularConfig("q_learning", total_steps=4, time_limit=10, alpha_start=0.5,
                        alpha_end=0.5)
    learner = make_learner(cfg, 3, 2, 0.5, seed=0)
    stream = [Transition(0, 1, 0.0, 1, False, False), Transition(1, 0, 1.0, 2, True, False),
              Transition(0, 1, 0.0, 1, False, False), Transition(1, 1, 0.0, 0, False, True)]
    for tr in stream:
        learner.update(tr)
    # hand: Q(1,0) = .5 * 1 = .5; Q(0,1) = .5 * (0 + .5 * .5) = .125; Q(1,1) bootstraps Q(0):
    # .5 * (0 + .5 * .125)
    assert learner.q_passive[1, 0] == 0.5
    assert learner.q_passive[0, 1] == 0.125
    assert learner.q_passive[1, 1] == 0.5 * 0.5 * 0.125


def test_generic_delayed_q_learns_a_chain() -> None:
    mdp = slippery_chain(n=4, slip=0.0, gamma=0.9)
    cfg = TabularConfig("delayed_q", total_steps=3000, time_limit=20, delayed_m=3,
                        eval_every=1000, eval_episodes=2)
    run = train_generic(ModelEnv(mdp), cfg, 0, mdp=mdp)
    opt = finite_horizon_evaluation(mdp, greedy_policy(value_iteration(mdp).q_values), 20)
    assert run.exact_return[-1] == pytest.approx(float(mdp.initial @ opt[0]))
    assert run.eval_success[-1] == 1.0
    learner = make_learner(cfg, 2, 1, 0.5, seed=0)
    learner.update(Transition(0, 0, 1.0, 1, True, False))
    learner.update(Transition(0, 0, 1.0, 1, True, False))
    learner.update(Transition(0, 0, 1.0, 1, True, False))
    assert learner.last_outcome == DELAYED_SUCCESS  # type: ignore[union-attr]


def test_run_loop_time_limit_and_seeding() -> None:
    mdp = slippery_chain(n=8, slip=0.5)
    cfg = TabularConfig("q_learning", total_steps=200, time_limit=5)

    def stream(seed: int) -> list[Transition]:
        return list(run_loop(ModelEnv(mdp), make_learner(cfg, 8, 2, 0.9, seed), 200, seed, 5))

    a, b = stream(1), stream(1)
    assert a == b and a != stream(2)
    t = 0
    for tr in a:
        t += 1
        assert t <= 5
        assert tr.truncated == (t == 5 and not tr.terminated)
        if tr.terminated or tr.truncated:
            t = 0


def test_generic_on_a_gymnasium_env_and_bad_inputs() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    cfg = TabularConfig("active_passive", total_steps=300, time_limit=20, eval_every=100,
                        eval_episodes=1)
    run = train_generic(env, cfg, 0, potential=np.zeros(16), gamma=0.95)
    assert run.q_passive.shape == (16, 4) and run.eval_step.tolist() == [0, 100, 200, 300]
    with pytest.raises(AbshapeError, match="gamma"):
        train_generic(env, cfg, 0)
    with pytest.raises(AbshapeError, match="potential"):
        train_generic(env, cfg, 0, potential=np.zeros(5), gamma=0.9)
    with pytest.raises(AbshapeError, match="potential"):
        train_generic(env, cfg, 0, potential=[0.0] * 15 + [float("nan")], gamma=0.9)
    box = gym.make("CartPole-v1")
    with pytest.raises(AbshapeError, match="obs_index"):
        train_generic(box, cfg, 0, gamma=0.9)


def test_epsilon_decays_then_holds() -> None:
    cfg = TabularConfig("q_learning", total_steps=1000, time_limit=10, epsilon_start=1.0,
                        epsilon_end=0.0, epsilon_decay_steps=100)
    learner = make_learner(cfg, 1, 4, 0.9, seed=0)
    learner.q_passive[0] = [0.0, 1.0, 0.0, 0.0]
    early = np.bincount([learner.act(0) for _ in range(4000)], minlength=4)
    assert np.all(np.abs(early / 4000 - 0.25) < 0.03)  # ε = 1: uniform
    learner.steps = 50  # ε = 0.5: 1/8 on each other action
    mid = np.bincount([learner.act(0) for _ in range(8000)], minlength=4) / 8000
    assert abs(mid[1] - 0.625) < 0.03
    learner.steps = 100
    assert {learner.act(0) for _ in range(500)} == {1}
    learner.steps = 900
    assert {learner.act(0) for _ in range(500)} == {1}


def test_generic_exact_evaluation_follows_the_config() -> None:
    mdp = slippery_chain(n=5, slip=0.1, gamma=0.9)
    cfg = TabularConfig("active_passive", total_steps=600, time_limit=12, eval_every=200,
                        eval_episodes=2)
    on = train_generic(ModelEnv(mdp), cfg, 3, mdp=mdp)
    off = train_generic(ModelEnv(mdp), cfg.replace(exact_eval=False), 3, mdp=mdp)
    assert not np.isnan(on.exact_length).any() and np.isnan(off.exact_length).all()
    assert np.array_equal(on.q_passive, off.q_passive)
    assert np.array_equal(on.eval_length, off.eval_length)
