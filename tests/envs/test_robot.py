"""The continuous robot (SPEC §1.4): env checks, determinism, kinematics, walls, φ0, render."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from abshape.core import AbshapeError
from abshape.envs.maps import load_map
from abshape.envs.office import make_office_env, office_task
from abshape.envs.registration import register_envs
from abshape.envs.robot import RobotEnv, pose_cell, robot_grid_mapping, robot_grid_states

TURN_L, TURN_R, ACC, DEC, INTERACT, NOOP = range(6)
GRID = load_map("office")


def cell(x, y):
    return int(GRID.cell_index[y, x])


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("normalize", [True, False])
def test_check_env(normalize):
    check_env(RobotEnv(normalize=normalize, render_mode="rgb_array"))
    # The task product itself (a wrapper: the checker warns about that, hence the filter).
    check_env(make_office_env("robot", normalize=normalize))
    check_env(make_office_env("robot", normalize=normalize, automaton_obs="onehot"))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_check_env_on_the_registered_task_id():
    register_envs()
    env = gym.make("abshape/OfficeRobot-v0")
    check_env(env)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6,) and obs[5] == 0.0
    assert env.observation_space.contains(obs)


def _rollout(seed, n=400, **kw):
    env = make_office_env("robot", **kw)
    obs, _ = env.reset(seed=seed)
    acts = np.random.default_rng(123).integers(6, size=n)
    out = [obs]
    for a in acts:
        obs, *_ = env.step(int(a))
        out.append(obs)
    return np.array(out)


def test_seeded_rollouts_repeat_and_seeds_differ():
    a, b, c = _rollout(1), _rollout(1), _rollout(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)      # 3% failures drawn from the seed


def test_kinematics_by_hand():
    env = RobotEnv(fail_prob=0.0, normalize=False)
    env.reset(seed=0)
    env.step(ACC)                                   # v = 0.2, then move along θ = 0
    assert env.pose == pytest.approx((16.2, 6.0, 0.0, 0.2))
    for _ in range(5):
        env.step(ACC)                               # clipped at 0.6
    assert env.pose[3] == pytest.approx(0.6)
    assert env.pose[0] == pytest.approx(16.2 + 0.4 + 0.6 * 4)     # 19.0
    env.step(NOOP)                                  # 19.6 rounds to the wall column 20
    assert env.pose[0] == pytest.approx(19.0) and env.pose[3] == 0.0
    env.set_pose(10.0, 7.0, heading=0, speed_level=0)
    env.step(TURN_L)                                # θ = 40°, still at rest
    assert env.pose == pytest.approx((10.0, 7.0, math.radians(40), 0.0))
    env.step(ACC)                                   # y decreases: θ counts up the map
    x, y, _, _ = env.pose
    assert (x, y) == pytest.approx((10 + 0.2 * math.cos(math.radians(40)),
                                    7 - 0.2 * math.sin(math.radians(40))))
    for _ in range(9):
        env.step(TURN_R)                            # a full turn: back to 40°
    assert env.pose[2] == pytest.approx(math.radians(40))
    for _ in range(4):
        env.step(DEC)
    assert env.pose[3] == 0.0
    obs, *_ = env.step(NOOP)
    assert obs[2:].tolist() == pytest.approx([0.0, math.cos(math.radians(40)),
                                              math.sin(math.radians(40))])


def test_wall_collision_keeps_position_and_stops():
    env = RobotEnv(fail_prob=0.0, normalize=False)
    env.reset(seed=0)
    # At (1, 7) facing 160° at v = 0.6: x would become 1 - 0.56 = 0.44, which rounds to the
    # wall column 0.
    env.set_pose(1.0, 7.0, heading=4, speed_level=3)
    _, _, _, _, info = env.step(NOOP)
    assert env.pose[:2] == (1.0, 7.0) and env.pose[3] == 0.0
    assert info["cell_index"] == cell(1, 7)
    # Into the wall between the corridor and room 1's inside: (6, 4) is a wall above (6, 5).
    env.set_pose(6.0, 5.0, heading=2, speed_level=3)          # 80°: up
    env.step(NOOP)
    assert env.pose[:2] == (6.0, 5.0) and env.pose[3] == 0.0
    # A move within free space changes cell when the rounding says so.
    env.set_pose(16.0, 6.0, heading=2, speed_level=3)         # 6 - 0.59 = 5.41 -> row 5
    _, _, _, _, info = env.step(NOOP)
    assert info["cell_index"] == cell(16, 5) and env.pose[3] == pytest.approx(0.6)
    with pytest.raises(AbshapeError, match="wall"):
        env.set_pose(7.0, 2.0)


def test_pose_cell_rounds_halves_up():
    assert pose_cell(GRID, 16.5, 6.0) == cell(17, 6)
    assert pose_cell(GRID, 16.49, 6.5) == cell(16, 7)
    assert pose_cell(GRID, 0.0, 0.0) == -1


def test_phi0_on_hand_picked_poses():
    W, H = GRID.width, GRID.height

    def norm(x, y):
        return 2 * x / (W - 1) - 1, 2 * y / (H - 1) - 1

    phi = robot_grid_mapping()
    assert phi.n_abstract == GRID.n_cells * 10
    cases = [((16.0, 6.0), 0, cell(16, 6)),          # the start, W1
             ((4.6, 4.4), 3, cell(5, 4)),            # room 1's entrance
             ((5.2, 2.7), 2, cell(5, 3)),            # inside room 1
             ((15.51, 5.49), 9, cell(16, 5))]        # room 2's entrance, sink
    for (x, y), q, want in cases:
        xn, yn = norm(x, y)
        obs = np.array([xn, yn, -1.0, 1.0, 0.0, q], dtype=np.float32)
        assert phi(obs) == want * 10 + q
        raw = robot_grid_mapping(normalize=False)
        assert raw(np.array([x, y, 0.0, 1.0, 0.0, q], dtype=np.float32)) == want * 10 + q
        hot = robot_grid_mapping(automaton_obs="onehot")
        onehot = np.zeros(10, dtype=np.float32)
        onehot[q] = 1.0
        assert hot(np.concatenate([obs[:5], onehot])) == want * 10 + q


def test_phi0_agrees_with_the_env_along_a_trajectory():
    env = make_office_env("robot")
    phi = robot_grid_mapping()
    obs, info = env.reset(seed=4)
    rng = np.random.default_rng(4)
    seen, want = [], []
    # Accelerate mostly, so the robot covers ground.
    for a in rng.choice(6, size=3000, p=[0.2, 0.2, 0.3, 0.1, 0.1, 0.1]):
        obs, _r, term, _trunc, info = env.step(int(a))
        assert phi(obs) == info["cell_index"] * 10 + info["q"]
        seen.append(obs)
        want.append(info["cell_index"] * 10 + info["q"])
        if term:
            obs, info = env.reset()
    assert len(set(want)) > 20
    assert robot_grid_states(np.array(seen)).tolist() == want


def test_task_fluents_and_interaction_on_the_robot():
    env = make_office_env("robot", fail_prob=0.0)
    env.reset(seed=0)
    env.labeller.set_hidden(closed=[False, True], person=[True, False])
    robot = env.unwrapped
    task = office_task()
    robot.set_pose(5.0, 5.0)                     # room 1's entrance, door open
    assert task.state_names[env.step(NOOP)[4]["q"]] == "E1"
    robot.set_pose(5.0, 3.0)                     # inside, a person
    assert task.state_names[env.step(NOOP)[4]["q"]] == "P1"
    assert task.state_names[env.step(INTERACT)[4]["q"]] == "W2"
    robot.set_pose(16.0, 5.0)                    # room 2's entrance, closed: accept
    obs, r, term, _trunc, info = env.step(NOOP)
    assert (r, term, task.state_names[info["q"]]) == (1.0, True, "accept")
    assert obs[5] == task.state_index("accept")


def test_render_rgb_array():
    env = RobotEnv(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (GRID.height * 16, GRID.width * 16, 3) and img.dtype == np.uint8
    # The robot disc is black at its centre pixel; a wall pixel is the wall colour.
    cy, cx = int((6 + 0.5) * 16), int((16 + 0.5) * 16) - 3
    assert img[cy, cx].tolist() == [0, 0, 0]
    assert img[2, 2].tolist() == [40, 40, 40]
    assert RobotEnv().render() is None


def test_bad_arguments():
    with pytest.raises(AbshapeError, match="render_mode"):
        RobotEnv(render_mode="human")
    env = RobotEnv()
    env.reset(seed=0)
    with pytest.raises(AbshapeError, match=r"not one of 0\.\.5"):
        env.step(6)
