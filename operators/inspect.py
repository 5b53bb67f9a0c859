"""Inspect operators: import/export results, view through a camera, colour cameras by error."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..bridge import cameras as bridge_cameras
from ..bridge import result_scene
from ..core.errors import DominoError
from ..core.geometry.camera_model import TsaiCamera
from ..core.io import exports
from ..core.io.survey import load_result, write_json


def _stored_result() -> dict | None:
    txt = bpy.data.texts.get(result_scene.RESULT_TEXT)
    if txt is None:
        return None
    try:
        return json.loads(txt.as_string())
    except ValueError:
        return None


def import_result_into_scene(scene, result: dict) -> list:
    """Calibrated cameras for every ok camera of a result dict (returns the objects)."""
    objs = []
    for entry in result["cameras"]:
        if entry.get("status") != "ok":
            continue
        if "pixel_size_mm" not in entry:
            K = entry["K_px"]
            entry = dict(entry, pixel_size_mm=[entry["f_mm"] / K[0][0], entry["f_mm"] / K[1][1]])
        objs.append(result_scene.add_calibrated_camera(scene, entry["name"], TsaiCamera.from_dict(entry), entry))
    result_scene.store_result_text(result)
    return objs


class DOMINO_OT_import_result(bpy.types.Operator, ImportHelper):
    """Import calibrated cameras from a result JSON, an OpenCV YAML file or a COLMAP text folder's cameras.txt"""

    bl_idname = "domino.import_result"
    bl_label = "Import Calibration"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.json;*.yaml;*.yml;*.txt", options={"HIDDEN"})

    def execute(self, context):
        path = Path(bpy.path.abspath(self.filepath))
        try:
            if path.suffix.lower() == ".json":
                result = load_result(path)
            elif path.suffix.lower() in (".yaml", ".yml"):
                result = exports.imported_result(exports.import_opencv_yaml(path))
            else:
                result = exports.imported_result(exports.import_colmap_text(path.parent))
        except DominoError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        objs = import_result_into_scene(context.scene, result)
        self.report({"INFO"}, f"{path.name}: {len(objs)} calibrated cameras")
        return {"FINISHED"}


class DOMINO_OT_export_result(bpy.types.Operator, ExportHelper):
    """Export the scene's calibration as result JSON, OpenCV YAML or COLMAP text"""

    bl_idname = "domino.export_result"
    bl_label = "Export Calibration"

    filename_ext = ".json"
    kind: EnumProperty(
        name="Format",
        items=(
            ("JSON", "Result JSON", "domino-result/1"),
            ("OPENCV", "OpenCV YAML", "K, dist, R, t per camera"),
            ("COLMAP", "COLMAP text", "cameras.txt, images.txt next to the file"),
        ),
        default="JSON",
    )

    @classmethod
    def poll(cls, context):
        return result_scene.RESULT_TEXT in bpy.data.texts

    def execute(self, context):
        result = _stored_result()
        if result is None:
            self.report({"ERROR"}, "no calibration in this file: calibrate or import one first")
            return {"CANCELLED"}
        path = Path(bpy.path.abspath(self.filepath))
        try:
            if self.kind == "JSON":
                write_json(path, result)
            elif self.kind == "OPENCV":
                exports.export_opencv_yaml(result, path.with_suffix(".yaml"))
            else:
                exports.export_colmap_text(result, path.parent)
        except DominoError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"exported {self.kind} to {path.parent if self.kind == 'COLMAP' else path}")
        return {"FINISHED"}


class DOMINO_OT_view_through_camera(bpy.types.Operator):
    """Look through the active camera with its photo behind the scene (sets the render size to the camera's)"""

    bl_idname = "domino.view_through_camera"
    bl_label = "View Through Camera"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "CAMERA"

    def execute(self, context):
        obj = context.active_object
        scene = context.scene
        scene.camera = obj
        bridge_cameras.apply_render_settings(scene, obj)
        area = context.area if context.area is not None and context.area.type == "VIEW_3D" else None
        if area is not None:
            area.spaces.active.region_3d.view_perspective = "CAMERA"
        self.report({"INFO"}, f"viewing through {obj.name}")
        return {"FINISHED"}


class DOMINO_OT_update_visibility(bpy.types.Operator):
    """Show or hide planned and calibrated cameras as set in the Inspect panel, and colour calibrated ones by error"""

    bl_idname = "domino.update_visibility"
    bl_label = "Update Camera Display"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        p = context.scene.domino
        by_world = p.colour_by == "WORLD"

        def metric(o) -> float:
            return o.domino.calib_world_std_mm if by_world else o.domino.calib_rms_px

        worst = max(
            [metric(o) for o in context.scene.objects if o.type == "CAMERA" and o.domino.role == "CALIBRATED_CAMERA"]
            or [0.0]
        )
        if by_world and worst <= 0:
            self.report(
                {"WARNING"},
                "no predicted world error on these cameras (it comes with a joint solve): "
                "colouring by reprojection RMS",
            )
            by_world = False
            worst = max(
                [
                    metric(o)
                    for o in context.scene.objects
                    if o.type == "CAMERA" and o.domino.role == "CALIBRATED_CAMERA"
                ]
                or [0.0]
            )
        n = 0
        for o in context.scene.objects:
            if o.type != "CAMERA":
                continue
            if o.domino.role == "PLANNED_CAMERA":
                o.hide_set(not p.show_planned)
                o.hide_render = True
            elif o.domino.role == "CALIBRATED_CAMERA":
                o.hide_set(not p.show_calibrated)
                t = metric(o) / worst if worst > 0 else 0.0
                o.color = (min(1.0, 2 * t), min(1.0, 2 * (1 - t)), 0.1, 1.0)  # green = best, red = worst
                n += 1
        what = (
            f"predicted world error (green best, red {worst:.1f} mm)"
            if by_world
            else f"RMS (green best, red {worst:.2f} px)"
        )
        self.report({"INFO"}, f"{n} calibrated cameras coloured by {what}")
        return {"FINISHED"}


classes = (DOMINO_OT_import_result, DOMINO_OT_export_result, DOMINO_OT_view_through_camera, DOMINO_OT_update_visibility)
