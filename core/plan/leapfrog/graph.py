"""The tile graph: every tile anchor that fits the floor and which anchors adjoin; shortest paths on it."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..layout import SHAPE_NAMES, SHAPES, LatticeMap, _adjacency_offsets
from .options import _BIG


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
