"""Grid finder, step 4: sub-pixel refinement in each dot's rectified frame.

See :mod:`core.detect.grid_finder`, step 4. Also the rectified-frame measurement of regions at
lattice positions (:func:`_rectified_extents`) that verification and completion use.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from .numerics import (
    _EYE3_EPS9,
    _apply,
    _grid_lattice,
    _local_homographies,
    _median,
    _noise_sigma,
    _norm,
    _ones32,
    _scratch,
    _true_run,
)

if TYPE_CHECKING:
    from .verify import _Lens

#: Refinement: half-size of the first centroid window and its background ring, lattice units.
#: The board ends 0.5 lattice units from an edge dot's centre and the paper's dots reach
#: 0.283 along the short pitch: window, ring and a margin before the board's edge share the rest.
_REFINE_WINDOW = 0.36
_REFINE_RING = (0.36, 0.43)
#: Later windows: the measured half-extent plus this margin (blur), ring as wide again.
_REFINE_MARGIN = 0.07
_REFINE_ITERATIONS = 3
#: Iterations on the coarse pyramid level before the one on the fine level (see
#: :func:`_refine_pyramid`).
_REFINE_COARSE_ITERATIONS = 1
#: The centres have settled when no dot moved by more than this on the last iteration (px at
#: full resolution); up to ``_REFINE_EXTRA_ITERATIONS`` more fine iterations run until they do,
#: and a grid that still moves is refused. The error shrinks by a factor <= 0.5 per iteration,
#: so a settled dot is within about one last step (< 2 px: never a wrong grid) of its fixed
#: point. Settled grids move <= 0.2 px on sharp dots and up to ~1 px on blurred ones (the
#: centroid and edge estimates alternate); an unsettled one 5-15 px.
_REFINE_SETTLE_PX = 1.5
_REFINE_EXTRA_ITERATIONS = 3
#: A refinement started from refined centres (``_refine_pyramid(again=...)``: through the photo's
#: lens) iterates again while a dot still moves by more than this, px (an iteration leaves ~1/6
#: of the error: 0.2 px moved, ~0.03 px left).
_REFINE_AGAIN_SETTLE_PX = 0.2
#: Refinement runs its first iterations on the pyramid level where dots are at most this
#: side (px), and its last on the finest level where they are at most the second value and
#: the dots' windows hold at most ``_REFINE_PIXEL_BUDGET`` pixels.
_REFINE_SIDE_PX = (16.0, 64.0)
#: Samples per axis of a dot's window, at most (a dot of 40 px and more is sampled at < 1 / px:
#: its centroid and edges lose nothing measurable, the time per iteration halves).
_REFINE_MAX_SAMPLES = 400
_REFINE_PIXEL_BUDGET = 400_000


#: rows (0, e1, e2) selecting no column and the first two columns of H (as rows of H^T)
_STEP_SEL = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _profile_edges(profiles) -> list:
    """Edges of 1-D dot profiles, for several sets of profiles in one pass.

    Each set is (p (D, n), t (n,)): profiles sampled at offsets t (increasing, around 0). The
    level is 0 on the board and the plateau P is the median of p within 0.1 of the centre;
    the 50 % crossings nearest the centre on both sides give the edges (linear interpolation).
    Returns, per set, (centre (D,), half-width (D,), edge width (D,): the mean 25 %-75 %
    distance, 1.349 sigma for a Gaussian blur), NaN where not found.
    """
    levels = np.array([0.25, 0.5, 0.75])
    qs, ts, Ps = [], [], []
    for p, t in profiles:
        i0 = int(np.argmin(np.abs(t)))
        core = np.abs(t - t[i0]) <= 0.1
        P = _median(p[:, core], axis=1)
        qs += [p[:, i0:], p[:, i0::-1]]  # centre outwards, both sides
        ts += [t[i0:], t[i0::-1]]
        Ps += [P, P]
    nb, D, M = len(qs), qs[0].shape[0], max(len(t) for t in ts)
    Q = np.full((nb, D, M), np.inf)  # padding: never below a level
    T = np.zeros((nb, M))
    for j, (q, t) in enumerate(zip(qs, ts)):
        Q[j, :, : len(t)] = q
        T[j, : len(t)] = t
    P = np.stack(Ps)  # (nb, D)
    lv = levels[None, None, :] * P[:, :, None]  # (nb, D, 3)
    below = Q[:, :, None, :] < lv[..., None]  # (nb, D, 3, M)
    has = below.any(axis=3) & ~below[..., 0]
    k = np.where(has, np.argmax(below, axis=3), 1)  # (nb, D, 3)
    q1 = np.take_along_axis(Q, k - 1, axis=2)
    q2 = np.take_along_axis(Q, k, axis=2)
    blk = np.arange(nb)[:, None, None]
    t1, t2 = T[blk, k - 1], T[blk, k]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = t1 + (q1 - lv) / (q1 - q2) * (t2 - t1)
    x = np.where(has & (P[:, :, None] > 0) & (q1 > q2), x, np.nan)
    out = []
    for j in range(0, nb, 2):
        r, l = x[j], x[j + 1]
        width = 0.5 * ((r[:, 0] - r[:, 2]) + (l[:, 2] - l[:, 0]))
        out.append((0.5 * (r[:, 1] + l[:, 1]), 0.5 * (r[:, 1] - l[:, 1]), width))
    return out


def _ring_plane(
    I: np.ndarray, ox: np.ndarray, oy: np.ndarray, polarity: str, sigma: float, rounds: int = 2
) -> np.ndarray:
    """Plane b = p0 + p1 ox + p2 oy per dot through the BOARD samples of a ring I (D, n).

    The ring is contaminated by the dot's own blurred light (on the dot's side of the board
    level: brighter for light dots), and beyond an edge dot or along a tile seam by the floor
    (either side). The fit starts from the median, then keeps, round after round, the samples
    within 2.5 robust sigmas on the dot's side and 3.5 on the other (sigma: the smaller of the
    median absolute deviation and the 16th percentile's distance, at least the image noise)
    and fits them by least squares.
    Returns (D, 3) coefficients.
    """
    I = np.ascontiguousarray(I, dtype=np.float32)
    D, n = I.shape
    light = polarity == "light"
    X = np.empty((3, n), np.float32)  # (3, n): 1, ox, oy
    X[0] = 1.0
    X[1] = ox
    X[2] = oy
    XX = (X[:, None, :] * X[None, :, :]).reshape(9, n)  # products for A
    # the order statistics come from an even subsample of the ring (>= 160 samples: the
    # scale estimate's own error is then < 8 %, far below what moves the 2.5 / 3.5 sigma
    # cuts); the least-squares fit uses every sample
    stride = max(1, n // 160)
    m_s = len(range(0, n, stride))
    k16, k50 = int(0.16 * (m_s - 1)), int(0.5 * (m_s - 1))
    coef = np.zeros((D, 3), np.float32)
    # order statistics by sorting rows: np.partition with several kth (and, in numpy 1.26, any
    # kth) is several times slower than a sort on rows of a few hundred samples
    coef[:, 0] = np.sort(I[:, ::stride], axis=1)[:, k50]
    lo_s = np.float32(2.5)
    nhi_s = np.float32(-3.5)
    c_mad = np.float32(1.4826)
    sig = np.float32(sigma)
    AB = np.empty((D, 12))  # the normal equations (float64): A (9), b (3)
    for _ in range(rounds):
        r = coef @ X
        if light:
            np.subtract(I, r, out=r)  # I - b
        else:
            np.subtract(r, I, out=r)  # b - I: > 0 on the dot's side
        rs = r[:, ::stride]
        part = np.sort(rs, axis=1)
        mad = np.sort(np.abs(rs - part[:, k50 : k50 + 1]), axis=1)[:, k50]
        sc = np.maximum(np.minimum(c_mad * mad, -part[:, k16]), sig)[:, None]
        w = r <= lo_s * sc
        w &= r >= nhi_s * sc
        w = w.astype(np.float32)
        AB[:, :9] = w @ XX.T
        AB[:, 9:] = (w * I) @ X.T
        A = AB[:, :9].reshape(D, 3, 3) + _EYE3_EPS9
        coef = np.linalg.solve(A, AB[:, 9:, None])[..., 0].astype(np.float32)
    coef = coef.astype(np.float64)
    return coef


@functools.lru_cache(maxsize=256)
def _light_design(R: int, C: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The design of :func:`_light_slopes` for an R x C grid (read-only): the columns (D, 3 or
    6) 1, c, r (and c^2, c r, r^2 for a quadratic), the ridge (k, k), the lattice (D, 2) and
    whether the fit is quadratic (>= 3 rows and columns and >= 12 dots)."""
    lat = _grid_lattice(R, C)
    D = len(lat)
    c, r = lat[:, 0], lat[:, 1]
    quad = D >= 12 and c.max() - c.min() >= 2 and r.max() - r.min() >= 2
    A = np.empty((D, 6 if quad else 3))
    A[:, 0] = 1.0
    A[:, 1] = c
    A[:, 2] = r
    if quad:
        A[:, 3] = c * c
        A[:, 4] = c * r
        A[:, 5] = r * r
    eps = 1e-9 * np.eye(A.shape[1])
    for a in (A, eps):
        a.setflags(write=False)
    return A, eps, lat, quad


def _light_slopes(board: np.ndarray, R: int, C: int, floor: float) -> np.ndarray:
    """The light's relative slope (D, 2) per lattice unit along (c, r) at each dot: the gradient
    of a smooth fit to the log of the board level at the dots' centres (``board`` (D,), row-major
    over the R x C grid's lattice positions (c, r)): a quadratic when the grid has >= 3 rows
    and columns and >= 12 dots, else a plane; robust (two rounds of Tukey weights at 4.7
    robust sigmas after least squares), so that a few rings lit by the floor beyond the board
    do not tilt it. The light varies slowly (vignetting, a lamp); a single ring's slope is
    noisy and pulled by what lies beyond the board."""
    D = len(board)
    if D < 4:
        return np.zeros((D, 2))
    y = np.log(np.maximum(board, floor))
    A, eps, lat, quad = _light_design(R, C)
    c, r = lat[:, 0], lat[:, 1]
    k = A.shape[1]
    w = None
    for it in range(3):
        Aw = A if w is None else A * w[:, None]
        beta = np.linalg.solve(Aw.T @ A + eps, Aw.T @ y)
        if it == 2:
            break
        res = y - A @ beta
        s = 1.4826 * float(_median(np.abs(res - _median(res)))) + 1e-6
        u = res * (1.0 / (4.685 * s))
        w = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        if np.count_nonzero(w) < k + 1:
            break
    g = np.empty((D, 2))
    g[:, 0] = beta[1]
    g[:, 1] = beta[2]
    if quad:
        g[:, 0] += 2.0 * beta[3] * c + beta[4] * r
        g[:, 1] += beta[4] * c + 2.0 * beta[5] * r
    return g


def _refine(
    gray: np.ndarray,
    G: np.ndarray,
    polarity: str,
    iterations: int = _REFINE_ITERATIONS,
    sigma: float | None = None,
    half_extent=None,
    samples_per_px: float = 1.0,
    final_edges: bool = False,
    edge_switch_px: float = 0.1,
    dot_shape: str = "square",
    light_model: bool = True,
    blur_check: bool = True,
    ring_rounds: int = 2,
    fixed: np.ndarray | None = None,
    lens: _Lens | None = None,
):
    """Sub-pixel dot centres by intensity centroids in each dot's RECTIFIED frame (step 4).

    For each dot, a homography H maps its lattice frame (x = c, y = r) to px; it is fitted to the
    dot's 3 x 3 block of dots (current centres). The image is resampled (bilinear,
    ``cv2.remap``) on a regular grid of the lattice frame around the dot's current centre x_c,
    so the samples are uniform over the floor and the centroid needs no Jacobian:

        x_new = x_c + sum_k m_k o_k / sum_k m_k,   m = (I - b) / b (light) or (b - I) / b (dark),

    over the samples of offset o_k inside the window (half-extent ``h`` per axis), with b a
    robust plane in o through the ring of samples around the window (:func:`_ring_plane`). The new centre is H(x_new): the
    projection of the square's world centre, free of the perspective bias of image centroids.
    H is refitted from the new centres on every iteration (the error shrinks ~6x per
    iteration). The window starts at ``_REFINE_WINDOW`` lattice units and then follows the
    dots' measured extent (sqrt(3 var) for squares, sqrt(4 var) for discs, + ``_REFINE_MARGIN``
    per axis, the median over dots), so neighbouring dots never enter it.

    Args:
        gray: float32 (H, W) image in [0, 1] at the resolution of ``G``.
        G: (R, C, 2) initial centres, px.
        polarity: "light" or "dark".
        iterations: centroid / homography iterations.
        final_edges: on the last iteration, compare with the edge estimate (midpoints of the
            50 % crossings of the marginal profiles) and take it where the two disagree by more
            than ``edge_switch_px``: shadows and lighting steps bend centroids, not edges.
        sigma: noise std of ``gray`` (estimated when None).
        half_extent: (hx, hy) window half-extents in lattice units, or None for
            ``_REFINE_WINDOW``.
        samples_per_px: sampling density along each axis at the largest dot.
        dot_shape: "square" (a uniform square of half-side a has marginal variance a^2 / 3) or
            "round" (a disc of radius a: a^2 / 4), for the measured half-extents.
        light_model: divide by the light's smooth model (:func:`_light_slopes`); False: by the
            board level at each dot's centre (earlier iterations, where the light's gradient
            moves a centre by hundredths of a px, far below their errors).
        blur_check: on the first iteration, look for blurred dots (the edge estimate of their
            marginal profiles, which costs as much as the centroid) and take their edge
            midpoints; False: centroids only unless ``final_edges`` (a first, coarse estimate
            that a later call refines: the two differ by hundredths of a px there).
        ring_rounds: rounds of the ring plane's robust fit (:func:`_ring_plane`); 1 for a
            first, coarse estimate.
        fixed: (R*C,) bool: dots held where they are (a grid's missing dots, at their
            prediction): never moved, ``ok`` False, out of the measured extents.
        lens: the photo's radial lens (:class:`core.detect.verify._Lens`, in this image's px)
            or None. Through a wide lens a dot's image is not its block's homography image of
            the dot (a large dot through a barrel lens: its rectified centroid lies towards the
            image centre, 0.2-1.3 px on 190 px squares): with a lens, the homographies are
            fitted to the undistorted centres and the samples are distorted through the lens, so
            the rectified frame is the board's own.

    Returns:
        (G_refined (R, C, 2), snr (R*C,) contrast-to-noise of each dot, ok (R*C,) bool: the
        centroid was computed on every iteration, (hx, hy) measured half-extents).
    """
    R, C = G.shape[:2]
    h, w = gray.shape
    D = R * C
    extent_k = 4.0 if dot_shape == "round" else 3.0
    lat_c = _grid_lattice(R, C)
    G = G.reshape(D, 2).astype(float).copy()
    if sigma is None:
        sigma = _noise_sigma(gray)
    snr = np.zeros(D)
    ok = np.ones(D, bool)
    src = np.ascontiguousarray(gray, dtype=np.float32)
    hxy = np.array([_REFINE_WINDOW, _REFINE_WINDOW] if half_extent is None else half_extent, float)
    ring_w = _REFINE_RING[1] - _REFINE_RING[0]
    measured = hxy.copy()
    step = np.zeros(D)
    edge_used = np.zeros(D, bool)
    check_blur = blur_check or final_edges
    for it in range(iterations):
        Gu = G if lens is None else lens.undistort(G)
        H = _local_homographies(Gu.reshape(R, C, 2))
        det = np.linalg.det(H)
        if not np.all(np.isfinite(det)) or np.any(np.abs(det) < 1e-300):
            ok[:] = False
            break
        Gh = np.ones((D, 3, 1))
        Gh[:, :2, 0] = Gu
        q = np.linalg.solve(H, Gh)[:, :, 0]  # H^-1 (G, 1): centres in each dot's
        xc = q[:, :2] / q[:, 2:3]  # lattice frame
        outer = np.minimum(hxy + ring_w, _REFINE_RING[1])
        # samples per axis from the largest lattice-unit length in px: H (x_c, 1) and one step
        # along each lattice axis, H (x_c + e_k, 1) = H (x_c, 1) + H e_k
        Hc = H
        base = Hc[:, :, 0] * xc[:, 0:1] + Hc[:, :, 1] * xc[:, 1:2] + Hc[:, :, 2]  # (D, 3)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            p3 = base[:, None, :] + _STEP_SEL @ Hc.transpose(0, 2, 1)  # (D, 3, 3): x_c, + e1, + e2
            p2 = p3[:, :, :2] / p3[:, :, 2:3]
            ex_max = float(_norm(p2[:, 1] - p2[:, 0], axis=1).max())
            ey_max = float(_norm(p2[:, 2] - p2[:, 0], axis=1).max())
        if not (math.isfinite(ex_max) and math.isfinite(ey_max)):  # a NaN or inf length: max is too
            ok[:] = False
            break
        nx = min(max(math.ceil(2 * float(outer[0]) * ex_max * samples_per_px), 8), _REFINE_MAX_SAMPLES)
        ny = min(max(math.ceil(2 * float(outer[1]) * ey_max * samples_per_px), 8), _REFINE_MAX_SAMPLES)
        if nx * ny * D > 12_000_000:
            ok[:] = False
            break
        tx = ((np.arange(nx) + 0.5) / nx * 2.0 - 1.0) * outer[0]
        ty = ((np.arange(ny) + 0.5) / ny * 2.0 - 1.0) * outer[1]
        OX, OY = np.broadcast_to(tx, (ny, nx)), np.broadcast_to(ty[:, None], (ny, nx))  # lattice offsets
        inner = (np.abs(ty) <= hxy[1])[:, None] & (np.abs(tx) <= hxy[0])[None, :]
        ring = ~inner
        # sample positions in px: H (x_c + (tx_i, ty_j)) for all dots; the numerators and the
        # denominator are affine in tx and ty, so they are outer sums (float32)
        tx32, ty32 = tx.astype(np.float32), ty.astype(np.float32)
        b32, H32 = base.astype(np.float32), Hc.astype(np.float32)

        def comp(k, slot, b32=b32, H32=H32, tx32=tx32, ty32=ty32, shape=(D, ny, nx)):
            return np.add(
                b32[:, k, None, None] + H32[:, k, 0, None, None] * tx32[None, None, :],
                H32[:, k, 1, None, None] * ty32[None, :, None],
                out=_scratch(slot, shape),
            )

        den = comp(2, "refine.den")
        mapx = np.divide(comp(0, "refine.mapx"), den, out=_scratch("refine.mapx", (D, ny, nx)))
        mapy = np.divide(comp(1, "refine.mapy"), den, out=_scratch("refine.mapy", (D, ny, nx)))
        if lens is not None:  # the samples through the lens (NaN past a fold: outside, not read)
            with np.errstate(invalid="ignore", over="ignore"):
                dx, dy = lens.distort_samples(mapx, mapy)
            np.copyto(mapx, np.where(np.isfinite(dx), dx, -1e6))
            np.copyto(mapy, np.where(np.isfinite(dy), dy, -1e6))
        # the dot inside the image (the window less half its margin: the dot and a rim of board):
        # the sample grid maps to a convex quadrilateral when the denominator (affine in tx, ty)
        # keeps its sign, so corner samples decide. The rest of the window and the ring around it
        # may leave the image (a whole dot a few px from the photo's edge): their samples there
        # repeat the edge's pixels (BORDER_REPLICATE), the board beside the dot (no mass in the
        # window; the ring plane's robust fit sets aside any that are not board)
        box = hxy - 0.5 * _REFINE_MARGIN
        ix, iy = np.flatnonzero(np.abs(tx) <= box[0]), np.flatnonzero(np.abs(ty) <= box[1])
        ix = ix if len(ix) else np.array([nx // 2])
        iy = iy if len(iy) else np.array([ny // 2])
        win_x, win_y = [int(ix[0]), int(ix[-1])], [int(iy[0]), int(iy[-1])]
        cx_, cy_ = mapx[:, win_y][:, :, win_x], mapy[:, win_y][:, :, win_x]
        cd_ = den[:, :: ny - 1, :: nx - 1]
        inside_d = np.all((cx_ >= -0.5) & (cx_ <= w - 0.5) & (cy_ >= -0.5) & (cy_ <= h - 0.5), axis=(1, 2)) & (
            np.all(cd_ > 0, axis=(1, 2)) | np.all(cd_ < 0, axis=(1, 2))
        )
        I = cv2.remap(
            src,
            mapx.reshape(D * ny, nx),
            mapy.reshape(D * ny, nx),
            cv2.INTER_LINEAR,
            dst=_scratch("refine.I", (D * ny, nx)),
            borderMode=cv2.BORDER_REPLICATE,
        ).reshape(D, ny * nx)
        ring_f = ring.ravel()
        n_ring = int(np.count_nonzero(ring_f))
        I_ring = np.compress(ring_f, I, axis=1, out=_scratch("refine.ring", (D, n_ring)))
        coef = _ring_plane(I_ring, OX[ring], OY[ring], polarity, sigma, rounds=ring_rounds)
        # m = (I - b) / L: the dot's contrast over the board (b: the ring's plane, subtracted)
        # divided by the LIGHT L across the dot (the board level at its centre times the light's
        # relative slope from a smooth fit over all dots, :func:`_light_slopes`): free of the
        # light's gradient (vignetting, a lamp) without dividing by each ring's own noisy,
        # floor-contaminated slope. L is floored (a black board) without adding a pedestal
        # where I = b. The window is the rectangle of samples with |tx| <= hx, |ty| <= hy: a
        # slice of the sample grid
        c32 = coef.astype(np.float32)
        b_all = np.add(
            c32[:, 0, None, None] + c32[:, 1, None, None] * tx32[None, None, :],
            c32[:, 2, None, None] * ty32[None, :, None],
            out=_scratch("refine.den", (D, ny, nx)),  # den is no longer needed
        )  # (D, ny, nx)
        I3 = I.reshape(D, ny, nx)
        # d = I - b (light dots) or b - I (dark), in b's buffer
        d_all = np.subtract(I3, b_all, out=b_all) if polarity == "light" else np.subtract(b_all, I3, out=b_all)
        floor = np.float32(max(3.0 * sigma, 0.02))
        m_all = _scratch("refine.mapx", (D, ny, nx))  # the maps are no longer needed
        if light_model:
            slope = _light_slopes(coef[:, 0], R, C, floor).astype(np.float32)
            light = np.add(
                1.0 + slope[:, 0, None, None] * tx32[None, None, :],
                slope[:, 1, None, None] * ty32[None, :, None],
                out=_scratch("refine.mapy", (D, ny, nx)),
            )
            np.multiply(c32[:, 0, None, None], light, out=light)
            np.maximum(light, floor, out=light)
        else:
            light = np.maximum(c32[:, 0], floor)[:, None, None]
        np.divide(d_all, light, out=m_all)
        hxy_it = hxy.copy()
        xs = np.nonzero(np.abs(tx) <= hxy[0])[0]
        ys = np.nonzero(np.abs(ty) <= hxy[1])[0]
        xs, ys = slice(xs[0], xs[-1] + 1), slice(ys[0], ys[-1] + 1)
        m = m_all[:, ys, xs]
        ox, oy = tx32[xs], ty32[ys]
        # marginal sums as matrix products (BLAS: several times faster than numpy's reductions
        # over these strided windows; float32 sums of <= 400 terms, relative error ~1e-6)
        mx = (_ones32(m.shape[1]) @ m).astype(np.float64)  # (D, nx')
        my = (m @ _ones32(m.shape[2])).astype(np.float64)  # (D, ny')
        mass = mx.sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.column_stack([mx @ ox, my @ oy]) / mass[:, None]
            var = np.column_stack([mx @ (ox * ox), my @ (oy * oy)]) / mass[:, None]
        good = (mass > 0) & np.all(np.isfinite(off), axis=1) & inside_d
        off = np.where(np.isfinite(off), off, 0.0)
        # blurred dots: the window truncates their tails, so take the midpoints of the 50 %
        # crossings of the marginal profiles instead (unbiased under symmetric blur)
        last = it == iterations - 1
        off_edge = np.full_like(off, np.nan)
        if check_blur or (last and final_edges):
            rows_c = _true_run(np.abs(ty) <= 0.5 * hxy[1])
            cols_c = _true_run(np.abs(tx) <= 0.5 * hxy[0])
            pr_r, pr_c = m_all[:, rows_c, :], m_all[:, :, cols_c]
            profiles = (
                ((_ones32(pr_r.shape[1]) @ pr_r).astype(np.float64) / pr_r.shape[1], tx),
                ((pr_c @ _ones32(pr_c.shape[2])).astype(np.float64) / pr_c.shape[2], ty),
            )
            for axis, (c50, half50, width) in enumerate(_profile_edges(profiles)):
                off_edge[:, axis] = c50
                blurred = np.isfinite(c50) & (half50 + 2.5 * width / 1.349 > hxy[axis])
                off[blurred, axis] = c50[blurred]
                edge_used[blurred] = True
        check_blur = bool(edge_used.any())  # sharp dots: no need to look again
        if last and final_edges:
            # where the two estimators disagree (a shadow's edge or a lighting step across the
            # dot bends the centroid), trust the edges: they use only the levels near each edge
            fin = np.all(np.isfinite(off_edge), axis=1)
            if fin.any():
                pe = _apply(H[fin], xc[fin] + off_edge[fin])
                pc = _apply(H[fin], xc[fin] + off[fin])
                dis = _norm(pe - pc, axis=1)
                swap = np.nonzero(fin)[0][dis > edge_switch_px]
                off[swap] = off_edge[swap]
                edge_used[swap] = True
        newc = _apply(H, xc + off)
        if lens is not None:
            with np.errstate(invalid="ignore", over="ignore"):
                newc = lens.distort(newc)
        good &= np.all(np.isfinite(newc), axis=1)
        # a centre may not move more than a quarter of a cell from the lattice's prediction
        good &= np.max(np.abs(xc + off - lat_c), axis=1) < 0.25
        if fixed is not None:
            good &= ~fixed
        step = np.where(good, _norm(np.where(good[:, None], newc, G) - G, axis=1), 0.0)
        G[good] = newc[good]
        ok &= good
        cx_s, cy_s = np.abs(tx) <= min(0.15, hxy_it[0]), np.abs(ty) <= min(0.15, hxy_it[1])
        if cx_s.any() and cy_s.any():
            snr = np.abs(d_all[:, _true_run(cy_s), _true_run(cx_s)].mean(axis=(1, 2))) / sigma
        # the dots' half-extents (uniform square: var = a^2 / 3), the median over good dots
        if good.sum() >= 2:
            v = var[good] - off[good] ** 2
            a = np.sqrt(np.clip(extent_k * _median(v, axis=0), 0.0, None))
            measured = a
            hxy = np.clip(a + _REFINE_MARGIN, 0.12, _REFINE_WINDOW)
    return G.reshape(R, C, 2), snr, ok, measured, step


def _downsample2(img: np.ndarray) -> np.ndarray:
    """Exact 2 x 2 box average (crops an odd last row/column): pixel centres map as
    u_half = (u + 0.5) / 2 - 0.5."""
    h, w = img.shape
    img = img[: h - h % 2, : w - w % 2]
    return cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)


def _refine_pyramid(
    gray: np.ndarray,
    G: np.ndarray,
    polarity: str,
    sigma: float | None = None,
    coarse_iterations: int | None = None,
    dot_shape: str = "square",
    fixed: np.ndarray | None = None,
    lens: _Lens | None = None,
    again: np.ndarray | None = None,
):
    """:func:`_refine` coarse to fine, until the centres settle (through ``lens``, in ``gray``'s px,
    when given: :func:`_refine`). ``again``: the half-extents a previous call measured on these
    dots, whose centres are then already close: one iteration on the fine level with that window
    only, and more while a dot still moves by more than :data:`_REFINE_AGAIN_SETTLE_PX`.

    ``_REFINE_COARSE_ITERATIONS`` iterations on a coarse pyramid level (2x box averages) where
    the median dot is <= 16 px but the thinnest dot extent still >= 3 px (a first estimate
    only: one robust round of the ring plane, no blur test, no light model; -27 % CPU for that
    call against a full one, the final centres' RMS error within 0.0006 px of theirs, see
    docs/benchmarks/grid_finder.md), then one on the finest affordable level (largest cell
    <= 150 px and the batched samples within budget); two iterations when both are the same
    level. The refined centre is a fixed point of the
    estimator: while a dot still moved by more than ``_REFINE_SETTLE_PX`` on the last iteration
    (a start far inside the window: the error shrinks by a factor per iteration, so a large
    last step means a large remaining error), up to ``_REFINE_EXTRA_ITERATIONS`` more
    iterations run on the finest level. The last step is returned for verification
    (:func:`_finish` refuses a grid that has not settled). ``fixed`` (R*C,) bool: dots held
    where they are (:func:`_refine`).

    Returns:
        (G (R, C, 2) px, snr (R*C,), ok (R*C,) bool, measured half-extents (2,) lattice units,
        step (R*C,) px at full resolution: how far each dot moved on the last iteration).
    """
    R, C = G.shape[:2]
    e_c = _norm(np.diff(G, axis=1), axis=2)  # spacings along rows (c steps)
    e_r = _norm(np.diff(G, axis=0), axis=2)  # along columns (r steps)
    thin = 0.4 * min(e_c.min(), e_r.min())  # thinnest dot extent, px
    big = max(e_c.max(), e_r.max())  # largest spacing, px
    side = np.sqrt(0.24 * _median(e_c[:-1, :] * e_r[:, :-1])) if R > 1 and C > 1 else thin
    coarse = 0
    while side / 2**coarse > _REFINE_SIDE_PX[0] and thin / 2 ** (coarse + 1) >= 3.0 and coarse < 6:
        coarse += 1
    fine = 0
    while fine < coarse and (big / 2**fine > 150.0 or R * C * (big / 2**fine) ** 2 > _REFINE_PIXEL_BUDGET):
        fine += 1
    pyramid = [gray]
    for _ in range(coarse):
        if min(pyramid[-1].shape) < 32:
            break
        pyramid.append(_downsample2(pyramid[-1]))
    coarse = min(coarse, len(pyramid) - 1)
    fine = min(fine, coarse)
    n_coarse = _REFINE_COARSE_ITERATIONS if coarse_iterations is None else int(coarse_iterations)
    plan = [(coarse, n_coarse), (fine, 1)] if coarse > fine else [(fine, 2)]
    if again is not None:
        plan = [(fine, 1)]
    plan += [(fine, 1)] * _REFINE_EXTRA_ITERATIONS  # used only while the dots still move
    snr = np.zeros(R * C)
    ok = np.ones(R * C, bool)
    half = None if again is None else np.clip(np.asarray(again, float) + _REFINE_MARGIN, 0.12, _REFINE_WINDOW)
    measured = np.array([_REFINE_WINDOW, _REFINE_WINDOW])
    step = np.zeros(R * C)
    sigma0 = _noise_sigma(gray) if sigma is None else float(sigma)
    n_main = len(plan) - _REFINE_EXTRA_ITERATIONS
    settle_px = _REFINE_SETTLE_PX if again is None else _REFINE_AGAIN_SETTLE_PX
    for k, (level, iters) in enumerate(plan):
        if k >= n_main and not step.max() > settle_px:
            break
        f = 2.0**level
        lens_l = None if lens is None else lens.scaled(f)
        Gs, snr, ok_l, measured, step_l = _refine(
            pyramid[level],
            (G + 0.5) / f - 0.5,
            polarity,
            iterations=iters,
            sigma=sigma0 / f,
            half_extent=half,
            final_edges=(k >= n_main - 1),
            edge_switch_px=0.1 / f,
            dot_shape=dot_shape,
            light_model=(k >= n_main - 1),
            # the coarse call only brings the start within the fine level's reach: one robust
            # round of the ring plane, no blur test (the fine call has both)
            blur_check=(k >= n_main - 1),
            ring_rounds=2 if k >= n_main - 1 else 1,
            fixed=fixed,
            lens=lens_l,
        )
        half = np.clip(measured + _REFINE_MARGIN, 0.12, _REFINE_WINDOW)
        G = np.where(ok_l.reshape(R, C, 1), (Gs + 0.5) * f - 0.5, G)
        step = step_l * f
        # the coarse call only brings the start within the fine level's reach: a dot it could not
        # read (its first, wider window over the photo's edge) counts as read once the fine call reads it
        ok = ok_l.copy() if k == n_main - 1 else ok & ok_l
    return G, snr, ok, measured, step


@functools.lru_cache(maxsize=16)
def _extents_layout(n: int, half: float):
    """The sample grid of :func:`_rectified_extents` (it depends on n and half only, read-only):
    offsets t (n,) float64 and float32, the ring's offsets (x, y) and mask over the n x n
    samples (|t| > 0.36 along either axis), and as slices of t: the window (|t| <= 0.36), the
    centre within it (|t| <= 0.12, relative to the window), the ring's two sides (t < -0.36,
    t > 0.36) and the middle of each side (|t| <= 0.24: beside the dot, not its corners)."""
    t = ((np.arange(n) + 0.5) / n * 2.0 - 1.0) * half
    OX, OY = np.meshgrid(t, t)
    ring = ((np.abs(OX) > 0.36) | (np.abs(OY) > 0.36)).ravel()
    ox_ring, oy_ring = OX.ravel()[ring], OY.ravel()[ring]
    sl = _true_run(np.abs(t) <= 0.36)
    cs = _true_run(np.abs(t[sl]) <= 0.12)
    lo, hi = _true_run(t < -0.36), _true_run(t > 0.36)
    mid = _true_run(np.abs(t) <= 0.24)
    t32 = t.astype(np.float32)
    for a in (t, t32, ox_ring, oy_ring, ring):
        a.setflags(write=False)
    return t, t32, ox_ring, oy_ring, ring, sl, cs, lo, hi, mid


def _rectified_extents(
    g: np.ndarray, H: np.ndarray, lat: np.ndarray, polarity: str, sigma: float, half: float = 0.43, n: int = 20
):
    """Half-extents (K, 2), centroid offsets (K, 2) (lattice units) and marginal kurtoses (K, 2)
    of the regions around lattice points ``lat`` (K, 2) (x = c, y = r) seen through homographies
    H (K, 3, 3): the image is resampled on an n x n grid of the rectified frame, the background
    is the robust ring plane of :func:`_ring_plane`; a uniform square of half-side a has variance
    a^2 / 3 and, aligned with the axes, marginal kurtosis 1.8 (2.4 turned by 45 degrees).

    Also returned: the contrast (K,) ((I - b) / b at the centre, polarity-oriented) and the
    surround (K, 4): the ring's four sides (c < -0.36, c > +0.36, r < -0.36, r > +0.36; the
    middle of each, |t| <= 0.24, beside the dot) each against the centre, as the log of side
    level / centre level (dark dots; its negative for light ones). A dot with board all around
    it shows the board / dot reflectance ratio on every side (lighting scales both); a region
    that runs on past the dot on a side (dark wood beyond a sheet's edge, a light floor beyond a
    dark tile's, a dark strip across the window) shows ~0 there."""
    K = len(lat)
    t, t32, ox_ring, oy_ring, ring, sl, cs, lo, hi, mid = _extents_layout(n, half)
    # H (lat + (t_i, t_j)): numerators and denominator are affine in t (outer sums), float32
    base = H[:, :, 0] * lat[:, 0:1] + H[:, :, 1] * lat[:, 1:2] + H[:, :, 2]  # (K, 3)
    H32, b32 = H.astype(np.float32), base.astype(np.float32)
    comp = [
        (b32[:, k, None] + H32[:, k, 0, None] * t32[None, :])[:, None, :]
        + (H32[:, k, 1, None] * t32[None, :])[:, :, None]
        for k in range(3)
    ]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        mx, my = comp[0] / comp[2], comp[1] / comp[2]
    mx = np.where(np.isfinite(mx), mx, np.float32(-10.0)).reshape(K * n, n)
    my = np.where(np.isfinite(my), my, np.float32(-10.0)).reshape(K * n, n)
    I = cv2.remap(
        np.ascontiguousarray(g, dtype=np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    ).reshape(K, n * n)
    coef = _ring_plane(I[:, ring], ox_ring, oy_ring, polarity, sigma)
    # the region inside the ring is the rectangle |t| <= 0.36 (a slice of the sample grid): its
    # moments come from the marginal sums of m along each axis
    tw = t[sl]
    b = coef[:, 0, None, None] + coef[:, 1, None, None] * tw[None, None, :] + coef[:, 2, None, None] * tw[None, :, None]
    I2 = I.reshape(K, n, n)
    Iw = I2[:, sl, sl]
    m = (Iw - b) / np.maximum(b, 0.02) if polarity == "light" else (b - Iw) / np.maximum(b, 0.02)
    mx, my = m.sum(axis=1), m.sum(axis=2)  # (K, n'): along c (x) and r (y)
    mass = mx.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ox = mx @ tw / mass
        oy = my @ tw / mass
        vx = mx @ (tw * tw) / mass - ox**2
        vy = my @ (tw * tw) / mass - oy**2
        qx = (tw[None] - ox[:, None]) ** 2
        qy = (tw[None] - oy[:, None]) ** 2
        kx = (mx * qx * qx).sum(axis=1) / mass / vx**2
        ky = (my * qy * qy).sum(axis=1) / mass / vy**2
    ext = np.sqrt(3.0 * np.clip(np.column_stack([vx, vy]), 0.0, None))
    ext[~(mass > 0)] = np.nan
    contrast = m[:, cs, cs].mean(axis=(1, 2))
    # the surround: each side of the ring against the centre (log ratio, lighting-invariant)
    eps = np.float32(max(0.01, 3.0 * sigma))
    centre = np.maximum(Iw[:, cs, cs].mean(axis=(1, 2)), 0.0) + eps
    sides = np.concatenate(
        [
            I2[:, mid, lo].reshape(K, 1, -1),  # c < -0.36
            I2[:, mid, hi].reshape(K, 1, -1),  # c > +0.36
            I2[:, lo, mid].reshape(K, 1, -1),  # r < -0.36
            I2[:, hi, mid].reshape(K, 1, -1),  # r > +0.36
        ],
        axis=1,
    )  # (K, 4, 2 m): the four sides' middles (beside the dot: a dark strip across the window, the
    # edge of a photo or of a sheet, shows there, not along the whole side), as many samples each
    side_levels = _median(sides, axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.log((np.maximum(side_levels, 0.0) + eps) / centre[:, None])
    surround = ratio if polarity == "dark" else -ratio
    return ext, np.column_stack([ox, oy]), np.column_stack([kx, ky]), contrast, surround
