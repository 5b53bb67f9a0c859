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
through Tsai's model (:mod:`core.geometry.camera_model`): the dot's world position is its tile-local
position moved by its placement's pose (:mod:`core.calib.observations`), projected as
``p_c = R p_w + t``, ``X_u = f x_c / z_c``, ``X_u = X_d (1 + kappa1 r_d^2)`` (distorted
coordinates found by Newton), ``u = sx X_d / dx' + Cx``, ``v = Y_d / dy + Cy``. Residuals are
whitened by the localisation sigma ``sigma_loc`` (Pedersini Eq. 12, ``C_loc = sigma^2 I``).

Priors (Pedersini Sec. 3.2's "soft transition between calibration and self-calibration"; the
``C_M`` of Eq. A.1), whitened by their sigmas:

- ``adjoins``: a placement laid against another keeps the nominal relative pose: with
  ``c = corner``, ``r_xy = Rz(-dyaw_q) (c_p - c_q) - (c_p,nom - c_q,nom)`` (world axes, std
  ``sigma_m``) and ``r_yaw = dyaw_p - dyaw_q`` (std ``sigma_yaw_deg``). When either tile is
  surveyed (its ``corner_m`` is then a measurement, off the design lattice) the nominal
  relative pose is snapped to the dot lattice (multiples of the pitch, yaw to 90 degrees).
- ``surveyed``: ``(dx, dy) / sigma_m`` and ``dyaw / sigma_yaw_deg`` (absolute). A surveyed
  placement's own ``adjoins`` priors use ``NetworkOptions.default_sigma_adjoin_*``.
- lens: ``(f - focal_length_mm) / (sigma_focal_rel * focal_length_mm)`` (weak); principal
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
from it. :func:`predict_network` evaluates the same formula from the plan alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee
from scipy.sparse.linalg import splu

from ..errors import CalibrationError, InputError
from ..geometry.camera_model import TsaiCamera
from ..geometry.conventions import image_centre_px
from ..progress import ProgressFn, call
from ..target import DominoTarget, GridSpec, Placement, yaw_matrix
from .graph import DisjointSets
from .observations import Observations, build_observations

_GROUP_SIZE = 4  # f_mm, kappa1_per_mm2, cx_px, cy_px
_POSE_SIZE = 6  # w (3, rad), t (3, m)
_PL_SIZE = 6  # dx_m, dy_m, dyaw_rad, dz_m, slope_x, slope_y
_NEWTON_ITERS = 25
_DENSE_LIMIT = 1500  # reduced systems up to this size are inverted densely


# ============================================================================ public data
@dataclass(frozen=True, eq=False)
class NetworkPhoto:
    """One calibration photo (CONTRACT.md survey ``cameras[]`` entry) with its initial camera.

    Attributes:
        name: photo name (the survey camera's ``name``).
        initial_camera: initial camera (Tsai's coplanar solution on nominal positions, or a
            planned camera for :func:`predict_network`); its ``sx``, ``pixel_size_mm`` and
            ``image_size_wh`` are kept fixed.
        points_px: (rows*cols, 2) measured pixels in the grid's (r, c) row-major order, NaN for
            a missing dot; None for a plan (prediction).
        grid: the grid spec, or None when ``points_world_m`` is given.
        points_world_m: (N, 3) fixed world correspondences (instead of ``grid``).
        step: leapfrog step of the photo; None: its grid's nominal world points are fixed.
        camera_id: physical camera; photos with the same id share intrinsics. None: ``name``.
        focal_length_mm: nominal lens (weak prior), or None.
        fit_principal_point: also estimate (Cx, Cy) for this physical camera.
        principal_point_prior_px: centre of the principal point's prior when it is fitted (the
            survey's nominal value, e.g. the image centre); None: the initial camera's.
    """

    name: str
    initial_camera: TsaiCamera
    points_px: np.ndarray | None = None
    grid: GridSpec | None = None
    points_world_m: np.ndarray | None = None
    step: int | None = None
    camera_id: str | None = None
    focal_length_mm: float | None = None
    fit_principal_point: bool = False
    principal_point_prior_px: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class NetworkProblem:
    """Inputs of :func:`solve_network`: photos, placements (CONTRACT.md), tile geometry, anchor.

    ``initial_placements`` (same ids, optional) only changes where the placement poses start
    (the priors stay on ``placements``); the benchmark uses it to start from the truth.
    """

    photos: tuple[NetworkPhoto, ...]
    placements: tuple[Placement, ...] = ()
    target: DominoTarget = DominoTarget()
    anchor_id: str | None = None
    initial_placements: tuple[Placement, ...] | None = None


@dataclass(frozen=True)
class NetworkOptions:
    """Options of :func:`solve_network` / :func:`predict_network`.

    Attributes:
        sigma_px: dot localisation std per axis (px). None: estimated from the residuals
            (``sigma_px_guess`` is used until then).
        sigma_px_guess: starting sigma when ``sigma_px`` is None, px.
        loss: robust loss of the robust stages: 'soft_l1', 'huber', 'cauchy' or 'linear'.
        loss_scale_sigma: the loss's f_scale, in sigmas.
        outlier_k: a dot is an outlier when its residual norm exceeds this many sigmas.
        outlier_floor_px: ... and this many pixels (noise-free data).
        photo_outlier_fraction: a photo with at least this fraction of outlier dots is excluded
            whole (wrong step, wrong photo).
        knock_chi2: a placement seen in several steps is split (knocked between photos) when
            fitting its pose separately before and after some step lowers chi^2 by more than
            this (3 extra parameters: chi^2_3 > 50 has probability ~1e-10 for a tile that did
            not move).
        knock_screen_k: placements with a dot beyond this many sigmas are tested for a knock.
        detect_faults: look for outliers, wrong photos and knocked tiles.
        max_fault_rounds: rounds of detection and re-solving.
        default_sigma_adjoin_m, default_sigma_adjoin_yaw_deg: relative prior when a placement
            with ``adjoins`` gives no sigma (Olsen & Hoover: 1.2 mm per adjoinment).
        default_sigma_survey_m, default_sigma_survey_yaw_deg: absolute prior of a surveyed
            placement that gives no sigma.
        sigma_focal_rel: weak lens prior std, relative to ``focal_length_mm``; None: no prior.
        sigma_principal_point_px: prior std of a fitted principal point about its initial value.
        fit_height_tilt: also estimate each placement's height and floor slope.
        sigma_height_m, sigma_tilt_deg: priors of those (absolute).
        engine: 'sparse_lm' (default: Levenberg-Marquardt on the analytic sparse Jacobian with
            a sparse direct solve, robust losses by reweighting) or 'least_squares'
            (scipy.optimize.least_squares, trf + lsmr, x_scale='jac', polished by Gauss-Newton).
            Both minimise the same cost; trf's inexact lsmr steps need 100+ iterations on long
            tile chains (200 cameras) where the direct solve needs ~10.
        max_iterations: iteration limit of each sparse_lm stage.
        lm_tol: relative cost decrease below which sparse_lm stops.
        max_nfev: evaluation limit of each least_squares stage.
        ftol: ftol = xtol = gtol of each least-squares stage (the Gauss-Newton polish then
            converges to the exact optimum).
        polish_iterations: Gauss-Newton iterations (sparse direct solve) after the final stage.
        compute_covariance: compute the a-posteriori covariance.
        per_photo_noise: with an estimated sigma, also estimate each photo's own dot noise
            (heteroscedastic weights: the photos' residual variances, shrunk towards the global
            sigma with ``noise_prior_dof`` pseudo-degrees of freedom); weights and covariance
            then follow each photo's localisation quality.
        noise_prior_dof: strength of that shrinkage.
    """

    sigma_px: float | None = None
    sigma_px_guess: float = 0.2
    loss: str = "soft_l1"
    loss_scale_sigma: float = 3.0
    outlier_k: float = 5.0
    outlier_floor_px: float = 0.05
    photo_outlier_fraction: float = 0.5
    knock_chi2: float = 50.0
    knock_screen_k: float = 3.0
    detect_faults: bool = True
    max_fault_rounds: int = 3
    default_sigma_adjoin_m: float = 0.0012
    default_sigma_adjoin_yaw_deg: float = 0.05
    default_sigma_survey_m: float = 0.002
    default_sigma_survey_yaw_deg: float = 0.1
    sigma_focal_rel: float | None = 0.1
    sigma_principal_point_px: float = 20.0
    fit_height_tilt: bool = False
    sigma_height_m: float = 0.005
    sigma_tilt_deg: float = 0.5
    engine: str = "sparse_lm"
    max_iterations: int = 50
    lm_tol: float = 1e-10
    max_nfev: int = 100
    ftol: float = 1e-6
    polish_iterations: int = 10
    compute_covariance: bool = True
    per_photo_noise: bool = True
    noise_prior_dof: float = 8.0


@dataclass(frozen=True)
class Fault:
    """A fault found in the data and excluded (or a placement split).

    Attributes:
        kind: 'dot', 'photo' or 'placement'.
        message: one sentence naming the photo, the dot (r, c) and/or the placement.
        photo: photo name (None for a placement fault).
        rc: the dot's (r, c) for a dot fault.
        placement: placement id involved, if any.
        residual_px: the residual norm (dot), median residual (photo) or largest residual
            (placement), px.
    """

    kind: str
    message: str
    photo: str | None = None
    rc: tuple[int, int] | None = None
    placement: str | None = None
    residual_px: float = float("nan")


@dataclass(frozen=True)
class LoopClosure:
    """Misclosure of one loop of ``adjoins`` (Olsen & Hoover Sec. 5: 50 mm over 42 adjoinments).

    ``gap_mm`` is the leave-one-out estimate of the closing adjoinment: the relative pose of
    ``placement`` with respect to ``adjoins`` that the rest of the network (data and the other
    priors) implies, minus the nominal one, i.e. the gap one would find laying the tiles around
    the loop: ``(I - H)^-1 r`` with r the closing prior's residual and H its hat block.

    Attributes:
        placement, adjoins: the closing pair.
        n_adjoinments: adjoinments around the loop.
        gap_mm: (2,) world x, y, mm.  gap_yaw_deg: yaw, deg.
        gap_std_mm: (2,) its std, mm.  per_adjoinment_mm: |gap| / n_adjoinments.
    """

    placement: str
    adjoins: str
    n_adjoinments: int
    gap_mm: tuple[float, float]
    gap_yaw_deg: float
    gap_std_mm: tuple[float, float]
    per_adjoinment_mm: float


@dataclass(frozen=True, eq=False)
class NetworkCovariance:
    """A-posteriori covariance (Pedersini Eq. 10 / A.5) of every camera and placement.

    Attributes:
        photo_names, placement_ids: order of the arrays.
        sigma_px: localisation sigma the covariance is scaled with.
        camera_centre_cov_m2: (M, 3, 3) camera centre covariance, world frame, m^2.
        camera_centre_std_m: (M, 3) std of the camera centres along world X, Y, Z, m.
        pose_cov: (M, 6, 6) covariance of (w rad, t m) of each photo's pose.
        intrinsics_cov: (M, 4, 4) covariance of (f_mm, kappa1_per_mm2, cx_px, cy_px) of each
            photo's camera (zeros for parameters held fixed).
        f_std_mm, kappa1_std_per_mm2: (M,) stds.
        placement_cov: (P, 3, 3) covariance of (x m, y m, yaw rad) of each placement's pose
            (zeros for an anchor).
        placement_std_m: (P, 2) std of x, y, m.  placement_std_yaw_deg: (P,) std of yaw, deg.
        camera_cov: (M, 10, 10) full covariance of each photo's camera in core.calib.tsai's parameter
            order (rot_x, rot_y, rot_z as a small rotation R' = exp([d]x) R, t (m), f (mm), kappa1,
            cx, cy (px); zeros for parameters held fixed), cross terms included: what propagating
            a camera's uncertainty to floor points needs (f and distance are strongly correlated).
    """

    photo_names: tuple[str, ...]
    placement_ids: tuple[str, ...]
    sigma_px: float
    camera_centre_cov_m2: np.ndarray
    camera_centre_std_m: np.ndarray
    pose_cov: np.ndarray
    intrinsics_cov: np.ndarray
    f_std_mm: np.ndarray
    kappa1_std_per_mm2: np.ndarray
    placement_cov: np.ndarray
    placement_std_m: np.ndarray
    placement_std_yaw_deg: np.ndarray
    camera_cov: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class NetworkResult:
    """Result of :func:`solve_network`.

    Attributes:
        photo_names, camera_ids: per photo.
        cameras: the refined camera of each photo (TsaiCamera).
        photo_status: 'ok' or 'excluded' per photo (an excluded photo's camera is its last
            estimate and must not be trusted).
        placements: refined placements (ids as given, plus ``<id>@<step>`` for the part of a
            knocked placement after it moved), corner_m / yaw_deg updated.
        nominal_placements: the nominal placement of each entry of ``placements``.
        corrections_mm: (P, 2) refined minus nominal corner, world x, y, mm.
        corrections_yaw_deg: (P,) refined minus nominal yaw, deg.
        residuals_px: per photo (N_j, 2) observed minus predicted pixels of every grid dot
            (NaN where not measured); excluded dots still show their residual.
        used: per photo (N_j,) bool, the dot was used in the final solve.
        rms_px, max_px, n_points: per photo over used dots (rms = sqrt(mean |r|^2)).
        rms_px_total: over all used dots.
        sigma_px: localisation sigma used for the final weights and the covariance.
        sigma_estimated: True when estimated from the residuals.
        faults: what was found and excluded (:class:`Fault`).
        loop_closures: misclosure of every loop of adjoinments (:class:`LoopClosure`).
        covariance: :class:`NetworkCovariance` (None when not computed).
        anchor_ids: placements held fixed for the gauge.
        warnings: sentences about the data (e.g. placements tied to nothing).
        cost: 0.5 * sum of squared whitened residuals (reprojection + priors) at the end.
        iterations: function evaluations over all stages.
        time_s: wall time.
    """

    photo_names: tuple[str, ...]
    camera_ids: tuple[str, ...]
    cameras: tuple[TsaiCamera, ...]
    photo_status: tuple[str, ...]
    placements: tuple[Placement, ...]
    nominal_placements: tuple[Placement, ...]
    corrections_mm: np.ndarray
    corrections_yaw_deg: np.ndarray
    residuals_px: tuple[np.ndarray, ...]
    used: tuple[np.ndarray, ...]
    rms_px: np.ndarray
    max_px: np.ndarray
    n_points: np.ndarray
    rms_px_total: float
    sigma_px: float
    sigma_estimated: bool
    faults: tuple[Fault, ...]
    loop_closures: tuple[LoopClosure, ...]
    covariance: NetworkCovariance | None
    anchor_ids: tuple[str, ...]
    warnings: tuple[str, ...]
    cost: float
    iterations: int
    time_s: float

    def camera(self, name: str) -> TsaiCamera:
        """The refined camera of photo ``name``."""
        return self.cameras[self.photo_names.index(name)]

    def placement(self, pid: str) -> Placement:
        """The refined placement ``pid``."""
        for p in self.placements:
            if p.id == pid:
                return p
        raise KeyError(pid)


# ============================================================================ small maths
def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) cross-product matrices."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors -> (N, 3, 3) matrices."""
    th = np.linalg.norm(w, axis=1)
    W = _skew(w)
    W2 = W @ W
    small = th < 1e-5
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * W2


def _left_jacobian(w: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) left Jacobians of SO(3): exp(w + d) ~ exp(J_l(w) d) exp(w)."""
    th = np.linalg.norm(w, axis=1)
    W = _skew(w)
    W2 = W @ W
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    c = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    return np.eye(3) + b[:, None, None] * W + c[:, None, None] * W2


def _distort(xu: np.ndarray, yu: np.ndarray, k: np.ndarray):
    """Tsai's X_u = X_d (1 + k r_d^2) inverted per element (Newton on r_d). NaN past a fold."""
    ru = np.hypot(xu, yu)
    rd = ru.copy()
    for _ in range(_NEWTON_ITERS):
        f = rd + k * rd**3 - ru
        df = 1.0 + 3.0 * k * rd**2
        step = f / df
        rd = rd - step
        if np.all(np.abs(step) <= 1e-14 * (1.0 + rd)):
            break
    bad = (1.0 + 3.0 * k * rd**2 <= 0) | (rd < 0) | ~np.isfinite(rd)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(ru > 0, rd / np.where(ru > 0, ru, 1.0), 1.0)
    s = np.where(bad, np.nan, s)
    return xu * s, yu * s, (rd * rd)


# ============================================================================ the model
class _Model:
    """Parameter layout, residuals and analytic sparse Jacobian of one network problem.

    Full parameter vector: [groups (G x 4: f, kappa1, cx, cy)] [photos (M x 6: w, t)]
    [placements (P x 6: dx, dy, dyaw, dz, slope_x, slope_y)]; ``free`` selects the estimated ones.
    """

    def __init__(
        self,
        problem: NetworkProblem,
        obs: Observations,
        placements: Sequence[Placement],
        options: NetworkOptions,
        sigma_px: float,
        anchors: Sequence[int],
    ):
        self.problem = problem
        self.obs = obs
        self.placements = tuple(placements)
        self.options = options
        self.sigma = float(sigma_px)
        #: per-observation noise scale (1 = the global sigma); set by the per-photo noise stage
        self.noise_scale = np.ones(len(obs.photo_idx))
        photos = problem.photos
        M, P = len(photos), len(self.placements)
        self.M, self.P = M, P
        # physical cameras
        cam_ids = [ph.camera_id or ph.name for ph in photos]
        self.group_names = list(dict.fromkeys(cam_ids))
        self.G = len(self.group_names)
        self.photo_group = np.array([self.group_names.index(c) for c in cam_ids], dtype=int)
        self.R0 = np.array([ph.initial_camera.R_cam_world for ph in photos]).reshape(M, 3, 3)
        self.sx = np.array([ph.initial_camera.sx for ph in photos])
        self.pix = np.array([ph.initial_camera.pixel_size_mm for ph in photos]).reshape(M, 2)
        self.fit_pp = np.zeros(self.G, dtype=bool)
        self.f_nom = np.full(self.G, np.nan)
        for j, ph in enumerate(photos):
            g = self.photo_group[j]
            self.fit_pp[g] |= bool(ph.fit_principal_point)
            if ph.focal_length_mm is not None and np.isnan(self.f_nom[g]):
                self.f_nom[g] = float(ph.focal_length_mm)
        self.pp0 = np.zeros((self.G, 2))
        for g in range(self.G):
            self.pp0[g] = np.mean(
                [photos[j].initial_camera.principal_point_px for j in np.flatnonzero(self.photo_group == g)], axis=0
            )
        # the prior is about the nominal principal point, not a per-view estimate of it (a single
        # planar view determines it poorly: centring the prior there would make it no prior)
        self.pp_prior = self.pp0.copy()
        for g in range(self.G):
            nominal = [
                photos[j].principal_point_prior_px
                for j in np.flatnonzero(self.photo_group == g)
                if photos[j].principal_point_prior_px is not None
            ]
            if nominal:
                self.pp_prior[g] = np.mean(np.asarray(nominal, dtype=float), axis=0)
        self.n_full = self.G * _GROUP_SIZE + M * _POSE_SIZE + P * _PL_SIZE
        self.off_p = self.G * _GROUP_SIZE
        self.off_l = self.off_p + M * _POSE_SIZE
        # observations
        self.oj = obs.photo_idx
        self.og = self.photo_group[self.oj]
        self.oi = obs.placement_idx
        self.q = obs.local_xyz_m
        self.uv = obs.uv_px
        self.K = obs.n
        self.cnom = np.array([p.corner_m for p in self.placements], dtype=float).reshape(P, 2)
        self.ynom = np.radians([p.yaw_deg for p in self.placements]).reshape(P)
        # free mask
        free = np.zeros(self.n_full, dtype=bool)
        for g in range(self.G):
            free[g * _GROUP_SIZE : g * _GROUP_SIZE + 2] = True
            if self.fit_pp[g]:
                free[g * _GROUP_SIZE + 2 : g * _GROUP_SIZE + 4] = True
        free[self.off_p : self.off_l] = True
        seen = np.bincount(self.oj, minlength=M) > 0 if self.K else np.zeros(M, dtype=bool)
        for j in np.flatnonzero(~seen):  # an excluded photo: nothing to fit
            free[self.off_p + 6 * j : self.off_p + 6 * j + 6] = False
        for g in range(self.G):
            if not seen[self.photo_group == g].any():
                free[g * _GROUP_SIZE : (g + 1) * _GROUP_SIZE] = False
        self.photo_seen = seen
        self.anchors = sorted(set(int(a) for a in anchors))
        nh = 6 if options.fit_height_tilt else 3
        for i in range(P):
            if i not in self.anchors:
                free[self.off_l + i * _PL_SIZE : self.off_l + i * _PL_SIZE + nh] = True
        self.free_self = free
        self._build_priors()

    # ----------------------------------------------------------------------------- x0
    def initial_x(self) -> np.ndarray:
        x = np.zeros(self.n_full)
        for g in range(self.G):
            js = np.flatnonzero(self.photo_group == g)
            cams = [self.problem.photos[j].initial_camera for j in js]
            x[g * 4 + 0] = np.mean([c.f_mm for c in cams])
            x[g * 4 + 1] = np.mean([c.kappa1_per_mm2 for c in cams])
            x[g * 4 + 2 : g * 4 + 4] = self.pp0[g]
        for j, ph in enumerate(self.problem.photos):
            x[self.off_p + 6 * j + 3 : self.off_p + 6 * j + 6] = ph.initial_camera.t_cam_world_m
        if self.problem.initial_placements:
            start = {p.id: p for p in self.problem.initial_placements}
            for i, p in enumerate(self.placements):
                q = start.get(p.id)
                if q is not None and i not in self.anchors:
                    x[self.off_l + 6 * i : self.off_l + 6 * i + 2] = np.subtract(q.corner_m, self.cnom[i])
                    x[self.off_l + 6 * i + 2] = np.radians(q.yaw_deg) - self.ynom[i]
        return x

    # ----------------------------------------------------------------------------- priors
    def _build_priors(self) -> None:
        o = self.options
        pls = self.placements
        idx = {p.id: i for i, p in enumerate(pls)}
        pitch = np.array([self.problem.target.pitch_length_m, self.problem.target.pitch_width_m])
        ep, eq, dn, yc, sxy, syaw = [], [], [], [], [], []
        for i, p in enumerate(pls):
            for a in p.adjoins:
                if a not in idx:
                    continue
                j = idx[a]
                if p.surveyed:
                    sm, sy = o.default_sigma_adjoin_m, o.default_sigma_adjoin_yaw_deg
                else:
                    sm = p.sigma_m if p.sigma_m is not None else o.default_sigma_adjoin_m
                    sy = p.sigma_yaw_deg if p.sigma_yaw_deg is not None else o.default_sigma_adjoin_yaw_deg
                d = self.cnom[i] - self.cnom[j]
                yaw_rel = self.ynom[i] - self.ynom[j]
                ycst = 0.0
                if p.surveyed or pls[j].surveyed:
                    rel = yaw_matrix(-pls[j].yaw_deg) @ d
                    rel = np.round(rel / pitch) * pitch
                    d = yaw_matrix(pls[j].yaw_deg) @ rel
                    snapped = np.round(yaw_rel / (np.pi / 2)) * (np.pi / 2)
                    ycst = yaw_rel - snapped
                ep.append(i), eq.append(j), dn.append(d), yc.append(ycst)
                sxy.append(sm), syaw.append(np.radians(sy))
        self.e_p = np.array(ep, dtype=int)
        self.e_q = np.array(eq, dtype=int)
        self.e_d = np.array(dn, dtype=float).reshape(-1, 2)
        self.e_yc = np.array(yc, dtype=float)
        self.e_sxy = np.array(sxy, dtype=float)
        self.e_syaw = np.array(syaw, dtype=float)
        si, ss, ssy = [], [], []
        for i, p in enumerate(pls):
            if p.surveyed:
                si.append(i)
                ss.append(p.sigma_m if p.sigma_m is not None else o.default_sigma_survey_m)
                ssy.append(
                    np.radians(p.sigma_yaw_deg if p.sigma_yaw_deg is not None else o.default_sigma_survey_yaw_deg)
                )
        self.s_i = np.array(si, dtype=int)
        self.s_sxy = np.array(ss, dtype=float)
        self.s_syaw = np.array(ssy, dtype=float)
        self.lens_g = np.flatnonzero(np.isfinite(self.f_nom)) if o.sigma_focal_rel else np.zeros(0, dtype=int)
        self.lens_sig = (o.sigma_focal_rel or 1.0) * self.f_nom[self.lens_g]
        self.pp_g = np.flatnonzero(self.fit_pp)
        self.h_i = (
            np.array([i for i in range(self.P) if i not in self.anchors], dtype=int)
            if o.fit_height_tilt
            else np.zeros(0, dtype=int)
        )
        self.n_prior = 3 * len(self.e_p) + 3 * len(self.s_i) + len(self.lens_g) + 2 * len(self.pp_g) + 3 * len(self.h_i)
        self.m = 2 * self.K + self.n_prior

    # ----------------------------------------------------------------------------- evaluation
    def _unpack(self, x):
        grp = x[: self.off_p].reshape(self.G, 4)
        pose = x[self.off_p : self.off_l].reshape(self.M, 6)
        pl = x[self.off_l :].reshape(self.P, 6)
        return grp, pose, pl

    def world_points(self, x) -> np.ndarray:
        """(K, 3) world positions of all observed dots at parameters x."""
        _, _, pl = self._unpack(x)
        Pw = self.q.copy()
        has = self.oi >= 0
        i = self.oi[has]
        th = self.ynom[i] + pl[i, 2]
        c, s = np.cos(th), np.sin(th)
        qx, qy = self.q[has, 0], self.q[has, 1]
        rx, ry = c * qx - s * qy, s * qx + c * qy
        Pw[has, 0] = self.cnom[i, 0] + pl[i, 0] + rx
        Pw[has, 1] = self.cnom[i, 1] + pl[i, 1] + ry
        Pw[has, 2] = pl[i, 3] + pl[i, 4] * rx + pl[i, 5] * ry
        return Pw

    def rotations(self, x) -> np.ndarray:
        _, pose, _ = self._unpack(x)
        return _rodrigues(pose[:, :3]) @ self.R0

    def predict_px(self, x) -> np.ndarray:
        """(K, 2) predicted pixels."""
        return self._eval(x, False)[0]

    def _eval(self, x, want_jac: bool, colmap=None):
        grp, pose, pl = self._unpack(x)
        R = _rodrigues(pose[:, :3]) @ self.R0
        oj, og, oi = self.oj, self.og, self.oi
        Pw = self.world_points(x)
        Rk = R[oj]
        y = np.einsum("kab,kb->ka", Rk, Pw)
        pc = y + pose[oj, 3:]
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            X, Y = pc[:, 0] / z, pc[:, 1] / z
        X = np.where(z > 0, X, np.nan)
        f = grp[og, 0]
        k = grp[og, 1]
        xu, yu = f * X, f * Y
        xd, yd, rd2 = _distort(xu, yu, k)
        Sx = self.sx[oj] / self.pix[oj, 0]
        Sy = 1.0 / self.pix[oj, 1]
        u = Sx * xd + grp[og, 2]
        v = Sy * yd + grp[og, 3]
        pred = np.column_stack([u, v])
        if not want_jac:
            return pred, None
        sig = self.sigma * self.noise_scale
        K = self.K
        # d(xd, yd)/d(xu, yu) = A^-1, A = a I + 2 k xd xd^T
        a = 1.0 + k * rd2
        den = a + 2.0 * k * rd2
        Ai = np.empty((K, 2, 2))
        Ai[:, 0, 0] = (1.0 - 2.0 * k * xd * xd / den) / a
        Ai[:, 1, 1] = (1.0 - 2.0 * k * yd * yd / den) / a
        Ai[:, 0, 1] = Ai[:, 1, 0] = (-2.0 * k * xd * yd / den) / a
        D = Ai * np.stack([Sx, Sy], axis=1)[:, :, None] / sig[:, None, None]  # d(u,v)/d(xu,yu) / sigma
        # intrinsics
        d_f = np.einsum("kab,kb->ka", D, np.column_stack([X, Y]))
        xdv = np.column_stack([xd, yd]) * rd2[:, None]
        d_k = -np.einsum("kab,kb->ka", D, xdv)
        # d(xu,yu)/d pc
        Dp = np.zeros((K, 2, 3))
        fz = f / z
        Dp[:, 0, 0] = fz
        Dp[:, 1, 1] = fz
        Dp[:, 0, 2] = -fz * X
        Dp[:, 1, 2] = -fz * Y
        Dpc = D @ Dp  # (K, 2, 3)
        Jl = _left_jacobian(pose[:, :3])[oj]
        d_w = -Dpc @ _skew(y) @ Jl
        d_t = Dpc
        # placements
        has = oi >= 0
        i = oi[has]
        th = self.ynom[i] + pl[i, 2]
        c, s = np.cos(th), np.sin(th)
        qx, qy = self.q[has, 0], self.q[has, 1]
        rx, ry = c * qx - s * qy, s * qx + c * qy
        dP = np.zeros((int(has.sum()), 3, 6))
        dP[:, 0, 0] = 1.0
        dP[:, 1, 1] = 1.0
        dP[:, 0, 2] = -ry
        dP[:, 1, 2] = rx
        dP[:, 2, 2] = pl[i, 4] * (-ry) + pl[i, 5] * rx
        dP[:, 2, 3] = 1.0
        dP[:, 2, 4] = rx
        dP[:, 2, 5] = ry
        d_l = Dpc[has] @ Rk[has] @ dP  # (Kp, 2, 6)

        rows2 = np.arange(2 * K).reshape(K, 2)
        rr, cc, vv = [], [], []

        def add(rows_k2, cols_kn, vals_k2n):
            nb = cols_kn.shape[1]
            rr.append(np.repeat(rows_k2[:, :, None], nb, axis=2).ravel())
            cc.append(np.repeat(cols_kn[:, None, :], 2, axis=1).ravel())
            vv.append(vals_k2n.ravel())

        gcol = og[:, None] * 4 + np.arange(4)[None, :]
        gval = np.zeros((K, 2, 4))
        gval[:, :, 0] = d_f
        gval[:, :, 1] = d_k
        gval[:, 0, 2] = 1.0 / sig
        gval[:, 1, 3] = 1.0 / sig
        add(rows2, gcol, gval)
        pcol = self.off_p + oj[:, None] * 6 + np.arange(6)[None, :]
        add(rows2, pcol, np.concatenate([d_w, d_t], axis=2))
        lcol = self.off_l + i[:, None] * 6 + np.arange(6)[None, :]
        add(rows2[has], lcol, d_l)
        pr, pcc, pv = self._prior_jac(x)
        rr.append(pr + 2 * K), cc.append(pcc), vv.append(pv)
        r = np.concatenate(rr)
        cidx = np.concatenate(cc)
        val = np.concatenate(vv)
        if colmap is None:
            colmap = np.arange(self.n_full)
        cm = colmap[cidx]
        keep = cm >= 0
        n_cols = int(colmap.max()) + 1 if colmap.size else 0
        J = sp.csr_matrix((val[keep], (r[keep], cm[keep])), shape=(self.m, n_cols))
        return pred, J

    def residuals(self, x) -> np.ndarray:
        pred = self._eval(x, False)[0]
        rep = ((pred - self.uv) / (self.sigma * self.noise_scale)[:, None]).ravel()
        return np.concatenate([rep, self._prior_res(x)])

    def jacobian(self, x, colmap=None) -> sp.csr_matrix:
        return self._eval(x, True, colmap)[1]

    # ----------------------------------------------------------------------------- priors
    def _prior_res(self, x) -> np.ndarray:
        grp, _, pl = self._unpack(x)
        out = []
        if len(self.e_p):
            p, q = self.e_p, self.e_q
            dc = (self.cnom[p] + pl[p, :2]) - (self.cnom[q] + pl[q, :2])
            a = -pl[q, 2]
            c, s = np.cos(a), np.sin(a)
            rxy = np.column_stack([c * dc[:, 0] - s * dc[:, 1], s * dc[:, 0] + c * dc[:, 1]]) - self.e_d
            ryaw = pl[p, 2] - pl[q, 2] + self.e_yc
            out.append(np.column_stack([rxy / self.e_sxy[:, None], ryaw / self.e_syaw]).ravel())
        if len(self.s_i):
            i = self.s_i
            out.append(np.column_stack([pl[i, :2] / self.s_sxy[:, None], pl[i, 2] / self.s_syaw]).ravel())
        if len(self.lens_g):
            out.append((grp[self.lens_g, 0] - self.f_nom[self.lens_g]) / self.lens_sig)
        if len(self.pp_g):
            out.append(
                ((grp[self.pp_g, 2:4] - self.pp_prior[self.pp_g]) / self.options.sigma_principal_point_px).ravel()
            )
        if len(self.h_i):
            o = self.options
            sig = np.array([o.sigma_height_m, np.radians(o.sigma_tilt_deg), np.radians(o.sigma_tilt_deg)])
            out.append((pl[self.h_i, 3:6] / sig).ravel())
        return np.concatenate(out) if out else np.zeros(0)

    def _prior_jac(self, x):
        grp, _, pl = self._unpack(x)
        rr, cc, vv = [], [], []
        row = 0
        L = self.off_l
        if len(self.e_p):
            p, q = self.e_p, self.e_q
            E = len(p)
            dc = (self.cnom[p] + pl[p, :2]) - (self.cnom[q] + pl[q, :2])
            a = -pl[q, 2]
            c, s = np.cos(a), np.sin(a)
            base = row + 3 * np.arange(E)
            sx, sy = self.e_sxy, self.e_syaw
            # r_x = (c dx - s dy)/sx ; r_y = (s dx + c dy)/sx ; d/dpl[q,2] = -d/da
            ents = [
                (0, p, 0, c / sx),
                (0, p, 1, -s / sx),
                (1, p, 0, s / sx),
                (1, p, 1, c / sx),
                (0, q, 0, -c / sx),
                (0, q, 1, s / sx),
                (1, q, 0, -s / sx),
                (1, q, 1, -c / sx),
                (0, q, 2, -(-s * dc[:, 0] - c * dc[:, 1]) / sx),
                (1, q, 2, -(c * dc[:, 0] - s * dc[:, 1]) / sx),
                (2, p, 2, 1.0 / sy),
                (2, q, 2, -1.0 / sy),
            ]
            for dr, who, k, val in ents:
                rr.append(base + dr)
                cc.append(L + who * 6 + k)
                vv.append(np.broadcast_to(val, (E,)).astype(float))
            row += 3 * E
        if len(self.s_i):
            i = self.s_i
            S = len(i)
            base = row + 3 * np.arange(S)
            for k, sig in ((0, self.s_sxy), (1, self.s_sxy), (2, self.s_syaw)):
                rr.append(base + k), cc.append(L + i * 6 + k), vv.append(1.0 / sig)
            row += 3 * S
        if len(self.lens_g):
            g = self.lens_g
            rr.append(row + np.arange(len(g))), cc.append(g * 4), vv.append(1.0 / self.lens_sig)
            row += len(g)
        if len(self.pp_g):
            g = self.pp_g
            base = row + 2 * np.arange(len(g))
            for k in (0, 1):
                rr.append(base + k), cc.append(g * 4 + 2 + k)
                vv.append(np.full(len(g), 1.0 / self.options.sigma_principal_point_px))
            row += 2 * len(g)
        if len(self.h_i):
            o = self.options
            sig = np.array([o.sigma_height_m, np.radians(o.sigma_tilt_deg), np.radians(o.sigma_tilt_deg)])
            i = self.h_i
            base = row + 3 * np.arange(len(i))
            for k in range(3):
                rr.append(base + k), cc.append(L + i * 6 + 3 + k), vv.append(np.full(len(i), 1.0 / sig[k]))
            row += 3 * len(i)
        if not rr:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0)
        return np.concatenate(rr).astype(int), np.concatenate(cc).astype(int), np.concatenate(vv)

    # ----------------------------------------------------------------------------- outputs
    def cameras(self, x) -> list[TsaiCamera]:
        grp, pose, _ = self._unpack(x)
        R = self.rotations(x)
        out = []
        for j, ph in enumerate(self.problem.photos):
            g = self.photo_group[j]
            out.append(
                ph.initial_camera.replace(
                    f_mm=grp[g, 0],
                    kappa1_per_mm2=grp[g, 1],
                    principal_point_px=(grp[g, 2], grp[g, 3]),
                    R_cam_world=R[j],
                    t_cam_world_m=pose[j, 3:],
                )
            )
        return out

    def refined_placements(self, x) -> list[Placement]:
        _, _, pl = self._unpack(x)
        out = []
        for i, p in enumerate(self.placements):
            out.append(
                Placement(
                    id=p.id,
                    kind=p.kind,
                    corner_m=tuple(self.cnom[i] + pl[i, :2]),
                    yaw_deg=float(np.degrees(self.ynom[i] + pl[i, 2])),
                    steps=p.steps,
                    adjoins=p.adjoins,
                    surveyed=p.surveyed,
                    sigma_m=p.sigma_m,
                    sigma_yaw_deg=p.sigma_yaw_deg,
                )
            )
        return out


# ============================================================================ solving helpers
def _make_loss(kind: str, n_robust: int):
    """Callable loss for least_squares: robust on the first n_robust residuals, linear after."""
    if kind == "linear":
        return "linear"
    if kind not in ("soft_l1", "huber", "cauchy"):
        raise InputError(f"unknown loss {kind!r}; use soft_l1, huber, cauchy or linear", field="loss")

    def loss(z):
        rho = np.empty((3, z.size))
        rho[0], rho[1], rho[2] = z, 1.0, 0.0
        zr = z[:n_robust]
        if kind == "soft_l1":
            t = 1.0 + zr
            rho[0, :n_robust] = 2.0 * (np.sqrt(t) - 1.0)
            rho[1, :n_robust] = 1.0 / np.sqrt(t)
            rho[2, :n_robust] = -0.5 * t**-1.5
        elif kind == "huber":
            big = zr > 1.0
            sq = np.sqrt(np.where(big, zr, 1.0))
            rho[0, :n_robust] = np.where(big, 2.0 * sq - 1.0, zr)
            rho[1, :n_robust] = np.where(big, 1.0 / sq, 1.0)
            rho[2, :n_robust] = np.where(big, -0.5 / (sq**3), 0.0)
        else:
            rho[0, :n_robust] = np.log1p(zr)
            t = 1.0 + zr
            rho[1, :n_robust] = 1.0 / t
            rho[2, :n_robust] = -1.0 / t**2
        return rho

    return loss


def _colmap(free: np.ndarray) -> np.ndarray:
    cm = np.full(free.size, -1, dtype=int)
    cm[free] = np.arange(int(free.sum()))
    return cm


def _least_squares(model: _Model, x: np.ndarray, free: np.ndarray, loss: str, options: NetworkOptions):
    """One least_squares stage on the free parameters; returns (x_full, nfev)."""
    idx = np.flatnonzero(free)
    cm = _colmap(free)
    x = x.copy()

    def full(xf):
        xx = x.copy()
        xx[idx] = xf
        return xx

    def fun(xf):
        return model.residuals(full(xf))

    def jac(xf):
        return model.jacobian(full(xf), cm)

    r0 = fun(x[idx])
    if not np.all(np.isfinite(r0)):
        bad = np.flatnonzero(~np.isfinite(r0[: 2 * model.K]))
        if bad.size:
            k = bad[0] // 2
            raise CalibrationError(
                f"photo {model.obs.photo_names[model.oj[k]]!r}: dot {model.obs.dot_label(k)} projects behind "
                "the initial camera or past its lens model: the initial camera is wrong (check the "
                "grid's (r, c) order, its position_hint_m or leftmost_dot)"
            )
        raise CalibrationError("non-finite prior residuals: check placements' sigma_m / sigma_yaw_deg")
    lossf = _make_loss(loss, 2 * model.K)
    res = least_squares(
        fun,
        x[idx],
        jac=jac,
        method="trf",
        loss=lossf,
        f_scale=options.loss_scale_sigma if loss != "linear" else 1.0,
        x_scale="jac",
        tr_solver="lsmr",
        max_nfev=options.max_nfev,
        ftol=options.ftol,
        xtol=options.ftol,
        gtol=options.ftol,
    )
    return full(res.x), int(res.nfev)


def _robust_rho(kind: str, z: np.ndarray):
    """(rho(z), rho'(z)) of scipy's robust losses (z = (r / f_scale)^2)."""
    if kind == "soft_l1":
        t = 1.0 + z
        return 2.0 * (np.sqrt(t) - 1.0), 1.0 / np.sqrt(t)
    if kind == "huber":
        big = z > 1.0
        sq = np.sqrt(np.where(big, z, 1.0))
        return np.where(big, 2.0 * sq - 1.0, z), np.where(big, 1.0 / sq, 1.0)
    if kind == "cauchy":
        return np.log1p(z), 1.0 / (1.0 + z)
    return z, np.ones_like(z)


def _sparse_lm(model: _Model, x: np.ndarray, free: np.ndarray, loss: str, options: NetworkOptions, max_iterations: int):
    """Levenberg-Marquardt with a sparse direct solve of the (Jacobi-scaled) normal equations.

    Robust losses by iteratively reweighted least squares: the pixel residuals get the weights
    rho'((r / c)^2) (c = ``loss_scale_sigma``, residuals already whitened), the priors weight
    1, and a step is accepted only if the true robust cost decreases. With ``loss='linear'`` it
    is damped Gauss-Newton and converges (quadratically) to the exact least-squares optimum.
    Returns (x, function evaluations).
    """
    idx = np.flatnonzero(free)
    cm = _colmap(free)
    n_rob = 2 * model.K if loss != "linear" else 0
    c2 = options.loss_scale_sigma**2

    def cost_w(r):
        if not np.all(np.isfinite(r)):
            return np.inf, None
        rho, rho1 = _robust_rho(loss, r[:n_rob] ** 2 / c2)
        cost = 0.5 * (c2 * float(rho.sum()) + float(r[n_rob:] @ r[n_rob:]))
        return cost, np.concatenate([rho1, np.ones(r.size - n_rob)])

    x = x.copy()
    r = model.residuals(x)
    cost, w = cost_w(r)
    if not np.isfinite(cost):
        bad = np.flatnonzero(~np.isfinite(r[: 2 * model.K]))
        k = bad[0] // 2 if bad.size else 0
        raise CalibrationError(
            f"photo {model.obs.photo_names[model.oj[k]]!r}: dot {model.obs.dot_label(k)} projects behind "
            "the initial camera or past its lens model: the initial camera is wrong (check the "
            "grid's (r, c) order, its position_hint_m or leftmost_dot)"
        )
    lam = 1e-4
    n_eval = 1
    for _ in range(max_iterations):
        J = model.jacobian(x, cm)
        Jw = sp.diags(np.sqrt(w)) @ J
        N = (Jw.T @ Jw).tocsc()
        g = J.T @ (w * r)
        d = np.sqrt(np.maximum(N.diagonal(), 1e-300))
        Dinv = sp.diags(1.0 / d)
        Ns = (Dinv @ N @ Dinv).tocsc()
        gs = g / d
        improved = False
        rel = 0.0
        for _try in range(12):
            A = (Ns + sp.identity(Ns.shape[0], format="csc") * lam).tocsc()
            try:
                step = -splu(A, permc_spec="COLAMD").solve(gs) / d
            except RuntimeError:
                lam *= 10.0
                continue
            xn = x.copy()
            xn[idx] += step
            rn = model.residuals(xn)
            n_eval += 1
            cn, wn = cost_w(rn)
            if cn <= cost:
                rel = (cost - cn) / max(cost, 1e-300)
                x, r, cost, w = xn, rn, cn, wn
                lam = max(lam / 10.0, 1e-12)
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        # converged: the cost stopped moving and the (scaled) step is tiny
        if rel < options.lm_tol and np.max(np.abs(step * d)) < 1e-6 * max(1.0, np.sqrt(2 * cost)):
            break
        if rel < 1e-15:
            break
    return x, n_eval


def _robust_cost(model: _Model, x: np.ndarray, loss: str, options: NetworkOptions) -> float:
    """The cost _sparse_lm minimises (robust on the pixel residuals, plain on the priors)."""
    r = model.residuals(x)
    n_rob = 2 * model.K if loss != "linear" else 0
    c2 = options.loss_scale_sigma**2
    rho, _ = _robust_rho(loss, r[:n_rob] ** 2 / c2)
    return 0.5 * (c2 * float(rho.sum()) + float(r[n_rob:] @ r[n_rob:]))


def _solve_stage(model: _Model, x: np.ndarray, free: np.ndarray, loss: str, options: NetworkOptions):
    """One stage with the configured engine; 'least_squares' is then polished by Gauss-Newton."""
    if options.engine == "least_squares":
        x, n = _least_squares(model, x, free, loss, options)
        if loss == "linear":
            x, n2 = _sparse_lm(model, x, free, "linear", options, options.polish_iterations)
            n += n2
        return x, n
    if options.engine != "sparse_lm":
        raise InputError(f"unknown engine {options.engine!r}; use 'sparse_lm' or 'least_squares'", field="engine")
    return _sparse_lm(model, x, free, loss, options, options.max_iterations)


# ============================================================================ covariance
def _block_tridiagonal_selected_inverse(S: sp.spmatrix):
    """Selected inverse of a sparse SPD matrix: every entry of S^-1 inside S's band after a
    reverse Cuthill-McKee reordering (a block-tridiagonal recursion, O(n b^2)).

    Returns a function ``get(I, J) -> S^-1[I][:, J]`` valid for index pairs within the band.
    """
    n = S.shape[0]
    if n == 0:
        return lambda I, J: np.zeros((len(I), len(J)))
    if n <= _DENSE_LIMIT:
        Z = np.linalg.inv(S.toarray())
        Z = 0.5 * (Z + Z.T)
        return lambda I, J: Z[np.ix_(np.asarray(I, dtype=int), np.asarray(J, dtype=int))]
    S = S.tocsr()
    perm = reverse_cuthill_mckee(S, symmetric_mode=True)
    inv_perm = np.empty(n, dtype=int)
    inv_perm[perm] = np.arange(n)
    Sp = S[perm][:, perm].tocoo()
    bw = int(np.max(np.abs(Sp.row - Sp.col))) if Sp.nnz else 0
    b = max(bw, 1)
    nb = -(-n // b)
    npad = nb * b
    Dg = np.zeros((nb, b, b))
    Of = np.zeros((max(nb - 1, 1), b, b))
    r, c, v = Sp.row, Sp.col, Sp.data
    br, bc = r // b, c // b
    m = br == bc
    np.add.at(Dg, (br[m], r[m] % b, c[m] % b), v[m])
    m = bc == br + 1
    np.add.at(Of, (br[m], r[m] % b, c[m] % b), v[m])
    for k in range(n, npad):  # padding: decoupled unit diagonal
        Dg[k // b, k % b, k % b] = 1.0
    Sinv = np.zeros((nb, b, b))
    for k in range(nb):
        Sk = Dg[k] if k == 0 else Dg[k] - Of[k - 1].T @ (Sinv[k - 1] @ Of[k - 1])
        Sinv[k] = np.linalg.inv(0.5 * (Sk + Sk.T))
    Zd = np.zeros((nb, b, b))
    Zo = np.zeros((max(nb - 1, 1), b, b))
    Zd[nb - 1] = Sinv[nb - 1]
    for k in range(nb - 2, -1, -1):
        X = Sinv[k] @ Of[k]
        Zo[k] = -X @ Zd[k + 1]
        Zd[k] = Sinv[k] + X @ Zd[k + 1] @ X.T
        Zd[k] = 0.5 * (Zd[k] + Zd[k].T)

    def get(I, J):
        I = inv_perm[np.asarray(I, dtype=int)]
        J = inv_perm[np.asarray(J, dtype=int)]
        II, JJ = np.meshgrid(I, J, indexing="ij")
        bi, bj = II // b, JJ // b
        oi, oj = II % b, JJ % b
        out = np.full(II.shape, np.nan)
        m0 = bi == bj
        out[m0] = Zd[bi[m0], oi[m0], oj[m0]]
        m1 = bj == bi + 1
        out[m1] = Zo[bi[m1], oi[m1], oj[m1]]
        m2 = bi == bj + 1
        out[m2] = Zo[bj[m2], oj[m2], oi[m2]]
        if np.any(np.isnan(out)):
            raise CalibrationError("internal: requested covariance entry outside the band")
        return out

    return get


def _centre_jacobian(R: np.ndarray, t: np.ndarray, w: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """d(camera centre)/d(w, t) (3, 6) for R = exp([w]x) R0, c = -R^T t."""
    # c = -R0^T exp(-w) t ;  d exp(-w) t / dw = [exp(-w) t]x J_l(-w)
    e = (R @ R0.T).T @ t  # exp(-w) t
    dw = -R0.T @ _skew(e[None])[0] @ _left_jacobian(-w[None])[0]
    return np.hstack([dw, -R.T])


def _covariance(model: _Model, x: np.ndarray, free: np.ndarray):
    """Sparse a-posteriori covariance (Pedersini Eq. A.5) from the whitened Jacobian at x.

    Returns (NetworkCovariance, getZ) where getZ(i_placement, j_placement) returns the 6x6
    (full placement parameter) cross-covariance, zeros where fixed.
    """
    cm = _colmap(free)
    J = model.jacobian(x, cm).tocsc()
    N = (J.T @ J).tocsc()
    nfree = N.shape[0]
    # which free params are camera-side (groups + poses) vs placement-side
    full_idx = np.flatnonzero(free)
    is_cam = full_idx < model.off_l
    cam_f = np.flatnonzero(is_cam)
    pl_f = np.flatnonzero(~is_cam)
    # camera blocks: per group, its params and its photos' poses
    blocks = []
    for g in range(model.G):
        cols = [cm[g * 4 + k] for k in range(4) if cm[g * 4 + k] >= 0]
        for j in np.flatnonzero(model.photo_group == g):
            cols += [cm[model.off_p + 6 * j + k] for k in range(6) if cm[model.off_p + 6 * j + k] >= 0]
        blocks.append(np.array(cols, dtype=int))
    Ncc = N[cam_f][:, cam_f].tocsc()
    Ncl = N[cam_f][:, pl_f].tocsc()
    Nll = N[pl_f][:, pl_f].tocsc()
    pos_in_cam = np.full(nfree, -1, dtype=int)
    pos_in_cam[cam_f] = np.arange(cam_f.size)
    Ainv_blocks = []
    rr, cc, vv = [], [], []
    for blk in blocks:
        loc = pos_in_cam[blk]
        if loc.size == 0:
            Ainv_blocks.append(np.zeros((0, 0)))
            continue
        A = Ncc[loc][:, loc].toarray()
        try:
            Ai = np.linalg.inv(A)
        except np.linalg.LinAlgError:
            raise CalibrationError(
                "a camera's parameters are not determined by its dots (too few or degenerate)"
            ) from None
        Ainv_blocks.append(Ai)
        ii, jj = np.meshgrid(loc, loc, indexing="ij")
        rr.append(ii.ravel()), cc.append(jj.ravel()), vv.append(Ai.ravel())
    Ainv = (
        sp.csc_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=(cam_f.size, cam_f.size))
        if rr
        else sp.csc_matrix((0, 0))
    )
    X = (Ainv @ Ncl).tocsc()  # A^-1 B
    S = (Nll - Ncl.T @ X).tocsc()
    S = 0.5 * (S + S.T)
    getZ = _block_tridiagonal_selected_inverse(S)
    pos_in_pl = np.full(nfree, -1, dtype=int)
    pos_in_pl[pl_f] = np.arange(pl_f.size)

    M, P = model.M, model.P
    pose_cov = np.zeros((M, 6, 6))
    intr_cov = np.zeros((M, 4, 4))
    cam_cov = np.zeros((M, 10, 10))
    cen_cov = np.zeros((M, 3, 3))
    grp, pose, _ = model._unpack(x)
    R = model.rotations(x)
    Xr = X.tocsr()
    for g, blk in enumerate(blocks):
        loc = pos_in_cam[blk]
        if loc.size == 0:
            continue
        Xa = Xr[loc]
        cols = np.unique(Xa.indices)
        Ca = Ainv_blocks[g].copy()
        if cols.size:
            Xd = Xa[:, cols].toarray()
            Z = getZ(cols, cols)
            Ca += Xd @ Z @ Xd.T
        # unpack into intrinsics / poses
        gi = [k for k in range(4) if cm[g * 4 + k] >= 0]
        ng = len(gi)
        ci = np.zeros((4, 4))
        ci[np.ix_(gi, gi)] = Ca[:ng, :ng]
        for n_ph, j in enumerate([j for j in np.flatnonzero(model.photo_group == g) if model.photo_seen[j]]):
            s0 = ng + 6 * n_ph
            pc6 = Ca[s0 : s0 + 6, s0 : s0 + 6]
            pose_cov[j] = pc6
            intr_cov[j] = ci
            # full camera block [w, t | f, k1, cx, cy] with cross terms, w -> left perturbation
            sel = np.r_[s0 : s0 + 6, 0:ng]
            full = np.zeros((10, 10))
            where = np.r_[0:6, [6 + k for k in gi]]
            full[np.ix_(where, where)] = Ca[np.ix_(sel, sel)]
            T = np.eye(10)
            T[:3, :3] = _left_jacobian(pose[j, :3][None])[0]
            cam_cov[j] = T @ full @ T.T
            A3 = _centre_jacobian(R[j], pose[j, 3:], pose[j, :3], model.R0[j])
            cen_cov[j] = A3 @ pc6 @ A3.T
    pl_cov = np.zeros((P, 3, 3))

    def pl_full_idx(i):
        return np.array([cm[model.off_l + 6 * i + k] for k in range(6)])

    for i in range(P):
        fi = pl_full_idx(i)[:3]
        ok = fi >= 0
        if ok.any():
            loc = pos_in_pl[fi[ok]]
            Z = getZ(loc, loc)
            blk = np.zeros((3, 3))
            blk[np.ix_(ok, ok)] = Z
            pl_cov[i] = blk

    def cross(i, j):
        fi, fj = pl_full_idx(i), pl_full_idx(j)
        oi, oj = fi >= 0, fj >= 0
        out = np.zeros((6, 6))
        if oi.any() and oj.any():
            out[np.ix_(oi, oj)] = getZ(pos_in_pl[fi[oi]], pos_in_pl[fj[oj]])
        return out

    cov = NetworkCovariance(
        photo_names=model.obs.photo_names,
        placement_ids=tuple(p.id for p in model.placements),
        sigma_px=model.sigma,
        camera_centre_cov_m2=cen_cov,
        camera_centre_std_m=np.sqrt(np.maximum(np.diagonal(cen_cov, axis1=1, axis2=2), 0.0)),
        pose_cov=pose_cov,
        intrinsics_cov=intr_cov,
        f_std_mm=np.sqrt(np.maximum(intr_cov[:, 0, 0], 0.0)),
        kappa1_std_per_mm2=np.sqrt(np.maximum(intr_cov[:, 1, 1], 0.0)),
        placement_cov=pl_cov,
        placement_std_m=np.sqrt(np.maximum(np.diagonal(pl_cov, axis1=1, axis2=2)[:, :2], 0.0)),
        placement_std_yaw_deg=np.degrees(np.sqrt(np.maximum(pl_cov[:, 2, 2], 0.0))),
        camera_cov=cam_cov,
    )
    return cov, cross


# ============================================================================ gauge and graph
def _gauge_anchors(problem: NetworkProblem, obs: Observations, placements: Sequence[Placement]):
    """Anchor placements (held at nominal) and warnings (see the module docstring)."""
    P, M = len(placements), len(problem.photos)
    idx = {p.id: i for i, p in enumerate(placements)}
    anchors = []
    if problem.anchor_id is not None:
        if problem.anchor_id not in idx:
            raise InputError(f"anchor {problem.anchor_id!r} is not a placement id", field="anchor_id")
        anchors.append(idx[problem.anchor_id])
    surveyed = [i for i, p in enumerate(placements) if p.surveyed]
    if not anchors and not surveyed and P:
        anchors.append(0)
    warnings = []
    if P == 0:
        return anchors, warnings
    # graph: nodes 0..P-1 placements, P..P+M-1 photos
    rows, cols = [], []
    for i, p in enumerate(placements):
        for a in p.adjoins:
            if a in idx:
                rows.append(i), cols.append(idx[a])
    has = obs.placement_idx >= 0
    rows += list(obs.placement_idx[has])
    cols += list(P + obs.photo_idx[has])
    n = P + M
    Gm = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    ncomp, lab = connected_components(Gm, directed=False)
    grounded = np.zeros(ncomp, dtype=bool)
    for i in anchors + surveyed:
        grounded[lab[i]] = True
    fixed_photos = np.unique(obs.photo_idx[~has])
    for j in fixed_photos:
        grounded[lab[P + j]] = True
    for cidx in range(ncomp):
        if grounded[cidx]:
            continue
        members = np.flatnonzero(lab[:P] == cidx)
        if members.size == 0:
            continue
        a = int(members[0])
        anchors.append(a)
        ph = [problem.photos[j - P].name for j in np.flatnonzero(lab == cidx) if j >= P]
        warnings.append(
            f"placements {', '.join(placements[m].id for m in members[:6])}"
            f"{' ...' if members.size > 6 else ''} are tied to no anchor, survey or prior chain: "
            f"{placements[a].id} is held at its nominal pose"
            + (f" and the world poses of {', '.join(ph[:6])} rest on it" if ph else "")
            + "; add an adjoins link or survey one of them"
        )
    return anchors, warnings


def _adjoin_cycles(placements: Sequence[Placement]):
    """Closing edges of the adjoins graph and their loop lengths.

    Edges are taken in laying order (placements in input order, each one's ``adjoins`` in
    order); an edge joining two placements already connected closes a loop (Kruskal with a
    union-find), so the closing edge of a leapfrog loop is the last tile's link to the first.
    """
    idx = {p.id: i for i, p in enumerate(placements)}
    n = len(placements)
    sets = DisjointSets(n)
    adj: dict[int, list[int]] = {i: [] for i in range(n)}
    out = []
    k = 0
    for i, p in enumerate(placements):
        for a in p.adjoins:
            if a not in idx:
                continue
            j = idx[a]
            if sets.union(i, j):
                adj[i].append(j), adj[j].append(i)
            else:
                # loop length: tree path i -> j (BFS) + this edge
                prev = {i: None}
                queue = [i]
                while queue and j not in prev:
                    u = queue.pop(0)
                    for v in adj[u]:
                        if v not in prev:
                            prev[v] = u
                            queue.append(v)
                length, v = 1, j
                while prev.get(v) is not None:
                    v = prev[v]
                    length += 1
                out.append((k, i, j, length))
            k += 1
    return out


# ============================================================================ faults
def _detect_faults(model: _Model, x: np.ndarray, sigma_px: float, options: NetworkOptions, placements, knock_test=None):
    """Outlier dots, wrong photos, knocked placements. Returns (faults, drop_mask, splits)."""
    obs = model.obs
    pred = model.predict_px(x)
    e = np.linalg.norm(pred - model.uv, axis=1)
    e = np.where(np.isfinite(e), e, np.inf)
    thr = max(options.outlier_k * sigma_px, options.outlier_floor_px)
    out = e > thr
    faults: list[Fault] = []
    drop = np.zeros(obs.n, dtype=bool)
    ids = [p.id for p in placements]
    # photos
    bad_photos = set()
    for j in np.unique(model.oj[out]):
        mine = model.oj == j
        frac = out[mine].mean()
        if mine.sum() >= 4 and frac >= options.photo_outlier_fraction:
            bad_photos.add(int(j))
            s = obs.photo_steps[j]
            med = float(np.median(e[mine]))
            faults.append(
                Fault(
                    "photo",
                    f"photo {obs.photo_names[j]!r}"
                    + (f" (step {s})" if s is not None else "")
                    + f": {int(out[mine].sum())} of {int(mine.sum())} dots disagree with "
                    + (f"the placements of step {s}" if s is not None else "their world points")
                    + f" (median {med:.2f} px, threshold {thr:.2f} px): was it taken in another "
                    "step, or is it another camera's photo? Excluded.",
                    photo=obs.photo_names[j],
                    residual_px=med,
                )
            )
            drop |= mine
    # placements seen in several steps with suspicious dots: a likelihood-ratio test of "one
    # pose" against "moved before step s" (knock_test re-solves the network with the split)
    splits = []
    steps_arr = np.array([obs.photo_steps[j] if obs.photo_steps[j] is not None else -1 for j in model.oj])
    usable = ~drop
    explained = np.zeros(obs.n, dtype=bool)
    suspicious = usable & (e > options.knock_screen_k * sigma_px)
    for i in np.unique(model.oi[suspicious]):
        if i < 0:
            continue
        mine_k = np.flatnonzero(usable & (model.oi == i))
        st = np.unique(steps_arr[mine_k])
        if st.size < 2 or knock_test is None:
            continue
        best, s_best = knock_test(int(i), [int(v) for v in st[1:]], usable)
        if s_best is None or best < options.knock_chi2:
            continue
        before = [int(v) for v in st[st < s_best]]
        after = [int(v) for v in st[st >= s_best]]
        ph_b = sorted({obs.photo_names[j] for j in np.unique(model.oj[mine_k[steps_arr[mine_k] < s_best]])})
        ph_a = sorted({obs.photo_names[j] for j in np.unique(model.oj[mine_k[steps_arr[mine_k] >= s_best]])})
        emax = float(np.max(e[mine_k]))
        new_id = f"{ids[i]}@{s_best}"
        faults.append(
            Fault(
                "placement",
                f"placement {ids[i]!r}: its dots in photo(s) {', '.join(ph_a)} "
                f"(step(s) {', '.join(map(str, after))}) disagree with photo(s) {', '.join(ph_b)} "
                f"(step(s) {', '.join(map(str, before))}) (chi^2 drops by {best:.0f} when it may move, "
                f"dots up to {emax:.2f} px off): the tile moved before step {s_best} (knocked?). "
                f"Split: {new_id!r} (steps {', '.join(map(str, after))}) is solved free, with no prior.",
                placement=ids[i],
                residual_px=emax,
            )
        )
        splits.append((int(i), s_best))
        explained[mine_k] = True
    rest = out & ~drop & ~explained
    # single dots
    for k in np.flatnonzero(rest):
        j = model.oj[k]
        i = model.oi[k]
        pl = f" on placement {ids[i]!r}" if i >= 0 else ""
        faults.append(
            Fault(
                "dot",
                f"photo {obs.photo_names[j]!r}: dot {obs.dot_label(k)}{pl} is off by "
                f"{e[k]:.2f} px ({e[k] / sigma_px:.1f} sigma): excluded (occluded, mis-detected "
                "or a stray blob?)",
                photo=obs.photo_names[j],
                rc=tuple(int(v) for v in obs.rc[k]),
                placement=ids[i] if i >= 0 else None,
                residual_px=float(e[k]),
            )
        )
        drop[k] = True
    return faults, drop, splits


def _apply_splits(obs: Observations, placements: list[Placement], splits, x_pl: dict):
    """Split placements at a step: later-step dots go to a new free placement."""
    placements = list(placements)
    pl_idx = obs.placement_idx.copy()
    steps_arr = np.array([obs.photo_steps[j] if obs.photo_steps[j] is not None else -1 for j in obs.photo_idx])
    for i, s in splits:
        p = placements[i]
        new = Placement(
            id=f"{p.id}@{s}",
            kind=p.kind,
            corner_m=p.corner_m,
            yaw_deg=p.yaw_deg,
            steps=tuple(t for t in p.steps if t >= s),
            adjoins=(),
            surveyed=False,
        )
        placements[i] = Placement(
            id=p.id,
            kind=p.kind,
            corner_m=p.corner_m,
            yaw_deg=p.yaw_deg,
            steps=tuple(t for t in p.steps if t < s),
            adjoins=p.adjoins,
            surveyed=p.surveyed,
            sigma_m=p.sigma_m,
            sigma_yaw_deg=p.sigma_yaw_deg,
        )
        placements.append(new)
        x_pl[len(placements) - 1] = x_pl.get(i)
        pl_idx[(obs.placement_idx == i) & (steps_arr >= s)] = len(placements) - 1
    obs2 = Observations(
        obs.photo_idx,
        pl_idx,
        obs.local_xyz_m,
        obs.uv_px,
        obs.rc,
        obs.photo_names,
        tuple(p.id for p in placements),
        obs.photo_steps,
    )
    return obs2, placements


# ============================================================================ sigma
def _update_noise_scale(model: _Model, x: np.ndarray, prior_dof: float) -> float:
    """Per-photo dot noise (heteroscedastic weighting); returns the largest relative change.

    Photos differ in how well their dots are located (size of the dots in the image, focus,
    lighting), and one global sigma over- or under-weights them and mis-states their covariance.
    Each photo's scale is its residual variance over its degrees of freedom (2 n_j - 8: pose,
    f, kappa1), shrunk towards the global sigma with ``prior_dof`` pseudo-degrees of freedom
    (a conjugate prior: a photo with few dots keeps close to the global value).
    """
    e2 = np.sum((model.predict_px(x) - model.uv) ** 2, axis=1)
    pj = model.obs.photo_idx
    new = model.noise_scale.copy()
    glob2 = model.sigma**2
    for j in np.unique(pj):
        m = (pj == j) & np.isfinite(e2)
        if not m.any():
            continue
        dof = max(2.0 * m.sum() - 8.0, 1.0)
        v = float(np.sum(e2[m]) / glob2)  # residual SS in units of the global sigma^2
        s2 = (v + prior_dof) / (dof + prior_dof)
        new[pj == j] = np.sqrt(s2)
    new /= np.exp(np.mean(np.log(new)))  # keep the global sigma meaningful
    change = float(np.max(np.abs(new / model.noise_scale - 1.0)))
    model.noise_scale = new
    return change


def _estimate_sigma(model: _Model, x: np.ndarray, free: np.ndarray) -> float:
    """Localisation sigma from the residuals: RSS_px / (rows - params - chi2_priors)."""
    r = model.residuals(x)
    rep = r[: 2 * model.K] * model.sigma  # residuals / noise_scale: unit-weight px
    pri = r[2 * model.K :]
    dof = r.size - int(free.sum()) - float(pri @ pri)
    dof = max(dof, 1.0)
    return float(np.sqrt(float(rep @ rep) / dof))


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
    _check_problem(problem)
    o = options
    obs_all = build_observations(problem.photos, problem.placements, problem.target, require_points=True)
    placements = list(problem.placements)
    sigma = float(o.sigma_px if o.sigma_px is not None else o.sigma_px_guess)
    total_steps = 5
    call(progress, 0, total_steps, "building the network")
    obs = obs_all
    anchors, warnings = _gauge_anchors(problem, obs, placements)
    model = _Model(problem, obs, placements, o, sigma, anchors)
    x = model.initial_x()
    nfev = 0
    # MVSC: placements at nominal
    free_cam = model.free_self.copy()
    free_cam[model.off_l :] = False
    call(progress, 1, total_steps, "cameras on nominal placements (MVSC)")
    x, n = _solve_stage(model, x, free_cam, o.loss, o)
    nfev += n
    call(progress, 2, total_steps, "cameras and placements jointly (MVMC, robust)")
    x, n = _solve_stage(model, x, model.free_self, o.loss, o)
    nfev += n
    faults: list[Fault] = []
    dropped = np.zeros(obs_all.n, dtype=bool)  # in obs_all indexing
    keep_idx = np.arange(obs_all.n)
    excluded_photos: set[int] = set()
    if o.detect_faults:
        for _round in range(o.max_fault_rounds):
            sig_det = sigma if o.sigma_px is not None else _robust_sigma(model, x)
            cost_now = _robust_cost(model, x, o.loss, o)

            def knock_test(
                i, change_steps, usable, model=model, x=x, obs=obs, placements=placements, cost_now=cost_now
            ):
                """2 x robust-cost drop when placement i may move before each step; best one."""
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
                        {k: x[model.off_l + 6 * k : model.off_l + 6 * k + 6] for k in range(model.P)},
                    )
                    x0, _ = _sparse_lm(base_model, x0, base_model.free_self, o.loss, o, 10)
                    c0 = _robust_cost(base_model, x0, o.loss, o)
                else:
                    x0 = x
                for s_change in change_steps:
                    x_pl = {
                        k: x0[base_model.off_l + 6 * k : base_model.off_l + 6 * k + 6].copy()
                        for k in range(base_model.P)
                    }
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
            x_pl = {i: x[model.off_l + 6 * i : model.off_l + 6 * i + 6].copy() for i in range(model.P)}
            if splits:
                obs, placements = _apply_splits(obs, placements, splits, x_pl)
                obs_all = Observations(
                    obs_all.photo_idx,
                    _remap_split(obs_all, obs, keep_idx),
                    obs_all.local_xyz_m,
                    obs_all.uv_px,
                    obs_all.rc,
                    obs_all.photo_names,
                    obs.placement_ids,
                    obs_all.photo_steps,
                )
            dropped[keep_idx[drop]] = True
            keep_idx = keep_idx[~drop]
            obs = obs.subset(~drop)
            x_old, model_old = x, model
            anchors, w2 = _gauge_anchors(problem, obs, placements)
            model = _Model(problem, obs, placements, o, sigma, anchors)
            x = _transfer_x(model_old, x_old, model, x_pl)
            x, n = _solve_stage(model, x, model.free_self, o.loss, o)
            nfev += n
        warnings += [w for w in _gauge_anchors(problem, obs, placements)[1] if w not in warnings]
    call(progress, 3, total_steps, "final least squares on inliers")
    sigma_est = False
    for _it in range(6):
        x, n = _solve_stage(model, x, model.free_self, "linear", o)
        nfev += n
        if o.sigma_px is not None:
            break
        s_new = max(_estimate_sigma(model, x, model.free_self), 1e-6)
        sigma_est = True
        change = abs(s_new - model.sigma) / model.sigma
        model.sigma = s_new
        sigma = s_new
        if o.per_photo_noise:
            change = max(change, _update_noise_scale(model, x, o.noise_prior_dof))
        if change < 0.02:
            break
    call(progress, 4, total_steps, "covariance")
    cov, cross = (None, None)
    if o.compute_covariance:
        cov, cross = _covariance(model, x, model.free_self)
    loops = _loop_closures(model, x, cross) if cross is not None else ()
    for lc in loops:
        sd = float(np.hypot(*lc.gap_std_mm))
        gap = float(np.hypot(*lc.gap_mm))
        if sd > 0 and gap > 5.0 * sd:
            warnings.append(
                f"loop closure {lc.placement} -> {lc.adjoins}: the rest of the network puts them "
                f"{gap:.1f} mm (std {sd:.1f} mm) from their nominal relative pose: the loop was not "
                "really closed there, or a tile in the loop moved; check that adjoinment"
            )
    res = _make_result(
        problem,
        model,
        x,
        obs_all,
        keep_idx,
        placements,
        faults,
        excluded_photos,
        loops,
        cov,
        anchors,
        warnings,
        sigma,
        sigma_est,
        nfev,
        t0,
    )
    call(progress, 5, total_steps, "done")
    return res


def _remap_split(obs_all: Observations, obs: Observations, keep_idx: np.ndarray) -> np.ndarray:
    """Placement indices of all observations after a split (kept ones follow the split model)."""
    pl = obs_all.placement_idx.copy()
    pl[keep_idx] = obs.placement_idx
    return pl


def _robust_sigma(model: _Model, x: np.ndarray) -> float:
    """sigma per axis from the median residual norm (2-D Gaussian: median |e|^2 = 2 ln 2 sigma^2),
    inflated for the degrees of freedom the fit took."""
    e = np.linalg.norm(model.predict_px(x) - model.uv, axis=1)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return model.sigma
    s = float(np.sqrt(np.median(e**2) / (2 * np.log(2))))
    n_cam = model.G * 2 + model.M * 6
    dof = max(2 * model.K - n_cam, 1)
    return s * math.sqrt(2 * model.K / dof)


def _transfer_x(old: _Model, x_old: np.ndarray, new: _Model, x_pl: dict) -> np.ndarray:
    """Carry parameters over to a rebuilt model (same photos; placements possibly split)."""
    x = np.zeros(new.n_full)
    x[: new.off_l] = x_old[: old.off_l]
    for i in range(new.P):
        v = x_pl.get(i)
        if v is not None:
            x[new.off_l + 6 * i : new.off_l + 6 * i + 6] = v
    return x


def _loop_closures(model: _Model, x: np.ndarray, cross) -> tuple[LoopClosure, ...]:
    cyc = _adjoin_cycles(model.placements)
    if not cyc:
        return ()
    r_pr = model._prior_res(x)
    cm = np.arange(model.n_full)
    J = model.jacobian(x, cm).tocsr()[2 * model.K :]
    out = []
    for e, i, j, length in cyc:
        r = r_pr[3 * e : 3 * e + 3]
        Je = J[3 * e : 3 * e + 3].toarray()
        ci = model.off_l + 6 * i + np.arange(6)
        cj = model.off_l + 6 * j + np.arange(6)
        Jij = np.hstack([Je[:, ci], Je[:, cj]])
        C = np.block([[cross(i, i), cross(i, j)], [cross(j, i), cross(j, j)]])
        H = Jij @ C @ Jij.T
        try:
            Minv = np.linalg.inv(np.eye(3) - H)
        except np.linalg.LinAlgError:
            continue
        loo = Minv @ r
        sd = np.sqrt(np.maximum(np.diag(Minv), 0.0))
        s_xy, s_yaw = model.e_sxy[e], model.e_syaw[e]
        gap = loo[:2] * s_xy * 1000.0
        out.append(
            LoopClosure(
                placement=model.placements[i].id,
                adjoins=model.placements[j].id,
                n_adjoinments=int(length),
                gap_mm=(float(gap[0]), float(gap[1])),
                gap_yaw_deg=float(np.degrees(loo[2] * s_yaw)),
                gap_std_mm=(float(sd[0] * s_xy * 1000), float(sd[1] * s_xy * 1000)),
                per_adjoinment_mm=float(np.hypot(*gap) / length),
            )
        )
    return tuple(out)


def _make_result(
    problem,
    model: _Model,
    x,
    obs_all: Observations,
    keep_idx,
    placements,
    faults,
    excluded_photos,
    loops,
    cov,
    anchors,
    warnings,
    sigma,
    sigma_est,
    nfev,
    t0,
) -> NetworkResult:
    M = model.M
    cams = model.cameras(x)
    # residuals for every observation (also excluded ones), through a model on all of them
    full_model = _Model(problem, obs_all, placements, model.options, sigma, anchors)
    xf = np.zeros(full_model.n_full)
    xf[: full_model.off_l] = x[: model.off_l]
    xf[full_model.off_l :] = x[model.off_l : model.off_l + 6 * len(placements)]
    pred = full_model.predict_px(xf)
    resid = obs_all.uv_px - pred
    used_mask = np.zeros(obs_all.n, dtype=bool)
    used_mask[keep_idx] = True
    res_list, used_list, rms, mx, npts = [], [], np.zeros(M), np.zeros(M), np.zeros(M, dtype=int)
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
    all_e = np.linalg.norm(resid[used_mask], axis=1)
    refined = model.refined_placements(x)
    nominal = []
    orig = {p.id: p for p in problem.placements}
    for p in placements:
        base = orig.get(p.id) or orig.get(p.id.split("@")[0])
        nominal.append(base if base is not None else p)
    corr = np.array([np.subtract(r.corner_m, nm.corner_m) * 1000.0 for r, nm in zip(refined, nominal)]).reshape(-1, 2)
    corr_yaw = np.array([r.yaw_deg - nm.yaw_deg for r, nm in zip(refined, nominal)])
    r = model.residuals(x)
    status = tuple("excluded" if j in excluded_photos else "ok" for j in range(M))
    return NetworkResult(
        photo_names=tuple(ph.name for ph in problem.photos),
        camera_ids=tuple(ph.camera_id or ph.name for ph in problem.photos),
        cameras=tuple(cams),
        photo_status=status,
        placements=tuple(refined),
        nominal_placements=tuple(nominal),
        corrections_mm=corr,
        corrections_yaw_deg=corr_yaw,
        residuals_px=tuple(res_list),
        used=tuple(used_list),
        rms_px=rms,
        max_px=mx,
        n_points=npts,
        rms_px_total=float(np.sqrt(np.mean(all_e**2))) if all_e.size else float("nan"),
        sigma_px=float(sigma),
        sigma_estimated=bool(sigma_est),
        faults=tuple(faults),
        loop_closures=tuple(loops),
        covariance=cov,
        anchor_ids=tuple(placements[a].id for a in anchors),
        warnings=tuple(warnings),
        cost=0.5 * float(r @ r),
        iterations=int(nfev),
        time_s=time.perf_counter() - t0,
    )


# ============================================================================ prediction
def predict_network(
    problem: NetworkProblem, sigma_px: float, options: NetworkOptions = NetworkOptions()
) -> NetworkCovariance:
    """Predicted a-posteriori covariance from the plan alone (Pedersini Eq. 10 / A.5).

    The planned dots (nominal placements) are projected through the planned cameras
    (``initial_camera`` of each photo; measured pixels, if any, are ignored) and the covariance
    is evaluated at that exact, noise-free solution with localisation std ``sigma_px`` and the
    same priors and gauge as :func:`solve_network`. Dots projecting outside their image are
    left out.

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
    obs2 = obs.subset(inside)
    obs2 = Observations(
        obs2.photo_idx,
        obs2.placement_idx,
        obs2.local_xyz_m,
        pred[inside],
        obs2.rc,
        obs2.photo_names,
        obs2.placement_ids,
        obs2.photo_steps,
    )
    model = _Model(problem, obs2, placements, options, sigma_px, anchors)
    x = model.initial_x()
    cov, _ = _covariance(model, x, model.free_self)
    return cov


# ============================================================================ initialisation helper
def pnp_initial_camera(
    points_world_m: np.ndarray,
    points_px: np.ndarray,
    *,
    f_mm: float,
    pixel_size_mm,
    image_size_wh,
    principal_point_px=None,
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
        principal_point_px=pp,
        sx=1.0,
        pixel_size_mm=pixel_size_mm,
        image_size_wh=image_size_wh,
        R_cam_world=R,
        t_cam_world_m=np.asarray(tvec).reshape(3),
    )
