"""The systematic radial residual check (core.calib.lens_check): silent on noise (false alarms
at the test's own rate), a pattern the lens model cannot follow is named with the richer model.

Synthetic truth from core.sim.synthetic.rigs (a Bumblebee-like lens, kappa2 != 0, close views so
the dots reach 80 % of the half-diagonal); sigma 0.1 px.
"""

import numpy as np

from domino_grid.core.calib.lens_check import radial_pattern
from domino_grid.core.io.survey import parse_survey
from domino_grid.core.pipeline import calibrate_survey
from domino_grid.core.sim.synthetic import BUMBLEBEE_LIKE, hand_held_views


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
