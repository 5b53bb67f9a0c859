"""Remove Tsai radial distortion (one or two terms) from a photo, so it lines up with a distortion-free (Blender) camera."""

from __future__ import annotations

import cv2
import numpy as np

from .camera_model import TsaiCamera


def undistortion_maps(camera: TsaiCamera, *, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps (float32 (H, W) each) from the undistorted image to the photo.

    Output pixel (u, v) of the undistorted image (same K as ``camera``, no distortion) samples the
    photo at ``camera.distort_pixels((u, v))``; both in the contract pixel convention, which is
    also cv2.remap's (integer coordinates at pixel centres).
    """
    w, h = camera.image_size_wh
    ow, oh = int(round(w * scale)), int(round(h * scale))
    uu, vv = np.meshgrid((np.arange(ow) + 0.5) / scale - 0.5, (np.arange(oh) + 0.5) / scale - 0.5)
    src = camera.distort_pixels(np.column_stack([uu.ravel(), vv.ravel()]))
    src = np.where(np.isfinite(src), src, -1e6)
    return (src[:, 0].reshape(oh, ow).astype(np.float32), src[:, 1].reshape(oh, ow).astype(np.float32))


def undistort_image(image: np.ndarray, camera: TsaiCamera) -> np.ndarray:
    """The photo as the same camera without radial distortion would have taken it (same size).

    Args:
        image: (H, W) or (H, W, C) photo taken by ``camera``.
        camera: its calibrated model.
    Returns:
        Array of the same shape and dtype; pixels that fall outside the photo are black.
    """
    if not camera.is_distorted:
        return image.copy()
    mx, my = undistortion_maps(camera)
    return cv2.remap(image, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
