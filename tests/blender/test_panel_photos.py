"""A camera's many photos through the panel's buttons: Find Grid looks at every photo a camera holds (its own
and the further photos Add Photos gave it; issue 12 follow-up), with the same dots as `find-grid` and as
`calibrate` on the panel's survey; one photo whose grid is not found is named, the others kept."""

import importlib
import json
import pathlib

import bpy
import numpy as np
from _ui import draw_panels, op, view3d

SONY = pathlib.Path(__file__).resolve().parents[1] / "data" / "real_photos" / "sony_dsc_hx5v_square"


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _hand_held_camera(tmp_path, n_photos: int):
    """One camera moved by hand around a printed 4x3 sheet (the Sony set), its photos added with Add Photos."""
    bpy.ops.wm.read_homefile(use_empty=True)
    p = bpy.context.scene.domino
    p.tile_length_m, p.tile_width_m, p.dot_size_m = 0.12, 0.12, 0.03
    p.dot_polarity, p.output_dir = "dark", str(tmp_path / "out")
    obj = bpy.data.objects.new("frame01", bpy.data.cameras.new("frame01"))
    bpy.context.scene.collection.objects.link(obj)
    d = obj.domino
    d.image_width_px, d.image_height_px = 640, 480
    d.grid_rows, d.grid_cols = 4, 3
    d.grid_origin_m, d.grid_row_step_m, d.grid_col_step_m = (0.0, 0.0), (0.0, 0.06), (0.06, 0.0)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    files = [{"name": f"frame{k:02d}.jpg"} for k in range(1, n_photos + 1)]
    assert op("add_photos", directory=str(SONY), files=files) == {"FINISHED"}
    return obj


def test_find_grid_on_every_photo_of_a_camera(addon, tmp_path, capsys):
    obj = _hand_held_camera(tmp_path, 4)
    d = obj.domino
    assert [e.name for e in d.photo_entries] == ["frame02", "frame03", "frame04"]
    d.photo_entries["frame03"].grid_rows = 5  # this photo shows 4 rows: not found, the others kept
    capsys.readouterr()
    assert op("find_grid") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "grid found in 3/4 photos" in out, out
    missed = [line for line in out.splitlines() if "frame03: not found" in line]
    assert len(missed) == 1, out  # the photo named in one line
    assert d.grid_status.startswith("found 4x3 (dark dots)")
    assert d.photo_entries["frame02"].grid_status.startswith("found 4x3")
    assert d.photo_entries["frame04"].grid_status.startswith("found 4x3")
    assert d.photo_entries["frame03"].grid_status.startswith("not found:")
    assert all(e.grid_candidates > 0 for e in d.photo_entries)
    previews = tmp_path / "out" / "grid_previews"
    assert all((previews / f"frame{k:02d}.png").is_file() for k in range(1, 5))
    bg = obj.data.background_images[0]
    assert pathlib.Path(bg.image.filepath).name == "frame01.png"  # the camera's own photo's dots behind it
    with view3d():  # the panel shows each further photo's outcome
        log = draw_panels(bpy.context, ["DOMINO_PT_calibrate"])
    labels = [x[1] for x in log if x[0] == "label"]
    assert any("frame02: found 4x3" in t for t in labels) and any("frame03: Grid Not Found" in t for t in labels)

    # the same dots as `find-grid` on each photo, and as `calibrate` finds them on the panel's survey
    cli_json = tmp_path / "cli.json"
    args = ["find-grid", *(str(SONY / f"frame{k:02d}.jpg") for k in (1, 2, 4)), "--rows", "4", "--cols", "3"]
    args += ["--polarity", "dark", "--tile-length-m", "0.12", "--tile-width-m", "0.12", "--dot-size-m", "0.03"]
    assert addon.cli.main([*args, "--json", str(cli_json)]) == 0
    cli = {pathlib.Path(g["image"]).stem: g for g in json.loads(cli_json.read_text())}
    ss = _mod(addon, "bridge.scene_survey").scene_survey(bpy.context.scene)
    survey = _mod(addon, "core.io.survey").parse_survey(ss.survey, path=None)
    run_ = _mod(addon, "core.pipeline").calibrate_survey(survey)
    calib = {o.name: o for o in run_.cameras}
    for name in ("frame01", "frame02", "frame04"):
        panel = json.loads((previews / f"{name}.json").read_text())
        assert panel["found"] and panel["format"] == "domino-grid/1"
        np.testing.assert_array_equal(panel["points_px"], cli[name]["points_px"])
        np.testing.assert_array_equal(np.array(panel["points_px"]), calib[name].detection.points_px)
    assert calib["frame03"].status == "failed" and "grid not found" in calib["frame03"].error


def test_find_grid_names_a_missing_photo_and_keeps_the_others(addon, tmp_path, capsys):
    obj = _hand_held_camera(tmp_path, 3)
    obj.domino.photo_entries["frame02"].photo_path = str(tmp_path / "gone.jpg")
    capsys.readouterr()
    assert op("find_grid") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "grid found in 2/3 photos" in out and "frame02: " in out and "gone.jpg" in out, out
    assert obj.domino.photo_entries["frame03"].grid_status.startswith("found 4x3")
    assert not (tmp_path / "out" / "grid_previews" / "frame02.png").exists()
