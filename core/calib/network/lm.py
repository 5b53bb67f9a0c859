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
