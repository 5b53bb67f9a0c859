"""core.calib.session: the photos of an editor's survey checked one by one, the survey written where the
run's outputs go and read back as `calibrate` reads it, photo files matched to camera names, re-run changes."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from domino_grid.core.calib.session import (
    assemble_survey,
    centre_std_mm,
    match_photos,
    photo_problem,
)
from domino_grid.core.errors import InputError
from domino_grid.core.io.survey import load_survey


def _cam(name, image, size=(64, 48)):
    return {
        "name": name,
        "image": str(image),
        "image_size_px": list(size),
        "pixel_size_mm": [0.0074, 0.0074],
        "grid": {"rows": 3, "cols": 3, "origin_m": [0, 0], "row_step_m": [0, 0.382], "col_step_m": [0.51, 0]},
    }


def test_assemble_survey_leaves_out_each_bad_photo_with_its_reason(tmp_path):
    photos = tmp_path / "photos"
    photos.mkdir()
    cv2.imwrite(str(photos / "good.png"), np.zeros((48, 64), np.uint8))
    cv2.imwrite(str(photos / "small.png"), np.zeros((24, 32), np.uint8))
    (photos / "bad.png").write_bytes(b"not an image")
    survey = {
        "format": "domino-survey/1",
        "cameras": [
            _cam("a", photos / "good.png"),
            _cam("b", photos / "missing.png"),
            _cam("c", photos / "bad.png"),
            _cam("d", photos / "small.png"),
        ],
        "predicted_world_error_mm": 2.5,  # top-level extras are kept
    }
    out = tmp_path / "out" / "survey.json"
    s, left = assemble_survey(survey, out)
    assert [c.name for c in s.photos] == ["a"]
    assert {x.name: x.kind for x in left} == {"b": "missing", "c": "unreadable", "d": "size"}
    assert "32x24 px but the camera is 64x48 px" in next(x.reason for x in left if x.name == "d")
    written = json.loads(out.read_text())
    assert written["cameras"][0]["image"] == "../photos/good.png"  # relative: the folder can move
    assert written["predicted_world_error_mm"] == 2.5
    again = load_survey(out)  # what `calibrate out/survey.json` reads
    assert again.photos[0].image_path == s.photos[0].image_path
    assert survey["cameras"][0]["image"] == str(photos / "good.png")  # the input dict is not changed
    with pytest.raises(InputError, match="no photo can be calibrated: b: photo not found"):
        assemble_survey(dict(survey, cameras=survey["cameras"][1:2]), tmp_path / "x.json")
    assert photo_problem(str(photos / "good.png"), (64, 48)) is None


def test_assemble_survey_leaves_out_a_grid_off_the_tiles_of_its_step(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((48, 64), np.uint8))
    on = _cam("on", tmp_path / "a.png")
    on["step"] = 0
    off = dict(on, name="off", grid=dict(on["grid"], origin_m=[5.0, 5.0]))
    tile = {"id": "t0", "kind": "dotted", "corner_m": [-0.255, -0.191], "yaw_deg": 0.0, "steps": [0]}
    tile2 = dict(tile, id="t1", corner_m=[0.765, -0.191])
    tile3 = dict(tile, id="t2", corner_m=[-0.255, 0.573])
    tile4 = dict(tile, id="t3", corner_m=[0.765, 0.573])
    survey = {"format": "domino-survey/1", "cameras": [on, off], "placements": [tile, tile2, tile3, tile4]}
    s, left = assemble_survey(survey, tmp_path / "s.json")
    assert [c.name for c in s.photos] == ["on"]
    assert [(x.name, x.kind) for x in left] == [("off", "grid")]
    assert left[0].reason.startswith(
        "dot (0, 0) of camera 'off' at world (5.000, 5.000) m lies on no placement of step 0"
    )


def test_match_photos_by_stem():
    m = match_photos(
        ["cam00", "cam01", "cam02", "cam03", "cam03.s04", "CamX"],
        ["cam00.PNG", "cam01.jpg", "cam01.png", "cam03.tiff", "cam03.s04.jpeg", "camx.tif", "notes.txt", "x.png"],
    )
    assert m.matched == {"cam00": "cam00.PNG", "cam03": "cam03.tiff", "cam03.s04": "cam03.s04.jpeg", "CamX": "camx.tif"}
    assert m.ambiguous == {"cam01": ["cam01.jpg", "cam01.png"]}
    assert m.unmatched == ("cam02",) and m.unused == ("x.png",)


def test_centre_std_is_the_length_of_the_axis_stds():
    assert abs(centre_std_mm({"std": {"position_m": [0.003, 0.004, 0.0]}}) - 5.0) < 1e-12  # as predicted
    assert centre_std_mm({"std": {}}) is None


def test_assemble_survey_into_a_staging_folder_keeps_paths_relative_to_the_final_folder(tmp_path):
    """Written into DIR/.domino-staging-x/ and moved into DIR later: the photo paths are relative to DIR
    (one level up from the staging folder), and the survey read back is the one DIR/survey.json gives."""
    photos = tmp_path / "photos"
    photos.mkdir()
    cv2.imwrite(str(photos / "good.png"), np.zeros((48, 64), np.uint8))
    survey = {"format": "domino-survey/1", "cameras": [_cam("a", photos / "good.png")]}
    final = tmp_path / "out" / "calibration"
    staging = final / ".domino-staging-x"
    staging.mkdir(parents=True)
    s, left = assemble_survey(survey, staging / "survey.json", final_folder=final)
    assert not left
    assert json.loads((staging / "survey.json").read_text())["cameras"][0]["image"] == "../../photos/good.png"
    assert s.path == str(final.resolve() / "survey.json")
    assert Path(s.photos[0].image_path).resolve() == (photos / "good.png").resolve()
    (staging / "survey.json").rename(final / "survey.json")  # the commit
    assert load_survey(final / "survey.json").photos[0].image_path == s.photos[0].image_path
