"""Find Grid and Calibrate Selected Cameras on a camera object with a real (synthetic) photo."""

import importlib

import bpy
import numpy as np
import pytest


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


@pytest.fixture()
def photo_camera(addon, tmp_path):
    """A camera object placed roughly where a synthetic photo was taken, with photo and grid set."""
    cv2 = importlib.import_module("cv2")
    images = _mod(addon, "core.sim.synthetic.images")
    shot = images.grid_photo(4, 5, images.CONDITIONS["clean"], rng=11)
    path = tmp_path / "cam07.png"
    cv2.imwrite(str(path), shot.image)
    bc = _mod(addon, "bridge.cameras")
    planned = shot.camera.replace(kappa1_per_mm2=0.0, t_cam_world_m=shot.camera.t_cam_world_m + [0.05, -0.03, 0.1])
    obj = bc.create_camera(planned, "cam07", bpy.context.scene)
    d = obj.domino
    d.photo_path = str(path)
    d.grid_rows, d.grid_cols = shot.grid.rows, shot.grid.cols
    d.grid_origin_m, d.grid_row_step_m, d.grid_col_step_m = (
        shot.grid.origin_m,
        shot.grid.row_step_m,
        shot.grid.col_step_m,
    )
    d.focal_length_mm = shot.camera.f_mm
    bpy.context.scene.domino.output_dir = str(tmp_path / "out")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj, shot


def test_find_grid_operator_shows_numbered_preview(addon, photo_camera, tmp_path, capsys):
    obj, shot = photo_camera
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    assert obj.domino.grid_status.startswith("found 4x5")
    bg = obj.data.background_images[0]
    assert bg.image is not None and "grid_previews" in bg.image.filepath
    assert (tmp_path / "out" / "grid_previews" / "cam07.png").is_file()
    assert "grid found in 1/1 photos" in capsys.readouterr().out


def test_find_grid_operator_reports_failure(addon, photo_camera, capsys):
    obj, _ = photo_camera
    obj.domino.grid_rows = 7  # the photo shows 4 rows
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    assert obj.domino.grid_status.startswith("not found:")
    assert "grid found in 0/1 photos" in capsys.readouterr().out


def test_find_grid_that_cannot_put_a_preview_in_place_changes_nothing(addon, photo_camera, tmp_path):
    """A run whose second file cannot be moved into grid_previews (here: a folder where its JSON goes)
    puts back the first one: the previous run's preview stays, the same file, and the photo keeps its
    outcome; the error names the file."""
    obj, _ = photo_camera
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    previews = tmp_path / "out" / "grid_previews"
    png, js = previews / "cam07.png", previews / "cam07.json"
    assert png.is_file() and js.is_file()
    before = (png.stat().st_ino, png.stat().st_mtime_ns)
    js.unlink()
    js.mkdir()  # the JSON of the next run cannot replace a folder
    obj.domino.grid_status = "kept"
    with pytest.raises(RuntimeError, match="cannot write .*grid_previews/cam07.json"):  # the ERROR report
        bpy.ops.domino.find_grid()
    assert (png.stat().st_ino, png.stat().st_mtime_ns) == before
    assert obj.domino.grid_status == "kept"
    assert sorted(p.name for p in previews.iterdir() if not p.name.startswith(".")) == ["cam07.json", "cam07.png"]
    js.rmdir()
    assert bpy.ops.domino.find_grid() == {"FINISHED"}  # the next run clears what the failed one left
    assert js.is_file() and [p.name for p in previews.iterdir() if p.name.startswith(".")] == []


def test_calibrate_selected_camera_from_photo(addon, photo_camera, capsys):
    obj, shot = photo_camera
    assert bpy.ops.domino.calibrate_cameras() == {"FINISHED"}
    made = bpy.data.objects["cam07.calibrated"]  # the user's camera is kept as it was
    assert made.domino.role == "CALIBRATED_CAMERA" and obj.domino.role == "NONE"
    cam = _mod(addon, "bridge.cameras").read_camera(made, bpy.context.scene)
    # clean 640x480 render, 20 dots: centre within a few cm, f within 1%
    assert np.linalg.norm(cam.position_m - shot.camera.position_m) < 0.05
    assert abs(cam.f_mm / shot.camera.f_mm - 1) < 0.01
    assert made.data.background_images[0].image is not None  # undistorted photo behind it
    assert "px RMS" in capsys.readouterr().out


def test_calibrate_from_blend_headless(addon, photo_camera, tmp_path, capsys):
    obj, shot = photo_camera
    src = tmp_path / "site.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(src))
    bpy.ops.wm.read_homefile(use_empty=True)
    out = tmp_path / "batch"
    assert addon.cli.main(["calibrate", "--from-blend", str(src), "--out", str(out), "--quiet"]) == 0
    result = __import__("json").loads((out / "result.json").read_text())
    assert result["cameras"][0]["name"] == "cam07" and result["cameras"][0]["status"] == "ok"
    assert (out / "calibrated.blend").is_file()
    assert addon.cli.main(["calibrate", "--from-blend", str(tmp_path / "missing.blend"), "--out", str(out)]) == 2
    assert "missing.blend" in capsys.readouterr().err


def test_find_grid_and_calibrate_a_photo_with_a_hidden_dot(addon, photo_camera, capsys):
    """A foot over one dot (core.sim.synthetic.occluded_photo): the panel's Find Grid finds the grid as
    calibrate does, naming the dot on the photo's row; Calibrate Selected Cameras solves the camera from
    the other 19 dots and says so."""
    cv2 = importlib.import_module("cv2")
    holes = _mod(addon, "core.sim.synthetic.holes")
    obj, shot = photo_camera
    h = holes.occluded_photo(shot, [1 * 5 + 2], rng=11)
    cv2.imwrite(obj.domino.photo_path, h.image)
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    status = obj.domino.grid_status
    assert status.startswith("found 4x5") and status.endswith("not found (hidden)"), status
    assert "grid found in 1/1 photos" in capsys.readouterr().out
    assert bpy.ops.domino.calibrate_cameras() == {"FINISHED"}
    cam = _mod(addon, "bridge.cameras").read_camera(bpy.data.objects["cam07.calibrated"], bpy.context.scene)
    assert np.linalg.norm(cam.position_m - shot.camera.position_m) < 0.05  # as with 20 dots (above)
    out = capsys.readouterr().out
    assert "solved from 19 of 20" in out, out


def test_find_grid_and_calibrate_a_photo_with_half_a_dot_hidden(addon, photo_camera, capsys):
    """Half of one dot hidden (core.sim.synthetic.occlusion.cover_part_of_dot): its centre is read ~15 %
    of the spacing off, past the topology tolerance, where Find Grid refused the photo. With the panel's
    Missing Dots (2) the dot is missing, named on the photo's Grid line, and Calibrate Selected Cameras
    solves the camera from the other 19; with Missing Dots 0 it is kept, doubtful, said so on the Grid
    line, and weighed by its own std: the camera lands where the whole photo's does."""
    cv2 = importlib.import_module("cv2")
    occlusion = _mod(addon, "core.sim.synthetic.occlusion")
    bc = _mod(addon, "bridge.cameras")
    obj, shot = photo_camera
    cv2.imwrite(obj.domino.photo_path, occlusion.cover_part_of_dot(shot.image, shot.dot_corners_px[7], 0.5))
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    status = obj.domino.grid_status
    assert status.startswith("found 4x5") and status.endswith("not found (hidden)"), status
    assert bpy.ops.domino.calibrate_cameras() == {"FINISHED"}
    assert "solved from 19 of 20" in capsys.readouterr().out
    cam = bc.read_camera(bpy.data.objects["cam07.calibrated"], bpy.context.scene)
    assert np.linalg.norm(cam.position_m - shot.camera.position_m) < 0.05  # as with 20 dots (above)
    bpy.context.scene.domino.max_missing_dots = 0
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    status = obj.domino.grid_status
    assert status.startswith("found 4x5") and "doubtful (std " in status and "own std" in status, status
    assert "not found" not in status
    for o in [o for o in bpy.data.objects if o.name.startswith("cam07.calibrated")]:
        bpy.data.objects.remove(o)
    assert bpy.ops.domino.calibrate_cameras() == {"FINISHED"}
    cam = bc.read_camera(bpy.data.objects["cam07.calibrated"], bpy.context.scene)
    assert np.linalg.norm(cam.position_m - shot.camera.position_m) < 0.05


def test_missing_dots_option_refuses_a_photo_with_a_hidden_dot_in_the_panel_and_from_blend(
    addon, photo_camera, tmp_path, capsys
):
    """The Calibrate panel's Missing Dots is calibrate's --max-missing: at 0 Find Grid and Calibrate refuse
    the photo with a hidden dot; `calibrate --from-blend` takes the .blend's value unless --max-missing
    is given; its default and limit are the command line's."""
    cv2 = importlib.import_module("cv2")
    holes = _mod(addon, "core.sim.synthetic.holes")
    calibrate = _mod(addon, "commands.calibrate")
    rna = bpy.context.scene.domino.bl_rna.properties["max_missing_dots"]
    assert (rna.default, rna.hard_min, rna.hard_max) == (calibrate.MAX_MISSING, 0, calibrate.MAX_MISSING_LIMIT)
    obj, shot = photo_camera
    cv2.imwrite(obj.domino.photo_path, holes.occluded_photo(shot, [1 * 5 + 2], rng=11).image)
    bpy.context.scene.domino.max_missing_dots = 0
    assert bpy.ops.domino.find_grid() == {"FINISHED"}
    assert obj.domino.grid_status.startswith("not found:"), obj.domino.grid_status
    assert "allow 1 missing dot: --max-missing 1 (the Calibrate panel's Missing Dots)" in obj.domino.grid_status
    assert "grid found in 0/1 photos" in capsys.readouterr().out
    assert bpy.ops.domino.calibrate_cameras() == {"FINISHED"}
    assert "cam07: grid not found: found 19 of 20 dots" in capsys.readouterr().out
    assert "cam07.calibrated" not in bpy.data.objects
    src = tmp_path / "site.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(src))
    bpy.ops.wm.read_homefile(use_empty=True)
    assert addon.cli.main(["calibrate", "--from-blend", str(src), "--out", str(tmp_path / "b0"), "--quiet"]) == 1
    capsys.readouterr()
    out = tmp_path / "b2"
    args = ["calibrate", "--from-blend", str(src), "--out", str(out), "--quiet", "--max-missing", "2"]
    assert addon.cli.main(args) == 0
    assert "solved from 19 of 20" in (out / "result.json").read_text()
