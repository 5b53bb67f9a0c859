"""A photo rendered by Cycles from a known camera, calibrated through the whole chain (grid finder ->
correspondences -> Tsai), recovers that camera."""

import importlib

import bpy
import numpy as np


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def test_cycles_photo_recovers_camera(addon, tmp_path):
    target_mod = _mod(addon, "core.target")
    syn = _mod(addon, "core.sim.synthetic")
    scene_plan, render = _mod(addon, "bridge.scene_plan"), _mod(addon, "bridge.render")
    grid_finder, corr_mod, tsai = (
        _mod(addon, "core.detect.grid_finder"),
        _mod(addon, "core.calib.correspondences"),
        _mod(addon, "core.calib.tsai"),
    )
    target = target_mod.DominoTarget()
    # 3 x 2 dotted tiles: a 4 x 6 dot grid centred near the origin
    placements = [
        target_mod.Placement(f"t{i}{j}", "dotted", (i * target.tile_length_m - 1.53, j * target.tile_width_m - 0.764))
        for i in range(3)
        for j in range(2)
    ]
    scene = bpy.context.scene
    scene_plan.build_site(
        scene, floor_polygon_m=np.array([[-4, -4], [4, -4], [4, 4], [-4, 4]]), placements=placements, target=target
    )
    cam = syn.oblique_camera_looking_at(
        [0.05, -0.02, 0],
        distance_m=4.6,
        elevation_deg=50,
        azimuth_deg=-70,
        f_mm=6.0,
        pixel_size_mm=(0.0037, 0.0037),
        image_size_wh=(1280, 960),
        kappa1_per_mm2=0.01,
        principal_point_px=(646.0, 476.0),
        roll_deg=3.0,
    )
    shot = render.render_photo(scene, cam, str(tmp_path / "photo.png"), samples=16, lighting="flat", seed=3)
    image = grid_finder.load_image(shot.path)
    det = grid_finder.find_grid(image, 4, 6)
    assert det.found, det.reason
    grid = target_mod.GridSpec(4, 6, (-1.53 + 0.255, -0.764 + 0.191), (0.0, 0.382), (0.510, 0.0))
    corr = corr_mod.resolve_grid_correspondences(
        grid,
        det.points_px,
        image_size_wh=cam.image_size_wh,
        pixel_size_mm=cam.pixel_size_mm,
        focal_length_mm=6.0,
        position_hint_m=cam.position_m + [0.3, -0.2, 0.1],
    )
    res = tsai.calibrate_coplanar(
        corr.points_world_m,
        corr.points_px,
        image_size_wh=cam.image_size_wh,
        pixel_size_mm=cam.pixel_size_mm,
        options=tsai.TsaiOptions(focal_length_mm=6.0, principal_point_px=cam.principal_point_px),
    )
    err_mm = np.linalg.norm(res.camera.position_m - cam.position_m) * 1000
    # the solve's own predicted std, from the residual sigma (the finder is a few hundredths of a px)
    std_mm = np.linalg.norm(res.position_std_m) * 1000
    assert res.rms_px < 0.15
    assert err_mm < max(4 * std_mm, 3.0), (err_mm, std_mm)
    assert err_mm < 10.0  # a few mm from one 1280x960 photo
    assert abs(res.camera.f_mm / cam.f_mm - 1) < 0.005  # f within 0.5 %
