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
