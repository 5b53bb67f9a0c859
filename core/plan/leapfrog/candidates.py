"""Grid candidates: rectangles of full dots a camera can be shown, with the dotted tiles that lay them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..layout import LatticeMap
from .options import PlanOptions
from .visibility import CameraView

if TYPE_CHECKING:
    from .graph import TileGraph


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
    if not view.full_w.any():
        return []
    ii, jj = np.nonzero(view.full_w)
    ii, jj = ii + view.a0, jj + view.b0
    lo_a, hi_a = max(ii.min() - 1, 0), min(ii.max() + 3, lmap.shape[0])
    lo_b, hi_b = max(jj.min() - 1, 0), min(jj.max() + 3, lmap.shape[1])
    F, S, uv = view.box(lo_a, hi_a, lo_b, hi_b)
    T = lmap.tile_ok["full"][lo_a:hi_a, lo_b:hi_b]
    na, nb = F.shape
    PF, PS = _prefix(F), _prefix(S)
    uv = uv.astype(float)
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


def _grid_quality(view: CameraView, grid) -> float:
    a0, b0, w, h = grid
    q = view.uv_at(np.array([a0, a0 + w - 1, a0 + w - 1, a0]), np.array([b0, b0, b0 + h - 1, b0 + h - 1])).astype(float)
    area = 0.5 * abs(float(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1])))
    W, H = view.camera.image_size_wh
    return area / (W * H)
