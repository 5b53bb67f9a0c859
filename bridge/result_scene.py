"""Build the calibrated scene: one Blender camera per solved survey camera, its undistorted photo
as the camera background (so it lines up with the 3D floor and tiles), parameters and std on
the object, and the result JSON in a Text datablock. Save it atomically as a .blend.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import bpy

from . import cameras as bridge_cameras

RESULT_TEXT = "domino_result.json"
#: Custom property naming the survey camera a calibrated camera was made for.
SOURCE_KEY = "domino_source"
CALIBRATED_COLLECTION = "Calibrated cameras"
#: Colour of calibrated cameras in the viewport (object colour), planned ones are grey.
CALIBRATED_COLOUR = (0.1, 0.8, 0.3, 1.0)
PLANNED_COLOUR = (0.6, 0.6, 0.6, 1.0)


def _collection(scene, name: str):
    coll = bpy.data.collections.get(name)
    if coll is None:
        coll = bpy.data.collections.new(name)
    if coll.name not in scene.collection.children:
        scene.collection.children.link(coll)
    return coll


def set_background_photo(obj, photo_path: str, *, alpha: float = 0.85) -> None:
    """Show ``photo_path`` (already undistorted) behind the camera, stretched to its frame."""
    data = obj.data
    img = bpy.data.images.load(str(photo_path), check_existing=True)
    data.show_background_images = True
    bg = data.background_images[0] if len(data.background_images) else data.background_images.new()
    bg.image = img
    bg.frame_method = "STRETCH"  # undistorted photo has the camera's own size and K
    bg.alpha = alpha
    bg.display_depth = "BACK"


def _own_calibrated_camera(name: str):
    """The calibrated camera this add-on made earlier for survey camera ``name``, if any."""
    for obj in bpy.data.objects:
        if (
            obj.type == "CAMERA"
            and obj.get(SOURCE_KEY) == name
            and getattr(obj, "domino", None) is not None
            and obj.domino.role == "CALIBRATED_CAMERA"
        ):
            return obj
    return None


def add_calibrated_camera(
    scene, name: str, cam, entry: dict, *, photo_path: str | None = None, collection=None, replace_own: bool = True
):
    """Create (or update one this add-on created) the calibrated camera ``name``.

    A same-named object the user made is never overwritten: the new camera gets a free name.
    """
    obj = _own_calibrated_camera(name) if replace_own else None
    if obj is None and name in bpy.data.objects:
        base, i = name, 1
        while f"{base}.calibrated{'' if i == 1 else i}" in bpy.data.objects:
            i += 1
        name = f"{base}.calibrated{'' if i == 1 else i}"
    coll = collection or _collection(scene, CALIBRATED_COLLECTION)
    source_name = entry.get("name", name)
    if obj is None:
        obj = bridge_cameras.create_camera(cam, name, scene, collection=coll)
    else:
        bridge_cameras.write_camera(cam, obj, scene)
    obj.color = CALIBRATED_COLOUR
    obj.data.display_size = 0.3
    if getattr(obj, "domino", None) is not None:
        d = obj.domino
        d.role = "CALIBRATED_CAMERA"
        d.calib_status = entry.get("status", "ok")
        d.calib_rms_px = float(entry.get("rms_px") or 0.0)
        std = entry.get("std", {}).get("position_m")
        d.calib_centre_std_mm = float(max(std) * 1000.0) if std else 0.0
        d.calib_world_std_mm = float(entry.get("world_std_mm") or 0.0)
    obj[SOURCE_KEY] = source_name
    obj["domino_result"] = json.dumps(entry)
    if photo_path:
        set_background_photo(obj, photo_path)
    return obj


def add_run_cameras(scene, run_, photos: dict | None = None) -> list:
    """A calibrated camera for every solved camera of a pipeline run (photos: {name: undistorted
    photo path}); the result JSON is kept in the file. Returns the camera objects."""
    photos = photos or {}
    entries = {c["name"]: c for c in run_.result["cameras"]}
    objs = [
        add_calibrated_camera(
            scene, o.name, o.camera, entries[o.name], photo_path=str(photos[o.name]) if o.name in photos else None
        )
        for o in run_.cameras
        if o.status == "ok"
    ]
    store_result_text(run_.result)
    return objs


def store_result_text(result: dict) -> None:
    """Keep the result JSON in the .blend (Text datablock ``domino_result.json``)."""
    txt = bpy.data.texts.get(RESULT_TEXT) or bpy.data.texts.new(RESULT_TEXT)
    txt.clear()
    txt.write(json.dumps(result, indent=1))


def save_blend_atomic(path) -> Path:
    """Save the current file to ``path`` via a temporary file in the same folder, then rename."""
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".blend", dir=str(path.parent))
    os.close(fd)
    try:
        bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, relative_remap=True, compress=True)
        os.replace(tmp, path)
    finally:
        for leftover in (tmp, tmp + "1"):
            if os.path.exists(leftover):
                os.unlink(leftover)
    return path


def write_calibrated_blend(
    run_, path, *, photos: dict | None = None, planned: dict | None = None, reset: bool = True, decorate=None
) -> Path:
    """Build the calibrated scene from a pipeline run and save it to ``path`` (atomically).

    Args:
        run_: core.pipeline.PipelineRun.
        path: the .blend to write.
        photos: {camera name: undistorted photo path}; paths are stored relative to the .blend.
        planned: {name: TsaiCamera} planned cameras, added as ``<name>.planned`` (grey).
        reset: start from an empty file (headless use); False adds to the current scene.
        decorate: optional ``decorate(scene)`` adding more objects (site, tiles, overlays) before saving.
    """
    path = Path(path).resolve()
    if reset:
        bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    add_run_cameras(scene, run_, photos)
    if planned:
        coll = _collection(scene, "Planned cameras")
        for name, cam in planned.items():
            obj = bridge_cameras.create_camera(cam, f"{name}.planned", scene, collection=coll)
            obj.color = PLANNED_COLOUR
            if getattr(obj, "domino", None) is not None:
                obj.domino.role = "PLANNED_CAMERA"
    if run_.network is not None:
        # the tiles where the joint solve says they lie: the calibrated cameras' photos line up with them
        from . import inspect_scene

        inspect_scene.add_step_tiles(scene, list(run_.network.placements), run_.survey.target, name="Tiles (as solved)")
    ok = [o for o in run_.cameras if o.status == "ok"]
    if ok:
        scene.camera = bpy.data.objects.get(ok[0].name) or scene.camera
        bridge_cameras.apply_render_settings(scene, scene.camera)
    if decorate is not None:
        decorate(scene)
    for img in bpy.data.images:
        if img.filepath and not img.filepath.startswith("//"):
            try:
                img.filepath = "//" + os.path.relpath(bpy.path.abspath(img.filepath), path.parent)
            except ValueError:  # another drive (Windows): keep absolute
                pass
    return save_blend_atomic(path)
