"""The production grid finder's driver: scales, polarities, levels, and the finish.

:func:`_production_find` runs steps 0-3 over working scales and polarities; :func:`_finish`
refines, verifies and orders a found grid (steps 4-5). See :mod:`core.detect.grid_finder`.
"""

from __future__ import annotations

import cv2
import numpy as np

from .candidates import (
    _LEVELS,
    _SECOND_LEVELS,
    _Candidates,
    _derive_area_range,
    _equalised_u8,
    _expected_ratio_range,
    _Gray,
    _Prep,
)
from .detection import GridDetection, GridFinderOptions, _order_with_perm, _result
from .lattice import _complete_partial, _holed_grid, _lattice_decision, _seed_score
from .numerics import _median, _norm
from .refine import _REFINE_SETTLE_PX, _refine_pyramid
from .verify import (
    LENS_NOISE_PX,
    _cells_consistent,
    _fit_lens,
    _grid_continues,
    _isolated_misfits,
    _Lens,
    _lens_behind_misfits,
    _local_fit,
    _local_misfits,
    _replace_outliers,
    _spacing,
)

#: ... and, before the threshold levels run out, one holding at least this fraction.
_COMPLETE_EARLY_FRAC = 0.8
#: After refinement, a dot is restarted from its neighbours' prediction (and the grid refined
#: again) when it is off that prediction by more than this many times the misfit limit
#: (``max_residual_px``, ``max_residual_frac`` of the spacing): through a wide lens the 3 x 3
#: block's own prediction error reaches the limit on correct dots (5 of the 26 real photos of
#: tests/data/real_photos, 2.2-2.8 px at 2.4-2.6 px, where the second refinement moved no dot
#: by more than 0.05 px and cost a fifth of those photos' time); a dot the refinement lost is
#: off by several times the limit (the one restart on the benchmark's synthetic photos, on
#: low_contrast: 5.3 and 4.3 px at a limit of 1.0 px).
#: Dots between the two are left to verification (flagged doubtful beyond the limit).
_RESTART_LIMIT_FACTOR = 2.0
#: A dot off its neighbours by more than the topology tolerance but less than this fraction of the
#: spacing, left out of their fits while they fit, is a lone misfit (a dot partly hidden) ...
LONE_MISFIT_MAX_FRAC = 1.0 / 3.0
#: ... while the grid has at most one such dot in this many (and at least one): doubtful, not refused.
LONE_MISFIT_SHARE = 8
#: The std (a fraction of the local dot spacing) of a dot the refinement could not read whole:
#: its coarse centre, 2-5 px off on a 95 px spacing in the cut rows measured (bench/aim_tolerance.py).
_UNREAD_SIGMA_FRAC = 0.05


def _refused(
    rows, cols, reason, t0, pol, n_candidates, thresholds, n_dots_found, diag_common, **extra
) -> GridDetection:
    """A :class:`GridDetection` that found no grid: the reason and the search's diagnostics."""
    return _result(
        False,
        rows,
        cols,
        None,
        None,
        reason,
        t0,
        polarity=pol,
        n_candidates=n_candidates,
        thresholds=thresholds,
        n_dots_found=n_dots_found,
        **extra,
        **diag_common,
    )


def _production_find(gray: _Gray, rows: int, cols: int, options: GridFinderOptions, t0: float):
    """Coarse to fine over working scales: the first at most ``max_work_side_px`` wide (photos
    up to 1 MP start at half size: 4x fewer pixels, and box averaging halves the noise), then
    finer ones while the grid is not found (small dots may vanish when downscaled)."""
    H, W = gray.shape
    scale = max(1.0, max(H, W) / float(options.max_work_side_px))
    if options.dot_size_range_px is not None:
        scale = max(1.0, min(scale, options.dot_size_range_px[0] / 4.0))
    elif scale < 2.0 and min(H, W) >= 360:
        scale = 2.0
    attempts = [scale]
    while attempts[-1] > 1.0:
        attempts.append(max(1.0, attempts[-1] / 2.5 if attempts[-1] > 2.5 else 1.0))
    best_fail = None
    holes: list[dict] | None = [] if options.max_missing > 0 else None
    for i, s in enumerate(attempts):
        res = _production_at_scale(
            gray, rows, cols, options, t0, s, second_chance=(i == len(attempts) - 1), holes=holes
        )
        if res.found or (res.reason or "").startswith("several"):
            return res
        if best_fail is None or res.diagnostics.n_dots_found > best_fail.diagnostics.n_dots_found:
            best_fail = res
    if holes:
        # no whole grid at any scale: a lattice of the grid's extent with a few dots missing
        res = _finish_with_holes(gray, rows, cols, options, t0, holes)
        if res is not None:
            return res
    return _result(
        False,
        rows,
        cols,
        None,
        None,
        best_fail.reason,  # type: ignore[union-attr]  # attempts is never empty
        t0,
        **{
            k: getattr(best_fail.diagnostics, k)  # type: ignore[union-attr]  # attempts is never empty
            for k in (
                "method",
                "polarity",
                "n_candidates",
                "thresholds",
                "work_scale",
                "dot_area_range_px",
                "n_dots_found",
                "residual_rms_px",
                "partial_points_px",
            )
        },
    )


def _finish_with_holes(gray, rows, cols, options, t0, holes: list[dict]) -> GridDetection | None:
    """The first of the partial lattices ``holes`` (most dots first, coarser scale first) that
    :func:`core.detect.lattice._holed_grid` takes as the grid and :func:`_finish` verifies, or
    None (the photo keeps its refusal)."""
    dot_half = float(np.max(options.target.dot_half_extents_lattice))
    for h in sorted(holes, key=lambda h: -h["n"]):
        sx, sy = h["sx"], h["sy"]
        comp = _holed_grid(gray, h["cands"], h["outcome"], rows, cols, sx, sy, options.max_missing, dot_half)
        if comp is None:
            continue
        G = comp["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
        res = _finish(
            gray, G, rows, cols, h["pol"], options, t0, h["cands"], h["diag"], missing=comp["missing"], cut=comp["cut"]
        )
        if res.found:
            return res
    return None


def _production_at_scale(
    gray, rows, cols, options, t0, scale, second_chance: bool = True, holes: list[dict] | None = None
):
    """One working scale of :func:`_production_find`; ``holes`` (when not None) collects the
    partial lattices that fit the grid's size, for :func:`_finish_with_holes`."""
    H, W = gray.shape
    if scale > 1.0:
        work = gray.resized((max(1, int(round(W / scale))), max(1, int(round(H / scale)))))
        sx, sy = W / work.shape[1], H / work.shape[0]
    else:
        work, sx, sy = gray.full(), 1.0, 1.0
    area_range = (
        _derive_area_range(work.shape, rows, cols, 1.0, options)
        if options.dot_size_range_px is None
        else _derive_area_range(work.shape, rows, cols, (sx + sy) / 2, options)
    )
    ratio_range = _expected_ratio_range(options.target)
    diag_common = dict(
        method="production",
        work_scale=float((sx + sy) / 2),
        dot_area_range_px=(float(area_range[0] * sx * sy), float(area_range[1] * sx * sy)),
    )

    def not_found(reason: str, pol: str, search: tuple[int, tuple], n_dots_found: int, **extra) -> GridDetection:
        """The photo refused before a grid was located: why, with the search's diagnostics
        (``search``: candidates found, threshold levels tried)."""
        return _refused(rows, cols, reason, t0, pol, *search, n_dots_found, diag_common, **extra)

    prep = _Prep(work)
    tm = options.threshold_method
    if options.polarity != "auto":
        order = [options.polarity]
    else:
        order = [options.target.dot_polarity if options.target.dot_polarity in ("light", "dark") else "light"]
        order.append("dark" if order[0] == "light" else "light")

    def start(pol):
        """Candidates of the first level (or the single threshold) and the remaining levels."""
        c = _Candidates(prep, pol, area_range)
        if tm in ("otsu", "fixed"):
            eq = _equalised_u8(work if pol == "light" else 1.0 - work)
            if tm == "otsu":
                thr, b = cv2.threshold(eq, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
                thr = thr / 255.0
            else:
                thr = float(options.threshold)
                b = (eq > thr * 255.0).astype(np.uint8)
            c.add_level(thr, binary=b)
            return c, []
        c.add_level(_LEVELS[0])
        return c, list(_LEVELS[1:])

    state = {order[0]: start(order[0])}
    first_outcome = _lattice_decision(state[order[0]][0], rows, cols, ratio_range, work)
    outcomes = {order[0]: first_outcome}
    evident = (
        first_outcome["status"] == "partial"
        and first_outcome.get("fits", False)
        and first_outcome["n"] >= 0.5 * rows * cols
    )
    if len(order) == 2 and first_outcome["status"] not in ("found", "ambiguous") and not evident:
        # the target's polarity gave no grid at its first level: probe the other one and go on
        # with whichever shows more lattice seeds (not when its first level already shows half
        # the grid's lattice: the other polarity is still searched if this one fails)
        state[order[1]] = start(order[1])
        if _seed_score(state[order[1]][0], ratio_range) > _seed_score(state[order[0]][0], ratio_range):
            order = order[::-1]
    best = None  # best failure: (n_dots, reason, polarity, n_cand, levels, partial)
    for pol in order:
        cands, schedule = state[pol] if pol in state else start(pol)
        outcome = outcomes.get(pol)
        best_partial = None
        early_tries = 0
        while True:
            if outcome is None:
                outcome = _lattice_decision(cands, rows, cols, ratio_range, work)
            if outcome["status"] in ("found", "ambiguous"):
                break
            if outcome["status"] == "partial" and (
                best_partial is None
                or (outcome.get("fits", False), outcome["n"]) > (best_partial.get("fits", False), best_partial["n"])
            ):
                best_partial = outcome
            if (
                schedule
                and early_tries < 2
                and outcome["status"] == "partial"
                and outcome.get("fits", False)
                and outcome["n"] >= _COMPLETE_EARLY_FRAC * rows * cols
            ):
                # a few dots short of the grid: reading the photo at their positions is cheaper
                # than the next level, and a completion that fails verification costs nothing
                # but time (the schedule goes on)
                early_tries += 1
                comp = _complete_partial(gray, cands, outcome, rows, cols, sx, sy)
                if comp is not None and comp["status"] == "found":
                    G = comp["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
                    res = _finish(gray, G, rows, cols, pol, options, t0, cands, diag_common)
                    if res.found or (res.reason or "").startswith("several"):
                        return res
            if not schedule:
                outcome = best_partial or outcome
                if outcome["status"] == "partial" and outcome.get("fits", False):
                    outcome = _complete_partial(gray, cands, outcome, rows, cols, sx, sy) or outcome
                break
            cands.add_level(schedule.pop(0))
            outcome = None
        if holes is not None and outcome["status"] == "partial" and outcome.get("fits", False):
            holes.append(dict(n=outcome["n"], pol=pol, cands=cands, outcome=outcome, sx=sx, sy=sy, diag=diag_common))
        if outcome["status"] == "found":
            G = outcome["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
            res = _finish(gray, G, rows, cols, pol, options, t0, cands, diag_common)
            if res.found or (res.reason or "").startswith("several"):
                return res
            outcome = {
                "status": "fail",
                "n": rows * cols,
                "reason": res.reason,
                "partial": res.diagnostics.partial_points_px,
            }
        if outcome["status"] == "ambiguous":
            return not_found(outcome["reason"], pol, (len(cands), tuple(cands.levels)), outcome["n"])
        partial = outcome.get("partial")
        if partial is not None and outcome["status"] != "fail":
            partial = partial * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
        cands.lattice_xy = outcome.get("lattice_xy")
        cands.lattice_area = outcome.get("lattice_area")
        cand = (
            outcome["n"],
            outcome["reason"],
            pol,
            len(cands),
            tuple(cands.levels),
            partial,
            cands if outcome["status"] == "partial" else None,
        )
        if best is None or cand[0] > best[0]:
            best = cand
    assert best is not None  # the polarity loop runs at least once
    n, reason, pol, ncand, levels, partial, _ = best
    if second_chance and best[6] is not None and 4 <= n < rows * cols and tm in ("auto", "multilevel"):
        # a partial lattice: faint, noisy dots. Smooth at the scale of the dots found (a
        # matched filter) and search that polarity again
        side = float(np.sqrt(np.median(best[6].lattice_area))) if best[6].lattice_area is not None else 0.0
        if side >= 6.0:
            prep2 = _Prep(work, smooth_px=max(prep.smooth_px, side / 5.0))
            c2 = _Candidates(prep2, pol, area_range)
            c2.use_opening(int(np.ceil(2.0 * side)))
            outcome = None
            for lv in _SECOND_LEVELS:
                c2.add_level(lv)
                outcome = _lattice_decision(c2, rows, cols, ratio_range, work)
                if outcome["status"] in ("found", "ambiguous"):
                    break
            assert outcome is not None  # _SECOND_LEVELS is not empty
            if outcome["status"] == "found":
                G = outcome["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
                res = _finish(gray, G, rows, cols, pol, options, t0, c2, diag_common)
                if res.found:
                    return res
            elif outcome["status"] == "ambiguous":
                return not_found(outcome["reason"], pol, (len(c2), tuple(c2.levels)), outcome["n"])
            elif holes is not None and outcome["status"] == "partial" and outcome.get("fits", False):
                holes.append(dict(n=outcome["n"], pol=pol, cands=c2, outcome=outcome, sx=sx, sy=sy, diag=diag_common))
    return not_found(
        reason, pol, (ncand, levels), n, partial_points_px=np.zeros((0, 2)) if partial is None else partial
    )


def _finish(gray, G, rows, cols, pol, options, t0, cands, diag_common, missing=None, cut=None) -> GridDetection:
    """Refine, verify and order a found grid (full-resolution px).

    ``missing`` (R, C) bool: dots not seen (a grid with holes, :func:`core.detect.lattice._holed_grid`;
    ``cut``: those of them outside the photo), held at their lattice prediction while the others
    are refined (``fixed``: a drifting read of an occluder would bend its neighbours' frames, 0.37 px
    measured), then re-predicted from the refined dots, left out of every neighbour fit and test,
    and returned as NaN rows (``GridDetection.missing``)."""
    R, C = G.shape[:2]
    gone = np.zeros(R * C, bool) if missing is None else np.asarray(missing, bool).reshape(R * C)
    holes = bool(gone.any())
    absent = gone if holes else None
    snr = np.full(R * C, 20.0)
    ok = np.ones(R * C, bool)
    fit_all = None
    if options.refine:
        G = _replace_outliers(G)
        # refine on the grid's bounding box (1.6 cells of margin) at full resolution
        H, W = gray.shape
        cellmax = float(max(_norm(np.diff(G, axis=0), axis=2).max(), _norm(np.diff(G, axis=1), axis=2).max()))
        x0 = int(max(0, np.floor(G[..., 0].min() - 1.6 * cellmax)))
        y0 = int(max(0, np.floor(G[..., 1].min() - 1.6 * cellmax)))
        x1 = int(min(W, np.ceil(G[..., 0].max() + 1.6 * cellmax) + 1))
        y1 = int(min(H, np.ceil(G[..., 1].max() + 1.6 * cellmax) + 1))
        off = np.array([x0, y0], float)
        # box-averaged noise scales ~1/scale; the refinement reads the photo on a linear scale
        sigma_full = cands.sigma * diag_common["work_scale"] * gray.linear_gain
        crop = gray.linear_crop(x0, y0, x1, y1)
        shape = options.target.dot_shape
        G, snr, ok, extents, step = _refine_pyramid(crop, G - off, pol, sigma=sigma_full, dot_shape=shape, fixed=absent)
        G = G + off
        if holes:
            G = _repredict(G, gone)
        # a few dots far off their neighbours (refinement lost them: faint, noisy): restart
        # them from their neighbours' prediction and refine again
        limit0 = _RESTART_LIMIT_FACTOR * np.maximum(options.max_residual_px, options.max_residual_frac * _spacing(G))
        fit0 = _local_misfits(G, limit0, max(1, R * C // 5), absent)
        if fit0 is not None and not fit0[0].any():
            fit_all = fit0[1:4]  # G unchanged: the fit over all dots, reused below
        elif fit0 is not None:
            bad0, pred = fit0[0], fit0[3]
            G2 = G.reshape(-1, 2).copy()
            G2[bad0] = pred[bad0]
            G2, snr2, ok2, extents, step = _refine_pyramid(
                crop, G2.reshape(R, C, 2) - off, pol, sigma=sigma_full, dot_shape=shape, fixed=absent
            )
            G, snr, ok = G2 + off, snr2, ok2
            if holes:
                G = _repredict(G, gone)
    if not options.refine:
        step = np.zeros(R * C)

    def refuse(reason: str, with_dots: bool = True) -> GridDetection:
        """The located grid refused with a sentence why; its dots (the current ``G``) are passed
        on unless ``with_dots`` is False."""
        extra = {"partial_points_px": G.reshape(-1, 2)[~gone]} if with_dots else {}
        return _refused(
            rows,
            cols,
            reason,
            t0,
            pol,
            len(cands),
            tuple(cands.levels),
            R * C - int(gone.sum()),
            diag_common,
            **extra,
        )

    if holes:
        step = np.where(gone, 0.0, step)
        if not np.all(np.isfinite(G)):
            return refuse("the missing dots could not be predicted from their neighbours", with_dots=False)

    if step.max() > _REFINE_SETTLE_PX:
        # not a fixed point of the estimator: the grid may be off as a whole (a smooth error
        # that fits the camera model) and is refused
        k = int(np.argmax(step))
        r, c = divmod(k, C)
        return refuse(
            f"the dot centres did not settle (dot {r},{c} still moved {step[k]:.1f} px on the last "
            "refinement iteration): dots may be partly hidden, torn or in a hard shadow",
        )
    # verification against each dot's neighbours (:func:`_local_fit`): the photo's own noise
    # from the residuals; a dot off by more than the topology tolerance (a fraction of the
    # spacing) puts the grid's identity in doubt; one off beyond the noise but within it is
    # doubtful: flagged and passed on with its large sigma (the solver's outlier test decides)
    if fit_all is not None:
        res, spacing, pred = fit_all
    elif holes:
        res, spacing, pred = _local_fit(G, (~gone).astype(float))
        res = np.where(gone, 0.0, res)
    else:
        res, spacing, pred = _local_fit(G)
    noise_px = float(_median(res[~gone])) / 1.1774  # the median length of a 2-D Gaussian residual: 1.1774 s
    lens = trial_lens = None
    image_wh = (gray.shape[1], gray.shape[0])
    if noise_px > LENS_NOISE_PX:
        # a wide lens bends a 3 x 3 block beyond its homography (0.3-1.5 px): the blocks fitted
        # through the photo's radial lens as the dots show it, where one lowers the residuals
        with_lens = _fit_lens(G, image_wh, res, pred, None if not holes else ~gone)
        if with_lens is not None and with_lens.kept:
            assert with_lens.res_px is not None and with_lens.spacing_px is not None  # a kept lens was fitted
            lens, spacing = with_lens.lens, with_lens.spacing_px
            res = np.where(gone, 0.0, with_lens.res_px)
            noise_px = float(_median(res[~gone])) / 1.1774
            if options.refine:
                # the dots read again through the lens: a dot through a wide lens is not its block's
                # homography image (:func:`core.detect.refine._refine`; 190 px squares through a
                # barrel lens: 0.2-1.3 px towards the image centre)
                G_l, snr_l, ok_l, extents_l, step_l = _refine_pyramid(
                    crop,
                    G - off,
                    pol,
                    sigma=sigma_full,
                    dot_shape=shape,
                    fixed=absent,
                    lens=lens.shifted(off),
                    again=extents,
                )
                if not step_l.max() > _REFINE_SETTLE_PX and np.all(np.isfinite(G_l)):
                    G = G_l + off
                    if holes:
                        G = _repredict(G, gone, lens)
                    snr, ok, extents = snr_l, ok_l, extents_l
                    res_l, spacing, _ = _local_fit(G, None if not holes else (~gone).astype(float), lens)
                    res = np.where(gone, 0.0, res_l)
                    noise_px = float(_median(res[~gone])) / 1.1774
        elif with_lens is not None:
            trial_lens = with_lens.lens
    floor_px = np.maximum(options.max_residual_px, options.max_residual_frac * spacing)
    max_bad = max(1, R * C // 5)
    fit = None
    flag_limit = np.maximum(floor_px, 5.0 * noise_px)
    if np.any(flag_limit > floor_px) and (np.any(res > floor_px) or trial_lens is not None):
        # the noise (and the limit on it) from the dots that fit the floor's limit: a misfit inflates
        # the residuals of the eight around it, and with them a noise taken from every dot (three
        # dots partly hidden in a 4 x 4 grid, bench/dot_weights.py: 0.41 px against 0.05, a limit of
        # 2.5 px that passed dots 1.3-1.9 px off); where more than max_bad dots miss the floor the
        # photo is noisy and every dot's residual gives its noise
        behind = (
            None if trial_lens is None else _lens_behind_misfits(G, image_wh, floor_px, max_bad, absent, trial_lens)
        )
        if behind is not None:
            lens, fit_floor = behind
            floor_px = np.maximum(options.max_residual_px, options.max_residual_frac * fit_floor[2])
        else:
            fit_floor = _local_misfits(G, floor_px, max_bad, absent, lens) if np.any(res > floor_px) else None
        if fit_floor is not None:
            noise_px = float(_median(fit_floor[1][~fit_floor[0] & ~gone])) / 1.1774
            flag_limit = np.maximum(floor_px, 5.0 * noise_px)
            fit = fit_floor if np.all(flag_limit <= floor_px) else _local_misfits(G, flag_limit, max_bad, absent, lens)
            fit = fit_floor if fit is None else fit
    if fit is None and np.all(res <= flag_limit):
        fit = (np.zeros(R * C, bool), res, spacing, None)  # what _local_misfits would return
    elif fit is None:
        fit = _local_misfits(G, flag_limit, max_bad, absent, lens)
    if fit is not None:
        doubtful, res, spacing, _ = fit
    frac = res / np.maximum(spacing, 1e-9)
    # a dot off beyond the topology tolerance puts the grid's identity in doubt, unless it is a
    # lone misfit: left out of its neighbours' fits while they fit, closer to its own lattice
    # position than a third of the spacing (a dot on the wrong position is off by a whole cell)
    # and one of few (a foot or a cable over part of a dot: bench/dot_weights.py, 3.3 px off on a
    # 30 px spacing); it is passed on doubtful with its residual as its std
    over = frac > options.topology_tolerance_frac
    lone_over = np.zeros_like(over)
    if fit is not None and over.any():
        lone_over = over & doubtful & (frac < LONE_MISFIT_MAX_FRAC)
        if np.array_equal(lone_over, over) and int(over.sum()) <= max(1, R * C // LONE_MISFIT_SHARE):
            over = np.zeros_like(over)
    if fit is None or over.any() or not _cells_consistent(G):
        k = int(np.argmax(res / flag_limit if fit is None else np.where(over, frac, 0.0)))
        r, c = divmod(k, C)
        if fit is None:
            why = f"more than {max_bad} dots are off their neighbours, dot {r},{c} by {res[k]:.1f} px"
        elif over.any():
            why = f"dot {r},{c} is {res[k]:.1f} px off its neighbours, {100 * frac[k]:.0f} % of the spacing"
        else:
            why = "a cell of the grid is folded or twisted"
        return refuse(
            f"the dots found do not fit one planar grid ({why}): a dot may be partly hidden, torn or in a hard "
            "shadow, or the tiles are not flat",
        )
    # the photo's noise from the dots that fit (a residual is the dot's error minus its
    # prediction's, about as large: sqrt 2)
    noise_px = _dot_noise(res, ~doubtful & ~gone, noise_px)
    sigma_px = np.where(doubtful, np.maximum(res, noise_px), noise_px)
    # a dot off its neighbours by less than the limit (whose share of the spacing is there for a
    # lens or a curled sheet, which bend a region of dots alike) but far more than they are: an
    # isolated misfit (an occluder read as the dot, bench/grid_holes.py: 2.0 px off, its neighbours
    # 0.01 px), doubtful too with its residual as its std
    lone, res_lone = _isolated_misfits(
        G, res, doubtful | gone, max(options.max_residual_px, 5.0 * noise_px), 1.1774 * np.sqrt(2.0) * noise_px, lens
    )
    if lone.any():
        doubtful = doubtful | lone
        sigma_px = np.where(lone, np.maximum(res_lone, noise_px), sigma_px)
    if not holes and lone_over.any() and int(np.count_nonzero(lone_over)) <= options.max_missing:
        # where dots may be missing, a dot read that far off is no measurement of it (an occluder
        # over the whole dot, its edge read as the dot: bench/grid_holes.py, 9.9 px off): missing
        gone, doubtful, holes = lone_over.copy(), doubtful & ~lone_over, True
        sigma_px = np.where(gone, noise_px, sigma_px)
    if holes and doubtful.any() and int(np.count_nonzero(gone | doubtful)) <= options.max_missing:
        # in a grid with holes a dot off its neighbours is most likely partly hidden too (the
        # occluder's edge over it; bench/grid_holes.py: 5.5 px off beside a hidden one): missing as
        # well while max_missing allows, rather than passed on flagged
        gone, doubtful = gone | doubtful, np.zeros_like(doubtful)
    held = doubtful | gone
    if options.refine and (held if absent is None else held & ~absent).any():
        # a dot read off (partly hidden, an occluder read as it) bends the sample grids of the
        # eight around it (a fifth of a dot hidden: they are read 0.03 px off at 0.01 px noise,
        # half of it 0.07 px): the others refined again with the doubtful and missing dots held
        # at their neighbours' prediction, then measured again against each other
        G2, snr2, ok2, extents2, step2 = _refine_pyramid(
            crop,
            _repredict(G, held, lens) - off,
            pol,
            sigma=sigma_full,
            dot_shape=shape,
            fixed=held,
            lens=None if lens is None else lens.shifted(off),
        )
        if not step2.max() > _REFINE_SETTLE_PX:
            G = np.where(held.reshape(R, C, 1), G, G2 + off)
            snr, ok, extents = np.where(held, snr, snr2), np.where(held, ok, ok2), extents2
            res = np.where(gone, 0.0, _local_fit(G, (~held).astype(float), lens)[0])
            frac = res / np.maximum(spacing, 1e-9)
            noise_px = _dot_noise(res, ~held, noise_px)
            sigma_px = np.where(doubtful, np.maximum(res, noise_px), noise_px)
        if holes:
            G = _repredict(G, gone, lens)  # a dot made missing here: at its prediction, as the others are
    if options.refine:
        # the dots must be the target's: half-extents (half side or radius) in the rectified
        # frame (lattice units, along c and r) against dot / 2 over the two pitches (either
        # way round)
        want = np.sort(options.target.dot_half_extents_lattice)
        got = np.sort(np.asarray(extents, float))
        if not (np.all(np.isfinite(got)) and np.all(got >= 0.75 * want) and np.all(got <= 1.35 * want)):
            return refuse(
                f"the regions found are not the target's dots (their half-extents are "
                f"{got[0]:.2f} x {got[1]:.2f} of a cell, the target's {want[0]:.2f} x {want[1]:.2f}): "
                "check the polarity and the target's dimensions",
            )
        side_name = _grid_continues(crop, G - off, pol, sigma_full)
        if side_name:
            return refuse(
                f"several {rows}x{cols} grids fit: crop or cover the extra tiles (dots on the board "
                f"continue the grid beyond its {side_name} edge)",
            )
    # a dot the refinement could not read whole (its window or ring leaves the photo: a row cut by
    # the border) keeps its coarse centre, px off, which its neighbours cannot show when the whole
    # row is cut alike: doubtful, with the std such a centre can have
    unread = ~ok & ~gone
    doubtful = doubtful | unread
    sigma_px = np.where(unread, np.maximum(sigma_px, _UNREAD_SIGMA_FRAC * spacing), sigma_px)
    q_snr = np.clip(snr / 20.0, 0.0, 1.0)
    q_fit = 1.0 / (1.0 + (frac / 0.01) ** 2)
    quality = q_snr * q_fit * np.where(ok, 1.0, 0.5) * np.where(doubtful, 0.25, 1.0)
    # the order from every position (a missing dot at its prediction: a missing left-most dot
    # keeps dot (0, 0) where the grid's corner is)
    Gc, perm = _order_with_perm(G)
    if Gc.shape[:2] != (rows, cols):
        Gc = np.transpose(Gc, (1, 0, 2))
        perm = perm.T
    pts = Gc.reshape(-1, 2)
    extra = {}
    if holes:
        gone_o = gone[perm.ravel()]
        cut_o = np.zeros(R * C, bool) if cut is None else np.asarray(cut, bool).reshape(R * C)[perm.ravel()]
        pts = np.where(gone_o[:, None], np.nan, pts)
        quality = np.where(gone, 0.0, quality)
        sigma_px = np.where(gone, np.nan, sigma_px)
        doubtful = doubtful & ~gone
        extra = dict(missing=gone_o, missing_note=missing_sentence(gone_o, cut_o, rows, cols))
    return _result(
        True,
        rows,
        cols,
        pts,
        quality[perm.ravel()],
        None,
        t0,
        sigma_px=sigma_px[perm.ravel()],
        doubtful=doubtful[perm.ravel()],
        polarity=pol,
        n_candidates=len(cands),
        thresholds=tuple(cands.levels),
        n_dots_found=R * C - int(gone.sum()),
        residual_rms_px=float(np.sqrt(np.mean(res[~gone] ** 2))),
        noise_px=noise_px,
        lens_kappa1=None if lens is None else lens.kappa1,
        n_doubtful=int(np.count_nonzero(doubtful)),
        **extra,
        **diag_common,
    )


def _dot_noise(res: np.ndarray, good: np.ndarray, fallback: float) -> float:
    """A dot's noise std per axis, px, from the residuals (R*C,) of the dots ``good`` against their
    neighbours: the median length of a 2-D Gaussian residual is 1.1774 s, and a residual is the
    dot's error minus its prediction's, about as large (sqrt 2); ``fallback`` when none is good."""
    return float(_median(res[good])) / 1.1774 / np.sqrt(2.0) if good.any() else fallback


def _repredict(G: np.ndarray, gone: np.ndarray, lens: _Lens | None = None) -> np.ndarray:
    """(R, C, 2) px: the dots ``gone`` (R*C,) bool moved to the prediction of the dots around
    them (:func:`core.detect.verify._local_fit`, the missing ones left out of it; through the
    photo's ``lens`` when given)."""
    pred = _local_fit(G, (~gone).astype(float), lens)[2]
    out = G.reshape(-1, 2).copy()
    out[gone] = pred[gone]
    return out.reshape(G.shape)


def missing_sentence(missing: np.ndarray, cut: np.ndarray, rows: int, cols: int) -> str:
    """ "dots (0, 3), (1, 3) not found (outside the photo)": the missing dots (finder order) and why.

    Args:
        missing, cut: (rows*cols,) bool: the dots not found, and those of them outside the photo
            (or within a dot size of its border; the others are hidden).
    """

    def names(mask):
        return ", ".join(f"({k // cols}, {k % cols})" for k in np.flatnonzero(mask))

    n = int(np.count_nonzero(missing))
    head = f"dot{'s' if n > 1 else ''} {names(missing)} not found"
    out, hid = cut & missing, missing & ~cut
    if not hid.any():
        return f"{head} (outside the photo)"
    if not out.any():
        return f"{head} (hidden)"
    return f"{head} ({names(out)} outside the photo, {names(hid)} hidden)"
