"""What the commands share: one-line usage errors, integer flags, output paths checked up front.

Every command validates its output paths with :func:`check_output_dir` or
:func:`check_output_file` before any work, so that a bad ``--out`` fails in a second, not after
the training.
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from abshape.core import AbshapeError


class UsageError(Exception):
    """A command line that argparse refused; :func:`abshape.cli.main` prints it as one line."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and ``--help`` pointer), not a usage dump.

    The subcommands' parsers are of this class too (argparse makes them with the class of the
    parser that owns them).
    """

    def error(self, message: str) -> NoReturn:
        """Raise :class:`UsageError` with ``PROG: error: MESSAGE (see PROG --help)``."""
        # The types below name their flag; drop argparse's "argument --x: " in front of it.
        message = re.sub(r"^argument (\S+): \1 ", r"\1 ", message)
        raise UsageError(f"{self.prog}: error: {message} (see '{self.prog} --help')")


def add_command(subparsers: Any, name: str, run: Callable[[argparse.Namespace], int] | None,
                help: str, description: str | None = None) -> argparse.ArgumentParser:
    """Add the command (or subcommand) ``name`` to ``subparsers``; its arguments come next.

    Args:
        subparsers: what ``add_subparsers`` returned (of ``abshape``, or of a command).
        name: the command's name.
        run: what runs it, ``run(args) -> exit status`` (None: a command of subcommands,
            each with its own).
        help: its line in the parent's list of commands.
        description: the text atop its ``--help`` (None: none).

    Returns:
        Its parser.
    """
    p: argparse.ArgumentParser = subparsers.add_parser(name, help=help, description=description)
    if run is not None:
        p.set_defaults(func=run)
    return p


def _power_text(n: int) -> str:
    """``10**k`` for a power of ten, else the number."""
    k = len(str(n)) - 1
    return f"10**{k}" if n == 10 ** k and k > 3 else str(n)


def int_at_least(lo: int, flag: str, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for an integer flag ``>= lo``, naming ``flag`` in its error.

    Example:
        >>> seeds = int_at_least(1, "--seeds")
        >>> seeds("3")
        3
        >>> seeds("0")
        Traceback (most recent call last):
        ...
        argparse.ArgumentTypeError: --seeds is 0; give an integer >= 1
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{flag} is {text!r}; give an integer >= {lo}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{flag} is {value}; give an integer >= {lo}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(
                f"{flag} is {value}; give an integer in [{lo}, {_power_text(hi)}] (the "
                "kernels count steps in 64-bit integers)")
        return value

    parse.__name__ = f"integer >= {lo}"
    return parse


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def add_abstract_solver_flag(p: argparse.ArgumentParser) -> None:
    """``--abstract-solver auto|learn|exact`` (``abshape train`` and ``abshape env``)."""
    p.add_argument("--abstract-solver", choices=("auto", "learn", "exact"), default="auto",
                   help="how the abstract levels' values are obtained. Every abstract level "
                        "is checked against its exact model after it trains (learnt vs exact "
                        "V(start), its greedy policy's exact success). auto (default): a level "
                        "that did not learn is retrained with 4x, then 16x the steps, then "
                        "replaced by its exact values, with a warning; learn: the paper's "
                        "method, the check only reported (and a warning with the fix); exact: "
                        "value iteration, no training")


def add_workers_flag(p: argparse.ArgumentParser) -> None:
    """``--workers K``: the threads of a training command (default: all cores)."""
    p.add_argument("--workers", type=int_at_least(1, "--workers"), default=None,
                   help="threads (default: all cores)")


def add_biased_model_flags(p: argparse.ArgumentParser, abstract_what: str,
                           limit_type: Callable[[str], int], limit_help: str,
                           no_limit_help: str) -> None:
    """The flags of the analysed models shared by ``abstract`` and ``analyze``.

    ``--abstract-gamma`` and ``--abstract-fail-prob`` (0.9 and 0.1, of ``abstract_what``) and
    the exclusive ``--time-limit T`` / ``--no-time-limit`` of the biased MDP.
    """
    p.add_argument("--abstract-gamma", type=float, default=0.9,
                   help=f"discount of {abstract_what} (default 0.9)")
    p.add_argument("--abstract-fail-prob", type=float, default=0.1,
                   help=f"failure probability of {abstract_what} (default 0.1)")
    limit = p.add_mutually_exclusive_group()
    limit.add_argument("--time-limit", type=limit_type, default=None, help=limit_help)
    limit.add_argument("--no-time-limit", action="store_true", help=no_limit_help)


def check_output_dir(path: str | os.PathLike[str], flag: str = "--out") -> None:
    """Refuse an output folder that cannot be written or created, before any work.

    The folder itself is not created (the command does that when it writes).

    Raises:
        AbshapeError: if ``path`` is a file, or a folder that is not writable, or cannot be made
            because its nearest existing parent is a file or is not writable.

    Example:
        >>> check_output_dir("/dev/null/x")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: --out '/dev/null/x': ...: /dev/null is not a folder...
    """
    problem = _output_dir_problem(Path(path))
    if problem is not None:
        raise AbshapeError(f"{flag} {os.fspath(path)!r}{problem}")


def _output_dir_problem(p: Path) -> str | None:
    """Why the folder ``p`` cannot be written or created (the message's tail), or None."""
    writable = os.W_OK | os.X_OK
    if p.exists():
        if not p.is_dir():
            return " is a file, not a folder; check the path or choose another"
        if not os.access(p, writable):
            return ": the folder is not writable; check the path and its permissions"
        return None
    base = _nearest_existing(p)
    if not base.is_dir():
        return f": cannot create this folder: {base} is not a folder; check the path"
    if not os.access(base, writable):
        return (f": cannot create this folder: {base} is not writable; check the path and its "
                "permissions")
    return None


def check_output_file(path: str | os.PathLike[str], flag: str, what: str = "file") -> None:
    """Refuse an output file that cannot be written, before any work.

    Its folder must exist (files are written where they are asked for; folders are not made).

    Raises:
        AbshapeError: ``cannot write WHAT PATH (FLAG): ...`` for a path that is a folder, a
            missing folder, or one that is not writable.
    """
    p = Path(path)
    head = f"cannot write {what} {os.fspath(path)!r} ({flag})"
    if p.is_dir():
        raise AbshapeError(f"{head}: it is a folder; give a file name")
    parent = p.absolute().parent
    if not parent.is_dir():
        reason = "is not a folder" if parent.exists() else "does not exist"
        raise AbshapeError(f"{head}: {parent} {reason}; create the folder or choose another "
                           "path")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise AbshapeError(f"{head}: not writable; check the path and its permissions")


_MAP_HEADER = re.compile(r"\s*(start|goal|time_limit)\s*:", re.IGNORECASE)


def looks_like_map_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a file whose first meaningful line is a map header (``start:``...).

    ``%`` comment lines and blank lines are skipped; JSON never starts with such a line.
    """
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            head = fh.read(65536)
    except OSError:
        return False
    for line in head.splitlines():
        if not line.strip() or line.lstrip().startswith("%"):
            continue
        return bool(_MAP_HEADER.match(line))
    return False
