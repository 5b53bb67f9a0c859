"""Build the calibrated scene: one Blender camera per solved survey camera, its undistorted photo
as the camera background (so it lines up with the 3D floor and tiles), parameters and std on
the object, and the result JSON in a Text datablock. Save it atomically as a .blend.

**Ownership.** The add-on updates only the calibrated cameras it made, and knows them by a stored
reference, not by name: the scene's ID property ``domino_calibrated`` maps each photo entry name to
the calibrated camera object made for it (an object reference, which a Shift+D copy does not
share and which empties when the object is deleted). A camera the add-on did not make is never
overwritten: a calibrated camera is named as in result.json, or ``<name>.calibrated`` where that
name is taken. Everything is also written as custom properties (``domino_role``, ``domino_source``,
``domino_result``), so a .blend written without the add-on registered (``python -m domino_grid
calibrate``) is recognised when it is opened: :func:`adopt_file` (a load handler) fills the
``Object.domino`` fields from them.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import json
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import bpy

from ..core.calib.session import centre_std_mm
from . import cameras as bridge_cameras

RESULT_TEXT = "domino_result.json"
#: Custom property naming the survey camera (photo entry) a calibrated camera was made for.
SOURCE_KEY = "domino_source"
#: Custom property holding the camera's result entry (JSON).
RESULT_KEY = "domino_result"
#: Custom property: the digest of the photo the camera was calibrated from (a re-shoot changes it).
DIGEST_KEY = "domino_photo_digest"
#: Custom property with the object's role, readable without the add-on's properties.
ROLE_KEY = "domino_role"
#: Scene ID property: {photo entry name: calibrated camera object} (ownership by reference).
REGISTRY_KEY = "domino_calibrated"
#: Custom property on tiles a calibration made where the joint solve put them (never placements).
SOLVED_TILE_KEY = "domino_solved_tile"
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
    img = bpy.data.images.load(str(Path(photo_path).resolve()), check_existing=True)
    img.reload()  # a re-shot photo written to the same path
    data.show_background_images = True
    bg = data.background_images[0] if len(data.background_images) else data.background_images.new()
    bg.image = img
    bg.frame_method = "STRETCH"  # undistorted photo has the camera's own size and K
    bg.alpha = alpha
    bg.display_depth = "BACK"


# ----------------------------------------------------------------------------- ownership
def _registry(scene) -> dict:
    reg = scene.get(REGISTRY_KEY)
    return {} if reg is None else {k: reg[k] for k in reg.keys()}


def _register(scene, name: str, obj) -> None:
    if scene.get(REGISTRY_KEY) is None:
        scene[REGISTRY_KEY] = {}
    scene[REGISTRY_KEY][name] = obj


def own_calibrated_camera(scene, name: str):
    """The calibrated camera this add-on made for photo entry ``name`` in ``scene`` (by reference), or None."""
    obj = _registry(scene).get(name)
    if obj is None or obj.type != "CAMERA" or bpy.data.objects.get(obj.name) is not obj:
        return None
    return obj


def calibrated_cameras(scene) -> list:
    """The scene's calibrated cameras (role CALIBRATED_CAMERA, or its custom property)."""
    from .scene_site import role

    return [o for o in scene.objects if o.type == "CAMERA" and role(o) == "CALIBRATED_CAMERA"]


def entry_of(obj) -> dict | None:
    """The result entry a calibrated camera keeps (None: none or unreadable)."""
    raw = obj.get(RESULT_KEY)
    if not raw:
        return None
    try:
        e = json.loads(raw)
    except ValueError:
        return None
    return e if isinstance(e, dict) else None


def apply_entry(obj, entry: dict, solver: str | None = None) -> None:
    """The result entry onto the object: custom properties always, ``obj.domino`` fields when registered."""
    obj[ROLE_KEY] = "calibrated_camera"
    obj[SOURCE_KEY] = entry.get("name", obj.name)
    obj[RESULT_KEY] = json.dumps(entry)
    if solver:
        obj["domino_solver"] = solver
    d = getattr(obj, "domino", None)
    if d is None:
        return
    d.role = "CALIBRATED_CAMERA"
    d.calib_status = entry.get("status", "ok")
    d.calib_rms_px = float(entry.get("rms_px") or 0.0)
    d.calib_centre_std_mm = float(centre_std_mm(entry) or 0.0)
    d.calib_world_std_mm = float(entry.get("world_std_mm") or 0.0)
    d.calib_solver = solver or obj.get("domino_solver", "") or ""


def _free_name(name: str) -> str:
    if name not in bpy.data.objects:
        return name
    i = 1
    while f"{name}.calibrated{'' if i == 1 else i}" in bpy.data.objects:
        i += 1
    return f"{name}.calibrated{'' if i == 1 else i}"


def add_calibrated_camera(
    scene,
    name: str,
    cam,
    entry: dict,
    *,
    photo_path: str | None = None,
    collection=None,
    replace_own: bool = True,
    solver: str | None = None,
    digest: str | None = None,
):
    """Create (or update the one this add-on made for ``name``) the calibrated camera of photo entry ``name``.

    A same-named object the user made is never overwritten: the new camera gets a free name
    (``<name>.calibrated``). The scene's render settings are not touched.
    """
    obj = own_calibrated_camera(scene, name) if replace_own else None
    if obj is None:
        coll = collection or _collection(scene, CALIBRATED_COLLECTION)
        obj = bridge_cameras.create_camera(cam, _free_name(name), scene, collection=coll, render_settings=False)
    else:
        bridge_cameras.write_camera(cam, obj, scene, render_settings=False)
    obj.color = CALIBRATED_COLOUR
    obj.data.display_size = 0.3
    apply_entry(obj, dict(entry, name=entry.get("name", name)), solver)
    if digest is not None:
        obj[DIGEST_KEY] = digest
    _register(scene, name, obj)
    if photo_path:
        set_background_photo(obj, photo_path)
    return obj


def add_run_cameras(scene, run_, photos: dict | None = None, *, names=None, digests: dict | None = None) -> list:
    """A calibrated camera for every solved camera of a pipeline run (``names``: only these photo
    entries); photos: {name: undistorted photo path}. The result JSON is kept in the file (merged
    with the cameras not updated when ``names`` is given). Returns the camera objects."""
    photos, digests = photos or {}, digests or {}
    entries = {c["name"]: c for c in run_.result["cameras"]}
    solver = run_.result["summary"].get("solver")
    keep = None if names is None else set(names)
    objs = [
        add_calibrated_camera(
            scene,
            o.name,
            o.camera,
            entries[o.name],
            photo_path=str(photos[o.name]) if o.name in photos else None,
            solver=solver,
            digest=digests.get(o.name),
        )
        for o in run_.photos
        if o.status == "ok" and (keep is None or o.name in keep)
    ]
    store_result_text(run_.result, only=keep)
    return objs


def stored_result() -> dict | None:
    """The result JSON kept in the file (None: none or unreadable)."""
    txt = bpy.data.texts.get(RESULT_TEXT)
    if txt is None:
        return None
    try:
        d = json.loads(txt.as_string())
    except ValueError:
        return None
    return d if isinstance(d, dict) and isinstance(d.get("cameras"), list) else None


def store_result_text(result: dict, *, only=None) -> None:
    """Keep the result JSON in the .blend (Text datablock ``domino_result.json``).

    ``only``: names of the cameras this result updates; the kept result's other cameras stay (so the
    text describes every calibrated camera of the scene). None: replace it all.
    """
    if only is not None:
        old = stored_result()
        if old is not None:
            mine = [c for c in result["cameras"] if c.get("name") in only]
            names = {c["name"] for c in mine}
            others = [c for c in old["cameras"] if c.get("name") not in names]
            result = dict(result, cameras=others + mine)
    txt = bpy.data.texts.get(RESULT_TEXT) or bpy.data.texts.new(RESULT_TEXT)
    txt.clear()
    txt.write(json.dumps(result, indent=1))


def import_result(scene, result: dict, source: str) -> tuple[list, list[str]]:
    """Calibrated cameras for every ok camera of an imported result (JSON, OpenCV YAML, COLMAP).

    A camera this add-on made for the same name is updated. When the import carries no residuals
    (YAML, COLMAP) and the camera is the one already there (same model), its residuals and std are
    kept; a changed camera says it has none (imported). The kept result JSON gets the imported
    cameras, the others stay. Returns (objects, notes).
    """
    from ..core.geometry.camera_model import TsaiCamera

    objs, notes = [], []
    merged = []
    for entry in result["cameras"]:
        if entry.get("status") != "ok":
            continue
        if "pixel_size_mm" not in entry:
            K = entry["K_px"]
            entry = dict(entry, pixel_size_mm=[entry["f_mm"] / K[0][0], entry["f_mm"] / K[1][1]])
        cam = TsaiCamera.from_dict(entry)
        own = own_calibrated_camera(scene, entry["name"])
        old = entry_of(own) if own is not None else None
        solver = result.get("summary", {}).get("solver") or "imported"
        if entry.get("rms_px") is None and old is not None:
            same = _same_model(cam, old)
            if same:
                entry = dict(
                    entry, **{k: old[k] for k in ("rms_px", "max_px", "n_points", "std", "world_std_mm") if k in old}
                )
                solver = (own.get("domino_solver") if own is not None else None) or solver
            else:
                notes.append(f"{entry['name']}: updated from {source}, which has no residuals or std")
        objs.append(add_calibrated_camera(scene, entry["name"], cam, entry, solver=solver))
        merged.append(entry)
    store_result_text(dict(result, cameras=merged), only={e["name"] for e in merged})
    return objs, notes


def _same_model(cam, entry: dict) -> bool:
    import numpy as np

    from ..core.geometry.camera_model import TsaiCamera

    try:
        old = TsaiCamera.from_dict(entry)
    except (KeyError, TypeError, ValueError):
        return False
    a, b = np.asarray(cam.to_params(), float), np.asarray(old.to_params(), float)
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-7, atol=1e-9))


def adopt_file() -> int:
    """After a file is opened: the calibrated cameras written without the add-on's properties get them
    (role, residuals, std from their result entry; every calibrated camera's fields are refreshed from
    it, so an older file's values take today's meaning), and files from before ownership by reference
    get their registry (a camera made for a name is registered when it is the only one). Returns how
    many cameras were adopted."""
    n = 0
    for scene in bpy.data.scenes:
        reg = _registry(scene)
        by_source: dict[str, list] = {}
        for o in scene.objects:
            if o.type != "CAMERA":
                continue
            e = entry_of(o)
            if e is None:
                continue
            d = getattr(o, "domino", None)
            if d is not None:  # also files from before "centre ±" was the length of the x, y, z std
                n += d.role == "NONE"
                apply_entry(o, e)
            by_source.setdefault(o.get(SOURCE_KEY) or e.get("name", o.name), []).append(o)
        if scene.get(REGISTRY_KEY) is None:
            for name, objs in by_source.items():
                if len(objs) == 1 and name not in reg:
                    _register(scene, name, objs[0])
    return n


# ----------------------------------------------------------------------------- the calibrated .blend
@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """The process's standard output to /dev/null meanwhile, Python's and its descriptor's (Blender
    prints from C): saving prints "Info: Saved copy as <the temporary file>" there, where the
    command line's summary line comes first (docs/promises.md)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no descriptor 1 (a closed stdout)
        with contextlib.redirect_stdout(io.StringIO()):
            yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        _flush_c_stdout()  # the C library's buffer, while it still goes to /dev/null
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _flush_c_stdout() -> None:
    """fflush(NULL) of the C library Blender prints with (POSIX; elsewhere nothing)."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):
        pass


def save_blend_atomic(path) -> Path:
    """Save the current file to ``path`` via a temporary file in the same folder, then rename."""
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".blend", dir=str(path.parent))
    os.close(fd)
    try:
        with _quiet_stdout():
            bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, relative_remap=True, compress=True)
        os.replace(tmp, path)
    finally:
        for leftover in (tmp, tmp + "1"):
            if os.path.exists(leftover):
                os.unlink(leftover)
    return path


#: Custom property on a hand-held board's object: its ``board_pose`` id.
BOARD_KEY = "domino_board_pose"


def add_board_poses(scene, run_) -> list:
    """One object per hand-held board (``board_pose``) of a pipeline run where the joint solve put it
    (:func:`add_board_objects`, each sheet the size of the grid its photos saw)."""
    grids = {}
    for o in run_.photos:
        c = o.survey_photo
        if c.board_pose is not None and c.grid is not None:
            grids.setdefault(c.board_pose, c.grid)
    poses = [
        {"id": bp.id, "R_world_board": bp.R_world_board, "t_world_board_m": bp.t_world_board_m}
        for bp in getattr(run_.network, "board_poses", ()) or ()
    ]
    return add_board_objects(scene, poses, grids)


def board_grids_of_survey(path) -> dict:
    """{board pose id: GridSpec} of a survey file's photos of hand-held boards ({} when it cannot be read):
    the size of each board's sheet when a result is imported beside the survey it solved."""
    from ..core.errors import DominoError
    from ..core.io.survey import load_survey

    try:
        survey = load_survey(path, check_files=False, require_photos=False)
    except (DominoError, OSError, ValueError):
        return {}
    grids = {}
    for c in survey.photos:
        if c.board_pose is not None and c.grid is not None:
            grids.setdefault(c.board_pose, c.grid)
    return grids


def board_objects(scene) -> dict:
    """{board pose id: object} of the hand-held boards a calibration or an import put in the scene."""
    return {o[BOARD_KEY]: o for o in scene.objects if o.get(ROLE_KEY) == "board_pose" and o.get(BOARD_KEY)}


def add_board_objects(scene, board_poses, grids: dict) -> list:
    """An object per hand-held board pose, in the "Boards (as solved)" collection, with ``matrix_world``
    the board's pose (board frame -> world; z = 0 on the board; its local axes are the board frame of
    docs/file_format.md): a flat sheet covering its grid's dots (half a pitch beyond the outer dots) when
    ``grids`` has the pose's grid, else an Empty showing the board's axes. A board object already made
    for the id is updated (a re-run moves it, never adds a second one).

    Args:
        board_poses: result ``board_poses`` entries (``id``, ``R_world_board``, ``t_world_board_m``).
        grids: {board pose id: core GridSpec in the board's plane}.
    """
    import numpy as np

    from . import units

    coll = _collection(scene, "Boards (as solved)")
    mpb = units.metres_per_bu(scene)
    have = board_objects(scene)
    objs = []
    for bp in board_poses:
        grid = grids.get(bp["id"])
        name = f"board {bp['id']}"
        mesh = None
        if grid is not None:
            P = grid.points_world_m()[:, :2]
            pitch = min(float(np.hypot(*grid.row_step_m)), float(np.hypot(*grid.col_step_m)))
            lo, hi = P.min(axis=0) - pitch / 2, P.max(axis=0) + pitch / 2
            verts = [(lo[0] / mpb, lo[1] / mpb, 0.0), (hi[0] / mpb, lo[1] / mpb, 0.0)]
            verts += [(hi[0] / mpb, hi[1] / mpb, 0.0), (lo[0] / mpb, hi[1] / mpb, 0.0)]
            mesh = bpy.data.meshes.new(name)
            mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
        obj = have.get(bp["id"])
        if obj is not None and (obj.type == "MESH") != (mesh is not None):
            bpy.data.objects.remove(obj)  # a sheet now known (or no longer): made anew
            obj = None
        if obj is None:
            obj = bpy.data.objects.new(name, mesh)
            if mesh is None:
                obj.empty_display_type = "ARROWS"
                obj.empty_display_size = 0.1 / mpb
            coll.objects.link(obj)
        elif mesh is not None:
            old, obj.data = obj.data, mesh
            if old.users == 0:
                bpy.data.meshes.remove(old)
        M = np.eye(4)
        M[:3, :3] = np.asarray(bp["R_world_board"], float)
        M[:3, 3] = np.asarray(bp["t_world_board_m"], float)
        obj.matrix_world = bridge_cameras._to_matrix(units.matrix_world_m_to_bu(scene, M))
        obj[ROLE_KEY] = "board_pose"
        obj[BOARD_KEY] = bp["id"]
        objs.append(obj)
    return objs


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
            obj = bridge_cameras.create_camera(cam, f"{name}.planned", scene, collection=coll, render_settings=False)
            obj.color = PLANNED_COLOUR
            obj[ROLE_KEY] = "planned_camera"
            if getattr(obj, "domino", None) is not None:
                obj.domino.role = "PLANNED_CAMERA"
    if run_.network is not None:
        # the tiles where the joint solve says they lie: the calibrated cameras' photos line up with them
        from . import inspect_scene

        tiles = inspect_scene.add_step_tiles(
            scene, list(run_.network.placements), run_.survey.target, name="Tiles (as solved)"
        )
        for t in tiles:
            t[SOLVED_TILE_KEY] = True
    if run_.network is not None and getattr(run_.network, "board_poses", ()):
        add_board_poses(scene, run_)
    ok = [o for o in run_.photos if o.status == "ok"]
    if ok:
        scene.camera = own_calibrated_camera(scene, ok[0].name) or scene.camera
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
