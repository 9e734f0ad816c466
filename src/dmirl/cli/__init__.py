"""The ``dmirl`` command line: a door onto the library floors.

Each command group lives in its own module exporting ``register(subparsers)``,
which adds its parsers and sets ``func`` (a callable taking the parsed
arguments and returning an exit code). No algorithm lives here.

Exit codes: 0 success; 2 the user's input is wrong (one line naming the file
or option and the problem); 1 an internal error, a bug, shown with its
traceback so that it is never mistaken for a user's mistake; 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
import warnings

__all__ = ["UsageError", "main", "build_parser"]

# Modules whose ``register`` adds command groups, in help order.
_COMMAND_MODULES = ("core", "terrain", "reproduce", "hardness", "judge", "compare", "bench")


class UsageError(Exception):
    """A problem with the user's input files or options (printed, exit code 2)."""


#: What the user's input can cause: the command modules' own checks
#: (:class:`UsageError`), the library's validation at its public boundary
#: (``ValueError``, and its subclasses such as ``dmirl.io.FormatError``) and
#: the user's files (``OSError``: missing, a directory, unreadable, a full disk).
#: Anything else (``TypeError``, ``KeyError``, ...) is a bug in dmirl.
_INPUT_ERRORS = (UsageError, ValueError, OSError)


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


def _option_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """``dest -> --option`` for every optional argument of a parser and its subparsers."""
    names: dict[str, str] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                for dest, opt in _option_names(sub).items():
                    names.setdefault(dest, opt)
        elif action.option_strings and action.dest not in ("help", "version"):
            long = [o for o in action.option_strings if o.startswith("--")]
            names.setdefault(action.dest, (long or action.option_strings)[0])
    return names


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _message(exc: BaseException, options: dict[str, str]) -> str:
    """The one-line message of ``exc``, with a leading library argument name (``n_vars:``)
    replaced by the option the user typed (``--n-vars:``)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror[:1].lower()}{exc.strerror[1:]}"
    else:
        text = _one_line(exc)
    head, sep, rest = text.partition(": ")
    # a file's own errors ("FILE: ...") are never rewritten, only library argument names
    if sep and head in options and not isinstance(exc, OSError) \
            and type(exc).__name__ != "FormatError":
        text = f"{options[head]}: {rest}"
    return text


def _warning_printer(command: str):
    def show(message, category, filename, lineno, file=None, line=None):
        stream = sys.stderr if file is None else file
        try:
            stream.write(f"dmirl {command}: warning: {_one_line(message)}\n")
        except (OSError, ValueError):  # stderr closed: nothing to tell
            pass
    return show


def main(argv=None) -> int:
    """Run ``dmirl`` on ``argv`` (default ``sys.argv[1:]``); return the exit code (module docs)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 1
    command = " ".join(x for x in (args.command, getattr(args, f"{args.command}_command",
                                                          None)) if x)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            # one line per warning, never the source line warnings would print
            warnings.showwarning = _warning_printer(command)
            return int(args.func(args) or 0)
    except _INPUT_ERRORS as exc:
        print(f"dmirl {command}: error: {_message(exc, _option_names(parser))}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"dmirl {command}: interrupted", file=sys.stderr)
        return 130
    except Exception:
        traceback.print_exc(file=sys.stderr)
        print(f"dmirl {command}: internal error: a bug in dmirl, not in the input; "
              "the traceback above shows where", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
