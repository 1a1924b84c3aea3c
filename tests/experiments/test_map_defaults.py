"""Settings derived from the map for ``train --map FILE`` and ``--steps auto`` (issue 21)."""

import dataclasses
import json

import numpy as np

from abshape.agents.results import RunResult
from abshape.cli import main
from abshape.envs.generate import generate_rooms_map
from abshape.envs.maps import goal_distance, load_map
from abshape.experiments.converge import auto_budgets, converged
from abshape.experiments.map_defaults import NEIGHBOUR_BLOCKS, map_defaults
from abshape.experiments.scaling import ScalingSettings


def test_defaults_are_the_scaling_experiments_rules_applied_to_the_map():
    s = ScalingSettings()
    small = map_defaults(load_map("rooms4"))  # 4 regions = its rooms: the paper's path
    assert (small.abstraction, small.domain, small.actions) == ("regions", "gridworld", "blocks")
    assert small.ground_steps == s.ground_steps(4) == 800_000
    big = map_defaults(generate_rooms_map(12, 12, 5, "random", seed=3))  # 144 rooms, few regions
    assert big.rooms == 144 > NEIGHBOUR_BLOCKS
    assert (big.abstraction, big.domain, big.actions) == ("rooms", "auto-rooms-nb", "neighbours")
    assert big.ground_steps == 10_000 * 144
    assert big.abstract_steps == 200 * 144 * 4  # neighbour moves: 200 S A, A = 4 at the rooms
    assert big.abstract_time_limit == max(30, 3 * big.hops)


def test_a_map_without_a_time_limit_gets_three_times_its_distance():
    g = generate_rooms_map(6, 2, 5, "middle")
    g = dataclasses.replace(g, time_limit=None)
    d = map_defaults(g)
    assert d.time_limit == max(100, 3 * int(goal_distance(g)))


def test_converged_needs_the_last_three_exact_evaluations_near_the_optimum():
    r = RunResult.empty_for_doc()
    r.exact_length = np.array([90.0, 11.0, 11.2, 30.0, 11.1, 11.3])
    assert not converged(r, 11.0, 0.05)  # only two stable evaluations at the end
    r.exact_length = np.array([90.0, 11.0, 30.0, 11.2, 11.1, 11.3])
    assert converged(r, 11.0, 0.05)
    assert auto_budgets(4_000_000) == [1_000_000, 2_000_000, 4_000_000]


def test_train_map_alone_takes_the_maps_settings_and_stops_when_converged(tmp_path, capsys):
    path = tmp_path / "maze.txt"
    path.write_text(generate_rooms_map(3, 3, 5, "random", seed=7).to_text())
    assert main(["train", "--map", str(path), "--seeds", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ground"]["gamma"] == 0.99 and out["learner"]["alpha_start"] == 0.2
    assert out["steps_auto"] and out["steps_cap"] == 800_000
    assert all(s in auto_budgets(800_000) for s in out["steps_used"])
    assert all(e is not None for e in out["episodes_to_optimum"])
    top = out["abstract_levels"][0]
    assert top["name"] == "rooms" and top["action"] == ["kept", "kept"]
    assert top["exact_v_start"] > 0 and min(top["learnt_v_start"]) > 0.5 * top["exact_v_start"]


def test_a_room_level_that_learns_nothing_is_said_and_replaced(tmp_path, capsys):
    """The issue's trap: a room level with V ≡ 0 passes no direction down. Here its budget is
    cut to 5 steps with a config: the output names it, and auto uses its exact values."""
    from abshape.experiments.experiment_config import load_config

    d = load_config("fig3a").to_dict()
    d["abstract_agent"]["total_steps"] = 5
    d["abstract_agent"]["eval_every"] = 5
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps(d))
    args = ["train", str(cfg), "--curve", "shaped", "--seeds", "1", "--steps", "3000"]
    assert main([*args, "--abstract-solver", "learn"]) == 0
    cap = capsys.readouterr()
    assert "warning: level 'rooms' did not learn in 1/1 seeds" in cap.err
    assert "kept as learnt (--abstract-solver learn)" in cap.err
    assert "check: level 'rooms': learnt V(start) 0 vs exact" in cap.out
    assert main([*args, "--json", "--out", str(tmp_path / "o")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["abstract_levels"][0]["action"] == ["exact values"]
    assert out["abstract_solver"] == "auto" and out["warnings"]
    saved = np.load(tmp_path / "o" / "levels" / "rooms" / "seed-0000.npz", allow_pickle=False)
    assert saved["q_passive"].shape == (4, 4)


def test_abstract_and_train_report_one_delta_and_loss_by_default(tmp_path, capsys):
    """One default for both (ground γ 0.99, the map's time limit), and both show γ."""
    path = tmp_path / "maze.txt"
    path.write_text(generate_rooms_map(3, 2, 5, "random", seed=1).to_text())
    assert main(["abstract", str(path), "--levels", "1", "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(["train", "--map", str(path), "--levels", "1", "--seeds", "1", "--steps",
                 "2000", "--json"]) == 0
    t = json.loads(capsys.readouterr().out)
    assert a["gamma"] == t["ground"]["gamma"] == 0.99
    assert a["time_limit"] == t["ground"]["time_limit"]
    top = t["levels_detail"][0]
    assert (top["delta"], top["value_loss"]) == (a["levels"][0]["delta"],
                                                 a["levels"][0]["value_loss"])
