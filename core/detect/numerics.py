"""Numerics shared by the grid finder's stages: robust statistics and batched homographies.

Homographies map the lattice frame (x = c, y = r) to image px (u, v); every fit here is batched
(one call for many weighted fits) because the finder runs them dozens of times per photo on a
few dozen points, where numpy's per-call overhead dominates.
"""

from __future__ import annotations

import functools
import math
import threading

import cv2
import numpy as np

#: per-thread scratch buffers of :func:`_scratch`, by slot name
_SCRATCH = threading.local()
#: a buffer larger than this (bytes) is allocated afresh instead of kept (4000 x 3000 photos)
_SCRATCH_MAX_BYTES = 4 << 20


def _scratch(slot: str, shape: tuple, dtype=np.float32) -> np.ndarray:
    """An uninitialised array of ``shape`` backed by a buffer kept per thread for ``slot``.

    The finder's large temporaries (the refinement's sample grids, a few hundred kB at
    640 x 480) are allocated and freed several times per photo; glibc returns such blocks to
    the system and takes them back on the next photo, ~500 page faults per photo (measured:
    ~2 ms of system time per photo on a loaded machine). Reused buffers avoid that. Arrays
    from one slot alias each other: a caller takes a slot for an array only while no earlier
    array of that slot is still in use, and never returns one (results are copies).
    """
    dt = np.dtype(dtype)
    nbytes = math.prod(shape) * dt.itemsize
    if nbytes > _SCRATCH_MAX_BYTES:
        return np.empty(shape, dt)
    bufs = getattr(_SCRATCH, "bufs", None)
    if bufs is None:
        bufs = _SCRATCH.bufs = {}
    b = bufs.get(slot)
    if b is None or b.nbytes < nbytes:
        b = bufs[slot] = np.empty(max(nbytes, 64 << 10), np.uint8)
    return b[:nbytes].view(dt).reshape(shape)


def _norm(x: np.ndarray, axis: int) -> np.ndarray:
    """np.linalg.norm(x, axis=axis) of a real array (the same sum of squares), without its
    wrapper's overhead."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.add.reduce(x * x, axis=axis))


def _median(a, axis: int | None = None):
    """np.median (the mean of the two middle values for an even count) of finite values, by
    sorting (or one single-kth partition for long 1-D arrays): np.median partitions with two
    kth for even counts, several times slower on the small arrays used here."""
    a = np.asarray(a)
    if axis is None:
        a, axis = a.ravel(), 0
    n = a.shape[axis]
    k = n // 2
    if a.ndim == 1 and n > 4096:
        p = np.partition(a, k)
        return p[k] if n % 2 else 0.5 * (p[:k].max() + p[k])
    srt = np.sort(a, axis=axis)
    hi = np.take(srt, k, axis=axis)
    return hi if n % 2 else 0.5 * (np.take(srt, k - 1, axis=axis) + hi)


def _noise_sigma(x: np.ndarray) -> float:
    """Robust std of the pixel noise from the median absolute 4-neighbour Laplacian."""
    stride = max(1, int(np.sqrt(x.size / 60000.0)))
    if stride > 1:
        # Laplacian on a few full-resolution strips (a decimated image would smooth the noise)
        rows = np.arange(1, x.shape[0] - 1, max(3, 3 * stride))
        band = np.concatenate([x[r - 1 : r + 2] for r in rows], axis=0) if len(rows) else x
        lap = cv2.Laplacian(band, cv2.CV_32F, ksize=1)
        lap = lap[1::3] if len(rows) else lap
    else:
        lap = cv2.Laplacian(x, cv2.CV_32F, ksize=1)
    lap = lap.ravel()
    if lap.size > 30000:
        lap = lap[:: lap.size // 20000]  # the median of >= 20000 samples: within ~1 %
    med = float(_median(np.abs(lap)))
    return max(med * 1.4826 / np.sqrt(20.0), 1e-4)


# ============================================================================================
# Homographies (lattice (x = c, y = r) -> image (u, v)), batched
# ============================================================================================
def _normaliser(pts: np.ndarray) -> np.ndarray:
    """Hartley normalisation (3, 3): zero mean, mean distance sqrt(2)."""
    c = pts.mean(axis=0)
    d = np.sqrt(((pts - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 1e-12 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _ata(lat_n: np.ndarray, img_n: np.ndarray) -> np.ndarray:
    """Per-point DLT normal matrices (N, 9, 9) for normalised lattice -> image points."""
    x, y = lat_n[:, 0], lat_n[:, 1]
    u, v = img_n[:, 0], img_n[:, 1]
    o, z = np.ones_like(x), np.zeros_like(x)
    r1 = np.stack([x, y, o, z, z, z, -u * x, -u * y, -u], axis=1)
    r2 = np.stack([z, z, z, x, y, o, -v * x, -v * y, -v], axis=1)
    return r1[:, :, None] * r1[:, None, :] + r2[:, :, None] * r2[:, None, :]


def _dlt_moment_map() -> tuple[np.ndarray, np.ndarray]:
    """Where the 8 x 9 block of the DLT normal matrix (h33 = 1) sits in the 36 weighted moments
    of p_i p_j f_k (p = (x, y, 1) lattice, f = (1, u, v, u^2 + v^2) image, normalised): with
    r1 = (p, 0, -u p), r2 = (0, p, -v p), r1 r1^T + r2 r2^T = [[pp, 0, -u pp], [0, pp, -v pp],
    [-u pp, -v pp, (u^2 + v^2) pp]]. Returns (index (8, 9), sign (8, 9))."""
    idx = np.zeros((8, 9), np.int64)
    sgn = np.zeros((8, 9))
    blocks = {
        (0, 0): (0, 1.0),
        (1, 1): (0, 1.0),
        (0, 2): (1, -1.0),
        (2, 0): (1, -1.0),
        (1, 2): (2, -1.0),
        (2, 1): (2, -1.0),
        (2, 2): (3, 1.0),
    }
    for I in range(8):
        for J in range(9):
            (bi, i), (bj, j) = divmod(I, 3), divmod(J, 3)
            if (bi, bj) in blocks:
                f, sg = blocks[(bi, bj)]
                idx[I, J] = (i * 3 + j) * 4 + f
                sgn[I, J] = sg
    return idx, sgn


_DLT_IDX, _DLT_SGN = _dlt_moment_map()
_EYE8_EPS = 1e-12 * np.eye(8)
_SQRT2 = float(np.sqrt(2.0))
_EYE3 = np.eye(3)
_EYE3_EPS9 = 1e-9 * np.eye(3)[None]


def _fit_homographies(lat: np.ndarray, img: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted DLT homographies (F, 3, 3), lattice -> image, one per row of ``weights`` (F, N).

    Each solves min sum_i w_fi |A_i h|^2 on Hartley-normalised points (Hartley & Zisserman
    Alg. 4.2) with h33 = 1 (the points' centroid maps to a finite point), all in one batched
    linear solve of the 8 x 8 normal equations; the normal matrices are weighted sums of 36
    per-point moments (:func:`_dlt_moment_map`), one matrix product for all F fits. (Written
    for few numpy calls: it runs ~20 times per photo on a few dozen points.)
    """
    lat = np.asarray(lat, np.float64)
    N = len(lat)
    X = np.empty((N, 4))
    X[:, :2] = lat
    X[:, 2:] = img
    c = X.sum(axis=0) / N
    Dv = X - c
    D2 = Dv * Dv
    d = np.sqrt(D2[:, 0::2] + D2[:, 1::2]).sum(axis=0) / N  # mean distances: lattice, image
    sl = _SQRT2 / d[0] if d[0] > 1e-12 else 1.0
    si = _SQRT2 / d[1] if d[1] > 1e-12 else 1.0
    p = np.empty((N, 3))
    p[:, :2] = Dv[:, :2] * sl
    p[:, 2] = 1.0
    f = np.empty((N, 4))
    f[:, 0] = 1.0
    f[:, 1:3] = Dv[:, 2:] * si
    f[:, 3] = f[:, 1] * f[:, 1] + f[:, 2] * f[:, 2]
    Pm = ((p[:, :, None] * p[:, None, :]).reshape(N, 9, 1) * f[:, None, :]).reshape(N, 36)
    M = (np.asarray(weights, np.float64) @ Pm)[:, _DLT_IDX] * _DLT_SGN  # (F, 8, 9)
    M8 = M[:, :, :8] + _EYE8_EPS
    try:
        h8 = np.linalg.solve(M8, -M[:, :, 8:9])[..., 0]
    except np.linalg.LinAlgError:
        h8 = np.stack([np.linalg.lstsq(m, -v[:, 0], rcond=None)[0] for m, v in zip(M8, M[:, :, 8:9])])
    F = len(h8)
    Hn = np.empty((F, 9))
    Hn[:, :8] = h8
    Hn[:, 8] = 1.0
    # H = Ti^-1 Hn Tl (Tl, Ti: the lattice's and the image's normalisations)
    Tl = _EYE3.copy()
    Tl[0, 0] = Tl[1, 1] = sl
    Tl[0, 2] = -sl * c[0]
    Tl[1, 2] = -sl * c[1]
    Ti_inv = _EYE3.copy()
    Ti_inv[0, 0] = Ti_inv[1, 1] = 1.0 / si
    Ti_inv[0, 2] = c[2]
    Ti_inv[1, 2] = c[3]
    H = Ti_inv @ Hn.reshape(F, 3, 3) @ Tl
    h33 = H[:, 2:3, 2:3]
    return H / np.where(np.abs(h33) > 1e-300, h33, 1.0)


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply homographies (F, 3, 3) to points (F, 2) or (F, K, 2)."""
    if pts.ndim == 2:
        q = np.einsum("fij,fj->fi", H[:, :, :2], pts) + H[:, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return q[:, :2] / q[:, 2:3]
    p = pts
    x, y = p[..., 0], p[..., 1]
    den = H[:, 2, 0, None] * x + H[:, 2, 1, None] * y + H[:, 2, 2, None]
    out = np.empty(p.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out[..., 0] = (H[:, 0, 0, None] * x + H[:, 0, 1, None] * y + H[:, 0, 2, None]) / den
        out[..., 1] = (H[:, 1, 0, None] * x + H[:, 1, 1, None] * y + H[:, 1, 2, None]) / den
    return out


# ============================================================================================
# Grid blocks: lattice coordinates and per-dot block homographies
# ============================================================================================


@functools.lru_cache(maxsize=256)
def _grid_lattice(R: int, C: int) -> np.ndarray:
    """(R*C, 2) float lattice coords (x = c, y = r) of an R x C grid, row-major (read-only)."""
    rr, cc = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")
    lat = np.column_stack([cc.ravel(), rr.ravel()]).astype(float)
    lat.setflags(write=False)
    return lat


@functools.lru_cache(maxsize=256)
def _block_weights(R: int, C: int, half: int, exclude_self: bool) -> np.ndarray:
    """(R*C, R*C) 0/1 weights: for each dot, the dots of its (2 half + 1)^2 block clamped inside
    the grid (shifted, not cut, at the borders so that it keeps its size)."""
    rr, cc = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")
    rr, cc = rr.ravel(), cc.ravel()
    size_r, size_c = min(2 * half + 1, R), min(2 * half + 1, C)
    r0 = np.clip(rr - half, 0, R - size_r)
    c0 = np.clip(cc - half, 0, C - size_c)
    Wr = (rr[None, :] >= r0[:, None]) & (rr[None, :] < r0[:, None] + size_r)
    Wc = (cc[None, :] >= c0[:, None]) & (cc[None, :] < c0[:, None] + size_c)
    W = (Wr & Wc).astype(float)
    if exclude_self:
        np.fill_diagonal(W, 0.0)
    W.setflags(write=False)
    return W


def _local_homographies(G: np.ndarray, half: int = 1, exclude_self: bool = False) -> np.ndarray:
    """Per-dot homographies (R*C, 3, 3), lattice (c, r) -> px, from each dot's block of dots."""
    R, C = G.shape[:2]
    lat = _grid_lattice(R, C)
    Wu, inv = _unique_block_weights(R, C, half, exclude_self)
    return _fit_homographies(lat, G.reshape(-1, 2), Wu)[inv]


@functools.lru_cache(maxsize=256)
def _unique_block_weights(R: int, C: int, half: int, exclude_self: bool) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of :func:`_block_weights` (dots near a border share their block) and,
    per dot, the index of its row: one fit per distinct block."""
    W = _block_weights(R, C, half, exclude_self)
    if exclude_self:
        first, inv = np.arange(R * C), np.arange(R * C)  # every row differs
    else:
        # a dot's block is set by its (clamped) top-left corner
        rr, cc = np.divmod(np.arange(R * C), C)
        r0 = np.clip(rr - half, 0, max(R - (2 * half + 1), 0))
        c0 = np.clip(cc - half, 0, max(C - (2 * half + 1), 0))
        _, first, inv = np.unique(r0 * C + c0, return_index=True, return_inverse=True)
    Wu = W[first]
    Wu.setflags(write=False)
    inv = np.asarray(inv).reshape(-1)
    inv.setflags(write=False)
    return Wu, inv


@functools.lru_cache(maxsize=64)
def _ones32(n: int) -> np.ndarray:
    """A read-only float32 vector of n ones (sums along an axis as a BLAS matrix product)."""
    v = np.ones(n, np.float32)
    v.setflags(write=False)
    return v


def _true_run(mask: np.ndarray) -> slice:
    """The slice of a boolean mask (1-D) whose True values form one run (offsets |t| <= a on a
    symmetric sample grid): a view instead of a copy."""
    i = np.flatnonzero(mask)
    return slice(int(i[0]), int(i[-1]) + 1) if len(i) else slice(0, 0)


def _nanmedian(a: np.ndarray):
    """np.nanmedian over axis 0 (NaN where a column has no finite value), without its overhead
    in the common case of no NaN."""
    a = np.asarray(a, float)
    if not np.isnan(a).any():
        return _median(a, axis=0)
    if a.ndim == 1:
        f = a[~np.isnan(a)]
        return float(np.median(f)) if len(f) else float("nan")
    return np.array([_nanmedian(a[:, j]) for j in range(a.shape[1])])
