"""Experiment configs with middle levels: rooms -> blocks -> ... -> cells, from a JSON config."""

from __future__ import annotations

import json

import numpy as np
import pytest
from exp_helpers import tiny, tiny_dict

from abshape.agents.config import TabularConfig
from abshape.cli import main
from abshape.core import AbshapeError
from abshape.envs.grid import grid_mdp
from abshape.envs.maps import load_map
from abshape.envs.rooms import block_partition, partition_mdp, region_mapping, room_mdp
from abshape.experiments.experiment_config import FIGURES, from_dict, load_config
from abshape.experiments.report import hierarchy_note
from abshape.experiments.tasks import execute_spec, make_spec, make_tasks
from abshape.hierarchy import Level, train_hierarchy
from abshape.shaping import TabularMapping


def small_hierarchy(steps: int = 6000, middle_steps: int = 3000) -> dict:
    d = tiny_dict("hierarchy", steps=steps, eval_every=1000)
    for m in d["middle"].values():
        m["agent"] = {**m["agent"], "total_steps": middle_steps, "eval_every": middle_steps}
    return d


def test_two_level_specs_keep_their_keys():
    # Saved runs resume only if their task key is unchanged: the specs of the curves without
    # middle levels must hash as they did before middle levels existed (key recorded then).
    assert make_tasks(load_config("fig7"), runs=1)[0].key == (
        "97f7014473e9ba4027f8bd3d24db9dc7fd0b3967159a283ef9d0a1d41a68dbde")
    for name in FIGURES:
        config = load_config(name)
        for c in config.curves:
            spec = make_spec(config, c.name, 0)
            if not c.middle:
                assert spec["shaping"] is None or "middle" not in spec["shaping"]
        if not config.middle:
            assert "middle" not in config.to_dict()


def test_hierarchy_config_round_trips_and_counts_every_level_s_steps():
    c = load_config("hierarchy")
    assert from_dict(c.to_dict()) == c
    assert c.curve("shaped_blocks4_2").middle == ("blocks4", "blocks2")
    steps = {t.curve: t.total_steps for t in make_tasks(c, runs=1)}
    ground, rooms = 500_000, 50_000
    assert steps == {"shaped": ground + rooms, "shaped_blocks4": ground + rooms + 50_000,
                     "shaped_blocks2": ground + rooms + 50_000,
                     "shaped_blocks4_2": ground + rooms + 100_000}


def test_a_four_level_spec_trains_what_the_library_trains():
    """execute_spec on rooms -> 4x4 -> 2x2 -> cells equals the hierarchy built here by hand."""
    config = from_dict(small_hierarchy())
    got, potential = execute_spec(json.dumps(make_spec(config, "shaped_blocks4_2", 3)))
    grid = load_map("rooms8")
    l4, up4 = block_partition(grid, 4)
    l2, up2 = block_partition(grid, 2, parent=4)
    m4, m2 = config.middle["blocks4"], config.middle["blocks2"]
    levels = [
        Level("rooms", room_mdp(grid, config.abstract.fail_prob, config.abstract.gamma),
              config.abstract_config()),
        Level("b4", partition_mdp(grid, l4, m4.level.fail_prob, m4.level.gamma),
              config.middle_config("blocks4"), mapping=up4),
        Level("b2", partition_mdp(grid, l2, m2.level.fail_prob, m2.level.gamma),
              config.middle_config("blocks2"), mapping=up2),
        Level("cells", grid_mdp(grid, config.ground.fail_prob, config.ground.gamma),
              config.curve_config("shaped_blocks4_2"), mapping=TabularMapping(l2, up2.n_ground)),
    ]
    want = train_hierarchy(levels, [3])
    np.testing.assert_array_equal(got.q_passive, want.ground[0].q_passive)
    np.testing.assert_array_equal(got.q_active, want.ground[0].q_active)
    # Φ of the ground = V of the 2x2 level's passive table at each cell's block (Eq. 3)
    v2 = want.runs[2][0].q_passive.max(axis=1)
    np.testing.assert_array_equal(potential, v2[l2])
    # and a two-level curve still shapes the ground from the rooms directly
    _, pot2 = execute_spec(json.dumps(make_spec(config, "shaped", 3)))
    rooms_run = train_hierarchy(levels[:1], [3]).runs[0][0]
    np.testing.assert_array_equal(pot2, rooms_run.q_passive.max(axis=1)[region_mapping(grid).phi])


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["curves"]["shaped_blocks4"].update(middle=["blocks9"]), "'blocks9'"),
    (lambda d: d["curves"]["shaped_blocks4_2"].update(middle=["blocks2", "blocks4"]),
     "from the top"),
    (lambda d: d["curves"]["shaped_blocks4"].update(middle="blocks4"), "must be a list"),
    (lambda d: d["curves"]["shaped_blocks4"].pop("abstraction"), "below an abstraction"),
    (lambda d: d["middle"]["blocks4"].update(block=1), "middle.blocks4.block"),
    (lambda d: d["middle"]["blocks4"].update(gamma=1.0), "middle.blocks4.gamma"),
    (lambda d: d["middle"]["blocks4"].update(tiles=3), "unknown key 'tiles'"),
    (lambda d: d["middle"]["blocks4"].pop("time_limit"), "missing key 'time_limit'"),
    (lambda d: d["middle"]["blocks4"]["agent"].update(time_limit=9), "belongs to the level"),
    (lambda d: d["middle"]["blocks4"]["agent"].update(alpha_start=-1), "alpha_start"),
    (lambda d: d["middle"]["blocks4"].update(potential_source="oracle"), "oracle"),
    (lambda d: d.update(middle=[]), "middle must map"),
    (lambda d: d.update(plot_max_episodes=0), "plot_max_episodes"),
])
def test_bad_middle_levels_name_the_problem(edit, message):
    d = small_hierarchy()
    edit(d)
    with pytest.raises(AbshapeError, match=message):
        from_dict(d)


def test_a_three_by_three_level_under_a_four_by_four_one_is_refused():
    d = small_hierarchy()
    d["middle"]["blocks2"]["block"] = 3  # 3 does not divide 4: tiles would not nest
    with pytest.raises(AbshapeError, match="divisor"):
        from_dict(d)


def test_train_cli_runs_a_four_level_curve(tmp_path, capsys):
    path = tmp_path / "h.json"
    path.write_text(json.dumps(small_hierarchy()))
    argv = ["train", str(path), "--curve", "shaped_blocks4_2", "--seeds", "2", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["curve"] == "shaped_blocks4_2" and len(out["episodes_to_optimum"]) == 2
    assert out["levels"] == ["rooms", "blocks4", "blocks2", "grid"]
    assert out["final_expected_length"] >= out["optimal_expected_length"] - 1e-9


def test_hierarchy_note_counts_zero_potentials():
    from dataclasses import fields

    from abshape.experiments.summary import CurveSummary

    def curve(**given):  # the report reads typed curves; the fields it does not read are None
        return CurveSummary(**{**{f.name: None for f in fields(CurveSummary)}, **given})

    def entry(blocks, maxima, reached):
        return curve(shaped=True, middle_blocks=blocks, potential_max=maxima,
                     n_reached=reached, runs=len(maxima),
                     episodes_to_optimum_iqm={"iqm": None, "ci_low": None, "ci_high": None})
    note = hierarchy_note({"flat": entry([], [0.5, 0.4], 2), "deep": entry([2], [0.0, 0.3], 1),
                           "q": curve(shaped=False, middle_blocks=[])})
    assert "`flat` (rooms → cells): 2/2 runs at the optimum, 0/2 runs" in note
    assert "`deep` (rooms → 2x2 → cells): 1/2 runs at the optimum, 1/2 runs" in note
    assert "`q`" not in note


def test_tiny_hierarchy_reproduces_end_to_end(tmp_path):
    from abshape.experiments.reproduce import reproduce

    config = tiny("hierarchy", steps=4000, runs=2)
    result = reproduce([config], tmp_path, progress=False)
    summary = json.loads((tmp_path / "hierarchy" / "summary.json").read_text())
    assert summary["shaped_blocks4_2"]["middle_blocks"] == [4, 2]
    assert summary["shaped"]["middle"] == [] and len(summary["shaped"]["potential_max"]) == 2
    assert "Deeper hierarchies" in (tmp_path / "report.md").read_text()
    assert result["timing"]["runs_trained"] == 8
    assert isinstance(TabularConfig.from_dict(summary["shaped"]["agent"]), TabularConfig)
