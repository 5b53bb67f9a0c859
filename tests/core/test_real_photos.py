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
    # (0.05 px before the dots were read again through the lens each run finds: 0.08 on left01)
    assert np.allclose(np.sort(det.points_px, axis=0), np.sort(told.points_px, axis=0), atol=0.1)


def test_find_grid_command_on_real_photos(tmp_path):
    bumble = [p for p in PHOTOS if "bumblebee2" in p]
    out = tmp_path / "grids.json"
    args = ["find-grid", *bumble, "--rows", "4", "--cols", "3", "--polarity", "dark", "--json", str(out)]
    args += ["--tile-length-m", "0.12", "--tile-width-m", "0.12", "--dot-size-m", "0.03"]
    assert main(args) == 0
    grids = json.loads(out.read_text())
    assert len(grids) == 12 and all(g["found"] and len(g["points_px"]) == 12 for g in grids)


def _real_photo(name: str) -> np.ndarray:
    return load_image(next(p for p in PHOTOS if p.endswith(name)))


def _nearest_px(points: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Each of ``points``' distance to the nearest of ``ref`` (px)."""
    return np.linalg.norm(points[:, None] - ref[None], axis=2).min(axis=1)


@pytest.mark.parametrize(
    "name, cut",
    [("left01.jpg", np.s_[:, :475]), ("right04.jpg", np.s_[:, :395]), ("left05.jpg", np.s_[:, 259:])],
)
def test_a_crop_through_a_column_of_dots_is_an_answer_not_an_exception(name, cut):
    """The photo cropped through the grid's outer column (its dots cut by the new edge): an answer,
    never an exception (the misfit search once indexed with an empty float array when fewer dots
    were off their neighbours than the sets it tried). Found, the dots the edge cuts are flagged
    doubtful and the others are passed on as in the whole photo."""
    img = _real_photo(name)
    whole = find_grid(img, 4, 3, options=GridFinderOptions(target=SHEET))
    det = find_grid(np.ascontiguousarray(img[cut]), 4, 3, options=GridFinderOptions(target=SHEET))
    if not det.found:
        assert det.reason
        return
    x0, x1 = cut[1].start or 0, cut[1].stop or img.shape[1]
    pts = det.points_px + [x0, 0]
    # the dots the crop cuts: their whole photo's centres within a dot's half-diagonal of the edge
    to_edge_px = np.minimum(whole.points_px[:, 0] - x0, x1 - 1 - whole.points_px[:, 0])
    G = whole.points_px.reshape(4, 3, 2)
    pitch_px = np.median(np.linalg.norm(np.diff(G, axis=1), axis=2))
    cut_whole = to_edge_px < 0.25 * np.sqrt(2.0) * pitch_px
    assert 2 <= cut_whole.sum() <= 4  # of the outer column
    nearest = np.linalg.norm(pts[:, None] - whole.points_px[None], axis=2).argmin(axis=1)
    is_cut = cut_whole[nearest]
    # the dots really cut are doubtful (a dot near the edge but whole is read as in the whole photo)
    assert det.doubtful.any() and not det.doubtful[~is_cut].any()
    # (the lens the dots are read through is fitted about the crop's centre, not the photo's: 0.2 px)
    assert _nearest_px(pts[~det.doubtful], whole.points_px).max() < 0.25


@pytest.mark.parametrize("name, side", [("frame11.jpg", "left"), ("frame13.jpg", "left"), ("frame10.jpg", "bottom")])
def test_a_whole_dot_near_the_photos_edge_is_refined_like_the_others(name, side):
    """The photo cropped so that its outer dots lie whole 7-17 px from the new edge (their centres
    0.6 of a pitch in): every dot where the whole photo has it (the ring around a dot may leave
    the photo; before, such a dot kept its first, pixel-level centre, 0.65-2.1 px off, and was
    flagged doubtful with a 3-4 px std)."""
    img = _real_photo(name)
    whole = find_grid(img, 4, 3, options=GridFinderOptions(target=SHEET))
    P = whole.points_px
    G = P.reshape(4, 3, 2)
    pitch = np.median(
        np.r_[np.linalg.norm(np.diff(G, axis=0), axis=2).ravel(), np.linalg.norm(np.diff(G, axis=1), axis=2).ravel()]
    )
    if side == "left":
        x0 = int(np.floor(P[:, 0].min() - 0.6 * pitch))
        crop, off = img[:, x0:], np.array([x0, 0])
    else:
        crop, off = img[: int(np.ceil(P[:, 1].max() + 0.6 * pitch)) + 1], np.zeros(2)
    det = find_grid(np.ascontiguousarray(crop), 4, 3, options=GridFinderOptions(target=SHEET))
    assert det.found, det.reason
    assert not det.doubtful.any()
    assert _nearest_px(det.points_px + off, P).max() < 0.1


@pytest.mark.parametrize("name", ["left01.jpg", "left02.jpg", "left04.jpg", "right03.jpg"])
def test_a_light_surround_beyond_the_desk_is_no_further_dot(name):
    """The photo inside a wide light grey border (a photo of a photo, a light floor beyond the
    desk): the desk's dark strip between the sheet and the border is not a row of further dots
    (a dark band across a lattice position's window has board above and below it but not beside
    the dot, where the surround test reads the ring's sides), so the lone grid is found, where the
    whole photo has it."""
    img = _real_photo(name)
    whole = find_grid(img, 4, 3, options=GridFinderOptions(target=SHEET))
    padded = cv2.copyMakeBorder(img, 200, 200, 200, 200, cv2.BORDER_CONSTANT, value=[200] * 3)
    det = find_grid(padded, 4, 3, options=GridFinderOptions(target=SHEET))
    assert det.found, det.reason
    assert _nearest_px(det.points_px - 200.0, whole.points_px).max() < 0.2
