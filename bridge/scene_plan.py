"""Blender objects for a domino site: floor, walls and tiles (core placements <-> mesh objects).

Geometry (world frame of core.geometry.conventions: metres, floor plane z = 0, +Z up; converted to
Blender units through :mod:`bridge.units`, so ``scene.unit_settings.scale_length`` is honoured):

- **Tiles.** The calibration assumes the dots lie on the plane z = 0 (Olsen & Hoover 2001,
  Sec. 3: the world frame is the target plane). Each tile is therefore a closed board mesh whose
  TOP face is exactly z = 0 and which extends ``BOARD_THICKNESS_M`` (2 mm) below it. The top
  face is cut along the dot edges into a small rectangular partition (5 x 5 cells for a dotted
  tile); the cells inside a dot carry the dot material, the others the board material. Dots and
  board are thus coplanar faces of one mesh that share edges: exact dot geometry (the dot
  corners are mesh vertices, float32 in Blender: < 1 um at 10 m), no z-fighting and no texture
  resampling.
- **Floor.** The floor polygon lies at ``FLOOR_Z_M`` = -0.5 mm: the boards stand 0.5 mm proud
  of it (their lower part is hidden under it; the floor meets their side faces, never a coplanar
  face, so nothing z-fights) while their dot surface stays exactly at z = 0. A floorplan
  reference plane (bridge/floorplan.py, -1 mm) stays below the floor.
- **Walls.** One box per segment, ``thickness_m`` thick (centred on the segment) from the floor
  to ``height_m``; doorways are the gaps between the given segments.

Each tile object is named after its placement (or ``name``), keeps its placement as JSON in the
custom property ``domino_placement`` (id, kind, steps, adjoins, priors, and the target sizes)
and has its local origin at the placement's corner, rotated by yaw about +Z, so moving or
turning it in Blender moves the placement; :func:`read_tiles` reads the poses back.
Tiles of one kind share one mesh datablock. Materials ("Domino Board", "Domino Dot",
"Domino Floor", "Domino Wall") are created once per file and reused: matte Diffuse BSDFs (the
board a Principled BSDF with a faint sheen), cheap in Cycles; the floor's concrete is a seamless
albedo map made in numpy (:func:`concrete_albedo`) and packed into the .blend.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math

import numpy as np

from ..core.target import TILE_KINDS, DominoTarget, Placement
from . import units

#: Board thickness below the dot surface (z = 0), metres.
BOARD_THICKNESS_M = 0.002
#: Height of the floor surface, metres: the boards stand 0.5 mm proud of it.
FLOOR_Z_M = -0.0005
#: Default wall thickness, metres.
WALL_THICKNESS_M = 0.1
#: The floor texture repeats every this many metres.
FLOOR_TEXTURE_PERIOD_M = 4.0
FLOOR_IMAGE_NAME = "Domino Floor Texture"

PLACEMENT_KEY = "domino_placement"
ROLE_KEY = "domino_role"
STEP_KEY = "domino_step"
TILE_GEOMETRY_KEY = "domino_tile_geometry"
#: JSON {"floor_m" (metres, as given), "mesh": mesh_fingerprint} on the floor object (bridge/scene_site.py).
FLOOR_KEY = "domino_floor_m"
#: JSON {"walls_m", "height_m", "thickness_m", "mesh"} on the walls object (bridge/scene_site.py).
WALLS_KEY = "domino_walls_m"

MATERIAL_BOARD = "Domino Board"
MATERIAL_DOT = "Domino Dot"
MATERIAL_FLOOR = "Domino Floor"
MATERIAL_WALL = "Domino Wall"
# dark-dot targets (dot_polarity "dark"): light boards with dark dots
MATERIAL_BOARD_LIGHT = "Domino Board Light"
MATERIAL_DOT_DARK = "Domino Dot Dark"

# float32 tolerances for "the user did not move this tile" in read_tiles
_POS_TOL_M = 2e-6
_POS_REL = 4e-7
_YAW_TOL_DEG = 2e-4


# ---------------------------------------------------------------------------- materials
def _new_node_material(name: str):
    """A new material with an empty node tree (4.2: use_nodes; 5.x: the tree always exists)."""
    import bpy

    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    mat.node_tree.nodes.clear()
    return mat


def _shader(nt, base_rgb, roughness: float, specular: float | None):
    """Diffuse BSDF (``specular`` None: cheapest in Cycles) or Principled BSDF -> material output."""
    if specular is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
        bsdf.inputs["Color"].default_value = (*base_rgb, 1.0)
        bsdf.inputs["Roughness"].default_value = 0.0
        colour_input = bsdf.inputs["Color"]
    else:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        bsdf.inputs["Base Color"].default_value = (*base_rgb, 1.0)
        bsdf.inputs["Roughness"].default_value = roughness
        bsdf.inputs["Specular IOR Level"].default_value = specular
        colour_input = bsdf.inputs["Base Color"]
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return colour_input


def _plain_material(name: str, base_rgb, roughness: float, specular: float | None = None):
    import bpy

    mat = bpy.data.materials.get(name)
    if mat is not None:
        return mat
    mat = _new_node_material(name)
    _shader(mat.node_tree, base_rgb, roughness, specular)
    mat.diffuse_color = (*base_rgb, 1.0)  # Workbench / solid view colour
    mat.roughness = roughness
    return mat


def concrete_albedo(size_px: int = 1024, *, period_m: float = FLOOR_TEXTURE_PERIOD_M, seed: int = 0) -> np.ndarray:
    """A seamless concrete albedo map (size_px, size_px), linear albedo 0.27 +- ~0.09 (numpy only).

    Band-limited fractal noise from seeded white noise filtered by FFT (hence periodic over
    ``period_m``): cloudy blotches of 0.5-4 m, a mottle of 10-50 cm and a fine grain (~1 cm) of
    +-8 %. The contrast stays low and the texture has no compact blobs of high contrast, so
    nothing in it looks like a dot.
    """
    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(size_px, d=period_m / size_px)  # cycles per metre
    fr = np.hypot(f[:, None], f[None, :])
    fr[0, 0] = np.inf

    def band(power, lo_cpm, hi_cpm):
        spec = np.fft.fft2(rng.standard_normal((size_px, size_px)))
        amp = fr ** (-power / 2.0) * np.exp(-((fr / hi_cpm) ** 2)) * (1 - np.exp(-((fr / lo_cpm) ** 2)))
        x = np.real(np.fft.ifft2(spec * amp))
        return (x - x.mean()) / (x.std() + 1e-12)

    clouds = np.tanh(0.8 * band(3.0, 0.25, 6.0))  # in (-1, 1), 0.5-4 m
    mottle = np.tanh(0.6 * band(2.0, 2.0, 12.0))  # 10-50 cm
    grain = np.clip(band(0.0, 20.0, 120.0), -3.0, 3.0) / 3.0  # ~1 cm
    albedo = 0.27 + 0.055 * clouds + 0.025 * mottle
    return np.clip(albedo * (1.0 + 0.08 * grain), 0.05, 0.6)


@functools.lru_cache(maxsize=2)
def _concrete_albedo_cached(size_px: int) -> np.ndarray:
    a = concrete_albedo(size_px)
    a.setflags(write=False)
    return a


def _floor_image():
    import bpy

    img = bpy.data.images.get(FLOOR_IMAGE_NAME)
    if img is not None:
        return img
    n = 1024
    a = _concrete_albedo_cached(n)
    enc = np.where(a <= 0.0031308, 12.92 * a, 1.055 * a ** (1 / 2.4) - 0.055)  # sRGB byte image
    rgba = np.empty((n, n, 4), dtype=np.float32)
    rgba[..., 0] = enc * 1.00
    rgba[..., 1] = enc * 0.985
    rgba[..., 2] = enc * 0.95
    rgba[..., 3] = 1.0
    img = bpy.data.images.new(FLOOR_IMAGE_NAME, n, n, alpha=False)
    img.pixels.foreach_set(rgba.ravel())
    img.pack()  # saved inside the .blend
    return img


def _floor_material(textured: bool):
    """Concrete floor: a seamless numpy albedo map (:func:`concrete_albedo`) repeated every
    ``FLOOR_TEXTURE_PERIOD_M`` on the floor's metre UVs (an image lookup: cheap in Cycles)."""
    import bpy

    name = MATERIAL_FLOOR if textured else MATERIAL_FLOOR + " Plain"
    mat = bpy.data.materials.get(name)
    if mat is not None:
        return mat
    base = (0.27, 0.265, 0.25)
    if not textured:
        return _plain_material(name, base, 0.85)
    mat = _new_node_material(name)
    nt = mat.node_tree
    colour = _shader(nt, base, 0.85, None)
    coords = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")  # UV metres -> texture repeats
    mapping.inputs["Scale"].default_value = (1.0 / FLOOR_TEXTURE_PERIOD_M,) * 3
    nt.links.new(coords.outputs["UV"], mapping.inputs["Vector"])
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = _floor_image()
    tex.interpolation = "Linear"
    tex.extension = "REPEAT"
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], colour)
    mat.diffuse_color = (*base, 1.0)
    return mat


def tile_materials(target: DominoTarget):
    """(board, dot) materials for ``target``'s polarity, created once and reused."""
    if target.dot_polarity == "dark":
        return (
            _plain_material(MATERIAL_BOARD_LIGHT, (0.78, 0.78, 0.76), 0.8),
            _plain_material(MATERIAL_DOT_DARK, (0.03, 0.03, 0.035), 0.6, 0.25),
        )
    return (
        _plain_material(MATERIAL_BOARD, (0.03, 0.03, 0.035), 0.6, 0.25),  # matte with a faint sheen
        _plain_material(MATERIAL_DOT, (0.80, 0.80, 0.78), 0.8),
    )


# ---------------------------------------------------------------------------- helpers
def _set_role(obj, role: str) -> None:
    """Tag ``obj``: custom property ``domino_role`` (always) and ``obj.domino.role`` when registered."""
    obj[ROLE_KEY] = role
    props = getattr(obj, "domino", None)
    if props is not None and hasattr(props, "role"):
        props.role = role.upper().replace("WALLS", "WALL")


def _link(obj, collection, scene) -> None:
    coll = collection or scene.collection
    if obj.name not in coll.objects:
        coll.objects.link(obj)


def _mesh_from(name: str, verts_bu, faces, material_idx=None, uvs=None):
    import bpy

    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(map(float, v)) for v in verts_bu], [], [tuple(int(i) for i in f) for f in faces])
    if material_idx is not None:
        me.polygons.foreach_set("material_index", np.asarray(material_idx, dtype=np.int32))
    if uvs is not None:
        layer = me.uv_layers.new(name="UVMap")
        loop_verts = np.empty(len(me.loops), dtype=np.int32)
        me.loops.foreach_get("vertex_index", loop_verts)
        layer.data.foreach_set("uv", np.asarray(uvs, dtype=np.float32)[loop_verts].ravel())
    me.validate()
    me.update()
    return me


def mesh_fingerprint(me) -> str:
    """A digest of a mesh's vertex coordinates and face count: unchanged digest = untouched mesh."""
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    return hashlib.sha1(co.tobytes() + str(len(me.polygons)).encode()).hexdigest()


def _polygon_m(floor_polygon_m, what: str) -> np.ndarray:
    p = np.asarray(floor_polygon_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: give at least 3 finite [x, y] points in metres, got shape {p.shape}")
    return p


def _signed_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ---------------------------------------------------------------------------- floor and walls
def build_floor(scene, floor_polygon_m, *, collection=None, texture: bool = True, name: str = "Domino Floor"):
    """A floor mesh object over ``floor_polygon_m`` at z = ``FLOOR_Z_M``.

    Args:
        scene: the Blender scene (its unit scale converts metres to Blender units).
        floor_polygon_m: (N, 2) world XY outline in metres (any orientation, may be concave,
            must not self-intersect).
        collection: collection to link the object to (default: the scene's master collection).
        texture: procedural concrete ("Domino Floor"); False gives a plain grey material.
        name: object name.

    Returns:
        The floor object (custom property ``domino_role = "floor"``; ``domino_floor_m`` keeps the
        polygon as given, JSON). Its UV map holds world XY in metres, so the texture scale does
        not depend on the scene's unit scale.

    Raises:
        ValueError: fewer than 3 points, non-finite values or zero area.
    """
    import bpy

    p = _polygon_m(floor_polygon_m, "floor polygon")
    area = _signed_area(p)
    if abs(area) < 1e-9:
        raise ValueError("floor polygon has zero area: give its outline corners in order")
    if area < 0:
        p = p[::-1]  # counter-clockwise: normal +Z
    s = units.metres_per_bu(scene)
    verts = np.column_stack([p, np.full(len(p), FLOOR_Z_M)]) / s
    given = _polygon_m(floor_polygon_m, "floor polygon")
    me = _mesh_from(name, verts, [list(range(len(p)))], uvs=p)
    me.materials.append(_floor_material(texture))
    obj = bpy.data.objects.new(name, me)
    obj[FLOOR_KEY] = json.dumps({"floor_m": given.tolist(), "mesh": mesh_fingerprint(me)})
    _set_role(obj, "floor")
    _link(obj, collection, scene)
    return obj


def build_walls(
    scene,
    walls_m,
    height_m: float = 2.5,
    *,
    collection=None,
    thickness_m: float = WALL_THICKNESS_M,
    name: str = "Domino Walls",
):
    """One mesh object holding a box per wall segment (doorways are the gaps between segments).

    Args:
        walls_m: sequence of segments [[x0, y0], [x1, y1]], world XY metres.
        height_m: wall top, metres above the floor plane.
        thickness_m: wall thickness, centred on the segment.

    Returns:
        The walls object (``domino_role = "walls"``; ``domino_walls_m`` keeps the segments, height
        and thickness, JSON), or None when ``walls_m`` is empty.

    Raises:
        ValueError: a segment that is not two finite points, has zero length, or a non-positive
            height or thickness.
    """
    import bpy

    segs = [np.asarray(w, dtype=float) for w in (walls_m if walls_m is not None else [])]
    if not segs:
        return None
    if not (height_m > 0 and thickness_m > 0):
        raise ValueError(f"wall height ({height_m} m) and thickness ({thickness_m} m) must be positive")
    s = units.metres_per_bu(scene)
    verts, faces = [], []
    for i, seg in enumerate(segs):
        if seg.shape != (2, 2) or not np.all(np.isfinite(seg)):
            raise ValueError(f"wall {i}: give [[x0, y0], [x1, y1]] in metres, got {seg.tolist()}")
        d = seg[1] - seg[0]
        length = float(np.hypot(*d))
        if length < 1e-6:
            raise ValueError(f"wall {i} has zero length: its two end points are equal")
        n = np.array([-d[1], d[0]]) / length * (thickness_m / 2.0)
        base = [seg[0] - n, seg[1] - n, seg[1] + n, seg[0] + n]  # counter-clockwise
        k = len(verts)
        for z in (FLOOR_Z_M, height_m):
            verts.extend([(q[0], q[1], z) for q in base])
        faces.extend([[k + 3, k + 2, k + 1, k], [k + 4, k + 5, k + 6, k + 7]])  # bottom, top
        for j in range(4):
            a, b = j, (j + 1) % 4
            faces.append([k + a, k + b, k + 4 + b, k + 4 + a])
    me = _mesh_from(name, np.asarray(verts) / s, faces)
    me.materials.append(_plain_material(MATERIAL_WALL, (0.62, 0.60, 0.56), 0.9))
    obj = bpy.data.objects.new(name, me)
    obj[WALLS_KEY] = json.dumps(
        {
            "walls_m": [seg.tolist() for seg in segs],
            "height_m": float(height_m),
            "thickness_m": float(thickness_m),
            "mesh": mesh_fingerprint(me),
        }
    )
    _set_role(obj, "walls")
    _link(obj, collection, scene)
    return obj


# ---------------------------------------------------------------------------- tiles
def tile_mesh_geometry(target: DominoTarget, kind: str, thickness_m: float = BOARD_THICKNESS_M):
    """Vertices (V, 3) metres in the tile's local frame, faces and per-face material (0 board, 1 dot).

    The top face (z = 0) is partitioned along every dot edge; the board extends to
    z = -thickness_m. The partition cells whose centres lie inside a dot are dot faces.
    """
    L, W = target.tile_size_m(kind)
    corners = target.dot_corners_local_m(kind)  # (k, 4, 2)
    xs = np.unique(np.concatenate([[0.0, L], corners[..., 0].ravel()]))
    ys = np.unique(np.concatenate([[0.0, W], corners[..., 1].ravel()]))
    if xs[0] < -1e-12 or xs[-1] > L + 1e-12 or ys[0] < -1e-12 or ys[-1] > W + 1e-12:
        raise ValueError("dots extend beyond the tile: check dot_size_m against the tile size")
    nx, ny = len(xs), len(ys)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    verts = [np.column_stack([gx.ravel(), gy.ravel(), np.zeros(nx * ny)])]
    vid = np.arange(nx * ny).reshape(nx, ny)
    faces, mats = [], []
    lo, hi = corners.min(axis=1), corners.max(axis=1)  # (k, 2) dot boxes (axis-aligned)
    for i in range(nx - 1):
        for j in range(ny - 1):
            faces.append([vid[i, j], vid[i + 1, j], vid[i + 1, j + 1], vid[i, j + 1]])
            c = np.array([(xs[i] + xs[i + 1]) / 2, (ys[j] + ys[j + 1]) / 2])
            inside = np.any(np.all((c > lo) & (c < hi), axis=1)) if len(lo) else False
            mats.append(1 if inside else 0)
    b0 = nx * ny  # bottom corners
    verts.append(np.array([[0, 0, -thickness_m], [L, 0, -thickness_m], [L, W, -thickness_m], [0, W, -thickness_m]]))
    faces.append([b0 + 3, b0 + 2, b0 + 1, b0])
    mats.append(0)
    # side n-gons: the top boundary vertices along each edge plus two bottom corners
    sides = [
        ([vid[i, 0] for i in range(nx)], b0, b0 + 1),  # y = 0
        ([vid[nx - 1, j] for j in range(ny)], b0 + 1, b0 + 2),  # x = L
        ([vid[i, ny - 1] for i in reversed(range(nx))], b0 + 2, b0 + 3),  # y = W
        ([vid[0, j] for j in reversed(range(ny))], b0 + 3, b0),
    ]  # x = 0
    for top, b_start, b_end in sides:
        faces.append([b_start, b_end, *reversed(top)])
        mats.append(0)
    return np.vstack(verts), faces, mats


def _tile_mesh(scene, target: DominoTarget, kind: str):
    import bpy

    key = json.dumps(
        {
            "kind": kind,
            "L": target.tile_length_m,
            "W": target.tile_width_m,
            "dot": target.dot_size_m,
            "polarity": target.dot_polarity,
            "thickness_m": BOARD_THICKNESS_M,
            "m_per_bu": units.metres_per_bu(scene),
        },
        sort_keys=True,
    )
    for me in bpy.data.meshes:
        if me.get(TILE_GEOMETRY_KEY) == key:
            return me
    verts_m, faces, mats = tile_mesh_geometry(target, kind)
    me = _mesh_from(f"Domino Tile {kind}", verts_m / units.metres_per_bu(scene), faces, mats)
    board, dot = tile_materials(target)
    me.materials.append(board)
    me.materials.append(dot)
    me[TILE_GEOMETRY_KEY] = key
    return me


def _placement_json(placement: Placement, target: DominoTarget) -> str:
    return json.dumps(
        {
            "id": placement.id,
            "kind": placement.kind,
            "corner_m": list(placement.corner_m),
            "yaw_deg": placement.yaw_deg,
            "steps": list(placement.steps),
            "adjoins": list(placement.adjoins),
            "surveyed": placement.surveyed,
            "check_only": placement.check_only,
            "sigma_m": placement.sigma_m,
            "sigma_yaw_deg": placement.sigma_yaw_deg,
            "target": {
                "tile_length_m": target.tile_length_m,
                "tile_width_m": target.tile_width_m,
                "dot_size_m": target.dot_size_m,
                "dot_polarity": target.dot_polarity,
            },
        }
    )


def _set_tile_pose(obj, scene, placement: Placement) -> None:
    from mathutils import Matrix

    a = math.radians(placement.yaw_deg)
    x, y = units.m_to_bu(scene, placement.corner_m)
    ca, sa = math.cos(a), math.sin(a)
    obj.matrix_world = Matrix(
        ((ca, -sa, 0.0, float(x)), (sa, ca, 0.0, float(y)), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    )


def build_tile(
    scene,
    placement: Placement,
    target: DominoTarget,
    *,
    collection=None,
    name: str | None = None,
    _meshes: dict | None = None,
    _objects: dict | None = None,
):
    """A tile object for ``placement`` (dot surface at z = 0; see the module docstring).

    An existing tile object with the same name is updated in place (mesh, pose, property)
    rather than duplicated, so rebuilding a plan keeps the user's object references.

    Args:
        placement: the placement (kind, corner_m, yaw_deg, steps, ...).
        target: tile and dot sizes.
        collection: collection to link the object to (default: the scene's master collection).
        name: object name (default: the placement id).
        _meshes, _objects: :func:`build_tiles`' lookups ({kind: mesh}, {name: object}) for many
            tiles at once (Blender finds a datablock by name in time linear in their number).

    Returns:
        The tile object. Location z, rotation about x/y and scale are locked so the user can
        only slide and turn it on the floor.

    Raises:
        ValueError: an unknown tile kind.
    """
    import bpy

    if placement.kind not in TILE_KINDS:
        raise ValueError(
            f"placement {placement.id}: unknown tile kind {placement.kind!r}; use one of {', '.join(TILE_KINDS)}"
        )
    name = name or placement.id
    if _meshes is None:
        me = _tile_mesh(scene, target, placement.kind)
    else:
        me = _meshes.get(placement.kind) or _meshes.setdefault(
            placement.kind, _tile_mesh(scene, target, placement.kind)
        )
    obj = bpy.data.objects.get(name) if _objects is None else _objects.get(name)
    if obj is not None and obj.get(PLACEMENT_KEY) is not None and obj.type == "MESH":
        obj.data = me
    else:
        obj = bpy.data.objects.new(name, me)
    obj[PLACEMENT_KEY] = _placement_json(placement, target)
    _set_role(obj, "tile")
    _set_tile_pose(obj, scene, placement)
    obj.lock_location[2] = True
    obj.lock_rotation[0] = obj.lock_rotation[1] = True
    obj.lock_scale = (True, True, True)
    if collection is not None or not obj.users_collection:
        _link(obj, collection, scene)
    return obj


def _step_collection(parent, step: int, known=None):
    """The child collection of ``parent`` for leapfrog ``step``, made when missing (``known``: the
    children to search, default all of them; () when the caller knows it is missing)."""
    import bpy

    for child in parent.children if known is None else known:
        if child.get(STEP_KEY) == step:
            return child
    coll = bpy.data.collections.new(f"Step {step:02d}")
    coll[STEP_KEY] = step
    parent.children.link(coll)
    return coll


def build_tiles(scene, placements, target: DominoTarget, *, collection=None, step_collections: bool = False):
    """Tile objects for every placement (see :func:`build_tile`).

    Args:
        placements: iterable of :class:`Placement`.
        collection: parent collection (default: the scene's master collection).
        step_collections: also make one child collection per leapfrog step ("Step 00",
            "Step 01", ...; custom property ``domino_step``) holding the tiles lying on the floor
            in that step; a tile present in several steps is linked to each of them and not to
            the parent (placements without steps stay in the parent). :func:`show_step` then
            shows one step.

    Returns:
        The tile objects, in the order of ``placements``.

    Raises:
        ValueError: duplicate placement ids or an unknown kind.
    """
    placements = list(placements)
    ids = [p.id for p in placements]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise ValueError(f"duplicate placement ids {dup}: every placement needs its own id")
    import bpy

    parent = collection or scene.collection
    objs = []
    # one lookup of each kind for all tiles: by name, Blender searches linearly (1,000 cameras and
    # 4,000 tiles took 24 s in calibrated.blend)
    meshes: dict = {}
    objects = {o.name: o for o in bpy.data.objects}
    steps = {c.get(STEP_KEY): c for c in parent.children} if step_collections else {}

    def step_coll(s: int):
        if s not in steps:
            steps[s] = _step_collection(parent, s, known=())
        return steps[s]

    for p in placements:
        if step_collections and p.steps:
            obj = build_tile(scene, p, target, collection=step_coll(p.steps[0]), _meshes=meshes, _objects=objects)
            for s in p.steps[1:]:
                _link(obj, step_coll(s), scene)
            if obj.name in parent.objects:
                parent.objects.unlink(obj)
        else:
            obj = build_tile(scene, p, target, collection=parent, _meshes=meshes, _objects=objects)
        objs.append(obj)
    return objs


def _all_collections(root):
    yield root
    for child in root.children:
        yield from _all_collections(child)


def step_collections(scene) -> dict[int, object]:
    """{step: collection} of the scene's step collections made by :func:`build_tiles`."""
    out = {}
    for coll in _all_collections(scene.collection):
        s = coll.get(STEP_KEY) if coll is not scene.collection else None
        if s is not None:
            out[int(s)] = coll
    return out


def show_step(scene, step: int | None) -> None:
    """Show (viewport and render) only the tiles of leapfrog ``step``; None shows every step.

    Tiles linked to several step collections stay visible while any of their steps is shown.
    """
    for s, coll in step_collections(scene).items():
        hidden = step is not None and s != step
        coll.hide_render = hidden
        coll.hide_viewport = hidden


def tile_objects(scene) -> list:
    """The scene's tile objects (those carrying a ``domino_placement`` property)."""
    return [o for o in scene.objects if o.get(PLACEMENT_KEY) is not None]


def read_tiles(scene) -> list[Placement]:
    """Placements read back from the scene's tile objects, sorted by id.

    Position and yaw come from ``matrix_world`` (metres through the unit scale; yaw is the
    direction of the tile's local +x axis, counter-clockwise from world +X); kind, id, steps,
    adjoins and priors from the ``domino_placement`` property. A tile the user did not move
    returns its stored values exactly (Blender keeps float32 poses).
    """
    for view_layer in scene.view_layers[:1]:
        view_layer.update()  # matrix_world after the user's latest edits
    out = []
    for obj in tile_objects(scene):
        d = json.loads(obj[PLACEMENT_KEY])
        M = units.matrix_world_bu_to_m(scene, units.world_matrix_bu(obj))
        xy = M[:2, 3]
        yaw = math.degrees(math.atan2(M[1, 0], M[0, 0]))
        corner0 = np.asarray(d["corner_m"], dtype=float)
        if np.all(np.abs(xy - corner0) <= _POS_TOL_M + _POS_REL * np.abs(corner0)):
            xy = corner0
        dyaw = (yaw - float(d["yaw_deg"]) + 180.0) % 360.0 - 180.0
        yaw = float(d["yaw_deg"]) if abs(dyaw) <= _YAW_TOL_DEG else yaw
        out.append(
            Placement(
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
        )
    return sorted(out, key=lambda p: p.id)


def build_site(
    scene,
    *,
    floor_polygon_m=None,
    walls_m=None,
    wall_height_m: float = 2.5,
    placements=(),
    target: DominoTarget | None = None,
    collection=None,
    step_collections: bool = False,
    texture: bool = True,
) -> dict:
    """Floor, walls and tiles in one call. Returns {"floor": obj|None, "walls": obj|None, "tiles": [objs]}."""
    target = target or DominoTarget()
    floor = (
        build_floor(scene, floor_polygon_m, collection=collection, texture=texture)
        if floor_polygon_m is not None
        else None
    )
    walls = (
        build_walls(scene, walls_m, wall_height_m, collection=collection)
        if walls_m is not None and len(walls_m)
        else None
    )
    tiles = build_tiles(scene, placements, target, collection=collection, step_collections=step_collections)
    return {"floor": floor, "walls": walls, "tiles": tiles}
