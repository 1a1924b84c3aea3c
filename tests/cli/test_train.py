"""``abshape train``: presets, config files, JSON contract and errors."""

import json

import pytest

from abshape.cli import main
from abshape.cli.train import PRESETS
from abshape.experiments.experiment_config import load_config


def test_presets_name_existing_curves_with_the_paper_settings():
    for name, (fig, curve) in PRESETS.items():
        cfg = load_config(fig).curve_config(curve)
        assert cfg.total_steps == (500_000 if name.startswith("rooms8") else 50_000)
    shaped = load_config("fig3b").curve_config("shaped")
    assert (shaped.algorithm, shaped.alpha_start, shaped.epsilon_start, shaped.time_limit) == (
        "active_passive", 0.02, 0.5, 100)


def test_train_json_contract(capsys):
    assert main(["train", "rooms8-shaped", "--seeds", "2", "--steps", "20000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("optimal_expected_length", "final_expected_length", "episodes_to_optimum",
                "steps_per_s"):
        assert key in out
    assert len(out["episodes_to_optimum"]) == 2 and out["steps"] == 20000
    # the optimum is a floor on the exact expected length of any policy
    assert out["final_expected_length"] >= out["optimal_expected_length"] - 1e-9
    assert out["final_expected_length"] == pytest.approx(
        sum(out["final_expected_lengths"]) / 2)


def test_train_is_reproducible_and_saves_runs(tmp_path, capsys):
    args = ["train", "rooms4-q", "--seeds", "2", "--steps", "5000", "--json"]
    main([*args, "--out", str(tmp_path)])
    a = json.loads(capsys.readouterr().out)
    main(args)
    b = json.loads(capsys.readouterr().out)
    assert a["final_expected_lengths"] == b["final_expected_lengths"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "seed-0000.npz", "seed-0001.npz", "train.json"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "nope"], "nope"),
        (["train", "fig3b"], "pick one with --curve"),
        (["train", "fig3b", "--curve", "bogus"], "bogus"),
        (["train", "rooms8-q", "--seeds", "0"], "--seeds"),
        (["train", "rooms8-q", "--steps", "0"], "--steps"),
    ],
)
def test_train_errors_are_one_line_on_stderr(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


# ------------------------------------------------------------------ your own map: --map FILE
FIVE = """% five rooms in a row
start: 1 1
goal: G
{header}
#################
#aaa#bbb#ccc#ddd#
#aaaabbbbccccdGG#
#aaa#bbb#ccc#ddd#
#################
"""


def _five(tmp_path, header=""):
    path = tmp_path / "five.txt"
    path.write_text(FIVE.format(header=header))
    return path


def test_a_map_file_as_the_config_is_pointed_to_map(tmp_path, capsys):
    path = _five(tmp_path)
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid JSON" not in err
    assert f"{path} looks like a map file, not an experiment config; use --map FILE" in err


def test_train_map_equals_the_preset_on_the_same_map(tmp_path, capsys):
    """rooms8's own text as a file, with the preset's settings named: the same runs."""
    from abshape.envs import BUILTIN_MAPS

    path = tmp_path / "eight.txt"
    path.write_text(BUILTIN_MAPS["rooms8"])
    args = ["--seeds", "2", "--seed", "3", "--steps", "6000", "--json"]
    assert main(["train", "rooms8-shaped", "--map", str(path), *args]) == 0
    mine = json.loads(capsys.readouterr().out)
    assert main(["train", "rooms8-shaped", *args]) == 0
    preset = json.loads(capsys.readouterr().out)
    for key in ("final_expected_lengths", "episodes_to_optimum", "optimal_expected_length",
                "learner", "levels", "seeds", "ground"):
        assert mine[key] == preset[key], key
    assert mine["config"] == "rooms8-shaped" and mine["curve"] == "shaped"
    assert mine["map_file"] == str(path) and preset["map_file"] is None
    assert mine["map_defaults"] is None and mine["steps_auto"] is False
    assert mine["ground"] == {"fail_prob": 0.05, "gamma": 0.98, "time_limit": 100}
    # the keys of the JSON contract are all still there (added to, never renamed)
    old = {"config", "experiment", "curve", "algorithm", "map", "seeds", "steps",
           "optimal_expected_length", "final_expected_length", "final_expected_lengths",
           "episodes_to_optimum", "steps_to_optimum", "steps_per_s", "wall_s", "workers",
           "learner", "levels"}
    assert old <= set(mine)


def test_train_map_takes_the_time_limit_header_and_a_preset(tmp_path, capsys):
    from abshape.envs import grid_mdp, load_map
    from abshape.experiments.metrics import optimal_expected_length

    path = _five(tmp_path, "time_limit: 20\n")
    assert main(["train", "rooms8-q", "--map", str(path), "--seeds", "1", "--steps", "3000",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["curve"] == "q_learning" and out["levels"] == ["grid"]
    assert out["ground"]["time_limit"] == 20 and out["learner"]["time_limit"] == 20
    ground = grid_mdp(load_map(path), 0.05, 0.98)
    assert out["optimal_expected_length"] == pytest.approx(optimal_expected_length(ground, 20))
    assert out["optimal_expected_length"] < optimal_expected_length(ground, 100)
    # --map alone takes any curve of fig3b
    assert main(["train", "--map", str(path), "--curve", "delayed_q", "--seeds", "1",
                 "--steps", "2000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["config"], out["curve"], out["algorithm"]) == ("fig3b", "delayed_q", "delayed_q")


def test_train_map_refuses_a_goal_out_of_reach_of_the_time_limit(tmp_path, capsys, monkeypatch):
    import abshape.experiments.tasks as tasks

    monkeypatch.setattr(tasks, "execute_spec", lambda *a: pytest.fail("trained anyway"))
    path = _five(tmp_path, "time_limit: 13\n")
    # by hand: from (1, 1) down to row 2, then right to the first G at (14, 2): 1 + 13 moves
    assert main(["train", "--map", str(path)]) == 2
    err = capsys.readouterr().err
    assert ("the nearest goal cell is 14 moves from the start, but the ground time limit is 13; "
            "add a header line 'time_limit: T' with T above 14") in err
    nogoal = tmp_path / "nogoal.txt"
    nogoal.write_text("start: 1 1\n\n####\n#ab#\n####\n")
    assert main(["train", "--map", str(nogoal)]) == 2
    assert "has no goal regions; add a header line 'goal: R'" in capsys.readouterr().err
    path = _five(tmp_path)  # time limit 100: reachable
    assert main(["train", "rooms8-m2b", "--map", str(path)]) == 2  # fig7's edge p-G: no room p
    assert "no region 'p'" in capsys.readouterr().err


def test_misspelt_preset_lists_presets_and_suggests(capsys):
    assert main(["train", "rooms8-shapd"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ", ".join(PRESETS) in err
    assert err.rstrip().endswith("did you mean 'rooms8-shaped'?")


def test_saved_runs_record_their_spec_and_the_users_seed(tmp_path, capsys):
    from abshape.experiments.results import load_run, load_run_meta

    assert main(["train", "rooms4-q", "--seeds", "2", "--seed", "7", "--steps", "2000",
                 "--out", str(tmp_path / "new" / "runs"), "--json"]) == 0
    meta = load_run_meta(tmp_path / "new" / "runs" / "seed-0001.npz")
    assert meta["seed"] == 8 and meta["curve"] == "q_learning" and meta["index"] == 1
    spec = json.loads(meta["spec"])  # canonical JSON text, as the runner stores it
    assert spec["ground"] == {"fail_prob": 0.05, "gamma": 0.95, "time_limit": 50}
    assert spec["seed"] == 8
    assert load_run(tmp_path / "new" / "runs" / "seed-0001.npz").seed != 8  # derived seed


# ------------------------------------------------- the automatic hierarchy: --map FILE --levels
def _train_json(capsys, argv):
    assert main(["train", *argv, "--json"]) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def _capture(monkeypatch, module, name):
    """Record ``(args, result)`` of each call of ``module.name`` while the CLI runs."""
    seen = []
    real = getattr(module, name)

    def wrapper(*a, **k):
        out = real(*a, **k)
        seen.append((a, out))
        return out

    monkeypatch.setattr(module, name, wrapper)
    return seen


def test_levels_1_on_rooms4_trains_bit_identically_to_its_hand_drawn_rooms(capsys, monkeypatch):
    """rooms4's automatic rooms are its regions, so --levels 1 is the paper's two levels."""
    import numpy as np

    import abshape.hierarchy as hierarchy
    from abshape.abstraction import find_rooms
    from abshape.envs import load_map

    assert (find_rooms("rooms4") == load_map("rooms4").cell_region).all()
    args = ["rooms4-shaped", "--map", "rooms4", "--seeds", "2", "--seed", "5", "--steps",
            "6000"]
    hier = _capture(monkeypatch, hierarchy, "train_hierarchy")
    auto = _train_json(capsys, [*args, "--levels", "1"])
    hand = _train_json(capsys, args)
    for key in ("final_expected_lengths", "episodes_to_optimum", "steps_to_optimum",
                "optimal_expected_length", "learner", "levels", "seeds", "ground", "map"):
        assert auto[key] == hand[key], key
    assert auto["levels"] == ["rooms", "grid"] and hand["levels_detail"] is None
    # the same potentials and the same Q tables, to the bit (both train through
    # train_hierarchy: the automatic rooms, then the spec's hand-drawn regions)
    (_, res), (_, res_hand) = hier
    assert len(res.ground) == len(res_hand.ground) == 2
    for i in range(2):
        assert np.array_equal(res.potentials[-1][i], res_hand.potentials[-1][i])
        assert np.array_equal(res.ground[i].q_passive, res_hand.ground[i].q_passive)


def test_levels_1_from_a_levels_file_of_the_hand_rooms_is_bit_identical_on_rooms8(
        tmp_path, capsys):
    """rooms8's automatic rooms put 4 doorway cells in the other room (and number the rooms
    otherwise), so training differs; a levels file of its own regions gives the preset's runs."""
    from abshape.abstraction import find_rooms
    from abshape.envs import load_map

    g = load_map("rooms8")
    assert (find_rooms(g) != g.cell_region).sum() > 0  # not the hand rooms, cell for cell
    out = tmp_path / "eight.txt"
    assert main(["abstract", "rooms8", "--rooms", "regions", "--levels", "1", "--no-quality",
                 "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    args = ["--seeds", "2", "--steps", "6000"]
    auto = _train_json(capsys, ["rooms8-shaped", "--map", str(out), "--levels", "1", *args])
    preset = _train_json(capsys, ["rooms8-shaped", *args])
    for key in ("final_expected_lengths", "episodes_to_optimum", "optimal_expected_length",
                "learner", "levels", "seeds", "ground"):
        assert auto[key] == preset[key], key
    # the automatic rooms: the same 8 rooms, 5 room moves from start to goal (g r y p B G)
    auto8 = _train_json(capsys, ["--map", "rooms8", "--levels", "1", *args])
    top = auto8["levels_detail"][0]
    assert (top["name"], top["states"], top["hops"], top["time_limit"]) == ("rooms", 8, 5, 30)


def _maze(tmp_path, time_limit=320):
    """A generated 4x4-room map (rooms of 9x9 cells, 1320 cells), the issue's T = 80 n."""
    import dataclasses

    from abshape.envs.generate import generate_rooms_map

    path = tmp_path / "maze.txt"
    grid = dataclasses.replace(generate_rooms_map(4, 4, 9), time_limit=time_limit)
    path.write_text(grid.to_text())
    return path


def test_levels_auto_on_a_generated_4x4_rooms_map_reaches_the_optimum(tmp_path, capsys):
    from abshape.abstraction import map_abstraction
    from abshape.envs import grid_mdp, load_map
    from abshape.experiments.metrics import optimal_expected_length

    path = _maze(tmp_path)
    args = ["--map", str(path), "--seeds", "2", "--steps", "300000"]
    out = _train_json(capsys, [*args, "--levels", "auto"])
    a = map_abstraction(load_map(path))
    assert a.blocks == (16, 3)  # 16 rooms, then the goal room alone and two groups
    assert out["levels"] == ["groups1", "rooms", "grid"]
    assert [d["states"] for d in out["levels_detail"]] == [3, 16, 1320]
    assert [d["hops"] for d in out["levels_detail"]] == [1, 6, None]  # 3 + 3 doors by hand
    assert [d["algorithm"] for d in out["levels_detail"]] == [
        "q_learning", "active_passive", "active_passive"]
    assert out["optimal_expected_length"] == pytest.approx(
        optimal_expected_length(grid_mdp(load_map(path), 0.05, 0.98), 320))
    assert all(e is not None for e in out["episodes_to_optimum"]), out["episodes_to_optimum"]
    assert all(d["goal_consistent"] for d in out["levels_detail"][:-1])
    # Q-learning at the same budget never gets there
    q = _train_json(capsys, [*args, "--curve", "q_learning"])
    assert all(e is None for e in q["episodes_to_optimum"])


def test_levels_json_keys_are_trains_plus_the_levels_detail(tmp_path, capsys):
    path = _maze(tmp_path)
    base = _train_json(capsys, ["--map", str(path), "--seeds", "1", "--steps", "2000"])
    out = _train_json(capsys, ["--map", str(path), "--levels", "2", "--seeds", "1",
                               "--steps", "2000"])
    assert set(base) <= set(out)
    assert len(out["levels_detail"]) == len(out["levels"]) == 3
    for d, name in zip(out["levels_detail"], out["levels"], strict=True):
        assert d["name"] == name
        assert {"states", "blocks", "hops", "time_limit", "steps", "wall_s", "delta",
                "value_loss", "goal_consistent", "algorithm"} <= set(d)
    assert out["levels_detail"][-1]["steps"] == 2000 and out["levels_arg"] == "2"
    # saved runs say which hierarchy trained them (their spec is the regions' two levels)
    from abshape.experiments.results import load_run_meta

    _train_json(capsys, ["--map", str(path), "--levels", "2", "--seeds", "1", "--steps", "2000",
                         "--out", str(tmp_path / "runs")])
    meta = load_run_meta(tmp_path / "runs" / "seed-0000.npz")
    assert meta["hierarchy"] == out["levels"] and meta["levels_arg"] == "2"


def test_levels_time_limit_grows_with_the_hops():
    from abshape.cli.train import level_time_limit

    assert level_time_limit(30, 10) == 30 and level_time_limit(30, 11) == 33


def test_levels_time_limits_reach_the_goal_on_a_long_corridor_of_rooms(tmp_path, capsys):
    """20 rooms in a row: the room level needs 19 moves; its limit becomes 3 x 19 = 57."""
    import dataclasses

    from abshape.envs.generate import generate_rooms_map

    path = tmp_path / "row.txt"
    path.write_text(dataclasses.replace(generate_rooms_map(20, 1, 3), time_limit=400).to_text())
    out = _train_json(capsys, ["--map", str(path), "--levels", "1", "--seeds", "1",
                               "--steps", "1000"])
    assert out["levels_detail"][0]["hops"] == 19 and out["levels_detail"][0]["time_limit"] == 57


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--map", "rooms4", "--levels", "3"], "use at most --levels 2, or auto"),
        (["--map", "rooms4", "--levels", "0"], "levels is 0; give 'auto' or a number K >= 1"),
        (["--map", "rooms4", "--levels", "two"], "levels is 'two'"),
        (["rooms8-shaped", "--levels", "auto"], "--levels auto needs --map FILE"),
        (["--map", "rooms4", "--curve", "q_learning", "--levels", "1"],
         "curve 'q_learning' of fig3b has no abstraction"),
        (["rooms8-m2b", "--map", "rooms8", "--levels", "1"], "which --levels replaces"),
        (["--map", "rooms4", "--abstract-actions", "neighbours"],
         "--abstract-actions neighbours applies to the automatic hierarchy; add --levels auto"),
    ],
)
def test_levels_errors_are_one_line_before_any_training(argv, needle, capsys, monkeypatch):
    import abshape.hierarchy as hierarchy

    monkeypatch.setattr(hierarchy, "train_hierarchy", lambda *a, **k: pytest.fail("trained"))
    assert main(["train", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_levels_with_neighbour_actions_same_values_fewer_actions_and_the_optimum(
        tmp_path, capsys):
    """--abstract-actions neighbours: the same levels, δ and value loss (V* is the same), each
    level with as many actions as its most neighbours; the 4x4 maze still reaches the optimum."""
    from abshape.abstraction import map_abstraction
    from abshape.envs import load_map

    path = _maze(tmp_path)
    a = map_abstraction(load_map(path))
    short = ["--map", str(path), "--levels", "auto", "--seeds", "1", "--steps", "2000"]
    blocks = _train_json(capsys, short)
    nb = _train_json(capsys, [*short, "--abstract-actions", "neighbours"])
    assert (blocks["abstract_actions"], nb["abstract_actions"]) == ("blocks", "neighbours")
    assert nb["levels"] == blocks["levels"] == ["groups1", "rooms", "grid"]
    assert [d["actions"] for d in blocks["levels_detail"]] == [3, 16, 4]
    assert [d["actions"] for d in nb["levels_detail"]] == [
        a.n_actions(1, "neighbours"), a.n_actions(0, "neighbours"), 4] == [2, 4, 4]
    for db, dn in zip(blocks["levels_detail"], nb["levels_detail"], strict=True):
        for key in ("states", "hops", "time_limit", "steps", "delta", "value_loss"):
            assert db[key] == dn[key], key
    out = _train_json(capsys, ["--map", str(path), "--levels", "auto", "--seeds", "2",
                               "--steps", "300000", "--abstract-actions", "neighbours"])
    assert all(e is not None for e in out["episodes_to_optimum"]), out["episodes_to_optimum"]
