"""A content-addressed cache of drawn figures: the same inputs give the same image files.

A figure's PNG and SVG are a function of its inputs alone (:func:`abshape.experiments.plots.
save_figure` writes no date and fixed SVG ids). So the files drawn once can be copied instead
of drawn again wherever the inputs come back: a ``reproduce all`` into a fresh folder (training
is seeded, so its summaries are the ones of the last run) or after deleting a results folder.
Drawing a figure costs about 0.45 s of CPU; copying its two files, a millisecond.

The key (:func:`plot_key`) is the SHA-256 of everything the bytes depend on: the figure's kind,
its experiment config and summary, the formats, abshape's version and the digest of its code
and of the numeric libraries' versions matplotlib's included
(:func:`abshape.experiments.freshness.code_digest`), and the text of any ``matplotlibrc`` that
matplotlib would read. An entry is the files ``KEY.png`` and ``KEY.svg`` in the cache folder,
each written atomically; an entry missing a format is a miss (and is drawn again).

Where (:func:`cache_dir`): ``$ABSHAPE_PLOT_CACHE`` if it names a folder, else
``$XDG_CACHE_HOME/abshape/plots`` (by default ``~/.cache/abshape/plots``).
``ABSHAPE_PLOT_CACHE=off`` (or ``0``, ``no``, ``false``) turns the cache off: every figure is
drawn. The folder keeps the :data:`MAX_ENTRIES` figures used last and may be deleted at any
time.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from abshape.core import atomic_path

ENV = "ABSHAPE_PLOT_CACHE"
"""The environment variable: a cache folder, or ``off`` for no cache."""

OFF = frozenset({"off", "0", "no", "false"})
"""Values of :data:`ENV` (any case) that turn the cache off."""

MAX_ENTRIES = 200
"""Figures the cache keeps (those used last); ``reproduce all`` draws 15."""

VERSION = 2
"""The layout of the cache's keys; a new one never reads an old entry (2: the summary by its
digest, :func:`summary_digest`)."""


def cache_dir(environ: Mapping[str, str] | None = None) -> Path | None:
    """The cache folder, or None where :data:`ENV` turns the cache off.

    Example:
        >>> cache_dir({"ABSHAPE_PLOT_CACHE": "off"}) is None
        True
        >>> cache_dir({"XDG_CACHE_HOME": "/c"}).as_posix()
        '/c/abshape/plots'
        >>> cache_dir({"ABSHAPE_PLOT_CACHE": "/tmp/p", "XDG_CACHE_HOME": "/c"}).as_posix()
        '/tmp/p'
    """
    env = os.environ if environ is None else environ
    chosen = env.get(ENV, "").strip()
    if chosen.lower() in OFF:
        return None
    if chosen:
        return Path(chosen).expanduser()
    base = env.get("XDG_CACHE_HOME", "").strip()
    return (Path(base) if base else Path.home() / ".cache") / "abshape" / "plots"


def _rc_files() -> list[str]:
    """The text of each ``matplotlibrc`` matplotlib may read (where it looks, in its order)."""
    candidates = [Path.cwd() / "matplotlibrc"]
    rc = os.environ.get("MATPLOTLIBRC")
    if rc:
        candidates += [Path(rc), Path(rc) / "matplotlibrc"]
    config = os.environ.get("MPLCONFIGDIR") or os.path.join(
        os.environ.get("XDG_CONFIG_HOME") or os.path.join(Path.home(), ".config"), "matplotlib")
    candidates.append(Path(config) / "matplotlibrc")
    texts = []
    for path in candidates:
        with contextlib.suppress(OSError, UnicodeDecodeError):
            if path.is_file():
                texts.append(f"{path}\0{path.read_text(encoding='utf-8')}")
    return texts


def plot_key(kind: str, config: Mapping[str, Any], summary: Mapping[str, Any],
             formats: Sequence[str], digest: str | None = None) -> str:
    """The cache key of one figure: SHA-256 (hex) of its inputs, code and versions.

    ``digest``: :func:`summary_digest` of ``summary``, where the caller has it (the
    figures of one experiment share their summary: it is serialised once for all of them).

    Example:
        >>> a = plot_key("steps", {"name": "f"}, {"c": {"runs": 2}}, ("png", "svg"))
        >>> b = plot_key("steps", {"name": "f"}, {"c": {"runs": 3}}, ("png", "svg"))
        >>> len(a), a == plot_key("steps", {"name": "f"}, {"c": {"runs": 2}}, ["png", "svg"])
        (64, True)
        >>> a == b, a == plot_key("episodes", {"name": "f"}, {"c": {"runs": 2}}, ("png", "svg"))
        (False, False)
        >>> a == plot_key("steps", {"name": "f"}, {}, ("png", "svg"),
        ...               summary_digest({"c": {"runs": 2}}))
        True
    """
    from abshape import __version__
    from abshape.experiments.freshness import code_digest

    if digest is None:
        digest = summary_digest(summary)
    text = json.dumps([VERSION, __version__, code_digest(), _rc_files(), kind, config, digest,
                       list(formats)], sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def summary_digest(summary: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of a figure's summary, as :func:`plot_key` reads it."""
    text = json.dumps(summary, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def fetch(root: Path, key: str, stem: Path, formats: Sequence[str]) -> list[Path] | None:
    """Copy the cached files of ``key`` to ``stem.EXT`` for each format; None on a miss.

    Every format must be cached, else nothing is written. Each file is written atomically, with
    the mode a plain ``open`` gives, and its cache entry marked as just used.
    """
    try:
        blobs = [(root / f"{key}.{ext}").read_bytes() for ext in formats]
    except OSError:
        return None
    paths = []
    for ext, blob in zip(formats, blobs, strict=True):
        path = stem.with_suffix(f".{ext}")
        with atomic_path(path) as tmp:
            tmp.write_bytes(blob)
        paths.append(path)
        with contextlib.suppress(OSError):
            os.utime(root / f"{key}.{ext}")
    return paths


def store(root: Path, key: str, files: Sequence[Path]) -> None:
    """Keep a copy of ``files`` (one per format, as drawn) under ``key``; drop the oldest entries.

    A cache that cannot be written (a read-only home, a full disk) is skipped silently: the
    figures are written all the same.
    """
    try:
        for path in files:
            with atomic_path(root / f"{key}{path.suffix}") as tmp:
                tmp.write_bytes(path.read_bytes())
        _prune(root)
    except OSError:
        return


def _prune(root: Path, keep: int = MAX_ENTRIES) -> None:
    """Delete all but the ``keep`` entries used last (by modification time)."""
    used: dict[str, float] = {}
    for path in root.iterdir():
        if path.name.startswith("."):
            continue  # a temporary of a writer at work
        key = path.name.split(".")[0]
        with contextlib.suppress(OSError):
            used[key] = max(used.get(key, 0.0), path.stat().st_mtime)
    for key in sorted(used, key=used.__getitem__)[:max(0, len(used) - keep)]:
        for path in root.glob(f"{key}.*"):
            with contextlib.suppress(OSError):
                path.unlink()
