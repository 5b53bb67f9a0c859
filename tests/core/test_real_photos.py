"""The grid finder on real photographs (tests/data/real_photos: BoofCV's example data, CC BY 4.0).

26 JPEGs of a printed sheet of 4 x 3 dark squares (30 mm, 60 mm pitch) from two cameras: a
hand-held compact (14 photos) and a Bumblebee2 stereo rig with strong barrel distortion (12), on
a wooden desk whose dark grain or a dark object lies right beside the paper's edge in several.
No ground truth exists, so each found centre is compared with an INDEPENDENT estimate written
here (not the finder's code path): the square's outline from an Otsu threshold, each side
re-measured by sub-pixel 50 % edge crossings along its normal, straight side lines, their corners
and the intersection of the diagonals (the projection of the square's centre: the perspective
correction). On renders with exact truth (core.sim.synthetic.raster, a camera like the
Bumblebee2's) this estimate is within 0.04 px median of the truth and the finder within 0.09 px.
"""

from __future__ import annotations

import glob
import json
import os

import cv2
import numpy as np
import pytest

from domino_grid.cli import main
from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid, load_image
from domino_grid.core.target import DominoTarget

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(os.path.dirname(HERE), "data", "real_photos")
PHOTOS = sorted(glob.glob(os.path.join(DATA, "*", "*.jpg")))
#: the sheet as a target: square lattice of 60 mm (a "tile" of 2 x 2 pitches), 30 mm dark squares
SHEET = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")
#: median / max distance between the finder's centres and the independent estimate, px. Measured
#: 0.09-0.18 px median per photo (0.13 over all), 0.43 px max; the two estimators' own errors on
#: renders with truth are ~0.04 and ~0.09 px median, and JPEG blocks, chromatic aberration and
#: the distortion's curvature of the sides add the rest.
MEDIAN_TOL_PX = 0.3
MAX_TOL_PX = 0.75


def square_centres(gray: np.ndarray) -> np.ndarray:
    """Independent centres (K, 2) px of the dark squares of a photo (see the module docstring)."""
    g = gray.astype(np.float32)
    _, b = cv2.threshold(cv2.GaussianBlur(gray, (3, 3), 0), 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    contours, _ = cv2.findContours(b, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    out = []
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
    return np.array(out).reshape(-1, 2)


def test_the_photos_are_there_with_their_licence():
    names = sorted(os.path.relpath(p, DATA) for p in PHOTOS)
    assert len([n for n in names if n.startswith("sony")]) == 14
    assert len([n for n in names if n.startswith("bumblebee2")]) == 12
    assert os.path.isfile(os.path.join(DATA, "LICENSE-CC-BY-4.0.txt"))
    with open(os.path.join(DATA, "README.md"), encoding="utf-8") as fh:
        assert "Peter Abeles" in fh.read()


@pytest.mark.parametrize("path", PHOTOS, ids=[os.path.basename(p) for p in PHOTOS])
def test_every_real_photo_is_found_and_agrees_with_an_independent_estimate(path):
    img = load_image(path)
    det = find_grid(img, 4, 3, options=GridFinderOptions(polarity="dark", target=SHEET))
    assert det.found, det.reason
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    ref = square_centres(gray)
    assert len(ref) >= 12
    dist = np.linalg.norm(det.points_px[:, None] - ref[None], axis=2)
    e = dist.min(axis=1)
    assert len(set(dist.argmin(axis=1))) == 12  # one square each
    assert np.median(e) < MEDIAN_TOL_PX and e.max() < MAX_TOL_PX, (np.median(e), e.max())
    # every dot passed on unflagged, with a finite std
    assert not det.doubtful.any() and np.all(np.isfinite(det.sigma_px))


@pytest.mark.parametrize("path", PHOTOS[::5], ids=[os.path.basename(p) for p in PHOTOS[::5]])
def test_found_without_being_told_the_polarity_or_the_target(path):
    """Auto polarity and the default (domino) target: the same grid (the target only sets the
    expected dot-to-cell size ratio and the extents check, both lenient enough here)."""
    img = load_image(path)
    told = find_grid(img, 4, 3, options=GridFinderOptions(polarity="dark", target=SHEET))
    det = find_grid(img, 4, 3)
    assert det.found and det.diagnostics.polarity == "dark", det.reason
    assert np.allclose(np.sort(det.points_px, axis=0), np.sort(told.points_px, axis=0), atol=0.05)


def test_find_grid_command_on_real_photos(tmp_path):
    bumble = [p for p in PHOTOS if "bumblebee2" in p]
    out = tmp_path / "grids.json"
    args = ["find-grid", *bumble, "--rows", "4", "--cols", "3", "--polarity", "dark", "--json", str(out)]
    args += ["--tile-length-m", "0.12", "--tile-width-m", "0.12", "--dot-size-m", "0.03"]
    assert main(args) == 0
    grids = json.loads(out.read_text())
    assert len(grids) == 12 and all(g["found"] and len(g["points_px"]) == 12 for g in grids)
