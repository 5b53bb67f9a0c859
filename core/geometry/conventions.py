"""The one module that owns Domino Grid's coordinate conventions (mirrored in docs/conventions.md).

World frame
    Blender's: right-handed, metres, the floor is z = 0, +Z up.

Camera frame (files, core)
    OpenCV's: x right, y down, z forward (out of the lens). ``R_cam_world`` (3x3) and
    ``t_cam_world_m`` (3,) map a world point p to the camera frame: ``p_cam = R @ p + t``.
    Transforms read right to left: ``T_a_c = T_a_b @ T_b_c``.

Blender camera frame
    x right, y up, z backward (the camera looks down -Z). ``p_blcam = CV_TO_BLENDER_CAM @ p_cam``
    with ``CV_TO_BLENDER_CAM = diag(1, -1, -1)`` (its own inverse). No other module hard-codes
    this flip.

Pixels
    (u, v): u to the right, v down; (0, 0) is the CENTRE of the top-left pixel, so pixel
    (i, j) covers [i - 0.5, i + 0.5] x [j - 0.5, j + 0.5] and the image centre of a W x H image
    is ((W - 1) / 2, (H - 1) / 2). This is OpenCV's convention for ``projectPoints`` and
    COLMAP's minus 0.5 (COLMAP puts (0, 0) at the top-left pixel's corner).
    Blender's normalised camera view (``world_to_camera_view``) runs x in [0, 1] left to right
    and y in [0, 1] bottom to top over the whole frame: ``u = x * W - 0.5``,
    ``v = (1 - y) * H - 0.5``. Blender image buffers (``Image.pixels``) store row 0 at the
    BOTTOM of the image.

Sensor and lens
    Millimetres. Tsai's model (Tsai 1987; Olsen & Hoover 2001 eq. A.10-A.17): undistorted
    sensor coordinates ``X_u = f x_c / z_c``; radial distortion ``X_u = X_d (1 + kappa1 r_d^2)``
    with ``r_d^2 = X_d^2 + Y_d^2`` in mm^2 (kappa1 in mm^-2); digitisation
    ``u = sx X_d / dx' + Cx``, ``v = Y_d / dy + Cy``, where (dx', dy) is the effective pixel size
    (``pixel_size_mm``, frame-grabber scaling dx' = dx Ncx / Nfx included) and (Cx, Cy) the
    principal point in the pixel convention above.
"""

from __future__ import annotations

import numpy as np

#: OpenCV camera frame -> Blender camera frame (and back: the matrix is its own inverse).
CV_TO_BLENDER_CAM = np.diag([1.0, -1.0, -1.0])

#: World up (+Z).
WORLD_UP = np.array([0.0, 0.0, 1.0])


def image_centre_px(image_size_wh: tuple[int, int]) -> tuple[float, float]:
    """Centre of a W x H image in the pixel convention: ((W - 1) / 2, (H - 1) / 2)."""
    w, h = image_size_wh
    return ((w - 1) / 2.0, (h - 1) / 2.0)


def blender_view_to_pixel(xy_view: np.ndarray, image_size_wh: tuple[int, int]) -> np.ndarray:
    """Blender normalised view coordinates (N, 2) (x right, y UP, [0, 1] over the frame) -> px (N, 2)."""
    w, h = image_size_wh
    xy = np.asarray(xy_view, dtype=float).reshape(-1, 2)
    return np.column_stack([xy[:, 0] * w - 0.5, (1.0 - xy[:, 1]) * h - 0.5])


def pixel_to_blender_view(uv_px: np.ndarray, image_size_wh: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`blender_view_to_pixel`."""
    w, h = image_size_wh
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    return np.column_stack([(uv[:, 0] + 0.5) / w, 1.0 - (uv[:, 1] + 0.5) / h])


def blender_matrix_world_from_cv(R_cam_world: np.ndarray, t_cam_world_m: np.ndarray) -> np.ndarray:
    """4x4 ``matrix_world`` of a Blender camera object from an OpenCV world->camera transform.

    ``matrix_world`` maps Blender-camera coordinates to world: its rotation is
    ``(CV_TO_BLENDER_CAM @ R_cam_world).T`` and its translation the camera centre ``-R^T t``.
    """
    R = np.asarray(R_cam_world, dtype=float)
    t = np.asarray(t_cam_world_m, dtype=float).reshape(3)
    M = np.eye(4)
    M[:3, :3] = (CV_TO_BLENDER_CAM @ R).T
    M[:3, 3] = -R.T @ t
    return M


def cv_from_blender_matrix_world(matrix_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`blender_matrix_world_from_cv`: returns (R_cam_world, t_cam_world_m).

    Scale in ``matrix_world`` is removed (columns normalised), as Blender does for cameras.
    """
    M = np.asarray(matrix_world, dtype=float)
    A = M[:3, :3] / np.linalg.norm(M[:3, :3], axis=0)
    R = CV_TO_BLENDER_CAM @ A.T
    t = -R @ M[:3, 3]
    return R, t
