"""Calibration operators: find the grid in a camera's photo, calibrate selected cameras or a survey file."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..bridge import result_scene, scene_survey
from ..core.errors import DominoError
from ..core.io.survey import load_survey
from ..core.pipeline import PipelineOptions, calibrate_survey


def _progress(context):
    """(callback, end) mapping core progress to the window manager progress bar."""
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


def _calibrate(self, context, make_survey, options: PipelineOptions) -> set:
    """Run the pipeline on ``make_survey()`` with progress, then add the calibrated cameras."""
    cb, end = _progress(context)
    try:
        run_ = calibrate_survey(make_survey(), options, progress=cb)
    except DominoError as exc:
        self.report({"ERROR"}, str(exc))
        return {"CANCELLED"}
    finally:
        end()
    return _apply_run(self, context, run_)


def _apply_run(self, context, run_) -> set:
    from ..commands.calibrate import write_undistorted_photos

    result_scene.add_run_cameras(context.scene, run_, write_undistorted_photos(run_, _output_dir(context)))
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
        return _calibrate(
            self,
            context,
            lambda: scene_survey.survey_from_objects(_selected_cameras(context), context.scene),
            PipelineOptions(polarity=context.scene.domino.dot_polarity),
        )


class DOMINO_OT_calibrate_survey(bpy.types.Operator):
    """Calibrate every camera of the survey file (jointly with its tile placements) into this scene"""

    bl_idname = "domino.calibrate_survey"
    bl_label = "Calibrate Survey File"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return bool(context.scene.domino.survey_path)

    def execute(self, context):
        return _calibrate(
            self, context, lambda: load_survey(bpy.path.abspath(context.scene.domino.survey_path)), PipelineOptions()
        )


classes = (DOMINO_OT_calibrate_cameras, DOMINO_OT_calibrate_survey)
