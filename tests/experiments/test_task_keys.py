"""The task keys of the built-in experiments are frozen: a refactor must not change them.

A run file records its task's key (the SHA-256 of the canonical task spec, or fig6's settings
hash); a sweep resumed into an existing folder recognises finished runs by it. A change of key
silently invalidates every saved run of every user, so it must be deliberate: then regenerate
``task_keys.json`` and bump ``SPEC_VERSION``. The digests were recorded from the tree before the
typed-records refactor (issue 13).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from abshape.experiments.experiment_config import FIGURES, load_config
from abshape.experiments.tasks import make_tasks

RECORDED = json.loads((Path(__file__).parent / "task_keys.json").read_text())


@pytest.mark.parametrize("name", FIGURES)
def test_builtin_task_keys_are_unchanged(name: str) -> None:
    keys = {f"{t.curve}/{t.index}": t.key for t in make_tasks(load_config(name))}
    assert keys == RECORDED["tabular"][name]


def test_every_builtin_experiment_is_recorded() -> None:
    assert sorted(RECORDED["tabular"]) == sorted(FIGURES)


@pytest.mark.parametrize("steps", sorted(RECORDED["fig6-grid"]))
def test_fig6_grid_keys_are_unchanged(steps: str) -> None:
    from abshape.experiments.fig6 import fig6_grid_keys

    assert fig6_grid_keys(int(steps)) == RECORDED["fig6-grid"][steps]
