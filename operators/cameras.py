"""Camera operators: add a planned camera from a preset."""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, FloatVectorProperty, StringProperty

from ..bridge import cameras as bridge_cameras
from ..core.geometry.camera_model import TsaiCamera
from ..core.geometry.transforms import look_at_cv
from ..core.plan import presets

_PRESET_ITEMS = tuple(
    (
        p.id,
        p.label,
        f"{p.image_size_wh[0]}x{p.image_size_wh[1]} px, "
        f"{p.pixel_size_mm[0] * 1000:.1f} um pixels, {p.focal_length_mm} mm lens",
    )
    for p in presets.PRESETS
)


class DOMINO_OT_add_planned_camera(bpy.types.Operator):
    """Add a planned camera from a preset, mounted at a height and aimed by pan and tilt"""

    bl_idname = "domino.add_planned_camera"
    bl_label = "Add Planned Camera"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", default="cam00")
    preset: EnumProperty(name="Preset", items=_PRESET_ITEMS, default="paper_6mm")
    position_m: FloatVectorProperty(name="Position (m)", size=3, default=(0.0, 0.0, 2.8), subtype="TRANSLATION")
    pan_deg: FloatProperty(name="Pan (deg)", default=0.0, description="Compass direction, CCW from +X")
    tilt_deg: FloatProperty(
        name="Tilt (deg)", default=45.0, min=1.0, max=89.0, description="Angle of the optical axis below the horizontal"
    )

    def execute(self, context):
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
        name = self.name if self.name not in bpy.data.objects else _unique_name(self.name)
        obj = bridge_cameras.create_camera(cam, name, context.scene)
        obj.domino.role = "PLANNED_CAMERA"
        obj.domino.focal_length_mm = p.focal_length_mm
        self.report({"INFO"}, f"{name}: {p.label} at {pos[2]:.2f} m, tilt {self.tilt_deg:.0f} deg")
        return {"FINISHED"}


def _unique_name(base: str) -> str:
    i = 1
    while f"{base}.{i:03d}" in bpy.data.objects:
        i += 1
    return f"{base}.{i:03d}"


classes = (DOMINO_OT_add_planned_camera,)
