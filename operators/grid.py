"""Find the dot grid in the photos of the selected cameras and show what was found."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..bridge import result_scene, scene_site, scene_survey
from ..core.detect.grid_finder import GridFinderOptions, find_grid, load_image
from ..core.detect.grid_preview import draw_detection
from ..core.errors import DominoError
from ..core.io.images import write_png
from ._support import OutputFolderMixin, fail, output_folder


def grid_preview_for_object(obj, scene, out_dir: Path):
    """Run the finder on ``obj``'s photo; write and return (detection, preview path)."""

    d = obj.domino
    if not d.photo_path:
        raise DominoError(f"{obj.name} has no photo: set Photo in the Calibrate panel")
    image = load_image(bpy.path.abspath(d.photo_path))
    pol = scene_survey.target_dict(scene, scene_site.read_text_json(scene_site.SURVEY_TEXT))["dot_polarity"]
    det = find_grid(
        image,
        d.grid_rows,
        d.grid_cols,
        options=GridFinderOptions(polarity=pol, target=scene_site.target_from_scene(scene)),
    )
    path = write_png(out_dir / "grid_previews" / f"{bpy.path.clean_name(obj.name)}.png", draw_detection(image, det))
    return det, path


class DOMINO_OT_find_grid(OutputFolderMixin, bpy.types.Operator):
    """Find the dot grid in each selected camera's photo and show the numbered dots behind the camera
    (previews go to the Output Folder's grid_previews)"""

    bl_idname = "domino.find_grid"
    bl_label = "Find Grid"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return any(o.type == "CAMERA" and o.domino.photo_path for o in context.selected_objects)

    def invoke(self, context, event):
        return self.ask_output_folder(context) or self.execute(context)

    def execute(self, context):
        self.take_output_folder(context)
        try:
            out_dir = output_folder(context.scene)
        except DominoError as exc:
            return fail(self, exc)
        objs = [o for o in context.selected_objects if o.type == "CAMERA" and o.domino.photo_path]
        wm = context.window_manager
        wm.progress_begin(0, len(objs))
        found = 0
        try:
            for i, obj in enumerate(objs):
                try:
                    det, preview = grid_preview_for_object(obj, context.scene, out_dir)
                except DominoError as exc:
                    obj.domino.grid_status = str(exc)
                    self.report({"WARNING"}, f"{obj.name}: {exc}")
                    continue
                finally:
                    wm.progress_update(i + 1)
                obj.domino.grid_candidates = det.diagnostics.n_candidates
                if det.found:
                    found += 1
                    obj.domino.grid_status = f"found {det.rows}x{det.cols} ({det.diagnostics.polarity} dots)"
                else:
                    obj.domino.grid_status = f"not found: {det.reason}"
                result_scene.set_background_photo(obj, str(preview), alpha=1.0)
                level = {"INFO"} if det.found else {"WARNING"}
                self.report(level, f"{obj.name}: {obj.domino.grid_status}")
        finally:
            wm.progress_end()
        self.report({"INFO"} if found == len(objs) else {"WARNING"}, f"grid found in {found}/{len(objs)} photos")
        return {"FINISHED"}


classes = (DOMINO_OT_find_grid,)
