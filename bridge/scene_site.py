"""The planning scene <-> core: the site read back from Blender objects, plan tiles, step display,

Size: over 800 lines on purpose: the one module that reads a site out of the scene and draws plan,
coverage and prediction back into it; both directions share the role lookups and the float32
round-trip, and operators/plan.py calls one function of it per operator.
coverage and prediction overlays.

Frames and units as in :mod:`core.geometry.conventions` (world metres, floor z = 0, +Z up) through
:mod:`bridge.units`. Values Blender keeps in float32 (scene properties, mesh vertices) are read
back as the shortest decimal that has the same float32 value (``1.0199999809`` -> ``1.02``), so a
site exported from the scene reads like the file it came from.

**Site from the scene** (:func:`site_from_scene`):

- floor: the FLOOR-role mesh (``obj.domino.role`` or the ``domino_role`` custom property that
  :func:`bridge.scene_plan.build_floor` sets). While its mesh is untouched (digest in
  ``domino_floor_m``) the stored polygon is returned exactly, moved by the object's transform;
  otherwise the outline of the mesh (boundary edges, or every edge when it has no face; the
  largest loop) in world XY.
- walls: every WALL-role mesh; an untouched :func:`bridge.scene_plan.build_walls` object gives its
  stored segments and height, any other mesh the edges lying at its lowest z (a wall drawn as a
  box gives both faces and the end caps) and its top as the wall height.
- planned cameras: PLANNED_CAMERA-role cameras in collection link order (the site's order after
  an import), through :func:`bridge.cameras.read_camera`: ``position_m`` the centre,
  ``look_at_m`` where the optical axis meets the floor (the camera position plus the unit axis
  when it does not point down), ``roll_deg`` the turn of the image x axis about the axis
  relative to :func:`core.geometry.transforms.look_at_cv`'s level x axis.
- inventory and target from ``Scene.domino``; the floorplan from the object with
  ``obj['domino_floorplan']`` (image path relative to the site file's folder); name, lattice and
  the dot polarity (when the Calibrate panel says "auto") from the site text the Import Site
  operator keeps (``domino_site.json``); a custom lattice from ``Scene.domino.lattice_*``.

**Plan in the scene**: :func:`build_plan_tiles` replaces the tiles made for an earlier plan (only
objects tagged ``domino_plan_tile``) by tile objects of every placement in "Step NN" collections
under "Plan tiles"; :func:`show_plan_step` shows one step, colours the tiles laid for it and
selects its camera(s). Hand-placed tiles (Add Tile, Fill Region) live in "Tiles" with ids
``h00``, ``h01`` ...
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.errors import InputError
from ..core.plan.coverage import FloorRaster, band_rgb, overlap_rgb
from ..core.plan.layout import KIND_SHAPE, Lattice, fill_region, polygon_area_m2, snap_placement, tile_cells
from ..core.plan.site import Floorplan, Inventory, Site, SiteCamera, site_from_dict, site_to_dict
from ..core.target import DominoTarget, Placement
from . import cameras as bridge_cameras
from . import inspect_scene, scene_plan, units

SITE_TEXT = "domino_site.json"  # same name as operators/site.py keeps the imported site under
PLAN_TEXT = "domino_plan.json"
SURVEY_TEXT = "domino_survey.json"
COVERAGE_TEXT = "domino_coverage.json"
PREDICTION_TEXT = "domino_prediction.json"

PLAN_COLLECTION = "Plan tiles"
PLAN_COLLECTION_KEY = "domino_plan_collection"
PLAN_TILE_KEY = "domino_plan_tile"
HAND_COLLECTION = "Tiles"
COVERAGE_COLLECTION = "Coverage"
COVERAGE_TAG = "coverage"
PREDICTION_TAG = "prediction"

#: Object colour of the tiles laid for the shown step (orange, as on the crew sheets) and of the others.
MOVED_RGBA = (1.0, 0.55, 0.0, 1.0)
PLAIN_RGBA = (1.0, 1.0, 1.0, 1.0)
SURVEYED_RGBA = inspect_scene.SURVEYED_RGBA  # the crew sheets' purple: measure this tile

_ROLE_FROM_KEY = {
    "floor": "FLOOR",
    "walls": "WALL",
    "wall": "WALL",
    "tile": "TILE",
    "calibrated_camera": "CALIBRATED_CAMERA",
    "planned_camera": "PLANNED_CAMERA",
}
_WALL_BOTTOM_TOL_M = 1e-4
_IDENTITY_TOL = 1e-9


# ----------------------------------------------------------------------------- small helpers
def f32(x: float) -> float:
    """The shortest decimal with the same float32 value as ``x`` (Blender stores float32)."""
    return float(str(np.float32(x)))


def _f32_array(a) -> np.ndarray:
    return np.vectorize(f32, otypes=[float])(np.asarray(a, dtype=float)) if np.size(a) else np.asarray(a, float)


def role(obj) -> str:
    """The Domino role of ``obj``: ``obj.domino.role`` or, when that is NONE, the ``domino_role`` custom property."""
    props = getattr(obj, "domino", None)
    r = props.role if props is not None else "NONE"
    if r == "NONE":
        r = _ROLE_FROM_KEY.get(str(obj.get(scene_plan.ROLE_KEY, "")).lower(), "NONE")
    return r


def set_planned_role(obj) -> None:
    """Make ``obj`` a planned camera (``obj.domino.role`` and the ``domino_role`` custom property)."""
    obj[scene_plan.ROLE_KEY] = "planned_camera"
    if getattr(obj, "domino", None) is not None:
        obj.domino.role = "PLANNED_CAMERA"


def _objects_in_link_order(scene) -> list:
    """Every object of the scene, child collections first (depth first, in link order), then the master's."""
    out, seen = [], set()

    def walk(coll):
        for child in coll.children:
            walk(child)
        for o in coll.objects:
            if o.name not in seen:
                seen.add(o.name)
                out.append(o)

    walk(scene.collection)
    return out


def _matrix_m(scene, obj) -> np.ndarray:
    return units.matrix_world_bu_to_m(scene, units.world_matrix_bu(obj))


def _is_identity(M: np.ndarray) -> bool:
    return bool(np.all(np.abs(M - np.eye(4)) <= _IDENTITY_TOL))


def _world_vertices_m(scene, obj) -> np.ndarray:
    me = obj.data
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    M = units.world_matrix_bu(obj)
    world_bu = co.reshape(-1, 3).astype(float) @ M[:3, :3].T + M[:3, 3]
    return world_bu * units.metres_per_bu(scene)


def _collection(scene, name: str, parent=None):
    return inspect_scene._collection(scene, name, parent)


def _text(name: str, data: dict) -> None:
    txt = bpy.data.texts.get(name) or bpy.data.texts.new(name)
    txt.clear()
    txt.write(json.dumps(data, indent=1))


def read_text_json(name: str) -> dict | None:
    """The JSON dict kept in Text datablock ``name`` (None when missing or not valid JSON)."""
    txt = bpy.data.texts.get(name)
    if txt is None:
        return None
    try:
        d = json.loads(txt.as_string())
    except ValueError:
        return None
    return d if isinstance(d, dict) else None


def _simplify_loop(p: np.ndarray, tol_m: float = 1e-7) -> np.ndarray:
    """Drop repeated and collinear vertices of a closed loop."""
    keep = []
    n = len(p)
    for k in range(n):
        a, b, c = p[k - 1], p[k], p[(k + 1) % n]
        if np.hypot(*(b - a)) < tol_m:
            continue
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) <= tol_m * max(np.hypot(*(c - a)), tol_m):
            continue
        keep.append(k)
    return p[keep] if len(keep) >= 3 else p


def mesh_outline_loops_m(scene, obj) -> list[np.ndarray]:
    """Closed outlines of a mesh object in world XY metres, largest area first.

    Boundary edges (used by exactly one face), or every edge of a mesh without faces, chained into
    loops; repeated and collinear vertices are dropped. Open chains and branching vertices end a
    loop. Each loop is counter-clockwise and starts at its lowest-index mesh vertex.
    """
    me = obj.data
    ne = len(me.edges)
    if ne == 0:
        return []
    ev = np.empty(2 * ne, dtype=np.int32)
    me.edges.foreach_get("vertices", ev)
    ev = ev.reshape(-1, 2)
    if len(me.polygons):
        le = np.empty(len(me.loops), dtype=np.int32)
        me.loops.foreach_get("edge_index", le)
        ev = ev[np.bincount(le, minlength=ne) == 1]
    xy = _world_vertices_m(scene, obj)[:, :2]
    nbr: dict[int, list[int]] = {}
    for a, b in ev:
        nbr.setdefault(int(a), []).append(int(b))
        nbr.setdefault(int(b), []).append(int(a))
    used, loops = set(), []
    for start in nbr:
        if start in used or len(nbr[start]) != 2:
            continue
        loop, prev, cur = [start], None, start
        used.add(start)
        while True:
            nxt = [v for v in nbr[cur] if v != prev]
            if len(nbr[cur]) != 2 or not nxt:
                loop = None
                break
            prev, cur = cur, nxt[0]
            if cur == start:
                break
            if cur in used:
                loop = None
                break
            used.add(cur)
            loop.append(cur)
        if loop and len(loop) >= 3:
            if polygon_area_m2(xy[loop]) < 0:
                loop = loop[::-1]
            k = int(np.argmin(loop))
            loops.append(_simplify_loop(xy[loop[k:] + loop[:k]]))
    return sorted(loops, key=lambda p: -abs(polygon_area_m2(p)))


# ----------------------------------------------------------------------------- site from the scene
def floor_object(scene):
    """The scene's FLOOR-role mesh (the largest when there are several), or None."""
    floors = [o for o in scene.objects if o.type == "MESH" and role(o) == "FLOOR"]
    if len(floors) > 1:
        floors.sort(key=lambda o: -max([abs(polygon_area_m2(p)) for p in mesh_outline_loops_m(scene, o)] or [0.0]))
    return floors[0] if floors else None


def _stored_geometry(obj, key: str) -> dict | None:
    """The exact geometry the add-on stored on ``obj`` when it built it, while its mesh is untouched."""
    raw = obj.get(key)
    if not raw:
        return None
    try:
        stored = json.loads(raw)
    except ValueError:
        return None
    if isinstance(stored, dict) and stored.get("mesh") == scene_plan.mesh_fingerprint(obj.data):
        return stored
    return None


def floor_polygon_m(scene, obj) -> np.ndarray:
    """(N, 2) world XY floor polygon of a floor object (see the module docstring)."""
    stored = _stored_geometry(obj, scene_plan.FLOOR_KEY)
    if stored is not None:
        p = np.asarray(stored["floor_m"], dtype=float)
        M = _matrix_m(scene, obj)
        if _is_identity(M):
            return p
        return (np.column_stack([p, np.zeros(len(p))]) @ M[:3, :3].T + M[:3, 3])[:, :2]
    loops = mesh_outline_loops_m(scene, obj)
    if not loops:
        raise InputError(
            f"the floor object '{obj.name}' has no outline: give it a face (or a closed loop of "
            "edges) covering the floor",
            path="scene",
        )
    return _f32_array(loops[0])


def walls_from_scene(scene) -> tuple[np.ndarray, float | None]:
    """All wall segments (K, 2, 2) of the scene's WALL-role meshes and their top height (None: no height)."""
    segs, tops = [], []
    for obj in scene.objects:
        if obj.type != "MESH" or role(obj) != "WALL":
            continue
        stored = _stored_geometry(obj, scene_plan.WALLS_KEY)
        if stored is not None:
            w = np.asarray(stored["walls_m"], dtype=float).reshape(-1, 2, 2)
            h = float(stored["height_m"])
            M = _matrix_m(scene, obj)
            if not _is_identity(M):
                p = np.column_stack([w.reshape(-1, 2), np.zeros(2 * len(w))]) @ M[:3, :3].T + M[:3, 3]
                w = p[:, :2].reshape(-1, 2, 2)
                h = float(M[2, 2] * h + M[2, 3])
            segs.append(w)
            tops.append(h)
            continue
        v = _world_vertices_m(scene, obj)
        if not len(v):
            continue
        ne = len(obj.data.edges)
        ev = np.empty(2 * ne, dtype=np.int32)
        obj.data.edges.foreach_get("vertices", ev)
        ev = ev.reshape(-1, 2)
        z0 = v[:, 2].min()
        low = np.abs(v[:, 2] - z0) <= _WALL_BOTTOM_TOL_M
        ev = ev[low[ev[:, 0]] & low[ev[:, 1]]]
        w = v[ev][:, :, :2]
        w = w[np.hypot(*(w[:, 1] - w[:, 0]).T) > 1e-6]
        if len(w):
            segs.append(_f32_array(w))
        top = float(v[:, 2].max())
        if top > 1e-3:
            tops.append(f32(top))
    walls = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
    return walls, (max(tops) if tops else None)


def planned_camera_objects(scene) -> list:
    """PLANNED_CAMERA-role camera objects in collection link order (a site import links them in its order)."""
    return [o for o in _objects_in_link_order(scene) if o.type == "CAMERA" and role(o) == "PLANNED_CAMERA"]


def roll_deg_of(R_cam_world: np.ndarray) -> float:
    """Turn of the image x axis about the optical axis, relative to :func:`core.geometry.transforms.look_at_cv`
    with roll 0 (right-handed about the OpenCV +z), degrees."""
    R = np.asarray(R_cam_world, dtype=float)
    z = R[2]
    x0 = np.cross(z, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(x0) < 1e-9:
        x0 = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    roll = math.degrees(math.atan2(float(R[0] @ y0), float(R[0] @ x0)))
    return 0.0 if abs(roll) < 1e-9 else roll


def site_camera_from_object(obj, scene) -> SiteCamera:
    """A planned camera object as a :class:`SiteCamera` (see the module docstring)."""
    from ..core.geometry.conventions import image_centre_px

    cam = bridge_cameras.read_camera(obj, scene)
    c = cam.position_m
    axis = cam.R_cam_world[2]
    look = c + axis
    if axis[2] < -1e-9 and -c[2] / axis[2] < 1e4:
        look = c + (-c[2] / axis[2]) * axis
        look[2] = 0.0
    pp = np.asarray(cam.principal_point_px, dtype=float)
    centre = np.asarray(image_centre_px(cam.image_size_wh), dtype=float)
    dx, dy = cam.pixel_size_mm
    return SiteCamera(
        name=obj.name,
        position_m=tuple(c),
        look_at_m=tuple(look),
        roll_deg=roll_deg_of(cam.R_cam_world),
        image_size_wh=tuple(cam.image_size_wh),
        pixel_size_mm=(dx / cam.sx, dy),
        focal_length_mm=float(cam.f_mm),
        principal_point_px=None if np.all(np.abs(pp - centre) < 1e-4) else tuple(pp),
        kappa1_per_mm2=float(cam.kappa1_per_mm2),
    )


def floorplan_from_scene(scene) -> tuple[Floorplan | None, str]:
    """(floorplan, base_dir): the floorplan reference with its image relative to ``base_dir`` (the site
    file's folder when Scene.domino.site_path is set, else the image's)."""
    objs = [o for o in scene.objects if o.get("domino_floorplan") is not None]
    if not objs:
        return None, ""
    fp = objs[0]["domino_floorplan"]
    image = os.path.abspath(bpy.path.abspath(str(fp["image"])))
    site_path = scene.domino.site_path
    base = os.path.dirname(os.path.abspath(bpy.path.abspath(site_path))) if site_path else os.path.dirname(image)
    try:
        rel = os.path.relpath(image, base)
    except ValueError:  # another drive (Windows)
        rel = image
    return Floorplan(rel, float(fp["pixels_per_m"]), tuple(float(x) for x in fp["origin_px"])), base


def target_from_scene(scene) -> DominoTarget:
    """Tile and dot sizes and the dot shape from Scene.domino; the polarity from the Calibrate panel, else the
    site text, else light."""
    p = scene.domino
    pol = p.dot_polarity
    if pol not in ("light", "dark"):
        pol = ((read_text_json(SITE_TEXT) or {}).get("target") or {}).get("dot_polarity", "light")
    return DominoTarget(f32(p.tile_length_m), f32(p.tile_width_m), f32(p.dot_size_m), pol, p.dot_shape)


def _lattice_fields(scene) -> tuple[tuple[float, float] | None, float]:
    p = scene.domino
    if p.lattice_custom:
        return (f32(p.lattice_origin_m[0]), f32(p.lattice_origin_m[1])), f32(p.lattice_yaw_deg)
    lat = (read_text_json(SITE_TEXT) or {}).get("lattice") or {}
    origin = lat.get("origin_m")
    return (tuple(float(x) for x in origin) if origin is not None else None), float(lat.get("yaw_deg", 0.0))


def lattice_from_scene(scene) -> Lattice:
    """The dot lattice tiles snap to: the site's (custom, from the site text, or on the floor's corner).

    Without a floor, tile corners line up with the world origin.
    """
    target = target_from_scene(scene)
    origin, yaw = _lattice_fields(scene)
    if origin is not None:
        return Lattice(origin, yaw, target)
    fl = floor_object(scene)
    if fl is None:
        return Lattice.for_floor(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), target, yaw)
    return Lattice.for_floor(floor_polygon_m(scene, fl), target, yaw)


def _unprefixed(exc: InputError) -> str:
    msg = str(exc)
    for pre in ((f"{exc.path}: " if exc.path else ""), (f"field '{exc.field}': " if exc.field else "")):
        if pre and msg.startswith(pre):
            msg = msg[len(pre) :]
    return msg


def site_from_scene(scene, *, require_cameras: bool = True) -> Site:
    """The site the scene shows (see the module docstring), validated like a site file.

    Raises:
        InputError: no floor, no planned camera (with ``require_cameras``) or an invalid value; the
            message names the object and what to change.
    """
    fl = floor_object(scene)
    if fl is None:
        raise InputError("no floor: import a site or mark a mesh as Floor (Site panel, Role)", path="scene")
    floor = floor_polygon_m(scene, fl)
    walls, top = walls_from_scene(scene)
    text = read_text_json(SITE_TEXT) or {}
    height = top if top is not None else float(text.get("wall_height_m", 2.5))
    cam_objs = planned_camera_objects(scene)
    if require_cameras and not cam_objs:
        raise InputError("no planned cameras: import a site or add planned cameras (Cameras panel)", path="scene")
    cams = tuple(site_camera_from_object(o, scene) for o in cam_objs)
    p = scene.domino
    inventory = Inventory(
        dotted=p.inventory_dotted,
        blank=p.inventory_blank,
        half_length=p.inventory_half_length,
        half_width=p.inventory_half_width,
    )
    floorplan, base_dir = floorplan_from_scene(scene)
    origin, yaw = _lattice_fields(scene)
    name = text.get("name", "") if isinstance(text.get("name", ""), str) else ""
    site = Site(
        floor_m=floor,
        walls_m=walls,
        cameras=cams,
        inventory=inventory,
        target=target_from_scene(scene),
        wall_height_m=height,
        floorplan=floorplan,
        lattice_origin_m=origin,
        lattice_yaw_deg=yaw,
        name=name,
        base_dir=base_dir,
    )
    if cams:
        try:
            site_from_dict(site_to_dict(site), path="scene")
        except InputError as exc:
            field = exc.field or ""
            m = re.match(r"cameras\[(\d+)\](.*)", field)
            if m:
                field = f"camera '{cams[int(m.group(1))].name}'{m.group(2)}"
            elif field.startswith("floor_m"):
                field = f"floor '{fl.name}'"
            raise InputError(_unprefixed(exc), path="scene", field=field) from None
    return site


def remember_site(scene, site: Site) -> None:
    """Keep ``site`` as the scene's site text (name, lattice, polarity, wall height survive a round trip).

    The Import Site operator keeps the file's text itself; call this after
    ``import_site_into_scene`` when importing a site from code.
    """
    _text(SITE_TEXT, site_to_dict(site))


# ----------------------------------------------------------------------------- tiles
def _tile_json(obj) -> dict:
    return json.loads(obj[scene_plan.PLACEMENT_KEY])


def _tile_target(d: dict) -> DominoTarget:
    t = d.get("target") or {}
    return DominoTarget(
        t.get("tile_length_m", 1.020),
        t.get("tile_width_m", 0.764),
        t.get("dot_size_m", 0.216),
        t.get("dot_polarity", "light"),
    )


def placement_of(scene, obj) -> Placement:
    """The placement a tile object shows now (its pose from matrix_world, the rest from its property)."""
    d = _tile_json(obj)
    M = _matrix_m(scene, obj)
    xy = M[:2, 3]
    yaw = math.degrees(math.atan2(M[1, 0], M[0, 0]))
    corner0 = np.asarray(d["corner_m"], dtype=float)
    if np.all(np.abs(xy - corner0) <= scene_plan._POS_TOL_M + scene_plan._POS_REL * np.abs(corner0)):
        xy = corner0
    if abs((yaw - float(d["yaw_deg"]) + 180.0) % 360.0 - 180.0) <= scene_plan._YAW_TOL_DEG:
        yaw = float(d["yaw_deg"])
    return Placement(
        id=d["id"],
        kind=d["kind"],
        corner_m=tuple(map(float, xy)),
        yaw_deg=yaw,
        steps=tuple(d.get("steps", ())),
        adjoins=tuple(d.get("adjoins", ())),
        surveyed=bool(d.get("surveyed", False)),
        check_only=bool(d.get("check_only", False)),
        sigma_m=d.get("sigma_m"),
        sigma_yaw_deg=d.get("sigma_yaw_deg"),
    )


def write_tile(scene, obj, placement: Placement) -> None:
    """Move a tile object to ``placement`` and store it (read back exactly by read_tiles)."""
    obj[scene_plan.PLACEMENT_KEY] = scene_plan._placement_json(placement, _tile_target(_tile_json(obj)))
    scene_plan._set_tile_pose(obj, scene, placement)


def new_tile_id(scene, prefix: str = "h", taken: set | None = None) -> str:
    """The first ``h00``, ``h01``, ... used by no tile id and no object name."""
    used = set(taken or ())
    used |= {o.name for o in bpy.data.objects}
    used |= {_tile_json(o)["id"] for o in scene_plan.tile_objects(scene)}
    n = 0
    while f"{prefix}{n:02d}" in used:
        n += 1
    return f"{prefix}{n:02d}"


def add_hand_tile(scene, placement: Placement, target: DominoTarget):
    """A hand-placed tile object in the "Tiles" collection (name = id)."""
    coll = _collection(scene, HAND_COLLECTION)
    name = placement.id if placement.id not in bpy.data.objects else None
    if name is None:
        k = 1
        while f"{placement.id}.{k:03d}" in bpy.data.objects:
            k += 1
        name = f"{placement.id}.{k:03d}"
    return scene_plan.build_tile(scene, placement, target, collection=coll, name=name)


def snap_tile(scene, obj, lattice: Lattice, new_id: str | None = None) -> tuple[Placement, float]:
    """Snap a tile object onto the lattice; returns (placement, how far its centre moved in metres).

    Raises:
        ValueError: the tile is turned about 90 degrees from the lattice.
    """
    p = placement_of(scene, obj)
    s = snap_placement(lattice, p)
    if new_id is not None:
        s = Placement(
            id=new_id,
            kind=s.kind,
            corner_m=s.corner_m,
            yaw_deg=s.yaw_deg,
            steps=s.steps,
            adjoins=s.adjoins,
            surveyed=s.surveyed,
            check_only=s.check_only,
            sigma_m=s.sigma_m,
            sigma_yaw_deg=s.sigma_yaw_deg,
        )
    t = lattice.target
    moved = float(np.linalg.norm(s.outline_world_m(t).mean(axis=0) - p.outline_world_m(t).mean(axis=0)))
    write_tile(scene, obj, s)
    return s, moved


def hand_tile_cells(scene, lattice: Lattice) -> set:
    """Lattice cells (i, j) covered by the hand-placed tiles that lie on the lattice."""
    cells = set()
    for o in scene_plan.tile_objects(scene):
        if o.get(PLAN_TILE_KEY):
            continue
        p = placement_of(scene, o)
        try:
            i, j = lattice.anchor_of(p, tol_m=0.005)
        except ValueError:
            continue
        cells.update(tile_cells(KIND_SHAPE[p.kind], i, j))
    return cells


def fill_hand_tiles(scene, lattice_map, region_m, kind: str, fill_edges: bool) -> list:
    """Fill a region with hand-placed tiles (:func:`core.plan.layout.fill_region`), skipping cells that
    hand-placed tiles already cover; returns the new objects."""
    lat = lattice_map.lattice
    occupied = hand_tile_cells(scene, lat)
    objs, taken = [], set()
    for p in fill_region(lattice_map, region_m, kind=kind, fill_edges=fill_edges, id_prefix="f"):
        i, j = lat.anchor_of(p)
        cells = set(tile_cells(KIND_SHAPE[p.kind], i, j))
        if cells & occupied:
            continue
        occupied |= cells
        pid = new_tile_id(scene, taken=taken)
        taken.add(pid)
        q = Placement(id=pid, kind=p.kind, corner_m=p.corner_m, yaw_deg=p.yaw_deg)
        objs.append(add_hand_tile(scene, q, lat.target))
    return objs


# ----------------------------------------------------------------------------- plan
def plan_collection(scene):
    """The scene's "Plan tiles" collection (created when missing)."""
    for coll in scene.collection.children_recursive:
        if coll.get(PLAN_COLLECTION_KEY):
            return coll
    coll = bpy.data.collections.new(PLAN_COLLECTION)
    coll[PLAN_COLLECTION_KEY] = True
    scene.collection.children.link(coll)
    return coll


def plan_tile_objects(scene) -> list:
    """Tile objects made for the plan (tagged ``domino_plan_tile``)."""
    return [o for o in scene_plan.tile_objects(scene) if o.get(PLAN_TILE_KEY)]


def build_plan_tiles(scene, plan) -> list:
    """Tile objects for every placement of a :class:`core.plan.leapfrog.Plan`, one "Step NN" collection per
    step under "Plan tiles" (a tile lying through several steps is linked to each).

    Tiles made for an earlier plan are reused (same id) or deleted, and the old step collections
    removed (any other object in them moves to "Plan tiles"); no other object is touched.
    """
    coll = plan_collection(scene)
    new_ids = {p.id for p in plan.placements}
    keep = {}
    for o in plan_tile_objects(scene):
        for c in list(o.users_collection):
            c.objects.unlink(o)
        pid = _tile_json(o)["id"]
        if pid in new_ids and pid not in keep:
            keep[pid] = o
        else:
            bpy.data.objects.remove(o, do_unlink=True)
    for child in list(coll.children):
        if child.get(scene_plan.STEP_KEY) is None:
            continue
        for o in list(child.objects):
            if o.name not in coll.objects:
                coll.objects.link(o)
        bpy.data.collections.remove(child)
    objs = []
    for p in plan.placements:
        old = keep.get(p.id)
        if old is not None:
            name = old.name
        elif p.id not in bpy.data.objects:
            name = p.id
        else:
            k = 1
            while f"{p.id}.plan{k}" in bpy.data.objects:
                k += 1
            name = f"{p.id}.plan{k}"
        first = scene_plan._step_collection(coll, p.steps[0]) if p.steps else coll
        obj = scene_plan.build_tile(scene, p, plan.target, collection=first, name=name)
        for s in p.steps[1:]:
            scene_plan._link(obj, scene_plan._step_collection(coll, s), scene)
        obj[PLAN_TILE_KEY] = True
        obj.color = SURVEYED_RGBA if p.surveyed else PLAIN_RGBA
        objs.append(obj)
    return objs


def apply_plan_to_cameras(scene, plan, skeleton: dict | None = None) -> list:
    """Step and grid of every planned photo on its camera's Object.domino (the Calibrate panel's fields);
    unplanned cameras get step -1; further photos of fixed cameras become photo entries
    (:func:`bridge.scene_survey.apply_plan_entries`). Returns the cameras updated."""
    from .scene_survey import apply_plan_entries

    return apply_plan_entries(scene, plan.photos, skeleton)


def store_plan(plan_dict: dict, survey_dict: dict) -> None:
    """Keep plan.json and the survey skeleton in Text datablocks (saved with the .blend)."""
    _text(PLAN_TEXT, plan_dict)
    _text(SURVEY_TEXT, survey_dict)


def stored_plan() -> dict | None:
    """The plan dict kept by :func:`store_plan`, or None."""
    d = read_text_json(PLAN_TEXT)
    return d if d is not None and isinstance(d.get("steps"), list) else None


def show_plan_step(scene, step: int | None, plan_dict: dict, *, view_layer=None) -> dict:
    """Show only the tiles of ``step`` (None: every step), mark the tiles laid for it and select its cameras.

    The tiles laid for the step get the object colour ``MOVED_RGBA`` (Solid shading, Color: Object),
    a wireframe overlay and their id shown in the viewport; nothing of this renders.

    Args:
        step: step index into ``plan_dict["steps"]``, or None.
        plan_dict: plan.json content (:func:`stored_plan`).
        view_layer: where to select the cameras (None: do not change the selection).

    Returns:
        {"cameras": [...], "moved": [...], "lifted": [...], "tiles": n shown}.
    """
    scene_plan.show_step(scene, step)
    tiles = plan_tile_objects(scene)
    st = plan_dict["steps"][step] if step is not None else {"moves": [], "placements": [], "cameras": []}
    moved = {m["placement"] for m in st["moves"]}
    for o in tiles:
        d = _tile_json(o)
        new = d["id"] in moved
        o.color = SURVEYED_RGBA if d.get("surveyed") else MOVED_RGBA if new else PLAIN_RGBA  # new: wire + name
        o.show_wire = o.show_name = new
    if step is None:
        return {"cameras": [], "moved": [], "lifted": [], "tiles": len(tiles)}
    shown = set(st["placements"])
    cams = [bpy.data.objects.get(n) for n in st["cameras"]]
    cams = [c for c in cams if c is not None and c.name in scene.objects]
    if view_layer is not None:
        view_layer.update()  # collections made since the last update join the view layer
        for o in view_layer.objects:
            if o.select_get(view_layer=view_layer):
                o.select_set(False, view_layer=view_layer)
        for c in cams:
            try:
                c.select_set(True, view_layer=view_layer)
            except RuntimeError:  # hidden or excluded from the view layer
                pass
        if cams and cams[0].name in view_layer.objects:
            view_layer.objects.active = cams[0]
    return {
        "cameras": [c.name for c in cams],
        "moved": sorted(moved),
        "lifted": list(st.get("lifted", [])),
        "tiles": len(shown),
    }


# ----------------------------------------------------------------------------- coverage and prediction
def show_coverage(scene, cov, *, view_layer=None) -> dict:
    """Footprint outlines, an EN 62676-4 density-band plane and an overlap-count plane (hidden) on the floor.

    Replaces the objects an earlier call made (tag ``coverage``) in the "Coverage" collection.
    """
    inspect_scene.remove_overlays(scene, COVERAGE_TAG)
    coll = _collection(scene, COVERAGE_COLLECTION)
    outlines = inspect_scene.add_footprint_outlines(scene, cov, coll, tag=COVERAGE_TAG)
    alpha = np.where(cov.raster.inside, 0.75, 0.0)
    ext = inspect_scene.raster_extent_m(cov.raster)
    density = inspect_scene.add_image_plane(
        scene, band_rgb(cov), ext, "Coverage density", collection=coll, alpha=alpha, tag=COVERAGE_TAG
    )
    overlap = inspect_scene.add_image_plane(
        scene, overlap_rgb(cov), ext, "Coverage overlap", collection=coll, alpha=alpha, tag=COVERAGE_TAG
    )
    if view_layer is not None:
        view_layer.update()
    if view_layer is not None and overlap.name in view_layer.objects:
        overlap.hide_set(True, view_layer=view_layer)
    return {"outlines": outlines, "density": density, "overlap": overlap}


def store_coverage_notes(scene, cov) -> str:
    """Warnings and blind spots into Scene.domino.coverage_notes, the summary into the Coverage text;
    returns the one-line summary (also kept in Scene.domino.coverage_summary)."""
    s = cov.summary()
    _text(COVERAGE_TEXT, s)
    notes = scene.domino.coverage_notes
    notes.clear()
    for w in cov.warnings:
        n = notes.add()
        n.name, n.kind, n.message = w.camera, w.kind, w.message
    for b in cov.blind_spots:
        n = notes.add()
        n.name, n.kind = "", "blind_spot"
        n.message = f"blind spot {b.area_m2:.2f} m² around ({b.centroid_m[0]:.2f}, {b.centroid_m[1]:.2f}) m"
        n.area_m2 = b.area_m2
        n.location_m = b.centroid_m
    floor, seen = s["floor_area_m2"], s["seen_area_m2"]
    pct = 100 * seen / max(floor, 1e-9)
    line = (
        f"{len(cov.cameras)} cameras see {seen:.1f} of {floor:.1f} m² ({pct:.0f}%), "
        f"{len(cov.blind_spots)} blind spots, {len(cov.warnings)} warnings"
    )
    scene.domino.coverage_summary = f"{pct:.0f}% seen, {len(cov.blind_spots)} blind spots, {len(cov.warnings)} warnings"
    scene.domino.coverage_detail = line
    return line


@dataclass(frozen=True)
class RasterFrame:
    """A FloorRaster as the map frame core.report.figures.floor_error_raster draws on: one pixel a cell
    (cell_px 1), pixel (c + 0.5, r + 0.5) the centre of cell (r, c)."""

    raster: FloorRaster

    @property
    def plot_box(self) -> tuple[int, int, int, int]:
        rows, cols = self.raster.shape
        return 0, 0, cols, rows

    def px(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        r = self.raster
        return np.column_stack([(xy[:, 0] - r.x0_m) / r.resolution_m, (r.y1_m - xy[:, 1]) / r.resolution_m])

    def world(self, px) -> np.ndarray:
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        r = self.raster
        return np.column_stack([r.x0_m + px[:, 0] * r.resolution_m, r.y1_m - px[:, 1] * r.resolution_m])


def floor_error_raster(prediction, raster: FloorRaster, site: Site) -> np.ndarray:
    """(rows, cols) predicted back-projection error std in mm (per axis) of the best camera at each floor
    cell of ``raster`` (NaN where no camera sees it): core.report.figures.floor_error_raster (the report's
    floor map) on the cells, each camera's single-view covariance propagated, walls hiding cells."""
    from types import SimpleNamespace

    from ..core.report.figures import floor_error_raster as core_raster

    cams = [SimpleNamespace(camera=c.camera, camera_cov=c.single_view_cov) for c in prediction.photos]
    walls = None if site.walls_m is None else np.asarray(site.walls_m, dtype=float).reshape(-1, 2, 2)
    err, _ = core_raster(
        cams, RasterFrame(raster), site.floor_m, cell_px=1, walls=walls, wall_height_m=site.wall_height_m
    )
    return err


def error_rgb(std_mm: np.ndarray, top_mm: float | None = None) -> tuple[np.ndarray, float]:
    """(rows, cols, 3) uint8 RGB of an error raster (turbo: blue = accurate, red = ``top_mm`` and more;
    dark grey where NaN) and the ``top_mm`` used (default: the 95th percentile)."""
    import cv2

    finite = np.isfinite(std_mm)
    top = float(top_mm) if top_mm else (float(np.percentile(std_mm[finite], 95)) if finite.any() else 1.0)
    norm = np.clip(np.where(finite, std_mm, 0.0) / max(top, 1e-12), 0.0, 1.0)
    bgr = cv2.applyColorMap((255 * norm).astype(np.uint8), cv2.COLORMAP_TURBO)
    rgb = np.ascontiguousarray(bgr[..., ::-1])
    rgb[~finite] = (45, 45, 45)
    return rgb, top


def show_prediction_map(scene, prediction, site: Site, resolution_m: float = 0.05) -> tuple:
    """A floor plane coloured by the predicted back-projection error (replaces the previous one).

    Returns (plane object, error raster (rows, cols) mm, colour scale top in mm).
    """
    inspect_scene.remove_overlays(scene, PREDICTION_TAG)
    raster = FloorRaster.for_floor(site.floor_m, resolution_m)
    err = floor_error_raster(prediction, raster, site)
    rgb, top = error_rgb(err)
    coll = _collection(scene, COVERAGE_COLLECTION)
    plane = inspect_scene.add_image_plane(
        scene,
        rgb,
        inspect_scene.raster_extent_m(raster),
        "Predicted error",
        collection=coll,
        alpha=np.where(raster.inside, 0.75, 0.0),
        tag=PREDICTION_TAG,
    )
    plane["domino_error_top_mm"] = top
    return plane, err, top
