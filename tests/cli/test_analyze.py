"""``abshape analyze``: the table, the JSON object and the heatmaps."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from abshape.cli import main


def test_json_has_the_theorem1_quantities(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "rooms4", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("goal_consistent", "delta", "epsilon", "bound", "value_loss"):
        assert key in d
    assert d["goal_consistent"] is True and d["n_ground"] == 68 and d["n_abstract"] == 4
    assert d["gamma"] == 0.95 and d["abstract_gamma"] == 0.9 and d["time_limit"] == 50


def test_options_reach_the_analysis(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "rooms8", "--extra-edges", "p-G,b-p", "--gamma", "0.98",
                 "--abstract-fail-prob", "0.2", "--no-time-limit", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["extra_edges"] == ["p-G", "b-p"] and d["gamma"] == 0.98
    assert d["abstract_fail_prob"] == 0.2 and d["time_limit"] is None
    assert d["value_loss"] == 0.0  # no truncation: the shaping keeps the optimal policy


def test_table_and_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "rooms8", "--extra-edges", "p-G", "--png", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| δ (Def. 3) |" in out and "Theorem 1 bound" in out
    png = tmp_path / "analysis_rooms8_p-G.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == [png.name]


@pytest.mark.parametrize("argv, message", [
    (["analyze", "rooms4", "--gamma", "1.0"], "--gamma"),
    (["analyze", "nowhere"], "nowhere"),
    (["analyze", "rooms8", "--extra-edges", "p-Z"], "Z"),
    (["analyze", "rooms4", "--time-limit", "0"], "--time-limit"),
])
def test_bad_input_exits_2(argv: list[str], message: str,
                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_saved_runs_get_their_greedy_losses(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np

    from abshape.agents.config import TabularConfig
    from abshape.agents.engine import train_tabular
    from abshape.agents.results import RunResult
    from abshape.envs import grid_mdp
    from abshape.experiments.results import save_run
    from abshape.mdp import policy_evaluation, value_iteration

    mdp = grid_mdp("rooms4", 0.05, 0.95)
    config = TabularConfig(algorithm="active_passive", total_steps=2000, time_limit=50)
    run = train_tabular(mdp, config, seeds=[0], workers=1)[0]
    # Replace the tables by ones whose greedy policies are known: Q* (loss 0) and all zeros
    # (every action tied: the uniform random walk).
    arrays = run.to_arrays()
    sol = value_iteration(mdp, tol=1e-12)
    arrays["q_passive"] = sol.q_values
    arrays["q_active"] = np.zeros_like(sol.q_values)
    path = tmp_path / "run.npz"
    save_run(path, RunResult.from_arrays(arrays))
    assert main(["analyze", "rooms4", "--run", str(path), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["runs"]
    assert row["passive_loss"] == pytest.approx(0.0, abs=1e-9)
    uniform = np.full((mdp.n_states, mdp.n_actions), 0.25)
    gaps = sol.values - policy_evaluation(mdp, uniform)
    assert row["active_loss"] == pytest.approx(float(np.abs(gaps).max()))
    assert row["active_start_gap"] == pytest.approx(float(gaps[mdp.start_state()]))
    assert main(["analyze", "rooms8", "--run", str(path)]) == 2
    assert main(["analyze", "rooms4", "--run", str(tmp_path / "missing.npz")]) == 2


def test_run_files_give_their_gamma_and_the_users_seed(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A run of rooms8-shaped (γ .98) is analysed at .98, not the default .95."""
    from abshape.analysis import analyze_map, learned_policy_check
    from abshape.envs import grid_mdp
    from abshape.experiments.results import load_run

    out = tmp_path / "runs"
    assert main(["train", "rooms8-shaped", "--seeds", "2", "--seed", "4", "--steps", "4000",
                 "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    files = [str(out / "seed-0000.npz"), str(out / "seed-0001.npz")]
    assert main(["analyze", "rooms8", "--run", *files, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    direct = analyze_map("rooms8", gamma=0.98, fail_prob=0.05, time_limit=100).to_dict()
    assert d["gamma"] == 0.98 and d["time_limit"] == 100
    for key in ("delta", "epsilon", "bound", "value_loss"):
        assert d[key] == direct[key], key
    ground = grid_mdp("rooms8", 0.05, 0.98)
    for row, path, seed in zip(d["runs"], files, (4, 5), strict=True):
        run = load_run(path)
        check = learned_policy_check(ground, {"active": run.q_active, "passive": run.q_passive})
        assert row["passive_loss"] == check["passive_loss"]
        assert row["active_start_gap"] == check["active_start_gap"]
        assert row["seed"] == seed and row["rng_seed"] == run.seed != seed
    # the same γ given explicitly is fine; another is refused in one line
    assert main(["analyze", "rooms8", "--run", files[0], "--gamma", "0.98", "--json"]) == 0
    capsys.readouterr()
    assert main(["analyze", "rooms8", "--run", files[0], "--gamma", "0.95"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err == (
        f"abshape analyze: error: --gamma 0.95 contradicts run {files[0]!r}, trained at gamma "
        "0.98; drop --gamma (the runs' value is used)\n")
    assert main(["analyze", "rooms8", "--run", files[0]]) == 0
    text = capsys.readouterr().out
    assert "| γ, γ_φ | 0.98, 0.9 |" in text and f"| {files[0]} | 4 |" in text
    # a run of another map is refused by name
    assert main(["analyze", "rooms4", "--run", files[0]]) == 2
    assert "trained on map 'rooms8', which is not map 'rooms4'" in capsys.readouterr().err


def test_runs_at_different_gammas_are_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "rooms8-q", "--seeds", "1", "--steps", "2000", "--out",
                 str(tmp_path / "a"), "--json"]) == 0
    capsys.readouterr()
    cfg = tmp_path / "g.json"
    assert main(["config", "show", "rooms8-q"]) == 0
    d = json.loads(capsys.readouterr().out)
    d["ground"]["gamma"] = 0.9
    cfg.write_text(json.dumps(d))
    assert main(["train", str(cfg), "--seeds", "1", "--steps", "2000", "--out",
                 str(tmp_path / "b"), "--json"]) == 0
    capsys.readouterr()
    a, b = tmp_path / "a" / "seed-0000.npz", tmp_path / "b" / "seed-0000.npz"
    assert main(["analyze", "rooms8", "--run", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert f"the runs were trained at different gamma: {a} at 0.98, {b} at 0.9" in err


def test_a_run_without_settings_gets_a_note_and_its_seed_from_train_json(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from abshape.agents.config import TabularConfig
    from abshape.agents.engine import train_tabular
    from abshape.envs import grid_mdp
    from abshape.experiments.results import save_run

    run = train_tabular(grid_mdp("rooms4", 0.05, 0.95),
                        TabularConfig(algorithm="q_learning", total_steps=1000, time_limit=50),
                        seeds=[0], workers=1)[0]
    save_run(tmp_path / "seed-0001.npz", run)   # as abshape train --out saved it before
    (tmp_path / "train.json").write_text(json.dumps({"seeds": [11, 12]}))
    assert main(["analyze", "rooms4", "--run", str(tmp_path / "seed-0001.npz"), "--json"]) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["gamma"] == 0.95 and d["runs"][0]["seed"] == 12
    assert "records no γ or failure probability; analysed at γ 0.95 and failure 0.05" in err


def test_the_maps_time_limit_header_is_used(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from abshape.envs import BUILTIN_MAPS

    text = BUILTIN_MAPS["rooms4"]
    with_header = tmp_path / "four.txt"
    with_header.write_text("time_limit: 17\n" + text)
    assert main(["analyze", str(with_header), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["time_limit"] == 17
    plain = tmp_path / "plain.txt"
    plain.write_text(text)
    assert main(["analyze", str(plain)]) == 0
    out = capsys.readouterr().out
    assert "memoryless time limit of mean 100" in out
    assert "Time limit 100: the default, as map 'plain' has no 'time_limit:' header" in out


def test_a_reproduce_run_is_analysed_at_its_gamma(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """Runs of abshape reproduce (fig3b: γ .98) record their spec as JSON text: read it."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
    from exp_helpers import tiny_dict

    d = tiny_dict("fig3b", runs=1)
    d["seed"] = 9
    cfg = tmp_path / "mine.json"
    cfg.write_text(json.dumps(d))
    assert main(["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o"),
                 "--no-report", "--json"]) == 0
    capsys.readouterr()
    run = next((tmp_path / "o").glob("*/runs/shaped/seed-0000.npz"))
    assert main(["analyze", "rooms8", "--run", str(run), "--json"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["gamma"] == d["ground"]["gamma"] == 0.98 and err == ""
    assert result["runs"][0]["seed"] == 9
