"""How the joint solve minimises: sparse Levenberg-Marquardt (robust losses by reweighting) or
scipy's least_squares, one stage at a time (:mod:`core.calib.network_solver`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.sparse.linalg import splu

from ...errors import CalibrationError, InputError
from .data import NetworkOptions
from .model import _Model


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


def _sparse_lm(
    model: _Model,
    x: np.ndarray,
    free: np.ndarray,
    loss: str,
    options: NetworkOptions,
    max_iterations: int,
    *,
    status: list | None = None,
):
    """Levenberg-Marquardt with a sparse direct solve of the (Jacobi-scaled) normal equations.

    Robust losses by iteratively reweighted least squares: the pixel residuals get the weights
    rho'((r / c)^2) (c = ``loss_scale_sigma``, residuals already whitened), the priors weight
    1, and a step is accepted only if the true robust cost decreases. With ``loss='linear'`` it
    is damped Gauss-Newton and converges (quadratically) to the exact least-squares optimum.

    The damping follows the gain ratio (Nielsen 1999: the cost decrease over the decrease the
    quadratic model predicts) and drops to exactly 0 (plain Gauss-Newton) once the model
    predicts well: a long tile chain's bending modes have curvatures far below any fixed damping
    floor (1e-13 of the largest on a 1,000-camera ring), and a damped step crawls along them.
    Convergence is the Gauss-Newton decrement ``g^T N^-1 g`` (the squared Mahalanobis distance
    to the quadratic model's minimum, chi^2 units, whatever the size of the problem) below
    ``options.decrement_tol``, reached by an undamped step.

    Args:
        status: a list that receives one ``(converged, decrement, iterations)`` tuple.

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
    lam, nu = 1e-4, 2.0
    n_eval = 1
    converged, dec, iterations = False, np.inf, 0
    while iterations < max_iterations:
        iterations += 1
        J = model.jacobian(x, cm)
        Jw = sp.diags(np.sqrt(w)) @ J
        N = (Jw.T @ Jw).tocsc()
        g = J.T @ (w * r)
        d = np.sqrt(np.maximum(N.diagonal(), 1e-300))
        Dinv = sp.diags(1.0 / d)
        Ns = (Dinv @ N @ Dinv).tocsc()
        gs = g / d
        eye = sp.identity(Ns.shape[0], format="csc")
        improved = False
        for _try in range(30):
            try:
                fac = splu(
                    (Ns + eye * lam).tocsc() if lam > 0 else Ns,
                    permc_spec="MMD_AT_PLUS_A",
                    diag_pivot_thresh=0.0,
                    options={"SymmetricMode": True},
                )
                hs = -fac.solve(gs)
            except RuntimeError:  # singular (a free parameter nothing determines): damp it
                lam, nu = max(lam, 1e-9) * nu, 2.0 * nu
                continue
            if not np.all(np.isfinite(hs)):
                lam, nu = max(lam, 1e-9) * nu, 2.0 * nu
                continue
            predicted = 0.5 * float(hs @ (lam * hs - gs))  # decrease the damped model predicts
            xn = x.copy()
            xn[idx] += hs / d
            rn = model.residuals(xn)
            n_eval += 1
            cn, wn = cost_w(rn)
            if lam == 0:
                dec = float(-gs @ hs)
                if dec < options.decrement_tol:  # at the optimum (to the cost's float precision)
                    if cn <= cost:
                        x, r, cost, w = xn, rn, cn, wn
                    converged, improved = True, True
                    break
            if lam == 0 and not cn <= cost:
                # the Gauss-Newton direction overshoots along a flat curved valley (a camera's f-Tz
                # valley): backtrack along it (residuals only, no new factorisation)
                for _half in range(12):
                    hs = 0.5 * hs
                    xn = x.copy()
                    xn[idx] += hs / d
                    rn = model.residuals(xn)
                    n_eval += 1
                    cn, wn = cost_w(rn)
                    if cn <= cost:
                        predicted = 0.5 * float(-hs @ gs)
                        break
            if cn <= cost and predicted > 0:
                gain = (cost - cn) / predicted
                x, r, cost, w = xn, rn, cn, wn
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                nu = 2.0
                if lam < 1e-10 or gain > 0.75:  # the quadratic model holds: Gauss-Newton
                    lam = 0.0
                improved = True
                break
            lam, nu = max(lam, 1e-9) * nu, 2.0 * nu
        if converged or not improved:
            break
    if status is not None:
        status.append((converged, dec, iterations))
    return x, n_eval


def _robust_cost(model: _Model, x: np.ndarray, loss: str, options: NetworkOptions) -> float:
    """The cost _sparse_lm minimises (robust on the pixel residuals, plain on the priors)."""
    r = model.residuals(x)
    n_rob = 2 * model.K if loss != "linear" else 0
    c2 = options.loss_scale_sigma**2
    rho, _ = _robust_rho(loss, r[:n_rob] ** 2 / c2)
    return 0.5 * (c2 * float(rho.sum()) + float(r[n_rob:] @ r[n_rob:]))


def _solve_stage(
    model: _Model, x: np.ndarray, free: np.ndarray, loss: str, options: NetworkOptions, *, status: list | None = None
):
    """One stage with the configured engine; 'least_squares' is then polished by Gauss-Newton.
    ``status``: see :func:`_sparse_lm` (the sparse LM or the polish)."""
    if options.engine == "least_squares":
        x, n = _least_squares(model, x, free, loss, options)
        if loss == "linear":
            x, n2 = _sparse_lm(model, x, free, "linear", options, options.polish_iterations, status=status)
            n += n2
        return x, n
    if options.engine != "sparse_lm":
        raise InputError(f"unknown engine {options.engine!r}; use 'sparse_lm' or 'least_squares'", field="engine")
    return _sparse_lm(model, x, free, loss, options, options.max_iterations, status=status)
