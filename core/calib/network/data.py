"""Public inputs, options and results of the joint network solver (:mod:`core.calib.network_solver`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...geometry.camera_model import TsaiCamera
from ...target import DominoTarget, GridSpec, Placement
from ..tsai import SX_PRIOR_STD

#: A held principal point's default std per axis, as a fraction of the image width (640 px: 6.4 px):
#: the offset from the image centre of ordinary lenses is a few px at VGA (core.sim's demo lenses
#: draw 3 px, its rendered cameras 6 px); a survey states its own with ``principal_point_std_px``.
HELD_PRINCIPAL_POINT_STD_FRACTION = 0.01


@dataclass(frozen=True, eq=False)
class NetworkPhoto:
    """One calibration photo (docs/file_format.md survey ``cameras[]`` entry) with its initial camera.

    Attributes:
        name: photo name (the survey camera's ``name``).
        initial_camera: initial camera (Tsai's coplanar solution on nominal positions, or a
            planned camera for :func:`predict_network`); its ``pixel_size_mm`` and
            ``image_size_wh`` are kept fixed, its ``sx`` too unless ``fit_sx``.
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
        principal_point_std_px: when the principal point is held (not fitted): how well its held
            value is known, std per axis, px (the stated stds include its effect:
            ``NetworkOptions.consider_held``); None: ``NetworkOptions.held_principal_point_std_px``.
        fixed_pose: the photos of this ``camera_id`` share ONE pose (a mounted camera, a rig's
            camera): the same on every photo of the id.
        board_pose: the grid lies on a hand-held board with this id: ``grid`` / ``points_world_m``
            are in the board's own frame (z = 0 on the board) and the board's 6-DoF pose, shared
            by every photo naming it, is estimated. ``initial_camera`` is then the camera's pose
            relative to the BOARD (what Tsai's method on the board's points gives).
        lens_model: ``"kappa1"`` (Tsai) or ``"kappa1_kappa2"`` (a second radial term); the same
            on every photo of the id.
        fit_sx: also estimate Tsai's horizontal scale factor ``sx`` (the pixel aspect, fx / fy)
            of this physical camera; held at ``initial_camera.sx`` otherwise. Only views of the
            target from several poses determine it (docs/conventions.md "Square pixels").
        points_sigma_px: (rows*cols,) each dot's own localisation std per axis, px, in the order of
            ``points_px`` (the grid finder's ``sigma_px``, or the survey's ``points_sigma_px``);
            None: every dot at the photo's noise. Only the ratio to the photo's own noise counts
            (:func:`core.calib.observations.relative_dot_scale`): a dot above it is down-weighted
            and judged by the outlier test against its own std; the scale of the photo's noise
            is still estimated (per-photo noise).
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
    principal_point_std_px: float | None = None
    fixed_pose: bool = False
    board_pose: str | None = None
    lens_model: str = "kappa1"
    points_sigma_px: np.ndarray | None = None
    fit_sx: bool = False


@dataclass(frozen=True, eq=False)
class BoardPose:
    """The pose of a hand-held board (``board_pose``): board points q map to ``R_world_board q +
    t_world_board_m`` (m).

    Attributes:
        id: the board id.
        R_world_board: (3, 3) rotation, board frame -> world frame.
        t_world_board_m: (3,) the board origin in the world, m.
    """

    id: str
    R_world_board: np.ndarray
    t_world_board_m: np.ndarray


@dataclass(frozen=True, eq=False)
class NetworkProblem:
    """Inputs of :func:`solve_network`: photos, placements (docs/file_format.md), tile geometry, anchor.

    ``initial_placements`` (same ids, optional) only changes where the placement poses start
    (the priors stay on ``placements``); the benchmark uses it to start from the truth.
    ``initial_board_poses`` (optional, by id) likewise start the boards (and, through them, the
    cameras that see only boards) from given poses instead of from the photos' own solutions.
    """

    photos: tuple[NetworkPhoto, ...]
    placements: tuple[Placement, ...] = ()
    target: DominoTarget = DominoTarget()
    anchor_id: str | None = None
    initial_placements: tuple[Placement, ...] | None = None
    initial_board_poses: tuple[BoardPose, ...] = ()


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
        knock_screen_fraction: a knock candidate is first tested locally (its photos' poses and
            the placement free, the rest held: a lower bound of the drop); only one whose local
            drop reaches this fraction of ``knock_chi2`` is re-tested on the whole network.
        detect_faults: look for outliers, wrong photos and knocked tiles.
        readmit_dots: after the fault rounds, dots excluded as single-dot faults whose residual
            at the solution without them is within the outlier threshold are taken back (a dot
            judged while a real outlier still pulled its camera); False: excluded for good (before).
        max_fault_rounds: rounds of detection and re-solving.
        default_sigma_adjoin_m, default_sigma_adjoin_yaw_deg: relative prior when a placement
            with ``adjoins`` gives no sigma (Olsen & Hoover: 1.2 mm per adjoinment).
        default_sigma_survey_m, default_sigma_survey_yaw_deg: absolute prior of a surveyed
            placement that gives no sigma.
        focal_prior_rel_std: weak lens prior std, relative to ``focal_length_mm``; None: no prior.
        sigma_principal_point_px: prior std of a fitted principal point about its initial value.
        sigma_sx: prior std of a fitted ``sx`` (``fit_sx``) about 1: a guard against a set of views
            that barely determines the aspect (sensors are square within a few tenths of a percent),
            loose enough not to pull a determined one (its own std is 0.0002-0.001 on real photos).
        consider_held: the stated covariance also carries the uncertainty of the parameters held
            fixed (a consider covariance, :mod:`core.calib.network.consider`): a principal point
            not fitted is known only to ``held_principal_point_std_px``, and the error it makes in
            the estimated cameras and placements is added. False: held parameters count as exact.
        held_principal_point_std_px: std per axis of a held principal point about its assumed
            value, px; None: :data:`HELD_PRINCIPAL_POINT_STD_FRACTION` of the image width (a
            photo's own ``principal_point_std_px`` overrides both).
        held_sx_std: std of a held ``sx`` about its held value (1), considered like a held
            principal point; by default a photo solved alone's (core.calib.tsai ``SX_PRIOR_STD``,
            docs/conventions.md "Square pixels"); 0: a held sx counts as exact.
        fit_height_tilt: also estimate each placement's height and floor slope.
        sigma_height_m, sigma_tilt_deg: priors of those (absolute).
        engine: 'sparse_lm' (default: Levenberg-Marquardt on the analytic sparse Jacobian with
            a sparse direct solve, robust losses by reweighting) or 'least_squares'
            (scipy.optimize.least_squares, trf + lsmr, x_scale='jac', polished by Gauss-Newton).
            Both minimise the same cost; trf's inexact lsmr steps need 100+ iterations on long
            tile chains (200 cameras) where the direct solve needs ~10.
        max_iterations: iteration limit of each sparse_lm stage.
        decrement_tol: sparse_lm has converged when an undamped step's Gauss-Newton decrement
            ``g^T N^-1 g`` (chi^2 units: the squared distance to the optimum in standard
            deviations) is below this.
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
        sigma_estimator: how an estimated sigma counts its degrees of freedom: ``"effective"`` (the
            dots' residuals over ``2K - tr(H_d)``, the parameters the dots pay for, from the
            factored normal matrix: :func:`core.calib.uncertainty.effective_sigma`) or
            ``"prior_chi2"`` (the estimate before: ``rows - parameters - chi^2 of the priors``,
            low when a prior is wider than the truth's spread; kept as the benchmarks' baseline).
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
    knock_screen_fraction: float = 0.25
    detect_faults: bool = True
    readmit_dots: bool = True
    max_fault_rounds: int = 3
    default_sigma_adjoin_m: float = 0.0012
    default_sigma_adjoin_yaw_deg: float = 0.05
    default_sigma_survey_m: float = 0.002
    default_sigma_survey_yaw_deg: float = 0.1
    focal_prior_rel_std: float | None = 0.1
    sigma_principal_point_px: float = 20.0
    sigma_sx: float = 0.01
    consider_held: bool = True
    held_principal_point_std_px: float | None = None
    held_sx_std: float = SX_PRIOR_STD
    fit_height_tilt: bool = False
    sigma_height_m: float = 0.005
    sigma_tilt_deg: float = 0.5
    engine: str = "sparse_lm"
    max_iterations: int = 50
    decrement_tol: float = 1e-6
    max_nfev: int = 100
    ftol: float = 1e-6
    polish_iterations: int = 10
    compute_covariance: bool = True
    per_photo_noise: bool = True
    noise_prior_dof: float = 8.0
    sigma_estimator: str = "effective"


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
        intrinsics_cov: (M, 6, 6) covariance of (f_mm, kappa1_per_mm2, cx_px, cy_px, kappa2_per_mm4,
            sx) of each photo's camera (``core.calib.network.model.GROUP_PARAM_NAMES``) (zeros for parameters held fixed, but a considered held
            principal point: its assumed variance).
        f_std_mm, kappa1_std_per_mm2: (M,) stds.
        placement_cov: (P, 3, 3) covariance of (x m, y m, yaw rad) of each placement's pose
            (zeros for an anchor).
        placement_std_m: (P, 2) std of x, y, m.  placement_std_yaw_deg: (P,) std of yaw, deg.
        camera_cov: (M, 12, 12) full covariance of each photo's camera in the kernel's parameter
            order, then sx (core.geometry.camera_model.CAMERA_PARAM_NAMES: rot_x, rot_y, rot_z as a
            small rotation R' = exp([d]x) R, t (m), f (mm), kappa1, cx, cy (px), kappa2; then sx;
            zeros for parameters held fixed, but a considered held one: its assumed variance),
            cross terms included: what propagating a camera's uncertainty to floor points needs (f
            and distance are strongly correlated; a held sx and the pose it tilts too:
            :func:`core.plan.prediction.floor_point_jacobian` takes all 12).
        board_ids: ids of the boards (``board_pose``), in order of first appearance.
        board_cov: (B, 6, 6) covariance of each board's pose: a small rotation about the WORLD
            axes (``R' = exp([w]x) R_world_board``, rad) then ``t_world_board_m`` (m); zeros for
            a board held fixed (the gauge).
        camera_centre_cov_held_m2: (M, 3, 3) the part of ``camera_centre_cov_m2`` due to the
            parameters held fixed (the consider covariance, :mod:`core.calib.network.consider`;
            zeros when none is considered): the rest is the dot noise's and the priors'.
        held_principal_point_std_px: (M,) the std per axis assumed for each photo's held
            principal point, px (0 where it is fitted or nothing is considered).

    Every covariance here includes the held parameters' share: ``intrinsics_cov`` and
    ``camera_cov`` then carry a held principal point's variance and its cross terms (what the
    back-projection of a pixel needs), the pose, centre, placement and board blocks its effect.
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
    board_ids: tuple[str, ...] = ()
    board_cov: np.ndarray | None = None
    camera_centre_cov_held_m2: np.ndarray | None = None
    held_principal_point_std_px: np.ndarray | None = None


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
        rms_weighted_px: per photo, the RMS of the used dots' residuals each divided by its own
            scale (``points_sigma_px`` over the photo's noise; = ``rms_px`` where no dot has one):
            what the photo's residuals say about its noise, px.
        rms_px_total: over all used dots.
        sigma_px: localisation sigma used for the final weights and the covariance.
        sigma_estimated: True when estimated from the residuals.
        dof_effective: the dots' effective degrees of freedom, ``2K - tr(H_d)`` (K dots used; the
            free parameters minus the priors' share of the hat matrix), what an estimated sigma
            divides by; None when not computed (``sigma_estimator="prior_chi2"`` without a covariance).
        faults: what was found and excluded (:class:`Fault`).
        loop_closures: misclosure of every loop of adjoinments (:class:`LoopClosure`).
        covariance: :class:`NetworkCovariance` (None when not computed).
        anchor_ids: placements held fixed for the gauge.
        warnings: sentences about the data (e.g. placements tied to nothing).
        cost: 0.5 * sum of squared whitened residuals (reprojection + priors) at the end.
        iterations: function evaluations over all stages.
        time_s: wall time.
        board_poses: the refined pose of every board (:class:`BoardPose`), in order of first
            appearance; boards held fixed for the gauge are listed in ``gauge_boards``.
        gauge_boards: ids of the boards held at their initial pose (the world frame of a survey of
            boards only is the first one).
        lens_checks: per physical camera, the systematic-residual test (``core.calib.lens_check``).
        timing_s: wall time of each phase, s: ``mvsc``, ``mvmc`` (robust joint stage),
            ``faults`` (detection and re-solves), ``final`` (non-robust solve and noise
            estimation), ``covariance``, ``loop_closures``, ``assembly`` (residuals and result).
        converged: the final least squares reached its optimum (the Gauss-Newton decrement
            below ``NetworkOptions.decrement_tol``); False comes with a warning.
        decrement: that decrement at the end, chi^2 units.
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
    board_poses: tuple[BoardPose, ...] = ()
    gauge_boards: tuple[str, ...] = ()
    lens_checks: tuple = ()
    timing_s: dict = field(default_factory=dict)
    converged: bool = True
    decrement: float = 0.0
    dof_effective: float | None = None
    rms_weighted_px: np.ndarray | None = None

    def camera(self, name: str) -> TsaiCamera:
        """The refined camera of photo ``name``."""
        return self.cameras[self.photo_names.index(name)]

    def placement(self, pid: str) -> Placement:
        """The refined placement ``pid``."""
        for p in self.placements:
            if p.id == pid:
                return p
        raise KeyError(pid)
