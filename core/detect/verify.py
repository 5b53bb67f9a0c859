"""Grid finder, step 5 and the extras of step 3: is the grid the target's, and alone?

Each dot against its neighbours (the leave-one-out homography of its 3 x 3 block, through the
photo's radial lens where one bends the blocks: :class:`_Lens`, :func:`_fit_lens`), the cells'
orientation, and the tests for dots beyond the grid's edges or lattice members outside it that
look like the grid's own dots. See :mod:`core.detect.grid_finder`, steps 3 and 5.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..geometry.camera_model import distort_radius_mm, distort_sensor_mm, undistort_sensor_mm
from .numerics import _apply, _block_weights, _fit_homographies, _grid_lattice, _median, _nanmedian, _norm
from .refine import _rectified_extents

if TYPE_CHECKING:  # annotations only (lattice.py imports this module)
    from .candidates import _Candidates
    from .lattice import _Lattice


def _loo_residuals(G: np.ndarray, return_pred: bool = False):
    """Leave-one-out residuals (R*C,) px and local spacing (R*C,) px of a grid (R, C, 2): each
    dot against the homography fitted to the other dots of its 5 x 5 block (and, with
    ``return_pred``, the predictions (R*C, 2))."""
    R, C = G.shape[:2]
    half = 2
    W = _block_weights(R, C, half, exclude_self=True)
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    if R * C - 1 < 4:
        out = (np.zeros(R * C), np.ones(R * C))
        return out + (pts.copy(),) if return_pred else out
    H = _fit_homographies(lat, pts, W)
    probe = np.stack([lat, lat + [1.0, 0.0], lat + [0.0, 1.0]], axis=1)
    pr = _apply(H, probe)
    res = _norm(pr[:, 0] - pts, axis=1)
    spacing = np.minimum(_norm(pr[:, 1] - pr[:, 0], axis=1), _norm(pr[:, 2] - pr[:, 0], axis=1))
    return (res, spacing, pr[:, 0]) if return_pred else (res, spacing)


def _replace_outliers(G: np.ndarray, max_frac: float = 0.1, rounds: int = 4) -> np.ndarray:
    """Coarse lattice dots that disagree with their neighbours (a noise blob accepted instead
    of a faint dot) are moved, worst first, to the leave-one-out prediction of their block, so
    that refinement starts inside the dot. Returns a new (R, C, 2) array."""
    G = G.copy()
    for _ in range(rounds):
        res, spacing, pred = _loo_residuals(G, return_pred=True)
        frac = res / np.maximum(spacing, 1e-9)
        k = int(np.argmax(frac))
        if not frac[k] > max_frac or not np.all(np.isfinite(pred[k])):
            break
        G.reshape(-1, 2)[k] = pred[k]
    return G


def _neighbour_blocks(R: int, C: int) -> np.ndarray:
    """(R*C, R*C) weights: each dot's neighbours in :func:`_local_fit` (its 3 x 3 block, 2 x 5 for a
    grid of 2 rows or columns; itself left out)."""
    return _block_weights(R, C, 1 if min(R, C) >= 3 else 2, exclude_self=True)


#: :meth:`_Lens.distort_samples` interpolates the kernel's radial factor r_d / r_u over r_u^2 in
#: [0, _LENS_TABLE_S_MAX] (half-diagonals squared) tabulated at _LENS_TABLE_N points.
_LENS_TABLE_N = 4097
_LENS_TABLE_S_MAX = 4.0


@functools.lru_cache(maxsize=64)
def _radial_factor_table(kappa1: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(r_u^2 grid, r_d / r_u on it, the r_u^2 up to which it is used) of the one-term lens
    ``kappa1`` (lengths in half-diagonals), read-only. A pincushion's factor has a square-root
    edge at its fold (r_u^2 = -4 / (27 kappa1)): the table serves up to 0.8 of that."""
    s = np.linspace(0.0, _LENS_TABLE_S_MAX, _LENS_TABLE_N)
    r = np.sqrt(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(r > 0, distort_radius_mm(r, kappa1) / np.where(r > 0, r, 1.0), 1.0)
    for a in (s, f):
        a.setflags(write=False)
    return s, f, (_LENS_TABLE_S_MAX if kappa1 >= 0 else min(_LENS_TABLE_S_MAX, 0.8 * -4.0 / (27.0 * kappa1)))


@dataclass(frozen=True)
class _Lens:
    """A radial lens over the photo, for the verification's neighbour fits and the refinement's
    second reading (:func:`core.detect.refine._refine`): the kernel's one-term
    Tsai distortion (:mod:`core.geometry.camera_model`, ``X_u = X_d (1 + kappa1 r_d^2)``) about the
    image centre, lengths in half-diagonals of the photo (``kappa1`` > 0: barrel). Dots are
    undistorted, each block's homography is fitted there, and its predictions are distorted back:
    a 3 x 3 block's homography cannot follow a wide lens's curvature (0.3-1.5 px off on true
    centres through core.sim.synthetic's ``distortion`` condition, 0.01-0.07 undistorted)."""

    kappa1: float
    centre_px: tuple[float, float]
    scale_px: float

    def undistort(self, P: np.ndarray) -> np.ndarray:
        """(..., 2) distorted px -> undistorted px (NaN past a pincushion's fold)."""
        c, s = np.asarray(self.centre_px), self.scale_px
        Q = (np.asarray(P, float) - c) / s
        xu, yu = undistort_sensor_mm(Q[..., 0], Q[..., 1], self.kappa1)
        return np.stack([xu, yu], axis=-1) * s + c

    def distort(self, P: np.ndarray) -> np.ndarray:
        """(..., 2) undistorted px -> distorted px (NaN past a pincushion's fold)."""
        c, s = np.asarray(self.centre_px), self.scale_px
        Q = (np.asarray(P, float) - c) / s
        xd, yd, _ = distort_sensor_mm(Q[..., 0], Q[..., 1], self.kappa1)
        return np.stack([xd, yd], axis=-1) * s + c

    def distort_samples(self, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`distort` of many points given as coordinate arrays (the refinement's sample
        grids, any shape): the kernel's radial factor tabulated over r_u^2 and interpolated (a few
        calls on the arrays instead of the closed form's dozens; within 1e-5 px of :meth:`distort`
        through a barrel lens, 3e-4 px near a strong pincushion's fold, the kernel's own beyond)."""
        cx, cy = self.centre_px
        s = self.scale_px
        qx, qy = (X - cx) / s, (Y - cy) / s
        grid, fac, s_max = _radial_factor_table(float(self.kappa1))
        ss = qx * qx + qy * qy
        f = np.interp(ss.ravel(), grid, fac).reshape(np.shape(qx))
        xd, yd = qx * f * s + cx, qy * f * s + cy
        far = ss > s_max
        if far.any():  # beyond the table, or near a fold: the kernel's own
            exact = self.distort(np.stack([X[far], Y[far]], axis=-1))
            xd[far], yd[far] = exact[:, 0], exact[:, 1]
        return xd, yd

    def shifted(self, offset_px: np.ndarray) -> _Lens:
        """The same lens in the px of a crop whose corner is at ``offset_px`` (x, y)."""
        cx, cy = self.centre_px
        return _Lens(self.kappa1, (cx - float(offset_px[0]), cy - float(offset_px[1])), self.scale_px)

    def scaled(self, f: float) -> _Lens:
        """The same lens in the px of the image reduced by ``f`` (pixel centres map as
        u / f = (u + 0.5) / f - 0.5, the refinement's pyramid)."""
        cx, cy = self.centre_px
        return _Lens(self.kappa1, ((cx + 0.5) / f - 0.5, (cy + 0.5) / f - 0.5), self.scale_px / f)


def _local_fit(G: np.ndarray, weights: np.ndarray | None = None, lens: _Lens | None = None):
    """Each dot against its neighbours: the leave-one-out prediction of the homography fitted
    to the other dots of its 3 x 3 block (shifted inside the grid at its borders; 2 x 5 for a
    grid of 2 rows or columns), through ``lens`` when given (:class:`_Lens`, :func:`_fit_lens`).

    A small block follows what a single camera model does not: radial distortion beyond
    kappa1 about an offset centre, tangential distortion, a sheet that is not flat (measured on
    hand-held photos of a curled sheet through a barrel lens, core.sim.synthetic.raster: <= 3 %
    of the spacing on every correct dot, where the 5 x 5 block gives 8 % and a homography plus
    kappa1 over the whole grid 6 px on a 70 px lattice); a dot on the wrong lattice position or
    a region that is not the dot is off by its whole displacement.

    Args:
        G: (R, C, 2) dot centres, px.
        weights: (R*C,) 0 leaves a dot out of its neighbours' fits (its own residual is still
            measured against them).
        lens: the photo's lens, or None (the blocks fitted on the px as they are).

    Returns:
        (residuals (R*C,) px, local spacing (R*C,) px, predictions (R*C, 2) px).
    """
    R, C = G.shape[:2]
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    if R * C - 1 < 4:
        return np.zeros(R * C), _spacing(G), pts.copy()
    W = _neighbour_blocks(R, C)
    if weights is not None:
        W = W * np.asarray(weights, float)[None, :]
    H = _fit_homographies(lat, pts if lens is None else lens.undistort(pts), W)
    with np.errstate(invalid="ignore", over="ignore"):
        pr = _apply(H, np.stack([lat, lat + [1.0, 0.0], lat + [0.0, 1.0]], axis=1))
        if lens is not None:
            pr = lens.distort(pr)
    res = _norm(pr[:, 0] - pts, axis=1)
    spacing = np.minimum(_norm(pr[:, 1] - pr[:, 0], axis=1), _norm(pr[:, 2] - pr[:, 0], axis=1))
    res = np.where(np.isfinite(res), res, np.inf)
    spacing = np.where(np.isfinite(spacing), spacing, _spacing(G))
    return res, spacing, pr[:, 0]


#: The lens is sought (:func:`_fit_lens`) only where the dots' noise against their neighbours'
#: homographies is above this, px: below it no lens bends a 3 x 3 block enough to matter against
#: the verification's 1 px floor.
LENS_NOISE_PX = 0.02
#: A lens is kept only where it lowers the median residual, and the median of the dots' own
#: residual ratios, to this share of the blocks' own or less (core.sim.synthetic's ``distortion``
#: photos: 0.04-0.24; the real photos: 0.07-0.43; noisy photos without a lens: 0.75-1.2).
LENS_KEEP_RATIO = 0.5
#: The kappa1 the lens is probed with, per half-diagonal^2, and the range sought (a pincushion's
#: fold stays beyond the photo's corners).
_LENS_PROBE = 0.1
_LENS_RANGE = (-0.3, 0.8)
#: ... and the lens found on the line through the probe is fitted only where that line lowers most
#: dots' residuals to this share or less (the noisy photos' lines: 0.85-1.0).
_LENS_TRY_RATIO = 0.75


class _LensFit(NamedTuple):
    """:func:`_fit_lens`'s answer: the lens, the residuals (R*C,) px and spacing (R*C,) px through
    it (:func:`_local_fit`; None where the lens is a trial only, not fitted), and whether it is kept."""

    lens: _Lens
    res_px: np.ndarray | None
    spacing_px: np.ndarray | None
    kept: bool


def _fit_lens(
    G: np.ndarray, image_wh: tuple[int, int], res: np.ndarray, pred: np.ndarray, weights=None
) -> _LensFit | None:
    """The photo's radial lens as the neighbour fits see it (:class:`_Lens`, :class:`_LensFit`):
    not kept where it does not lower the residuals of most dots alike to :data:`LENS_KEEP_RATIO` of
    ``res`` (the fit without a lens, ``pred`` its predictions), a trial only (not fitted) where the
    line through the probe already sees none; None where no fit through a lens is finite. ``weights`` (R*C,): 0 leaves a dot out of the fits and of the
    comparison.

    Each dot's error against its neighbours, ``e(k) = prediction - dot``, is near linear in the
    lens's kappa1 k: one probe fit gives its slope, the k that minimises the median length of
    ``e(k) + dk de/dk`` over a fine grid (the median: a misfit does not pull it) is fitted, and
    refined by a secant step while it moves (by half the grid's step or more). One fit (no lens seen),
    else two, rarely three."""
    w = None if weights is None else np.asarray(weights, float)
    good = np.ones(len(res), bool) if w is None else w > 0
    W, H = image_wh
    centre, scale = ((W - 1) / 2.0, (H - 1) / 2.0), float(np.hypot(W, H) / 2.0)
    pts = G.reshape(-1, 2)
    ks = np.linspace(*_LENS_RANGE, 111)
    k_prev, e_prev, k, best = 0.0, pred - pts, _LENS_PROBE, None
    for it in range(3):
        lens = _Lens(k, centre, scale)
        r, s, p = _local_fit(G, w, lens)
        if np.all(np.isfinite(r[good])) and (best is None or _median(r[good]) < _median(best[1][good])):
            best = (lens, r, s)
        e = p - pts
        slope = (e - e_prev) / (k - k_prev)
        if not np.all(np.isfinite(slope[good])):
            break
        lin = _norm(e[good][None] + (ks - k)[:, None, None] * slope[good][None], axis=2)
        i = int(np.argmin(_median(lin, axis=1)))
        k_new = float(ks[i])
        if it == 0 and not _lowers_most(lin[i], res[good], _LENS_TRY_RATIO):
            # the line through the probe sees no lens (a noisy photo, a misfit): k_new a trial only
            return _LensFit(_Lens(k_new, centre, scale), None, None, False)
        if abs(k_new - k) < 0.5 * (ks[1] - ks[0]):
            break
        k_prev, e_prev, k = k, e, k_new
    if best is None:
        return None
    # kept where it lowers most dots' residuals alike (a lens bends every block; a noisy photo's or
    # a misfit's residuals fall by chance at a few dots, the median by up to a quarter)
    return _LensFit(*best, _lowers_most(best[1][good], res[good], LENS_KEEP_RATIO))


def _lowers_most(r1: np.ndarray, r0: np.ndarray, ratio: float) -> bool:
    """Residuals ``r1`` lower ``r0`` (each (K,) px) to ``ratio`` or less at the median and for the
    median dot (:func:`_fit_lens`)."""
    return bool(_median(r1) <= ratio * _median(r0) and _median(r1 / np.maximum(r0, 1e-9)) <= ratio)


def _lens_behind_misfits(G: np.ndarray, image_wh, limit_px, max_bad: int, absent, trial: _Lens):
    """Misfits bend the blocks around them, which can hide a lens (:func:`_fit_lens` keeps none:
    three dots partly hidden in a 4 x 4 grid through a wide lens). Alternately, the misfits are
    sought (:func:`_local_misfits`, ``limit_px``) through the lens the dots suggest, ``trial`` first
    (else without one), and the lens again with them left out, twice at most. Returns (lens,
    :func:`_local_misfits`' answer through it) once a lens is kept, else None."""
    n = G.shape[0] * G.shape[1]
    gone = np.zeros(n, bool) if absent is None else np.asarray(absent, bool).reshape(n)
    lens: _Lens | None = trial
    out = None
    for _ in range(2):
        fit = _local_misfits(G, limit_px, max_bad, absent, lens, out)
        if (fit is None or not fit[0].any()) and lens is not None and out is None:
            fit = _local_misfits(G, limit_px, max_bad, absent)
        if fit is None or not fit[0].any():
            return None
        out = fit[0]
        keep = ~out & ~gone
        r0, _, p0 = _local_fit(G, keep.astype(float))
        with_lens = _fit_lens(G, image_wh, r0, p0, keep)
        if with_lens is None:
            return None
        lens = with_lens.lens
        if with_lens.kept:
            fit = _local_misfits(G, limit_px, max_bad, absent, lens, out)
            return None if fit is None else (lens, fit)
    return None


def _local_misfits(
    G: np.ndarray,
    limit_px: np.ndarray,
    max_bad: int,
    absent: np.ndarray | None = None,
    lens: _Lens | None = None,
    start: np.ndarray | None = None,
):
    """The dots (bool (R*C,)) off their neighbours (:func:`_local_fit`) by more than
    ``limit_px`` (R*C,): one at a time, each misfit is left out of its neighbours' fits (one lost
    dot bends the predictions of the eight around it) until the others fit; of several off, the
    one whose leaving out lets the others fit best (:func:`_most_telling`); a dot left out that
    fits once later ones are out is taken back; where that needs more than ``max_bad``, the
    smallest set that lets the others fit (:func:`_misfit_subset`). Returns None when none of at
    most ``max_bad`` does, else (misfits, residuals (R*C,) px, spacing (R*C,) px, predictions
    (R*C, 2) px) of the last fit. ``absent`` (R*C,) bool: dots not seen (a grid with holes): out
    of every fit, never a misfit, residual 0. ``lens``: the photo's (:func:`_fit_lens`) or None.
    ``start`` (R*C,) bool: dots left out from the start (taken back as any other once they fit)."""
    n = G.shape[0] * G.shape[1]
    gone = np.zeros(n, bool) if absent is None else np.asarray(absent, bool).reshape(n)
    wts = np.where(gone, 0.0, 1.0)
    if start is not None:
        wts[np.asarray(start, bool).reshape(n)] = 0.0
    seen = np.zeros(n, bool)
    for _ in range(2 * max_bad + 2):
        res, spacing, pred = _local_fit(G, None if wts.all() else wts, lens)
        if gone.any():
            res = np.where(gone, 0.0, res)
        out = (wts == 0) & ~gone
        back = out & (res <= limit_px)
        if back.any():
            # a dot left out (the worst residual then: a corner predicted from misfits) that fits
            # once the later misfits are left out too is taken back (its own residual never
            # counts its own position, so it stays back)
            wts[back] = 1.0
            continue
        ratio = np.where(wts > 0, res / limit_px, 0.0)
        cand = np.flatnonzero(ratio > 1.0)
        if not len(cand):
            return out, res, spacing, pred
        seen[cand] = True
        if not out.any():
            # a misfit's own residual can be under the limit while it bends its neighbours' over
            seen |= ratio > 0.5
        if np.count_nonzero(out) >= max_bad:
            break
        if len(cand) == 1 or len(cand) > _TELLING_MAX_CANDIDATES:  # many off: a noisy photo, worst first
            wts[cand[0] if len(cand) == 1 else int(np.argmax(ratio))] = 0.0
        else:
            wts[_most_telling(G, wts, cand, limit_px, lens)] = 0.0
    return _misfit_subset(G, gone, seen, limit_px, max_bad, lens)


def _most_telling(
    G: np.ndarray, wts: np.ndarray, cand: np.ndarray, limit_px: np.ndarray, lens: _Lens | None = None
) -> int:
    """Of the dots ``cand`` off their neighbours beyond ``limit_px``, the one whose leaving out
    lets the others fit best (the least sum of their squared residuals over the limit, each
    capped at 3): a misfit bends the predictions of the eight around it, so the largest residual
    can be a good dot predicted from misfits (a grid corner: three dots partly hidden in a 4 x 4
    grid, bench/dot_weights.py, the good corner 3.1 px off, the hidden dots 1.0-1.9 px). Every
    candidate is tried in one batched fit."""
    limit_px = np.broadcast_to(np.asarray(limit_px, float), wts.shape)
    w = np.repeat(np.asarray(wts, float)[None], len(cand), axis=0)
    w[np.arange(len(cand)), cand] = 0.0
    res = _residuals_left_out(G, w, lens)
    score = np.sum(np.where(w > 0, np.minimum(res / limit_px, 3.0) ** 2, 0.0), axis=1)
    return int(cand[int(np.argmin(score))])


def _residuals_left_out(G: np.ndarray, weights: np.ndarray, lens: _Lens | None = None) -> np.ndarray:
    """(S, R*C) px: every dot's residual against its neighbours (:func:`_local_fit`) for each row
    of ``weights`` (S, R*C) (0 leaves a dot out of its neighbours' fits), all in one batched fit;
    inf where a fit fails; through ``lens`` when given."""
    R, C = G.shape[:2]
    n, S = R * C, len(weights)
    if n - 1 < 4:
        return np.stack([_local_fit(G, w, lens)[0] for w in weights])
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    blocks = _neighbour_blocks(R, C)
    H = _fit_homographies(
        lat, pts if lens is None else lens.undistort(pts), (blocks[None] * weights[:, None, :]).reshape(-1, n)
    )
    with np.errstate(invalid="ignore", over="ignore"):
        pr = _apply(H, np.tile(lat, (S, 1)))
        if lens is not None:
            pr = lens.distort(pr)
    res = _norm(pr - np.tile(pts, (S, 1)), axis=1).reshape(S, n)
    return np.where(np.isfinite(res), res, np.inf)


#: More dots off than this at once (a noisy photo, not a few misfits): the worst is left out first
#: (each candidate's trial fit would cost a whole fit).
_TELLING_MAX_CANDIDATES = 8
#: One at a time can take the wrong dots out (several misfits bend each other's predictions):
#: then every set of at most this many of the dots seen off is tried, among at most ...
_SUBSET_MAX_SIZE = 3
#: ... this many dots seen off.
_SUBSET_MAX_SEEN = 12


def _misfit_subset(
    G: np.ndarray, gone: np.ndarray, seen: np.ndarray, limit_px, max_bad: int, lens: _Lens | None = None
):
    """The smallest set of the dots ``seen`` (bool (R*C,)) off their neighbours whose leaving out
    lets every other dot fit within ``limit_px`` (of the sets of that size, the one they fit best),
    as :func:`_local_misfits` returns it; None when no set of at most ``max_bad`` and
    :data:`_SUBSET_MAX_SIZE` does, or more than :data:`_SUBSET_MAX_SEEN` dots were seen off.
    Every set of one size is tried in one batched fit."""
    idx = np.flatnonzero(seen)
    n = len(gone)
    if not len(idx) or len(idx) > _SUBSET_MAX_SEEN or n < 6:
        return None
    limit_px = np.broadcast_to(np.asarray(limit_px, float), gone.shape)
    for size in range(1, min(max_bad, _SUBSET_MAX_SIZE, len(idx)) + 1):
        subsets = np.array(list(itertools.combinations(idx, size)), dtype=np.intp)
        w = np.repeat(np.where(gone, 0.0, 1.0)[None], len(subsets), axis=0)
        w[np.arange(len(subsets))[:, None], subsets] = 0.0
        ratio = np.where(w > 0, _residuals_left_out(G, w, lens) / limit_px, 0.0)
        fits = np.all(ratio <= 1.0, axis=1)
        if fits.any():
            best = int(np.argmin(np.where(fits, np.sum(ratio**2, axis=1), np.inf)))
            out = w[best] == 0
            res1, spacing, pred = _local_fit(G, (~out).astype(float), lens)
            return out & ~gone, np.where(gone, 0.0, res1), spacing, pred
    return None


#: An isolated misfit is off its neighbours this many times more than they are off theirs.
ISOLATED_RATIO = 5.0


def _isolated_misfits(
    G: np.ndarray, res: np.ndarray, out: np.ndarray, floor_px: float, typical_px: float, lens: _Lens | None = None
):
    """The dots (bool (R*C,)) off their neighbours by more than ``floor_px`` and :data:`ISOLATED_RATIO`
    times more than those neighbours are, each measured with every such dot left out of the fits
    (a smooth deviation, a lens or a curled sheet, moves a region of dots alike and is none; an
    occluder read as the dot moves that dot alone), and every dot's residual (R*C,) px from those
    fits. ``res``: the residuals of :func:`_local_fit`; ``out`` (R*C,) bool: dots already flagged
    or not seen, out of every fit and never a misfit; ``typical_px``: the residual of a dot off by
    the photo's noise alone (the least a neighbour's residual is taken to be); ``lens``: the
    photo's (:func:`_fit_lens`) or None."""
    cand = (res > floor_px) & ~out
    if not cand.any():
        return cand, res
    fitting = ~(cand | out)
    res2 = _local_fit(G, fitting.astype(float), lens)[0]
    R, C = G.shape[:2]
    lone = np.zeros(R * C, bool)
    for k in np.flatnonzero(cand):
        r, c = divmod(int(k), C)
        nb = [
            (r + i) * C + c + j
            for i in (-1, 0, 1)
            for j in (-1, 0, 1)
            if (i or j) and 0 <= r + i < R and 0 <= c + j < C and fitting[(r + i) * C + c + j]
        ]
        if len(nb) >= 2:  # fewer than 2 neighbours that fit: its region misfits alike, it is not alone
            lone[k] = res2[k] > ISOLATED_RATIO * max(float(np.median(res2[nb])), typical_px)
    return lone, res2


def _spacing(G: np.ndarray) -> np.ndarray:
    """Local dot spacing (R*C,) px: the shorter of the distances to the next dot along rows and
    along columns (one-sided at the grid's edges)."""
    R, C = G.shape[:2]
    dc = np.sqrt(((G[:, 1:] - G[:, :-1]) ** 2).sum(axis=2))  # (R, C-1)
    dr = np.sqrt(((G[1:] - G[:-1]) ** 2).sum(axis=2))  # (R-1, C)
    out = np.full((R, C), np.inf)
    out[:, :-1] = dc
    out[:, 1:] = np.minimum(out[:, 1:], dc)
    out[:-1] = np.minimum(out[:-1], dr)
    out[1:] = np.minimum(out[1:], dr)
    return out.ravel()


def _cells_consistent(G: np.ndarray) -> bool:
    """All cells convex with one orientation (no fold or twist in the grid)."""
    a, b = G[:-1, :-1], G[:-1, 1:]
    c, d = G[1:, 1:], G[1:, :-1]
    quad = [a, b, c, d]
    signs = []
    for k in range(4):
        p, q, r = quad[k], quad[(k + 1) % 4], quad[(k + 2) % 4]
        e1, e2 = q - p, r - q
        signs.append(np.sign(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]))
    s = np.stack(signs)
    return bool(np.all(s == s.flat[0]) and s.flat[0] != 0)


def _strong_extra_mask(cands: _Candidates, L: _Lattice, inwin: np.ndarray) -> np.ndarray:
    """Which lattice members outside the window look like more dots of the grid (bool, one per
    extra, in the order of ``np.nonzero(~inwin)``): :func:`_strong_extra_masks` for one window."""
    return _strong_extra_masks(cands, [(L, inwin)])[0]


def _strong_extra_masks(cands: _Candidates, windows: list) -> list:
    """:func:`_strong_extra_mask` for several windows ``[(lattice, inwin), ...]`` at once: one
    bool array per window (one per extra, in the order of ``np.nonzero(~inwin)``).

    An extra is a dot (not clutter that happens to sit near a lattice position) when all hold:
    it sits on the lattice (within 8 % of the spacing of the position predicted by the grid's
    nearby dots), its size matches the grid's dots (area / cell area within x0.7..1.4 of their
    median), its contrast is at least 60 % of theirs and its surround is the board (as dark, or
    as light, as the surround of the nearest grid dots, within 4 robust sigmas); and, for the
    extras passing those, its extents in the grid's rectified frame match the grid dots'
    (:func:`_rectified_extents`). The rectified reads of every window (its grid dots, the
    reference, and its candidate extras) go through one call: each read is its own row there,
    so a window's answer is the one it would get alone, and a photo with a larger lattice than
    the grid (several full windows, each tested) pays one call's overhead instead of two per
    window.
    """
    out: list = []
    reads = []  # (window index, strong, cand, homographies (K, 3, 3), lattice points (K, 2), n_ref)
    for w, (L, inwin) in enumerate(windows):
        strong, shape_read = _strong_extra_cheap(cands, L, inwin)
        out.append(strong)
        if shape_read is not None:
            reads.append((w,) + shape_read)
    if not reads:
        return out
    H_all = np.concatenate([np.concatenate([r[2], r[3]]) for r in reads])
    lat_all = np.concatenate([np.concatenate([r[4], r[5]]) for r in reads])
    ext, off, kurt, _, _ = _rectified_extents(cands.prep.g, H_all, lat_all, cands.polarity, cands.sigma)
    start = 0
    for w, cand, _Hg, _He, glat, _elat in reads:
        n_ref, n_c = len(glat), len(cand)
        g = slice(start, start + n_ref)
        e = slice(start + n_ref, start + n_ref + n_c)
        start += n_ref + n_c
        ref_ext, ref_kurt = _nanmedian(ext[g]), _nanmedian(kurt[g])
        with np.errstate(invalid="ignore", divide="ignore"):
            same = (
                np.all(np.abs(np.log(ext[e] / ref_ext)) <= np.log(1.25), axis=1)
                & np.all(np.abs(off[e]) <= 0.05, axis=1)
                & np.all(np.abs(kurt[e] - ref_kurt) <= 0.12, axis=1)
            )
        out[w][cand] = same
    return out


def _strong_extra_cheap(cands: _Candidates, L: _Lattice, inwin: np.ndarray):
    """The tests of :func:`_strong_extra_masks` that need no image read, for one window:
    (strong (E,) bool, the shape test's read or None). The read is (indices of the extras still
    strong, the grid dots' Gaussian-weighted homographies (G, 3, 3), the extras' (K, 3, 3), the
    grid dots' lattice points (G, 2), the extras' (K, 2)); None when no extra passes."""
    gsel, esel = np.nonzero(inwin)[0], np.nonzero(~inwin)[0]
    if len(esel) == 0:
        return np.zeros(0, bool), None
    gidx, eidx = L.idx[gsel], L.idx[esel]
    glat = L.rc[gsel][:, ::-1].astype(float)  # (c, r)
    elat = L.rc[esel][:, ::-1].astype(float)
    gpts = cands.xy[gidx]
    d2 = ((elat[:, None, :] - glat[None, :, :]) ** 2).sum(axis=2)
    # one batched fit (each row its own solve) of the three sets of weights over the grid dots:
    # Gaussian around each extra, uniform (the whole window), Gaussian around each grid dot
    nE, nG = len(elat), len(glat)
    Wall = np.empty((nE + 1 + nG, nG))
    Wall[:nE] = np.exp(-d2 / (2 * 1.5**2))
    Wall[nE] = 1.0
    Wall[nE + 1 :] = np.exp(-((glat[:, None, :] - glat[None, :, :]) ** 2).sum(axis=2) / (2 * 1.5**2))
    Hall = _fit_homographies(glat, gpts, Wall)
    H, Hg_all = Hall[:nE], Hall[nE + 1 :]
    with np.errstate(invalid="ignore", over="ignore"):
        pr = _apply(H, np.stack([elat, elat + [1.0, 0.0], elat + [0.0, 1.0]], axis=1))
        e1, e2 = pr[:, 1] - pr[:, 0], pr[:, 2] - pr[:, 0]
        spacing = np.minimum(_norm(e1, axis=1), _norm(e2, axis=1))
        cell_e = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        on_lattice = _norm(pr[:, 0] - cands.xy[eidx], axis=1) <= 0.08 * spacing
    # the grid dots' own area / cell ratio (cells from a homography over the whole window)
    Hg = np.repeat(Hall[nE : nE + 1], nG, axis=0)
    pg = _apply(Hg, np.stack([glat, glat + [1.0, 0.0], glat + [0.0, 1.0]], axis=1))
    f1, f2 = pg[:, 1] - pg[:, 0], pg[:, 2] - pg[:, 0]
    cell_g = np.abs(f1[:, 0] * f2[:, 1] - f1[:, 1] * f2[:, 0])
    rho = _median(cands.area[gidx] / cell_g)
    with np.errstate(divide="ignore", invalid="ignore"):
        size_ok = np.abs(np.log(cands.area[eidx] / (rho * cell_e))) <= np.log(1.4)
    gi, go = cands.inner[gidx], cands.outer[gidx]
    contrast = _median(gi - go)
    bright_ok = (cands.inner[eidx] - cands.outer[eidx]) >= 0.6 * contrast
    # surround: compared with the 3 nearest grid dots (lighting varies across the photo)
    near = np.argsort(d2, axis=1)[:, :3]
    ref = _median(go[near], axis=1)
    spread = max(1.4826 * _median(np.abs(go - _median(go))), 2.0 * cands.sigma, 0.03 * abs(contrast))
    board_ok = np.abs(cands.outer[eidx] - ref) <= 4.0 * spread
    strong = on_lattice & size_ok & bright_ok & board_ok
    if not strong.any():
        return strong, None
    # shape: the extents of the region in the grid's rectified frame must match the dots'
    # (clutter of about the right size and place is rarely a square of the right size)
    cand = np.nonzero(strong)[0]
    return strong, (cand, Hg_all, H[cand], glat, elat[cand])


@functools.lru_cache(maxsize=256)
def _continuation_layout(R: int, C: int):
    """The positions :func:`_grid_continues` reads for an R x C grid (they depend on the size
    only): the sides' names and their positions one step beyond, (c, r) each; all positions
    (K, 2), the grid's outer dots (the reference) first; their count; and the Gaussian weights
    (K, R*C) (sigma 1.5 lattice units) of the homography read at each."""
    lat = _grid_lattice(R, C)
    sides = (("first-row", C), ("last-row", C), ("first-column", R), ("last-column", R))
    ext_lat = np.array(
        [(c, -1) for c in range(C)]
        + [(c, R) for c in range(C)]
        + [(-1, r) for r in range(R)]
        + [(C, r) for r in range(R)],
        float,
    )
    edge = (lat[:, 0] == 0) | (lat[:, 1] == 0) | (lat[:, 0] == C - 1) | (lat[:, 1] == R - 1)
    allat = np.concatenate([lat[edge], ext_lat])
    d2 = ((allat[:, None, :] - lat[None, :, :]) ** 2).sum(axis=2)
    Wt = np.exp(-d2 / (2 * 1.5**2))
    for a in (allat, Wt):
        a.setflags(write=False)
    return sides, allat, int(edge.sum()), Wt


def _continuing_side(
    img: np.ndarray, G: np.ndarray, polarity: str, sigma: float, min_count: int = 2, min_surround: float = 0.3
) -> str | None:
    """Does the lattice go on past a side of the grid? The one test for "a dot beyond the edge".

    The grid's homography (Gaussian-weighted to the nearest dots, so distortion is followed) is
    extrapolated one step past each side and the image is read in the rectified frame there
    (:func:`_rectified_extents`). A position holds a further dot only when it is a dot like the
    grid's own: contrast >= 40 % of theirs, extents within x0.7 .. x1.4 (dot-sized), marginal
    kurtosis within 0.3 and centred to 0.15 of a cell (dot-shaped), and board around it: on
    the side facing the grid and on one of the two sides along the grid's edge (the side
    facing away may be the board's own edge), the surround's log ratio (board / dot level, of
    :func:`_rectified_extents`) at least ``min_surround`` (0.3) of the grid dots' median: dark
    wood or a dark object beyond a sheet's edge, or a light floor beyond a dark tile, run
    along the edge and continue the level of the region at the lattice position on both sides
    along it (measured on the photos of tests/data/real_photos: the smallest side <= 0.34
    there, >= 0.9 on the grid's dots; >= 0.5 on true continuations under 2.5 px blur or 55 %
    shadows). A side is
    continued when at least half (and ``min_count``) of its positions that lie inside the image
    hold a dot. Returns the side's name or None.

    Args:
        img: float32 (H, W) image in [0, 1] at the resolution of ``G``.
        G: (R, C, 2) dot centres, px.
        polarity: "light" or "dark".
        sigma: noise std of ``img``.
        min_count: dots a side needs at least.
        min_surround: the surround test's fraction (0 turns it off).
    """
    R, C = G.shape[:2]
    h, w = img.shape
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    sides, allat, nref, Wt = _continuation_layout(R, C)
    H = _fit_homographies(lat, pts, Wt)
    with np.errstate(invalid="ignore", over="ignore"):
        corners = _apply(H, allat[:, None, :] + 0.5 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)[None])
    inside = (
        np.all(np.isfinite(corners), axis=(1, 2))
        & (corners[..., 0].min(axis=1) >= 0)
        & (corners[..., 1].min(axis=1) >= 0)
        & (corners[..., 0].max(axis=1) <= w - 1)
        & (corners[..., 1].max(axis=1) <= h - 1)
    )
    ext, off, kurt, con, sur = _rectified_extents(img, H, allat, polarity, sigma)
    g_ext, g_con = _nanmedian(ext[:nref]), _nanmedian(con[:nref])
    g_kurt, g_sur = _nanmedian(kurt[:nref]), _nanmedian(sur[:nref].min(axis=1))
    if not (g_con > 0) or not np.all(np.isfinite(g_ext)) or not (g_sur > 0):
        return None
    # per position beyond a side: (the side facing the grid, the two along the edge), in the
    # order of ``sides`` (first row, last row, first column, last column) and of the surround's
    # columns (c < 0, c > 0, r < 0, r > 0)
    facing = np.concatenate([np.full(C, 3), np.full(C, 2), np.full(R, 1), np.full(R, 0)])
    along = np.concatenate([np.tile([0, 1], (2 * C, 1)), np.tile([2, 3], (2 * R, 1))])
    k = np.arange(len(facing))
    beyond = sur[nref:]
    sur_b = np.minimum(beyond[k, facing], np.maximum(beyond[k, along[:, 0]], beyond[k, along[:, 1]]))
    surround_ok = np.concatenate([np.ones(nref, bool), sur_b >= min_surround * g_sur])
    with np.errstate(invalid="ignore", divide="ignore"):
        dotlike = (
            (con >= 0.4 * g_con)
            & np.all((ext >= 0.7 * g_ext) & (ext <= 1.4 * g_ext), axis=1)
            & np.all(np.abs(off) <= 0.15, axis=1)
            & np.all(np.abs(kurt - g_kurt) <= 0.3, axis=1)
            & surround_ok
        )
    start = nref
    for name, count in sides:
        sl = slice(start, start + count)
        start += count
        ins = inside[sl]
        if dotlike[sl][ins].sum() >= max(min_count, 0.5 * ins.sum()):
            return name
    return None


def _grid_continues(img: np.ndarray, G: np.ndarray, polarity: str, sigma: float) -> str | None:
    """:func:`_continuing_side` on the refined centres at full resolution (two dots at least)."""
    return _continuing_side(img, G, polarity, sigma, min_count=2)
