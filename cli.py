"""Command-line entry point shared by ``python -m domino_grid`` and ``blender -b -c domino``.

``main(argv) -> int`` (docs/promises.md): 0 success, 1 the job failed (or its outputs could not be
written: one line naming the path), 2 bad usage or bad input (one line on stderr naming the file,
the field and what to change; never a traceback for bad input), 130 interrupted (Ctrl-C; 143 for
SIGTERM). Output that cannot be written (a closed pipe) stops being written and the job goes on;
a file-size limit (``ulimit -f``) is a write error like a full disk, not a killed process.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading
import warnings

from .commands import COMMAND_MODULES
from .commands._common import stderr
from .core.errors import DominoError, InputWarning

PROG = "domino"


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so Blender's process is never killed."""

    def error(self, message: str):  # noqa: D401
        raise _UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")

    def exit(self, status: int = 0, message: str | None = None):
        if message:
            from .commands._common import _write

            _write(sys.stderr if status else sys.stdout, message)
        raise _Exit(status)

    def _print_message(self, message, file=None):
        if message:
            from .commands._common import _write

            _write(file or sys.stdout, message)


class _UsageError(Exception):
    pass


class _Exit(Exception):
    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (the run's staged outputs are discarded), exit 143."""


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
    """Run one command; returns the exit code (module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = "?"
    try:
        with _process_signals():
            parser = build_parser()
            try:
                args = parser.parse_args(argv)
            except _UsageError as exc:
                stderr(str(exc))
                return 2
            except _Exit as exc:
                return exc.status
            if not getattr(args, "_run", None):
                parser.print_help(sys.stderr)
                return 2
            command = args.command
            try:
                with _warnings_on_stderr(command):
                    return int(args._run(args))
            except DominoError as exc:
                stderr(f"{PROG} {command}: error: {_one_line(exc)}")
                return exc.exit_code
            except OSError as exc:  # an output that could not be written outside the run folder
                where = f"{exc.filename}: " if exc.filename else ""
                stderr(f"{PROG} {command}: error: {where}{exc.strerror or exc}")
                return 1
            except MemoryError:
                stderr(f"{PROG} {command}: error: out of memory: the inputs are larger than this machine can hold")
                return 1
    except _Terminated:
        stderr(f"{PROG} {command}: terminated (SIGTERM); --out keeps one complete set of outputs")
        return 143
    except KeyboardInterrupt:
        stderr(f"{PROG} {command}: interrupted; --out keeps one complete set of outputs")
        return 130
    finally:
        with contextlib.suppress(Exception):
            from .commands._common import _write

            _write(sys.stdout, "")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split("\n"))


@contextlib.contextmanager
def _process_signals():
    """SIGTERM raises like Ctrl-C; SIGXFSZ (a file-size limit) is ignored so the write fails with
    EFBIG and is reported, instead of killing the process. Restored afterwards (Blender keeps its
    own handlers outside the command)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {}

    def _term(signum, frame):
        raise _Terminated()

    for name, handler in (("SIGTERM", _term), ("SIGXFSZ", signal.SIG_IGN)):
        sig = getattr(signal, name, None)
        if sig is None:
            continue
        try:
            saved[sig] = signal.signal(sig, handler)
        except (OSError, ValueError):
            pass
    if signal.getsignal(signal.SIGINT) == signal.SIG_DFL:  # (an inherited SIG_IGN is the caller's wish)
        saved[signal.SIGINT] = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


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
            stderr(f"{PROG} {command}: warning: {text}")

    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        warnings.showwarning = show
        yield
