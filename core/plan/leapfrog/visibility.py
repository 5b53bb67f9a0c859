"""How each camera sees the lattice dots: full (usable in a grid), seen (a stray if dotted), or free."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...geometry.camera_model import TsaiCamera
from ..coverage import in_image, occluded_by_walls
from ..layout import LatticeMap
from .options import PlanOptions

if TYPE_CHECKING:
    from ...hints import ArrayLike

#: Points closer than this to the camera's principal plane (camera-frame z) count as behind it, m.
_Z_FRONT_M = 1e-3


# ----------------------------------------------------------------------------- dot visibility
def classify_dots(
    camera: TsaiCamera,
    dots_xy_m: np.ndarray,
    *,
    yaw_deg: float,
    dot_size_m: float,
    walls_m: np.ndarray,
    wall_height_m: float,
    margin_px: float = 8.0,
    stray_margin_px: float = 2.0,
    min_dot_px: float = 5.0,
    samples_per_dot: int = 5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How a camera sees square dots on the floor.

    Each dot square (side ``dot_size_m``, turned by ``yaw_deg``) is sampled on an s x s grid
    (corners included). *full*: every sample images inside the image shrunk by ``margin_px``, in
    front of the camera, not hidden by a wall, and the imaged square is at least ``min_dot_px``
    big. *seen*: the bounding box of the imaged corners reaches the image grown by
    ``stray_margin_px`` and at least one sample is not hidden by a wall; for a dot partly behind
    the camera, the box of its part in front (the square clipped 1 mm in front of the camera's
    principal plane); a dot with a corner in front of the camera past the lens's distortion fold
    counts as seen.

    Args:
        camera: the camera.
        dots_xy_m: (M, 2) dot centres on the floor, world metres.

    Returns:
        (full (M,) bool, seen (M,) bool, size_px (M,) float: sqrt of the imaged corner-quad area).
    """
    dots = np.asarray(dots_xy_m, dtype=float).reshape(-1, 2)
    M = len(dots)
    full = np.zeros(M, bool)
    seen = np.zeros(M, bool)
    size = np.zeros(M)
    if M == 0:
        return full, seen, size
    h = dot_size_m / 2.0
    a = np.radians(yaw_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    corners_l = np.array([[-h, -h], [h, -h], [h, h], [-h, h]]) @ R.T
    corners = dots[:, None, :] + corners_l[None]
    c3 = np.concatenate([corners.reshape(-1, 2), np.zeros((4 * M, 1))], axis=1)
    uv = camera.project(c3).reshape(M, 4, 2)
    pc = camera.world_to_camera(c3).reshape(M, 4, 3)
    front = pc[:, :, 2] > _Z_FRONT_M
    fin = np.isfinite(uv).all(axis=2) & front
    # a dot crossing the camera's principal plane: its part in front of the camera is the square
    # clipped at z = _Z_FRONT_M; the clipped edges' end points join the imaged corners' bounding box
    ext = [uv]
    ext_ok = [fin]
    straddle = np.flatnonzero(front.any(axis=1) & ~front.all(axis=1))
    if len(straddle):
        q = corners[straddle]
        z = pc[straddle, :, 2]
        for k in range(4):
            z0, z1 = z[:, k], z[:, (k + 1) % 4]
            cross = (z0 - _Z_FRONT_M) * (z1 - _Z_FRONT_M) < 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(cross, (_Z_FRONT_M - z0) / (z1 - z0), 0.0)
            xy = q[:, k] + t[:, None] * (q[:, (k + 1) % 4] - q[:, k])
            e_uv = np.full((M, 2), np.nan)
            e_uv[straddle] = camera.project(np.column_stack([xy, np.zeros(len(xy))]))
            e_ok = np.zeros(M, bool)
            e_ok[straddle] = cross & np.isfinite(e_uv[straddle]).all(axis=1)
            ext.append(e_uv[:, None, :])
            ext_ok.append(e_ok[:, None])
    uv_all = np.concatenate(ext, axis=1)
    ok_all = np.concatenate(ext_ok, axis=1)
    w, hgt = camera.image_size_wh
    sm = stray_margin_px
    with np.errstate(invalid="ignore"):
        umin = np.where(ok_all, uv_all[:, :, 0], np.inf).min(axis=1)
        umax = np.where(ok_all, uv_all[:, :, 0], -np.inf).max(axis=1)
        vmin = np.where(ok_all, uv_all[:, :, 1], np.inf).min(axis=1)
        vmax = np.where(ok_all, uv_all[:, :, 1], -np.inf).max(axis=1)
    bbox_hit = (umax >= -0.5 - sm) & (umin <= w - 0.5 + sm) & (vmax >= -0.5 - sm) & (vmin <= hgt - 0.5 + sm)
    # a corner in front of the camera that does not image (past the lens's distortion fold): seen
    fold = (front & ~np.isfinite(uv).all(axis=2)).any(axis=1)
    cand = np.flatnonzero((bbox_hit & ok_all.any(axis=1)) | fold)
    if len(cand) == 0:
        return full, seen, size
    s = max(2, int(samples_per_dot))
    g = np.linspace(-h, h, s)
    gx, gy = np.meshgrid(g, g)
    samp_l = np.column_stack([gx.ravel(), gy.ravel()]) @ R.T
    samp = dots[cand][:, None, :] + samp_l[None]
    S = samp.shape[1]
    p3 = np.concatenate([samp.reshape(-1, 2), np.zeros((len(cand) * S, 1))], axis=1)
    hidden = occluded_by_walls(camera.position_m, p3, walls_m, wall_height_m).reshape(len(cand), S)
    suv = camera.project(p3)
    inside = in_image(camera, suv, margin_px).reshape(len(cand), S)
    q = uv[cand]
    area = 0.5 * np.abs(
        np.sum(q[:, :, 0] * np.roll(q[:, :, 1], -1, axis=1) - np.roll(q[:, :, 0], -1, axis=1) * q[:, :, 1], axis=1)
    )
    sz = np.sqrt(np.nan_to_num(area, nan=0.0))
    size[cand] = sz
    seen[cand] = ~hidden.all(axis=1)
    full[cand] = inside.all(axis=1) & ~hidden.any(axis=1) & fin[cand].all(axis=1) & (sz >= min_dot_px)
    seen |= full
    return full, seen, size


@dataclass(frozen=True, eq=False)
class CameraView:
    """How one camera sees the lattice dots of a :class:`LatticeMap`, on a window of the map.

    Only dots in the window can be full or seen (the window holds the camera's footprint on the
    floor), so the arrays cover the window: local map cells ``a0 <= a < a0 + wa``,
    ``b0 <= b < b0 + wb``; the ``*_at`` accessors take local map indices (False / NaN outside).

    Attributes:
        name: camera name.
        camera: the camera model.
        a0, b0: local map index of the window's first cell.
        full_w: (wa, wb) bool: dot fully visible (usable in a grid).
        seen_w: (wa, wb) bool: dot possibly visible (must not carry a dot unless it is in the grid).
        uv_w: (wa, wb, 2) float32 image position of every dot centre (NaN when not projected).
        stats: counts used for reasons: cells in image, occluded, too small.
        map_shape: (ni, nj) of the lattice map.
    """

    name: str
    camera: TsaiCamera
    a0: int
    b0: int
    full_w: np.ndarray
    seen_w: np.ndarray
    uv_w: np.ndarray
    stats: dict
    map_shape: tuple[int, int]

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(a0, b0, a1, b1): the window's cells a0 <= a < a1, b0 <= b < b1."""
        return self.a0, self.b0, self.a0 + self.full_w.shape[0], self.b0 + self.full_w.shape[1]

    def _take(self, arr: np.ndarray, a, b, fill):
        a = np.asarray(a) - self.a0
        b = np.asarray(b) - self.b0
        ok = (a >= 0) & (a < arr.shape[0]) & (b >= 0) & (b < arr.shape[1])
        if np.ndim(ok) == 0:
            return arr[int(a), int(b)] if ok else fill
        out = np.full(ok.shape + arr.shape[2:], fill, dtype=arr.dtype)
        out[ok] = arr[a[ok], b[ok]]
        return out

    def full_at(self, a: ArrayLike, b: ArrayLike) -> np.ndarray:
        """Whether dots (a, b) (local map indices, scalars or arrays) are full."""
        return self._take(self.full_w, a, b, False)

    def seen_at(self, a: ArrayLike, b: ArrayLike) -> np.ndarray:
        """Whether dots (a, b) (local map indices, scalars or arrays) are seen."""
        return self._take(self.seen_w, a, b, False)

    def uv_at(self, a: ArrayLike, b: ArrayLike) -> np.ndarray:
        """(..., 2) image positions of dots (a, b) (NaN outside the window)."""
        return self._take(self.uv_w, a, b, np.float32(np.nan))

    def box(self, lo_a: int, hi_a: int, lo_b: int, hi_b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(full, seen, uv) over the local map box lo <= (a, b) < hi (False / NaN outside the window)."""
        shape = (max(hi_a - lo_a, 0), max(hi_b - lo_b, 0))
        full = np.zeros(shape, bool)
        seen = np.zeros(shape, bool)
        uv = np.full(shape + (2,), np.nan, np.float32)
        wa0, wb0, wa1, wb1 = self.window
        ia0, ia1 = max(lo_a, wa0), min(hi_a, wa1)
        ib0, ib1 = max(lo_b, wb0), min(hi_b, wb1)
        if ia0 < ia1 and ib0 < ib1:
            dst = (slice(ia0 - lo_a, ia1 - lo_a), slice(ib0 - lo_b, ib1 - lo_b))
            src = (slice(ia0 - wa0, ia1 - wa0), slice(ib0 - wb0, ib1 - wb0))
            full[dst] = self.full_w[src]
            seen[dst] = self.seen_w[src]
            uv[dst] = self.uv_w[src]
        return full, seen, uv

    @property
    def full(self) -> np.ndarray:
        """(ni, nj) full mask over the whole map (for inspection and tests; the planner uses windows)."""
        return self.box(0, self.map_shape[0], 0, self.map_shape[1])[0]

    @property
    def seen(self) -> np.ndarray:
        """(ni, nj) seen mask over the whole map (for inspection and tests)."""
        return self.box(0, self.map_shape[0], 0, self.map_shape[1])[1]

    @property
    def uv_px(self) -> np.ndarray:
        """(ni, nj, 2) image positions over the whole map (for inspection and tests)."""
        return self.box(0, self.map_shape[0], 0, self.map_shape[1])[2]


def view_window(
    camera: TsaiCamera, lmap: LatticeMap, margin: int = 2, grow_px: float = 0.0
) -> tuple[int, int, int, int]:
    """(a0, b0, a1, b1): the local map cells around the camera's footprint on the floor (the only
    dots it can see), from the image border (grown by ``grow_px``: an aim tolerance's stray
    margin) back-projected to the floor, clipped to the map."""
    from ..coverage import image_border_on_floor_m

    ni, nj = lmap.shape
    lat = lmap.lattice
    ext = lat.to_world(np.array([[lmap.i0, lmap.j0], [lmap.i0 + ni - 1, lmap.j0 + nj - 1]], float))
    span = float(np.linalg.norm(ext[1] - ext[0])) + 1.0
    pos = camera.position_m
    border = image_border_on_floor_m(
        camera, n_per_side=24, max_range_m=span + float(np.hypot(*pos[:2])), grow_px=grow_px
    )
    border = np.vstack([border, pos[None, :2]])
    buv = lat.to_lattice(border)
    a_lo = int(np.clip(np.floor(buv[:, 0].min()) - margin - lmap.i0, 0, ni))
    a_hi = int(np.clip(np.ceil(buv[:, 0].max()) + margin + 1 - lmap.i0, 0, ni))
    b_lo = int(np.clip(np.floor(buv[:, 1].min()) - margin - lmap.j0, 0, nj))
    b_hi = int(np.clip(np.ceil(buv[:, 1].max()) + margin + 1 - lmap.j0, 0, nj))
    return a_lo, b_lo, a_hi, b_hi


def analyse_view(
    name: str,
    camera: TsaiCamera,
    lmap: LatticeMap,
    walls_m: np.ndarray,
    wall_height_m: float,
    options: PlanOptions = PlanOptions(),
) -> CameraView:
    """Classify every usable lattice dot of the map for one camera (:func:`classify_dots`), on the
    window of the map around its footprint (:func:`view_window`)."""
    margin_px, stray_margin_px = options.margins_px(camera)
    a_lo, b_lo, a_hi, b_hi = view_window(camera, lmap, grow_px=stray_margin_px - options.stray_margin_px)
    wa, wb = max(a_hi - a_lo, 0), max(b_hi - b_lo, 0)
    full = np.zeros((wa, wb), bool)
    seen = np.zeros((wa, wb), bool)
    uv = np.full((wa, wb, 2), np.nan, np.float32)
    ok = lmap.cell_ok[a_lo:a_hi, b_lo:b_hi]
    idx = np.flatnonzero(ok.ravel())
    cc = lmap.cell_centres_m(a_lo, a_hi, b_lo, b_hi)
    xy = cc.reshape(-1, 2)[idx]
    f, s, size = classify_dots(
        camera,
        xy,
        yaw_deg=lmap.lattice.yaw_deg,
        dot_size_m=lmap.lattice.target.dot_size_m,
        walls_m=walls_m,
        wall_height_m=wall_height_m,
        margin_px=margin_px,
        stray_margin_px=stray_margin_px,
        min_dot_px=options.min_dot_px,
        samples_per_dot=options.samples_per_dot,
    )
    full.ravel()[idx] = f
    seen.ravel()[idx] = s
    cuv = camera.project(np.column_stack([xy, np.zeros(len(xy))]))
    uv.reshape(-1, 2)[idx] = cuv
    centre_in = in_image(camera, cuv, margin_px)
    occl = np.zeros(len(xy), bool)
    if centre_in.any():
        occl[centre_in] = occluded_by_walls(
            camera.position_m, np.column_stack([xy[centre_in], np.zeros(centre_in.sum())]), walls_m, wall_height_m
        )
    stats = {
        "in_image": int(centre_in.sum()),
        "occluded": int((centre_in & occl).sum()),
        "small": int((centre_in & ~occl & (size < options.min_dot_px)).sum()),
        "full": int(f.sum()),
    }
    for a in (full, seen, uv):
        a.setflags(write=False)
    return CameraView(name, camera, a_lo, b_lo, full, seen, uv, stats, lmap.shape)


def _combine(views: list[CameraView], name: str, how: str) -> CameraView:
    a0 = min(v.window[0] for v in views)
    b0 = min(v.window[1] for v in views)
    a1 = max(v.window[2] for v in views)
    b1 = max(v.window[3] for v in views)
    parts = [v.box(a0, a1, b0, b1) for v in views]
    if how == "joint":
        full = np.logical_and.reduce([p[0] for p in parts])
    else:
        full = parts[0][0]
    seen = np.logical_or.reduce([p[1] for p in parts])
    return CameraView(name, views[0].camera, a0, b0, full, seen, parts[0][2], dict(views[0].stats), views[0].map_shape)


def joint_view(views: list[CameraView]) -> CameraView:
    """A view whose full dots are full in every view and whose seen dots are seen by any of them.

    A grid laid for it shows each of the cameras exactly that grid, so they can all be
    photographed in one step.
    """
    return _combine(views, "+".join(v.name for v in views), "joint")


def union_seen_view(views: list[CameraView]) -> CameraView:
    """The first view with the seen dots of all of them: what decides strays and blanks for a step
    photographed by several cameras (each photo's own grid is checked per camera)."""
    if len(views) == 1:
        return views[0]
    return _combine(views, "+".join(v.name for v in views), "union")
