"""How each camera sees the lattice dots: full (usable in a grid), seen (a stray if dotted), or free."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...geometry.camera_model import TsaiCamera
from ..coverage import in_image, occluded_by_walls
from ..layout import LatticeMap
from .options import PlanOptions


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
    ``stray_margin_px`` and at least one sample is not hidden by a wall (conservative: a dot
    partly behind the camera counts as seen).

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
    front = pc[:, :, 2] > 1e-6
    fin = np.isfinite(uv).all(axis=2) & front
    w, hgt = camera.image_size_wh
    sm = stray_margin_px
    with np.errstate(invalid="ignore"):
        umin = np.where(fin, uv[:, :, 0], np.inf).min(axis=1)
        umax = np.where(fin, uv[:, :, 0], -np.inf).max(axis=1)
        vmin = np.where(fin, uv[:, :, 1], np.inf).min(axis=1)
        vmax = np.where(fin, uv[:, :, 1], -np.inf).max(axis=1)
    bbox_hit = (umax >= -0.5 - sm) & (umin <= w - 0.5 + sm) & (vmax >= -0.5 - sm) & (vmin <= hgt - 0.5 + sm)
    partial = fin.any(axis=1) & ~fin.all(axis=1)
    cand = np.flatnonzero((bbox_hit & fin.any(axis=1)) | partial)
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
    """How one camera sees the lattice dots of a :class:`LatticeMap` (arrays (ni, nj), local indices).

    Attributes:
        name: camera name.
        camera: the camera model.
        full: dot fully visible (usable in a grid).
        seen: dot possibly visible (must not carry a dot unless it is in the grid).
        uv_px: (ni, nj, 2) float32 image position of every dot centre (NaN when not projected).
        stats: counts used for reasons: cells in image, occluded, too small.
    """

    name: str
    camera: TsaiCamera
    full: np.ndarray
    seen: np.ndarray
    uv_px: np.ndarray
    stats: dict


def analyse_view(
    name: str,
    camera: TsaiCamera,
    lmap: LatticeMap,
    walls_m: np.ndarray,
    wall_height_m: float,
    options: PlanOptions = PlanOptions(),
) -> CameraView:
    """Classify every usable lattice dot of the map for one camera (:func:`classify_dots`)."""
    from ..coverage import image_border_on_floor_m

    ni, nj = lmap.shape
    full = np.zeros((ni, nj), bool)
    seen = np.zeros((ni, nj), bool)
    uv = np.full((ni, nj, 2), np.nan, np.float32)
    # only cells near the image border's footprint on the floor can be seen
    cc = lmap.cell_centres_m()
    span = float(np.linalg.norm(cc[-1, -1] - cc[0, 0])) + 1.0
    pos = camera.position_m
    border = image_border_on_floor_m(camera, n_per_side=24, max_range_m=span + float(np.hypot(*pos[:2])))
    border = np.vstack([border, pos[None, :2]])
    buv = lmap.lattice.to_lattice(border)
    a_lo = int(np.clip(np.floor(buv[:, 0].min()) - 2 - lmap.i0, 0, ni))
    a_hi = int(np.clip(np.ceil(buv[:, 0].max()) + 3 - lmap.i0, 0, ni))
    b_lo = int(np.clip(np.floor(buv[:, 1].min()) - 2 - lmap.j0, 0, nj))
    b_hi = int(np.clip(np.ceil(buv[:, 1].max()) + 3 - lmap.j0, 0, nj))
    win = np.zeros((ni, nj), bool)
    win[a_lo:a_hi, b_lo:b_hi] = True
    idx = np.flatnonzero((lmap.cell_ok & win).ravel())
    xy = cc.reshape(-1, 2)[idx]
    f, s, size = classify_dots(
        camera,
        xy,
        yaw_deg=lmap.lattice.yaw_deg,
        dot_size_m=lmap.lattice.target.dot_size_m,
        walls_m=walls_m,
        wall_height_m=wall_height_m,
        margin_px=options.margin_px,
        stray_margin_px=options.stray_margin_px,
        min_dot_px=options.min_dot_px,
        samples_per_dot=options.samples_per_dot,
    )
    full.ravel()[idx] = f
    seen.ravel()[idx] = s
    cuv = camera.project(np.column_stack([xy, np.zeros(len(xy))]))
    uv.reshape(-1, 2)[idx] = cuv
    centre_in = in_image(camera, cuv, options.margin_px)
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
    for a in (full, seen):
        a.setflags(write=False)
    return CameraView(name, camera, full, seen, uv, stats)


def joint_view(views: list[CameraView]) -> CameraView:
    """A view whose full dots are full in every view and whose seen dots are seen by any of them.

    A grid laid for it shows each of the cameras exactly that grid, so they can all be
    photographed in one step.
    """
    full = np.logical_and.reduce([v.full for v in views])
    seen = np.logical_or.reduce([v.seen for v in views])
    return CameraView(
        "+".join(v.name for v in views), views[0].camera, full, seen, views[0].uv_px, dict(views[0].stats)
    )
