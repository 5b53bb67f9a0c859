"""Progress reporting for long core jobs.

Core functions take ``progress: ProgressFn | None`` and call ``progress(done, total, message)``;
they never print. Operators map it to ``window_manager.progress_*``, the CLI to stderr.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from typing import TextIO

ProgressFn = Callable[[int, int, str], None]


def null_progress(done: int, total: int, message: str) -> None:  # noqa: ARG001
    """A progress callback that does nothing."""


def call(progress: ProgressFn | None, done: int, total: int, message: str) -> None:
    """Call ``progress`` when given."""
    if progress is not None:
        progress(done, total, message)


def stderr_progress(prefix: str = "domino") -> ProgressFn:
    """A progress callback writing one line per call to stderr: ``[prefix] 3/12 message``.

    Progress that cannot be written (stderr a closed pipe, ``2>&1 | head -1``) stops being
    written and the job goes on."""

    def _progress(done: int, total: int, message: str) -> None:
        if getattr(sys.stderr, "_domino_dead", False):
            return
        try:
            sys.stderr.write(f"[{prefix}] {done}/{total} {message}\n")
            sys.stderr.flush()
        except (OSError, ValueError):  # BrokenPipeError, EIO, a closed file
            detach_stream(sys.stderr)

    return _progress


def detach_stream(stream: TextIO) -> None:
    """Stop writing to a stream that cannot be written (a closed pipe): mark it dead and point its
    descriptor at /dev/null, so later writes and the flush at exit do not raise again."""
    try:
        stream._domino_dead = True  # type: ignore[attr-defined]  # a marker attribute on the stream object
    except AttributeError:
        pass
    try:
        fd = stream.fileno()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
