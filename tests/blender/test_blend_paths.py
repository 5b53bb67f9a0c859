"""The add-on's relative paths (photos, Site / Survey File, Output Folder) follow the .blend when it is
saved into another folder, as Blender's own image paths do (bridge/blend_paths.py)."""

import importlib
import os

import bpy


def _paths(scene, cam):
    d = cam.domino
    return {
        "photo": d.photo_path,
        "entry": d.photo_entries[0].photo_path,
        "out": scene.domino.output_dir,
        "survey": scene.domino.survey_path,
    }


def _resolved(values, blend_dir):
    return {k: os.path.normpath(bpy.path.abspath(v, start=blend_dir)) for k, v in values.items()}


def test_relative_paths_follow_save_as_and_save_copy(addon, tmp_path):
    for d in ("site/photos", "backup", "elsewhere/deep"):
        (tmp_path / d).mkdir(parents=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "site" / "plan.blend"))
    scene = bpy.context.scene
    cam = bpy.data.objects.new("cam00", bpy.data.cameras.new("cam00"))
    scene.collection.objects.link(cam)
    cam.domino.photo_path = "//photos/cam00.png"
    cam.domino.photo_entries.add().photo_path = "//photos/cam00.s03.png"
    scene.domino.output_dir = "//domino_out/"
    scene.domino.survey_path = str(tmp_path / "survey.json")  # absolute: left alone
    want = _resolved(_paths(scene, cam), str(tmp_path / "site"))

    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "backup" / "plan.blend"))
    got = _paths(scene, cam)
    assert got["photo"] == "//../site/photos/cam00.png" and got["out"] == "//../site/domino_out/"
    assert got["survey"] == str(tmp_path / "survey.json")
    assert _resolved(got, str(tmp_path / "backup")) == want

    # Save Copy: the copy names the same files; the open file keeps its own folder's paths
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "elsewhere" / "deep" / "copy.blend"), copy=True)
    assert _paths(scene, cam) == got and bpy.data.filepath == str(tmp_path / "backup" / "plan.blend")
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "elsewhere" / "deep" / "copy.blend"))
    scene, cam = bpy.context.scene, bpy.data.objects["cam00"]
    assert cam.domino.photo_path == "//../../site/photos/cam00.png"
    assert _resolved(_paths(scene, cam), str(tmp_path / "elsewhere" / "deep")) == want
    # the file saved as backup/plan.blend holds the rebased paths
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "backup" / "plan.blend"))
    assert _resolved(_paths(bpy.context.scene, bpy.data.objects["cam00"]), str(tmp_path / "backup")) == want
    # saving again in the same folder changes nothing
    before = _paths(bpy.context.scene, bpy.data.objects["cam00"])
    bpy.ops.wm.save_mainfile()
    assert _paths(bpy.context.scene, bpy.data.objects["cam00"]) == before


def test_rebase_relative(addon):
    bp = importlib.import_module(addon.__name__ + ".bridge.blend_paths")
    assert bp.rebase_relative("//photos/a.png", "/p/site", "/p/site/sub") == "//../photos/a.png"
    assert bp.rebase_relative("//out/", "/p/site", "/p") == "//site/out/"
    assert bp.rebase_relative("//", "/p/site", "/p/site") == "//"
    assert bp.rebase_relative("//../site/", "/p/backup", "/p/site") == "//"
    assert bp.rebase_relative("/abs/a.png", "/p/site", "/q") == "/abs/a.png"
    assert bp.rebase_relative("", "/p/site", "/q") == ""
