"""Synthetic dot-grid photos with exact ground truth (the grid finder's tests and benchmarks).

Size: over 800 lines on purpose: one renderer (scene, exact inverse projection, area-averaged
sampling, degradations, the named photo conditions) whose parts share the scene types and are only
ever used together; split, each piece would import all the others.

A scene is the floor plane z = 0 with dark boards (domino tiles), square dots on them (light on
dark by default, Olsen & Hoover 2001 Sec. 3), optional clutter off the tiles and a textured floor.
It is rendered through a :class:`~core.geometry.camera_model.TsaiCamera` (Tsai's model with kappa1) by
sampling the world through the camera's exact inverse projection:

    pixel (u, v) -> distorted sensor (X_d, Y_d) -> undistorted X_u = X_d (1 + kappa1 r_d^2)
    -> ray (X_u, Y_u, f) in the camera frame -> world ray -> intersection with z = 0,

the closed-form inverse of :meth:`TsaiCamera.project` (no iteration, no resampling). Pixels
follow core.geometry.conventions ((0, 0) = centre of the top-left pixel, pixel (i, j) covers
[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]). Every pixel value is the AREA AVERAGE of the scene over
the pixel (a box-filtered sensor): interior pixels of a shape take one sample, pixels that a
shape's outline crosses take ``supersample**2`` jittered stratified samples, so edges are
anti-aliased without a systematic sub-pixel bias.

Ground truth. The true image position of a dot is the projection of its WORLD centre,
``camera.project(centre)``, which is what calibration needs -- not the centroid of the dot's image
(biased under perspective and distortion). Optical blur, noise, JPEG, lighting and shadows are
applied afterwards and do not move it.

Typical use::

    photo = grid_photo(4, 6, CONDITIONS["clutter10"], rng=7)
    photo.image        # (H, W) uint8 (or uint16 / BGR per the conditions)
    photo.points_px    # (24, 2) exact dot centres, row-major over photo.grid (GridSpec order)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ...geometry.camera_model import TsaiCamera, undistort_sensor_mm
from ...target import DominoTarget, GridSpec
from .views import oblique_camera_looking_at, rng_from

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import Any

    from ...hints import Seed

__all__ = [
    "CONDITIONS",
    "FloorScene",
    "GridPhoto",
    "PRINTED_SHEET",
    "PhotoConditions",
    "dotted_grid_scene",
    "degrade_image",
    "grid_photo",
    "pixels_to_floor_m",
    "render_floor",
]

#: Sensor of the paper's cameras (6 mm lens, 640 x 480 frame grabber, 7.4 um pixels): 4.736 x 3.552 mm.
_BASE_SENSOR_WIDTH_MM = 640 * 0.0074


# --------------------------------------------------------------------------------------------
# Scene description
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FloorScene:
    """What lies on the floor (world XY in metres, z = 0), and its reflectances in [0, 1].

    Attributes:
        dots_m: (N, K, 2) outline of every dot (K = 4: a square; 64: a disc), counter-clockwise
            seen from above.
        boards_m: (M, 4, 2) outline of every board (tile), counter-clockwise.
        clutter_m: convex polygons (K_i, 2), counter-clockwise: objects lying on the floor.
        clutter_level: reflectance of each clutter polygon.
        dot_level: dot reflectance.
        board_level: board reflectance.
        floor_level: mean floor reflectance.
        floor_contrast: relative amplitude of the floor texture (0 = uniform).
        floor_seed: seed of the procedural floor texture.
        floor_pattern: "concrete" (cloudy speckle with the grout lines of floor tiles) or
            "wood" (planks: a level per plank, grain along it, dark joints between planks).
        floor_tint_bgr, board_tint_bgr, dot_tint_bgr, clutter_tint_bgr: colour multipliers
            (used when rendering colour).
    """

    dots_m: np.ndarray
    boards_m: np.ndarray
    clutter_m: tuple = ()
    clutter_level: tuple = ()
    dot_level: float = 0.9
    board_level: float = 0.08
    floor_level: float = 0.45
    floor_contrast: float = 0.3
    floor_seed: int = 0
    floor_pattern: str = "concrete"
    floor_tint_bgr: tuple = (1.0, 1.0, 1.0)
    board_tint_bgr: tuple = (1.0, 1.0, 1.0)
    dot_tint_bgr: tuple = (1.0, 1.0, 1.0)
    clutter_tint_bgr: tuple = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class PhotoConditions:
    """Everything that varies between synthetic photos (ranges are sampled uniformly).

    Attributes:
        image_size_wh: (W, H) px. The sensor keeps the paper's 4.736 mm width whatever W is
            (pixel pitch 4.736 mm / W), so kappa1 keeps its meaning across sizes.
        f_mm_range: focal length range, mm (6 mm in the paper).
        elevation_range_deg: camera elevation above the floor plane seen from the grid centre.
        fill_range: fraction of the image (per axis, the larger one) the grid spans.
        roll_sigma_deg: std of the roll about the optical axis.
        kappa1_range_per_mm2: Tsai kappa1 range (> 0 barrel).
        polarity: "light" (light dots on dark boards, the paper's) or "dark".
        contrast: "normal" or "low" (dot and board reflectances close together).
        n_clutter: bright (same polarity as the dots) objects on the floor off the tiles, about
            dot-sized, half of them near the boards.
        blur_sigma_px: Gaussian optical blur std range, px (0 = none).
        noise_sigma: additive Gaussian noise std range, in [0, 1] intensity units.
        jpeg_quality: JPEG quality (None = lossless).
        lighting_gain: peak-to-peak relative illumination variation across the image (0 = flat).
        n_shadows: soft straight-edged shadows crossing the scene.
        shadow_depth: fraction of light removed inside a shadow.
        exposure_range: scale of the whole image (1 = the brightest dot near full scale).
        colour: render BGR (3 channels) instead of gray.
        bit_depth: 8 or 16.
        seam_m: gap between adjoining boards (the floor shows through).
        extra_tile_rows: extra rows of dotted tiles beyond the grid (planner failure: a larger
            lattice in view; the requested grid is then ambiguous).
        supersample: samples per axis on pixels crossed by an outline (edge anti-aliasing).
        floor_level_range: floor reflectance range (0.15-0.65; as bright as the dots: a light
            floor next to dark tiles).
        floor_contrast_range: relative amplitude range of the floor texture.
        floor_pattern: the floor's texture, :class:`FloorScene`'s ``floor_pattern``.
        n_beside: objects of the dots' colour lying on the floor right beside the boards (0-3 cm
            from an edge, 0.5-3 x 0.5-2 pitches): dark wood or a dark object next to a sheet's
            edge, where the lattice would continue.
        dot_shape: None (the target's), "square" or "round".
        target: None (the target passed to :func:`grid_photo`) or the target of these photos
            (e.g. a printed sheet: :data:`PRINTED_SHEET`).
        sheet_margin_range: None (tiles, the board ends half a pitch beyond the outer dots) or
            one board (a printed sheet) reaching this many pitches beyond the outer dots, drawn
            per side.
    """

    image_size_wh: tuple = (640, 480)
    f_mm_range: tuple = (6.0, 6.0)
    elevation_range_deg: tuple = (35.0, 65.0)
    fill_range: tuple = (0.55, 0.9)
    roll_sigma_deg: float = 8.0
    kappa1_range_per_mm2: tuple = (0.0, 0.0)
    polarity: str = "light"
    contrast: str = "normal"
    n_clutter: int = 0
    blur_sigma_px: tuple = (0.0, 0.0)
    noise_sigma: tuple = (0.004, 0.012)
    jpeg_quality: int | None = None
    lighting_gain: float = 0.2
    n_shadows: int = 0
    shadow_depth: float = 0.5
    exposure_range: tuple = (0.75, 1.0)
    colour: bool = False
    bit_depth: int = 8
    seam_m: tuple = (0.0, 0.004)
    extra_tile_rows: int = 0
    supersample: int = 8
    floor_level_range: tuple = (0.15, 0.65)
    floor_contrast_range: tuple = (0.1, 0.5)
    floor_pattern: str = "concrete"
    n_beside: int = 0
    dot_shape: str | None = None
    target: DominoTarget | None = None
    sheet_margin_range: tuple | None = None

    def replace(self, **changes: Any) -> PhotoConditions:
        return dataclasses.replace(self, **changes)


_BASE = PhotoConditions()

#: A printed calibration sheet like those of tests/data/real_photos: 4 x 3 dark squares of 30 mm
#: at a 60 mm pitch (square lattice; the "tile" is 2 x 2 pitches).
PRINTED_SHEET = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")

#: Named conditions used by the grid-finder tests and ``bench/grid_finder.py``.
CONDITIONS: dict[str, PhotoConditions] = {
    "clean": _BASE.replace(noise_sigma=(0.002, 0.004), lighting_gain=0.1),
    "clutter10": _BASE.replace(n_clutter=10),
    "clutter30": _BASE.replace(n_clutter=30),
    "blur": _BASE.replace(blur_sigma_px=(1.5, 2.5)),
    "noise": _BASE.replace(noise_sigma=(0.03, 0.05)),
    "low_contrast": _BASE.replace(contrast="low", noise_sigma=(0.006, 0.012)),
    "jpeg": _BASE.replace(jpeg_quality=40, colour=True, blur_sigma_px=(0.0, 0.8)),
    "uneven_lighting": _BASE.replace(lighting_gain=0.8, n_shadows=2, shadow_depth=0.55),
    "dark_dots": _BASE.replace(polarity="dark"),
    "grazing": _BASE.replace(elevation_range_deg=(14.0, 22.0), fill_range=(0.7, 0.95)),
    "distortion": _BASE.replace(kappa1_range_per_mm2=(0.012, 0.025), fill_range=(0.75, 0.95)),
    "extra_tiles": _BASE.replace(extra_tile_rows=2),
    # a dark board (light squares, dot = half the pitch) lying on a floor as light as the dots:
    # one step beyond the grid's edge the lattice position holds the floor's light, not a dot
    "light_floor": _BASE.replace(
        target=dataclasses.replace(PRINTED_SHEET, dot_polarity="light"),
        sheet_margin_range=(0.55, 0.9),
        floor_level_range=(0.75, 0.95),
        floor_contrast_range=(0.02, 0.15),
    ),
    # a printed sheet (dark squares, dot = half the pitch, 0.55-0.9 pitch of paper beyond the
    # outer dots) on a dark floor (wood), with dark objects lying right beside its edges, where
    # the lattice would continue (the Bumblebee2 photos of tests/data/real_photos)
    "dark_beside": _BASE.replace(
        polarity="dark",
        target=PRINTED_SHEET,
        sheet_margin_range=(0.55, 0.9),
        floor_level_range=(0.08, 0.3),
        floor_contrast_range=(0.2, 0.6),
        n_beside=3,
    ),
    "round_dots": _BASE.replace(dot_shape="round", n_clutter=5),
    # domino tiles on a plank floor: wood grain at the pixel's scale, a level per plank (+-50 %
    # at the largest contrast) and dark joints running between and under the boards' edges
    "textured_floor": _BASE.replace(floor_pattern="wood", floor_contrast_range=(0.4, 0.8), n_clutter=5),
    "size_4000x3000": _BASE.replace(
        image_size_wh=(4000, 3000), noise_sigma=(0.002, 0.006), blur_sigma_px=(0.8, 2.0), supersample=6
    ),
}


@dataclass(frozen=True, eq=False)
class GridPhoto:
    """A synthetic photo and its exact ground truth.

    Attributes:
        image: (H, W) gray or (H, W, 3) BGR, uint8 or uint16.
        camera: the camera that took it.
        grid: the dot grid (world positions of dot (r, c), docs/file_format.md ``grid``).
        points_px: (rows*cols, 2) exact projections of the dot centres, row-major over ``grid``.
        dot_corners_px: (rows*cols, K, 2) exact projections of each dot's outline vertices (K = 4
            corners of a square, 64 vertices of a disc).
        all_dots_px: (N, 2) exact projections of every dot in the scene (extra tiles included).
        scene: the rendered scene.
        conditions: the conditions sampled from.
    """

    image: np.ndarray
    camera: TsaiCamera
    grid: GridSpec
    points_px: np.ndarray
    dot_corners_px: np.ndarray
    all_dots_px: np.ndarray
    scene: FloorScene
    conditions: PhotoConditions

    @property
    def rows(self) -> int:
        return self.grid.rows

    @property
    def cols(self) -> int:
        return self.grid.cols


# --------------------------------------------------------------------------------------------
# Geometry helpers
# --------------------------------------------------------------------------------------------
def pixels_to_floor_m(camera: TsaiCamera, u_px: np.ndarray, v_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World XY (metres) where the rays of pixels (u, v) meet the floor z = 0.

    The exact, closed-form inverse of :meth:`TsaiCamera.project` (Tsai eq. A.12-A.17 read
    backwards): no iteration. Rays that miss the floor (above the horizon) and pixels past the lens
    model's fold give NaN.

    Args:
        camera: the camera.
        u_px, v_px: pixel coordinates (any equal shapes), core.geometry.conventions.

    Returns:
        (X_m, Y_m) arrays of the same shape, float64.
    """
    u = np.asarray(u_px, dtype=np.float64)
    v = np.asarray(v_px, dtype=np.float64)
    cx, cy = camera.principal_point_px
    dx, dy = camera.pixel_size_mm
    xd = (u - cx) * (dx / camera.sx)
    yd = (v - cy) * dy
    xu, yu = undistort_sensor_mm(xd, yd, camera.kappa1_per_mm2)  # NaN past the fold: no ray
    R = camera.R_cam_world
    f = camera.f_mm
    c = camera.position_m
    # world direction = R^T (xu, yu, f)
    wx = R[0, 0] * xu + R[1, 0] * yu + R[2, 0] * f
    wy = R[0, 1] * xu + R[1, 1] * yu + R[2, 1] * f
    wz = R[0, 2] * xu + R[1, 2] * yu + R[2, 2] * f
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[2] / wz
    t = np.where(t > 0, t, np.nan)
    return c[0] + t * wx, c[1] + t * wy


def _world_maps(camera: TsaiCamera, chunk_rows: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """World X, Y (float32, (H, W)) of every pixel centre (NaN above the horizon)."""
    w, h = camera.image_size_wh
    X = np.empty((h, w), np.float32)
    Y = np.empty((h, w), np.float32)
    u = np.arange(w, dtype=np.float64)[None, :]
    for r0 in range(0, h, chunk_rows):
        r1 = min(h, r0 + chunk_rows)
        v = np.arange(r0, r1, dtype=np.float64)[:, None]
        x, y = pixels_to_floor_m(camera, np.broadcast_to(u, (r1 - r0, w)), np.broadcast_to(v, (r1 - r0, w)))
        X[r0:r1] = x
        Y[r0:r1] = y
    return X, Y


def _inside_convex(poly: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Boolean mask: points (x, y) inside (or on) the counter-clockwise convex polygon (K, 2)."""
    inside = np.ones(np.shape(x), dtype=bool)
    k = len(poly)
    for i in range(k):
        ax, ay = poly[i]
        bx, by = poly[(i + 1) % k]
        inside &= (bx - ax) * (y - ay) - (by - ay) * (x - ax) >= 0.0
    return inside


def _ccw(poly: np.ndarray) -> np.ndarray:
    p = np.asarray(poly, dtype=np.float64)
    area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    return p if area2 >= 0 else p[::-1].copy()


def _pixel_window(camera: TsaiCamera, poly: np.ndarray, margin_px: int = 3):
    """Pixel bounding box (x0, y0, x1, y1) (exclusive ends) of a floor polygon's image, or None."""
    w, h = camera.image_size_wh
    k = len(poly)
    t = np.linspace(0.0, 1.0, 9)[:-1]
    edge_pts = np.concatenate([poly[i] + t[:, None] * (poly[(i + 1) % k] - poly[i]) for i in range(k)])
    uv = camera.project(np.column_stack([edge_pts, np.zeros(len(edge_pts))]))
    if not np.all(np.isfinite(uv)):
        return (0, 0, w, h)  # partly behind the camera: test the whole image
    x0 = int(np.floor(uv[:, 0].min())) - margin_px
    y0 = int(np.floor(uv[:, 1].min())) - margin_px
    x1 = int(np.ceil(uv[:, 0].max())) + margin_px + 1
    y1 = int(np.ceil(uv[:, 1].max())) + margin_px + 1
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1, y1)


def _coverage(
    camera: TsaiCamera, poly: np.ndarray, X: np.ndarray, Y: np.ndarray, supersample: int, rng: np.random.Generator
):
    """Exact-ish area coverage of one convex floor polygon over the pixels of its image.

    Returns (window (x0, y0, x1, y1), alpha float32 (y1-y0, x1-x0)) or None when off-image.
    Interior pixels use their centre; pixels within one pixel of the outline use
    ``supersample**2`` jittered stratified samples (see the module docstring).
    """
    win = _pixel_window(camera, poly)
    if win is None:
        return None
    x0, y0, x1, y1 = win
    inside = _inside_convex(poly, X[y0:y1, x0:x1], Y[y0:y1, x0:x1])
    if not inside.any():
        # the polygon may still be thinner than a pixel: fall through with its projected centre
        pass
    m = inside.astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    band = cv2.dilate(m, kernel) != cv2.erode(m, kernel, borderType=cv2.BORDER_REPLICATE)
    alpha = m.astype(np.float32)
    ys, xs = np.nonzero(band)
    if len(ys):
        s = int(supersample)
        g = (np.arange(s) + 0.5) / s - 0.5
        oy, ox = np.meshgrid(g, g, indexing="ij")
        jitter = rng.uniform(-0.5 / s, 0.5 / s, size=(len(ys), s * s, 2))
        uu = (xs + x0)[:, None] + ox.ravel()[None, :] + jitter[..., 0]
        vv = (ys + y0)[:, None] + oy.ravel()[None, :] + jitter[..., 1]
        wx, wy = pixels_to_floor_m(camera, uu, vv)
        cov = _inside_convex(poly, wx, wy).mean(axis=1)
        alpha[ys, xs] = cov.astype(np.float32)
    return win, alpha


def _value_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth random texture (size x size, zero mean, unit-ish std) from a cells x cells lattice."""
    g = rng.standard_normal((cells + 3, cells + 3)).astype(np.float32)
    big = cv2.resize(g, (size + 3 * size // cells, size + 3 * size // cells), interpolation=cv2.INTER_CUBIC)
    o = size // cells
    return big[o : o + size, o : o + size]


def _wood_radiance(scene: FloorScene, rng: np.random.Generator, Xs: np.ndarray, Ys: np.ndarray) -> np.ndarray:
    """A plank floor's reflectance at world points (Xs, Ys) (float32, metres): planks 9-20 cm
    wide and 0.8-2 m long in staggered rows at a random angle, a level per plank, grain along
    the planks (value noise stretched 64 : 1: 25 cm along, 4 mm across) and dark joints 1.5 mm
    wide between planks, relative amplitude ``scene.floor_contrast``."""
    size = 512
    grain_tex = _value_noise(rng, size, 64)
    plank_w = float(rng.uniform(0.09, 0.2))
    plank_l = float(rng.uniform(0.8, 2.0))
    ang = float(rng.uniform(0.0, np.pi))
    levels = rng.uniform(-1.0, 1.0, 4096).astype(np.float32)
    ca, sa = np.float32(np.cos(ang)), np.float32(np.sin(ang))
    a = Xs * ca + Ys * sa  # along the planks
    b = -Xs * sa + Ys * ca  # across
    row = np.floor(b / plank_w)
    shift = np.mod(row * 0.618, 1.0) * plank_l  # staggered plank ends
    col = np.floor((a + shift) / plank_l)
    key = np.mod(row.astype(np.int64) * 131 + col.astype(np.int64) * 7919, 4096)
    plank = levels[key]
    fx = (np.mod(a / 16.0, 1.0) * size).astype(np.float32)
    fy = (np.mod(b / 0.25, 1.0) * size).astype(np.float32)
    grain = cv2.remap(grain_tex, fx, fy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    d_side = np.abs(b / plank_w - np.round(b / plank_w)) * plank_w
    u = (a + shift) / plank_l
    d_end = np.abs(u - np.round(u)) * plank_l
    joint = 1.0 - 0.6 * np.exp(-((np.minimum(d_side, d_end) / 0.0015) ** 2))
    tex = 0.5 * plank + 0.5 * np.tanh(grain)
    return (scene.floor_level * (1.0 + scene.floor_contrast * tex) * joint).astype(np.float32)


def _floor_radiance(scene: FloorScene, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Floor reflectance at world points (X, Y) (float32 (H, W)): a procedural texture
    (``scene.floor_pattern``)."""
    rng = np.random.default_rng(scene.floor_seed)
    if scene.floor_pattern not in ("concrete", "wood"):
        raise ValueError(f"FloorScene.floor_pattern {scene.floor_pattern!r}: use 'concrete' or 'wood'")
    if scene.floor_pattern == "wood":
        valid = np.isfinite(X)
        Xs = np.where(valid, X, 0.0).astype(np.float32)
        Ys = np.where(valid, Y, 0.0).astype(np.float32)
        rad = np.where(valid, _wood_radiance(scene, rng, Xs, Ys), scene.floor_level * 0.8)
        return np.clip(rad, 0.0, 1.0).astype(np.float32)
    size = 512
    coarse = 0.6 * _value_noise(rng, size, 8) + 0.4 * _value_noise(rng, size, 32)  # 16 m square
    fine = _value_noise(rng, size, 64)  # 1 m period
    extent_m = 16.0
    valid = np.isfinite(X)
    Xs = np.where(valid, X, 0.0).astype(np.float32)
    Ys = np.where(valid, Y, 0.0).astype(np.float32)
    mx = (Xs + extent_m / 2) * (size / extent_m)
    my = (Ys + extent_m / 2) * (size / extent_m)
    tex = cv2.remap(coarse, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    fx = np.mod(Xs, 1.0) * size
    fy = np.mod(Ys, 1.0) * size
    tex = tex + 0.5 * cv2.remap(fine, fx, fy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    # floor tiles with grout lines
    period = float(rng.uniform(0.3, 0.6))
    ang = float(rng.uniform(0, np.pi / 2))
    ca, sa = np.cos(ang), np.sin(ang)
    a = (Xs * ca + Ys * sa) / period
    b = (-Xs * sa + Ys * ca) / period
    d = np.minimum(np.abs(a - np.round(a)), np.abs(b - np.round(b))) * period  # m to nearest line
    grout = 1.0 - float(rng.uniform(0.0, 0.5)) * np.exp(-((d / 0.004) ** 2))
    rad = scene.floor_level * (1.0 + scene.floor_contrast * np.tanh(tex)) * grout
    rad = np.where(valid, rad, scene.floor_level * 0.8)  # above the horizon: a wall
    return np.clip(rad, 0.0, 1.0).astype(np.float32)


def render_floor(
    camera: TsaiCamera,
    scene: FloorScene,
    *,
    rng: Seed,
    supersample: int = 8,
    colour: bool = False,
    illumination: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Render the floor scene through the camera: area-averaged reflectance per pixel.

    Args:
        camera: the camera (its ``image_size_wh`` sets the output size).
        scene: boards, dots, clutter and floor texture.
        rng: seed or Generator (sub-pixel sample jitter).
        supersample: samples per axis on pixels crossed by an outline.
        colour: return (H, W, 3) BGR (scene tints) instead of (H, W).
        illumination: optional callable (X_m, Y_m) -> multiplicative light field (H, W).

    Returns:
        float32 (H, W) or (H, W, 3) radiance in [0, ~1], linear, before blur and noise.
    """
    rng = rng_from(rng)
    X, Y = _world_maps(camera)
    w, h = camera.image_size_wh
    stride = int(np.ceil(max(w, h) / 1024.0))
    if stride > 1:
        # smooth fields (floor texture, light) at a coarser grid of pixel centres, then upsampled
        wl, hl = int(np.ceil(w / stride)), int(np.ceil(h / stride))
        ul = (np.arange(wl) + 0.5) * (w / wl) - 0.5
        vl = (np.arange(hl) + 0.5) * (h / hl) - 0.5
        Xl, Yl = pixels_to_floor_m(camera, *np.meshgrid(ul, vl))
        Xl, Yl = Xl.astype(np.float32), Yl.astype(np.float32)

        def smooth_field(fn):
            return cv2.resize(fn(Xl, Yl), (w, h), interpolation=cv2.INTER_LINEAR)
    else:

        def smooth_field(fn):
            return fn(X, Y)

    floor = smooth_field(lambda a, b: _floor_radiance(scene, a, b))
    nch = 3 if colour else 1
    img = np.repeat(floor[..., None], nch, axis=2) * (
        np.asarray(scene.floor_tint_bgr, np.float32)[:nch] if colour else 1.0
    )

    def paint(polys, levels, tint):
        t = np.asarray(tint, np.float32)[:nch] if colour else np.ones(1, np.float32)
        for poly, lev in zip(polys, levels):
            res = _coverage(camera, _ccw(poly), X, Y, supersample, rng)
            if res is None:
                continue
            (x0, y0, x1, y1), a = res
            sub = img[y0:y1, x0:x1]
            a3 = a[..., None]
            sub *= 1.0 - a3
            sub += a3 * (float(lev) * t)

    paint(scene.boards_m, [scene.board_level] * len(scene.boards_m), scene.board_tint_bgr)
    paint(scene.dots_m, [scene.dot_level] * len(scene.dots_m), scene.dot_tint_bgr)
    paint(scene.clutter_m, scene.clutter_level, scene.clutter_tint_bgr)
    if illumination is not None:
        img *= smooth_field(illumination)[..., None]
    return img if colour else img[..., 0]


# --------------------------------------------------------------------------------------------
# Scenes and cameras
# --------------------------------------------------------------------------------------------
def dotted_grid_scene(
    grid: GridSpec,
    target: DominoTarget = DominoTarget(),
    *,
    seam_m: float = 0.0,
    extra_rows: int = 0,
    sheet_margins: tuple | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boards and square dots for a rows x cols grid laid with domino tiles.

    Tiles carry 2 x 2 dots; a grid with an odd number of rows (cols) ends with half tiles, so
    the boards cover exactly the grid's cells (half a pitch beyond the outer dots, as the
    paper's tiles do). ``extra_rows`` adds that many more dot rows (a larger lattice in view)
    past row ``rows - 1``. The dots are squares of ``target.dot_size_m`` aligned with the grid
    steps, or (``target.dot_shape == "round"``) discs of that diameter as regular 64-gons of the
    disc's area (their centroid is the disc's centre); ``seam_m`` leaves a gap between adjoining
    boards. ``sheet_margins`` (before the first column, after the last, before the first row,
    after the last row; in pitches) makes it one board instead (a printed sheet).

    Returns:
        (boards (M, 4, 2), dots (N, K, 2) (K = 4 corners or 64 vertices, counter-clockwise),
        dot_rc (N, 2) integer (r, c) of each dot), world XY m.
    """
    o = np.asarray(grid.origin_m)
    er = np.asarray(grid.row_step_m)
    ec = np.asarray(grid.col_step_m)
    rows = grid.rows + int(extra_rows)
    ur, uc = er / np.linalg.norm(er), ec / np.linalg.norm(ec)
    h = target.dot_size_m / 2.0
    if target.dot_shape == "round":
        k = 64
        a = 2.0 * np.pi * (np.arange(k) + 0.5) / k
        rad = h * np.sqrt(2.0 * np.pi / (k * np.sin(2.0 * np.pi / k)))  # the 64-gon has the disc's area
        # counter-clockwise from above: uc x ur points up for the grid's steps (+X, +Y)
        outline = rad * (np.cos(a)[:, None] * uc[None, :] + np.sin(a)[:, None] * ur[None, :])
        if uc[0] * ur[1] - uc[1] * ur[0] < 0:
            outline = outline[::-1]
    else:
        outline = np.array([-h * uc - h * ur, h * uc - h * ur, h * uc + h * ur, -h * uc + h * ur])
    dots, rc = [], []
    for r in range(rows):
        for c in range(grid.cols):
            p = o + r * er + c * ec
            dots.append(p + outline)
            rc.append((r, c))
    boards = []
    if sheet_margins is not None:
        m0, m1, m2, m3 = (float(x) for x in sheet_margins)
        a = o - m0 * ec - m2 * er
        b = o + (grid.cols - 1 + m1) * ec - m2 * er
        c = o + (grid.cols - 1 + m1) * ec + (rows - 1 + m3) * er
        d = o - m0 * ec + (rows - 1 + m3) * er
        return np.array([[a, b, c, d]], float), np.array(dots, float), np.array(rc, int)
    for r0 in range(0, rows, 2):
        for c0 in range(0, grid.cols, 2):
            nr = min(2, rows - r0)
            nc = min(2, grid.cols - c0)
            a = o + (r0 - 0.5) * er + (c0 - 0.5) * ec
            b = a + nc * ec
            d = a + nr * er
            s = seam_m / 2.0
            # shrink by half a seam on every side
            a2 = a + s * uc + s * ur
            b2 = b - s * uc + s * ur
            c2 = a + nc * ec + nr * er - s * uc - s * ur
            d2 = d + s * uc - s * ur
            boards.append([a2, b2, c2, d2])
    return np.array(boards, float), np.array(dots, float), np.array(rc, int)


def _camera_fitting_grid(rng, corners_m: np.ndarray, cond: PhotoConditions, centre_m: np.ndarray) -> TsaiCamera:
    """A random camera (per ``cond``) whose image contains ``corners_m`` (N, 2) with the grid
    spanning a random fraction of the image; distance found by bisection."""
    w, h = cond.image_size_wh
    pix = _BASE_SENSOR_WIDTH_MM / w
    pts = np.column_stack([corners_m, np.zeros(len(corners_m))])
    extent_m = float(np.ptp(corners_m, axis=0).max())
    for _ in range(100):
        el = rng.uniform(*cond.elevation_range_deg)
        az = rng.uniform(0.0, 360.0)
        roll = rng.normal(0.0, cond.roll_sigma_deg)
        f = rng.uniform(*cond.f_mm_range)
        k1 = rng.uniform(*cond.kappa1_range_per_mm2)
        fill = rng.uniform(*cond.fill_range)
        look = centre_m + rng.normal(0.0, 0.05, 2)
        look3 = np.array([look[0], look[1], 0.0])

        def cam_at(dist, look3=look3, el=el, az=az, f=f, k1=k1, roll=roll):
            return oblique_camera_looking_at(
                look3,
                distance_m=dist,
                elevation_deg=el,
                azimuth_deg=az,
                f_mm=f,
                pixel_size_mm=(pix, pix),
                image_size_wh=(w, h),
                kappa1_per_mm2=k1,
                roll_deg=roll,
            )

        def span(cam):
            uv = cam.project(pts)
            if not np.all(np.isfinite(uv)):
                return np.inf
            cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
            return max(np.max(np.abs(uv[:, 0] - cx)) / (w / 2.0), np.max(np.abs(uv[:, 1] - cy)) / (h / 2.0))

        lo, hi = min(0.5, 0.5 * extent_m), 200.0
        if span(cam_at(hi)) > fill:
            continue
        for _ in range(50):
            mid = np.sqrt(lo * hi)
            if span(cam_at(mid)) > fill:
                lo = mid
            else:
                hi = mid
        cam = cam_at(hi)
        uv = cam.project(pts)
        if np.all(np.isfinite(uv)) and np.all(
            (uv[:, 0] > 2) & (uv[:, 0] < w - 3) & (uv[:, 1] > 2) & (uv[:, 1] < h - 3)
        ):
            return cam
    raise RuntimeError("could not place a camera that sees the whole grid; widen the condition ranges")


def _random_clutter(rng, camera: TsaiCamera, boards: np.ndarray, n: int, dot_size_m: float, level_range):
    """``n`` convex floor objects off the boards: rectangles and ellipses about dot-sized."""
    polys: list[np.ndarray] = []
    levels: list[float] = []
    w, h = camera.image_size_wh
    bmin = boards.reshape(-1, 2).min(axis=0)
    bmax = boards.reshape(-1, 2).max(axis=0)
    margin = 0.03
    tries = 0
    while len(polys) < n and tries < 200 * max(n, 1):
        tries += 1
        size = dot_size_m * rng.uniform(0.6, 1.7)
        if rng.uniform() < 0.5:
            # near the boards: within 1 m of the boards' bounding box
            p = np.array([rng.uniform(bmin[0] - 1.0, bmax[0] + 1.0), rng.uniform(bmin[1] - 1.0, bmax[1] + 1.0)])
        else:
            x, y = pixels_to_floor_m(camera, np.array([rng.uniform(0, w - 1)]), np.array([rng.uniform(0, h - 1)]))
            if not np.isfinite(x[0]):
                continue
            p = np.array([x[0], y[0]])
        yaw = rng.uniform(0, np.pi)
        R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        if rng.uniform() < 0.6:
            aspect = rng.uniform(0.6, 1.6)
            hx, hy = size / 2.0 * np.sqrt(aspect), size / 2.0 / np.sqrt(aspect)
            local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        else:
            aspect = rng.uniform(0.5, 1.5)
            t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
            local = np.column_stack([np.cos(t) * size / 2 * np.sqrt(aspect), np.sin(t) * size / 2 / np.sqrt(aspect)])
        poly = local @ R.T + p
        rad = np.max(np.linalg.norm(local, axis=1))
        # off the tiles: the polygon's disc must not come within margin of any board
        if (
            p[0] > bmin[0] - rad - margin
            and p[0] < bmax[0] + rad + margin
            and p[1] > bmin[1] - rad - margin
            and p[1] < bmax[1] + rad + margin
        ):
            continue
        # and must not overlap other clutter
        if any(
            np.linalg.norm(q.mean(axis=0) - p) < rad + np.max(np.linalg.norm(q - q.mean(axis=0), axis=1)) for q in polys
        ):
            continue
        uv = camera.project(np.column_stack([poly, np.zeros(len(poly))]))
        if not np.all(np.isfinite(uv)):
            continue
        if np.all((uv[:, 0] < 0) | (uv[:, 0] > w - 1) | (uv[:, 1] < 0) | (uv[:, 1] > h - 1)):
            continue
        polys.append(poly)
        levels.append(rng.uniform(*level_range))
    return tuple(polys), tuple(levels)


def _objects_beside(rng, boards: np.ndarray, n: int, pitch_m: float, level_range):
    """``n`` rectangles lying on the floor right beside the boards' outer edges (0-3 cm off, a
    tilt of up to 10 degrees, 0.5-3 pitches along the edge and 0.5-2 across): where the dot
    lattice would continue past the grid, so that a finder must tell them from further dots."""
    lo, hi = boards.reshape(-1, 2).min(axis=0), boards.reshape(-1, 2).max(axis=0)
    polys, levels = [], []
    for _ in range(n):
        side = int(rng.integers(0, 4))  # 0: -x, 1: +x, 2: -y, 3: +y
        along_axis = 1 if side < 2 else 0
        length = pitch_m * rng.uniform(0.5, 3.0)
        depth = pitch_m * rng.uniform(0.5, 2.0)
        gap = rng.uniform(0.0, 0.03)
        yaw = np.radians(rng.uniform(-10.0, 10.0))
        # the rectangle in (along, across) coordinates, across > 0 away from the boards
        loc = np.array([[-length / 2, 0.0], [length / 2, 0.0], [length / 2, depth], [-length / 2, depth]])
        c, s = np.cos(yaw), np.sin(yaw)
        loc = loc @ np.array([[c, s], [-s, c]])
        loc[:, 1] += gap - loc[:, 1].min()  # its nearest corner ``gap`` off the edge
        centre_along = rng.uniform(lo[along_axis], hi[along_axis])
        poly = np.empty((4, 2))
        poly[:, along_axis] = centre_along + loc[:, 0]
        outward = -1.0 if side in (0, 2) else 1.0
        edge = (lo if outward < 0 else hi)[1 - along_axis]
        poly[:, 1 - along_axis] = edge + outward * loc[:, 1]
        polys.append(_ccw(poly))
        levels.append(rng.uniform(*level_range))
    return tuple(polys), tuple(levels)


def degrade_image(
    radiance: np.ndarray,
    *,
    rng: Seed,
    blur_sigma_px: float = 0.0,
    noise_sigma: float = 0.0,
    exposure: float = 1.0,
    jpeg_quality: int | None = None,
    bit_depth: int = 8,
) -> np.ndarray:
    """Optical blur, exposure, sensor noise, quantisation and JPEG for a rendered radiance image.

    Args:
        radiance: float (H, W) or (H, W, 3) in [0, ~1].
        rng: seed or Generator.
        blur_sigma_px: Gaussian blur std, px (0 = none). Symmetric: it does not move the
            true dot centres.
        noise_sigma: std of the Gaussian noise (intensity units), plus a shot-noise term of the
            same size at full scale.
        exposure: multiplier before clipping.
        jpeg_quality: JPEG round trip at this quality (8-bit only), None for none.
        bit_depth: 8 (uint8) or 16 (uint16).
    """
    rng = rng_from(rng)
    img = np.asarray(radiance, np.float32) * float(exposure)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), float(blur_sigma_px))
    if noise_sigma > 0:
        sig = noise_sigma * np.sqrt(0.5 + 0.5 * np.clip(img, 0, 1))
        img = img + sig * rng.standard_normal(img.shape).astype(np.float32)
    img = np.clip(img, 0.0, 1.0)
    if bit_depth == 16:
        out = np.round(img * 65535.0).astype(np.uint16)
        if jpeg_quality is not None:
            raise ValueError("JPEG needs bit_depth 8")
        return out
    if bit_depth != 8:
        raise ValueError("bit_depth must be 8 or 16")
    out = np.round(img * 255.0).astype(np.uint8)
    if jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", out, [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return out


def _illumination(rng, camera: TsaiCamera, cond: PhotoConditions, grid_centre_m: np.ndarray):
    """A smooth multiplicative light field plus soft straight-edged shadows (world frame)."""
    gain = float(cond.lighting_gain)
    coeffs = rng.normal(0.0, 1.0, 6)
    theta = rng.uniform(0, 2 * np.pi)
    shadows = []
    for _ in range(int(cond.n_shadows)):
        ang = rng.uniform(0, 2 * np.pi)
        n = np.array([np.cos(ang), np.sin(ang)])
        off = float(n @ grid_centre_m + rng.uniform(-1.0, 1.0))
        soft = rng.uniform(0.02, 0.12)
        shadows.append((n, off, soft, cond.shadow_depth * rng.uniform(0.7, 1.0)))
    spot = grid_centre_m + rng.normal(0, 2.0, 2)
    cam_c = camera.position_m[:2]

    def field_fn(X, Y):
        Xs = np.where(np.isfinite(X), X, cam_c[0] + 10.0)
        Ys = np.where(np.isfinite(Y), Y, cam_c[1] + 10.0)
        dxs = (Xs - spot[0]) / 4.0
        dys = (Ys - spot[1]) / 4.0
        a, b = np.cos(theta), np.sin(theta)
        s = coeffs[0] * (a * dxs + b * dys) + 0.5 * coeffs[1] * (dxs * dxs + dys * dys) + 0.3 * coeffs[2] * dxs * dys
        # relative to the light at the grid centre (s = 0 there): within exp(+-gain / 2)
        L = np.exp(0.5 * gain * np.tanh(s))
        for n, off, soft, depth in shadows:
            t = (n[0] * Xs + n[1] * Ys - off) / soft
            L = L * (1.0 - depth / (1.0 + np.exp(-np.clip(t, -50, 50))))
        return L.astype(np.float32)

    return field_fn


def grid_photo(
    rows: int,
    cols: int,
    conditions: PhotoConditions = CONDITIONS["clean"],
    *,
    rng: Seed,
    target: DominoTarget = DominoTarget(),
) -> GridPhoto:
    """A random photo of a rows x cols domino dot grid under ``conditions``, with exact truth.

    The grid's rows step along world +Y by ``target.pitch_width_m`` (0.382 m) and its columns
    along +X by ``target.pitch_length_m`` (0.510 m), centred on the origin. The camera is
    random (elevation, azimuth, roll, distance fitted so the grid spans a random fraction of
    the image), then the scene is rendered (:func:`render_floor`) and degraded
    (:func:`degrade_image`).

    Args:
        rows, cols: grid size in dots (>= 1).
        conditions: a :class:`PhotoConditions` (e.g. ``CONDITIONS["blur"]``).
        rng: seed or Generator (required: photos must be reproducible).
        target: tile and dot dimensions.
    """
    rng = rng_from(rng)
    cond = conditions
    if rows < 1 or cols < 1:
        raise ValueError("rows and cols must be >= 1")
    if cond.target is not None:
        target = cond.target
    if cond.dot_shape is not None and cond.dot_shape != target.dot_shape:
        target = dataclasses.replace(target, dot_shape=cond.dot_shape)
    er = np.array([0.0, target.pitch_width_m])
    ec = np.array([target.pitch_length_m, 0.0])
    origin = -((cols - 1) * ec + (rows - 1) * er) / 2.0
    grid = GridSpec(rows, cols, tuple(origin), tuple(er), tuple(ec))
    seam = rng.uniform(*cond.seam_m)
    margins = None if cond.sheet_margin_range is None else tuple(rng.uniform(*cond.sheet_margin_range, 4))
    boards, dots, dot_rc = dotted_grid_scene(
        grid, target, seam_m=seam, extra_rows=cond.extra_tile_rows, sheet_margins=margins
    )
    centre = origin + ((cols - 1) * ec + (rows - 1 + cond.extra_tile_rows) * er) / 2.0
    camera = _camera_fitting_grid(rng, boards.reshape(-1, 2), cond, centre)

    # reflectances
    if cond.contrast == "low":
        lo = rng.uniform(0.25, 0.4)
        hi = lo * rng.uniform(1.25, 1.45)
    else:
        lo = rng.uniform(0.04, 0.12)
        hi = rng.uniform(0.8, 0.95)
    if cond.polarity == "light":
        dot_level, board_level = hi, lo
        clutter_range = (0.75 * hi, min(1.0, 1.1 * hi))
    elif cond.polarity == "dark":
        dot_level, board_level = lo, hi
        clutter_range = (0.8 * lo, 1.3 * lo)
    else:
        raise ValueError("polarity must be 'light' or 'dark'")
    floor_level = rng.uniform(*cond.floor_level_range)
    clutter, clutter_levels = _random_clutter(rng, camera, boards, cond.n_clutter, target.dot_size_m, clutter_range)
    if cond.n_beside:
        pitch = min(target.pitch_length_m, target.pitch_width_m)
        more, more_levels = _objects_beside(rng, boards, cond.n_beside, pitch, clutter_range)
        clutter, clutter_levels = clutter + more, clutter_levels + more_levels

    def tint(spread):
        return tuple(float(x) for x in np.clip(1.0 + rng.normal(0, spread, 3), 0.5, 1.3))

    scene = FloorScene(
        dots_m=dots,
        boards_m=boards,
        clutter_m=clutter,
        clutter_level=clutter_levels,
        dot_level=dot_level,
        board_level=board_level,
        floor_level=floor_level,
        floor_contrast=rng.uniform(*cond.floor_contrast_range),
        floor_seed=int(rng.integers(0, 2**31)),
        floor_pattern=cond.floor_pattern,
        floor_tint_bgr=tint(0.2),
        board_tint_bgr=tint(0.1),
        dot_tint_bgr=tint(0.03),
        clutter_tint_bgr=tint(0.15),
    )
    illum = _illumination(rng, camera, cond, centre)
    radiance = render_floor(
        camera, scene, rng=rng, supersample=cond.supersample, colour=cond.colour, illumination=illum
    )
    image = degrade_image(
        radiance,
        rng=rng,
        blur_sigma_px=rng.uniform(*cond.blur_sigma_px),
        noise_sigma=rng.uniform(*cond.noise_sigma),
        exposure=rng.uniform(*cond.exposure_range),
        jpeg_quality=cond.jpeg_quality,
        bit_depth=cond.bit_depth,
    )

    in_grid = dot_rc[:, 0] < rows
    centres = dots.mean(axis=1)
    pts = camera.project(np.column_stack([centres[in_grid], np.zeros(in_grid.sum())]))
    nv = dots.shape[1]
    corners = camera.project(np.column_stack([dots[in_grid].reshape(-1, 2), np.zeros(nv * in_grid.sum())]))
    all_pts = camera.project(np.column_stack([centres, np.zeros(len(centres))]))
    return GridPhoto(
        image=image,
        camera=camera,
        grid=grid,
        points_px=pts,
        dot_corners_px=corners.reshape(-1, nv, 2),
        all_dots_px=all_pts,
        scene=scene,
        conditions=cond,
    )
