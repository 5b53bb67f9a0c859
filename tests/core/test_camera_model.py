"""TsaiCamera: projection, distortion both ways, back-projection, OpenCV conversion, packing."""

import dataclasses

import cv2
import numpy as np
import pytest

from domino_grid.core.geometry.camera_model import TsaiCamera, distort_radius_mm
from domino_grid.core.geometry.conventions import image_centre_px
from domino_grid.core.geometry.transforms import look_at_cv, matrix_to_rotvec, rotvec_to_matrix
from domino_grid.core.sim.synthetic import oblique_camera_looking_at, random_oblique_view


def _cam(k1=0.004, pp=None, sx=1.0, size=(640, 480), pix=(0.0074, 0.0074)):
    return oblique_camera_looking_at(
        [0.2, -0.1, 0],
        distance_m=4.0,
        elevation_deg=45,
        azimuth_deg=30,
        f_mm=6.0,
        pixel_size_mm=pix,
        image_size_wh=size,
        kappa1_per_mm2=k1,
        principal_point_px=pp,
        roll_deg=7.0,
        sx=sx,
    )


@pytest.mark.parametrize("k1", [-0.004, 0.0, 0.003, 0.02])
def test_distortion_round_trip(k1):
    cam = _cam(k1)
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [639, 479], size=(500, 2))
    back = cam.distort_pixels(cam.undistort_pixels(uv))
    np.testing.assert_allclose(back, uv, atol=1e-9)
    r_d = rng.uniform(0, 2.5, 200)
    r_u = r_d * (1 + k1 * r_d**2)
    np.testing.assert_allclose(distort_radius_mm(r_u, k1), r_d, atol=1e-12)


def test_negative_kappa_past_fold_is_nan():
    k1 = -0.05
    r_fold = 1 / np.sqrt(-3 * k1)
    r_u_max = r_fold * (1 + k1 * r_fold**2)
    assert np.isnan(distort_radius_mm(np.array([r_u_max * 1.01]), k1)[0])


def test_project_matches_opencv_without_distortion():
    cam = _cam(k1=0.0, pp=(331.2, 229.8), sx=1.01, pix=(0.0074, 0.0071))
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-2, 2, (50, 2)), np.zeros(50)])
    uv = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, cv2.Rodrigues(cam.R_cam_world)[0], cam.t_cam_world_m, cam.K_px, None)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)


def test_project_follows_tsai_equations():
    cam = _cam(k1=0.005, pp=(300.0, 250.0), sx=1.02)
    p = np.array([[0.3, 0.4, 0.0]])
    pc = cam.R_cam_world @ p[0] + cam.t_cam_world_m
    Xu, Yu = cam.f_mm * pc[0] / pc[2], cam.f_mm * pc[1] / pc[2]
    uv = cam.project(p)[0]
    Xd = (uv[0] - 300.0) * 0.0074 / 1.02
    Yd = (uv[1] - 250.0) * 0.0074
    r2 = Xd**2 + Yd**2
    np.testing.assert_allclose([Xd * (1 + 0.005 * r2), Yd * (1 + 0.005 * r2)], [Xu, Yu], atol=1e-12)


def test_backproject_inverts_project():
    cam = _cam(k1=0.006)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-1.5, 1.5, (100, 2)), np.zeros(100)])
    uv = cam.project(pts)
    np.testing.assert_allclose(cam.backproject_to_plane(uv), pts, atol=1e-9)


def test_behind_camera_is_nan():
    cam = _cam()
    behind = cam.position_m + 3 * (cam.position_m - np.array([0.2, -0.1, 0]))
    assert np.all(np.isnan(cam.project(behind[None])))


@pytest.mark.parametrize("k1", [0.0, 0.002, 0.006])
def test_opencv_best_fit(k1):
    """The OpenCV model fitted to Tsai's reproduces it within 0.05 px over nearly the whole image
    (3.5 mm lens, 640x480, kappa1 up to 0.018 mm^-2: beyond the paper's 0.001-0.007)."""
    v = random_oblique_view(
        5,
        rows=6,
        cols=8,
        f_mm=3.5,
        distance_range_m=(4.0, 7.0),
        kappa1_range_per_mm2=(k1 * 3, k1 * 3),
        fill_fraction=0.98,
    )
    c = v.camera
    K, dist = c.to_opencv()
    ref, _ = cv2.projectPoints(v.points_world_m, cv2.Rodrigues(c.R_cam_world)[0], c.t_cam_world_m, K, dist)
    err = np.abs(ref.reshape(-1, 2) - v.points_px).max()
    assert err < (1e-9 if k1 == 0 else 0.05)


def test_params_round_trip():
    cam = _cam(k1=0.003, pp=(310, 250), sx=1.01)
    back = cam.from_params(cam.to_params())
    np.testing.assert_allclose(back.R_cam_world, cam.R_cam_world, atol=1e-12)
    np.testing.assert_allclose(back.to_params(), cam.to_params(), atol=1e-12)
    d = TsaiCamera.from_dict(cam.to_dict())
    np.testing.assert_allclose(d.to_params(), cam.to_params(), atol=0)


def test_frozen_and_validated():
    cam = _cam()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.f_mm = 3.0
    with pytest.raises(ValueError):
        cam.R_cam_world[0, 0] = 2.0
    with pytest.raises(ValueError, match="f_mm"):
        cam.replace(f_mm=-1.0)


def test_image_centre_convention():
    assert image_centre_px((640, 480)) == (319.5, 239.5)
    cam = TsaiCamera.from_pinhole(
        f_mm=6, pixel_size_mm=(0.0074, 0.0074), image_size_wh=(640, 480), R_cam_world=np.eye(3), t_cam_world_m=[0, 0, 5]
    )
    np.testing.assert_allclose(cam.project(np.array([[0.0, 0.0, 0.0]]))[0], [319.5, 239.5])


def test_rotvec_round_trip_including_pi():
    rng = np.random.default_rng(4)
    for w in [
        *rng.normal(size=(20, 3)),
        np.array([np.pi, 0, 0]),
        np.array([0, 1e-10, 0]),
        np.array([0.0, np.pi - 1e-6, 0.0]),
    ]:
        R = rotvec_to_matrix(w)
        np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-9)


def test_look_at_keeps_horizon_level_and_roll_turns_it():
    R, t = look_at_cv([0, -4, 3], [0, 0, 0])
    assert abs(R[0] @ [0, 0, 1]) < 1e-12  # image x axis horizontal
    assert R[1] @ [0, 0, 1] < 0  # image down points down
    R2, _ = look_at_cv([0, -4, 3], [0, 0, 0], roll_deg=10)
    np.testing.assert_allclose(R2[2], R[2], atol=1e-12)  # same optical axis
    assert abs(np.degrees(np.arccos(np.clip(R2[0] @ R[0], -1, 1))) - 10) < 1e-9
