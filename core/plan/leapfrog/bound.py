"""A lower bound on the tile moves of any valid leapfrog plan of a site (:func:`moves_lower_bound`).

Why it holds. Every tile laid at a placement where it did not lie in the previous step is a move,
so a plan moves at least as many tiles as it uses distinct placements (tile shape and anchor). The
rules of docs/file_format.md (checked by :func:`core.plan.leapfrog.validate_plan`) make the union
``P`` of every placement a plan uses **connected** in the tile graph: each step keeps a placement
of the previous one and every new placement touches a kept one or one laid before it in its step.
And for each camera ``P`` holds a grid: the dotted tiles of a rectangle of at least 3 x 3 full dots
(seen whole, with margin, unoccluded), none of whose dots is seen but not full; in particular they
cover, each cell at least once, some 3 x 3 window of full dots with *admissible* tiles (full
tiles none of whose dots the camera sees without seeing it fully). So

    moves >= min |P|  over connected node sets P of the tile graph that cover, for every camera,
                      one of its 3 x 3 full windows with its admissible tiles,

a node-weighted group Steiner problem. It is solved as an integer programme (``scipy.optimize.milp``,
HiGHS): binaries ``x_n`` per tile-graph node (full and half tiles) and ``z_cw`` per camera and 3 x 3
window; every camera covers one window (each of its cells by an admissible tile of the camera), its
four corner cells by four different tiles, and holds at least 4 admissible tiles. Connectivity by
cuts: *layer cuts* up front (for every camera ``a``, every ring of nodes at tile-graph distance
``k`` from its admissible tiles must hold a node of ``P`` while another camera's tiles lie farther
out) and, round after round, *separator cuts* between the components of the solution
(``x_u + x_v - 1 <= sum of x over a ring around u's component``). When a solution is connected it
is optimal and the bound is exact for the relaxation; when the rounds or the time run out the
last optimum (or HiGHS's dual bound) still bounds every plan from below.

What it ignores (so real plans may need more): the inventory (tiles re-laid because too few are
available), stray dots (bridges through a view laid blank or lifted), the planner's grid quality
threshold, and the order of the steps. It is a benchmark tool for small sites (tens of cameras,
a few thousand tile positions), not part of planning.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import csgraph

from ..layout import KIND_SHAPE, SHAPE_NAMES, build_lattice_map
from ..site import Site
from .graph import TileGraph
from .options import PlanOptions
from .visibility import analyse_view


@dataclass(frozen=True)
class MovesBound:
    """A lower bound on the tile moves of every valid plan of a site.

    Attributes:
        moves: no valid plan moves fewer tiles than this.
        exact: the relaxation was solved to optimality with a connected optimum (the bound is the
            fewest placements any chain of grids can use; else it is HiGHS's bound when time ran out).
        cameras: cameras bounded (those with a 3 x 3 window of full dots on tile positions).
        rounds: integer programmes solved.
        time_s: wall time.
    """

    moves: int
    exact: bool
    cameras: int
    rounds: int
    time_s: float


def _windows_and_tiles(view, graph: TileGraph):
    """(windows, cover) for one camera: windows (W, 2) local anchors of its 3 x 3 full windows and
    cover (W, 9) lists of admissible full-tile nodes covering each of the window's cells."""
    F = view.full_w
    S = view.seen_w & ~view.full_w
    wa, wb = F.shape
    if wa < 3 or wb < 3:
        return np.zeros((0, 2), int), []
    win = np.ones((wa - 2, wb - 2), bool)
    for i in range(3):
        for j in range(3):
            win &= F[i : wa - 2 + i, j : wb - 2 + j]
    wi, wj = np.nonzero(win)
    if not len(wi):
        return np.zeros((0, 2), int), []
    a0, b0 = view.a0, view.b0
    # admissible full tiles anchored in the window (local map anchor = window anchor + (a0, b0))
    pad_F = np.zeros((wa + 2, wb + 2), bool)
    pad_S = np.zeros((wa + 2, wb + 2), bool)
    pad_F[1:-1, 1:-1], pad_S[1:-1, 1:-1] = F, S
    # tile anchored at window cell (i, j) covers cells (i..i+1, j..j+1); i, j in -1 .. wa-1
    bad = np.zeros((wa + 1, wb + 1), bool)
    anyf = np.zeros((wa + 1, wb + 1), bool)
    for di in range(2):
        for dj in range(2):
            bad |= pad_S[di : wa + 1 + di, dj : wb + 1 + dj]
            anyf |= pad_F[di : wa + 1 + di, dj : wb + 1 + dj]
    adm = anyf & ~bad  # index (i + 1, j + 1) for window anchor (i, j)
    node = np.full((wa + 1, wb + 1), -1, np.int64)
    ii, jj = np.nonzero(adm)
    for i, j in zip(ii, jj):
        node[i, j] = graph.nid("full", int(i) - 1 + a0, int(j) - 1 + b0)
    cover = []
    keep = []
    for w, (i0, j0) in enumerate(zip(wi, wj)):
        cells = []
        ok = True
        for di in range(3):
            for dj in range(3):
                ci, cj = i0 + di, j0 + dj  # window cell; anchors (ci - 1 .. ci, cj - 1 .. cj)
                ns = node[ci : ci + 2, cj : cj + 2].ravel()  # padded index = anchor + 1
                ns = ns[ns >= 0]
                if not len(ns):
                    ok = False
                    break
                cells.append(ns)
            if not ok:
                break
        if ok:
            keep.append(w)
            cover.append(cells)
    return np.column_stack([wi, wj])[keep] + (a0, b0), cover


def _connected_ilp(cams, local, A: sp.csr_matrix, time_limit_s: float, max_rounds: int = 20):
    """min |P| over connected P covering a 3 x 3 full window of every camera (layer and separator
    cuts, see the module docstring). Returns (bound, exact, rounds)."""
    t0 = time.perf_counter()
    n_x = A.shape[0]
    n_z = sum(len(c[0]) for c in cams)
    n_var = n_x + n_z
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    lo: list[float] = []

    def add(idx, coef, lb):
        r = len(lo)
        rows.extend([r] * len(idx))
        cols.extend(int(i) for i in idx)
        vals.extend(float(c) for c in coef)
        lo.append(lb)

    zk = n_x
    for wins, cover, adm in cams:
        add(range(zk, zk + len(wins)), np.ones(len(wins)), 1.0)
        la = local[adm]
        la = la[la >= 0]
        add(la, np.ones(len(la)), 4.0)  # a grid has >= 4 tiles, all admissible
        for w, cells in enumerate(cover):
            corner = []
            for q, ns in enumerate(cells):
                ids = np.unique(local[ns])
                ids = ids[ids >= 0]
                add(list(ids) + [zk + w], [1.0] * len(ids) + [-1.0], 0.0)
                if q in (0, 2, 6, 8):
                    corner.append(ids)
            cu = np.unique(np.concatenate(corner))  # the 4 corners need 4 different tiles
            add(list(cu) + [zk + w], [1.0] * len(cu) + [-4.0], 0.0)
        zk += len(wins)
    seen_cuts = set()
    for ca in cams:
        src = local[ca[2]]
        src = src[src >= 0]
        d = csgraph.dijkstra(A, indices=src, min_only=True, unweighted=True)
        far = max((float(np.min(d[local[cb[2]][local[cb[2]] >= 0]])) for cb in cams if cb is not ca), default=0.0)
        for k in range(1, int(far) if np.isfinite(far) else 0):
            ring = np.flatnonzero(d == k)
            key = ring.tobytes()
            if len(ring) and key not in seen_cuts:
                seen_cuts.add(key)
                add(ring, np.ones(len(ring)), 1.0)
    c_obj = np.concatenate([np.ones(n_x), np.zeros(n_z)])
    best, exact, rounds = 0, False, 0
    while rounds < max_rounds:
        rounds += 1
        left = time_limit_s - (time.perf_counter() - t0)
        if left <= 1.0:
            break
        M = sp.csr_matrix((vals, (rows, cols)), shape=(len(lo), n_var))
        res = milp(
            c_obj,
            constraints=LinearConstraint(M, np.array(lo), np.full(len(lo), np.inf)),
            integrality=np.ones(n_var),
            bounds=Bounds(np.zeros(n_var), np.ones(n_var)),
            options={"time_limit": left, "disp": False},
        )
        dual = getattr(res, "mip_dual_bound", None)
        if res.status != 0 or res.x is None:
            if dual is not None and np.isfinite(dual):
                best = max(best, int(np.ceil(dual - 1e-6)))
            break
        best = max(best, int(np.ceil(res.fun - 1e-6)))
        chosen = np.flatnonzero(res.x[:n_x] > 0.5)
        n_c, lab = csgraph.connected_components(A[chosen][:, chosen], directed=False)
        if n_c <= 1:
            exact = True
            break
        groups = [chosen[lab == g] for g in range(n_c)]
        for g, C in enumerate(groups):
            d = csgraph.dijkstra(A, indices=C, min_only=True, unweighted=True)
            for h, D in enumerate(groups):
                if h == g:
                    continue
                for k in range(1, int(np.min(d[D]))):
                    ring = np.flatnonzero(d == k)
                    for u in C:
                        for v in D:
                            add(list(ring) + [u, v], [1.0] * len(ring) + [-1.0, -1.0], -1.0)
    return best, exact, rounds


def moves_lower_bound(site: Site, options: PlanOptions = PlanOptions(), *, time_limit_s: float = 120.0) -> MovesBound:
    """A lower bound on the tile moves of any valid plan of ``site`` (see the module docstring).

    Args:
        site: a :class:`core.plan.site.Site` (small: every tile position is a binary variable).
        options: visibility rules (margin, stray margin, dot size); grids of at least 3 x 3 dots.
        time_limit_s: wall-time budget over all rounds (HiGHS's dual bound is used when it runs out).

    Returns:
        A :class:`MovesBound`; cameras without any 3 x 3 full window on tile positions are left out
        (no plan can photograph them), as are cameras no chain of tiles reaches from the others.
    """
    t0 = time.perf_counter()
    inv = site.inventory.as_dict()
    lmap = build_lattice_map(site.floor_m, site.walls_m, site.lattice)
    avail = tuple(s for s in SHAPE_NAMES if sum(n for k, n in inv.items() if KIND_SHAPE[k] == s) > 0)
    graph = TileGraph(lmap, avail)
    cams = []  # (windows, cover, admissible node ids)
    for sc in site.cameras:
        v = analyse_view(sc.name, sc.to_camera(), lmap, site.walls_m, site.wall_height_m, options)
        wins, cover = _windows_and_tiles(v, graph)
        if len(wins):
            cams.append((wins, cover, np.unique(np.concatenate([np.concatenate(c) for c in cover]))))
    if not cams:
        return MovesBound(0, True, 0, 0, time.perf_counter() - t0)
    # the tile-graph component holding most cameras (no chain reaches the others)
    cam_comp = [int(np.bincount(graph.comp[c[2]]).argmax()) for c in cams]
    main = int(np.bincount(cam_comp).argmax())
    cams = [c for c, k in zip(cams, cam_comp) if k == main]
    nodes = np.flatnonzero(graph.comp == main)
    local = np.full(graph.N, -1, np.int64)
    local[nodes] = np.arange(len(nodes))
    A = graph.csr[nodes][:, nodes].tocsr()
    moves, exact, rounds = _connected_ilp(cams, local, A, time_limit_s - (time.perf_counter() - t0))
    return MovesBound(moves, exact, len(cams), rounds, time.perf_counter() - t0)
