"""What ``reproduce`` need not redo: a figure's summary and plots whose inputs have not changed.

A warm ``abshape reproduce all`` finds all 220 runs on disk. Before this module it read every
run file again, recomputed every summary and redrew 15 figures (two formats each): most of its
time. Now each figure's folder keeps ``.inputs.json``, a record of what its outputs were made
from:

- ``summary``: a digest of the code, the config and every run file's identity (its task key
  and the file's size and modification time in nanoseconds, what ``make`` and ``rsync``
  compare: a run file is only ever written whole, by an atomic rename, so a rewritten file has
  a new time; a copy that keeps times, ``cp -a`` or ``rsync -a``, stays up to date), and the
  identity of ``summary.json`` and ``analysis.json`` as written;
- ``plots``: a digest of the code, the config and ``summary.json``'s text, and the identity of
  every image file as written.

A stage is redone unless its digest matches and each of its output files is still the one it
wrote (deleted, edited or replaced outputs are rebuilt). The code's digest covers every
``.py`` file of the installed ``abshape`` package and the versions of numpy, scipy and
matplotlib, so a new version of either never reuses an old result. The record is a plain JSON
file: delete it to force a full rebuild.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Iterable, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from abshape.experiments.results import atomic_write_json

RECORD = ".inputs.json"
"""The record's file name in a figure's folder."""


@functools.cache
def code_digest() -> str:
    """SHA-256 of every ``.py`` file of the abshape package and of the numeric libraries' versions.

    Example:
        >>> len(code_digest()), code_digest() == code_digest()
        (64, True)
    """
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    for dist in ("numpy", "scipy", "matplotlib"):
        try:
            h.update(f"{dist}={metadata.version(dist)}\0".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist}=none\0".encode())
    return h.hexdigest()


def file_identity(path: str | os.PathLike[str]) -> list[int] | None:
    """``[size, mtime_ns]`` of a file, or None if there is none."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return [st.st_size, st.st_mtime_ns]


def digest(*parts: Any) -> str:
    """SHA-256 of the canonical JSON of ``parts`` (the code's digest included)."""
    text = json.dumps([code_digest(), *parts], sort_keys=True, separators=(",", ":"),
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _read(fig_dir: Path) -> dict[str, Any]:
    try:
        record = json.loads((fig_dir / RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def is_fresh(fig_dir: Path, stage: str, inputs: str) -> bool:
    """Whether ``stage``'s outputs in ``fig_dir`` were made from ``inputs`` and are untouched."""
    entry = _read(fig_dir).get(stage)
    if not isinstance(entry, dict) or entry.get("inputs") != inputs:
        return False
    outputs = entry.get("outputs")
    return isinstance(outputs, dict) and bool(outputs) and all(
        file_identity(fig_dir / name) == ident for name, ident in outputs.items())


def stage_outputs(fig_dir: Path, stage: str) -> list[str]:
    """The output files (relative to ``fig_dir``) the record lists for ``stage``."""
    entry = _read(fig_dir).get(stage)
    return list(entry.get("outputs", {})) if isinstance(entry, dict) else []


def record(fig_dir: Path, stage: str, inputs: str, outputs: Iterable[str | Path]) -> None:
    """Note that ``stage``'s ``outputs`` (files in ``fig_dir``) were just made from ``inputs``."""
    rec = _read(fig_dir)
    rec[stage] = {"inputs": inputs, "outputs": {
        Path(o).name: file_identity(fig_dir / Path(o).name) for o in outputs}}
    atomic_write_json(fig_dir / RECORD, rec)


def run_files_identity(fig_dir: Path, runs: Mapping[str, str]) -> list[Any]:
    """``[relpath, key, file identity]`` of each run file (``relpath -> key``), sorted."""
    return [[rel, key, file_identity(fig_dir / rel)] for rel, key in sorted(runs.items())]
