"""``abshape abstract MAP``: keys and values against the library, files read back, errors."""

from __future__ import annotations

import json

import numpy as np

from abshape.abstraction import map_abstraction
from abshape.analysis import analyze_map
from abshape.analysis.levels import analyze_levels
from abshape.cli import main
from abshape.envs import load_map
from abshape.envs.generate import generate_rooms_map


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_json_against_the_analysis(capsys):
    status, out, _ = run(capsys, "abstract", "rooms8", "--levels", "2", "--gamma", "0.95",
                         "--json")
    assert status == 0
    d = json.loads(out)
    assert [lv["name"] for lv in d["levels"]] == ["rooms", "groups1"]
    direct = analyze_levels(map_abstraction("rooms8", 2))
    for lv, q in zip(d["levels"], direct, strict=True):
        assert {"blocks", "delta", "value_loss"} <= set(lv)
        assert (lv["blocks"], lv["delta"], lv["value_loss"]) == (q.blocks, q.delta, q.value_loss)
    # the rooms level with the map's own regions is analyze's room abstraction
    status, out, _ = run(capsys, "abstract", "rooms8", "--levels", "1", "--rooms", "regions",
                         "--gamma", "0.95", "--json")
    lv = json.loads(out)["levels"][0]
    r = analyze_map("rooms8")
    assert (lv["blocks"], lv["delta"], lv["value_loss"]) == (8, r.delta, r.value_loss)


def test_out_files_are_read_back(capsys, tmp_path):
    src = tmp_path / "maze.txt"
    src.write_text(generate_rooms_map(5, 5, 3, "random", seed=2).to_text())
    out = tmp_path / "maze_auto.txt"
    status, text, _ = run(capsys, "abstract", str(src), "--out", str(out))
    assert status == 0 and "wrote" in text and "rooms" in text
    assert (tmp_path / "maze_auto.txt.levels.json").is_file()
    status, text, _ = run(capsys, "abstract", str(out), "--json")    # reads the levels file
    d = json.loads(text)
    assert [lv["blocks"] for lv in d["levels"]] == list(map_abstraction(str(src)).blocks)
    status, text, _ = run(capsys, "solve", str(out), "--level", "abstract", "--json")
    assert status == 0 and json.loads(text)["states"] == 25       # rooms as regions
    grid = load_map(str(out))
    assert np.array_equal(grid.free_mask, load_map(str(src)).free_mask)


def test_no_goal_map_and_no_quality(capsys):
    status, out, _ = run(capsys, "abstract", "office", "--json")
    d = json.loads(out)
    assert status == 0 and d["levels"][0]["blocks"] == 4 and d["levels"][0]["delta"] is None
    assert "no goal" in d["quality_note"]
    status, out, _ = run(capsys, "abstract", "rooms4", "--no-quality")
    assert status == 0 and "skipped" in out


def test_errors_are_one_line(capsys, tmp_path):
    for argv, msg in ((["rooms4", "--levels", "0"], "levels is 0"),
                      (["rooms4", "--levels", "two"], "levels is 'two'"),
                      (["rooms4", "--levels", "3"], "use at most --levels 2"),
                      (["rooms4", "--gamma", "1"], "--gamma is 1.0"),
                      (["rooms4", "--time-limit", "0"], "--time-limit is 0"),
                      (["rooms4", "--out", str(tmp_path)], "is a directory"),
                      (["nowhere.txt"], "neither a built-in map")):
        status, out, err = run(capsys, "abstract", *argv)
        assert status == 2 and out == "" and len(err.strip().splitlines()) == 1, argv
        assert err.startswith("abshape abstract: error: ") and msg in err, err


def test_more_rooms_than_region_characters(capsys, tmp_path):
    src = tmp_path / "big.txt"
    src.write_text(generate_rooms_map(10, 10, 3).to_text())    # 100 rooms: regions . and G
    out = tmp_path / "big_auto.txt"
    status, text, _ = run(capsys, "abstract", str(src), "--out", str(out), "--no-quality",
                          "--json")
    d = json.loads(text)
    assert status == 0 and d["rooms_are_regions"] is False and d["levels"][0]["blocks"] == 100
    assert load_map(str(out)).regions == (".", "G")               # the map keeps its regions
    from abshape.abstraction import load_abstraction

    back = load_abstraction(str(out))
    assert back.blocks == map_abstraction(str(src)).blocks and back.blocks[0] == 100


def test_neighbour_actions_give_the_same_delta_and_loss(capsys, tmp_path):
    """One action per neighbour: the same V*, so the same δ and value loss on every level."""
    grid = generate_rooms_map(4, 4, 3, "random", seed=1, extra_doors=0.1)
    src = tmp_path / "maze.txt"
    src.write_text(grid.to_text())
    _, out, _ = run(capsys, "abstract", str(src), "--json")
    _, out_nb, _ = run(capsys, "abstract", str(src), "--abstract-actions", "neighbours",
                       "--json")
    d, n = json.loads(out), json.loads(out_nb)
    assert (d["abstract_actions"], n["abstract_actions"]) == ("blocks", "neighbours")
    a = map_abstraction(grid)
    assert [lv["actions"] for lv in d["levels"]] == list(a.blocks)
    assert [lv["actions"] for lv in n["levels"]] == [
        a.n_actions(k, "neighbours") for k in range(a.n_levels)]
    assert n["levels"][0]["actions"] < d["levels"][0]["actions"]
    for lb, ln in zip(d["levels"], n["levels"], strict=True):
        assert lb["delta"] is not None
        for key in ("name", "blocks", "goal_consistent"):
            assert lb[key] == ln[key]
        assert np.isclose(lb["delta"], ln["delta"], atol=1e-9)
        assert np.isclose(lb["value_loss"], ln["value_loss"], atol=1e-9)


def test_neighbour_actions_with_the_induced_model_are_refused(capsys):
    status, _, err = run(capsys, "abstract", "rooms8", "--model", "induced",
                         "--abstract-actions", "neighbours")
    assert status == 2 and "--model induced has one 'go to block j' option" in err
    assert err.count("\n") == 1
