"""Floor coverage of planned cameras: footprints, pixel density, overlap, blind spots, warnings.

Everything is computed on a floor raster (square cells of ``resolution_m``, row 0 at the top =
largest y, "north up"), vectorised with numpy:

- **Visibility**: a floor point is seen by a camera when it projects inside the image (Tsai
  model with distortion, :meth:`TsaiCamera.project`), lies in front of the camera, inside the floor
  polygon, and the segment from the camera centre to it passes through no wall. Walls are vertical
  rectangles standing on their 2-D segment from z = 0 to ``wall_height_m``; a camera mounted above
  the walls sees over them where the line of sight clears the top. The floor outline blocks nothing.
- **Pixel density** (px/m), two definitions:

  * ``"en62676"`` (default): EN 62676-4 / IEC 62676-4 pixel density: pixels per metre of target
    width for a target at the point (at height ``target_height_m``, default the floor), width
    measured horizontally and perpendicular to the line of sight: ``|d uv / d s|`` along that
    direction (central differences of the full projection, so distortion is included). Bands
    (EN 62676-4 "DORI" values): monitoring 12.5, detection 25, observation 62.5, recognition 125,
    identification 250 px/m. The brief lists 12 and 62 for two of them: those are these values
    rounded.
  * ``"floor"``: sqrt |det J| of the floor -> image map (pixels per metre of floor, the
    geometric mean of the two foreshortened directions). For a nadir pinhole at height H both
    equal f / (dx H).
- **Overlap** count, **blind spots** (floor seen by no camera: 8-connected regions with area and
  centroid), **footprint polygons** (contours of the visibility mask), and **warnings** for views
  that make Tsai's coplanar method ill-conditioned: the floor nearly parallel to the image plane
  (optical axis within ``nadir_warn_deg`` = 30 deg of straight down; Willson's advice for Tsai),
  grazing views (axis within ``grazing_warn_deg`` of the horizon) and views where the dots would
  image too small to find.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..geometry.camera_model import TsaiCamera
from ..progress import ProgressFn, call
from .layout import points_in_polygon

if TYPE_CHECKING:
    from typing import Any

    from ..hints import ArrayLike
    from ..plan.site import Site

#: (lower bound px/m, name) of the EN 62676-4 bands, ascending. Band index k >= 1 means
#: density >= BAND_THRESHOLDS_PX_PER_M[k - 1]; 0 is below monitoring; -1 not seen.
BAND_THRESHOLDS_PX_PER_M: tuple[float, ...] = (12.5, 25.0, 62.5, 125.0, 250.0)
BAND_NAMES: tuple[str, ...] = (
    "below monitoring",
    "monitoring",
    "detection",
    "observation",
    "recognition",
    "identification",
)
#: RGB colour of each band index 0..5, then "not seen" (index -1) and "outside the floor".
BAND_RGB: tuple[tuple[int, int, int], ...] = (
    (120, 120, 120),
    (70, 110, 220),
    (60, 190, 220),
    (90, 200, 90),
    (250, 200, 40),
    (230, 60, 40),
)
UNSEEN_RGB = (45, 45, 45)
OUTSIDE_RGB = (255, 255, 255)


# ----------------------------------------------------------------------------- raster
@dataclass(frozen=True, eq=False)
class FloorRaster:
    """A north-up raster over the floor's bounding box (or the part of it the cameras see).

    Cell (r, c) has centre ``(x0 + (c + 0.5) res, y1 - (r + 0.5) res)``.

    Attributes:
        x0_m, y1_m: world x of the left edge and y of the top edge.
        resolution_m: cell size.
        shape: (rows, cols).
        inside: (rows, cols) bool, cell centre inside the floor polygon.
    """

    x0_m: float
    y1_m: float
    resolution_m: float
    shape: tuple[int, int]
    inside: np.ndarray

    @classmethod
    def for_floor(
        cls,
        floor_m: np.ndarray,
        resolution_m: float = 0.05,
        max_cells: int = 2_000_000,
        extent_m: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> FloorRaster:
        """A raster over the floor's bounding box (or over ``extent_m`` = (lo (2,), hi (2,)) inside it);
        the resolution is coarsened to stay under ``max_cells``."""
        floor = np.asarray(floor_m, dtype=float).reshape(-1, 2)
        lo, hi = floor.min(axis=0), floor.max(axis=0)
        if extent_m is not None:
            lo = np.maximum(lo, np.asarray(extent_m[0], float))
            hi = np.maximum(np.minimum(hi, np.asarray(extent_m[1], float)), lo + 1e-6)
        res = float(resolution_m)
        span = hi - lo
        if span[0] * span[1] / res**2 > max_cells:
            res = float(np.sqrt(span[0] * span[1] / max_cells))
        cols, rows = int(np.ceil(span[0] / res)), int(np.ceil(span[1] / res))
        r = cls(float(lo[0]), float(lo[1] + rows * res), res, (rows, cols), np.zeros((rows, cols), bool))
        inside = np.zeros((rows, cols), bool)
        chunk_rows = max(1, (1 << 20) // max(cols, 1))  # a few MB of temporaries on any floor
        for r0 in range(0, rows, chunk_rows):
            rr = np.arange(r0, min(r0 + chunk_rows, rows))
            inside[rr[0] : rr[-1] + 1] = points_in_polygon(r.centres_m(rr).reshape(-1, 2), floor).reshape(len(rr), cols)
        inside.setflags(write=False)
        object.__setattr__(r, "inside", inside)
        return r

    def centres_m(self, rows: slice | None = None, cols: slice | None = None) -> np.ndarray:
        """World XY (R, C, 2) of cell centres (optionally for index ranges ``rows``, ``cols``)."""
        rr = np.arange(self.shape[0]) if rows is None else np.asarray(rows)
        cc = np.arange(self.shape[1]) if cols is None else np.asarray(cols)
        x = self.x0_m + (cc + 0.5) * self.resolution_m
        y = self.y1_m - (rr + 0.5) * self.resolution_m
        X, Y = np.meshgrid(x, y)
        return np.stack([X, Y], axis=-1)

    def world_to_rc(self, xy_m: np.ndarray) -> np.ndarray:
        """World XY (N, 2) -> fractional (col, row) (N, 2) in raster pixels (centre of cell (0,0) = (0, 0))."""
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [(xy[:, 0] - self.x0_m) / self.resolution_m - 0.5, (self.y1_m - xy[:, 1]) / self.resolution_m - 0.5]
        )

    def rc_to_world(self, colrow: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`world_to_rc`."""
        cr = np.asarray(colrow, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.x0_m + (cr[:, 0] + 0.5) * self.resolution_m, self.y1_m - (cr[:, 1] + 0.5) * self.resolution_m]
        )

    @property
    def cell_area_m2(self) -> float:
        return self.resolution_m**2


# ----------------------------------------------------------------------------- geometry
def occluded_by_walls(
    centre_m: np.ndarray, points_m: np.ndarray, walls_m: np.ndarray, wall_height_m: float, eps: float = 1e-9
) -> np.ndarray:
    """Which points are hidden from a camera centre by walls.

    A wall is the vertical rectangle over its segment AB from z = 0 to ``wall_height_m``. The
    sight line C + t (P - C), 0 < t < 1, is blocked when its ground track crosses AB at a height
    ``C_z + t (P_z - C_z) <= wall_height_m``. Points on the wall's foot (t = 1) are not blocked.

    Args:
        centre_m: (3,) camera centre.
        points_m: (M, 3) world points (or (M, 2) on the floor).
        walls_m: (K, 2, 2) wall segments.
        wall_height_m: wall height.

    Returns:
        (M,) bool.
    """
    c = np.asarray(centre_m, dtype=float).reshape(3)
    p = np.asarray(points_m, dtype=float)
    if p.shape[-1] == 2:
        p = np.concatenate([p.reshape(-1, 2), np.zeros((p.size // 2, 1))], axis=1)
    p = p.reshape(-1, 3)
    walls = np.asarray(walls_m, dtype=float).reshape(-1, 2, 2)
    hidden = np.zeros(len(p), dtype=bool)
    if not len(walls) or not len(p):
        return hidden
    # cull walls whose bounding box misses the bounding box of all sight lines
    lo = np.minimum(p[:, :2].min(axis=0), c[:2])
    hi = np.maximum(p[:, :2].max(axis=0), c[:2])
    wlo, whi = walls.min(axis=1), walls.max(axis=1)
    keep = np.all((whi >= lo - 1e-9) & (wlo <= hi + 1e-9), axis=1)
    walls = walls[keep]
    if len(walls) > 8 and len(p) > 64:
        return _occluded_tiled(c, p, walls, wall_height_m, eps)
    return _occluded_loop(c, p, walls, wall_height_m, eps)


def _occluded_tiled(c, p, walls, wall_height_m, eps, tile_m: float = 2.0) -> np.ndarray:
    """:func:`occluded_by_walls` for many walls: points are grouped in square tiles and each
    group is tested only against the walls whose bounding box meets its sight-line box."""
    hidden = np.zeros(len(p), dtype=bool)
    key = np.floor(p[:, :2] / tile_m).astype(np.int64)
    order = np.lexsort((key[:, 1], key[:, 0]))
    ks = key[order]
    brk = np.flatnonzero(np.any(np.diff(ks, axis=0) != 0, axis=1)) + 1
    groups = np.split(order, brk)
    wlo, whi = walls.min(axis=1), walls.max(axis=1)
    for g in groups:
        q = p[g]
        lo = np.minimum(q[:, :2].min(axis=0), c[:2])
        hi = np.maximum(q[:, :2].max(axis=0), c[:2])
        keep = np.all((whi >= lo - 1e-9) & (wlo <= hi + 1e-9), axis=1)
        if keep.any():
            hidden[g] = (
                occluded_by_walls(c, q, walls[keep], wall_height_m, eps)
                if keep.sum() <= 8 or len(q) <= 64
                else _occluded_loop(c, q, walls[keep], wall_height_m, eps)
            )
    return hidden


def _occluded_loop(c, p, walls, wall_height_m, eps) -> np.ndarray:
    hidden = np.zeros(len(p), dtype=bool)
    dx, dy = p[:, 0] - c[0], p[:, 1] - c[1]
    for a, b in walls:
        ex, ey = b[0] - a[0], b[1] - a[1]
        den = dx * ey - dy * ex
        wx, wy = a[0] - c[0], a[1] - c[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / den
            s = (wx * dy - wy * dx) / den
        z = c[2] + t * (p[:, 2] - c[2])
        hidden |= (np.abs(den) > 1e-15) & (t > eps) & (t < 1.0 - 1e-7) & (s >= 0.0) & (s <= 1.0) & (z <= wall_height_m)
    return hidden


def in_image(camera: TsaiCamera, uv_px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
    """Which pixels (N, 2) lie inside the image area shrunk by ``margin_px`` (NaN -> False).

    The image area is [-0.5, W - 0.5] x [-0.5, H - 0.5] in the pixel-centre convention.
    """
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    w, h = camera.image_size_wh
    with np.errstate(invalid="ignore"):
        return (
            (uv[:, 0] >= -0.5 + margin_px)
            & (uv[:, 0] <= w - 0.5 - margin_px)
            & (uv[:, 1] >= -0.5 + margin_px)
            & (uv[:, 1] <= h - 0.5 - margin_px)
        )


def image_border_on_floor_m(
    camera: TsaiCamera, n_per_side: int = 32, max_range_m: float = 100.0, grow_px: float = 0.0
) -> np.ndarray:
    """The image border (grown by ``grow_px`` on every side) back-projected to z = 0: the
    footprint over an unbounded empty floor.

    Border pixels past a lens's fold (no ray) are moved in onto it (``pixels_within_fold``); those
    whose rays miss the floor (at or above the horizon) are replaced by the point ``max_range_m``
    from the camera's foot along the ray's heading, and farther hits are pulled in to it: finite.

    Returns:
        (4 n_per_side, 2) world XY polygon, in image-border order (clockwise in the image).
    """
    w, h = camera.image_size_wh
    t = np.linspace(0.0, 1.0, n_per_side, endpoint=False)
    u0, u1, v0, v1 = -0.5 - grow_px, w - 0.5 + grow_px, -0.5 - grow_px, h - 0.5 + grow_px
    border = np.concatenate(
        [
            np.column_stack([u0 + t * (u1 - u0), np.full_like(t, v0)]),
            np.column_stack([np.full_like(t, u1), v0 + t * (v1 - v0)]),
            np.column_stack([u1 - t * (u1 - u0), np.full_like(t, v1)]),
            np.column_stack([np.full_like(t, u0), v1 - t * (v1 - v0)]),
        ]
    )
    border = camera.pixels_within_fold(border)
    c = camera.position_m
    d = camera.pixel_rays_world(border)
    hit = camera.backproject_to_plane(border, 0.0)[:, :2]
    horiz = d[:, :2] / np.maximum(np.linalg.norm(d[:, :2], axis=1, keepdims=True), 1e-12)
    far = c[:2] + max_range_m * horiz
    rng = np.linalg.norm(hit - c[:2], axis=1)
    bad = ~np.isfinite(rng) | (rng > max_range_m)
    return np.where(bad[:, None], far, hit)


def _horizontal_perp(camera: TsaiCamera, points_m: np.ndarray) -> np.ndarray:
    """Unit horizontal directions (N, 3) perpendicular to the sight lines to ``points_m``."""
    c = camera.position_m
    r = points_m - c
    e = np.column_stack([-r[:, 1], r[:, 0], np.zeros(len(r))])
    n = np.linalg.norm(e, axis=1)
    xa = camera.R_cam_world[0].copy()  # camera x axis in the world, for points right below it
    xa[2] = 0.0
    xa = xa / max(np.linalg.norm(xa), 1e-12)
    small = n < 1e-9
    e[small] = xa
    n[small] = 1.0
    return e / n[:, None]


def pixel_density_px_per_m(
    camera: TsaiCamera, points_m: np.ndarray, definition: str = "en62676", delta_m: float = 1e-3
) -> np.ndarray:
    """Pixel density (N,) at world points (N, 3) (see the module docstring for the definitions).

    Central differences of :meth:`TsaiCamera.project` with step ``delta_m``; NaN where a sample
    falls behind the camera or past the distortion fold.
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    if definition == "en62676":
        e = _horizontal_perp(camera, p)
        d = camera.project(p + delta_m * e) - camera.project(p - delta_m * e)
        return np.linalg.norm(d, axis=1) / (2.0 * delta_m)
    if definition == "floor":
        ex = np.array([delta_m, 0.0, 0.0])
        ey = np.array([0.0, delta_m, 0.0])
        jx = (camera.project(p + ex) - camera.project(p - ex)) / (2 * delta_m)
        jy = (camera.project(p + ey) - camera.project(p - ey)) / (2 * delta_m)
        return np.sqrt(np.abs(jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]))
    raise ValueError(f"unknown density definition {definition!r}; use 'en62676' or 'floor'")


def density_band(density_px_per_m: np.ndarray) -> np.ndarray:
    """EN 62676-4 band index (int8, same shape): -1 NaN/not seen, 0 below monitoring ... 5 identification."""
    d = np.asarray(density_px_per_m, dtype=float)
    out = np.searchsorted(np.asarray(BAND_THRESHOLDS_PX_PER_M), np.nan_to_num(d, nan=-1.0), side="right")
    out = out.astype(np.int8)
    out[~np.isfinite(d)] = -1
    return out


def nadir_angle_deg(camera: TsaiCamera) -> float:
    """Angle between the optical axis and straight down (0 = looking straight down), degrees."""
    axis = camera.R_cam_world[2]
    return float(np.degrees(np.arccos(np.clip(-axis[2], -1.0, 1.0))))


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class CoverageWarning:
    """A per-camera warning: ``kind`` in near_nadir | grazing | no_floor | tiny_dots | axis_misses_floor."""

    camera: str
    kind: str
    message: str


@dataclass(frozen=True)
class BlindSpot:
    """A connected floor region seen by no camera."""

    area_m2: float
    centroid_m: tuple[float, float]
    bbox_m: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax


@dataclass(frozen=True, eq=False)
class CameraCoverage:
    """One camera's coverage, on the raster window ``rows`` x ``cols`` (slices).

    Attributes:
        name: camera name.
        rows, cols: the raster window the arrays cover.
        visible: (R, C) bool.
        density_px_per_m: (R, C) float, NaN where not visible.
        area_m2: floor area seen.
        footprints_m: outer contours of the visible area, each (N, 2) world XY.
        nadir_angle_deg: optical axis angle from straight down.
    """

    name: str
    rows: slice
    cols: slice
    visible: np.ndarray
    density_px_per_m: np.ndarray
    area_m2: float
    footprints_m: tuple[np.ndarray, ...]
    nadir_angle_deg: float

    def full(self, raster: FloorRaster, which: str = "visible") -> np.ndarray:
        """The window's array pasted into a full-raster array (False / NaN outside)."""
        if which == "visible":
            out = np.zeros(raster.shape, bool)
            out[self.rows, self.cols] = self.visible
        else:
            out = np.full(raster.shape, np.nan)
            out[self.rows, self.cols] = self.density_px_per_m
        return out


@dataclass(frozen=True, eq=False)
class CoverageResult:
    """Coverage of a camera set on one floor raster.

    Attributes:
        raster: the floor raster.
        definition: density definition ("en62676" or "floor").
        cameras: per-camera coverage.
        overlap_count: (rows, cols) int: cameras seeing each cell.
        best_density_px_per_m: (rows, cols) highest density over the cameras (NaN unseen).
        band: (rows, cols) int8 band index of the best density (-1 unseen or off the floor).
        blind_spots: floor regions no camera sees, largest first.
        warnings: per-camera warnings.
    """

    raster: FloorRaster
    definition: str
    cameras: tuple[CameraCoverage, ...]
    overlap_count: np.ndarray
    best_density_px_per_m: np.ndarray
    band: np.ndarray
    blind_spots: tuple[BlindSpot, ...]
    warnings: tuple[CoverageWarning, ...]
    floor_area_m2: float | None = None

    @property
    def raster_floor_area_m2(self) -> float:
        return float(self.raster.inside.sum()) * self.raster.cell_area_m2

    def band_area_m2(self) -> dict[str, float]:
        """Floor area (m^2) whose best density falls in each band, plus "not seen" (the floor outside
        the raster included when the raster covers only what the cameras see)."""
        a = self.raster.cell_area_m2
        out = {name: float(np.sum((self.band == k) & self.raster.inside)) * a for k, name in enumerate(BAND_NAMES)}
        out["not seen"] = float(np.sum((self.band < 0) & self.raster.inside)) * a
        if self.floor_area_m2 is not None:
            out["not seen"] += max(self.floor_area_m2 - self.raster_floor_area_m2, 0.0)
        return out

    def summary(self) -> dict:
        """JSON-ready summary (areas, blind spots, warnings)."""
        floor_area = self.raster_floor_area_m2 if self.floor_area_m2 is None else self.floor_area_m2
        seen = float(np.sum((self.overlap_count > 0) & self.raster.inside)) * self.raster.cell_area_m2
        r = self.raster
        return {
            "definition": self.definition,
            "resolution_m": self.raster.resolution_m,
            "raster_extent_m": [
                round(r.x0_m, 3),
                round(r.y1_m - r.shape[0] * r.resolution_m, 3),
                round(r.x0_m + r.shape[1] * r.resolution_m, 3),
                round(r.y1_m, 3),
            ],
            "floor_area_m2": round(floor_area, 3),
            "seen_area_m2": round(seen, 3),
            "band_area_m2": {k: round(v, 3) for k, v in self.band_area_m2().items()},
            "cameras": [
                {"name": c.name, "area_m2": round(c.area_m2, 3), "nadir_angle_deg": round(c.nadir_angle_deg, 2)}
                for c in self.cameras
            ],
            "blind_spots": [
                {
                    "area_m2": round(b.area_m2, 3),
                    "centroid_m": [round(x, 3) for x in b.centroid_m],
                    "bbox_m": [round(x, 3) for x in b.bbox_m],
                }
                for b in self.blind_spots
            ],
            "warnings": [{"camera": w.camera, "kind": w.kind, "message": w.message} for w in self.warnings],
        }


def _contours_world(mask: np.ndarray, raster: FloorRaster, r0: int, c0: int, min_cells: int = 4) -> tuple:
    import cv2

    m = np.ascontiguousarray(mask.astype(np.uint8))
    if not m.any():
        return ()
    found = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    contours = found[0] if len(found) == 2 else found[1]
    out = []
    for cnt in contours:
        pts = cnt.reshape(-1, 2).astype(float)
        if len(pts) < 3 or cv2.contourArea(cnt) < min_cells:
            continue
        pts[:, 0] += c0
        pts[:, 1] += r0
        out.append(raster.rc_to_world(pts))
    return tuple(out)


def camera_coverage(
    name: str,
    camera: TsaiCamera,
    raster: FloorRaster,
    walls_m: np.ndarray,
    wall_height_m: float,
    *,
    definition: str = "en62676",
    target_height_m: float = 0.0,
    margin_px: float = 0.0,
) -> CameraCoverage:
    """Visibility and density of one camera on the raster (see the module docstring)."""
    diag = float(np.hypot(raster.shape[0], raster.shape[1]) * raster.resolution_m)
    c = camera.position_m
    border = image_border_on_floor_m(camera, max_range_m=diag + float(np.hypot(*c[:2])) + 1.0)
    border = np.vstack([border, c[None, :2]]) if nadir_angle_deg(camera) > 89.0 else border
    cr = raster.world_to_rc(border)
    rows_n, cols_n = raster.shape
    c_lo = int(np.clip(np.floor(cr[:, 0].min()) - 1, 0, cols_n))
    c_hi = int(np.clip(np.ceil(cr[:, 0].max()) + 2, 0, cols_n))
    r_lo = int(np.clip(np.floor(cr[:, 1].min()) - 1, 0, rows_n))
    r_hi = int(np.clip(np.ceil(cr[:, 1].max()) + 2, 0, rows_n))
    rows, cols = slice(r_lo, r_hi), slice(c_lo, c_hi)
    win_shape = (r_hi - r_lo, c_hi - c_lo)
    vis = np.zeros(win_shape, bool)
    dens = np.full(win_shape, np.nan)
    if win_shape[0] > 0 and win_shape[1] > 0:
        inside = raster.inside[rows, cols]
        xy = raster.centres_m(np.arange(r_lo, r_hi), np.arange(c_lo, c_hi)).reshape(-1, 2)
        idx = np.flatnonzero(inside.ravel())
        pts = np.column_stack([xy[idx], np.zeros(len(idx))])
        ok = in_image(camera, camera.project(pts), margin_px)
        idx, pts = idx[ok], pts[ok]
        ok = ~occluded_by_walls(c, pts, walls_m, wall_height_m)
        idx, pts = idx[ok], pts[ok]
        vis.ravel()[idx] = True
        q = pts.copy()
        q[:, 2] = target_height_m
        dens.ravel()[idx] = pixel_density_px_per_m(camera, q, definition)
    area = float(vis.sum()) * raster.cell_area_m2
    return CameraCoverage(
        name=name,
        rows=rows,
        cols=cols,
        visible=vis,
        density_px_per_m=dens,
        area_m2=area,
        footprints_m=_contours_world(vis, raster, r_lo, c_lo),
        nadir_angle_deg=nadir_angle_deg(camera),
    )


def camera_warnings(
    name: str,
    camera: TsaiCamera,
    cov: CameraCoverage | None = None,
    raster: FloorRaster | None = None,
    *,
    dot_size_m: float = 0.216,
    nadir_warn_deg: float = 30.0,
    grazing_warn_deg: float = 15.0,
    min_dot_px: float = 5.0,
) -> list[CoverageWarning]:
    """Warnings for views that make Tsai's coplanar calibration ill-conditioned or the dots unfindable.

    Tsai's coplanar method degenerates as the calibration plane becomes parallel to the image plane
    (Tsai 1987; Willson advises >= 30 deg of tilt), so a camera looking nearly straight down gets
    ``near_nadir``. ``tiny_dots`` uses the floor density sqrt|det J| times the dot size as the imaged
    dot side, over a sample of the visible floor (needs ``cov`` and ``raster``).
    """
    out = []
    nad = nadir_angle_deg(camera)
    if nad < nadir_warn_deg:
        out.append(
            CoverageWarning(
                name,
                "near_nadir",
                f"optical axis {nad:.0f} deg from straight down: the floor is nearly parallel "
                f"to the image plane, which makes Tsai's coplanar solution ill-conditioned; tilt "
                f"the camera to at least {nadir_warn_deg:.0f} deg from the vertical",
            )
        )
    if nad >= 90.0:
        out.append(
            CoverageWarning(
                name,
                "axis_misses_floor",
                f"the optical axis points {nad - 90:.0f} deg above the horizon and never meets "
                "the floor; aim the camera down at the floor",
            )
        )
    elif nad > 90.0 - grazing_warn_deg:
        out.append(
            CoverageWarning(
                name,
                "grazing",
                f"grazing view: optical axis only {90 - nad:.0f} deg below the horizon; dots are "
                "strongly foreshortened; aim the camera further down",
            )
        )
    if cov is not None:
        if not cov.visible.any():
            out.append(
                CoverageWarning(
                    name,
                    "no_floor",
                    "sees no floor (walls or the floor outline hide its whole view); move or re-aim the camera",
                )
            )
        elif raster is not None:
            ys, xs = np.nonzero(cov.visible)
            sel = np.linspace(0, len(ys) - 1, min(len(ys), 4000)).astype(int)
            xy = raster.rc_to_world(np.column_stack([xs[sel] + cov.cols.start, ys[sel] + cov.rows.start]))
            pts = np.column_stack([xy, np.zeros(len(xy))])
            side_px = pixel_density_px_per_m(camera, pts, "floor") * dot_size_m
            frac_small = float(np.mean(~(side_px >= min_dot_px)))
            if frac_small > 0.5:
                out.append(
                    CoverageWarning(
                        name,
                        "tiny_dots",
                        f"{100 * frac_small:.0f}% of its view images a {1000 * dot_size_m:.0f} mm "
                        f"dot smaller than {min_dot_px:.0f} px; use a longer lens, move the camera "
                        "closer or use bigger dots",
                    )
                )
    return out


def compute_coverage(
    cameras: Mapping[str, TsaiCamera] | Sequence[tuple[str, TsaiCamera]],
    floor_m: np.ndarray,
    walls_m: np.ndarray | None = None,
    wall_height_m: float = 2.5,
    *,
    resolution_m: float = 0.05,
    definition: str = "en62676",
    target_height_m: float = 0.0,
    margin_px: float = 0.0,
    max_cells: int = 2_000_000,
    dot_size_m: float = 0.216,
    min_blind_spot_m2: float = 0.05,
    nadir_warn_deg: float = 30.0,
    progress: ProgressFn | None = None,
    extent_m: tuple[np.ndarray, np.ndarray] | None = None,
) -> CoverageResult:
    """Coverage of a set of cameras on a floor polygon with walls.

    Args:
        cameras: name -> TsaiCamera (or (name, camera) pairs).
        floor_m: (N, 2) floor polygon.
        walls_m: (K, 2, 2) wall segments (None: none).
        wall_height_m: wall height.
        resolution_m: raster cell size (coarsened to keep under ``max_cells`` cells).
        definition: "en62676" or "floor" (module docstring).
        target_height_m: height at which EN 62676-4 density is evaluated (visibility is the floor's).
        margin_px: shrink the image by this many pixels.
        dot_size_m: dot size, for the tiny-dot warning.
        min_blind_spot_m2: smaller unseen regions are not listed.
        nadir_warn_deg: near-nadir warning threshold.
        progress: optional progress callback.
        extent_m: (lo (2,), hi (2,)) world box the raster covers (default the floor's bounding box;
            :func:`coverage_extent_m` gives the part the cameras see). Floor outside it counts as
            not seen; blind spots are listed inside it.

    Returns:
        :class:`CoverageResult`.
    """
    import cv2

    items = list(cameras.items()) if isinstance(cameras, Mapping) else list(cameras)
    walls = np.zeros((0, 2, 2)) if walls_m is None else np.asarray(walls_m, dtype=float).reshape(-1, 2, 2)
    raster = FloorRaster.for_floor(floor_m, resolution_m, max_cells, extent_m)
    overlap = np.zeros(raster.shape, np.int32)
    best = np.full(raster.shape, np.nan)
    covs, warns = [], []
    for k, (name, cam) in enumerate(items):
        call(progress, k, len(items), f"coverage {name}")
        cov = camera_coverage(
            name,
            cam,
            raster,
            walls,
            wall_height_m,
            definition=definition,
            target_height_m=target_height_m,
            margin_px=margin_px,
        )
        covs.append(cov)
        overlap[cov.rows, cov.cols] += cov.visible
        win = best[cov.rows, cov.cols]
        np.fmax(win, cov.density_px_per_m, out=win)
        warns += camera_warnings(name, cam, cov, raster, dot_size_m=dot_size_m, nadir_warn_deg=nadir_warn_deg)
    call(progress, len(items), len(items), "coverage done")
    band = density_band(best)
    band[~raster.inside] = -1
    blind = (overlap == 0) & raster.inside
    spots = []
    if blind.any():
        n, lab, stats, cents = cv2.connectedComponentsWithStats(blind.astype(np.uint8), connectivity=8)
        for q in range(1, n):
            area = float(stats[q, cv2.CC_STAT_AREA]) * raster.cell_area_m2
            if area < min_blind_spot_m2:
                continue
            x, y, w, h = (
                int(stats[q, s]) for s in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT)
            )
            cxy = raster.rc_to_world(cents[q][None])[0]
            lo = raster.rc_to_world(np.array([[x - 0.5, y + h - 0.5]]))[0]
            hi = raster.rc_to_world(np.array([[x + w - 0.5, y - 0.5]]))[0]
            spots.append(
                BlindSpot(
                    area, (float(cxy[0]), float(cxy[1])), (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
                )
            )
    spots.sort(key=lambda b: -b.area_m2)
    from .layout import polygon_area_m2

    return CoverageResult(
        raster=raster,
        definition=definition,
        cameras=tuple(covs),
        overlap_count=overlap,
        best_density_px_per_m=best,
        band=band,
        blind_spots=tuple(spots),
        warnings=tuple(warns),
        floor_area_m2=abs(polygon_area_m2(floor_m)) if extent_m is not None else None,
    )


#: Bytes a coverage raster cell costs (overlap count, best density, band, floor mask, the figures'
#: pixels and the per-camera windows' temporaries; measured on the sample site and 1 km floors).
COVERAGE_BYTES_PER_CELL = 40


def coverage_extent_m(
    cameras: Mapping[str, TsaiCamera] | Sequence[tuple[str, TsaiCamera]], floor_m: np.ndarray, margin_m: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """(lo (2,), hi (2,)): the world box around every camera's footprint on the floor (image border
    back-projected, :func:`image_border_on_floor_m`), inside the floor's bounding box: the only floor
    a coverage raster needs to cover."""
    floor = np.asarray(floor_m, dtype=float).reshape(-1, 2)
    flo, fhi = floor.min(axis=0), floor.max(axis=0)
    diag = float(np.linalg.norm(fhi - flo))
    items = list(cameras.values()) if isinstance(cameras, Mapping) else [c for _, c in cameras]
    if not items:
        return flo, fhi
    pts = []
    for cam in items:
        c = cam.position_m
        far = diag + float(np.linalg.norm(c[:2] - np.clip(c[:2], flo, fhi))) + 1.0
        pts.append(image_border_on_floor_m(cam, max_range_m=far))
        pts.append(c[None, :2])
    p = np.vstack(pts)
    lo = np.maximum(p.min(axis=0) - margin_m, flo)
    hi = np.minimum(p.max(axis=0) + margin_m, fhi)
    return lo, np.maximum(hi, lo)


def coverage_cells(extent_m: tuple[ArrayLike, ArrayLike], resolution_m: float) -> int:
    """Raster cells a coverage over ``extent_m`` at ``resolution_m`` has."""
    span = np.asarray(extent_m[1], float) - np.asarray(extent_m[0], float)
    return int(np.ceil(span[0] / resolution_m)) * int(np.ceil(span[1] / resolution_m))


def coverage_resolution_for(extent_m: tuple[ArrayLike, ArrayLike], max_bytes: float) -> float:
    """The finest resolution (m, rounded up to 1-2-5 steps) whose raster over ``extent_m`` fits ``max_bytes``."""
    span = np.asarray(extent_m[1], float) - np.asarray(extent_m[0], float)
    res = float(np.sqrt(max(span[0] * span[1], 1e-12) * COVERAGE_BYTES_PER_CELL / max_bytes))
    for resolution in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        if resolution >= res and coverage_cells(extent_m, resolution) * COVERAGE_BYTES_PER_CELL <= max_bytes:
            return resolution
    return float(np.ceil(res))


def coverage_for_site(site: Site, **kw: Any) -> CoverageResult:
    """:func:`compute_coverage` for every camera of a :class:`core.plan.site.Site`, on the part of the
    floor the cameras see (:func:`coverage_extent_m`) unless ``extent_m`` is given."""
    kw.setdefault("dot_size_m", site.target.dot_size_m)
    cams = [(c.name, c.to_camera()) for c in site.cameras]
    kw.setdefault("extent_m", coverage_extent_m(cams, site.floor_m))
    return compute_coverage(cams, site.floor_m, site.walls_m, site.wall_height_m, **kw)


# ----------------------------------------------------------------------------- rendering
def band_rgb(result: CoverageResult) -> np.ndarray:
    """(rows, cols, 3) uint8 RGB rendering of the best-density bands (north up)."""
    lut = np.array(list(BAND_RGB) + [UNSEEN_RGB], np.uint8)
    img = lut[np.where(result.band < 0, len(BAND_RGB), result.band)]
    img[~result.raster.inside] = OUTSIDE_RGB
    return img


def overlap_rgb(result: CoverageResult, max_count: int = 6) -> np.ndarray:
    """(rows, cols, 3) uint8 RGB rendering of the overlap count (0 dark red, then light to dark blue)."""
    n = np.clip(result.overlap_count, 0, max_count)
    t = (n.astype(float) - 1) / max(max_count - 1, 1)
    r = (220 - 180 * t).astype(np.uint8)
    g = (235 - 150 * t).astype(np.uint8)
    b = (255 - 90 * t).astype(np.uint8)
    img = np.stack([r, g, b], axis=-1)
    img[n == 0] = (150, 30, 30)
    img[~result.raster.inside] = OUTSIDE_RGB
    return img


def coverage_figure(
    result: CoverageResult,
    kind: str = "density",
    *,
    walls_m: np.ndarray | None = None,
    cameras: Mapping[str, TsaiCamera] | None = None,
    title: str | None = None,
    px_per_m: float = 50.0,
    target_height_m: float = 0.0,
) -> np.ndarray:
    """A labelled BGR figure (for cv2.imwrite) of the density bands or the overlap count: drawn by
    :func:`core.report.maps.coverage_map_figure` (axes, scale bar, evaluation height, placed labels,
    colour-blind-safe colours). ``px_per_m`` is kept for callers; the map is about 1000 px wide."""
    from ..report.maps import coverage_map_figure

    return coverage_map_figure(
        result, kind, walls_m=walls_m, cameras=cameras, title=title, target_height_m=target_height_m
    ).image
