"""Pedersini's multi-view modes through the survey and the pipeline (calibrate): one camera and
many photos is ONE camera with or without placements (MVSC), fixed cameras and hand-held boards
(MVMC), the unknown pixel size, the result's f_px / kappa2_per_mm4 / board_poses, and the bad
combinations that exit 2 naming the field.

Synthetic truth from core.sim.synthetic.rigs; tolerances from the solver's own stated std
(4 std) against the truth, or float precision where two descriptions of the same images must agree.
"""

import copy
import json

import numpy as np
import pytest

from domino_grid import cli
from domino_grid.core.errors import InputError
from domino_grid.core.io.survey import NOMINAL_PIXEL_SIZE_MM, parse_survey
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey
from domino_grid.core.sim.synthetic import BUMBLEBEE_LIKE, SONY_LIKE, hand_held_views, stereo_rig_views


def _run(d, **opts):
    return calibrate_survey(parse_survey(d), PipelineOptions(**opts))


def test_one_camera_many_photos_without_placements_is_one_camera_in_pixel_units():
    truth = hand_held_views(2, n_photos=10, lens=SONY_LIKE, sigma_px=0.1)
    d = truth.survey_dict(pixel_size=False, lens_model="kappa1_kappa2")
    for c in d["cameras"]:
        c["fit_principal_point"] = True
    run = _run(d)
    res = run.result
    assert res["summary"]["solver"] == "joint" and res["summary"]["cameras_ok"] == 10
    cams = res["cameras"]
    assert len({c["f_px"] for c in cams}) == 1 and len({tuple(c["principal_point_px"]) for c in cams}) == 1
    assert cams[0]["pixel_size_mm"] == list(NOMINAL_PIXEL_SIZE_MM)
    assert "kappa2_per_mm4" in cams[0] and "kappa2_per_mm4" in cams[0]["std"]
    f_std_px = cams[0]["std"]["f_px"]
    assert 0 < f_std_px < 0.02 * SONY_LIKE.f_px
    assert abs(cams[0]["f_px"] - SONY_LIKE.f_px) < 4 * f_std_px
    pp_std = np.asarray(cams[0]["std"]["principal_point_px"])
    pp_true = np.asarray(SONY_LIKE.principal_point_px)
    assert np.all(np.abs(np.asarray(cams[0]["principal_point_px"]) - pp_true) < 4 * pp_std)
    # --per-camera: every photo alone, its own f
    alone = _run(d, joint=False).result
    assert alone["summary"]["solver"] == "per-camera"
    assert len({round(c["f_px"], 6) for c in alone["cameras"]}) == 10


def test_stereo_rig_and_moved_board_give_baseline_and_board_poses():
    truth = stereo_rig_views(5, n_poses=6, lenses=(BUMBLEBEE_LIKE, BUMBLEBEE_LIKE), sigma_px=0.1)
    run = _run(truth.survey_dict())
    res = run.result
    assert res["summary"]["cameras_ok"] == 12 and res["summary"]["solver"] == "joint"
    by = {c["name"]: c for c in res["cameras"]}
    left = [c for n, c in by.items() if n.startswith("left")]
    right = [c for n, c in by.items() if n.startswith("right")]
    for grp in (left, right):  # one camera, one pose
        assert len({c["f_mm"] for c in grp}) == 1
        assert len({tuple(c["position_m"]) for c in grp}) == 1
    bl = np.linalg.norm(np.subtract(left[0]["position_m"], right[0]["position_m"]))
    bl_true = np.linalg.norm(truth.photos[0].camera_true.position_m - truth.photos[6].camera_true.position_m)
    std = np.hypot(np.linalg.norm(left[0]["std"]["position_m"]), np.linalg.norm(right[0]["std"]["position_m"]))
    assert abs(bl - bl_true) < 4 * std and std < 0.005
    boards = res["board_poses"]
    assert [b["id"] for b in boards] == [f"pair{k:02d}" for k in range(1, 7)]
    assert boards[0]["gauge"] and not any(b["gauge"] for b in boards[1:])
    for b in boards[1:]:
        _, t = truth.board_poses[b["id"]]
        assert np.all(np.abs(np.subtract(b["t_world_board_m"], t)) < 4 * np.asarray(b["std"]["t_world_board_m"]))
    assert by["left01"]["board_pose"] == "pair01"


def test_static_sheet_and_moved_board_surveys_give_the_same_intrinsics():
    sheet = hand_held_views(4, n_photos=8, sigma_px=0.1)
    boards = hand_held_views(4, n_photos=8, sigma_px=0.1, boards=True)
    a = _run(sheet.survey_dict()).result["cameras"][0]
    b = _run(boards.survey_dict()).result["cameras"][0]
    assert abs(a["f_mm"] - b["f_mm"]) < 1e-5 * a["f_mm"]
    assert abs(a["kappa1_per_mm2"] - b["kappa1_per_mm2"]) < 1e-4 * abs(a["kappa1_per_mm2"])


def _base():
    return hand_held_views(7, n_photos=3).survey_dict()


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d["cameras"][0].update(board_pose="b1", step=0), "cameras[0].board_pose"),
        (
            lambda d: (d["cameras"][0].pop("camera_id"), d["cameras"][0].update(fixed_pose=True)),
            "cameras[0].fixed_pose",
        ),
        (lambda d: d["cameras"][1].update(image_size_px=[800, 600]), "cameras[1].image_size_px"),
        (lambda d: d["cameras"][2].update(fixed_pose=True), "cameras[2].fixed_pose"),
        (lambda d: d["cameras"][1].update(lens_model="kappa1_kappa2"), "cameras[1].lens_model"),
        (lambda d: d["cameras"][1].pop("pixel_size_mm"), "cameras[1].pixel_size_mm"),
        (lambda d: d["cameras"][0].update(lens_model="brown"), "cameras[0].lens_model"),
        (
            lambda d: [(c.pop("pixel_size_mm"), c.update(focal_length_mm=4.0)) for c in d["cameras"]],
            "cameras[0].focal_length_mm",
        ),
    ],
)
def test_bad_combinations_exit_2_naming_the_field(tmp_path, capsys, edit, field):
    d = copy.deepcopy(_base())
    edit(d)
    with pytest.raises(InputError) as e:
        parse_survey(d)
    assert field in str(e.value)
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(d))
    assert cli.main(["calibrate", str(p), "--out", str(tmp_path / "o"), "--no-blend", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err
    assert not (tmp_path / "o" / "result.json").exists()


def test_survey_round_trip_keeps_the_multiview_fields():
    from domino_grid.core.io.survey import survey_to_dict

    d = stereo_rig_views(3, n_poses=2).survey_dict(pixel_size=False, lens_model="kappa1_kappa2")
    back = survey_to_dict(parse_survey(d))
    c = back["cameras"][0]
    assert c["board_pose"] == "pair01" and c["fixed_pose"] and c["lens_model"] == "kappa1_kappa2"
    assert "pixel_size_mm" not in c
