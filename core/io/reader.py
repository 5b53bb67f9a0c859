"""The one JSON reader (site, survey, plan, result) and the one field validator.

:func:`read_json_file` turns a path into a dict or raises ONE :class:`core.errors.InputError`
naming the file and what to change. It refuses, before parsing anything:

- a path that is not a regular file (folder, FIFO, device, socket, symlink loop), or a file larger
  than :data:`MAX_JSON_BYTES`;
- text that is not UTF-8 (UTF-16 / UTF-32, with or without a byte-order mark; Latin-1 or
  Windows-1252 bytes, named by line and column). A UTF-8 byte-order mark is accepted;
- nesting deeper than :data:`MAX_JSON_DEPTH` (no RecursionError, whatever the input);
- duplicate keys in one object (JSON allows them and Python keeps the last one silently), named
  with the line and column of the object;
- invalid JSON (line and column), numbers Python will not convert (over 4300 digits), a top level
  that is not an object, and a ``format`` other than the expected one.

``NaN`` / ``Infinity`` parse (Python's json reads them), and every numeric field refuses them
by name (:class:`Fields`).

:class:`Fields` is typed access to one JSON object with messages naming the file and the JSON
path of the field (``cameras[3].grid.rows``). It knows the object's kind (:mod:`core.io.fields`)
and applies the unknown-field rule there. The site and survey readers both use it.
"""

from __future__ import annotations

import difflib
import errno
import json
import json.decoder
import json.scanner
import math
import os
import re
import stat
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from ..errors import InputError, InputWarning
from .fields import CLOSED, KIND_NAMES, KNOWN_FIELDS, WARN_NEAR_MISS
from .limits import MAX_JSON_BYTES, MAX_JSON_DEPTH  # noqa: F401  (re-exported)

if TYPE_CHECKING:
    from typing import Any

    from ..hints import PathLike

_STRING_RE = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


# ----------------------------------------------------------------------------- files
def read_json_file(path: PathLike, *, expected_format: str | None = None, what: str = "JSON file") -> dict:
    """Read a JSON object from ``path`` (every check of the module docstring).

    Args:
        path: the file.
        expected_format: the ``format`` value the file must have, or None.
        what: how messages name the file's kind ("site file", "survey").

    Raises:
        InputError: naming ``path`` (and the field ``format``) and what to change.
    """
    shown = os.fspath(path)
    data = read_regular_file(shown, max_bytes=MAX_JSON_BYTES, what=what)
    return parse_json_bytes(data, path=shown, expected_format=expected_format)


def read_regular_file(path: str, *, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (InputError naming it otherwise).

    A FIFO, a device, a folder or a symlink loop is refused before it is opened (opening a FIFO
    would wait for a writer; /dev/zero never ends)."""
    st = file_status(path, what=what)
    if st.st_size > max_bytes:
        raise InputError(
            f"is {st.st_size / 1e6:.0f} MB, far larger than any {what} (limit {max_bytes / 1e6:.0f} MB): "
            "is this the right file?",
            path=path,
        )
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read the {what} ({exc.strerror or exc}); check its permissions", path=path) from None
    if len(data) > max_bytes:
        raise InputError(f"grew past {max_bytes / 1e6:.0f} MB while being read: is it still being written?", path=path)
    return data


def file_status(path: str, *, what: str = "file", error: type[InputError] = InputError) -> os.stat_result:
    """``os.stat`` of a regular file (symlinks followed); ``error`` (an InputError) naming the path
    otherwise."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} not found; check the path", path=path) from None
    except OSError as exc:
        reason = "a symbolic link loop" if exc.errno == errno.ELOOP else (exc.strerror or str(exc))
        raise error(f"cannot open the {what}: {reason}", path=path) from None
    except ValueError:  # an embedded NUL character
        raise error(f"is not a valid path (it contains a NUL character): give the {what}'s name", path=path) from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"is a folder, not a {what}", path=path)
    if not stat.S_ISREG(st.st_mode):
        kind = "a pipe (FIFO)" if stat.S_ISFIFO(st.st_mode) else "a device or socket"
        raise error(f"is {kind}, not a regular file: give the {what} itself", path=path)
    return st


def parse_json_text(text: str, *, path: str = "<json>", expected_format: str | None = None) -> dict:
    """Like :func:`read_json_file` for text already in memory (e.g. a Blender Text datablock)."""
    return parse_json_bytes(text.encode("utf-8", "surrogatepass"), path=path, expected_format=expected_format)


def parse_json_bytes(data: bytes, *, path: str, expected_format: str | None = None) -> dict:
    """Decode and parse JSON bytes with every check of :func:`read_json_file`."""
    text = _decode_utf8(data, path)
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        raise InputError(
            f"arrays and objects are nested {depth} deep (the limit is {MAX_JSON_DEPTH}; our formats need 5): "
            "this is not a Domino Grid file",
            path=path,
        )
    try:
        obj = json.loads(text, object_pairs_hook=_refuse_duplicates)
    except _DuplicateKey as dup:
        raise InputError(_locate_duplicate(text, dup.key), path=path) from None
    except json.JSONDecodeError as exc:
        raise InputError(
            f"not valid JSON (invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}); fix the syntax",
            path=path,
        ) from None
    except RecursionError:
        raise InputError(
            "arrays and objects are nested too deeply: this is not a Domino Grid file", path=path
        ) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise InputError(f"cannot read a value: {exc}", path=path) from None
    if not isinstance(obj, dict):
        raise InputError(f"the top level must be a JSON object {{...}}, not {_json_kind(obj)}", path=path)
    if expected_format is not None and obj.get("format") != expected_format:
        raise InputError(
            f"is {_short(obj.get('format'))}, expected {expected_format!r} (is this the right file?)",
            path=path,
            field="format",
        )
    return obj


def _decode_utf8(data: bytes, path: str) -> str:
    if data.startswith((b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")):
        raise InputError("is UTF-32 text: save it as UTF-8", path=path)
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or (len(data) >= 4 and (data[1] == 0 or data[0] == 0)):
        raise InputError("is UTF-16 text: save it as UTF-8 (e.g. 'Save as... Encoding: UTF-8')", path=path)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # a UTF-8 byte-order mark (Windows editors): still UTF-8
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise InputError(
            f"is not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}, column {col} (Latin-1 or "
            "Windows-1252?): save the file as UTF-8",
            path=path,
        ) from None


def json_depth(data: bytes) -> int:
    """Deepest nesting of ``[`` / ``{`` in JSON bytes (strings skipped), without recursion."""
    stripped = _STRING_RE.sub(b'""', data)
    a = np.frombuffer(stripped, dtype=np.uint8)
    step = (a == ord("[")).astype(np.int32) + (a == ord("{")) - (a == ord("]")) - (a == ord("}"))
    return int(np.cumsum(step).max()) if len(step) else 0


class _DuplicateKey(ValueError):
    def __init__(self, key: str):
        super().__init__(key)
        self.key = key


def _refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict:
    d = dict(pairs)
    if len(d) != len(pairs):
        seen: set[str] = set()
        for k, _ in pairs:
            if k in seen:
                raise _DuplicateKey(k)
            seen.add(k)
    return d


def _locate_duplicate(text: str, key: str) -> str:
    """The message for a duplicate key, with the line and column of its object (found by parsing
    again with the pure-Python scanner, which knows where each object starts)."""
    where: list[int] = []

    decoder = json.JSONDecoder()

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):
        start = s_and_end[1]

        def hook(pairs):
            try:
                return _refuse_duplicates(pairs)
            except _DuplicateKey:
                where.append(start - 1)
                raise

        # JSONObject and py_make_scanner are the json module's pure-Python internals (not in its stubs)
        return json.decoder.JSONObject(s_and_end, strict, scan_once, None, hook, memo)  # type: ignore[attr-defined]

    decoder.parse_object = parse_object  # type: ignore[attr-defined]
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # type: ignore[attr-defined]
    try:
        decoder.decode(text)
    except (_DuplicateKey, ValueError, RecursionError):
        pass
    if not where:
        return f"the key {key!r} appears twice in one object: keep one"
    pos = where[0]
    line = text.count("\n", 0, pos) + 1
    col = pos - (text.rfind("\n", 0, pos) + 1) + 1
    return f"the key {key!r} appears twice in the object at line {line}, column {col}: keep one"


def _json_kind(v) -> str:
    return {list: "a list", str: "a text", bool: "true/false", type(None): "null"}.get(type(v), "a number")


def _short(v, n: int = 60) -> str:
    s = json.dumps(v, default=str)
    return s if len(s) <= n else s[: n - 3] + "..."


def closest(name: str, known: Sequence[str]) -> str | None:
    """The known name closest to ``name`` (a likely typo), or None."""
    m = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    if not m:
        low = {k.lower(): k for k in known}
        m = difflib.get_close_matches(name.lower(), list(low), n=1, cutoff=0.6)
        m = [low[m[0]]] if m else []
    return m[0] if m else None


# ----------------------------------------------------------------------------- fields
class Fields:
    """Typed access to one JSON object; every problem is one InputError naming the file and field.

    Args:
        data: the object.
        path: the file (as the user gave it) for messages.
        where: the JSON path of the object (``cameras[3]``; "" for the top level).
        kind: its kind in :data:`core.io.fields.KNOWN_FIELDS` ("survey.camera"), or None for an
            object with no rule (no unknown-field check; any key may be read).

    Construction applies the unknown-field rule of ``kind``.
    """

    def __init__(self, data: dict, path: str, where: str = "", kind: str | None = None):
        self.data, self.path, self.where, self.kind = data, path, where, kind
        self._known = KNOWN_FIELDS[kind] if kind is not None else None
        if kind is not None:
            self._check_unknown()

    # -- naming and errors
    def _f(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def err(self, key: str | None, message: str) -> InputError:
        """An InputError for field ``key`` of this object (None: the object itself)."""
        return InputError(message, path=self.path, field=self._f(key) if key else (self.where or None))

    def fail_at(self, field_path: str, message: str) -> InputError:
        """An InputError for a field below this object given by its JSON path suffix (``[2][1]``)."""
        return InputError(message, path=self.path, field=self._f(field_path) if field_path else self.where or None)

    def _check_unknown(self) -> None:
        known, kind = self._known, self.kind
        assert known is not None and kind is not None  # called only for an object with a kind
        extra = [k for k in self.data if k not in known]
        if not extra:
            return
        what = KIND_NAMES.get(kind, kind)
        if self.kind in CLOSED:
            k = extra[0]
            guess = closest(k, known)
            here = f" in {self.where}" if self.where else ""
            hint = f"did you mean {guess!r}?" if guess else f"remove it (the fields of {what}: {', '.join(known)})"
            raise self.err(k, f"unknown field {k!r}{here}: {hint}")
        if self.kind in WARN_NEAR_MISS:
            for k in extra:
                guess = closest(k, known)
                if guess is not None:
                    warnings.warn(
                        f"{self.path}: top-level field {k!r} is not a field of {what} (kept as it is); "
                        f"did you mean {guess!r}?",
                        InputWarning,
                        stacklevel=3,
                    )

    def _key(self, key: str) -> str:
        if self._known is not None and key not in self._known:
            raise KeyError(f"{key!r} is not in core.io.fields.KNOWN_FIELDS[{self.kind!r}]: add it there")
        return key

    # -- access
    def has(self, key: str) -> bool:
        """True when ``key`` is present and not null."""
        return self.data.get(self._key(key)) is not None

    def raw(self, key: str, default: Any = None) -> Any:
        """The value as it is in the file (no check)."""
        return self.data.get(self._key(key), default)

    # The overloads tell a type checker what the call guarantees: a default or required=True never gives None.
    @overload
    def number(
        self,
        key: str,
        *,
        default: float,
        required: bool = ...,
        positive: bool = ...,
        nonneg: bool = ...,
        minimum: float | None = ...,
        maximum: float | None = ...,
        what: str = ...,
    ) -> float: ...
    @overload
    def number(
        self,
        key: str,
        *,
        default: None = ...,
        required: Literal[True],
        positive: bool = ...,
        nonneg: bool = ...,
        minimum: float | None = ...,
        maximum: float | None = ...,
        what: str = ...,
    ) -> float: ...
    @overload
    def number(
        self,
        key: str,
        *,
        default: float | None = ...,
        required: bool = ...,
        positive: bool = ...,
        nonneg: bool = ...,
        minimum: float | None = ...,
        maximum: float | None = ...,
        what: str = ...,
    ) -> float | None: ...

    def number(
        self,
        key: str,
        *,
        default: float | None = None,
        required: bool = False,
        positive: bool = False,
        nonneg: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
        what: str = "a number",
    ) -> float | None:
        """A finite number (``NaN`` / ``Infinity`` refused by name)."""
        if not self.has(key):
            if required:
                raise self.err(key, f"is missing: give {what}")
            return default
        return self.check_number(
            self.data[key], key, positive=positive, nonneg=nonneg, minimum=minimum, maximum=maximum, what=what
        )

    def check_number(
        self,
        v: Any,
        field_path: str,
        *,
        positive: bool = False,
        nonneg: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
        what: str = "a number",
    ) -> float:
        """Check a value found at ``field_path`` below this object (e.g. ``floor_m[2][1]``)."""
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail_at(field_path, f"must be {what} (finite), got {_short(v)}")
        if positive and not v > 0:
            raise self.fail_at(field_path, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.fail_at(field_path, f"must be >= 0, got {v!r}")
        if minimum is not None and v < minimum:
            raise self.fail_at(field_path, f"must be at least {minimum}, got {v!r}")
        if maximum is not None and v > maximum:
            raise self.fail_at(field_path, f"must be at most {maximum}, got {v!r}")
        return float(v)

    @overload
    def integer(
        self,
        key: str,
        *,
        default: int,
        required: bool = ...,
        minimum: int | None = ...,
        positive: bool = ...,
        nonneg: bool = ...,
    ) -> int: ...
    @overload
    def integer(
        self,
        key: str,
        *,
        default: None = ...,
        required: Literal[True],
        minimum: int | None = ...,
        positive: bool = ...,
        nonneg: bool = ...,
    ) -> int: ...
    @overload
    def integer(
        self,
        key: str,
        *,
        default: int | None = ...,
        required: bool = ...,
        minimum: int | None = ...,
        positive: bool = ...,
        nonneg: bool = ...,
    ) -> int | None: ...

    def integer(
        self,
        key: str,
        *,
        default: int | None = None,
        required: bool = False,
        minimum: int | None = None,
        positive: bool = False,
        nonneg: bool = False,
    ) -> int | None:
        """A whole number (``3`` or ``3.0``)."""
        if not self.has(key):
            if required:
                raise self.err(key, "is missing: give a whole number")
            return default
        return self.check_integer(self.data[key], key, minimum=minimum, positive=positive, nonneg=nonneg)

    def check_integer(
        self, v: Any, field_path: str, *, minimum: int | None = None, positive: bool = False, nonneg: bool = False
    ) -> int:
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not math.isfinite(v)
            or not float(v).is_integer()
            or abs(v) > 2**53
        ):
            raise self.fail_at(field_path, f"must be a whole number, got {_short(v)}")
        if positive and v <= 0:
            raise self.fail_at(field_path, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.fail_at(field_path, f"must be >= 0, got {v!r}")
        if minimum is not None and v < minimum:
            raise self.fail_at(field_path, f"must be at least {minimum}, got {v!r}")
        return int(v)

    def boolean(self, key: str, default: bool = False) -> bool:
        """true or false."""
        if not self.has(key):
            return default
        v = self.data[key]
        if not isinstance(v, bool):
            raise self.err(key, f"must be true or false, got {_short(v)}")
        return v

    @overload
    def string(self, key: str, *, default: str, required: bool = ..., choices: Sequence[str] | None = ...) -> str: ...
    @overload
    def string(
        self, key: str, *, default: None = ..., required: Literal[True], choices: Sequence[str] | None = ...
    ) -> str: ...
    @overload
    def string(
        self, key: str, *, default: str | None = ..., required: bool = ..., choices: Sequence[str] | None = ...
    ) -> str | None: ...

    def string(
        self, key: str, *, default: str | None = None, required: bool = False, choices: Sequence[str] | None = None
    ) -> str | None:
        """A non-empty text (one of ``choices`` when given)."""
        if not self.has(key):
            if required:
                raise self.err(key, "is missing: give a text value")
            return default
        v = self.data[key]
        if not isinstance(v, str) or not v.strip():
            raise self.err(key, f"must be a non-empty text value, got {_short(v)}")
        if choices is not None and v not in choices:
            guess = closest(v, choices)
            raise self.err(
                key,
                f"is {_short(v)}; use one of {', '.join(choices)}" + (f" (did you mean {guess!r}?)" if guess else ""),
            )
        return v

    @overload
    def vector(
        self,
        key: str,
        n: int,
        *,
        default: Sequence[float],
        required: bool = ...,
        positive: bool = ...,
        integer: bool = ...,
        hint: str | None = ...,
    ) -> tuple[Any, ...]: ...
    @overload
    def vector(
        self,
        key: str,
        n: int,
        *,
        default: None = ...,
        required: Literal[True],
        positive: bool = ...,
        integer: bool = ...,
        hint: str | None = ...,
    ) -> tuple[Any, ...]: ...
    @overload
    def vector(
        self,
        key: str,
        n: int,
        *,
        default: Sequence[float] | None = ...,
        required: bool = ...,
        positive: bool = ...,
        integer: bool = ...,
        hint: str | None = ...,
    ) -> tuple[Any, ...] | None: ...

    def vector(
        self,
        key: str,
        n: int,
        *,
        default: Sequence[float] | None = None,
        required: bool = False,
        positive: bool = False,
        integer: bool = False,
        hint: str | None = None,
    ) -> tuple[Any, ...] | None:
        """A list of ``n`` finite numbers (an element's problem names the element: ``key[1]``)."""
        if not self.has(key):
            if required:
                raise self.err(key, f"is missing: give {hint or f'a list of {n} numbers'}")
            return None if default is None else tuple(default)
        return self.check_vector(self.data[key], key, n, positive=positive, integer=integer, hint=hint)

    def check_vector(
        self, v: Any, field_path: str, n: int, *, positive: bool = False, integer: bool = False, hint: str | None = None
    ) -> tuple:
        if not isinstance(v, list) or len(v) != n:
            raise self.fail_at(field_path, f"must be {hint or f'a list of {n} numbers'}, got {_short(v)}")
        if integer:
            return tuple(self.check_integer(x, f"{field_path}[{k}]", positive=positive) for k, x in enumerate(v))
        return tuple(self.check_number(x, f"{field_path}[{k}]", positive=positive) for k, x in enumerate(v))

    def points(self, key: str, dim: int, *, allow_null: bool = False, min_count: int = 1) -> np.ndarray | None:
        """(N, dim) array of a list of points; NaN rows for null points when ``allow_null``."""
        if not self.has(key):
            return None
        v = self.data[key]
        names = "uv" if dim == 2 else "xyz"
        if not isinstance(v, list) or len(v) < min_count:
            raise self.err(key, f"must be a list of at least {min_count} [{', '.join(names[:dim])}] points")
        out = np.full((len(v), dim), np.nan)
        for i, p in enumerate(v):
            if p is None and allow_null:
                continue
            if (
                not isinstance(p, list)
                or len(p) != dim
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in p)
            ):
                hint = " (use null for a dot that was not seen)" if allow_null else ""
                raise self.err(f"{key}[{i}]", f"must be a list of {dim} finite numbers, got {_short(p)}{hint}")
            out[i] = p
        return out

    def obj(self, key: str, kind: str | None = None) -> Fields | None:
        """The nested object ``key`` (None when absent), checked against ``kind``."""
        if not self.has(key):
            return None
        v = self.data[key]
        if not isinstance(v, dict):
            raise self.err(key, f"must be a JSON object {{...}}, got {_short(v)}")
        return Fields(v, self.path, self._f(key), kind)

    def list_of_objects(self, key: str, kind: str | None = None, *, required: bool = False) -> list[Fields]:
        """The list of objects ``key`` (each checked against ``kind``)."""
        if not self.has(key):
            if required:
                raise self.err(key, "is missing: give a list of objects")
            return []
        v = self.data[key]
        if not isinstance(v, list):
            raise self.err(key, f"must be a list [...], got {_short(v)}")
        out = []
        for i, item in enumerate(v):
            if not isinstance(item, dict):
                raise self.err(f"{key}[{i}]", f"must be a JSON object {{...}}, got {_short(item)}")
            out.append(Fields(item, self.path, self._f(f"{key}[{i}]"), kind))
        return out

    def text_list(self, key: str, *, default: Sequence[str] = (), allow_single: bool = False) -> tuple[str, ...]:
        """A list of texts (a single text accepted as a one-element list when ``allow_single``)."""
        if not self.has(key):
            return tuple(default)
        v = self.data[key]
        if allow_single and isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or any(not isinstance(a, str) for a in v):
            raise self.err(key, f"must be a list of texts, got {_short(v)}")
        return tuple(v)

    def int_list(self, key: str, *, default: Sequence[int] = (), nonneg: bool = False) -> tuple[int, ...]:
        """A list of whole numbers."""
        if not self.has(key):
            return tuple(default)
        v = self.data[key]
        if not isinstance(v, list):
            raise self.err(key, f"must be a list of whole numbers, got {_short(v)}")
        return tuple(self.check_integer(x, f"{key}[{k}]", nonneg=nonneg) for k, x in enumerate(v))
