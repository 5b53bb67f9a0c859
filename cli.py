"""Command-line entry point shared by ``python -m domino_grid`` and ``blender -b -c domino``.

``main(argv) -> int``: 0 success, 1 the job failed, 2 bad usage or bad input (one line on
stderr naming the file, the field and what to change; never a traceback for bad input).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import warnings

from .commands import COMMAND_MODULES
from .core.errors import DominoError, InputWarning

PROG = "domino"


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so Blender's process is never killed."""

    def error(self, message: str):  # noqa: D401
        raise _UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")

    def exit(self, status: int = 0, message: str | None = None):
        if message:
            (sys.stderr if status else sys.stdout).write(message)
        raise _Exit(status)


class _UsageError(Exception):
    pass


class _Exit(Exception):
    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG, description="Domino Grid: plan and calibrate camera networks with domino dot-grid targets."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        mod = importlib.import_module(f".commands.{name}", __package__)
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit code (CONTRACT.md)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        sys.stderr.write(f"{exc}\n")
        return 2
    except _Exit as exc:
        return exc.status
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        with _warnings_on_stderr(args.command):
            return int(args._run(args))
    except DominoError as exc:
        sys.stderr.write(f"{PROG} {args.command}: error: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"{PROG} {args.command}: interrupted\n")
        return 130


@contextlib.contextmanager
def _warnings_on_stderr(command: str):
    """Show each InputWarning once, as one line: ``domino COMMAND: warning: ...``."""
    shown: set[str] = set()
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if not issubclass(category, InputWarning):
            return previous(message, category, filename, lineno, file, line)
        text = str(message)
        if text not in shown:
            shown.add(text)
            sys.stderr.write(f"{PROG} {command}: warning: {text}\n")

    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        warnings.showwarning = show
        yield
