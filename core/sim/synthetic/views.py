"""Synthetic single views: a camera, a dot grid on the floor and its exact projection."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...geometry.camera_model import TsaiCamera
from ...geometry.conventions import image_centre_px
from ...geometry.transforms import look_at_cv
from ...target import GridSpec

if TYPE_CHECKING:
    from ...hints import ArrayLike, Seed


def rng_from(seed_or_rng: Seed) -> np.random.Generator:
    """A Generator from an int seed or an existing Generator (never from global state)."""
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    if seed_or_rng is None:
        raise ValueError("pass an explicit seed: synthetic data must be reproducible")
    return np.random.default_rng(int(seed_or_rng))


@dataclass(frozen=True, eq=False)
class SyntheticView:
    """A ground-truth view: camera, grid and the exact pixels of every grid dot (row-major)."""

    camera: TsaiCamera
    grid: GridSpec
    points_world_m: np.ndarray  # (N, 3)
    points_px: np.ndarray  # (N, 2) exact (noise-free) projections


def oblique_camera_looking_at(
    target_m: ArrayLike,
    *,
    distance_m: float,
    elevation_deg: float,
    azimuth_deg: float,
    f_mm: float = 6.0,
    pixel_size_mm: tuple[float, float] = (0.0074, 0.0074),
    image_size_wh: tuple[int, int] = (640, 480),
    kappa1_per_mm2: float = 0.0,
    principal_point_px: tuple[float, float] | None = None,
    roll_deg: float = 0.0,
    sx: float = 1.0,
) -> TsaiCamera:
    """A camera ``distance_m`` from ``target_m``, raised ``elevation_deg`` above the floor plane,
    at compass ``azimuth_deg`` (counter-clockwise from +X), looking at the target."""
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    tgt = np.asarray(target_m, dtype=float).reshape(3)
    pos = tgt + distance_m * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    R, t = look_at_cv(pos, tgt, roll_deg)
    return TsaiCamera.from_pinhole(
        f_mm=f_mm,
        pixel_size_mm=pixel_size_mm,
        image_size_wh=image_size_wh,
        R_cam_world=R,
        t_cam_world_m=t,
        principal_point_px=principal_point_px,
        kappa1_per_mm2=kappa1_per_mm2,
        sx=sx,
    )


def random_oblique_view(
    rng: Seed,
    *,
    rows: int = 6,
    cols: int = 8,
    pitch_m: tuple[float, float] = (0.382, 0.510),
    distance_range_m: tuple[float, float] = (3.0, 6.0),
    elevation_range_deg: tuple[float, float] = (35.0, 60.0),
    f_mm: float = 6.0,
    pixel_size_mm: tuple[float, float] = (0.0074, 0.0074),
    image_size_wh: tuple[int, int] = (640, 480),
    kappa1_range_per_mm2: tuple[float, float] = (0.0, 0.0),
    pp_jitter_px: float = 0.0,
    fill_fraction: float = 0.9,
    max_tries: int = 200,
    sx: float = 1.0,
) -> SyntheticView:
    """A random oblique camera whose image contains the whole rows x cols grid.

    The grid is centred at the world origin (row steps along +Y by ``pitch_m[0]``, column
    steps along +X by ``pitch_m[1]``); the camera looks at a point jittered around the grid
    centre. Retries until every dot lies inside ``fill_fraction`` of the image. ``sx``: the
    camera's pixel aspect (Tsai's horizontal scale factor; 1 = square pixels).
    """
    rng = rng_from(rng)
    row_step = (0.0, float(pitch_m[0]))
    col_step = (float(pitch_m[1]), 0.0)
    origin = (-(cols - 1) * col_step[0] / 2.0, -(rows - 1) * row_step[1] / 2.0)
    grid = GridSpec(rows, cols, origin, row_step, col_step)
    pts = grid.points_world_m()
    w, h = image_size_wh
    for _ in range(max_tries):
        d = rng.uniform(*distance_range_m)
        el = rng.uniform(*elevation_range_deg)
        az = rng.uniform(0.0, 360.0)
        k1 = rng.uniform(*kappa1_range_per_mm2)
        look = np.array([rng.normal(0, 0.1), rng.normal(0, 0.1), 0.0])
        cx, cy = image_centre_px(tuple(image_size_wh))
        pp = (cx + rng.normal(0, pp_jitter_px), cy + rng.normal(0, pp_jitter_px)) if pp_jitter_px else None
        cam = oblique_camera_looking_at(
            look,
            distance_m=d,
            elevation_deg=el,
            azimuth_deg=az,
            f_mm=f_mm,
            pixel_size_mm=pixel_size_mm,
            image_size_wh=image_size_wh,
            kappa1_per_mm2=k1,
            principal_point_px=pp,
            roll_deg=float(rng.normal(0, 5.0)),
            sx=sx,
        )
        uv = cam.project(pts)
        mx, my = (1 - fill_fraction) / 2 * w, (1 - fill_fraction) / 2 * h
        if np.all(np.isfinite(uv)) and np.all(
            (uv[:, 0] > mx) & (uv[:, 0] < w - mx) & (uv[:, 1] > my) & (uv[:, 1] < h - my)
        ):
            return SyntheticView(cam, grid, pts, uv)
    raise RuntimeError("could not place a camera that sees the whole grid; widen the ranges")


def add_pixel_noise(points_px: np.ndarray, sigma_px: float, rng: Seed) -> np.ndarray:
    """Isotropic Gaussian pixel noise (N, 2) with std ``sigma_px`` per axis."""
    rng = rng_from(rng)
    p = np.asarray(points_px, dtype=float)
    return p + rng.normal(0.0, sigma_px, size=p.shape)


def points_survey_dict(n: int = 2, seed: int = 60, *, sigma_px: float = 0.05) -> dict:
    """A ``domino-survey/1`` dict of measured dots and no photos: ``n`` cameras ``cam00`` ...,
    each a :func:`random_oblique_view` (4 x 5 dots, seed ``seed + i``) with ``sigma_px`` of pixel
    noise (seed ``i``), 640 x 480 px, 7.4 um pixels, 6 mm lens; each solves per camera in about a
    second (the panel's and the command line's quick cases)."""
    cams = []
    for i in range(n):
        v = random_oblique_view(seed + i, rows=4, cols=5, kappa1_range_per_mm2=(0.002, 0.004))
        cams.append(
            {
                "name": f"cam{i:02d}",
                "points_px": add_pixel_noise(v.points_px, sigma_px, i).tolist(),
                "image_size_px": [640, 480],
                "pixel_size_mm": [0.0074, 0.0074],
                "focal_length_mm": 6.0,
                "grid": v.grid.to_dict(),
            }
        )
    return {"format": "domino-survey/1", "cameras": cams}
