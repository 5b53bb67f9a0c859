"""Reference measurements of real photos that have no ground truth (tests and benchmarks).

Independent of the grid finder's code path on purpose: a second opinion to compare its centres
with (tests/core/test_real_photos.py, bench/grid_finder.py).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["square_centres_px"]


def square_centres_px(gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres and areas of the dark squares of a photo, measured independently of the grid finder.

    The squares' outlines from an Otsu threshold (quadrilaterals: 4 corners after polygon
    simplification, convex, >= 85 % of their hull); each side re-measured by sub-pixel 50 %
    edge crossings (between the levels 4 px inside and outside) at 24 points along its middle
    60 %; a straight line through them (total least squares); the corners where neighbouring
    lines cross; the centre where the diagonals cross: the projection of the square's centre
    (a homography keeps that intersection), the perspective correction a region centroid lacks.
    On renders with exact truth (core.sim.synthetic.raster) it is within 0.01 px median of the
    truth on clean photos and 0.04 px through a strong barrel lens (the sides are curved).

    Args:
        gray: (H, W) uint8 photo.

    Returns:
        (centres (K, 2) px, areas (K,) px^2 of the thresholded regions), one per square found.
    """
    g = gray.astype(np.float32)
    _, b = cv2.threshold(cv2.GaussianBlur(gray, (3, 3), 0), 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    contours, _ = cv2.findContours(b, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    out, areas = [], []
    for c in contours:
        a = cv2.contourArea(c)
        if a < 30 or a > 0.05 * gray.size:
            continue
        q = cv2.approxPolyDP(c, 0.04 * cv2.arcLength(c, True), True)
        if len(q) != 4 or not cv2.isContourConvex(q) or a < 0.85 * cv2.contourArea(cv2.convexHull(c)):
            continue
        q = q[:, 0, :].astype(float)
        lines = []
        for i in range(4):
            p0, p1 = q[i], q[(i + 1) % 4]
            d = (p1 - p0) / np.linalg.norm(p1 - p0)
            n = np.array([d[1], -d[0]])
            if np.dot((p0 + p1) / 2 - q.mean(axis=0), n) < 0:
                n = -n  # outward
            length = np.linalg.norm(p1 - p0)
            ts = np.linspace(0.2, 0.8, 24) * length
            ss = np.arange(-5.0, 5.01, 0.25)
            P = p0 + ts[:, None, None] * d + ss[None, :, None] * n
            prof = cv2.remap(g, P[..., 0].astype(np.float32), P[..., 1].astype(np.float32), cv2.INTER_LINEAR)
            edge = []
            for t, pr in zip(ts, prof):
                lo, hi = np.median(pr[:8]), np.median(pr[-8:])
                if hi - lo < 10:
                    continue
                lev = 0.5 * (lo + hi)
                k = np.nonzero((pr[:-1] < lev) & (pr[1:] >= lev))[0]
                if len(k) == 0:
                    continue
                k = k[np.argmin(np.abs(ss[k]))]
                s = ss[k] + (lev - pr[k]) / (pr[k + 1] - pr[k]) * (ss[k + 1] - ss[k])
                edge.append(p0 + t * d + s * n)
            if len(edge) < 8:
                break
            edge = np.array(edge)
            m = edge.mean(axis=0)
            direction = np.linalg.svd(edge - m)[2][0]
            lines.append(np.cross([*m, 1.0], [*(m + direction), 1.0]))
        if len(lines) != 4:
            continue
        corners = [np.cross(lines[i], lines[(i + 1) % 4]) for i in range(4)]
        corners = [c_[:2] / c_[2] for c_ in corners]
        centre = np.cross(np.cross([*corners[0], 1], [*corners[2], 1]), np.cross([*corners[1], 1], [*corners[3], 1]))
        out.append(centre[:2] / centre[2])
        areas.append(a)
    return np.array(out).reshape(-1, 2), np.array(areas, float)
