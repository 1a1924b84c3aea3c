"""δ over the block frontier without a (B, B) table equals the dense Definition 3 (issue 25)."""

from __future__ import annotations

import numpy as np
import pytest

from abshape.abstraction import map_abstraction
from abshape.analysis.frontier import frontier_delta
from abshape.analysis.quality import abstract_value_approximation
from abshape.core import AbshapeError
from abshape.envs import grid_mdp, load_map
from abshape.envs.generate import generate_rooms_map
from abshape.mdp import value_iteration
from abshape.shaping import TabularMapping


@pytest.mark.parametrize("grid", [load_map("rooms8"), generate_rooms_map(4, 3, 3, "random",
                                                                          seed=3)])
def test_frontier_delta_is_the_dense_delta_bit_for_bit(grid):
    ground = grid_mdp(grid, 0.05, 0.95)
    v = value_iteration(ground, tol=1e-12).values
    a = map_abstraction(grid, levels=2, factor=2)
    for k in range(a.n_levels):
        phi = a.cell_mapping(k)
        assert frontier_delta(ground, phi, v) == abstract_value_approximation(ground, phi, v).delta
    one = TabularMapping(np.zeros(ground.n_states, dtype=np.int64), 1)  # no frontier at all
    assert frontier_delta(ground, one, v) == 0.0 == abstract_value_approximation(ground, one,
                                                                                   v).delta


def test_the_dense_tables_are_refused_above_the_memory_budget(monkeypatch):
    from abshape import validation

    grid = load_map("rooms8")
    ground = grid_mdp(grid)
    v = value_iteration(ground).values
    phi = TabularMapping(np.arange(ground.n_states), ground.n_states)  # a block per cell
    dense = abstract_value_approximation(ground, phi, v).delta  # 0: one successor per pair
    monkeypatch.setattr(validation, "memory_limit", lambda: 100_000)
    with pytest.raises(AbshapeError, match=r"the \(144, 144\) tables of W_δ .* \(--no-quality"):
        abstract_value_approximation(ground, phi, v)
    assert frontier_delta(ground, phi, v) == dense == 0.0  # the sparse δ needs no table
