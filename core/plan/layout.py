"""Tile lattice geometry for domino layouts (Olsen & Hoover 2001, Sec. 1 and 3).

The dots of adjoining tiles form one lattice: pitch ``L/2`` (0.510 m) along the tiles' length and
``W/2`` (0.382 m) along their width (docs/file_format.md). Tiles adjoin "side by side and end to end" and,
thanks to the midpoint marks of Sec. 3 ("three potential alignments (either side or the
midpoint)"), may be offset from each other by whole pitches. So every tile lies on a **cell
grid**: cell (i, j) is the rectangle of one pitch by one pitch centred on lattice dot (i, j).
A full tile (``dotted`` / ``blank``) covers 2 x 2 cells, ``half_length`` 1 x 2 and ``half_width``
2 x 1 (cells along the length x cells along the width). A dotted tile anchored at (i, j) carries
the dots (i, j), (i+1, j), (i, j+1), (i+1, j+1): one dot at the centre of each of its cells.

Lattice coordinates (u, v) are in pitches: ``xy = origin_m + u * a + v * b`` with
``a = pitch_length_m * (cos yaw, sin yaw)`` and ``b = pitch_width_m * (-sin yaw, cos yaw)``; dot
(i, j) is at (u, v) = (i, j) and cell (i, j) spans [i - 1/2, i + 1/2] x [j - 1/2, j + 1/2]. Every
tile has the lattice's yaw (a tile turned by 90 degrees would swap the pitches and break the lattice;
180 degrees is equivalent and is normalised away by :func:`snap_placement`).

This module is pure geometry: point-in-polygon, segment/box tests, which cells and tile anchors
are usable on a floor with walls (:class:`LatticeMap`), tile adjacency, step membership helpers,
filling a region with tiles and the printable dot template.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..target import DominoTarget, Placement

if TYPE_CHECKING:
    from collections.abc import Iterable
    from typing import Any

    from ..hints import ArrayLike, PathLike

#: Tile shapes in cells (along the length, along the width).
SHAPES: dict[str, tuple[int, int]] = {"full": (2, 2), "half_length": (1, 2), "half_width": (2, 1)}
SHAPE_NAMES: tuple[str, ...] = ("full", "half_length", "half_width")
#: The shape of each tile kind.
KIND_SHAPE: dict[str, str] = {
    "dotted": "full",
    "blank": "full",
    "half_length": "half_length",
    "half_width": "half_width",
}
#: Geometric tolerance in lattice units (pitches), about 0.4 mm.
EPS_CELLS = 1e-3


# ----------------------------------------------------------------------------- polygons, segments
def points_in_polygon(points_xy: np.ndarray, polygon_xy: np.ndarray) -> np.ndarray:
    """Even-odd test: which points lie inside a simple polygon. Vectorised over points.

    Args:
        points_xy: (M, 2) points.
        polygon_xy: (N, 2) polygon vertices (either orientation, not closed).

    Returns:
        (M,) bool. Points exactly on the boundary may go either way.
    """
    p = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    poly = np.asarray(polygon_xy, dtype=float).reshape(-1, 2)
    x, y = p[:, 0], p[:, 1]
    inside = np.zeros(len(p), dtype=bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for k in range(len(poly)):
        ya, yb = y0[k], y1[k]
        if ya == yb:
            continue
        crosses = (ya > y) != (yb > y)
        x_at = x0[k] + (y - ya) * (x1[k] - x0[k]) / (yb - ya)
        inside ^= crosses & (x < x_at)
    return inside


def polygon_area_m2(polygon_xy: np.ndarray) -> float:
    """Signed shoelace area (positive for counter-clockwise)."""
    p = np.asarray(polygon_xy, dtype=float).reshape(-1, 2)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def segments_hit_boxes(segments: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Which axis-aligned open boxes are intersected by any segment (Liang-Barsky clipping).

    Args:
        segments: (K, 2, 2) segments [[x0, y0], [x1, y1]].
        boxes: (M, 4) boxes [xmin, ymin, xmax, ymax]; shrink them beforehand to make the test
            strict (a segment along a box edge then does not hit it).

    Returns:
        (M,) bool.
    """
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    hit = np.zeros(len(b), dtype=bool)
    for seg in np.asarray(segments, dtype=float).reshape(-1, 2, 2):
        p0, d = seg[0], seg[1] - seg[0]
        t_in = np.zeros(len(b))
        t_out = np.ones(len(b))
        ok = np.ones(len(b), dtype=bool)
        for ax in (0, 1):
            lo, hi = b[:, ax], b[:, ax + 2]
            if abs(d[ax]) < 1e-15:
                ok &= (p0[ax] > lo) & (p0[ax] < hi)
                continue
            t1 = (lo - p0[ax]) / d[ax]
            t2 = (hi - p0[ax]) / d[ax]
            t_in = np.maximum(t_in, np.minimum(t1, t2))
            t_out = np.minimum(t_out, np.maximum(t1, t2))
        hit |= ok & (t_in < t_out)
    return hit


def segments_intersect(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Proper-or-touching intersection of segment pairs p0-p1 and q0-q1 (broadcasting (..., 2))."""
    d1 = p1 - p0
    d2 = q1 - q0
    den = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    w = q0 - p0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * d2[..., 1] - w[..., 1] * d2[..., 0]) / den
        s = (w[..., 0] * d1[..., 1] - w[..., 1] * d1[..., 0]) / den
    return (np.abs(den) > 1e-15) & (t >= 0) & (t <= 1) & (s >= 0) & (s <= 1)


def polygon_is_simple(polygon_xy: np.ndarray) -> bool:
    """True when no two non-adjacent edges of the polygon intersect (O(n^2), fine for floorplans)."""
    p = np.asarray(polygon_xy, dtype=float).reshape(-1, 2)
    n = len(p)
    if n < 3:
        return False
    a0, a1 = p, np.roll(p, -1, axis=0)
    hit = segments_intersect(a0[:, None], a1[:, None], a0[None, :], a1[None, :])
    idx = np.arange(n)
    adjacent = (np.abs(idx[:, None] - idx[None, :]) <= 1) | (np.abs(idx[:, None] - idx[None, :]) == n - 1)
    return not bool(np.any(hit & ~adjacent))


# ----------------------------------------------------------------------------- the lattice
@dataclass(frozen=True)
class Lattice:
    """The dot lattice every tile snaps to.

    Attributes:
        origin_m: world XY of lattice dot (0, 0), metres.
        yaw_deg: direction of the tiles' length (lattice u axis), counter-clockwise from +X.
        target: tile and dot dimensions.
    """

    origin_m: tuple[float, float] = (0.255, 0.191)
    yaw_deg: float = 0.0
    target: DominoTarget = field(default_factory=DominoTarget)

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin_m", tuple(float(x) for x in self.origin_m))
        object.__setattr__(self, "yaw_deg", float(self.yaw_deg))

    @classmethod
    def for_floor(cls, floor_m: np.ndarray, target: DominoTarget, yaw_deg: float = 0.0) -> Lattice:
        """A lattice whose tile corners line up with the floor's (min-u, min-v) bounding-box corner."""
        lat = cls((0.0, 0.0), yaw_deg, target)
        uv = lat.to_lattice(np.asarray(floor_m, dtype=float))
        lo = uv.min(axis=0)
        return cls(tuple(lat.to_world(lo + 0.5)[0]), yaw_deg, target)

    @property
    def axes_m(self) -> np.ndarray:
        """(2, 2) matrix whose columns are the world steps a (one pitch along u) and b (along v)."""
        c, s = np.cos(np.radians(self.yaw_deg)), np.sin(np.radians(self.yaw_deg))
        return np.array(
            [
                [c * self.target.pitch_length_m, -s * self.target.pitch_width_m],
                [s * self.target.pitch_length_m, c * self.target.pitch_width_m],
            ]
        )

    def to_world(self, uv: np.ndarray) -> np.ndarray:
        """Lattice (N, 2) (u, v) in pitches -> world XY (N, 2) metres."""
        return np.asarray(uv, dtype=float).reshape(-1, 2) @ self.axes_m.T + np.asarray(self.origin_m)

    def to_lattice(self, xy_m: np.ndarray) -> np.ndarray:
        """World XY (N, 2) metres -> lattice (N, 2) (u, v) in pitches."""
        d = np.asarray(xy_m, dtype=float).reshape(-1, 2) - np.asarray(self.origin_m)
        return d @ np.linalg.inv(self.axes_m).T

    def dot_world_m(self, i: ArrayLike, j: ArrayLike) -> np.ndarray:
        """World XY (N, 2) of lattice dots (i, j) (broadcast arrays or scalars)."""
        i, j = np.broadcast_arrays(np.asarray(i, dtype=float), np.asarray(j, dtype=float))
        return self.to_world(np.column_stack([i.ravel(), j.ravel()]))

    def snap_dot(self, xy_m: np.ndarray) -> np.ndarray:
        """Integer lattice indices (N, 2) of the dots nearest to world points (N, 2)."""
        return np.rint(self.to_lattice(xy_m)).astype(int)

    def tile_corner_m(self, i: int, j: int) -> tuple[float, float]:
        """``corner_m`` of a tile anchored at cell (i, j) (its lowest cell): lattice (i - 1/2, j - 1/2)."""
        c = self.to_world(np.array([[i - 0.5, j - 0.5]]))[0]
        return (float(c[0]), float(c[1]))

    def placement(self, pid: str, kind: str, i: int, j: int, **kw: Any) -> Placement:
        """A :class:`Placement` of ``kind`` anchored at cell (i, j) with the lattice's yaw."""
        if kind not in KIND_SHAPE:
            raise ValueError(f"unknown tile kind {kind!r}; use one of {', '.join(KIND_SHAPE)}")
        return Placement(id=pid, kind=kind, corner_m=self.tile_corner_m(i, j), yaw_deg=self.yaw_deg, **kw)

    def anchor_of(self, placement: Placement, tol_m: float = 0.02) -> tuple[int, int]:
        """Cell (i, j) at which a lattice-aligned placement is anchored.

        Raises:
            ValueError: the placement is more than ``tol_m`` off the lattice (use :func:`snap_placement`).
        """
        p = snap_placement(self, placement)
        turned = abs(((placement.yaw_deg - self.yaw_deg + 180.0) % 360.0) - 180.0) > 90.0
        if not turned and np.hypot(*np.subtract(p.corner_m, placement.corner_m)) > tol_m:
            raise ValueError(f"placement {placement.id} is not on the lattice; snap it first")
        ij = np.rint(self.to_lattice(np.array([p.corner_m]))[0] + 0.5)
        return int(ij[0]), int(ij[1])


def snap_placement(lattice: Lattice, placement: Placement) -> Placement:
    """The lattice-aligned placement nearest to ``placement`` (same id, kind and other fields).

    The yaw is snapped to the lattice yaw; a tile turned by 180 degrees covers the same cells as an
    unturned one whose corner is the opposite corner, so it is normalised to the lattice yaw.

    Raises:
        ValueError: the tile is turned by about 90 degrees (its dots would not join the lattice).
    """
    d = (placement.yaw_deg - lattice.yaw_deg) % 360.0
    n = int(np.rint(d / 90.0)) % 4
    if n in (1, 3):
        raise ValueError(
            f"placement {placement.id} is turned {d:.0f} deg from the lattice: its dots "
            "would not continue the lattice; turn it by 0 or 180 deg"
        )
    L, W = lattice.target.tile_size_m(placement.kind)
    corner = np.asarray(placement.corner_m, dtype=float)
    if n == 2:
        a = np.radians(placement.yaw_deg)
        ex, ey = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        corner = corner + L * ex + W * ey
    uv = lattice.to_lattice(corner[None])[0] + 0.5
    ij = np.rint(uv)
    return Placement(
        id=placement.id,
        kind=placement.kind,
        corner_m=lattice.tile_corner_m(int(ij[0]), int(ij[1])),
        yaw_deg=lattice.yaw_deg,
        steps=placement.steps,
        adjoins=placement.adjoins,
        surveyed=placement.surveyed,
        sigma_m=placement.sigma_m,
        sigma_yaw_deg=placement.sigma_yaw_deg,
    )


def tile_cells(shape: str, i: int, j: int) -> list[tuple[int, int]]:
    """Cells (i, j) covered by a tile of ``shape`` anchored at (i, j)."""
    w, h = SHAPES[shape]
    return [(i + a, j + b) for a in range(w) for b in range(h)]


def tiles_overlap(shape_a: str, ia: int, ja: int, shape_b: str, ib: int, jb: int) -> bool:
    """True when two anchored tiles share a cell."""
    wa, ha = SHAPES[shape_a]
    wb, hb = SHAPES[shape_b]
    return ia < ib + wb and ib < ia + wa and ja < jb + hb and jb < ja + ha


def tiles_touch(shape_a: str, ia: int, ja: int, shape_b: str, ib: int, jb: int) -> bool:
    """True when two non-overlapping anchored tiles share a piece of edge (side by side or end to end)."""
    wa, ha = SHAPES[shape_a]
    wb, hb = SHAPES[shape_b]
    if tiles_overlap(shape_a, ia, ja, shape_b, ib, jb):
        return False
    v_overlap = ja < jb + hb and jb < ja + ha
    u_overlap = ia < ib + wb and ib < ia + wa
    return (v_overlap and (ib == ia + wa or ia == ib + wb)) or (u_overlap and (jb == ja + ha or ja == jb + hb))


def _adjacency_offsets(shape_a: str, shape_b: str) -> list[tuple[int, int, list[tuple[str, int, int]]]]:
    """Offsets (di, dj) of a ``shape_b`` tile touching a ``shape_a`` tile anchored at (0, 0).

    Each offset comes with the unit cell edges the two tiles share, as ("u", i, j) for the edge
    between cells (i, j) and (i+1, j), or ("v", i, j) between (i, j) and (i, j+1), relative to A.
    """
    wa, ha = SHAPES[shape_a]
    wb, hb = SHAPES[shape_b]
    out = []
    for dj in range(-hb + 1, ha):
        ys = [y for y in range(max(0, dj), min(ha, dj + hb))]
        out.append((wa, dj, [("u", wa - 1, y) for y in ys]))
        out.append((-wb, dj, [("u", -1, y) for y in ys]))
    for di in range(-wb + 1, wa):
        xs = [x for x in range(max(0, di), min(wa, di + wb))]
        out.append((di, ha, [("v", x, ha - 1) for x in xs]))
        out.append((di, -hb, [("v", x, -1) for x in xs]))
    return out


@dataclass(frozen=True, eq=False)
class LatticeMap:
    """Which cells, cell edges and tile anchors are usable on a floor with walls.

    Arrays cover cells ``i0 <= i < i0 + ni``, ``j0 <= j < j0 + nj`` (the floor's bounding box in
    lattice units); index them with ``[i - i0, j - j0]``.

    Attributes:
        lattice: the dot lattice.
        i0, j0: lattice index of the first cell.
        cell_ok: (ni, nj) bool: the cell lies inside the floor and no wall cuts it.
        open_u: (ni, nj) bool: the edge between cells (i, j) and (i+1, j) is crossed by no wall
            (False in the last row).
        open_v: (ni, nj) bool: the edge between (i, j) and (i, j+1) is crossed by no wall.
        tile_ok: shape -> (ni, nj) bool: a tile of that shape anchored at the cell fits (all its
            cells usable and no wall through it).
        walls_uv: (K, 2, 2) walls in lattice units.
    """

    lattice: Lattice
    i0: int
    j0: int
    cell_ok: np.ndarray
    open_u: np.ndarray
    open_v: np.ndarray
    tile_ok: dict
    walls_uv: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.cell_ok.shape

    def inside(self, i: ArrayLike, j: ArrayLike) -> np.ndarray:
        """Bool mask: index (i, j) lies inside the map's arrays."""
        ni, nj = self.shape
        i, j = np.asarray(i), np.asarray(j)
        return (i >= self.i0) & (i < self.i0 + ni) & (j >= self.j0) & (j < self.j0 + nj)

    def tile_fits(self, shape: str, i: int, j: int) -> bool:
        """True when a tile of ``shape`` anchored at (i, j) lies on the floor and crosses no wall."""
        if not bool(self.inside(i, j)):
            return False
        return bool(self.tile_ok[shape][i - self.i0, j - self.j0])

    def edge_open(self, kind: str, i: int, j: int) -> bool:
        """Whether unit edge ("u"|"v", i, j) is open (inside the map and crossed by no wall)."""
        if not bool(self.inside(i, j)):
            return False
        arr = self.open_u if kind == "u" else self.open_v
        return bool(arr[i - self.i0, j - self.j0])

    def tiles_adjoin(self, shape_a: str, ia: int, ja: int, shape_b: str, ib: int, jb: int) -> bool:
        """True when the tiles touch along at least one unit edge that no wall blocks."""
        if not tiles_touch(shape_a, ia, ja, shape_b, ib, jb):
            return False
        for di, dj, edges in _adjacency_offsets(shape_a, shape_b):
            if (di, dj) == (ib - ia, jb - ja):
                return any(self.edge_open(k, ia + x, ja + y) for k, x, y in edges)
        return False

    def cell_centres_m(
        self, a_lo: int = 0, a_hi: int | None = None, b_lo: int = 0, b_hi: int | None = None
    ) -> np.ndarray:
        """(na, nb, 2) world XY of the cells' centres (= their lattice dots) over the local box
        a_lo <= a < a_hi, b_lo <= b < b_hi (default: the whole map)."""
        ni, nj = self.shape
        a_hi = ni if a_hi is None else a_hi
        b_hi = nj if b_hi is None else b_hi
        ii, jj = np.meshgrid(
            np.arange(self.i0 + a_lo, self.i0 + a_hi), np.arange(self.j0 + b_lo, self.j0 + b_hi), indexing="ij"
        )
        return self.lattice.dot_world_m(ii, jj).reshape(ii.shape[0], ii.shape[1], 2)


def lattice_map_extent(floor_m: np.ndarray, lattice: Lattice) -> tuple[int, int, int, int]:
    """(i0, j0, ni, nj): the cells of :func:`build_lattice_map`'s arrays (the floor's bounding box)."""
    floor_uv = lattice.to_lattice(floor_m)
    lo = np.floor(floor_uv.min(axis=0) + 0.5 - EPS_CELLS).astype(int)
    hi = np.ceil(floor_uv.max(axis=0) - 0.5 + EPS_CELLS).astype(int)
    return int(lo[0]), int(lo[1]), int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)


def build_lattice_map(
    floor_m: np.ndarray, walls_m: np.ndarray, lattice: Lattice, roi: np.ndarray | None = None
) -> LatticeMap:
    """Usable cells, edges and tile anchors of a floor polygon with wall segments.

    A cell is usable when its (slightly shrunk) rectangle lies inside the floor polygon (its four
    corners inside and no polygon edge through it) and no wall passes through it; a cell edge is
    open when no wall touches it (walls have zero thickness: a wall along a cell edge closes it).
    A tile fits when all its cells are usable and its internal edges are open.

    Args:
        floor_m: (N, 2) floor polygon, world metres.
        walls_m: (K, 2, 2) wall segments, world metres (K may be 0).
        lattice: the dot lattice.
        roi: optional (ni, nj) bool over the map's cells (:func:`lattice_map_extent`): only these
            cells may be usable (the others are left out, and nothing is computed for them) and the
            map covers their bounding box only, so a huge floor costs what the region of interest
            does.
    """
    i0, j0, ni, nj = lattice_map_extent(floor_m, lattice)
    floor_uv = lattice.to_lattice(floor_m)
    walls = np.asarray(walls_m, dtype=float).reshape(-1, 2, 2)
    walls_uv = lattice.to_lattice(walls.reshape(-1, 2)).reshape(-1, 2, 2)
    if roi is None:
        sel = np.arange(ni * nj)
    else:
        if roi.shape != (ni, nj):
            raise ValueError(f"roi must be a ({ni}, {nj}) mask over the map's cells")
        # the map's arrays cover the region's bounding box only (cells outside it are unusable)
        rows, cols = np.flatnonzero(roi.any(axis=1)), np.flatnonzero(roi.any(axis=0))
        if len(rows):
            roi = roi[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
            i0, j0 = i0 + int(rows[0]), j0 + int(cols[0])
            ni, nj = roi.shape
        sel = np.flatnonzero(roi.ravel())
    ia, ja = sel // nj, sel % nj
    u, v = (ia + i0).astype(float), (ja + j0).astype(float)
    e = EPS_CELLS
    cell_ok = np.zeros(ni * nj, bool)
    open_u = np.zeros(ni * nj, bool)
    open_v = np.zeros(ni * nj, bool)
    floor_edges = np.stack([floor_uv, np.roll(floor_uv, -1, axis=0)], axis=1)
    for c0 in range(0, len(sel), 1 << 18):  # chunks keep the temporaries small on big floors
        c1 = min(c0 + (1 << 18), len(sel))
        uu, vv = u[c0:c1], v[c0:c1]
        boxes = np.column_stack([uu - 0.5 + e, vv - 0.5 + e, uu + 0.5 - e, vv + 0.5 - e])
        corners = np.concatenate([boxes[:, [0, 1]], boxes[:, [2, 1]], boxes[:, [2, 3]], boxes[:, [0, 3]]])
        inside = points_in_polygon(corners, floor_uv).reshape(4, -1).all(axis=0)
        ok = inside & ~segments_hit_boxes(floor_edges, boxes)
        if len(walls_uv):
            ok &= ~segments_hit_boxes(walls_uv, boxes)
        cell_ok[sel[c0:c1]] = ok
        # unit edges as thin boxes (shrunk at the ends so walls merely touching a lattice corner pass)
        if len(walls_uv):
            box_u = np.column_stack([uu + 0.5 - e, vv - 0.5 + e, uu + 0.5 + e, vv + 0.5 - e])
            box_v = np.column_stack([uu - 0.5 + e, vv + 0.5 - e, uu + 0.5 - e, vv + 0.5 + e])
            open_u[sel[c0:c1]] = ~segments_hit_boxes(walls_uv, box_u)
            open_v[sel[c0:c1]] = ~segments_hit_boxes(walls_uv, box_v)
        else:
            open_u[sel[c0:c1]] = True
            open_v[sel[c0:c1]] = True
    cell_ok = cell_ok.reshape(ni, nj)
    open_u = open_u.reshape(ni, nj)
    open_v = open_v.reshape(ni, nj)
    # edges to a neighbour outside the map are closed; edges between unusable cells do not matter
    open_u[-1, :] = False
    open_v[:, -1] = False
    open_u[:-1, :] &= cell_ok[:-1, :] & cell_ok[1:, :]
    open_v[:, :-1] &= cell_ok[:, :-1] & cell_ok[:, 1:]
    tile_ok = {}
    for shape, (w, h) in SHAPES.items():
        t = np.zeros((ni, nj), dtype=bool)
        core = np.ones((ni - w + 1, nj - h + 1), dtype=bool) if ni >= w and nj >= h else np.zeros((0, 0), bool)
        if core.size:
            for a in range(w):
                for b in range(h):
                    core &= cell_ok[a : ni - w + 1 + a, b : nj - h + 1 + b]
                    if a < w - 1:
                        core &= open_u[a : ni - w + 1 + a, b : nj - h + 1 + b]
                    if b < h - 1:
                        core &= open_v[a : ni - w + 1 + a, b : nj - h + 1 + b]
            t[: ni - w + 1, : nj - h + 1] = core
        tile_ok[shape] = t
    return LatticeMap(
        lattice=lattice,
        i0=i0,
        j0=j0,
        cell_ok=cell_ok,
        open_u=open_u,
        open_v=open_v,
        tile_ok=tile_ok,
        walls_uv=walls_uv,
    )


def tile_crosses_wall(placement: Placement, target: DominoTarget, walls_m: np.ndarray, tol_m: float = 5e-4) -> bool:
    """True when a wall segment passes through the tile's interior (shrunk by ``tol_m``)."""
    walls = np.asarray(walls_m, dtype=float).reshape(-1, 2, 2)
    if not len(walls):
        return False
    R = np.array(
        [
            [np.cos(np.radians(placement.yaw_deg)), -np.sin(np.radians(placement.yaw_deg))],
            [np.sin(np.radians(placement.yaw_deg)), np.cos(np.radians(placement.yaw_deg))],
        ]
    )
    local = (walls.reshape(-1, 2) - np.asarray(placement.corner_m)) @ R
    L, W = target.tile_size_m(placement.kind)
    box = np.array([[tol_m, tol_m, L - tol_m, W - tol_m]])
    return bool(segments_hit_boxes(local.reshape(-1, 2, 2), box)[0])


def tile_inside_floor(placement: Placement, target: DominoTarget, floor_m: np.ndarray, tol_m: float = 5e-4) -> bool:
    """True when the tile (shrunk by ``tol_m``) lies inside the floor polygon."""
    a = np.radians(placement.yaw_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    floor = np.asarray(floor_m, dtype=float).reshape(-1, 2)
    local = (floor - np.asarray(placement.corner_m)) @ R
    L, W = target.tile_size_m(placement.kind)
    corners = np.array([[tol_m, tol_m], [L - tol_m, tol_m], [L - tol_m, W - tol_m], [tol_m, W - tol_m]])
    if not points_in_polygon(corners, local).all():
        return False
    edges = np.stack([local, np.roll(local, -1, axis=0)], axis=1)
    return not bool(segments_hit_boxes(edges, np.array([[tol_m, tol_m, L - tol_m, W - tol_m]]))[0])


# ----------------------------------------------------------------------------- steps and dots
def placements_in_step(placements: Iterable[Placement], step: int) -> list[Placement]:
    """The placements lying on the floor during ``step``."""
    return [p for p in placements if step in p.steps]


def dot_owners(placements: Iterable[Placement], target: DominoTarget, points_xy_m: np.ndarray) -> list[list[str]]:
    """For each world point, the ids of the placements that contain it (normally exactly one)."""
    pts = np.asarray(points_xy_m, dtype=float).reshape(-1, 2)
    owners: list[list[str]] = [[] for _ in range(len(pts))]
    for p in placements:
        for k in np.flatnonzero(p.contains_xy(target, pts)):
            owners[k].append(p.id)
    return owners


def step_dots_world_m(placements: Iterable[Placement], target: DominoTarget, step: int) -> np.ndarray:
    """World XY (N, 2) of every dot lying on the floor during ``step``."""
    pts = [p.dot_centres_world_m(target) for p in placements_in_step(placements, step)]
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def fill_region(
    lattice_map: LatticeMap,
    region_m: np.ndarray | None = None,
    *,
    kind: str = "dotted",
    fill_edges: bool = True,
    id_prefix: str = "t",
) -> list[Placement]:
    """Tile a polygonal floor region: full tiles on a 2 x 2 cell pattern, halves in the leftovers.

    Full tiles go on the anchors (i, j) with i - i_first and j - j_first even that fit the floor,
    avoid walls and have all cells inside ``region_m``; with ``fill_edges`` the cells left free
    are then covered by ``half_length`` / ``half_width`` tiles where those fit. Every tile lies on
    the lattice, so the dots of all dotted tiles continue one lattice.

    Args:
        lattice_map: from :func:`build_lattice_map`.
        region_m: (N, 2) world polygon to fill (default: the whole usable floor).
        kind: ``dotted`` or ``blank`` for the full tiles.
        fill_edges: also lay half tiles.
        id_prefix: placement ids are ``f"{id_prefix}{n:02d}"``.

    Returns:
        Placements (steps empty) in row-major order.
    """
    if KIND_SHAPE.get(kind) != "full":
        raise ValueError("fill_region lays full tiles: kind must be 'dotted' or 'blank'")
    lm = lattice_map
    ni, nj = lm.shape
    usable = lm.cell_ok.copy()
    if region_m is not None:
        centres = lm.cell_centres_m().reshape(-1, 2)
        usable &= points_in_polygon(centres, region_m).reshape(ni, nj)
    free = usable.copy()
    out: list[Placement] = []

    def region_ok(shape: str, a: int, b: int) -> bool:
        w, h = SHAPES[shape]
        return bool(lm.tile_ok[shape][a, b]) and a + w <= ni and b + h <= nj and bool(free[a : a + w, b : b + h].all())

    def lay(kind_: str, a: int, b: int) -> None:
        w, h = SHAPES[KIND_SHAPE[kind_]]
        free[a : a + w, b : b + h] = False
        out.append(lm.lattice.placement(f"{id_prefix}{len(out):02d}", kind_, lm.i0 + a, lm.j0 + b))

    rows = np.flatnonzero(usable.any(axis=1))
    cols = np.flatnonzero(usable.any(axis=0))
    if not len(rows):
        return out
    for b in range(int(cols[0]), nj, 2):
        for a in range(int(rows[0]), ni, 2):
            if region_ok("full", a, b):
                lay(kind, a, b)
    if fill_edges:
        for shape in ("half_length", "half_width"):
            for b in range(nj):
                for a in range(ni):
                    if region_ok(shape, a, b):
                        lay(shape, a, b)
    return out


# ----------------------------------------------------------------------------- printable template
def dot_template_image(
    target: DominoTarget | None = None, *, kind: str = "dotted", dpi: float = 50.0, margin_mm: float = 40.0
) -> np.ndarray:
    """A true-scale drawing of one tile for printing or cutting dots (BGR uint8 image).

    The tile outline, its dots (filled in the dot colour on the tile colour, as ``dot_polarity``
    says), the midpoint alignment marks of Olsen & Hoover Sec. 3, and the dimensions in mm
    (tile size, dot size, dot centres from the tile's corner) are drawn at ``dpi`` pixels per
    inch, so printing the PNG at that resolution gives the real size (the PNG writer of
    :func:`write_dot_template` stores the dpi). Large tiles at high dpi get big: 1020 x 764 mm at
    50 dpi is about 2100 x 1600 px.

    Args:
        target: tile and dot dimensions (default Olsen & Hoover's).
        kind: tile kind to draw.
        dpi: pixels per inch (> 0).
        margin_mm: white margin around the tile for the dimension lines.

    Returns:
        (H, W, 3) uint8 BGR image; the tile's local x runs to the right and its y upwards.
    """
    import cv2

    target = target or DominoTarget()
    if not dpi > 0:
        raise ValueError("dpi must be positive")
    L_mm, W_mm = (1000.0 * s for s in target.tile_size_m(kind))
    px_per_mm = dpi / 25.4
    w_px = int(round((L_mm + 2 * margin_mm) * px_per_mm))
    h_px = int(round((W_mm + 2 * margin_mm) * px_per_mm))
    img = np.full((h_px, w_px, 3), 255, np.uint8)

    def to_px(x_mm: float, y_mm: float) -> tuple[int, int]:
        return (int(round((x_mm + margin_mm) * px_per_mm)), int(round(h_px - (y_mm + margin_mm) * px_per_mm)))

    light = target.dot_polarity != "dark"
    tile_col = (30, 30, 30) if light else (235, 235, 235)
    dot_col = (250, 250, 250) if light else (15, 15, 15)
    cv2.rectangle(img, to_px(0, W_mm), to_px(L_mm, 0), tile_col, -1)
    cv2.rectangle(img, to_px(0, W_mm), to_px(L_mm, 0), (0, 0, 0), max(1, int(px_per_mm)))
    for quad in target.dot_corners_local_m(kind) * 1000.0:
        pts = np.array([to_px(x, y) for x, y in quad], np.int32)
        cv2.fillConvexPoly(img, pts, dot_col)
    mark = (0, 0, 220)
    for x in (L_mm / 2,):
        cv2.line(img, to_px(x, 0), to_px(x, 15), mark, max(1, int(px_per_mm)))
        cv2.line(img, to_px(x, W_mm), to_px(x, W_mm - 15), mark, max(1, int(px_per_mm)))
    for y in (W_mm / 2,):
        cv2.line(img, to_px(0, y), to_px(15, y), mark, max(1, int(px_per_mm)))
        cv2.line(img, to_px(L_mm, y), to_px(L_mm - 15, y), mark, max(1, int(px_per_mm)))
    scale = max(0.4, 0.12 * px_per_mm * 4)
    thick = max(1, int(round(scale * 1.5)))
    txt = (0, 0, 0)
    cv2.putText(
        img,
        f"{L_mm:.0f} mm",
        to_px(L_mm / 2 - 40, -margin_mm * 0.6),
        cv2.FONT_HERSHEY_SIMPLEX,
        scale,
        txt,
        thick,
        cv2.LINE_AA,
    )
    cv2.putText(
        img,
        f"{W_mm:.0f} mm",
        to_px(-margin_mm * 0.95, W_mm / 2),
        cv2.FONT_HERSHEY_SIMPLEX,
        scale * 0.8,
        txt,
        thick,
        cv2.LINE_AA,
    )
    label_col = (200, 200, 200) if light else (60, 60, 60)
    centres = target.dot_centres_local_m(kind) * 1000.0
    d_mm = target.dot_size_m * 1000.0
    for x, y in centres:
        cv2.putText(
            img,
            f"({x:.0f}, {y:.0f})",
            to_px(x - d_mm / 2, y - d_mm / 2 - 25),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale * 0.6,
            label_col,
            thick,
            cv2.LINE_AA,
        )
    head = (
        f"Domino tile '{kind}' {L_mm:.0f} x {W_mm:.0f} mm, dots {d_mm:.0f} mm square, "
        f"centres from the corner in mm; print at {dpi:g} dpi (100%)"
    )
    cv2.putText(
        img, head, to_px(0, W_mm + margin_mm * 0.35), cv2.FONT_HERSHEY_SIMPLEX, scale * 0.6, txt, thick, cv2.LINE_AA
    )
    return img


def png_bytes_with_dpi(image: np.ndarray, dpi: float) -> bytes:
    """Encode an image as PNG with a pHYs chunk stating ``dpi`` (so printers keep the true scale)."""
    from ..io.images import encode_png

    data = encode_png(image, what="the dot template")
    ppm = int(round(dpi / 0.0254))
    body = b"pHYs" + struct.pack(">IIB", ppm, ppm, 1)
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)
    ihdr_end = 8 + 8 + 13 + 4  # signature, IHDR length+type, IHDR data, CRC
    return data[:ihdr_end] + chunk + data[ihdr_end:]


def write_dot_template(
    path: PathLike, target: DominoTarget | None = None, *, kind: str = "dotted", dpi: float = 50.0
) -> str:
    """Write :func:`dot_template_image` as a PNG that records ``dpi``; returns the path."""
    import os

    img = dot_template_image(target, kind=kind, dpi=dpi)
    data = png_bytes_with_dpi(img, dpi)
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)
    return path
