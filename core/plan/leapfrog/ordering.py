"""Camera orders: walking distances through doorways and open travelling-salesman paths."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..layout import LatticeMap


# ----------------------------------------------------------------------------- ordering
def _walking_distances(lmap: LatticeMap, anchors: list[tuple[int, int]]) -> np.ndarray:
    """(n, n) walking distances in metres between cells through open cell edges (inf: no way).

    The graph holds the usable cells only (u edges one length pitch long, v edges one width pitch),
    so its size is the floor's usable area, not its bounding box."""
    ni, nj = lmap.shape
    ok = lmap.cell_ok.copy()
    for a, b in anchors:
        ok[a, b] = True
    lin = np.flatnonzero(ok.ravel())
    index = np.full(ni * nj, -1, np.int64) if ni * nj <= 50_000_000 else None
    if index is not None:
        index[lin] = np.arange(len(lin))

    def compact(x):
        return index[x] if index is not None else np.searchsorted(lin, x)

    pl, pw = lmap.lattice.target.pitch_length_m, lmap.lattice.target.pitch_width_m
    idx = np.arange(ni * nj).reshape(ni, nj)
    src, dst, wt = [], [], []
    m = lmap.open_u[:-1, :] & ok[:-1, :] & ok[1:, :]
    src.append(idx[:-1, :][m])
    dst.append(idx[1:, :][m])
    wt.append(np.full(int(m.sum()), pl))
    m = lmap.open_v[:, :-1] & ok[:, :-1] & ok[:, 1:]
    src.append(idx[:, :-1][m])
    dst.append(idx[:, 1:][m])
    wt.append(np.full(int(m.sum()), pw))
    s, d, w = compact(np.concatenate(src)), compact(np.concatenate(dst)), np.concatenate(wt)
    n = len(lin)
    G = sp.csr_matrix((np.concatenate([w, w]), (np.concatenate([s, d]), np.concatenate([d, s]))), shape=(n, n))
    srcs = compact(np.array([a * nj + b for a, b in anchors], np.int64))
    dist = csgraph.dijkstra(G, directed=False, indices=srcs.astype(np.int32))
    return dist[:, srcs]


def _tsp_paths(D: np.ndarray, starts: int = 8) -> list[list[int]]:
    """Open paths visiting every node, shortest first: nearest neighbour from several starts, then 2-opt."""
    n = len(D)
    if n <= 2:
        return [list(range(n))]
    Df = np.where(np.isfinite(D), D, 1e6)
    found: dict[tuple[int, ...], float] = {}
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
