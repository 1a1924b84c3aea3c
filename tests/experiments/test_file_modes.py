"""Result files honour the umask (collaborators can read them) and are still written atomically."""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest
from exp_helpers import tiny

from abshape import core
from abshape.core import atomic_path
from abshape.experiments import results as rio
from abshape.experiments.reproduce import reproduce


@contextlib.contextmanager
def umask(mask: int) -> Iterator[None]:
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077])
def test_every_file_reproduce_writes_has_the_umask_mode(tmp_path, mask):
    out = tmp_path / "out"
    with umask(mask):
        reproduce([tiny("fig3a", steps=3000, runs=2)], out, progress=False)
    files = [p for p in out.rglob("*") if p.is_file()]
    names = {p.name for p in files}
    # what a reproduction writes: runs, config, summaries, plots, report, timing, provenance
    assert {"seed-0000.npz", "config.json", "summary.json", "analysis.json", "report.md",
            "report.html", "timing.json", "provenance.json", "fig3a_episodes.png",
            "fig3a_episodes.svg"} <= names
    want = 0o666 & ~mask  # what a plain open() gives, e.g. rw-r--r-- under 022
    wrong = {str(p.relative_to(out)): oct(mode(p)) for p in files if mode(p) != want}
    assert not wrong, f"expected {oct(want)} for every file: {wrong}"
    dirs = [p for p in out.rglob("*") if p.is_dir()]
    assert dirs and all(mode(d) == 0o777 & ~mask for d in dirs)
    assert not [p for p in files if rio.is_temporary(p)]


def test_overwriting_takes_the_current_umask_not_the_old_mode(tmp_path):
    p = tmp_path / "s.json"
    with umask(0o077):
        rio.atomic_write_json(p, {"a": 1})
    assert mode(p) == 0o600
    with umask(0o022):
        rio.atomic_write_json(p, {"a": 2})
    assert mode(p) == 0o644 and p.read_text() == '{\n  "a": 2\n}\n'


def test_a_failed_write_keeps_the_old_file_and_its_mode(tmp_path):
    p = tmp_path / "r.txt"
    with umask(0o022):
        rio.atomic_write_text(p, "old")
        with pytest.raises(RuntimeError), atomic_path(p) as tmp:
            tmp.write_text("half")
            assert mode(tmp) == 0o644  # the temporary already has its final mode
            assert p.read_text() == "old"  # not visible before the block ends
            raise RuntimeError("killed mid-write")
    assert p.read_text() == "old" and mode(p) == 0o644
    assert sorted(q.name for q in tmp_path.iterdir()) == ["r.txt"]


def test_a_taken_temporary_name_is_never_reused(tmp_path, monkeypatch):
    final = tmp_path / "x.npz"
    draws = iter([b"\x00" * 6, b"\x00" * 6, b"\x01" * 6])
    monkeypatch.setattr(core.os, "urandom", lambda n: next(draws))
    squatter = tmp_path / f".x.npz.{'00' * 6}{core.TMP_SUFFIX}"
    squatter.write_text("someone else's")
    with atomic_path(final) as tmp:
        assert tmp.name == f".x.npz.{'01' * 6}{core.TMP_SUFFIX}"
        tmp.write_bytes(b"mine")
    assert final.read_bytes() == b"mine"
    assert squatter.read_text() == "someone else's"


def test_checkpoints_share_the_writer_and_its_mode(tmp_path):
    torch = pytest.importorskip("torch")
    from abshape.agents.dqn.checkpoint import load_checkpoint, save_checkpoint

    with umask(0o027):
        save_checkpoint(tmp_path / "ck", {"w": torch.arange(3)}, {"step": 7})
    assert mode(tmp_path / "ck.pt") == 0o640 and mode(tmp_path / "ck.json") == 0o640
    tensors, meta = load_checkpoint(tmp_path / "ck")
    assert tensors["w"].tolist() == [0, 1, 2] and meta == {"step": 7}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.json", "ck.pt"]
