"""Small sweeps give, bit for bit, the summaries recorded before the typed-records refactor.

``summary_digests.json`` holds the SHA-256 of ``summary.json`` and ``analysis.json`` (timings
and plot paths left out; keys in their written order, so a reordered key fails too) of tiny
versions of three built-in figures (two levels; Fig. 4b's returns before the goal; middle
levels) and of fig6-grid, recorded from the tree before issue 13's refactor. A change of any
number, key or key order of the summaries fails here; if it is deliberate, say so in the
changelog and regenerate the digests.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest
from tests.experiments.exp_helpers import tiny

from abshape.experiments import fig6
from abshape.experiments.runner import run_sweep
from abshape.experiments.summary import summarize_figure

RECORDED = json.loads((Path(__file__).parent / "summary_digests.json").read_text())
NOT_RESULTS = ("wall_s", "steps_per_s", "timing", "plot")


def _strip(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in NOT_RESULTS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _digest(obj: Any) -> str:
    text = json.dumps(_strip(obj), sort_keys=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("name", ["fig3a", "fig4b", "hierarchy"])
def test_tiny_figure_summaries_are_unchanged(name: str, tmp_path: Path) -> None:
    config = tiny(name, runs=2)
    run_sweep([config], tmp_path, progress=False, workers=2)
    summary, analysis = summarize_figure(config, tmp_path)
    assert _digest(summary) == RECORDED[name]["summary"]
    assert _digest(analysis) == RECORDED[name]["analysis"]
    assert json.loads((tmp_path / name / "summary.json").read_text()) == summary


def test_tiny_fig6_grid_summary_is_unchanged(tmp_path: Path) -> None:
    summary = fig6.run_fig6_grid(tmp_path, runs=2, steps=6000, workers=2, progress=False)
    assert _digest(summary) == RECORDED["fig6-grid"]["summary"]
