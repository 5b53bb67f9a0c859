"""The "Domino" tab in the 3D View sidebar: Site, Tiles, Cameras, Calibrate, Inspect."""

from __future__ import annotations

import bpy


class _DominoPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Domino"


class DOMINO_PT_main(_DominoPanel, bpy.types.Panel):
    """Domino Grid: plan and calibrate camera networks."""

    bl_label = "Domino Grid"

    def draw(self, context):
        layout = self.layout
        layout.label(text="Plan, photograph, calibrate", icon="OUTLINER_OB_CAMERA")


class _SubPanel(_DominoPanel):
    bl_parent_id = "DOMINO_PT_main"


class DOMINO_PT_site(_SubPanel, bpy.types.Panel):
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
            layout.prop(obj.domino, "role", text=f"{obj.name} role")


class DOMINO_PT_tiles(_SubPanel, bpy.types.Panel):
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
            row.label(text="Add tile")
            for kind, label in (
                ("dotted", "Dotted"),
                ("blank", "Blank"),
                ("half_length", "Half L"),
                ("half_width", "Half W"),
            ):
                row.operator("domino.add_tile", text=label).kind = kind
        layout.prop(props, "survey_tiles")
        _draw_ops(layout, ("domino.snap_tiles", "domino.fill_region", "domino.plan_leapfrog"))
        if props.plan_summary:
            layout.label(text=props.plan_summary, icon="INFO")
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
        _draw_ops(layout, ("domino.export_dot_template",))


class DOMINO_PT_cameras(_SubPanel, bpy.types.Panel):
    bl_label = "Cameras"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.domino
        obj = context.active_object
        _draw_ops(layout, ("domino.add_planned_camera", "domino.update_coverage", "domino.predict_accuracy"))
        col = layout.column(align=True)
        col.prop(props, "sigma_px")
        col.prop(props, "coverage_resolution_m")
        planned = [o for o in context.scene.objects if o.type == "CAMERA" and o.domino.role == "PLANNED_CAMERA"]
        if planned:
            box = layout.box()
            box.label(text=f"Planned cameras ({len(planned)})", icon="OUTLINER_OB_CAMERA")
            for o in sorted(planned, key=lambda o: o.name)[:40]:
                d = o.domino
                step = f"step {d.step}, {d.grid_rows}x{d.grid_cols}" if d.step >= 0 else "not planned"
                std = f", ± {d.predicted_centre_std_mm:.1f} mm" if d.predicted_centre_std_mm > 0 else ""
                box.label(text=f"{o.name}: {step}{std}", icon="RADIOBUT_ON" if o == obj else "RADIOBUT_OFF")
        if props.coverage_summary:
            layout.label(text=props.coverage_summary, icon="INFO")
        if props.prediction_summary:
            layout.label(text=props.prediction_summary, icon="INFO")
        if len(props.coverage_notes):
            box = layout.box()
            box.label(text="Coverage warnings and blind spots", icon="ERROR")
            for n in list(props.coverage_notes)[:20]:
                who = f"{n.name}: " if n.name else ""
                box.label(text=f"{who}{n.message}")
            if len(props.coverage_notes) > 20:
                box.label(text=f"... {len(props.coverage_notes) - 20} more in the domino_coverage.json text")
        if obj is not None and obj.type == "CAMERA":
            d = obj.domino
            layout.label(text=obj.name, icon="CAMERA_DATA")
            col = layout.column(align=True)
            col.prop(d, "image_width_px")
            col.prop(d, "image_height_px")
            col.prop(d, "pixel_size_mm")
            col.prop(d, "focal_length_mm")
            if d.predicted_centre_std_mm > 0:
                col = layout.column(align=True)
                col.label(
                    text=f"Predicted centre ± {d.predicted_centre_std_mm:.1f} mm "
                    f"(single view {d.predicted_single_std_mm:.1f} mm)"
                )
                col.label(text=f"Predicted floor error {d.predicted_floor_error_mm:.1f} mm (median)")


class DOMINO_PT_calibrate(_SubPanel, bpy.types.Panel):
    bl_label = "Calibrate"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.domino
        layout.prop(props, "dot_polarity")
        layout.prop(props, "survey_path")
        layout.prop(props, "output_dir")
        obj = context.active_object
        if obj is not None and obj.type == "CAMERA":
            d = obj.domino
            layout.prop(d, "photo_path")
            row = layout.row(align=True)
            row.prop(d, "grid_rows")
            row.prop(d, "grid_cols")
            layout.prop(d, "grid_origin_m")
            layout.prop(d, "grid_row_step_m")
            layout.prop(d, "grid_col_step_m")
            if d.grid_status:
                layout.label(text=d.grid_status, icon="CHECKMARK" if d.grid_status.startswith("found") else "ERROR")
            if d.calib_status:
                box = layout.box()
                box.label(
                    text=f"{d.calib_status}: {d.calib_rms_px:.3f} px RMS, "
                    f"centre ± {d.calib_centre_std_mm:.1f} mm"
                    + (f", floor ± {d.calib_world_std_mm:.1f} mm" if d.calib_world_std_mm > 0 else "")
                )
                for line in calibration_lines(obj):
                    box.label(text=line)
        _draw_ops(layout, ("domino.find_grid", "domino.calibrate_cameras", "domino.calibrate_survey"))


class DOMINO_PT_inspect(_SubPanel, bpy.types.Panel):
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


def _registered(idname: str) -> bool:
    mod, name = idname.split(".")
    return hasattr(getattr(bpy.types, f"{mod.upper()}_OT_{name}", None), "bl_idname")


def calibration_lines(obj) -> list[str]:
    """The calibrated parameters with their std, from the result entry kept on the camera."""
    import json

    raw = obj.get("domino_result")
    if not raw:
        return []
    try:
        e = json.loads(raw)
    except ValueError:
        return []
    if e.get("status") != "ok":
        return [f"failed: {e.get('error')}"]
    std = e.get("std") or {}
    pos, spos = e["position_m"], std.get("position_m") or [0.0, 0.0, 0.0]
    cx, cy = e["principal_point_px"]
    return [
        f"f {e['f_mm']:.3f} ± {std.get('f_mm', 0.0):.3f} mm",
        f"kappa1 {e['kappa1_per_mm2']:.2e} ± {std.get('kappa1_per_mm2', 0.0):.1e} /mm²",
        f"principal point ({cx:.1f}, {cy:.1f}) px",
        "centre (" + ", ".join(f"{p:.3f}" for p in pos) + ") m",
        "  ± (" + ", ".join(f"{1000 * s:.1f}" for s in spos) + ") mm",
        f"{e.get('n_points', 0)} dots, max {e.get('max_px', 0.0):.2f} px",
    ]


def _draw_ops(layout, idnames) -> None:
    """Draw the buttons of the operators that are registered (later issues add more)."""
    col = layout.column(align=True)
    for idname in idnames:
        mod, name = idname.split(".")
        if hasattr(getattr(bpy.types, f"{mod.upper()}_OT_{name}", None), "bl_idname"):
            col.operator(idname)


classes = (DOMINO_PT_main, DOMINO_PT_site, DOMINO_PT_tiles, DOMINO_PT_cameras, DOMINO_PT_calibrate, DOMINO_PT_inspect)
