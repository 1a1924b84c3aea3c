"""Fixtures shared by test folders."""

from __future__ import annotations

from typing import Any

import pytest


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
