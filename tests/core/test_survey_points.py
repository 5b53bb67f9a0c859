"""Survey tiles: the predicted world error (length) matches Monte-Carlo, the recommender picks tiles
that cut it, the plan command marks them, and the step photos the benchmarks render are found."""

import json

import numpy as np
import pytest

from domino_grid.cli import main
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar, coplanar_cramer_rao
from domino_grid.core.detect.grid_finder import find_grid
from domino_grid.core.errors import PlanningError
from domino_grid.core.plan.prediction import backprojection_std_mm
from domino_grid.core.plan.survey_points import joint_dot_std_rms_mm, recommend_survey_points
from domino_grid.core.sim.sample_site import write_sample_site
from domino_grid.core.sim.scoring import world_errors_mm
from domino_grid.core.sim.synthetic import add_pixel_noise, random_oblique_view, render_step_photo, simulated_site
from domino_grid.core.target import DominoTarget, Placement

SIGMA_PX = 0.2


def test_predicted_floor_error_length_matches_monte_carlo():
    """per_axis=False is the RMS of |error| on the floor, what world_errors_mm measures (per_axis is
    that over sqrt(2))."""
    view = random_oblique_view(11, rows=4, cols=5, kappa1_range_per_mm2=(0.0, 0.0))
    cam, P = view.camera, view.points_world_m
    C, names, _ = coplanar_cramer_rao(cam, P, SIGMA_PX)
    uv = cam.project(P)
    _, length = backprojection_std_mm(cam, C, len(names), uv, per_axis=False)
    _, axis = backprojection_std_mm(cam, C, len(names), uv)
    np.testing.assert_allclose(length, np.sqrt(2.0) * axis, rtol=1e-12)
    sq = []
    for seed in range(150):
        r = calibrate_coplanar(
            P,
            add_pixel_noise(uv, SIGMA_PX, 500 + seed),
            image_size_wh=cam.image_size_wh,
            pixel_size_mm=cam.pixel_size_mm,
            options=TsaiOptions(focal_length_mm=cam.f_mm, multistart=False, check_outliers=False),
        )
        sq.append(np.mean(world_errors_mm(r.camera, cam, P) ** 2))
    # 150 trials of a mean square over 20 correlated dots: ~10 % on the RMS; allow 20 %
    assert np.sqrt(np.mean(sq)) == pytest.approx(np.sqrt(np.mean(length**2)), rel=0.2)


def _planned_photos(net):
    from domino_grid.core.calib.network_solver import NetworkPhoto

    return [
        NetworkPhoto(
            name=ph.name, initial_camera=ph.camera_true, grid=ph.grid, step=ph.step, focal_length_mm=ph.focal_length_mm
        )
        for ph in net.photos
    ]


def test_recommended_survey_tiles_cut_the_predicted_world_error():
    net = simulated_site(12, seed=3, shape="corridor")
    photos = _planned_photos(net)
    rec = recommend_survey_points(photos, net.placements_nominal, net.target, 3)
    assert len(rec.ids) == 3 == len(set(rec.ids)) and len(rec.joint_dot_std_rms_mm) == 4
    kinds = {p.id: p.kind for p in net.placements_nominal}
    assert all(kinds[i] == "dotted" for i in rec.ids)
    # an open corridor drifts; three measured tiles cut the far cameras' error several times
    assert rec.joint_dot_std_rms_mm[-1] < 0.5 * rec.joint_dot_std_rms_mm[0]
    assert rec.joint_dot_std_rms_mm[-1] < rec.joint_dot_std_rms_mm[-2]
    # the figure it reports is the one it would get
    from domino_grid.core.plan.survey_points import mark_surveyed

    marked = mark_surveyed(net.placements_nominal, rec.ids, rec.sigma_m, rec.sigma_yaw_deg)
    assert joint_dot_std_rms_mm(photos, marked, net.target, 0.1) == pytest.approx(
        rec.joint_dot_std_rms_mm[-1], rel=1e-9
    )
    assert recommend_survey_points(photos, net.placements_nominal, net.target, 0).ids == ()
    with pytest.raises(PlanningError, match="0 or more"):
        recommend_survey_points(photos, net.placements_nominal, net.target, -1)


def test_plan_survey_tiles_marks_them_in_the_survey(tmp_path, capsys):
    site = write_sample_site(tmp_path / "site")
    out = tmp_path / "out"
    assert main(["plan", site, "--out", str(out), "--survey-tiles", "3", "--no-coverage"]) == 0
    survey = json.loads((out / "survey.json").read_text())
    surveyed = [p for p in survey["placements"] if p["surveyed"]]
    assert len(surveyed) == 3 and all(p["sigma_m"] == 0.002 and p["kind"] == "dotted" for p in surveyed)
    err = capsys.readouterr().err
    assert "survey tiles" in err and "predicted world error" in err
    # predict on the written survey reports the same figure the recommender printed last
    last = float(err.split("predicted world error")[1].split(" mm")[0].split("->")[-1])
    assert main(["predict", str(out / "survey.json"), "--out", str(tmp_path / "pred")]) == 0
    pred = json.loads((tmp_path / "pred" / "prediction.json").read_text())
    assert pred["world_std_rms_mm"] == pytest.approx(last, abs=0.051)
    assert all(c["network_world_std_mm"] > 0 for c in pred["cameras"])
    assert "world error" in capsys.readouterr().out
    assert main(["plan", site, "--out", str(out), "--survey-tiles", "-2", "--no-coverage"]) == 2
    assert "--survey-tiles" in capsys.readouterr().err


def test_rendered_step_photo_is_found_at_the_projected_dots():
    """The numpy step renderer the benchmarks use: exact dots (the finder lands within noise)."""
    view = random_oblique_view(4, rows=4, cols=4, kappa1_range_per_mm2=(0.002, 0.004))
    target = DominoTarget()
    o = view.grid.points_world_m()[0, :2] - [target.tile_length_m / 4, target.tile_width_m / 4]
    L, W = target.tile_length_m, target.tile_width_m
    tiles = [
        Placement(f"t{k}", "dotted", (o[0] + i * L, o[1] + j * W))
        for k, (i, j) in enumerate([(0, 0), (1, 0), (0, 1), (1, 1)])
    ]
    tiles.append(Placement("b", "blank", (o[0] + 2 * L, o[1])))
    img = render_step_photo(view.camera, tiles, target, rng=7)
    assert img.dtype == np.uint8 and img.shape == (view.camera.image_size_wh[1], view.camera.image_size_wh[0])
    truth = view.camera.project(
        np.vstack([np.column_stack([p.dot_centres_world_m(target), np.zeros(4)]) for p in tiles[:4]])
    )
    det = find_grid(img, 4, 4)
    assert det.found, det.reason
    d = np.linalg.norm(det.points_px[:, None, :] - truth[None], axis=2).min(axis=1)
    assert d.max() < 0.15  # blur 0.7 px and noise 0.8 %: a few hundredths of a pixel


def test_joint_result_reports_the_predicted_world_error_and_the_truth_lands_near_it():
    """calibrate's summary.world_std_rms_mm (no truth needed) is the figure the demo compares with
    the truth; on the sample site with 6 survey tiles one draw lands within 0.5-2x of it (12 draws
    of the benchmark: 0.52-1.20)."""
    from domino_grid.core.io.plan import survey_skeleton
    from domino_grid.core.io.survey import parse_survey
    from domino_grid.core.pipeline import calibrate_survey
    from domino_grid.core.plan.leapfrog import PlanOptions, plan_site
    from domino_grid.core.plan.survey_points import plan_with_survey_points
    from domino_grid.core.sim.demo import demo_scores, demo_site, demo_truth

    site = demo_site()
    plan, _ = plan_with_survey_points(site, plan_site(site, PlanOptions(extra_photos=False)), 6)
    skeleton = survey_skeleton(site, plan)
    s0 = parse_survey(skeleton, check_files=False, require_photos=False)
    truth = demo_truth(s0, {c.name: site.camera(c.name).to_camera() for c in s0.photos}, 5)
    rng = np.random.default_rng(55)
    measured = {p.id: p for p in truth.surveyed_placements}
    data = dict(
        skeleton,
        sigma_px=0.05,
        placements=[
            dict(p, corner_m=list(measured[p["id"]].corner_m), yaw_deg=measured[p["id"]].yaw_deg)
            for p in skeleton["placements"]
        ],
        cameras=[
            dict(
                c,
                points_px=add_pixel_noise(
                    truth.cameras[c["name"]].project(truth.dots_world_m[c["name"]]), 0.05, rng
                ).tolist(),
            )
            for c in skeleton["cameras"]
        ],
    )
    run = calibrate_survey(parse_survey(data))
    s = run.result["summary"]
    assert s["solver"] == "joint" and s["cameras_ok"] == 12
    per = [(c["world_std_mm"], c["n_points"]) for c in run.result["cameras"]]
    assert s["world_std_rms_mm"] == pytest.approx(np.sqrt(sum(w**2 * n for w, n in per) / sum(n for _, n in per)))
    scores = demo_scores(run, truth)
    # the same covariance evaluated at the true dots' image positions instead of the measured ones
    assert scores["world_std_rms_mm"] == pytest.approx(s["world_std_rms_mm"], rel=0.02)
    assert 0.5 < scores["world_error_rms_mm"] / s["world_std_rms_mm"] < 2.0
