"""The ``abshape`` command line: one subcommand per module in this package.

Every command reports bad input (including a path it cannot read or write, and a command line
argparse refuses) as one line on stderr and exits with status 2, no traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import TextIO

from abshape import __version__
from abshape.cli.common import Parser, UsageError
from abshape.core import AbshapeError

# Each module defines ``register(subparsers)``, which adds its commands with ``func=`` defaults.
COMMAND_MODULES = (
    "abshape.cli.domains",
    "abshape.cli.train",
    "abshape.cli.analyze",
    "abshape.cli.reproduce",
    "abshape.cli.abstract",
    "abshape.cli.config",
    "abshape.cli.env",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = Parser(
        prog="abshape",
        description="Reward shaping from a hierarchy of abstract MDPs (Cipollone et al.).",
    )
    parser.add_argument("--version", action="version", version=f"abshape {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _one_line_warning(command: str) -> Callable[..., None]:
    """A :func:`warnings.showwarning` that prints ``abshape CMD: warning: MESSAGE`` on stderr."""

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: TextIO | None = None, line: str | None = None) -> None:
        print(f"abshape {command}: warning: {message}", file=file or sys.stderr)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as err:
        print(err, file=sys.stderr)
        return 2
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(args.command)
            status = args.func(args)
    except AbshapeError as err:
        print(f"abshape {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (abshape config show fig3b | head): not bad input
        with contextlib.suppress(OSError, ValueError):  # so that the exit's flush cannot fail
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as err:  # a path that cannot be read or written: also bad input
        where = f": {err.filename}" if err.filename else ""
        print(f"abshape {args.command}: error: {err.strerror or err}{where}; check the path "
              "and its permissions", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"abshape {args.command}: interrupted", file=sys.stderr)
        return 130
    if argv is None:
        _before_exit()
    return int(status or 0)


def _before_exit() -> None:
    """The command line's process ends next: spare it the last garbage collection.

    At exit Python collects every object still alive, numba's typing tables and a sweep's
    results among them: 0.4-0.5 s after ``abshape reproduce all``, a tenth of the command.
    ``gc.freeze()`` moves them out of the collector's reach; everything abshape writes is
    already closed, and ``atexit`` handlers and ``weakref.finalize`` callbacks still run. Only
    :func:`main` called without ``argv`` (the ``abshape`` program, ``python -m abshape.cli``)
    does this, not a caller that passes its own arguments.
    """
    import gc

    gc.freeze()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
