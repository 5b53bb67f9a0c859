"""Helpers shared by the command modules (output folders, flags, bpy import, safe printing)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

from ..core.errors import InputError


def have_bpy() -> bool:
    """True when Blender's Python API is importable (in Blender, or with the bpy module)."""
    return "bpy" in sys.modules or importlib.util.find_spec("bpy") is not None


def output_dir(path: str, *, flag: str = "--out") -> Path:
    """Check and create an output folder (InputError naming it when that is impossible)."""
    from ..core.io.outputs import check_output_dir

    p = check_output_dir(path, flag=flag)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder {path}: {exc.strerror}", field=flag) from None
    return p


def number_flag(
    value: float | None,
    flag: str,
    *,
    positive: bool = False,
    nonneg: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
    example: str = "",
) -> float | None:
    """Check a numeric flag (finite, in range): InputError naming the flag (exit 2). None passes."""
    if value is None:
        return None
    hint = f", e.g. {example}" if example else ""
    if not math.isfinite(value):
        raise InputError(f"must be a finite number{hint}, got {value}", field=flag)
    if positive and not value > 0:
        raise InputError(f"must be positive{hint}, got {value:g}", field=flag)
    if nonneg and value < 0:
        raise InputError(f"must be 0 or more{hint}, got {value:g}", field=flag)
    if minimum is not None and value < minimum:
        raise InputError(f"must be at least {minimum:g}{hint}, got {value:g}", field=flag)
    if maximum is not None and value > maximum:
        raise InputError(f"must be at most {maximum:g}{hint}, got {value:g}", field=flag)
    return value


def sigma_flag(value: float | None, flag: str = "--sigma-px") -> float | None:
    """A dot localisation std in px: finite and within the survey's documented range."""
    from ..core.io.limits import SIGMA_PX_MAX, SIGMA_PX_MIN

    return number_flag(value, flag, minimum=SIGMA_PX_MIN, maximum=SIGMA_PX_MAX, example="0.1")


def _write(stream, text: str) -> None:
    """Write to stdout / stderr; a closed pipe (``| head -1``) stops the output, never the job."""
    from ..core.progress import detach_stream

    if getattr(stream, "_domino_dead", False):
        return
    try:
        stream.write(text)
        stream.flush()
    except (OSError, ValueError):  # BrokenPipeError, EIO, a closed file
        detach_stream(stream)


def stdout(message: str) -> None:
    """One line on stdout (the command's answer)."""
    _write(sys.stdout, message + "\n")


def stderr(message: str) -> None:
    """One line on stderr (progress, warnings, failed cameras)."""
    _write(sys.stderr, message + "\n")


def import_bpy():
    """``import bpy`` with Ctrl-C and SIGTERM held back while Blender loads (an interrupt inside its
    start-up can crash the process or be swallowed); one that came meanwhile is delivered right
    after, as KeyboardInterrupt. Python's SIGINT handler is installed again afterwards (Blender's
    start-up may replace it). Returns the module."""
    if "bpy" in sys.modules:
        return sys.modules["bpy"]
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        import bpy

        return bpy
    handler = signal.getsignal(signal.SIGINT)
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        import bpy
    finally:
        signal.signal(signal.SIGINT, handler if callable(handler) else signal.default_int_handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)  # a pending Ctrl-C arrives here
    return bpy
