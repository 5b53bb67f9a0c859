"""Helpers shared by the command modules (output folders, bpy detection, progress)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from ..core.errors import InputError


def have_bpy() -> bool:
    """True when Blender's Python API is importable (in Blender, or with the bpy module)."""
    return "bpy" in sys.modules or importlib.util.find_spec("bpy") is not None


def output_dir(path: str, *, flag: str = "--out") -> Path:
    """Create the output folder (InputError naming it when that is impossible)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{flag} {path} exists and is not a folder: choose a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder {path}: {exc.strerror}") from None
    return p


def stderr(message: str) -> None:
    sys.stderr.write(message + "\n")
    sys.stderr.flush()
