"""Survey / result formats: the documented example loads, round trips, bad files get one message
naming the file and the field, and writes are atomic."""

import json
import os
import pathlib
import re

import numpy as np
import pytest

from domino_grid.core.errors import InputError
from domino_grid.core.io import survey as survey_io

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "file_format.md"


def _doc_example() -> dict:
    text = DOC.read_text()
    m = re.search(r"<!-- example:survey -->\s*```json\n(.*?)```", text, re.S)
    return json.loads(m.group(1))


def test_documented_example_loads(tmp_path):
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(_doc_example()))
    s = survey_io.load_survey(p)
    photo = s.photos[0]
    assert photo.grid.rows == 3 and photo.points_px.shape == (9, 2) and np.isnan(photo.points_px[7]).all()
    np.testing.assert_allclose(photo.grid.points_world_m()[4], [0.765, 0.573, 0.0])
    assert [p.id for p in s.placements] == ["t00", "t01", "t02"] and s.placements[0].surveyed


def test_round_trip(tmp_path):
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(_doc_example()))
    s = survey_io.load_survey(p)
    q = tmp_path / "again.json"
    survey_io.save_survey(q, s)
    s2 = survey_io.load_survey(q)
    assert survey_io.survey_to_dict(s2) == survey_io.survey_to_dict(s)


def _mutate(tmp_path, fn):
    d = _doc_example()
    fn(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError) as e:
        survey_io.load_survey(p)
    msg = str(e.value)
    assert str(p) in msg and "\n" not in msg
    return msg


@pytest.mark.parametrize(
    "mutation,field,hint",
    [
        (lambda d: d.update(format="domino-site/1"), "format", "domino-survey/1"),
        (lambda d: d["cameras"][0]["grid"].update(rows="three"), "cameras[0].grid.rows", "whole number"),
        (lambda d: d["cameras"][0].update(pixel_size_mm=[7.4, 7.4]), "cameras[0].pixel_size_mm", "millimetres"),
        (lambda d: d["cameras"][0].pop("image_size_px"), "cameras[0].image_size_px", "missing"),
        (lambda d: d["cameras"][0]["points_px"].pop(), "cameras[0].points_px", "one point per dot"),
        (lambda d: d["cameras"][0]["points_px"].__setitem__(2, [1.0]), "cameras[0].points_px[2]", "null"),
        (lambda d: d["cameras"][0].update(image="photos/missing.png"), "cameras[0]", "exactly one"),
        (lambda d: d["cameras"][0].update(step=7), "cameras[0].step", "no placement"),
        (lambda d: d["placements"][1].update(adjoins=["t99"]), "placements[1].adjoins", "t99"),
        (lambda d: d["placements"][2].update(id="t00"), "placements[2].id", "twice"),
        (lambda d: d["placements"][0].update(kind="round"), "placements[0].kind", "dotted"),
        (lambda d: d["cameras"][0]["grid"].update(col_step_m=[0.0, 0.764]), "cameras[0].grid.col_step_m", "parallel"),
        (lambda d: d["cameras"][0].update(leftmost_dot=[5, 0]), "cameras[0].leftmost_dot", "inside the grid"),
        (lambda d: d["target"].update(dot_size_m=0.5), "target.dot_size_m", "pitch"),
    ],
)
def test_bad_fields_named(tmp_path, mutation, field, hint):
    msg = _mutate(tmp_path, mutation)
    assert f"field '{field}'" in msg and hint in msg


def test_missing_image_file_named(tmp_path):
    d = _doc_example()
    cam = d["cameras"][0]
    del cam["points_px"]
    cam["image"] = "photos/cam00.png"
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"cameras\[0\]\.image.*photos/cam00.png.*relative to the survey"):
        survey_io.load_survey(p)
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "cam00.png").write_bytes(b"x")
    s = survey_io.load_survey(p)
    assert s.photos[0].image_path == str(tmp_path / "photos" / "cam00.png")


@pytest.mark.parametrize(
    "content,hint",
    [(None, "not found"), ("{", "invalid JSON at line 1"), ("[1, 2]", "JSON object"), (b"\xff\xfe\x00", "UTF-8")],
)
def test_unreadable_files(tmp_path, content, hint):
    p = tmp_path / "s.json"
    if isinstance(content, bytes):
        p.write_bytes(content)
    elif content is not None:
        p.write_text(content)
    with pytest.raises(InputError, match=hint):
        survey_io.load_survey(p)


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    p = tmp_path / "out.json"
    survey_io.write_json(p, {"a": 1})
    with pytest.raises(TypeError):
        survey_io.write_json(p, {"a": object()})
    assert json.loads(p.read_text()) == {"a": 1}
    assert [f for f in os.listdir(tmp_path)] == ["out.json"]  # no temp file left behind


def test_nan_written_as_null(tmp_path):
    p = survey_io.write_json(tmp_path / "x.json", {"v": [1.0, float("nan")], "a": np.array([np.inf])})
    assert json.loads(p.read_text()) == {"v": [1.0, None], "a": [None]}
