"""Inspect operators: import/export results, view through a camera, colour cameras by error."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..bridge import cameras as bridge_cameras
from ..bridge import result_scene, scene_site
from ..core.errors import DominoError
from ..core.io import exports
from ..core.io.survey import load_result, write_json
from ._support import fail

#: File name ending of each export kind (COLMAP writes cameras.txt and images.txt into the folder).
_EXPORT_EXT = {"JSON": ".json", "OPENCV": ".yaml", "COLMAP": ".txt"}


def import_result_into_scene(scene, result: dict, source: str = "the file") -> list:
    """Calibrated cameras for every ok camera of a result dict (returns the objects)."""
    objs, _notes = result_scene.import_result(scene, result, source)
    return objs


class DOMINO_OT_import_result(bpy.types.Operator, ImportHelper):
    """Import calibrated cameras from a result JSON, an OpenCV YAML file or a COLMAP text folder's cameras.txt
    (updates the calibrated cameras of the same names this add-on made; never a camera of yours)"""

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
            return fail(self, exc)
        objs, notes = result_scene.import_result(context.scene, result, path.name)
        boards = []
        if result.get("board_poses"):  # hand-held boards: sized by the survey solved beside it, if any
            grids = result_scene.board_grids_of_survey(path.parent / "survey.json")
            boards = result_scene.add_board_objects(context.scene, result["board_poses"], grids)
        for n in notes:
            self.report({"INFO"}, n)
        more = f", {len(boards)} hand-held board poses" if boards else ""
        self.report({"INFO"}, f"{path.name}: {len(objs)} calibrated cameras{more}")
        return {"FINISHED"}


class DOMINO_OT_export_result(bpy.types.Operator, ExportHelper):
    """Export the scene's calibration as result JSON, OpenCV YAML or COLMAP text"""

    bl_idname = "domino.export_result"
    bl_label = "Export Calibration"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json;*.yaml;*.txt", options={"HIDDEN"})
    kind: EnumProperty(
        name="Format",
        items=(
            ("JSON", "Result JSON", "domino-result/1"),
            ("OPENCV", "OpenCV YAML", "K, dist, R, t per camera"),
            ("COLMAP", "COLMAP Text", "cameras.txt and images.txt in the chosen file's folder"),
        ),
        default="JSON",
        description="File format to write",
    )

    @classmethod
    def poll(cls, context):
        return result_scene.RESULT_TEXT in bpy.data.texts

    def check(self, context):
        """The file name follows the chosen format (ExportHelper's hook)."""
        ext = _EXPORT_EXT[self.kind]
        self.filename_ext = ext
        if self.filepath and Path(self.filepath).suffix.lower() != ext:
            self.filepath = str(Path(self.filepath).with_suffix(ext))
            return True
        return False

    def execute(self, context):
        result = result_scene.stored_result()
        if result is None:
            self.report({"ERROR"}, "no calibration in this file: calibrate or import one first")
            return {"CANCELLED"}
        path = Path(bpy.path.abspath(self.filepath))
        try:
            if self.kind == "JSON":
                written = write_json(path.with_suffix(".json"), result)
            elif self.kind == "OPENCV":
                written = exports.export_opencv_yaml(result, path.with_suffix(".yaml"))
            else:
                exports.export_colmap_text(result, path.parent)
                written = path.parent / "cameras.txt"
        except (DominoError, OSError) as exc:
            return fail(self, exc)
        what = f"{written.parent} (cameras.txt, images.txt)" if self.kind == "COLMAP" else str(written)
        self.report({"INFO"}, f"exported {self.kind} to {what}")
        return {"FINISHED"}


class DOMINO_OT_view_through_camera(bpy.types.Operator):
    """Look through the active camera with its photo behind the scene (sets the scene camera and render size
    to the camera's; Undo restores them)"""

    bl_idname = "domino.view_through_camera"
    bl_label = "View Through Camera"
    bl_options = {"REGISTER", "UNDO"}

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
        calibrated = result_scene.calibrated_cameras(context.scene)

        def metric(o) -> float:
            return o.domino.calib_world_std_mm if by_world else o.domino.calib_rms_px

        worst = max([metric(o) for o in calibrated] or [0.0])
        if by_world and worst <= 0:
            self.report(
                {"WARNING"},
                "no predicted world error on these cameras (it comes with a joint solve): "
                "colouring by reprojection RMS",
            )
            by_world = False
            worst = max([metric(o) for o in calibrated] or [0.0])
        vl = context.view_layer
        for o in context.scene.objects:
            if o.type != "CAMERA" or (vl is not None and o.name not in vl.objects):
                continue
            r = scene_site.role(o)
            if r == "PLANNED_CAMERA":
                o.hide_set(not p.show_planned)
                o.hide_render = True
            elif r == "CALIBRATED_CAMERA":
                o.hide_set(not p.show_calibrated)
                t = metric(o) / worst if worst > 0 else 0.0
                o.color = (min(1.0, 2 * t), min(1.0, 2 * (1 - t)), 0.1, 1.0)  # green = best, red = worst
        what = (
            f"predicted world error (green best, red {worst:.1f} mm)"
            if by_world
            else f"RMS (green best, red {worst:.2f} px)"
        )
        self.report({"INFO"}, f"{len(calibrated)} calibrated cameras coloured by {what}")
        return {"FINISHED"}


_DETAILS = ("plan_detail", "coverage_detail", "prediction_detail", "calibration_detail")


class DOMINO_OT_show_details(bpy.types.Operator):
    """The full line of a status (its tooltip); click to put it in the Info editor"""

    bl_idname = "domino.show_details"
    bl_label = "Show Details"

    which: StringProperty(
        name="Which",
        default="",
        options={"HIDDEN", "SKIP_SAVE"},
        description="The Scene.domino property holding the full line",
    )

    @classmethod
    def description(cls, context, properties):
        if properties.which in _DETAILS and context is not None and context.scene is not None:
            text = getattr(context.scene.domino, properties.which, "")
            if text:
                return text
        return cls.__doc__

    def execute(self, context):
        if self.which not in _DETAILS:
            self.report({"ERROR"}, f"no status named {self.which!r}")
            return {"CANCELLED"}
        self.report({"INFO"}, getattr(context.scene.domino, self.which) or "nothing yet")
        return {"FINISHED"}


classes = (
    DOMINO_OT_import_result,
    DOMINO_OT_export_result,
    DOMINO_OT_view_through_camera,
    DOMINO_OT_update_visibility,
    DOMINO_OT_show_details,
)
