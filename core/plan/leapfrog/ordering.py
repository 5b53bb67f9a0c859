"""Camera orders: walking distances through doorways and open travelling-salesman paths."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..layout import LatticeMap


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
