"""``abshape env --abstraction auto``: rooms where they carry direction, else blocks (issue 21)."""

import json

import numpy as np
import pytest

from abshape.cli import main
from abshape.experiments.abstraction_choice import (
    carries_direction,
    choose_abstraction,
    grid_block_labels,
)
from abshape.experiments.envs import build_abstraction, load_env_model


def test_rooms_where_they_carry_direction():
    m = load_env_model("abshape/Rooms8-v0")
    c = choose_abstraction(m)
    assert c.name == "rooms" and c.blocks["rooms"] == 8


def test_taxi_keeps_its_passenger_aware_quadrants():
    c = choose_abstraction(load_env_model("Taxi-v4"))
    assert c.name == "quadrants" and c.blocks == {"rooms": None, "blocks": None, "quadrants": 9}


def test_blocks_are_squares_split_by_holes_with_the_holes_and_the_goal_apart():
    m = load_env_model("FrozenLake8x8-v1")
    lab = grid_block_labels(m).reshape(8, 8)
    holes = np.array([list(r) for r in ["SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF",
                                        "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG"]]) == "H"
    # side ceil(8 / 3) = 3: squares of rows/columns 0-2, 3-5, 6-7
    assert lab[0, 0] == lab[2, 2] != lab[0, 3] == lab[2, 5]
    assert len(np.unique(lab[holes])) == 1 and not np.isin(lab[holes], lab[~holes]).any()
    assert (lab == lab[7, 7]).sum() == 1  # the goal alone
    # the corner square (rows 6-7, columns 6-7) is cut in two by a hole and the goal
    assert lab[6, 7] != lab[7, 6]


def test_a_one_room_grid_has_no_direction_but_its_blocks_do():
    pytest.importorskip("minigrid")
    m = load_env_model("MiniGrid-SimpleCrossingS9N1-v0")
    rooms = build_abstraction(m, "rooms")
    assert rooms.n_blocks == 2 and not carries_direction(rooms, m)
    assert carries_direction(build_abstraction(m, "blocks"), m)
    c = choose_abstraction(m)
    assert c.name == "blocks" and "rooms would give 2 blocks" in c.reason


def test_the_cli_says_what_it_chose(capsys):
    assert main(["env", "FrozenLake-v1", "--analyze-only"]) == 0
    err = capsys.readouterr().err
    assert "abstraction auto: blocks (6 blocks: squares sized to the grid" in err
    assert main(["env", "FrozenLake-v1", "--analyze-only", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["abstraction_choice"]["chosen"] == "blocks"
    assert main(["env", "FrozenLake-v1", "--abstraction", "quadrants", "--analyze-only",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["abstraction_choice"] is None
