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
