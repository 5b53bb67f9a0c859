"""Progress reporting for long core jobs.

Core functions take ``progress: ProgressFn | None`` and call ``progress(done, total, message)``;
they never print. Operators map it to ``window_manager.progress_*``, the CLI to stderr.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

ProgressFn = Callable[[int, int, str], None]


def null_progress(done: int, total: int, message: str) -> None:  # noqa: ARG001
    """A progress callback that does nothing."""


def call(progress: ProgressFn | None, done: int, total: int, message: str) -> None:
    """Call ``progress`` when given."""
    if progress is not None:
        progress(done, total, message)


def stderr_progress(prefix: str = "domino") -> ProgressFn:
    """A progress callback writing one line per call to stderr: ``[prefix] 3/12 message``."""

    def _progress(done: int, total: int, message: str) -> None:
        sys.stderr.write(f"[{prefix}] {done}/{total} {message}\n")
        sys.stderr.flush()

    return _progress
