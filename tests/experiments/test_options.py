"""``--set KEY=VALUE``: options parsed by the type of their dataclass field."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pytest

from abshape.core import AbshapeError
from abshape.experiments.experiment_config import ExperimentConfig, SuccessConfig, load_config
from abshape.experiments.options import apply_settings, option_types, parse_settings


@dataclass(frozen=True)
class Opts:
    runs: int = 10
    scale: float = 1.0
    fast: bool = False
    budget: int | None = None
    mode: Literal["index", "features"] = "index"
    envs: tuple[str, ...] = ("a",)
    sides: tuple[int, ...] = (2,)

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise AbshapeError(f"runs is {self.runs}; give at least 1")


def test_each_type_parses_as_its_field_says():
    got = apply_settings(Opts(), ["runs=3", "scale=2.5", "fast=yes", "budget=none",
                                  "mode=features", "envs=x, y", "sides=3,4"])
    assert got == Opts(3, 2.5, True, None, "features", ("x", "y"), (3, 4))
    assert apply_settings(got, ["budget=500", "fast=0"]) == Opts(3, 2.5, False, 500,
                                                                 "features", ("x", "y"), (3, 4))
    assert apply_settings(Opts(), []) == Opts()


@pytest.mark.parametrize(("setting", "message"), [
    ("runs", "give key=value"),
    ("=3", "give key=value"),
    ("run=3", "Opts has no option 'run'; valid keys: runs, scale, fast, budget, mode, envs, sides"),
    ("runs=3.5", "'3.5' is not an int"),
    ("scale=big", "'big' is not a float"),
    ("fast=maybe", "'maybe' is not a boolean"),
    ("mode=pixels", "'pixels' is not one of index, features"),
    ("sides=2,x", "'x' is not an int"),
    ("runs=0", "runs is 0; give at least 1"),  # the dataclass validates the copy
])
def test_bad_settings_are_one_clear_error(setting, message):
    with pytest.raises(AbshapeError, match=message.replace("(", r"\(").replace(")", r"\)")):
        apply_settings(Opts(), [setting])


def test_the_experiments_options_have_settable_types():
    fig = load_config("fig3a")
    assert apply_settings(fig, ["seed=7"]).seed == 7
    assert apply_settings(fig, ["seed=7"]).curves == fig.curves
    with pytest.raises(AbshapeError, match="cannot be set from the command line"):
        apply_settings(fig, ["curves=x"])
    types = option_types(SuccessConfig)  # a field typed by a TYPE_CHECKING import
    assert types["steps"] is int and "rooms" in types
    assert parse_settings(SuccessConfig, ["potential_values=exact"]) == {
        "potential_values": "exact"}
    assert "runs" in option_types(ExperimentConfig)
