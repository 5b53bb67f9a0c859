"""Old code names keep old scripts working (docs/conventions.md, "Names in code"): a survey's photo
list was ``Survey.cameras``, the pipeline's per-photo outcomes ``PipelineRun.cameras`` of
``CameraOutcome``, a prediction's ``Prediction.cameras`` of ``CameraPrediction``, a plan's photos
``PlannedCamera``. The old names are read-only aliases that give the very same objects."""

import dataclasses
import json
import pathlib
import re

import pytest

from domino_grid.core import pipeline
from domino_grid.core.io import survey as survey_io

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "file_format.md"


def _survey(tmp_path) -> survey_io.Survey:
    m = re.search(r"<!-- example:survey -->\s*```json\n(.*?)```", DOC.read_text(), re.S)
    data = json.loads(m.group(1))
    second = dict(data["cameras"][0], name="cam01")
    data["cameras"].append(second)
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(data))
    return survey_io.load_survey(p)


def test_survey_cameras_is_photos(tmp_path):
    s = _survey(tmp_path)
    assert [p.name for p in s.photos] == ["cam00", "cam01"]
    assert s.cameras is s.photos
    assert s.camera("cam01") is s.photo("cam01") is s.photos[1]
    with pytest.raises(KeyError):
        s.photo("nope")
    with pytest.raises(AttributeError):  # read-only
        s.cameras = ()
    assert "cameras" not in {f.name for f in dataclasses.fields(s)}  # one field, one name


def test_pipeline_run_cameras_is_photos(tmp_path):
    s = _survey(tmp_path)
    run = pipeline.calibrate_survey(s, pipeline.PipelineOptions(joint=False))
    assert len(run.photos) == len(s.photos) and all(isinstance(o, pipeline.PhotoOutcome) for o in run.photos)
    assert [o.survey_photo for o in run.photos] == list(s.photos)
    assert run.cameras is run.photos
    with pytest.raises(AttributeError):  # read-only
        run.cameras = ()


def test_old_outcome_names_are_the_new_ones(tmp_path):
    assert pipeline.CameraOutcome is pipeline.PhotoOutcome
    assert pipeline.calibrate_camera is pipeline.calibrate_photo
    s = _survey(tmp_path)
    o = pipeline.calibrate_photo(s.photos[0], s)
    assert isinstance(o, pipeline.CameraOutcome) and o.survey_photo is s.photos[0]


def test_prediction_cameras_is_photos(tmp_path):
    from domino_grid.core.plan import leapfrog, prediction

    assert prediction.CameraPrediction is prediction.PhotoPrediction
    assert leapfrog.PlannedCamera is leapfrog.PlannedPhoto
    pred = prediction.Prediction(0.1, ())
    assert pred.cameras is pred.photos
    with pytest.raises(AttributeError):  # read-only
        pred.cameras = ()
    assert "cameras" not in {f.name for f in dataclasses.fields(pred)}
