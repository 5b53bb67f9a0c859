"""The survey a scene describes (``domino-survey/1`` dict): what *Calibrate* solves.

**Photo entries.** Every camera whose photo calibrates it (a PLANNED_CAMERA, or a camera of the
user's with a Photo set; never a camera a calibration or an import made) has one photo entry named
after the object: its Photo, Step and grid fields (Calibrate panel). A fixed camera that the plan
photographs in further steps also has one entry per further photo (``Object.domino.photo_entries``,
named ``<camera>.sNN`` as in survey.json).

**Cameras of the survey.** One per photo entry with a Photo: the sensor of the Blender camera
(:func:`bridge.scene_site.site_camera_from_object`: image size, pixel size, principal point, the
planned position as ``position_hint_m`` and the aim), the Nominal Lens (else the Blender lens), the
entry's step and grid, ``fit_principal_point`` from the Calibrate panel's Principal Point
(:func:`fit_principal_point`: Fit / Fixed for every photo, a note naming the photos whose own flag in the
plan's survey skeleton it overrides; Auto keeps the skeleton's flag, e.g. the plan's loop camera's, and
fits the others in the joint solve).
Fields the plan's survey skeleton gave the entry and the scene does not hold (``camera_id``,
``fixed_pose``, ...) are kept; the photos of a camera with further photos get its name as
``camera_id`` where the skeleton gives none, and ``fixed_pose`` when its *Fixed Mount* is on (a
stereo rig's camera; off: a camera moved by hand, its photos share the lens only, and only its own
photo gets the Blender camera's place as a hint). Its *Lens Model* gives ``lens_model``, its
*Pixel Aspect* ``fit_sx`` (Auto: left out).

**Hand-held boards and lab cameras.** A photo entry with a *Board Pose* id is a photo of a board held
somewhere unknown (``board_pose``: the photos of one id share the board's pose): its grid is in the
board's own plane, it needs no step, and it gets no ``position_hint_m`` / ``look_at_m`` /
``roll_deg`` (the Blender camera's place says nothing of where the camera is relative to the
board). A camera of the user's (not planned) with further photos or a board photo is a lab camera
(:func:`lab_camera`: a stereo rig's, one moved by hand around a sheet): none of its photos gets a
hint, and without a *Pixel Size* it is solved in pixel units (no ``pixel_size_mm``, no
``focal_length_mm``: its Blender sensor is a stand-in).

**Placements.** The planned tile objects of the step collections (tagged ``domino_plan_tile`` by
Plan Leapfrog; never the solved tiles a calibration or an imported result creates): id, kind, steps,
adjoins, surveyed and sigmas from the tile's stored placement, ``corner_m`` / ``yaw_deg`` from its
transform (a crew member who measured a survey tile moves its object to the measured pose); a tile
marked *Check Tile* (Tiles panel) is a measured tile held out of the solve (``check_only``).

**Refusals, per photo entry** (never a made-up grid): where the scene has placements, an entry with
no step (Step -1) or a step in which no tile lies is left out with a message naming the camera and
the Step field; the other entries are calibrated. Floats Blender keeps in float32 (the grid fields)
are read back as the exact values the plan stored while they still match them, else as the
shortest decimal with the same float32 value.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import bpy
import numpy as np

from ..core.errors import InputError
from ..core.io.survey import SURVEY_FORMAT, parse_survey, placement_to_dict, read_json
from ..core.target import DominoTarget
from . import scene_site

#: JSON {"step", "grid"} a plan stored on a camera object (or photo entry): the exact values.
GRID_KEY = "domino_grid"
#: Names of further photo entries of a fixed camera: ``<camera>.sNN``.
EXTRA_ENTRY_RE = re.compile(r"^(?P<camera>.+)\.s(?P<step>\d{2,})$")
_GRID_TOL_M = 2e-6


@dataclass(frozen=True)
class PhotoEntry:
    """One photo a camera object stands for (its own, or a further photo of a fixed camera)."""

    name: str  # survey camera name
    object_name: str  # the Blender camera object
    step: int  # -1: none
    grid: dict  # rows, cols, origin_m, row_step_m, col_step_m
    photo: str | None  # absolute path, None when no Photo is set
    main: bool  # the object's own entry (not a further photo)
    board_pose: str | None = None  # the hand-held board's pose id (None: the grid lies on the floor)


@dataclass
class SceneSurvey:
    """A survey dict built from a scene or a file, and what was left out of it.

    Attributes:
        survey: ``domino-survey/1`` dict with absolute ``image`` paths (see core.calib.session).
        entries: photo entries the survey's cameras come from (name -> entry; file cameras without a
            scene object are not listed).
        left_out: [(photo entry name, sentence naming the camera, the panel field and what to do)].
        notes: sentences for the report (not failures).
        scope: photo entry names the operator reports on (the denominator of "11 of 12").
        no_photo: entries in scope left out because no Photo is set.
    """

    survey: dict
    entries: dict[str, PhotoEntry] = field(default_factory=dict)
    left_out: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    scope: list[str] = field(default_factory=list)
    no_photo: list[str] = field(default_factory=list)

    @property
    def has_placements(self) -> bool:
        return bool(self.survey.get("placements"))


# ----------------------------------------------------------------------------- cameras and their photos
def is_calibrated_camera(obj) -> bool:
    """A camera a calibration or an imported result made (never a source of photos)."""
    from .result_scene import RESULT_KEY, SOURCE_KEY

    return scene_site.role(obj) == "CALIBRATED_CAMERA" or obj.get(SOURCE_KEY) is not None or bool(obj.get(RESULT_KEY))


def photo_cameras(scene) -> list:
    """Camera objects whose photos calibrate them: planned cameras, and the user's cameras with a Photo (their
    own, or one of their further photos')."""
    out = []
    for o in scene_site._objects_in_link_order(scene):
        if o.type != "CAMERA" or is_calibrated_camera(o):
            continue
        if scene_site.role(o) == "PLANNED_CAMERA" or has_photo(o):
            out.append(o)
    return out


def has_photo(obj) -> bool:
    """The camera object has a Photo set: its own, or one of its further photos'."""
    d = getattr(obj, "domino", None)
    return d is not None and (bool(d.photo_path) or any(e.photo_path for e in d.photo_entries))


def _f32_vec(v) -> list[float]:
    return [scene_site.f32(x) for x in v]


def _grid_of(holder, stored_raw) -> tuple[int, dict]:
    """(step, grid dict) of an object's domino props or a photo entry: the plan's exact values while the
    float32 fields still match them."""
    step = int(holder.step)
    grid = {
        "rows": int(holder.grid_rows),
        "cols": int(holder.grid_cols),
        "origin_m": _f32_vec(holder.grid_origin_m),
        "row_step_m": _f32_vec(holder.grid_row_step_m),
        "col_step_m": _f32_vec(holder.grid_col_step_m),
    }
    try:
        stored = json.loads(stored_raw) if stored_raw else None
    except ValueError:
        stored = None
    if isinstance(stored, dict) and isinstance(stored.get("grid"), dict) and stored.get("step") == step:
        g = stored["grid"]
        same = g.get("rows") == grid["rows"] and g.get("cols") == grid["cols"]
        for k in ("origin_m", "row_step_m", "col_step_m"):
            same = same and np.allclose(g.get(k, [np.nan] * 2), grid[k], rtol=1e-6, atol=_GRID_TOL_M)
        if same:
            grid = {k: g[k] for k in ("rows", "cols", "origin_m", "row_step_m", "col_step_m")}
    return step, grid


def store_grid(holder, step: int, grid, keep_on=None) -> None:
    """Set an object's domino props (or a photo entry's) Step and grid fields; the exact values are kept
    beside them on ``keep_on`` (the object; default ``holder``)."""
    g = grid if isinstance(grid, dict) else grid.to_dict()
    holder.step = int(step)
    holder.grid_rows, holder.grid_cols = int(g["rows"]), int(g["cols"])
    holder.grid_origin_m = tuple(g["origin_m"])
    holder.grid_row_step_m = tuple(g["row_step_m"])
    holder.grid_col_step_m = tuple(g["col_step_m"])
    (keep_on if keep_on is not None else holder)[GRID_KEY] = json.dumps({"step": int(step), "grid": g})


def _abs_photo(raw: str) -> str | None:
    if not raw:
        return None
    return os.path.abspath(bpy.path.abspath(raw))


def photo_entries(obj) -> list[PhotoEntry]:
    """The photo entries of a camera object: its own first, then its further photos (by step)."""
    d = obj.domino
    step, grid = _grid_of(d, obj.get(GRID_KEY))
    out = [PhotoEntry(obj.name, obj.name, step, grid, _abs_photo(d.photo_path), True, _board(d))]
    for e in sorted(d.photo_entries, key=lambda e: (e.step, e.name)):
        s, g = _grid_of(e, e.get(GRID_KEY))
        out.append(PhotoEntry(e.name, obj.name, s, g, _abs_photo(e.photo_path), False, _board(e)))
    return out


def _board(holder) -> str | None:
    return holder.board_pose.strip() or None


def all_photo_entries(scene) -> dict[str, PhotoEntry]:
    """{photo entry name: entry} over every camera of :func:`photo_cameras`."""
    return {e.name: e for o in photo_cameras(scene) for e in photo_entries(o)}


def selected_entry_names(context) -> tuple[list[str], list[str]]:
    """(photo entry names of the selected cameras, notes): a selected calibrated camera stands for the
    photo entry it was made from."""
    from .result_scene import SOURCE_KEY

    entries = all_photo_entries(context.scene)
    names, notes = [], []
    for o in context.selected_objects:
        if o.type != "CAMERA":
            continue
        if is_calibrated_camera(o):
            src = o.get(SOURCE_KEY)
            if src in entries:
                names.append(src)
            else:
                notes.append(f"{o.name}: a calibrated camera whose photo entry ({src}) is not in the scene: skipped")
            continue
        mine = [e.name for e in entries.values() if e.object_name == o.name]
        if not mine:
            notes.append(f"{o.name}: not a planned camera and no Photo set: skipped (set its Photo)")
        names.extend(mine)
    return list(dict.fromkeys(names)), notes


# ----------------------------------------------------------------------------- placements
def scene_placements(scene) -> list[dict]:
    """The planned tile objects of the step collections as survey placements (see the module docstring).

    Raises:
        InputError: two tile objects carry the same placement id (a copy of a planned tile).
    """
    by_id: dict[str, object] = {}
    out = []
    for o in scene_site.plan_tile_objects(scene):
        p = scene_site.placement_of(scene, o)
        if p.id in by_id:
            raise InputError(
                f"tiles '{by_id[p.id].name}' and '{o.name}' are both placement {p.id} (a copy of a planned "
                f"tile?): delete the copy, or give it its own id with Snap Tiles",
                path="scene",
            )
        by_id[p.id] = o
        d = placement_to_dict(p)
        if getattr(o, "domino", None) is not None and o.domino.check_tile:  # measured to check the result
            d.update(surveyed=True, check_only=True)
        out.append(d)
    return sorted(out, key=lambda d: d["id"])


def _stored_skeleton() -> dict | None:
    return scene_site.read_text_json(scene_site.SURVEY_TEXT)


def target_dict(scene, base: dict | None) -> dict:
    """The survey's ``target``: sizes and dot shape from the Tiles panel; the dot colour from the Calibrate panel, or
    (Auto) what the plan's survey, else the site, says, else detected."""
    t: DominoTarget = scene_site.target_from_scene(scene)
    pol = scene.domino.dot_polarity
    if pol not in ("light", "dark"):
        given = ((base or {}).get("target") or {}).get("dot_polarity")
        site = ((scene_site.read_text_json(scene_site.SITE_TEXT) or {}).get("target") or {}).get("dot_polarity")
        pol = given or site or "auto"
    d = {
        "tile_length_m": t.tile_length_m,
        "tile_width_m": t.tile_width_m,
        "dot_size_m": t.dot_size_m,
        "dot_polarity": pol,
    }
    if t.dot_shape != "square":  # the default: written only when it is not
        d["dot_shape"] = t.dot_shape
    return d


def fit_principal_point(scene, has_placements: bool, given: bool | None = None) -> bool:
    """The Calibrate panel's Principal Point option for one photo of a survey with or without placements.

    Fit and Fixed apply to every photo. Auto keeps the survey's own ``fit_principal_point`` where it gives one
    (``given``: the plan's survey skeleton fits it on a camera closing a loop, a survey file may say either),
    else fits it in the joint solve (the survey has placements and *Joint Solve* is on) and holds it for a
    camera solved alone.
    """
    mode = scene.domino.principal_point
    if mode == "FIT":
        return True
    if mode == "FIXED":
        return False
    return bool(given) if given is not None else has_placements and scene.domino.joint_solve


def _given_fit(cam: dict | None) -> bool | None:
    """A survey camera entry's own ``fit_principal_point`` (None: it says nothing)."""
    v = (cam or {}).get("fit_principal_point")
    return v if isinstance(v, bool) else None


def principal_point_overrides(scene, cams) -> list[tuple[str, bool]]:
    """The cameras of a survey (entry dicts) whose own ``fit_principal_point`` the Calibrate panel's explicit
    Fit or Fixed overrides: [(name, the survey's value)], in the survey's order (Auto overrides none)."""
    mode = scene.domino.principal_point
    if mode == "AUTO":
        return []
    fit = mode == "FIT"
    return [(c["name"], g) for c in cams if isinstance(c, dict) and (g := _given_fit(c)) is not None and g != fit]


def override_note(scene, overrides: list[tuple[str, bool]], whose: str = "the plan's survey") -> str | None:
    """One sentence naming the photos whose survey flag the Principal Point option overrides (None: none)."""
    if not overrides:
        return None
    mode = "Fit" if scene.domino.principal_point == "FIT" else "Fixed"
    names = [n for n, _ in overrides]
    shown = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    value = "true" if overrides[0][1] else "false"
    return (
        f"Principal Point {mode} overrides fit_principal_point: {value} of {whose} on {shown}"
        + (" (a camera closing the plan's loop)" if value == "true" and whose == "the plan's survey" else "")
        + ": set Principal Point to Auto (Calibrate panel) to keep the survey's own choice"
    )


def principal_point_row(scene) -> tuple[str, bool] | None:
    """The Calibrate panel's line under Principal Point about the plan's per-camera flags (the stored survey
    skeleton): (text, True when the option overrides them) or None when the plan sets none. Fit / Fixed name
    the photos whose flag they override; Auto names the photos the plan fits it on."""
    base = _stored_skeleton()
    cams = [c for c in (base or {}).get("cameras", []) if isinstance(c, dict) and isinstance(c.get("name"), str)]
    over = principal_point_overrides(scene, cams)
    if over:
        mode = "Fit" if scene.domino.principal_point == "FIT" else "Fixed"
        return f"{mode} overrides the plan's choice on {_names(n for n, _ in over)} (Auto keeps it)", True
    if scene.domino.principal_point != "AUTO":
        return None
    fitted = [c["name"] for c in cams if _given_fit(c) is True]
    return (f"Kept as the plan says on {_names(fitted)} (its loop)", False) if fitted else None


def _names(names, limit: int = 4) -> str:
    names = list(names)
    return ", ".join(names[:limit]) + (f" +{len(names) - limit} more" if len(names) > limit else "")


#: The survey fields a Blender camera's place and aim give (as hints, never as truth).
_HINT_FIELDS = ("position_hint_m", "position_hint_tolerance_m", "look_at_m", "roll_deg")


def lab_camera(obj) -> bool:
    """A camera of the user's (not a planned one) with further photos or a photo of a hand-held board (a
    Board Pose on one of its photo entries): a stereo rig's camera, a camera moved by hand around a sheet.
    Its Blender object stands for it: neither its place nor (without a Pixel Size) its sensor is measured."""
    if scene_site.role(obj) == "PLANNED_CAMERA":
        return False
    return len(obj.domino.photo_entries) > 0 or any(e.board_pose for e in photo_entries(obj))


def pixel_units(obj) -> bool:
    """The camera's survey entries leave ``pixel_size_mm`` out (docs/file_format.md, "Unknown pixel size"):
    a :func:`lab_camera` whose Pixel Size is not set (its Blender sensor width is made up: it must not
    scale the solve)."""
    return lab_camera(obj) and not all(v > 0 for v in obj.domino.pixel_size_mm)


def _camera_dict(scene, obj, entry: PhotoEntry, base: dict | None, fit_pp: bool) -> dict:
    sc = scene_site.site_camera_from_object(obj, scene)
    d = dict(base or {})
    for k in ("points_px", "points_sigma_px", "points_world_m", "image"):
        d.pop(k, None)
    nominal = obj.domino.focal_length_mm
    d.update(
        name=entry.name,
        image=entry.photo,
        image_size_px=list(sc.image_size_wh),
        pixel_size_mm=list(sc.pixel_size_mm),
        focal_length_mm=scene_site.f32(nominal) if nominal > 0 else float(sc.focal_length_mm),
        principal_point_px=list(sc.principal_point_or_centre_px),
        position_hint_m=list(sc.position_m),
        look_at_m=list(sc.look_at_m),
        roll_deg=float(sc.roll_deg),
        grid=dict(entry.grid),
    )
    if pixel_units(obj):  # no pixel size: no focal length in mm either (file_format.md)
        d.pop("pixel_size_mm", None)
        d.pop("focal_length_mm", None)
    if entry.board_pose is not None or lab_camera(obj):
        # a board's grid is in the board's plane and the board lies anywhere; a lab camera's object is a
        # stand-in: the Blender camera's place and aim say nothing of where the camera is
        for k in _HINT_FIELDS:
            d.pop(k, None)
    if entry.board_pose is not None:
        d["board_pose"] = entry.board_pose  # ... and needs no step
        d.pop("step", None)
    elif entry.step >= 0:
        d["step"] = entry.step
    else:
        d.pop("step", None)
    if obj.domino.lens_model == "KAPPA1_KAPPA2":
        d["lens_model"] = "kappa1_kappa2"
    aspect = {"FIT": True, "SQUARE": False}.get(obj.domino.pixel_aspect)
    if aspect is not None:
        d["fit_sx"] = aspect
    else:
        d.pop("fit_sx", None)
    if fit_pp:
        d["fit_principal_point"] = True
    else:
        d.pop("fit_principal_point", None)
    return d


_DEFAULT_GRID = {"rows": 4, "cols": 4, "origin_m": [0.0, 0.0], "row_step_m": [0.0, 0.382], "col_step_m": [0.51, 0.0]}


def scene_survey(scene, *, scope: list[str] | None = None) -> SceneSurvey:
    """The survey the scene describes (see the module docstring).

    Args:
        scene: the Blender scene.
        scope: photo entry names the caller reports on (default: every planned entry and every entry
            with a Photo); entries in scope without a Photo are left out with a note.

    Raises:
        InputError: a scene-wide problem (duplicate tile ids, no camera at all).
    """
    base = _stored_skeleton() or {}
    base_cams = {c.get("name"): c for c in base.get("cameras", []) if isinstance(c, dict)}
    base_pls = {p.get("id"): p for p in base.get("placements", []) if isinstance(p, dict)}
    placements = scene_placements(scene)
    for p in placements:  # sigmas the tile does not hold: the plan's survey skeleton's
        b = base_pls.get(p["id"]) or {}
        for k in ("sigma_m", "sigma_yaw_deg"):
            if k not in p and k in b:
                p[k] = b[k]
    steps = sorted({s for p in placements for s in p["steps"]})
    objs = {o.name: o for o in photo_cameras(scene)}
    entries = {e.name: e for o in objs.values() for e in photo_entries(o)}
    if not entries:
        raise InputError(
            "no camera to calibrate: import a site and plan it, or set a camera's Photo and grid (Calibrate panel)",
            path="scene",
        )
    if scope is None:
        scope = [n for n, e in entries.items() if e.photo or scene_site.role(objs[e.object_name]) == "PLANNED_CAMERA"]
    out = SceneSurvey(survey={}, entries=entries, scope=list(scope))
    cams = []
    noted: set[str] = set()
    in_scope = set(scope)
    for name, e in entries.items():
        obj = objs[e.object_name]
        if e.photo is None:
            if name in in_scope:
                out.left_out.append((name, f"{name}: no Photo set (set its Photo, or run Assign Photos)"))
                out.no_photo.append(name)
            continue
        if placements and e.step < 0 and e.board_pose is None:
            out.left_out.append(
                (
                    name,
                    f"{name}: Step is -1 (no leapfrog step) while the scene has planned tiles: set its Step and grid "
                    "(Calibrate panel) or run Plan Leapfrog; not calibrated against a made-up grid",
                )
            )
            continue
        if placements and e.board_pose is None and e.step not in steps:
            out.left_out.append(
                (
                    name,
                    f"{name}: Step {e.step} has no planned tile in this scene (steps with tiles: "
                    f"{_ranges(steps)}): fix its Step (Calibrate panel) or run Plan Leapfrog",
                )
            )
            continue
        if not placements and e.step < 0 and scene_site.role(obj) == "PLANNED_CAMERA" and e.grid == _DEFAULT_GRID:
            out.notes.append(
                f"{name}: its grid is the default one (dot (0, 0) at the world origin): check Rows, Columns "
                "and Dot (0, 0) in the Calibrate panel"
            )
        base_cam = base_cams.get(name)
        fit_pp = fit_principal_point(scene, bool(placements), _given_fit(base_cam))
        d = _camera_dict(scene, obj, e, base_cam, fit_pp)
        if (len(obj.domino.photo_entries) or obj.domino.fixed_mount) and "camera_id" not in d:
            d["camera_id"] = obj.name  # the photos of one camera share its intrinsics
        if obj.domino.fixed_mount:
            d["fixed_pose"] = True  # ... and, on a fixed mount, its pose
        if not e.main and not d.get("fixed_pose"):  # a camera moved by hand took it elsewhere: no hint
            for k in _HINT_FIELDS:
                d.pop(k, None)
        cams.append(d)
        if pixel_units(obj) and obj.domino.focal_length_mm > 0 and obj.name not in noted:
            noted.add(obj.name)
            out.notes.append(
                f"{obj.name}: its Nominal Lens is not used without a Pixel Size (Cameras panel): set the pixel "
                "size to give the lens in mm"
            )
    note = override_note(
        scene, principal_point_overrides(scene, [base_cams[c["name"]] for c in cams if c["name"] in base_cams])
    )
    if note:
        out.notes.append(note)
    if scene_site.stored_plan() is not None and not placements:
        out.notes.append(
            "the plan's tile objects are not in the scene: each camera is solved on its own grid (per-camera); "
            "run Plan Leapfrog again for the joint solve"
        )
    survey = {k: v for k, v in base.items() if k not in ("format", "target", "cameras", "placements")}
    survey.update(format=SURVEY_FORMAT, target=target_dict(scene, base), cameras=cams)
    if placements:
        survey["placements"] = placements
    out.survey = survey
    return out


def grid_survey(scene, names: list[str]) -> tuple[dict, list[str]]:
    """The photo entries ``names`` as the survey gives them to the grid finder (*Find Grid*): each one's
    camera entry (image, size, rows and columns, as :func:`scene_survey` writes it) and the scene's
    target, whatever its Step (the finder needs none). Returns (survey dict, the names without a Photo).
    """
    base = _stored_skeleton() or {}
    base_cams = {c.get("name"): c for c in base.get("cameras", []) if isinstance(c, dict)}
    entries = all_photo_entries(scene)
    cams, no_photo = [], []
    for name in names:
        e = entries.get(name)
        if e is None:
            continue
        if e.photo is None:
            no_photo.append(name)
            continue
        cams.append(_camera_dict(scene, bpy.data.objects[e.object_name], e, base_cams.get(name), False))
    return {"format": SURVEY_FORMAT, "target": target_dict(scene, base), "cameras": cams}, no_photo


def file_survey(scene, path, *, scope_names: list[str] | None = None) -> SceneSurvey:
    """A survey file (e.g. the plan's survey.json) with the photos it does not name taken from the scene.

    Every camera of the file keeps its ``image`` (made absolute) or ``points_px``; a camera with
    neither gets the Photo of the scene's photo entry of that name; ``fit_principal_point`` comes from
    the Calibrate panel's Principal Point (:func:`fit_principal_point`: Auto keeps the file's own flag,
    Fit / Fixed override it with a note naming the photos). Placements are the file's.

    Raises:
        InputError: the file is unreadable or invalid (names the file and the field).
    """
    path = os.path.abspath(os.fspath(path))
    data = read_json(path)
    parse_survey(data, path=path, check_files=False, require_photos=False)  # one message for a bad file
    base_dir = Path(path).parent
    entries = all_photo_entries(scene)
    out = SceneSurvey(survey={}, entries={})
    cams, overrides = [], []
    for c in data["cameras"]:
        c = dict(c)
        name = c["name"]
        out.scope.append(name)
        if c.get("image") is not None:
            img = Path(c["image"])
            c["image"] = str(img if img.is_absolute() else (base_dir / img))
        elif c.get("points_px") is None:
            e = entries.get(name)
            if e is None or e.photo is None:
                where = "the scene has no camera of that name" if e is None else f"the scene's {name} has no Photo"
                out.left_out.append(
                    (name, f"{name}: no photo ({Path(path).name} names none and {where}): set its Photo")
                )
                out.no_photo.append(name)
                continue
            c["image"] = e.photo
            out.entries[name] = e
        overrides.extend(principal_point_overrides(scene, [c]))
        if fit_principal_point(scene, bool(data.get("placements")), _given_fit(c)):
            c["fit_principal_point"] = True
        else:
            c.pop("fit_principal_point", None)
        cams.append(c)
    note = override_note(scene, overrides, Path(path).name)
    if note:
        out.notes.append(note)
    if scope_names is not None:
        out.scope = [n for n in out.scope if n in set(scope_names)]
    out.survey = dict(data, cameras=cams)
    return out


def _ranges(steps: list[int]) -> str:
    if not steps:
        return "none"
    out, start, prev = [], steps[0], steps[0]
    for s in steps[1:] + [None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if s is not None:
            start = prev = s
    return ", ".join(out)


# ----------------------------------------------------------------------------- the plan onto the cameras
def apply_plan_entries(scene, plan_cameras, skeleton: dict | None = None) -> list:
    """Step and grid of every planned photo entry onto its camera object (the Calibrate panel's fields).

    An entry named like a camera object is that camera's own photo; an entry whose ``camera_id`` (in the
    survey skeleton) or name (``<camera>.sNN``) names another camera object becomes one of that camera's
    further photos (``photo_entries``, marked ``planned``; the Photo already assigned to it is kept). The
    previous plan's further photos are replaced; those the user added by hand (Add Photos) are kept, with
    their own step and grid (:func:`is_planned_entry`), unless the new plan names a photo as one of them.
    Cameras the plan leaves out get Step -1. Returns the camera objects updated.

    Args:
        plan_cameras: the plan's planned photos (core.plan.leapfrog.PlannedPhoto: name, step, grid).
        skeleton: the survey skeleton (for ``camera_id``).
    """
    objs = {o.name: o for o in scene_site.planned_camera_objects(scene)}
    sk = {c.get("name"): c for c in (skeleton or {}).get("cameras", []) if isinstance(c, dict)}
    ids = {n: c.get("camera_id") for n, c in sk.items()}

    def grid_of(pc):  # the grid as the survey skeleton writes it (survey.json's values), else the plan's
        g = (sk.get(pc.name) or {}).get("grid")
        return g if isinstance(g, dict) else pc.grid.to_dict()

    extras: dict[str, list] = {}
    done = []
    for pc in plan_cameras:
        obj = objs.get(pc.name)
        if obj is not None:
            store_grid(obj.domino, pc.step, grid_of(pc), keep_on=obj)
            done.append(obj)
            continue
        owner = ids.get(pc.name)
        m = EXTRA_ENTRY_RE.match(pc.name)
        if owner not in objs and m is not None:
            owner = m.group("camera")
        if owner in objs:
            extras.setdefault(owner, []).append(pc)
    planned = {pc.name for pc in plan_cameras}
    for name, obj in objs.items():
        if name not in planned:
            obj.domino.step = -1
        coll = obj.domino.photo_entries
        kept = {e.name: e.photo_path for e in coll}
        new = {pc.name for pc in extras.get(name, [])}
        for i in reversed(range(len(coll))):  # the previous plan's photos go; those added by hand stay
            if is_planned_entry(obj, coll[i]) or coll[i].name in new:
                coll.remove(i)
        for pc in sorted(extras.get(name, []), key=lambda p: p.step):
            e = coll.add()
            e.name = pc.name
            e.planned = True
            store_grid(e, pc.step, grid_of(pc))
            e.photo_path = kept.get(pc.name, "")
        if any((sk.get(pc.name) or {}).get("fixed_pose") for pc in extras.get(name, [])):
            obj.domino.fixed_mount = True  # the plan's fixed camera: the panel shows it so
        if name in extras and obj not in done:
            done.append(obj)
    return done


def is_planned_entry(obj, entry) -> bool:
    """A further photo Plan Leapfrog made (a new plan replaces it), not one added by hand (Add Photos: kept).
    An entry of a .blend older than the mark (never set) is planned when named ``<camera>.sNN``."""
    if entry.is_property_set("planned"):
        return bool(entry.planned)
    m = EXTRA_ENTRY_RE.match(entry.name)
    return m is not None and m.group("camera") == obj.name


def hand_added_entries(scene) -> list[str]:
    """The further photos added by hand (Add Photos) to the scene's planned cameras (a re-plan keeps them)."""
    return [
        e.name
        for o in scene_site.planned_camera_objects(scene)
        for e in o.domino.photo_entries
        if not is_planned_entry(o, e)
    ]


def survey_from_objects(objs, scene, on_note: Callable[[str], None] | None = None):
    """The scene's survey (:func:`scene_survey`) with the photo entries of ``objs`` only, as a core Survey
    (``calibrate --from-blend``: the same survey the panel solves).

    Args:
        on_note: called with each of the survey's notes, the panel's report lines (e.g. the photos whose own
            ``fit_principal_point`` the Principal Point option overrides).

    Raises:
        InputError: none of ``objs`` has a usable photo entry (the reasons named), or the survey is invalid.
    """
    names = {e.name for o in objs if o.type == "CAMERA" for e in photo_entries(o)}
    ss = scene_survey(scene, scope=sorted(names))
    cams = [c for c in ss.survey["cameras"] if c["name"] in names]
    if not cams:
        why = "; ".join(w for n, w in ss.left_out if n in names) or "select at least one camera with a photo and a grid"
        raise InputError(why, path="scene")
    survey = parse_survey(dict(ss.survey, cameras=cams), path=None, check_files=True)
    for note in ss.notes if on_note is not None else ():
        on_note(note)
    return survey


#: How a verdict names the tolerance the Calibrate panel's *Tolerance* gave (result.json ``tolerance_source``).
TOLERANCE_OPTION = "the Calibrate panel's Tolerance"


def calibration_options(scene, *, polarity=None, sigma_px=None, per_camera=False, max_missing=None, tolerance_mm=None):
    """The Calibrate panel's solve options: (:class:`core.pipeline.PipelineOptions`, the verdict's
    tolerance in mm or None for its default, what gave it in words). A value given here (``calibrate
    --from-blend``'s command line) wins over the panel's: *Missing Dots*, *Joint Solve* (``per_camera``
    True turns it off), *Dot Std* (0: estimated from the residuals) and *Tolerance* (0: the default)."""
    from ..core.pipeline import PipelineOptions

    p = scene.domino
    opts = PipelineOptions(
        polarity=polarity,
        sigma_px=sigma_px if sigma_px is not None else (p.calib_sigma_px or None),
        joint=p.joint_solve and not per_camera,
        max_missing=p.max_missing_dots if max_missing is None else max_missing,
    )
    if tolerance_mm is not None:
        return opts, tolerance_mm, "--tolerance-mm"
    return opts, p.tolerance_mm or None, TOLERANCE_OPTION
