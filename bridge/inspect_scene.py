"""Objects that make a calibrated scene readable at a glance: the site, the tiles of each step,
the dots of every camera back-projected onto the floor, camera footprints and the overlap heatmap."""

from __future__ import annotations

import colorsys

import bpy
import numpy as np

from ..core.plan.coverage import compute_coverage, overlap_rgb
from ..core.plan.site import Site
from . import scene_plan, units
from .materials import emission_colour_material, emission_image_material

INSPECT_COLLECTION = "Inspection"
DOT_MARK_M = 0.04  # side of the square marking a back-projected dot
OVERLAY_Z_M = 0.002  # overlays float 2 mm above the floor (tiles' dots are at z = 0)
OVERLAY_KEY = "domino_overlay"  # tag of overlay objects that remove_overlays() replaces


def camera_colour(i: int, n: int) -> tuple[float, float, float, float]:
    r, g, b = colorsys.hsv_to_rgb((i / max(n, 1)) % 1.0, 0.75, 0.95)
    return (r, g, b, 1.0)


def _collection(scene, name: str, parent=None):
    coll = bpy.data.collections.get(name) or bpy.data.collections.new(name)
    parent = parent or scene.collection
    if coll.name not in parent.children:
        parent.children.link(coll)
    return coll


def add_site(scene, site: Site, *, collection=None) -> dict:
    """Floor and walls of the site (its floorplan is drawn only in the planning scene)."""
    coll = collection or _collection(scene, "Site")
    return scene_plan.build_site(
        scene,
        floor_polygon_m=np.asarray(site.floor_m),
        walls_m=site.walls_m.tolist(),
        wall_height_m=site.wall_height_m,
        target=site.target,
        collection=coll,
    )


#: Surveyed tiles in the viewport: the crew sheets' purple.
SURVEYED_RGBA = (0.63, 0.0, 0.75, 1.0)


def add_step_tiles(scene, placements, target, *, name: str = "Tiles") -> list:
    """Every tile placement, in one collection per leapfrog step ("Step 00", ...) under ``name``;
    surveyed tiles purple (object colour)."""
    coll = _collection(scene, name)
    objs = scene_plan.build_tiles(scene, placements, target, collection=coll, step_collections=True)
    for obj, p in zip(objs, placements):
        if p.surveyed:
            obj.color = SURVEYED_RGBA
    return objs


def add_backprojected_dots(scene, run_) -> list:
    """For every solved camera, its measured dots back-projected onto z = 0 as small squares in the
    camera's colour (Olsen & Hoover Fig. 12): where the cameras agree, the squares coincide."""
    coll = _collection(scene, "Back-projected dots", _collection(scene, INSPECT_COLLECTION))
    ok = [o for o in run_.photos if o.status == "ok" and o.correspondences is not None]
    objs = []
    h = DOT_MARK_M / 2
    for i, o in enumerate(ok):
        xy = o.camera.backproject_to_plane(o.correspondences.points_px)[:, :2]
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        verts, faces = [], []
        for x, y in xy:
            k = len(verts)
            verts += [
                tuple(units.m_to_bu(scene, [x + dx, y + dy, OVERLAY_Z_M]))
                for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h))
            ]
            faces.append((k, k + 1, k + 2, k + 3))
        mesh = bpy.data.meshes.new(f"{o.name} dots")
        mesh.from_pydata(verts, [], faces)
        rgba = camera_colour(i, len(ok))
        mesh.materials.append(emission_colour_material(f"Domino {o.name}", rgba))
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
    objs = add_footprint_outlines(scene, cov, coll)
    objs.append(add_overlap_heatmap(scene, cov))
    return objs


def add_footprint_outlines(scene, cov, collection, *, tag: str | None = None) -> list:
    """One edge-loop object per camera of a :class:`core.plan.coverage.CoverageResult`: the outline(s) of
    the floor it sees, ``OVERLAY_Z_M`` above the floor, in the camera's colour (``obj.color``).

    Objects are named ``"<camera> footprint"``, linked to ``collection``, never rendered, and carry
    ``obj[OVERLAY_KEY] = tag`` when ``tag`` is given (:func:`remove_overlays` removes them).
    """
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
        obj.hide_render = True
        if tag is not None:
            obj[OVERLAY_KEY] = tag
        collection.objects.link(obj)
        objs.append(obj)
    return objs


def add_image_plane(
    scene,
    rgb: np.ndarray,
    extent_m,
    name: str,
    *,
    collection,
    z_m: float = OVERLAY_Z_M / 2,
    alpha=0.6,
    tag: str | None = None,
    image_name: str | None = None,
):
    """A horizontal plane over ``extent_m`` showing an RGB raster (emission, nearest-pixel lookup).

    Args:
        rgb: (rows, cols, 3) uint8, row 0 = north (largest y), as core.plan.coverage renders rasters.
        extent_m: (x0, x1, y0, y1) world metres covered by the raster's outer cell edges.
        name: object and mesh name.
        collection: collection to link the object to.
        z_m: plane height, metres.
        alpha: image alpha, a number or a (rows, cols) array (e.g. 0 outside the floor).
        tag: stored as ``obj[OVERLAY_KEY]`` (:func:`remove_overlays`).
        image_name: image and material name (default ``name``; existing ones are reused).

    Returns:
        The plane object (never rendered: ``hide_render``).
    """
    image_name = image_name or name
    rows, cols = rgb.shape[:2]
    img = bpy.data.images.get(image_name) or bpy.data.images.new(image_name, cols, rows, alpha=True)
    if tuple(img.size) != (cols, rows):
        img.scale(cols, rows)
    a = np.broadcast_to(np.asarray(alpha, np.float32), (rows, cols))[::-1, :, None]
    rgba = np.concatenate([rgb[::-1].astype(np.float32) / 255.0, a], axis=2)  # Blender rows start at the bottom
    img.pixels.foreach_set(rgba.ravel())
    img.pack()
    x0, x1, y0, y1 = (float(v) for v in extent_m)
    verts = [tuple(units.m_to_bu(scene, [x, y, z_m])) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, st in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = st
    mat = emission_image_material(image_name, img, interpolation="Closest")
    mesh.materials.append(mat)
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)
    obj.hide_render = True
    if tag is not None:
        obj[OVERLAY_KEY] = tag
    return obj


def raster_extent_m(raster) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) world metres of a :class:`core.plan.coverage.FloorRaster`'s outer cell edges."""
    rows, cols = raster.shape
    return (
        raster.x0_m,
        raster.x0_m + cols * raster.resolution_m,
        raster.y1_m - rows * raster.resolution_m,
        raster.y1_m,
    )


def add_overlap_heatmap(scene, cov):
    """A plane over the floor's bounding box textured with the overlap count (cameras per point)."""
    return add_image_plane(
        scene,
        overlap_rgb(cov),
        raster_extent_m(cov.raster),
        "Overlap heatmap",
        collection=_collection(scene, INSPECT_COLLECTION),
        image_name="Domino overlap",
    )


def remove_overlays(scene, tag: str) -> int:
    """Delete the objects carrying ``obj[OVERLAY_KEY] == tag`` (and their meshes); returns how many."""
    objs = [o for o in scene.objects if o.get(OVERLAY_KEY) == tag]
    for o in objs:
        me = o.data if o.type == "MESH" else None
        bpy.data.objects.remove(o, do_unlink=True)
        if me is not None and me.users == 0:
            bpy.data.meshes.remove(me)
    return len(objs)
