"""The grid finder's preview (core.detect.grid_preview): every marker is drawn where its dot is,
at full size and downscaled, and a failed search circles its partial dots in red."""

import numpy as np
import pytest

from domino_grid.core.detect.grid_finder import GridDetection, GridDiagnostics
from domino_grid.core.detect.grid_preview import draw_detection

GREEN = (0, 255, 0)  # found dots (BGR)
RED = (0, 0, 255)  # partial dots of a failed search


def _detection(points_px, rows, cols, found=True):
    diag = GridDiagnostics(polarity="light", n_candidates=len(points_px), residual_rms_px=0.02, time_s=0.01)
    if not found:
        diag = GridDiagnostics(polarity="light", partial_points_px=np.asarray(points_px), time_s=0.01)
        return GridDetection(False, rows, cols, np.zeros((0, 2)), np.zeros(0), "found 5 of 12 dots", diag)
    return GridDetection(True, rows, cols, np.asarray(points_px, float), np.ones(len(points_px)), None, diag)


def _ring_centres(img, colour, centres_px, radius_px):
    """Centroid of the marker-coloured pixels within radius + 3 px of each expected centre, and
    the marker pixels not near any centre."""
    mask = np.all(img == np.array(colour, np.uint8), axis=2)
    ys, xs = np.nonzero(mask)
    d = np.hypot(xs[:, None] - centres_px[:, 0], ys[:, None] - centres_px[:, 1])
    near = d <= radius_px + 3
    found = np.array([[xs[near[:, k]].mean(), ys[near[:, k]].mean()] for k in range(len(centres_px))])
    return found, int((~near.any(axis=1)).sum())


@pytest.mark.parametrize("size_wh, scale", [((640, 480), 1.0), ((2400, 1800), 1600 / 2400)])
def test_markers_are_drawn_at_the_points(size_wh, scale):
    w, h = size_wh
    rng = np.random.default_rng(3)
    rows, cols = 3, 4
    # a sheared lattice of dots, well inside the image, below the caption band
    base = np.array([0.25 * w, 0.35 * h]) + rng.uniform(-3, 3, 2)
    rc = np.stack(np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"), -1).reshape(-1, 2)
    pts = base + rc[:, :1] * [0.05 * w, 0.15 * h] + rc[:, 1:] * [0.16 * w, 0.02 * h] + rng.uniform(-0.5, 0.5, (12, 2))
    image = np.full((h, w), 40, np.uint8)
    out = draw_detection(image, _detection(pts, rows, cols))
    assert out.dtype == np.uint8 and out.shape == (round(h * scale), round(w * scale), 3)
    # the preview's pixel (i, j) covers photo pixels ((i + 0.5) / s - 0.5 +- 0.5 / s): a marker is
    # drawn at the nearest preview pixel centre, so within half a preview pixel of the dot
    expected = (pts + 0.5) * scale - 0.5
    text_scale = max(0.35, min(out.shape[:2]) / 900.0)
    radius = max(3, int(6 * text_scale))
    found, stray = _ring_centres(out, GREEN, expected, radius)
    assert stray == 0  # every green pixel belongs to a marker
    # the ring's centroid is the marker's centre, the nearest preview pixel centre (the number
    # drawn next to it hides a few ring pixels: 0.03 px at most here)
    np.testing.assert_allclose(found, np.round(expected), atol=0.1)
    assert np.abs(found - expected).max() < 0.5 + 0.1
    # the marker order is the finder's (row-major): the numbers follow the points, 0 first
    assert np.argmin(np.hypot(*(found - expected[0]).T)) == 0


def test_failed_search_circles_the_partial_dots_in_red_and_says_why():
    pts = np.array([[100.0, 200.0], [160.0, 205.0], [220.0, 210.0], [103.0, 260.0], [163.0, 265.0]])
    out = draw_detection(np.zeros((480, 640), np.float32), _detection(pts, 3, 4, found=False))
    found, _ = _ring_centres(out, RED, pts, 3)  # (the caption is red too)
    np.testing.assert_allclose(found, pts, atol=0.1)
    assert not np.all(out == np.array(GREEN, np.uint8), axis=2).any()  # nothing was found
    # the caption band (dark grey) holds the reason in red
    band = out[:20]
    assert np.all(band == np.array(RED, np.uint8), axis=2).any()
