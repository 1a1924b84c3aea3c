"""The ``abshape`` command line: one subcommand per module in this package.

Every command reports bad input (including a path it cannot read or write) as one line on
stderr and exits with status 2, no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from abshape import __version__
from abshape.core import AbshapeError

# Each module defines ``register(subparsers)``, which adds its commands with ``func=`` defaults.
COMMAND_MODULES = (
    "abshape.cli.domains",
    "abshape.cli.train",
    "abshape.cli.analyze",
    "abshape.cli.reproduce",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="abshape",
        description="Reward shaping from a hierarchy of abstract MDPs (Cipollone et al.).",
    )
    parser.add_argument("--version", action="version", version=f"abshape {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except AbshapeError as err:
        print(f"abshape {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a path that cannot be read or written: also bad input
        where = f": {err.filename}" if err.filename else ""
        print(f"abshape {args.command}: error: {err.strerror or err}{where}; check the path "
              "and its permissions", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"abshape {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
