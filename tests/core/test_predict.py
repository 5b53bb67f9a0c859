"""predict: the plan-only covariance matches Monte-Carlo calibration, and the command's outputs."""

import json

import numpy as np

from domino_grid import cli
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar
from domino_grid.core.io.survey import parse_survey
from domino_grid.core.plan.prediction import predict_survey
from domino_grid.core.sim.synthetic import add_pixel_noise, random_oblique_view

SIGMA_PX = 0.2


def _planned_survey(view, name="cam00"):
    c = view.camera
    return {
        "format": "domino-survey/1",
        "cameras": [
            {
                "name": name,
                "points_px": view.points_px.tolist(),
                "image_size_px": list(c.image_size_wh),
                "pixel_size_mm": list(c.pixel_size_mm),
                "focal_length_mm": c.f_mm,
                "grid": view.grid.to_dict(),
                "position_hint_m": c.position_m.tolist(),
                "look_at_m": (c.position_m + 4 * c.R_cam_world[2]).tolist(),
                "roll_deg": 0.0,
            }
        ],
    }


def test_predicted_centre_std_matches_monte_carlo():
    view = random_oblique_view(5, rows=4, cols=5, kappa1_range_per_mm2=(0.0, 0.0))
    d = _planned_survey(view)
    # the look-at pose reproduces the view's camera up to roll: use the camera itself for the truth
    pred = predict_survey(parse_survey(d), SIGMA_PX)
    cam = pred.photos[0].camera
    truth_px = cam.project(view.points_world_m)
    errs = []
    for seed in range(150):
        uv = add_pixel_noise(truth_px, SIGMA_PX, 1000 + seed)
        r = calibrate_coplanar(
            view.points_world_m,
            uv,
            image_size_wh=cam.image_size_wh,
            pixel_size_mm=cam.pixel_size_mm,
            options=TsaiOptions(focal_length_mm=cam.f_mm, multistart=False, check_outliers=False),
        )
        errs.append(r.camera.position_m - cam.position_m)
    emp = np.std(np.array(errs), axis=0)
    # 150 trials: the std of a std estimate is ~6%; allow 20%
    np.testing.assert_allclose(emp, pred.photos[0].centre_std_m, rtol=0.2)
    assert pred.photos[0].single_view_floor_std_mm.size > 100 and np.all(pred.photos[0].single_view_floor_std_mm > 0)


def test_predict_command(tmp_path, capsys):
    view = random_oblique_view(6, rows=4, cols=4)
    d = _planned_survey(view)
    del d["cameras"][0]["points_px"]
    d["cameras"][0]["image"] = "photos/not_taken_yet.png"  # photos need not exist
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(d))
    assert cli.main(["predict", str(p), "--out", str(tmp_path / "o"), "--sigma-px", "0.1"]) == 0
    out = json.loads((tmp_path / "o" / "prediction.json").read_text())
    assert out["format"] == "domino-prediction/1" and out["cameras"][0]["centre_std_mm"] > 0
    assert (tmp_path / "o" / "predicted_error_map.png").stat().st_size > 1000
    assert "centre +/-" in capsys.readouterr().out


def test_predict_needs_planned_aim(tmp_path, capsys):
    view = random_oblique_view(7, rows=3, cols=3)
    d = _planned_survey(view)
    del d["cameras"][0]["look_at_m"]
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(d))
    assert cli.main(["predict", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "cameras[0].look_at_m" in err and "Traceback" not in err


def test_floor_point_jacobian_matches_central_differences():
    """The analytic d(floor point)/d(camera parameters) (implicit function through the kernel's
    projection Jacobian) against central differences of backproject_to_plane on perturbed cameras,
    one-term and two-term lenses, sx != 1, a decentred principal point. Central differences with
    step h are off by ~h^2 |X'''| / 6 (relative ~h^2: < 1e-10 for the steps below) plus rounding
    ~1e-16 |X| / h (< 1e-8 of a column): held to 1e-6 of each column's largest entry."""
    from domino_grid.core.plan.prediction import backprojection_std_mm, floor_point_jacobian

    steps = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-5, 1e-7, 1e-3, 1e-3, 1e-9])
    for seed, k1, k2 in ((4, 0.004, 0.0), (5, -0.003, 2e-4)):
        view = random_oblique_view(seed, kappa1_range_per_mm2=(k1, k1), pp_jitter_px=8.0, sx=1.01)
        cam = view.camera.replace(kappa2_per_mm4=k2)
        w, h = cam.image_size_wh
        uu, vv = np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0, h - 1, 7))
        uv = np.column_stack([uu.ravel(), vv.ravel()])
        xy, J = floor_point_jacobian(cam, uv, 11)
        base = cam.backproject_to_plane(uv)
        ok = np.all(np.isfinite(base), axis=1)
        assert ok.sum() == len(xy) > 50
        np.testing.assert_allclose(xy, base[ok, :2], rtol=0, atol=1e-12)
        fd = np.empty_like(J)
        for k, hk in enumerate(steps):
            d = np.zeros(11)
            d[k] = hk
            fwd = cam.perturbed(d).backproject_to_plane(uv[ok])[:, :2]
            bwd = cam.perturbed(-d).backproject_to_plane(uv[ok])[:, :2]
            fd[:, :, k] = (fwd - bwd) / (2 * hk)
        scale = np.abs(fd).max(axis=(0, 1))
        assert np.all(scale > 0)
        np.testing.assert_array_less(np.abs(J - fd).max(axis=(0, 1)), 1e-6 * scale)
        # the propagated std is J C J^T's trace, over the first n_params parameters
        A = np.random.default_rng(seed).normal(size=(10, 10))
        C = A @ A.T * 1e-8
        _, std = backprojection_std_mm(cam, C, 10, uv, per_axis=False)
        ref = np.sqrt(np.einsum("nik,kl,nil->n", fd[:, :, :10], C, fd[:, :, :10])) * 1000.0
        np.testing.assert_allclose(std, ref, rtol=1e-6)
