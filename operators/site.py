"""Site operators: import a site file or a floorplan image, and scale the floorplan by a two-point measure."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..bridge import cameras as bridge_cameras
from ..bridge import floorplan as bridge_floorplan
from ..bridge import scene_plan, scene_site, units
from ..core.errors import DominoError
from ..core.plan.site import load_site

MEASURE_A, MEASURE_B = "Measure A", "Measure B"


def _collection(scene, name: str):
    coll = bpy.data.collections.get(name) or bpy.data.collections.new(name)
    if coll.name not in scene.collection.children:
        scene.collection.children.link(coll)
    return coll


def import_site_into_scene(scene, site) -> dict:
    """Floor, walls, floorplan and planned cameras of ``site`` as Blender objects (returns them)."""
    coll = _collection(scene, "Site")
    scene_site.remember_site(scene, site)
    built = scene_plan.build_site(
        scene,
        floor_polygon_m=np.asarray(site.floor_m),
        walls_m=site.walls_m.tolist(),
        wall_height_m=site.wall_height_m,
        target=site.target,
        collection=coll,
    )
    plan_path = site.floorplan_path()
    if plan_path and Path(plan_path).is_file():
        built["floorplan"] = bridge_floorplan.import_floorplan(
            scene,
            plan_path,
            pixels_per_m=site.floorplan.pixels_per_m,
            origin_px=site.floorplan.origin_px,
            collection=coll,
        )
    cams_coll = _collection(scene, "Planned cameras")
    built["cameras"] = []
    for sc in site.cameras:
        cam = sc.to_camera()
        obj = bpy.data.objects.get(sc.name)
        if obj is not None and obj.type == "CAMERA" and obj.domino.role == "PLANNED_CAMERA":
            bridge_cameras.write_camera(cam, obj, scene, render_settings=False)
        else:
            name = sc.name if obj is None else f"{sc.name}.planned"
            obj = bridge_cameras.create_camera(cam, name, scene, collection=cams_coll, render_settings=False)
        scene_site.set_planned_role(obj)
        obj.domino.focal_length_mm = sc.focal_length_mm
        built["cameras"].append(obj)
    p = scene.domino
    inv = site.inventory
    p.inventory_dotted, p.inventory_blank = inv.dotted, inv.blank
    p.inventory_half_length, p.inventory_half_width = inv.half_length, inv.half_width
    p.tile_length_m, p.tile_width_m, p.dot_size_m = (
        site.target.tile_length_m,
        site.target.tile_width_m,
        site.target.dot_size_m,
    )
    p.dot_shape = site.target.dot_shape
    return built


class DOMINO_OT_import_site(bpy.types.Operator):
    """Import a site file (domino-site/1): floor, walls, floorplan and planned cameras"""

    bl_idname = "domino.import_site"
    bl_label = "Import Site"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(
        name="Site File", subtype="FILE_PATH", default="", description="The site JSON (domino-site/1) to import"
    )
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        path = bpy.path.abspath(self.filepath or context.scene.domino.site_path)
        if not path:
            self.report({"ERROR"}, "choose a site file (domino-site/1 JSON)")
            return {"CANCELLED"}
        try:
            site = load_site(path)
        except DominoError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        built = import_site_into_scene(context.scene, site)
        context.scene.domino.site_path = path
        self.report(
            {"INFO"},
            f"{Path(path).name}: {len(built['cameras'])} planned cameras, "
            f"{len(site.walls_m)} walls, floor {len(site.floor_m)} corners",
        )
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


class DOMINO_OT_import_floorplan(bpy.types.Operator, ImportHelper):
    """Import a floorplan image (PNG/JPG) as a reference plane on the floor at a given scale"""

    bl_idname = "domino.import_floorplan"
    bl_label = "Import Floorplan Image"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.png;*.jpg;*.jpeg", options={"HIDDEN"})
    pixels_per_m: FloatProperty(
        name="Pixels per Metre",
        default=40.0,
        min=0.001,
        description="Image scale; refine it later with Scale Floorplan",
    )
    origin_px: FloatVectorProperty(
        name="Origin (px)", size=2, default=(0.0, 0.0), description="The image pixel at world (0, 0)"
    )
    replace: BoolProperty(
        name="Replace Floorplan",
        default=False,
        description="Replace the scene's floorplan (without it, importing a second floorplan stops with a message)",
    )

    def invoke(self, context, event):
        if _floorplans(context.scene):
            self.replace = True  # shown ticked in the file browser: the user sees what happens
        return ImportHelper.invoke(self, context, event)

    def execute(self, context):
        existing = _floorplans(context.scene)
        if existing and not self.replace:
            self.report(
                {"ERROR"},
                f"the scene has a floorplan ('{existing[0].name}'): tick Replace Floorplan, or delete it first",
            )
            return {"CANCELLED"}
        old = existing[0]["domino_floorplan"]["image"] if existing else None
        try:
            obj = bridge_floorplan.import_floorplan(
                context.scene,
                bpy.path.abspath(self.filepath),
                pixels_per_m=self.pixels_per_m,
                origin_px=tuple(self.origin_px),
                name=existing[0].name if existing else "Floorplan",
            )
        except (RuntimeError, ValueError) as exc:  # bpy.data.images.load raises RuntimeError
            self.report({"ERROR"}, f"{self.filepath}: cannot read the image ({exc}); use a PNG or JPG")
            return {"CANCELLED"}
        if old is not None:
            self.report({"INFO"}, f"replaced the floorplan {Path(str(old)).name} (Undo brings it back)")
        self.report({"INFO"}, f"{obj.name}: {self.pixels_per_m:g} px/m; now Add Measure Points and Scale")
        return {"FINISHED"}


def _floorplans(scene) -> list:
    return [o for o in scene.objects if o.get("domino_floorplan") is not None]


class DOMINO_OT_add_measure_points(bpy.types.Operator):
    """Add two markers to snap onto floorplan features a known distance apart"""

    bl_idname = "domino.add_measure_points"
    bl_label = "Add Measure Points"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        scene = context.scene
        base = np.array(scene.cursor.location)
        for name, dx in ((MEASURE_A, 0.0), (MEASURE_B, 1.0 / units.metres_per_bu(scene))):
            obj = bpy.data.objects.get(name)
            if obj is None:
                obj = bpy.data.objects.new(name, None)
                obj.empty_display_type = "SPHERE"
                obj.empty_display_size = 0.1 / units.metres_per_bu(scene)
                scene.collection.objects.link(obj)
            obj.location = (base[0] + dx, base[1], 0.0)
        self.report(
            {"INFO"},
            f"move '{MEASURE_A}' and '{MEASURE_B}' onto two floorplan points, "
            "type their real distance, then Scale Floorplan",
        )
        return {"FINISHED"}


class DOMINO_OT_scale_floorplan(bpy.types.Operator):
    """Scale the floorplan so the two measure points are the real distance apart"""

    bl_idname = "domino.scale_floorplan"
    bl_label = "Scale Floorplan"
    bl_options = {"REGISTER", "UNDO"}

    distance_m: FloatProperty(
        name="Real Distance (m)", default=0.0, min=0.0, description="0: use the Site panel's Real Distance"
    )

    @classmethod
    def poll(cls, context):
        return MEASURE_A in bpy.data.objects and MEASURE_B in bpy.data.objects

    def execute(self, context):
        scene = context.scene
        plans = [o for o in scene.objects if o.get("domino_floorplan") is not None]
        if not plans:
            self.report({"ERROR"}, "no floorplan in the scene: Import Floorplan Image first")
            return {"CANCELLED"}
        a = units.bu_to_m(scene, np.array(bpy.data.objects[MEASURE_A].matrix_world.translation))
        b = units.bu_to_m(scene, np.array(bpy.data.objects[MEASURE_B].matrix_world.translation))
        dist = self.distance_m or scene.domino.measure_distance_m
        try:
            factor = bridge_floorplan.scale_about(plans[0], scene, a, b, dist)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        bpy.data.objects[MEASURE_B].location = tuple(units.m_to_bu(scene, a + (b - a) * factor))
        self.report(
            {"INFO"}, f"{plans[0].name} scaled by {factor:.4f}: {plans[0]['domino_floorplan']['pixels_per_m']:.2f} px/m"
        )
        return {"FINISHED"}


classes = (DOMINO_OT_import_site, DOMINO_OT_import_floorplan, DOMINO_OT_add_measure_points, DOMINO_OT_scale_floorplan)
