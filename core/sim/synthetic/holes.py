"""Photos of a grid with one or two dots missing: cut by the photo's border or hidden by an occluder.

Made from a rendered :class:`core.sim.synthetic.images.GridPhoto` (its exact truth carried over):
:func:`cut_dot_photo` crops the photo through the centre of the grid's outermost dot on one side
(the dot is cut in half, the others stay whole), :func:`occluded_photo` paints an occluder (a foot,
a chair leg: a blob of a level that is not the dot's) over chosen dots. Used by
tests/core/test_grid_holes.py and bench/grid_holes.py (the grid finder's ``max_missing``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import cv2
import numpy as np

from ...hints import Seed
from .images import GridPhoto
from .views import rng_from


@dataclasses.dataclass(frozen=True, eq=False)
class HoledPhoto:
    """A photo of a grid with dots missing, and its truth.

    Attributes:
        image: the photo (the source's dtype and channels), cropped for a cut dot.
        rows, cols: the grid's size.
        points_px: (rows*cols, 2) exact dot centres in THIS image's px (a cut dot's centre on or
            beyond the border), row-major over the source's grid.
        missing: (rows*cols,) bool: the dots cut or hidden.
        offset_px: (u, v) of this image's pixel (0, 0) in the source photo.
        source: the rendered photo it was made from.
    """

    image: np.ndarray
    rows: int
    cols: int
    points_px: np.ndarray
    missing: np.ndarray
    offset_px: tuple[int, int]
    source: GridPhoto

    def survey_dict(self, image_path: str, *, name: str = "cam01", whole: bool = False) -> dict:
        """A ``domino-survey/1`` dict of one photo entry for this photo saved at ``image_path`` (or,
        ``whole``, the source photo): the truth's sensor, focal length and principal point (in that
        image's px), its grid, and a rough position hint (the truth rounded to metres: picks the
        grid's symmetry, no more)."""
        cam, g = self.source.camera, self.source.grid
        off = (0, 0) if whole else self.offset_px
        img = self.source.image if whole else self.image
        cx, cy = cam.principal_point_px
        entry = {
            "name": name,
            "image": str(image_path),
            "image_size_px": [img.shape[1], img.shape[0]],
            "pixel_size_mm": list(cam.pixel_size_mm),
            "focal_length_mm": float(cam.f_mm),
            "principal_point_px": [cx - off[0], cy - off[1]],
            "position_hint_m": [round(float(x)) for x in cam.position_m],
            "grid": {
                "rows": g.rows,
                "cols": g.cols,
                "origin_m": list(g.origin_m),
                "row_step_m": list(g.row_step_m),
                "col_step_m": list(g.col_step_m),
            },
        }
        return {"format": "domino-survey/1", "cameras": [entry]}


def _dot_side_px(photo: GridPhoto) -> np.ndarray:
    """(rows*cols,) px: each dot's image size (square root of its outline's area)."""
    c = photo.dot_corners_px
    area = 0.5 * np.abs(
        np.sum(c[:, :, 0] * np.roll(c[:, :, 1], -1, 1) - np.roll(c[:, :, 0], -1, 1) * c[:, :, 1], axis=1)
    )
    return np.sqrt(area)


def cut_dot_photo(photo: GridPhoto, side: str = "left", min_gap_sides: float = 1.0) -> HoledPhoto | None:
    """The photo cropped through the centre of the grid's outermost dot on ``side``.

    Args:
        photo: a rendered grid photo.
        side: ``"left"``, ``"right"``, ``"top"`` or ``"bottom"``: the border that cuts the dot.
        min_gap_sides: the next dot towards that side must lie at least this many dot sizes
            inside the new border (so only one dot is cut).

    Returns:
        The cropped photo (one dot missing), or None when the grid's outline puts a second dot
        within ``min_gap_sides`` of the cut.
    """
    if side not in ("left", "right", "top", "bottom"):
        raise ValueError(f"side must be left, right, top or bottom, got {side!r}")
    P = np.asarray(photo.points_px, float)
    axis = 0 if side in ("left", "right") else 1
    sign = 1.0 if side in ("left", "top") else -1.0
    key = sign * P[:, axis]
    order = np.argsort(key, kind="stable")
    k = int(order[0])
    sidepx = _dot_side_px(photo)
    if key[order[1]] - key[k] < min_gap_sides * float(sidepx.max()):
        return None
    h, w = photo.image.shape[:2]
    x0, y0, x1, y1 = 0, 0, w, h
    cut = int(round(P[k, axis]))
    if side == "left":
        x0 = cut
    elif side == "right":
        x1 = cut + 1
    elif side == "top":
        y0 = cut
    else:
        y1 = cut + 1
    if x1 - x0 < 32 or y1 - y0 < 32:
        return None
    missing = np.zeros(len(P), bool)
    missing[k] = True
    return HoledPhoto(
        np.ascontiguousarray(photo.image[y0:y1, x0:x1]),
        photo.rows,
        photo.cols,
        P - [x0, y0],
        missing,
        (x0, y0),
        photo,
    )


def occluded_photo(
    photo: GridPhoto,
    indices: Sequence[int],
    *,
    rng: Seed,
    scale: float = 1.3,
    level: str = "board",
    turn: bool = False,
) -> HoledPhoto:
    """The photo with an occluder painted over each dot of ``indices`` (row-major over the grid).

    The occluder is the dot's outline grown ``scale`` times about its centre (1.3: the dot and a
    margin, inside its cell; 1.6 and ``turn``: it also cuts into the neighbouring dots of a
    foreshortened grid), with ``turn`` turned by a random angle, filled with the level around the dot (``"board"``: the median of a ring just
    outside the dot, so the dot is simply gone) or a mid grey (``"grey"``: halfway between that
    level and the dot's, a foot that is neither board nor dot), with the photo's noise.

    Args:
        photo: a rendered grid photo.
        indices: the dots to hide.
        rng: seed or Generator (angle, noise).
        scale: occluder size over the dot's.
        level: ``"board"`` or ``"grey"``.
        turn: turn each occluder by a random angle in [0, 90) degrees.
    """
    if level not in ("board", "grey"):
        raise ValueError(f"level must be 'board' or 'grey', got {level!r}")
    rng = rng_from(rng)
    img = photo.image.copy()
    gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    full = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else 1.0
    P = np.asarray(photo.points_px, float)
    missing = np.zeros(len(P), bool)
    for k in indices:
        k = int(k)
        c = P[k]
        corners = photo.dot_corners_px[k] - c
        ang = rng.uniform(0.0, np.pi / 2) if turn else 0.0
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        poly = c + scale * corners @ rot.T
        side = float(_dot_side_px(photo)[k]) + 1.0
        mask_ring = np.zeros(gray.shape, np.uint8)
        cv2.circle(mask_ring, (int(round(c[0])), int(round(c[1]))), int(round(1.5 * scale * side)), 1, -1)
        cv2.fillPoly(mask_ring, [np.round(poly).astype(np.int32)], 0)
        inner = np.zeros(gray.shape, np.uint8)
        cv2.fillPoly(inner, [np.round(c + 0.4 * corners).astype(np.int32)], 1)
        ring_vals = gray[mask_ring > 0].astype(float)
        board = float(np.median(ring_vals)) if ring_vals.size else 0.0
        dot = float(np.median(gray[inner > 0])) if inner.any() else board
        noise = float(1.4826 * np.median(np.abs(ring_vals - board))) if ring_vals.size else 0.0
        value = board if level == "board" else 0.5 * (board + dot)
        mask = np.zeros(gray.shape, np.uint8)
        cv2.fillPoly(mask, [np.round(poly).astype(np.int32)], 1)
        ys, xs = np.nonzero(mask)
        fill = np.clip(value + noise * rng.standard_normal(len(ys)), 0.0, full)
        if img.ndim == 2:
            img[ys, xs] = fill.astype(img.dtype)
        else:
            img[ys, xs] = fill.astype(img.dtype)[:, None]
        missing[k] = True
    return HoledPhoto(img, photo.rows, photo.cols, P.copy(), missing, (0, 0), photo)
