"""Leapfrog deployment planning (Olsen & Hoover 2001, Sec. 1 Fig. 3 and Sec. 5).

The paper's procedure: fill the first camera's view with dominoes and take its photo; move
dominoes "from one side of the initial deployment to the other side" until the next camera's view
is filled; "the position of the domino deployed last in the previous leap was maintained,
becoming the domino first deployed in the current leap"; blank dominoes cover floor on the
boundary of a view and are swapped with dotted ones between photos, so every camera sees a
rectilinear dot grid "regardless of the amount of field-of-view overlap". This module automates
that and optimises it.

Model (all on the cell grid of :mod:`core.plan.layout`):

- **Per camera** (:func:`analyse_view`), each lattice dot is *full* (its whole square images
  inside the image shrunk by ``margin_px``, unoccluded, at least ``min_dot_px`` big), *seen* (some
  part of it may image within ``stray_margin_px`` of the image and is not fully hidden by walls)
  or neither. A photo is valid when the dotted tiles on the floor put dots on a rows x cols
  rectangle of full dots (>= 3 x 3) and on no other seen dot: the photo then shows *exactly* its
  grid (CONTRACT.md). Dots neither full nor seen are free: dotted tiles may lie there.
- **Grid candidates** (:func:`grid_candidates`): every rectangle of full dots with a covering by
  full dotted tiles whose overhang dots (odd sizes, or a shifted tiling) are not seen, scored by
  the image area its corners span (Tsai's accuracy grows with the spread of the points).
- **Tile graph** (:class:`TileGraph`): every tile anchor that fits the floor (inside the floor
  polygon, crossing no wall); edges join tiles that touch along an edge no wall closes. A chain of
  adjoining tiles ties each grid to the previous one.
- **Steps**: the floor state while photos are taken. Between consecutive steps at least one
  placement stays (the anchor); every newly laid tile touches, in the new step, a kept tile or one
  laid before it, so the whole deployment is one rigid chain of relative priors (``adjoins``).
  When a bridge is longer than the inventory allows, transit steps (no photo) leapfrog the tiles:
  the tile laid last stays and the others are laid ahead of it (the paper's leap). Blank or half
  tiles bridge through a view where dots would be stray; when blanks run out, the bridge is laid
  with dotted tiles in a transit step and the stray ones are lifted for the photo.
- **Order and reuse**: cameras are ordered along an open travelling-salesman path over their
  grids (walking distances through doorways), tiles already on the floor cost nothing to reuse, a
  camera that already sees a valid grid is photographed in the same step, and each camera's grid is
  chosen among the near-best candidates (``min_quality_ratio``) to minimise the tiles moved. With
  ``order="auto"`` both the path order and the site's order are planned and the better kept.

:func:`plan_site` returns a :class:`Plan`; :func:`validate_plan` checks every rule above from the
placements alone (used by the tests); :mod:`core.io.plan` writes plan.json and the survey skeleton.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..geometry.camera_model import TsaiCamera
from ..progress import ProgressFn, call
from ..target import TILE_KINDS, DominoTarget, GridSpec, Placement
from .coverage import in_image, occluded_by_walls
from .layout import (
    KIND_SHAPE,
    SHAPE_NAMES,
    SHAPES,
    Lattice,
    LatticeMap,
    _adjacency_offsets,
    build_lattice_map,
    tile_crosses_wall,
    tile_inside_floor,
    tiles_overlap,
)

_BIG = 1e9
_EPS_COST = 1e-6


@dataclass(frozen=True)
class PlanOptions:
    """Options of :func:`plan_site`.

    Attributes:
        margin_px: grid dots must image at least this far inside the image border.
        stray_margin_px: a dot any part of which images within this distance of the image counts
            as seen (it would be a stray dot if it is not in the grid).
        min_dot_px: grid dots must image at least this big (square root of the imaged area).
        samples_per_dot: s x s sample points per dot square for the visibility tests.
        min_rows, min_cols: smallest grid (the brief: at least 3 x 3).
        min_quality_ratio: accept grids whose image spread is at least this fraction of the
            camera's best grid; among them the planner picks the one costing fewest moves.
        max_candidates: grid candidates kept per camera.
        n_exact: candidates whose transition is simulated exactly per camera.
        lookahead: also try grids that the next 1..lookahead cameras of the order see exactly as
            well (photographed in the same step at no extra move).
        future_weight: weight of the estimated bridge from a grid to the next camera's grids when
            choosing among a camera's grids (0: greedy).
        order: "auto" (plan the site order and travelling-salesman orders, keep the best), "tsp"
            or "site".
        n_orders: travelling-salesman paths (different starts) to plan; 0: 3 for up to 40
            cameras (each also reversed with "auto"), else 1.
        reuse: reuse tiles already lying where they are needed (False: every camera's tiles are
            laid afresh, keeping only one anchor: the naive baseline).
        merge: photograph several cameras in one step when one floor state suits them all.
        keep_extras: leave tiles that are in nobody's way on the floor while inventory allows
            (saves no moves in practice and makes the crew walk back for them: off by default).
        half_cost: Dijkstra cost of laying a half tile (full tiles cost 1).
        band_cost: extra cost of a full tile laid where the photographed camera sees it.
    """

    margin_px: float = 8.0
    stray_margin_px: float = 2.0
    min_dot_px: float = 5.0
    samples_per_dot: int = 5
    min_rows: int = 3
    min_cols: int = 3
    min_quality_ratio: float = 0.5
    max_candidates: int = 60
    n_exact: int = 4
    lookahead: int = 3
    future_weight: float = 1.0
    n_orders: int = 0
    order: str = "auto"
    reuse: bool = True
    merge: bool = True
    keep_extras: bool = False
    half_cost: float = 1.6
    band_cost: float = 0.25

    def __post_init__(self) -> None:
        if self.order not in ("auto", "tsp", "site"):
            raise ValueError("order must be 'auto', 'tsp' or 'site'")
        if self.min_rows < 2 or self.min_cols < 2:
            raise ValueError("grids need at least 2 rows and 2 columns")
        if not 0.0 < self.min_quality_ratio <= 1.0:
            raise ValueError("min_quality_ratio must be in (0, 1]")


# ----------------------------------------------------------------------------- dot visibility
def classify_dots(
    camera: TsaiCamera,
    dots_xy_m: np.ndarray,
    *,
    yaw_deg: float,
    dot_size_m: float,
    walls_m: np.ndarray,
    wall_height_m: float,
    margin_px: float = 8.0,
    stray_margin_px: float = 2.0,
    min_dot_px: float = 5.0,
    samples_per_dot: int = 5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How a camera sees square dots on the floor.

    Each dot square (side ``dot_size_m``, turned by ``yaw_deg``) is sampled on an s x s grid
    (corners included). *full*: every sample images inside the image shrunk by ``margin_px``, in
    front of the camera, not hidden by a wall, and the imaged square is at least ``min_dot_px``
    big. *seen*: the bounding box of the imaged corners reaches the image grown by
    ``stray_margin_px`` and at least one sample is not hidden by a wall (conservative: a dot
    partly behind the camera counts as seen).

    Args:
        camera: the camera.
        dots_xy_m: (M, 2) dot centres on the floor, world metres.

    Returns:
        (full (M,) bool, seen (M,) bool, size_px (M,) float: sqrt of the imaged corner-quad area).
    """
    dots = np.asarray(dots_xy_m, dtype=float).reshape(-1, 2)
    M = len(dots)
    full = np.zeros(M, bool)
    seen = np.zeros(M, bool)
    size = np.zeros(M)
    if M == 0:
        return full, seen, size
    h = dot_size_m / 2.0
    a = np.radians(yaw_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    corners_l = np.array([[-h, -h], [h, -h], [h, h], [-h, h]]) @ R.T
    corners = dots[:, None, :] + corners_l[None]
    c3 = np.concatenate([corners.reshape(-1, 2), np.zeros((4 * M, 1))], axis=1)
    uv = camera.project(c3).reshape(M, 4, 2)
    pc = camera.world_to_camera(c3).reshape(M, 4, 3)
    front = pc[:, :, 2] > 1e-6
    fin = np.isfinite(uv).all(axis=2) & front
    w, hgt = camera.image_size_wh
    sm = stray_margin_px
    with np.errstate(invalid="ignore"):
        umin = np.where(fin, uv[:, :, 0], np.inf).min(axis=1)
        umax = np.where(fin, uv[:, :, 0], -np.inf).max(axis=1)
        vmin = np.where(fin, uv[:, :, 1], np.inf).min(axis=1)
        vmax = np.where(fin, uv[:, :, 1], -np.inf).max(axis=1)
    bbox_hit = (umax >= -0.5 - sm) & (umin <= w - 0.5 + sm) & (vmax >= -0.5 - sm) & (vmin <= hgt - 0.5 + sm)
    partial = fin.any(axis=1) & ~fin.all(axis=1)
    cand = np.flatnonzero((bbox_hit & fin.any(axis=1)) | partial)
    if len(cand) == 0:
        return full, seen, size
    s = max(2, int(samples_per_dot))
    g = np.linspace(-h, h, s)
    gx, gy = np.meshgrid(g, g)
    samp_l = np.column_stack([gx.ravel(), gy.ravel()]) @ R.T
    samp = dots[cand][:, None, :] + samp_l[None]
    S = samp.shape[1]
    p3 = np.concatenate([samp.reshape(-1, 2), np.zeros((len(cand) * S, 1))], axis=1)
    hidden = occluded_by_walls(camera.position_m, p3, walls_m, wall_height_m).reshape(len(cand), S)
    suv = camera.project(p3)
    inside = in_image(camera, suv, margin_px).reshape(len(cand), S)
    q = uv[cand]
    area = 0.5 * np.abs(
        np.sum(q[:, :, 0] * np.roll(q[:, :, 1], -1, axis=1) - np.roll(q[:, :, 0], -1, axis=1) * q[:, :, 1], axis=1)
    )
    sz = np.sqrt(np.nan_to_num(area, nan=0.0))
    size[cand] = sz
    seen[cand] = ~hidden.all(axis=1)
    full[cand] = inside.all(axis=1) & ~hidden.any(axis=1) & fin[cand].all(axis=1) & (sz >= min_dot_px)
    seen |= full
    return full, seen, size


@dataclass(frozen=True, eq=False)
class CameraView:
    """How one camera sees the lattice dots of a :class:`LatticeMap` (arrays (ni, nj), local indices).

    Attributes:
        name: camera name.
        camera: the camera model.
        full: dot fully visible (usable in a grid).
        seen: dot possibly visible (must not carry a dot unless it is in the grid).
        uv_px: (ni, nj, 2) float32 image position of every dot centre (NaN when not projected).
        stats: counts used for reasons: cells in image, occluded, too small.
    """

    name: str
    camera: TsaiCamera
    full: np.ndarray
    seen: np.ndarray
    uv_px: np.ndarray
    stats: dict


def analyse_view(
    name: str,
    camera: TsaiCamera,
    lmap: LatticeMap,
    walls_m: np.ndarray,
    wall_height_m: float,
    options: PlanOptions = PlanOptions(),
) -> CameraView:
    """Classify every usable lattice dot of the map for one camera (:func:`classify_dots`)."""
    from .coverage import image_border_on_floor_m

    ni, nj = lmap.shape
    full = np.zeros((ni, nj), bool)
    seen = np.zeros((ni, nj), bool)
    uv = np.full((ni, nj, 2), np.nan, np.float32)
    # only cells near the image border's footprint on the floor can be seen
    cc = lmap.cell_centres_m()
    span = float(np.linalg.norm(cc[-1, -1] - cc[0, 0])) + 1.0
    pos = camera.position_m
    border = image_border_on_floor_m(camera, n_per_side=24, max_range_m=span + float(np.hypot(*pos[:2])))
    border = np.vstack([border, pos[None, :2]])
    buv = lmap.lattice.to_lattice(border)
    a_lo = int(np.clip(np.floor(buv[:, 0].min()) - 2 - lmap.i0, 0, ni))
    a_hi = int(np.clip(np.ceil(buv[:, 0].max()) + 3 - lmap.i0, 0, ni))
    b_lo = int(np.clip(np.floor(buv[:, 1].min()) - 2 - lmap.j0, 0, nj))
    b_hi = int(np.clip(np.ceil(buv[:, 1].max()) + 3 - lmap.j0, 0, nj))
    win = np.zeros((ni, nj), bool)
    win[a_lo:a_hi, b_lo:b_hi] = True
    idx = np.flatnonzero((lmap.cell_ok & win).ravel())
    xy = cc.reshape(-1, 2)[idx]
    f, s, size = classify_dots(
        camera,
        xy,
        yaw_deg=lmap.lattice.yaw_deg,
        dot_size_m=lmap.lattice.target.dot_size_m,
        walls_m=walls_m,
        wall_height_m=wall_height_m,
        margin_px=options.margin_px,
        stray_margin_px=options.stray_margin_px,
        min_dot_px=options.min_dot_px,
        samples_per_dot=options.samples_per_dot,
    )
    full.ravel()[idx] = f
    seen.ravel()[idx] = s
    cuv = camera.project(np.column_stack([xy, np.zeros(len(xy))]))
    uv.reshape(-1, 2)[idx] = cuv
    centre_in = in_image(camera, cuv, options.margin_px)
    occl = np.zeros(len(xy), bool)
    if centre_in.any():
        occl[centre_in] = occluded_by_walls(
            camera.position_m, np.column_stack([xy[centre_in], np.zeros(centre_in.sum())]), walls_m, wall_height_m
        )
    stats = {
        "in_image": int(centre_in.sum()),
        "occluded": int((centre_in & occl).sum()),
        "small": int((centre_in & ~occl & (size < options.min_dot_px)).sum()),
        "full": int(f.sum()),
    }
    for a in (full, seen):
        a.setflags(write=False)
    return CameraView(name, camera, full, seen, uv, stats)


# ----------------------------------------------------------------------------- grid candidates
@dataclass(frozen=True)
class GridCandidate:
    """A rectangle of full dots and the dotted tiles that lay it (local map indices).

    Attributes:
        a0, b0: local index of grid dot (0, 0) (lowest u, lowest v).
        cols, rows: dots along u and along v.
        tiles: full-tile anchors (local) of the covering dotted tiles.
        quality: image area spanned by the grid's corner dots / image area.
    """

    a0: int
    b0: int
    cols: int
    rows: int
    tiles: tuple[tuple[int, int], ...]
    quality: float

    @property
    def n_dots(self) -> int:
        return self.rows * self.cols


def _prefix(mask: np.ndarray) -> np.ndarray:
    P = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), np.int32)
    P[1:, 1:] = np.cumsum(np.cumsum(mask.astype(np.int32), axis=0), axis=1)
    return P


def _rect_sum(P: np.ndarray, a: np.ndarray, b: np.ndarray, w: int, h: int) -> np.ndarray:
    return P[a + w, b + h] - P[a, b + h] - P[a + w, b] + P[a, b]


def grid_candidates(
    view: CameraView,
    lmap: LatticeMap,
    max_tiles: int,
    options: PlanOptions = PlanOptions(),
    graph: TileGraph | None = None,
) -> list[GridCandidate]:
    """Rectilinear grids this camera can be shown, best first (see the module docstring).

    For each rectangle of full dots, up to four tilings by full dotted tiles are tried (tile rows
    and columns starting at the rectangle's first dot or one before it); every dot of the tiling
    outside the rectangle must be unseen, every tile must fit the floor and the tiles must adjoin.
    At most ``max_tiles`` tiles. Quality: the image area of the quadrilateral of the four corner
    dots divided by the image area.
    """
    full, seen = view.full, view.seen
    if not full.any():
        return []
    ii, jj = np.nonzero(full)
    lo_a, hi_a = max(ii.min() - 1, 0), min(ii.max() + 3, lmap.shape[0])
    lo_b, hi_b = max(jj.min() - 1, 0), min(jj.max() + 3, lmap.shape[1])
    F = full[lo_a:hi_a, lo_b:hi_b]
    S = seen[lo_a:hi_a, lo_b:hi_b]
    T = lmap.tile_ok["full"][lo_a:hi_a, lo_b:hi_b]
    na, nb = F.shape
    PF, PS = _prefix(F), _prefix(S)
    uv = view.uv_px[lo_a:hi_a, lo_b:hi_b].astype(float)
    W, H = view.camera.image_size_wh
    out: list[tuple[float, int, int, int, int, int, int, int, int]] = []
    max_w = int(min(na, 2 * max_tiles))
    max_h = int(min(nb, 2 * max_tiles))
    AA, BB = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
    # largest full rectangle height starting at each cell, to skip (w, h) that cannot fit
    for w in range(options.min_cols, max_w + 1):
        for h in range(options.min_rows, max_h + 1):
            if (w + 1) // 2 * ((h + 1) // 2) > max_tiles:
                break
            if na - w + 1 <= 0 or nb - h + 1 <= 0:
                continue
            A, B = AA[: na - w + 1, : nb - h + 1], BB[: na - w + 1, : nb - h + 1]
            okr = _rect_sum(PF, A, B, w, h) == w * h
            if not okr.any():
                if h > options.min_rows:
                    break  # taller rectangles of this width cannot fit either
                continue
            A, B = A[okr], B[okr]
            for sa in (0, 1):
                ku = (w + sa + 1) // 2
                for sb in (0, 1):
                    kv = (h + sb + 1) // 2
                    if ku * kv > max_tiles:
                        continue
                    ta, tb = A - sa, B - sb
                    ok = (ta >= 0) & (tb >= 0) & (ta + 2 * ku <= na) & (tb + 2 * kv <= nb)
                    if not ok.any():
                        continue
                    ta2, tb2, A2, B2 = ta[ok], tb[ok], A[ok], B[ok]
                    # no seen dot in the tiled block outside the rectangle
                    ok2 = _rect_sum(PS, ta2, tb2, 2 * ku, 2 * kv) == w * h
                    for p in range(ku):
                        for q in range(kv):
                            ok2 &= T[ta2 + 2 * p, tb2 + 2 * q]
                    if not ok2.any():
                        continue
                    ta2, tb2, A2, B2 = ta2[ok2], tb2[ok2], A2[ok2], B2[ok2]
                    c00 = uv[A2, B2]
                    c10 = uv[A2 + w - 1, B2]
                    c11 = uv[A2 + w - 1, B2 + h - 1]
                    c01 = uv[A2, B2 + h - 1]
                    quad = np.stack([c00, c10, c11, c01], axis=1)
                    area = 0.5 * np.abs(
                        np.sum(
                            quad[:, :, 0] * np.roll(quad[:, :, 1], -1, axis=1)
                            - np.roll(quad[:, :, 0], -1, axis=1) * quad[:, :, 1],
                            axis=1,
                        )
                    )
                    qual = area / (W * H)
                    for k in range(len(A2)):
                        out.append(
                            (
                                float(qual[k]),
                                w * h,
                                int(A2[k]),
                                int(B2[k]),
                                w,
                                h,
                                int(ta2[k]),
                                int(tb2[k]),
                                ku * 100 + kv,
                            )
                        )
    if not out:
        return []
    out.sort(key=lambda t: (-t[0], -t[1], t[8] // 100 * (t[8] % 100)))
    best = out[0][0]
    cands: list[GridCandidate] = []
    seen_keys = set()
    for qual, _, A0, B0, w, h, ta, tb, kk in out:
        if qual < options.min_quality_ratio * best:
            break
        ku, kv = kk // 100, kk % 100
        tiles = tuple((lo_a + ta + 2 * p, lo_b + tb + 2 * q) for q in range(kv) for p in range(ku))
        key = (A0, B0, w, h, tiles)
        if key in seen_keys:
            continue
        if graph is not None and not graph.cluster_connected(tiles):
            continue
        seen_keys.add(key)
        cands.append(GridCandidate(lo_a + A0, lo_b + B0, w, h, tiles, qual))
        if len(cands) >= options.max_candidates:
            break
    return cands


# ----------------------------------------------------------------------------- tile graph
def _shifted(arr: np.ndarray, di: int, dj: int) -> np.ndarray:
    """S[a, b] = arr[a + di, b + dj] (False outside)."""
    ni, nj = arr.shape
    out = np.zeros_like(arr)
    a0, a1 = max(0, -di), min(ni, ni - di)
    b0, b1 = max(0, -dj), min(nj, nj - dj)
    if a0 < a1 and b0 < b1:
        out[a0:a1, b0:b1] = arr[a0 + di : a1 + di, b0 + dj : b1 + dj]
    return out


class TileGraph:
    """Every tile anchor that fits the floor, and which anchors adjoin (touch along an open edge).

    Node id ``s * ni * nj + a * nj + b`` for shape index ``s`` (:data:`core.plan.layout.SHAPE_NAMES`)
    anchored at local cell (a, b). ``csr`` is the (N, N) adjacency (symmetric, unweighted). Shapes
    not in ``shapes_available`` (no such tile in the inventory) get no nodes.
    """

    def __init__(self, lmap: LatticeMap, shapes_available: tuple[str, ...] = SHAPE_NAMES):
        self.lmap = lmap
        ni, nj = lmap.shape
        tile_ok = {
            s: (lmap.tile_ok[s] if s in shapes_available else np.zeros_like(lmap.tile_ok[s])) for s in SHAPE_NAMES
        }
        self.ni, self.nj = ni, nj
        self.n_per = ni * nj
        self.N = 3 * self.n_per
        self.valid = np.concatenate([tile_ok[s].ravel() for s in SHAPE_NAMES])
        A, B = np.meshgrid(np.arange(ni), np.arange(nj), indexing="ij")
        src_l, dst_l = [], []
        for sa, shape_a in enumerate(SHAPE_NAMES):
            okA = tile_ok[shape_a]
            for sb, shape_b in enumerate(SHAPE_NAMES):
                okB = tile_ok[shape_b]
                for di, dj, edges in _adjacency_offsets(shape_a, shape_b):
                    anyopen = np.zeros((ni, nj), bool)
                    for kind, x, y in edges:
                        anyopen |= _shifted(lmap.open_u if kind == "u" else lmap.open_v, x, y)
                    m = okA & _shifted(okB, di, dj) & anyopen
                    if not m.any():
                        continue
                    a, b = A[m], B[m]
                    src_l.append(sa * self.n_per + a * nj + b)
                    dst_l.append(sb * self.n_per + (a + di) * nj + (b + dj))
        src = np.concatenate(src_l) if src_l else np.zeros(0, int)
        dst = np.concatenate(dst_l) if dst_l else np.zeros(0, int)
        self.csr = sp.csr_matrix((np.ones(len(src)), (src, dst)), shape=(self.N, self.N))
        self.csr.sum_duplicates()
        self.csr.sort_indices()
        self._indices = self.csr.indices
        self._indptr = self.csr.indptr
        # per-node geometry
        s_idx = np.repeat(np.arange(3), self.n_per)
        self.node_shape = s_idx
        self.node_a = np.tile(A.ravel(), 3)
        self.node_b = np.tile(B.ravel(), 3)
        self.node_w = np.array([SHAPES[s][0] for s in SHAPE_NAMES])[s_idx]
        self.node_h = np.array([SHAPES[s][1] for s in SHAPE_NAMES])[s_idx]
        # undirected components over valid nodes
        self.n_comp, self.comp = csgraph.connected_components(self.csr, directed=False)

    def nid(self, shape: str, a: int, b: int) -> int:
        return SHAPE_NAMES.index(shape) * self.n_per + a * self.nj + b

    def node_tile(self, n: int) -> tuple[str, int, int]:
        return SHAPE_NAMES[int(self.node_shape[n])], int(self.node_a[n]), int(self.node_b[n])

    def node_cells(self, n: int) -> list[tuple[int, int]]:
        a, b, w, h = int(self.node_a[n]), int(self.node_b[n]), int(self.node_w[n]), int(self.node_h[n])
        return [(a + x, b + y) for x in range(w) for y in range(h)]

    def neighbours(self, n: int) -> np.ndarray:
        return self._indices[self._indptr[n] : self._indptr[n + 1]]

    def adjoin(self, n: int, m: int) -> bool:
        nb = self.neighbours(n)
        k = np.searchsorted(nb, m)
        return bool(k < len(nb) and nb[k] == m)

    def overlapping(self, shape: str, a: int, b: int) -> np.ndarray:
        """Valid node ids (any shape) sharing a cell with the tile (itself included)."""
        w, h = SHAPES[shape]
        out = []
        for s2, sh2 in enumerate(SHAPE_NAMES):
            w2, h2 = SHAPES[sh2]
            aa = np.arange(max(0, a - w2 + 1), min(self.ni, a + w))
            bb = np.arange(max(0, b - h2 + 1), min(self.nj, b + h))
            if len(aa) and len(bb):
                ids = (s2 * self.n_per + aa[:, None] * self.nj + bb[None, :]).ravel()
                out.append(ids[self.valid[ids]])
        return np.concatenate(out) if out else np.zeros(0, int)

    def any_cell(self, mask: np.ndarray) -> np.ndarray:
        """(N,) bool: the node's tile covers at least one cell where ``mask`` (ni, nj) is True."""
        out = []
        for sh in SHAPE_NAMES:
            w, h = SHAPES[sh]
            m = np.zeros_like(mask)
            for x in range(w):
                for y in range(h):
                    m |= _shifted(mask, x, y)
            out.append(m.ravel())
        return np.concatenate(out)

    def cluster_connected(self, tiles) -> bool:
        """True when the full tiles (local anchors) form one adjoining group."""
        ids = [self.nid("full", a, b) for a, b in tiles]
        if len(ids) <= 1:
            return True
        todo, done = [ids[0]], {ids[0]}
        idset = set(ids)
        while todo:
            n = todo.pop()
            for m in self.neighbours(n):
                m = int(m)
                if m in idset and m not in done:
                    done.add(m)
                    todo.append(m)
        return len(done) == len(ids)

    def window_ids(self, lo, hi) -> np.ndarray:
        """Node ids of every shape anchored in the local cell box lo <= (a, b) < hi."""
        aa = np.arange(max(int(lo[0]), 0), min(int(hi[0]), self.ni))
        bb = np.arange(max(int(lo[1]), 0), min(int(hi[1]), self.nj))
        base = (aa[:, None] * self.nj + bb[None, :]).ravel()
        return np.concatenate([s * self.n_per + base for s in range(3)])

    def dijkstra_window(self, node_cost: np.ndarray, sources, lo, hi):
        """:meth:`dijkstra` restricted to the nodes anchored in a cell box (faster on big sites).

        Sources outside the box are ignored. Returns full-size (dist, predecessors)."""
        ids = self.window_ids(lo, hi)
        if len(ids) >= self.N:
            return self.dijkstra(node_cost, sources)
        pos = np.full(self.N, -1, np.int64)
        pos[ids] = np.arange(len(ids))
        src = [int(pos[n]) for n in sources if pos[n] >= 0]
        dist = np.full(self.N, np.inf)
        pred = np.full(self.N, -9999, np.int64)
        if not src:
            return dist, pred
        sub = self.csr[ids][:, ids]
        data = node_cost[ids][sub.indices]
        G = sp.csr_matrix((data, sub.indices, sub.indptr), shape=sub.shape)
        d, p, _ = csgraph.dijkstra(
            G, directed=True, indices=np.asarray(src, dtype=np.int32), min_only=True, return_predecessors=True
        )
        dist[ids] = d
        ok = p >= 0
        pg = np.full(len(ids), -9999, np.int64)
        pg[ok] = ids[p[ok]]
        pred[ids] = pg
        return dist, pred

    def dijkstra(self, node_cost: np.ndarray, sources, limit: float = np.inf):
        """Shortest paths where entering node n costs ``node_cost[n]``: (dist (N,), predecessors (N,)).

        Distances beyond ``limit`` are not computed (inf)."""
        data = node_cost[self._indices]
        G = sp.csr_matrix((data, self._indices, self._indptr), shape=(self.N, self.N))
        d, pred, _ = csgraph.dijkstra(
            G,
            directed=True,
            indices=np.asarray(sources, dtype=np.int32),
            min_only=True,
            return_predecessors=True,
            limit=limit,
        )
        return d, pred


# ----------------------------------------------------------------------------- plan result
@dataclass(frozen=True)
class PlanStep:
    """One floor state (CONTRACT.md plan.json ``steps``)."""

    step: int
    placements: tuple[str, ...]
    moves: tuple[tuple[str, str | None], ...]
    cameras: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class PlannedCamera:
    """A planned photo: the camera, its step and the grid it will see."""

    name: str
    step: int
    grid: GridSpec
    quality: float
    position_hint_m: tuple[float, float, float]

    @property
    def n_dots(self) -> int:
        return self.grid.n_points


@dataclass(frozen=True, eq=False)
class Plan:
    """A leapfrog plan.

    Attributes:
        target: tile dimensions.
        lattice: the dot lattice.
        placements: every physical laying, with the steps it lay through and what it adjoins.
        steps: floor states in order.
        cameras: planned photos (in step order).
        unplanned: (camera name, reason) for cameras that got no grid.
        moves_total: tiles laid over the whole plan (sum of len(step.moves)).
        carry_m_total: summed distance tiles are carried from the placement they were taken from.
        warnings: sentences for the crew or the planner (e.g. near-nadir views).
        stats: timing and the order used.
    """

    target: DominoTarget
    lattice: Lattice
    placements: tuple[Placement, ...]
    steps: tuple[PlanStep, ...]
    cameras: tuple[PlannedCamera, ...]
    unplanned: tuple[tuple[str, str], ...]
    moves_total: int
    carry_m_total: float
    warnings: tuple[str, ...] = ()
    stats: dict = field(default_factory=dict)

    def placement(self, pid: str) -> Placement:
        for p in self.placements:
            if p.id == pid:
                return p
        raise KeyError(pid)

    def step_placements(self, step: int) -> list[Placement]:
        ids = set(self.steps[step].placements)
        return [p for p in self.placements if p.id in ids]


# ----------------------------------------------------------------------------- planner internals
@dataclass
class _Tile:
    pid: str
    kind: str
    node: int


@dataclass
class _Step:
    tiles: dict  # pid -> _Tile, the floor state
    new: list  # pids laid for this step, in laying order
    cameras: list  # names
    grids: dict  # name -> (a0, b0, cols, rows, quality)


class _Planner:
    def __init__(self, lmap: LatticeMap, graph: TileGraph, views: dict, inventory: dict, options: PlanOptions):
        self.lmap, self.g, self.views, self.inv, self.opt = lmap, graph, views, dict(inventory), options
        self.steps: list[_Step] = []
        self.n_ids = 0
        self.adjoins: dict[str, list[str]] = {}

    # ---- state helpers
    @property
    def present(self) -> dict:
        return self.steps[-1].tiles if self.steps else {}

    def new_id(self) -> str:
        pid = f"t{self.n_ids:02d}"
        self.n_ids += 1
        return pid

    def dotted_cells(self, tiles) -> list[tuple[int, int]]:
        out = []
        for t in tiles.values():
            if t.kind == "dotted":
                out += self.g.node_cells(t.node)
        return out

    def photo_grid(self, view: CameraView, tiles: dict):
        """(a0, b0, cols, rows) when the floor state shows the camera exactly one valid grid, else None."""
        cells = self.dotted_cells(tiles)
        if not cells:
            return None
        c = np.array(cells)
        sn = view.seen[c[:, 0], c[:, 1]]
        fl = view.full[c[:, 0], c[:, 1]]
        if np.any(sn & ~fl):
            return None
        c = c[fl]
        if not len(c):
            return None
        a0, b0 = c.min(axis=0)
        a1, b1 = c.max(axis=0)
        cols, rows = int(a1 - a0 + 1), int(b1 - b0 + 1)
        if cols < self.opt.min_cols or rows < self.opt.min_rows or len(set(map(tuple, c))) != cols * rows:
            return None
        return int(a0), int(b0), cols, rows

    def is_stray(self, view: CameraView, tile: _Tile, allowed: set) -> bool:
        if tile.kind != "dotted":
            return False
        for a, b in self.g.node_cells(tile.node):
            if view.seen[a, b] and (a, b) not in allowed:
                return True
        return False

    def counts(self, tiles) -> dict:
        c = {k: 0 for k in TILE_KINDS}
        for t in tiles:
            c[t.kind] += 1
        return c

    def connected_from(self, kept: list, new_order: list) -> list | None:
        """Laying order of ``new_order`` nodes so each touches a kept or earlier one, or None."""
        if not kept:
            return list(new_order) if not self.steps else None
        have = set(kept)
        todo = list(new_order)
        order = []
        progress = True
        while todo and progress:
            progress = False
            rest = []
            for n in todo:
                if any(self.g.adjoin(n, m) for m in have):
                    have.add(n)
                    order.append(n)
                    progress = True
                else:
                    rest.append(n)
            todo = rest
        return order if not todo else None

    # ---- Dijkstra costs
    def node_costs(self, view: CameraView, cluster_nodes: set, present: dict, reuse: bool, ban: set = ()) -> np.ndarray:
        g = self.g
        cost = np.where(g.node_shape == 0, 1.0, self.opt.half_cost)
        seen_any = g.any_cell(view.seen)
        cost = cost + np.where((g.node_shape == 0) & seen_any, self.opt.band_cost, 0.0)
        cost[~g.valid] = _BIG
        for n in cluster_nodes:
            sh, a, b = g.node_tile(n)
            cost[g.overlapping(sh, a, b)] = _BIG
        for n in cluster_nodes:
            cost[n] = 1.0
        if reuse:
            for t in present.values():
                if t.node in cluster_nodes:
                    if t.kind == "dotted":
                        cost[t.node] = _EPS_COST
                elif cost[t.node] < _BIG and not (t.kind == "dotted" and seen_any[t.node]):
                    cost[t.node] = _EPS_COST
        for n in ban:
            cost[n] = _BIG
        return cost

    def route(self, view, cluster_nodes, present, reuse):
        """Node path from a keepable present tile to a cluster tile (source first).

        Returns the path, None when no path exists, or "no_source" when every present tile is in
        the cluster's way (overlaps it, or is a blank where a dotted tile must go).
        """
        ban: set = set()
        for _ in range(6):
            cost = self.node_costs(view, cluster_nodes, present, reuse, ban)
            sources = [
                t.node
                for t in present.values()
                if (t.node in cluster_nodes and t.kind == "dotted")
                or (t.node not in cluster_nodes and cost[t.node] < _BIG / 2)
            ]
            if not sources:
                return "no_source"
            cl = np.array(sorted(cluster_nodes))
            d, pred = _shortest(self.g, cost, sources, cl)
            k = int(np.argmin(d[cl]))
            if not np.isfinite(d[cl[k]]) or d[cl[k]] >= _BIG / 2:
                return None
            path = [int(cl[k])]
            while pred[path[-1]] >= 0:
                path.append(int(pred[path[-1]]))
            path.reverse()
            # a shortest path may still fold onto itself: ban a node that overlaps an earlier one
            cells_owner: dict = {}
            bad = None
            for n in path:
                for c in self.g.node_cells(n):
                    if c in cells_owner and cells_owner[c] != n:
                        bad = n
                        break
                    cells_owner[c] = n
                if bad is not None:
                    break
            if bad is None:
                return path
            ban.add(bad)
        return None

    # ---- transitions
    def simulate(self, name: str, cand: GridCandidate):
        """Steps (list of _Step) taking the floor from the present state to a photo of ``cand``, or None."""
        view = self.views[name]
        g, opt, inv = self.g, self.opt, self.inv
        cluster = [g.nid("full", a, b) for a, b in cand.tiles]
        cluster_set = set(cluster)
        grid_cells = {(cand.a0 + x, cand.b0 + y) for x in range(cand.cols) for y in range(cand.rows)}
        want = (cand.a0, cand.b0, cand.cols, cand.rows)
        present = dict(self.present)
        out: list[_Step] = []
        n_total = sum(inv.values())
        ids = _IdSource(self.n_ids)
        if not present:
            tiles = {}
            for n in cluster:
                pid = ids.next()
                tiles[pid] = _Tile(pid, "dotted", n)
            st = _Step(tiles, list(tiles), [name], {name: want + (cand.quality,)})
            if self.photo_grid(view, tiles) != want:
                return None
            return [st], ids
        failed_finals = 0
        for _leap in range(400):
            path = self.route(view, cluster_set, present, opt.reuse)
            if path is None:
                return None
            if isinstance(path, str):
                st = self._escape(view, cluster_set, present, ids)
                if st is None:
                    return None
                out.append(st)
                present = st.tiles
                continue
            by_node = {t.node: t for t in present.values()}
            if not opt.reuse:
                keep_nodes = [path[0]]
            else:
                keep_nodes = [n for n in path if n in by_node and (n not in cluster_set or by_node[n].kind == "dotted")]
            new_nodes = [n for n in path if n not in keep_nodes] + [
                n for n in cluster if n not in path and n not in keep_nodes
            ]
            kept = [by_node[n] for n in keep_nodes]
            n_need = len(new_nodes) + len(kept)
            if n_need <= n_total:
                res = self._final(name, view, cand, present, kept, new_nodes, cluster_set, grid_cells, want, ids)
                if res is not None:
                    return out + res, ids
                failed_finals += 1
                if failed_finals > 2 or all(n in cluster_set for n in new_nodes):
                    return None  # leaping on would not change what the photo lacks
            # leap: keep the frontier, lay route nodes ahead of it as the stock allows
            first_new = next((k for k, n in enumerate(path) if n not in keep_nodes), None)
            if first_new is None or first_new == 0:
                return None
            frontier = path[first_new - 1]
            ahead_kept = [n for n in path[first_new:] if n in keep_nodes]
            kept = [by_node[frontier]] + [by_node[n] for n in ahead_kept]
            stock = {k: inv[k] for k in TILE_KINDS}
            for t in kept:
                stock[t.kind] -= 1
            route_new = [n for n in path[first_new:] if n not in keep_nodes]
            reserve = max(0, n_total - len(cluster) - 1)
            budget = max(1, len(route_new) - reserve)
            laid: list[_Tile] = []
            for n in route_new:
                if len(laid) >= budget:
                    break
                kind = self._kind_for_shape(int(g.node_shape[n]), stock, prefer="dotted")
                if kind is None:
                    break
                stock[kind] -= 1
                laid.append(_Tile(ids.next(), kind, n))
            if not laid:
                return None
            order = self.connected_from([t.node for t in kept], [t.node for t in laid])
            if order is None:
                return None
            tiles = {t.pid: t for t in kept}
            laid_by_node = {t.node: t for t in laid}
            tiles.update({laid_by_node[n].pid: laid_by_node[n] for n in order})
            out.append(_Step(tiles, [laid_by_node[n].pid for n in order], [], {}))
            present = tiles
        return None

    def _escape(self, view, cluster_set, present, ids):
        """Transit step when every present tile lies where the new grid goes: keep one of them,
        lift the others and lay one tile against it outside the grid's tiles."""
        g = self.g
        cost = self.node_costs(view, cluster_set, {}, False)
        for t in present.values():
            stock = {k: self.inv[k] for k in TILE_KINDS}
            stock[t.kind] -= 1
            for m in g.neighbours(t.node):
                m = int(m)
                if cost[m] >= _BIG / 2 or m in cluster_set:
                    continue
                kind = self._kind_for_shape(int(g.node_shape[m]), stock, prefer="blank")
                if kind is None:
                    continue
                nt = _Tile(ids.next(), kind, m)
                return _Step({t.pid: t, nt.pid: nt}, [nt.pid], [], {})
        return None

    def _kind_for_shape(self, shape_idx: int, stock: dict, prefer: str = "dotted") -> str | None:
        if shape_idx == 1:
            return "half_length" if stock["half_length"] > 0 else None
        if shape_idx == 2:
            return "half_width" if stock["half_width"] > 0 else None
        other = "blank" if prefer == "dotted" else "dotted"
        if stock[prefer] > 0:
            return prefer
        if stock[other] > 0:
            return other
        return None

    def _final(self, name, view, cand, present, kept, new_nodes, cluster_set, grid_cells, want, ids):
        """The last transition: direct (blanks in the view) or via a transit step and a lift."""
        # ---- option A: one step, tiles the camera sees are blank or half
        strays = [t for t in kept if t.node not in cluster_set and self.is_stray(view, t, grid_cells)]
        kept_a = [t for t in kept if t not in strays]
        new_a = list(new_nodes) + [t.node for t in strays]
        res = self._build(view, kept_a, new_a, cluster_set, present, grid_cells, strict=True, ids=ids)
        if res is not None:
            tiles, order = res
            if self.photo_grid(view, tiles) == want:
                return [_Step(tiles, order, [name], {name: want + (cand.quality,)})]
        # ---- option B: transit step with any kinds, then lift the tiles the camera would see
        res = self._build(view, kept, list(new_nodes), cluster_set, present, grid_cells, strict=False, ids=ids)
        if res is None:
            return None
        tiles, order = res
        photo = {pid: t for pid, t in tiles.items() if t.node in cluster_set or not self.is_stray(view, t, grid_cells)}
        if self.photo_grid(view, photo) != want:
            return None
        if len(photo) == len(tiles):
            return [_Step(tiles, order, [name], {name: want + (cand.quality,)})]
        return [_Step(tiles, order, [], {}), _Step(photo, [], [name], {name: want + (cand.quality,)})]

    def _build(self, view, kept, new_nodes, cluster_set, present, grid_cells, strict: bool, ids):
        g, inv, opt = self.g, self.inv, self.opt
        stock = {k: inv[k] for k in TILE_KINDS}
        for t in kept:
            stock[t.kind] -= 1
        if any(v < 0 for v in stock.values()):
            return None
        kinds = {}
        # cluster first (dotted), then tiles in view (blank in strict mode), then the rest
        cl_new = [n for n in new_nodes if n in cluster_set]
        rest = [n for n in new_nodes if n not in cluster_set]
        stock["dotted"] -= len(cl_new)
        if stock["dotted"] < 0:
            return None
        for n in cl_new:
            kinds[n] = "dotted"
        in_view = []
        other = []
        for n in rest:
            if int(g.node_shape[n]) == 0 and any(
                view.seen[a, b] and (a, b) not in grid_cells for a, b in g.node_cells(n)
            ):
                in_view.append(n)
            else:
                other.append(n)
        for n in in_view:
            if strict:
                if stock["blank"] <= 0:
                    return None
                kinds[n] = "blank"
                stock["blank"] -= 1
        for n in other + ([] if strict else in_view):
            k = self._kind_for_shape(int(g.node_shape[n]), stock, prefer="blank" if n in in_view else "dotted")
            if k is None:
                return None
            kinds[n] = k
            stock[k] -= 1
        tiles = {t.pid: t for t in kept}
        order_nodes = self.connected_from([t.node for t in kept], list(new_nodes))
        if order_nodes is None:
            return None
        new_tiles = {}
        for n in order_nodes:
            pid = ids.next()
            new_tiles[n] = _Tile(pid, kinds[n], n)
        # extras: present tiles in nobody's way, kept while the stock allows
        if opt.keep_extras and opt.reuse:
            used_cells = set()
            for t in list(tiles.values()) + list(new_tiles.values()):
                used_cells.update(g.node_cells(t.node))
            kept_ids = {t.pid for t in kept}
            for t in present.values():
                if t.pid in kept_ids or stock[t.kind] <= 0:
                    continue
                cells = g.node_cells(t.node)
                if any(c in used_cells for c in cells):
                    continue
                if t.kind == "dotted" and any(view.seen[a, b] for a, b in cells):
                    continue  # would be a stray dot (or lifted right away)
                tiles[t.pid] = t
                used_cells.update(cells)
                stock[t.kind] -= 1
        for n in order_nodes:
            tiles[new_tiles[n].pid] = new_tiles[n]
        return tiles, [new_tiles[n].pid for n in order_nodes]

    def commit(self, steps: list, ids) -> None:
        self.steps.extend(steps)
        self.n_ids = ids.n

    def try_merge(self, name: str, new_steps: list) -> bool:
        """Fold a one-step transition into the current step when all its photos stay valid."""
        if not self.opt.merge or len(new_steps) != 1 or len(self.steps) < 1:
            return False
        cur = self.steps[-1]
        st = new_steps[0]
        if not cur.cameras:
            return False
        removed = set(cur.tiles) - set(st.tiles)
        if removed & set(cur.new):
            return False
        for cam, grid in cur.grids.items():
            if self.photo_grid(self.views[cam], st.tiles) != grid[:4]:
                return False
        # the merged step must still be tied to the step before it
        if len(self.steps) >= 2:
            prev = self.steps[-2].tiles
            kept = [t.node for pid, t in st.tiles.items() if pid in prev]
            new = [t.node for pid, t in st.tiles.items() if pid not in prev]
            if not kept:
                return False
            order_nodes = self.connected_from(kept, new)
            if order_nodes is None:
                return False
            pid_of = {t.node: pid for pid, t in st.tiles.items()}
            order = [pid_of[n] for n in order_nodes]
        else:
            order = [pid for pid in cur.new if pid in st.tiles] + st.new
        cur.tiles = st.tiles
        cur.new = order
        cur.cameras.append(name)
        cur.grids.update(st.grids)
        return True


def _search_box(g: TileGraph, target_nodes, present_nodes, margin: int = 8):
    """Cell box around the target tiles and the present tiles nearest to them."""
    t = np.array([(g.node_a[n], g.node_b[n]) for n in target_nodes])
    lo, hi = t.min(axis=0), t.max(axis=0) + 2
    if len(present_nodes):
        p = np.array([(g.node_a[n], g.node_b[n]) for n in present_nodes])
        d = np.maximum(np.maximum(lo - p, p - hi), 0).max(axis=1)
        near = p[d <= d.min() + 6]
        lo = np.minimum(lo, near.min(axis=0))
        hi = np.maximum(hi, near.max(axis=0) + 2)
    return lo - margin, hi + margin


def _shortest(g: TileGraph, cost, sources, targets):
    """Dijkstra in a search box first, on the whole graph if no target is reached there."""
    lo, hi = _search_box(g, targets, sources)
    d, pred = g.dijkstra_window(cost, sources, lo, hi)
    tg = np.asarray(list(targets))
    if not np.isfinite(d[tg]).any() or np.min(d[tg]) >= _BIG / 2:
        d, pred = g.dijkstra(cost, sources)
    return d, pred


class _IdSource:
    def __init__(self, n: int):
        self.n = n

    def next(self) -> str:
        pid = f"t{self.n:02d}"
        self.n += 1
        return pid


# ----------------------------------------------------------------------------- ordering
def _cell_graph(lmap: LatticeMap) -> sp.csr_matrix:
    ni, nj = lmap.shape
    idx = np.arange(ni * nj).reshape(ni, nj)
    ok = lmap.cell_ok
    src, dst = [], []
    m = lmap.open_u[:-1, :] & ok[:-1, :] & ok[1:, :]
    src.append(idx[:-1, :][m])
    dst.append(idx[1:, :][m])
    m = lmap.open_v[:, :-1] & ok[:, :-1] & ok[:, 1:]
    src.append(idx[:, :-1][m])
    dst.append(idx[:, 1:][m])
    s, d = np.concatenate(src), np.concatenate(dst)
    G = sp.csr_matrix((np.ones(len(s)), (s, d)), shape=(ni * nj, ni * nj))
    return G + G.T


def _walking_distances(lmap: LatticeMap, anchors: list[tuple[int, int]]) -> np.ndarray:
    """(n, n) walking distances in metres between cells through open cell edges (inf: no way)."""
    ni, nj = lmap.shape
    G = _cell_graph(lmap).tocsr()
    pl, pw = lmap.lattice.target.pitch_length_m, lmap.lattice.target.pitch_width_m
    # weight edges by their metric length: u edges pl, v edges pw
    G = G.tocoo()
    du = np.abs(G.row // nj - G.col // nj)
    w = np.where(du == 1, pl, pw)
    Gw = sp.csr_matrix((w, (G.row, G.col)), shape=G.shape)
    src = [a * nj + b for a, b in anchors]
    d = csgraph.dijkstra(Gw, directed=False, indices=np.array(src, dtype=np.int32))
    return d[:, src]


def _tsp_paths(D: np.ndarray, starts: int = 8) -> list[list[int]]:
    """Open paths visiting every node, shortest first: nearest neighbour from several starts, then 2-opt."""
    n = len(D)
    if n <= 2:
        return [list(range(n))]
    Df = np.where(np.isfinite(D), D, 1e6)
    found = {}
    cand_starts = list(
        dict.fromkeys([int(np.argmax(Df.sum(axis=1)))] + list(np.linspace(0, n - 1, min(starts, n)).astype(int)))
    )
    for s0 in cand_starts:
        path = [s0]
        left = np.ones(n, bool)
        left[s0] = False
        for _ in range(n - 1):
            row = np.where(left, Df[path[-1]], np.inf)
            nxt = int(np.argmin(row))
            path.append(nxt)
            left[nxt] = False
        path = _two_opt(Df, path)
        L = float(sum(Df[path[k], path[k + 1]] for k in range(n - 1)))
        key = tuple(path) if path[0] < path[-1] else tuple(path[::-1])
        found[key] = min(L, found.get(key, np.inf))
    return [list(k) for k, _ in sorted(found.items(), key=lambda kv: kv[1])]


def _two_opt(D: np.ndarray, path: list[int], max_pass: int = 30) -> list[int]:
    p = np.array(path)
    n = len(p)
    for _ in range(max_pass):
        improved = False
        for i in range(0, n - 2):
            a, b = p[i], p[i + 1]
            c = p[i + 2 :]
            d = np.append(p[i + 3 :], -1)
            d_cd = np.where(d >= 0, D[c, np.maximum(d, 0)], 0.0)
            d_bd = np.where(d >= 0, D[b, np.maximum(d, 0)], 0.0)
            gain = D[a, b] + d_cd - D[a, c] - d_bd
            k = int(np.argmax(gain))
            if gain[k] > 1e-9:
                j = i + 2 + k
                p[i + 1 : j + 1] = p[i + 1 : j + 1][::-1].copy()
                improved = True
        # also try reversing a prefix (open path: the start may move)
        if not improved:
            break
    return [int(x) for x in p]


# ----------------------------------------------------------------------------- public entry
def _reason_for(view: CameraView, n_cands: int, dotted: int) -> str:
    st = view.stats
    if st["in_image"] == 0:
        return "its view shows no floor where tiles can lie (check where it is aimed and the floor outline)"
    if st["occluded"] >= 0.8 * st["in_image"]:
        return "the view is blocked by a wall: move or re-aim the camera so it sees open floor"
    if st["small"] >= 0.8 * st["in_image"]:
        return "dots would image too small to find (< min_dot_px): use a longer lens or aim it closer"
    if dotted < 4:
        return f"a 3x3 dot grid needs 4 dotted tiles; the inventory has {dotted}"
    return "no 3x3 dot grid fits its view inside the floor (away from walls and doorways, fully in the image)"


def plan_site(site, options: PlanOptions = PlanOptions(), progress: ProgressFn | None = None) -> Plan:
    """Plan the leapfrog deployment of a :class:`core.plan.site.Site` (see the module docstring).

    Args:
        site: the site (cameras, floor, walls, inventory, target, lattice).
        options: planning options.
        progress: optional progress callback.

    Returns:
        A :class:`Plan`; cameras that cannot be planned are listed in ``unplanned`` with a reason
        (when none can be planned, the plan has no steps).
    """
    t0 = time.perf_counter()
    lattice = site.lattice
    lmap = build_lattice_map(site.floor_m, site.walls_m, lattice)
    inv = site.inventory.as_dict()
    avail = tuple(s for s in SHAPE_NAMES if sum(n for k, n in inv.items() if KIND_SHAPE[k] == s) > 0)
    graph = TileGraph(lmap, avail)
    views, cands, unplanned = {}, {}, []
    n_cam = len(site.cameras)
    for k, sc in enumerate(site.cameras):
        call(progress, k, 2 * n_cam, f"analysing {sc.name}")
        v = analyse_view(sc.name, sc.to_camera(), lmap, site.walls_m, site.wall_height_m, options)
        views[sc.name] = v
        cs = grid_candidates(v, lmap, inv["dotted"], options, graph)
        if cs:
            cands[sc.name] = cs
        else:
            unplanned.append((sc.name, _reason_for(v, 0, inv["dotted"])))
    t_analyse = time.perf_counter() - t0
    # keep the tile-graph component holding most plannable cameras (others cannot be tied to it)
    comp_of = {n: int(graph.comp[graph.nid("full", *c[0].tiles[0])]) for n, c in cands.items()}
    if comp_of:
        counts = np.bincount(list(comp_of.values()))
        main = int(np.argmax(counts))
        for n in list(cands):
            if comp_of[n] != main:
                unplanned.append(
                    (
                        n,
                        "no chain of tiles can reach its view from the other cameras' grids (walls "
                        "or doorways too narrow for the tiles; add half tiles or check the walls)",
                    )
                )
                del cands[n]
    names = [c.name for c in site.cameras if c.name in cands]
    orders = []
    if names:
        if options.order in ("auto", "site"):
            orders.append(("site", names))
        if options.order in ("auto", "tsp") and len(names) > 2:
            anchors = []
            for n in names:
                c = cands[n][0]
                anchors.append((c.a0 + c.cols // 2, c.b0 + c.rows // 2))
            D = _walking_distances(lmap, anchors)
            paths = _tsp_paths(D)
            n_paths = options.n_orders if options.n_orders else (3 if len(names) <= 40 else 1)
            for q, path in enumerate(paths[:n_paths]):
                orders.append((f"tsp{q}" if q else "tsp", [names[k] for k in path]))
                if options.order == "auto" and len(names) <= 40:
                    orders.append((f"tsp{q}-reversed", [names[k] for k in path[::-1]]))
    best_q = {n: c[0].quality for n, c in cands.items()}
    est = {n: float(min(len(c.tiles) for c in cs)) for n, cs in cands.items()}
    best = None
    for oi, (label, order) in enumerate(orders):
        pl = _Planner(lmap, graph, views, inv, options)
        failed = []
        for k, name in enumerate(order):
            done = n_cam + (oi * len(order) + k) * n_cam // max(len(orders) * len(order), 1)
            call(progress, done, 2 * n_cam, f"planning {name} ({label} order)")
            if not _visit(pl, name, cands[name], order[k + 1 :], best_q, est, cands):
                failed.append(name)
        extra = [(n, _REASON_NO_CHAIN) for n in failed]
        plan = _to_plan(site, lattice, lmap, graph, pl, unplanned + extra, label, 0.0, t_analyse)
        key = (len(failed), plan.moves_total, plan.carry_m_total, len(plan.steps))
        if best is None or key < best[0]:
            best = (key, plan)
    call(progress, 2 * n_cam, 2 * n_cam, "plan done")
    if best is None:  # nothing plannable: an empty plan whose ``unplanned`` says why
        plan = _to_plan(
            site, lattice, lmap, graph, _Planner(lmap, graph, views, inv, options), unplanned, "none", 0.0, t_analyse
        )
    else:
        plan = best[1]
    stats = dict(plan.stats, time_s=round(time.perf_counter() - t0, 3), orders_tried=len(orders))
    return replace(plan, stats=stats)


_REASON_NO_CHAIN = (
    "no chain of tiles can reach its grid with this inventory (a passage needs more half tiles in "
    "a row than there are, or the view's surroundings need more blank tiles); add tiles or re-aim "
    "the camera"
)


def joint_view(views: list[CameraView]) -> CameraView:
    """A view whose full dots are full in every view and whose seen dots are seen by any of them.

    A grid laid for it shows each of the cameras exactly that grid, so they can all be
    photographed in one step.
    """
    full = np.logical_and.reduce([v.full for v in views])
    seen = np.logical_or.reduce([v.seen for v in views])
    return CameraView(
        "+".join(v.name for v in views), views[0].camera, full, seen, views[0].uv_px, dict(views[0].stats)
    )


def _visit(
    pl: _Planner,
    name: str,
    cands: list[GridCandidate],
    upcoming: list[str] = (),
    best_quality: dict | None = None,
    est_moves: dict | None = None,
    all_cands: dict | None = None,
) -> bool:
    """Plan the photo of one camera from the current floor state (greedy step of :func:`plan_site`)."""
    view = pl.views[name]
    opt = pl.opt
    # zero-move reuse: the floor already shows this camera a valid grid
    if pl.steps and opt.reuse and opt.merge:
        grid = pl.photo_grid(view, pl.present)
        if grid is not None and _grid_quality(view, grid) >= opt.min_quality_ratio * (best_quality or {}).get(name, 0):
            cur = pl.steps[-1]
            cur.cameras.append(name)
            cur.grids[name] = grid + (_grid_quality(view, grid),)
            return True
    # grids shared with the next cameras of the order (they then cost no move)
    options: list[tuple[GridCandidate, float]] = [(c, 0.0) for c in cands]
    if opt.lookahead and opt.merge and opt.reuse and upcoming and best_quality is not None:
        group = [view]
        for nxt in upcoming[: opt.lookahead]:
            group.append(pl.views[nxt])
            jv = joint_view(group)
            if not jv.full.any():
                break
            js = grid_candidates(
                jv, pl.lmap, pl.inv["dotted"], replace(opt, min_quality_ratio=1e-9, max_candidates=30), pl.g
            )
            ok = []
            for c in js:
                if all(
                    _grid_quality(v, (c.a0, c.b0, c.cols, c.rows)) >= opt.min_quality_ratio * best_quality[v.name]
                    for v in group
                ):
                    ok.append(c)
            if not ok:
                break
            bonus = float(sum(est_moves.get(v.name, 4.0) for v in group[1:]))
            options += [(replace(c, quality=_grid_quality(view, (c.a0, c.b0, c.cols, c.rows))), bonus) for c in ok[:6]]
    # rank by an approximate cost from one Dijkstra, simulate the best few exactly
    present = pl.present
    if present:
        cost = pl.node_costs(view, set(), present, opt.reuse)
        all_nodes = np.unique([pl.g.nid("full", a, b) for c, _ in options for a, b in c.tiles])
        d, _ = _shortest(pl.g, cost, [t.node for t in present.values()], all_nodes)
        pres_dotted = {t.node for t in present.values() if t.kind == "dotted"}
        scored = []
        for ci, (c, bonus) in enumerate(options):
            nodes = [pl.g.nid("full", a, b) for a, b in c.tiles]
            own = np.array([0.0 if (n in pres_dotted and opt.reuse) else 1.0 for n in nodes])
            bridge = float(np.min(d[nodes] - cost[nodes]))  # to the cheapest entry tile
            approx = bridge + float(own.sum())
            if np.isfinite(approx) and approx < _BIG / 2:
                scored.append((approx - bonus, -c.quality, ci))
        scored.sort()
        pick = [options[ci] for _, _, ci in scored[: opt.n_exact]]
        # always simulate the best shared grid too
        shared = [x for x in scored if options[x[2]][1] > 0]
        if shared and options[shared[0][2]] not in pick:
            pick.append(options[shared[0][2]])
        if not pick:
            return False
    else:
        by_tiles = sorted(options, key=lambda cb: (len(cb[0].tiles) - cb[1], -cb[0].quality))
        pick = by_tiles[:1]
    # one-step lookahead: tiles still to lay to bridge from this grid to the next camera's grids
    future = {}
    if opt.future_weight and all_cands and upcoming and upcoming[0] in all_cands and len(pick) > 1:
        nxt = {pl.g.nid("full", a, b) for c in all_cands[upcoming[0]] for a, b in c.tiles}
        here = {pl.g.nid("full", a, b) for c, _ in pick for a, b in c.tiles}
        base = np.where(pl.g.node_shape == 0, 1.0, opt.half_cost)
        base[~pl.g.valid] = _BIG
        dn, _ = _shortest(pl.g, base, sorted(nxt), sorted(here))
        for k, (c, bonus) in enumerate(pick):
            if bonus > 0:
                future[k] = 0.0
            else:
                v = float(min(dn[pl.g.nid("full", a, b)] for a, b in c.tiles))
                future[k] = v if np.isfinite(v) and v < _BIG / 2 else 0.0
    best = None
    for k, (c, bonus) in enumerate(pick):
        res = pl.simulate(name, c)
        if res is None:
            continue
        steps, ids = res
        moves = sum(len(s.new) for s in steps)
        key = (moves - bonus + opt.future_weight * future.get(k, 0.0), len(steps), -c.quality)
        if best is None or key < best[0]:
            best = (key, steps, ids)
    if best is None:
        return False
    _, steps, ids = best
    if not pl.try_merge(name, steps):
        pl.commit(steps, ids)
    else:
        pl.n_ids = ids.n
    return True


def _grid_quality(view: CameraView, grid) -> float:
    a0, b0, w, h = grid
    q = view.uv_px[[a0, a0 + w - 1, a0 + w - 1, a0], [b0, b0, b0 + h - 1, b0 + h - 1]].astype(float)
    area = 0.5 * abs(float(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1])))
    W, H = view.camera.image_size_wh
    return area / (W * H)


def _last_laid_stays(pl: _Planner) -> int:
    """Reorder each step's laying so that its last tile stays into the next step where possible.

    Olsen & Hoover (Sec. 5): "the position of the domino deployed last in the previous leap was
    maintained". Any laying order in which every tile touches a kept or earlier tile is valid, so
    a tile kept into the next step is moved to the end when the others stay connected without it.
    Returns the number of transitions where the last-laid tile stays.
    """
    n_ok = 0
    for k in range(len(pl.steps) - 1):
        st, nxt = pl.steps[k], pl.steps[k + 1]
        if not st.new:
            continue
        if st.new[-1] in nxt.tiles:
            n_ok += 1
            continue
        prev = pl.steps[k - 1].tiles if k else {}
        kept = [t.node for pid, t in st.tiles.items() if pid in prev]
        for pid in reversed(st.new):
            if pid not in nxt.tiles:
                continue
            rest = [st.tiles[q].node for q in st.new if q != pid]
            if kept:
                order = pl.connected_from(kept, rest)
            else:  # first step: the first tile is free, each next one touches an earlier one
                order = pl.connected_from(rest[:1], rest[1:]) if rest else []
                order = None if order is None else rest[:1] + order
            if order is None:
                continue
            have = set(kept) | set(order)
            if kept or rest:
                if not any(pl.g.adjoin(st.tiles[pid].node, m) for m in have):
                    continue
            pid_of = {t.node: q for q, t in st.tiles.items()}
            st.new = [pid_of[n] for n in order] + [pid]
            n_ok += 1
            break
    return n_ok


def _to_plan(
    site,
    lattice: Lattice,
    lmap: LatticeMap,
    graph: TileGraph,
    pl: _Planner,
    unplanned,
    label: str,
    elapsed: float,
    t_analyse: float,
) -> Plan:
    target = site.target
    last_kept = _last_laid_stays(pl)
    steps = pl.steps
    # placements: steps they lie in, adjoins at laying time
    info: dict[str, dict] = {}
    for k, st in enumerate(steps):
        prev = steps[k - 1].tiles if k else {}
        for pid, t in st.tiles.items():
            d = info.setdefault(pid, {"tile": t, "steps": [], "adjoins": []})
            d["steps"].append(k)
        laid_before = [t for pid, t in st.tiles.items() if pid in prev]
        for pid in st.new:
            t = st.tiles[pid]
            adj = [o.pid for o in laid_before if graph.adjoin(t.node, o.node)]
            info[pid]["adjoins"] = adj
            laid_before.append(t)
    placements = []
    centre: dict[str, np.ndarray] = {}
    for pid in sorted(info, key=lambda s: int(s[1:])):
        d = info[pid]
        t = d["tile"]
        shape, a, b = graph.node_tile(t.node)
        p = lattice.placement(
            pid,
            t.kind,
            lmap.i0 + a,
            lmap.j0 + b,
            steps=tuple(d["steps"]),
            adjoins=tuple(d["adjoins"]),
            surveyed=False,
            sigma_m=0.0012,
            sigma_yaw_deg=0.05,
        )
        placements.append(p)
        centre[pid] = p.outline_world_m(target).mean(axis=0)
    kinds = {p.id: p.kind for p in placements}
    # moves with "from": nearest removed placement of the same kind, else the stock
    plan_steps = []
    carry = 0.0
    for k, st in enumerate(steps):
        prev = steps[k - 1].tiles if k else {}
        removed = [pid for pid in prev if pid not in st.tiles]
        moves = []
        for pid in st.new:
            same = [r for r in removed if kinds[r] == kinds[pid]]
            src = None
            if same:
                dist = [float(np.linalg.norm(centre[r] - centre[pid])) for r in same]
                j = int(np.argmin(dist))
                src = same[j]
                carry += dist[j]
                removed.remove(src)
            moves.append((pid, src))
        plan_steps.append(
            PlanStep(k, tuple(sorted(st.tiles, key=lambda s: int(s[1:]))), tuple(moves), tuple(st.cameras))
        )
    cams = []
    for k, st in enumerate(steps):
        for name in st.cameras:
            a0, b0, w, h, q = st.grids[name]
            i0, j0 = lmap.i0 + a0, lmap.j0 + b0
            origin = lattice.dot_world_m(i0, j0)[0]
            ax = lattice.axes_m
            grid = GridSpec(
                rows=h, cols=w, origin_m=tuple(origin), row_step_m=tuple(ax[:, 1]), col_step_m=tuple(ax[:, 0])
            )
            cams.append(PlannedCamera(name, k, grid, float(q), tuple(site.camera(name).position_m)))
    warnings = []
    from .coverage import nadir_angle_deg

    for c in cams:
        nad = nadir_angle_deg(site.camera(c.name).to_camera())
        if nad < 30.0:
            warnings.append(
                f"{c.name}: optical axis {nad:.0f} deg from straight down; Tsai's coplanar solution "
                "is ill-conditioned when the floor is nearly parallel to the image plane; tilt it to "
                ">= 30 deg from the vertical"
            )
    moves_total = sum(len(s.moves) for s in plan_steps)
    order_of = {c.name: k for k, c in enumerate(site.cameras)}
    unplanned = sorted(unplanned, key=lambda u: order_of.get(u[0], 0))
    stats = {
        "order": label,
        "time_s": round(elapsed, 3),
        "analyse_s": round(t_analyse, 3),
        "steps": len(plan_steps),
        "photo_steps": sum(1 for s in plan_steps if s.cameras),
        "placements": len(placements),
        "last_laid_kept": f"{last_kept}/{sum(1 for s in steps[:-1] if s.new)}",
    }
    return Plan(
        target=target,
        lattice=lattice,
        placements=tuple(placements),
        steps=tuple(plan_steps),
        cameras=tuple(cams),
        unplanned=tuple(unplanned),
        moves_total=moves_total,
        carry_m_total=round(carry, 3),
        warnings=tuple(warnings),
        stats=stats,
    )


# ----------------------------------------------------------------------------- validation
def validate_plan(site, plan: Plan, options: PlanOptions = PlanOptions()) -> list[str]:
    """Check a plan against every rule, from its placements alone; returns problems (empty: valid).

    Rules: placements on the lattice, inside the floor, crossing no wall, not overlapping within a
    step; per-step counts within the inventory; each placement lies in consecutive steps; each step
    after the first keeps a placement of the previous one and every new placement touches a kept
    or earlier-laid one of its step (and its ``adjoins`` touch it); each photo's grid has >= 3 x 3
    dots, every grid dot lies on exactly one dotted placement of its step, every grid dot images
    fully and no other dot of the step is seen (:func:`classify_dots`).
    """
    problems = []
    target = site.target
    lat = plan.lattice
    inv = site.inventory.as_dict()
    lmap = build_lattice_map(site.floor_m, site.walls_m, lat)
    by_id = {p.id: p for p in plan.placements}
    anchors = {}
    for p in plan.placements:
        try:
            anchors[p.id] = lat.anchor_of(p)
        except ValueError as exc:
            problems.append(str(exc))
            continue
        if not tile_inside_floor(p, target, site.floor_m):
            problems.append(f"{p.id} is not inside the floor")
        if tile_crosses_wall(p, target, site.walls_m):
            problems.append(f"{p.id} crosses a wall")
        if list(p.steps) != list(range(p.steps[0], p.steps[-1] + 1)) if p.steps else True:
            problems.append(f"{p.id} does not lie in consecutive steps: {p.steps}")

    def touch(p: Placement, q: Placement) -> bool:
        (ia, ja), (ib, jb) = anchors[p.id], anchors[q.id]
        return lmap.tiles_adjoin(KIND_SHAPE[p.kind], ia, ja, KIND_SHAPE[q.kind], ib, jb)

    for k, st in enumerate(plan.steps):
        if st.step != k:
            problems.append(f"step {k} is numbered {st.step}")
        ps = [by_id[i] for i in st.placements]
        for p in ps:
            if k not in p.steps:
                problems.append(f"step {k} lists {p.id} whose steps are {p.steps}")
        counts = {kd: sum(1 for p in ps if p.kind == kd) for kd in TILE_KINDS}
        for kd in TILE_KINDS:
            if counts[kd] > inv[kd]:
                problems.append(f"step {k} has {counts[kd]} {kd} tiles; the inventory has {inv[kd]}")
        for x in range(len(ps)):
            for y in range(x + 1, len(ps)):
                if ps[x].id in anchors and ps[y].id in anchors:
                    (ia, ja), (ib, jb) = anchors[ps[x].id], anchors[ps[y].id]
                    if tiles_overlap(KIND_SHAPE[ps[x].kind], ia, ja, KIND_SHAPE[ps[y].kind], ib, jb):
                        problems.append(f"step {k}: {ps[x].id} and {ps[y].id} overlap")
        prev = set(plan.steps[k - 1].placements) if k else set()
        new_ids = [m[0] for m in st.moves]
        if set(new_ids) != set(st.placements) - prev:
            problems.append(f"step {k}: moves {sorted(new_ids)} differ from the newly laid placements")
        if k and not (set(st.placements) & prev):
            problems.append(f"step {k} keeps no placement of step {k - 1}")
        have = [by_id[i] for i in st.placements if i in prev]
        for pid, src in st.moves:
            p = by_id[pid]
            if (k or have) and not any(touch(p, q) for q in have):
                problems.append(f"step {k}: {pid} touches no kept or earlier-laid placement")
            for a in p.adjoins:
                if a not in by_id or not touch(p, by_id[a]):
                    problems.append(f"{pid} adjoins {a} but does not touch it")
            if src is not None and (src not in prev or src in st.placements or by_id[src].kind != p.kind):
                problems.append(f"step {k}: {pid} comes from {src}, which was not lifted in this step or differs")
            have.append(p)
        # photos
        dots = [(p.id, xy) for p in ps for xy in p.dot_centres_world_m(target)]
        for name in st.cameras:
            pc = next((c for c in plan.cameras if c.name == name), None)
            if pc is None or pc.step != k:
                problems.append(f"camera {name} of step {k} has no planned grid for that step")
                continue
            if pc.grid.rows < options.min_rows or pc.grid.cols < options.min_cols:
                problems.append(f"{name}: grid {pc.grid.rows}x{pc.grid.cols} is smaller than 3x3")
            gxy = pc.grid.points_world_m()[:, :2]
            for q, xy in enumerate(gxy):
                owners = [p.id for p in ps if p.kind == "dotted" and p.contains_xy(target, xy[None])[0]]
                if len(owners) != 1:
                    problems.append(f"{name}: grid dot {q} lies on {len(owners)} dotted placements")
            cam = site.camera(name).to_camera()
            if dots:
                dxy = np.array([d[1] for d in dots])
                full, seen, _ = classify_dots(
                    cam,
                    dxy,
                    yaw_deg=lat.yaw_deg,
                    dot_size_m=target.dot_size_m,
                    walls_m=site.walls_m,
                    wall_height_m=site.wall_height_m,
                    margin_px=options.margin_px,
                    stray_margin_px=options.stray_margin_px,
                    min_dot_px=options.min_dot_px,
                    samples_per_dot=options.samples_per_dot,
                )
                in_grid = np.zeros(len(dxy), bool)
                for xy in gxy:
                    dd = np.linalg.norm(dxy - xy, axis=1)
                    j = int(np.argmin(dd))
                    if dd[j] < 1e-6:
                        in_grid[j] = True
                if int(in_grid.sum()) != len(gxy):
                    problems.append(f"{name}: {len(gxy) - int(in_grid.sum())} grid dots have no dot on the floor")
                if np.any(in_grid & ~full):
                    problems.append(f"{name}: {int(np.sum(in_grid & ~full))} grid dots are not fully in view")
                if np.any(~in_grid & seen):
                    problems.append(f"{name}: {int(np.sum(~in_grid & seen))} stray dots in view")
    planned = [c.name for c in plan.cameras]
    if len(set(planned)) != len(planned):
        problems.append("a camera is planned twice")
    if plan.moves_total != sum(len(s.moves) for s in plan.steps):
        problems.append("moves_total differs from the moves listed")
    return problems
