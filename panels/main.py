"""The "Domino" tab in the 3D View sidebar: the workflow at a glance (Domino Grid), then Site, Tiles,
Cameras, Calibrate, Inspect; the camera and coverage lists (UIList); File > Import / Export entries.

UI only: panels draw properties and buttons and read what the operators stored. Status lines are
short; the full line is the button's tooltip (``domino.show_details``) and is in the Info editor.
"""

from __future__ import annotations

import json
import os

import bpy

from ..bridge import result_scene, scene_plan, scene_site, scene_survey


class _DominoPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Domino"


def _registered(idname: str) -> bool:
    mod, name = idname.split(".")
    return hasattr(getattr(bpy.types, f"{mod.upper()}_OT_{name}", None), "bl_idname")


def _draw_ops(layout, idnames) -> None:
    """Draw the buttons of the operators that are registered."""
    col = layout.column(align=True)
    for idname in idnames:
        if _registered(idname):
            col.operator(idname)


def _status(layout, props, short: str, detail: str, icon: str = "INFO") -> None:
    """A short status line; its tooltip (and a click, into the Info editor) gives the full line."""
    text = getattr(props, short)
    if not text:
        return
    if _registered("domino.show_details"):
        layout.operator("domino.show_details", text=text, icon=icon, emboss=False).which = detail
    else:
        layout.label(text=text, icon=icon)


def _steps(steps) -> str:
    if not steps:
        return "None"
    return (
        f"{steps[0]}-{steps[-1]}"
        if len(steps) > 1 and list(steps) == list(range(steps[0], steps[-1] + 1))
        else ", ".join(map(str, steps))
    )


def _photo_icon(path: str) -> str:
    if not path:
        return "RADIOBUT_OFF"
    return "IMAGE_DATA" if os.path.isfile(bpy.path.abspath(path)) else "ERROR"


def _planned(scene) -> list:
    return [o for o in scene.objects if o.type == "CAMERA" and scene_site.role(o) == "PLANNED_CAMERA"]


class DOMINO_PT_main(_DominoPanel, bpy.types.Panel):
    """Domino Grid: plan and calibrate camera networks (the workflow at a glance)."""

    bl_label = "Domino Grid"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        scene = context.scene
        props = scene.domino
        layout.prop(props, "output_dir")
        planned = _planned(scene)
        col = layout.column(align=True)
        if planned:
            col.label(text=f"{len(planned)} Planned Cameras", icon="OUTLINER_OB_CAMERA")
        else:
            col.label(text="No Planned Cameras: Import Site", icon="OUTLINER_OB_CAMERA")
        if props.plan_summary:
            _status(col, props, "plan_summary", "plan_detail", icon="MOD_ARRAY")
        elif planned:
            col.label(text="Not Planned: Plan Leapfrog (Tiles)", icon="MOD_ARRAY")
        if planned:
            n = sum(1 for o in planned if o.domino.photo_path)
            col.label(text=f"{n} of {len(planned)} Photos Set", icon="IMAGE_DATA" if n == len(planned) else "IMAGE")
        _status(col, props, "calibration_summary", "calibration_detail", icon="CHECKMARK")


class _SubPanel(_DominoPanel):
    bl_parent_id = "DOMINO_PT_main"


class DOMINO_PT_site(_SubPanel, bpy.types.Panel):
    """The site: floor, walls, floorplan and its scale."""

    bl_label = "Site"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.domino
        layout.prop(props, "site_path")
        _draw_ops(layout, ("domino.import_site", "domino.import_floorplan", "domino.add_measure_points"))
        layout.prop(props, "measure_distance_m")
        _draw_ops(layout, ("domino.scale_floorplan", "domino.export_site"))
        obj = context.active_object
        if obj is not None:
            layout.label(text=obj.name, icon="OBJECT_DATA")
            layout.prop(obj.domino, "role")


class DOMINO_PT_tiles(_SubPanel, bpy.types.Panel):
    """Tiles: sizes, inventory, lattice, the leapfrog plan and its steps."""

    bl_label = "Tiles"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.domino
        col = layout.column(align=True)
        col.prop(props, "tile_length_m")
        col.prop(props, "tile_width_m")
        col.prop(props, "dot_size_m")
        col.prop(props, "dot_shape")
        col = layout.column(heading="Inventory", align=True)
        col.prop(props, "inventory_dotted")
        col.prop(props, "inventory_blank")
        col.prop(props, "inventory_half_length")
        col.prop(props, "inventory_half_width")
        col = layout.column(heading="Lattice", align=True)
        col.prop(props, "lattice_custom")
        if props.lattice_custom:
            col.prop(props, "lattice_origin_m")
            col.prop(props, "lattice_yaw_deg")
        if _registered("domino.add_tile"):
            row = layout.row(align=True)
            row.label(text="Add Tile")
            for kind, label in (
                ("dotted", "Dotted"),
                ("blank", "Blank"),
                ("half_length", "Half L"),
                ("half_width", "Half W"),
            ):
                row.operator("domino.add_tile", text=label).kind = kind
        layout.prop(props, "survey_tiles")
        _draw_ops(layout, ("domino.snap_tiles", "domino.fill_region", "domino.plan_leapfrog"))
        _status(layout, props, "plan_summary", "plan_detail")
        row = layout.row(align=True)
        if _registered("domino.show_step"):
            row.operator("domino.show_step", text="", icon="TRIA_LEFT").delta = -1
            row.prop(props, "active_step")
            row.operator("domino.show_step", text="", icon="TRIA_RIGHT").delta = 1
            row = layout.row(align=True)
            row.operator("domino.show_step", text="Show Step")
            row.operator("domino.show_step", text="Show All").show_all = True
        else:
            row.prop(props, "active_step")
        layout.prop(props, "step_timeline")
        obj = context.active_object
        if obj is not None and obj.get(scene_plan.PLACEMENT_KEY) is not None:
            p = scene_site.placement_of(context.scene, obj)
            box = layout.box()
            box.label(text=f"{p.id}: {p.kind}, Steps {_steps(p.steps)}", icon="MESH_PLANE")
            if p.surveyed:
                box.label(text="Survey Tile: Measure It, Move It There", icon="PINNED")
            box.prop(obj.domino, "check_tile")
        _draw_ops(layout, ("domino.export_dot_template",))


class DOMINO_UL_cameras(bpy.types.UIList):
    """The scene's planned cameras: step, photo, predicted and calibrated accuracy (click: select it)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0, flt_flag=0):
        obj = item
        d = obj.domino
        row = layout.row(align=True)
        row.label(text=obj.name, icon="OUTLINER_OB_CAMERA")
        row.label(text=f"Step {d.step}" if d.step >= 0 else "No Step", icon="BLANK1" if d.step >= 0 else "ERROR")
        row.label(text="", icon=_photo_icon(d.photo_path))
        own = result_scene.own_calibrated_camera(context.scene, obj.name)
        if own is not None and own.domino.calib_rms_px > 0:
            row.label(text=f"{own.domino.calib_rms_px:.2f} px", icon="CHECKMARK")
        elif d.predicted_centre_std_mm > 0:
            row.label(text=f"± {d.predicted_centre_std_mm:.1f} mm")
        else:
            row.label(text="")

    def filter_items(self, context, data, propname):
        objs = getattr(data, propname)
        flags = [
            self.bitflag_filter_item if o.type == "CAMERA" and scene_site.role(o) == "PLANNED_CAMERA" else 0
            for o in objs
        ]
        if self.filter_name:
            needle = self.filter_name.casefold()
            flags = [f if needle in o.name.casefold() else 0 for f, o in zip(flags, objs)]
        order = sorted(range(len(objs)), key=lambda i: objs[i].name)
        new_order = [0] * len(objs)
        for pos, i in enumerate(order):
            new_order[i] = pos
        return flags, new_order


class DOMINO_UL_coverage_notes(bpy.types.UIList):
    """Coverage warnings and blind spots (click: select the camera, or put the 3D cursor on the blind spot)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0, flt_flag=0):
        who = f"{item.name}: " if item.name else ""
        layout.label(text=f"{who}{item.message}", icon="HIDE_OFF" if item.kind == "blind_spot" else "ERROR")


class DOMINO_PT_cameras(_SubPanel, bpy.types.Panel):
    """Planned cameras, coverage and predicted accuracy."""

    bl_label = "Cameras"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        scene = context.scene
        props = scene.domino
        obj = context.active_object
        _draw_ops(layout, ("domino.add_planned_camera", "domino.update_coverage", "domino.predict_accuracy"))
        col = layout.column(align=True)
        col.prop(props, "sigma_px")
        col.prop(props, "coverage_resolution_m")
        layout.template_list("DOMINO_UL_cameras", "", scene, "objects", props, "camera_index", rows=4)
        _status(layout, props, "coverage_summary", "coverage_detail")
        _status(layout, props, "prediction_summary", "prediction_detail")
        if len(props.coverage_notes):
            layout.label(text="Coverage Warnings and Blind Spots", icon="ERROR")
            layout.template_list(
                "DOMINO_UL_coverage_notes", "", props, "coverage_notes", props, "coverage_note_index", rows=3
            )
        if obj is not None and obj.type == "CAMERA" and scene_site.role(obj) != "CALIBRATED_CAMERA":
            d = obj.domino
            layout.label(text=obj.name, icon="CAMERA_DATA")
            col = layout.column(align=True)
            col.prop(d, "image_width_px")
            col.prop(d, "image_height_px")
            col.prop(d, "pixel_size_mm")
            col.prop(d, "focal_length_mm")
            if d.predicted_centre_std_mm > 0:
                col = layout.column(align=True)
                col.label(text=f"Predicted Centre ± {d.predicted_centre_std_mm:.1f} mm")
                col.label(text=f"Single View ± {d.predicted_single_std_mm:.1f} mm")
                col.label(text=f"Floor Error {d.predicted_floor_error_mm:.1f} mm (Median)")


class DOMINO_PT_calibrate(_SubPanel, bpy.types.Panel):
    """Photos, grids and the calibration."""

    bl_label = "Calibrate"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.domino
        layout.prop(props, "dot_polarity")
        layout.prop(props, "max_missing_dots")
        layout.prop(props, "principal_point")
        row = scene_survey.principal_point_row(context.scene)
        if row is not None:  # the plan's per-camera choice: kept (Auto) or overridden, never silently
            layout.label(text=row[0], icon="ERROR" if row[1] else "INFO")
        col = layout.column(heading="Solve")
        col.prop(props, "joint_solve")
        col.prop(props, "calib_sigma_px")
        col.prop(props, "tolerance_mm")
        _draw_ops(layout, ("domino.assign_photos",))
        obj = context.active_object
        if obj is not None and obj.type == "CAMERA":
            if scene_site.role(obj) == "CALIBRATED_CAMERA":
                _draw_result(layout, obj)
            else:
                _draw_photo(layout, obj)
        col = layout.column(align=True)
        if _registered("domino.find_grid"):
            col.operator("domino.find_grid")
        if _registered("domino.calibrate_cameras"):
            col.operator("domino.calibrate_cameras", text="Calibrate Selected Cameras").scope = "SELECTED"
            col.operator("domino.calibrate_cameras", text="Calibrate All Cameras", icon="SCENE_DATA").scope = "ALL"
        _status(layout, props, "calibration_summary", "calibration_detail", icon="CHECKMARK")
        layout.prop(props, "survey_path")
        _draw_ops(layout, ("domino.calibrate_survey",))


def _draw_photo(layout, obj) -> None:
    d = obj.domino
    layout.label(text=obj.name, icon="CAMERA_DATA")
    layout.prop(d, "photo_path")
    layout.prop(d, "step")
    row = layout.row(align=True)
    row.prop(d, "grid_rows")
    row.prop(d, "grid_cols")
    layout.prop(d, "grid_origin_m")
    layout.prop(d, "grid_row_step_m")
    layout.prop(d, "grid_col_step_m")
    if d.grid_status:
        found = d.grid_status.startswith("found")
        layout.label(
            text=d.grid_status if found else "Grid Not Found (see the Info editor)",
            icon="CHECKMARK" if found else "ERROR",
        )
    layout.prop(d, "board_pose")
    layout.prop(d, "fixed_mount")
    layout.prop(d, "lens_model")
    layout.prop(d, "pixel_aspect")
    box = layout.box()
    box.label(text=f"Further Photos ({len(d.photo_entries)})", icon="IMAGE")
    for e in d.photo_entries:
        row = box.row(align=True)
        where = f"Board {e.board_pose}" if e.board_pose else f"Step {e.step}"
        row.label(text=f"{e.name} ({where})", icon=_photo_icon(e.photo_path))
        row.prop(e, "photo_path", text="")
        row.prop(e, "board_pose", text="")
        if _registered("domino.remove_photo"):
            row.operator("domino.remove_photo", text="", icon="X").entry = e.name
        if e.grid_status:  # Find Grid's outcome on this photo
            found = e.grid_status.startswith("found")
            box.label(
                text=f"{e.name}: {e.grid_status}" if found else f"{e.name}: Grid Not Found (see the Info editor)",
                icon="CHECKMARK" if found else "ERROR",
            )
    _draw_ops(box, ("domino.add_photos",))
    own = result_scene.own_calibrated_camera(bpy.context.scene, obj.name)
    if own is not None:
        _draw_result(layout, own)


def _draw_result(layout, obj) -> None:
    d = obj.domino
    box = layout.box()
    solver = d.calib_solver or "?"
    if d.calib_rms_px > 0:
        box.label(text=f"{obj.name}: {d.calib_rms_px:.3f} px RMS ({solver})", icon="CHECKMARK")
    else:
        box.label(text=f"{obj.name}: {solver}, no residuals", icon="CHECKMARK")
    if d.calib_centre_std_mm > 0:
        rel = " (Relative to Its Grid)" if solver == "per-camera" else ""
        box.label(text=f"Centre ± {d.calib_centre_std_mm:.1f} mm{rel}")
    if d.calib_world_std_mm > 0:
        box.label(text=f"Floor ± {d.calib_world_std_mm:.1f} mm")
    for line in calibration_lines(obj):
        box.label(text=line)


def _num(v, fmt: str, none: str = "?") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) and not isinstance(v, bool) else none


def calibration_lines(obj) -> list[str]:
    """The calibrated parameters with their std, from the result entry kept on the camera (any field may be
    missing: an imported OpenCV or COLMAP camera has no residuals or std)."""
    raw = obj.get(result_scene.RESULT_KEY)
    if not raw:
        return []
    try:
        e = json.loads(raw)
    except ValueError:
        return []
    if not isinstance(e, dict):
        return []
    if e.get("status") != "ok":
        return [f"failed: {e.get('error')}"]
    std = e.get("std") or {}
    lines = [
        f"f {_num(e.get('f_mm'), '.3f')} ± {_num(std.get('f_mm'), '.3f')} mm",
        f"kappa1 {_num(e.get('kappa1_per_mm2'), '.2e')} ± {_num(std.get('kappa1_per_mm2'), '.1e')} /mm²",
    ]
    pp = e.get("principal_point_px")
    if isinstance(pp, list) and len(pp) == 2:
        lines.append(f"principal point ({_num(pp[0], '.1f')}, {_num(pp[1], '.1f')}) px")
    pos = e.get("position_m")
    if isinstance(pos, list) and len(pos) == 3:
        lines.append("centre (" + ", ".join(_num(p, ".3f") for p in pos) + ") m")
    spos = std.get("position_m")
    if isinstance(spos, list) and len(spos) == 3:
        lines.append(
            "  ± (" + ", ".join(_num(1000 * s if isinstance(s, (int, float)) else None, ".1f") for s in spos) + ") mm"
        )
    if e.get("n_points"):
        lines.append(f"{e['n_points']} dots, max {_num(e.get('max_px'), '.2f')} px")
    return lines


class DOMINO_PT_inspect(_SubPanel, bpy.types.Panel):
    """Planned against calibrated cameras; import and export calibrations."""

    bl_label = "Inspect"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.domino
        layout.prop(props, "show_planned")
        layout.prop(props, "show_calibrated")
        layout.prop(props, "colour_by")
        _draw_ops(
            layout,
            ("domino.update_visibility", "domino.view_through_camera", "domino.import_result", "domino.export_result"),
        )


# ----------------------------------------------------------------------------- File > Import / Export
def menu_import(self, context) -> None:
    self.layout.operator("domino.import_site", text="Domino Site (.json)")
    self.layout.operator("domino.import_result", text="Domino Calibration (.json, .yaml, cameras.txt)")


def menu_export(self, context) -> None:
    self.layout.operator("domino.export_site", text="Domino Site (.json)")
    self.layout.operator("domino.export_result", text="Domino Calibration (.json, .yaml, COLMAP)")


def register_menus() -> None:
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister_menus() -> None:
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)


classes = (
    DOMINO_UL_cameras,
    DOMINO_UL_coverage_notes,
    DOMINO_PT_main,
    DOMINO_PT_site,
    DOMINO_PT_tiles,
    DOMINO_PT_cameras,
    DOMINO_PT_calibrate,
    DOMINO_PT_inspect,
)
