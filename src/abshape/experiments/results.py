"""Results on disk: one NPZ file per run, every write atomic.

A file is written to a temporary name in the same directory, flushed to disk, then moved over
its final name with :func:`os.replace` (atomic on POSIX), by :func:`abshape.core.atomic_path`. A
sweep killed at any moment (Ctrl-C, SIGKILL, power loss after the flush) thus leaves either no
file or a complete one under the final name; stray temporaries start with ``.`` and end with
``.tmp`` and are never read as runs. Files get the mode a plain ``open`` gives (0o666 less the
umask: ``rw-r--r--`` under umask 022), so collaborators can read them.

Everything a user loads is plain data: NPZ read with ``allow_pickle=False``, JSON, text. Run
metadata that is not an array (the experiment's config hash, the figure, the curve) travels as a
JSON string in a 0-d unicode array named :data:`META_KEY`.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import zipfile
from collections import OrderedDict
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from abshape.core import TMP_SUFFIX, AbshapeError, atomic_file, atomic_path

if TYPE_CHECKING:
    from abshape.agents.results import RunResult

META_KEY = "experiment_meta"
"""Name of the array that holds an experiment's metadata (JSON) inside a run file."""


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically, creating parent directories.

    Example:
        >>> import tempfile, pathlib
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> atomic_write_text(d / "a" / "note.txt", "hello")
        >>> (d / "a" / "note.txt").read_text(), sorted(p.name for p in (d / "a").iterdir())
        ('hello', ['note.txt'])
    """
    with atomic_file(path, "w") as handle:
        handle.write(text)


def atomic_write_json(path: str | os.PathLike[str], obj: Any, keep_if_same: bool = False,
                      ) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically.

    NaN and infinities are refused (they are not JSON); use ``None`` for "missing". With
    ``keep_if_same``, a file that already holds exactly this text is left alone (its
    modification time too, which :mod:`abshape.experiments.freshness` reads).

    Example:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "s.json"
        >>> atomic_write_json(p, {"runs": 2, "episodes_to_optimum": [3, None]})
        >>> json.loads(p.read_text())["episodes_to_optimum"]
        [3, None]
    """
    try:
        text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False, default=_json_default)
    except ValueError as err:
        raise AbshapeError(
            f"cannot write {os.fspath(path)}: {err}; replace NaN/inf by None before saving"
        ) from err
    if keep_if_same:
        with contextlib.suppress(OSError, UnicodeDecodeError):
            if Path(path).read_text(encoding="utf-8") == text + "\n":
                return
    atomic_write_text(path, text + "\n")


def _json_default(value: Any) -> Any:
    """Numpy scalars and arrays as plain JSON values."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def save_arrays(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray]) -> None:
    """Write a dict of arrays as an uncompressed NPZ file, atomically.

    Object arrays are refused: every array must load with ``allow_pickle=False``.

    Example:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "x.npz"
        >>> save_arrays(p, {"a": np.arange(3)})
        >>> load_arrays(p)["a"].tolist()
        [0, 1, 2]
    """
    clean: dict[str, np.ndarray] = {}
    for key, value in arrays.items():
        arr = np.asarray(value)
        if arr.dtype == object:
            raise AbshapeError(
                f"array {key!r} has dtype object, which needs pickle to load; store numbers, "
                "booleans or strings (JSON text for structured metadata)"
            )
        clean[key] = arr
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, **clean)  # type: ignore[arg-type]
        _RECENT.remember(Path(path), os.stat(tmp), clean)


class _Recent:
    """The arrays of the NPZ files this process wrote last, for :func:`load_arrays` to reuse.

    A sweep writes its run files and then summarises them: reading 220 files back costs about
    0.3 CPU-seconds, all of it parsing what is already in memory. An entry is used only while
    the file on disk is the one written (the same inode, size and modification time, which a
    rename keeps), so a file changed or replaced since is read from disk. The arrays are
    read-only copies; at most :data:`MAX_BYTES` are kept, the oldest dropped first.
    """

    MAX_BYTES = 256 * 2**20

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.entries: OrderedDict[Path, tuple[tuple[int, ...], dict[str, np.ndarray], int]] = (
            OrderedDict())
        self.bytes = 0

    @staticmethod
    def _identity(st: os.stat_result) -> tuple[int, ...]:
        return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)

    def remember(self, path: Path, st: os.stat_result, arrays: Mapping[str, np.ndarray]) -> None:
        kept = {}
        for k, a in arrays.items():
            kept[k] = np.array(a, copy=True)
            kept[k].setflags(write=False)
        size = sum(a.nbytes for a in kept.values())
        key = path.absolute()
        with self.lock:
            self._drop(key)
            if size > self.MAX_BYTES:
                return
            self.entries[key] = (self._identity(st), kept, size)
            self.bytes += size
            while self.bytes > self.MAX_BYTES:
                self._drop(next(iter(self.entries)))

    def _drop(self, key: Path) -> None:
        old = self.entries.pop(key, None)
        if old is not None:
            self.bytes -= old[2]

    def get(self, path: Path) -> dict[str, np.ndarray] | None:
        key = path.absolute()
        with self.lock:
            hit = self.entries.get(key)
        if hit is None:
            return None
        try:
            same = self._identity(os.stat(key)) == hit[0]
        except OSError:
            same = False
        return dict(hit[1]) if same else None


_RECENT = _Recent()


@contextlib.contextmanager
def _open_npz(path: str | os.PathLike[str]) -> Iterator[Any]:
    """``np.load(path, allow_pickle=False)``, its failures as one clear AbshapeError."""
    try:
        with np.load(path, allow_pickle=False) as data:
            yield data
    except FileNotFoundError as err:
        raise AbshapeError(f"no run file at {os.fspath(path)}") from err
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise AbshapeError(
            f"{os.fspath(path)} is not a readable NPZ run file ({err}); delete it to retrain"
        ) from err


def load_arrays(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read every array of an NPZ file (``allow_pickle=False``).

    A file this process wrote with :func:`save_arrays` and that is unchanged on disk is not
    parsed again: its arrays come back from memory, read-only (:class:`_Recent`).

    Raises:
        AbshapeError: if the file is missing or is not a readable NPZ file.
    """
    recent = _RECENT.get(Path(path))
    if recent is not None:
        return recent
    with _open_npz(path) as data:
        return {key: data[key] for key in data.files}


def save_run(path: str | os.PathLike[str], run: Any, meta: Mapping[str, Any] | None = None) -> None:
    """Save one run atomically as NPZ: ``run.to_arrays()`` plus optional JSON metadata.

    Args:
        path: the file to write (parents are created).
        run: a :class:`~abshape.agents.results.RunResult`, anything with ``to_arrays()``, or a
            mapping of arrays.
        meta: JSON-serialisable metadata (config hash, figure, curve), read back by
            :func:`load_run_meta`.
    """
    arrays = dict(run.to_arrays()) if hasattr(run, "to_arrays") else dict(run)
    if META_KEY in arrays:
        raise AbshapeError(f"the run already holds an array named {META_KEY!r}; rename it")
    if meta is not None:
        arrays[META_KEY] = np.array(json.dumps(dict(meta), sort_keys=True, default=_json_default))
    save_arrays(path, arrays)


def load_run(path: str | os.PathLike[str]) -> RunResult:
    """Load a run saved by :func:`save_run` as a :class:`~abshape.agents.results.RunResult`."""
    from abshape.agents.results import RunResult

    arrays = load_arrays(path)
    arrays.pop(META_KEY, None)
    return RunResult.from_arrays(arrays)


def load_run_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The metadata dict stored by :func:`save_run` (empty if none was given)."""
    with _open_npz(path) as data:
        if META_KEY not in data.files:
            return {}
        text = str(data[META_KEY][()])
    return meta_from_arrays(text, path)


def meta_from_arrays(arrays_or_text: Mapping[str, np.ndarray] | str,
                     path: str | os.PathLike[str] = "run file") -> dict[str, Any]:
    """The metadata dict of a run's arrays (as loaded by :func:`load_arrays`), or of its text."""
    if isinstance(arrays_or_text, str):
        text = arrays_or_text
    else:
        if META_KEY not in arrays_or_text:
            return {}
        text = str(arrays_or_text[META_KEY][()])
    meta = json.loads(text)
    if not isinstance(meta, dict):
        raise AbshapeError(f"{os.fspath(path)}: {META_KEY} is not a JSON object")
    return meta


def is_temporary(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a leftover temporary of an interrupted atomic write."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(TMP_SUFFIX)


def remove_temporaries(directory: str | os.PathLike[str]) -> int:
    """Delete leftover temporaries under ``directory`` (recursively); returns how many."""
    root = Path(directory)
    if not root.exists():
        return 0
    count = 0
    for p in root.rglob(f".*{TMP_SUFFIX}"):
        if p.is_file():
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
                count += 1
    return count
