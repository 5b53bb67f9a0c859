"""Doubtful dots in rendered photos: part of a dot hidden (a foot, a cable, a torn corner).

The grid finder passes such a dot on flagged ``doubtful`` with its own larger ``sigma_px``
(docs/file_format.md, "Grid"); the solvers weigh it by that std. Tests and benchmarks make them here
(the one generator of synthetic ground truth, :mod:`core.sim.synthetic`).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ...geometry.camera_model import TsaiCamera
from ...target import DominoTarget, Placement


def dot_corners_px(
    camera: TsaiCamera, placements: Sequence[Placement], target: DominoTarget, centre_world_m: np.ndarray
) -> np.ndarray:
    """(4, 2) image corners, through ``camera`` (distortion included), of the dot of ``placements``
    (their true poses) whose centre is nearest ``centre_world_m`` (3,) on the floor."""
    quads = np.array(
        [p.local_to_world_m(c) for p in placements for c in target.dot_corners_local_m(p.kind)], dtype=float
    ).reshape(-1, 4, 2)
    k = int(np.argmin(np.linalg.norm(quads.mean(axis=1) - np.asarray(centre_world_m, float)[:2], axis=1)))
    return camera.project(np.column_stack([quads[k], np.zeros(4)]))


def cover_part_of_dot(image: np.ndarray, corners_px: np.ndarray, frac: float, edge: int = 0) -> np.ndarray:
    """The photo with the last ``frac`` of one dot (across from its edge ``edge`` of the quad
    ``corners_px`` (4, 2)) painted at the board's level around the dot: its centre then moves by
    about ``frac / 2`` of the dot's side, the rest of the photo is untouched.

    Args:
        image: (H, W) or (H, W, C) photo, any integer or float dtype (not modified).
        corners_px: (4, 2) the dot's image corners, in order around it (:func:`dot_corners_px`).
        frac: fraction of the dot hidden, 0..1.
        edge: which corner starts the hidden band (0..3).

    Returns:
        A copy of ``image`` with the band painted.
    """
    img = np.array(image, copy=True)
    quad = np.roll(np.asarray(corners_px, dtype=float).reshape(4, 2), -int(edge), axis=0)
    c = quad.mean(axis=0)
    a, b, c2, d = quad
    band = np.array([a + (1 - frac) * (b - a), b, c2, d + (1 - frac) * (c2 - d)])
    band = c + 1.15 * (band - c)  # past the dot's blurred edge
    ring = np.zeros(img.shape[:2], np.uint8)
    cv2.fillConvexPoly(ring, np.rint(c + 1.6 * (quad - c)).astype(np.int32), 1)
    inner = np.zeros_like(ring)
    cv2.fillConvexPoly(inner, np.rint(c + 1.2 * (quad - c)).astype(np.int32), 1)
    level = np.median(img[(ring > 0) & (inner == 0)], axis=0)
    mask = np.zeros(img.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.rint(band).astype(np.int32), 1)
    img[mask > 0] = level.astype(img.dtype) if np.issubdtype(img.dtype, np.integer) else level
    return img


def partly_hide_dots(
    image: np.ndarray,
    camera: TsaiCamera,
    placements: Sequence[Placement],
    target: DominoTarget,
    dots_world_m: np.ndarray,
    n_dots: int,
    rng: np.random.Generator,
    frac_range: tuple[float, float] = (0.15, 0.25),
) -> tuple[np.ndarray, np.ndarray]:
    """``n_dots`` of a photo's grid dots (``dots_world_m`` (N, 3), true positions) partly hidden.

    Each picked dot loses a band of ``frac_range`` of its side (uniform), from a random edge
    (:func:`cover_part_of_dot`); its centre moves by about half that: 1-3 px on the sample site's
    photos, where the grid finder flags those off beyond its flag limit or far more than their
    neighbours (doubtful, their own ``sigma_px``) and may leave the others as ordinary dots.

    Returns:
        (the photo, (n_dots,) the indices of the hidden dots in ``dots_world_m``'s order, sorted).
    """
    picks = rng.choice(len(dots_world_m), size=n_dots, replace=False)
    img = image
    for k in picks:
        quad = dot_corners_px(camera, placements, target, dots_world_m[k])
        img = cover_part_of_dot(img, quad, float(rng.uniform(*frac_range)), edge=int(rng.integers(4)))
    return img, np.sort(picks)
