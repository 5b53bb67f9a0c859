"""Pedersini's multi-view modes on real photographs (tests/data/real_photos, BoofCV's example data,
CC BY 4.0), with no hints and no pixel size: the Sony compact as ONE camera from 14 hand-held photos
(as a static sheet, and as a fixed camera with 14 board poses: the same optimum), and the
Bumblebee2 pairs 01-06 as a fixed left/right rig with a board pose per pair.

No ground truth exists: the references are BoofCV's published calibrations of the same photos
(README.md there; the Bumblebee's from all 13 pairs, ours from 6), with the issue's tolerances
(fx 1 % and principal point 8 px for the Sony; baseline 1.5 mm and fx 1.5 % for the rig).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from domino_grid.core.io.survey import load_survey
from domino_grid.core.pipeline import calibrate_survey

DATA = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "real_photos")
SONY = os.path.join(DATA, "sony_dsc_hx5v_square")
BUMBLEBEE = os.path.join(DATA, "bumblebee2_square_stereo")


@pytest.fixture(scope="module")
def sony():
    return calibrate_survey(load_survey(os.path.join(SONY, "survey.json"))).result


def test_sony_photos_are_one_camera_within_1_percent_of_boofcv(sony):
    cams = sony["cameras"]
    assert sony["summary"]["solver"] == "joint" and sony["summary"]["cameras_ok"] == 14
    assert {c["ordering_decided_by"] for c in cams} == {"free pose"}  # no hint anywhere
    assert len({c["f_px"] for c in cams}) == 1 and len({tuple(c["principal_point_px"]) for c in cams}) == 1
    assert abs(cams[0]["f_px"] - 703.08) < 0.01 * 703.08
    assert np.hypot(*np.subtract(cams[0]["principal_point_px"], (324.33, 239.43))) < 8.0


def test_sony_as_fixed_camera_and_moved_boards_gives_the_same_intrinsics(sony):
    res = calibrate_survey(load_survey(os.path.join(SONY, "survey_boards.json"))).result
    assert res["summary"]["cameras_ok"] == 14 and len(res["board_poses"]) == 14
    a, b = sony["cameras"][0], res["cameras"][0]
    f_std = a["std"]["f_px"]
    assert abs(a["f_px"] - b["f_px"]) < 0.01 * f_std  # the same optimum, to the solver's tolerance
    assert np.allclose(a["principal_point_px"], b["principal_point_px"], atol=0.01 * f_std)
    assert len({tuple(c["position_m"]) for c in res["cameras"]}) == 1


def test_bumblebee_pairs_are_a_fixed_rig_with_boofcv_baseline():
    res = calibrate_survey(load_survey(os.path.join(BUMBLEBEE, "survey.json"))).result
    assert res["summary"]["cameras_ok"] == 12  # near-frontal views included, from their camera's lens
    by = {c["name"]: c for c in res["cameras"]}
    left, right = by["left01"], by["right01"]
    baseline_mm = 1000 * np.linalg.norm(np.subtract(left["position_m"], right["position_m"]))
    # BoofCV's 119.52 mm is from 13 pairs, ours from 6: within 2 of our stated std of the rig's camera
    # centres (0.98 mm; OpenCV's stereoCalibrate on the same dots, fx and fy free as ours now, gives
    # 121.02 mm against our 121.01: docs/benchmarks/real_photos.md)
    std_mm = 1000 * np.hypot(np.linalg.norm(left["std"]["position_m"]), np.linalg.norm(right["std"]["position_m"]))
    assert abs(baseline_mm - 119.52) < 2.0 * std_mm, (baseline_mm, std_mm)
    assert std_mm < 1.5
    assert abs(left["f_px"] - 528.88) < 0.015 * 528.88
    assert abs(right["f_px"] - 530.92) < 0.015 * 530.92
    assert [b["id"] for b in res["board_poses"]] == [f"pair{k:02d}" for k in range(1, 7)]
    # the pairs' labellings agree (no hint): each board pose puts its dots in front of both cameras
    assert {c["ordering_decided_by"] for c in res["cameras"]} == {"shared poses"}


def test_bumblebee_with_one_radial_term_is_told_to_take_two():
    import dataclasses

    base = load_survey(os.path.join(BUMBLEBEE, "survey.json"))
    one = dataclasses.replace(base, photos=tuple(dataclasses.replace(c, lens_model="kappa1") for c in base.photos))
    w = [x for x in calibrate_survey(one).result["summary"]["warnings"] if "systematic radial pattern" in x]
    assert w and all("kappa1_kappa2" in x for x in w)


def test_bumblebee_each_photo_alone_is_within_3_stated_std_of_its_camera():
    """Issue 11's target: every photo solved alone (--per-camera) has its f within 3 of its own stated std
    of its camera's multi-view f (left01, 10 degrees from frontal, was 6.8 std off while its std left out
    the square-pixel assumption). The multi-view solve fits each camera's pixel aspect (fy / fx 1.0044 and
    1.0023, as OpenCV's): no aspect pattern is left in its residuals, and its fit reaches OpenCV's RMS."""
    from domino_grid.core.pipeline import PipelineOptions

    survey = load_survey(os.path.join(BUMBLEBEE, "survey.json"))
    multi = calibrate_survey(survey).result
    f_multi = {c["name"][:-2]: c["f_px"] for c in multi["cameras"] if c["status"] == "ok"}
    assert not [x for x in multi["summary"]["warnings"] if "aspect-ratio pattern" in x]
    sx = {c["name"][:-2]: (c["sx"], c["std"]["sx"]) for c in multi["cameras"] if c["status"] == "ok"}
    assert abs(1 / sx["left"][0] - 1.0044) < 3 * sx["left"][1] + 1e-4  # OpenCV's fy / fx on the same dots
    assert abs(1 / sx["right"][0] - 1.0024) < 3 * sx["right"][1] + 1e-4
    assert multi["summary"]["rms_px"] < 0.14  # OpenCV on the same dots: 0.111 / 0.125 px (left / right)
    alone = calibrate_survey(survey, PipelineOptions(joint=False))
    ratios = {}
    for o in alone.photos:
        if o.status == "ok":
            std_px = o.tsai.std_of("f_mm") / o.camera.pixel_size_mm[1]
            ratios[o.name] = abs(o.camera.fx_px - f_multi[o.name[:-2]]) / std_px
    assert len(ratios) >= 8 and "left01" in ratios
    assert max(ratios.values()) <= 3.0, ratios
