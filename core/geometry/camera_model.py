"""The Tsai camera model (Tsai 1987; Lenz & Tsai 1988; Olsen & Hoover 2001 appendix A.1-A.17).

World point -> pixel::

    p_c = R_cam_world @ p_w + t_cam_world_m                      (A.3)
    X_u = f x_c / z_c,  Y_u = f y_c / z_c          [mm, sensor]  (A.10, A.11)
    X_u = X_d (1 + kappa1 r_d^2),  r_d^2 = X_d^2 + Y_d^2          (A.12-A.14)
    u = sx X_d / dx' + Cx,  v = Y_d / dy + Cy         [px]        (A.15-A.17)

Pixel convention, frames and units: see :mod:`core.geometry.conventions`. ``(dx', dy)`` is the
effective pixel size ``pixel_size_mm`` (frame-grabber scaling included) and ``(Cx, Cy)`` the
principal point ``principal_point_px`` with (0, 0) at the centre of the top-left pixel.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .conventions import image_centre_px
from .transforms import camera_centre_m, matrix_to_rotvec, rotvec_to_matrix

_NEWTON_ITERATIONS = 30


def _frozen_array(a, shape) -> np.ndarray:
    arr = np.array(a, dtype=float).reshape(shape)
    arr.setflags(write=False)
    return arr


def distort_radius_mm(r_u_mm: np.ndarray, kappa1_per_mm2: float) -> np.ndarray:
    """Distorted radius r_d from undistorted r_u: solves ``r_u = r_d (1 + kappa1 r_d^2)``.

    Newton's method, vectorised; for kappa1 > 0 the root is unique and convergence monotone.
    For kappa1 < 0 radii beyond the model's fold (r_u > 2 / (3 sqrt(-3 kappa1))) have no
    solution: they return NaN.

    Args:
        r_u_mm: undistorted radii (any shape), mm on the sensor.
        kappa1_per_mm2: Tsai's kappa1, mm^-2.
    """
    r_u = np.asarray(r_u_mm, dtype=float)
    k = float(kappa1_per_mm2)
    if k == 0.0:
        return r_u.copy()
    r = r_u.copy() if k > 0 else r_u.copy()
    for _ in range(_NEWTON_ITERATIONS):
        f = k * r**3 + r - r_u
        df = 3.0 * k * r**2 + 1.0
        step = f / df
        r = r - step
        if np.all(np.abs(step) < 1e-15 * (1.0 + np.abs(r))):
            break
    if k < 0:
        r_max = 1.0 / np.sqrt(-3.0 * k)  # d r_u / d r_d = 0 here
        bad = (r > r_max) | ~np.isfinite(r) | (np.abs(k * r**3 + r - r_u) > 1e-9 * (1 + r_u))
        r = np.where(bad, np.nan, r)
    return r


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
    """

    f_mm: float
    kappa1_per_mm2: float
    principal_point_px: tuple[float, float]
    sx: float
    pixel_size_mm: tuple[float, float]
    image_size_wh: tuple[int, int]
    R_cam_world: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_cam_world_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "f_mm", float(self.f_mm))
        object.__setattr__(self, "kappa1_per_mm2", float(self.kappa1_per_mm2))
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
        pixel_size_mm,
        image_size_wh,
        R_cam_world,
        t_cam_world_m,
        principal_point_px=None,
        kappa1_per_mm2: float = 0.0,
        sx: float = 1.0,
    ) -> TsaiCamera:
        """A camera with the principal point at the image centre unless given."""
        pp = image_centre_px(tuple(image_size_wh)) if principal_point_px is None else principal_point_px
        return cls(
            f_mm=f_mm,
            kappa1_per_mm2=kappa1_per_mm2,
            principal_point_px=pp,
            sx=sx,
            pixel_size_mm=pixel_size_mm,
            image_size_wh=image_size_wh,
            R_cam_world=R_cam_world,
            t_cam_world_m=t_cam_world_m,
        )

    def replace(self, **changes) -> TsaiCamera:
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
        """Undistorted sensor coordinates (N, 2) mm -> distorted (N, 2) mm (NaN past a fold)."""
        xy = np.asarray(xy_u_mm, dtype=float).reshape(-1, 2)
        if self.kappa1_per_mm2 == 0.0:
            return xy.copy()
        r_u = np.hypot(xy[:, 0], xy[:, 1])
        r_d = distort_radius_mm(r_u, self.kappa1_per_mm2)
        scale = np.where(r_u > 0, r_d / np.where(r_u > 0, r_u, 1.0), 1.0)
        return xy * scale[:, None]

    def undistort_sensor(self, xy_d_mm: np.ndarray) -> np.ndarray:
        """Distorted sensor coordinates (N, 2) mm -> undistorted (N, 2) mm (closed form)."""
        xy = np.asarray(xy_d_mm, dtype=float).reshape(-1, 2)
        r2 = np.sum(xy**2, axis=1, keepdims=True)
        return xy * (1.0 + self.kappa1_per_mm2 * r2)

    def project(self, points_world_m: np.ndarray) -> np.ndarray:
        """World points (N, 3) metres -> pixels (N, 2). Points behind the camera give NaN."""
        pc = self.world_to_camera(points_world_m)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy_u = self.f_mm * pc[:, :2] / z[:, None]
        xy_u[z <= 0] = np.nan
        return self.sensor_distorted_to_pixel(self.distort_sensor(xy_u))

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
        least-squares fit of OpenCV's radial factor to Tsai's over a grid of points covering
        the image (p1 = p2 = 0). K is exact. With kappa1 = 0 the result is exact.
        """
        K = self.K_px
        dist = np.zeros(5)
        if self.kappa1_per_mm2 == 0.0:
            return K, dist
        w, h = self.image_size_wh
        uu, vv = np.meshgrid(np.linspace(-0.5, w - 0.5, n_samples), np.linspace(-0.5, h - 0.5, n_samples))
        xy_d = self.pixel_to_sensor_distorted(np.column_stack([uu.ravel(), vv.ravel()]))
        xy_u = self.undistort_sensor(xy_d)
        r_u2 = np.sum((xy_u / self.f_mm) ** 2, axis=1)
        r_d2 = np.sum((xy_d / self.f_mm) ** 2, axis=1)
        keep = r_u2 > 1e-12
        factor = np.sqrt(r_d2[keep] / r_u2[keep]) - 1.0  # x_d / x_u - 1
        A = np.column_stack([r_u2[keep], r_u2[keep] ** 2, r_u2[keep] ** 3])
        k1, k2, k3 = np.linalg.lstsq(A, factor, rcond=None)[0]
        dist[:] = [k1, k2, 0.0, 0.0, k3]
        return K, dist

    # ----------------------------------------------------------------- optimiser packing
    def to_params(self) -> np.ndarray:
        """(13,) vector: f_mm, kappa1, Cx, Cy, sx, rotvec (3, rad), t (3, m)."""
        return np.concatenate(
            [
                [self.f_mm, self.kappa1_per_mm2, *self.principal_point_px, self.sx],
                matrix_to_rotvec(self.R_cam_world),
                self.t_cam_world_m,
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
        )

    def to_dict(self) -> dict:
        """JSON-ready dict of the model fields (CONTRACT.md result names)."""
        return {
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
        }

    @classmethod
    def from_dict(cls, d: dict) -> TsaiCamera:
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
        )
