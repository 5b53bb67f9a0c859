"""Build a core Survey from Blender camera objects (photo, grid and sensor set in the panels)."""

from __future__ import annotations

import bpy
import numpy as np

from ..core.errors import InputError
from ..core.io.survey import Survey, SurveyCamera
from ..core.target import DominoTarget, GridSpec
from . import cameras as bridge_cameras
from . import units


def target_from_scene(scene) -> DominoTarget:
    p = scene.domino
    pol = p.dot_polarity if p.dot_polarity != "auto" else "light"
    return DominoTarget(
        tile_length_m=p.tile_length_m, tile_width_m=p.tile_width_m, dot_size_m=p.dot_size_m, dot_polarity=pol
    )


def survey_camera_from_object(obj, scene) -> SurveyCamera:
    """A SurveyCamera for a camera object with a photo and a grid (InputError naming what is missing)."""
    d = obj.domino
    if not d.photo_path:
        raise InputError(f"{obj.name} has no photo: set Photo in the Calibrate panel")
    path = bpy.path.abspath(d.photo_path)
    model = bridge_cameras.read_camera(obj, scene)
    size = (d.image_width_px, d.image_height_px) if d.image_width_px > 0 else model.image_size_wh
    pix = tuple(d.pixel_size_mm) if min(d.pixel_size_mm) > 0 else model.pixel_size_mm
    grid = GridSpec(
        d.grid_rows, d.grid_cols, tuple(d.grid_origin_m), tuple(d.grid_row_step_m), tuple(d.grid_col_step_m)
    )
    hint = tuple(units.bu_to_m(scene, np.array(obj.matrix_world.translation)))
    return SurveyCamera(
        name=obj.name,
        image_size_wh=tuple(int(x) for x in size),
        pixel_size_mm=pix,
        image_path=path,
        image_rel=path,
        grid=grid,
        focal_length_mm=d.focal_length_mm or float(obj.data.lens),
        position_hint_m=hint,
        step=d.step if d.step >= 0 else None,
    )


def survey_from_objects(objs, scene) -> Survey:
    """A survey of the given camera objects (no placements: each camera is solved on its grid)."""
    cams = tuple(survey_camera_from_object(o, scene) for o in objs if o.type == "CAMERA")
    if not cams:
        raise InputError("select at least one camera with a photo and a grid")
    return Survey(target=target_from_scene(scene), cameras=cams, placements=(), path=None)
