"""A second, independent renderer of dot-grid photos: forward projection and exact-area scan conversion.

:mod:`core.sim.synthetic.images` renders by pulling every pixel back onto the floor (Tsai's
closed-form inverse) and point-sampling the scene with jittered samples; blur is a Gaussian, the
sensor linear with Gaussian noise. Grid-finder accuracy measured only on those photos could fit
that renderer's habits. This module makes photos another way, the way a camera does:

* Geometry is pushed FORWARD: every outline (sheet, dots, objects on the desk) is densified to
  pieces under 0.5 px in the image and projected through a pinhole with Brown-Conrady
  distortion (k1, k2 radial, p1, p2 tangential: not Tsai's kappa1), from a sheet that may be
  CURLED (a cylindrical bend, as paper on a clipboard or a desk).
* Pixels are the EXACT area of each polygon inside them (a box pixel aperture): the signed
  edge-area accumulation of font rasterisers (each edge piece adds dy (1 - x_mid) to its cell
  and dy x_mid to the next; a running sum along each row gives the coverage), no sampling.
* Optics: a defocus pillbox (its kernel integrated on a 16x finer grid) convolved with a
  Gaussian, and optionally a linear motion blur; vignetting and a light gradient.
* Sensor: photon shot noise (Poisson, a full well of thousands of electrons), read noise, pixel
  response non-uniformity, optionally a Bayer colour filter array demosaiced by OpenCV, white
  balance, the sRGB tone curve, 8-bit quantisation and JPEG (4:2:0 chroma).

Truth is the projection of each dot's 3-D centre (on the curled sheet) through the same camera:
what calibration needs, and not the centroid of any image region. Pixel (0, 0) is the centre of
the top-left pixel (:mod:`core.geometry.conventions`).

Typical use::

    photo = raster_photo(4, 3, RASTER_CONDITIONS["camera"], rng=3)
    photo.image      # (480, 640, 3) uint8 BGR, decoded from JPEG
    photo.points_px  # (12, 2) exact dot centres, row-major over (r, c)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ...geometry.transforms import look_at_cv
from ...target import DominoTarget
from .views import rng_from

if TYPE_CHECKING:
    from collections.abc import Iterable
    from typing import Any

    from ...hints import Seed

__all__ = [
    "RASTER_CONDITIONS",
    "BrownCamera",
    "RasterConditions",
    "RasterPhoto",
    "area_coverage",
    "raster_photo",
]

#: A printed sheet of dark squares (30 mm, 60 mm pitch: the photos of tests/data/real_photos).
_SHEET = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")


# --------------------------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BrownCamera:
    """A pinhole with Brown-Conrady distortion (OpenCV's k1, k2, p1, p2 on normalised coords).

    Attributes:
        K_px: (3, 3) intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], px.
        dist: (k1, k2, p1, p2).
        R_cam_world: (3, 3) world -> camera rotation (OpenCV camera frame).
        t_cam_world_m: (3,) world -> camera translation, m.
        image_size_wh: (W, H) px.
    """

    K_px: np.ndarray
    dist: tuple
    R_cam_world: np.ndarray
    t_cam_world_m: np.ndarray
    image_size_wh: tuple

    def project(self, pts_world_m: np.ndarray) -> np.ndarray:
        """World points (N, 3) m -> distorted pixels (N, 2); NaN behind the camera."""
        P = np.asarray(pts_world_m, float) @ self.R_cam_world.T + self.t_cam_world_m
        z = P[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = P[:, 0] / z, P[:, 1] / z
        k1, k2, p1, p2 = self.dist
        r2 = x * x + y * y
        radial = 1.0 + k1 * r2 + k2 * r2 * r2
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        K = self.K_px
        uv = np.column_stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]])
        uv[~(z > 0)] = np.nan
        return uv


# --------------------------------------------------------------------------------------------
# Exact-area scan conversion
# --------------------------------------------------------------------------------------------
def area_coverage(polygons_px: Iterable[np.ndarray], shape_hw: tuple[int, int]) -> np.ndarray:
    """Exact area of the union of disjoint simple polygons inside each pixel (a box aperture).

    Every edge is split where it crosses a pixel boundary; a piece inside one pixel of signed
    height dy and mean x fraction xm (of that pixel) adds dy (1 - xm) to the pixel's cell of an
    accumulation buffer and dy xm to the next cell; the running sum along each row is the
    covered area. Exact for straight edges (float64 round-off); pieces outside the image still
    carry their area to the pixels on their right.

    Args:
        polygons_px: sequence of (K_i, 2) vertex arrays (u, v) px, any orientation, closed
            implicitly. They must not overlap each other (their areas add).
        shape_hw: (H, W) of the image.

    Returns:
        (H, W) float64 coverage in [0, 1].
    """
    H, W = shape_hw
    segs = []
    for poly in polygons_px:
        p = np.asarray(poly, float) + 0.5  # pixel i covers [i, i + 1) in these coordinates
        if len(p) < 3 or not np.all(np.isfinite(p)):
            continue
        area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        if area2 < 0:
            p = p[::-1]  # one orientation for all: the signs of dy agree
        q = np.roll(p, -1, axis=0)
        # split every edge into pieces shorter than half a pixel: each then crosses at most one
        # vertical and one horizontal pixel boundary
        n = np.maximum(1, np.ceil(np.max(np.abs(q - p), axis=1) / 0.5).astype(np.int64))
        f = np.repeat(np.arange(len(p)), n)
        k = np.arange(f.size) - np.repeat(np.cumsum(n) - n, n)
        t0 = k / n[f]
        t1 = (k + 1) / n[f]
        d = q[f] - p[f]
        segs.append(np.concatenate([p[f] + t0[:, None] * d, p[f] + t1[:, None] * d], axis=1))
    acc = np.zeros((H, W + 2))
    if not segs:
        return np.zeros((H, W))
    S = np.concatenate(segs)
    a, b = S[:, :2], S[:, 2:]
    d = b - a
    ts = [np.zeros(len(S)), np.ones(len(S))]
    for ax in (0, 1):
        lo, hi = np.floor(np.minimum(a[:, ax], b[:, ax])), np.floor(np.maximum(a[:, ax], b[:, ax]))
        cross = hi > lo
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross, (hi - a[:, ax]) / d[:, ax], 0.0)
        ts.append(np.clip(t, 0.0, 1.0))
    T = np.sort(np.stack(ts, axis=1), axis=1)  # (N, 4): up to three pieces per segment
    for j in range(3):
        t0, t1 = T[:, j], T[:, j + 1]
        keep = t1 > t0
        if not keep.any():
            continue
        P0 = a[keep] + t0[keep, None] * d[keep]
        P1 = a[keep] + t1[keep, None] * d[keep]
        mid = 0.5 * (P0 + P1)
        cx, cy = np.floor(mid[:, 0]).astype(np.int64), np.floor(mid[:, 1]).astype(np.int64)
        dy = P1[:, 1] - P0[:, 1]
        xm = mid[:, 0] - cx
        inrow = (cy >= 0) & (cy < H)
        cx, cy, dy, xm = cx[inrow], cy[inrow], dy[inrow], xm[inrow]
        left = cx < 0  # left of the image: the whole piece counts for every pixel of the row
        j0 = np.clip(cx + 1, 0, W + 1)
        j1 = np.clip(cx + 2, 0, W + 1)
        np.add.at(acc, (cy, j0), np.where(left, dy, dy * (1.0 - xm)))
        np.add.at(acc, (cy, j1), np.where(left, 0.0, dy * xm))
    cov = np.cumsum(acc, axis=1)[:, 1 : W + 1]
    return np.clip(np.abs(cov), 0.0, 1.0)


# --------------------------------------------------------------------------------------------
# Conditions and scene
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RasterConditions:
    """What varies between photos of this renderer (ranges sampled uniformly).

    Attributes:
        image_size_wh: (W, H) px.
        target: pitches and dot size (``dot_shape`` None keeps the target's).
        dot_shape: None, "square" or "round".
        polarity: "dark" (printed ink on paper) or "light" (light dots on a dark board).
        sheet_margin_range: board beyond the outer dots, pitches (drawn per side).
        tilt_range_deg: angle between the view direction and the sheet's normal.
        fill_range: fraction of the image (larger axis) the sheet spans.
        f_px_range: focal length, px.
        principal_offset_px: std of the principal point's offset from the image centre.
        k1_range, k2_range, tangential_sigma: Brown-Conrady distortion.
        curl_range: the sheet's sag at its ends over its half-length (cylindrical bend).
        defocus_radius_px, gaussian_sigma_px, motion_px: optics (pillbox radius, Gaussian std,
            motion blur length).
        vignetting: relative light loss at the image corners.
        gradient: peak-to-peak relative light gradient across the sheet.
        full_well_e: electrons at full scale (shot noise); read_noise_e: electrons std.
        prnu: pixel response non-uniformity (relative std).
        bayer: a Bayer CFA (RGGB) demosaiced by OpenCV, else a monochrome sensor.
        jpeg_quality_range: None (PNG) or JPEG quality range.
        paper_level, ink_level, board_level, desk_level: reflectance ranges (paper / ink for
            dark dots; board / paper-white dots for light ones; the desk around).
        n_desk_objects: objects of the dots' tone lying beside the sheet.
    """

    image_size_wh: tuple = (640, 480)
    target: DominoTarget = _SHEET
    dot_shape: str | None = None
    polarity: str = "dark"
    sheet_margin_range: tuple = (0.6, 1.0)
    tilt_range_deg: tuple = (0.0, 50.0)
    fill_range: tuple = (0.45, 0.85)
    f_px_range: tuple = (500.0, 900.0)
    principal_offset_px: float = 6.0
    k1_range: tuple = (0.0, 0.0)
    k2_range: tuple = (0.0, 0.0)
    tangential_sigma: float = 0.0
    curl_range: tuple = (0.0, 0.0)
    defocus_radius_px: tuple = (0.3, 0.9)
    gaussian_sigma_px: tuple = (0.3, 0.6)
    motion_px: tuple = (0.0, 0.0)
    vignetting: tuple = (0.0, 0.25)
    gradient: tuple = (0.0, 0.2)
    full_well_e: tuple = (8000.0, 20000.0)
    read_noise_e: tuple = (2.0, 6.0)
    prnu: float = 0.005
    bayer: bool = False
    jpeg_quality_range: tuple | None = None
    paper_level: tuple = (0.75, 0.9)
    ink_level: tuple = (0.03, 0.08)
    board_level: tuple = (0.04, 0.1)
    desk_level: tuple = (0.15, 0.45)
    n_desk_objects: int = 0

    def replace(self, **changes: Any) -> RasterConditions:
        return dataclasses.replace(self, **changes)


_R = RasterConditions()

#: Named conditions of this renderer (tests and ``bench/grid_finder.py``).
RASTER_CONDITIONS: dict[str, RasterConditions] = {
    # clean photos of a printed sheet: only the optics, the tone curve and the sensor differ
    # from core.sim.synthetic.images (lossless, no distortion, a flat sheet)
    "clean": _R,
    "clean_round": _R.replace(dot_shape="round"),
    # domino tiles (light dots on dark boards) on a floor, seen obliquely
    "tiles": _R.replace(
        target=DominoTarget(),
        polarity="light",
        sheet_margin_range=(0.5, 0.5),
        tilt_range_deg=(25.0, 55.0),
        desk_level=(0.2, 0.6),
    ),
    # a hand-held compact camera: Bayer, JPEG, barrel distortion beyond kappa1, a curled sheet,
    # slight motion blur, dark objects beside the sheet
    "camera": _R.replace(
        k1_range=(-0.3, 0.0),
        k2_range=(0.0, 0.12),
        tangential_sigma=0.001,
        curl_range=(0.0, 0.03),
        motion_px=(0.0, 1.5),
        bayer=True,
        jpeg_quality_range=(80, 95),
        n_desk_objects=2,
        desk_level=(0.08, 0.35),
    ),
    "camera_round": _R.replace(
        dot_shape="round",
        k1_range=(-0.3, 0.0),
        k2_range=(0.0, 0.12),
        tangential_sigma=0.001,
        curl_range=(0.0, 0.03),
        motion_px=(0.0, 1.5),
        bayer=True,
        jpeg_quality_range=(80, 95),
        n_desk_objects=2,
        desk_level=(0.08, 0.35),
    ),
}


@dataclass(frozen=True, eq=False)
class RasterPhoto:
    """A photo of this renderer and its truth.

    Attributes:
        image: (H, W) uint8 (monochrome sensor) or (H, W, 3) uint8 BGR.
        points_px: (rows*cols, 2) exact projections of the dot centres, row-major over (r, c);
            r along the target's pitch_width, c along its pitch_length.
        rows, cols: grid size.
        camera: the camera.
        target: the target photographed (its dot_shape as rendered).
        conditions: the conditions sampled from.
        dot_areas_px: (rows*cols,) area of each dot's image, px^2.
    """

    image: np.ndarray
    points_px: np.ndarray
    rows: int
    cols: int
    camera: BrownCamera
    target: DominoTarget
    conditions: RasterConditions
    dot_areas_px: np.ndarray


def _sheet_to_world(xy: np.ndarray, radius_m: float, axis: np.ndarray) -> np.ndarray:
    """Sheet coordinates (N, 2) m -> world (N, 3): bent about a line through the origin along
    ``axis`` (unit 2-vector), arc length kept (a cylinder of ``radius_m``; inf = flat)."""
    xy = np.asarray(xy, float)
    if not np.isfinite(radius_m):
        return np.column_stack([xy, np.zeros(len(xy))])
    across = np.array([-axis[1], axis[0]])
    s = xy @ across  # arc length across the bend
    a = xy @ axis
    x = radius_m * np.sin(s / radius_m)
    z = radius_m * (1.0 - np.cos(s / radius_m))
    out = a[:, None] * axis[None, :] + x[:, None] * across[None, :]
    return np.column_stack([out, z])


def _densify(poly: np.ndarray, step_m: float) -> np.ndarray:
    """Polygon (K, 2) with every edge split into pieces of at most ``step_m``."""
    q = np.roll(poly, -1, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(q - poly, axis=1) / step_m).astype(int))
    out = [poly[i] + (np.arange(n[i])[:, None] / n[i]) * (q[i] - poly[i]) for i in range(len(poly))]
    return np.concatenate(out)


def _psf_kernel(radius_px: float, sigma_px: float, motion_px: float, motion_angle: float) -> np.ndarray:
    """A pillbox of ``radius_px`` (integrated on a 16x finer grid) convolved with a Gaussian and
    a centred motion segment: a symmetric kernel, normalised to 1."""
    half = int(np.ceil(radius_px + 3.0 * sigma_px + 0.5 * motion_px + 1.0))
    n = 2 * half + 1
    s = 16
    g = (np.arange(n * s) + 0.5) / s - half - 0.5
    X, Y = np.meshgrid(g, g)
    disc = (X * X + Y * Y <= radius_px * radius_px).astype(np.float64)
    k = disc.reshape(n, s, n, s).mean(axis=(1, 3))
    if k.sum() <= 0:
        k = np.zeros((n, n))
        k[half, half] = 1.0
    if sigma_px > 0:
        k = cv2.GaussianBlur(k, (n, n), sigma_px, borderType=cv2.BORDER_CONSTANT)
    if motion_px > 0:
        m = np.zeros((n, n))
        c, sn = np.cos(motion_angle), np.sin(motion_angle)
        for t in np.linspace(-0.5, 0.5, 33) * motion_px:
            x, y = half + t * c, half + t * sn
            x0, y0 = int(np.floor(x)), int(np.floor(y))
            fx, fy = x - x0, y - y0
            m[y0, x0] += (1 - fx) * (1 - fy)
            m[y0, x0 + 1] += fx * (1 - fy)
            m[y0 + 1, x0] += (1 - fx) * fy
            m[y0 + 1, x0 + 1] += fx * fy
        k = cv2.filter2D(k, -1, m / m.sum(), borderType=cv2.BORDER_CONSTANT)
    return (k / k.sum()).astype(np.float32)


def _desk_texture(rng, shape_hw, level: float) -> np.ndarray:
    """A wood-like desk in image space: warped grain stripes and a coarse stain, mean ``level``."""
    H, W = shape_hw
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    ang = rng.uniform(0, np.pi)
    u = xx * np.cos(ang) + yy * np.sin(ang)
    v = -xx * np.sin(ang) + yy * np.cos(ang)
    coarse = cv2.resize(rng.standard_normal((6, 8)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
    period = rng.uniform(6.0, 18.0)
    grain = np.sin(2 * np.pi * (u / period + 0.8 * coarse + 0.02 * v / period))
    tex = level * (1.0 + 0.25 * grain + 0.15 * coarse)
    return np.clip(tex, 0.01, 1.0).astype(np.float32)


def _camera_for(rng, cond: RasterConditions, corners_w: np.ndarray, centre_w: np.ndarray) -> BrownCamera:
    """A random camera seeing the sheet's corners (N, 3) at the requested fill."""
    W, H = cond.image_size_wh
    for _ in range(200):
        f = rng.uniform(*cond.f_px_range)
        cx = (W - 1) / 2.0 + rng.normal(0, cond.principal_offset_px)
        cy = (H - 1) / 2.0 + rng.normal(0, cond.principal_offset_px)
        K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
        dist = (
            rng.uniform(*cond.k1_range),
            rng.uniform(*cond.k2_range),
            rng.normal(0, cond.tangential_sigma),
            rng.normal(0, cond.tangential_sigma),
        )
        tilt = np.radians(rng.uniform(*cond.tilt_range_deg))
        az = rng.uniform(0, 2 * np.pi)
        roll = rng.uniform(-180.0, 180.0)
        fill = rng.uniform(*cond.fill_range)
        look = centre_w + np.array([rng.normal(0, 0.02), rng.normal(0, 0.02), 0.0]) * np.ptp(corners_w[:, 0])
        view = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])

        def cam_at(dist_m, K=K, dist=dist, look=look, view=view, roll=roll):
            pos = look + dist_m * view
            R, t = look_at_cv(pos, look, roll)
            return BrownCamera(K, dist, R, t, (W, H))

        def span(cam):
            uv = cam.project(corners_w)
            if not np.all(np.isfinite(uv)):
                return np.inf
            return max(np.ptp(uv[:, 0]) / W, np.ptp(uv[:, 1]) / H)

        lo, hi = 0.01, 100.0
        if span(cam_at(hi)) > fill:
            continue
        for _ in range(60):
            mid = np.sqrt(lo * hi)
            if span(cam_at(mid)) > fill:
                lo = mid
            else:
                hi = mid
        cam = cam_at(hi)
        uv = cam.project(corners_w)
        if np.all(np.isfinite(uv)) and np.all(
            (uv[:, 0] > 2) & (uv[:, 0] < W - 3) & (uv[:, 1] > 2) & (uv[:, 1] < H - 3)
        ):
            # the distortion must stay monotonic over the image (a real lens's does)
            r_max = np.hypot(W, H) / (2.0 * f)
            r = np.linspace(0, r_max, 50)
            k1, k2 = dist[0], dist[1]
            if np.all(np.diff(r * (1 + k1 * r * r + k2 * r**4)) > 0):
                return cam
    raise RuntimeError("could not place a camera that sees the whole sheet; widen the condition ranges")


def raster_photo(rows: int, cols: int, conditions: RasterConditions = _R, *, rng: Seed) -> RasterPhoto:
    """A random photo of a rows x cols dot grid under ``conditions``, with exact truth.

    The grid's rows step along the sheet's y by ``target.pitch_width_m`` and its columns along
    x by ``target.pitch_length_m``; the sheet (one board) reaches ``sheet_margin_range``
    pitches beyond the outer dots. See the module docstring for the rendering.

    Args:
        rows, cols: grid size in dots (>= 2 each).
        conditions: a :class:`RasterConditions` (e.g. ``RASTER_CONDITIONS["camera"]``).
        rng: seed or Generator (required: photos must be reproducible).
    """
    rng = rng_from(rng)
    cond = conditions
    tgt = cond.target
    if cond.dot_shape is not None:
        tgt = dataclasses.replace(tgt, dot_shape=cond.dot_shape)
    W, H = cond.image_size_wh
    pc, pr = tgt.pitch_length_m, tgt.pitch_width_m
    # sheet coordinates: dot (r, c) at (c pc, r pr) - centre
    cxs = (np.arange(cols) - (cols - 1) / 2.0) * pc
    cys = (np.arange(rows) - (rows - 1) / 2.0) * pr
    centres = np.array([(x, y) for y in cys for x in cxs])
    m = rng.uniform(*cond.sheet_margin_range, 4)
    sheet = np.array(
        [
            [cxs[0] - m[0] * pc, cys[0] - m[2] * pr],
            [cxs[-1] + m[1] * pc, cys[0] - m[2] * pr],
            [cxs[-1] + m[1] * pc, cys[-1] + m[3] * pr],
            [cxs[0] - m[0] * pc, cys[-1] + m[3] * pr],
        ]
    )
    h = tgt.dot_size_m / 2.0
    if tgt.dot_shape == "round":
        a = 2 * np.pi * np.arange(256) / 256
        outline = h * np.column_stack([np.cos(a), np.sin(a)])  # the 256-gon inscribed: area -0.01 %
    else:
        outline = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    # the bend: sag at the sheet's ends over its half-length
    half_len = 0.5 * np.ptp(sheet, axis=0).max()
    sag = rng.uniform(*cond.curl_range) * half_len
    bend_axis = np.array([1.0, 0.0]) if rng.uniform() < 0.5 else np.array([0.0, 1.0])
    radius = half_len**2 / (2.0 * sag) if sag > 1e-9 else np.inf
    corners_w = _sheet_to_world(sheet, radius, bend_axis)
    camera = _camera_for(rng, cond, corners_w, np.zeros(3))

    # pieces short enough to stay under 0.5 px in the image: from the sheet's scale in px
    uvc = camera.project(corners_w)
    px_per_m = np.ptp(uvc, axis=0).max() / np.ptp(sheet, axis=0).max()
    step_m = 0.4 / max(px_per_m, 1e-9) * 4.0  # pieces <= ~1.6 px: area_coverage splits further

    def to_px(poly_sheet):
        return camera.project(_sheet_to_world(_densify(poly_sheet, step_m), radius, bend_axis))

    shape = (H, W)
    a_sheet = area_coverage([to_px(sheet)], shape)
    dot_px = [to_px(c + outline) for c in centres]
    a_dots = area_coverage(dot_px, shape)
    dot_areas = np.array(
        [0.5 * abs(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1])) for q in dot_px]
    )
    # objects beside the sheet on the desk (flat, z = 0): rectangles 0-3 % of the sheet off an edge
    objects = []
    lo, hi = sheet.min(axis=0), sheet.max(axis=0)
    for _ in range(cond.n_desk_objects):
        side = int(rng.integers(0, 4))
        ax = 1 if side < 2 else 0
        length = rng.uniform(0.5, 3.0) * max(pc, pr)
        depth = rng.uniform(0.5, 2.0) * max(pc, pr)
        gap = rng.uniform(0.0, 0.03) * half_len
        pos = rng.uniform(lo[ax], hi[ax])
        edge = lo[1 - ax] if side in (0, 2) else hi[1 - ax]
        out = -1.0 if side in (0, 2) else 1.0
        poly = np.zeros((4, 2))
        poly[:, ax] = pos + np.array([-0.5, 0.5, 0.5, -0.5]) * length
        poly[:, 1 - ax] = edge + out * (gap + np.array([0.0, 0.0, depth, depth]))
        uv = camera.project(np.column_stack([_densify(poly, step_m), np.zeros(len(_densify(poly, step_m)))]))
        if np.all(np.isfinite(uv)):
            objects.append(uv)
    a_obj = area_coverage(objects, shape) if objects else np.zeros(shape)
    a_obj = np.minimum(a_obj, 1.0 - a_sheet)  # under the sheet's edge where they would touch

    # reflectances (linear RGB, channel order R, G, B)
    desk_rgb = rng.uniform(*cond.desk_level) * np.array([1.0, 0.72, 0.48])  # brownish
    if cond.polarity == "dark":
        sheet_rgb = rng.uniform(*cond.paper_level) * np.array([0.97, 1.0, 1.03])
        dot_rgb = rng.uniform(*cond.ink_level) * np.ones(3)
    else:
        sheet_rgb = rng.uniform(*cond.board_level) * np.ones(3)
        dot_rgb = rng.uniform(*cond.paper_level) * np.array([0.97, 1.0, 1.03])
    obj_rgb = dot_rgb * rng.uniform(0.8, 1.3)
    desk = _desk_texture(rng, shape, 1.0)
    img = desk[..., None] * desk_rgb[None, None, :].astype(np.float32)
    img = img * (1 - a_sheet)[..., None] + (a_sheet[..., None] * sheet_rgb)
    img = img * (1 - a_dots)[..., None] + (a_dots[..., None] * dot_rgb)
    img = img * (1 - a_obj)[..., None] + (a_obj[..., None] * obj_rgb)
    # light: vignetting (radial) and a linear gradient
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    r2 = ((xx - W / 2) ** 2 + (yy - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
    g_ang = rng.uniform(0, 2 * np.pi)
    grad = rng.uniform(*cond.gradient) * ((xx - W / 2) * np.cos(g_ang) + (yy - H / 2) * np.sin(g_ang)) / W
    light = (1.0 - rng.uniform(*cond.vignetting) * r2) * (1.0 + grad)
    img = (img * light[..., None]).astype(np.float32)
    # optics
    k = _psf_kernel(
        rng.uniform(*cond.defocus_radius_px),
        rng.uniform(*cond.gaussian_sigma_px),
        rng.uniform(*cond.motion_px),
        rng.uniform(0, np.pi),
    )
    img = cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REFLECT)
    # sensor: exposure (the brightest reflectance near 85 % of full scale), electrons, noise
    full_well = rng.uniform(*cond.full_well_e)
    exposure = 0.85 / max(float(np.max(sheet_rgb)), float(np.max(dot_rgb)))
    if cond.bayer:
        mosaic = np.empty(shape, np.float32)  # RGGB
        mosaic[0::2, 0::2] = img[0::2, 0::2, 0]
        mosaic[0::2, 1::2] = img[0::2, 1::2, 1]
        mosaic[1::2, 0::2] = img[1::2, 0::2, 1]
        mosaic[1::2, 1::2] = img[1::2, 1::2, 2]
        raw = mosaic
    else:
        raw = img @ np.array([0.299, 0.587, 0.114], np.float32)
    electrons = np.clip(raw * exposure, 0, None) * full_well
    prnu = 1.0 + cond.prnu * rng.standard_normal(shape)
    signal = rng.poisson(electrons * prnu).astype(np.float64)
    signal += rng.normal(0.0, rng.uniform(*cond.read_noise_e), shape)
    lin = np.clip(signal / full_well, 0.0, 1.0)
    if cond.bayer:
        raw16 = np.round(lin * 65535.0).astype(np.uint16)
        rgb = cv2.cvtColor(raw16, cv2.COLOR_BayerRGGB2BGR).astype(np.float64) / 65535.0  # BGR
        # white balance on the paper (or board) colour
        wb = sheet_rgb[::-1] / sheet_rgb.mean()
        rgb = np.clip(rgb / wb[None, None, :], 0.0, 1.0)
    else:
        rgb = lin
    srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(rgb, 1.0 / 2.4) - 0.055)
    out = np.clip(np.round(srgb * 255.0), 0, 255).astype(np.uint8)
    if cond.jpeg_quality_range is not None:
        q = int(rng.integers(cond.jpeg_quality_range[0], cond.jpeg_quality_range[1] + 1))
        ok, buf = cv2.imencode(".jpg", out, [int(cv2.IMWRITE_JPEG_QUALITY), q])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    truth = camera.project(_sheet_to_world(centres, radius, bend_axis))
    return RasterPhoto(
        image=out,
        points_px=truth,
        rows=rows,
        cols=cols,
        camera=camera,
        target=tgt,
        conditions=cond,
        dot_areas_px=dot_areas,
    )
