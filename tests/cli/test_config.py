"""``abshape config list`` and ``abshape config show PRESET|FIGURE``."""

from __future__ import annotations

import json

from abshape.cli import main
from abshape.cli.train import PRESETS
from abshape.experiments.experiment_config import FIGURES, builtin_path, load_config


def test_show_figure_prints_the_packaged_file(capsys):
    for name in FIGURES:
        assert main(["config", "show", name]) == 0
        assert capsys.readouterr().out == builtin_path(name).read_text(encoding="utf-8")


def test_show_preset_prints_a_config_that_trains_the_same(tmp_path, capsys):
    assert main(["config", "show", "rooms4-shaped"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert list(d["curves"]) == ["shaped"]
    assert all(c["curves"] == ["shaped"] for c in d["claims"])
    full = load_config("fig3a").to_dict()
    assert {k: v for k, v in d.items() if k not in ("curves", "claims")} == {
        k: v for k, v in full.items() if k not in ("curves", "claims")}
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps(d))
    args = ["--seeds", "2", "--steps", "3000", "--json"]
    assert main(["train", str(mine), *args]) == 0       # no --curve needed: one curve
    a = json.loads(capsys.readouterr().out)
    assert main(["train", "rooms4-shaped", *args]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a["final_expected_lengths"] == b["final_expected_lengths"]
    assert a["episodes_to_optimum"] == b["episodes_to_optimum"]


def test_list_names_every_figure_and_preset(capsys):
    assert main(["config", "list", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert list(d["figures"]) == list(FIGURES) and list(d["presets"]) == list(PRESETS)
    assert d["presets"]["rooms8-m2b"] == {"figure": "fig7", "curve": "shaped_m2b"}
    assert d["figures"]["fig3b"]["title"] == load_config("fig3b").title
    assert main(["config", "list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in (*FIGURES, *PRESETS))


def test_misspelt_name_lists_and_suggests(capsys):
    assert main(["config", "show", "rooms8-shapd"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("abshape config: error: 'rooms8-shapd' is")
    assert ", ".join(FIGURES) in err and err.rstrip().endswith("did you mean 'rooms8-shaped'?")
    assert main(["reproduce", "fig3c"]) == 2
    assert capsys.readouterr().err.rstrip().endswith("did you mean 'fig3b'?")
