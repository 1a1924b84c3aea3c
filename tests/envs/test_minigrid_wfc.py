"""The WFC envs' refusal says what is missing: the pattern image, the extra, or both.

Independent expectations: the file system (a pattern path that is there or not, in a temporary
folder) and the import system (imageio made missing or present by ``sys.modules``); and the
installed minigrid itself, whose package lacks ``minigrid/envs/wfc/patterns`` (3.2.0 from PyPI).
"""

from __future__ import annotations

import dataclasses
import importlib.machinery
import sys
import types
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import pytest

from abshape.core import AbshapeError

pytestmark = pytest.mark.skipif(
    find_spec("minigrid") is None,
    reason="minigrid is not installed (pip install 'abshape[minigrid]')")

ID = "MiniGrid-WFC-MazeSimple-v0"


def _env(pattern: Path | None = None) -> Any:
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the ids)

    env = gym.make(ID)
    if pattern is not None:  # (this env's own config: the preset shared by others stays)
        base = env.unwrapped
        base.config = dataclasses.replace(base.config, pattern_path=pattern)
    return env


def _imageio(monkeypatch: pytest.MonkeyPatch, present: bool) -> None:
    """imageio importable (a module with nothing in it) or not, for this test only."""
    fake = None
    if present:
        fake = types.ModuleType("imageio")
        fake.__spec__ = importlib.machinery.ModuleSpec("imageio", None)
    monkeypatch.setitem(sys.modules, "imageio", fake)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)


def _refusal(env: Any) -> str:
    from abshape.envs.minigrid import minigrid_model

    with pytest.raises(AbshapeError) as err:
        minigrid_model(env, 0, 0.9)
    text = str(err.value)
    assert "\n" not in text and text.startswith(ID)
    return text


@pytest.mark.parametrize("imageio", [False, True])
def test_a_missing_pattern_image_is_named_and_the_extra_only_where_it_is_missing(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, imageio: bool) -> None:
    _imageio(monkeypatch, imageio)
    text = _refusal(_env(tmp_path / "Nowhere.png"))
    assert f"reads the pattern image {(tmp_path / 'Nowhere.png').as_posix()}, which" in text
    assert "lacks" in text and "source tree" in text
    assert ("and imageio (minigrid's extra: pip install 'minigrid[wfc]')" in text) is not imageio


def test_with_the_pattern_there_the_missing_extra_is_named(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    png = tmp_path / "Pattern.png"
    png.write_bytes(b"\x89PNG")
    _imageio(monkeypatch, False)
    text = _refusal(_env(png))
    assert text == f"{ID} needs imageio (minigrid's extra: pip install 'minigrid[wfc]')"
    _imageio(monkeypatch, True)  # imageio there, but not its imageio.v2: minigrid's own error
    text = _refusal(_env(png))
    assert text.startswith(f"{ID} needs an optional dependency: ") and "imageio" in text


def test_the_installed_minigrid_is_refused_for_what_it_really_lacks() -> None:
    import minigrid

    patterns = Path(minigrid.__file__).parent / "envs" / "wfc" / "patterns"
    env = _env()
    if (patterns / "SimpleMaze.png").is_file():  # pragma: no cover - minigrid from its source
        pytest.skip("this minigrid ships the WFC patterns")
    text = _refusal(env)
    assert "the pattern image minigrid/envs/wfc/patterns/SimpleMaze.png, which the installed " \
           f"minigrid {minigrid.__version__} lacks" in text
