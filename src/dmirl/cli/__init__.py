"""The ``dmirl`` command line: a door onto the library floors.

Each command group lives in its own module exporting ``register(subparsers)``,
which adds its parsers and sets ``func`` (a callable taking the parsed
arguments and returning an exit code). No algorithm lives here.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

__all__ = ["main", "build_parser"]

# Modules whose ``register`` adds command groups, in help order.
_COMMAND_MODULES = ("core", "terrain", "reproduce", "hardness", "compare")


class UsageError(Exception):
    """A problem with the user's input files or options (printed, exit code 2)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dmirl",
        description="Distance Minimization IRL: learn a state reward and a policy "
                    "from scored trajectories.",
    )
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"dmirl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue  # that command group is not part of this build
            raise
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 1
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return int(args.func(args) or 0)
    except (UsageError, ValueError, TypeError, FileNotFoundError) as exc:
        print(f"dmirl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
