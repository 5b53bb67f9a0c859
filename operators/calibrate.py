"""Calibration operators: find the grid in a camera's photo, calibrate selected cameras or a survey file."""
from __future__ import annotations

from pathlib import Path

import bpy

from ..bridge import result_scene, scene_survey
from ..core.errors import DominoError
from ..core.pipeline import PipelineOptions, calibrate_survey
from ..core.survey_io import load_survey


def _progress(context, total_hint: int = 100):
    wm = context.window_manager
    state = {"begun": False}

    def cb(done: int, total: int, message: str) -> None:
        if not state["begun"]:
            wm.progress_begin(0, max(total, 1))
            state["begun"] = True
        wm.progress_update(done)

    def end() -> None:
        if state["begun"]:
            wm.progress_end()

    return cb, end


def _selected_cameras(context):
    return [o for o in context.selected_objects if o.type == "CAMERA"]


def _output_dir(context) -> Path:
    return Path(bpy.path.abspath(context.scene.domino.output_dir or "//domino_out/"))


def _summary_line(entry: dict) -> str:
    if entry["status"] != "ok":
        return f"{entry['name']}: failed: {entry['error']}"
    std_mm = max(entry["std"]["position_m"]) * 1000.0
    return f"{entry['name']}: {entry['rms_px']:.2f} px RMS, centre +/- {std_mm:.0f} mm"


def _apply_run(self, context, run_) -> set:
    from ..commands.calibrate import write_undistorted_photos

    out = _output_dir(context)
    photos = write_undistorted_photos(run_, out)
    entries = {c["name"]: c for c in run_.result["cameras"]}
    for o in run_.cameras:
        if o.status == "ok":
            result_scene.add_calibrated_camera(context.scene, o.name, o.camera, entries[o.name],
                                               photo_path=str(photos[o.name]) if o.name in photos else None)
    result_scene.store_result_text(run_.result)
    lines = [_summary_line(c) for c in run_.result["cameras"]]
    for line in lines[:-1]:
        self.report({"INFO"}, line)
    s = run_.result["summary"]
    level = {"WARNING"} if s["cameras_failed"] else {"INFO"}
    self.report(level, f"{s['cameras_ok']}/{s['cameras_ok'] + s['cameras_failed']} calibrated; " + lines[-1])
    return {"FINISHED"}


class DOMINO_OT_calibrate_cameras(bpy.types.Operator):
    """Find the grid in each selected camera's photo and calibrate it (creates or updates a calibrated camera)"""

    bl_idname = "domino.calibrate_cameras"
    bl_label = "Calibrate Selected Cameras"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return any(o.type == "CAMERA" for o in context.selected_objects)

    def execute(self, context):
        cb, end = _progress(context)
        try:
            survey = scene_survey.survey_from_objects(_selected_cameras(context), context.scene)
            run_ = calibrate_survey(survey, PipelineOptions(polarity=context.scene.domino.dot_polarity),
                                    progress=cb)
        except DominoError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            end()
        return _apply_run(self, context, run_)


class DOMINO_OT_calibrate_survey(bpy.types.Operator):
    """Calibrate every camera of the survey file (jointly with its tile placements) into this scene"""

    bl_idname = "domino.calibrate_survey"
    bl_label = "Calibrate Survey File"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return bool(context.scene.domino.survey_path)

    def execute(self, context):
        cb, end = _progress(context)
        try:
            survey = load_survey(bpy.path.abspath(context.scene.domino.survey_path))
            run_ = calibrate_survey(survey, PipelineOptions(), progress=cb)
        except DominoError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            end()
        return _apply_run(self, context, run_)


classes = (DOMINO_OT_calibrate_cameras, DOMINO_OT_calibrate_survey)
