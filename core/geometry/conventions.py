"""The one module that owns Domino Grid's coordinate conventions: world, camera and Blender camera
frames, pixels (0, 0 at the centre of the top-left pixel), sensor and lens. They are written once, in
docs/conventions.md; this module implements them (:data:`CV_TO_BLENDER_CAM`, the pixel <-> Blender
view maps, Blender ``matrix_world`` <-> ``R_cam_world`` / ``t_cam_world_m``), and no other module
hard-codes an axis flip or a pixel offset."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: OpenCV camera frame -> Blender camera frame (and back: the matrix is its own inverse).
CV_TO_BLENDER_CAM = np.diag([1.0, -1.0, -1.0])

#: World up (+Z).
WORLD_UP = np.array([0.0, 0.0, 1.0])


def image_centre_px(image_size_wh: Sequence[int]) -> tuple[float, float]:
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
