"""The dot localisation sigma of the joint solve: estimated from the residuals, robustly, and per photo
(:mod:`core.calib.network_solver`)."""

from __future__ import annotations

import math

import numpy as np

from .model import _POSE_SIZE, _Model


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


def _robust_sigma(model: _Model, x: np.ndarray) -> float:
    """sigma per axis from the median residual norm (2-D Gaussian: median |e|^2 = 2 ln 2 sigma^2),
    inflated for the degrees of freedom the fit took."""
    e = np.linalg.norm(model.predict_px(x) - model.uv, axis=1)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return model.sigma
    s = float(np.sqrt(np.median(e**2) / (2 * np.log(2))))
    n_cam = model.G * 2 + (model.NP + model.B) * _POSE_SIZE  # f, kappa1 per camera; the camera and board poses
    dof = max(2 * model.K - n_cam, 1)
    return s * math.sqrt(2 * model.K / dof)
