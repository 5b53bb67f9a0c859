"""`calibrate` writes calibrated.blend whose cameras reproduce the solved models in Blender, and the
Calibrate operators create (never silently overwrite) calibrated cameras."""

import importlib
import json

import bpy
import numpy as np
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

AGREE_PX = 0.01


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _survey(addon, tmp_path, n=2, k1=0.0):
    syn = _mod(addon, "core.sim.synthetic")
    cams = []
    for i in range(n):
        v = syn.random_oblique_view(40 + i, rows=4, cols=5, kappa1_range_per_mm2=(k1, k1))
        uv = syn.add_pixel_noise(v.points_px, 0.05, 140 + i)
        cams.append(
            {
                "name": f"cam{i:02d}",
                "points_px": uv.tolist(),
                "image_size_px": [640, 480],
                "pixel_size_mm": [0.0074, 0.0074],
                "focal_length_mm": 6.0,
                "grid": v.grid.to_dict(),
            }
        )
    p = tmp_path / "survey.json"
    p.write_text(json.dumps({"format": "domino-survey/1", "cameras": cams}))
    return p


def _blender_px(scene, obj, pts, wh):
    xy = np.array([world_to_camera_view(scene, obj, Vector(p))[:2] for p in pts])
    return np.column_stack([xy[:, 0] * wh[0] - 0.5, (1 - xy[:, 1]) * wh[1] - 0.5])


def test_calibrated_blend_cameras_match_result(addon, tmp_path, capfd):
    survey = _survey(addon, tmp_path)
    out = tmp_path / "out"
    capfd.readouterr()
    assert addon.cli.main(["calibrate", str(survey), "--out", str(out), "--quiet"]) == 0
    # Blender's "Info: Saved copy as <temporary file>" stays off the summary's stdout (docs/promises.md)
    printed = capfd.readouterr().out
    assert "Saved" not in printed and ".calibrated." not in printed, printed
    result = json.loads((out / "result.json").read_text())
    bpy.ops.wm.open_mainfile(filepath=str(out / "calibrated.blend"))
    scene = bpy.context.scene
    assert "domino_result.json" in bpy.data.texts
    Tsai = _mod(addon, "core.geometry.camera_model").TsaiCamera
    pts = np.column_stack([np.random.default_rng(0).uniform(-1, 1, (30, 2)), np.zeros(30)])
    for entry in result["cameras"]:
        obj = bpy.data.objects[entry["name"]]
        assert obj.type == "CAMERA" and obj.domino.role == "CALIBRATED_CAMERA"
        np.testing.assert_allclose(np.array(obj.matrix_world), entry["blender_matrix_world"], atol=1e-5)
        cam = Tsai.from_dict(entry).replace(kappa1_per_mm2=0.0)  # Blender shows the undistorted model
        _mod(addon, "bridge.cameras").apply_render_settings(scene, obj)
        bpy.context.view_layer.update()
        assert np.abs(_blender_px(scene, obj, pts, cam.image_size_wh) - cam.project(pts)).max() < AGREE_PX
        assert abs(obj.domino.calib_rms_px - entry["rms_px"]) < 1e-6


def test_calibrate_survey_operator_never_overwrites_user_camera(addon, tmp_path, capsys):
    survey = _survey(addon, tmp_path)
    user_cam = bpy.data.objects.new("cam00", bpy.data.cameras.new("cam00"))
    bpy.context.scene.collection.objects.link(user_cam)
    user_cam.location = (9, 9, 9)
    scene = bpy.context.scene
    scene.domino.survey_path = str(survey)
    scene.domino.output_dir = str(tmp_path / "gui_out")
    assert bpy.ops.domino.calibrate_survey() == {"FINISHED"}
    assert tuple(user_cam.location) == (9, 9, 9) and user_cam.domino.role == "NONE"
    made = bpy.data.objects["cam00.calibrated"]
    assert made.domino.role == "CALIBRATED_CAMERA"
    assert bpy.data.objects["cam01"].domino.role == "CALIBRATED_CAMERA"
    out = capsys.readouterr().out
    assert "px RMS, centre ±" in out and "2 of 2 cameras calibrated (per-camera" in out
    # a second run updates the cameras it made instead of adding more
    n_before = len(bpy.data.objects)
    assert bpy.ops.domino.calibrate_survey() == {"FINISHED"}
    assert len(bpy.data.objects) == n_before


def test_calibrate_survey_operator_bad_file_reports_error(addon, tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{ nope")
    bpy.context.scene.domino.survey_path = str(p)
    try:
        bpy.ops.domino.calibrate_survey()
    except RuntimeError as exc:
        assert "bad.json" in str(exc) and "invalid JSON" in str(exc) and "Traceback" not in str(exc)
    else:
        raise AssertionError("expected an error report")


def test_calibrate_panel_lines_show_parameters_with_std(addon, tmp_path):
    survey = _survey(addon, tmp_path)
    bpy.context.scene.domino.survey_path = str(survey)
    bpy.context.scene.domino.output_dir = str(tmp_path / "o")
    bpy.ops.domino.calibrate_survey()
    lines = _mod(addon, "panels.main").calibration_lines(bpy.data.objects["cam00"])
    assert lines[0].startswith("f ") and "±" in lines[0] and "mm" in lines[0]
    assert any(ln.startswith("kappa1") for ln in lines) and any("± (" in ln for ln in lines)


def test_rig_and_moved_board_appear_as_cameras_and_boards(addon, tmp_path):
    """A stereo rig (fixed_pose) photographing a hand-held board (board_pose): calibrated.blend has
    the rig's cameras where result.json puts them and one board object per board pose, its
    matrix_world the solved pose and its sheet covering the grid's dots."""
    syn = _mod(addon, "core.sim.synthetic")
    truth = syn.stereo_rig_views(5, n_poses=3)
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(truth.survey_dict()))
    out = tmp_path / "out"
    assert addon.cli.main(["calibrate", str(p), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    bpy.ops.wm.open_mainfile(filepath=str(out / "calibrated.blend"))
    for c in result["cameras"]:
        obj = bpy.data.objects[c["name"]]
        assert np.allclose(np.array(obj.matrix_world.translation), c["position_m"], atol=1e-5)
    boards = [o for o in bpy.data.objects if o.get("domino_role") == "board_pose"]
    assert sorted(o["domino_board_pose"] for o in boards) == ["pair01", "pair02", "pair03"]
    for bp in result["board_poses"]:
        obj = next(o for o in boards if o["domino_board_pose"] == bp["id"])
        M = np.array(obj.matrix_world)
        assert np.allclose(M[:3, :3], bp["R_world_board"], atol=1e-5)
        assert np.allclose(M[:3, 3], bp["t_world_board_m"], atol=1e-5)
        dots = truth.photos[0].grid.points_world_m()
        world = dots @ np.array(bp["R_world_board"]).T + bp["t_world_board_m"]
        verts = np.array([tuple(obj.matrix_world @ v.co) for v in obj.data.vertices])
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        assert np.all(world >= lo - 1e-6) and np.all(world <= hi + 1e-6)
