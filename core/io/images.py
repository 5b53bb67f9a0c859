"""Reading photos (moved here from core.detect.grid_finder, which keeps ``load_image`` importable)."""

from __future__ import annotations

import os

import cv2
import numpy as np

from ..errors import InputError


def load_image(path) -> np.ndarray:
    """Read an image file as it is stored: 8- or 16-bit, gray, BGR or BGRA.

    Uses ``cv2.IMREAD_UNCHANGED`` (keeps 16-bit depth and ignores EXIF rotation, so pixel
    coordinates are those of the stored raster) through ``np.fromfile`` + ``cv2.imdecode``,
    which also handles non-ASCII paths.

    Raises:
        InputError: the file is missing, is a folder, is empty, or cannot be decoded
            (``cv2.imread`` would return None: corrupt, truncated or unsupported format).
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError("image file not found; check the path", path=p)
    if os.path.isdir(p):
        raise InputError("is a folder, not an image file", path=p)
    try:
        data = np.fromfile(p, dtype=np.uint8)
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc}); check its permissions", path=p) from None
    if data.size == 0:
        raise InputError("the image file is empty (0 bytes); copy the photo again", path=p)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise InputError(
            "cannot decode the image (cv2.imread returns None): the file is corrupt, truncated "
            "or not an image format OpenCV reads; re-export it as PNG, TIFF or JPEG",
            path=p,
        )
    return img
