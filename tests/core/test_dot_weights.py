"""Each dot weighed by its own localisation std (the grid finder's ``sigma_px`` of a doubtful dot,
the survey's ``points_sigma_px``) in Tsai, the joint solve, the outlier test and the sigma estimate."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from domino_grid.core.calib.network_solver import NetworkOptions, solve_network
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar
from domino_grid.core.calib.uncertainty import relative_dot_scale
from domino_grid.core.errors import InputError
from domino_grid.core.io.survey import parse_survey, survey_to_dict
from domino_grid.core.sim.scoring import world_errors_mm
from domino_grid.core.sim.synthetic import add_pixel_noise, random_oblique_view, simulated_site

SIGMA_PX = 0.1


# --------------------------------------------------------------------------- the relative scale
def test_relative_scale_is_one_at_the_photos_noise_and_the_ratio_above_it():
    assert relative_dot_scale(None) is None
    assert relative_dot_scale(np.full(16, 0.03)) is None  # every dot at the photo's noise: nothing changes
    s = np.full(9, 0.1)
    s[2], s[5], s[7] = 0.4, 0.05, np.nan  # doubtful, better than the photo (kept at 1), not seen
    scale = relative_dot_scale(s)
    assert scale is not None
    np.testing.assert_allclose(scale, [1, 1, 4, 1, 1, 1, 1, 1, 1])


# --------------------------------------------------------------------------- the joint solve
def _site(seed: int):
    net = simulated_site(6, seed=seed, sigma_px=SIGMA_PX, shape="corridor")
    return net, net.problem(net.true_cameras())


def _with_doubtful(prob, j: int, dots, offset_px: np.ndarray, sigma_dot_px: float | None):
    """Photo j's dots ``dots`` moved by ``offset_px`` (2,), stated at ``sigma_dot_px`` (None: no stds)."""
    ph = prob.photos[j]
    pts = np.array(ph.points_px, dtype=float)
    pts[list(dots)] += offset_px
    sig = None
    if sigma_dot_px is not None:
        sig = np.full(len(pts), SIGMA_PX)
        sig[list(dots)] = sigma_dot_px
    photos = list(prob.photos)
    photos[j] = dataclasses.replace(ph, points_px=pts, points_sigma_px=sig)
    return dataclasses.replace(prob, photos=tuple(photos))


def test_equal_stds_leave_the_joint_answer_bit_identical():
    _, prob = _site(3)
    a = solve_network(prob)
    photos = tuple(dataclasses.replace(p, points_sigma_px=np.full(len(p.points_px), 0.7)) for p in prob.photos)
    b = solve_network(dataclasses.replace(prob, photos=photos))
    assert a.sigma_px == b.sigma_px
    for ca, cb in zip(a.cameras, b.cameras):
        np.testing.assert_array_equal(ca.t_cam_world_m, cb.t_cam_world_m)
        assert ca.f_mm == cb.f_mm
    assert b.rms_weighted_px is not None
    np.testing.assert_array_equal(a.rms_px, b.rms_weighted_px)


def test_a_doubtful_dot_is_down_weighted_and_the_camera_follows_the_other_dots():
    """Four dots of one photo 0.35 px off in one direction (3.5 x the stated dot noise: kept at
    weight 1, under the outlier test's 5 sigma) and stated at 0.4 px, on otherwise exact dots: the
    offset is the only difference from the answer of the other dots (those four left out).
    Weighted (1/16), the floor that camera sees (its dots back-projected) moves less than half as
    far from that answer as with every dot alike, and the floor error against the truth is
    smaller. (The camera centre is no measure here: it slides along the f-Tz valley, std ~30 mm,
    by whatever constrains that valley, the doubtful dots included.)"""
    net = simulated_site(6, seed=5, sigma_px=SIGMA_PX, shape="corridor")
    j, dots, off = 2, (0, 1, 4, 5), np.array([0.25, 0.25])
    opts = NetworkOptions(sigma_px=SIGMA_PX)
    exact = net.problem(net.true_cameras(), exact=True)
    alike = solve_network(_with_doubtful(exact, j, dots, off, None), opts)
    weighted = solve_network(_with_doubtful(exact, j, dots, off, 0.4), opts)
    assert weighted.used[j][list(dots)].all()  # kept, down-weighted (within 5 of their own std)
    assert alike.used[j][list(dots)].all()  # kept at full weight too: it pulls the camera
    gone = _with_doubtful(exact, j, dots, np.array([np.nan, np.nan]), None)
    others = solve_network(gone, opts).cameras[j]
    floor = net.nominal_world_points(j)

    def rms(a, b):
        return float(np.sqrt(np.mean(world_errors_mm(a, b, floor) ** 2)))

    e_alike, e_weighted = rms(alike.cameras[j], others), rms(weighted.cameras[j], others)
    assert e_weighted < 0.5 * e_alike, (e_weighted, e_alike)
    truth = net.photos[j].camera_true
    assert rms(weighted.cameras[j], truth) < rms(alike.cameras[j], truth)
    # with the noise: the photo's residuals at each dot's own std are the clean photo's, not inflated
    noisy = net.problem(net.true_cameras())
    clean = solve_network(noisy)
    res = solve_network(_with_doubtful(noisy, j, dots, off, 0.4))
    assert res.used[j][list(dots)].all()
    assert res.rms_weighted_px[j] < 1.5 * clean.rms_px[j]
    assert res.rms_px[j] > res.rms_weighted_px[j]  # the px figure still shows the raw residuals


def test_the_outlier_test_judges_each_dot_against_its_own_std():
    """Two dots of a photo stated at 0.5 px (5 x the photo's noise): one 1.2 px off (2.4 of its own
    stds, 12 of the photo's) is kept; one 4 px off (8 of its own stds) is excluded, naming its std."""
    _, prob = _site(7)
    j = 3
    ph = prob.photos[j]
    pts = np.array(ph.points_px, dtype=float)
    pts[5] += (1.2, 0.0)
    pts[10] += (0.0, 4.0)
    sig = np.full(len(pts), SIGMA_PX)
    sig[[5, 10]] = 0.5
    photos = list(prob.photos)
    photos[j] = dataclasses.replace(ph, points_px=pts, points_sigma_px=sig)
    res = solve_network(dataclasses.replace(prob, photos=tuple(photos)))
    assert res.used[j][5] and not res.used[j][10]
    dots = [f for f in res.faults if f.kind == "dot"]
    assert [(f.photo, f.rc) for f in dots] == [(ph.name, (int(10 // ph.grid.cols), int(10 % ph.grid.cols)))]
    assert "of its own std" in dots[0].message
    # without the stds the kept one is an outlier too
    photos[j] = dataclasses.replace(ph, points_px=pts)
    alike = solve_network(dataclasses.replace(prob, photos=tuple(photos)))
    assert not alike.used[j][5] and not alike.used[j][10]


def test_doubtful_dots_within_their_std_do_not_inflate_the_estimated_sigma():
    """Three photos with two dots each 1 px off (stated at 1 px): the estimated sigma stays the
    injected noise (within 4 standard errors of the chi-square estimate, ~1/sqrt(2 dof)); with
    every dot alike those dots inflate it."""
    _, prob = _site(11)
    rng = np.random.default_rng(4)
    w, a = prob, prob
    for j in (0, 2, 4):
        dots = tuple(rng.choice(16, 2, replace=False))
        off = rng.normal(0, 1.0, 2)
        off = off / np.linalg.norm(off)
        w = _with_doubtful(w, j, dots, off, 1.0)
        a = _with_doubtful(a, j, dots, off, None)
    res = solve_network(w)
    sem = 1.0 / np.sqrt(2.0 * res.dof_effective)
    assert abs(res.sigma_px / SIGMA_PX - 1.0) < 4.0 * sem, (res.sigma_px, sem)
    alike = solve_network(a, NetworkOptions(detect_faults=False))
    assert alike.sigma_px > SIGMA_PX * (1.0 + 4.0 * sem)


# --------------------------------------------------------------------------- Tsai
def test_tsai_weighs_a_doubtful_dot_by_its_std():
    """One view, 6 dots 0.6 px off in one direction (stated at 1 px): the weighted camera is nearer
    the truth than the one with every dot alike; with equal stds the answer is bit-identical."""
    v = random_oblique_view(21, rows=6, cols=8)
    uv = add_pixel_noise(v.points_px, SIGMA_PX, 22)
    opts = TsaiOptions(focal_length_mm=6.0)
    kw = dict(image_size_wh=v.camera.image_size_wh, pixel_size_mm=v.camera.pixel_size_mm, options=opts)
    plain = calibrate_coplanar(v.points_world_m, uv, **kw)
    same = calibrate_coplanar(v.points_world_m, uv, points_sigma_px=np.full(len(uv), 0.3), **kw)
    assert plain.camera.f_mm == same.camera.f_mm and plain.sigma_px == same.sigma_px
    np.testing.assert_array_equal(plain.camera.t_cam_world_m, same.camera.t_cam_world_m)
    assert same.rms_weighted_px is None
    bad = np.array([0, 1, 2, 8, 9, 10])
    moved = uv.copy()
    moved[bad] += (0.6, 0.0)
    sig = np.full(len(uv), SIGMA_PX)
    sig[bad] = 1.0
    alike = calibrate_coplanar(v.points_world_m, moved, **kw)
    weighted = calibrate_coplanar(v.points_world_m, moved, points_sigma_px=sig, **kw)
    truth = v.camera.position_m
    e_alike = np.linalg.norm(alike.camera.position_m - truth)
    e_weighted = np.linalg.norm(weighted.camera.position_m - truth)
    e_clean = np.linalg.norm(plain.camera.position_m - truth)
    assert e_weighted < e_alike
    assert abs(e_weighted - e_clean) < 2.0 * np.linalg.norm(weighted.position_std_m)
    # its sigma is the photo's noise (within 4 standard errors), not the doubtful dots' pull
    dof = 2 * len(uv) - len(weighted.param_names)
    assert abs(weighted.sigma_px / SIGMA_PX - 1.0) < 4.0 / np.sqrt(2.0 * dof)
    assert alike.sigma_px > weighted.sigma_px
    assert weighted.rms_weighted_px is not None and weighted.rms_weighted_px < weighted.rms_px


# --------------------------------------------------------------------------- the survey field
def _survey(**cam) -> dict:
    pts = [[100.0 + 40 * c, 100.0 + 30 * r] for r in range(3) for c in range(3)]
    base = {
        "name": "cam0",
        "points_px": pts,
        "image_size_px": [640, 480],
        "pixel_size_mm": [0.0074, 0.0074],
        "grid": {"rows": 3, "cols": 3, "origin_m": [0, 0], "row_step_m": [0, 0.382], "col_step_m": [0.51, 0]},
    }
    base.update(cam)
    return {"format": "domino-survey/1", "cameras": [base]}


def test_points_sigma_px_is_read_and_written_back():
    sig = [0.05] * 8 + [None]
    s = parse_survey(_survey(points_sigma_px=sig), check_files=False)
    got = s.photos[0].points_sigma_px
    assert got is not None and got[0] == 0.05 and np.isnan(got[8])
    again = parse_survey(json.loads(json.dumps(survey_to_dict(s))), check_files=False)
    np.testing.assert_array_equal(again.photos[0].points_sigma_px, got)
    assert parse_survey(_survey(), check_files=False).photos[0].points_sigma_px is None


@pytest.mark.parametrize(
    "value, fragment",
    [
        ([0.05] * 8, "has 8 entries for 9 points_px"),
        ([0.05] * 8 + [-0.1], "is negative"),
        ([0.05] * 8 + ["0.1"], "must be a number of px"),
        ([0.05] * 8 + [True], "must be a number of px"),
        (0.05, "must be a list of 9 numbers"),
    ],
)
def test_points_sigma_px_errors_name_the_photo_and_the_field(value, fragment):
    with pytest.raises(InputError) as e:
        parse_survey(_survey(points_sigma_px=value), check_files=False)
    msg = str(e.value)
    assert fragment in msg and "'cam0'" in msg and "points_sigma_px" in msg, msg


def test_points_sigma_px_needs_points_px():
    d = _survey(points_sigma_px=[0.1] * 9)
    del d["cameras"][0]["points_px"]
    d["cameras"][0]["image"] = "cam0.png"
    with pytest.raises(InputError, match="needs 'points_px'"):
        parse_survey(d, check_files=False)


# --------------------------------------------------------------------------- re-admission
def test_dots_excluded_while_an_outlier_pulled_their_camera_are_taken_back():
    """Two dots of one photo ~3.5 px off (70 sigma): the round that excludes them also excludes
    three of their neighbours (5-8 sigma at the solution the outliers still pull); the solution
    without them predicts those within the threshold, so they are taken back and only the two
    outliers stay excluded (before: five)."""
    net = simulated_site(6, seed=3, sigma_px=0.05, shape="corridor")
    prob = net.problem(net.true_cameras())
    j = 2
    ph = prob.photos[j]
    pts = np.array(ph.points_px, dtype=float)
    pts[0] += (3.0, 2.0)
    pts[3] += (2.5, -2.0)
    photos = list(prob.photos)
    photos[j] = dataclasses.replace(ph, points_px=pts)
    p = dataclasses.replace(prob, photos=tuple(photos))
    before = solve_network(p, NetworkOptions(readmit_dots=False))
    after = solve_network(p)
    assert {f.rc for f in before.faults if f.kind == "dot"} > {(0, 0), (0, 3)}
    assert [f.rc for f in after.faults if f.kind == "dot"] == [(0, 0), (0, 3)]
    assert after.used[j].sum() == 14 and not after.used[j][[0, 3]].any()
    # the cameras: the taken-back dots are good ones, the answer is the one without the outliers only
    pts_clean = pts.copy()
    pts_clean[[0, 3]] = np.nan
    photos[j] = dataclasses.replace(ph, points_px=pts_clean)
    ref = solve_network(dataclasses.replace(prob, photos=tuple(photos)))
    np.testing.assert_allclose(after.cameras[j].position_m, ref.cameras[j].position_m, atol=1e-6)


# --------------------------------------------------------------------------- end to end, from photos
def _hide_three_dots(made: dict, photo: str, seed: int) -> None:
    """Partly hide 3 dots of ``photo`` in a ``write_photo_survey`` folder, as bench/dot_weights.py does for that seed."""
    from domino_grid.core.sim.demo import partly_hide_photo_dots

    partly_hide_photo_dots(made, photo, 3, np.random.default_rng([seed, 7]))


@pytest.fixture(scope="module")
def photo_survey(tmp_path_factory):
    from domino_grid.core.sim.demo import write_photo_survey

    return write_photo_survey(tmp_path_factory.mktemp("weights"), 4, seed=0)


def test_a_dot_stated_at_its_own_std_in_the_survey_is_kept_and_no_lens_pattern(photo_survey):
    """survey points_px (the true dots + 0.05 px noise) with one dot of cam01 moved 2 px and stated
    at 2 px in points_sigma_px: kept (2 px is 1 of its stds), down-weighted; no lens warning from it
    (the lens check reads each residual at its own std); the result states rms_weighted_px. Without
    points_sigma_px the same dot is excluded as off."""
    from domino_grid.core.io.survey import parse_survey
    from domino_grid.core.pipeline import calibrate_survey

    with open(photo_survey["survey_points"]) as f:
        d = json.load(f)
    cam = next(c for c in d["cameras"] if c["name"] == "cam01")
    k = 5
    cam["points_px"][k] = [cam["points_px"][k][0] + 1.2, cam["points_px"][k][1] + 1.6]
    plain = calibrate_survey(parse_survey(d, path=photo_survey["survey_points"]))
    cam["points_sigma_px"] = [0.05] * len(cam["points_px"])
    cam["points_sigma_px"][k] = 2.0
    run_ = calibrate_survey(parse_survey(d, path=photo_survey["survey_points"]))
    rc = (k // 4, k % 4)
    assert [(f.photo, f.rc) for f in plain.network.faults if f.kind == "dot"] == [("cam01", rc)]
    assert not [f for f in run_.network.faults if f.kind == "dot"]
    j = run_.network.photo_names.index("cam01")
    assert run_.network.used[j][k]
    o = next(o for o in run_.photos if o.name == "cam01")
    assert not [w for w in o.warnings if "systematic" in w], o.warnings
    c = next(c for c in run_.result["cameras"] if c["name"] == "cam01")
    assert c["rms_weighted_px"] < 0.1 < c["rms_px"]


def test_a_photo_with_partly_hidden_dots_is_calibrated_from_the_images(photo_survey):
    """The small rendered photo survey (core.sim.demo.write_photo_survey, seed 0), 3 dots of cam00
    partly hidden: the finder flags the 3 doubtful (1.5-2.5 px off; the one 1.5 px off, under the flag
    limit of 3 % of the spacing, as an isolated misfit). Every dot alike, their residuals inflate the photo's
    sigma until Tsai's frontal test refuses the view (bench/dot_weights.py, seed 0); weighted, cam00
    is calibrated, its doubtful dots kept at their own std, its floor within 3 of its stated std of
    the truth, and its result states the RMS at each dot's own std."""
    from domino_grid.core.io.survey import load_survey
    from domino_grid.core.pipeline import PipelineOptions, calibrate_survey

    made = photo_survey
    truth = made["truth"]
    _hide_three_dots(made, "cam00", seed=0)
    survey = load_survey(made["survey"])
    alike = calibrate_survey(survey, PipelineOptions(dot_weights=False))
    run_ = calibrate_survey(survey)
    assert next(o for o in alike.photos if o.name == "cam00").status == "failed"
    o = next(o for o in run_.photos if o.name == "cam00")
    assert o.status == "ok", o.error
    det = o.detection
    assert det is not None and det.doubtful.sum() == 3, np.flatnonzero(det.doubtful)
    net = run_.network
    j = net.photo_names.index("cam00")
    grid = o.survey_photo.grid
    lin = o.correspondences.grid_rc[:, 0] * grid.cols + o.correspondences.grid_rc[:, 1]
    doubtful_lin = lin[det.doubtful[o.correspondences.finder_idx]]
    assert net.used[j][doubtful_lin].all()
    e = world_errors_mm(o.camera, truth.cameras["cam00"], truth.dots_world_m["cam00"])
    cam = next(c for c in run_.result["cameras"] if c["name"] == "cam00")
    assert float(np.sqrt(np.mean(e**2))) < 3.0 * cam["world_std_mm"]
    assert cam["rms_weighted_px"] < cam["rms_px"]
    assert all("rms_weighted_px" not in c for c in run_.result["cameras"] if c["name"] != "cam00")


def test_bench_seed_6_three_hidden_dots_found_and_the_weak_view_solved_with_the_principal_point_held(tmp_path):
    """bench/dot_weights.py seed 6: three dots of cam01 partly hidden. The grid finder refused the
    photo ("dot 0,3 is 3.3 px off its neighbours", over the topology tolerance of 10 % of the
    spacing): a lone misfit of few, left out of its neighbours' fits while they fit, is now
    doubtful, and missing where the pipeline allows missing dots (2 here). Without those two dots
    the single view of a 6 x 4 grid is too weak to place the principal point (fitted, it left the
    image); the photo is solved with it held, saying so, calibrated like every other photo, its
    floor within 3 of its stated std."""
    from domino_grid.core.io.survey import load_survey
    from domino_grid.core.pipeline import calibrate_survey
    from domino_grid.core.sim.demo import write_photo_survey

    made = write_photo_survey(tmp_path, 4, seed=6)
    truth = made["truth"]
    _hide_three_dots(made, "cam01", seed=6)
    run_ = calibrate_survey(load_survey(made["survey"]))
    assert all(o.status == "ok" for o in run_.photos), [(o.name, o.error) for o in run_.photos]
    o = next(o for o in run_.photos if o.name == "cam01")
    assert o.detection.missing.sum() == 2 and o.detection.doubtful.sum() == 0
    assert any("lies outside the 640x480 image" in w and "held" in w for w in o.warnings), o.warnings
    e = world_errors_mm(o.camera, truth.cameras["cam01"], truth.dots_world_m["cam01"])
    cam = next(c for c in run_.result["cameras"] if c["name"] == "cam01")
    assert float(np.sqrt(np.mean(e**2))) < 3.0 * cam["world_std_mm"]
