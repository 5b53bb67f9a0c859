"""TsaiCamera <-> Blender camera objects.

Blender's camera (``BKE_camera_params_compute_viewplane``), with explicit
``sensor_fit = 'HORIZONTAL'``: ``fx_px = lens * W / sensor_width``; the pixel aspect
``ycor = pixel_aspect_y / pixel_aspect_x`` makes ``fy_px = fx_px / ycor``; the lens shift moves
the optical axis to ``cx = (0.5 - shift_x) * W - 0.5`` and ``cy = H / 2 + shift_y * W / ycor - 0.5``
in the contract pixel convention ((0, 0) = centre of the top-left pixel, see core.geometry.conventions).

Tsai -> Blender: ``lens = f``, ``sensor_width = W dx' / sx``, ``pixel aspect x / y = dx' / (sx dy)``
(Blender wants both >= 1), shifts from (Cx, Cy). kappa1 (and kappa2, lens model kappa1_kappa2)
have no Blender equivalent: the calibrated camera shows the undistorted photo instead. Render resolution and pixel aspect belong to the
scene in Blender, so each camera keeps its own on its ``domino`` properties and
:func:`apply_render_settings` sets the scene before viewing or rendering through it.

The full-precision model is also kept on the object (custom property ``domino_model``, JSON),
so model -> Blender -> model round-trips exactly while the Blender values (float32) still agree
with it; a camera the user edited afterwards is read back from its Blender values.
"""

from __future__ import annotations

import json

import numpy as np

from ..core.geometry.camera_model import TsaiCamera
from ..core.geometry.conventions import blender_matrix_world_from_cv, cv_from_blender_matrix_world
from . import units

MODEL_KEY = "domino_model"
_FLOAT32_REL = 2e-6


def blender_camera_values(cam: TsaiCamera) -> dict:
    """The Blender values (lens, sensor, shift, pixel aspect, resolution) that represent ``cam``."""
    w, h = cam.image_size_wh
    dx, dy = cam.pixel_size_mm
    ratio = dx / (cam.sx * dy)  # pixel_aspect_x / pixel_aspect_y = fy / fx
    asp_x, asp_y = (ratio, 1.0) if ratio >= 1.0 else (1.0, 1.0 / ratio)
    ycor = asp_y / asp_x
    cx, cy = cam.principal_point_px
    return {
        "lens": cam.f_mm,
        "sensor_width": w * dx / cam.sx,
        "sensor_height": h * dy,
        "sensor_fit": "HORIZONTAL",
        "shift_x": 0.5 - (cx + 0.5) / w,
        "shift_y": (cy + 0.5 - h / 2.0) * ycor / w,
        "resolution_x": w,
        "resolution_y": h,
        "pixel_aspect_x": asp_x,
        "pixel_aspect_y": asp_y,
    }


def apply_render_settings(scene, obj) -> None:
    """Set the scene's resolution and pixel aspect to the camera's own (kept on obj.domino)."""
    props = getattr(obj, "domino", None)
    model = _stored_model(obj)
    if model is not None:
        vals = blender_camera_values(model)
        w, h, ax, ay = vals["resolution_x"], vals["resolution_y"], vals["pixel_aspect_x"], vals["pixel_aspect_y"]
    elif props is not None and props.image_width_px > 0:
        w, h, ax, ay = props.image_width_px, props.image_height_px, 1.0, 1.0
    else:
        return
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = int(w), int(h), 100
    r.pixel_aspect_x, r.pixel_aspect_y = float(ax), float(ay)


def write_camera(cam: TsaiCamera, obj, scene, *, render_settings: bool = True) -> None:
    """Write ``cam`` into an existing Blender camera object (data, pose, stored model; with
    ``render_settings`` also the scene's render size, which operators leave alone)."""
    vals = blender_camera_values(cam)
    data = obj.data
    data.type = "PERSP"
    data.lens_unit = "MILLIMETERS"
    data.sensor_fit = vals["sensor_fit"]
    data.lens = vals["lens"]
    data.sensor_width = vals["sensor_width"]
    data.sensor_height = vals["sensor_height"]
    data.shift_x = vals["shift_x"]
    data.shift_y = vals["shift_y"]
    data.clip_start = min(data.clip_start, 0.05 / units.metres_per_bu(scene))
    data.clip_end = max(data.clip_end, 200.0 / units.metres_per_bu(scene))
    M = units.matrix_world_m_to_bu(scene, blender_matrix_world_from_cv(cam.R_cam_world, cam.t_cam_world_m))
    obj.matrix_world = _to_matrix(M)
    obj[MODEL_KEY] = json.dumps(cam.to_dict())
    props = getattr(obj, "domino", None)
    if props is not None:
        props.image_width_px, props.image_height_px = vals["resolution_x"], vals["resolution_y"]
        props.pixel_size_mm = cam.pixel_size_mm
        props.kappa1_per_mm2 = cam.kappa1_per_mm2
    if render_settings:
        apply_render_settings(scene, obj)


def create_camera(cam: TsaiCamera, name: str, scene, collection=None, *, render_settings: bool = True):
    """A new Blender camera object showing ``cam`` (linked to ``collection`` or the scene's); see
    :func:`write_camera` for ``render_settings``."""
    import bpy

    data = bpy.data.cameras.new(name)
    obj = bpy.data.objects.new(name, data)
    (collection or scene.collection).objects.link(obj)
    write_camera(cam, obj, scene, render_settings=render_settings)
    return obj


def _stored_model(obj) -> TsaiCamera | None:
    raw = obj.get(MODEL_KEY) if hasattr(obj, "get") else None
    if not raw:
        return None
    try:
        return TsaiCamera.from_dict(json.loads(raw))
    except (ValueError, KeyError, TypeError):
        return None


def _close(a, b, rel=_FLOAT32_REL, abs_=1e-6) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all(np.abs(a - b) <= abs_ + rel * np.abs(b)))


def read_camera(obj, scene, *, image_size_wh=None, pixel_size_mm=None) -> TsaiCamera:
    """The TsaiCamera a Blender camera object represents (the inverse of :func:`write_camera`).

    The stored full-precision model is returned when the Blender values still match it;
    otherwise the model is derived from lens, sensor, shift, pixel aspect and matrix_world,
    with image size from ``image_size_wh``, the object's domino properties or the scene.
    """
    stored = _stored_model(obj)
    data = obj.data
    M_m = units.matrix_world_bu_to_m(scene, units.world_matrix_bu(obj))
    if stored is not None:
        vals = blender_camera_values(stored)
        M_stored = blender_matrix_world_from_cv(stored.R_cam_world, stored.t_cam_world_m)
        same = (
            data.sensor_fit == "HORIZONTAL"
            and _close(
                [data.lens, data.sensor_width, data.shift_x + 1, data.shift_y + 1],
                [vals["lens"], vals["sensor_width"], vals["shift_x"] + 1, vals["shift_y"] + 1],
            )
            and _close(M_m, M_stored, rel=1e-5, abs_=1e-5)
        )
        if same:
            return stored
    props = getattr(obj, "domino", None)
    if image_size_wh is None:
        if stored is not None:
            image_size_wh = stored.image_size_wh
        elif props is not None and props.image_width_px > 0:
            image_size_wh = (props.image_width_px, props.image_height_px)
        else:
            image_size_wh = (scene.render.resolution_x, scene.render.resolution_y)
    w, h = image_size_wh
    asp_x, asp_y = (scene.render.pixel_aspect_x, scene.render.pixel_aspect_y)
    if stored is not None:
        v = blender_camera_values(stored)
        asp_x, asp_y = v["pixel_aspect_x"], v["pixel_aspect_y"]
    ycor = asp_y / asp_x
    fit = data.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if asp_x * w >= asp_y * h else "VERTICAL"
    if fit == "HORIZONTAL":
        viewfac, sensor_mm = w, data.sensor_width
    else:
        viewfac, sensor_mm = ycor * h, data.sensor_height
    fx = data.lens * viewfac / sensor_mm
    fy = fx / ycor
    cx = w / 2.0 - data.shift_x * viewfac - 0.5
    cy = h / 2.0 + data.shift_y * viewfac / ycor - 0.5
    f_mm = float(data.lens)
    if pixel_size_mm is None:
        if stored is not None:
            pixel_size_mm = stored.pixel_size_mm
        elif props is not None and min(props.pixel_size_mm) > 0:
            pixel_size_mm = tuple(props.pixel_size_mm)
    if pixel_size_mm is None:
        dx, dy, sx = f_mm / fx, f_mm / fy, 1.0
    else:
        dx, dy = pixel_size_mm
        f_mm = fy * dy
        sx = fx * dx / f_mm
    R, t = cv_from_blender_matrix_world(M_m)
    k1 = stored.kappa1_per_mm2 if stored is not None else (props.kappa1_per_mm2 if props is not None else 0.0)
    k2 = stored.kappa2_per_mm4 if stored is not None else 0.0  # a second radial term lives in the stored model only
    return TsaiCamera(
        f_mm=f_mm,
        kappa1_per_mm2=k1,
        kappa2_per_mm4=k2,
        principal_point_px=(cx, cy),
        sx=sx,
        pixel_size_mm=(dx, dy),
        image_size_wh=(w, h),
        R_cam_world=R,
        t_cam_world_m=t,
    )


def _to_matrix(M: np.ndarray):
    from mathutils import Matrix

    return Matrix([list(map(float, row)) for row in M])
