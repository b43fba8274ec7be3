"""The ``fmcw`` command.

Thin: every subcommand lives in its own module with ``register(subparsers)``
that adds its parser and sets ``func`` to a handler ``handler(args) -> int``;
the one table of them is :data:`fmcw.cli.commands.COMMANDS`. A handler parses
its arguments, calls a library function and prints. Modules that need torch
or pyserial import them inside the handler, so that ``fmcw config show``
never pays for them.

Exit status: 0 when the command did what was asked; 2 with one line
``fmcw: error: ...`` for wrong input (every :class:`~fmcw.errors.FmcwError`,
and the I/O and decoding failures of the standard library: a missing file, a
full device, a corrupt archive, a truncated file, text that is not in the
expected encoding); 130 on Ctrl-C; 1 with a one-line summary for anything
else (a bug: ``-v`` shows the traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
import warnings
import zipfile
import zlib

from ..errors import FmcwError
from ..limits import use_limits
from .options import compile_notice, limits_from_args

__all__ = ["main", "build_parser", "iter_commands"]


def build_parser() -> argparse.ArgumentParser:
    """The ``fmcw`` parser with every command of :data:`fmcw.cli.commands.COMMANDS`."""
    from .commands import COMMANDS  # here, not at the top: command modules import fmcw.cli.options

    parser = argparse.ArgumentParser(
        prog="fmcw",
        description="mmWave FMCW radar toolkit: chirp profiles, captures, simulation, "
        "point clouds, pose estimation, hardware and benchmarks.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for parent, register in COMMANDS:
        register(_subcommands(sub, parent))
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="on an error, also print the traceback")
    for _path, leaf in iter_commands(parser):
        if "-v" not in leaf._option_string_actions:  # `fmcw process X -v` works as `fmcw -v process X`
            leaf.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                              help="on an error, also print the traceback")
    return parser


def _subcommands(top, path):
    """The subparsers action of the command ``path`` (a tuple of names) below the top-level action ``top``."""
    action = top
    for depth, name in enumerate(path):
        if name not in action.choices:
            raise RuntimeError(f"fmcw.cli.commands: 'fmcw {' '.join(path[:depth + 1])}' is not registered before "
                               f"the commands added under 'fmcw {' '.join(path)}'")
        subs = [a for a in action.choices[name]._actions if isinstance(a, argparse._SubParsersAction)]
        if len(subs) != 1:
            raise RuntimeError(f"fmcw.cli.commands: 'fmcw {' '.join(path[:depth + 1])}' has no subcommands to add to")
        action = subs[0]
    return action


def iter_commands(parser, path=()):
    """Yield ``(names, parser)`` of every leaf command under ``parser`` (``("capture", "export")``)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for action in subs:
        for name, child in action.choices.items():
            yield from iter_commands(child, path + (name,))


#: Failures of the standard library that mean bad input or a bad output place, not a bug.
_EXPECTED = (UnicodeError, zipfile.BadZipFile, zlib.error, EOFError, MemoryError)


def _one_line(text) -> str:
    return " ".join(str(text).split()) or "(no message)"


def _os_error_line(exc: OSError) -> str:
    why = exc.strerror or str(exc)
    names = [os.fspath(n) for n in (exc.filename, exc.filename2) if n is not None]
    return _one_line(f"{' -> '.join(map(str, names))}: {why}" if names else why)


def _where(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "?"
    f = frames[-1]
    return f"{os.path.basename(f.filename)}:{f.lineno} in {f.name}"


def _error_line(exc: Exception, verbose: bool = False) -> tuple[str, int]:
    """The one line and the exit status for ``exc`` (see the module docstring)."""
    if isinstance(exc, FmcwError):
        return _one_line(exc), 2
    if isinstance(exc, OSError):
        return _os_error_line(exc), 2
    if isinstance(exc, _EXPECTED):
        return _one_line(f"{type(exc).__name__}: {exc}"), 2
    hint = "" if verbose else "; rerun with -v for the traceback"
    return _one_line(f"unexpected {type(exc).__name__}: {exc} (at {_where(exc)}){hint}"), 1


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings printed by a command: one line, ``fmcw: warning: ...`` (no source line)."""
    return f"fmcw: warning: {_one_line(message)}\n"


def main(argv=None) -> int:
    """Run one ``fmcw`` command; return its exit status (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    verbose = bool(getattr(args, "verbose", False))
    formatwarning = warnings.formatwarning
    if not verbose:
        warnings.formatwarning = _format_warning
    try:
        return _run(args, verbose)
    finally:
        warnings.formatwarning = formatwarning


def _run(args, verbose: bool) -> int:
    try:
        with use_limits(limits_from_args(args)), compile_notice():
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("fmcw: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:
        line, status = _error_line(exc, verbose)
        if verbose:
            traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    print(f"fmcw: error: {line}", file=sys.stderr)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
