"""Fixtures shared by test folders."""

from __future__ import annotations

import os
import shutil
import tempfile
from typing import Any

import pytest

# The plot cache (abshape.experiments.plot_cache) of this session: a fresh folder, never the
# user's. The many small reproduce runs of the suite draw the same few tiny figures: each is
# drawn once, then copied (half the CPU of those tests). The tests of drawing itself
# (test_plot_pool.py, test_plots.py) draw without it; test_plot_cache.py checks that a copy is
# the drawn bytes.
PLOT_CACHE = tempfile.mkdtemp(prefix="abshape-test-plot-cache-")
os.environ["ABSHAPE_PLOT_CACHE"] = PLOT_CACHE


def pytest_unconfigure(config: pytest.Config) -> None:
    shutil.rmtree(PLOT_CACHE, ignore_errors=True)


class CountRenders:
    """Counts MiniGrid's renderings of the view (its class-level ``gen_obs``) in ``n``."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        from minigrid.minigrid_env import MiniGridEnv

        self.n = 0
        original = MiniGridEnv.gen_obs

        def counting(env: Any) -> Any:
            self.n += 1
            return original(env)

        monkeypatch.setattr(MiniGridEnv, "gen_obs", counting)


@pytest.fixture
def count_renders(monkeypatch: pytest.MonkeyPatch) -> CountRenders:
    """A :class:`CountRenders` for this test (MiniGrid's ``gen_obs`` restored after)."""
    pytest.importorskip("minigrid")
    return CountRenders(monkeypatch)
