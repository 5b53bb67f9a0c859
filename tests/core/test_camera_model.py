"""TsaiCamera: projection, distortion both ways, back-projection, OpenCV conversion, packing."""

import dataclasses

import cv2
import numpy as np
import pytest

from domino_grid.core.geometry.camera_model import (
    TsaiCamera,
    distort_radius_mm,
    distort_sensor_mm,
    fold_radius_mm,
    project_points,
    undistort_sensor_mm,
)
from domino_grid.core.geometry.conventions import image_centre_px
from domino_grid.core.geometry.transforms import (
    camera_centre_jacobian,
    look_at_cv,
    matrix_to_rotvec,
    rotvec_to_matrix,
    skew,
    so3_left_jacobian,
)
from domino_grid.core.sim.synthetic import oblique_camera_looking_at, random_oblique_view


def _cam(k1=0.004, pp=None, sx=1.0, size=(640, 480), pix=(0.0074, 0.0074), k2=0.0):
    return _oblique(k1, pp, sx, size, pix).replace(kappa2_per_mm4=k2)


def _oblique(k1, pp, sx, size, pix):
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


# ------------------------------------------------------------------------------------ the kernel
def _fd(func, x0, steps):
    """Central differences (mrcal-style check): d func / d x at x0, one column per parameter."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i, h in enumerate(steps):
        e = np.zeros_like(x0)
        e[i] = h
        cols.append((np.asarray(func(x0 + e)) - np.asarray(func(x0 - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def _assert_jac(J, Jn, rel=2e-7):
    """Analytic vs numeric Jacobian: agree to ``rel`` of the largest entry of each column group."""
    scale = np.max(np.abs(Jn), axis=tuple(range(Jn.ndim - 1)), keepdims=True)
    assert J.shape == Jn.shape
    np.testing.assert_array_less(np.abs(J - Jn), np.broadcast_to(rel * scale + 1e-12, J.shape))


_STEPS_CAM = [1e-6] * 6 + [1e-6, 1e-7, 1e-4, 1e-4, 1e-8]


@pytest.mark.parametrize(
    "k1, k2", [(-0.02, 0.0), (0.0, 0.0), (0.004, 0.0), (0.03, 0.0), (0.02, -0.002), (-0.01, 0.003), (0.0, 0.001)]
)
def test_kernel_camera_jacobian_matches_finite_differences(k1, k2):
    cam = _cam(k1=k1, pp=(325.0, 233.0), sx=1.02, pix=(0.0074, 0.0071), k2=k2)
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(-1.5, 1.5, (40, 2)), rng.uniform(-0.3, 0.3, 40)])
    pts = pts[cam.project_with_jacobian(pts, jacobian=False).valid]  # k1 < 0: some lie past the fold
    assert len(pts) >= 35
    proj = cam.project_with_jacobian(pts)
    Jn = _fd(lambda d: cam.perturbed(d).project(pts), np.zeros(11), _STEPS_CAM)
    _assert_jac(proj.d_uv_d_camera, Jn)
    Jp = np.stack([_fd(lambda p, i=i: cam.project(p[None])[0], pts[i], [1e-6] * 3) for i in range(len(pts))])
    _assert_jac(proj.d_uv_d_point, Jp)


def test_kernel_batched_per_point_cameras_match_each_camera():
    """One call with each point's own camera (as the network solver makes it) == camera by camera."""
    cams = [
        _cam(k1=k, pp=pp, sx=sx) for k, pp, sx in ((0.004, None, 1.0), (-0.01, (300.0, 250.0), 1.01), (0.0, None, 1.0))
    ]
    rng = np.random.default_rng(8)
    pts = np.column_stack([rng.uniform(-1, 1, (30, 2)), np.zeros(30)])
    which = rng.integers(0, 3, 30)
    proj = project_points(
        pts,
        np.array([cams[w].R_cam_world for w in which]),
        np.array([cams[w].t_cam_world_m for w in which]),
        np.array([cams[w].intrinsics for w in which]),
        np.array([cams[w].pixel_size_mm for w in which]),
        np.array([cams[w].sx for w in which]),
        jacobian=True,
    )
    for c in range(3):
        m = which == c
        ref = cams[c].project_with_jacobian(pts[m])
        np.testing.assert_allclose(proj.uv_px[m], ref.uv_px, rtol=0, atol=1e-10)
        np.testing.assert_allclose(proj.d_uv_d_camera[m], ref.d_uv_d_camera, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(proj.d_uv_d_point[m], ref.d_uv_d_point, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("k1", [-0.03, 0.005])
def test_kernel_distortion_jacobian_matches_finite_differences(k1):
    rng = np.random.default_rng(9)
    xy_u = rng.uniform(-1.5, 1.5, (50, 2))

    def distort(v):
        x, y, _ = distort_sensor_mm(v[..., 0], v[..., 1], v[..., 2])
        return np.stack([x, y], axis=-1)

    for p in xy_u:
        x0 = np.array([p[0], p[1], k1])
        J = _fd(distort, x0, [1e-7, 1e-7, 1e-8])
        xd, yd, rd2 = distort_sensor_mm(p[0], p[1], k1)
        # implicit differentiation of X_u = X_d (1 + k r_d^2): A d(X_d) = d(X_u) - r_d^2 d dk
        d = np.array([xd, yd])
        A = (1 + k1 * rd2) * np.eye(2) + 2 * k1 * np.outer(d, d)
        np.testing.assert_allclose(J[:, :2], np.linalg.inv(A), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(J[:, 2], -np.linalg.solve(A, rd2 * d), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    "w", [np.zeros(3), np.array([3e-5, -2e-5, 1e-5]), np.array([0.4, -1.1, 0.7]), np.array([0.0, 3.0, 0.1])]
)
def test_so3_left_jacobian_matches_finite_differences(w):
    R = rotvec_to_matrix(w)
    Jn = _fd(lambda v: matrix_to_rotvec(rotvec_to_matrix(v) @ R.T), w, [1e-7] * 3)
    np.testing.assert_allclose(so3_left_jacobian(w), Jn, atol=2e-8)
    W = np.stack([w, 2 * w, -w])  # batched
    np.testing.assert_allclose(so3_left_jacobian(W)[1], so3_left_jacobian(2 * w), atol=0)


def test_camera_centre_jacobian_matches_finite_differences():
    cam = _cam(k1=0.003)
    Jn = _fd(lambda d: cam.perturbed(np.r_[d, np.zeros(4)]).position_m, np.zeros(6), [1e-7] * 6)
    np.testing.assert_allclose(camera_centre_jacobian(cam.R_cam_world, cam.t_cam_world_m), Jn, atol=1e-7)


def test_distortion_inversion_is_exact_on_both_branches_and_nan_past_the_fold():
    rng = np.random.default_rng(10)
    for k in (-0.05, -0.004, 1e-9, 0.003, 0.2):
        r_fold = float(fold_radius_mm(k))
        r_d = rng.uniform(0, min(r_fold, 3.0), 400)
        r_u = r_d * (1 + k * r_d**2)
        np.testing.assert_allclose(distort_radius_mm(r_u, k), r_d, rtol=1e-9 if k > -0.04 else 1e-6, atol=1e-12)
        # per-element kappa gives the same roots
        np.testing.assert_allclose(distort_radius_mm(r_u, np.full_like(r_u, k)), distort_radius_mm(r_u, k), atol=0)
    k = -0.05
    r_fold = float(fold_radius_mm(k))
    r_u_max = r_fold * (1 + k * r_fold**2)
    assert np.isclose(distort_radius_mm(r_u_max, k), r_fold, rtol=1e-6)  # at the fold: the fold
    assert np.isnan(distort_radius_mm(r_u_max * (1 + 1e-9), k))  # past it: no image
    assert np.isinf(fold_radius_mm(0.0)) and np.isinf(fold_radius_mm(0.01))
    # a pixel past the fold has no ray; one inside undistorts exactly
    xu, yu = undistort_sensor_mm(np.array([0.99 * r_fold, 1.01 * r_fold]), np.zeros(2), k)
    assert np.isfinite(xu[0]) and np.isnan(xu[1])


def test_projection_past_the_fold_is_not_imaged_and_says_so():
    cam = _cam(k1=-0.05)  # fold at r_d = 2.58 mm, inside the 2.96 mm half-diagonal
    pts = np.column_stack([np.linspace(-6, 6, 200), np.linspace(-6, 6, 200) * 0.5, np.zeros(200)])
    proj = cam.project_with_jacobian(pts)
    assert (~proj.valid).any() and proj.valid.any()
    assert np.all(np.isnan(proj.uv_px[~proj.valid]))
    r_d = np.hypot(*cam.pixel_to_sensor_distorted(proj.uv_px[proj.valid]).T)
    assert r_d.max() <= float(fold_radius_mm(-0.05)) * (1 + 1e-9)
    # undistortion and back-projection keep the same rule: pixels past the fold have no ray
    uv = np.array([[0.0, 0.0], cam.principal_point_px])
    back = cam.backproject_to_plane(uv)
    assert np.isnan(back[0]).all() and np.isfinite(back[1]).all()


def test_rotation_helpers_are_scipys_and_batch():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    W = rng.normal(size=(5, 3))
    np.testing.assert_allclose(rotvec_to_matrix(W), Rotation.from_rotvec(W).as_matrix(), atol=0)
    np.testing.assert_allclose(matrix_to_rotvec(rotvec_to_matrix(W)), Rotation.from_rotvec(W).as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(skew(W[0]) @ W[1], np.cross(W[0], W[1]), atol=1e-15)


# ------------------------------------------------------------------------------ the second radial term
@pytest.mark.parametrize("k1, k2", [(0.004, 0.0), (0.02, -0.002), (0.05, 0.01), (-0.01, 0.003), (-0.02, -0.001)])
def test_two_term_distortion_round_trip(k1, k2):
    """distort(undistort(uv)) == uv over the image inside the fold, for every sign combination."""
    cam = _cam(k1, k2=k2)
    rng = np.random.default_rng(11)
    uv = rng.uniform([0, 0], [639, 479], size=(800, 2))
    und = cam.undistort_pixels(uv)
    inside = np.all(np.isfinite(und), axis=1)
    rd = np.linalg.norm(cam.pixel_to_sensor_distorted(uv), axis=1)
    np.testing.assert_array_equal(inside, rd <= cam.fold_radius_mm)
    np.testing.assert_allclose(cam.distort_pixels(und[inside]), uv[inside], atol=1e-9)
    r_d = rng.uniform(0, min(2.9, 0.999 * cam.fold_radius_mm), 300)
    r_u = r_d * (1 + k1 * r_d**2 + k2 * r_d**4)
    np.testing.assert_allclose(distort_radius_mm(r_u, k1, k2), r_d, atol=1e-12)


@pytest.mark.parametrize("k1, k2", [(0.02, -0.002), (-0.01, 0.00004), (-0.02, -0.001)])
def test_two_term_fold_is_where_r_u_stops_growing(k1, k2):
    """The fold (1 + 3 k1 s + 5 k2 s^2 = 0): r_u peaks there; a larger r_u has no image (NaN)."""
    r_f = float(fold_radius_mm(k1, k2))
    assert np.isfinite(r_f)
    s = r_f**2
    assert abs(1 + 3 * k1 * s + 5 * k2 * s * s) < 1e-9
    r = np.linspace(0, 1.5 * r_f, 3001)
    r_u = r * (1 + k1 * r**2 + k2 * r**4)
    assert abs(r[np.argmax(r_u)] - r_f) < 1e-3 * r_f
    r_u_max = r_f * (1 + k1 * s + k2 * s * s)
    out = distort_radius_mm(np.array([0.5 * r_u_max, 0.999999 * r_u_max, 1.001 * r_u_max]), k1, k2)
    assert np.all(np.isfinite(out[:2])) and np.isnan(out[2])
    assert out[1] <= r_f * (1 + 1e-9)


def test_no_fold_where_the_quadratic_has_no_positive_root():
    assert np.isinf(fold_radius_mm(0.01, 0.001))  # both positive
    assert np.isinf(fold_radius_mm(-0.01, 0.01))  # 9 k1^2 < 20 k2: dr_u/dr_d > 0 everywhere
    assert np.isfinite(fold_radius_mm(0.01, -1e-6))  # k2 < 0: always a fold


def test_kappa2_zero_is_the_one_term_model_bit_for_bit():
    cam = _cam(0.004, pp=(325.0, 233.0))
    rng = np.random.default_rng(12)
    pts = np.column_stack([rng.uniform(-1.5, 1.5, (40, 2)), np.zeros(40)])
    a = cam.project_with_jacobian(pts)
    b = project_points(pts, cam.R_cam_world, cam.t_cam_world_m, cam.intrinsics[:4], cam.pixel_size_mm, jacobian=True)
    np.testing.assert_array_equal(a.uv_px, b.uv_px)
    np.testing.assert_array_equal(a.d_uv_d_camera, b.d_uv_d_camera)


def test_two_term_camera_round_trips_through_dict_and_opencv():
    cam = _cam(0.02, k2=-0.001)
    back = TsaiCamera.from_dict(cam.to_dict())
    assert back.kappa2_per_mm4 == cam.kappa2_per_mm4 and cam.to_dict()["kappa2_per_mm4"] == -0.001
    assert "kappa2_per_mm4" not in _cam(0.02).to_dict()
    np.testing.assert_allclose(cam.to_dict()["f_px"], cam.fx_px)
    K, dist = cam.to_opencv()
    rng = np.random.default_rng(13)
    pts = np.column_stack([rng.uniform(-1.0, 1.0, (60, 2)), np.zeros(60)])
    uv = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, cv2.Rodrigues(cam.R_cam_world)[0], cam.t_cam_world_m, K, dist)
    assert np.abs(ref.reshape(-1, 2) - uv).max() < 0.1  # an 18 % distortion at the corners
