"""Reading photos (the declared size is checked from the file header before anything is decoded) and
writing PNGs (:func:`encode_png`, :func:`write_png`: the one PNG writer, encoded in memory with
OpenCV's ``ok`` flag checked, then written atomically).

:func:`load_image` refuses, naming the file, before decoding:

- a path that is not a regular file (folder, FIFO, device, symbolic link loop), an empty file, or
  one larger than :data:`MAX_IMAGE_FILE_BYTES` (far larger than any photo: nothing is read);
- a format other than PNG, JPEG, TIFF, BMP, PNM (PGM/PPM) or WebP (the header could not be
  checked);
- a header declaring a width or height above :data:`MAX_IMAGE_SIDE_PX` or more than
  :data:`MAX_IMAGE_PIXELS` pixels (a 100000 x 100000 PNG header is refused at once, not decoded);
- with ``expected_size_wh``, a header size other than the survey's ``image_size_px``.

Every OpenCV error while decoding becomes the same :class:`ImageError` (an InputError naming the
file), and so does a decoded raster whose size differs from its header's. The pipeline turns an
ImageError into that camera's failure; ``find-grid`` exits 2.
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
import tempfile
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..errors import InputError
from .limits import MAX_IMAGE_FILE_BYTES, MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE_PX
from .reader import file_status

if TYPE_CHECKING:
    from pathlib import Path

    from ..hints import PathLike

FORMATS = ("PNG", "JPEG", "TIFF", "BMP", "PNM", "WebP")

_UNDECODABLE = (
    "cannot decode the image (cv2.imread returns None): the file is corrupt, truncated or not an image "
    "format OpenCV reads; re-export it as PNG, TIFF or JPEG"
)


class ImageError(InputError):
    """A photo that cannot be used (missing, not an image, too large, corrupt): names the file."""


def image_header(path: str) -> tuple[str, int, int]:
    """(format, width, height) read from the file header, without decoding.

    Raises:
        ImageError: not a regular file, empty, too big, an unknown format or a corrupt header.
    """
    st = file_status(path, what="image file", error=ImageError)
    if st.st_size == 0:
        raise ImageError("the image file is empty (0 bytes); copy the photo again", path=path)
    if st.st_size > MAX_IMAGE_FILE_BYTES:
        raise ImageError(
            f"is {st.st_size / 1e9:.1f} GB, far larger than any photo (limit {MAX_IMAGE_FILE_BYTES / 1e9:.1f} GB): "
            "is this the right file?",
            path=path,
        )
    try:
        with open(path, "rb") as fh:
            fmt, w, h = _parse_header(fh)
    except OSError as exc:
        raise ImageError(f"cannot read the file ({exc.strerror or exc}); check its permissions", path=path) from None
    except (struct.error, ValueError, IndexError):
        raise ImageError(_UNDECODABLE, path=path) from None
    if fmt is None:
        raise ImageError(
            f"is not a {', '.join(FORMATS[:-1])} or {FORMATS[-1]} image (unknown header): re-export it as PNG, TIFF "
            "or JPEG",
            path=path,
        )
    if w <= 0 or h <= 0:
        raise ImageError(_UNDECODABLE, path=path)
    if max(w, h) > MAX_IMAGE_SIDE_PX or w * h > MAX_IMAGE_PIXELS:
        raise ImageError(
            f"its {fmt} header declares {w} x {h} px, more than any photo Domino Grid reads (at most "
            f"{MAX_IMAGE_SIDE_PX} px a side and {MAX_IMAGE_PIXELS / 1e6:.0f} megapixels): a corrupt file, or "
            "scale the photo down",
            path=path,
        )
    return fmt, int(w), int(h)


def load_image(path: PathLike, *, expected_size_wh: tuple[int, int] | None = None) -> np.ndarray:
    """Read an image file as it is stored: 8- or 16-bit, gray, BGR or BGRA.

    Uses ``cv2.IMREAD_UNCHANGED`` (keeps 16-bit depth and ignores EXIF rotation, so pixel
    coordinates are those of the stored raster) through ``np.fromfile`` + ``cv2.imdecode``,
    which also handles non-ASCII paths. The header is checked first (module docstring).

    Args:
        path: the file.
        expected_size_wh: (W, H) the photo must have (the survey's ``image_size_px``), or None.

    Returns:
        (H, W) or (H, W, C) uint8 / uint16 array.

    Raises:
        ImageError: the file is missing, is not a regular file, is empty, too large, not a
            supported format, of another size than expected, or cannot be decoded.
    """
    p = os.fspath(path)
    fmt, w, h = image_header(p)
    if expected_size_wh is not None and (w, h) != tuple(expected_size_wh):
        raise ImageError(
            f"the photo is {w}x{h} px but image_size_px says {expected_size_wh[0]}x{expected_size_wh[1]}: fix "
            "image_size_px (or use the full-size photo)",
            path=p,
        )
    try:
        data = np.fromfile(p, dtype=np.uint8)
    except (OSError, MemoryError) as exc:
        raise ImageError(f"cannot read the file ({getattr(exc, 'strerror', None) or exc})", path=p) from None
    with _codec_messages() as said:
        try:
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        except cv2.error as exc:
            img, err = None, str(exc).strip().splitlines()[-1] if str(exc).strip() else "OpenCV error"
        else:
            err = None
    if img is None or img.size == 0:
        why = "; ".join(x for x in (said(), err) if x)
        raise ImageError(_UNDECODABLE + (f" ({why[:160]})" if why else ""), path=p)
    if img.shape[1] != w or img.shape[0] != h:
        raise ImageError(
            f"decodes to {img.shape[1]}x{img.shape[0]} px but its {fmt} header says {w}x{h}: the file is corrupt",
            path=p,
        )
    if img.dtype not in (np.uint8, np.uint16):
        raise ImageError(f"has {img.dtype} pixels; give an 8- or 16-bit photo", path=p)
    return img


@contextlib.contextmanager
def _codec_messages():
    """Catch what the image codecs print on the process's stderr while decoding (libpng's "PNG
    input buffer is incomplete", libjpeg's warnings): it goes into our one error line instead.
    Yields a function returning the text caught (empty when there was none)."""
    caught = {"text": ""}
    try:
        sys.stderr.flush()
        fd = sys.stderr.fileno()
        saved = os.dup(fd)
    except (AttributeError, OSError, ValueError):  # no real stderr (embedded): nothing to catch
        yield lambda: ""
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield lambda: caught["text"]
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read(2000).decode("utf-8", "replace")
            caught["text"] = " ".join(ln.strip() for ln in text.splitlines() if ln.strip())


# ----------------------------------------------------------------------------- headers
def _parse_header(fh) -> tuple[str | None, int, int]:
    head = fh.read(64)
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        if head[12:16] != b"IHDR":
            raise ValueError("no IHDR")
        w, h = struct.unpack(">II", head[16:24])
        return "PNG", w, h
    if head.startswith(b"\xff\xd8"):
        return ("JPEG", *_jpeg_size(fh))
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return ("TIFF", *_tiff_size(fh, head))
    if head.startswith(b"BM"):
        (dib,) = struct.unpack("<I", head[14:18])
        if dib == 12:
            w, h = struct.unpack("<HH", head[18:22])
        else:
            w, h = struct.unpack("<ii", head[18:26])
        return "BMP", abs(w), abs(h)
    if head[:1] == b"P" and head[1:2] in b"123456" and head[2:3] in b" \t\r\n#":
        return ("PNM", *_pnm_size(fh))
    if head.startswith(b"RIFF") and head[8:12] == b"WEBP":
        return ("WebP", *_webp_size(head))
    return None, 0, 0


def _jpeg_size(fh) -> tuple[int, int]:
    fh.seek(2)
    for _ in range(10000):
        b = fh.read(1)
        while b and b != b"\xff":
            b = fh.read(1)
        while b == b"\xff":
            b = fh.read(1)
        if not b:
            raise ValueError("no frame header")
        marker = b[0]
        if marker in (0x01, *range(0xD0, 0xD8)):
            continue
        if marker in (0xD9, 0xDA):
            raise ValueError("no frame header before the scan")
        (length,) = struct.unpack(">H", fh.read(2))
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            _, h, w = struct.unpack(">BHH", fh.read(5))
            return w, h
        fh.seek(length - 2, os.SEEK_CUR)
    raise ValueError("too many markers")


def _tiff_size(fh, head: bytes) -> tuple[int, int]:
    e = "<" if head[:2] == b"II" else ">"
    big = head[2:4] in (b"+\x00", b"\x00+")
    if big:
        (off,) = struct.unpack(e + "Q", head[8:16])
        fh.seek(off)
        (n,) = struct.unpack(e + "Q", fh.read(8))
        entry, fmt_count = 20, "Q"
    else:
        (off,) = struct.unpack(e + "I", head[4:8])
        fh.seek(off)
        (n,) = struct.unpack(e + "H", fh.read(2))
        entry, fmt_count = 12, "I"
    if n > 4096:
        raise ValueError("implausible IFD")
    table = fh.read(n * entry)
    size = {}
    for k in range(n):
        rec = table[k * entry : (k + 1) * entry]
        tag, typ = struct.unpack(e + "HH", rec[:4])
        if tag in (256, 257):
            value = rec[4 + struct.calcsize(fmt_count) :]
            if typ == 3:
                (v,) = struct.unpack(e + "H", value[:2])
            elif typ == 4:
                (v,) = struct.unpack(e + "I", value[:4])
            elif typ == 16 and big:
                (v,) = struct.unpack(e + "Q", value[:8])
            else:
                raise ValueError("unusual size tag type")
            size[tag] = v
    if 256 not in size or 257 not in size:
        raise ValueError("no size tags")
    return size[256], size[257]


def _pnm_size(fh) -> tuple[int, int]:
    fh.seek(2)
    text = fh.read(4096)
    tokens: list[bytes] = []
    for line in text.split(b"\n"):
        tokens += line.split(b"#", 1)[0].split()
        if len(tokens) >= 2:
            break
    return int(tokens[0]), int(tokens[1])


def _webp_size(head: bytes) -> tuple[int, int]:
    chunk = head[12:16]
    if chunk == b"VP8X":
        w = int.from_bytes(head[24:27], "little") + 1
        h = int.from_bytes(head[27:30], "little") + 1
        return w, h
    if chunk == b"VP8L":
        b = int.from_bytes(head[21:25], "little")
        return (b & 0x3FFF) + 1, ((b >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 ":
        w, h = struct.unpack("<HH", head[26:30])
        return w & 0x3FFF, h & 0x3FFF
    raise ValueError("unknown WebP chunk")


def encode_png(img: np.ndarray, *, what: str = "an image") -> bytes:
    """PNG bytes of ``img`` (H x W gray or BGR, 8 or 16 bit). Raises ValueError when OpenCV cannot
    encode it (its ``ok`` flag is always checked: never an empty or partial file)."""
    try:
        ok, buf = cv2.imencode(".png", img)
    except cv2.error as exc:
        raise ValueError(f"cannot encode {what} as PNG ({str(exc).strip().splitlines()[-1]})") from None
    if not ok:
        raise ValueError(f"cannot encode {what} as PNG")
    return buf.tobytes()


def write_png(path: PathLike, img: np.ndarray) -> Path:
    """Encode ``img`` as PNG in memory, then write it atomically (a temporary file in the same folder,
    then a rename: a failed write raises OSError naming ``path`` and leaves no partial file; libpng
    writing the file itself would print its own error line). Returns the path written."""
    from .survey import atomic_write_bytes

    return atomic_write_bytes(path, encode_png(img, what=os.fspath(path)))
