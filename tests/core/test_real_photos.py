"""The grid finder on real photographs (tests/data/real_photos: BoofCV's example data, CC BY 4.0).

26 JPEGs of a printed sheet of 4 x 3 dark squares (30 mm, 60 mm pitch) from two cameras: a
hand-held compact (14 photos) and a Bumblebee2 stereo rig with strong barrel distortion (12), on
a wooden desk whose dark grain or a dark object lies right beside the paper's edge in several.
No ground truth exists, so each found centre is compared with an INDEPENDENT estimate
(core.sim.photo_reference.square_centres_px, not the finder's code path): the square's outline
from an Otsu threshold, each side re-measured by sub-pixel 50 % edge crossings along its normal,
straight side lines, their corners and the intersection of the diagonals (the projection of the
square's centre: the perspective correction). On renders with exact truth (core.sim.synthetic.raster, a camera like the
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
from domino_grid.core.sim.photo_reference import square_centres_px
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
    ref, _ = square_centres_px(gray)
    assert len(ref) >= 12
    dist = np.linalg.norm(det.points_px[:, None] - ref[None], axis=2)
    e = dist.min(axis=1)
    assert len(set(dist.argmin(axis=1))) == 12  # one square each
    assert np.median(e) < MEDIAN_TOL_PX and e.max() < MAX_TOL_PX, (np.median(e), e.max())
    # every dot passed on unflagged, with a finite std
    assert not det.doubtful.any() and np.all(np.isfinite(det.sigma_px))
    # the stated noise is the dots' own, not the lens's bend of their 3 x 3 blocks (before the
    # neighbour fits went through a lens: 4-10 x the error against the independent estimate on
    # the Bumblebee's wide lens; now 0.6-1.8 x, 0.6-2.7 x on the Sony's)
    err_axis_px = float(np.sqrt(np.mean(e**2) / 2.0))
    assert det.diagnostics.noise_px < 3.0 * err_axis_px, (det.diagnostics.noise_px, err_axis_px)
    if "bumblebee" in path:
        # the lens the neighbour fits see: BoofCV's calibration of this camera (k1 -0.37, k2 +0.19
        # over fx 529 px) bends the half-diagonal by 0.21-0.25 of its length squared
        assert det.diagnostics.lens_kappa1 is not None and 0.15 < det.diagnostics.lens_kappa1 < 0.35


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
