"""Acceptance: `abshape reproduce all` at paper scale within 60 s on 2 cores (slow)."""

from __future__ import annotations

import json

import pytest
from exp_helpers import tiny

from abshape.experiments.experiment_config import FIGURES, load_config
from abshape.experiments.reproduce import reproduce


@pytest.mark.slow
def test_reproduce_all_at_paper_scale_within_60s(tmp_path):
    # Compilation is excluded from the budget: warm every kernel on a tiny sweep first.
    reproduce([tiny(name) for name in FIGURES], tmp_path / "warm", progress=False)
    result = reproduce([load_config(name) for name in FIGURES], tmp_path / "out",
                       progress=False)
    t = result["timing"]
    print(json.dumps(t))
    assert t["runs_trained"] == sum(len(load_config(n).curves) * 10 for n in FIGURES)
    assert t["total_wall_s"] <= 60.0, t
    for name in FIGURES:
        summary = json.loads((tmp_path / "out" / name / "summary.json").read_text())
        assert all(s["runs"] == 10 for s in summary.values())
