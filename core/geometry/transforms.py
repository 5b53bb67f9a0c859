"""Rotations and rigid transforms. Rotation vectors are axis * angle in radians.

Conversions between rotation vectors, matrices and quaternions are scipy's
(:class:`scipy.spatial.transform.Rotation`); this module adds what scipy does not give: the
cross-product matrix, the SO(3) left Jacobian (for solvers that parametrise a rotation as
``R = exp([w]x) R0``), the nearest rotation of a noisy matrix, and the look-at camera.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from .conventions import WORLD_UP


def rotvec_to_matrix(rotvec_rad: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) in radians -> rotation matrices (..., 3, 3) (Rodrigues; scipy)."""
    w = np.asarray(rotvec_rad, dtype=float)
    return Rotation.from_rotvec(w.reshape(-1, 3)).as_matrix().reshape(w.shape[:-1] + (3, 3))


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> rotation vectors (..., 3) in radians, angle in [0, pi] (scipy)."""
    M = np.asarray(R, dtype=float)
    return Rotation.from_matrix(M.reshape(-1, 3, 3)).as_rotvec().reshape(M.shape[:-2] + (3,))


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """3x3 rotation -> unit quaternion (w, x, y, z), Hamilton convention, w >= 0 (scipy)."""
    M = np.asarray(R, dtype=float).reshape(3, 3)
    return Rotation.from_matrix(M).as_quat(canonical=True, scalar_first=True)


def quaternion_to_rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) (normalised here) -> 3x3 rotation matrix (scipy).

    Raises:
        ValueError: not 4 finite numbers, or (nearly) zero.
    """
    q = np.asarray(q_wxyz, dtype=float).ravel()
    n = float(np.linalg.norm(q)) if q.size == 4 else 0.0
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"not a quaternion: {q_wxyz!r}")
    return Rotation.from_quat(q / n, scalar_first=True).as_matrix()


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices: (..., 3) -> (..., 3, 3) with ``skew(a) @ b = a x b``."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def so3_left_jacobian(rotvec_rad: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobians (..., 3, 3) of rotation vectors (..., 3): ``exp(w + d) ~ exp([J_l(w) d]x) exp(w)``.

    ``J_l(w) = I + (1 - cos t) / t^2 [w]x + (t - sin t) / t^3 [w]x^2`` with ``t = |w|`` (Taylor
    terms below 1e-4 rad). A solver with ``R = exp([w]x) R0`` gets ``d/dw`` of anything from its
    derivative by a left perturbation ``R' = exp([d]x) R`` times ``J_l(w)``.
    """
    w = np.asarray(rotvec_rad, dtype=float)
    W = skew(w)
    W2 = W @ W
    if w.ndim == 1:  # one rotation (Tsai's solver, every evaluation): no masking
        th = math.sqrt(float(w @ w))
        if th < 1e-4:
            return np.eye(3) + (0.5 - th**2 / 24.0) * W + (1.0 / 6.0 - th**2 / 120.0) * W2
        return np.eye(3) + (1.0 - math.cos(th)) / th**2 * W + (th - math.sin(th)) / th**3 * W2
    th = np.linalg.norm(w, axis=-1)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    c = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    return np.eye(3) + b[..., None, None] * W + c[..., None, None] * W2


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


def camera_centre_jacobian(R_cam_world: np.ndarray, t_cam_world_m: np.ndarray) -> np.ndarray:
    """d(camera centre)/d(d, t) (3, 6) of ``c = -R^T t`` for a left perturbation ``R' = exp([d]x) R``.

    ``dc/dd = -R^T [t]x``, ``dc/dt = -R^T`` (the rotation columns in the order of the kernel's
    pose parameters, :data:`core.geometry.camera_model.POSE_PARAM_NAMES`).
    """
    R = np.asarray(R_cam_world, dtype=float).reshape(3, 3)
    return np.hstack([-R.T @ skew(np.asarray(t_cam_world_m, dtype=float).reshape(3)), -R.T])
