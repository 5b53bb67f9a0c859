"""core.calib.joint: a small synthetic survey (measured dots on leapfrogged tiles) through the
pipeline's per-camera Tsai and solve_joint, scored against the truth with tolerances from the
injected noise (the joint covariance)."""

import dataclasses

import numpy as np
import pytest

from domino_grid.core.calib.joint import build_problem, grid_order_points, solve_joint
from domino_grid.core.io.survey import SURVEY_FORMAT, parse_survey, placement_to_dict
from domino_grid.core.pipeline import PipelineOptions, calibrate_photo
from domino_grid.core.sim.synthetic import simulated_site

SIGMA_PX = 0.15


def _survey_dict(net, n_cameras=None):
    """The survey a crew would write for the synthetic site: nominal placements, measured dots."""
    photos = net.photos[:n_cameras]
    return {
        "format": SURVEY_FORMAT,
        "target": {
            "tile_length_m": net.target.tile_length_m,
            "tile_width_m": net.target.tile_width_m,
            "dot_size_m": net.target.dot_size_m,
        },
        "cameras": [
            {
                "name": ph.name,
                "points_px": ph.points_px.tolist(),
                "image_size_px": list(ph.camera_true.image_size_wh),
                "pixel_size_mm": list(ph.camera_true.pixel_size_mm),
                "focal_length_mm": ph.focal_length_mm,
                "step": ph.step,
                "grid": ph.grid.to_dict(),
            }
            for ph in photos
        ],
        "placements": [placement_to_dict(p) for p in net.placements_nominal],
    }


@pytest.fixture(scope="module")
def site():
    net = simulated_site(8, seed=21, n_surveyed=3, close_loop=True, sigma_px=SIGMA_PX)
    survey = parse_survey(_survey_dict(net), check_files=False)
    outcomes = [calibrate_photo(c, survey, PipelineOptions(sigma_px=SIGMA_PX)) for c in survey.photos]
    return net, survey, outcomes


def test_joint_recovers_the_cameras_within_their_predicted_uncertainty(site):
    net, survey, outcomes = site
    assert all(o.status == "ok" for o in outcomes)
    joint, result, err = solve_joint(survey, outcomes, PipelineOptions(sigma_px=SIGMA_PX))
    assert err is None and result is not None and not result.faults
    true_c = np.array([ph.camera_true.position_m for ph in net.photos])
    est = np.array([o.camera.position_m for o in joint])
    std = np.array([o.std["position_m"] for o in joint])
    assert np.all(std > 0)
    # normalised errors of 8 cameras x 3 axes: RMS 1 for a right covariance (4 sigma of its
    # sampling spread of 1 / sqrt(2 * 24) = 0.14 either way)
    z = (est - true_c) / std
    assert 0.45 < np.sqrt(np.mean(z**2)) < 1.6

    # the joint solve beats per-camera Tsai on nominal placements (Olsen & Hoover's method) in
    # the world error: the true dot images back-projected to the floor against the true dots
    def world_rms_mm(outs):
        e = [
            o.camera.backproject_to_plane(ph.points_px_true)[:, :2] - net.true_world_points(j)[:, :2]
            for j, (o, ph) in enumerate(zip(outs, net.photos))
        ]
        return 1000 * np.sqrt(np.mean(np.concatenate(e) ** 2))

    assert world_rms_mm(joint) < world_rms_mm(outcomes)
    # the outcomes carry the joint camera, its std and covariance, and the joint residuals
    for j, o in enumerate(joint):
        assert o.camera is result.cameras[j]
        assert o.std["f_mm"] == pytest.approx(float(result.covariance.f_std_mm[j]))
        assert o.camera_cov.shape == (12, 12) and np.allclose(o.camera_cov, result.covariance.camera_cov[j])
        assert o.rms_px == pytest.approx(float(result.rms_px[j]))
    # with sigma left to the solver, its estimate (residuals over their degrees of freedom) finds
    # the injected noise: 0.83-1.00 of it over 8 draws of this site (seeds 21-28)
    _, est_run, _ = solve_joint(survey, outcomes, PipelineOptions())
    assert est_run.sigma_estimated and est_run.sigma_px == pytest.approx(SIGMA_PX, rel=0.25)


def test_joint_problem_keeps_the_grid_order_and_the_nominal_principal_point(site):
    net, survey, outcomes = site
    problem, used = build_problem(survey, outcomes)
    assert used == list(range(len(outcomes)))
    for j, ph in enumerate(problem.photos):
        np.testing.assert_allclose(ph.points_px, net.photos[j].points_px)
        np.testing.assert_allclose(grid_order_points(outcomes[j]), net.photos[j].points_px)
        assert ph.principal_point_prior_px == pytest.approx(((640 - 1) / 2, (480 - 1) / 2))
        assert ph.initial_camera is outcomes[j].camera


def test_failed_photos_stay_out_and_a_hopeless_network_keeps_the_per_camera_results(site):
    net, survey, outcomes = site
    failed = [
        dataclasses.replace(o, status="failed", error="grid not found") if j == 2 else o for j, o in enumerate(outcomes)
    ]
    joint, result, err = solve_joint(survey, failed, PipelineOptions(sigma_px=SIGMA_PX))
    assert err is None and len(result.photo_names) == len(outcomes) - 1
    assert joint[2] is failed[2] and joint[2].status == "failed"
    none = [dataclasses.replace(o, status="failed", error="x") for o in outcomes]
    same, result, err = solve_joint(survey, none, PipelineOptions())
    assert result is None and "no photo could be solved" in err and same == none


def test_one_start_per_camera_gives_the_same_joint_answer_and_a_rejected_joint_every_start(monkeypatch):
    """calibrate_survey solves cameras with given points from one Tsai start before a joint solve
    (its starting values): the joint answer is the one of every start, and when the joint answer
    is not used the per-camera answers come from every start."""
    from domino_grid.core import pipeline as pl
    from domino_grid.core.io.survey import parse_survey
    from domino_grid.core.sim.synthetic import simulated_site

    survey = parse_survey(simulated_site(8, seed=3, close_loop=True, sigma_px=0.15).survey_dict())
    quick = pl.calibrate_survey(survey)
    assert quick.result["summary"]["solver"] == "joint"
    assert all(len(o.tsai.start_labels) == 1 for o in quick.photos)  # one start each
    # every start for every camera, then the joint solve: the same answer
    full = [pl.calibrate_photo(c, survey) for c in survey.photos]
    assert all(len(o.tsai.start_labels) > 1 for o in full)
    from domino_grid.core.calib.joint import solve_joint

    outs, net, err = solve_joint(survey, full, pl.PipelineOptions())
    assert err is None
    for a, b in zip(quick.photos, outs):
        assert np.max(np.abs(np.subtract(a.camera.position_m, b.camera.position_m))) < 1e-7
        assert abs(a.camera.f_mm - b.camera.f_mm) < 1e-7
    # a joint answer that is not used: the per-camera answers are every start's
    monkeypatch.setattr("domino_grid.core.calib.joint.solve_joint", lambda s, o, opts, progress=None: (o, None, "no"))
    kept = pl.calibrate_survey(survey)
    assert kept.result["summary"]["solver"] == "per-camera"
    for a, b in zip(kept.photos, full):
        assert len(a.tsai.start_labels) > 1
        assert np.allclose(a.camera.position_m, b.camera.position_m, atol=1e-9)
