"""Joint calibration of a domino camera network: every camera and every tile placement at once.

Method: Pedersini, Sarti & Tubaro 1999 (Secs. 3-4, Appendix A) adapted to Olsen & Hoover's
leapfrogged domino tiles (2001, Secs. 3, 5).

Unknowns ``m`` (Pedersini Sec. 4's parameter vector, for a floor of rigid tiles):

- per *physical* camera (photos sharing ``camera_id`` share them): ``f_mm``, ``kappa1_per_mm2``
  and, when asked, the principal point ``(Cx, Cy)`` px. ``sx`` and the pixel size stay fixed
  (coplanar data cannot determine sx; Tsai's recommendation).
- per photo: the pose, ``R = exp([w]x) R0`` (w: rad, a rotation of the camera frame about its
  own axes, R0 the initial rotation) and ``t_cam_world_m``.
- per placement (tile pose on the floor): ``(dx, dy)`` m and ``dyaw`` rad added to the nominal
  ``corner_m`` / ``yaw_deg``; with ``fit_height_tilt`` also a height ``dz`` m and floor slopes
  ``(a, b)`` (z = dz + a X + b Y about the corner, tiny-angle tilt), off by default.

Observations (Pedersini Eqs. 6, 12): every measured dot of every photo gives two pixel residuals
through Tsai's model, projected by the camera kernel (:func:`core.geometry.camera_model.project_points`,
analytic Jacobian included): the dot's world position is its tile-local position moved by its
placement's pose (:mod:`core.calib.observations`), projected as ``p_c = R p_w + t``,
``X_u = f x_c / z_c``, ``X_u = X_d (1 + kappa1 r_d^2)`` (the kernel's inversion),
``u = sx X_d / dx' + Cx``, ``v = Y_d / dy + Cy``. A dot the kernel cannot image (behind the camera,
past the fold of a kappa1 < 0 lens) has a NaN residual: a step that makes one is rejected, and an
initial camera that has one is an error naming the dot. Residuals are whitened by the
localisation sigma ``sigma_loc`` (Pedersini Eq. 12, ``C_loc = sigma^2 I``).

Priors (Pedersini Sec. 3.2's "soft transition between calibration and self-calibration"; the
``C_M`` of Eq. A.1), whitened by their sigmas:

- ``adjoins``: a placement laid against another keeps the nominal relative pose: with
  ``c = corner``, ``r_xy = Rz(-dyaw_q) (c_p - c_q) - (c_p,nom - c_q,nom)`` (world axes, std
  ``sigma_m``) and ``r_yaw = dyaw_p - dyaw_q`` (std ``sigma_yaw_deg``). When either tile is
  surveyed (its ``corner_m`` is then a measurement, off the design lattice) the nominal
  relative pose is snapped to the dot lattice (multiples of the pitch, yaw to 90 degrees).
- ``surveyed``: ``(dx, dy) / sigma_m`` and ``dyaw / sigma_yaw_deg`` (absolute). A surveyed
  placement's own ``adjoins`` priors use ``NetworkOptions.default_sigma_adjoin_*``.
- lens: ``(f - focal_length_mm) / (focal_prior_rel_std * focal_length_mm)`` (weak); principal
  point, when fitted: ``(C - C0) / sigma_principal_point_px``.

Gauge (fixed explicitly, COLMAP-style): with no surveyed placement, the anchor placement (the
problem's ``anchor_id``, else the first placement) is held at its nominal pose, so the world
frame *is* the anchor tile's nominal frame; with surveyed placements their absolute priors fix
the frame (an ``anchor_id`` is still honoured). A group of placements and photos linked to no
anchor, survey or fixed world point (nothing ties it to the world) has its first placement held
at nominal too, with a warning.

Solve (Pedersini Sec. 4's fractionated SVSC -> MVSC -> MVMC, with gradient-based sparse least
squares instead of Nelder-Mead, which does not scale):

1. SVSC: the caller's per-photo initial cameras (Tsai's coplanar method on nominal positions).
2. MVSC: placements held at nominal, every camera refined (shared intrinsics start from the
   average of their photos', Pedersini's "average between V solutions"), robust loss.
3. MVMC with self-calibration: cameras and placements jointly, robust loss (``soft_l1`` with
   ``f_scale`` = 3 sigma). ``scipy.optimize.least_squares`` (trf, lsmr, ``x_scale='jac'``)
   with an analytic sparse Jacobian.
4. Faults (found, not absorbed): dots with a residual > ``outlier_k`` sigma; photos most of
   whose dots are such (a photo of another step); placements whose dots agree in the photos of
   some steps and not in later ones (a tile knocked between photos: split into two placements,
   the later one without priors). Excluded, named, and re-solved.
5. Final non-robust solve on the inliers, polished by Gauss-Newton with a sparse direct solver
   (the exact least-squares optimum), sigma re-estimated from the residuals when not given.

Uncertainty (Pedersini Eq. 10 / A.5): ``C = (G^T C_P^-1 G + C_M^-1)^-1``, i.e. the inverse of the
whitened Gauss-Newton normal matrix including the prior rows, computed sparsely: the camera
blocks are eliminated (Schur complement onto the placements), the reduced matrix is reordered
(reverse Cuthill-McKee) into a block-tridiagonal band and selectively inverted (diagonal and
first off-diagonal blocks only), and every camera block's marginal covariance is recovered
from it. Parameters the solve holds are not exact: a held principal point (``fit_principal_point``
false) has an assumed std (``principal_point_std_px``, default 1 % of the image width), and the
error it makes in every camera and placement is added (Schmidt's consider covariance,
``C + S P_c S^T``, :mod:`core.calib.network.consider`, through the same elimination and the reduced
matrix's factorisation). :func:`predict_network` evaluates the same formula from the plan alone.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from ..errors import CalibrationError, InputError
from ..geometry.camera_model import TsaiCamera
from ..geometry.conventions import image_centre_px
from ..progress import ProgressFn, call
from .network.covariance import _covariance, _factor, _loop_closures, _prior_hat_rows, _prior_hat_trace, _prior_pull
from .network.data import (
    BoardPose,
    Fault,
    LoopClosure,
    NetworkCovariance,
    NetworkOptions,
    NetworkPhoto,
    NetworkProblem,
    NetworkResult,
)
from .network.faults import _apply_splits, _detect_faults, _remap_split
from .network.gauge import _gauge_anchors
from .network.lm import _robust_cost, _solve_stage, _sparse_lm
from .network.model import _PL_SIZE, _POSE_SIZE, _Model, _transfer_x
from .network.noise import (
    _data_rss_px2,
    _estimate_sigma,
    _noise_scale_update,
    _robust_sigma,
    _sigma_fixed_point,
    _update_noise_scale,
)
from .observations import Observations, build_observations

_SIGMA_TOL_EFFECTIVE = 0.005  # the noise loop stops when its next update would move sigma (or a weight) less

__all__ = [
    "BoardPose",
    "Fault",
    "LoopClosure",
    "NetworkCovariance",
    "NetworkOptions",
    "NetworkPhoto",
    "NetworkProblem",
    "NetworkResult",
    "pnp_initial_camera",
    "predict_network",
    "solve_network",
]


# ============================================================================ main entry
def _check_problem(problem: NetworkProblem) -> None:
    if not problem.photos:
        raise InputError("the network has no photos", field="cameras")
    names = [p.name for p in problem.photos]
    if len(set(names)) != len(names):
        raise InputError("photo names must be unique", field="cameras")
    for i, ph in enumerate(problem.photos):
        if not isinstance(ph.initial_camera, TsaiCamera):
            raise InputError(f"photo {ph.name!r} has no initial camera (a TsaiCamera)", field=f"cameras[{i}]")


def solve_network(
    problem: NetworkProblem, options: NetworkOptions = NetworkOptions(), *, progress: ProgressFn | None = None
) -> NetworkResult:
    """Calibrate every camera and every tile placement jointly (module docstring).

    Args:
        problem: photos with measured dots and initial cameras, placements, target, anchor.
        options: :class:`NetworkOptions`.
        progress: ``progress(done, total, message)`` callback.

    Returns:
        :class:`NetworkResult`.

    Raises:
        InputError: inconsistent survey (dots on no placement, bad ids, ...).
        CalibrationError: initial cameras that cannot see their dots, or a network whose
            parameters the data cannot determine.
    """
    t0 = time.perf_counter()
    timing: dict[str, float] = {}
    t_phase = [t0]

    def lap(name: str) -> None:
        now = time.perf_counter()
        timing[name] = timing.get(name, 0.0) + now - t_phase[0]
        t_phase[0] = now

    _check_problem(problem)
    o = options
    if o.sigma_estimator not in ("effective", "prior_chi2"):
        raise InputError(
            f"sigma_estimator must be 'effective' or 'prior_chi2', got {o.sigma_estimator!r}", field="sigma_estimator"
        )
    obs_all = build_observations(problem.photos, problem.placements, problem.target, require_points=True)
    placements = list(problem.placements)
    sigma = float(o.sigma_px if o.sigma_px is not None else o.sigma_px_guess)
    total_steps = 5
    call(progress, 0, total_steps, "building the network")
    obs = obs_all
    anchors, warnings = _gauge_anchors(problem, obs, placements)
    model = _Model(problem, obs, placements, o, sigma, anchors)
    warnings += [w for w in model.rig.warnings if w not in warnings]
    x = model.initial_x()
    nfev = 0
    # MVSC: placements at nominal
    free_cam = model.free_self.copy()
    free_cam[model.off_l : model.off_b] = False
    call(progress, 1, total_steps, "cameras on nominal placements (MVSC)")
    x, n = _solve_stage(model, x, free_cam, o.loss, o)
    nfev += n
    lap("mvsc")
    call(progress, 2, total_steps, "cameras and placements jointly (MVMC, robust)")
    x, n = _solve_stage(model, x, model.free_self, o.loss, o)
    nfev += n
    lap("mvmc")
    faults: list[Fault] = []
    dropped = np.zeros(obs_all.n, dtype=bool)  # in obs_all indexing
    keep_idx = np.arange(obs_all.n)
    excluded_photos: set[int] = set()
    dot_dropped = np.zeros(obs_all.n, dtype=bool)  # obs_all indexing: excluded as single-dot faults
    if o.detect_faults:
        for _round in range(o.max_fault_rounds):
            sig_det = sigma if o.sigma_px is not None else _robust_sigma(model, x)
            cost_now = _robust_cost(model, x, o.loss, o)

            def knock_test(
                i, change_steps, usable, model=model, x=x, obs=obs, placements=placements, cost_now=cost_now
            ):
                """2 x robust-cost drop when placement i may move before each step; best one.

                First a local screen (:func:`_knock_screen`, a lower bound of the drop); only a
                placement it cannot clear is tested by re-solving the whole network."""
                if usable.all():
                    screen, s_screen = _knock_screen(problem, model, x, obs, placements, i, change_steps, o)
                    if screen < o.knock_screen_fraction * o.knock_chi2:
                        return screen, s_screen
                best, s_best = 0.0, None
                base_obs = obs.subset(usable)
                base_model = model
                c0 = cost_now
                if not usable.all():
                    anchors0, _ = _gauge_anchors(problem, base_obs, placements)
                    base_model = _Model(problem, base_obs, placements, o, model.sigma, anchors0)
                    x0 = _transfer_x(
                        model,
                        x,
                        base_model,
                        model.placement_x(x),
                    )
                    x0, _ = _sparse_lm(base_model, x0, base_model.free_self, o.loss, o, 10)
                    c0 = _robust_cost(base_model, x0, o.loss, o)
                else:
                    x0 = x
                for s_change in change_steps:
                    x_pl = base_model.placement_x(x0)
                    obs2, pl2 = _apply_splits(base_obs, placements, [(i, s_change)], x_pl)
                    anchors2, _ = _gauge_anchors(problem, obs2, pl2)
                    m2 = _Model(problem, obs2, pl2, o, model.sigma, anchors2)
                    x2 = _transfer_x(base_model, x0, m2, x_pl)
                    x2, _ = _sparse_lm(m2, x2, m2.free_self, o.loss, o, 10)
                    d = 2.0 * (c0 - _robust_cost(m2, x2, o.loss, o))
                    if d > best:
                        best, s_best = d, s_change
                return best, s_best

            f_new, drop, splits = _detect_faults(model, x, sig_det, o, placements, knock_test)
            if not f_new:
                break
            faults += f_new
            for f in f_new:
                if f.kind == "photo":
                    excluded_photos.add(obs.photo_names.index(f.photo))
            x_pl = model.placement_x(x)
            if splits:
                obs, placements = _apply_splits(obs, placements, splits, x_pl)
                obs_all = dataclasses.replace(
                    obs_all, placement_idx=_remap_split(obs_all, obs, keep_idx), placement_ids=obs.placement_ids
                )
            dropped[keep_idx[drop]] = True
            for f in f_new:
                if f.kind == "dot":
                    k = _obs_index(obs_all, f.photo, f.rc)
                    if k is not None:
                        dot_dropped[k] = True
            keep_idx = keep_idx[~drop]
            obs = obs.subset(~drop)
            model, x, n = _resolved(problem, obs, placements, o, sigma, model, x, x_pl)
            nfev += n
        # a dot of a photo excluded whole stays out with it
        dot_dropped &= ~np.isin(obs_all.photo_idx, sorted(excluded_photos))
        if o.readmit_dots and dot_dropped.any():
            back = _readmissible(problem, model, x, obs_all, dot_dropped, sigma if o.sigma_px is not None else None, o)
            if back.any():
                back_names = {
                    (obs_all.photo_names[obs_all.photo_idx[k]], tuple(int(v) for v in obs_all.rc[k]))
                    for k in np.flatnonzero(back)
                }
                faults = [f for f in faults if not (f.kind == "dot" and (f.photo, f.rc) in back_names)]
                dropped &= ~back
                keep_idx = np.union1d(keep_idx, np.flatnonzero(back))
                obs = obs_all.subset(keep_idx)
                model, x, n = _resolved(problem, obs, placements, o, sigma, model, x, model.placement_x(x))
                nfev += n
        warnings += [w for w in _gauge_anchors(problem, obs, placements)[1] if w not in warnings]
    lap("faults")
    call(progress, 3, total_steps, "final least squares on inliers")
    sigma_est = False
    status: list = []
    fac = None
    prior_trace = None
    effective = o.sigma_estimator == "effective"
    n_free = int(model.free_self.sum())
    ref = None  # (sigma, prior hat rows, prior pull) of the last factorisation
    if effective and o.sigma_px is None:
        # start at the residuals' robust sigma (not the guess): the first pass is then near enough
        # for the fixed point to be extrapolated from it, and the loop needs 2 solves (over the free
        # camera and board parameters, the placements' being mostly their priors': two
        # parametrisations of one problem start, and so end, at the same sigma)
        n_start = int(model.free_self[: model.off_l].sum() + model.free_self[model.off_b :].sum())
        model.sigma = sigma = max(_robust_sigma(model, x, n_start), 1e-6)
    for _it in range(8):
        x, n = _solve_stage(model, x, model.free_self, "linear", o, status=status)
        nfev += n
        fac = None
        if o.sigma_px is not None:
            break
        sigma_est = True
        if not effective:  # the estimate before (the benchmarks' baseline), as it was
            s_new = max(_estimate_sigma(model, x, model.free_self), 1e-6)
            change = abs(s_new - model.sigma) / model.sigma
            model.sigma = s_new
            sigma = s_new
            if o.per_photo_noise:
                change = max(change, _update_noise_scale(model, x, o.noise_prior_dof, pooled=False))
            if change < 0.02:
                break
            continue
        # effective degrees of freedom: the priors' hat rows from one factorisation (reused by the
        # covariance when the loop stops right there), the fixed point extrapolated from them
        rss = _data_rss_px2(model, x)
        if ref is None:
            fac = _factor(model, x, model.free_self)
            ref = (model.sigma, _prior_hat_rows(model, fac), _prior_pull(model, x, fac))
        s_new, _t = _sigma_fixed_point(rss, model.sigma, ref[2], 2 * model.K, n_free, ref[1], ref[0])
        s_new = max(s_new, 1e-6)
        sig_change = abs(s_new - model.sigma) / model.sigma
        scale = _noise_scale_update(model, x, o.noise_prior_dof, s_new) if o.per_photo_noise else model.noise_scale
        w_change = float(np.max(np.abs(scale / model.noise_scale - 1.0)))
        if sig_change < _SIGMA_TOL_EFFECTIVE and w_change < 0.02:
            break  # the next update moves sigma < 0.5 %: x, the weights (and fac) stay consistent
        model.sigma = s_new
        sigma = s_new
        model.noise_scale = scale
        fac = None
        if sig_change > 0.1:
            ref = None  # far from where the hat rows were computed: factor again
    lap("final")
    converged, decrement, n_it = status[-1] if status else (True, 0.0, 0)
    if not converged:
        warnings.append(
            f"the joint solve stopped before converging (after {n_it} iterations its Gauss-Newton decrement is "
            f"{decrement:.2g}, chi^2 units, above {o.decrement_tol:g}): the cameras and placements may be far "
            "from the least-squares optimum and their stds do not describe them; please report this survey"
        )
    call(progress, 4, total_steps, "covariance")
    cov, cross = (None, None)
    if o.compute_covariance:
        cov, cross, prior_trace = _covariance(model, x, model.free_self, factor=fac, prior_trace=prior_trace)
    elif fac is None and o.sigma_px is None and effective:
        prior_trace = _prior_hat_trace(model, _factor(model, x, model.free_self))
    dof_effective = float(2 * model.K - (int(model.free_self.sum()) - prior_trace)) if prior_trace is not None else None
    lap("covariance")
    loops = _loop_closures(model, x, cross) if cross is not None else ()
    lap("loop_closures")
    for lc in loops:
        sd = float(np.hypot(*lc.gap_std_mm))
        gap = float(np.hypot(*lc.gap_mm))
        if sd > 0 and gap > 5.0 * sd:
            warnings.append(
                f"loop closure {lc.placement} -> {lc.adjoins}: the rest of the network puts them "
                f"{gap:.1f} mm (std {sd:.1f} mm) from their nominal relative pose: the loop was not "
                "really closed there, or a tile in the loop moved; check that adjoinment"
            )
    residuals, used, rms, mx, npts, rms_total, rms_w = _photo_residuals(problem, model, x, obs_all, keep_idx)
    refined, nominal, corr, corr_yaw = _placement_corrections(problem, model, x)
    r = model.residuals(x)
    lap("assembly")
    res = NetworkResult(
        photo_names=tuple(ph.name for ph in problem.photos),
        camera_ids=tuple(ph.camera_id or ph.name for ph in problem.photos),
        cameras=tuple(model.cameras(x)),
        photo_status=tuple("excluded" if j in excluded_photos else "ok" for j in range(model.M)),
        placements=tuple(refined),
        nominal_placements=tuple(nominal),
        corrections_mm=corr,
        corrections_yaw_deg=corr_yaw,
        residuals_px=tuple(residuals),
        used=tuple(used),
        rms_px=rms,
        rms_weighted_px=rms_w,
        max_px=mx,
        n_points=npts,
        rms_px_total=rms_total,
        sigma_px=float(sigma),
        sigma_estimated=bool(sigma_est),
        dof_effective=dof_effective,
        faults=tuple(faults),
        loop_closures=tuple(loops),
        covariance=cov,
        anchor_ids=tuple(placements[a].id for a in anchors),
        warnings=tuple(warnings),
        cost=0.5 * float(r @ r),
        iterations=int(nfev),
        time_s=time.perf_counter() - t0,
        board_poses=tuple(BoardPose(bid, R, t) for bid, (R, t) in zip(model.rig.board_ids, model.board_poses(x))),
        gauge_boards=tuple(model.rig.board_ids[b] for b in model.rig.gauge_boards),
        timing_s={k: round(v, 4) for k, v in timing.items()},
        converged=bool(converged),
        decrement=float(decrement),
    )
    call(progress, 5, total_steps, "done")
    return res


def _resolved(problem, obs, placements, o: NetworkOptions, sigma, model: _Model, x: np.ndarray, x_pl: np.ndarray):
    """The solve on a changed set of observations (dots or photos left out, dots taken back): the model
    rebuilt on ``obs`` with its gauge, started from ``x`` (placements at ``x_pl``) carried over, and
    solved; returns (model, x, function evaluations)."""
    anchors, _ = _gauge_anchors(problem, obs, placements)
    new = _Model(problem, obs, placements, o, sigma, anchors)
    x_new = _transfer_x(model, x, new, x_pl)
    x_new, n = _solve_stage(new, x_new, new.free_self, o.loss, o)
    return new, x_new, n


def _obs_index(obs: Observations, photo: str | None, rc: tuple[int, int] | None) -> int | None:
    """The index in ``obs`` of photo ``photo``'s dot ``rc`` (None when it has none)."""
    if photo is None or rc is None or photo not in obs.photo_names:
        return None
    j = obs.photo_names.index(photo)
    hit = np.flatnonzero((obs.photo_idx == j) & (obs.rc[:, 0] == rc[0]) & (obs.rc[:, 1] == rc[1]))
    return int(hit[0]) if hit.size else None


def _readmissible(
    problem: NetworkProblem,
    model: _Model,
    x: np.ndarray,
    obs_all: Observations,
    dot_dropped: np.ndarray,
    sigma_px: float | None,
    o: NetworkOptions,
) -> np.ndarray:
    """(K_all,) the dots excluded as single-dot faults that the solution without them predicts
    within the outlier test's threshold (``outlier_k`` x the robust sigma x their own dot scale):
    a dot the round that excluded it judged at a solution still pulled by a real outlier (its
    neighbours' residuals are then several sigma too), innocent once the outlier is out."""
    full = _Model(problem, obs_all, model.placements, model.options, model.sigma, model.anchors)
    xf = np.zeros(full.n_full)
    xf[: full.off_l] = x[: model.off_l]
    xf[full.off_l : full.off_b] = x[model.off_l : model.off_l + _PL_SIZE * model.P]
    xf[full.off_b :] = x[model.off_b :]
    e = np.linalg.norm(full.predict_px(xf) - obs_all.uv_px, axis=1)
    sig = sigma_px if sigma_px is not None else _robust_sigma(model, x)
    thr = np.maximum(o.outlier_k * sig * full.dot_scale, o.outlier_floor_px)
    return dot_dropped & np.isfinite(e) & (e <= thr)


def _knock_screen(problem, model: _Model, x: np.ndarray, obs, placements, i: int, change_steps, o: NetworkOptions):
    """A lower bound of the knock test's chi^2 drop (2 x robust cost), cheap at any network size.

    Only the photos that see placement ``i`` are kept (every residual that depends on it or on
    their poses), and only placement ``i``, its split copy and those photos' pose nodes (a fixed
    camera's only when all its photos are kept) are free: the
    rest of the network stays at the answer ``x``. Minimising over fewer parameters lowers the
    cost less, so a drop below the threshold here is below it for the whole network too.
    Returns (best drop, its step or None).
    """
    photos = np.unique(obs.photo_idx[obs.placement_idx == i])
    local = obs.subset(np.isin(obs.photo_idx, photos))
    best, s_best = 0.0, None
    for s_change in change_steps:
        x_pl = model.placement_x(x)
        obs2, pl2 = _apply_splits(local, placements, [(i, s_change)], x_pl)
        m2 = _Model(problem, obs2, pl2, o, model.sigma, model.anchors)
        x2 = _transfer_x(model, x, m2, x_pl)
        free = np.zeros_like(m2.free_self)
        for k in (i, len(pl2) - 1):
            free[m2.off_l + _PL_SIZE * k : m2.off_l + _PL_SIZE * (k + 1)] = True
        for node in np.unique(m2.photo_pose[photos]):  # a pose node whose photos are all kept
            if np.isin(np.flatnonzero(m2.photo_pose == node), photos).all():
                free[m2.off_p + _POSE_SIZE * node : m2.off_p + _POSE_SIZE * (node + 1)] = True
        free &= m2.free_self
        c0 = _robust_cost(m2, x2, o.loss, o)
        x2, _ = _sparse_lm(m2, x2, free, o.loss, o, 10)
        d = 2.0 * (c0 - _robust_cost(m2, x2, o.loss, o))
        if d > best:
            best, s_best = d, s_change
    return best, s_best


def _photo_residuals(problem: NetworkProblem, model: _Model, x: np.ndarray, obs_all: Observations, keep_idx):
    """Per photo: residuals (N_j, 2) of every grid dot (NaN where not measured; excluded dots keep
    theirs), the used mask, RMS, max and count over the used dots; the RMS over all used dots; and
    each photo's RMS with every dot's residual divided by its own scale (``dot_scale``)."""
    M = model.M
    # residuals for every observation (also excluded ones), through a model on all of them
    full_model = _Model(problem, obs_all, model.placements, model.options, model.sigma, model.anchors)
    xf = np.zeros(full_model.n_full)
    xf[: full_model.off_l] = x[: model.off_l]
    xf[full_model.off_l : full_model.off_b] = x[model.off_l : model.off_l + _PL_SIZE * model.P]
    xf[full_model.off_b :] = x[model.off_b :]
    pred = full_model.predict_px(xf)
    resid = obs_all.uv_px - pred
    used_mask = np.zeros(obs_all.n, dtype=bool)
    used_mask[keep_idx] = True
    res_list, used_list, rms, mx, npts = [], [], np.zeros(M), np.zeros(M), np.zeros(M, dtype=int)
    rms_w = np.zeros(M)
    e_w = np.linalg.norm(resid, axis=1) / obs_all.dot_scale
    for j, ph in enumerate(problem.photos):
        n = ph.grid.n_points if ph.grid is not None else len(np.asarray(ph.points_world_m).reshape(-1, 3))
        rr = np.full((n, 2), np.nan)
        uu = np.zeros(n, dtype=bool)
        mine = np.flatnonzero(obs_all.photo_idx == j)
        rc = obs_all.rc[mine]
        if ph.grid is not None:
            lin = rc[:, 0] * ph.grid.cols + rc[:, 1]
        else:
            lin = rc[:, 1]
        rr[lin] = resid[mine]
        uu[lin] = used_mask[mine]
        res_list.append(rr)
        used_list.append(uu)
        e = np.linalg.norm(rr[uu], axis=1)
        npts[j] = int(uu.sum())
        rms[j] = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
        mx[j] = float(np.max(e)) if e.size else float("nan")
        ew = e_w[mine][used_mask[mine]]
        rms_w[j] = float(np.sqrt(np.mean(ew**2))) if ew.size else float("nan")
    all_e = np.linalg.norm(resid[used_mask], axis=1)
    total = float(np.sqrt(np.mean(all_e**2))) if all_e.size else float("nan")
    return res_list, used_list, rms, mx, npts, total, rms_w


def _placement_corrections(problem: NetworkProblem, model: _Model, x: np.ndarray):
    """(refined placements, their nominal ones, corner corrections (P, 2) mm, yaw corrections (P,) deg)."""
    refined = model.refined_placements(x)
    nominal = []
    orig = {p.id: p for p in problem.placements}
    for p in model.placements:
        base = orig.get(p.id) or orig.get(p.id.split("@")[0])
        nominal.append(base if base is not None else p)
    corr = np.array([np.subtract(r.corner_m, nm.corner_m) * 1000.0 for r, nm in zip(refined, nominal)]).reshape(-1, 2)
    corr_yaw = np.array([r.yaw_deg - nm.yaw_deg for r, nm in zip(refined, nominal)])
    return refined, nominal, corr, corr_yaw


# ============================================================================ prediction
#: :func:`predict_network`'s default options: the solver's, the held parameters taken as exact.
PREDICT_OPTIONS = NetworkOptions(consider_held=False)


def predict_network(
    problem: NetworkProblem, sigma_px: float, options: NetworkOptions = PREDICT_OPTIONS
) -> NetworkCovariance:
    """Predicted a-posteriori covariance from the plan alone (Pedersini Eq. 10 / A.5).

    The planned dots (nominal placements) are projected through the planned cameras
    (``initial_camera`` of each photo; measured pixels, if any, are ignored) and the covariance
    is evaluated at that exact, noise-free solution with localisation std ``sigma_px`` and the
    same priors and gauge as :func:`solve_network`. Dots projecting outside their image are
    left out.

    By default (:data:`PREDICT_OPTIONS`) the held parameters count as exact (no consider
    covariance): the planner compares plans with it, and a plan that closes a loop through a
    camera with a held principal point would be predicted worse than without the loop (the
    held point bends both ends; the survey skeleton fits the loop cameras' points, the planner's
    prediction does not model that yet). Pass ``NetworkOptions()`` for what ``calibrate`` states.

    Args:
        problem: the planned network (``points_px`` may be None).
        sigma_px: assumed dot localisation std per axis, px.
        options: priors and model options (:class:`NetworkOptions`).

    Returns:
        :class:`NetworkCovariance`.
    """
    if not (np.isfinite(sigma_px) and sigma_px > 0):
        raise InputError(f"sigma_px must be positive, got {sigma_px}", field="sigma_px")
    _check_problem(problem)
    obs = build_observations(problem.photos, problem.placements, problem.target, require_points=False)
    placements = list(problem.placements)
    anchors, _ = _gauge_anchors(problem, obs, placements)
    model = _Model(problem, obs, placements, options, sigma_px, anchors)
    x = model.initial_x()
    pred = model.predict_px(x)
    inside = np.all(np.isfinite(pred), axis=1)
    for j, ph in enumerate(problem.photos):
        w, h = ph.initial_camera.image_size_wh
        m = model.oj == j
        inside[m] &= (pred[m, 0] >= -0.5) & (pred[m, 0] <= w - 0.5) & (pred[m, 1] >= -0.5) & (pred[m, 1] <= h - 0.5)
    obs2 = dataclasses.replace(obs.subset(inside), uv_px=pred[inside])
    model = _Model(problem, obs2, placements, options, sigma_px, anchors)
    x = model.initial_x()
    cov, _, _ = _covariance(model, x, model.free_self)
    return cov


# ============================================================================ initialisation helper
def pnp_initial_camera(
    points_world_m: np.ndarray,
    points_px: np.ndarray,
    *,
    f_mm: float,
    pixel_size_mm: Sequence[float],
    image_size_wh: Sequence[int],
    principal_point_px: Sequence[float] | None = None,
) -> TsaiCamera:
    """An initial camera from OpenCV's solvePnP with the nominal K (no distortion, sx = 1).

    A fallback when Tsai's coplanar method is not available; the joint solver refines f and
    kappa1 from there.
    """
    import cv2

    P = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
    uv = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    ok = np.all(np.isfinite(uv), axis=1)
    if ok.sum() < 4:
        raise CalibrationError("need at least 4 measured dots for an initial camera")
    pp = image_centre_px(tuple(image_size_wh)) if principal_point_px is None else principal_point_px
    K = np.array([[f_mm / pixel_size_mm[0], 0, pp[0]], [0, f_mm / pixel_size_mm[1], pp[1]], [0, 0, 1.0]])
    good, rvec, tvec = cv2.solvePnP(
        P[ok].reshape(-1, 1, 3), uv[ok].reshape(-1, 1, 2), K, np.zeros(5), flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not good:
        raise CalibrationError("solvePnP failed to find an initial camera")
    R, _ = cv2.Rodrigues(rvec)
    return TsaiCamera(
        f_mm=f_mm,
        kappa1_per_mm2=0.0,
        principal_point_px=(pp[0], pp[1]),
        sx=1.0,
        pixel_size_mm=(pixel_size_mm[0], pixel_size_mm[1]),
        image_size_wh=(image_size_wh[0], image_size_wh[1]),
        R_cam_world=R,
        t_cam_world_m=np.asarray(tvec).reshape(3),
    )
