"""The compiled engine against independent expectations: identities, closed forms, VI."""

from __future__ import annotations

import numpy as np
import pytest
from tabular_models import random_mdp, slippery_chain

from abshape.agents import RunResult, TabularConfig, train_tabular
from abshape.core import AbshapeError
from abshape.mdp import TabularMDP, finite_horizon_evaluation, greedy_policy, value_iteration


def _cfg(algorithm: str = "active_passive", **kw: object) -> TabularConfig:
    base: dict[str, object] = dict(algorithm=algorithm, total_steps=3000, time_limit=12,
                                   eval_every=500, eval_episodes=4)
    base.update(kw)
    return TabularConfig.from_dict(base)


def _assert_same_run(a: RunResult, b: RunResult) -> None:
    for name, value in a.to_arrays().items():
        if name != "meta":
            assert np.array_equal(value, b.to_arrays()[name]), name


@pytest.mark.parametrize("end_mode", ["kept", "zeroed"])
def test_eq4_identity_on_recorded_episodes(end_mode: str) -> None:
    """G(shaped) = G + γ^n Φ(s_n) − Φ(s_0), Φ(s_n) = 0 when zeroed (Eq. 4), every episode,
    terminated or truncated."""
    mdp = random_mdp(0, gamma=0.9)
    phi = np.random.default_rng(1).normal(size=mdp.n_states)
    [run] = train_tabular(mdp, _cfg(end_mode=end_mode, time_limit=7), [3], potential=phi)
    n = run.episode_length
    assert run.n_episodes > 100 and run.episode_terminated.any() and \
        (~run.episode_terminated).any()
    last = phi[run.episode_last_state] if end_mode == "kept" else 0.0
    expected = run.episode_return + mdp.gamma ** n * last - phi[run.episode_start_state]
    np.testing.assert_allclose(run.episode_shaped_return, expected, rtol=0, atol=1e-12)
    # the raw log is the unshaped return: bounded by the reward range, unlike the shaped one
    assert (run.episode_return >= 0).all()


def test_unshaped_learners_log_raw_returns_as_shaped() -> None:
    mdp = random_mdp(1)
    for alg in ("q_learning", "delayed_q"):
        [run] = train_tabular(mdp, _cfg(alg), [0])
        assert np.array_equal(run.episode_shaped_return, run.episode_return)


def test_zero_potential_active_passive_is_q_learning_step_for_step() -> None:
    """With Φ ≡ 0 and the same bootstrap choice, both tables follow Q-learning exactly."""
    mdp = random_mdp(2)
    kw = dict(active_bootstrap_on_truncation=True, time_limit=9)
    [ap] = train_tabular(mdp, _cfg("active_passive", **kw), [11])
    [ql] = train_tabular(mdp, _cfg("q_learning", **kw), [11], potential=np.zeros(mdp.n_states))
    assert ap.q_active is not None
    assert np.array_equal(ap.q_active, ap.q_passive)
    assert np.array_equal(ap.q_passive, ql.q_passive)
    assert np.array_equal(ap.episode_length, ql.episode_length)
    assert np.array_equal(ap.exact_return, ql.exact_return)


@pytest.mark.parametrize("potential_kind", ["misleading", "random", "helpful"])
def test_passive_table_converges_to_value_iteration(potential_kind: str) -> None:
    """Prop. 1: whatever the potential, the passive table learns Q* of the original MDP, here
    with short episodes (truncation bootstraps for the passive table)."""
    mdp = slippery_chain(n=5, slip=0.2, gamma=0.9, uniform_start=True)
    q_star = value_iteration(mdp).q_values
    v_star = q_star.max(axis=1)
    phi = {"misleading": -5.0 * v_star[::-1] - 3.0,  # high far from the goal
           "random": np.random.default_rng(0).normal(0, 2, mdp.n_states),
           "helpful": v_star}[potential_kind]
    cfg = TabularConfig("active_passive", total_steps=150_000, time_limit=6, alpha_start=0.2,
                        alpha_end=0.002, epsilon_start=1.0, epsilon_end=1.0,
                        eval_every=150_000, eval_episodes=0)
    [run] = train_tabular(mdp, cfg, [5], potential=phi)
    live = slice(0, mdp.n_states - 1)  # the goal's actions are never taken from the goal
    np.testing.assert_allclose(run.q_passive[live], q_star[live], atol=0.03)
    # the greedy passive policy is optimal: its exact expected return equals V* at the start
    assert run.exact_return[-1] == pytest.approx(
        float(mdp.initial @ finite_horizon_evaluation(mdp, greedy_policy(q_star), 6)[0]),
        abs=1e-9)


def test_time_limit_bootstrap_and_end_modes_closed_form() -> None:
    """One state, reward 1 per step, never terminates, time limit 1 (every step truncated).
    Fixed points with α = 1: passive (bootstraps) 1/(1-γ); active without bootstrap r + F with
    F = γc − c (kept, Φ ≡ c) or −c (zeroed); with bootstrap, 1 + γc − c + γ Q."""
    mdp = TabularMDP.from_transitions(1, 1, [(0, 0, 0, 1.0, 1.0, False)], [1.0], gamma=0.5)
    c = 0.75
    base = TabularConfig("active_passive", total_steps=200, time_limit=1, alpha_start=1.0,
                         alpha_end=1.0, eval_every=200, eval_episodes=1)
    for mode, active_boot, expected in [("kept", False, 1 + 0.5 * c - c),
                                        ("zeroed", False, 1 - c),
                                        ("kept", True, (1 + 0.5 * c - c) / 0.5)]:
        [run] = train_tabular(mdp, base.replace(end_mode=mode,
                                                active_bootstrap_on_truncation=active_boot),
                              [0], potential=[c])
        assert run.q_passive[0, 0] == pytest.approx(2.0)
        assert run.q_active is not None
        assert run.q_active[0, 0] == pytest.approx(expected), (mode, active_boot)
        assert (run.episode_length == 1).all() and not run.episode_terminated.any()
    [plain] = train_tabular(mdp, base.replace(algorithm="q_learning",
                                              passive_bootstrap_on_truncation=False), [0])
    assert plain.q_passive[0, 0] == 1.0


def test_same_seed_bit_identical_whatever_workers() -> None:
    mdp = random_mdp(3)
    phi = np.linspace(0, 1, mdp.n_states)
    for alg, pot in (("active_passive", phi), ("q_learning", None), ("delayed_q", None)):
        cfg = _cfg(alg, delayed_m=5)
        one = train_tabular(mdp, cfg, [0, 1, 2, 3], potential=pot, workers=1)
        two = train_tabular(mdp, cfg, [0, 1, 2, 3], potential=pot, workers=2)
        again = train_tabular(mdp, cfg, [2], potential=pot, workers=1)
        for a, b in zip(one, two, strict=True):
            _assert_same_run(a, b)
        _assert_same_run(one[2], again[0])
        assert not np.array_equal(one[0].q_passive, one[1].q_passive)


def test_evaluation_does_not_perturb_training() -> None:
    mdp = random_mdp(4)
    a, = train_tabular(mdp, _cfg(eval_every=300, eval_episodes=7), [9])
    b, = train_tabular(mdp, _cfg(eval_every=1000, eval_episodes=1), [9])
    assert np.array_equal(a.q_passive, b.q_passive)
    assert np.array_equal(a.episode_return, b.episode_return)


@pytest.mark.parametrize("algorithm", ["active_passive", "delayed_q"])
def test_without_exact_evaluation_only_the_exact_columns_change(algorithm: str) -> None:
    mdp = random_mdp(4)
    cfg = _cfg(algorithm=algorithm, eval_every=300, eval_episodes=3)
    with_exact, = train_tabular(mdp, cfg, [5])
    without, = train_tabular(mdp, cfg.replace(exact_eval=False), [5])
    assert np.isnan(without.exact_return).all() and np.isnan(without.exact_length).all()
    assert not np.isnan(with_exact.exact_length).any()
    for name in ("q_passive", "eval_length", "eval_return", "episode_return", "eval_step"):
        assert np.array_equal(getattr(with_exact, name), getattr(without, name)), name
    # a default config keeps the dict (and so the task keys of saved runs) it always had
    assert "exact_eval" not in cfg.to_dict()
    assert TabularConfig.from_dict(cfg.replace(exact_eval=False).to_dict()).exact_eval is False


@pytest.mark.parametrize("algorithm", ["q_learning", "active_passive", "delayed_q"])
def test_an_evaluation_model_changes_only_the_exact_columns(algorithm: str) -> None:
    """``eval_mdp``: the exact evaluation runs on another model of the same states and actions
    (at its own γ), and nothing else of the run changes."""
    mdp = random_mdp(4)
    rng = np.random.default_rng(2)
    other = TabularMDP(mdp.n_states, mdp.n_actions, mdp.ptr, mdp.next_state, mdp.prob,
                       rng.random(mdp.nnz), mdp.terminated, mdp.initial, 1.0)
    cfg = _cfg(algorithm=algorithm, eval_every=300, eval_episodes=3)
    plain, = train_tabular(mdp, cfg, [5])
    run, = train_tabular(mdp, cfg, [5], eval_mdp=other)
    for name in ("q_passive", "q_active", "eval_length", "eval_return", "episode_return",
                 "eval_step", "episode_length"):
        assert np.array_equal(getattr(plain, name), getattr(run, name)), name
    # the independent expectation: finite-horizon evaluation of each greedy table on ``other``
    ret, length = finite_horizon_evaluation(other, greedy_policy(run.q_passive), 12)
    assert run.exact_return[-1] == float(other.initial @ ret)
    assert run.exact_length[-1] == pytest.approx(float(other.initial @ length), abs=1e-12)
    assert not np.array_equal(run.exact_return, plain.exact_return)


def _two_region_model(seed: int) -> TabularMDP:
    """Starts in a region whose rows have 4 entries; an unreachable one has rows of 6: the
    start's chain alone would take the 4-entry sums, the whole model's the general ones."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(14):
        region = range(8) if s < 8 else range(8, 14)
        k = 4 if s < 8 else 6
        targets = rng.choice(region, k, replace=False)
        probs = rng.dirichlet(np.ones(k))
        ends = rng.random(k) < 0.15
        for a in range(2):
            for s2, p, end in zip(targets, probs, ends, strict=True):
                rows.append((s, a, int(s2), float(p), float(end) * (1.0 + a), bool(end)))
    initial = np.zeros(14)
    initial[rng.choice(8, 3, replace=False)] = rng.dirichlet(np.ones(3))
    return TabularMDP.from_transitions(14, 2, rows, initial=initial, gamma=1.0)


@pytest.mark.parametrize("seed", range(6))
def test_an_evaluation_model_gives_finite_horizon_evaluation_bit_for_bit(seed: int) -> None:
    """At every evaluation the exact return on ``eval_mdp`` is ``initial @ J_0`` of
    :func:`finite_horizon_evaluation` of that step's greedy table, to the last bit. With
    constant schedules a run stopped at step t is the full run's prefix, which gives the table."""
    other = _two_region_model(seed)
    mdp = TabularMDP(other.n_states, other.n_actions, other.ptr, other.next_state, other.prob,
                     other.reward, other.terminated, other.initial, 0.9)
    cfg = _cfg(algorithm="q_learning", total_steps=1200, eval_every=200, eval_episodes=0,
               alpha_start=0.3, alpha_end=0.3, epsilon_start=0.3, epsilon_end=0.3)
    run, = train_tabular(mdp, cfg, [seed], eval_mdp=other)
    for k, t in enumerate(run.eval_step.tolist()):
        if t == 0:
            q = np.zeros((mdp.n_states, mdp.n_actions))
        else:
            q = train_tabular(mdp, cfg.replace(total_steps=t), [seed])[0].q_passive
        ret, _ = finite_horizon_evaluation(other, greedy_policy(q), cfg.time_limit)
        assert run.exact_return[k] == float(other.initial @ ret), t


def test_a_bad_evaluation_model_is_refused_before_training() -> None:
    mdp = random_mdp(4)
    with pytest.raises(AbshapeError, match=r"eval_mdp has \d+ states"):
        train_tabular(mdp, _cfg(), [0], eval_mdp=TabularMDP.from_transitions(
            1, 1, [(0, 0, 0, 1.0, 0.0, True)], initial=[1.0], gamma=1.0))
    with pytest.raises(AbshapeError, match="exact_eval is False"):
        train_tabular(mdp, _cfg(exact_eval=False), [0], eval_mdp=mdp)
    with pytest.raises(AbshapeError, match="eval_mdp must be a TabularMDP"):
        train_tabular(mdp, _cfg(), [0], eval_mdp="success")  # type: ignore[arg-type]


def test_evaluation_points_and_exact_values() -> None:
    mdp = random_mdp(5)
    [run] = train_tabular(mdp, _cfg(total_steps=2300, eval_every=500), [1])
    assert run.eval_step.tolist() == [0, 500, 1000, 1500, 2000, 2300]
    assert run.eval_episode[0] == 0 and run.eval_episode[-1] == run.n_episodes
    assert run.episode_length.sum() <= 2300
    ret, length = finite_horizon_evaluation(mdp, greedy_policy(run.q_passive), 12)
    assert run.exact_return[-1] == pytest.approx(float(mdp.initial @ ret), abs=1e-12)
    assert run.exact_length[-1] == pytest.approx(float(mdp.initial @ length), abs=1e-12)
    # at step 0 every action ties: a uniform random walk
    uni = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    assert run.exact_length[0] == pytest.approx(
        float(mdp.initial @ finite_horizon_evaluation(mdp, uni, 12)[1]), abs=1e-12)


def test_rollouts_on_a_deterministic_chain() -> None:
    mdp = slippery_chain(n=4, slip=0.0, gamma=0.9)
    cfg = TabularConfig("q_learning", total_steps=4000, time_limit=20, eval_every=2000,
                        eval_episodes=5)
    [run] = train_tabular(mdp, cfg, [0])
    assert run.eval_length[-1] == 3.0 and run.eval_success[-1] == 1.0
    assert run.eval_return[-1] == pytest.approx(0.9 ** 2)
    assert run.exact_length[-1] == pytest.approx(3.0)


def test_delayed_q_terminal_masking_variants() -> None:
    """One decision into a terminal state with reward 0, m = 1: the masked update gives
    Q = 0 + ε1; the authors' unmasked variant bootstraps the terminal's optimistic 1/(1-γ)."""
    mdp = TabularMDP.from_transitions(
        2, 1, [(0, 0, 1, 1.0, 0.0, True), (1, 0, 1, 1.0, 0.0, True)], [1.0, 0.0], gamma=0.5)
    cfg = TabularConfig("delayed_q", total_steps=1, time_limit=5, delayed_m=1,
                        delayed_epsilon1=0.1, eval_every=1, eval_episodes=1)
    [masked] = train_tabular(mdp, cfg, [0])
    [unmasked] = train_tabular(mdp, cfg.replace(delayed_mask_terminal=False), [0])
    assert masked.q_passive[0, 0] == pytest.approx(0.1)
    assert unmasked.q_passive[0, 0] == pytest.approx(0.5 * 2.0 + 0.1)
    assert masked.q_passive[1, 0] == unmasked.q_passive[1, 0] == 2.0


def test_delayed_q_converges_on_a_small_mdp() -> None:
    mdp = slippery_chain(n=4, slip=0.1, gamma=0.9)
    cfg = TabularConfig("delayed_q", total_steps=30_000, time_limit=20, delayed_m=10,
                        delayed_epsilon1=0.01, eval_every=10_000, eval_episodes=0)
    [run] = train_tabular(mdp, cfg, [0])
    opt = finite_horizon_evaluation(mdp, greedy_policy(value_iteration(mdp).q_values), 20)
    assert run.exact_return[-1] == pytest.approx(float(mdp.initial @ opt[0]), abs=1e-9)
    # optimism: Q stays an upper bound of Q* (up to ε1-sized slack) on the pairs it learned
    q_star = value_iteration(mdp).q_values
    assert (run.q_passive[:3] >= q_star[:3] - 0.05).all()


def test_run_result_arrays_roundtrip_without_pickle(tmp_path: object) -> None:
    import pathlib
    mdp = random_mdp(6)
    [run] = train_tabular(mdp, _cfg(), [0], potential=np.ones(mdp.n_states))
    path = pathlib.Path(str(tmp_path)) / "run.npz"
    np.savez(path, **run.to_arrays())
    with np.load(path, allow_pickle=False) as data:
        back = RunResult.from_arrays(data)
    _assert_same_run(run, back)
    assert back.config == run.config and back.seed == 0 and back.q_active is not None
    with pytest.raises(AbshapeError, match="metadata"):
        RunResult.from_arrays({"q_passive": run.q_passive})


@pytest.mark.parametrize(("kwargs", "field"), [
    (dict(potential=np.zeros(3)), "potential has shape"),
    (dict(potential=np.array([0.0, np.nan, 0, 0, 0, 0])), "potential"),
    (dict(seeds=[-1]), "seed"),
    (dict(seeds=3), "seeds"),
    (dict(seeds=[]), "seeds"),
    (dict(workers=0), "workers"),
])
def test_bad_inputs_raise_before_training(kwargs: dict[str, object], field: str) -> None:
    mdp = random_mdp(7)
    args: dict[str, object] = dict(seeds=[0], potential=None, workers=None)
    args.update(kwargs)
    with pytest.raises(AbshapeError, match=field):
        train_tabular(mdp, _cfg(), **args)  # type: ignore[arg-type]


def test_delayed_q_rejects_potential_and_bad_rewards() -> None:
    mdp = random_mdp(8)
    with pytest.raises(AbshapeError, match="potential"):
        train_tabular(mdp, _cfg("delayed_q"), [0], potential=np.zeros(mdp.n_states))
    big = TabularMDP.from_transitions(1, 1, [(0, 0, 0, 1.0, 2.0, True)], [1.0], 0.9)
    with pytest.raises(AbshapeError, match="rewards"):
        train_tabular(big, _cfg("delayed_q"), [0])
    with pytest.raises(AbshapeError, match="TabularConfig"):
        train_tabular(mdp, {"algorithm": "q_learning"}, [0])  # type: ignore[arg-type]


@pytest.mark.slow
def test_delayed_q_on_rooms8_matches_the_c_measurement() -> None:
    """SPEC §2.4: a C version of Strehl's rule on 8-rooms (m 30, ε1 .005, γ .98) reached the
    goal about 42 times in 500k steps; the unmasked variant instead converges."""
    from abshape.envs.grid import grid_mdp
    from abshape.envs.maps import load_map
    mdp = grid_mdp(load_map("rooms8"), 0.05, 0.98)
    cfg = TabularConfig("delayed_q", 500_000, 100, delayed_m=30, delayed_epsilon1=0.005,
                        eval_every=250_000, eval_episodes=0)
    goals = [int(r.episode_terminated.sum()) for r in train_tabular(mdp, cfg, [0, 1, 2])]
    assert all(20 <= g <= 90 for g in goals), goals
    unmasked = train_tabular(mdp, cfg.replace(delayed_mask_terminal=False), [0])
    assert unmasked[0].exact_length[-1] < 40


def test_alpha_schedule_closed_form() -> None:
    """One state, reward 1, time limit 1, no bootstrap: Q_{t+1} = Q_t + α_t (1 − Q_t), so
    1 − Q_N = Π_t (1 − α_t) with α_t linear from α_start to α_end over the run."""
    mdp = TabularMDP.from_transitions(1, 1, [(0, 0, 0, 1.0, 1.0, False)], [1.0], gamma=0.9)
    n = 50
    cfg = TabularConfig("q_learning", total_steps=n, time_limit=1, alpha_start=0.3,
                        alpha_end=0.05, passive_bootstrap_on_truncation=False, eval_every=n)
    [run] = train_tabular(mdp, cfg, [0])
    alphas = 0.3 + (0.05 - 0.3) * np.arange(n) / n
    assert run.q_passive[0, 0] == pytest.approx(1.0 - np.prod(1.0 - alphas), abs=1e-12)
