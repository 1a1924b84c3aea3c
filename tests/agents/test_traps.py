"""Delayed Q's known traps, said before the run (issue 21, item 4)."""

import json
import math

import pytest

from abshape.agents.config import TabularConfig
from abshape.agents.traps import (
    delayed_q_resolution,
    delayed_q_steps_estimate,
    delayed_q_traps,
)
from abshape.cli import main


def test_the_estimates_by_hand():
    # S·A·m·ln(1/(2 ε1))/(1 − γ): 2 x 3 x 10 x ln(10) / 0.5
    assert delayed_q_steps_estimate(2, 3, 10, 0.05, 0.5) == math.ceil(60 * math.log(10) / 0.5)
    assert delayed_q_resolution(0.01, 0.95) == pytest.approx(0.4)
    cfg = TabularConfig("q_learning", total_steps=10, time_limit=5)
    assert delayed_q_traps(2, 3, cfg, 0.99, 1.0) == []  # not Delayed Q: nothing to say


def _frozen(capsys, gamma, steps):
    args = ["env", "FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--learner",
            "delayed_q", "--gamma", str(gamma), "--steps", str(steps), "--seeds", "1", "--json"]
    assert main(args) == 0
    cap = capsys.readouterr()
    return json.loads(cap.out), cap.err


def test_the_warning_is_said_where_delayed_q_fails_and_not_where_it_succeeds(capsys):
    """Deterministic FrozenLake 4x4: γ 0.99 never succeeds (values unresolved), γ 0.9 does."""
    out, err = _frozen(capsys, 0.99, 200_000)
    assert "Delayed Q cannot resolve the values" in err and "fix: a smaller γ (0.9" in err
    assert "Delayed Q may need about 884,193 steps" in err
    assert out["success_rate"] == 0.0 and len(out["warnings"]) >= 2
    out, err = _frozen(capsys, 0.9, delayed_q_steps_estimate(16, 4, 30, 0.005, 0.9))
    assert "Delayed Q" not in err
    assert out["success_rate"] == 1.0  # the estimated budget was enough
