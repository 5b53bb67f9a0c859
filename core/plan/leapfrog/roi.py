"""The region of interest of a big floor: where the planner builds its lattice map and tile graph.

On a floor whose bounding box holds more than ``PlanOptions.roi_min_cells`` lattice cells (about
90 x 90 m), the planner only looks at the cells near what the cameras see: every camera's
footprint window (:func:`core.plan.leapfrog.visibility.view_window`, the only dots it can see),
grown by ``ROI_MARGIN_CELLS`` so bridges can turn around walls there, and corridor bands along a
minimum spanning tree of the windows, so tiles can be chained from one group of cameras to the
next. Cells outside are treated as unusable. A 1 km x 1 km floor with a few cameras then costs
what a small floor does; cameras spread all over it cost what their windows and the corridors
between them do.

If walls cut a corridor, :func:`corridor_hulls` gives the whole box between the two windows for a
second try (the planner rebuilds the map once when cameras end up in separate tile-graph
components).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csgraph, csr_matrix

from ..layout import Lattice, lattice_map_extent

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ...plan.site import Site
    from ...target import Placement

#: Cells added around every camera window (about 3-4 m).
ROI_MARGIN_CELLS = 8
#: Half-width of a corridor band between two windows, cells.
CORRIDOR_HALF_WIDTH_CELLS = 4


def _window_cells(camera, lattice: Lattice, extent, margin: int) -> tuple[int, int, int, int]:
    from ..coverage import image_border_on_floor_m

    i0, j0, ni, nj = extent
    ext = lattice.to_world(np.array([[i0, j0], [i0 + ni - 1, j0 + nj - 1]], float))
    span = float(np.linalg.norm(ext[1] - ext[0])) + 1.0
    pos = camera.position_m
    border = image_border_on_floor_m(camera, n_per_side=24, max_range_m=span + float(np.hypot(*pos[:2])))
    border = np.vstack([border, pos[None, :2]])
    buv = lattice.to_lattice(border)
    a_lo = int(np.clip(np.floor(buv[:, 0].min()) - margin - i0, 0, ni))
    a_hi = int(np.clip(np.ceil(buv[:, 0].max()) + margin + 1 - i0, 0, ni))
    b_lo = int(np.clip(np.floor(buv[:, 1].min()) - margin - j0, 0, nj))
    b_hi = int(np.clip(np.ceil(buv[:, 1].max()) + margin + 1 - j0, 0, nj))
    return a_lo, b_lo, a_hi, b_hi


def _gap(p, q) -> float:
    du = max(0, q[0] - p[2], p[0] - q[2])
    dv = max(0, q[1] - p[3], p[1] - q[3])
    return float(max(du, dv))


def _tree(boxes) -> list[tuple[int, int]]:
    n = len(boxes)
    if n < 2:
        return []
    W = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            W[i, j] = _gap(boxes[i], boxes[j]) + 1e-3  # zero weights would mean "no edge"
    T = csgraph.minimum_spanning_tree(csr_matrix(W)).tocoo()
    return [(int(a), int(b)) for a, b in zip(T.row, T.col)]


def _nearest_points(p, q):
    """Cells of boxes p and q (a0, b0, a1, b1) nearest to each other."""
    pa = np.clip((q[0] + q[2] - 1) / 2.0, p[0], p[2] - 1)
    pb = np.clip((q[1] + q[3] - 1) / 2.0, p[1], p[3] - 1)
    qa = np.clip(pa, q[0], q[2] - 1)
    qb = np.clip(pb, q[1], q[3] - 1)
    pa = np.clip(qa, p[0], p[2] - 1)
    pb = np.clip(qb, p[1], p[3] - 1)
    return np.array([pa, pb]), np.array([qa, qb])


def camera_windows(site: Site, lattice: Lattice, margin: int = ROI_MARGIN_CELLS) -> list[tuple[int, int, int, int]]:
    """Every camera's footprint window grown by ``margin`` cells, in the cells of the site's map."""
    extent = lattice_map_extent(site.floor_m, lattice)
    return [_window_cells(sc.to_camera(), lattice, extent, margin) for sc in site.cameras]


def region_of_interest(site: Site, lattice: Lattice, *, hulls: bool = False) -> np.ndarray:
    """(ni, nj) bool over the site's map cells (:func:`core.plan.layout.lattice_map_extent`): the
    cameras' windows and the corridors joining them (``hulls``: the whole box between two joined
    windows instead of a band)."""
    i0, j0, ni, nj = lattice_map_extent(site.floor_m, lattice)
    roi = np.zeros((ni, nj), bool)
    boxes = camera_windows(site, lattice)
    for a0, b0, a1, b1 in boxes:
        roi[a0:a1, b0:b1] = True
    w = CORRIDOR_HALF_WIDTH_CELLS
    for i, j in _tree(boxes):
        p, q = boxes[i], boxes[j]
        if _gap(p, q) <= 0:
            continue
        if hulls:
            a0, b0 = min(p[0], q[0]), min(p[1], q[1])
            a1, b1 = max(p[2], q[2]), max(p[3], q[3])
            roi[a0:a1, b0:b1] = True
            continue
        s, t = _nearest_points(p, q)
        n = int(np.ceil(np.abs(t - s).max())) + 1
        pts = np.rint(s[None] + np.linspace(0.0, 1.0, n)[:, None] * (t - s)[None]).astype(np.int64)
        for da in range(-w, w + 1):
            aa = np.clip(pts[:, 0] + da, 0, ni - 1)
            for db in range(-w, w + 1):
                roi[aa, np.clip(pts[:, 1] + db, 0, nj - 1)] = True
    return roi


def placements_roi(
    placements: Iterable[Placement], lattice: Lattice, floor_m: np.ndarray, margin: int = 1
) -> np.ndarray:
    """(ni, nj) bool: the cells under ``placements`` grown by ``margin`` (what checking a plan needs)."""
    i0, j0, ni, nj = lattice_map_extent(floor_m, lattice)
    roi = np.zeros((ni, nj), bool)
    for p in placements:
        outline = lattice.to_lattice(p.outline_world_m(lattice.target))
        lo = np.floor(outline.min(axis=0) + 0.5).astype(int) - margin
        hi = np.ceil(outline.max(axis=0) - 0.5).astype(int) + margin + 1
        roi[max(lo[0] - i0, 0) : max(hi[0] - i0, 0), max(lo[1] - j0, 0) : max(hi[1] - j0, 0)] = True
    return roi
