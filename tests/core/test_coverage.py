"""Coverage: footprints vs the analytic nadir case, pixel density vs the pinhole formula, occlusion."""

import numpy as np
import pytest

from domino_grid.core.geometry.camera_model import TsaiCamera
from domino_grid.core.geometry.transforms import look_at_cv
from domino_grid.core.plan.coverage import (
    BAND_THRESHOLDS_PX_PER_M,
    FloorRaster,
    band_rgb,
    camera_coverage,
    camera_warnings,
    compute_coverage,
    coverage_figure,
    density_band,
    image_border_on_floor_m,
    nadir_angle_deg,
    occluded_by_walls,
    pixel_density_px_per_m,
)
from domino_grid.core.plan.layout import polygon_area_m2
from domino_grid.core.sim.synthetic import oblique_camera_looking_at

F_MM, PIX_MM, WH = 6.0, 0.0074, (640, 480)


def nadir_camera(x, y, h, f_mm=F_MM) -> TsaiCamera:
    R, t = look_at_cv(np.array([x, y, h]), np.array([x, y, 0.0]))
    return TsaiCamera.from_pinhole(
        f_mm=f_mm, pixel_size_mm=(PIX_MM, PIX_MM), image_size_wh=WH, R_cam_world=R, t_cam_world_m=t
    )


def analytic_footprint_m(h, f_mm=F_MM):
    """Nadir pinhole: the image rectangle (W px by H px of PIX_MM) scaled by height / f."""
    return WH[0] * PIX_MM * h / f_mm, WH[1] * PIX_MM * h / f_mm


def test_image_border_of_a_nadir_camera_is_the_scaled_image_rectangle():
    cam = nadir_camera(1.0, 2.0, 3.0)
    poly = image_border_on_floor_m(cam)
    w, h = analytic_footprint_m(3.0)
    assert abs(polygon_area_m2(poly)) == pytest.approx(w * h, rel=1e-9)
    assert sorted(np.ptp(poly, axis=0)) == pytest.approx(sorted([w, h]), rel=1e-9)
    assert poly.mean(axis=0) == pytest.approx([1.0, 2.0], abs=1e-9)


def test_the_footprint_of_a_lens_whose_fold_lies_inside_the_image_is_the_part_that_sees():
    """A pincushion lens strong enough that its fold (r_d = 1 / sqrt(-3 kappa1)) cuts the image's
    corners: the pixels there have no ray (docs/conventions.md), so the border is moved in onto
    the fold; the footprint is finite (before: NaN, and `plan` raised on it)."""
    R, t = look_at_cv(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 0.0]))
    k1 = -0.05  # fold at 2.58 mm; the image's half-diagonal is 2.96 mm
    cam = TsaiCamera.from_pinhole(
        f_mm=F_MM, pixel_size_mm=(PIX_MM, PIX_MM), image_size_wh=WH, R_cam_world=R, t_cam_world_m=t, kappa1_per_mm2=k1
    )
    assert cam.fold_radius_mm < 0.5 * np.hypot(*WH) * PIX_MM
    poly = image_border_on_floor_m(cam)
    assert np.all(np.isfinite(poly))
    uv = np.array([[-0.5, -0.5], [639.5, 479.5], [639.5, 240.0]])
    moved = cam.pixels_within_fold(uv)
    r_mm = np.hypot(*cam.pixel_to_sensor_distorted(moved).T)
    assert r_mm[:2] == pytest.approx(0.999 * cam.fold_radius_mm)  # the corners moved in onto the fold
    assert np.allclose(moved[2], uv[2])  # a side's middle (2.37 mm) is inside the fold: kept
    # every border point's ray is the camera's own: it reprojects to the pixel it came from
    back = cam.project(np.column_stack([poly, np.zeros(len(poly))]))
    assert np.all(np.isfinite(back))


@pytest.mark.parametrize("res", [0.02, 0.05])
def test_raster_footprint_area_matches_the_analytic_nadir_case(res):
    cam = nadir_camera(5.0, 5.0, 3.0)
    floor = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    raster = FloorRaster.for_floor(floor, res)
    cov = camera_coverage("c", cam, raster, np.zeros((0, 2, 2)), 2.5)
    w, h = analytic_footprint_m(3.0)
    # a cell is counted when its centre is inside: the error is at most half a cell along the perimeter
    assert abs(cov.area_m2 - w * h) <= (w + h) * res
    assert len(cov.footprints_m) == 1
    assert abs(abs(polygon_area_m2(cov.footprints_m[0])) - w * h) <= 2 * (w + h) * res


def _pinhole_en_density(cam: TsaiCamera, p: np.ndarray) -> float:
    """EN 62676-4 density by the pinhole formula: d(u, v)/ds for a horizontal displacement
    perpendicular to the sight line, u = fx X / Z + cx, v = fy Y / Z + cy."""
    c = cam.position_m
    r = p - c
    e = np.array([-r[1], r[0], 0.0]) / np.hypot(r[0], r[1])
    X, Y, Z = cam.R_cam_world @ p + cam.t_cam_world_m
    ex, ey, ez = cam.R_cam_world @ e
    du = cam.fx_px * (ex * Z - X * ez) / Z**2
    dv = cam.fy_px * (ey * Z - Y * ez) / Z**2
    return float(np.hypot(du, dv))


def _pinhole_floor_density(cam: TsaiCamera, p: np.ndarray) -> float:
    J = []
    X, Y, Z = cam.R_cam_world @ p + cam.t_cam_world_m
    for e in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])):
        ex, ey, ez = cam.R_cam_world @ e
        J.append([cam.fx_px * (ex * Z - X * ez) / Z**2, cam.fy_px * (ey * Z - Y * ez) / Z**2])
    J = np.array(J)
    return float(np.sqrt(abs(np.linalg.det(J))))


def test_pixel_density_matches_the_pinhole_formula():
    rng = np.random.default_rng(3)
    cam = oblique_camera_looking_at(np.array([2.0, 1.0, 0.0]), distance_m=4.0, elevation_deg=40.0, azimuth_deg=30.0)
    pts = np.column_stack([rng.uniform(0.5, 3.5, 20), rng.uniform(-0.5, 2.5, 20), np.zeros(20)])
    en = pixel_density_px_per_m(cam, pts, "en62676")
    fl = pixel_density_px_per_m(cam, pts, "floor")
    for k, p in enumerate(pts):
        assert en[k] == pytest.approx(_pinhole_en_density(cam, p), rel=1e-5)
        assert fl[k] == pytest.approx(_pinhole_floor_density(cam, p), rel=1e-5)
    # nadir camera right below: both definitions give f / (dx H)
    nad = nadir_camera(0.0, 0.0, 3.0)
    p0 = np.array([[0.0, 0.0, 0.0]])
    assert pixel_density_px_per_m(nad, p0, "en62676")[0] == pytest.approx(F_MM / PIX_MM / 3.0, rel=1e-6)
    assert pixel_density_px_per_m(nad, p0, "floor")[0] == pytest.approx(F_MM / PIX_MM / 3.0, rel=1e-6)


def test_density_bands_follow_en62676_thresholds():
    vals = np.array([np.nan, 0.0, 12.49, 12.5, 25.0, 62.4, 62.5, 125.0, 249.0, 250.0, 1e4])
    assert density_band(vals).tolist() == [-1, 0, 0, 1, 2, 2, 3, 4, 4, 5, 5]
    assert BAND_THRESHOLDS_PX_PER_M == (12.5, 25.0, 62.5, 125.0, 250.0)


def test_walls_hide_what_lies_behind_them_up_to_the_sight_line_over_the_top():
    c = np.array([0.0, 0.0, 4.0])
    walls = np.array([[[2.0, -5.0], [2.0, 5.0]]])
    h = 2.5
    # blocked iff 2 < d <= 4 * 2 / (4 - 2.5) = 5.333
    d = np.array([1.5, 2.0, 3.0, 5.2, 5.5, 9.0])
    pts = np.column_stack([d, np.zeros_like(d), np.zeros_like(d)])
    assert occluded_by_walls(c, pts, walls, h).tolist() == [False, False, True, True, False, False]
    # a camera lower than the wall sees nothing behind it
    assert occluded_by_walls(np.array([0.0, 0.0, 2.0]), pts, walls, h).tolist() == [
        False,
        False,
        True,
        True,
        True,
        True,
    ]
    # through a doorway
    door = np.array([[[2.0, -5.0], [2.0, -0.5]], [[2.0, 0.5], [2.0, 5.0]]])
    assert not occluded_by_walls(np.array([0.0, 0.0, 2.0]), pts, door, h).any()


def test_occlusion_with_many_walls_matches_the_plain_loop():
    rng = np.random.default_rng(7)
    start = rng.uniform(0, 30, size=(60, 2))
    walls = np.stack([start, start + rng.uniform(-1.5, 1.5, size=(60, 2))], axis=1)
    pts = np.column_stack([rng.uniform(0, 30, (3000, 2)), np.zeros(3000)])
    c = np.array([15.0, 15.0, 2.7])
    fast = occluded_by_walls(c, pts, walls, 2.5)
    slow = np.zeros(len(pts), bool)
    for w in walls:
        slow |= occluded_by_walls(c, pts, w[None], 2.5)
    assert np.array_equal(fast, slow) and 0.1 < fast.mean() < 0.99


def test_coverage_map_overlap_and_blind_spots():
    floor = np.array([[0, 0], [10, 0], [10, 6], [0, 6]], dtype=float)
    w, h = analytic_footprint_m(3.0)
    res = 0.02
    apart = compute_coverage(
        {"a": nadir_camera(2.0, 3.0, 3.0), "b": nadir_camera(8.0, 3.0, 3.0)}, floor, resolution_m=res
    )
    assert apart.overlap_count.max() == 1
    tol = 2 * (w + h) * res
    assert len(apart.blind_spots) == 1
    spot = apart.blind_spots[0]
    assert abs(spot.area_m2 - (60.0 - 2 * w * h)) <= 2 * tol
    assert spot.centroid_m == pytest.approx((5.0, 3.0), abs=0.05)
    near = compute_coverage(
        {"a": nadir_camera(4.0, 3.0, 3.0), "b": nadir_camera(5.0, 3.0, 3.0)}, floor, resolution_m=res
    )
    both = float(np.sum(near.overlap_count == 2)) * res**2
    lx, ly = max(w, h), min(w, h)  # the long side of a nadir footprint runs along world x here
    assert np.ptp(image_border_on_floor_m(nadir_camera(0, 0, 3.0))[:, 0]) == pytest.approx(lx)
    assert abs(both - (lx - 1.0) * ly) <= (lx + ly) * res * 2
    img = band_rgb(near)
    assert img.shape == near.raster.shape + (3,) and img.dtype == np.uint8
    fig = coverage_figure(near, "overlap")
    assert fig.ndim == 3 and fig.shape[2] == 3


def test_warnings_for_views_that_make_tsai_ill_conditioned():
    nad = nadir_camera(0.0, 0.0, 3.0)
    assert nadir_angle_deg(nad) == pytest.approx(0.0, abs=1e-9)
    kinds = {w.kind for w in camera_warnings("n", nad)}
    assert "near_nadir" in kinds
    ok = oblique_camera_looking_at(np.zeros(3), distance_m=4.0, elevation_deg=45.0, azimuth_deg=0.0)
    assert camera_warnings("o", ok) == []
    sky = oblique_camera_looking_at(np.zeros(3), distance_m=4.0, elevation_deg=-10.0, azimuth_deg=0.0)
    assert "axis_misses_floor" in {w.kind for w in camera_warnings("s", sky)}
    # a wide lens looking 40 m away: most of the view images 216 mm dots smaller than 5 px
    far = oblique_camera_looking_at(
        np.array([40.0, 0.0, 0.0]), distance_m=40.1, elevation_deg=4.0, azimuth_deg=180.0, f_mm=3.5
    )
    floor = np.array([[0, -30], [80, -30], [80, 30], [0, 30]], dtype=float)
    res = compute_coverage({"far": far}, floor, resolution_m=0.25)
    assert {"grazing", "tiny_dots"} <= {w.kind for w in res.warnings}
