"""Inspect operators: import a result (JSON, OpenCV YAML, COLMAP) into cameras, export it again."""

import importlib
import json

import bpy
import numpy as np


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _result(addon, tmp_path):
    syn = _mod(addon, "core.sim.synthetic")
    survey = syn.points_survey_dict(2, 60)
    s = tmp_path / "s.json"
    s.write_text(json.dumps(survey))
    assert (
        addon.cli.main(
            [
                "calibrate",
                str(s),
                "--out",
                str(tmp_path / "o"),
                "--no-blend",
                "--no-report",
                "--quiet",
                "--export-opencv",
                str(tmp_path / "cams.yaml"),
                "--export-colmap",
                str(tmp_path / "colmap"),
            ]
        )
        == 0
    )
    return json.loads((tmp_path / "o" / "result.json").read_text())


def _projection_check(addon, result, tol_px):
    Tsai = _mod(addon, "core.geometry.camera_model").TsaiCamera
    bc = _mod(addon, "bridge.cameras")
    pts = np.column_stack([np.random.default_rng(1).uniform(-1, 1, (20, 2)), np.zeros(20)])
    for entry in result["cameras"]:
        made = next(o for o in bpy.data.objects if o.get("domino_source") == entry["name"])
        cam = bc.read_camera(made, bpy.context.scene)
        assert np.abs(cam.project(pts) - Tsai.from_dict(entry).project(pts)).max() < tol_px


def test_import_result_json_yaml_colmap(addon, tmp_path, capsys):
    result = _result(addon, tmp_path)
    assert bpy.ops.domino.import_result(filepath=str(tmp_path / "o" / "result.json")) == {"FINISHED"}
    _projection_check(addon, result, 1e-6)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.domino.import_result(filepath=str(tmp_path / "cams.yaml")) == {"FINISHED"}
    _projection_check(addon, result, 1e-6)  # the YAML carries the exact Tsai parameters
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.domino.import_result(filepath=str(tmp_path / "colmap" / "cameras.txt")) == {"FINISHED"}
    _projection_check(addon, result, 1e-6)
    assert "2 calibrated cameras" in capsys.readouterr().out


def test_export_result_round_trip(addon, tmp_path):
    result = _result(addon, tmp_path)
    bpy.ops.domino.import_result(filepath=str(tmp_path / "o" / "result.json"))
    out = tmp_path / "again.json"
    assert bpy.ops.domino.export_result(filepath=str(out), kind="JSON") == {"FINISHED"}
    assert json.loads(out.read_text())["cameras"][0]["f_mm"] == result["cameras"][0]["f_mm"]
    assert bpy.ops.domino.export_result(filepath=str(tmp_path / "x" / "cams.json"), kind="OPENCV") == {"FINISHED"}
    assert (tmp_path / "x" / "cams.yaml").is_file()
    bpy.ops.domino.update_visibility()


def test_import_result_bad_file(addon, tmp_path):
    p = tmp_path / "r.json"
    p.write_text(json.dumps({"format": "domino-result/1", "cameras": [{"name": "a", "status": "ok"}]}))
    try:
        bpy.ops.domino.import_result(filepath=str(p))
    except RuntimeError as exc:
        assert "r.json" in str(exc) and "f_mm" in str(exc)
    else:
        raise AssertionError("expected an error")


def test_colour_cameras_by_predicted_world_error(addon, tmp_path, capsys):
    result = _result(addon, tmp_path)
    for entry, w in zip(result["cameras"], (1.0, 3.0)):
        entry["world_std_mm"] = w
    p = tmp_path / "with_world.json"
    p.write_text(json.dumps(result))
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.domino.import_result(filepath=str(p)) == {"FINISHED"}
    scene = bpy.context.scene
    scene.domino.colour_by = "WORLD"
    assert bpy.ops.domino.update_visibility() == {"FINISHED"}
    made = {o.get("domino_source"): o for o in bpy.data.objects if o.get("domino_source")}
    assert made["cam00"].domino.calib_world_std_mm == 1.0 and made["cam01"].domino.calib_world_std_mm == 3.0
    assert tuple(made["cam01"].color)[:2] == (1.0, 0.0)  # the worst: red
    assert made["cam00"].color[1] > made["cam00"].color[0]  # a third of it: green
    assert "predicted world error (green best, red 3.0 mm)" in capsys.readouterr().out
    # a result without it (per-camera solve) falls back to the reprojection RMS, and says so
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.domino.import_result(filepath=str(tmp_path / "o" / "result.json"))
    bpy.context.scene.domino.colour_by = "WORLD"
    assert bpy.ops.domino.update_visibility() == {"FINISHED"}
    out = capsys.readouterr()
    assert "coloured by RMS" in out.out and "joint solve" in out.out + out.err
