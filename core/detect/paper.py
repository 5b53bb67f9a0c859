"""Olsen & Hoover's grid finder (2001, Sec. 4), kept as the reference (``method="paper"``)."""

from __future__ import annotations

import cv2
import numpy as np

from .candidates import _derive_area_range, _equalised_u8
from .detection import GridDetection, GridFinderOptions, _result, canonical_grid_order

#: The paper's single threshold on the histogram-equalised image (its GUI let the user set it):
#: keep the brightest 10 % of the pixels.
_PAPER_THRESHOLD = 0.90


# ============================================================================================
# The paper's method (Olsen & Hoover 2001, Sec. 4)
# ============================================================================================
def _paper_find(gray: np.ndarray, rows: int, cols: int, options: GridFinderOptions, t0: float) -> GridDetection:
    """Olsen & Hoover 2001 Sec. 4.1-4.3, faithfully, with two documented departures.

    Preprocessing (Sec. 4.1): histogram equalisation, a single threshold on the equalised image
    (``options.threshold``, default 0.90: the brightest 10 % of the pixels; or Otsu's),
    8-connected components, the candidates are the regions within the size range, each taken
    as its centroid.

    Grid search (Sec. 4.2, pseudo code): for i (left to right), j (right to left), if the line
    i-j holds exactly cols - 2 points (the top line), for k (top to bottom), l (bottom to top),
    if k-l holds cols - 2 points (the bottom line), validate the columns joining the m-th points
    of both lines (rows - 2 points each) and the rows joining the m-th points of the left (i-k)
    and right (j-l) columns (cols - 2 points each); the first grid that validates is returned.
    Both assignments of rows/cols to the image's lines are tried when rows != cols.

    Line validation (Sec. 4.3, eqs. 1-3): point P lies on segment AB when its distance to the
    line AB is below T_close and it lies strictly between A and B. Departures: eq. (1) as
    printed divides by |BC| and eq. (2) as printed tests (A - B)/(C - B), which is > 1 between
    A and B and undefined for axis-parallel lines; we use the intended perpendicular distance
    |(B - A) x (C - A)| / |B - A| and the position t = (C - A).(B - A) / |B - A|^2 in (0, 1).
    The candidates are capped at max(``paper_max_candidates``, rows * cols + 10) (those closest
    to the median area) so that the O(n^5) search ends; line tests are tabulated once (same
    answers, less time).
    """
    pols = [options.polarity] if options.polarity != "auto" else ["light", "dark"]
    H, W = gray.shape
    amin, amax = _derive_area_range((H, W), rows, cols, 1.0, options)
    fails = []
    for pol in pols:
        x = gray if pol == "light" else 1.0 - gray
        eq = _equalised_u8(x)
        if options.threshold_method == "otsu":
            t_otsu, b = cv2.threshold(eq, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
            thr = t_otsu / 255.0
        else:
            thr = float(options.threshold) if options.threshold is not None else _PAPER_THRESHOLD
            b = (eq > thr * 255.0).astype(np.uint8)
        _, _, st, cen = cv2.connectedComponentsWithStats(b, connectivity=8)
        a = st[1:, 4].astype(float)
        keep = np.nonzero((a >= amin) & (a <= amax))[0]
        P, A = cen[1:][keep], a[keep]
        diag = dict(
            method="paper",
            polarity=pol,
            n_candidates=int(len(P)),
            thresholds=(float(thr),),
            dot_area_range_px=(float(amin), float(amax)),
        )
        if len(P) == 0:
            fails.append(
                (
                    0,
                    _result(
                        False,
                        rows,
                        cols,
                        None,
                        None,
                        f"no region of dot size: check polarity ({pol} dots looked for) or exposure",
                        t0,
                        **diag,
                    ),
                )
            )
            continue
        cap = max(int(options.paper_max_candidates), rows * cols + 10)
        if len(P) > cap:
            med = np.median(np.log(A))
            sel = np.argsort(np.abs(np.log(A) - med))[:cap]
            P, A = P[sel], A[sel]
        if len(P) < rows * cols:
            fails.append(
                (
                    len(P),
                    _result(
                        False,
                        rows,
                        cols,
                        None,
                        None,
                        f"found {len(P)} dot-size regions, fewer than the {rows * cols} dots of the grid "
                        "(paper method)",
                        t0,
                        **diag,
                    ),
                )
            )
            continue
        tol = options.paper_line_tolerance_frac * float(np.median(np.sqrt(A)))
        G = _paper_search(P, rows, cols, tol)
        if G is None:
            fails.append(
                (
                    len(P),
                    _result(
                        False,
                        rows,
                        cols,
                        None,
                        None,
                        f"no {rows}x{cols} grid validates among {len(P)} regions (paper method)",
                        t0,
                        **diag,
                    ),
                )
            )
            continue
        Gc = canonical_grid_order(G)
        if Gc.shape[:2] != (rows, cols):
            Gc = np.transpose(Gc, (1, 0, 2))
        return _result(
            True, rows, cols, Gc.reshape(-1, 2), np.ones(rows * cols), None, t0, n_dots_found=rows * cols, **diag
        )
    return max(fails, key=lambda f: f[0])[1]


def _paper_search(P: np.ndarray, rows: int, cols: int, tol: float):
    """The corner search of Sec. 4.2 over points P (n, 2). Returns a (rows', cols', 2) grid or None."""
    n = len(P)
    # between[i, j] = sorted indices strictly inside segment ij within tol (eq. 3)
    A = P[:, None, None, :]
    B = P[None, :, None, :]
    Cp = P[None, None, :, :]
    AB = B - A
    L2 = (AB**2).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((Cp - A) * AB).sum(-1) / L2
        dist = np.abs(AB[..., 0] * (Cp - A)[..., 1] - AB[..., 1] * (Cp - A)[..., 0]) / np.sqrt(L2)
    inside = (dist < tol) & (t > 0) & (t < 1)
    idx = np.arange(n)
    inside[idx, :, idx] = False
    inside[:, idx, idx] = False
    count = inside.sum(-1)
    order_left = np.argsort(P[:, 0])
    order_right = order_left[::-1]
    order_top = np.argsort(P[:, 1])
    order_bottom = order_top[::-1]

    def line_points(i, j):
        k = np.nonzero(inside[i, j])[0]
        return [i] + k[np.argsort(t[i, j, k])].tolist() + [j]

    shapes = [(rows, cols)] if rows == cols else [(rows, cols), (cols, rows)]
    for nr, nc in shapes:
        n_top = nc - 2
        n_side = nr - 2
        valid_top = count == n_top
        for i in order_left:
            for j in order_right:
                if i == j or not valid_top[i, j]:
                    continue
                top = line_points(i, j)
                top_set = set(top)
                for k in order_top:
                    if k in top_set:
                        continue
                    for l in order_bottom:
                        if l == k or l in top_set or not valid_top[k, l]:
                            continue
                        bottom = line_points(k, l)
                        if top_set.intersection(bottom):
                            continue
                        if not all(count[top[m], bottom[m]] == n_side for m in range(nc)):
                            continue
                        left = line_points(i, k)
                        right = line_points(j, l)
                        if not all(count[left[m], right[m]] == n_top for m in range(nr)):
                            continue
                        G = np.array([P[line_points(left[m], right[m])] for m in range(nr)])
                        return G
    return None
