"""The consider covariance of the joint solve: what the parameters HELD fixed add to the stated stds.

A parameter the solve holds (a principal point not fitted: ``fit_principal_point`` false) is not
known exactly: a real lens's principal point is a few px off the image centre. Holding it at a
wrong value ``c0 = c + dc`` moves the least-squares estimate of the free parameters by
``dx = -N^-1 J_x^T J_c dc`` (first order; ``N = J_x^T J_x`` the whitened normal matrix with the
priors, ``J_c`` the whitened Jacobian of the residuals with respect to the held parameters).
With ``dc ~ N(0, P_c)`` independent of the dot noise, the error of the free parameters has the
covariance (Schmidt's consider covariance; Bierman 1977, Ch. VII)::

    C_x = N^-1 + S P_c S^T,      S = N^-1 J_x^T J_c,

and the free and held parameters' joint covariance is ``[[C_x, -S P_c], [-P_c S^T, P_c]]``: a
camera's covariance block then carries its held principal point (std ``sqrt(P_c)``) and that
point's cross terms, which the back-projection of a pixel to the floor needs (the held point's
own error partly cancels the pose's compensation of it).

``S`` is computed through the solver's own Schur elimination (:func:`core.calib.network.covariance._covariance`):
with the camera blocks ``A`` (block diagonal, already inverted), their coupling ``B`` to the
placements and boards, ``X = A^-1 B`` and the reduced matrix ``R = N_ll - B^T X`` (its
block-tridiagonal factorisation, the one the selected inverse made, solves with it), ``N y = b`` is ``y_l = R^-1 (b_l - X^T b_c)``, ``y_c = A^-1 b_c - X y_l``: two held
columns per camera, solved in chunks, only the blocks the result states accumulated (each
camera's parameters, each placement's and board's pose). Memory is (free parameters x chunk).

Held parameters considered: the principal point of every physical camera that does not fit it
(std: the photo's ``principal_point_std_px``, else ``NetworkOptions.held_principal_point_std_px``,
else :data:`core.calib.network.data.HELD_PRINCIPAL_POINT_STD_FRACTION` of the image width), and
the pixel aspect ``sx`` of every camera that holds it at 1 (a camera seen from one pose, or
``fit_sx`` false; where several poses determine it the joint solve fits it,
``NetworkPhoto.fit_sx``), std ``NetworkOptions.held_sx_std`` (by default a photo solved alone's,
core.calib.tsai ``SX_PRIOR_STD``; docs/conventions.md "Square pixels"). Not considered (treated
as exact, as before): the pixel size (a scale of f), kappa2 of a ``kappa1`` lens model, and the
placements' height and tilt when ``fit_height_tilt`` is off (a flat floor).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .data import HELD_PRINCIPAL_POINT_STD_FRACTION
from .model import _GROUP_SIZE, _SX, _Model

_CHUNK = 256  # held columns solved at once
_PP = (2, 3)  # cx, cy in the group's intrinsics block (the kernel's INTRINSIC_NAMES)


@dataclass(frozen=True)
class HeldColumns:
    """The parameters held fixed whose uncertainty is considered.

    Attributes:
        full_idx: (nc,) index of each in the model's full parameter vector.
        group: (nc,) its physical camera (intrinsics group).
        intr_idx: (nc,) its index in the group's intrinsics block (2: cx, 3: cy, 5: sx).
        var: (nc,) its prior variance (px^2; sx: unitless).
    """

    full_idx: np.ndarray
    group: np.ndarray
    intr_idx: np.ndarray
    var: np.ndarray


def held_columns_none() -> HeldColumns:
    """No held parameter considered (``NetworkOptions.consider_held`` off)."""
    e = np.zeros(0, dtype=int)
    return HeldColumns(e, e, e, np.zeros(0))


def held_principal_point_std_px(model: _Model) -> np.ndarray:
    """(G,) std per axis of each physical camera's held principal point, px (NaN where it is fitted).

    The photo's own ``principal_point_std_px`` (the largest among the group's photos), else
    ``NetworkOptions.held_principal_point_std_px``, else the default fraction of the image width.
    """
    photos = model.problem.photos
    out = np.full(model.G, np.nan)
    for g in range(model.G):
        if model.fit_pp[g]:
            continue
        js = np.flatnonzero(model.photo_group == g)
        own = [photos[j].principal_point_std_px for j in js if photos[j].principal_point_std_px is not None]
        if own:
            out[g] = float(max(own))
        elif model.options.held_principal_point_std_px is not None:
            out[g] = float(model.options.held_principal_point_std_px)
        else:
            out[g] = HELD_PRINCIPAL_POINT_STD_FRACTION * float(photos[js[0]].initial_camera.image_size_wh[0])
    return out


def held_columns(model: _Model, free: np.ndarray) -> HeldColumns:
    """The held parameters to consider: the principal points of the cameras that have free
    intrinsics (they see dots) but do not fit them, with a positive std, and their held sx."""
    std = held_principal_point_std_px(model)
    full, grp, intr, var = [], [], [], []
    for g in range(model.G):
        if not free[g * _GROUP_SIZE]:
            continue
        held = [(k, std[g] ** 2) for k in _PP if np.isfinite(std[g]) and std[g] > 0 and not free[g * _GROUP_SIZE + k]]
        if not free[g * _GROUP_SIZE + _SX] and model.options.held_sx_std > 0:
            held.append((_SX, model.options.held_sx_std**2))
        for k, v in held:
            full.append(g * _GROUP_SIZE + k)
            grp.append(g)
            intr.append(k)
            var.append(v)
    return HeldColumns(
        np.array(full, dtype=int), np.array(grp, dtype=int), np.array(intr, dtype=int), np.array(var, dtype=float)
    )


def consider_sensitivities(
    model: _Model,
    x: np.ndarray,
    J: sp.spmatrix,
    cm: np.ndarray,
    held: HeldColumns,
    cam_f: np.ndarray,
    pl_f: np.ndarray,
    Ainv: sp.spmatrix,
    X: sp.spmatrix,
    solve_reduced: Callable[[np.ndarray], np.ndarray],
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Yields ``(cols, Y)`` chunks: the held columns ``cols`` (indices into ``held``) and
    ``Y = N^-1 J_x^T J_c[:, cols]`` (free parameters x len(cols), the free-parameter order of ``cm``).

    Args:
        J: the whitened Jacobian on the free parameters (columns ``cm``).
        cm: full index -> free column (-1: held).
        cam_f, pl_f: the free columns of the camera side (groups, poses) and of the reduced side.
        Ainv: the inverse of the camera-side block (cam_f x cam_f, block diagonal).
        X: ``A^-1 B`` (cam_f x pl_f).
        solve_reduced: ``b -> R^-1 b`` for (n_reduced, k) right-hand sides (the factorisation the
            selected inverse made).
    """
    nc = held.full_idx.size
    if nc == 0:
        return
    cmc = np.full(model.n_full, -1, dtype=int)
    cmc[held.full_idx] = np.arange(nc)
    Jc = model.jacobian(x, cmc).tocsc()  # (m, nc): whitened d residuals / d held parameters
    if Jc.shape[1] < nc:  # trailing held columns without any entry
        Jc = sp.hstack([Jc, sp.csc_matrix((Jc.shape[0], nc - Jc.shape[1]))]).tocsc()
    Bc = (J.T.tocsr() @ Jc).tocsc()  # (nfree, nc)
    nfree = J.shape[1]
    Bc_cam = Bc[cam_f]
    Bc_pl = Bc[pl_f]
    XT = X.T.tocsr()
    for c0 in range(0, nc, _CHUNK):
        cols = np.arange(c0, min(c0 + _CHUNK, nc))
        bc = Bc_cam[:, cols].toarray()
        bl = Bc_pl[:, cols].toarray()
        yl = solve_reduced(bl - XT @ bc) if pl_f.size else np.zeros((0, cols.size))
        yc = Ainv @ bc - X @ yl if cam_f.size else np.zeros((0, cols.size))
        Y = np.zeros((nfree, cols.size))
        Y[cam_f] = yc
        Y[pl_f] = yl
        yield cols, Y
