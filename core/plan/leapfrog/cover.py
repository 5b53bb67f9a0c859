"""Which blocks to lay, in which order: a set cover of the cameras by blocks along a cheap tour.

The crew's work is the tiles laid (moves). Laying blocks ``B_1 ... B_m`` one after the other costs
about ``|B_1| + sum_k c(B_k, B_k+1)`` moves, where the transition cost ``c(A, B)`` is

- ``|B \\ A|`` when the blocks share tiles at the same anchors (they stay on the floor),
- ``|B| + gap(A, B)`` otherwise: ``gap`` bridge tiles (a chain of adjoining tiles from a tile of A to
  B; 0 when they touch), laid in a transit step and lifted before the photo where a camera would see
  them, or laid blank.

An intermediate block never helps (``B \\ A`` is inside ``(B \\ I) | (I \\ A)``), so a plan is a
sequence of serving blocks. :func:`choose_blocks` searches it with a beam search over partial
sequences: a state is the set of cameras served so far and the last block; it is extended by every
block serving a camera not yet served, ranked by moves so far plus ``lam`` per camera still to
serve; the cheapest complete sequences are returned for the planner to simulate exactly (walls,
doorways, blanks and the inventory are only estimated here). :func:`greedy_cover` is the simple
baseline of issue 15: 2 x 2-tile blocks chosen by greedy set cover, visited along a shortest tour.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .blocks import Block

if TYPE_CHECKING:
    from ...hints import Segment


def _tiles_between(gu: np.ndarray, gv: np.ndarray) -> np.ndarray:
    """Tiles a bridge needs across gaps of ``gu`` x ``gv`` empty cells between two tile groups.

    A full tile spans 2 cells each way and may be offset by one cell from the tile it adjoins, so
    each bridge tile advances 2 cells along one axis and up to 1 along the other.
    """
    both = (gu > 0) & (gv > 0)
    one = np.ceil(gu / 2.0) + np.ceil(gv / 2.0)
    diag = np.maximum(np.maximum(np.ceil(gu / 2.0), np.ceil(gv / 2.0)), np.ceil((gu + gv + 1) / 3.0))
    return np.where(both, diag, one)


def _box_gaps(lo_u, hi_u, lo_v, hi_v, p_lo_u, p_hi_u, p_lo_v, p_hi_v):
    """Empty cells between boxes [lo, hi) (arrays, broadcast) along u and v, and whether they overlap."""
    gu = np.maximum(0, np.maximum(lo_u - p_hi_u, p_lo_u - hi_u))
    gv = np.maximum(0, np.maximum(lo_v - p_hi_v, p_lo_v - hi_v))
    ov_u = (lo_u < p_hi_u) & (p_lo_u < hi_u)
    ov_v = (lo_v < p_hi_v) & (p_lo_v < hi_v)
    return gu, gv, ov_u, ov_v


class BlockCosts:
    """Vectorised transition-cost estimates between blocks (see the module docstring).

    A floor state is the last block laid and the bridge that led to it (a segment in cell units,
    or None): the bridge tiles stay on the floor after the photo, and the next block may start from
    them. With up to ``cache_blocks`` blocks, the estimates from each state to every block are kept
    (the beam searches of several widths and ``lam`` values meet the same states again and again).
    """

    def __init__(
        self,
        blocks: list[Block],
        pitch_m: tuple[float, float] = (0.51, 0.382),
        max_bridge: int = 8,
        cache_blocks: int = 2000,
    ):
        self.blocks = blocks
        n = len(blocks)
        self.lo_u = np.array([b.a for b in blocks], np.int64)
        self.lo_v = np.array([b.b for b in blocks], np.int64)
        self.hi_u = self.lo_u + np.array([2 * b.kw for b in blocks], np.int64)
        self.hi_v = self.lo_v + np.array([2 * b.kh for b in blocks], np.int64)
        self.n = np.array([b.n_tiles for b in blocks], float)
        self.pitch_m = pitch_m
        self.max_bridge = max_bridge
        self.centre = (
            np.column_stack([(self.lo_u + self.hi_u) / 2.0, (self.lo_v + self.hi_v) / 2.0]) if n else np.zeros((0, 2))
        )
        self.centre_m = self.centre * np.asarray(pitch_m)
        self.by_tile: dict[tuple[int, int], list[int]] = {}
        for k, b in enumerate(blocks):
            for t in b.tiles:
                self.by_tile.setdefault(t, []).append(k)
        self.by_tile_arr = {t: np.array(v, np.int64) for t, v in self.by_tile.items()}
        self._cache: dict | None = {} if n <= cache_blocks else None
        self._all = np.arange(n)

    def shared(self, k: int) -> np.ndarray:
        """(n,) number of tiles every block shares (same anchor) with block ``k``."""
        out = np.zeros(len(self.blocks))
        for t in self.blocks[k].tiles:
            np.add.at(out, self.by_tile_arr[t], 1.0)
        return out

    def from_block(self, k: int, idx: np.ndarray | None = None) -> np.ndarray:
        """Estimated moves from block ``k`` alone on the floor to each block of ``idx`` (default all)."""
        return self.from_state(k, None, idx)[0]

    def _seg_points(self, seg) -> np.ndarray:
        p0, p1 = np.asarray(seg[0], float), np.asarray(seg[1], float)
        n = max(2, int(np.ceil(np.abs(p1 - p0).max() / 2.0)) + 1)
        t = np.linspace(0.0, 1.0, n)
        return np.rint(p0[None] + t[:, None] * (p1 - p0)[None]).astype(np.int64)

    def from_state(self, k: int, seg: Segment | None, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Estimated moves from the state (block ``k``, bridge ``seg``) to each block of ``idx``, and
        the cell (u, v) of the state each bridge would start from ((len(idx), 2))."""
        if self._cache is not None:
            key = (k, seg)
            hit = self._cache.get(key)
            if hit is None:
                hit = self._cache[key] = self._from_state(k, seg, self._all)
            return (hit[0], hit[1]) if idx is None else (hit[0][idx], hit[1][idx])
        return self._from_state(k, seg, np.arange(len(self.blocks)) if idx is None else idx)

    def _from_state(self, k: int, seg: Segment | None, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sh = self.shared(k)[idx]
        gu, gv, ov_u, ov_v = _box_gaps(
            self.lo_u[idx], self.hi_u[idx], self.lo_v[idx], self.hi_v[idx],
            self.lo_u[k], self.hi_u[k], self.lo_v[k], self.hi_v[k],
        )  # fmt: skip
        gap = _tiles_between(gu, gv)
        gap = np.where((gu == 0) & (gv == 0) & ~ov_u & ~ov_v, 1.0, gap)  # corners touch only
        n = self.n[idx]
        cost = np.where(ov_u & ov_v, n + 0.5, n + gap)
        cost = np.where(sh > 0, n - sh, cost)
        # the bridge starts from the block's cell nearest to the target block
        cu = np.clip(self.centre[idx, 0], self.lo_u[k], self.hi_u[k] - 1)
        cv = np.clip(self.centre[idx, 1], self.lo_v[k], self.hi_v[k] - 1)
        src = np.column_stack([cu, cv])
        if seg is not None:
            pts = self._seg_points(seg)  # (P, 2) cells of bridge tiles (2 x 2 cells each)
            gu, gv, ov_u, ov_v = _box_gaps(
                self.lo_u[idx, None], self.hi_u[idx, None], self.lo_v[idx, None], self.hi_v[idx, None],
                pts[None, :, 0], pts[None, :, 0] + 2, pts[None, :, 1], pts[None, :, 1] + 2,
            )  # fmt: skip
            g2 = np.where(ov_u & ov_v, 0.5, _tiles_between(gu, gv))
            j = np.argmin(g2, axis=1)
            via = n + g2[np.arange(len(idx)), j]
            better = via < cost
            cost = np.where(better, via, cost)
            src = np.where(better[:, None], pts[j].astype(float), src)
        return cost, src

    def next_segment(self, src: np.ndarray, j: int) -> Segment | None:
        """The bridge (segment in cells) from ``src`` to block ``j``, cut to the tiles the inventory
        leaves next to the block."""
        s0, s1 = float(src[0]), float(src[1])
        t0 = min(max(s0, float(self.lo_u[j])), float(self.hi_u[j] - 1))
        t1 = min(max(s1, float(self.lo_v[j])), float(self.hi_v[j] - 1))
        d0, d1 = s0 - t0, s1 - t1
        L = max(abs(d0), abs(d1))
        if L <= 1.0:
            return None
        keep = min(L, 2.0 * max(self.max_bridge - float(self.n[j]), 0.0))
        if keep <= 0:
            return None
        return ((t0 + d0 / L, t1 + d1 / L), (t0 + d0 * keep / L, t1 + d1 * keep / L))

    def walk_m(self, k: int, idx: np.ndarray) -> np.ndarray:
        """(len(idx),) metres between the centre of block ``k`` and those of ``idx``."""
        if self._cache is not None:
            hit = self._cache.get(("walk", k))
            if hit is None:
                hit = self._cache[("walk", k)] = np.linalg.norm(self.centre_m - self.centre_m[k], axis=1)
            return hit[idx]
        return np.linalg.norm(self.centre_m[idx] - self.centre_m[k], axis=1)


def _served_matrix(blocks: list[Block], names: list[str]) -> np.ndarray:
    col = {n: j for j, n in enumerate(names)}
    S = np.zeros((len(blocks), len(names)), bool)
    for k, b in enumerate(blocks):
        for n in b.grids:
            if n in col:
                S[k, col[n]] = True
    return S


def choose_blocks(
    blocks: list[Block],
    names: list[str],
    *,
    beam_width: int = 32,
    lams: tuple[float, ...] = (1.5, 3.0),
    n_best: int = 3,
    carry_weight: float = 0.02,
    costs: BlockCosts | None = None,
    near_cameras: int = 40,
) -> list[list[int]]:
    """The cheapest block sequences serving every camera of ``names`` that some block serves.

    Args:
        blocks: candidate blocks (:func:`core.plan.leapfrog.blocks.block_candidates`).
        names: cameras to serve.
        beam_width: partial sequences kept per depth.
        lams: estimated moves per camera still to serve (one beam search each).
        n_best: sequences returned.
        carry_weight: moves per metre between block centres (a tie-break towards short walks).
        near_cameras: with more cameras than this, a partial sequence is extended only by the blocks
            of the ``near_cameras`` cameras still to serve nearest to its last block.

    Returns:
        Up to ``n_best`` sequences of block indices, cheapest first by the estimate.
    """
    if not blocks or not names:
        return []
    costs = costs or BlockCosts(blocks)
    S = _served_matrix(blocks, names)
    servable = S.any(axis=0)
    qual = np.array([sum(g[4] for g in b.grids.values()) for b in blocks])
    results: dict[tuple[int, ...], float] = {}
    n_all = int(servable.sum())
    # on big sites only the blocks of the cameras nearest to the last block are candidates
    near = near_cameras if len(names) > near_cameras else 0
    if near:
        Sc = S.tocsc() if hasattr(S, "tocsc") else S
        cam_blocks = [np.flatnonzero(Sc[:, j]) for j in range(len(names))]
        cam_centre = np.array(
            [costs.centre[cb].mean(axis=0) if len(cb) else (np.inf, np.inf) for cb in cam_blocks], float
        )
    for lam in lams:
        # state: (cost, covered bool array, last block, sequence)
        cov0 = S.sum(axis=1)
        f0 = costs.n + lam * (n_all - cov0) - 1e-3 * qual
        start = np.argsort(f0, kind="stable")[: beam_width * 2]
        beam: list[tuple[float, Any, int, tuple[int, ...], Any]] = []  # (cost, coverage, last, sequence, segment)
        seen_keys = set()
        for k in start:
            key = (S[k].tobytes(), int(k))
            if key in seen_keys:
                continue
            seen_keys.add(key)
            beam.append((float(costs.n[k]), S[k].copy(), int(k), (int(k),), None))
            if len(beam) >= beam_width:
                break
        for _depth in range(n_all + 1):
            # every state's best extensions, concatenated state by state (the order a stable sort of
            # one list of them would see); only those that enter the next beam become tuples
            ext_f, ext_state, ext_k, ext_step, ext_src = [], [], [], [], []
            for si, (cost, cov, last, seq, seg) in enumerate(beam):
                if (cov | ~servable).all():
                    results[seq] = min(results.get(seq, np.inf), cost)
                    continue
                todo = ~cov & servable
                if near:
                    tj = np.flatnonzero(todo)
                    dj = np.abs(cam_centre[tj] - costs.centre[last]).max(axis=1)
                    tj = tj[np.argsort(dj, kind="stable")[:near]]
                    idx = np.unique(np.concatenate([cam_blocks[j] for j in tj]))
                    newc_i = S[idx][:, todo].sum(axis=1)
                    idx = idx[newc_i > 0]
                    newc = np.zeros(len(blocks), np.int64)
                    newc[idx] = newc_i[newc_i > 0]
                else:
                    newc = S[:, todo].sum(axis=1)
                    idx = np.flatnonzero(newc > 0)
                if not len(idx):
                    continue
                step, src = costs.from_state(last, seg, idx)
                step = step + carry_weight * costs.walk_m(last, idx)
                left = int(todo.sum())
                f = cost + step + lam * (left - newc[idx]) - 1e-3 * qual[idx]
                order = np.argsort(f, kind="stable")[:beam_width]
                ext_f.append(f[order])
                ext_state.append(np.full(len(order), si))
                ext_k.append(idx[order])
                ext_step.append(step[order])
                ext_src.append(src[order])
            if not ext_f:
                break
            all_f = np.concatenate(ext_f)
            all_state, all_k = np.concatenate(ext_state), np.concatenate(ext_k)
            all_step, all_src = np.concatenate(ext_step), np.concatenate(ext_src)
            nxt_beam = []
            keys = set()
            for o in np.argsort(all_f, kind="stable"):
                cost, cov, _last, seq, _seg = beam[int(all_state[o])]
                k = int(all_k[o])
                cov = cov | S[k]
                key = (cov.tobytes(), k)
                if key in keys:
                    continue
                keys.add(key)
                step_k = float(all_step[o])
                seg = costs.next_segment(all_src[o], k) if step_k > costs.n[k] else None
                nxt_beam.append((cost + step_k, cov, k, seq + (k,), seg))
                if len(nxt_beam) >= beam_width:
                    break
            beam = nxt_beam
        for cost, cov, _last, seq, _seg in beam:
            if (cov | ~servable).all():
                results[seq] = min(results.get(seq, np.inf), cost)
    ranked = sorted(results.items(), key=lambda kv: (kv[1], len(kv[0])))
    return [list(seq) for seq, _ in ranked[:n_best]]


def greedy_cover(blocks: list[Block], names: list[str], walk_m: np.ndarray | None = None) -> list[int]:
    """Issue 15's simple baseline: greedy set cover by 2 x 2-tile blocks seen whole, on a shortest tour.

    Among the 2 x 2-tile blocks, the one that the most cameras still unserved see whole (all 16 dots
    full) is laid, until no block serves another camera; the blocks are then ordered along an open
    tour of their centres (nearest neighbour and 2-opt). Cameras no such block serves are left out
    (the planner photographs them one at a time).

    Args:
        blocks: candidate blocks.
        names: cameras.
        walk_m: optional (n, n) distances between the chosen blocks' centres... computed from the
            blocks' centres when None.

    Returns:
        Block indices in tour order.
    """
    from .ordering import _tsp_paths

    col = {n: j for j, n in enumerate(names)}
    whole = np.zeros((len(blocks), len(names)), bool)
    for k, b in enumerate(blocks):
        if b.n_tiles != 4:
            continue
        for n, g in b.grids.items():
            if n in col and g[2] == 4 and g[3] == 4:
                whole[k, col[n]] = True
    left = np.ones(len(names), bool)
    chosen = []
    while True:
        gain = whole[:, left].sum(axis=1)
        k = int(np.argmax(gain)) if len(gain) else 0
        if not len(gain) or gain[k] == 0:
            break
        chosen.append(k)
        left &= ~whole[k]
    if len(chosen) <= 2:
        return chosen
    costs = BlockCosts([blocks[k] for k in chosen])
    D = np.linalg.norm(costs.centre_m[:, None] - costs.centre_m[None], axis=2) if walk_m is None else walk_m
    return [chosen[k] for k in _tsp_paths(D)[0]]
