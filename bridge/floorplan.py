"""Floorplan reference: an image on a plane on the floor, scaled to metres.

Pixel (u, v) of the floorplan maps to world ``x = (u - u0) / ppm``, ``y = (v0 - v) / ppm``
(image v runs down, world y up; core.plan.site.Floorplan). The plane sits 1 mm below the floor so
floor, tiles and coverage maps draw over it.
"""

from __future__ import annotations

import numpy as np

from . import units
from .materials import emission_image_material

FLOORPLAN_Z_M = -0.001


def import_floorplan(
    scene, image_path: str, *, pixels_per_m: float, origin_px=(0.0, 0.0), collection=None, name: str = "Floorplan"
):
    """A textured plane showing the floorplan at true scale; returns the object."""
    import bpy

    img = bpy.data.images.load(str(image_path), check_existing=True)
    w, h = img.size
    if w == 0 or h == 0:
        raise ValueError(f"{image_path}: the image is empty or unreadable")
    u0, v0 = origin_px
    corners_px = np.array([[-0.5, h - 0.5], [w - 0.5, h - 0.5], [w - 0.5, -0.5], [-0.5, -0.5]])
    xy = np.column_stack([(corners_px[:, 0] - u0) / pixels_per_m, (v0 - corners_px[:, 1]) / pixels_per_m])
    verts = [tuple(units.m_to_bu(scene, [x, y, FLOORPLAN_Z_M])) for x, y in xy]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, (s, t) in zip(uv.data, [(0, 0), (1, 0), (1, 1), (0, 1)]):
        loop.uv = (s, t)
    mesh.materials.append(emission_image_material(f"{name} Image", img))
    obj = bpy.data.objects.get(name)
    if obj is not None and obj.get("domino_floorplan") is not None:
        obj.data = mesh
    else:
        obj = bpy.data.objects.new(name, mesh)
        (collection or scene.collection).objects.link(obj)
    obj["domino_floorplan"] = {
        "image": str(image_path),
        "pixels_per_m": float(pixels_per_m),
        "origin_px": [float(u0), float(v0)],
    }
    obj.hide_select = False
    if getattr(obj, "domino", None) is not None:
        obj.domino.role = "FLOORPLAN"
    return obj


def scale_about(obj, scene, a_m, b_m, distance_m: float) -> float:
    """Scale ``obj`` about world point ``a_m`` so that |a - b| becomes ``distance_m``; returns the factor.

    The two points are world XY(Z) positions picked on the floorplan (e.g. two marker empties).
    """
    from mathutils import Matrix, Vector

    a = np.asarray(a_m, dtype=float)
    b = np.asarray(b_m, dtype=float)
    d = float(np.linalg.norm((b - a)[:2]))
    if d < 1e-9:
        raise ValueError("the two measure points coincide: move one of them")
    if distance_m <= 0:
        raise ValueError("the real distance must be positive")
    factor = distance_m / d
    a_bu = Vector(units.m_to_bu(scene, a).tolist())
    S = Matrix.Translation(a_bu) @ Matrix.Diagonal((factor, factor, 1.0, 1.0)) @ Matrix.Translation(-a_bu)
    obj.matrix_world = S @ obj.matrix_world
    fp = obj.get("domino_floorplan")
    if fp is not None:
        fp = {k: fp[k] for k in fp.keys()}
        ppm = float(fp["pixels_per_m"])
        u0, v0 = (float(x) for x in fp["origin_px"])
        # world x' = a + f (x - a) with x = (u - u0) / ppm: the pixel now at world 0 and the new scale
        fp["origin_px"] = [u0 + ppm * a[0] * (1.0 - 1.0 / factor), v0 - ppm * a[1] * (1.0 - 1.0 / factor)]
        fp["pixels_per_m"] = ppm / factor
        obj["domino_floorplan"] = fp
    return factor
