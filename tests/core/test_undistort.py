"""Undistorting a photo (core.geometry.undistort): a rendered photo of known square dots, taken
through a strongly distorted lens, undistorted, shows every dot where a pinhole camera with the
same K images it, to the accuracy that bilinear resampling allows."""

import numpy as np
import pytest

from domino_grid.core.geometry.camera_model import fold_radius_mm
from domino_grid.core.geometry.undistort import undistort_image, undistortion_maps
from domino_grid.core.sim.synthetic import FloorScene, dotted_grid_scene, oblique_camera_looking_at, render_floor
from domino_grid.core.target import GridSpec

GRID = GridSpec(3, 4, (-0.765, -0.382), (0.0, 0.382), (0.510, 0.0))


def _polygon_centroid(q: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (K, 2)."""
    x, y = q[:, 0], q[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y
    return np.array([((x + x1) * c).sum(), ((y + y1) * c).sum()]) / (3.0 * c.sum())


def _dot_centroids(image: np.ndarray, pinhole, dots_m: np.ndarray, board_level: float) -> np.ndarray:
    """Intensity centroid (above the board) of every dot, over the pinhole image of a square 1.45x
    the dot around it (which lies on the dark board)."""
    out = []
    for d in dots_m:
        ctr = d.mean(axis=0)
        q = pinhole.project(np.column_stack([ctr + 1.45 * (d - ctr), np.zeros(4)]))
        x0, y0 = np.floor(q.min(axis=0)).astype(int)
        x1, y1 = np.ceil(q.max(axis=0)).astype(int) + 1
        yy, xx = np.mgrid[y0:y1, x0:x1]
        e = np.roll(q, -1, axis=0) - q
        cross = e[:, 0, None, None] * (yy - q[:, 1, None, None]) - e[:, 1, None, None] * (xx - q[:, 0, None, None])
        inside = np.all(cross > 0, axis=0) | np.all(cross < 0, axis=0)
        w = np.clip(image[y0:y1, x0:x1].astype(float) - board_level, 0.0, None) * inside
        out.append([(w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()])
    return np.array(out)


def _bilinear_resampling_bound_px(spacings: np.ndarray, n_phase: int = 12) -> float:
    """Largest centroid shift (output px) that bilinear resampling at ``spacings`` (photo px per
    output px) gives a box-filtered edge profile: a 1-D interval of a pixel-area-averaged photo,
    linearly interpolated at points ``spacing`` apart, over a grid of the sub-pixel phases of its
    two edges and of the new samples. The shift comes from the kinks of the interpolant falling
    between the new samples (zero at spacing 1, growing with |spacing - 1|); an edge of a 2-D dot
    moves at most this much, and the dot's centroid with it."""
    g = (np.arange(n_phase) + 0.5) / n_phase
    pa, pb, p0 = (v.ravel() for v in np.meshgrid(g, g, g, indexing="ij"))
    a, b = 5.0 + pa, 35.0 + pb
    n = np.arange(-10, 60)
    prof = np.clip(np.minimum(b[:, None], n + 0.5) - np.maximum(a[:, None], n - 0.5), 0, 1)  # (T, n)
    worst = 0.0
    for h in np.atleast_1d(spacings):
        xs = p0[:, None] * h + np.arange(0, 50 / h) * h  # (T, m) the new samples, photo px
        i = np.clip(np.floor(xs).astype(int) - n[0], 0, len(n) - 2)
        f = xs - n[i]
        J = np.take_along_axis(prof, i, 1) * (1 - f) + np.take_along_axis(prof, i + 1, 1) * f
        c = (xs * J).sum(1) / J.sum(1)
        worst = max(worst, float(np.max(np.abs(c - (a + b) / 2))) / h)
    return worst


@pytest.mark.parametrize("k1", [0.02, -0.02])
def test_undistorted_dots_land_at_the_pinhole_projection(k1):
    boards, dots, _ = dotted_grid_scene(GRID)
    scene = FloorScene(dots_m=dots, boards_m=boards, floor_contrast=0.0)
    cam = oblique_camera_looking_at(
        [0, 0, 0], distance_m=3.2, elevation_deg=55, azimuth_deg=-70, kappa1_per_mm2=k1, roll_deg=4
    )
    pinhole = cam.replace(kappa1_per_mm2=0.0)
    photo = render_floor(cam, scene, rng=1)
    direct = render_floor(pinhole, scene, rng=2)  # what the distortion-free camera takes
    undistorted = undistort_image(photo, cam)
    assert undistorted.shape == photo.shape and undistorted.dtype == photo.dtype

    # truth: the area centroid of each dot's pinhole image (a quadrilateral)
    truth = np.array([_polygon_centroid(pinhole.project(np.column_stack([d, np.zeros(4)]))) for d in dots])
    floor = np.abs(_dot_centroids(direct, pinhole, dots, scene.board_level) - truth).max()  # the measurement's own
    assert floor < 0.01
    # bilinear resampling at the local spacing of the map: radial 1 / (1 + 3 k r_d^2), tangential 1 / (1 + k r_d^2)
    r_d2 = np.sum(
        cam.pixel_to_sensor_distorted(cam.project(np.column_stack([dots.mean(1), np.zeros(len(dots))]))) ** 2, 1
    )
    spacings = np.concatenate([1 / (1 + 3 * k1 * r_d2), 1 / (1 + k1 * r_d2)])
    tol = floor + _bilinear_resampling_bound_px(np.linspace(spacings.min(), spacings.max(), 25))
    err = np.abs(_dot_centroids(undistorted, pinhole, dots, scene.board_level) - truth).max()
    assert err < tol
    # the test can fail: the photo itself has its dots many pixels off, and a 3 % error in kappa1 shows
    assert np.abs(_dot_centroids(photo, pinhole, dots, scene.board_level) - truth).max() > 5.0
    wrong = undistort_image(photo, cam.replace(kappa1_per_mm2=1.03 * k1))
    assert np.abs(_dot_centroids(wrong, pinhole, dots, scene.board_level) - truth).max() > 2 * tol


def test_undistortion_maps_follow_the_kernel_and_blacken_pixels_past_the_fold():
    cam = oblique_camera_looking_at([0, 0, 0], distance_m=4, elevation_deg=50, azimuth_deg=10, kappa1_per_mm2=-0.05)
    mx, my = undistortion_maps(cam)
    w, h = cam.image_size_wh
    assert mx.shape == (h, w) and mx.dtype == np.float32
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    src = cam.distort_pixels(np.column_stack([uu.ravel(), vv.ravel()])).reshape(h, w, 2)
    imaged = np.isfinite(src[..., 0])
    np.testing.assert_allclose(mx[imaged], src[..., 0][imaged], atol=1e-3)
    np.testing.assert_allclose(my[imaged], src[..., 1][imaged], atol=1e-3)
    # the image corners' rays lie past the fold (r_u > r_u,max: no image): they sample nothing
    r_fold = float(fold_radius_mm(-0.05))
    r_u = np.hypot(*cam.pixel_to_sensor_distorted(np.array([[0.0, 0.0]])).T)[0]
    assert r_u > r_fold * (1 - 0.05 * r_fold**2) and not imaged[0, 0] and imaged[240, 320]
    assert np.all(mx[~imaged] < -1e5)
    image = np.full((h, w), 200, np.uint8)
    out = undistort_image(image, cam)
    assert out[0, 0] == 0 and out[240, 320] == 200
    # no distortion: a copy
    flat = cam.replace(kappa1_per_mm2=0.0)
    np.testing.assert_array_equal(undistort_image(image, flat), image)
    # half resolution maps sample the same rays
    mx2, my2 = undistortion_maps(cam, scale=0.5)
    assert mx2.shape == (h // 2, w // 2)
    np.testing.assert_allclose(mx2[60, 80], cam.distort_pixels(np.array([[160.5, 120.5]]))[0, 0], atol=1e-3)
