"""``abshape env``: exact success on envs users bring, checks, errors, determinism.

The expectations are computed independently of :mod:`abshape.experiments.envs`: backward
induction in plain Python on the env's own ``P``, Monte Carlo in the real env, hand-computed
potentials.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import gymnasium as gym
import numpy as np
import pytest

from abshape.agents.config import TabularConfig
from abshape.agents.engine import train_tabular
from abshape.cli import main
from abshape.core import AbshapeError
from abshape.experiments import env_plan, env_train, envs, envs_sb3
from abshape.mdp import finite_horizon_evaluation, greedy_policy

TIMING = envs.EnvResult.TIMING_KEYS
ABSTRACT_NEXT_TO_GOAL = 0.9 / (1 - 0.1 * 0.9)  # V* of a block one move from the goal block


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["env", *args, "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    # every warning is one line on stderr, printed before training (and in the JSON)
    assert captured.err.splitlines() == [f"abshape env: warning: {w}" for w in out["warnings"]]
    return out


def success_by_hand(P: dict, policy, horizon: int, start: int = 0) -> float:
    """P(goal within ``horizon``) by backward induction on the env's own P, in plain Python.

    ``policy(s, k)`` gives action probabilities with k steps left (None: the optimal policy,
    maximising over actions). A goal is a terminating entry with reward > 0.
    """
    n_states, n_actions = len(P), len(P[0])
    v = [0.0] * n_states
    for k in range(1, horizon + 1):
        new = []
        for s in range(n_states):
            qs = [sum(p * ((1.0 if done and r > 0 else 0.0) + (0.0 if done else v[s2]))
                      for p, s2, r, done in P[s][a]) for a in range(n_actions)]
            new.append(max(qs) if policy is None else
                       sum(w * q for w, q in zip(policy(s, k), qs, strict=True)))
        v = new
    return v[start]


# ----------------------------------------------------------------------------- success
def test_frozenlake_4x4_deterministic_q_learning_reaches_the_goal(capsys):
    out = run_json(capsys, "FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}',
                   "--learner", "q_learning", "--steps", "5000", "--seeds", "2")
    # a deterministic 6-move path exists, so the best policy succeeds surely
    assert out["optimal_success_rate"] == 1.0
    assert out["success_rate"] == 1.0 and out["success_rate_per_seed"] == [1.0, 1.0]
    assert all(s is not None and s <= 5000 for s in out["steps_to_90pct_success"])
    for key in ("env", "learner", "n_states", "abstract_states", "success_rate",
                "success_rate_per_seed", "steps_to_90pct_success", "steps_per_s",
                "optimal_success_rate", "warnings", "failure_terminations",
                "goal_reward_vs_potential", "steps_to_90pct_of_optimal"):
        assert key in out
    # --abstraction auto: 4 squares of 2x2 cells, the holes and the goal
    assert (out["env"], out["learner"], out["n_states"], out["abstract_states"]) == (
        "FrozenLake-v1", "q_learning", 16, 6)
    assert out["warnings"] == []  # nothing is shaped
    # each curve's last point is the final success, and steps_to_90pct is read off the curve
    for curve, final, first in zip(out["success_curves"], out["success_rate_per_seed"],
                                   out["steps_to_90pct_success"], strict=True):
        assert curve[-1] == final
        k = out["eval_steps"].index(first)
        assert min(curve[k:]) >= 0.9 and (k == 0 or curve[k - 1] < 0.9)


def test_optimal_success_of_frozenlake_8x8_slippery_matches_an_independent_computation():
    env = gym.make("FrozenLake8x8-v1")
    model = envs.load_env_model("FrozenLake8x8-v1")
    assert model.time_limit == 200
    ours = envs.optimal_success_probability(envs.success_mdp(model), model.time_limit)
    by_hand = success_by_hand(env.unwrapped.P, None, model.time_limit)
    assert ours == pytest.approx(by_hand, abs=1e-12)
    assert 0.5 < ours < 1.0  # slippery: some start moves may slide into a hole


def test_optimal_success_is_what_the_optimal_policy_scores_in_the_real_env():
    # FrozenLake-v1 with the 8x8 map keeps FrozenLake-v1's time limit, 100 steps.
    env = gym.make("FrozenLake-v1", map_name="8x8")
    P = env.unwrapped.P
    model = envs.load_env_model("FrozenLake-v1", {"map_name": "8x8"})
    assert model.time_limit == 100
    p = envs.optimal_success_probability(envs.success_mdp(model), 100)
    # the optimal (time-dependent) policy by hand, then rolled out in the env itself
    n = len(P)
    best = np.zeros((101, n), dtype=int)
    v = [0.0] * n
    for k in range(1, 101):
        qs = [[sum(q * ((r > 0 and d) + (0.0 if d else v[s2])) for q, s2, r, d in P[s][a])
               for a in range(4)] for s in range(n)]
        best[k] = [int(np.argmax(q)) for q in qs]
        v = [max(q) for q in qs]
    episodes, wins = 2000, 0
    obs, _ = env.reset(seed=7)
    for _ in range(episodes):
        obs, _ = env.reset()
        for t in range(100):
            obs, r, terminated, truncated, _ = env.step(int(best[100 - t, obs]))
            if terminated or truncated:
                break
        wins += r > 0
    sigma = np.sqrt(p * (1 - p) / episodes)
    assert abs(wins / episodes - p) < 5 * sigma


def test_success_is_reaching_a_goal_not_any_termination():
    # An untrained table (all zero: ties everywhere) acts uniformly at random: on slippery 8x8
    # FrozenLake it nearly always ends in a hole, which is no success.
    env = gym.make("FrozenLake-v1", map_name="8x8")
    model = envs.load_env_model("FrozenLake-v1", {"map_name": "8x8"})
    success = envs.greedy_success(envs.success_mdp(model), np.zeros((64, 4)), 100)
    by_hand = success_by_hand(env.unwrapped.P, lambda s, k: [0.25] * 4, 100)
    assert success == pytest.approx(by_hand, abs=1e-12)
    assert success < 0.01
    _, length = finite_horizon_evaluation(model.mdp, greedy_policy(np.zeros((64, 4))), 100)
    assert length[0] < 50  # the random walk does terminate, early: in holes


def test_the_success_curve_is_measured_inside_the_run_on_the_success_model():
    # With constant schedules a run stopped at step t is the full run's prefix, so its final
    # table is the full run's at t: the in-run exact evaluation on the success model at t must
    # be that table's success by finite_horizon_evaluation (greedy_success), bit for bit: the
    # evaluation reads the success model's own arrays, in the order that function sums.
    model = envs.load_env_model("FrozenLake-v1", {"map_name": "8x8"})
    mdp, success = model.mdp, envs.success_mdp(model)
    phi = np.linspace(0.0, 1.0, 64)
    for algorithm, pot in (("q_learning", None), ("active_passive", phi), ("delayed_q", None)):
        cfg = TabularConfig(algorithm, 6000, 100, eval_every=1000, eval_episodes=0,
                            delayed_m=5, alpha_start=0.3, alpha_end=0.3, epsilon_start=0.2,
                            epsilon_end=0.2)
        [run] = train_tabular(mdp, cfg, [3], potential=pot, workers=1, eval_mdp=success)
        assert run.exact_return[-1] == envs.greedy_success(success, run.q_passive, 100)
        for k, t in enumerate(run.eval_step.tolist()[1:-1], start=1):
            [prefix] = train_tabular(mdp, cfg.replace(total_steps=t), [3], potential=pot,
                                     workers=1)
            expected = envs.greedy_success(success, prefix.q_passive, 100)
            assert run.exact_return[k] == expected, (algorithm, t)  # bit for bit
        # the evaluation model changes nothing of the training
        [plain] = train_tabular(mdp, cfg, [3], potential=pot, workers=1)
        assert np.array_equal(plain.q_passive, run.q_passive)
        assert not np.array_equal(plain.exact_return, run.exact_return)


# ----------------------------------------------------------------------------- abstractions
def test_quadrants_keep_the_goal_apart_and_a_file_gives_the_same_abstraction(tmp_path):
    model = envs.load_env_model("FrozenLake-v1", {"map_name": "8x8"})
    q = envs.build_abstraction(model, "quadrants")
    grid = q.labels.reshape(8, 8)
    assert grid[7, 7] == 4 and (q.labels == 4).sum() == 1  # the goal cell alone
    assert grid[0, 0] == 0 and grid[0, 7] == 1 and grid[7, 0] == 2 and grid[6, 6] == 3
    assert q.potential[63] == 0.0
    assert q.potential[62] == pytest.approx(ABSTRACT_NEXT_TO_GOAL)  # quadrant 3 borders the goal
    path = tmp_path / "quadrants.json"
    path.write_text(json.dumps(q.labels.tolist()))
    f = envs.build_abstraction(model, str(path))
    assert np.array_equal(f.labels, q.labels) and np.array_equal(f.potential, q.potential)


def test_taxi_quadrants_are_taxi_quadrant_times_passenger_phase():
    model = envs.load_env_model("Taxi-v4")
    a = envs.build_abstraction(model, "quadrants")
    assert a.n_blocks == 9  # 4 quadrants x (waiting, in the taxi) + delivered
    base = gym.make("Taxi-v4").unwrapped
    delivered = [s for s in range(500) if (lambda r, c, p, d: p == d)(*base.decode(s))]
    assert len(set(a.labels[delivered].tolist())) == 1
    # the goal (a drop-off) is entered only from the taxi phase: potentials before it are the
    # in-taxi blocks next to the delivered block
    out = envs.model_checks(model, a.potential, 0.99, "kept")
    assert out.failure_terminations == 0 and out.warnings == ()
    assert out.potential_before_goal_max == pytest.approx(ABSTRACT_NEXT_TO_GOAL)


def test_abshape_rooms_are_the_maps_rooms():
    model = envs.load_env_model("abshape/Rooms8-v0")
    a = envs.build_abstraction(model, "rooms")
    assert a.n_blocks == 8
    assert np.array_equal(a.labels, np.asarray(model.grid.cell_region))


# ----------------------------------------------------------------------------- checks
def test_failure_terminations_are_counted_and_warned_about(capsys):
    model = envs.load_env_model("FrozenLake-v1", {"is_slippery": False})
    desc = ["".join(c.decode() for c in row) for row in gym.make("FrozenLake-v1").unwrapped.desc]
    moves = ((-1, 0), (0, 1), (1, 0), (0, -1))  # left, down, right, up as (dx, dy)
    into_holes = 0
    for y in range(4):
        for x in range(4):
            if desc[y][x] in "HG":
                continue
            for dx, dy in moves:
                x2, y2 = min(max(x + dx, 0), 3), min(max(y + dy, 0), 3)
                into_holes += desc[y2][x2] == "H"
    a = envs.build_abstraction(model, "quadrants")
    checks = envs.model_checks(model, a.potential, 0.99, "kept")
    assert checks.failure_terminations == into_holes == 9
    assert len(checks.warnings) == 1 and "failure" in checks.warnings[0]
    assert envs.model_checks(model, a.potential, 0.99, "zeroed").warnings == ()
    # and with the paper's rule (--failure-end-mode kept) the command prints it before
    # training, one line, and puts it in the JSON
    out = run_json(capsys, "FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}',
                   "--learner", "ours", "--steps", "2000", "--seeds", "1",
                   "--failure-end-mode", "kept", "--abstraction", "quadrants")
    assert out["warnings"] == list(checks.warnings)
    assert out["failure_terminations"]["transitions"] == 9
    assert (out["failure_end_mode"], out["failure_states"]) == ("kept", 0)
    # by default the four holes (cells 5, 7, 11, 12) get Φ = 0: dying is never paid for
    out = run_json(capsys, "FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}',
                   "--learner", "ours", "--steps", "2000", "--seeds", "1")
    assert out["warnings"] == []
    assert (out["failure_end_mode"], out["failure_states"]) == ("zeroed", 4)
    assert out["failure_terminations"] == {"transitions": 9, "max_potential_at_failure": 0.0}


def test_a_goal_reward_below_the_potential_is_measured_and_warned_about():
    # CliffWalking pays -1 on every step, its goal included: the last step into the goal is
    # shaped to -1 + γ Φ(goal) - Φ(before) = -1 - 0.9 / 0.91.
    model = envs.load_env_model("CliffWalking-v1")
    assert model.time_limit == envs.DEFAULT_TIME_LIMIT and model.goal.sum() > 0
    a = envs.build_abstraction(model, "quadrants")
    checks = envs.model_checks(model, a.potential, 0.99, "kept")
    assert checks.goal_reward_min == -1.0
    assert checks.last_step_shaped_min == pytest.approx(-1 - ABSTRACT_NEXT_TO_GOAL)
    assert checks.failure_terminations == 0
    assert len(checks.warnings) == 1 and "below the potential" in checks.warnings[0]


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(("args", "needle"), [
    (["FrozenLak-v1"], "did you mean 'FrozenLake-v1'"),
    (["CartPole-v1"], "no exact model and no index: supported are toy-text"),
    (["FrozenLake-v1", "--env-kwargs", '{"map_name": 8x8}'], "line 1, column 15 (char 14)"),
    (["FrozenLake-v1", "--env-kwargs", "[1]"], "must be a JSON object"),
    (["FrozenLake-v1", "--env-kwargs", '{"colour": 1}'], "cannot make FrozenLake-v1"),
    (["FrozenLake-v1", "--abstraction", "rooms"], "has no grid with wall cells"),
    (["FrozenLake-v1", "--abstraction", "quadrant"], "did you mean 'quadrants'"),
    (["FrozenLake-v1", "--layout-seed", "2"], "--layout-seed is for MiniGrid"),
    (["Taxi-v4", "--learner", "delayed_q"], "rewards in [0, 1]"),
    (["abshape/Rooms8Abstract-v0"], "supported abshape ids"),
])
def test_bad_input_is_one_line_before_any_work(args, needle, capsys, monkeypatch):
    def no_training(*a, **k):
        raise AssertionError("trained despite bad input")

    monkeypatch.setattr(env_train, "tabular_curves", no_training)
    assert main(["env", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and err.startswith("abshape env: error:")


def test_a_partition_file_with_the_wrong_number_of_states_is_refused(tmp_path, capsys):
    path = tmp_path / "p.json"
    path.write_text(json.dumps([0] * 15))
    assert main(["env", "FrozenLake-v1", "--abstraction", str(path)]) == 2
    assert "has 15 labels, but FrozenLake-v1 has 16 states" in capsys.readouterr().err
    path.write_text(json.dumps([0] * 16))  # the goal with the other cells: Assumption 4
    assert main(["env", "FrozenLake-v1", "--abstraction", str(path)]) == 2
    assert "Assumption 4" in capsys.readouterr().err


def test_quadrants_need_a_grid():
    model = dataclasses.replace(envs.load_env_model("FrozenLake-v1"), positions=None)
    with pytest.raises(AbshapeError, match="quadrants need a grid"):
        envs.build_abstraction(model, "quadrants")


def test_minigrid_without_minigrid_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "minigrid", None)  # import minigrid now fails
    with pytest.raises(AbshapeError, match=r"install abshape\[minigrid\]"):
        envs.load_env_model("MiniGrid-FourRooms-v0")


# ----------------------------------------------------------------------------- determinism
def test_the_same_command_twice_gives_the_same_json(capsys):
    args = ("FrozenLake-v1", "--env-kwargs", '{"map_name": "8x8"}', "--learner", "ours",
            "--steps", "20000", "--seeds", "2")
    a, b = run_json(capsys, *args), run_json(capsys, *args)
    for key in TIMING:
        a.pop(key), b.pop(key)
    assert a == b
    assert a["time_limit"] == 100 and len(a["success_curves"]) == 2


# ----------------------------------------------------------------------------- MiniGrid
def test_minigrid_rooms_and_a_short_run(capsys):
    pytest.importorskip("minigrid")
    model = envs.load_env_model("MiniGrid-FourRooms-v0", layout_seed=0)
    a = envs.build_abstraction(model, "rooms")
    assert a.n_blocks == 5  # four rooms and the goal
    goal_blocks = set(a.labels[model.goal_states].tolist())
    assert len(goal_blocks) == 1 and not np.isin(a.labels[~model.goal_states],
                                                 list(goal_blocks)).any()
    out = run_json(capsys, "MiniGrid-FourRooms-v0", "--steps", "20000", "--seeds", "1")
    assert (out["n_states"], out["abstract_states"], out["layout_seed"]) == (
        model.mdp.n_states, 5, 0)
    assert out["optimal_success_rate"] == 1.0  # deterministic, goal within MiniGrid's limit


@pytest.mark.slow
def test_minigrid_doorkey_rooms_carry_the_key_and_the_locked_door(capsys):
    pytest.importorskip("minigrid")
    from abshape.envs.minigrid import minigrid_model

    model = envs.load_env_model("MiniGrid-DoorKey-8x8-v0", layout_seed=0)
    a = envs.build_abstraction(model, "rooms")
    keys = minigrid_model("MiniGrid-DoorKey-8x8-v0", 0, 0.99).index.keys
    n_doors = 1
    for b in range(a.n_blocks):  # a block never mixes door states or key carried / not
        inside = [keys[s] for s in np.flatnonzero(a.labels == b)]
        assert len({k[2] for k in inside}) == 1
        assert len({-1 in k[2 + n_doors:] for k in inside}) == 1
    out = run_json(capsys, "MiniGrid-DoorKey-8x8-v0", "--seeds", "2")
    assert out["success_rate_per_seed"] == [1.0, 1.0]


# ----------------------------------------------------------------------------- SB3
@pytest.mark.slow
@pytest.mark.deep
@pytest.mark.parametrize("learner", ["sb3-dqn", "sb3-ppo"])
def test_sb3_learners_run_and_reproduce(learner, capsys):
    pytest.importorskip("stable_baselines3")
    args = ("FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--learner", learner,
            "--steps", "600", "--eval-every", "200", "--seeds", "1")
    a, b = run_json(capsys, *args), run_json(capsys, *args)
    for key in TIMING:
        a.pop(key), b.pop(key)
    assert a == b
    assert a["eval_steps"] == [0, 200, 400, 600] and len(a["success_curves"][0]) == 4
    assert 0.0 <= a["success_rate"] <= a["optimal_success_rate"] == 1.0


def test_the_potential_is_scaled_to_a_goal_reward_below_one():
    pytest.importorskip("minigrid")
    # the room before the goal is worth 0.9 / 0.91 in the abstract MDP (one move, failure 0.1,
    # γ 0.9): against a goal reward of 0.1 the last step is shaped to 0.1 - 0.989 < 0; scaled by
    # the goal reward, to 0.1 (1 - 0.989) > 0
    v_before = 0.9 / 0.91
    plain = envs.plan_env_run("MiniGrid-LavaGapS7-v0", goal_reward=0.1, potential_scale="none")
    scaled = envs.plan_env_run("MiniGrid-LavaGapS7-v0", goal_reward=0.1)
    assert (plain.potential_scale, scaled.potential_scale) == (1.0, 0.1)
    assert plain.checks.last_step_shaped_min == pytest.approx(0.1 - v_before, abs=1e-9)
    assert scaled.checks.last_step_shaped_min == pytest.approx(0.1 * (1 - v_before), abs=1e-9)
    assert any("punished" in w for w in plain.checks.warnings)
    assert scaled.checks.warnings == ()
    np.testing.assert_allclose(scaled.abstraction.potential, 0.1 * plain.abstraction.potential)
    with pytest.raises(AbshapeError, match="--goal-reward is for MiniGrid ids"):
        envs.plan_env_run("FrozenLake-v1", goal_reward=0.5)


# ----------------------------------------------------------------------------- MiniGrid's reward
def test_minigrid_own_reward_is_paid_by_the_live_env_and_sets_the_scale():
    pytest.importorskip("minigrid")
    # Empty-5x5: the goal is 4 forward moves and 1 turn away; MiniGrid's max_steps is 100
    forward, right = 2, 1
    path = [forward, forward, right, forward, forward]
    paid = {}
    for goal_reward in ("minigrid", 0.5):
        model = envs.load_env_model("MiniGrid-Empty-5x5-v0", goal_reward=goal_reward)
        env = model.make_env()
        for _episode in range(2):  # the step count restarts with each episode
            env.reset()
            rewards = [env.step(a)[1] for a in path]
        paid[goal_reward] = rewards
    # MiniGrid's own reward, by its formula: 1 - 0.9 t / max_steps on arrival at step t = 5
    assert paid["minigrid"] == pytest.approx([0, 0, 0, 0, 1 - 0.9 * 5 / 100])
    assert paid[0.5] == [0, 0, 0, 0, 0.5]  # the model's constant, paid by the live env too
    own = envs.load_env_model("MiniGrid-Empty-5x5-v0", goal_reward="minigrid")
    assert own.goal_reward_range == pytest.approx((1 - 0.9 * 100 / 100, 1 - 0.9 / 100))
    cut = envs.load_env_model("MiniGrid-Empty-5x5-v0", goal_reward="minigrid", time_limit=20)
    assert cut.goal_reward_range == pytest.approx((1 - 0.9 * 20 / 100, 1 - 0.9 / 100))
    assert envs.potential_scale_for(cut, "scale") == pytest.approx(0.82)
    assert envs.resolve_potential_scale(cut, "auto") == "goal"  # auto: Φ = 1 at the goal
    assert envs.potential_scale_for(cut, "none") == 1.0
    assert own.goal_reward_range is not None and envs.load_env_model(
        "MiniGrid-Empty-5x5-v0").goal_reward_range is None


def test_minigrid_own_reward_below_the_potential_is_warned_about_and_fixed_by_auto():
    pytest.importorskip("minigrid")
    # LavaGapS7: MiniGrid pays 0.1 at its limit (196 steps); the block before the goal is worth
    # 0.9 / 0.91 in the abstract MDP, so unscaled the last step can be shaped to 0.1 - 0.989
    v_before = 0.9 / 0.91
    plain = envs.plan_env_run("MiniGrid-LavaGapS7-v0", goal_reward="minigrid",
                              potential_scale="none")
    scaled = envs.plan_env_run("MiniGrid-LavaGapS7-v0", goal_reward="minigrid",
                               potential_scale="scale")
    auto = envs.plan_env_run("MiniGrid-LavaGapS7-v0", goal_reward="minigrid")
    assert plain.checks.goal_reward_min == pytest.approx(0.1)
    assert plain.checks.last_step_shaped_min == pytest.approx(0.1 - v_before, abs=1e-9)
    assert any("at the time limit" in w for w in plain.checks.warnings)
    # scale: Φ x 0.1, so the last step is 0.1 (1 - 0.989) > 0
    assert scaled.potential_scale == pytest.approx(0.1)
    assert scaled.checks.last_step_shaped_min == pytest.approx(0.1 * (1 - v_before), abs=1e-9)
    # auto is goal here: Φ unscaled, but Φ = 1 at the goal (kept): 0.1 + γ 1 - 0.989 > 0
    assert (auto.potential_scale, auto.goal_potential) == (1.0, 1.0)
    assert auto.checks.last_step_shaped_min == pytest.approx(0.1 + 0.99 - v_before, abs=1e-9)
    assert scaled.checks.warnings == auto.checks.warnings == ()
    # the compiled path has no goal potential: refused in one line
    with pytest.raises(AbshapeError, match="--potential-scale goal is for the live-env"):
        envs.plan_env_run("MiniGrid-LavaGapS7-v0", potential_scale="goal")


def test_walking_a_deterministic_policy_scores_what_the_exact_evaluation_does():
    # the cheap evaluation of SB3 policies on deterministic models against the full one
    model = envs.load_env_model("FrozenLake-v1", {"is_slippery": False})
    success = envs.success_mdp(model)
    start = envs_sb3.deterministic_start(success)
    assert start == 0
    rng = np.random.default_rng(0)
    scores = []
    for limit in (6, 7, 100):  # the shortest path is 6 steps
        for _ in range(100):
            policy = rng.integers(1, 3, size=16)  # down or right: some reach the goal
            policy[rng.random(16) < 0.2] = rng.integers(0, 4)  # and some loop
            walked = envs_sb3.walk_success(success, start, lambda s, p=policy: int(p[s]), limit)
            assert walked == envs.policy_success(success, policy, limit)
            scores.append(walked)
    assert 0 < sum(scores) < len(scores)  # both outcomes were checked
    assert envs_sb3.deterministic_start(envs.success_mdp(envs.load_env_model("FrozenLake-v1"))) \
        is None  # slippery: walked never


# ----------------------------------------------------------------------------- --analyze-only
def test_analyze_only_reports_every_check_without_training(capsys, monkeypatch):
    def no_training(*a, **k):
        raise AssertionError("trained with --analyze-only")

    monkeypatch.setattr(env_train, "tabular_curves", no_training)
    assert main(["env", "FrozenLake-v1", "--analyze-only", "--failure-end-mode", "kept",
                 "--abstraction", "quadrants", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    plan = envs.plan_env_run("FrozenLake-v1", failure_end_mode="kept")
    c = plan.checks
    assert out["failure_ends"] == {"transitions": c.failure_terminations,
                                   "max_potential_at_failure": c.failure_potential_max,
                                   "zeroed_states": 0}
    assert out["reward_scale"]["min_last_step_shaped_reward"] == c.last_step_shaped_min
    assert out["warnings"] == list(c.warnings) and len(c.warnings) == 1
    # the success definition, and the optimum by backward induction on the env's own P
    P = gym.make("FrozenLake-v1").unwrapped.P
    assert out["success"]["optimal_success_rate"] == pytest.approx(
        success_by_hand(P, None, 100), abs=1e-12)
    assert "never any termination" in out["success"]["definition"]
    assert main(["env", "FrozenLake-v1", "--analyze-only"]) == 0
    text = capsys.readouterr().out
    assert "failure ends   ok" in text and "reward scale   ok" in text  # zeroed by default


def test_analyze_an_env_id_gives_its_abstractions_delta_and_value_loss(capsys):
    assert main(["analyze", "FrozenLake-v1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == "FrozenLake-v1" and out["n_states"] == 16
    assert out["delta"] >= 0.0 and out["value_loss"] >= 0.0 and out["goal_consistent"]
    assert main(["analyze", "FrozenLake-v1", "--png", "/tmp"]) == 2
    err = capsys.readouterr().err
    assert "--png is for maps" in err and err.count("\n") == 1


def test_no_shaping_is_for_sb3_only(capsys):
    assert main(["env", "FrozenLake-v1", "--no-shaping"]) == 2
    assert "unshaped baseline is q_learning" in capsys.readouterr().err
    assert main(["env", "MiniGrid-Empty-5x5-v0", "--goal-reward", "lots"]) == 2
    assert "give a number > 0, or minigrid" in capsys.readouterr().err


def test_minigrid_own_reward_trains_on_the_live_env_and_is_evaluated_exactly():
    pytest.importorskip("minigrid")
    r = envs.train_on_env("MiniGrid-Empty-5x5-v0", goal_reward="minigrid", learner="q_learning",
                          steps=3000, seeds=[0], eval_every=1000)
    model = envs.load_env_model("MiniGrid-Empty-5x5-v0", goal_reward="minigrid")
    success = envs.success_mdp(model)
    # before any update the table is all zeros: the greedy policy is uniform over all actions
    S, A = success.n_states, success.n_actions
    uniform = envs.policy_success(success, np.full((S, A), 1.0 / A), model.time_limit)
    assert r.eval_steps == (0, 1000, 2000, 3000)
    assert r.success_curves[0][0] == pytest.approx(uniform, abs=1e-12) and 0 < uniform < 1
    assert r.success_rate == r.optimal_success_rate == 1.0  # a 5-step path, deterministic
    assert r.goal_reward_range == pytest.approx((0.1, 0.991))


@pytest.mark.slow
@pytest.mark.deep
def test_sb3_without_shaping_is_the_plain_env(capsys):
    pytest.importorskip("stable_baselines3")
    args = ("FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--learner", "sb3-dqn",
            "--steps", "400", "--eval-every", "200", "--seeds", "1", "--failure-end-mode",
            "kept")
    shaped = run_json(capsys, *args)
    plain = run_json(capsys, *args, "--no-shaping")
    assert plain["end_mode"] == plain["failure_end_mode"] == "none"
    assert plain["warnings"] == [] and len(shaped["warnings"]) == 1  # the checks are shaping's
    assert plain["eval_steps"] == shaped["eval_steps"] == [0, 200, 400]


def test_a_truncation_end_mode_of_its_own_changes_only_truncations(capsys):
    # deterministic FrozenLake 4x4 with a time limit of 3 steps: the goal (6 steps away) is never
    # reached, so every episode ends in a hole or at the limit; kept at truncations is the same
    # run as the default (end mode kept), zeroed at truncations is another
    base = ("FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--time-limit", "3",
            "--steps", "3000", "--seeds", "1", "--eval-every", "1000")
    default = run_json(capsys, *base)
    kept = run_json(capsys, *base, "--truncation-end-mode", "kept")
    for key in TIMING:
        default.pop(key), kept.pop(key)
    assert kept == default
    plan = envs.plan_env_run("FrozenLake-v1", truncation_end_mode="zeroed")
    assert env_plan.tabular_configs(plan)[1].truncation_end_mode == "zeroed"
    with pytest.raises(AbshapeError, match="--truncation-end-mode"):
        envs.plan_env_run("FrozenLake-v1", truncation_end_mode="sometimes")


# ----------------------------------------------------------------------------- --abstract-model
def _same_mdp(a, b) -> bool:
    return (a.n_states == b.n_states and a.n_actions == b.n_actions and a.gamma == b.gamma
            and all(np.array_equal(getattr(a, f), getattr(b, f))
                    for f in ("ptr", "next_state", "prob", "reward", "terminated", "initial")))


FROZENLAKE_4X4_QUADRANTS = [0, 0, 1, 1, 0, 0, 1, 1, 2, 2, 3, 3, 2, 2, 3, 4]  # goal: state 15


@pytest.mark.parametrize("slippery", [False, True])
def test_the_induced_abstract_level_is_the_model_induced_from_the_ground(slippery):
    from abshape.abstraction import induced_abstract_mdp, partition_abstract_mdp
    from abshape.mdp import TabularMDP, value_iteration

    kwargs = {"is_slippery": slippery}
    plan = envs.plan_env_run("FrozenLake-v1", env_kwargs=kwargs, abstract_model="induced",
                             steps=1000, seeds=[0])
    ground = TabularMDP.from_gymnasium(gym.make("FrozenLake-v1", **kwargs), 0.99)
    goals = np.arange(16) == 15
    expected = induced_abstract_mdp(ground, FROZENLAKE_4X4_QUADRANTS, 0.9, goals=goals)
    a = plan.abstraction
    assert a.model == "induced" and a.labels.tolist() == FROZENLAKE_4X4_QUADRANTS
    assert _same_mdp(a.mdp, expected)
    v = value_iteration(expected).values
    assert np.array_equal(a.potential, v[FROZENLAKE_4X4_QUADRANTS])
    # the flag changes the model: the neighbour model of the same partition is another MDP
    neighbours = partition_abstract_mdp(ground, FROZENLAKE_4X4_QUADRANTS, 0.1, 0.9, goals=goals)
    assert not _same_mdp(a.mdp, neighbours)
    default = envs.plan_env_run("FrozenLake-v1", env_kwargs=kwargs, steps=1000, seeds=[0])
    assert default.abstraction.model == "neighbours"
    assert _same_mdp(default.abstraction.mdp, neighbours)


def test_abstract_model_neighbours_is_the_default_and_induced_trains(capsys):
    args = ("FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--steps", "2000",
            "--seeds", "1", "--abstraction", "quadrants")
    default = run_json(capsys, *args)
    explicit = run_json(capsys, *args, "--abstract-model", "neighbours")
    induced = run_json(capsys, *args, "--abstract-model", "induced")
    for out in (default, explicit, induced):
        for key in TIMING:
            out.pop(key)
    assert default == explicit and default["abstract_model"] == "neighbours"
    assert induced["abstract_model"] == "induced" and induced["abstract_states"] == 5
    assert {k for k in default if default[k] != induced[k]} <= {
        "abstract_model", "success_rate", "success_rate_per_seed", "steps_to_90pct_success",
        "steps_to_90pct_of_optimal", "success_curves", "goal_reward_vs_potential",
        "failure_terminations", "warnings", "abstract_level"}


def test_a_bad_abstract_model_is_refused(capsys):
    assert main(["env", "FrozenLake-v1", "--abstract-model", "exact"]) == 2  # by argparse
    err = capsys.readouterr().err
    assert "argument --abstract-model: invalid choice: 'exact'" in err and err.count("\n") == 1
    with pytest.raises(AbshapeError, match="--abstract-model 'exact': use neighbours"):
        envs.plan_env_run("NoSuchEnv-v0", abstract_model="exact")  # before loading the env


def test_an_induced_model_over_its_budget_is_one_line_before_any_work(tmp_path, capsys,
                                                                      monkeypatch):
    from abshape.abstraction import induced

    def no_model(*a, **k):
        raise AssertionError("built the induced model despite its cost")

    monkeypatch.setattr(induced, "induced_abstract_mdp", no_model)
    path = tmp_path / "singletons.json"
    path.write_text(json.dumps(list(range(500))))  # Taxi: one block per state
    assert main(["env", "Taxi-v4", "--abstraction", str(path), "--abstract-model",
                 "induced"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("abshape env: error:")
    assert "the induced model of 500 blocks on 500 states costs 250000 block solves" in err
    assert "--abstract-model neighbours" in err


# ----------------------------------------------------------------------------- ε decay
def test_a_short_epsilon_decay_is_the_engines_schedule(capsys):
    # deterministic FrozenLake 4x4, Q-learning: --epsilon-decay-steps N is the engine's run with
    # TabularConfig.epsilon_decay_steps = N (ε at 0 from step N on), not the default schedule
    base = ("FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--learner",
            "q_learning", "--steps", "3000", "--seeds", "2", "--eval-every", "1000")
    short = run_json(capsys, *base, "--epsilon-decay-steps", "300")
    default = run_json(capsys, *base)
    assert (short["epsilon_decay_steps"], default["epsilon_decay_steps"]) == (300, None)
    model = envs.load_env_model("FrozenLake-v1", {"is_slippery": False})
    cfg = TabularConfig("q_learning", 3000, model.time_limit, eval_every=1000,
                        eval_episodes=0, exact_eval=False, epsilon_decay_steps=300)
    success = envs.success_mdp(model)
    for seed, final in zip((0, 1), short["success_rate_per_seed"], strict=True):
        q = train_tabular(model.mdp, cfg, [seed], workers=1)[0].q_passive
        assert envs.greedy_success(success, q, model.time_limit) == final
    assert short["success_curves"] != default["success_curves"]


def test_an_epsilon_decay_is_for_the_tabular_learners_only():
    with pytest.raises(AbshapeError, match="tabular learners"):
        envs.plan_env_run("FrozenLake-v1", learner="sb3-ppo", epsilon_decay_steps=100)
    with pytest.raises(AbshapeError, match="epsilon-decay-steps is 0"):
        envs.plan_env_run("FrozenLake-v1", learner="q_learning", epsilon_decay_steps=0)
    assert main(["env", "FrozenLake-v1", "--epsilon-decay-steps", "0"]) == 2


# ----------------------------------------------------------------------------- item 1
def test_fourrooms_goal_room_potential_against_minigrids_time_dependent_goal_reward():
    """The numbers the explanation of `auto` and `scale` on FourRooms rests on (docs/envs.md).

    In the room next to the goal Φ = V*_abstract = 0.9 / (1 - 0.09) under ``goal`` and ``none``
    and 0.1 of that under ``scale``; a step wasted there costs the active learner (1 - γ) Φ of
    shaped reward and the arrival 0.9 / max_steps = 0.009 of MiniGrid's goal reward; a loop of
    no-ops there has the shaped fixed point Q = (γ - 1) Φ + γ Q, i.e. Q = -Φ.
    """
    pytest.importorskip("minigrid")
    gamma = 0.99
    plans = {mode: envs.plan_env_run("MiniGrid-FourRooms-v0", goal_reward="minigrid",
                                     potential_scale=mode) for mode in ("goal", "scale", "none")}
    lo, hi = plans["goal"].model.goal_reward_range  # type: ignore[misc]
    assert (lo, hi) == pytest.approx((1 - 0.9 * 100 / 100, 1 - 0.9 / 100))
    per_step_loss = (hi - lo) / (100 - 1)
    assert per_step_loss == pytest.approx(0.009)
    for mode, factor in (("goal", 1.0), ("none", 1.0), ("scale", 0.1)):
        c = plans[mode].checks
        phi = factor * ABSTRACT_NEXT_TO_GOAL
        assert c.potential_before_goal_max == pytest.approx(phi, abs=1e-12)
        # the last step into the goal at the time limit, shaped: r + γ Φ(goal) - Φ(s)
        phi_goal = 1.0 if mode == "goal" else 0.0
        assert c.last_step_shaped_min == pytest.approx(lo + gamma * phi_goal - phi, abs=1e-12)
        step_cost = (1 - gamma) * phi  # a wasted step in the goal's room
        assert step_cost == pytest.approx({"goal": 0.00989, "none": 0.00989,
                                           "scale": 0.000989}[mode], abs=1e-5)
    # under scale a wasted step costs the active learner a tenth of what it costs the arrival
    assert (1 - gamma) * 0.1 * ABSTRACT_NEXT_TO_GOAL < per_step_loss / 9


def test_on_lavagap_the_potential_is_one_step_cost_against_the_goal_rewards_slope():
    """LavaGapS7 is one room: Φ is one constant off the goal, so shaping is a step cost.

    Under ``goal`` that cost, (1 - γ) 0.9 / 0.91 = 0.0099 per step, is above the 0.9 / 196 =
    0.0046 an arrival loses per step of MiniGrid's reward; under ``scale`` it is a tenth, below.
    """
    pytest.importorskip("minigrid")
    gamma = 0.99
    for mode, factor in (("goal", 1.0), ("scale", 0.1)):
        plan = envs.plan_env_run("MiniGrid-LavaGapS7-v0", goal_reward="minigrid",
                                 potential_scale=mode)
        m = plan.model
        phi = plan.abstraction.potential
        off_goal = ~m.goal_states
        assert plan.abstraction.n_blocks == 2
        np.testing.assert_allclose(phi[off_goal], factor * ABSTRACT_NEXT_TO_GOAL, atol=1e-12)
        lo, hi = m.goal_reward_range  # type: ignore[misc]
        slope = (hi - lo) / (m.time_limit - 1)
        assert (m.time_limit, slope) == (196, pytest.approx(0.9 / 196))
        step_cost = (1 - gamma) * factor * ABSTRACT_NEXT_TO_GOAL
        assert (step_cost > slope) == (mode == "goal")


@pytest.mark.slow
def test_fourrooms_goal_collapses_with_the_whole_run_epsilon_not_with_a_short_one():
    """``auto`` (= goal) on FourRooms, seed 0: solved, then unlearnt while ε is still high.

    The same seed with ε decayed over the first 20k steps, or with a constant goal reward of 1
    (Φ = 1 at the goal kept), stays solved: the collapse needs both the time-dependent reward
    and a behaviour that keeps exploring late (docs/envs.md, "Why auto is weak on FourRooms").
    """
    pytest.importorskip("minigrid")

    def curve(**kw: object) -> tuple[float, ...]:
        plan = envs.plan_env_run("MiniGrid-FourRooms-v0", learner="ours", steps=200_000,
                                 seeds=[0], eval_every=20_000, workers=1, **kw)
        if kw.get("goal_reward") == 1.0:
            # Φ = 1 at the goal, kept, on the live env paying a constant 1: the generic path
            # of MiniGrid's own reward with only the reward changed
            plan = dataclasses.replace(plan, goal_potential=1.0)
            curves, _, _ = env_train._generic_curves(plan, envs.success_mdp(plan.model))
            return tuple(curves[0])
        return envs.train_on_env(plan).success_curves[0]

    whole = curve(goal_reward="minigrid", potential_scale="auto")
    short = curve(goal_reward="minigrid", potential_scale="auto", epsilon_decay_steps=20_000)
    constant = curve(goal_reward=1.0, potential_scale="none")
    assert max(whole) == 1.0 and whole[-1] < 0.5  # solved, then unlearnt
    assert min(short[3:]) >= 0.9 and min(constant[4:]) >= 0.9


def test_rate_is_printed_for_people():
    from abshape.cli.env import _rate
    assert _rate(506.4) == "506 steps/s"
    assert _rate(12_345.0) == "12,345 steps/s"
    assert _rate(29_400_000.0) == "29.40M steps/s"


@pytest.mark.parametrize("mode", [None, "zeroed", "kept"])
def test_sb3_shaping_gets_the_truncation_end_mode(monkeypatch, mode):
    """--truncation-end-mode reaches the PotentialShaping wrapper of an SB3 run (stopped there)."""
    pytest.importorskip("stable_baselines3")
    seen: dict[str, object] = {}

    class StopError(Exception):
        pass

    def capture(env, **kwargs):
        seen.update(kwargs)
        raise StopError

    monkeypatch.setattr("abshape.shaping.wrapper.PotentialShaping", capture)
    monkeypatch.setattr("abshape.shaping.PotentialShaping", capture)
    plan = envs.plan_env_run("FrozenLake-v1", learner="sb3-dqn", steps=100, seeds=[0],
                             end_mode="kept", truncation_end_mode=mode)
    assert plan.truncation_end_mode == mode
    with pytest.raises(StopError):
        envs.train_on_env(plan)
    assert seen["end_mode"] == "kept" and seen["truncation_end_mode"] == mode
