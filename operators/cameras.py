"""Camera operators: add a planned camera from a preset."""

from __future__ import annotations

import re

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, FloatVectorProperty, StringProperty

from ..bridge import cameras as bridge_cameras
from ..bridge import scene_site
from ..core.errors import InputError
from ..core.geometry.camera_model import TsaiCamera
from ..core.geometry.transforms import look_at_cv
from ..core.plan import presets
from ._support import fail


def _title(label: str) -> str:
    """A preset's label in Blender's Title Case (its lower-case words capitalised)."""
    return re.sub(r"\b([a-z])([a-z]{2,})\b", lambda m: m.group(1).upper() + m.group(2), label)


_PRESET_ITEMS = tuple(
    (
        p.id,
        _title(p.label),
        f"{p.image_size_wh[0]}x{p.image_size_wh[1]} px, "
        f"{p.pixel_size_mm[0] * 1000:.1f} um pixels, {p.focal_length_mm} mm lens",
    )
    for p in presets.PRESETS
)
PLANNED_COLLECTION = "Planned cameras"


def next_camera_name(prefix: str = "cam") -> str:
    """``camNN`` one above the highest camNN of any object (cam00 in an empty file)."""
    nums = [int(m.group(1)) for o in bpy.data.objects if (m := re.fullmatch(rf"{re.escape(prefix)}(\d+)", o.name))]
    return f"{prefix}{(max(nums) + 1) if nums else 0:02d}"


def planned_collection(scene):
    """The "Planned cameras" collection (Import Site puts the site's cameras there), created when missing."""
    coll = bpy.data.collections.get(PLANNED_COLLECTION) or bpy.data.collections.new(PLANNED_COLLECTION)
    if coll.name not in scene.collection.children:
        scene.collection.children.link(coll)
    return coll


class DOMINO_OT_add_planned_camera(bpy.types.Operator):
    """Add a planned camera from a preset, mounted at a height and aimed by pan and tilt (into "Planned cameras";
    the scene's render settings are not changed)"""

    bl_idname = "domino.add_planned_camera"
    bl_label = "Add Planned Camera"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(
        name="Name", default="", description="Camera name (empty: the next free camNN); must not be taken"
    )
    preset: EnumProperty(name="Preset", items=_PRESET_ITEMS, default="paper_6mm", description="Sensor and lens")
    position_m: FloatVectorProperty(
        name="Position (m)",
        size=3,
        default=(0.0, 0.0, 2.8),
        subtype="TRANSLATION",
        description="World position of the lens; z is the mounting height",
    )
    pan_deg: FloatProperty(name="Pan (°)", default=0.0, description="Compass direction, degrees CCW from +X")
    tilt_deg: FloatProperty(
        name="Tilt (°)",
        default=45.0,
        min=1.0,
        max=89.0,
        description="Angle of the optical axis below the horizontal, degrees",
    )

    def execute(self, context):
        name = self.name.strip() or next_camera_name()
        if name in bpy.data.objects:
            return fail(
                self,
                InputError(f"an object named '{name}' exists: choose another Name (or leave it empty)", path="scene"),
            )
        p = presets.preset(self.preset)
        pos = np.array(self.position_m, dtype=float)
        pan, tilt = np.radians(self.pan_deg), np.radians(self.tilt_deg)
        look = pos + np.array([np.cos(tilt) * np.cos(pan), np.cos(tilt) * np.sin(pan), -np.sin(tilt)])
        R, t = look_at_cv(pos, look)
        cam = TsaiCamera.from_pinhole(
            f_mm=p.focal_length_mm,
            pixel_size_mm=p.pixel_size_mm,
            image_size_wh=p.image_size_wh,
            R_cam_world=R,
            t_cam_world_m=t,
        )
        obj = bridge_cameras.create_camera(
            cam, name, context.scene, collection=planned_collection(context.scene), render_settings=False
        )
        scene_site.set_planned_role(obj)
        obj.domino.focal_length_mm = p.focal_length_mm
        self.report({"INFO"}, f"{name}: {p.label} at {pos[2]:.2f} m, tilt {self.tilt_deg:.0f}°")
        return {"FINISHED"}


classes = (DOMINO_OT_add_planned_camera,)
