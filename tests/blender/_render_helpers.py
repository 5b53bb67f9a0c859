"""Test-only measurements on rendered photos (the real grid finder is core/detect/grid_finder.py).

- :func:`find_dot_centroids`: threshold (Otsu) + connected components, then for every dot a
  coverage-weighted centroid in LINEAR intensity: w = clip((I - I_board) / (I_dot - I_board), 0, 1).
  A symmetric blur (Cycles' pixel filter, the bilinear resampling) preserves the first moment of
  the dot's indicator function, so this estimates the dot's AREA centroid in the image without
  the ~0.05-0.1 px quantisation of a binary centroid.
- :func:`projected_area_centroids_px`: the exact area centroid of each dot's projected outline
  (edges sampled densely and pushed through ``cam.project``, kappa1 included): what a perfect
  photo gives. It differs from ``cam.project(dot centre)`` by the perspective (and distortion)
  bias of region centroids, also computed here.
"""

from __future__ import annotations

import cv2
import numpy as np


def srgb_decode(encoded):
    y = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(y <= 0.04045, y / 12.92, np.power((y + 0.055) / 1.055, 2.4))


def load_gray_linear(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(8-bit grey (H, W), linear luminance (H, W)) of a PNG photo."""
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(path)
    if img.ndim == 3:
        lin = srgb_decode(img[..., ::-1] / 255.0) @ np.array([0.2126, 0.7152, 0.0722])
        gray = np.clip(np.rint(255.0 * (lin ** (1 / 2.2))), 0, 255).astype(np.uint8)
    else:
        gray, lin = img, srgb_decode(img / 255.0)
    return gray, lin


def find_dot_centroids(
    gray: np.ndarray, lin: np.ndarray, *, min_area_px: float = 30.0, max_area_px: float = 1e5
) -> np.ndarray:
    """(n, 2) coverage-weighted centroids (u, v) px of the light compact blobs."""
    _, mask = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    H, W = gray.shape
    k3 = np.ones((3, 3), np.uint8)
    out = []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        if not (min_area_px <= area <= max_area_px):
            continue
        if x <= 6 or y <= 6 or x + w >= W - 6 or y + h >= H - 6:
            continue  # cut by the frame
        if area < 0.4 * w * h:
            continue  # not compact (floor patches, slivers)
        x0, y0, x1, y1 = x - 8, y - 8, x + w + 8, y + h + 8
        comp = (labels[y0:y1, x0:x1] == i).astype(np.uint8)
        win = lin[y0:y1, x0:x1]
        inner = cv2.erode(comp, k3, iterations=2).astype(bool)
        support = cv2.dilate(comp, k3, iterations=3).astype(bool)
        ring = cv2.dilate(comp, k3, iterations=6).astype(bool) & ~support
        if inner.sum() < 4 or ring.sum() < 4:
            continue
        bright, dark = float(np.median(win[inner])), float(np.median(win[ring]))
        if bright <= dark:
            continue
        wgt = np.clip((win - dark) / (bright - dark), 0.0, 1.0) * support
        vv, uu = np.mgrid[y0:y1, x0:x1]
        s = wgt.sum()
        out.append([(wgt * uu).sum() / s, (wgt * vv).sum() / s])
    return np.array(out).reshape(-1, 2)


def projected_area_centroids_px(cam, placement, target, n_per_edge: int = 200) -> np.ndarray:
    """(k, 2) exact area centroids of the placement's dots as ``cam`` images them (kappa1 included)."""
    out = []
    t = np.linspace(0.0, 1.0, n_per_edge, endpoint=False)
    for quad in target.dot_corners_local_m(placement.kind):
        edge_pts = np.vstack([quad[j] + t[:, None] * (quad[(j + 1) % 4] - quad[j]) for j in range(4)])
        xy = placement.local_to_world_m(edge_pts)
        uv = cam.project(np.column_stack([xy, np.zeros(len(xy))]))
        x, y = uv[:, 0], uv[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        a = cross.sum() / 2.0
        out.append([((x + xn) * cross).sum() / (6 * a), ((y + yn) * cross).sum() / (6 * a)])
    return np.array(out).reshape(-1, 2)


def match(found: np.ndarray, expected: np.ndarray, radius_px: float = 4.0) -> np.ndarray:
    """(len(expected), 2) the found point nearest each expected one (NaN when none within radius)."""
    out = np.full(expected.shape, np.nan)
    if len(found) == 0:
        return out
    for k, e in enumerate(expected):
        d = np.hypot(*(found - e).T)
        j = int(np.argmin(d))
        if d[j] <= radius_px:
            out[k] = found[j]
    return out
