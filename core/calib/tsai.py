"""Tsai's coplanar camera calibration, solved to the true least-squares optimum, with uncertainty.

Size: over 800 lines on purpose: the solve, its frontal-view test, its covariance and the model's
Jacobian share the private parameter layout; the linear starts already live in
:mod:`core.calib.tsai_starts`.

Model: Tsai 1987 / Lenz & Tsai 1988 as written in Olsen & Hoover 2001, eqs. A.1-A.17 (see
:mod:`core.geometry.camera_model`): ``p_c = R p_w + T`` (A.3), ``X_u = f x_c / z_c`` (A.10-A.11),
``X_u = X_d (1 + kappa1 r_d^2)`` (A.12-A.14), ``u = sx X_d / dx' + Cx``, ``v = Y_d / dy + Cy``
(A.15-A.17) with ``sx = 1`` (coplanar data cannot determine sx; Tsai's recommendation). The
projection, its distortion inversion and its Jacobian are the camera kernel's; a dot the kernel
cannot image (behind the camera, or past the fold of a kappa1 < 0 lens: its rule) counts as a
1e6 px residual, so no Levenberg-Marquardt step is accepted there.

Stages (:func:`calibrate_coplanar`):

1. **Tsai linear stage** (Tsai 1987, two-stage technique, coplanar case: the radial alignment
   constraint).
   With the principal point fixed, every point gives ``X_d / Y_d = x_c / y_c``, i.e. one
   linear equation in ``(r1, r2, Tx, r4, r5) / Ty``::

       Y_d x_w r1' + Y_d y_w r2' + Y_d Tx' - X_d x_w r4' - X_d y_w r5' = X_d.

   ``Ty^2`` follows from the 2x2 sub-matrix ``C = [[r1', r2'], [r4', r5']]``
   (``Ty^2 = (S - sqrt(S^2 - 4 det(C)^2)) / (2 det(C)^2)``, ``S = |C|_F^2``); the sign of Ty is
   the one for which a point far from the image centre has ``x_c`` with the sign of ``X_d`` and
   ``y_c`` with that of ``Y_d``. ``r3 = sqrt(1 - r1^2 - r2^2)``, ``r6 = -sign(r1 r4 + r2 r5)
   sqrt(1 - r4^2 - r5^2)``, row 3 = row 1 x row 2. To keep the division by Ty well posed the
   plane origin is moved, for this stage only, to the point imaged farthest from the row
   ``v = Cy``.
2. **f, Tz linear** (Tsai's second linear step, here with both image axes since sx = 1):
   ``[y_i, -Y_d] [f, Tz]^T = w_i Y_d`` and ``[x_i, -X_d] [f, Tz]^T = w_i X_d`` with
   ``x_i = r1 x + r2 y + Tx``, ``y_i = r4 x + r5 y + Ty``, ``w_i = r7 x + r8 y``; if ``f < 0``
   the rotation is the other root (``r3, r6, r7, r8`` change sign) and the system is solved again.
3. **f, Tz, kappa1 nonlinear** (Tsai's second stage), R, Tx, Ty held.
4. **Full optimisation** of every parameter (rotation, T, f, kappa1, and Cx, Cy when
   ``fit_principal_point``), as Willson's reference implementation does, but minimising the
   *pixel* reprojection error (the maximum-likelihood cost for Gaussian dot noise) with an
   analytic Jacobian, Levenberg-Marquardt, Jacobian-based scaling and tight tolerances.

The f-Tz valley of a planar target is flat, and published implementations stop early in it.
We therefore run stage 4 from several starts and keep the lowest cost: the Tsai chain; a
homography-based start with f from the orthogonality and equal norm of ``K^-1 h1, K^-1 h2``
(as OpenCV's initialisation does); the lens guess ``focal_length_mm``; when the principal point is
fitted, the optimum with it held at its initial value, then released; and, from the best so
far, f scaled by ``f_start_factors`` with Tz moved along the valley (the linear stages and the
starts live in :mod:`core.calib.tsai_starts`). Near-duplicate starts are merged; the exploring
runs stop at a relative tolerance of 1e-10 and the best is polished at 1e-15. ``bench/tsai.py``
checks the kept optimum against LM runs started at the truth and at OpenCV's solution.

Uncertainty (Pedersini, Sarti & Tubaro 1999, Eq. 15): ``C = sigma^2 (J^T J)^-1`` with J the
Jacobian of the pixel residuals at the optimum. Parameter order (:data:`PARAM_NAMES`, then
:data:`PP_NAMES` when the principal point is fitted)::

    rot_x_rad, rot_y_rad, rot_z_rad   small rotation of the camera frame: R = exp([w]x) R_hat
                                      (about the camera's own x, y, z axes), rad
    tx_m, ty_m, tz_m                  t_cam_world_m, m
    f_mm                              focal length, mm
    kappa1_per_mm2                    (only when fit_kappa1), mm^-2
    cx_px, cy_px                      (only when fit_principal_point), px
    kappa2_per_mm4                    (only when fit_kappa2: lens model kappa1_kappa2), mm^-4

The second radial term (``fit_kappa2``, Pedersini et al. 1999 Eq. 3's ``k5``) is fitted in the
full optimisation only (stage 4), from ``kappa2_guess_per_mm4``: the linear stages and stage 3
keep it at its guess.

Square pixels are a nominal value, not a measurement: a real camera's pixel aspect differs from
1 by a few tenths of a percent (fy / fx 1.0024-1.0036 for the cameras of tests/data/real_photos),
and in a view seen near frontal that moves f by far more than its noise std (the Bumblebee2's
left01, 10 degrees from frontal: df / dsx = -23 000 px, so 0.4 % of aspect is 90 px of f, five
times its noise std). The covariance therefore carries that uncertainty ("consider covariance"):
``C = sigma^2 (J^T J)^-1 + S S^T sx_std^2`` with ``S = (J^T J)^-1 J^T j_sx`` the first-order
shift of the estimate per unit of sx and ``j_sx = d(u, v)/d sx = (X_d / dx', 0)`` per dot
(:func:`sx_sensitivity`, ``TsaiResult.sx_sensitivity``; ``sx_std`` = ``TsaiOptions.sx_prior_std``, default
:data:`SX_PRIOR_STD`). The estimate itself keeps sx = 1; the frontal-view test below uses the
noise term alone.

The camera centre ``c = -R^T t`` has covariance ``A C A^T`` with ``dc/dw = -R^T [t]x``,
``dc/dt = -R^T``.

:func:`calibrate_points` also takes non-coplanar (3-D) points: the same model, optimisation and
uncertainty, started from a normalised DLT. :func:`coplanar_cramer_rao` predicts the covariance
of a planned view (Cramer-Rao bound) from the camera and the dots alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np
from scipy.optimize import least_squares

from ..errors import CalibrationError, DegenerateViewError
from ..geometry.camera_model import CAMERA_PARAM_NAMES, N_CAMERA_PARAMS, TsaiCamera, project_points
from ..geometry.conventions import image_centre_px
from ..geometry.transforms import camera_centre_jacobian, orthonormalize, rotvec_to_matrix, so3_left_jacobian
from .tsai_starts import _dlt_starts, _initial_starts
from .uncertainty import (
    covariance_from_jacobian,
    estimate_sigma,
    propagate_covariance,
    relative_dot_scale,
    std_from_covariance,
)

#: Names of the fitted parameters, in covariance order (kappa1 dropped when not fitted).
PARAM_NAMES = CAMERA_PARAM_NAMES[:8]
#: Appended to :data:`PARAM_NAMES` when the principal point is fitted.
PP_NAMES = CAMERA_PARAM_NAMES[8:10]
#: Appended last when the second radial term is fitted.
K2_NAMES = CAMERA_PARAM_NAMES[10:11]

# internal full parameter vector: the kernel's camera parameters [w(3), t(3), f, kappa1, cx, cy, kappa2]
_ALL_NAMES = CAMERA_PARAM_NAMES
_I_T = tuple(_ALL_NAMES.index(n) for n in ("tx_m", "ty_m", "tz_m"))
_I_F, _I_K, _I_CX, _I_CY, _I_K2 = (
    _ALL_NAMES.index(n) for n in ("f_mm", "kappa1_per_mm2", "cx_px", "cy_px", "kappa2_per_mm4")
)

_MIN_POINTS = 5
#: sigma (px) used to weight the f prior until the residuals give an estimate
_PRIOR_SIGMA_REF_PX = 0.2
#: LM tolerance of the exploring starts; the best is then polished at 1e-15
_EXPLORE_TOL = 1e-10
#: residual (px) of a dot the camera kernel cannot image (behind the camera, past the fold)
_NOT_IMAGED_PX = 1e6
#: Default std of the square-pixel assumption sx = 1 (consider covariance, module docstring): the
#: pixel aspect fy / fx of the cameras of tests/data/real_photos, as BoofCV calibrates them from
#: all their photos, is 1.0024 (Sony), 1.0036 and 1.0026 (Bumblebee2 left, right); 0.2 % keeps an
#: aspect up to ~0.6 % within 3 stated std where it dominates the error (docs/conventions.md).
SX_PRIOR_STD = 0.002


@dataclass(frozen=True)
class TsaiOptions:
    """Options of :func:`calibrate_coplanar` / :func:`calibrate_points`.

    Attributes:
        focal_length_mm: nominal focal length (mm), used as an extra start and as the fallback
            when f cannot be estimated linearly. None: starts from the data alone.
        focal_prior_std_mm: when set (with ``focal_length_mm``), a Gaussian prior f ~ N(focal_length_mm,
            focal_prior_std_mm^2) enters the cost and the covariance (one more residual
            ``sigma_px (f - f_guess) / focal_prior_std_mm``); this makes near-frontal views solvable.
        principal_point_px: (Cx, Cy) px: the fixed value, or the initial one when
            ``fit_principal_point``. None: the image centre ((W - 1) / 2, (H - 1) / 2).
        fit_principal_point: also estimate (Cx, Cy) in the full optimisation.
        fit_kappa1: estimate kappa1 (else it stays at ``kappa1_guess_per_mm2``).
        kappa1_guess_per_mm2: initial (or fixed) kappa1, mm^-2.
        fit_kappa2: also estimate the second radial term (lens model ``kappa1_kappa2``).
        kappa2_guess_per_mm4: initial (or fixed) kappa2, mm^-4.
        sigma_px: per-coordinate dot localisation std (px) for the covariance. None: estimated
            from the residuals, ``sqrt(SSR / (2N - n_params))``.
        sx_prior_std: std of the square-pixel assumption: the solve holds ``sx = 1`` (a nominal
            value, not a measured one), and the effect of a true ``sx = 1 +- sx_prior_std`` on the
            estimate enters the covariance (consider covariance, module docstring). 0: sx = 1 exactly.
        multistart: run the full optimisation from several starts and keep the best.
        f_start_factors: extra starts with f scaled by these factors (Tz moved with it).
        max_rel_std_f: frontal-view test: the view is degenerate when the predicted relative std
            of f, at ``max(sigma, sigma_floor_px)``, exceeds this (f and Tz not separable).
        sigma_floor_px: lowest sigma used by the frontal-view test (noise-free data has none).
        check_outliers: raise when some points have wild residuals (names them).
        outlier_threshold_px: residual norm above which a point is an outlier. None: automatic,
            ``max(5 px, 10 * robust sigma)``.
        max_rms_px: raise when the fit's RMS exceeds this (correspondences probably wrong).
        require_above_plane: raise if the camera lies on the -Z side of the target plane
            (a floor target seen from below means mirrored correspondences).
        max_nfev: evaluation limit of each Levenberg-Marquardt run.
        full_optimization: False stops after stage 3 (Tsai's classical two-stage solution, as
            Olsen & Hoover used it; single start, R, Tx, Ty from the linear stage): for comparison.
    """

    focal_length_mm: float | None = None
    focal_prior_std_mm: float | None = None
    principal_point_px: tuple[float, float] | None = None
    fit_principal_point: bool = False
    fit_kappa1: bool = True
    kappa1_guess_per_mm2: float = 0.0
    fit_kappa2: bool = False
    kappa2_guess_per_mm4: float = 0.0
    sigma_px: float | None = None
    sx_prior_std: float = SX_PRIOR_STD
    multistart: bool = True
    f_start_factors: tuple[float, ...] = (0.6, 1.6)
    max_rel_std_f: float = 0.05
    sigma_floor_px: float = 0.1
    check_outliers: bool = True
    outlier_threshold_px: float | None = None
    max_rms_px: float = 5.0
    require_above_plane: bool = False
    max_nfev: int = 400
    full_optimization: bool = True


@dataclass(frozen=True, eq=False)
class TsaiResult:
    """Result of :func:`calibrate_coplanar`.

    Attributes:
        camera: the calibrated camera (sx = 1).
        residuals_px: (N, 2) observed minus predicted pixels.
        rms_px: sqrt(mean over points of |residual|^2) (OpenCV's RMS convention), px.
        max_px: largest residual norm, px.
        n_points: N.
        sigma_px: per-coordinate noise std used for the covariance (given or estimated), px.
        sigma_estimated: True when sigma_px was estimated from the residuals.
        param_names: names of the fitted parameters, in covariance order (module docstring).
        covariance: (n, n) a-posteriori covariance sigma^2 (J^T J)^-1 (Pedersini Eq. 15) plus the
            square-pixel assumption's consider term (module docstring).
        std: (n,) standard deviations of the parameters (units as in ``param_names``).
        position_covariance_m2: (3, 3) covariance of the camera centre, m^2.
        position_std_m: (3,) std of the camera centre along world X, Y, Z, m.
        cost: 0.5 * sum of squared pixel residuals (scipy's cost; plus the f prior's whitened
            residual when ``focal_prior_std_mm`` is set), px^2.
        tilt_deg: angle between the optical axis and the world Z axis, i.e. the normal of a
            target plane z = const (0 = frontal).
        start_labels: the starts of the full optimisation.
        start_costs: the cost each start converged to (the best is ``cost``).
        sx_sensitivity: (n,) first-order shift of the estimate per unit of a true sx - 1 (the solve
            holds sx = 1), parameters' units; ``covariance`` holds ``sx_prior_std^2`` times its outer
            product (module docstring). A camera of known aspect ``sx`` is estimated
            as ``p_true + sx_sensitivity (sx - 1)`` to first order.
        rms_weighted_px: the RMS of the residuals each divided by its dot's own scale
            (``points_sigma_px``, :func:`core.calib.uncertainty.relative_dot_scale`), px; None
            when every dot is at the photo's noise (then ``rms_px``).
        sx_prior_std: the std of the held sx the covariance's consider term used
            (``TsaiOptions.sx_prior_std``): the held sx's own variance, its cross terms with the
            estimate ``-sx_sensitivity sx_prior_std^2`` (core.pipeline.tsai_camera_cov).
    """

    camera: TsaiCamera
    residuals_px: np.ndarray
    rms_px: float
    max_px: float
    n_points: int
    sigma_px: float
    sigma_estimated: bool
    param_names: tuple[str, ...]
    covariance: np.ndarray
    std: np.ndarray
    position_covariance_m2: np.ndarray
    position_std_m: np.ndarray
    cost: float
    tilt_deg: float
    start_labels: tuple[str, ...]
    start_costs: tuple[float, ...]
    sx_sensitivity: np.ndarray | None = None
    rms_weighted_px: float | None = None
    sx_prior_std: float = 0.0

    def std_of(self, name: str) -> float:
        """Std of one parameter by name (see ``param_names``); 0.0 for a parameter held fixed."""
        if name in self.param_names:
            return float(self.std[self.param_names.index(name)])
        if name in _ALL_NAMES:
            return 0.0
        raise KeyError(f"unknown parameter {name!r}; use one of {', '.join(_ALL_NAMES)}")

    def std_dict(self) -> dict:
        """The result JSON's ``std`` block (docs/file_format.md), plus the principal point when fitted."""
        d = {
            "position_m": self.position_std_m.tolist(),
            "f_mm": self.std_of("f_mm"),
            "kappa1_per_mm2": self.std_of("kappa1_per_mm2"),
        }
        if "cx_px" in self.param_names:
            d["principal_point_px"] = [self.std_of("cx_px"), self.std_of("cy_px")]
        if "kappa2_per_mm4" in self.param_names:
            d["kappa2_per_mm4"] = self.std_of("kappa2_per_mm4")
        return d


# ---------------------------------------------------------------------------------- model
@overload
def _predict(
    p: np.ndarray, R0: np.ndarray, P: np.ndarray, pix_mm: tuple[float, float], want_jac: Literal[True]
) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def _predict(
    p: np.ndarray, R0: np.ndarray, P: np.ndarray, pix_mm: tuple[float, float], want_jac: bool
) -> tuple[np.ndarray, np.ndarray | None]: ...


def _predict(
    p: np.ndarray, R0: np.ndarray, P: np.ndarray, pix_mm: tuple[float, float], want_jac: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Pixels (N, 2) of world points P (N, 3) and optionally d(u, v)/d(full params) (N, 2, 11).

    Full parameter vector ``[w (3), t (3), f, kappa1, cx, cy, kappa2]`` with ``R = exp([w]x) R0``, sx = 1,
    through the camera kernel (:func:`core.geometry.camera_model.project_points`: NaN where a dot
    is behind the camera or past the fold); the kernel's left-perturbation rotation columns
    times the SO(3) left Jacobian ``J_l(w)`` give ``d/dw``.
    """
    w = p[0:3]
    moved = bool(np.any(w))
    R = rotvec_to_matrix(w) @ R0 if moved else R0
    proj = project_points(P, R, p[3:6], p[_I_F : _I_K2 + 1], pix_mm, 1.0, jacobian=want_jac)
    if not want_jac:
        return proj.uv_px, None
    J = proj.d_uv_d_camera
    assert J is not None  # asked for (jacobian=True)
    if moved:
        J[:, :, 0:3] = J[:, :, 0:3] @ so3_left_jacobian(w)
    return proj.uv_px, J


class _Problem:
    """Pixel residuals (pred - obs, flattened) over the free parameter indices.

    With ``prior = (f0, weight)`` one more residual ``weight * (f - f0)`` is appended (a
    Gaussian prior on f: ``weight = sigma_px / focal_prior_std_mm``).
    """

    def __init__(self, P, obs, pix_mm, R0, p0, free, prior=None, row_w=None):
        self.P, self.obs, self.pix_mm, self.R0 = P, obs.ravel(), pix_mm, R0
        #: (2N,) each pixel row's weight (1 / the dot's scale), None: all 1
        self.row_w = row_w
        self.p0 = np.array(p0, dtype=float)
        self.free = np.asarray(free, dtype=int)
        self.prior = prior if (prior is not None and _I_F in free) else None
        self._f_col = int(np.flatnonzero(self.free == _I_F)[0]) if self.prior is not None else -1
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (x, d uv / d p) of the last fun(x)

    def full(self, x):
        p = self.p0.copy()
        p[self.free] = x
        return p

    def fun(self, x):
        # with the Jacobian: MINPACK asks for it at the point it just evaluated ~5 times in 6 (an
        # accepted step), and the kernel's pixels are the same either way
        p = self.full(x)
        uv, J = _predict(p, self.R0, self.P, self.pix_mm, True)
        self._last = (np.array(x, dtype=float), J)
        r = uv.ravel() - self.obs
        if self.row_w is not None:
            r = r * self.row_w
        if self.prior is not None:
            r = np.append(r, self.prior[1] * (p[_I_F] - self.prior[0]))
        return np.where(np.isfinite(r), r, _NOT_IMAGED_PX)

    def jac(self, x):
        if self._last is not None and np.array_equal(self._last[0], x):
            J = self._last[1]
        else:
            _, J = _predict(self.full(x), self.R0, self.P, self.pix_mm, True)
        J = J.reshape(-1, N_CAMERA_PARAMS)[:, self.free]
        if self.row_w is not None:
            J = J * self.row_w[:, None]
        if self.prior is not None:
            row = np.zeros((1, len(self.free)))
            row[0, self._f_col] = self.prior[1]
            J = np.vstack([J, row])
        return np.where(np.isfinite(J), J, 0.0)


def _solve(
    P, obs, pix_mm, R0, p0, free, max_nfev, prior=None, tol=1e-15, row_w=None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Levenberg-Marquardt over ``free`` (MINPACK, Jacobian scaling, tolerances at machine
    precision so it does not stop early in the flat f-Tz valley); ``row_w`` (2N,) weighs each
    pixel row (1 / its dot's scale; None: all 1).

    Returns:
        (R, full parameter vector with the rotation folded into R (w = 0), cost 0.5 |r|^2).
    """
    prob = _Problem(P, obs, pix_mm, R0, p0, free, prior, row_w)
    x0 = prob.p0[prob.free]
    res = least_squares(
        prob.fun, x0, jac=prob.jac, method="lm", x_scale="jac", ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev
    )
    p = prob.full(res.x)
    R = orthonormalize(rotvec_to_matrix(p[0:3]) @ R0)
    p[0:3] = 0.0
    return R, p, float(res.cost)


# ---------------------------------------------------------------------------------- public API
def _check_inputs(points_world_m, points_px, allow_3d: bool = False):
    """Validated (P (N, 3), uv (N, 2), z0 or None when the points are not coplanar)."""
    P = np.asarray(points_world_m, dtype=float)
    uv = np.asarray(points_px, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points_world_m must be (N, 3), got shape {P.shape}")
    uv = uv.reshape(-1, 2) if uv.ndim >= 2 and uv.shape[-1] == 2 else uv
    if uv.ndim != 2 or uv.shape != (len(P), 2):
        raise ValueError(f"points_px must be (N, 2) matching points_world_m (N = {len(P)}), got {uv.shape}")
    bad = np.flatnonzero(~(np.all(np.isfinite(P), axis=1) & np.all(np.isfinite(uv), axis=1)))
    if bad.size:
        raise CalibrationError(
            f"points {', '.join(map(str, bad[:10]))}{'...' if bad.size > 10 else ''} are NaN or infinite "
            "(dots not found?): drop them before calibrating (resolve_grid_correspondences does)"
        )
    n = len(P)
    if n < _MIN_POINTS:
        raise DegenerateViewError(
            f"only {n} points: need at least a 3x3 grid (9 dots; 5 is the bare minimum) to calibrate a camera"
        )
    z0 = float(np.median(P[:, 2]))
    span = float(np.max(np.ptp(P[:, :2], axis=0)))
    if np.max(np.abs(P[:, 2] - z0)) > 1e-6 * max(span, 1.0):
        if not allow_3d:
            raise CalibrationError(
                "calibrate_coplanar needs points on one horizontal plane z = const; these have z from "
                f"{P[:, 2].min():.4g} to {P[:, 2].max():.4g} m (use calibrate_points for 3-D points)"
            )
        sv3 = np.linalg.svd(P - P.mean(0), compute_uv=False)
        if sv3[2] < 1e-3 * sv3[0]:
            raise CalibrationError(
                "the points lie (nearly) on one tilted plane: calibrate_points handles horizontal planes "
                "z = const or well-spread 3-D points only"
            )
        if n < 6:
            raise DegenerateViewError(f"only {n} non-coplanar points: need at least 6 (better 12 or more)")
        return P, _check_image_spread(uv), None
    sv = np.linalg.svd(P[:, :2] - P[:, :2].mean(0), compute_uv=False)
    if sv[1] < 1e-3 * max(sv[0], 1e-300) or sv[0] == 0:
        raise DegenerateViewError(
            f"the {n} points are collinear (or coincide): need at least a 3x3 grid of dots, not a single row"
        )
    return P, _check_image_spread(uv), z0


def _check_image_spread(uv):
    svi = np.linalg.svd(uv - uv.mean(0), compute_uv=False)
    if svi[1] < 1e-3 * max(svi[0], 1e-300):
        raise DegenerateViewError(
            "the dots' images are collinear: the target plane passes through the camera centre "
            "(edge-on view); tilt the camera or the grid so the grid is seen as an area"
        )
    return uv


def _position_cov(R, t, C_pose6):
    return propagate_covariance(C_pose6, camera_centre_jacobian(R, t))


def calibrate_points(
    points_world_m: np.ndarray,
    points_px: np.ndarray,
    *,
    image_size_wh: Sequence[int],
    pixel_size_mm: float | Sequence[float],
    options: TsaiOptions = TsaiOptions(),
    points_sigma_px: np.ndarray | None = None,
) -> TsaiResult:
    """Calibrate one camera from any correspondences: coplanar (z = const) or 3-D.

    Coplanar points go to :func:`calibrate_coplanar`. Well-spread 3-D points are solved with the
    same Tsai model (sx = 1) and the same full optimisation, multistart and uncertainty, started
    from a normalised DLT instead of Tsai's coplanar linear stage (Tsai's non-coplanar variant
    would also estimate sx; we keep sx = 1, the pixel pitch being known).

    Args / Returns / Raises: as :func:`calibrate_coplanar` (at least 6 points when 3-D).
    """
    return _calibrate(points_world_m, points_px, image_size_wh, pixel_size_mm, options, True, points_sigma_px)


def calibrate_coplanar(
    points_world_m: np.ndarray,
    points_px: np.ndarray,
    *,
    image_size_wh: Sequence[int],
    pixel_size_mm: float | Sequence[float],
    options: TsaiOptions = TsaiOptions(),
    points_sigma_px: np.ndarray | None = None,
) -> TsaiResult:
    """Calibrate one camera from coplanar correspondences (Tsai 1987 / Lenz-Tsai 1988, sx = 1).

    Stages and equations: module docstring. The full optimisation is run from every start
    (several unless ``options.multistart`` is False) and the lowest cost is kept.

    Args:
        points_world_m: (N, 3) world points, metres, all on one plane z = const (the floor).
        points_px: (N, 2) their observed (distorted) pixels, (0, 0) = centre of the top-left pixel.
        image_size_wh: (W, H) px.
        pixel_size_mm: (dx', dy) effective pixel size, mm (Tsai's A.17).
        options: :class:`TsaiOptions`.
        points_sigma_px: (N,) each dot's own localisation std per axis, px (the grid finder's
            ``sigma_px``, the survey's ``points_sigma_px``); None: all at the photo's noise. A dot
            above the photo's own noise (their median) weighs ``1 / scale^2``
            (:func:`core.calib.uncertainty.relative_dot_scale`) in the fit, the sigma estimate, the
            outlier and RMS checks and the covariance; ``residuals_px``, ``rms_px`` stay raw px.

    Returns:
        :class:`TsaiResult` (camera, residuals, covariance in the order of ``param_names``).

    Raises:
        DegenerateViewError: fewer than 5 points, collinear points, a target nearly parallel to
            the image plane or too small in the view (f and Tz not separable), an edge-on view.
        CalibrationError: NaN points, wild outliers (named), a poor fit (wrong correspondences),
            a principal point that one view cannot determine, or, with ``require_above_plane``,
            a camera below the target plane.
    """
    return _calibrate(points_world_m, points_px, image_size_wh, pixel_size_mm, options, False, points_sigma_px)


def _calibrate(
    points_world_m,
    points_px,
    image_size_wh,
    pixel_size_mm,
    options: TsaiOptions,
    allow_3d: bool,
    points_sigma_px: np.ndarray | None = None,
) -> TsaiResult:
    o = options
    P, uv, z0 = _check_inputs(points_world_m, points_px, allow_3d)
    coplanar = z0 is not None
    n = len(P)
    if points_sigma_px is not None and np.size(points_sigma_px) != n:
        raise ValueError(f"points_sigma_px must have one std per point ({n}), got {np.size(points_sigma_px)}")
    scale = relative_dot_scale(points_sigma_px)
    dot_w = None if scale is None else 1.0 / scale  # (N,) each dot's weight on its residual
    row_w = None if dot_w is None else np.repeat(dot_w, 2)
    dx, dy = (float(v) for v in np.broadcast_to(np.asarray(pixel_size_mm, dtype=float), (2,)))
    pix = (dx, dy)
    image_size_wh = tuple(int(v) for v in image_size_wh)
    cx0, cy0 = image_centre_px(image_size_wh) if o.principal_point_px is None else o.principal_point_px
    k0 = float(o.kappa1_guess_per_mm2)
    free = (
        list(range(6))
        + [_I_F]
        + ([_I_K] if o.fit_kappa1 else [])
        + ([_I_CX, _I_CY] if o.fit_principal_point else [])
        + ([_I_K2] if o.fit_kappa2 else [])
    )
    if 2 * n <= len(free):
        raise DegenerateViewError(
            f"{n} points give {2 * n} equations for {len(free)} parameters: need at least a 3x3 grid"
        )
    use_prior = o.focal_prior_std_mm is not None
    if o.focal_prior_std_mm is not None and (o.focal_length_mm is None or not o.focal_prior_std_mm > 0):
        raise ValueError("focal_prior_std_mm needs focal_length_mm and must be positive")
    sigma_w = float(o.sigma_px) if o.sigma_px is not None else _PRIOR_SIGMA_REF_PX

    def prior(sig):
        # use_prior: both are set (checked above)
        return (float(o.focal_length_mm), sig / float(o.focal_prior_std_mm)) if use_prior else None  # type: ignore[arg-type]

    starts = _initial_starts(P, uv, pix, z0, cx0, cy0, k0, o) if coplanar else _dlt_starts(P, uv, pix, cx0, cy0, k0, o)
    k20 = float(o.kappa2_guess_per_mm4)
    starts = [(label, R, np.append(p, k20)) if len(p) < N_CAMERA_PARAMS else (label, R, p) for label, R, p in starts]
    if not starts:
        raise DegenerateViewError(
            "f and Tz cannot be separated: the grid is (nearly) parallel to the image plane; tilt the "
            "camera or the grid at least 30 degrees from frontal, or give focal_length_mm"
        )

    # stage 3 (f, Tz, kappa1; R, Tx, Ty held) for Tsai's chain, then stage 4 (all) per start
    stage3 = [_I_T[2], _I_F] + ([_I_K] if o.fit_kappa1 else [])
    runs: list[tuple[str, np.ndarray, np.ndarray, float]] = []

    no_pp = [i for i in free if i not in (_I_CX, _I_CY)]

    def run_from(label, R, p, staged, hold_pp=False):
        if staged:
            R3, p3, c3 = _solve(
                P,
                uv,
                pix,
                R,
                p,
                stage3,
                o.max_nfev,
                prior(sigma_w),
                tol=_EXPLORE_TOL if o.full_optimization else 1e-15,
                row_w=row_w,
            )
            if p3[_I_F] > 0 and np.all(np.isfinite(p3)):
                R, p = R3, p3
            if not o.full_optimization:
                runs.append((label, R, p, c3))
                return
        if hold_pp:  # first the optimum with the principal point held at its initial value
            R, p, _ = _solve(P, uv, pix, R, p, no_pp, o.max_nfev, prior(sigma_w), tol=_EXPLORE_TOL, row_w=row_w)
        R4, p4, c4 = _solve(P, uv, pix, R, p, free, o.max_nfev, prior(sigma_w), tol=_EXPLORE_TOL, row_w=row_w)
        # every dot imaged (in front of the camera, inside the lens model's fold): no 1e6 px residual
        if c4 < 0.5 * _NOT_IMAGED_PX**2 and p4[_I_F] > 0:
            runs.append((label, R4, p4, c4))

    single = not (o.multistart and o.full_optimization)
    for label, R, p in starts:
        run_from(label, R, p, staged=(label == "tsai"))
        if single and runs:  # single start: the first one that converges
            break
    if o.fit_principal_point and not single and starts:
        label, R, p = starts[0]
        run_from("pp held, then free", R, p, staged=(label == "tsai"), hold_pp=True)
    if o.multistart and o.full_optimization and runs:
        # move along the f-Tz valley: f scaled, camera moved along its axis to keep the scale
        _, Rb, pb, _ = min(runs, key=lambda r: r[3])
        depth = float(np.mean((P @ Rb.T + pb[3:6])[:, 2]))
        for a in o.f_start_factors:
            p = pb.copy()
            p[_I_F] *= a
            p[_I_T[2]] += (a - 1.0) * depth
            run_from(f"f x {a:g}", Rb, p, staged=False)
    if not runs:
        raise DegenerateViewError(
            "no start converged to a camera in front of the grid: the grid is (nearly) parallel to the "
            "image plane or the points are wrong; tilt the camera or the grid at least 30 degrees from frontal"
        )
    label, R, p, cost = min(runs, key=lambda r: r[3])
    if o.full_optimization:  # polish the best start at machine precision (flat f-Tz valley)
        R, p, cost = _solve(P, uv, pix, R, p, free, o.max_nfev, prior(sigma_w), row_w=row_w)

    # -- residual checks
    uv_pred, J = _predict(p, R, P, pix, True)
    resid = uv - uv_pred
    norms = np.linalg.norm(resid, axis=1)
    rms = float(np.sqrt(np.mean(norms**2)))
    # the checks judge each dot against its own std (a doubtful dot's residual at its scale)
    norms_w = norms if dot_w is None else norms * dot_w
    if o.check_outliers:
        sig_rob = float(np.median(norms_w)) / 1.1774  # median of a 2-D Rayleigh = 1.1774 sigma
        thr = o.outlier_threshold_px if o.outlier_threshold_px is not None else max(5.0, 10.0 * sig_rob)
        bad = np.flatnonzero(norms_w > thr)
        if bad.size and bad.size <= max(1, n // 3):
            worst = bad[np.argsort(-norms_w[bad])]
            lst = ", ".join(f"{i} ({norms[i]:.1f} px)" for i in worst[:8])
            raise CalibrationError(
                f"{bad.size} of {n} points do not fit (residual > {thr:.1f} px): point {lst}; median residual "
                f"{np.median(norms):.2f} px. These dots are misdetected or their world coordinates are wrong: "
                "check the photo, rows/cols and the grid's origin/steps, or drop those points"
            )
    rms_w = rms if dot_w is None else float(np.sqrt(np.mean(norms_w**2)))
    if rms_w > o.max_rms_px:
        raise CalibrationError(
            f"the fit is poor (RMS {rms:.1f} px over {n} points, max {norms.max():.1f} px): the correspondences "
            "are probably wrong (grid rows/cols swapped or steps wrong) or the lens is not Tsai-like"
        )
    cam = TsaiCamera(
        f_mm=p[_I_F],
        kappa1_per_mm2=p[_I_K],
        principal_point_px=(p[_I_CX], p[_I_CY]),
        kappa2_per_mm4=p[_I_K2],
        sx=1.0,
        pixel_size_mm=pix,
        image_size_wh=image_size_wh,
        R_cam_world=R,
        t_cam_world_m=p[3:6],
    )
    if o.require_above_plane and coplanar and cam.position_m[2] <= z0:
        raise CalibrationError(
            f"the camera solves to {z0 - cam.position_m[2]:.2f} m below the target plane: the world points are "
            "mirrored (rows or columns reversed); check the grid's row_step_m / col_step_m"
        )

    # -- noise level; refit with the prior re-weighted by the estimated sigma
    n_free = len(free)

    def weighted(J, resid):
        # the whitening by each dot's own scale: (N, 2, 11) Jacobian and (N, 2) residuals
        if dot_w is None:
            return J, resid
        return J * dot_w[:, None, None], resid * dot_w[:, None]

    Jw, resid_w = weighted(J, resid)

    def data_params(sig: float) -> float:
        # tr(H_d): the free parameters minus the f prior's share of the hat matrix at sigma sig
        if not use_prior:
            return float(n_free)
        return n_free - _prior_hat(
            Jw.reshape(-1, N_CAMERA_PARAMS)[:, free], free.index(_I_F), sig, o.focal_prior_std_mm
        )

    if o.sigma_px is not None:
        sigma, estimated = float(o.sigma_px), False
    else:
        sigma, estimated = estimate_sigma(resid_w, data_params(sigma_w)), True
        sigma = estimate_sigma(resid_w, data_params(sigma)) if use_prior and sigma > 0 else sigma
        if use_prior and abs(sigma - sigma_w) > 0.05 * sigma_w and sigma > 0:
            R, p, cost = _solve(P, uv, pix, R, p, free, o.max_nfev, prior(sigma), row_w=row_w)
            uv_pred, J = _predict(p, R, P, pix, True)
            resid = uv - uv_pred
            norms = np.linalg.norm(resid, axis=1)
            rms = float(np.sqrt(np.mean(norms**2)))
            Jw, resid_w = weighted(J, resid)
            sigma = estimate_sigma(resid_w, data_params(sigma))
            cam = cam.replace(
                f_mm=p[_I_F],
                kappa1_per_mm2=p[_I_K],
                principal_point_px=(p[_I_CX], p[_I_CY]),
                kappa2_per_mm4=p[_I_K2],
                R_cam_world=R,
                t_cam_world_m=p[3:6],
            )
    tilt_deg = float(np.degrees(np.arccos(min(1.0, abs(R[2, 2])))))

    # -- covariance (Pedersini Eq. 15), with the f prior as one more (whitened) equation
    names = tuple(_ALL_NAMES[i] for i in free)
    Jf = Jw.reshape(-1, N_CAMERA_PARAMS)[:, free]
    sig_test = max(sigma, o.sigma_floor_px)

    def unit_cov(cols, sig):
        return _unit_covariance(Jf, names, cols, sig, o.focal_prior_std_mm)

    # frontal / weak-perspective test on the model with the principal point held (f vs Tz)
    base = [i for i, nm in enumerate(names) if nm not in PP_NAMES]
    Cb, rel_std_f = _frontal_test(Jf, names, float(p[_I_F]), sig_test, o.focal_prior_std_mm)
    if rel_std_f > o.max_rel_std_f:
        pct = "unbounded" if not np.isfinite(rel_std_f) else f"{100 * rel_std_f:.0f}% of f"
        if not coplanar:
            why = (
                f"the points show too little perspective for f and the distance to be separated "
                f"(predicted std of f {pct}): use points spread more in depth"
            )
        elif tilt_deg < 30.0:
            why = (
                f"the grid is only {tilt_deg:.0f} degrees from frontal: f and Tz are not separable "
                f"(predicted std of f {pct}); tilt the camera or the grid at least 30 degrees from frontal"
            )
        else:
            why = (
                f"the grid shows too little perspective for f and Tz to be separated (tilt {tilt_deg:.0f} "
                f"degrees, predicted std of f {pct}): use a larger grid or move the camera closer"
            )
        raise DegenerateViewError(why + ", or give focal_length_mm as a prior (focal_prior_std_mm)")
    try:
        sig_w = sigma if sigma > 0 else sig_test
        if Cb is not None and len(base) == n_free and (not use_prior or sig_w == sig_test):
            C_unit = Cb
        else:
            C_unit = unit_cov(list(range(n_free)), sig_w)
    except CalibrationError as e:
        if o.fit_principal_point:
            raise CalibrationError(
                "one view of a plane cannot determine the principal point (only lens distortion does, and "
                f"there is too little of it here): keep fit_principal_point false, or solve several views "
                f"jointly ({e})"
            ) from e
        raise
    du_px = uv_pred[:, 0] - p[_I_CX]
    S_sx = sx_sensitivity(C_unit, Jf, du_px if dot_w is None else du_px * dot_w)
    C = sigma**2 * C_unit + float(o.sx_prior_std) ** 2 * np.outer(S_sx, S_sx)
    std = std_from_covariance(C)
    Cpos = _position_cov(R, p[3:6], C[:6, :6])
    return TsaiResult(
        camera=cam,
        residuals_px=resid,
        rms_px=rms,
        max_px=float(norms.max()),
        n_points=n,
        sigma_px=sigma,
        sigma_estimated=estimated,
        param_names=names,
        covariance=C,
        std=std,
        position_covariance_m2=Cpos,
        position_std_m=std_from_covariance(Cpos),
        cost=float(cost),
        tilt_deg=tilt_deg,
        start_labels=tuple(r[0] for r in runs),
        start_costs=tuple(float(r[3]) for r in runs),
        sx_sensitivity=S_sx,
        rms_weighted_px=None if dot_w is None else float(np.sqrt(np.mean((norms * dot_w) ** 2))),
        sx_prior_std=float(o.sx_prior_std),
    )


def _prior_hat(jac: np.ndarray, k_f: int, sigma_px: float, focal_prior_std_mm: float | None) -> float:
    """The f prior's share of the hat matrix, ``w^2 [(J^T J + w^2 e_f e_f^T)^-1]_ff`` with
    ``w = sigma_px / focal_prior_std_mm`` (its whitened row): 1 when the prior alone fixes f, 0 when
    the dots do (:func:`core.calib.uncertainty.effective_sigma`). ``jac``: (m, n) px per parameter."""
    if focal_prior_std_mm is None:
        return 0.0
    w2 = (sigma_px / focal_prior_std_mm) ** 2
    N = jac.T @ jac
    N[k_f, k_f] += w2
    try:
        return float(np.clip(w2 * np.linalg.inv(N)[k_f, k_f], 0.0, 1.0))
    except np.linalg.LinAlgError:
        return 1.0


def _unit_covariance(
    jac: np.ndarray, names: Sequence[str], cols: list[int], sigma_px: float, focal_prior_std_mm: float | None
) -> np.ndarray:
    """``(J^T J)^-1`` (unit sigma) over the columns ``cols`` of ``jac``, with the f prior as one more
    whitened equation ``sigma_px (f - f0) / focal_prior_std_mm`` when it is given."""
    Jc = jac[:, cols]
    if focal_prior_std_mm is not None:
        row = np.zeros((1, len(cols)))
        row[0, cols.index(list(names).index("f_mm"))] = sigma_px / focal_prior_std_mm
        Jc = np.vstack([Jc, row])
    return covariance_from_jacobian(Jc, 1.0, param_names=[names[c] for c in cols])[0]


def _frontal_test(
    jac: np.ndarray, names: Sequence[str], f_mm: float, sigma_px: float, focal_prior_std_mm: float | None
) -> tuple[np.ndarray | None, float]:
    """(unit covariance over every parameter but the principal point or None when singular, the
    predicted relative std of f at ``sigma_px``): :func:`frontal_rel_std_f`."""
    base = [i for i, nm in enumerate(names) if nm not in PP_NAMES]
    try:
        Cb = _unit_covariance(jac, names, base, sigma_px, focal_prior_std_mm)
    except CalibrationError:
        return None, float("inf")
    k = base.index(list(names).index("f_mm"))
    return Cb, float(np.sqrt(max(Cb[k, k], 0.0)) * sigma_px / f_mm)


def frontal_rel_std_f(
    jac: np.ndarray,
    names: Sequence[str],
    f_mm: float,
    sigma_px: float,
    focal_prior_std_mm: float | None = None,
) -> float:
    """Predicted relative std of f from one view of a plane: the quantity Tsai's frontal-view test
    compares with ``TsaiOptions.max_rel_std_f`` (above it, f and Tz are not separable and
    :func:`calibrate_coplanar` refuses the view).

    The covariance of every fitted parameter but the principal point (held: a single view barely
    sees it), ``sigma_px^2 (J^T J)^-1`` (Pedersini et al. 1999, Eq. 15), with the optional Gaussian
    prior on f as one more whitened equation. The same function serves the calibration (``jac``
    at the fitted camera, ``sigma_px = max(sigma, sigma_floor_px)``) and the planner's guard
    (``jac`` at the planned camera and the planned grid's dots, :func:`planned_rel_std_f`), so
    the two cannot disagree.

    Args:
        jac: (2N, n) Jacobian of the pixels (u0, v0, u1, ...) w.r.t. the fitted parameters
            (:func:`tsai_jacobian`'s order).
        names: the n parameter names (:data:`PARAM_NAMES` order, then :data:`PP_NAMES`, kappa2).
        f_mm: the focal length, mm.
        sigma_px: per-coordinate dot localisation std, px.
        focal_prior_std_mm: std of a Gaussian prior on f (None: no prior).

    Returns:
        std(f) / f (dimensionless); ``inf`` when f is not determined at all (singular).
    """
    return _frontal_test(np.asarray(jac, dtype=float), names, float(f_mm), float(sigma_px), focal_prior_std_mm)[1]


def planned_rel_std_f(
    camera: TsaiCamera,
    points_world_m: np.ndarray,
    sigma_px: float,
    *,
    fit_kappa1: bool = True,
    fit_kappa2: bool = False,
    focal_prior_std_mm: float | None = None,
) -> float:
    """:func:`frontal_rel_std_f` of a view that is not taken yet: the (planned) ``camera`` seeing the
    world points ``points_world_m`` (N, 3) (a planned grid's dots), dots localised to ``sigma_px``.
    Tsai would refuse the photo when this exceeds ``TsaiOptions.max_rel_std_f`` (``sigma_px`` at
    least ``TsaiOptions.sigma_floor_px``, as its test uses). ``inf`` when a dot does not image."""
    J, names = tsai_jacobian(camera, points_world_m, fit_kappa1=fit_kappa1, fit_kappa2=fit_kappa2)
    if not np.all(np.isfinite(J)):
        return float("inf")
    return frontal_rel_std_f(J, names, camera.f_mm, sigma_px, focal_prior_std_mm)


def sx_sensitivity(C_unit: np.ndarray, jac: np.ndarray, du_px: np.ndarray) -> np.ndarray:
    """First-order shift of a fit that holds ``sx = 1`` per unit of the true ``sx - 1``.

    A true ``sx = 1 + d`` moves every observed ``u`` by ``d (u - Cx)`` (``du/dsx = X_d / dx'``);
    the least-squares estimate then moves by ``S d`` with ``S = (J^T J)^-1 J^T j_sx`` (Gauss-Newton,
    first order). The consider covariance of the assumption ``sx = 1 +- sx_std`` is
    ``sx_std^2 S S^T``.

    Args:
        C_unit: (n, n) ``(J^T J)^-1`` of the fit (whitened prior rows included), unit sigma.
        jac: (2N, n) Jacobian of the pixel residuals (u0, v0, u1, ...) at the optimum.
        du_px: (N,) ``u - Cx`` of the predicted dots, px.

    Returns:
        (n,) S, in the parameters' units per unit of sx.
    """
    j_sx = np.zeros(jac.shape[0])
    j_sx[0 : 2 * len(du_px) : 2] = np.asarray(du_px, dtype=float)
    return C_unit @ (jac.T @ j_sx)


def tsai_jacobian(
    camera: TsaiCamera,
    points_world_m: np.ndarray,
    *,
    fit_principal_point: bool = False,
    fit_kappa1: bool = True,
    fit_kappa2: bool = False,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Jacobian (2N, n) of the predicted pixels (u0, v0, u1, ...) w.r.t. the fitted parameters.

    Evaluated at ``camera`` with the rotation perturbation at 0 (parameter order as in the module
    docstring). With the true camera and sigma, ``uncertainty.cramer_rao_bound(J, sigma)`` is the
    Cramer-Rao bound of a single-view coplanar calibration.
    """
    P = np.asarray(points_world_m, dtype=float).reshape(-1, 3)
    free = (
        list(range(6))
        + [_I_F]
        + ([_I_K] if fit_kappa1 else [])
        + ([_I_CX, _I_CY] if fit_principal_point else [])
        + ([_I_K2] if fit_kappa2 else [])
    )
    p = np.array([0, 0, 0, *camera.t_cam_world_m, *camera.intrinsics], dtype=float)
    pix = (float(camera.pixel_size_mm[0]), float(camera.pixel_size_mm[1]))
    if camera.sx != 1.0:
        raise ValueError("tsai_jacobian models sx = 1 (coplanar calibration)")
    _, J = _predict(p, camera.R_cam_world, P, pix, True)
    return J.reshape(-1, N_CAMERA_PARAMS)[:, free], tuple(_ALL_NAMES[i] for i in free)


def coplanar_cramer_rao(
    camera: TsaiCamera,
    points_world_m: np.ndarray,
    sigma_px: float,
    *,
    fit_principal_point: bool = False,
    fit_kappa1: bool = True,
) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """Predicted covariance of a single-view calibration (Cramer-Rao bound / Pedersini Eq. 15).

    Args:
        camera: the (true or planned) camera.
        points_world_m: (N, 3) the dots it sees.
        sigma_px: per-coordinate dot localisation std, px.

    Returns:
        (covariance (n, n), parameter names, camera-centre covariance (3, 3) m^2).
    """
    J, names = tsai_jacobian(camera, points_world_m, fit_principal_point=fit_principal_point, fit_kappa1=fit_kappa1)
    C, _ = covariance_from_jacobian(J, float(sigma_px), param_names=names)
    return C, names, _position_cov(camera.R_cam_world, camera.t_cam_world_m, C[:6, :6])
