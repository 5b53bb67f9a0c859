"""The systematic residual checks (core.calib.lens_check): radial, aspect ratio, decentering. Silent
on noise (false alarms at most at the test's own rate), a pattern the lens model cannot follow is
named (with the richer model where there is one).

Synthetic truth from core.sim.synthetic.rigs (a Bumblebee-like lens, kappa2 != 0, close views so
the dots reach 80 % of the half-diagonal); sigma 0.1 px.
"""

import dataclasses

import numpy as np

from domino_grid.core.calib.lens_check import field_patterns, radial_pattern
from domino_grid.core.calib.tsai import calibrate_coplanar
from domino_grid.core.io.survey import parse_survey
from domino_grid.core.pipeline import calibrate_survey
from domino_grid.core.sim.synthetic import (
    BUMBLEBEE_LIKE,
    SONY_LIKE,
    add_pixel_noise,
    hand_held_views,
    random_oblique_view,
)


def test_pure_noise_is_not_a_pattern_and_a_radial_profile_is():
    rng = np.random.default_rng(0)
    alarms = 0
    for _ in range(200):
        uv = rng.uniform([0, 0], [640, 480], (120, 2))
        e = rng.normal(0.0, 0.1, (120, 2))
        alarms += radial_pattern((320, 240), (640, 480), uv, e, 0.1).systematic
    assert alarms <= 2  # the test's false-alarm rate is 1e-4 per call
    d = uv - (320, 240)
    r = np.linalg.norm(d, axis=1) / 400.0
    prof = 1.0 * (r**4 - 0.5 * r**2)  # what one radial term leaves of a second one
    pat = radial_pattern((320, 240), (640, 480), uv, e + (d / np.linalg.norm(d, axis=1)[:, None]) * prof[:, None], 0.1)
    assert pat.systematic


def test_one_radial_term_on_a_two_term_lens_is_named_and_two_terms_are_not():
    truth = hand_held_views(3, n_photos=10, lens=BUMBLEBEE_LIKE, sigma_px=0.1, margin_px=5, distance_m=(0.2, 0.35))
    one = calibrate_survey(parse_survey(truth.survey_dict(lens_model="kappa1"))).result
    w = [x for x in one["summary"]["warnings"] if "systematic radial pattern" in x]
    assert len(w) == 1 and w[0].startswith("frame01: camera 'cam'") and "kappa1_kappa2" in w[0]
    assert "frame08" in w[0]
    two = calibrate_survey(parse_survey(truth.survey_dict(lens_model="kappa1_kappa2"))).result
    assert not [x for x in two["summary"]["warnings"] if "radial pattern" in x]


# ------------------------------------------------------------------------------------ beyond radial
def _field(d, R, kind):
    x, y = d[:, 0] / R, d[:, 1] / R
    r2 = x * x + y * y
    if kind == "aspect":
        return np.column_stack([x, -y])
    if kind == "p1":
        return np.column_stack([2 * x * y, r2 + 2 * y * y])
    return np.column_stack([r2 + 2 * x * x, 2 * x * y])


def test_aspect_and_decentering_are_silent_on_noise_and_each_names_its_own_pattern():
    rng = np.random.default_rng(5)
    alarms = {"aspect": 0, "decentering": 0}
    for _ in range(300):
        uv = rng.uniform([0, 0], [640, 480], (48, 2))
        e = rng.normal(0.0, 0.1, (48, 2))
        for k, p in field_patterns((320, 240), (640, 480), uv, e, 0.1).items():
            alarms[k] += p.systematic
    assert alarms["aspect"] <= 2 and alarms["decentering"] <= 2  # 1e-4 per call: 0.03 expected
    uv = rng.uniform([0, 0], [640, 480], (120, 2))
    e = rng.normal(0.0, 0.1, (120, 2))
    d = uv - (320, 240)
    for inject, named in (("aspect", "aspect"), ("p1", "decentering"), ("p2", "decentering")):
        pats = field_patterns((320, 240), (640, 480), uv, e + 0.4 * _field(d, 400.0, inject), 0.1)
        assert pats[named].systematic, inject
        assert not pats["aspect" if named == "decentering" else "decentering"].systematic, inject
    # fy / fx = 1.004: sx = 1 / 1.004, the residual (d / 2)(x, -y) with d = sx - 1
    a = 0.5 * (1 / 1.004 - 1) * 400.0
    pat = field_patterns((320, 240), (640, 480), uv, e + a * _field(d, 400.0, "aspect"), 0.1)["aspect"]
    ratio, std = pat.aspect
    assert abs(ratio - 1.004) < 4 * std and std < 5e-4
    # a radial profile is the radial test's, not these
    r = np.linalg.norm(d, axis=1) / 400.0
    prof = 1.0 * (r**4 - 0.5 * r**2)
    pats = field_patterns((320, 240), (640, 480), uv, e + d / np.linalg.norm(d, axis=1)[:, None] * prof[:, None], 0.1)
    assert not any(p.systematic for p in pats.values())


def test_fitted_kappa1_photos_raise_no_aspect_or_decentering_alarm():
    """Residuals of real fits (one photo, 4 x 3 dots to 6 x 8, kappa1-only lens, the right model), at the
    fit's own sigma estimate: no alarm over 60 seeded photos (the fit absorbs noise: fewer than nominal)."""
    alarms = 0
    for seed in range(60):
        rng = np.random.default_rng(1000 + seed)
        rows, cols = ((3, 4), (6, 8))[seed % 2]
        v = random_oblique_view(rng, rows=rows, cols=cols, kappa1_range_per_mm2=(0.0, 0.01))
        uv = add_pixel_noise(v.points_px, 0.1, rng)
        res = calibrate_coplanar(v.points_world_m, uv, image_size_wh=(640, 480), pixel_size_mm=(0.0074, 0.0074))
        pats = field_patterns(res.camera.principal_point_px, (640, 480), uv, res.residuals_px, res.sigma_px)
        alarms += any(p.systematic for p in pats.values())
    assert alarms == 0


def test_non_square_pixels_are_named_on_the_camera_and_square_ones_are_not():
    """14 hand-held photos of a camera with fy / fx = 1.004, sx held (``fit_sx: false``; fitted by
    default, tests/core/test_fit_sx.py): the pooled residuals of the joint solve show the aspect
    pattern (named on the camera, with the aspect); the same views with square pixels raise nothing."""
    for sx, expect in ((1 / 1.004, True), (1.0, False)):
        # the principal point at the nominal one (held): one held elsewhere leaves a decentering-like field
        lens = dataclasses.replace(SONY_LIKE, kappa2_per_mm4=0.0, principal_point_px=(319.5, 239.5), sx=sx)
        truth = hand_held_views(7, n_photos=14, lens=lens, sigma_px=0.1)
        d = truth.survey_dict(lens_model="kappa1")
        for c in d["cameras"]:
            c["fit_sx"] = False
        res = calibrate_survey(parse_survey(d)).result
        w = [x for x in res["summary"]["warnings"] if "pattern" in x]
        if expect:
            assert len(w) == 1 and "camera 'cam'" in w[0] and "aspect-ratio pattern" in w[0], w
            assert "fy / fx = 1.00" in w[0] and "fit_sx" in w[0] and "resample" in w[0]
        else:
            assert not w, w


def test_a_decentred_lens_is_named_with_what_to_do():
    """14 hand-held photos through a lens with Brown decentering (p1, p2 = 1.0, -0.6 px at the
    half-diagonal, rendered by core.sim.synthetic's Lens): with the principal point fitted the camera
    is named as decentred (no tangential model here); with it held, the held point is suspected first.
    (A fitted principal point absorbs most of such a field: it moves 8 px here, and half this
    amplitude goes unnamed.)"""
    lens = dataclasses.replace(
        SONY_LIKE, kappa2_per_mm4=0.0, principal_point_px=(319.5, 239.5), decentering_px=(1.0, -0.6)
    )
    truth = hand_held_views(7, n_photos=14, lens=lens, sigma_px=0.1)
    for fit_pp, say in ((True, "no lens model here has tangential terms"), (False, "set fit_principal_point")):
        res = calibrate_survey(parse_survey(truth.survey_dict(lens_model="kappa1", fit_principal_point=fit_pp))).result
        w = [x for x in res["summary"]["warnings"] if "decentering pattern" in x]
        assert w and w[0].startswith("frame01: camera 'cam'") and say in w[0], res["summary"]["warnings"]
        assert not [x for x in res["summary"]["warnings"] if "aspect-ratio pattern" in x]
