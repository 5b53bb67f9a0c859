"""Shared tile blocks: rectangular tilings of dotted tiles and every camera each one shows a grid.

A *block* is ``kw x kh`` full dotted tiles side by side and end to end, anchored at a cell (its
lowest tile), so it carries the ``2 kw x 2 kh`` lattice dots of its cells. Laid alone, it serves
every camera for which it is a valid photo (the rule of :meth:`_Planner.photo_grid`): no dot of the
block is *seen* but not *full* by the camera, and the full ones fill a rectangle of at least
``min_rows x min_cols`` dots whose image spread is at least ``min_quality_ratio`` of the camera's
best grid. Different cameras may see different sub-rectangles of one block: a block straddling
two views can serve both.

:func:`block_candidates` enumerates every block shape the dotted inventory allows at every anchor
near each camera's view, vectorised per camera with prefix sums over its window of the lattice map
(the cost grows with what the cameras see, not with the floor). The set cover and the order of the
blocks are chosen in :mod:`core.plan.leapfrog.cover`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..layout import LatticeMap
from .graph import TileGraph
from .options import PlanOptions
from .visibility import CameraView


@dataclass(frozen=True, eq=False)
class Block:
    """``kw x kh`` dotted tiles anchored at local cell (a, b), and the grid each camera it serves sees.

    Attributes:
        a, b: local cell of the lowest tile's anchor.
        kw, kh: tiles along u and along v.
        tiles: local anchors of its tiles, (a + 2 p, b + 2 q), q outer, p inner.
        grids: camera name -> (a0, b0, cols, rows, quality) of the grid it shows that camera.
    """

    a: int
    b: int
    kw: int
    kh: int
    tiles: tuple[tuple[int, int], ...]
    grids: dict

    @property
    def n_tiles(self) -> int:
        return self.kw * self.kh

    @property
    def cells(self) -> frozenset:
        return frozenset((self.a + x, self.b + y) for x in range(2 * self.kw) for y in range(2 * self.kh))


def block_shapes(max_tiles: int, max_side: int = 4) -> list[tuple[int, int]]:
    """(kw, kh) tilings of at least 2 x 2 tiles and at most ``max_tiles`` tiles, smallest first."""
    out = [(w, h) for w in range(2, max_side + 1) for h in range(2, max_side + 1) if w * h <= max_tiles]
    return sorted(out, key=lambda s: (s[0] * s[1], s))


def _block_fits(tile_ok: np.ndarray, kw: int, kh: int) -> np.ndarray:
    """(ni, nj) bool: every tile of a kw x kh block anchored at the cell fits the floor."""
    ni, nj = tile_ok.shape
    out = np.zeros((ni, nj), bool)
    na, nb = ni - 2 * kw + 2, nj - 2 * kh + 2
    if na <= 0 or nb <= 0:
        return out
    m = np.ones((na, nb), bool)
    for p in range(kw):
        for q in range(kh):
            m &= tile_ok[2 * p : 2 * p + na, 2 * q : 2 * q + nb]
    out[:na, :nb] = m
    return out


def _prefix(mask: np.ndarray) -> np.ndarray:
    P = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), np.int32)
    P[1:, 1:] = np.cumsum(np.cumsum(mask.astype(np.int32), axis=0), axis=1)
    return P


def _rect(P: np.ndarray, a, b, w: int, h: int) -> np.ndarray:
    return P[a + w, b + h] - P[a, b + h] - P[a + w, b] + P[a, b]


def block_candidates(
    views: dict[str, CameraView],
    lmap: LatticeMap,
    graph: TileGraph,
    max_tiles: int,
    min_quality: dict[str, float],
    options: PlanOptions = PlanOptions(),
) -> list[Block]:
    """Every block (shape within ``max_tiles`` dotted tiles) that serves at least one camera.

    Args:
        views: camera name -> its view of the map.
        lmap: the lattice map (local indices).
        graph: the tile graph (which full tiles exist and adjoin).
        max_tiles: dotted tiles available.
        min_quality: camera -> smallest image spread accepted (fraction of the image area).
        options: grid size limits.

    Returns:
        Blocks in a deterministic order (shape, then anchor), each with the grids of the cameras
        it serves; blocks whose tiles do not form one adjoining group are left out.
    """
    ni, nj = lmap.shape
    tile_ok = graph.tile_ok("full")
    shapes = block_shapes(max_tiles)
    fits = {s: _block_fits(tile_ok, *s) for s in shapes}
    found: dict[tuple[int, int, int, int], dict] = {}
    max_w = 2 * max((s[0] for s in shapes), default=2)
    max_h = 2 * max((s[1] for s in shapes), default=2)
    for name, v in views.items():
        if name not in min_quality or not v.full_w.any():
            continue
        si, sj = np.nonzero(v.seen_w)
        si, sj = si + v.a0, sj + v.b0
        # window: every block touching a seen cell; prefix sums over it (padded by one block size)
        lo_a, hi_a = max(int(si.min()) - max_w + 1, 0), min(int(si.max()) + max_w, ni)
        lo_b, hi_b = max(int(sj.min()) - max_h + 1, 0), min(int(sj.max()) + max_h, nj)
        F, S, uv = v.box(lo_a, hi_a, lo_b, hi_b)
        PF, PB = _prefix(F), _prefix(S & ~F)
        # per-column and per-row running counts of full dots
        CF = np.zeros((F.shape[0], F.shape[1] + 1), np.int32)
        CF[:, 1:] = np.cumsum(F, axis=1)
        RF = np.zeros((F.shape[0] + 1, F.shape[1]), np.int32)
        RF[1:, :] = np.cumsum(F, axis=0)
        uv = uv.astype(float)
        W, H = v.camera.image_size_wh
        thr = min_quality[name]
        na_w, nb_w = F.shape
        for kw, kh in shapes:
            bw, bh = 2 * kw, 2 * kh
            if na_w < bw or nb_w < bh:
                continue
            A, B = np.meshgrid(np.arange(na_w - bw + 1), np.arange(nb_w - bh + 1), indexing="ij")
            A, B = A.ravel(), B.ravel()
            ok = fits[(kw, kh)][A + lo_a, B + lo_b]
            nF = _rect(PF, A, B, bw, bh)
            ok &= (nF >= options.min_rows * options.min_cols) & (_rect(PB, A, B, bw, bh) == 0)
            if not ok.any():
                continue
            A, B, nF = A[ok], B[ok], nF[ok]
            # bounding box of the full dots inside the block
            first_u = np.full(len(A), -1)
            last_u = np.full(len(A), -1)
            for du in range(bw):
                has = (CF[A + du, B + bh] - CF[A + du, B]) > 0
                first_u = np.where((first_u < 0) & has, du, first_u)
                last_u = np.where(has, du, last_u)
            first_v = np.full(len(A), -1)
            last_v = np.full(len(A), -1)
            for dv in range(bh):
                has = (RF[A + bw, B + dv] - RF[A, B + dv]) > 0
                first_v = np.where((first_v < 0) & has, dv, first_v)
                last_v = np.where(has, dv, last_v)
            cols = last_u - first_u + 1
            rows = last_v - first_v + 1
            ok = (cols * rows == nF) & (cols >= options.min_cols) & (rows >= options.min_rows)
            if not ok.any():
                continue
            A, B, first_u, first_v, cols, rows = A[ok], B[ok], first_u[ok], first_v[ok], cols[ok], rows[ok]
            a0, b0 = A + first_u, B + first_v
            a1, b1 = a0 + cols - 1, b0 + rows - 1
            quad = np.stack([uv[a0, b0], uv[a1, b0], uv[a1, b1], uv[a0, b1]], axis=1)
            area = 0.5 * np.abs(
                np.sum(
                    quad[:, :, 0] * np.roll(quad[:, :, 1], -1, axis=1)
                    - np.roll(quad[:, :, 0], -1, axis=1) * quad[:, :, 1],
                    axis=1,
                )
            )
            qual = area / (W * H)
            keep = np.flatnonzero(qual >= thr)
            for k in keep:
                key = (kw, kh, int(A[k]) + lo_a, int(B[k]) + lo_b)
                found.setdefault(key, {})[name] = (
                    int(a0[k]) + lo_a,
                    int(b0[k]) + lo_b,
                    int(cols[k]),
                    int(rows[k]),
                    float(qual[k]),
                )
    out = []
    for (kw, kh, a, b), grids in sorted(found.items()):
        tiles = tuple((a + 2 * p, b + 2 * q) for q in range(kh) for p in range(kw))
        if not graph.cluster_connected(tiles):
            continue
        out.append(Block(a, b, kw, kh, tiles, dict(sorted(grids.items()))))
    return out
