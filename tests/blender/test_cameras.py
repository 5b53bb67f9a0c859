"""TsaiCamera <-> Blender camera, checked against Blender's own projection
(bpy_extras.object_utils.world_to_camera_view) and round trips."""

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

#: Blender stores lens, sensor, shift and matrix_world in float32: 0.01 px leaves a wide margin.
AGREE_PX = 0.01


def _random_camera(core, rng, *, portrait=False, square=True, k1=0.0):
    w, h = (480, 640) if portrait else (int(rng.choice([640, 1920, 4000])), 0)
    if not portrait:
        h = {640: 480, 1920: 1080, 4000: 3000}[w]
    pix = (0.0074, 0.0074) if square else (0.0074 * rng.uniform(0.9, 1.1), 0.0074)
    pp = ((w - 1) / 2 + rng.uniform(-0.05, 0.05) * w, (h - 1) / 2 + rng.uniform(-0.05, 0.05) * h)
    return core.sim.synthetic.oblique_camera_looking_at(
        rng.normal(0, 0.3, 3) * [1, 1, 0],
        distance_m=rng.uniform(3, 6),
        elevation_deg=rng.uniform(30, 70),
        azimuth_deg=rng.uniform(0, 360),
        f_mm=rng.uniform(3.5, 12),
        pixel_size_mm=pix,
        image_size_wh=(w, h),
        principal_point_px=pp,
        roll_deg=rng.normal(0, 10),
        sx=rng.uniform(0.97, 1.03) if not square else 1.0,
        kappa1_per_mm2=k1,
    )


def _blender_pixels(scene, obj, pts, size_wh):
    xy = np.array([world_to_camera_view(scene, obj, Vector(p))[:2] for p in pts])
    return np.column_stack([xy[:, 0] * size_wh[0] - 0.5, (1 - xy[:, 1]) * size_wh[1] - 0.5])


@pytest.mark.parametrize(
    "seed,portrait,square",
    [(0, False, True), (1, True, True), (2, False, False), (3, True, False), (4, False, True), (5, False, False)],
)
def test_blender_projection_agrees_with_core(addon, seed, portrait, square):
    core = addon.core
    import importlib

    cameras = importlib.import_module(addon.__name__ + ".bridge.cameras")
    importlib.import_module(addon.__name__ + ".core.synthetic")
    rng = np.random.default_rng(seed)
    cam = _random_camera(core, rng, portrait=portrait, square=square)
    scene = bpy.context.scene
    obj = cameras.create_camera(cam, f"cam{seed}", scene)
    bpy.context.view_layer.update()
    pts = np.column_stack([rng.uniform(-1.5, 1.5, (40, 2)), rng.uniform(0, 1.0, 40)])
    uv_core = cam.project(pts)
    uv_bl = _blender_pixels(scene, obj, pts, cam.image_size_wh)
    assert np.abs(uv_core - uv_bl).max() < AGREE_PX


def test_round_trip_exact_and_from_blender_values(addon):
    import importlib

    cameras = importlib.import_module(addon.__name__ + ".bridge.cameras")
    importlib.import_module(addon.__name__ + ".core.synthetic")
    rng = np.random.default_rng(7)
    cam = _random_camera(addon.core, rng, square=False, k1=0.004)
    scene = bpy.context.scene
    obj = cameras.create_camera(cam, "rt", scene)
    back = cameras.read_camera(obj, scene)
    np.testing.assert_array_equal(back.to_params(), cam.to_params())
    assert back.pixel_size_mm == cam.pixel_size_mm and back.image_size_wh == cam.image_size_wh
    # without the stored model, the Blender values alone give the same camera to float32 precision
    del obj[cameras.MODEL_KEY]
    derived = cameras.read_camera(obj, scene, pixel_size_mm=cam.pixel_size_mm)
    pts = np.column_stack([rng.uniform(-1, 1, (20, 2)), np.zeros(20)])
    assert (
        np.abs(derived.replace(kappa1_per_mm2=0).project(pts) - cam.replace(kappa1_per_mm2=0).project(pts)).max()
        < AGREE_PX
    )
    # a user edit of the Blender camera wins over the stored model
    obj[cameras.MODEL_KEY] = __import__("json").dumps(cam.to_dict())
    obj.data.lens = obj.data.lens * 1.1
    edited = cameras.read_camera(obj, scene)
    assert abs(edited.f_mm - cam.f_mm * 1.1) < 1e-4


def test_scene_unit_scale(addon):
    import importlib

    cameras = importlib.import_module(addon.__name__ + ".bridge.cameras")
    importlib.import_module(addon.__name__ + ".core.synthetic")
    scene = bpy.context.scene
    scene.unit_settings.scale_length = 0.001  # a millimetre scene: 1 BU = 1 mm
    cam = _random_camera(addon.core, np.random.default_rng(8))
    obj = cameras.create_camera(cam, "mm", scene)
    np.testing.assert_allclose(np.array(obj.matrix_world.translation), cam.position_m * 1000, rtol=1e-6)
    back = cameras.read_camera(obj, scene)
    np.testing.assert_allclose(back.position_m, cam.position_m, atol=1e-9)


def test_add_planned_camera_operator(addon, capsys):
    bpy.context.scene.render.resolution_x = 1234
    r = bpy.ops.domino.add_planned_camera(
        name="cam05", preset="hd_1080p", position_m=(1, 2, 2.8), pan_deg=90, tilt_deg=40
    )
    assert r == {"FINISHED"}
    obj = bpy.data.objects["cam05"]
    assert obj.domino.role == "PLANNED_CAMERA"
    assert bpy.context.scene.render.resolution_x == 1234  # the scene's render settings are left alone
    assert (obj.domino.image_width_px, obj.domino.image_height_px) == (1920, 1080)
    fwd = obj.matrix_world.to_3x3() @ Vector((0, 0, -1))
    assert abs(np.degrees(np.arcsin(-fwd.z)) - 40) < 1e-3 and fwd.y > 0.7
    assert "cam05" in capsys.readouterr().out
