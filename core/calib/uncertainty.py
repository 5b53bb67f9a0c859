"""A-posteriori covariance, error propagation and Cramer-Rao bounds for least-squares solvers.

Dense, generic helpers shared by the solvers (the network solver has its own sparse variants).

For a least-squares fit ``min_m sum r_i(m)^2`` of measurements with i.i.d. Gaussian noise of std
``sigma`` per coordinate, the linearised a-posteriori covariance of the estimate is
(Pedersini, Sarti & Tubaro 1999, Eq. 15 with ``C_P = sigma^2 I``)::

    C_M|P = (G^T C_P^-1 G)^-1 = sigma^2 (J^T J)^-1,     G = J = d r / d m at the optimum.

Evaluated at the *true* parameters with the *true* sigma the same expression is the
Cramer-Rao lower bound of any unbiased estimator; an efficient solver's empirical covariance
approaches it. A function ``y = g(m)`` of the parameters has covariance ``A C A^T`` with
``A = d g / d m`` (first-order propagation, as Pedersini Eq. A.5 / Eq. 14 do).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..errors import CalibrationError

#: Relative singular value (of the column-equilibrated Jacobian) below which the normal
#: equations are treated as rank deficient.
RANK_RCOND = 1e-10


def effective_sigma(rss: float, n_data: int, hat_trace: float, *, what: str = "the fit") -> tuple[float, float]:
    """Per-residual noise std of a least-squares fit from its data residuals and their effective
    degrees of freedom (the one estimator of every sigma the calibration states)::

        sigma^2 = RSS_data / (n_data - tr(H_d)),   H_d = J_d N^-1 J_d^T,   N = J_d^T J_d + J_p^T J_p

    ``J_d`` the data rows (whitened), ``J_p`` the priors' rows (whitened by their own stds), so
    ``tr(H_d) = tr(N^-1 J_d^T J_d)`` = the free parameters minus the priors' share
    ``tr(N^-1 J_p^T J_p)``: a parameter the data determine costs one degree of freedom, one a prior
    pins costs none. Without priors ``tr(H_d)`` is the parameter count (``SSR / (m - n)``). The
    priors' own residuals are not data about the noise (their scale is each prior's stated std, not
    the measurement's): counting them (``(RSS_data + chi2_priors) / (rows - n)``, or ``rows - n -
    chi2_priors`` degrees of freedom) is right only when every prior's width matches the truth's
    spread, and a prior wider than the truth (the usual, conservative choice) then reads the
    noise low (docs/benchmarks/sigma.md).

    Args:
        rss: sum of the squared data residuals (residual units^2, unit weight).
        n_data: number of scalar data residuals.
        hat_trace: ``tr(H_d)``, the parameters the data pay for (float).
        what: names the fit in the error message.

    Returns:
        (sigma in residual units, degrees of freedom ``n_data - tr(H_d)``).

    Raises:
        CalibrationError: when no degrees of freedom are left (n_data <= tr(H_d)).
    """
    dof = float(n_data) - float(hat_trace)
    if not dof > 0.5:
        raise CalibrationError(
            f"cannot estimate the measurement noise of {what}: {n_data} residuals for {hat_trace:.1f} "
            "parameters; add points (a larger grid) or pass sigma_px explicitly"
        )
    return float(np.sqrt(max(float(rss), 0.0) / dof)), dof


def relative_dot_scale(points_sigma_px: np.ndarray | None) -> np.ndarray | None:
    """Each dot's own localisation std relative to its photo's noise, ``max(1, s_i / median(s))``.

    The photo's own noise is the median of its dots' stated stds (the grid finder gives every
    ordinary dot the photo's noise, ``GridDetection.sigma_px``, and a doubtful or unread dot its
    larger own one); only a dot stated worse than that is down-weighted (weight ``1 / scale^2``),
    every other keeps weight 1, so a photo with no such dot is solved exactly as without stds.

    Args:
        points_sigma_px: (N,) per-dot std per axis, px (NaN for a dot not measured), or None.

    Returns:
        (N,) scale >= 1 (1 where NaN), or None when no dot is above the photo's noise.
    """
    if points_sigma_px is None:
        return None
    s = np.asarray(points_sigma_px, dtype=float).reshape(-1)
    ok = np.isfinite(s) & (s > 0)
    if not ok.any():
        return None
    scale = np.ones(s.shape)
    scale[ok] = np.maximum(1.0, s[ok] / float(np.median(s[ok])))
    return scale if np.any(scale > 1.0) else None


def estimate_sigma(residuals: np.ndarray, n_params: float) -> float:
    """Unbiased per-coordinate noise std from least-squares residuals (:func:`effective_sigma`).

    ``sigma^2 = SSR / (m - n)`` with ``m`` scalar residuals and ``n`` fitted parameters, or with a
    prior ``n = tr(H_d)`` (float), the parameters the data pay for.

    Args:
        residuals: residuals of any shape (all scalar entries count), e.g. (N, 2) px.
        n_params: number of fitted parameters (or the data's hat-matrix trace).

    Raises:
        CalibrationError: when there are no degrees of freedom left (m <= n).
    """
    r = np.asarray(residuals, dtype=float).ravel()
    return effective_sigma(float(np.sum(r**2)), r.size, float(n_params))[0]


def covariance_from_jacobian(
    jac: np.ndarray,
    sigma: float | None = None,
    *,
    residuals: np.ndarray | None = None,
    param_names: Sequence[str] | None = None,
    rcond: float = RANK_RCOND,
) -> tuple[np.ndarray, float]:
    """Covariance ``sigma^2 (J^T J)^-1`` of a least-squares estimate (Pedersini 1999, Eq. 15).

    The inverse is computed by SVD of the column-equilibrated Jacobian (each column scaled to
    unit norm), which is exact for full rank and detects rank deficiency independently of the
    parameters' units.

    Args:
        jac: (m, n) Jacobian of the (unweighted) residuals w.r.t. the parameters at the optimum.
        sigma: per-residual noise std (residual units). None: estimated from ``residuals``
            as ``sqrt(SSR / (m - n))``.
        residuals: (m,) residuals at the optimum (needed only when ``sigma`` is None).
        param_names: optional names of the n parameters, used in the error message.
        rcond: relative singular value threshold for rank deficiency.

    Returns:
        (covariance (n, n), sigma used).

    Raises:
        CalibrationError: if the Jacobian is rank deficient (some parameter combination is not
            determined by the data); the message names the worst-determined parameters.
        ValueError: for inconsistent shapes or a negative sigma.
    """
    J = np.asarray(jac, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"jac must be 2-D (m, n), got shape {J.shape}")
    m, n = J.shape
    if sigma is None:
        if residuals is None:
            raise ValueError("pass sigma or the residuals to estimate it from")
        sigma = estimate_sigma(residuals, n)
    sigma = float(sigma)
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite non-negative number, got {sigma}")
    if not np.all(np.isfinite(J)):
        raise CalibrationError("the Jacobian has non-finite entries: the solution is invalid")
    col = np.linalg.norm(J, axis=0)
    names = list(param_names) if param_names is not None else [f"p{i}" for i in range(n)]
    if np.any(col == 0) or m < n:
        dead = [names[i] for i in np.flatnonzero(col == 0)] or names
        raise CalibrationError(
            f"the data do not determine the parameters ({', '.join(dead)}): "
            f"{m} residuals for {n} parameters; add points or fix these parameters"
        )
    Js = J / col
    U, s, Vt = np.linalg.svd(Js, full_matrices=False)
    if s[-1] < rcond * s[0]:
        v = Vt[-1]
        worst = np.argsort(-np.abs(v))[:3]
        combo = ", ".join(f"{names[i]} ({v[i]:+.2f})" for i in worst if abs(v[i]) > 0.05)
        raise CalibrationError(
            f"the data do not determine every parameter: the combination {combo} is free "
            f"(condition number {s[0] / max(s[-1], 1e-300):.1e}); change the view geometry "
            "or fix one of these parameters"
        )
    inv_s2 = 1.0 / s**2
    C_scaled = (Vt.T * inv_s2) @ Vt
    C = C_scaled / np.outer(col, col)
    C = 0.5 * (C + C.T)
    return sigma**2 * C, sigma


def std_from_covariance(cov: np.ndarray) -> np.ndarray:
    """Standard deviations (n,) = sqrt(diag(C)) (negative round-off clipped to 0)."""
    C = np.asarray(cov, dtype=float)
    return np.sqrt(np.clip(np.diag(C), 0.0, None))


def correlation_from_covariance(cov: np.ndarray) -> np.ndarray:
    """Correlation matrix (n, n) from a covariance (zero-variance rows/cols give 0)."""
    C = np.asarray(cov, dtype=float)
    s = std_from_covariance(C)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = C / np.outer(s, s)
    R[~np.isfinite(R)] = 0.0
    return R


def propagate_covariance(cov: np.ndarray, jac_g: np.ndarray) -> np.ndarray:
    """First-order propagation: covariance of ``y = g(m)`` is ``A C A^T`` with ``A = dg/dm``.

    Args:
        cov: (n, n) covariance of m.
        jac_g: (k, n) Jacobian of g at the estimate.

    Returns:
        (k, k) covariance of y.
    """
    A = np.atleast_2d(np.asarray(jac_g, dtype=float))
    C = np.asarray(cov, dtype=float)
    if A.shape[1] != C.shape[0]:
        raise ValueError(f"jac_g has {A.shape[1]} columns but cov is {C.shape}")
    out = A @ C @ A.T
    return 0.5 * (out + out.T)


def numeric_jacobian(
    func: Callable[[np.ndarray], np.ndarray], x: np.ndarray, step: np.ndarray | float | None = None
) -> np.ndarray:
    """Central-difference Jacobian (k, n) of ``func: (n,) -> (k,)`` at ``x``.

    Args:
        func: the function.
        x: (n,) point.
        step: per-parameter step (n,) or scalar; default ``1e-6 * max(1, |x_i|)``.
    """
    x = np.asarray(x, dtype=float).ravel()
    h = (1e-6 * np.maximum(1.0, np.abs(x))) if step is None else np.broadcast_to(np.asarray(step, dtype=float), x.shape)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h[i]
        cols.append(
            (np.asarray(func(x + e), dtype=float).ravel() - np.asarray(func(x - e), dtype=float).ravel()) / (2.0 * h[i])
        )
    return np.column_stack(cols)


def propagate_through(
    func: Callable[[np.ndarray], np.ndarray], x: np.ndarray, cov: np.ndarray, step: np.ndarray | float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Value and first-order covariance of ``func(x)`` (numeric Jacobian).

    Returns:
        (func(x) (k,), covariance (k, k)).
    """
    y = np.asarray(func(np.asarray(x, dtype=float)), dtype=float).ravel()
    return y, propagate_covariance(cov, numeric_jacobian(func, x, step))


def cramer_rao_bound(jac_at_truth: np.ndarray, sigma: float, param_names: Sequence[str] | None = None) -> np.ndarray:
    """Cramer-Rao lower bound ``sigma^2 (J^T J)^-1`` for i.i.d. Gaussian noise of std sigma.

    Args:
        jac_at_truth: (m, n) Jacobian of the model predictions at the TRUE parameters.
        sigma: the true per-coordinate noise std.

    Returns:
        (n, n) lower bound on the covariance of any unbiased estimator.
    """
    cov, _ = covariance_from_jacobian(jac_at_truth, float(sigma), param_names=param_names)
    return cov


def cramer_rao_std(jac_at_truth: np.ndarray, sigma: float, param_names: Sequence[str] | None = None) -> np.ndarray:
    """Per-parameter Cramer-Rao std (n,) (square roots of the bound's diagonal)."""
    return std_from_covariance(cramer_rao_bound(jac_at_truth, sigma, param_names))
