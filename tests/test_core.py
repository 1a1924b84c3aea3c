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


def test_background_flush_lands_every_write_in_order_and_raises_errors(tmp_path, monkeypatch):
    import pytest

    import abshape.core as core
    from abshape.core import atomic_file, flushed_in_background

    with flushed_in_background():
        for i in range(40):  # the same file many times: the last write wins
            with atomic_file(tmp_path / "same.txt") as handle:
                handle.write(str(i))
        for i in range(20):
            with flushed_in_background(), atomic_file(tmp_path / f"{i}.txt") as handle:
                handle.write("x" * i)  # a nested block waits with the outer one
    assert (tmp_path / "same.txt").read_text() == "39"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
    assert [(tmp_path / f"{i}.txt").read_text() for i in range(20)] == ["x" * i for i in range(20)]

    real = core._fsync_path

    def failing(path, directory=False):
        if not directory and "bad" in path.name:
            raise OSError(28, "No space left on device")
        real(path, directory)

    monkeypatch.setattr(core, "_fsync_path", failing)
    with pytest.raises(OSError, match="No space"), flushed_in_background():
        for name in ("good.txt", "bad.txt"):
            with atomic_file(tmp_path / name) as handle:
                handle.write(name)
    # the failed write left nothing behind; the other one landed
    assert not (tmp_path / "bad.txt").exists() and (tmp_path / "good.txt").read_text() == "good.txt"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_wait_written_waits_for_a_background_write_and_at_once_does_not_defer(tmp_path,
                                                                             monkeypatch):
    import threading

    import abshape.core as core
    from abshape.core import atomic_file, flushed_in_background, wait_written, written_at_once

    release = threading.Event()
    real = core._fsync_path

    def slow(path, directory=False):
        if not directory and "slow" in path.name:
            assert release.wait(10)
        real(path, directory)

    monkeypatch.setattr(core, "_fsync_path", slow)
    waited = threading.Event()
    with flushed_in_background():
        with atomic_file(tmp_path / "slow.txt") as handle:
            handle.write("s")
        waiter = threading.Thread(target=lambda: (wait_written([tmp_path / "slow.txt"]),
                                                  waited.set()))
        waiter.start()
        assert not waited.wait(0.2) and not (tmp_path / "slow.txt").exists()
        release.set()
        waiter.join(10)
        assert waited.is_set() and (tmp_path / "slow.txt").read_text() == "s"
        with written_at_once(), atomic_file(tmp_path / "now.txt") as handle:
            handle.write("n")
        assert (tmp_path / "now.txt").read_text() == "n"  # before the block ends
    wait_written([tmp_path / "never-written.txt"])  # outside a block: returns at once
