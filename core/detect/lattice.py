"""Grid finder, steps 2-3: the lattice search, the decision and lattice completion.

Seeds and homography growth over the candidates (:class:`_LatticeSearch`), the canonical basis
of a lattice, the decision (found / ambiguous / partial, :func:`_lattice_decision`) and the
completion of a partial lattice by reading the photo at its missing positions
(:func:`_complete_partial`). See :mod:`core.detect.grid_finder`, steps 2 and 3.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import cv2
import numpy as np
from scipy.spatial import cKDTree

from .candidates import _Candidates, _Gray
from .numerics import _apply, _fit_homographies, _median, _norm
from .refine import _rectified_extents
from .verify import _strong_extra_masks

#: A candidate must lie within this fraction of a cell (along each lattice axis) of its
#: predicted position.
_GROW_TOLERANCE = 0.25


#: Lattice completion (:func:`_complete_partial`): a partial lattice holding at least this
#: fraction of the grid's dots is completed by reading the photo at its missing positions.
_COMPLETE_MIN_FRAC = 0.5


# ============================================================================================
# Lattice search (production)
# ============================================================================================


def _primitive_dirs(n: int = 3) -> np.ndarray:
    out = []
    for a in range(0, n + 1):
        for b in range(-n, n + 1):
            if (a == 0 and b <= 0) or np.gcd(a, b) != 1:
                continue
            out.append((a, b))
    return np.array(out)


_DIRS = _primitive_dirs()


@dataclass
class _Lattice:
    idx: np.ndarray  # (M,) candidate indices
    rc: np.ndarray  # (M, 2) canonical integer (r, c), min 0
    shape: tuple  # (h, w) of the bounding box in (r, c)
    ratio: float  # median dot area / cell area


class _LatticeSearch:
    """Seeds and homography growth over one set of candidates (working-scale px)."""

    def __init__(self, cands: _Candidates, ratio_range: tuple[float, float], image_shape):
        self.P = cands.xy
        self.A = cands.area
        self.Z = cands.z
        self.n = len(self.P)
        self.ratio_range = ratio_range
        self.h, self.w = image_shape
        self.tree: Any = cKDTree(self.P) if self.n else None  # None only without dots (never queried then)

    def seeds(self, check_cells: bool = True) -> np.ndarray:
        """Parallelogram seeds (S, 4) of candidate indices (i, j1, j2, q), best first.

        With ``check_cells=False`` the test for a dot inside the cell (:meth:`true_cells`)
        is left to the caller, who applies it to the seeds it actually uses."""
        n = self.n
        if n < 4:
            return np.zeros((0, 4), np.int64)
        k = min(n, 9)
        dist, nb = self.tree.query(self.P, k=k)
        nb, dist = nb[:, 1:], dist[:, 1:]
        P, A = self.P, self.A
        side = np.sqrt(A)
        ratio_nb = A[nb] / A[:, None]
        good_nb = (ratio_nb < 2.5) & (ratio_nb > 0.4) & (dist > 1.0 * np.sqrt(np.minimum(A[nb], A[:, None])))
        pairs = np.array(list(combinations(range(k - 1), 2)))
        if len(pairs) == 0:
            return np.zeros((0, 4), np.int64)
        J1, J2 = nb[:, pairs[:, 0]], nb[:, pairs[:, 1]]
        ok = good_nb[:, pairs[:, 0]] & good_nb[:, pairs[:, 1]]
        va = P[J1] - P[:, None, :]
        vb = P[J2] - P[:, None, :]
        la, lb = _norm(va, axis=2), _norm(vb, axis=2)
        cross = va[..., 0] * vb[..., 1] - va[..., 1] * vb[..., 0]
        ok &= np.abs(cross) >= 0.3 * la * lb
        ok &= np.maximum(la, lb) <= 4.0 * np.minimum(la, lb)
        ok &= np.maximum(la, lb) <= 10.0 * side[:, None]
        ii, pp = np.nonzero(ok)
        if len(ii) == 0:
            return np.zeros((0, 4), np.int64)
        j1, j2 = J1[ii, pp], J2[ii, pp]
        q_pred = P[j1] + P[j2] - P[ii]
        dq, q = self.tree.query(q_pred)
        lmin = np.minimum(la[ii, pp], lb[ii, pp])
        closure = dq / lmin
        areas = np.stack([A[ii], A[j1], A[j2], A[q]], axis=1)
        spread = areas.max(axis=1) / areas.min(axis=1)
        ratio = areas.mean(axis=1) / np.abs(cross[ii, pp])
        ok2 = (
            (closure <= 0.2)
            & (q != ii)
            & (q != j1)
            & (q != j2)
            & (spread <= 3.0)
            & (ratio >= self.ratio_range[0])
            & (ratio <= self.ratio_range[1])
        )
        sel = np.nonzero(ok2)[0]
        if len(sel) == 0:
            return np.zeros((0, 4), np.int64)
        # prefer well-closed cells of similar, high-contrast regions (the real dots over floor blobs)
        zmin = np.minimum(np.minimum(self.Z[ii[sel]], self.Z[j1[sel]]), np.minimum(self.Z[j2[sel]], self.Z[q[sel]]))
        score = closure[sel] + 0.1 * np.log(spread[sel]) - 0.1 * np.log(np.maximum(zmin, 1.0))
        order = sel[np.argsort(score)]
        out = np.column_stack([ii[order], j1[order], j2[order], q[order]])
        return out[self.true_cells(out)] if check_cells else out

    def true_cells(self, seeds: np.ndarray) -> np.ndarray:
        """(S,) bool: the seed's cell holds no other dot. A candidate of similar area at its
        centre or at an edge's midpoint means the seed spans two cells (a sublattice of index
        2, e.g. a diagonal basis)."""
        if len(seeds) == 0:
            return np.zeros(0, bool)
        P, A = self.P, self.A
        pi, p1, p2, pq = P[seeds[:, 0]], P[seeds[:, 1]], P[seeds[:, 2]], P[seeds[:, 3]]
        lmin = np.minimum(_norm(p1 - pi, axis=1), _norm(p2 - pi, axis=1))
        probes = np.stack([(pi + pq) / 2, (pi + p1) / 2, (pi + p2) / 2, (p1 + pq) / 2, (p2 + pq) / 2], axis=1)
        dpr, ipr = self.tree.query(probes.reshape(-1, 2))
        dpr, ipr = dpr.reshape(-1, 5), ipr.reshape(-1, 5)
        amean = A[seeds].mean(axis=1)
        similar = (A[ipr] > 0.4 * amean[:, None]) & (A[ipr] < 2.5 * amean[:, None])
        return ~((dpr < 0.15 * lmin[:, None]) & similar).any(axis=1)

    def grow(self, seed, used: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
        """Grow a lattice from a seed (i, j1, j2, q) at lattice (0,0), (1,0), (0,1), (1,1).

        Each round predicts every free 8-neighbour of the lattice with a homography fitted to
        the accepted dots near it (Gaussian weights, sigma 1.5 lattice units, cut at 3.5) and
        accepts the unused candidate nearest in lattice units (through the local Jacobian)
        within ``_GROW_TOLERANCE`` of a cell along both axes whose area matches the local cell
        area times the lattice's dot/cell ratio. A position
        that failed is retried only once more of its neighbours are known.

        Returns:
            (candidate indices (M,), integer lattice coords (M, 2)) in the seed's basis.
        """
        P, A = self.P, self.A
        # dense bookkeeping on a window of the lattice around the seed (SP x SP positions, one
        # cell of padding on each side), stored with row stride ``stride`` >= 2 SP - 1 so that
        # the flat index of a position is its key and key differences are unique (the weight
        # table); ``dead``: the support a free position had when it last failed (occupied
        # positions, the padding and the columns beyond SP: never a front)
        half = int(np.sqrt(max_points)) + 6
        SP = 2 * half + 3
        wtab, stride, coords = _grow_tables(SP)
        occ = np.zeros((SP, stride), np.uint8)
        dead = np.full((SP, stride), _NEVER, np.int16)
        dead[1:-1, 1 : SP - 1] = 0
        occ_f, dead_f = occ.reshape(-1), dead.reshape(-1)
        cap = max_points + SP * SP
        latf = np.empty((cap, 2))  # accepted lattice positions (x, y) ...
        img = np.empty((cap, 2))  # ... their candidates' px ...
        idx = np.empty(cap, np.int64)  # ... and indices
        lkey = np.empty(cap, np.int64)  # ... and keys
        m = 4
        seed_keys = (np.array([0, 1, 0, 1]) + half + 1) * stride + np.array([0, 0, 1, 1]) + half + 1
        latf[:4] = coords[seed_keys]
        idx[:4] = seed
        img[:4] = P[idx[:4]]
        occ_f[seed_keys] = 1
        dead_f[seed_keys] = _NEVER
        lkey[:4] = seed_keys
        free = ~used  # neither in an earlier lattice nor taken
        free[idx[:4]] = False
        ratio_sum, ratio_n = 0.0, 0
        rho = None
        kq = min(3, self.n)
        lim_x, lim_y = self.w - 0.5, self.h - 0.5
        n_free = int(np.count_nonzero(free))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # NaN / inf handled below
            for _ in range(4 * max_points):
                if n_free == 0:
                    break  # every candidate is taken: no position can be accepted
                # support: occupied 8-neighbours of every free position (a 3 x 3 box sum)
                sup = cv2.boxFilter(occ, cv2.CV_16S, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT).reshape(
                    -1
                )
                fk = np.flatnonzero(sup > dead_f)
                nf = len(fk)
                if nf == 0:
                    break
                F = coords[fk]
                # Gaussian weights in lattice distance (sigma 1.5, cut at 3.5), from the table
                W = wtab[fk[:, None] - lkey[None, :m]]
                H = _fit_homographies(latf[:m], img[:m], W)
                # the front position and one step along each lattice axis: H (x, y, 1) and its
                # columns added
                q = np.einsum("fij,fj->fi", H[:, :, :2], F)
                q += H[:, :, 2]
                q3 = np.empty((nf, 3, 3))
                q3[:, 0] = q
                q3[:, 1] = q + H[:, :, 0]
                q3[:, 2] = q + H[:, :, 1]
                pr = q3[:, :, :2] / q3[:, :, 2:3]
                pr = np.where(np.isfinite(pr), pr, 1e12)
                pred = pr[:, 0]
                e12 = pr[:, 1:] - pred[:, None, :]  # (nf, 2 axes, 2)
                e1, e2 = e12[:, 0], e12[:, 1]
                det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
                cell = np.abs(det)
                inside = (
                    (np.abs(pr).max(axis=(1, 2)) < 1e11)
                    & (pred[:, 0] > -0.5)
                    & (pred[:, 1] > -0.5)
                    & (pred[:, 0] < lim_x)
                    & (pred[:, 1] < lim_y)
                )
                # nearest candidates (3) measured in lattice units through the local Jacobian
                # [e1 e2]: the tolerance is a fraction of a cell along each lattice axis (positions
                # outside the image are queried too, then ruled out)
                _, nn = self.tree.query(pred, k=kq)
                nn = nn.reshape(nf, kq)
                inv_det = np.where(cell > 1e-12, 1.0 / np.where(cell > 1e-12, det, 1.0), np.nan)[:, None]
                r = P[nn] - pred[:, None, :]  # (nf, k, 2)
                # J^-1 r, by components
                l0 = (e2[:, 1:2] * r[..., 0] - e2[:, 0:1] * r[..., 1]) * inv_det
                l1 = (e1[:, 0:1] * r[..., 1] - e1[:, 1:2] * r[..., 0]) * inv_det
                cheb = np.maximum(np.abs(l0), np.abs(l1))
                cheb[~(cheb < np.inf)] = np.inf  # NaN: never accepted
                best = np.argmin(cheb, axis=1)
                ar = np.arange(nf)
                dq = np.where(inside, cheb[ar, best], np.inf)
                ci = nn[ar, best]
                if rho is None:
                    ok_cell = cell[inside] if inside.any() else np.ones(1)
                    rho = float(_median(A[idx[:m]]) / max(_median(ok_cell), 1e-9))
                arel = A[ci] / (rho * cell)
                ok = (dq <= _GROW_TOLERANCE) & (arel > 0.45) & (arel < 2.2) & free[ci]
                acc = np.flatnonzero(ok)
                if len(acc) > 1:
                    # one candidate claimed by two positions: keep the closer (in lattice units)
                    acc = acc[np.argsort(dq[acc], kind="stable")]
                    srt = np.argsort(ci[acc], kind="stable")
                    cs = ci[acc][srt]
                    dup = cs[1:] == cs[:-1]
                    if dup.any():
                        first = np.ones(len(acc), bool)
                        first[1:] = ~dup
                        acc = acc[np.sort(srt[first])]
                dead_f[fk] = sup[fk]  # failed now: retried on more support
                k = len(acc)
                if k == 0:
                    break
                ka = fk[acc]
                occ_f[ka] = 1
                dead_f[ka] = _NEVER
                Fa = F[acc]
                latf[m : m + k] = Fa
                ca = ci[acc]
                idx[m : m + k] = ca
                img[m : m + k] = P[ca]
                lkey[m : m + k] = ka
                m += k
                free[ca] = False
                n_free -= k
                ratio_sum += float((A[ca] / cell[acc]).sum())
                ratio_n += k
                rho = 0.5 * (rho + ratio_sum / ratio_n) if ratio_n < 8 else ratio_sum / ratio_n
                if m >= max_points or np.abs(Fa).max() >= half - 1:
                    break
        return idx[:m].copy(), latf[:m].astype(np.int64)


_NEVER = np.int16(32767)  # a "support when last failed" no position reaches (occupied, padding)


@functools.lru_cache(maxsize=64)
def _grow_tables(SP: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Tables of :meth:`_LatticeSearch.grow` for a window of SP x SP positions stored with row
    stride ``2 SP + 1`` (key = a * stride + b for window position (a, b)): the Gaussian lattice
    weights (sigma 1.5, cut at 3.5 lattice units) by key difference, table[key_front -
    key_lattice] (a negative difference indexes from the end), and the lattice coordinates
    (x, y) = (a, b) - (SP // 2) of every key (the window is centred on the seed's origin)."""
    stride = 2 * SP + 1
    da, db = np.meshgrid(np.arange(-SP, SP + 1), np.arange(-SP, SP + 1), indexing="ij")
    d2 = da.astype(float) ** 2 + db.astype(float) ** 2
    w = np.exp(-d2 * (1.0 / (2 * 1.5**2))) * (d2 <= 3.5**2)
    table = np.zeros(2 * (SP * stride + SP) + 1)
    table[(da * stride + db).ravel()] = w.ravel()  # negative differences: from the end
    table.setflags(write=False)
    a, b = np.divmod(np.arange(SP * stride), stride)
    coords = np.column_stack([a, b]).astype(float) - float(SP // 2)
    coords.setflags(write=False)
    return table, stride, coords


def _canonical_rc(lat: np.ndarray) -> np.ndarray:
    """Re-index integer lattice coords (M, 2) in the primitive basis crossing the fewest lines.

    For a complete R x C grid, lines parallel to a true grid axis number R (or C), lines along
    any other primitive direction number more; so the two directions with the fewest lines
    (and determinant +-1 between them) are the grid axes, whatever basis the seed had.
    Returns (M, 2) integer (r, c) with minimum 0.
    """
    # lines along direction d: the distinct values of d0 y - d1 x (sorted columns, one per d)
    vals = np.sort(lat[:, 1:2] * _DIRS[None, :, 0] - lat[:, 0:1] * _DIRS[None, :, 1], axis=0)
    counts = 1 + np.count_nonzero(np.diff(vals, axis=0), axis=0)
    order = np.argsort(counts, kind="stable")
    v1 = _DIRS[order[0]]
    v2 = None
    for j in order[1:]:
        d = _DIRS[j]
        if abs(v1[0] * d[1] - v1[1] * d[0]) == 1:
            v2 = d
            break
    if v2 is None:  # cannot happen for primitive directions; keep the input basis
        v1, v2 = np.array([1, 0]), np.array([0, 1])
    B = np.array([[v1[0], v2[0]], [v1[1], v2[1]]], dtype=float)  # columns v1, v2
    k = np.rint(lat @ np.linalg.inv(B).T).astype(np.int64)  # lat = B @ k
    # k[:, 0] steps along v1 (columns of the grid), k[:, 1] along v2 (rows)
    rc = np.column_stack([k[:, 1], k[:, 0]])
    return rc - rc.min(axis=0)


def _seed_score(c: _Candidates, ratio_range) -> int:
    return len(_LatticeSearch(c, ratio_range, c.shape).seeds()) if len(c) >= 4 else 0


def _lattice_decision(cands: _Candidates, rows: int, cols: int, ratio_range, work: np.ndarray) -> dict:
    """Search lattices among the candidates and decide: found / ambiguous / partial / none."""
    pol = cands.polarity
    n_want = rows * cols
    if len(cands) == 0:
        return {
            "status": "none",
            "n": 0,
            "reason": f"no region of dot size: check polarity ({pol} dots looked for) or exposure",
        }
    search = _LatticeSearch(cands, ratio_range, work.shape)
    pending = search.seeds(check_cells=False)  # best first; the cell test on use, in chunks
    used = np.zeros(len(cands), bool)
    lattices: list[_Lattice] = []
    max_points = 4 * n_want + 16
    seeds = pending[:0]
    while len(lattices) < 12:
        if not len(seeds):
            if not len(pending):
                break
            seeds, pending = pending[:32], pending[32:]
            seeds = seeds[search.true_cells(seeds)]
            continue
        seed = seeds[0]
        seeds = seeds[1:]
        idx, lat = search.grow(tuple(int(x) for x in seed), used, max_points)
        if len(idx) < 4:
            continue
        used[idx] = True
        seeds = seeds[~used[seeds].any(axis=1)]
        pending = pending[~used[pending].any(axis=1)]
        rc = _canonical_rc(lat)
        lattices.append(
            _Lattice(
                idx=idx, rc=rc, shape=tuple(int(x) for x in rc.max(axis=0) + 1), ratio=float(_median(cands.area[idx]))
            )
        )
        if len(idx) >= n_want and np.count_nonzero(~used) < n_want and _full_windows(lattices[-1], rows, cols):
            # a lattice holds the grid and the unused candidates are too few for another one:
            # further lattices cannot change the decision (it only looks at full windows)
            break
    if not lattices:
        return {
            "status": "none",
            "n": 0,
            "reason": f"found {len(cands)} {pol} dot-like regions but no grid structure among them: check "
            "rows/cols, the polarity and that the tiles are in view",
        }
    full = []  # (lattice, r0, c0, transposed)
    for L in lattices:
        full += [(L,) + w for w in _full_windows(L, rows, cols)]
    n_lattices = len({id(f[0]) for f in full})
    if n_lattices > 1:
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles (found {n_lattices} "
            "separate grids)",
        }
    # a window is clean when no dot of its lattice outside it looks like a grid dot (all windows
    # tested in one pass: their image reads share one call)
    inwins = [
        (L.rc[:, 0] >= r0) & (L.rc[:, 0] < r0 + wr) & (L.rc[:, 1] >= c0) & (L.rc[:, 1] < c0 + wc)
        for L, r0, c0, wr, wc, _tr in full
    ]
    masks = _strong_extra_masks(cands, [(f[0], inwin) for f, inwin in zip(full, inwins)])
    clean = [not m.any() for m in masks]
    if len(full) >= 1 and sum(clean) != 1:
        L = full[0][0]
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles (the photo shows "
            f"{len(L.idx)} dots of one lattice, {len(L.idx) - n_want} more than the grid)",
        }
    if full:
        full = [f for f, ok in zip(full, clean) if ok]
    if len(full) == 1:
        L, r0, c0, wr, wc, tr = full[0]
        inwin = (L.rc[:, 0] >= r0) & (L.rc[:, 0] < r0 + wr) & (L.rc[:, 1] >= c0) & (L.rc[:, 1] < c0 + wc)
        G = np.zeros((wr, wc, 2))
        sel = L.idx[inwin]
        rc = L.rc[inwin] - [r0, c0]
        G[rc[:, 0], rc[:, 1]] = cands.xy[sel]
        if tr:
            G = np.transpose(G, (1, 0, 2))
        # (dots beyond its edges that are not lattice members: _finish reads them after refinement)
        return {"status": "found", "n": n_want, "grid": G, "reason": None}
    # no full window: the best partial lattice, preferring those that fit in the grid's size
    # (a chain of floor blobs may be longer than a half-hidden grid) and then the larger

    def fits_in(L):
        h, w = L.shape
        return (h <= rows and w <= cols) or (h <= cols and w <= rows)

    L = max(lattices, key=lambda L: (fits_in(L), len(L.idx), float(_median(cands.z[L.idx]))))
    n = len(L.idx)
    h, w = L.shape
    fits = fits_in(L)
    partial = cands.xy[L.idx]
    if fits:
        shape = work.shape

        def reason() -> str:
            # worded only when the search fails (the count of dots outside the photo costs a
            # fit and a scan of the placements; a completed lattice never needs it)
            missing = n_want - n
            outside = _count_outside(L, cands, rows, cols, shape)
            if outside >= missing and missing > 0:
                why = f"{missing} outside the photo"
            elif outside > 0:
                why = f"{outside} outside the photo, {missing - outside} hidden, too faint or blurred"
            else:
                why = f"{missing} hidden, too faint or blurred"
            if n == h * w and (h, w) not in ((rows, cols), (cols, rows)):
                return (
                    f"found {n} of {n_want} dots: a complete {h}x{w} grid ({why}?); check rows/cols "
                    "or make the whole grid visible"
                )
            return f"found {n} of {n_want} dots ({why}); make the whole grid visible or check rows/cols"

        return {
            "status": "partial",
            "n": n,
            "reason": reason,
            "partial": partial,
            "lattice_xy": partial.copy(),
            "lattice_area": cands.area[L.idx].copy(),
            "fits": True,
            "lattice_rc": L.rc.copy(),
            "other_sizes": tuple(len(L2.idx) for L2 in lattices if L2 is not L),
        }
    return {
        "status": "partial",
        "n": n,
        "partial": partial,
        "lattice_xy": partial.copy(),
        "lattice_area": cands.area[L.idx].copy(),
        "reason": f"found a {h}x{w} lattice of {n} dots that does not contain a complete {rows}x{cols} grid: "
        "check rows/cols, or cover the extra tiles",
    }


def _full_windows(L: _Lattice, rows: int, cols: int) -> list:
    """The fully populated rows x cols (or cols x rows) windows of a lattice: (r0, c0, wr, wc,
    transposed) each."""
    occ = np.zeros(L.shape, bool)
    occ[L.rc[:, 0], L.rc[:, 1]] = True
    out = []
    for wr, wc, tr in ((rows, cols, False), (cols, rows, True)) if rows != cols else ((rows, cols, False),):
        if occ.shape[0] < wr or occ.shape[1] < wc:
            continue
        S = np.pad(occ.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
        cnt = S[wr:, wc:] - S[:-wr, wc:] - S[wr:, :-wc] + S[:-wr, :-wc]
        out += [(int(r0), int(c0), wr, wc, tr) for r0, c0 in zip(*np.nonzero(cnt == wr * wc))]
    return out


def _count_outside(L: _Lattice, cands: _Candidates, rows: int, cols: int, shape) -> int:
    """How many of the missing dots of the smallest rows x cols completion fall outside the image."""
    n = len(L.idx)
    if n < 4:
        return 0
    lat = L.rc[:, ::-1].astype(float)  # (c, r)
    pts = cands.xy[L.idx]
    Hg = _fit_homographies(lat, pts, np.ones((1, n)))[0]
    h, w = L.shape
    best = 0
    for wr, wc in ((rows, cols), (cols, rows)):
        if h > wr or w > wc:
            continue
        # slide the window over all placements covering the lattice; count predicted outside
        for r0 in range(h - wr, 1):
            for c0 in range(w - wc, 1):
                rr, cc = np.meshgrid(np.arange(r0, r0 + wr), np.arange(c0, c0 + wc), indexing="ij")
                allrc = np.column_stack([rr.ravel(), cc.ravel()])
                have = {tuple(x) for x in L.rc.tolist()}
                miss = np.array([x for x in allrc.tolist() if tuple(x) not in have], float)
                if len(miss) == 0:
                    continue
                p = _apply(np.repeat(Hg[None], len(miss), 0), miss[:, ::-1])
                out = (
                    ~np.all(np.isfinite(p), axis=1)
                    | (p[:, 0] < 0)
                    | (p[:, 1] < 0)
                    | (p[:, 0] > shape[1] - 1)
                    | (p[:, 1] > shape[0] - 1)
                )
                best = max(best, int(out.sum()))
    return best


def _missing_reads(
    gray: _Gray, cands: _Candidates, outcome: dict, rows: int, cols: int, sx: float, sy: float
) -> dict | None:
    """The reads of :func:`_complete_partial` (its steps up to the decision): every placement of a
    rows x cols (or cols x rows) window covering the partial lattice, and at each distinct
    missing position the prediction and the test "a dot is there".

    Returns:
        None (nothing to read), else a dict: ``placements`` [(wr, wc, transposed, r0, c0,
        missing (K, 2) rc)], ``inv`` (the distinct position of each placement's missing entry),
        ``qlat`` (M, 2) lattice (c, r) of the distinct missing positions, ``Hw`` / ``Hf`` (N+M, 3, 3)
        lattice -> working / full-resolution px (the lattice dots first), ``inside`` (N+M,) the
        cell lies in the photo, ``miss_dot`` (M,) the position holds a dot, ``miss_off`` (M, 2) its
        offset (lattice units), ``g_ext`` (2,) the lattice dots' median half-extents (lattice units;
        None when no missing position lies in the photo: nothing was read).
    """
    rc, xy = outcome.get("lattice_rc"), outcome.get("lattice_xy")
    n_want = rows * cols
    if rc is None or xy is None or len(rc) < max(6, _COMPLETE_MIN_FRAC * n_want) or len(rc) >= n_want:
        return None
    h, w = (int(x) for x in rc.max(axis=0) + 1)
    have = np.zeros((h, w), bool)
    have[rc[:, 0], rc[:, 1]] = True
    placements = []  # (wr, wc, transposed, r0, c0, missing (K, 2) rc)
    for wr, wc, tr in ((rows, cols, False), (cols, rows, True)) if rows != cols else ((rows, cols, False),):
        if h > wr or w > wc:
            continue
        for r0 in range(h - wr, 1):
            for c0 in range(w - wc, 1):
                rr, cc = np.meshgrid(np.arange(r0, r0 + wr), np.arange(c0, c0 + wc), indexing="ij")
                rr, cc = rr.ravel(), cc.ravel()
                inl = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                known = np.zeros(len(rr), bool)
                known[inl] = have[rr[inl], cc[inl]]
                placements.append((wr, wc, tr, r0, c0, np.column_stack([rr[~known], cc[~known]])))
    if not placements:
        return None
    # the distinct missing positions (sorted by r, then c: np.unique over rows, on integer keys)
    miss_all = np.concatenate([p[5] for p in placements]).astype(np.int64)
    if len(miss_all) == 0:
        return None  # (cannot happen: the lattice holds fewer dots than the grid)
    lo = miss_all.min(axis=0)
    span = int(miss_all[:, 1].max() - lo[1]) + 1
    keys, inv = np.unique((miss_all[:, 0] - lo[0]) * span + (miss_all[:, 1] - lo[1]), return_inverse=True)
    allmiss = np.column_stack([keys // span + lo[0], keys % span + lo[1]])
    inv = np.asarray(inv).ravel()
    if len(allmiss) > 4 * n_want:
        return None
    lat = rc[:, ::-1].astype(float)  # (c, r)
    qlat = allmiss[:, ::-1].astype(float)
    allat = np.concatenate([lat, qlat])
    d2 = ((allat[:, None, :] - lat[None, :, :]) ** 2).sum(axis=2)
    Wt = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (2 * 1.5**2))
    Hw = _fit_homographies(lat, np.asarray(xy, float), Wt)  # lattice -> working px
    S = np.array([[sx, 0.0, 0.5 * (sx - 1.0)], [0.0, sy, 0.5 * (sy - 1.0)], [0.0, 0.0, 1.0]])
    Hf = S[None] @ Hw  # lattice -> full-resolution px
    Himg, Wimg = gray.shape
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        corners = _apply(Hf, allat[:, None, :] + 0.5 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)[None])
    fin = np.all(np.isfinite(corners), axis=(1, 2))
    if not fin[: len(lat)].all():
        return None
    cf = np.where(np.isfinite(corners), corners, -1.0)
    inside = (
        fin
        & (cf[..., 0].min(axis=1) >= 0)
        & (cf[..., 1].min(axis=1) >= 0)
        & (cf[..., 0].max(axis=1) <= Wimg - 1)
        & (cf[..., 1].max(axis=1) <= Himg - 1)
    )
    result = {"placements": placements, "inv": inv, "qlat": qlat, "n_lat": len(lat), "Hw": Hw, "Hf": Hf}
    result["inside"] = inside
    if not inside[len(lat) :].any():
        # nothing to read: no missing position lies in the photo (none holds a dot)
        return result | {"miss_dot": np.zeros(len(qlat), bool), "miss_off": np.zeros((len(qlat), 2)), "g_ext": None}
    use = cf[inside]
    x0, y0 = (int(max(0, np.floor(use[..., k].min()) - 2)) for k in (0, 1))
    x1 = int(min(Wimg, np.ceil(use[..., 0].max()) + 3))
    y1 = int(min(Himg, np.ceil(use[..., 1].max()) + 3))
    T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    sel = np.nonzero(inside)[0]
    ext, off, _, con, _ = _rectified_extents(
        gray.crop(x0, y0, x1, y1), T[None] @ Hf[sel], allat[sel], cands.polarity, cands.sigma * 0.5 * (sx + sy)
    )
    nref = int(np.count_nonzero(sel < len(lat)))
    if nref < 4:
        return None
    if not np.all(np.isfinite(ext[:nref])) or not np.all(np.isfinite(con[:nref])):
        return None  # a lattice dot without a measurable extent: not a grid to complete
    g_ext, g_con = _median(ext[:nref], axis=0), _median(con[:nref])  # finite (tested above)
    if not (g_con > 0):
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        dot = (
            (con >= 0.5 * g_con)
            & np.all((ext >= 0.75 * g_ext) & (ext <= 1.33 * g_ext), axis=1)
            & np.all(np.abs(off) <= 0.12, axis=1)
        )
    is_dot = np.zeros(len(allat), bool)
    is_dot[sel] = dot
    offs = np.zeros((len(allat), 2))
    offs[sel] = np.where(np.isfinite(off), off, 0.0)
    return result | {"miss_dot": is_dot[len(lat) :], "miss_off": offs[len(lat) :], "g_ext": g_ext}


def _complete_partial(
    gray: _Gray, cands: _Candidates, outcome: dict, rows: int, cols: int, sx: float, sy: float
) -> dict | None:
    """Complete a partial lattice by reading the photo where its missing dots should be.

    Faint far dots next to a bright floor may pass no threshold level. For every placement of a
    rows x cols (or cols x rows) window covering the partial lattice, the missing positions are
    predicted by the homography of the nearby lattice dots (Gaussian weights, sigma 1.5
    lattice units, as in growth) and read at full resolution in their rectified frame
    (:func:`_rectified_extents`, the test of :func:`_grid_continues`): a position holds a dot
    when its contrast is >= 50 % of the lattice dots' median, its half-extents within x0.75 ..
    x1.33 of theirs and its centroid within 0.12 of a cell of the prediction (not the marginal
    kurtosis: the board's corner lets floor light into the windows of corner dots). Only a
    placement whose missing positions all hold dots (and lie in the photo) completes the grid;
    two such placements are ambiguous. The completed grid then goes through the same
    refinement and verification as any other (:func:`_finish`), so a wrong completion is
    refused there, never returned.

    Returns:
        None (no completion), {"status": "found", "grid": (R, C, 2) working px, ...} or
        {"status": "ambiguous", ...}.
    """
    reads = _missing_reads(gray, cands, outcome, rows, cols, sx, sy)
    if reads is None:
        return None
    rc, xy = outcome["lattice_rc"], outcome["lattice_xy"]
    n_want = rows * cols
    placements, inv, qlat, Hw = reads["placements"], reads["inv"], reads["qlat"], reads["Hw"]
    miss_dot, miss_off, n_lat = reads["miss_dot"], reads["miss_off"], reads["n_lat"]
    done, start = [], 0
    for pl in placements:
        ids = inv[start : start + len(pl[5])]
        start += len(pl[5])
        if len(ids) and miss_dot[ids].all():
            done.append((pl, ids))
    if not done:
        return None
    if len(done) > 1:
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles ({len(done)} placements "
            "of the grid complete the lattice found)",
        }
    (wr, wc, tr, r0, c0, miss), ids = done[0]
    G = np.zeros((wr, wc, 2))
    G[rc[:, 0] - r0, rc[:, 1] - c0] = xy
    q = qlat[ids] + miss_off[ids]
    G[miss[:, 0] - r0, miss[:, 1] - c0] = _apply(Hw[n_lat + ids], q)
    if tr:
        G = np.transpose(G, (1, 0, 2))
    return {"status": "found", "n": n_want, "grid": G, "reason": None}


def _holed_grid(
    gray: _Gray,
    cands: _Candidates,
    outcome: dict,
    rows: int,
    cols: int,
    sx: float,
    sy: float,
    max_missing: int,
    dot_half_lattice: float,
) -> dict | None:
    """A partial lattice taken as the grid with at most ``max_missing`` dots missing, or None.

    Tried only after every threshold level and the completion (:func:`_complete_partial`) found no
    whole grid. The lattice's occupied extent must be exactly rows x cols (or cols x rows): which
    window is the grid is established by dots, not guessed, and no lattice member lies outside it
    (so the window is clean in the sense of :func:`core.detect.verify._strong_extra_masks`
    without a read). No other lattice of the candidates may hold as many dots (a second grid).
    Every row and column keeps two dots at least (a missing corner is bounded by its row and its
    column). Each empty position is read as the completion reads it (:func:`_missing_reads`):
    one that holds a dot is taken (the completion's rule), one whose predicted centre lies
    outside the photo or within one dot size of its border is missing as cut, one inside the photo
    that does not read as a dot is missing as hidden (an occluder, a shadow); a position inside
    whose cell was not read (it crosses the border farther than a dot size) refuses the lattice.
    The grid then goes through the same refinement, verification and ordering as any other
    (:func:`core.detect.production._finish`, which skips the missing dots).

    Args:
        gray, cands, outcome, rows, cols, sx, sy: as :func:`_complete_partial`.
        max_missing: the most dots the grid may lack (>= 1).
        dot_half_lattice: the target dot's larger half-extent, lattice units.

    Returns:
        None, or {"status": "found", "grid": (R, C, 2) working px (a missing dot at its
        prediction), "missing": (R, C) bool, "cut": (R, C) bool (missing as outside the photo)}.
    """
    rc, xy = outcome.get("lattice_rc"), outcome.get("lattice_xy")
    n_want = rows * cols
    if rc is None or xy is None or not outcome.get("fits", False):
        return None
    n_missing = n_want - len(rc)
    if not (1 <= n_missing <= max_missing):
        return None
    h, w = (int(x) for x in rc.max(axis=0) + 1)
    if (h, w) not in ((rows, cols), (cols, rows)):
        return None
    if any(n >= n_want - max_missing for n in outcome.get("other_sizes", ())):
        return None
    have = np.zeros((h, w), bool)
    have[rc[:, 0], rc[:, 1]] = True
    if have.sum(axis=0).min() < 2 or have.sum(axis=1).min() < 2:
        return None
    reads = _missing_reads(gray, cands, outcome, rows, cols, sx, sy)
    if reads is None:
        return None
    tr = (h, w) != (rows, cols)
    ids = None
    start = 0
    for pl in reads["placements"]:
        n_pl = len(pl[5])
        if (pl[0], pl[1], pl[3], pl[4]) == (h, w, 0, 0):
            ids, miss = reads["inv"][start : start + n_pl], pl[5]
        start += n_pl
    if ids is None or len(ids) != n_missing:
        return None
    n_lat, qlat, Hw, Hf = reads["n_lat"], reads["qlat"], reads["Hw"], reads["Hf"]
    q = qlat[ids]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        pf = _apply(Hf[n_lat + ids], q)  # full-resolution centres
        step = np.minimum(
            _norm(_apply(Hf[n_lat + ids], q + [1.0, 0.0]) - pf, axis=1),
            _norm(_apply(Hf[n_lat + ids], q + [0.0, 1.0]) - pf, axis=1),
        )
    if not np.all(np.isfinite(pf)) or not np.all(np.isfinite(step)):
        return None
    Himg, Wimg = gray.shape
    border = np.minimum.reduce([pf[:, 0] + 0.5, pf[:, 1] + 0.5, Wimg - 0.5 - pf[:, 0], Himg - 0.5 - pf[:, 1]])
    cut = border < 2.0 * dot_half_lattice * step
    dot = reads["miss_dot"][ids]
    read = reads["inside"][n_lat + ids]
    if np.any(~cut & ~read & ~dot):
        return None  # a position in the photo that could not be read: no evidence either way
    missing_k = ~dot
    if not missing_k.any():
        return None  # every position holds a dot: the completion's case (it found them)
    G = np.zeros((h, w, 2))
    G[rc[:, 0], rc[:, 1]] = xy
    off = np.where(dot[:, None], reads["miss_off"][ids], 0.0)
    G[miss[:, 0], miss[:, 1]] = _apply(Hw[n_lat + ids], q + off)
    M = np.zeros((h, w), bool)
    K = np.zeros((h, w), bool)
    M[miss[:, 0], miss[:, 1]] = missing_k
    K[miss[:, 0], miss[:, 1]] = missing_k & cut
    if tr:
        G, M, K = np.transpose(G, (1, 0, 2)), M.T, K.T
    return {"status": "found", "n": n_want, "grid": G, "missing": M, "cut": K, "reason": None}
