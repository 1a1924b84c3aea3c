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

# Under pytest-xdist (make test runs two workers) each worker's torch would start one intra-op
# thread per core: two workers on two cores oversubscribe them, and OpenMP's spinning threads
# cost the PPO tests 20x their CPU (measured: 59 CPU s against 2). A worker gets its share of
# the cores; torch reads the variable at its import, after this file.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // _WORKERS)))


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
