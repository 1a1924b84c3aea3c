"""Shared vocabulary of abshape: error type, array aliases, transition record, atomic writer.

It also holds the paper's title (:data:`PAPER_TITLE`) and the one atomic file writer
(:func:`atomic_path`).

Everything here is dependency-free (numpy only) so that every layer can import it.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any, NamedTuple, TypeVar

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


class AbshapeError(ValueError):
    """Raised for bad input: the message says what is wrong and how to fix it.

    It subclasses ``ValueError`` so that generic callers can catch it as one.
    """


class Transition(NamedTuple):
    """One step of experience, as every learner and loop sees it.

    The reward is always the *raw* reward of the MDP: shaping is applied inside learners (and by
    the :class:`~abshape.shaping.PotentialShaping` wrapper, which keeps the raw reward in ``info``),
    so loops, logs and evaluation always see true rewards.

    Attributes:
        obs: state index (tabular) or observation before the step.
        action: the action taken.
        reward: raw reward r_{t+1}.
        next_obs: state index or observation after the step.
        terminated: the MDP reached a terminal state (goal or dead end): never bootstrap.
        truncated: the episode was cut by a time limit, outside the MDP: bootstrapping is a
            per-learner choice.
    """

    obs: int | np.ndarray
    action: int
    reward: float
    next_obs: int | np.ndarray
    terminated: bool
    truncated: bool


def check_finite(name: str, values: np.ndarray) -> None:
    """Raise :class:`AbshapeError` if ``values`` holds NaN or inf.

    Args:
        name: what the array is, for the message.
        values: the array to check.

    Raises:
        AbshapeError: naming the first bad index and value.

    Example:
        >>> check_finite("potential", np.array([0.0, 1.0]))
        >>> check_finite("potential", np.array([0.0, np.nan]))
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: potential[1] is nan; every entry must be a finite number
    """
    bad = ~np.isfinite(values)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = ", ".join(str(int(i)) for i in idx)
        raise AbshapeError(
            f"{name}[{where}] is {values[tuple(idx)]}; every entry must be a finite number"
        )


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one).

    Example:
        >>> available_cores() >= 1
        True
    """
    import os

    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


TIE_TOL = 1e-9
"""Values closer than this are a tie, wherever ties of computed values (value iteration, greedy
policies of a solved model) are resolved; learnt tables are compared exactly (tolerance 0)."""


def check_seed(seed: Any, name: str = "seed") -> int:
    """``seed`` as a Python int, or a clear error for a negative or non-integer one.

    Raises:
        AbshapeError: ``seed must be a non-negative integer, got -1``.

    Example:
        >>> check_seed(np.int64(3))
        3
        >>> check_seed(-1)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: seed must be a non-negative integer, got -1
    """
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer) or seed < 0:
        raise AbshapeError(f"{name} must be a non-negative integer, got {seed!r}")
    return int(seed)


def seed_words(seed: int, *keys: int, n: int, dtype: Any = np.uint32) -> np.ndarray:
    """The first ``n`` words of ``SeedSequence([seed, *keys])``: the source of derived randomness.

    Without keys this is ``SeedSequence(seed)`` (numpy gives both the same words).

    Raises:
        AbshapeError: for a negative or non-integer seed or key.

    Example:
        >>> seed_words(0, n=2).tolist()
        [2968811710, 3677149159]
    """
    entropy = [check_seed(seed), *(check_seed(k, "a seed key") for k in keys)]
    return np.random.SeedSequence(entropy).generate_state(n, dtype=dtype)


def derive_seed(seed: int, *keys: int, bits: int = 32, word: int = 0) -> int:
    """An independent seed for the sub-stream ``keys`` of run ``seed``; the one seed scheme.

    ``bits=32`` (default) gives word ``word`` of :func:`seed_words` (uint32): the DQN's episode
    and evaluation seeds (``keys`` = (1, episode) or (2, evaluation)) and, without keys and with
    ``word=2``, the generic path's evaluation env seed. ``bits=63`` joins the first two words
    into a 63-bit seed (``w0 << 31 | w1 >> 1``): the seed of a hierarchy's level
    (``keys`` = (level,)). Every seed abshape derives comes from here.

    Raises:
        AbshapeError: for a negative or non-integer seed or key, or unknown ``bits``.

    Example:
        >>> derive_seed(0, 1, 5) == derive_seed(0, 1, 5) != derive_seed(0, 1, 6)
        True
        >>> derive_seed(-1)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: seed must be a non-negative integer, got -1
    """
    if bits == 32:
        return int(seed_words(seed, *keys, n=word + 1)[word])
    if bits == 63 and word == 0:
        w = seed_words(seed, *keys, n=2)
        return int(w[0]) << 31 | int(w[1]) >> 1
    raise AbshapeError(f"derive_seed makes 32-bit or (word 0) 63-bit seeds, not bits={bits!r}")


LOG_REFRESH_S = 30.0
"""Seconds between progress lines when stderr is not a terminal (a log file, a batch job)."""


def progress_bar(total: int, desc: str, unit: str, **kwargs: Any) -> Any:
    """A tqdm bar on stderr: live on a terminal, one line every :data:`LOG_REFRESH_S` in a log.

    tqdm redraws up to ten times a second; written to a file, every redraw is a line, so a
    sweep's log would fill with thousands of them.

    Example:
        >>> with progress_bar(3, "demo", "run", disable=True) as bar:
        ...     bar.update(3)
    """
    import sys

    from tqdm import tqdm

    live = sys.stderr.isatty()
    kwargs.setdefault("mininterval", 0.1 if live else LOG_REFRESH_S)
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=live,
                **kwargs)


PAPER_TITLE = "Exploiting Multiple Levels of Abstractions in Episodic RL via Reward Shaping"
"""The implemented paper's exact title (as printed on the paper); the report quotes it."""

PAPER_AUTHORS = "Cipollone, De Giacomo, Favorito, Iocchi and Patrizi"
"""The paper's authors, in its order."""

TMP_SUFFIX = ".tmp"
"""Suffix of an atomic write's temporary file (its name also starts with ``.``)."""

_TMP_ATTEMPTS = 100


def _create_temporary(final: Path) -> Path:
    """Create an empty, new temporary file next to ``final`` and return its path.

    The file is created by ``os.open(..., O_CREAT | O_EXCL, 0o666)``, so the kernel applies the
    process umask (and any default ACL of the folder) exactly as for a plain ``open(path, "w")``:
    under umask 022 it is ``rw-r--r--``. :func:`tempfile.mkstemp` would make it ``0600``, and
    reading the umask to ``chmod`` afterwards is racy (``os.umask`` sets it to read it, for
    every thread) or Linux-only (``/proc/self/status``); letting the kernel apply it is neither.
    ``O_EXCL`` with a random name gives mkstemp's guarantee that no other file is reused.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(_TMP_ATTEMPTS):
        tmp = final.with_name(f".{final.name}.{os.urandom(6).hex()}{TMP_SUFFIX}")
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name next to {final} after {_TMP_ATTEMPTS} tries")


def _fsync_path(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it over ``path`` atomically.

    The one atomic writer of abshape (run files, summaries, reports, checkpoints). The caller
    writes the temporary file (by its path: ``torch.save``, ``np.savez``, ``open``). On leaving
    the block without an exception the file is flushed to disk, moved over ``path`` with
    :func:`os.replace` (atomic on POSIX) and the folder entry is flushed; on an exception the
    temporary is deleted and ``path`` is untouched. A process killed in between leaves either
    the old file or the new one under ``path``, and at worst a stray ``.NAME.XXXX.tmp``.
    Inside :func:`flushed_in_background` the flush and the move happen on a background thread
    (the same guarantee, without waiting for the disk).

    The file gets the mode a plain ``open`` would give it: ``0o666`` less the umask (so
    collaborators can read results under the usual umask 022); see :func:`_create_temporary`.
    Parent folders are created.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> with atomic_path(d / "sub" / "a.txt") as tmp:
        ...     _ = tmp.write_text("hello")
        >>> (d / "sub" / "a.txt").read_text(), [p.name for p in (d / "sub").iterdir()]
        ('hello', ['a.txt'])
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = _create_temporary(final)
    try:
        yield tmp
    except BaseException:
        _discard(tmp)
        raise
    flusher = None if getattr(_AT_ONCE, "on", False) else _FLUSHER
    if flusher is None:
        _finish(tmp, final)
    else:
        flusher.submit(tmp, final)


def _finish(tmp: Path, final: Path) -> None:
    """The end of an atomic write: flush ``tmp`` to disk, move it over ``final``, flush the folder.

    On an error ``tmp`` is deleted and ``final`` is untouched.
    """
    try:
        _fsync_path(tmp)
        os.replace(tmp, final)
    except BaseException:
        _discard(tmp)
        raise
    # The rename itself is durable only once the directory entry is on disk.
    with contextlib.suppress(OSError):
        _fsync_path(final.parent, directory=True)


def _discard(tmp: Path) -> None:
    """Delete an atomic write's temporary after a failure (it may already be gone)."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


class _Flusher:
    """Finishes atomic writes (:func:`_finish`) on background threads, in order per file."""

    THREADS = 8
    """fsync waits on the disk, not the CPU; the file system's journal commits concurrent
    flushes together."""

    def __init__(self) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.pool = ThreadPoolExecutor(self.THREADS, thread_name_prefix="abshape-flush")
        self.lock = threading.Lock()
        self.last: dict[Path, Any] = {}  # final path -> the future of its latest write
        self.futures: list[Any] = []

    def submit(self, tmp: Path, final: Path) -> None:
        key = final.absolute()
        with self.lock:
            before = self.last.get(key)  # a second write of one file waits for the first
            fut = self.pool.submit(self._after, before, tmp, final)
            self.last[key] = fut
            self.futures.append(fut)

    @staticmethod
    def _after(before: Any, tmp: Path, final: Path) -> None:
        if before is not None:
            with contextlib.suppress(BaseException):
                before.result()
        _finish(tmp, final)

    def wait(self, paths: Iterable[Path]) -> None:
        """Wait for the writes submitted so far to ``paths``; raise the first one's error."""
        with self.lock:
            futures = [f for f in (self.last.get(p.absolute()) for p in paths) if f is not None]
        for fut in futures:
            fut.result()

    def close(self) -> None:
        """Wait for every write; raise the first error."""
        self.pool.shutdown(wait=True)
        for fut in self.futures:
            fut.result()


_FLUSHER: _Flusher | None = None
_CLOSING: list[_Flusher] = []  # blocks that ended, still waiting for their writes
_FLUSHER_LOCK = threading.Lock()
_AT_ONCE = threading.local()  # .on: this thread's writes finish before atomic_path returns


@contextlib.contextmanager
def written_at_once() -> Iterator[None]:
    """Within the block, this thread's atomic writes have their final names on return.

    For a thread that writes files and reads them back at once (a figure's summary, made
    while a sweep's :func:`flushed_in_background` block trains on), whatever other threads do.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> with flushed_in_background(), written_at_once():
        ...     with atomic_file(d / "a.txt") as handle:
        ...         _ = handle.write("a")
        ...     (d / "a.txt").read_text()
        'a'
    """
    before = getattr(_AT_ONCE, "on", False)
    _AT_ONCE.on = True
    try:
        yield
    finally:
        _AT_ONCE.on = before


@contextlib.contextmanager
def flushed_in_background() -> Iterator[None]:
    """Within the block, :func:`atomic_path` finishes its writes on background threads.

    The guarantee is unchanged: a file gets its final name only once its bytes are on disk.
    What changes is who waits: a sweep that writes hundreds of files no longer stalls for each
    ``fsync`` (milliseconds each, tens under I/O load) but runs on while they are flushed
    together. Leaving the block waits for every write, so the files are all in place after it
    (also after an exception or Ctrl-C: a write whose bytes were complete still lands), and
    raises the first write's error. A file written inside the block may not have its final
    name until the block ends: read it after. Blocks nest (the outermost one waits).

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> with flushed_in_background():
        ...     for i in range(3):
        ...         with atomic_file(d / f"{i}.txt") as handle:
        ...             _ = handle.write(str(i))
        >>> sorted(p.read_text() for p in d.iterdir())
        ['0', '1', '2']
    """
    global _FLUSHER
    with _FLUSHER_LOCK:
        outer = _FLUSHER is None
        if outer:
            _FLUSHER = _Flusher()
        flusher = _FLUSHER
    try:
        yield
    finally:
        if outer:
            assert flusher is not None
            with _FLUSHER_LOCK:
                _FLUSHER = None  # writes from now on finish at once; these ones still land
                _CLOSING.append(flusher)
            try:
                flusher.close()
            finally:
                with _FLUSHER_LOCK:
                    _CLOSING.remove(flusher)


def wait_written(paths: Iterable[str | os.PathLike[str]]) -> None:
    """Wait until the atomic writes made so far to ``paths`` have their final names.

    Inside :func:`flushed_in_background` a written file may still be on its way to its name;
    another thread that reads it back (a figure summarised while the sweep trains on) calls
    this first, even while the block ends. Outside the block writes are finished on return.

    Raises:
        OSError: the first of these writes' errors.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> with flushed_in_background():
        ...     with atomic_file(d / "a.txt") as handle:
        ...         _ = handle.write("a")
        ...     wait_written([d / "a.txt"])
        ...     (d / "a.txt").read_text()
        'a'
    """
    with _FLUSHER_LOCK:
        flushers = [f for f in (_FLUSHER, *_CLOSING) if f is not None]
    files = [Path(p) for p in paths]
    for flusher in flushers:
        flusher.wait(files)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """:func:`atomic_path`, opened: yield the temporary file's handle (``mode`` ``"w"``/``"wb"``).

    Text is UTF-8.

    Example:
        >>> import tempfile
        >>> p = Path(tempfile.mkdtemp()) / "b.txt"
        >>> with atomic_file(p) as handle:
        ...     _ = handle.write("é")
        >>> p.read_text(encoding="utf-8")
        'é'
    """
    if mode not in ("w", "wb"):
        raise AbshapeError(f"atomic_file mode is {mode!r}; use 'w' (text) or 'wb' (binary)")
    encoding = None if "b" in mode else "utf-8"
    with atomic_path(path) as tmp, open(tmp, mode, encoding=encoding) as handle:
        yield handle


def check_unregistered(table: Mapping[str, Any], name: str, item: Any, what: str) -> None:
    """Refuse to register ``item`` as ``name`` where another object already holds the name.

    The rule of every registry (learners, env families, domains): the same object again is
    fine, another object under a taken name is an error.

    Raises:
        AbshapeError: ``a {what} named {name!r} is already registered; pick another name``.

    Example:
        >>> check_unregistered({"a": 1}, "b", 2, "learner")
        >>> check_unregistered({"a": 1}, "a", 2, "learner")
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: a learner named 'a' is already registered; pick another name
    """
    if name in table and table[name] is not item:
        raise AbshapeError(f"a {what} named {name!r} is already registered; pick another name")


def did_you_mean(name: str, choices: Any) -> str:
    """A hint for a misspelt name: ``"; did you mean 'x'?"``, or ``""`` without a close match.

    The one helper behind every name lookup's error message (maps, presets, figures, curves).

    Example:
        >>> did_you_mean("rooms8-shapd", ["rooms8-shaped", "rooms8-q"])
        "; did you mean 'rooms8-shaped'?"
        >>> did_you_mean("zzz", ["rooms8-shaped"])
        ''
    """
    import difflib

    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


_Entry = TypeVar("_Entry")


def registered(table: Mapping[str, _Entry], name: object, kind: str) -> _Entry:
    """The entry ``name`` of a registry (learners, domains, ...), or one line naming the known.

    Raises:
        AbshapeError: ``unknown KIND 'NAME'; use one of ...`` (with a close name if there is one).

    Example:
        >>> registered({"rooms8": 8}, "rooms8", "map")
        8
        >>> registered({"rooms8": 8, "rooms4": 4}, "room8", "map")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: unknown map 'room8'; use one of rooms8, rooms4; did you mean...
    """
    try:
        return table[name]  # type: ignore[index]
    except (KeyError, TypeError):
        raise AbshapeError(f"unknown {kind} {name!r}; use one of {', '.join(table)}"
                           f"{did_you_mean(str(name), tuple(table))}") from None


def import_entry_points(group: str) -> None:
    """Import every installed package's entry points of ``group`` (a plug-in registers itself).

    Raises:
        AbshapeError: naming an entry point that fails to import, whatever it raised.
    """
    from importlib.metadata import entry_points

    for ep in entry_points(group=group):
        try:
            ep.load()
        except Exception as err:  # a broken plug-in: name it, whatever it raised
            raise AbshapeError(f"the {group} entry point {ep.name!r} ({ep.value}) "
                               f"failed to import: {err}; fix or uninstall that package") from err


class EntryPoints:
    """An entry-point group of plug-ins, imported once per process (:func:`import_entry_points`).

    Attributes:
        group: the entry-point group (``abshape.domains``, ``abshape.experiments``).
        loaded: whether :meth:`load` has run in this process.
    """

    def __init__(self, group: str) -> None:
        self.group = group
        self.loaded = False

    def load(self) -> None:
        """Import the group's entry points, the first time only."""
        if not self.loaded:
            self.loaded = True
            import_entry_points(self.group)


def lazy_exports(package: str, modules: dict[str, tuple[str, ...]]) -> Any:
    """A module ``__getattr__`` that imports a public name from its module on first use.

    A package's ``__init__`` re-exports its public names through it, so that importing one of
    its light submodules (``abshape.envs.maps``) does not import the heavy ones (numba, scipy,
    Gymnasium) behind the others; type checkers see the same names in an ``if TYPE_CHECKING:``
    block.

    Args:
        package: the package's ``__name__``, for the error message.
        modules: module path -> the public names it defines.

    Example:
        >>> getattr_ = lazy_exports("pkg", {"math": ("sqrt",)})
        >>> getattr_("sqrt")(4.0)
        2.0
        >>> getattr_("cbrt")
        Traceback (most recent call last):
        AttributeError: module 'pkg' has no attribute 'cbrt'
    """
    import importlib

    table = {name: module for module, names in modules.items() for name in names}

    def lazy_getattr(name: str) -> Any:
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module), name)

    return lazy_getattr
