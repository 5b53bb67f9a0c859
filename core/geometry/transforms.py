"""Rotations and rigid transforms (numpy only). Rotation vectors are axis * angle in radians."""

from __future__ import annotations

import numpy as np

from .conventions import WORLD_UP


def rotvec_to_matrix(rotvec_rad: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (3,) in radians -> 3x3 rotation matrix."""
    w = np.asarray(rotvec_rad, dtype=float).reshape(3)
    theta = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-12:
        return np.eye(3) + K
    K /= theta
    return np.eye(3) + np.sin(theta) * K + (1.0 - np.cos(theta)) * (K @ K)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix -> rotation vector (3,) in radians (robust near 0 and pi)."""
    R = np.asarray(R, dtype=float)
    cos_t = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos_t))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-8:
        return 0.5 * v
    if np.pi - theta < 1e-4:
        # axis from the symmetric part: R = 2 a a^T - I near pi
        B = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        i = int(np.argmax(axis))
        axis = B[:, i] / np.sqrt(max(B[i, i], 1e-300))
        if axis @ v < 0:
            axis = -axis
        return axis * theta
    return v * (theta / (2.0 * np.sin(theta)))


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest proper rotation matrix (SVD)."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=float))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def look_at_cv(position_m: np.ndarray, target_m: np.ndarray, roll_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV world->camera transform of a camera at ``position_m`` looking at ``target_m``.

    With ``roll_deg = 0`` the image x axis is horizontal (perpendicular to world +Z) and image
    "up" (-y) points towards world +Z. ``roll_deg`` turns the camera right-handedly about its
    optical axis (+z of the OpenCV camera frame). Raises ValueError for a straight-down view
    with no defined horizontal, which instead uses world +Y as image up.

    Returns:
        (R_cam_world (3, 3), t_cam_world_m (3,)).
    """
    c = np.asarray(position_m, dtype=float).reshape(3)
    z = np.asarray(target_m, dtype=float).reshape(3) - c
    n = np.linalg.norm(z)
    if n < 1e-12:
        raise ValueError("look-at target equals the camera position")
    z /= n
    x = np.cross(z, WORLD_UP)  # right = forward x up  (for y down)
    if np.linalg.norm(x) < 1e-9:  # looking straight up/down: pick world +Y as image up
        x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.vstack([x, y, z])  # rows: camera axes in world
    if roll_deg:
        a = np.radians(roll_deg)
        Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        # rotating the camera by +a about its z axis rotates its axes: R_new = Rz^T R
        R = Rz.T @ R
    t = -R @ c
    return R, t


def camera_centre_m(R_cam_world: np.ndarray, t_cam_world_m: np.ndarray) -> np.ndarray:
    """World position (3,) of the camera centre: -R^T t."""
    return -np.asarray(R_cam_world).T @ np.asarray(t_cam_world_m).reshape(3)
