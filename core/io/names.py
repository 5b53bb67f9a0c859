"""Safe file names for user-given names (cameras, placements, steps, survey stems).

:func:`safe_file_stem` turns ANY text into a file name that is safe on Linux, Windows and macOS
alike: only ASCII letters, digits, ``_``, ``-`` and ``.``, never a separator, ``.`` / ``..``, a
control character, ``:`` or a Windows reserved device name (CON, NUL, COM1, ...), never a leading
or trailing dot or space, at most :data:`MAX_STEM_CHARS` characters. :class:`FileNames` hands out
such names unique within one folder even where they differ only in letter case (macOS and Windows
folders are case-insensitive): ``cam00``, ``CAM00`` -> ``cam00``, ``CAM00_2``. The JSON files keep
the real name beside the file name it was written to.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata
from typing import TYPE_CHECKING

from .limits import MAX_STEM_CHARS

if TYPE_CHECKING:
    from collections.abc import Iterable

#: Windows device names, reserved with any extension and in any case.
WINDOWS_RESERVED = frozenset(
    ["CON", "PRN", "AUX", "NUL", "CONIN$", "CONOUT$"]
    + [f"{p}{d}" for p in ("COM", "LPT") for d in list("0123456789") + ["\u00b9", "\u00b2", "\u00b3"]]
)

_BAD = re.compile(r"[^A-Za-z0-9_.\-]+")


def safe_file_stem(name: str, *, default: str = "unnamed", max_chars: int = MAX_STEM_CHARS) -> str:
    """A file name stem for ``name`` (no extension added), safe on every platform.

    Accented letters lose their accents (``é`` -> ``e``); anything else outside ``[A-Za-z0-9_.-]``
    becomes ``_``. A name that had to be shortened ends in 8 hex digits of its hash, so two long
    names that share their first characters stay apart.
    """
    text = unicodedata.normalize("NFKD", str(name)).encode("ascii", "ignore").decode("ascii")
    s = _BAD.sub("_", text).strip(" ._")
    s = re.sub(r"\.{2,}", ".", s)
    if not s:
        s = default
    if s.split(".")[0].upper() in WINDOWS_RESERVED:
        s = "_" + s
    if len(s) > max_chars:
        digest = hashlib.sha1(str(name).encode("utf-8", "surrogatepass")).hexdigest()[:8]
        s = s[: max_chars - 9].rstrip(" ._") + "_" + digest
    return s


class FileNames:
    """Hands out :func:`safe_file_stem` names unique within one folder, case-insensitively.

    ``reserved``: names already taken in the folder (compared case-insensitively), e.g. the fixed
    outputs beside the user-named ones.
    """

    def __init__(self, reserved: Iterable[str] = ()):
        self._used = {r.casefold() for r in reserved}
        self._given: dict[str, str] = {}

    def stem(self, name: str) -> str:
        """The stem for ``name``: the same one every time for the same name, never another's."""
        if name not in self._given:
            self._given[name] = self.new(name)
        return self._given[name]

    def new(self, name: str) -> str:
        """A stem for ``name`` never handed out before, even when ``name`` was (two files with
        one stem, a/survey.json and b/survey.json: ``survey``, ``survey_2``)."""
        base = safe_file_stem(name)
        s, k = base, 2
        while s.casefold() in self._used:
            s, k = f"{base}_{k}", k + 1
        self._used.add(s.casefold())
        return s

    def file(self, name: str, ext: str) -> str:
        """``stem(name) + ext`` (``ext`` with its dot, e.g. ".png")."""
        return self.stem(name) + ext
