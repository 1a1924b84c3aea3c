"""The generic (Python-driven) path: same rules as the kernels, agreement in distribution."""

from __future__ import annotations

from importlib.util import find_spec

import gymnasium as gym
import numpy as np
import pytest
from tabular_models import ModelEnv, slippery_chain

from abshape.agents import TabularConfig, make_learner, run_loop, train_generic, train_tabular
from abshape.agents.kernels import DELAYED_SUCCESS
from abshape.agents.loops import EnvFactory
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


# --- issue 11: many seeds in processes, an index that reads the env, an evaluation env of its
# own, Φ per episode


def _same_run(a, b) -> None:
    for name in ("q_passive", "q_active", "eval_step", "eval_episode", "eval_length",
                 "eval_return", "eval_success", "exact_return", "exact_length",
                 "episode_length", "episode_return", "episode_shaped_return",
                 "episode_terminated", "episode_start_state", "episode_last_state"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.seed == b.seed


@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_many_seeds_in_processes_equal_sequential_runs_seed_by_seed(workers: int) -> None:
    """workers=2: two processes (their start-up, ~4 s on 2 shared cores, makes it slow)."""
    mdp = slippery_chain(n=6, slip=0.2, gamma=0.9)
    phi = value_iteration(mdp).values * 0.5
    cfg = TabularConfig("active_passive", total_steps=3000, time_limit=15, epsilon_start=0.6,
                        eval_every=1000, eval_episodes=2)
    factory = EnvFactory(ModelEnv, {"mdp": mdp})
    seeds = [3, 11, 12]
    par = train_generic(factory, cfg, seeds, potential=phi, mdp=mdp, workers=workers)
    assert isinstance(par, tuple) and len(par) == 3
    for s, run in zip(seeds, par, strict=True):
        _same_run(run, train_generic(ModelEnv(mdp), cfg, s, potential=phi, mdp=mdp))
    # different seeds are different runs
    assert not np.array_equal(par[0].q_passive, par[1].q_passive)
    # an env instance runs the seeds in turn, each on a copy: the same runs
    for a, b in zip(par, train_generic(ModelEnv(mdp), cfg, seeds, potential=phi, mdp=mdp),
                    strict=True):
        _same_run(a, b)


def test_many_seeds_refusals_come_before_training() -> None:
    mdp = slippery_chain(n=4)
    cfg = TabularConfig("q_learning", total_steps=100, time_limit=10)
    factory = EnvFactory(ModelEnv, {"mdp": mdp})
    with pytest.raises(AbshapeError, match="cannot go to worker processes"):
        train_generic(factory, cfg, [0, 1], potential=lambda obs: 0.0, gamma=0.9, workers=2)
    with pytest.raises(AbshapeError, match="not an env instance"):
        train_generic(ModelEnv(mdp), cfg, [0, 1], gamma=0.9, workers=2)
    with pytest.raises(AbshapeError, match="gamma"):
        train_generic(factory, cfg, [0, 1], workers=2)
    with pytest.raises(AbshapeError, match="at least one seed"):
        train_generic(factory, cfg, [], gamma=0.9)
    with pytest.raises(AbshapeError, match="workers"):
        train_generic(factory, cfg, [0], gamma=0.9, workers=0)
    with pytest.raises(AbshapeError, match="cannot make 'NoSuchEnv-v0'"):
        train_generic("NoSuchEnv-v0", cfg, [0, 1], gamma=0.9)
    with pytest.raises(AbshapeError, match="more than the 3 state indices"):
        train_generic(ModelEnv(mdp), cfg, 0, gamma=0.9, n_states=3)


def lake_cell(obs, env) -> int:
    """FrozenLake's state read from the env, not from the observation."""
    return int(env.unwrapped.s)


def test_an_index_that_reads_the_env_gets_the_env() -> None:
    env_kwargs = {"is_slippery": True}
    cfg = TabularConfig("active_passive", total_steps=2000, time_limit=30, eval_every=1000,
                        eval_episodes=3)
    phi = np.linspace(0.0, 1.0, 16)
    plain = train_generic(gym.make("FrozenLake-v1", **env_kwargs), cfg, 5, potential=phi,
                          gamma=0.95)
    # FrozenLake's observation is its state s: an index read from the env gives the same run
    seen = train_generic(gym.make("FrozenLake-v1", **env_kwargs), cfg, 5, potential=phi,
                         gamma=0.95, obs_index=lake_cell, n_states=16)
    _same_run(plain, seen)
    # detected from the signature, or said: a wrong index changes the run
    flipped = train_generic(gym.make("FrozenLake-v1", **env_kwargs), cfg, 5, potential=phi,
                            gamma=0.95, obs_index=lambda obs, env: 15 - int(env.unwrapped.s),
                            n_states=16)
    assert not np.array_equal(flipped.q_passive, plain.q_passive)
    with pytest.raises(AbshapeError, match="3 required arguments"):
        train_generic(gym.make("FrozenLake-v1"), cfg, 0, gamma=0.9, n_states=16,
                      obs_index=lambda obs, env, x: 0)
    with pytest.raises(AbshapeError, match="out of range"):
        train_generic(gym.make("FrozenLake-v1"), cfg, 0, gamma=0.9, n_states=8,
                      obs_index=lambda obs, env: int(env.unwrapped.s))
    with pytest.raises(AbshapeError, match="obs_index_sees_env=True needs"):
        train_generic(gym.make("FrozenLake-v1"), cfg, 0, gamma=0.9, obs_index_sees_env=True)


class FixedEpisodes(gym.Env[int, int]):
    """Every episode: 2 steps of reward 0.5 to state 5, then terminated."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Discrete(16)
        self.action_space = gym.spaces.Discrete(4)
        self._t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return 0, {}

    def step(self, action):
        self._t += 1
        return 5, 0.5, self._t == 2, False, {}


def test_evaluation_has_its_own_env_and_time_limit() -> None:
    cfg = TabularConfig("q_learning", total_steps=600, time_limit=30, eval_every=200,
                        eval_episodes=3)
    env = gym.make("FrozenLake-v1", is_slippery=False)
    own = train_generic(env, cfg, 0, gamma=0.9, eval_env=FixedEpisodes())
    assert own.eval_length.tolist() == [2.0] * 4
    np.testing.assert_allclose(own.eval_return, 0.5 + 0.9 * 0.5)
    assert own.eval_success.tolist() == [1.0] * 4
    cut = train_generic(env, cfg, 0, gamma=0.9, eval_env=EnvFactory(FixedEpisodes),
                        eval_time_limit=1)
    assert cut.eval_length.tolist() == [1.0] * 4 and cut.eval_success.tolist() == [0.0] * 4
    np.testing.assert_allclose(cut.eval_return, 0.5)
    # training is untouched by where and how long it is evaluated
    base = train_generic(env, cfg, 0, gamma=0.9)
    np.testing.assert_array_equal(own.q_passive, base.q_passive)
    np.testing.assert_array_equal(cut.episode_length, base.episode_length)
    with pytest.raises(AbshapeError, match="eval_time_limit"):
        train_generic(env, cfg, 0, gamma=0.9, eval_time_limit=0)


def test_a_potential_built_at_every_reset() -> None:
    """Φ_k of episode k: the log satisfies Eq. 4 with each episode's own Φ."""
    mdp = slippery_chain(n=5, slip=0.3, gamma=0.8)
    cfg = TabularConfig("active_passive", total_steps=500, time_limit=6, eval_every=500,
                        eval_episodes=1)
    built: list[np.ndarray] = []

    def factory(env) -> np.ndarray:
        assert isinstance(env.unwrapped, ModelEnv)
        built.append(np.random.default_rng(len(built)).uniform(-1, 1, 5))
        return built[-1]

    run = train_generic(ModelEnv(mdp), cfg, 0, potential_factory=factory, mdp=mdp)
    n = run.episode_length.size
    assert len(built) in (n, n + 1)  # one per reset (the last one may not end)
    phi = np.stack(built[:n])
    rows = np.arange(n)
    expected = (run.episode_return + 0.8 ** run.episode_length
                * phi[rows, run.episode_last_state] - phi[rows, run.episode_start_state])
    np.testing.assert_allclose(run.episode_shaped_return, expected, rtol=0, atol=1e-12)
    # a callable of the state index does the same
    built.clear()

    def as_callable(env):
        table = factory(env)
        return lambda s: table[s]

    again = train_generic(ModelEnv(mdp), cfg, 0, mdp=mdp, potential_factory=as_callable)
    np.testing.assert_array_equal(again.episode_shaped_return, run.episode_shaped_return)
    with pytest.raises(AbshapeError, match="not both"):
        train_generic(ModelEnv(mdp), cfg, 0, mdp=mdp, potential=np.zeros(5),
                      potential_factory=factory)
    with pytest.raises(AbshapeError, match="does not use a potential"):
        train_generic(ModelEnv(mdp), cfg.replace(algorithm="delayed_q"), 0, mdp=mdp,
                      potential_factory=factory)
    with pytest.raises(AbshapeError, match="potential_factory returned a bad potential"):
        train_generic(ModelEnv(mdp), cfg, 0, mdp=mdp, potential_factory=lambda env: [0.0])


# --- the live MiniGrid env: Q-learning there learns the exact model's values


@pytest.mark.skipif(find_spec("minigrid") is None, reason="needs abshape[minigrid]")
def test_q_learning_on_the_live_minigrid_env_reaches_the_models_values() -> None:
    """LavaGapS7 (layout 0, constant goal reward): the generic path's table reaches V*.

    The control of the collapse seen with MiniGrid's own reward (``--goal-reward minigrid``,
    1 - 0.9 t / max_steps, 200k steps: greedy success 1.0 then 0.0 on every seed): the same
    env, loop, reset and truncation bootstrap with a stationary goal reward learn
    max_a Q(start, a) = V*(start) of value iteration on the exact model, and the greedy policy
    succeeds, so the collapse comes from the time-dependent reward, not the path.
    """
    from abshape.experiments.envs import greedy_success, load_env_model, success_mdp

    model = load_env_model("MiniGrid-LavaGapS7-v0")
    v_start = float(value_iteration(model.mdp).values[0])
    assert v_start == pytest.approx(0.99 ** 10)  # 11 actions to the goal
    cfg = TabularConfig("q_learning", 60_000, model.time_limit, eval_every=20_000,
                        eval_episodes=0, exact_eval=True)
    success = success_mdp(model)
    for seed in (0, 1):
        run = train_generic(model.make_env(), cfg, seed, mdp=success, gamma=0.99)
        assert float(run.q_passive[0].max()) == pytest.approx(v_start, abs=1e-3)
        assert greedy_success(success, run.q_passive, model.time_limit) == 1.0
        assert run.exact_return[-1] == 1.0
