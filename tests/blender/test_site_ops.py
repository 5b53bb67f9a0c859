"""Site operators: a site file imports into Blender objects; a floorplan imports at scale and the
two-point measure rescales it."""

import importlib

import bpy
import numpy as np
import pytest


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def test_import_sample_site(addon, tmp_path, capsys):
    site_path = _mod(addon, "core.sim.sample_site").write_sample_site(tmp_path / "site")
    assert bpy.ops.domino.import_site(filepath=str(site_path)) == {"FINISHED"}
    site = _mod(addon, "core.plan.site").load_site(site_path)
    cams = [o for o in bpy.data.objects if o.type == "CAMERA" and o.domino.role == "PLANNED_CAMERA"]
    assert sorted(o.name for o in cams) == sorted(c.name for c in site.cameras)
    bc = _mod(addon, "bridge.cameras")
    for sc in site.cameras:
        back = bc.read_camera(bpy.data.objects[sc.name], bpy.context.scene)
        np.testing.assert_allclose(back.position_m, sc.position_m, atol=1e-9)
    assert any(o.domino.role == "FLOOR" for o in bpy.data.objects)
    assert any(o.get("domino_floorplan") is not None for o in bpy.data.objects)
    assert "planned cameras" in capsys.readouterr().out
    # importing again updates the cameras instead of duplicating them
    assert bpy.ops.domino.import_site(filepath=str(site_path)) == {"FINISHED"}
    assert len([o for o in bpy.data.objects if o.type == "CAMERA"]) == len(cams)


def test_import_site_bad_file(addon, tmp_path):
    p = tmp_path / "site.json"
    p.write_text('{"format": "domino-site/1", "floor_m": 3}')
    with pytest.raises(RuntimeError, match="site.json.*floor_m"):
        bpy.ops.domino.import_site(filepath=str(p))


def test_floorplan_scale_two_points(addon, tmp_path):
    cv2 = importlib.import_module("cv2")
    img = np.full((200, 300, 3), 255, np.uint8)
    path = tmp_path / "plan.png"
    cv2.imwrite(str(path), img)
    assert bpy.ops.domino.import_floorplan(filepath=str(path), pixels_per_m=50.0, origin_px=(0, 199)) == {"FINISHED"}
    obj = next(o for o in bpy.data.objects if o.get("domino_floorplan") is not None)
    xs = [(obj.matrix_world @ v.co).x for v in obj.data.vertices]
    assert abs(max(xs) - min(xs) - 300 / 50.0) < 1e-5  # 300 px at 50 px/m = 6 m
    bpy.ops.domino.add_measure_points()
    a, b = bpy.data.objects["Measure A"], bpy.data.objects["Measure B"]
    a.location, b.location = (1.0, 1.0, 0.0), (3.0, 1.0, 0.0)  # 2 m apart on the plan ...
    assert bpy.ops.domino.scale_floorplan(distance_m=3.0) == {"FINISHED"}  # ... really 3 m
    xs = [(obj.matrix_world @ v.co).x for v in obj.data.vertices]
    assert abs(max(xs) - min(xs) - 9.0) < 1e-5
    assert abs(obj["domino_floorplan"]["pixels_per_m"] - 50.0 / 1.5) < 1e-9
    # the stored origin still maps to world (0, 0): pixel (u0, v0) -> x = (u - u0) / ppm
    fp = obj["domino_floorplan"]
    u0, v0 = fp["origin_px"]
    corner_world = min(xs)  # pixel u = -0.5
    assert abs(corner_world - (-0.5 - u0) / fp["pixels_per_m"]) < 1e-6
