"""The ``maps``, ``show`` and ``solve`` commands, through ``abshape.cli.main``."""

from __future__ import annotations

import json

import pytest

from abshape.cli import main


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_maps(capsys):
    status, out, _ = run(capsys, "maps")
    assert status == 0
    assert [line.split()[0] for line in out.splitlines()] == ["rooms4", "rooms8", "office"]
    status, out, _ = run(capsys, "maps", "--json")
    maps = {m["name"]: m for m in json.loads(out)["maps"]}
    assert maps["rooms4"]["cells"] == 68 and maps["rooms8"]["cells"] == 144
    assert maps["office"]["goal_regions"] == [] and maps["rooms8"]["time_limit"] == 100


def test_show_prints_map_and_png(capsys, tmp_path):
    png = tmp_path / "r8.png"
    status, out, _ = run(capsys, "show", "rooms8", "--png", str(png))
    assert status == 0
    assert "#rrrrryyyy#ppppBBBBBBBGG#" in out
    assert "start: (2, 3) in region 'g'" in out
    assert "B-G" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_show_custom_file(capsys, tmp_path):
    path = tmp_path / "tiny.txt"
    path.write_text("start: 1 1\ngoal: b\n\n#####\n#aab#\n#####\n")
    status, out, _ = run(capsys, "show", str(path))
    assert status == 0 and "map tiny: 5x3, 3 free cells" in out and "a-b" in out


def test_solve_ground_deterministic_is_bfs(capsys):
    """With fail 0 the optimum is the BFS path: 11 steps on rooms4, V*(start) = γ^10."""
    status, out, _ = run(capsys, "solve", "rooms4", "--fail-prob", "0", "--json")
    res = json.loads(out)
    assert status == 0
    assert res["states"] == 68 and res["gamma"] == 0.95 and res["fail_prob"] == 0.0
    assert res["optimal_expected_steps"] == pytest.approx(11)
    assert res["v_start"] == pytest.approx(0.95 ** 10)
    assert res["time_limit"] == 50


def test_solve_ground_defaults_and_text(capsys):
    status, out, _ = run(capsys, "solve", "rooms8", "--gamma", "0.98", "--json")
    res = json.loads(out)
    assert res["fail_prob"] == 0.05 and res["gamma"] == 0.98 and res["states"] == 144
    # noise only delays: more than the 26-step BFS optimum, value below γ^25
    assert res["optimal_expected_steps"] > 26 and res["v_start"] < 0.98 ** 25
    status, out, _ = run(capsys, "solve", "rooms8")
    assert status == 0 and "V*(start)" in out and "expected steps" in out


def test_solve_abstract(capsys):
    f, g = 0.1, 0.9
    v1 = (1 - f) / (1 - f * g)
    hop = (1 - f) * g / (1 - f * g)
    status, out, _ = run(capsys, "solve", "rooms8", "--level", "abstract", "--json")
    res = json.loads(out)
    assert res["gamma"] == 0.9 and res["fail_prob"] == 0.1 and res["extra_edges"] == []
    assert res["values"]["B"] == pytest.approx(v1)
    assert res["values"]["g"] == pytest.approx(v1 * hop ** 4)
    assert res["v_start"] == res["values"]["g"]
    assert res["policy"]["g"] == "r" and "G" not in res["policy"]
    _, out, _ = run(capsys, "solve", "rooms8", "--level", "abstract", "--extra-edges",
                    "p-G,b-p", "--json")
    res = json.loads(out)
    assert res["extra_edges"] == ["p-G", "b-p"]
    assert res["values"]["g"] == pytest.approx(v1 * hop ** 2) and res["policy"]["g"] == "b"
    status, out, _ = run(capsys, "solve", "rooms4", "--level", "abstract")
    assert status == 0 and "V*(y) = 0.000000 (goal)" in out


@pytest.mark.parametrize(("argv", "message"), [
    (["solve", "office"], "no goal regions"),
    (["solve", "no/such/map.txt"], "neither a built-in map"),
    (["show", "nosuch"], "neither a built-in map"),
    (["solve", "rooms4", "--gamma", "1.5"], "gamma is 1.5"),
    (["solve", "rooms4", "--fail-prob", "-0.1"], "fail_prob is -0.1"),
    (["solve", "rooms8", "--extra-edges", "p-G"], "abstract level"),
    (["solve", "rooms4", "--level", "abstract", "--extra-edges", "p-G"], "no region 'p'"),
    (["solve", "rooms8", "--level", "abstract", "--extra-edges", "pG"], "extra edge 'pG'"),
    (["show", "rooms4", "--png", "/nonexistent-dir/x.png"], "cannot write PNG"),
])
def test_errors_exit_2_without_traceback(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2 and out == ""
    assert message in err and "Traceback" not in err
    assert err.startswith(f"abshape {argv[0]}: error:")


def test_solve_uses_and_prints_the_maps_time_limit(tmp_path, capsys):
    # a corridor: the goal is 5 moves away; without failures the expected length is min(T, 5)
    path = tmp_path / "corridor.txt"
    path.write_text("start: 1 1\ngoal: G\ntime_limit: 3\n\n########\n#aaaaaG#\n########\n")
    status, out, _ = run(capsys, "solve", str(path), "--fail-prob", "0", "--json")
    res = json.loads(out)
    assert status == 0 and res["optimal_expected_steps"] == pytest.approx(5.0)
    assert res["time_limit"] == 3 and res["time_limit_source"] == "the map's time_limit: header"
    assert res["expected_steps_with_time_limit"] == pytest.approx(3.0)
    status, out, _ = run(capsys, "solve", str(path), "--fail-prob", "0")
    assert "with the time limit 3 (the map's time_limit: header): 3.0000" in out
    path.write_text("start: 1 1\ngoal: G\n\n########\n#aaaaaG#\n########\n")
    status, out, _ = run(capsys, "solve", str(path), "--fail-prob", "0")
    assert "with the time limit 100 (the default: the map has no time_limit: header): 5.0000" in out
    status, out, _ = run(capsys, "show", str(path))
    assert "time limit: 100 (the default: the map has no time_limit: header)" in out
    status, out, _ = run(capsys, "show", "rooms8")
    assert "time limit: 100 (the paper's, for this built-in map)" in out
