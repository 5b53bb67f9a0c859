"""Objects that make a calibrated scene readable at a glance: the site, the tiles of each step,
the dots of every camera back-projected onto the floor, camera footprints and the overlap heatmap."""
from __future__ import annotations

import colorsys

import bpy
import numpy as np

from ..core.coverage import compute_coverage, overlap_rgb
from ..core.site import Site
from . import scene_plan, units

INSPECT_COLLECTION = "Inspection"
DOT_MARK_M = 0.04          # side of the square marking a back-projected dot
OVERLAY_Z_M = 0.002        # overlays float 2 mm above the floor (tiles' dots are at z = 0)


def camera_colour(i: int, n: int) -> tuple[float, float, float, float]:
    r, g, b = colorsys.hsv_to_rgb((i / max(n, 1)) % 1.0, 0.75, 0.95)
    return (r, g, b, 1.0)


def _collection(scene, name: str, parent=None):
    coll = bpy.data.collections.get(name) or bpy.data.collections.new(name)
    parent = parent or scene.collection
    if coll.name not in parent.children:
        parent.children.link(coll)
    return coll


def _flat_material(name: str, rgba):
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = rgba
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = rgba
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat


def add_site(scene, site: Site, *, collection=None) -> dict:
    """Floor and walls of the site (its floorplan is drawn only in the planning scene)."""
    coll = collection or _collection(scene, "Site")
    return scene_plan.build_site(scene, floor_polygon_m=np.asarray(site.floor_m), walls_m=site.walls_m.tolist(),
                                 wall_height_m=site.wall_height_m, target=site.target, collection=coll)


def add_step_tiles(scene, placements, target) -> list:
    """Every tile placement, in one collection per leapfrog step ("Step 00", ...)."""
    coll = _collection(scene, "Tiles")
    return scene_plan.build_tiles(scene, placements, target, collection=coll, step_collections=True)


def add_backprojected_dots(scene, run_) -> list:
    """For every solved camera, its measured dots back-projected onto z = 0 as small squares in the
    camera's colour (Olsen & Hoover Fig. 12): where the cameras agree, the squares coincide."""
    coll = _collection(scene, "Back-projected dots", _collection(scene, INSPECT_COLLECTION))
    ok = [o for o in run_.cameras if o.status == "ok" and o.correspondences is not None]
    objs = []
    h = DOT_MARK_M / 2
    for i, o in enumerate(ok):
        xy = o.camera.backproject_to_plane(o.correspondences.points_px)[:, :2]
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        verts, faces = [], []
        for x, y in xy:
            k = len(verts)
            verts += [tuple(units.m_to_bu(scene, [x + dx, y + dy, OVERLAY_Z_M])) for dx, dy in
                      ((-h, -h), (h, -h), (h, h), (-h, h))]
            faces.append((k, k + 1, k + 2, k + 3))
        mesh = bpy.data.meshes.new(f"{o.name} dots")
        mesh.from_pydata(verts, [], faces)
        rgba = camera_colour(i, len(ok))
        mesh.materials.append(_flat_material(f"Domino {o.name}", rgba))
        obj = bpy.data.objects.new(f"{o.name} dots", mesh)
        obj.color = rgba
        coll.objects.link(obj)
        objs.append(obj)
    return objs


def add_footprints(scene, cameras: dict, site: Site | None = None) -> list:
    """The floor area each camera sees (walls occlude), as outlines in the camera's colour."""
    coll = _collection(scene, "Footprints", _collection(scene, INSPECT_COLLECTION))
    floor = np.asarray(site.floor_m) if site is not None else None
    walls = site.walls_m if site is not None else np.zeros((0, 2, 2))
    height = site.wall_height_m if site is not None else 2.5
    if floor is None:
        return []
    cov = compute_coverage(list(cameras.items()), floor, walls, height)
    objs = []
    for i, c in enumerate(cov.cameras):
        verts, edges = [], []
        for contour in c.footprints_m:
            k = len(verts)
            verts += [tuple(units.m_to_bu(scene, [x, y, OVERLAY_Z_M])) for x, y in contour]
            edges += [(k + j, k + (j + 1) % len(contour)) for j in range(len(contour))]
        mesh = bpy.data.meshes.new(f"{c.name} footprint")
        mesh.from_pydata(verts, edges, [])
        obj = bpy.data.objects.new(f"{c.name} footprint", mesh)
        obj.color = camera_colour(i, len(cov.cameras))
        coll.objects.link(obj)
        objs.append(obj)
    objs.append(add_overlap_heatmap(scene, cov))
    return objs


def add_overlap_heatmap(scene, cov):
    """A plane over the floor's bounding box textured with the overlap count (cameras per point)."""
    rgb = overlap_rgb(cov)                       # (rows, cols, 3) uint8, row 0 = north (top)
    rows, cols = rgb.shape[:2]
    img = bpy.data.images.get("Domino overlap") or bpy.data.images.new("Domino overlap", cols, rows, alpha=True)
    if tuple(img.size) != (cols, rows):
        img.scale(cols, rows)
    rgba = np.concatenate([rgb[::-1].astype(np.float32) / 255.0,            # Blender rows start at the bottom
                           np.full((rows, cols, 1), 0.6, np.float32)], axis=2)
    img.pixels.foreach_set(rgba.ravel())
    img.pack()
    r = cov.raster
    x0, x1 = r.x0_m, r.x0_m + cols * r.resolution_m
    y1, y0 = r.y1_m, r.y1_m - rows * r.resolution_m
    verts = [tuple(units.m_to_bu(scene, [x, y, OVERLAY_Z_M / 2])) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    mesh = bpy.data.meshes.new("Overlap heatmap")
    mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, st in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = st
    mat = bpy.data.materials.get("Domino overlap") or bpy.data.materials.new("Domino overlap")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = "Closest"
    em = nt.nodes.new("ShaderNodeEmission")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(tex.outputs["Color"], em.inputs["Color"])
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    mesh.materials.append(mat)
    obj = bpy.data.objects.new("Overlap heatmap", mesh)
    _collection(scene, INSPECT_COLLECTION).objects.link(obj)
    obj.hide_render = True
    return obj
