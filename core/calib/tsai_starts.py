"""Starting points of Tsai's calibration (:mod:`core.calib.tsai`): the linear stages and the other starts.

Tsai 1987 / Lenz & Tsai 1988 (coplanar, sx = 1; equations in :mod:`core.calib.tsai`): the
radial-alignment stage for R, Tx, Ty and the linear (f, Tz) step; a homography start with f from
the orthogonality and equal norm of ``K^-1 h1, K^-1 h2`` (OpenCV's initialisation); the lens
guess; and, for non-coplanar points, a normalised DLT. Each start is a full parameter vector in
the camera kernel's order (:data:`core.geometry.camera_model.CAMERA_PARAM_NAMES`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry.camera_model import CAMERA_PARAM_NAMES, undistort_sensor_mm
from ..geometry.transforms import orthonormalize

if TYPE_CHECKING:
    from .tsai import TsaiOptions

_I_F = CAMERA_PARAM_NAMES.index("f_mm")


def _tsai_linear_rt(xy: np.ndarray, Xd: np.ndarray, Yd: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Tsai's radial-alignment stage (coplanar, sx = 1): returns (R (3, 3), Tx, Ty).

    ``xy`` (N, 2) plane coordinates (origin already moved so that Ty is not ~0), ``Xd, Yd`` the
    distorted sensor coordinates (mm) relative to the principal point.
    """
    A = np.column_stack([Yd * xy[:, 0], Yd * xy[:, 1], Yd, -Xd * xy[:, 0], -Xd * xy[:, 1]])
    sol, *_ = np.linalg.lstsq(A, Xd, rcond=None)
    r1p, r2p, txp, r4p, r5p = sol
    S = r1p**2 + r2p**2 + r4p**2 + r5p**2
    det = r1p * r5p - r4p * r2p
    if abs(det) > 1e-12 * max(S, 1e-300):
        Ty2 = (S - np.sqrt(max(S**2 - 4.0 * det**2, 0.0))) / (2.0 * det**2)
    else:  # a full row or column of C is zero (Tsai 1987, footnote): Ty^2 = 1 / (sum of the rest)
        nz = [v for v in (r1p, r2p, r4p, r5p) if abs(v) > 1e-12 * np.sqrt(S)]
        Ty2 = 1.0 / float(np.sum(np.square(nz)))
    Ty = np.sqrt(Ty2)
    # sign of Ty: the point farthest from the image centre must image on the same side
    i = int(np.argmax(Xd**2 + Yd**2))
    r1, r2, tx, r4, r5 = r1p * Ty, r2p * Ty, txp * Ty, r4p * Ty, r5p * Ty
    xc = r1 * xy[i, 0] + r2 * xy[i, 1] + tx
    yc = r4 * xy[i, 0] + r5 * xy[i, 1] + Ty
    if np.sign(xc) != np.sign(Xd[i]) or np.sign(yc) != np.sign(Yd[i]):
        Ty = -Ty
        r1, r2, tx, r4, r5 = -r1, -r2, -tx, -r4, -r5
    r3 = np.sqrt(max(1.0 - r1**2 - r2**2, 0.0))
    r6 = -np.sign(r1 * r4 + r2 * r5) * np.sqrt(max(1.0 - r4**2 - r5**2, 0.0))
    row1 = np.array([r1, r2, r3])
    row2 = np.array([r4, r5, r6])
    R = orthonormalize(np.vstack([row1, row2, np.cross(row1, row2)]))
    return R, float(tx), float(Ty)


def _f_tz_linear(
    R: np.ndarray, tx: float, ty: float, xy: np.ndarray, Xd: np.ndarray, Yd: np.ndarray
) -> tuple[float, float]:
    """Tsai's linear estimate of (f, Tz), both image axes (sx = 1)."""
    xi = R[0, 0] * xy[:, 0] + R[0, 1] * xy[:, 1] + tx
    yi = R[1, 0] * xy[:, 0] + R[1, 1] * xy[:, 1] + ty
    wi = R[2, 0] * xy[:, 0] + R[2, 1] * xy[:, 1]
    A = np.vstack([np.column_stack([yi, -Yd]), np.column_stack([xi, -Xd])])
    b = np.concatenate([wi * Yd, wi * Xd])
    (f, tz), *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(f), float(tz)


def _homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Normalised DLT homography (3, 3) mapping src (N, 2) to dst (N, 2)."""

    def norm(p):
        c = p.mean(0)
        s = np.sqrt(2.0) / max(np.mean(np.linalg.norm(p - c, axis=1)), 1e-300)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    Ts, Td = norm(src), norm(dst)
    s = (np.column_stack([src, np.ones(len(src))]) @ Ts.T)[:, :2]
    d = (np.column_stack([dst, np.ones(len(dst))]) @ Td.T)[:, :2]
    n = len(s)
    A = np.zeros((2 * n, 9))
    A[0::2, 0:2], A[0::2, 2] = s, 1.0
    A[0::2, 6:8], A[0::2, 8] = -d[:, :1] * s, -d[:, 0]
    A[1::2, 3:5], A[1::2, 5] = s, 1.0
    A[1::2, 6:8], A[1::2, 8] = -d[:, 1:] * s, -d[:, 1]
    H = np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 3)
    return np.linalg.inv(Td) @ H @ Ts


def _f_from_homography(H: np.ndarray) -> float | None:
    """Focal length (H's output units) from the orthogonality and equal norm of K^-1 h1, K^-1 h2."""
    (a1, b1, c1), (a2, b2, c2) = H[:, 0], H[:, 1]
    A = np.array([a1 * a2 + b1 * b2, a1**2 + b1**2 - a2**2 - b2**2])
    y = -np.array([c1 * c2, c1**2 - c2**2])
    den = float(A @ A)
    if den <= 0:
        return None
    inv_f2 = float(A @ y) / den
    if not np.isfinite(inv_f2) or inv_f2 <= 0:
        return None
    return float(1.0 / np.sqrt(inv_f2))


def _pose_from_homography(H: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of the plane z = 0 from a plane -> sensor (mm) homography and f."""
    M = np.diag([1.0 / f, 1.0 / f, 1.0]) @ H
    lam = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
    if lam * M[2, 2] < 0:
        lam = -lam
    r1, r2 = lam * M[:, 0], lam * M[:, 1]
    R = orthonormalize(np.column_stack([r1, r2, np.cross(r1, r2)]))
    return R, lam * M[:, 2]


def _initial_starts(P, uv, pix, z0, cx0, cy0, k0, o: TsaiOptions) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Starting points (label, R, full params): Tsai's linear chain, homography, lens guess."""
    dx, dy = pix
    Xd = (uv[:, 0] - cx0) * dx
    Yd = (uv[:, 1] - cy0) * dy
    Xu, Yu = undistort_sensor_mm(Xd, Yd, k0)
    xy = P[:, :2]
    starts: list[tuple[str, np.ndarray, np.ndarray]] = []

    def add(label, R, t_plane, f):
        t = np.asarray(t_plane, dtype=float) - z0 * R[:, 2]  # plane z = z0 -> world frame
        c = -R.T @ t
        for _, R2, p2 in starts:  # merge near-duplicates (2% in f and in the camera centre)
            c2 = -R2.T @ p2[3:6]
            if abs(f - p2[_I_F]) < 0.02 * f and np.linalg.norm(c - c2) < 0.02 * np.linalg.norm(c2 - P.mean(0)):
                return
        starts.append((label, R, np.array([0, 0, 0, *t, f, k0, cx0, cy0], dtype=float)))

    with np.errstate(all="ignore"):
        # Tsai chain: linear R, Tx, Ty (origin moved off the row v = Cy), then linear f, Tz
        io = int(np.argmax(np.abs(Yu)))
        xy_s = xy - xy[io]
        try:
            R, tx, ty = _tsai_linear_rt(xy_s, Xu, Yu)
            f, tz = _f_tz_linear(R, tx, ty, xy_s, Xu, Yu)
            if f < 0:  # the other root of r3 (Tsai 1987): r3, r6, r7, r8 change sign
                R = R * np.array([[1, 1, -1], [1, 1, -1], [-1, -1, 1]])
                f, tz = _f_tz_linear(R, tx, ty, xy_s, Xu, Yu)
            if np.isfinite(f) and f > 0 and tz > 0:
                add("tsai", R, np.array([tx, ty, tz]) - R[:, :2] @ xy[io], f)
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError):
            pass
        # homography: f from the orthogonality of K^-1 h1, K^-1 h2; and the lens guess
        try:
            H = _homography(xy, np.column_stack([Xu, Yu]))
            for label, fv in (("homography", _f_from_homography(H)), ("f_guess", o.focal_length_mm)):
                if fv is not None and np.isfinite(fv) and fv > 0:
                    Rh, th = _pose_from_homography(H, float(fv))
                    if np.all(np.isfinite(th)) and np.all(np.isfinite(Rh)):
                        add(label, Rh, th, float(fv))
        except (np.linalg.LinAlgError, ValueError):
            pass
    return starts


def _dlt_starts(P, uv, pix, cx0, cy0, k0, o: TsaiOptions) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Non-coplanar start: normalised DLT world -> sensor mm (about the principal point), then
    RQ: ``M[:, :3] = K R`` with K upper triangular; f = mean of K's diagonal (sx = 1, no skew)."""
    dx, dy = pix
    Xd = (uv[:, 0] - cx0) * dx
    Yd = (uv[:, 1] - cy0) * dy
    x = np.column_stack(undistort_sensor_mm(Xd, Yd, k0))
    c3, c2 = P.mean(0), x.mean(0)
    s3 = np.sqrt(3.0) / np.mean(np.linalg.norm(P - c3, axis=1))
    s2 = np.sqrt(2.0) / np.mean(np.linalg.norm(x - c2, axis=1))
    T3 = np.diag([s3, s3, s3, 1.0])
    T3[:3, 3] = -s3 * c3
    T2 = np.diag([s2, s2, 1.0])
    T2[:2, 2] = -s2 * c2
    Pn = np.column_stack([(P - c3) * s3, np.ones(len(P))])
    xn = (x - c2) * s2
    A = np.zeros((2 * len(P), 12))
    A[0::2, 0:4] = Pn
    A[0::2, 8:12] = -xn[:, :1] * Pn
    A[1::2, 4:8] = Pn
    A[1::2, 8:12] = -xn[:, 1:] * Pn
    M = np.linalg.inv(T2) @ np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 4) @ T3
    if np.mean(P @ M[2, :3] + M[2, 3]) < 0:  # points in front: positive depth
        M = -M
    # RQ decomposition of M[:, :3] via QR of the flipped transpose
    F = np.flipud(np.eye(3))
    Q, Rr = np.linalg.qr((F @ M[:, :3]).T)
    K = F @ Rr.T @ F
    R = F @ Q.T
    D = np.diag(np.sign(np.diag(K)))
    K, R = K @ D, D @ R
    scale = K[2, 2]
    if not np.isfinite(scale) or abs(scale) < 1e-300:
        return []
    K = K / scale
    t = np.linalg.solve(K, M[:, 3] / scale)
    if np.linalg.det(R) < 0:
        R, t = -R, -t
    f = 0.5 * (K[0, 0] + K[1, 1])
    if not (np.isfinite(f) and f > 0):
        return []
    R = orthonormalize(R)
    out = [("dlt", R, np.array([0, 0, 0, *t, f, k0, cx0, cy0], dtype=float))]
    if o.focal_length_mm:
        a = float(o.focal_length_mm) / f
        depth = float(np.mean((P @ R.T + t)[:, 2]))
        tg = t + np.array([0.0, 0.0, (a - 1.0) * depth])
        out.append(("f_guess", R, np.array([0, 0, 0, *tg, o.focal_length_mm, k0, cx0, cy0], dtype=float)))
    return out
