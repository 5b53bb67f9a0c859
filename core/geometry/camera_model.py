"""The camera kernel: Tsai's model, its one projection, distortion inversion and Jacobian.

Tsai 1987; Lenz & Tsai 1988; Olsen & Hoover 2001 appendix A.1-A.17. World point -> pixel::

    p_c = R_cam_world @ p_w + t_cam_world_m                      (A.3)
    X_u = f x_c / z_c,  Y_u = f y_c / z_c          [mm, sensor]  (A.10, A.11)
    X_u = X_d L(r_d^2),  L = 1 + kappa1 r_d^2 (+ kappa2 r_d^4)    (A.12-A.14; Pedersini Eq. 3)
    u = sx X_d / dx' + Cx,  v = Y_d / dy + Cy         [px]        (A.15-A.17)

Pixel convention, frames and units: see :mod:`core.geometry.conventions`. ``(dx', dy)`` is the
effective pixel size ``pixel_size_mm`` (frame-grabber scaling included) and ``(Cx, Cy)`` the
principal point ``principal_point_px`` with (0, 0) at the centre of the top-left pixel.

Everything in Domino Grid that projects goes through this module: :class:`TsaiCamera`'s methods
(planning, coverage, prediction, undistortion, exports, the Blender bridge) and the batched
:func:`project_points` with its analytic Jacobian (Tsai's calibration, the network solver).

Distortion inversion
    Undistorting is closed form (A.12-A.14). Projecting needs the inverse: the distorted radius
    r_d with ``r_u = r_d (1 + kappa1 r_d^2)``, a cubic. For kappa1 > 0 (barrel) it has one real
    root for every r_u, Cardano's ``r_d = 2 / sqrt(3 k) sinh(asinh(1.5 sqrt(3 k) r_u) / 3)``.
    For kappa1 < 0 (pincushion) ``r_u(r_d)`` rises to ``r_u,max = 2 / (3 sqrt(-3 k))`` at the
    fold ``r_d,fold = 1 / sqrt(-3 k)`` (where ``d r_u / d r_d = 1 + 3 k r_d^2 = 0``) and falls
    after it; the root on the branch through 0 is ``r_d = 2 / sqrt(-3 k) sin(asin(1.5 sqrt(-3 k)
    r_u) / 3)``. Either is polished by one Newton step (damped near the fold).

A second radial term (lens model ``kappa1_kappa2``, Pedersini et al. 1999 Eq. 3's ``k5``)
    ``L = 1 + kappa1 r_d^2 + kappa2 r_d^4``, so ``r_u = r_d L(r_d^2)``, a quintic. Its fold is the
    smallest positive root s of ``d r_u / d r_d = 1 + 3 kappa1 s + 5 kappa2 s^2`` (s = r_d^2),
    ``s_fold = 2 / (-3 kappa1 + sqrt(9 kappa1^2 - 20 kappa2))`` where that denominator is real and
    positive; otherwise there is none. The root on the branch through 0 is found by Newton's
    method inside a bracket ``[0, min(r_d,fold, r_u / L_min)]`` (bisection whenever a step leaves
    it), started from the one-term root. With kappa2 = 0 every function takes the one-term path
    above, bit for bit.

The rule past the fold (one rule, everywhere)
    The model is the one-to-one map between ``r_d`` in ``[0, r_d,fold]`` and ``r_u`` in
    ``[0, r_u,max]``. A ray past the fold (``r_u > r_u,max``) has no image: its pixel is NaN and
    :attr:`Projection.valid` is False. A pixel past the fold (``r_d > r_d,fold``) has no ray: its
    undistorted coordinates (and its back-projection) are NaN. A point behind the camera
    (``z_c <= 0``) likewise has no image. Callers read NaN as "not imaged": coverage and
    prediction leave the point out, undistortion paints the pixel black, and a solver treats a
    NaN residual as an infinitely bad step (the network solver's Levenberg-Marquardt rejects the
    step; Tsai's MINPACK runs see a 1e6 px residual, which does the same) or, at its initial
    guess, as an error that names the dot. For kappa1 >= 0 there is no fold.

Parameters and Jacobians
    A camera's parameters in covariance and Jacobian order are :data:`CAMERA_PARAM_NAMES`: the
    pose (:data:`POSE_PARAM_NAMES`: a small rotation ``d`` of the camera frame, ``R' = exp([d]x)
    R``, then ``t``) and the intrinsics (:data:`INTRINSIC_NAMES`). :func:`project_points` returns
    ``d(u, v)`` with respect to the pose, the intrinsics and the world point, by the chain rule
    through ``d(X_d, Y_d)/d(X_u, Y_u) = A^-1``, ``A = L I + 2 L' d d^T`` (``L = 1 + kappa1 r_d^2``
    the radial factor, ``L' = dL / d(r_d^2)``, ``d = (X_d, Y_d)``), ``d(X_d, Y_d)/d kappa1 =
    -A^-1 (dL / d kappa1) d``; the second radial term changes only the radial factor ``L``, ``L'
    = kappa1 + 2 kappa2 r_d^2``, adds ``d(X_d, Y_d)/d kappa2 = -A^-1 r_d^4 d`` and the inversion.
    ``kappa2_per_mm4`` is the LAST intrinsic (index 4 of the intrinsics, 10 of the camera), so
    the one-term layout of the first ten parameters is unchanged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .conventions import image_centre_px
from .transforms import camera_centre_m, matrix_to_rotvec, rotvec_to_matrix

if TYPE_CHECKING:
    from typing import Any

#: Pose parameters, in the order of every camera Jacobian and covariance: a small rotation of the
#: camera frame about its own axes (``R' = exp([d]x) R``, rad), then ``t_cam_world_m`` (m).
POSE_PARAM_NAMES = ("rot_x_rad", "rot_y_rad", "rot_z_rad", "tx_m", "ty_m", "tz_m")
#: Intrinsic parameters of the kernel, in the order of every intrinsics block (``sx`` and the
#: pixel size are constants: coplanar data cannot determine them). ``kappa2_per_mm4`` (the second
#: radial term, lens model ``kappa1_kappa2``) is last: held at 0 with the one-term lens model.
INTRINSIC_NAMES = ("f_mm", "kappa1_per_mm2", "cx_px", "cy_px", "kappa2_per_mm4")
#: A camera's parameters: the layout of every (11, 11) camera covariance.
CAMERA_PARAM_NAMES = POSE_PARAM_NAMES + INTRINSIC_NAMES
#: Number of camera parameters (:data:`CAMERA_PARAM_NAMES`).
N_CAMERA_PARAMS = len(CAMERA_PARAM_NAMES)
_J_F, _J_K1, _J_CX, _J_CY, _J_K2 = (CAMERA_PARAM_NAMES.index(n) for n in INTRINSIC_NAMES)
#: The lens models of the survey's ``cameras[i].lens_model`` and the intrinsics each one fits.
LENS_MODELS = ("kappa1", "kappa1_kappa2")


def _frozen_array(a, shape) -> np.ndarray:
    arr = np.array(a, dtype=float).reshape(shape)
    arr.setflags(write=False)
    return arr


# ================================================================================ distortion
def _is_zero(k) -> bool:
    """True when a distortion coefficient (scalar or array) is zero everywhere."""
    k = np.asarray(k)
    return bool(k.ndim == 0 and float(k) == 0.0) or (k.ndim > 0 and not np.any(k))


def fold_s_mm2(kappa1_per_mm2: float | np.ndarray, kappa2_per_mm4: float | np.ndarray = 0.0) -> np.ndarray:
    """Squared distorted radius of the model's fold, ``s_fold`` mm^2 (module docstring); inf: none.

    The smallest positive root of ``1 + 3 kappa1 s + 5 kappa2 s^2``: ``2 / (-3 kappa1 +
    sqrt(9 kappa1^2 - 20 kappa2))`` where the root is real and the denominator positive.
    """
    k1 = np.asarray(kappa1_per_mm2, dtype=float)
    k2 = np.asarray(kappa2_per_mm4, dtype=float)
    disc = 9.0 * k1 * k1 - 20.0 * k2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = -3.0 * k1 + np.sqrt(np.where(disc >= 0, disc, 0.0))
        return np.where((disc >= 0) & (den > 0), 2.0 / np.where(den > 0, den, 1.0), np.inf)


def fold_radius_mm(kappa1_per_mm2: float | np.ndarray, kappa2_per_mm4: float | np.ndarray = 0.0) -> np.ndarray:
    """Distorted radius of the model's fold, mm; inf where there is none.

    One term: ``1 / sqrt(-3 kappa1)`` for kappa1 < 0. Two terms: ``sqrt(s_fold)``
    (:func:`fold_s_mm2`).
    """
    k = np.asarray(kappa1_per_mm2, dtype=float)
    if _is_zero(kappa2_per_mm4):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(k < 0, 1.0 / np.sqrt(np.where(k < 0, -3.0 * k, 1.0)), np.inf)
    return np.sqrt(fold_s_mm2(k, kappa2_per_mm4))


def _barrel_root(r_u: np.ndarray, k) -> np.ndarray:
    """Root of ``k r^3 + r = r_u`` for k > 0: Cardano, one Newton step."""
    s3k = np.sqrt(3.0 * k)
    r = (2.0 / s3k) * np.sinh(np.arcsinh(1.5 * s3k * r_u) / 3.0)
    r2 = r * r
    return r - (k * r2 * r + r - r_u) / (3.0 * k * r2 + 1.0)


def _pincushion_root(r_u: np.ndarray, k) -> np.ndarray:
    """Root on the branch through 0 of ``k r^3 + r = r_u`` for k < 0; NaN past the fold."""
    s3k = np.sqrt(-3.0 * k)
    with np.errstate(invalid="ignore"):
        r = (2.0 / s3k) * np.sin(np.arcsin(1.5 * s3k * r_u) / 3.0)  # arcsin(> 1) = NaN: past the fold
    r2 = r * r
    # Newton, damped where d r_u / d r_d -> 0 at the fold: never steps past the root
    return r - (k * r2 * r + r - r_u) / np.maximum(3.0 * k * r2 + 1.0, 0.5)


def _one_term_radius(r_u: np.ndarray, k: np.ndarray) -> np.ndarray:
    """:func:`distort_radius_mm` with one radial term (Cardano), elementwise over broadcast arrays."""
    if k.ndim == 0:
        kk = float(k)
        if kk > 0:
            return _barrel_root(r_u, kk)
        if kk < 0:
            return _pincushion_root(r_u, kk)
        return r_u.copy()
    r_u, k = np.broadcast_arrays(r_u, k)
    out = np.array(r_u, dtype=float)
    pos, neg = k > 0, k < 0
    if pos.any():
        out[pos] = _barrel_root(r_u[pos], k[pos])
    if neg.any():
        out[neg] = _pincushion_root(r_u[neg], k[neg])
    return out


_NEWTON_ITERATIONS = 60


def _two_term_radius(r_u: np.ndarray, k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """Root on the branch through 0 of ``r (1 + k1 r^2 + k2 r^4) = r_u``; NaN past the fold.

    Bracketed Newton (module docstring): the bracket is ``[0, hi]`` with ``hi`` the fold radius or,
    without a fold, ``r_u / L_min`` (``L_min`` = the least radial factor over s >= 0), started from
    the one-term root clipped into it; a step that leaves the bracket is replaced by bisection.
    """
    r_u, k1, k2 = (np.array(a, dtype=float) for a in np.broadcast_arrays(r_u, k1, k2))
    shape = r_u.shape
    r_u, k1, k2 = r_u.ravel(), k1.ravel(), k2.ravel()
    s_fold = fold_s_mm2(k1, k2)
    r_fold = np.sqrt(s_fold)
    with np.errstate(invalid="ignore", over="ignore"):
        ru_max = np.where(np.isfinite(s_fold), r_fold * (1.0 + k1 * s_fold + k2 * s_fold * s_fold), np.inf)
        # no fold: L(s) >= L_min > 0 for s >= 0 (k2 > 0: its minimum 1 - k1^2 / (4 k2) when k1 < 0)
        l_min = np.where((k2 > 0) & (k1 < 0), 1.0 - k1 * k1 / (4.0 * np.where(k2 > 0, k2, 1.0)), 1.0)
        l_min = np.where(k2 < 0, 1.0, np.minimum(l_min, 1.0))
        hi = np.where(np.isfinite(r_fold), r_fold, r_u / np.maximum(l_min, 1e-12))
    past = ~(r_u <= ru_max)  # NaN too
    lo = np.zeros_like(r_u)
    r = np.clip(np.nan_to_num(_one_term_radius(r_u, k1), nan=0.0, posinf=0.0), lo, hi)
    r = np.where(r > 0, r, 0.5 * hi)
    todo = ~past & (r_u > 0)
    out = np.where(r_u > 0, r, 0.0)
    idx = np.flatnonzero(todo)
    rr, ru_, a, b, lo_, hi_ = r[idx], r_u[idx], k1[idx], k2[idx], lo[idx], hi[idx]
    for _ in range(_NEWTON_ITERATIONS):
        s = rr * rr
        g = rr * (1.0 + a * s + b * s * s) - ru_
        gp = 1.0 + 3.0 * a * s + 5.0 * b * s * s
        lo_ = np.where(g < 0, rr, lo_)
        hi_ = np.where(g > 0, rr, hi_)
        with np.errstate(divide="ignore", invalid="ignore"):
            rn = rr - g / gp
        bad = ~((rn > lo_) & (rn < hi_)) | ~(gp > 0)
        rn = np.where(bad, 0.5 * (lo_ + hi_), rn)
        done = np.abs(rn - rr) <= 1e-15 * np.maximum(rr, 1e-300) + 1e-300
        rr = rn
        if done.all():
            break
    out[idx] = rr
    out[past] = np.nan
    return out.reshape(shape)


def distort_radius_mm(
    r_u_mm: np.ndarray, kappa1_per_mm2: float | np.ndarray, kappa2_per_mm4: float | np.ndarray = 0.0
) -> np.ndarray:
    """Distorted radius r_d from undistorted r_u: solves ``r_u = r_d (1 + kappa1 r_d^2 + kappa2 r_d^4)``.

    One term: closed form; two terms: bracketed Newton (module docstring). NaN past the fold.

    Args:
        r_u_mm: undistorted radii (any shape), mm on the sensor (any length unit with kappa1 in
            its inverse square).
        kappa1_per_mm2: Tsai's kappa1, mm^-2: a scalar or an array broadcasting with ``r_u_mm``.
        kappa2_per_mm4: the second radial term, mm^-4 (0: Tsai's one-term model).

    Returns:
        r_d, the broadcast shape, mm.
    """
    r_u = np.asarray(r_u_mm, dtype=float)
    k = np.asarray(kappa1_per_mm2, dtype=float)
    if _is_zero(kappa2_per_mm4):
        return _one_term_radius(r_u, k)
    return _two_term_radius(r_u, k, np.asarray(kappa2_per_mm4, dtype=float))


def distort_sensor_mm(
    x_u_mm: np.ndarray,
    y_u_mm: np.ndarray,
    kappa1_per_mm2: float | np.ndarray,
    kappa2_per_mm4: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undistorted sensor coordinates -> distorted ones (A.12-A.14 inverted), elementwise.

    Args:
        x_u_mm, y_u_mm: undistorted sensor coordinates (equal shapes), mm from the principal point.
        kappa1_per_mm2: scalar or broadcasting array, mm^-2.
        kappa2_per_mm4: scalar or broadcasting array, mm^-4 (0: one term).

    Returns:
        (X_d, Y_d, r_d^2), mm and mm^2; NaN past the fold.
    """
    ru2 = x_u_mm * x_u_mm + y_u_mm * y_u_mm
    k = np.asarray(kappa1_per_mm2, dtype=float)
    if k.ndim == 0 and _is_zero(kappa2_per_mm4):
        k = float(k)
        if k == 0.0:
            return x_u_mm, y_u_mm, ru2
    ru = np.sqrt(ru2)
    r = distort_radius_mm(ru, k, kappa2_per_mm4)
    s = np.where(ru > 0, r / np.where(ru > 0, ru, 1.0), 1.0)
    return s * x_u_mm, s * y_u_mm, r * r


def undistort_sensor_mm(
    x_d_mm: np.ndarray,
    y_d_mm: np.ndarray,
    kappa1_per_mm2: float | np.ndarray,
    kappa2_per_mm4: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Distorted sensor coordinates -> undistorted ones, ``X_u = X_d L(r_d^2)`` (closed form).

    Args:
        x_d_mm, y_d_mm: distorted sensor coordinates (equal shapes), mm from the principal point.
        kappa1_per_mm2: scalar or broadcasting array, mm^-2.
        kappa2_per_mm4: scalar or broadcasting array, mm^-4 (0: one term).

    Returns:
        (X_u, Y_u), mm; NaN past the fold (``r_d > r_d,fold``).
    """
    rd2 = x_d_mm * x_d_mm + y_d_mm * y_d_mm
    k = np.asarray(kappa1_per_mm2, dtype=float)
    if _is_zero(kappa2_per_mm4):
        s = 1.0 + k * rd2
        if np.any(k < 0):
            s = np.where(3.0 * k * rd2 < -1.0, np.nan, s)
        return x_d_mm * s, y_d_mm * s
    k2 = np.asarray(kappa2_per_mm4, dtype=float)
    s = 1.0 + k * rd2 + k2 * rd2 * rd2
    s = np.where(rd2 > fold_s_mm2(k, k2), np.nan, s)
    return x_d_mm * s, y_d_mm * s


# ================================================================================ projection
@dataclass(frozen=True, eq=False)
class Projection:
    """World points through the kernel (:func:`project_points`), with the Jacobians when asked.

    Attributes:
        uv_px: (N, 2) pixels; NaN where the point is not imaged (:attr:`valid` False).
        d_uv_d_camera: (N, 2, 11) d(u, v) / d(camera parameters) in :data:`CAMERA_PARAM_NAMES`
            order (None without ``jacobian``): the pose, a left rotation perturbation
            ``R' = exp([d]x) R`` (px / rad) and ``t`` (px / m), then the intrinsics.
        R_cam_world: (3, 3) or (N, 3, 3) the rotation the points went through (for
            :attr:`d_uv_d_point`).
    """

    uv_px: np.ndarray
    d_uv_d_camera: np.ndarray | None = None
    R_cam_world: np.ndarray | None = None

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: the point is imaged (in front of the camera and inside the fold)."""
        return np.isfinite(self.uv_px).all(axis=1)

    def _jac(self) -> np.ndarray:
        if self.d_uv_d_camera is None:
            raise ValueError("project_points(..., jacobian=True) computes the Jacobians")
        return self.d_uv_d_camera

    @property
    def d_uv_d_pose(self) -> np.ndarray:
        """(N, 2, 6) d(u, v) / d(d, t) in :data:`POSE_PARAM_NAMES` order (a view)."""
        return self._jac()[:, :, : len(POSE_PARAM_NAMES)]

    @property
    def d_uv_d_intrinsics(self) -> np.ndarray:
        """(N, 2, 5) d(u, v) / d(intrinsics) in :data:`INTRINSIC_NAMES` order (a view)."""
        return self._jac()[:, :, len(POSE_PARAM_NAMES) :]

    @property
    def d_uv_d_point(self) -> np.ndarray:
        """(N, 2, 3) d(u, v) / d(world point), px / m: ``d(u, v)/d t`` times ``R``."""
        G = self._jac()[:, :, 3:6]
        R = self.R_cam_world
        assert R is not None  # set whenever the Jacobians are
        if R.ndim == 2:
            return G @ R
        return G[:, :, 0:1] * R[:, None, 0] + G[:, :, 1:2] * R[:, None, 1] + G[:, :, 2:3] * R[:, None, 2]


def d_uv_d_sx(uv_px: np.ndarray, cx_px: float | np.ndarray, sx: float | np.ndarray) -> np.ndarray:
    """(N, 2, 1) d(u, v) / d sx at projected pixels ``uv_px`` (N, 2): ``u = sx x_d / dx' + Cx``
    gives ``(u - Cx) / sx``, v does not move. The kernel holds sx as a constant; the joint solve
    (a fitted or considered sx) and the floor propagation append this column."""
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    out = np.zeros((len(uv), 2, 1))
    out[:, 0, 0] = (uv[:, 0] - cx_px) / sx
    return out


def project_points(
    points_world_m: np.ndarray,
    R_cam_world: np.ndarray,
    t_cam_world_m: np.ndarray,
    intrinsics: np.ndarray,
    pixel_size_mm: np.ndarray,
    sx: float | np.ndarray = 1.0,
    *,
    jacobian: bool = False,
) -> Projection:
    """Project world points through Tsai's model, batched, optionally with the analytic Jacobian.

    Every argument is either one camera's (broadcast to all points) or per point, so one call
    projects the dots of many cameras (the network solver passes each dot's camera).

    Args:
        points_world_m: (N, 3) world points, m.
        R_cam_world: (3, 3) or (N, 3, 3) rotation world -> OpenCV camera frame.
        t_cam_world_m: (3,) or (N, 3), m.
        intrinsics: (5,) or (N, 5) in :data:`INTRINSIC_NAMES` order (f mm, kappa1 mm^-2, Cx px,
            Cy px, kappa2 mm^-4); (4,) or (N, 4) without kappa2 (then 0).
        pixel_size_mm: (2,) or (N, 2) effective pixel size (dx', dy), mm.
        sx: scalar or (N,) horizontal scale factor.
        jacobian: also compute the Jacobians (:class:`Projection`).

    Returns:
        :class:`Projection`; its Jacobians are NaN where the point is not imaged.
    """
    P = np.asarray(points_world_m, dtype=float).reshape(-1, 3)
    R = np.asarray(R_cam_world, dtype=float)
    t = np.asarray(t_cam_world_m, dtype=float)
    c = np.asarray(intrinsics, dtype=float)
    pix = np.asarray(pixel_size_mm, dtype=float)
    q = P @ R.T if R.ndim == 2 else np.einsum("kab,kb->ka", R, P)  # R p_w
    x, y, z = q[:, 0] + t[..., 0], q[:, 1] + t[..., 1], q[:, 2] + t[..., 2]
    f, k, cx, cy = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    k2 = c[..., 4] if c.shape[-1] > 4 else 0.0
    two_terms = not _is_zero(k2)
    dx, dy = pix[..., 0], pix[..., 1]
    iz = 1.0 / np.where(z > 0, z, np.nan)  # behind the camera: no image
    xn, yn = x * iz, y * iz
    xd, yd, rd2 = distort_sensor_mm(f * xn, f * yn, k, k2 if two_terms else 0.0)
    n = len(P)
    uv = np.empty((n, 2))
    uv[:, 0] = sx * xd / dx + cx
    uv[:, 1] = yd / dy + cy
    if not jacobian:
        return Projection(uv)
    # A = d(X_u, Y_u)/d(X_d, Y_d) = L I + 2 L' d d^T with the radial factor L = 1 + kappa1 r_d^2
    # (+ kappa2 r_d^4) and L' = dL / d(r_d^2); A^-1 = I / L - b d d^T
    if two_terms:
        L = 1.0 + k * rd2 + k2 * rd2 * rd2
        Lp = k + 2.0 * k2 * rd2
    else:
        L = 1.0 + k * rd2
        Lp = k
    ia = 1.0 / L
    b = 2.0 * Lp * ia / (L + 2.0 * Lp * rd2)
    bxy = b * xd * yd
    a00 = sx * (ia - b * xd * xd) / dx  # rows of A^-1 scaled to pixels
    a01 = -sx * bxy / dx
    a10 = -bxy / dy
    a11 = (ia - b * yd * yd) / dy
    J = np.empty((n, 2, len(CAMERA_PARAM_NAMES)))  # pose (6), then the intrinsics
    fz = f * iz
    # G = d(u, v)/d p_c = A^-1 f [[1/z, 0, -x/z^2], [0, 1/z, -y/z^2]]; d(u, v)/df = A^-1 (x/z, y/z)
    for row, (m0, m1) in enumerate(((a00, a01), (a10, a11))):
        jf = m0 * xn + m1 * yn
        g0, g1, g2 = m0 * fz, m1 * fz, -jf * fz
        J[:, row, 3] = g0
        J[:, row, 4] = g1
        J[:, row, 5] = g2
        # d p_c / d d = -[R p_w]x; for a row g of G, g (-[q]x) = (q x g)^T
        J[:, row, 0] = q[:, 1] * g2 - q[:, 2] * g1
        J[:, row, 1] = q[:, 2] * g0 - q[:, 0] * g2
        J[:, row, 2] = q[:, 0] * g1 - q[:, 1] * g0
        J[:, row, _J_F] = jf
    a_d = ia - b * rd2  # A^-1 d = a_d d
    dk = -rd2 * a_d  # d(X_d, Y_d)/d kappa1 = -A^-1 (dL / d kappa1) d = dk d, dL / d kappa1 = r_d^2
    J[:, 0, _J_K1] = sx * dk * xd / dx
    J[:, 1, _J_K1] = dk * yd / dy
    dk2 = dk * rd2  # dL / d kappa2 = r_d^4
    J[:, 0, _J_K2] = sx * dk2 * xd / dx
    J[:, 1, _J_K2] = dk2 * yd / dy
    J[:, 0, _J_CX] = 1.0
    J[:, 0, _J_CY] = 0.0
    J[:, 1, _J_CX] = 0.0
    J[:, 1, _J_CY] = 1.0
    return Projection(uv, J, R)


# ================================================================================ the camera
@dataclass(frozen=True, eq=False)
class TsaiCamera:
    """A calibrated (or planned) camera in Tsai's model. Immutable.

    Attributes:
        f_mm: effective focal length f, mm.
        kappa1_per_mm2: radial distortion kappa1, mm^-2 (Tsai's sign: > 0 is barrel).
        principal_point_px: (Cx, Cy), px, (0, 0) = centre of the top-left pixel.
        sx: horizontal uncertainty scale factor (1 for coplanar calibration).
        pixel_size_mm: effective pixel size (dx', dy), mm.
        image_size_wh: (W, H) in px.
        R_cam_world: (3, 3) rotation world -> OpenCV camera frame.
        t_cam_world_m: (3,) translation, metres: p_cam = R p_world + t.
        kappa2_per_mm4: second radial term, mm^-4 (lens model ``kappa1_kappa2``; 0: Tsai's one
            term), ``X_u = X_d (1 + kappa1 r_d^2 + kappa2 r_d^4)``.
    """

    f_mm: float
    kappa1_per_mm2: float
    principal_point_px: tuple[float, float]
    sx: float
    pixel_size_mm: tuple[float, float]
    image_size_wh: tuple[int, int]
    R_cam_world: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_cam_world_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    kappa2_per_mm4: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "f_mm", float(self.f_mm))
        object.__setattr__(self, "kappa1_per_mm2", float(self.kappa1_per_mm2))
        object.__setattr__(self, "kappa2_per_mm4", float(self.kappa2_per_mm4))
        object.__setattr__(self, "sx", float(self.sx))
        object.__setattr__(self, "principal_point_px", tuple(float(x) for x in self.principal_point_px))
        object.__setattr__(self, "pixel_size_mm", tuple(float(x) for x in self.pixel_size_mm))
        object.__setattr__(self, "image_size_wh", tuple(int(x) for x in self.image_size_wh))
        object.__setattr__(self, "R_cam_world", _frozen_array(self.R_cam_world, (3, 3)))
        object.__setattr__(self, "t_cam_world_m", _frozen_array(self.t_cam_world_m, (3,)))
        if not (np.isfinite(self.f_mm) and self.f_mm > 0):
            raise ValueError(f"f_mm must be positive, got {self.f_mm}")
        if min(self.pixel_size_mm) <= 0 or self.sx <= 0:
            raise ValueError("pixel_size_mm and sx must be positive")
        if min(self.image_size_wh) <= 0:
            raise ValueError("image_size_wh must be positive")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_pinhole(
        cls,
        *,
        f_mm: float,
        pixel_size_mm: Sequence[float],
        image_size_wh: Sequence[int],
        R_cam_world: np.ndarray,
        t_cam_world_m: np.ndarray,
        principal_point_px: Sequence[float] | None = None,
        kappa1_per_mm2: float = 0.0,
        sx: float = 1.0,
        kappa2_per_mm4: float = 0.0,
    ) -> TsaiCamera:
        """A camera with the principal point at the image centre unless given."""
        pp = image_centre_px(image_size_wh) if principal_point_px is None else principal_point_px
        return cls(
            f_mm=f_mm,
            kappa1_per_mm2=kappa1_per_mm2,
            principal_point_px=(pp[0], pp[1]),
            sx=sx,
            pixel_size_mm=(pixel_size_mm[0], pixel_size_mm[1]),
            image_size_wh=(image_size_wh[0], image_size_wh[1]),
            R_cam_world=R_cam_world,
            t_cam_world_m=t_cam_world_m,
            kappa2_per_mm4=kappa2_per_mm4,
        )

    def replace(self, **changes: Any) -> TsaiCamera:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    # ----------------------------------------------------------------- derived values
    @property
    def position_m(self) -> np.ndarray:
        """Camera centre in world coordinates (3,), metres."""
        return camera_centre_m(self.R_cam_world, self.t_cam_world_m)

    @property
    def fx_px(self) -> float:
        """Horizontal focal length in px: f sx / dx'."""
        return self.f_mm * self.sx / self.pixel_size_mm[0]

    @property
    def fy_px(self) -> float:
        """Vertical focal length in px: f / dy."""
        return self.f_mm / self.pixel_size_mm[1]

    @property
    def K_px(self) -> np.ndarray:
        """3x3 pinhole intrinsic matrix (no distortion) in the contract pixel convention."""
        cx, cy = self.principal_point_px
        return np.array([[self.fx_px, 0.0, cx], [0.0, self.fy_px, cy], [0.0, 0.0, 1.0]])

    @property
    def intrinsics(self) -> np.ndarray:
        """(5,) the kernel's intrinsics in :data:`INTRINSIC_NAMES` order."""
        return np.array([self.f_mm, self.kappa1_per_mm2, *self.principal_point_px, self.kappa2_per_mm4])

    @property
    def is_distorted(self) -> bool:
        """True when the lens has radial distortion (kappa1 or kappa2 nonzero)."""
        return self.kappa1_per_mm2 != 0.0 or self.kappa2_per_mm4 != 0.0

    @property
    def fold_radius_mm(self) -> float:
        """Distorted radius of the lens model's fold (inf: none), mm."""
        return float(fold_radius_mm(self.kappa1_per_mm2, self.kappa2_per_mm4))

    def pixels_within_fold(self, uv_px: np.ndarray, frac: float = 0.999) -> np.ndarray:
        """Pixels (N, 2) with those past the lens's fold (no ray: module docstring) moved toward
        the principal point onto ``frac`` of the fold's radius: the image border so treated
        bounds the part of the image that sees (the image rectangle within the fold's circle)."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        r_fold = self.fold_radius_mm
        if not np.isfinite(r_fold):
            return uv.copy()
        xy = self.pixel_to_sensor_distorted(uv)
        r = np.hypot(xy[:, 0], xy[:, 1])
        past = r > frac * r_fold
        if not past.any():
            return uv.copy()
        xy[past] *= (frac * r_fold / r[past])[:, None]
        return self.sensor_distorted_to_pixel(xy)

    # ----------------------------------------------------------------- projection
    def world_to_camera(self, points_world_m: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> OpenCV camera frame (N, 3), metres."""
        p = np.asarray(points_world_m, dtype=float).reshape(-1, 3)
        return p @ self.R_cam_world.T + self.t_cam_world_m

    def sensor_distorted_to_pixel(self, xy_d_mm: np.ndarray) -> np.ndarray:
        """Distorted sensor coordinates (N, 2) mm -> pixels (N, 2) (A.15, A.16)."""
        xy = np.asarray(xy_d_mm, dtype=float).reshape(-1, 2)
        cx, cy = self.principal_point_px
        return np.column_stack([self.sx * xy[:, 0] / self.pixel_size_mm[0] + cx, xy[:, 1] / self.pixel_size_mm[1] + cy])

    def pixel_to_sensor_distorted(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> distorted sensor coordinates (N, 2), mm."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        cx, cy = self.principal_point_px
        return np.column_stack(
            [(uv[:, 0] - cx) * self.pixel_size_mm[0] / self.sx, (uv[:, 1] - cy) * self.pixel_size_mm[1]]
        )

    def distort_sensor(self, xy_u_mm: np.ndarray) -> np.ndarray:
        """Undistorted sensor coordinates (N, 2) mm -> distorted (N, 2) mm (NaN past the fold)."""
        xy = np.asarray(xy_u_mm, dtype=float).reshape(-1, 2)
        xd, yd, _ = distort_sensor_mm(xy[:, 0], xy[:, 1], self.kappa1_per_mm2, self.kappa2_per_mm4)
        return np.column_stack([xd, yd])

    def undistort_sensor(self, xy_d_mm: np.ndarray) -> np.ndarray:
        """Distorted sensor coordinates (N, 2) mm -> undistorted (N, 2) mm (closed form; NaN past the fold)."""
        xy = np.asarray(xy_d_mm, dtype=float).reshape(-1, 2)
        return np.column_stack(undistort_sensor_mm(xy[:, 0], xy[:, 1], self.kappa1_per_mm2, self.kappa2_per_mm4))

    def project(self, points_world_m: np.ndarray) -> np.ndarray:
        """World points (N, 3) metres -> pixels (N, 2). NaN behind the camera or past the fold."""
        return self.project_with_jacobian(points_world_m, jacobian=False).uv_px

    def project_with_jacobian(self, points_world_m: np.ndarray, *, jacobian: bool = True) -> Projection:
        """:func:`project_points` for this camera (Jacobians with respect to its parameters)."""
        return project_points(
            points_world_m,
            self.R_cam_world,
            self.t_cam_world_m,
            self.intrinsics,
            self.pixel_size_mm,
            self.sx,
            jacobian=jacobian,
        )

    def undistort_pixels(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> the pixels a distortion-free camera (same K) would see, (N, 2)."""
        xy_u = self.undistort_sensor(self.pixel_to_sensor_distorted(uv_px))
        return self.sensor_distorted_to_pixel(xy_u)

    def distort_pixels(self, uv_undistorted_px: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`undistort_pixels`."""
        xy_u = self.pixel_to_sensor_distorted(uv_undistorted_px)
        return self.sensor_distorted_to_pixel(self.distort_sensor(xy_u))

    def pixel_rays_cam(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> unit ray directions (N, 3) in the OpenCV camera frame."""
        xy_u = self.undistort_sensor(self.pixel_to_sensor_distorted(uv_px))
        d = np.column_stack([xy_u, np.full(len(xy_u), self.f_mm)])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixel_rays_world(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> unit ray directions (N, 3) in the world frame (from position_m)."""
        return self.pixel_rays_cam(uv_px) @ self.R_cam_world

    def backproject_to_plane(self, uv_px: np.ndarray, z_m: float = 0.0) -> np.ndarray:
        """Pixels (N, 2) -> world points (N, 3) on the horizontal plane z = z_m (NaN if parallel/behind)."""
        c = self.position_m
        d = self.pixel_rays_world(uv_px)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z_m - c[2]) / d[:, 2]
        s = np.where(s > 0, s, np.nan)
        return c + d * s[:, None]

    # ----------------------------------------------------------------- OpenCV
    def to_opencv(self, n_samples: int = 41) -> tuple[np.ndarray, np.ndarray]:
        """Best-fit OpenCV model: (K (3, 3), dist (5,) = k1, k2, p1, p2, k3).

        Tsai's model is radial in the *distorted* radius; OpenCV's is a polynomial in the
        *undistorted* normalised radius. There is no exact conversion, so k1, k2, k3 are the
        least-squares fit of OpenCV's radial factor to Tsai's (one or two terms) over a grid of
        points covering the image (p1 = p2 = 0; pixels past a fold left out). K is exact. Without
        distortion the result is exact.
        """
        K = self.K_px
        dist = np.zeros(5)
        if not self.is_distorted:
            return K, dist
        w, h = self.image_size_wh
        uu, vv = np.meshgrid(np.linspace(-0.5, w - 0.5, n_samples), np.linspace(-0.5, h - 0.5, n_samples))
        xy_d = self.pixel_to_sensor_distorted(np.column_stack([uu.ravel(), vv.ravel()]))
        xy_u = self.undistort_sensor(xy_d)
        r_u2 = np.sum((xy_u / self.f_mm) ** 2, axis=1)
        r_d2 = np.sum((xy_d / self.f_mm) ** 2, axis=1)
        keep = r_u2 > 1e-12  # False for NaN (past the fold) too
        factor = np.sqrt(r_d2[keep] / r_u2[keep]) - 1.0  # x_d / x_u - 1
        A = np.column_stack([r_u2[keep], r_u2[keep] ** 2, r_u2[keep] ** 3])
        k1, k2, k3 = np.linalg.lstsq(A, factor, rcond=None)[0]
        dist[:] = [k1, k2, 0.0, 0.0, k3]
        return K, dist

    # ----------------------------------------------------------------- optimiser packing
    def perturbed(self, delta: np.ndarray) -> TsaiCamera:
        """This camera moved by ``delta`` (11,) in :data:`CAMERA_PARAM_NAMES` order ((10,): kappa2 kept).

        The rotation part is a left perturbation ``R' = exp([d]x) R`` (the frame of every camera
        Jacobian and covariance); the other parameters are added.
        """
        d = np.asarray(delta, dtype=float).ravel()
        if d.size == N_CAMERA_PARAMS - 1:
            d = np.append(d, 0.0)
        d = d.reshape(N_CAMERA_PARAMS)
        R = rotvec_to_matrix(d[:3]) @ self.R_cam_world if np.any(d[:3]) else self.R_cam_world
        f, k1, cx, cy, k2 = self.intrinsics + d[6:]
        return self.replace(
            R_cam_world=R,
            t_cam_world_m=self.t_cam_world_m + d[3:6],
            f_mm=f,
            kappa1_per_mm2=k1,
            principal_point_px=(cx, cy),
            kappa2_per_mm4=k2,
        )

    def to_params(self) -> np.ndarray:
        """(12,) vector: f_mm, kappa1, Cx, Cy, sx, rotvec (3, rad), t (3, m), kappa2."""
        return np.concatenate(
            [
                [self.f_mm, self.kappa1_per_mm2, *self.principal_point_px, self.sx],
                matrix_to_rotvec(self.R_cam_world),
                self.t_cam_world_m,
                [self.kappa2_per_mm4],
            ]
        )

    def from_params(self, params: np.ndarray) -> TsaiCamera:
        """Inverse of :meth:`to_params` (sensor constants and image size kept from self)."""
        p = np.asarray(params, dtype=float)
        return self.replace(
            f_mm=p[0],
            kappa1_per_mm2=p[1],
            principal_point_px=(p[2], p[3]),
            sx=p[4],
            R_cam_world=rotvec_to_matrix(p[5:8]),
            t_cam_world_m=p[8:11],
            kappa2_per_mm4=p[11] if p.size > 11 else self.kappa2_per_mm4,
        )

    def to_dict(self) -> dict:
        """JSON-ready dict of the model fields (docs/file_format.md result names; ``kappa2_per_mm4``
        only for a two-term lens)."""
        d = {
            "model": "tsai",
            "f_mm": self.f_mm,
            "kappa1_per_mm2": self.kappa1_per_mm2,
            "principal_point_px": list(self.principal_point_px),
            "sx": self.sx,
            "pixel_size_mm": list(self.pixel_size_mm),
            "image_size_px": list(self.image_size_wh),
            "R_cam_world": self.R_cam_world.tolist(),
            "t_cam_world_m": self.t_cam_world_m.tolist(),
            "position_m": self.position_m.tolist(),
            "K_px": self.K_px.tolist(),
            "f_px": self.fx_px,
        }
        if self.kappa2_per_mm4 != 0.0:
            d["kappa2_per_mm4"] = self.kappa2_per_mm4
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TsaiCamera:
        """Inverse of :meth:`to_dict` (extra keys ignored)."""
        return cls(
            f_mm=d["f_mm"],
            kappa1_per_mm2=d.get("kappa1_per_mm2", 0.0),
            principal_point_px=d["principal_point_px"],
            sx=d.get("sx", 1.0),
            pixel_size_mm=d["pixel_size_mm"],
            image_size_wh=d["image_size_px"],
            R_cam_world=d["R_cam_world"],
            t_cam_world_m=d["t_cam_world_m"],
            kappa2_per_mm4=d.get("kappa2_per_mm4") or 0.0,
        )
