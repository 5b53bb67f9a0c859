"""Grid finder, step 5 and the extras of step 3: is the grid the target's, and alone?

The camera-model fit (a homography plus Tsai's radial term), the cells' orientation, and the
tests for dots beyond the grid's edges or lattice members outside it that look like the grid's
own dots. See :mod:`core.detect.grid_finder`, steps 3 and 5.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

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


def _radial_homography_residuals(
    G: np.ndarray,
    centre_px: tuple[float, float],
    radius_px: float,
    weights: np.ndarray | None = None,
    return_pred: bool = False,
):
    """Residuals (R*C,) px of a grid against a homography plus Tsai's radial term.

    The model of the camera: undistorted u = c + (p - c)(1 + lam |p - c|^2 / radius^2) (Tsai's
    X_u = X_d (1 + kappa1 r_d^2) in normalised pixels, c = the image centre) is a homography of
    the lattice. lam is found by golden-section search on the (weighted) DLT residual (skipped
    when the plain homography already fits to 0.05 px); residuals are mapped back to
    distorted pixels. ``weights`` (R*C,) leave dots out of the fit (0) without losing their
    residuals. Returns (residuals (R*C,) px, lam) and, with ``return_pred``, the model's
    positions (R*C, 2) in distorted px.
    """
    R, C = G.shape[:2]
    lat = _grid_lattice(R, C)
    p = G.reshape(-1, 2).astype(float)
    c = np.asarray(centre_px, float)
    d = p - c
    r2 = (d**2).sum(axis=1) / radius_px**2
    wts = (np.ones(len(p)) if weights is None else np.asarray(weights, float))[None]

    def model(lam):
        s = 1.0 + lam * r2
        u = c + d * s[:, None]
        H = _fit_homographies(lat, u, wts)
        pred = _apply(np.repeat(H, len(p), axis=0), lat)
        return _norm(pred - u, axis=1) / np.maximum(np.abs(s), 1e-6), pred

    def cost(lam):
        r, _ = model(lam)
        return float(np.sum(wts[0] * r**2))

    base, base_pred = model(0.0)
    lam = 0.0
    if len(p) >= 6 and np.max(base * (wts[0] > 0)) >= 0.05:
        lo, hi = -0.6, 0.6
        gr = (np.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - gr * (hi - lo), lo + gr * (hi - lo)
        fa, fb = cost(a), cost(b)
        for _ in range(22):
            if fa < fb:
                hi, b, fb = b, a, fa
                a = hi - gr * (hi - lo)
                fa = cost(a)
            else:
                lo, a, fa = a, b, fb
                b = lo + gr * (hi - lo)
                fb = cost(b)
        lam = 0.5 * (lo + hi)
        if cost(lam) >= cost(0.0):
            lam = 0.0
    res, pred_u = model(lam) if lam else (base, base_pred)
    if not return_pred:
        return res, lam
    # undistorted prediction -> distorted px: r_u = r_d (1 + lam r_d^2 / radius^2), Newton
    du = pred_u - c
    ru = _norm(du, axis=1) / radius_px
    rd = ru.copy()
    for _ in range(8):
        rd = rd - (rd * (1.0 + lam * rd**2) - ru) / (1.0 + 3.0 * lam * rd**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(ru > 1e-12, rd / ru, 1.0)
    return res, lam, c + du * scale[:, None]


def _model_misfits(G: np.ndarray, centre_px, radius_px: float, limit_px: np.ndarray, max_bad: int):
    """The dots (bool (R*C,)) off the grid's camera model: worst first, each misfit is left out
    of the fit of :func:`_radial_homography_residuals` (one lost dot bends a fit over all of
    them past the limit of several good ones) until the others fit to ``limit_px`` (R*C,).
    Returns None when more than ``max_bad`` dots would have to be left out, else (misfits,
    the residuals (R*C,) px of the fit over all dots when none was left out, else None)."""
    n = G.shape[0] * G.shape[1]
    wts = np.ones(n)
    for _ in range(max_bad + 1):
        res, _ = _radial_homography_residuals(G, centre_px, radius_px, weights=None if wts.all() else wts)
        ratio = np.where(wts > 0, res / limit_px, 0.0)
        k = int(np.argmax(ratio))
        if not ratio[k] > 1.0:
            if (wts == 0).any():
                return (res > limit_px) & (wts == 0), None
            return np.zeros(n, bool), res
        if np.count_nonzero(wts == 0) >= max_bad:
            return None
        wts[k] = 0.0
    return None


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
    extra, in the order of ``np.nonzero(~inwin)``).

    An extra is a dot (not clutter that happens to sit near a lattice position) when all hold:
    it sits on the lattice (within 8 % of the spacing of the position predicted by the grid's
    nearby dots), its size matches the grid's dots (area / cell area within x0.7..1.4 of their
    median), its contrast is at least 60 % of theirs and its surround is the board (as dark, or
    as light, as the surround of the nearest grid dots, within 4 robust sigmas).
    """
    gsel, esel = np.nonzero(inwin)[0], np.nonzero(~inwin)[0]
    if len(esel) == 0:
        return np.zeros(0, bool)
    gidx, eidx = L.idx[gsel], L.idx[esel]
    glat = L.rc[gsel][:, ::-1].astype(float)  # (c, r)
    elat = L.rc[esel][:, ::-1].astype(float)
    gpts = cands.xy[gidx]
    d2 = ((elat[:, None, :] - glat[None, :, :]) ** 2).sum(axis=2)
    W = np.exp(-d2 / (2 * 1.5**2))
    H = _fit_homographies(glat, gpts, W)
    with np.errstate(invalid="ignore", over="ignore"):
        pr = _apply(H, np.stack([elat, elat + [1.0, 0.0], elat + [0.0, 1.0]], axis=1))
        e1, e2 = pr[:, 1] - pr[:, 0], pr[:, 2] - pr[:, 0]
        spacing = np.minimum(_norm(e1, axis=1), _norm(e2, axis=1))
        cell_e = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        on_lattice = _norm(pr[:, 0] - cands.xy[eidx], axis=1) <= 0.08 * spacing
    # the grid dots' own area / cell ratio (cells from a homography over the whole window)
    Hg = _fit_homographies(glat, gpts, np.ones((1, len(glat))))[0]
    Hg = np.repeat(Hg[None], len(glat), axis=0)
    pg = _apply(Hg, np.stack([glat, glat + [1.0, 0.0], glat + [0.0, 1.0]], axis=1))
    f1, f2 = pg[:, 1] - pg[:, 0], pg[:, 2] - pg[:, 0]
    cell_g = np.abs(f1[:, 0] * f2[:, 1] - f1[:, 1] * f2[:, 0])
    rho = np.median(cands.area[gidx] / cell_g)
    with np.errstate(divide="ignore", invalid="ignore"):
        size_ok = np.abs(np.log(cands.area[eidx] / (rho * cell_e))) <= np.log(1.4)
    gi, go = cands.inner[gidx], cands.outer[gidx]
    contrast = np.median(gi - go)
    bright_ok = (cands.inner[eidx] - cands.outer[eidx]) >= 0.6 * contrast
    # surround: compared with the 3 nearest grid dots (lighting varies across the photo)
    near = np.argsort(d2, axis=1)[:, :3]
    ref = np.median(go[near], axis=1)
    spread = max(1.4826 * np.median(np.abs(go - np.median(go))), 2.0 * cands.sigma, 0.03 * abs(contrast))
    board_ok = np.abs(cands.outer[eidx] - ref) <= 4.0 * spread
    strong = on_lattice & size_ok & bright_ok & board_ok
    if strong.any():
        # shape: the extents of the region in the grid's rectified frame must match the dots'
        # (clutter of about the right size and place is rarely a square of the right size)
        Hg_all = _fit_homographies(
            glat, gpts, np.exp(-((glat[:, None, :] - glat[None, :, :]) ** 2).sum(axis=2) / (2 * 1.5**2))
        )
        g_ext, _, g_kurt, _ = _rectified_extents(cands.prep.g, Hg_all, glat, cands.polarity, cands.sigma)
        ref_ext, ref_kurt = _nanmedian(g_ext), _nanmedian(g_kurt)
        cand = np.nonzero(strong)[0]
        e_ext, e_off, e_kurt, _ = _rectified_extents(cands.prep.g, H[cand], elat[cand], cands.polarity, cands.sigma)
        with np.errstate(invalid="ignore", divide="ignore"):
            same = (
                np.all(np.abs(np.log(e_ext / ref_ext)) <= np.log(1.25), axis=1)
                & np.all(np.abs(e_off) <= 0.05, axis=1)
                & np.all(np.abs(e_kurt - ref_kurt) <= 0.12, axis=1)
            )
        strong[cand] = same
    return strong


@functools.lru_cache(maxsize=256)
def _beyond_layout(R: int, C: int) -> np.ndarray:
    """(R*C + 2 (R + C), 2) lattice positions (c, r) :func:`_dot_beyond_edges` measures: the
    grid's dots, then one step beyond its first row, last row, first and last column."""
    ext = np.array(
        [(c, -1) for c in range(C)]
        + [(c, R) for c in range(C)]
        + [(-1, r) for r in range(R)]
        + [(C, r) for r in range(R)],
        float,
    )
    out = np.concatenate([_grid_lattice(R, C), ext])
    out.setflags(write=False)
    return out


def _dot_beyond_edges(cands: _Candidates, work: np.ndarray, G: np.ndarray, grid_pts: np.ndarray) -> str | None:
    """Is there a dot-like bright (polarity-wise) spot on board one step beyond a grid edge?

    Uses the integral image: the mean in a box of ~0.3 cell at the predicted position against
    a ring of ~0.3 cell around it, compared with the same measure on the grid's own dots.
    """
    R, C = G.shape[:2]
    h, w = cands.shape
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    Wt = np.ones((1, len(lat)))
    Hg = _fit_homographies(lat, pts, Wt)[0]

    def measure(latpts):
        latpts = np.asarray(latpts, float)
        Hr = np.repeat(Hg[None], len(latpts), 0)
        pr = _apply(Hr, np.stack([latpts, latpts + [1.0, 0.0], latpts + [0.0, 1.0]], axis=1))
        p, p10, p01 = pr[:, 0], pr[:, 1], pr[:, 2]
        sp = np.minimum(_norm(p10 - p, axis=1), _norm(p01 - p, axis=1))
        r_in = np.maximum(1, (0.12 * sp)).astype(np.int64)
        r_out = np.maximum(r_in + 1, (0.3 * sp)).astype(np.int64)
        ok = np.all(np.isfinite(p), axis=1)
        px = np.where(ok, p[:, 0], -1e9)
        py = np.where(ok, p[:, 1], -1e9)
        cx, cy = np.rint(px).astype(np.int64), np.rint(py).astype(np.int64)
        inside = ok & (cx - r_out >= 0) & (cy - r_out >= 0) & (cx + r_out + 1 <= w) & (cy + r_out + 1 <= h)
        vin = np.full(len(p), np.nan)
        vout = np.full(len(p), np.nan)
        if inside.any():
            i = np.nonzero(inside)[0]
            a_in = cands._box(cx[i] - r_in[i], cy[i] - r_in[i], cx[i] + r_in[i] + 1, cy[i] + r_in[i] + 1)
            n_in = (2 * r_in[i] + 1) ** 2
            a_out = cands._box(cx[i] - r_out[i], cy[i] - r_out[i], cx[i] + r_out[i] + 1, cy[i] + r_out[i] + 1)
            n_out = (2 * r_out[i] + 1) ** 2 - n_in
            vin[i] = a_in / n_in
            vout[i] = (a_out - a_in) / n_out
        return vin, vout

    sides, _, _, _ = _continuation_layout(R, C)
    allpts = _beyond_layout(R, C)
    vin_all, vout_all = measure(allpts)
    gin, gout = vin_all[: len(lat)], vout_all[: len(lat)]
    good = np.isfinite(gin)
    if good.sum() < 3:
        return None
    contrast = _median(gin[good] - gout[good])
    board = _median(gout[good])
    if not contrast > 0:
        return None
    start = len(lat)
    for name, count in sides:
        vin, vout = vin_all[start : start + count], vout_all[start : start + count]
        start += count
        m = np.isfinite(vin)
        if not m.any():
            continue
        is_dot = ((vin[m] - vout[m]) >= 0.5 * contrast) & (np.abs(vout[m] - board) <= 0.25 * contrast)
        if is_dot.sum() >= max(1, 0.5 * m.sum()):
            return name
    return None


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


def _grid_continues(img: np.ndarray, G: np.ndarray, polarity: str, sigma: float) -> str | None:
    """Does the lattice go on past a side of the grid? (full resolution, refined centres)

    The grid's homography (Gaussian-weighted to the nearest dots, so distortion is followed) is
    extrapolated one step past each side and the image is read in the rectified frame there
    (:func:`_rectified_extents`). A side is continued when at least half (and two) of its
    positions that lie inside the image hold a region like the grid's dots: contrast >= 40 % of
    theirs, extents within x0.7 .. x1.4, marginal kurtosis within 0.3 and centred to 0.15 of a
    cell. Returns the side's name or None.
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
    ext, off, kurt, con = _rectified_extents(img, H, allat, polarity, sigma)
    g_ext, g_con = _nanmedian(ext[:nref]), _nanmedian(con[:nref])
    g_kurt = _nanmedian(kurt[:nref])
    if not (g_con > 0) or not np.all(np.isfinite(g_ext)):
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        dotlike = (
            (con >= 0.4 * g_con)
            & np.all((ext >= 0.7 * g_ext) & (ext <= 1.4 * g_ext), axis=1)
            & np.all(np.abs(off) <= 0.15, axis=1)
            & np.all(np.abs(kurt - g_kurt) <= 0.3, axis=1)
        )
    start = nref
    for name, count in sides:
        sl = slice(start, start + count)
        start += count
        ins = inside[sl]
        if dotlike[sl][ins].sum() >= max(2, 0.5 * ins.sum()):
            return name
    return None
