"""Tsai coplanar calibration: exact recovery, noise-derived tolerances, Monte-Carlo check of the
predicted covariance (Pedersini 1999, Table 1 style), global optimum, degenerate inputs."""

import numpy as np
import pytest

from domino_grid.core.calib.tsai import (
    PARAM_NAMES,
    PP_NAMES,
    TsaiOptions,
    calibrate_coplanar,
    calibrate_points,
    coplanar_cramer_rao,
    frontal_rel_std_f,
    planned_rel_std_f,
    tsai_jacobian,
)
from domino_grid.core.calib.uncertainty import covariance_from_jacobian, numeric_jacobian, propagate_through
from domino_grid.core.errors import CalibrationError, DegenerateViewError
from domino_grid.core.geometry.transforms import rotvec_to_matrix
from domino_grid.core.sim.synthetic import add_pixel_noise, oblique_camera_looking_at, random_oblique_view
from domino_grid.core.target import GridSpec

IMG = (640, 480)
PIX = (0.0074, 0.0074)
SIGMA_PX = 0.2


def _grid(rows, cols, pitch=(0.382, 0.510), z_m=0.0):
    g = GridSpec(rows, cols, (-(cols - 1) * pitch[1] / 2, -(rows - 1) * pitch[0] / 2), (0.0, pitch[0]), (pitch[1], 0.0))
    P = g.points_world_m()
    P[:, 2] = z_m
    return P


def _cam(k1=0.003, pp=None, distance=4.0, elevation=45.0, azimuth=30.0, target=(0.1, 0.05, 0.0)):
    return oblique_camera_looking_at(
        target,
        distance_m=distance,
        elevation_deg=elevation,
        azimuth_deg=azimuth,
        kappa1_per_mm2=k1,
        principal_point_px=pp,
        roll_deg=3.0,
    )


def _calib(P, uv, **kw):
    return calibrate_coplanar(P, uv, image_size_wh=IMG, pixel_size_mm=PIX, options=TsaiOptions(**kw))


# ------------------------------------------------------------------------------------ Jacobian
def test_jacobian_matches_finite_differences_of_camera_project():
    """Analytic Jacobian vs central differences of TsaiCamera.project (the model of record)."""
    cam = _cam(k1=0.004, pp=(322.0, 236.5))
    P = _grid(6, 8)
    J, names = tsai_jacobian(cam, P, fit_principal_point=True)
    assert names == PARAM_NAMES + PP_NAMES

    def proj(x):
        c = cam.replace(
            R_cam_world=rotvec_to_matrix(x[0:3]) @ cam.R_cam_world,
            t_cam_world_m=x[3:6],
            f_mm=x[6],
            kappa1_per_mm2=x[7],
            principal_point_px=(x[8], x[9]),
        )
        return c.project(P).ravel()

    x0 = np.array([0, 0, 0, *cam.t_cam_world_m, cam.f_mm, cam.kappa1_per_mm2, *cam.principal_point_px])
    Jn = numeric_jacobian(proj, x0, step=np.array([1e-6] * 6 + [1e-6, 1e-7, 1e-4, 1e-4]))
    scale = np.abs(Jn).max(axis=0)
    np.testing.assert_allclose(J / scale, Jn / scale, atol=1e-6)


def test_position_covariance_matches_numeric_propagation():
    cam = _cam()
    P = _grid(4, 5)
    res = _calib(P, add_pixel_noise(cam.project(P), SIGMA_PX, 2))
    R, t = res.camera.R_cam_world, res.camera.t_cam_world_m

    def centre(x):
        return -(rotvec_to_matrix(x[0:3]) @ R).T @ x[3:6]

    _, C = propagate_through(centre, np.concatenate([np.zeros(3), t]), res.covariance[:6, :6], step=1e-7)
    np.testing.assert_allclose(C, res.position_covariance_m2, rtol=1e-5, atol=1e-12)


def test_rank_deficient_jacobian_names_the_free_combination():
    J = np.random.default_rng(0).normal(size=(20, 3))
    J[:, 2] = 2.0 * J[:, 0]
    with pytest.raises(CalibrationError, match="combination") as e:
        covariance_from_jacobian(J, 1.0, param_names=["a", "b", "c"])
    assert "a (" in str(e.value) and "c (" in str(e.value) and "b (" not in str(e.value)
    C, sigma = covariance_from_jacobian(J[:, :2], None, residuals=np.full(20, 0.5))
    assert sigma == pytest.approx(0.5 * np.sqrt(20 / 18))
    np.testing.assert_allclose(C, sigma**2 * np.linalg.inv(J[:, :2].T @ J[:, :2]), rtol=1e-10)


# ------------------------------------------------------------------------------------ exact recovery
@pytest.mark.parametrize("fit_pp", [False, True])
@pytest.mark.parametrize("k1", [0.0, 0.004, -0.002])
def test_exact_recovery_without_noise(fit_pp, k1):
    pp = (326.0, 233.0) if fit_pp else None
    cam = _cam(k1=k1, pp=pp)
    P = _grid(6, 8)
    uv = cam.project(P)
    if fit_pp and k1 == 0.0:
        # a plane without distortion is a homography (8 dof) < pose + f + Cx + Cy (9): not identifiable
        with pytest.raises(CalibrationError, match="principal point"):
            _calib(P, uv, fit_principal_point=True)
        return
    res = _calib(P, uv, fit_principal_point=fit_pp)
    c = res.camera
    assert res.rms_px < 1e-8
    assert c.f_mm == pytest.approx(cam.f_mm, abs=1e-8)
    assert c.kappa1_per_mm2 == pytest.approx(cam.kappa1_per_mm2, abs=1e-10)
    np.testing.assert_allclose(c.principal_point_px, cam.principal_point_px, atol=1e-6)
    np.testing.assert_allclose(c.R_cam_world, cam.R_cam_world, atol=1e-10)
    np.testing.assert_allclose(c.position_m, cam.position_m, atol=1e-8)
    assert c.sx == 1.0
    assert res.param_names == PARAM_NAMES + (PP_NAMES if fit_pp else ())
    assert res.covariance.shape == (len(res.param_names),) * 2


def test_strong_pincushion_with_dots_near_the_fold():
    """kappa1 = -0.035 mm^-2: the fold (r_d 3.09 mm) just outside the image, dots out to r_d 2.7 mm.
    Starts and Levenberg-Marquardt steps that put dots past the fold (no image: the kernel's rule)
    are rejected, and the optimum is still exact."""
    cam = _cam(k1=-0.035, distance=3.0)
    P = _grid(8, 10)
    uv = cam.project(P)
    inside = np.all(np.isfinite(uv), axis=1) & np.all((uv >= 0) & (uv <= np.subtract(IMG, 1)), axis=1)
    res = _calib(P[inside], uv[inside])
    assert res.rms_px < 1e-9
    assert res.camera.kappa1_per_mm2 == pytest.approx(-0.035, abs=1e-10)
    np.testing.assert_allclose(res.camera.position_m, cam.position_m, atol=1e-9)
    # the f x 1.6 start begins with dots past the fold (r_u beyond 2.06 mm) and still converges
    assert "f x 1.6" in res.start_labels and max(res.start_costs) < 1e-20


def test_no_spurious_optimum_past_the_fold():
    """Clamping dots at the fold (the rule before the kernel) trapped every start of this view in
    spurious optima with dots past the fold (cost 175..14000 px^2 against 0.80 at the optimum; the
    best had f 6.84 mm for a 6 mm lens, reported as a frontal view). With no image past the fold,
    every start reaches the optimum."""
    rng = np.random.default_rng([7, 45])
    cam = oblique_camera_looking_at(
        rng.uniform(-0.3, 0.3, 3) * [1, 1, 0],
        distance_m=rng.uniform(2.6, 4.0),
        elevation_deg=rng.uniform(35, 70),
        azimuth_deg=rng.uniform(0, 360),
        kappa1_per_mm2=rng.uniform(-0.045, -0.02),
        roll_deg=rng.uniform(-10, 10),
    )
    P = _grid(8, 10)
    uv = cam.project(P)
    inside = np.all(np.isfinite(uv), axis=1) & np.all((uv >= 0) & (uv <= np.subtract(IMG, 1)), axis=1)
    res = _calib(P[inside], add_pixel_noise(uv[inside], SIGMA_PX, rng), focal_length_mm=6.0)
    assert abs(res.camera.f_mm - cam.f_mm) < 4 * res.std_of("f_mm")
    assert abs(res.camera.kappa1_per_mm2 - cam.kappa1_per_mm2) < 4 * res.std_of("kappa1_per_mm2")
    assert max(res.start_costs) < res.cost * (1 + 1e-6)  # every start at the optimum


def test_kappa1_held_when_not_fitted():
    cam = _cam(k1=0.0)
    P = _grid(5, 6)
    res = _calib(P, cam.project(P), fit_kappa1=False)
    assert res.camera.kappa1_per_mm2 == 0.0
    assert "kappa1_per_mm2" not in res.param_names and res.std_of("kappa1_per_mm2") == 0.0
    np.testing.assert_allclose(res.camera.position_m, cam.position_m, atol=1e-8)


def test_target_on_plane_z_const():
    cam = _cam(k1=0.002, target=(0.0, 0.0, 0.75))
    P = _grid(5, 6, z_m=0.75)
    res = _calib(P, cam.project(P))
    np.testing.assert_allclose(res.camera.position_m, cam.position_m, atol=1e-8)
    assert res.camera.f_mm == pytest.approx(6.0, abs=1e-8)


@pytest.mark.parametrize("fit_pp", [False, True])
def test_non_coplanar_points(fit_pp):
    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(-1.5, 1.5, 30), rng.uniform(-1.0, 1.0, 30), rng.uniform(0.0, 1.5, 30)])
    cam = _cam(
        k1=0.003,
        pp=(325.0, 236.0) if fit_pp else None,
        distance=5.0,
        elevation=35.0,
        azimuth=70.0,
        target=(0.0, 0.0, 0.5),
    )
    kw = dict(image_size_wh=IMG, pixel_size_mm=PIX, options=TsaiOptions(fit_principal_point=fit_pp))
    res = calibrate_points(P, cam.project(P), **kw)
    np.testing.assert_allclose(res.camera.position_m, cam.position_m, atol=1e-8)
    np.testing.assert_allclose(res.camera.principal_point_px, cam.principal_point_px, atol=1e-6)
    assert res.camera.f_mm == pytest.approx(6.0, abs=1e-9)
    noisy = calibrate_points(P, add_pixel_noise(cam.project(P), SIGMA_PX, 1), **kw)
    assert np.all(np.abs(noisy.camera.position_m - cam.position_m) < 4 * noisy.position_std_m)
    with pytest.raises(CalibrationError, match="calibrate_points"):
        calibrate_coplanar(P, cam.project(P), image_size_wh=IMG, pixel_size_mm=PIX)


def test_calibrate_points_dispatches_coplanar():
    cam = _cam()
    P = _grid(4, 5)
    a = calibrate_points(P, cam.project(P), image_size_wh=IMG, pixel_size_mm=PIX)
    assert "tsai" in a.start_labels
    np.testing.assert_allclose(a.camera.position_m, cam.position_m, atol=1e-8)


# ------------------------------------------------------------------------------------ with noise
def test_noisy_estimates_within_predicted_std_and_sigma_estimate():
    """Errors within 4 predicted std; pooled sigma estimate within 5% of the injected noise."""
    z_f, z_pos, sig = [], [], []
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        v = random_oblique_view(rng, distance_range_m=(3.0, 7.0), kappa1_range_per_mm2=(0.0, 0.005))
        res = _calib(v.points_world_m, add_pixel_noise(v.points_px, SIGMA_PX, rng))
        z_f.append((res.camera.f_mm - v.camera.f_mm) / res.std_of("f_mm"))
        z_pos.extend((res.camera.position_m - v.camera.position_m) / res.position_std_m)
        sig.append(res.sigma_px)
        assert res.sigma_estimated
        assert res.cost <= min(res.start_costs) * (1 + 1e-12)
    assert np.max(np.abs(z_f)) < 4.0 and np.max(np.abs(z_pos)) < 4.0
    # 12 views x (96 - 8) dof: std of the pooled sigma estimate ~ 0.2 / sqrt(2 * 1056) ~ 2%
    assert np.sqrt(np.mean(np.square(sig))) == pytest.approx(SIGMA_PX, rel=0.05)


def test_given_sigma_scales_covariance():
    cam = _cam()
    P = _grid(4, 5)
    uv = add_pixel_noise(cam.project(P), SIGMA_PX, 3)
    a = _calib(P, uv, sigma_px=0.1, sx_prior_std=0.0)
    b = _calib(P, uv, sigma_px=0.3, sx_prior_std=0.0)
    assert not a.sigma_estimated and a.sigma_px == 0.1
    np.testing.assert_allclose(b.covariance, 9.0 * a.covariance, rtol=1e-9)
    # the square-pixel assumption's consider term does not scale with sigma
    a2, b2 = _calib(P, uv, sigma_px=0.1), _calib(P, uv, sigma_px=0.3)
    np.testing.assert_allclose(a2.covariance - a.covariance, b2.covariance - b.covariance, rtol=1e-6, atol=1e-18)
    assert a2.std_of("f_mm") > a.std_of("f_mm")
    d = a.std_dict()
    assert set(d) == {"position_m", "f_mm", "kappa1_per_mm2"} and len(d["position_m"]) == 3


def test_monte_carlo_std_matches_prediction():
    """Empirical std over 200 noisy trials vs Eq. 15 at the truth (Pedersini 1999 Table 1): within 15%.

    With 200 trials the empirical std itself has a relative standard error of 1/sqrt(398) = 5%,
    so 15% is a 3-sigma bound.
    """
    cam = _cam(k1=0.003, distance=4.0, elevation=45.0)
    P = _grid(4, 5)
    uv = cam.project(P)
    C, names, Cpos = coplanar_cramer_rao(cam, P, SIGMA_PX)
    pred = np.concatenate(
        [
            [
                np.sqrt(C[names.index("f_mm"), names.index("f_mm")]),
                np.sqrt(C[names.index("kappa1_per_mm2"), names.index("kappa1_per_mm2")]),
            ],
            np.sqrt(np.diag(Cpos)),
        ]
    )
    rng = np.random.default_rng(2024)
    est, pred_each = [], []
    for _ in range(200):
        res = _calib(P, add_pixel_noise(uv, SIGMA_PX, rng), sigma_px=SIGMA_PX, sx_prior_std=0.0)
        c = res.camera
        est.append([c.f_mm, c.kappa1_per_mm2, *c.position_m])
        pred_each.append([res.std_of("f_mm"), res.std_of("kappa1_per_mm2"), *res.position_std_m])
    est = np.array(est)
    emp = est.std(axis=0, ddof=1)
    np.testing.assert_allclose(emp / pred, 1.0, atol=0.15)
    # the a-posteriori std (at each estimate) agrees with the bound at the truth
    np.testing.assert_allclose(np.median(pred_each, axis=0) / pred, 1.0, atol=0.05)
    # and the estimator is unbiased to within its sampling error
    truth = np.array([cam.f_mm, cam.kappa1_per_mm2, *cam.position_m])
    assert np.all(np.abs(est.mean(axis=0) - truth) < 4 * pred / np.sqrt(len(est)))


def test_reaches_global_optimum_with_principal_point():
    """The best start's cost is <= every start's and <= the cost of an LM run from the truth."""
    from domino_grid.core.calib.tsai import _I_CX, _I_F, _I_K, _solve

    cam = _cam(k1=0.004, pp=(325.0, 236.0), distance=4.5, elevation=40.0)
    P = _grid(6, 8)
    uv = add_pixel_noise(cam.project(P), SIGMA_PX, 11)
    res = _calib(P, uv, fit_principal_point=True, principal_point_px=(319.5, 239.5))
    assert {"f x 0.6", "f x 1.6"} <= set(res.start_labels) and len(res.start_costs) >= 3
    assert res.cost <= min(res.start_costs) * (1 + 1e-12)
    p_true = np.array([0, 0, 0, *cam.t_cam_world_m, cam.f_mm, cam.kappa1_per_mm2, *cam.principal_point_px])
    cost_truth = 0.5 * np.sum((cam.project(P) - uv) ** 2)
    _, _, cost_from_truth = _solve(
        P, uv, PIX, cam.R_cam_world, p_true, list(range(6)) + [_I_F, _I_K, _I_CX, _I_CX + 1], 400
    )
    assert res.cost <= cost_truth
    assert res.cost <= cost_from_truth * (1 + 1e-9)


# ------------------------------------------------------------------------------------ degenerate input
def test_frontal_view_is_degenerate():
    cam = _cam(k1=0.0, distance=5.0, elevation=89.0)
    P = _grid(6, 8)
    with pytest.raises(DegenerateViewError, match="30 degrees from frontal"):
        _calib(P, add_pixel_noise(cam.project(P), SIGMA_PX, 1))


@pytest.mark.parametrize("elevation", [40.0, 60.0, 75.0])
def test_the_frontal_test_is_frontal_rel_std_f_and_the_planner_predicts_it(elevation):
    """Tsai refuses a view exactly when frontal_rel_std_f (at the fit, at max(sigma, floor)) exceeds
    max_rel_std_f, and planned_rel_std_f (the planner's guard: the true camera, no photo) predicts that
    value within the noise's effect on the fitted camera."""
    cam = _cam(k1=0.003, distance=6.0, elevation=elevation)
    P = _grid(4, 4)
    uv = add_pixel_noise(cam.project(P), SIGMA_PX, 7)
    res = _calib(P, uv, max_rel_std_f=np.inf)
    J, names = tsai_jacobian(res.camera, P)
    rel = frontal_rel_std_f(J, names, res.camera.f_mm, max(res.sigma_px, TsaiOptions.sigma_floor_px))
    assert 0.0 < rel < np.inf
    _calib(P, uv, max_rel_std_f=rel * (1 + 1e-6))  # just above: solved
    with pytest.raises(DegenerateViewError, match="not separable|too little perspective"):
        _calib(P, uv, max_rel_std_f=rel * (1 - 1e-6))  # just below: refused
    planned = planned_rel_std_f(cam, P, max(res.sigma_px, TsaiOptions.sigma_floor_px))
    # the fitted camera differs from the true one by its own std (f to a few %): the figure by a few tens of %
    assert planned == pytest.approx(rel, rel=0.3)


def test_planned_rel_std_f_grows_as_the_grid_shrinks_and_is_inf_when_a_dot_does_not_image():
    cam = _cam(k1=0.0, distance=6.0, elevation=60.0)
    sizes = [planned_rel_std_f(cam, _grid(4, 4, pitch=(p * 0.382, p * 0.51)), 0.1) for p in (1.0, 0.5, 0.25)]
    assert sizes[0] < sizes[1] < sizes[2]
    behind = _grid(4, 4) + cam.position_m - 3.0 * cam.R_cam_world[2]  # 3 m behind the camera
    assert planned_rel_std_f(cam, behind, 0.1) == np.inf


def test_frontal_view_solvable_with_f_prior():
    cam = _cam(k1=0.0, distance=5.0, elevation=89.0)
    P = _grid(6, 8)
    res = _calib(
        P, add_pixel_noise(cam.project(P), SIGMA_PX, 1), focal_length_mm=6.05, focal_prior_std_mm=0.05, sx_prior_std=0.0
    )
    assert abs(res.camera.f_mm - 6.0) < 3 * 0.05
    assert res.std_of("f_mm") < 0.05
    assert np.linalg.norm(res.camera.position_m - cam.position_m) < 5 * np.linalg.norm(res.position_std_m)


@pytest.mark.parametrize("n", [3, 4])
def test_too_few_points(n):
    cam = _cam()
    P = _grid(3, 3)[:n]
    with pytest.raises(DegenerateViewError, match="3x3 grid"):
        _calib(P, cam.project(P))


def test_collinear_points():
    cam = _cam()
    P = _grid(1, 8)
    with pytest.raises(DegenerateViewError, match="collinear"):
        _calib(P, cam.project(P))


def test_nan_points_are_named():
    cam = _cam()
    P = _grid(4, 5)
    uv = cam.project(P)
    uv[[3, 7]] = np.nan
    with pytest.raises(CalibrationError, match="points 3, 7"):
        _calib(P, uv)


def test_wild_outlier_is_named():
    cam = _cam()
    P = _grid(6, 8)
    uv = add_pixel_noise(cam.project(P), SIGMA_PX, 5)
    uv[17] += (40.0, -25.0)
    with pytest.raises(CalibrationError, match=r"point 17 \("):
        _calib(P, uv)


def test_wrong_correspondences_give_poor_fit():
    cam = _cam()
    P = _grid(6, 8)
    uv = cam.project(P)[np.random.default_rng(0).permutation(48)]
    with pytest.raises(CalibrationError):
        _calib(P, uv)


def test_non_coplanar_points_rejected():
    cam = _cam()
    P = _grid(4, 5)
    P[3, 2] = 0.2
    with pytest.raises(CalibrationError, match="one horizontal plane"):
        _calib(P, cam.project(P))


def test_mirrored_points_detected_when_required_above():
    cam = _cam()
    P = _grid(4, 5)
    uv = cam.project(P)
    mirrored = P * np.array([1.0, -1.0, 1.0])  # rows reversed in the world
    assert _calib(mirrored, uv).camera.position_m[2] < 0  # the mirror image below the floor
    with pytest.raises(CalibrationError, match="mirrored"):
        _calib(mirrored, uv, require_above_plane=True)


# ------------------------------------------------------------------------------------ non-square pixels
def _aspect_draws(sx, n_draws, seed0=500):
    """|f - f_true| / stated std of 12-dot (4 x 3) views 10-35 degrees from frontal, principal point and
    two radial terms fitted (the Bumblebee2 photos' geometry), for a camera of pixel aspect ``sx``:
    (with the square-pixel consider term SX_PRIOR_STD, without it, the std's inflation factor)."""
    z, z0, infl = [], [], []
    for seed in range(n_draws):
        rng = np.random.default_rng(seed0 + seed)
        v = random_oblique_view(
            rng, rows=3, cols=4, pitch_m=(0.06, 0.06), distance_range_m=(0.25, 0.45), elevation_range_deg=(55.0, 80.0),
            f_mm=3.8, pixel_size_mm=(0.0074, 0.0074), kappa1_range_per_mm2=(0.01, 0.03), sx=sx, fill_fraction=0.8,
        )  # fmt: skip
        uv = add_pixel_noise(v.points_px, 0.1, rng)
        kw = dict(fit_principal_point=True, fit_kappa2=True)
        try:
            res, res0 = _calib(v.points_world_m, uv, **kw), _calib(v.points_world_m, uv, sx_prior_std=0.0, **kw)
        except DegenerateViewError:
            continue
        assert res.camera.f_mm == res0.camera.f_mm  # the estimate keeps sx = 1: only its std changes
        z.append(abs(res.camera.f_mm - v.camera.f_mm) / res.std_of("f_mm"))
        z0.append(abs(res0.camera.f_mm - v.camera.f_mm) / res0.std_of("f_mm"))
        infl.append(res.std_of("f_mm") / res0.std_of("f_mm"))
    return np.array(z), np.array(z0), np.array(infl)


def test_non_square_pixels_are_covered_by_the_stated_std():
    """A camera with fy / fx = 1.004 (sx = 1 / 1.004, as the Bumblebee2's left camera): holding sx = 1
    without its uncertainty leaves f more than 3 stated std off in ~17 % of these views (the
    near-frontal ones); the consider term (SX_PRIOR_STD) keeps every draw within 3 std (3 std is the
    99.7 % bound of a right model; measured over 59 draws: 100 %, against 83 % without)."""
    z, z0, _ = _aspect_draws(1 / 1.004, 40)
    assert len(z) >= 35
    assert np.mean(z0 > 3) > 0.05  # the optimistic std this term corrects
    assert np.mean(z <= 3) >= 0.97


def test_square_pixels_std_inflation_is_bounded():
    """On square pixels the consider term only widens the std, by a median factor of ~1.35 on these
    views (max ~2.8: the near-frontal ones): the price of not knowing the aspect."""
    z, z0, infl = _aspect_draws(1.0, 30, seed0=900)
    assert np.all(infl >= 1.0 - 1e-9)
    assert np.median(infl) < 1.6
    assert np.mean(z <= 3) >= np.mean(z0 <= 3) >= 0.9
