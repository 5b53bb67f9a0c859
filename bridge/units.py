"""Scene units: core works in metres; Blender scenes may use ``unit_settings.scale_length``.

A Blender unit (BU) equals ``scale_length`` metres, so ``bu = m / scale_length``.
"""

from __future__ import annotations

import numpy as np


def metres_per_bu(scene) -> float:
    """Metres per Blender unit for ``scene`` (1.0 unless the user changed the unit scale)."""
    s = float(scene.unit_settings.scale_length) if scene is not None else 1.0
    return s if s > 0 else 1.0


def m_to_bu(scene, value_m):
    """Metres -> Blender units (scalar or array)."""
    return np.asarray(value_m, dtype=float) / metres_per_bu(scene)


def bu_to_m(scene, value_bu):
    """Blender units -> metres (scalar or array)."""
    return np.asarray(value_bu, dtype=float) * metres_per_bu(scene)


def matrix_world_m_to_bu(scene, M_m: np.ndarray) -> np.ndarray:
    """A 4x4 rigid transform with translation in metres -> translation in Blender units."""
    M = np.array(M_m, dtype=float)
    M[:3, 3] = M[:3, 3] / metres_per_bu(scene)
    return M


def matrix_world_bu_to_m(scene, M_bu) -> np.ndarray:
    """Inverse of :func:`matrix_world_m_to_bu`."""
    M = np.array(M_bu, dtype=float)
    M[:3, 3] = M[:3, 3] * metres_per_bu(scene)
    return M


def world_matrix_bu(obj) -> np.ndarray:
    """``obj``'s 4x4 world matrix (Blender units) from its own transform and its parents'.

    ``matrix_world`` is only valid after the depsgraph evaluated the object, which it never does for
    objects in hidden collections (the tiles of other leapfrog steps) after a file is opened; the
    transform channels always are. Objects with constraints or a non-object parent use
    ``matrix_world`` (the evaluated pose is the only one there).
    """
    if len(obj.constraints) or (obj.parent is not None and obj.parent_type != "OBJECT"):
        return np.array(obj.matrix_world, dtype=float)
    M = np.array(obj.matrix_basis, dtype=float)
    if obj.parent is not None:
        M = world_matrix_bu(obj.parent) @ np.array(obj.matrix_parent_inverse, dtype=float) @ M
    return M
