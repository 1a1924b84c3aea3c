"""``abshape train``: presets, config files, JSON contract and errors."""

import json

import pytest

from abshape.cli import main
from abshape.cli.train import PRESETS
from abshape.experiments.config import load_config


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
