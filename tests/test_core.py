"""abshape.core: the progress bar's pace on a terminal and in a log."""

from __future__ import annotations

import io
import sys

import pytest

from abshape.core import LOG_REFRESH_S, progress_bar


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self._tty = tty

    def isatty(self) -> bool:
        return self._tty


@pytest.mark.parametrize("tty", [True, False])
def test_progress_bar_redraws_live_on_a_terminal_and_rarely_in_a_log(
        monkeypatch: pytest.MonkeyPatch, tty: bool) -> None:
    stream = _Stream(tty)
    monkeypatch.setattr(sys, "stderr", stream)
    bar = progress_bar(1000, "demo", "step")
    for _ in range(1000):
        bar.update(1)
        bar.set_postfix_str("x", refresh=False)
    bar.close()
    assert bar.mininterval == (0.1 if tty else LOG_REFRESH_S)
    frames = stream.getvalue().count("demo:")
    # in a log: the first frame and the final one, nothing in between (the loop takes < 30 s)
    assert frames >= 2 if tty else frames == 2
