"""The dot localisation sigma of the joint solve: estimated from the residuals, robustly, and per photo
(:mod:`core.calib.network_solver`)."""

from __future__ import annotations

import math

import numpy as np

from ..uncertainty import effective_sigma
from .model import _POSE_SIZE, _Model


def _noise_scale_update(
    model: _Model, x: np.ndarray, prior_dof: float, sigma_px: float, pooled: bool = True
) -> np.ndarray:
    """Per-photo dot noise (heteroscedastic weighting) under the global ``sigma_px``: the new
    ``noise_scale`` (K,), the model unchanged.

    ``pooled``: the scales' mean square over the dots is 1, so the global sigma is the dots'
    pooled std (what :func:`_estimate_sigma` estimates from the raw residuals); False: their
    geometric mean is 1 (before; its sigma, the weighted residuals' std, reads low by the scales'
    own noise: a photo whose residuals happen to be small gets a small scale and up-weights them).

    Photos differ in how well their dots are located (size of the dots in the image, focus,
    lighting), and one global sigma over- or under-weights them and mis-states their covariance.
    Each photo's scale is its residual variance over its degrees of freedom (2 n_j - 8: pose,
    f, kappa1), shrunk towards the global sigma with ``prior_dof`` pseudo-degrees of freedom
    (a conjugate prior: a photo with few dots keeps close to the global value).
    """
    e2 = np.sum(model.weighted_errors_px(x) ** 2, axis=1)  # a doubtful dot's at its own std
    pj = model.obs.photo_idx
    new = model.noise_scale.copy()
    glob2 = sigma_px**2
    for j in np.unique(pj):
        m = (pj == j) & np.isfinite(e2)
        if not m.any():
            continue
        dof = max(2.0 * m.sum() - 8.0, 1.0)
        v = float(np.sum(e2[m]) / glob2)  # residual SS in units of the global sigma^2
        s2 = (v + prior_dof) / (dof + prior_dof)
        new[pj == j] = np.sqrt(s2)
    if pooled:
        return new / np.sqrt(np.mean(new**2))  # the dots' mean variance is the global sigma^2
    return new / np.exp(np.mean(np.log(new)))  # before (sigma_estimator "prior_chi2"): their geometric mean


def _update_noise_scale(model: _Model, x: np.ndarray, prior_dof: float, pooled: bool = True) -> float:
    """:func:`_noise_scale_update` at the model's sigma, applied; returns the largest relative change."""
    new = _noise_scale_update(model, x, prior_dof, model.sigma, pooled)
    change = float(np.max(np.abs(new / model.noise_scale - 1.0)))
    model.noise_scale = new
    return change


def _data_rss_px2(model: _Model, x: np.ndarray, pooled: bool = True) -> float:
    """Sum of the squared dot residuals, px^2: raw (``pooled``: the global sigma^2 is then the dots'
    pooled variance, what the per-photo scales average to) or with each photo's scale divided out.
    Each dot's own scale (``dot_scale``, >= 1 for a doubtful dot) is divided out in both: a doubtful
    dot's large residual does not inflate the photo's noise."""
    e = model.weighted_errors_px(x).ravel()
    if not pooled:
        e = e / np.repeat(model.noise_scale, 2)
    return float(e @ e)


def _sigma_fixed_point(
    rss_px2: float,
    sigma_px: float,
    pull: float,
    n_data: int,
    n_free: int,
    prior_rows: np.ndarray,
    rows_sigma_px: float,
) -> tuple[float, float]:
    """The effective-dof sigma where it agrees with the weights it sets: (sigma px, prior trace there).

    A re-solve at another sigma moves every prior's weight against the dots, hence the priors'
    share of the hat matrix and the dots' residuals, and with them sigma's estimate: iterating
    solve -> estimate creeps towards the fixed point (a few % a pass). This extrapolates both to
    the fixed point instead: each prior row's share as a scalar prior against scalar data would
    move, ``h(s) = s^2 / (s^2 + s_r^2 (1/h_r - 1))`` from its value ``h_r`` at ``rows_sigma_px``
    (``covariance._prior_hat_rows``), and the residuals to first order in the dots' weight,
    ``RSS(s) = RSS + 2 s_k^2 pull (1 - s_k^2 / s^2)`` (``covariance._prior_pull``), then solves
    ``sigma^2 = RSS(sigma) / (n_data - n_free + sum h(sigma))``
    (:func:`core.calib.uncertainty.effective_sigma`).

    Args:
        rss_px2: the dots' squared residuals at the solve with ``sigma_px``, px^2.
        sigma_px: the sigma that solve weighted with (s_k).
        pull: ``g^T N^-1 g`` of the priors' gradient (``covariance._prior_pull``), >= 0.
        n_data: scalar dot residuals (2K).
        n_free: free parameters.
        prior_rows: (n_prior,) the priors' hat-matrix entries, at ``rows_sigma_px``.
        rows_sigma_px: the sigma those entries were computed at.
    """
    r2 = rows_sigma_px**2
    h = np.clip(np.asarray(prior_rows, dtype=float), 1e-12, 1.0 - 1e-12)
    q = r2 * (1.0 / h - 1.0)
    sk2 = sigma_px**2

    def rss_at(s2: float) -> float:
        return max(rss_px2 + 2.0 * sk2 * max(pull, 0.0) * (1.0 - sk2 / s2), 0.5 * rss_px2)

    s2 = sk2
    for _ in range(50):
        t = float(np.sum(s2 / (s2 + q)))
        s2_new = effective_sigma(rss_at(s2), n_data, n_free - t, what="the joint solve")[0] ** 2
        if abs(s2_new - s2) <= 1e-10 * s2:
            break
        s2 = s2_new
    t = float(np.sum(s2 / (s2 + q)))
    return effective_sigma(rss_at(s2), n_data, n_free - t, what="the joint solve")[0], t


def _estimate_sigma(model: _Model, x: np.ndarray, free: np.ndarray, prior_trace: float | None = None) -> float:
    """Localisation sigma from the dot residuals (:func:`core.calib.uncertainty.effective_sigma`).

    ``prior_trace``: the priors' share of the hat matrix (``covariance._prior_hat_trace``); the
    dots then pay for ``free - prior_trace`` parameters. None: the estimate before that existed,
    ``RSS_px / (rows - params - chi2_priors)`` (rows counting the priors'; ``NetworkOptions.sigma_estimator``
    ``"prior_chi2"``, kept as the benchmarks' baseline), which reads the noise low when a prior is
    wider than the truth's spread.
    """
    n_free = int(free.sum())
    rss = _data_rss_px2(model, x, pooled=prior_trace is not None)
    if prior_trace is not None:
        return effective_sigma(rss, 2 * model.K, n_free - prior_trace, what="the joint solve")[0]
    pri = model.residuals(x)[2 * model.K :]
    dof = max(2 * model.K + pri.size - n_free - float(pri @ pri), 1.0)
    return float(np.sqrt(rss / dof))


def _robust_sigma(model: _Model, x: np.ndarray, n_params: int | None = None) -> float:
    """sigma per axis from the median residual norm (2-D Gaussian: median |e|^2 = 2 ln 2 sigma^2),
    inflated for the degrees of freedom the fit took (``n_params``; None: f, kappa1 per camera and
    every camera and board pose)."""
    e = np.linalg.norm(model.weighted_errors_px(x), axis=1)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return model.sigma
    s = float(np.sqrt(np.median(e**2) / (2 * np.log(2))))
    n_cam = model.G * 2 + (model.NP + model.B) * _POSE_SIZE if n_params is None else int(n_params)
    dof = max(2 * model.K - n_cam, 1)
    return s * math.sqrt(2 * model.K / dof)
