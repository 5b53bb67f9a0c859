"""The pixel aspect (Tsai's sx = fx / fy) fitted by the joint solve (the survey's ``fit_sx``,
docs/file_format.md): where a camera's photos see the target from two or more poses it is fitted by
default, and recovered within its stated std; held where asked (``fit_sx: false``); a survey
asking for it where one pose cannot tell it from a tilt is refused, naming the field.

Synthetic truth from core.sim.synthetic.rigs (hand-held photos of a sheet, a Sony-like lens with
its principal point fitted), sigma 0.1 px; seeds explicit.
"""

import dataclasses

import numpy as np
import pytest

from domino_grid.core.errors import InputError
from domino_grid.core.io.survey import parse_survey
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey
from domino_grid.core.sim.synthetic import SONY_LIKE, hand_held_views

TRUE_SX = 1 / 1.004  # fy / fx = 1.004, about the real cameras' (1.0024-1.0044, docs/benchmarks/real_photos.md)


def _survey(seed, sx, fit_sx=None, n_photos=10, boards=False):
    lens = dataclasses.replace(SONY_LIKE, sx=sx)
    truth = hand_held_views(seed, n_photos=n_photos, lens=lens, sigma_px=0.1, boards=boards)
    d = truth.survey_dict(lens_model="kappa1_kappa2", fit_principal_point=True)
    if fit_sx is not None:
        for c in d["cameras"]:
            c["fit_sx"] = fit_sx
    return d


def test_a_non_square_camera_is_fitted_by_default_within_its_stated_std():
    """Five seeds of 10 hand-held photos, fy / fx = 1.004: sx within 3 stated std of the truth on
    every seed (the std from the solve's own covariance), the same sx on every photo, the result's
    K_px and f_px agree with it, and no aspect warning is left."""
    z = []
    for seed in range(5):
        res = calibrate_survey(parse_survey(_survey(seed, TRUE_SX))).result
        cams = res["cameras"]
        assert res["summary"]["cameras_ok"] == 10
        assert len({c["sx"] for c in cams}) == 1
        c = cams[0]
        std = c["std"]["sx"]
        assert 0 < std < 0.002
        z.append((c["sx"] - TRUE_SX) / std)
        K = np.array(c["K_px"])
        assert K[0, 0] / K[1, 1] == pytest.approx(c["sx"], rel=1e-12)
        assert not [w for w in res["summary"]["warnings"] if "aspect-ratio pattern" in w]
    assert max(abs(v) for v in z) < 3.0, z


def test_square_pixels_are_fitted_as_square():
    res = calibrate_survey(parse_survey(_survey(11, 1.0))).result
    c = res["cameras"][0]
    assert abs(c["sx"] - 1.0) < 3 * c["std"]["sx"]


def test_held_sx_is_held_and_fits_worse():
    """fit_sx false: sx = 1 is held and the fit is worse (what the residuals then say:
    tests/core/test_lens_check.py)."""
    held = calibrate_survey(parse_survey(_survey(3, TRUE_SX, fit_sx=False))).result
    fitted = calibrate_survey(parse_survey(_survey(3, TRUE_SX))).result
    assert all(c["sx"] == 1.0 and "sx" not in c["std"] for c in held["cameras"])
    assert held["summary"]["rms_px"] > 1.2 * fitted["summary"]["rms_px"]


def test_a_fixed_camera_and_moved_boards_fit_the_same_sx():
    """The same images as a fixed camera and a board per photo: the same optimum."""
    a = calibrate_survey(parse_survey(_survey(5, TRUE_SX))).result["cameras"][0]
    b = calibrate_survey(parse_survey(_survey(5, TRUE_SX, boards=True))).result["cameras"][0]
    assert b["sx"] == pytest.approx(a["sx"], abs=0.01 * a["std"]["sx"])


@pytest.mark.parametrize(
    "edit, field, words",
    [
        # one photo of its camera
        (lambda d: d.update(cameras=d["cameras"][:1]), "cameras[0].fit_sx", "only photo of its camera"),
        # a fixed camera seeing one board pose
        (
            lambda d: [c.update(fixed_pose=True, board_pose="b1") for c in d["cameras"]],
            "cameras[0].fit_sx",
            "one pose",
        ),
        # one camera_id, fit_sx on one photo only
        (lambda d: d["cameras"][1].update(fit_sx=False), "cameras[1].fit_sx", "same camera_id"),
    ],
)
def test_fit_sx_where_it_cannot_be_told_is_refused_naming_the_field(edit, field, words):
    d = _survey(0, 1.0, fit_sx=True, n_photos=3)
    edit(d)
    with pytest.raises(InputError) as e:
        parse_survey(d)
    assert e.value.field == field and words in str(e.value), str(e.value)


def test_fit_sx_with_every_photo_solved_alone_is_held_and_said():
    """--per-camera (PipelineOptions(joint=False)): each photo alone holds sx = 1, and a photo whose
    survey asks for fit_sx says so in its warnings."""
    res = calibrate_survey(parse_survey(_survey(2, TRUE_SX, fit_sx=True, n_photos=3)), PipelineOptions(joint=False))
    assert res.result["summary"]["solver"] == "per-camera"
    for c in res.result["cameras"]:
        assert c["status"] == "ok" and c["sx"] == 1.0
        assert any("fit_sx is true" in w and "sx = 1 is held" in w for w in c["warnings"]), c.get("warnings")
