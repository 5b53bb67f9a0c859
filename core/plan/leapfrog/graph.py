"""The tile graph: every tile anchor that fits the floor and which anchors adjoin; shortest paths on it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..layout import SHAPE_NAMES, SHAPES, LatticeMap, _adjacency_offsets
from .options import _BIG

if TYPE_CHECKING:
    from ...hints import ArrayLike
    from ...plan.leapfrog.visibility import CameraView

#: Largest dense node lookup (entries: 3 shapes x cells of the map's box).
_DENSE_INDEX_MAX = 100_000_000
_SHAPE_INDEX = {s: k for k, s in enumerate(SHAPE_NAMES)}
#: Dijkstra windows whose adjacency a :class:`TileGraph` keeps (about 0.1-1 MB each)
_WINDOWS_KEPT = 64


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

    Nodes are the anchors that fit (compact ids 0..N-1, ordered by shape index ``s``
    (:data:`core.plan.layout.SHAPE_NAMES`), then local cell (a, b) row-major); ``nid(shape, a, b)``
    gives a node's id (-1 when that tile does not fit). ``csr`` is the (N, N) adjacency (symmetric,
    unweighted). Shapes not in ``shapes_available`` (no such tile in the inventory) get no nodes.
    Memory and time grow with the usable cells (a floor's region of interest), not its bounding box.
    """

    def __init__(self, lmap: LatticeMap, shapes_available: tuple[str, ...] = SHAPE_NAMES):
        self.lmap = lmap
        ni, nj = lmap.shape
        self._tile_ok = {
            s: (lmap.tile_ok[s] if s in shapes_available else np.zeros_like(lmap.tile_ok[s])) for s in SHAPE_NAMES
        }
        self.ni, self.nj = ni, nj
        self.n_per = ni * nj
        lin = [np.flatnonzero(self._tile_ok[s].ravel()) + k * self.n_per for k, s in enumerate(SHAPE_NAMES)]
        self._lin = np.concatenate(lin).astype(np.int64)  # global linear id of every node, sorted
        self.N = len(self._lin)
        # dense lookup (4 bytes a cell and shape: 61 MB for a 1 km x 1 km floor), else binary search
        self._index = None
        if 3 * self.n_per <= _DENSE_INDEX_MAX:
            self._index = np.full(3 * self.n_per, -1, np.int32)
            self._index[self._lin] = np.arange(self.N, dtype=np.int32)
        self.valid = np.ones(self.N, bool)
        src_l, dst_l = [], []
        for sa, shape_a in enumerate(SHAPE_NAMES):
            okA = self._tile_ok[shape_a]
            if not okA.any():
                continue
            for sb, shape_b in enumerate(SHAPE_NAMES):
                okB = self._tile_ok[shape_b]
                if not okB.any():
                    continue
                for di, dj, edges in _adjacency_offsets(shape_a, shape_b):
                    anyopen = np.zeros((ni, nj), bool)
                    for kind, x, y in edges:
                        anyopen |= _shifted(lmap.open_u if kind == "u" else lmap.open_v, x, y)
                    m = okA & _shifted(okB, di, dj) & anyopen
                    if not m.any():
                        continue
                    a, b = np.nonzero(m)
                    src_l.append(self._compact(sa * self.n_per + a * nj + b))
                    dst_l.append(self._compact(sb * self.n_per + (a + di) * nj + (b + dj)))
        src = np.concatenate(src_l) if src_l else np.zeros(0, np.int64)
        dst = np.concatenate(dst_l) if dst_l else np.zeros(0, np.int64)
        self.csr = sp.csr_matrix((np.ones(len(src)), (src, dst)), shape=(self.N, self.N))
        self.csr.sum_duplicates()
        self.csr.sort_indices()
        self._indices = self.csr.indices
        self._indptr = self.csr.indptr
        # per-node geometry
        s_idx = (self._lin // self.n_per).astype(np.int64)
        rest = self._lin - s_idx * self.n_per
        self.node_shape = s_idx
        self.node_a = rest // nj
        self.node_b = rest % nj
        self.node_w = np.array([SHAPES[s][0] for s in SHAPE_NAMES])[s_idx]
        self.node_h = np.array([SHAPES[s][1] for s in SHAPE_NAMES])[s_idx]
        # undirected components over the nodes
        self.n_comp, self.comp = csgraph.connected_components(self.csr, directed=False)
        # caches: each node's neighbours as a set (adjoin), the adjacency of recent Dijkstra windows
        self._nb_sets: dict[int, frozenset] = {}
        self._windows: dict[tuple[int, int, int, int], tuple] = {}

    def _compact(self, lin: np.ndarray) -> np.ndarray:
        """Compact ids of global linear ids (-1 where no node)."""
        lin = np.asarray(lin, dtype=np.int64)
        if self._index is not None:
            return self._index[lin].astype(np.int64)
        k = np.searchsorted(self._lin, lin)
        k = np.minimum(k, max(self.N - 1, 0))
        ok = (self.N > 0) & (self._lin[k] == lin) if self.N else np.zeros(lin.shape, bool)
        return np.where(ok, k, -1)

    def tile_ok(self, shape: str) -> np.ndarray:
        """(ni, nj) bool: a tile of ``shape`` anchored at the cell is a node."""
        return self._tile_ok[shape]

    def nid(self, shape: str, a: int, b: int) -> int:
        """Node id of the ``shape`` tile anchored at local cell (a, b), or -1 when it does not fit."""
        if not (0 <= a < self.ni and 0 <= b < self.nj):
            return -1
        lin = _SHAPE_INDEX[shape] * self.n_per + a * self.nj + b
        if self._index is not None:
            return int(self._index[lin])
        return int(self._compact(lin))

    def node_tile(self, n: int) -> tuple[str, int, int]:
        return SHAPE_NAMES[int(self.node_shape[n])], int(self.node_a[n]), int(self.node_b[n])

    def node_cells(self, n: int) -> list[tuple[int, int]]:
        a, b, w, h = int(self.node_a[n]), int(self.node_b[n]), int(self.node_w[n]), int(self.node_h[n])
        return [(a + x, b + y) for x in range(w) for y in range(h)]

    def neighbours(self, n: int) -> np.ndarray:
        return self._indices[self._indptr[n] : self._indptr[n + 1]]

    def adjoin(self, n: int, m: int) -> bool:
        """Whether the tiles of nodes ``n`` and ``m`` adjoin (touch along an open edge)."""
        nb = self._nb_sets.get(n)
        if nb is None:
            nb = self._nb_sets[n] = frozenset(self.neighbours(n).tolist())
        return m in nb

    def _box_ids(self, shape_idx: int, aa: np.ndarray, bb: np.ndarray) -> np.ndarray:
        if not len(aa) or not len(bb):
            return np.zeros(0, np.int64)
        ids = self._compact((shape_idx * self.n_per + aa[:, None] * self.nj + bb[None, :]).ravel())
        return ids[ids >= 0]

    def overlapping(self, shape: str, a: int, b: int) -> np.ndarray:
        """Node ids (any shape) sharing a cell with the tile (itself included)."""
        w, h = SHAPES[shape]
        out = []
        for s2, sh2 in enumerate(SHAPE_NAMES):
            w2, h2 = SHAPES[sh2]
            aa = np.arange(max(0, a - w2 + 1), min(self.ni, a + w))
            bb = np.arange(max(0, b - h2 + 1), min(self.nj, b + h))
            out.append(self._box_ids(s2, aa, bb))
        return np.concatenate(out) if out else np.zeros(0, np.int64)

    def any_cell(self, mask: np.ndarray) -> np.ndarray:
        """(N,) bool: the node's tile covers at least one cell where ``mask`` (ni, nj) is True."""
        return self.any_cell_box(mask, 0, 0)

    def any_cell_box(self, mask_w: np.ndarray, a0: int, b0: int) -> np.ndarray:
        """(N,) bool: the node's tile covers a cell where ``mask_w`` (a window of the map whose first
        cell is (a0, b0)) is True."""
        out = np.zeros(self.N, bool)
        if not mask_w.any():
            return out
        wa, wb = mask_w.shape
        pad = np.zeros((wa + 2, wb + 2), bool)  # one cell of margin before the window
        pad[1:-1, 1:-1] = mask_w
        sel = np.flatnonzero(
            (self.node_a >= a0 - 1) & (self.node_a < a0 + wa) & (self.node_b >= b0 - 1) & (self.node_b < b0 + wb)
        )
        if not len(sel):
            return out
        la = self.node_a[sel] - a0 + 1
        lb = self.node_b[sel] - b0 + 1
        w, h = self.node_w[sel], self.node_h[sel]
        hit = np.zeros(len(sel), bool)
        for x in range(2):
            for y in range(2):
                inside = (x < w) & (y < h) & (la + x < wa + 2) & (lb + y < wb + 2)
                ia = np.minimum(la + x, wa + 1)
                ib = np.minimum(lb + y, wb + 1)
                hit |= inside & pad[ia, ib]
        out[sel] = hit
        return out

    def any_cell_of(self, view: CameraView) -> np.ndarray:
        """(N,) bool: the node's tile covers a cell the camera view sees (:class:`CameraView`)."""
        return self.any_cell_box(view.seen_w, view.a0, view.b0)

    def cluster_connected(self, tiles: ArrayLike) -> bool:
        """True when the full tiles (local anchors) form one adjoining group."""
        ids = [self.nid("full", a, b) for a, b in tiles]
        if any(i < 0 for i in ids):
            return False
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

    def window_ids(self, lo: tuple[int, int], hi: tuple[int, int]) -> np.ndarray:
        """Node ids of every shape anchored in the local cell box lo <= (a, b) < hi."""
        a0, a1 = max(int(lo[0]), 0), min(int(hi[0]), self.ni)
        b0, b1 = max(int(lo[1]), 0), min(int(hi[1]), self.nj)
        if a0 <= 0 and b0 <= 0 and a1 >= self.ni and b1 >= self.nj:
            return np.arange(self.N)
        sel = (self.node_a >= a0) & (self.node_a < a1) & (self.node_b >= b0) & (self.node_b < b1)
        return np.flatnonzero(sel)

    def _window(self, lo: tuple[int, int], hi: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids, indices, indptr): the nodes anchored in the cell box (:meth:`window_ids`) and their
        adjacency among themselves (CSR, rows and columns in ``ids`` order: ``csr[ids][:, ids]``),
        the last :data:`_WINDOWS_KEPT` boxes cached (planner runs of one site search the same boxes)."""
        key = (max(int(lo[0]), 0), min(int(hi[0]), self.ni), max(int(lo[1]), 0), min(int(hi[1]), self.nj))
        hit = self._windows.get(key)
        if hit is not None:
            return hit
        ids = self.window_ids(lo, hi)
        if len(ids) >= self.N:  # the whole graph (:meth:`dijkstra`)
            return ids, self._indices, self._indptr
        pos = np.full(self.N, -1, np.int64)
        pos[ids] = np.arange(len(ids))
        starts = self._indptr[ids]
        lens = self._indptr[ids + 1] - starts
        flat = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens) + np.repeat(starts, lens)
        cols = pos[self._indices[flat]]
        keep = cols >= 0
        indptr = np.zeros(len(ids) + 1, np.int32)
        np.cumsum(np.bincount(np.repeat(np.arange(len(ids)), lens)[keep], minlength=len(ids)), out=indptr[1:])
        hit = (ids, cols[keep].astype(np.int32), indptr)
        if len(self._windows) >= _WINDOWS_KEPT:
            del self._windows[next(iter(self._windows))]
        self._windows[key] = hit
        return hit

    def dijkstra_window(
        self, node_cost: np.ndarray, sources: ArrayLike, lo: tuple[int, int], hi: tuple[int, int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`dijkstra` restricted to the nodes anchored in a cell box (faster on big sites).

        Sources outside the box are ignored. Returns full-size (dist, predecessors)."""
        ids, indices, indptr = self._window(lo, hi)
        if len(ids) >= self.N:
            return self.dijkstra(node_cost, sources)
        src_nodes = np.asarray(list(sources), np.int64)
        k = np.searchsorted(ids, src_nodes)
        inside = (k < len(ids)) & (ids[np.minimum(k, len(ids) - 1)] == src_nodes) if len(ids) else k < 0
        src = [int(x) for x in k[inside]]
        dist = np.full(self.N, np.inf)
        pred = np.full(self.N, -9999, np.int64)
        if not src:
            return dist, pred
        data = node_cost[ids][indices]
        G = sp.csr_matrix((data, indices, indptr), shape=(len(ids), len(ids)))
        d, p, _ = csgraph.dijkstra(
            G, directed=True, indices=np.asarray(src, dtype=np.int32), min_only=True, return_predecessors=True
        )
        dist[ids] = d
        ok = p >= 0
        pg = np.full(len(ids), -9999, np.int64)
        pg[ok] = ids[p[ok]]
        pred[ids] = pg
        return dist, pred

    def dijkstra(
        self, node_cost: np.ndarray, sources: ArrayLike, limit: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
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
