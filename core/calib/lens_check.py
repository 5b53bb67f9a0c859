"""A systematic radial pattern in the residuals: the lens model cannot follow the lens.

One radial term (Tsai's kappa1) cannot follow a lens such as the Bumblebee2's (radial -0.37 / +0.19
in Brown's model); the fit then leaves a residual that depends on the radius (outward at the
edge and inward half-way, or the reverse), and the covariance, which assumes a right model,
is optimistic. The test, per photo and pooled per physical camera (``camera_id``):

- every used dot's residual (observed minus predicted pixels) is projected on the radial
  direction from the principal point: ``e_r``;
- the dots are binned by their radius relative to the image's half-diagonal (:data:`RADIUS_BINS`);
  each bin's mean ``m_b`` of ``n_b`` dots is ``z_b = m_b sqrt(n_b) / sigma`` standard errors from
  zero (sigma the solve's dot std);
- the pattern is systematic when ``sum z_b^2`` exceeds the chi-square quantile of
  :data:`FALSE_ALARM` with one degree of freedom per bin AND some bin's mean exceeds
  :data:`MIN_RADIAL_PX` (noise-free data have no sigma to compare with).

A warning names the photo (or the camera) and offers the richer model (``lens_model``
``kappa1_kappa2``), or says that even two radial terms do not follow it.

Two patterns beyond radial (:func:`field_patterns`), the same way per photo and pooled per camera:

- **aspect ratio** (non-square pixels, where the solve holds Tsai's ``sx = 1``: a photo solved
  alone, a camera seen from one pose, or ``fit_sx`` false; not checked where it fits sx): a true ``sx = 1 + d``
  leaves, once f has taken up the mean scale, ``(d / 2) (x, -y)`` (x, y = pixel offset from the
  principal point): stretched along one image axis, squeezed along the other;
- **decentering** (tangential distortion, Brown 1966): ``(2 p1 x y + p2 (r^2 + 2 x^2),
  p1 (r^2 + 2 y^2) + 2 p2 x y)`` on the offset normalised by the half-diagonal.

Each is a linear regression of the residual field (2N values) on the pattern's fields, together
with the fields any fit absorbs or that the radial test owns (a shift, a scale, a rotation, two
radial fields), and a chi-square test of the pattern's coefficients alone against the solve's
sigma (``beta_p^T M_pp^-1 beta_p / sigma^2`` with ``M = (B^T B)^-1``). The residuals of a fit are
the noise projected off the fitted parameters' span, so under pure noise this statistic is
stochastically below chi-square(k): the test errs on the side of silence (a pattern the fit partly
absorbed shows weaker than it is). It is systematic when the statistic exceeds the chi-square
quantile of :data:`FALSE_ALARM` AND the pattern reaches :data:`MIN_RADIAL_PX` at the half-diagonal.
No lens model here fits decentering, and a single view cannot fit sx: the warning says so and
what to do (``fit_sx`` where the camera has photos from several poses); the stated std of a
per-photo solve already carry sx = 1 +- :data:`core.calib.tsai.SX_PRIOR_STD` (core.calib.tsai).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import fdtri, gammaincinv  # what scipy.stats' f.ppf / chi2.ppf call; scipy.stats: 0.9 s to import

from .tsai import SX_PRIOR_STD

if TYPE_CHECKING:
    from ..hints import ArrayLike

#: Bin edges of the radius, as a fraction of the image's half-diagonal.
RADIUS_BINS = (0.0, 0.35, 0.6, 0.8, 10.0)
#: False-alarm probability of the chi-square test (per photo and per camera).
FALSE_ALARM = 1e-4
#: Smallest mean radial residual (px) of a bin for a pattern to be named.
MIN_RADIAL_PX = 0.05
#: Fewest dots in a bin for it to count.
MIN_PER_BIN = 3


@dataclass(frozen=True)
class RadialPattern:
    """The radial profile of one photo's (or camera's) residuals.

    Attributes:
        chi2: sum of the squared bin z scores.  limit: the test's threshold.  df: bins used.
        mean_px: (bins,) mean radial residual per bin, px (NaN for a bin with too few dots).
        n: (bins,) dots per bin.
        systematic: the pattern is systematic (module docstring).
    """

    chi2: float
    limit: float
    df: int
    mean_px: np.ndarray
    n: np.ndarray
    systematic: bool

    def describe(self) -> str:
        parts = [
            f"{m:+.2f} px at {int(100 * RADIUS_BINS[k])}-{min(100, int(100 * RADIUS_BINS[k + 1]))} %"
            for k, m in enumerate(self.mean_px)
            if np.isfinite(m)
        ]
        return "mean radial residual " + ", ".join(parts) + " of the half-diagonal"


def _limit(df: int, sigma_dof: float | None) -> float:
    """The statistic's threshold: chi-square(df) at FALSE_ALARM, or df F(df, sigma_dof) when sigma was
    estimated from ``sigma_dof`` degrees of freedom (a single photo: its tail is heavier)."""
    if sigma_dof is not None and np.isfinite(sigma_dof) and sigma_dof < 1e4:
        return float(df * fdtri(df, max(float(sigma_dof), 1.0), 1.0 - FALSE_ALARM))  # F(df, sigma_dof).ppf
    return float(2.0 * gammaincinv(df / 2.0, 1.0 - FALSE_ALARM))  # chi2(df).ppf


def radial_pattern(
    principal_point_px: ArrayLike,
    image_size_wh: tuple[int, int],
    points_px: np.ndarray,
    residuals_px: np.ndarray,
    sigma_px: float,
    sigma_dof: float | None = None,
) -> RadialPattern | None:
    """The radial profile of residuals (observed minus predicted, px) at ``points_px`` (N, 2).

    Rows with a NaN are ignored. Returns None when fewer than two bins have enough dots or sigma
    is not positive. ``sigma_dof``: the degrees of freedom sigma was estimated from (None: many).
    """
    uv = np.asarray(points_px, float).reshape(-1, 2)
    e = np.asarray(residuals_px, float).reshape(-1, 2)
    keep = np.all(np.isfinite(uv), axis=1) & np.all(np.isfinite(e), axis=1)
    uv, e = uv[keep], e[keep]
    if not (sigma_px and np.isfinite(sigma_px) and sigma_px > 0) or len(uv) < 2 * MIN_PER_BIN:
        return None
    d = uv - np.asarray(principal_point_px, float)
    r = np.linalg.norm(d, axis=1)
    half_diag = 0.5 * float(np.hypot(*image_size_wh))
    u = np.where(r[:, None] > 1e-9, d / np.maximum(r, 1e-9)[:, None], 0.0)
    e_r = np.sum(e * u, axis=1)
    idx = np.digitize(r / half_diag, RADIUS_BINS[1:-1])
    nb = len(RADIUS_BINS) - 1
    mean = np.full(nb, np.nan)
    n = np.zeros(nb, int)
    z2 = 0.0
    for b in range(nb):
        sel = idx == b
        n[b] = int(sel.sum())
        if n[b] >= MIN_PER_BIN:
            mean[b] = float(np.mean(e_r[sel]))
            z2 += mean[b] ** 2 * n[b] / sigma_px**2
    df = int(np.sum(n >= MIN_PER_BIN))
    if df < 2:
        return None
    limit = _limit(df, sigma_dof)
    systematic = bool(z2 > limit and np.nanmax(np.abs(mean)) > MIN_RADIAL_PX)
    return RadialPattern(float(z2), limit, df, mean, n, systematic)


@dataclass(frozen=True)
class FieldPattern:
    """One non-radial pattern fitted to a photo's (or camera's) residual field.

    Attributes:
        kind: ``"aspect"`` or ``"decentering"``.
        coef_px: (k,) the pattern's coefficients, px at the half-diagonal (aspect: ``a`` of
            ``a (x, -y) / R``; decentering: ``p1, p2`` of Brown's field on ``(x, y) / R``).
        cov_px2: (k, k) their covariance at the solve's sigma (an upper bound: module docstring).
        chi2: the test statistic.  limit: its threshold (chi-square, k dof, FALSE_ALARM).
        half_diag_px: R, px.
        systematic: the pattern is systematic (module docstring).
    """

    kind: str
    coef_px: np.ndarray
    cov_px2: np.ndarray
    chi2: float
    limit: float
    half_diag_px: float
    systematic: bool

    @property
    def aspect(self) -> tuple[float, float]:
        """(fy / fx, its std) implied by an aspect pattern: sx = 1 + 2 a / R, fy / fx = 1 / sx."""
        d = 2.0 * float(self.coef_px[0]) / self.half_diag_px
        return 1.0 / (1.0 + d), 2.0 * float(np.sqrt(self.cov_px2[0, 0])) / self.half_diag_px / (1.0 + d) ** 2

    def describe(self) -> str:
        if self.kind == "aspect":
            r, s = self.aspect
            return f"pixel aspect fy / fx = {r:.4f} +- {s:.4f}, {abs(self.coef_px[0]):.2f} px at the half-diagonal"
        p1, p2 = self.coef_px
        return f"decentering p1 = {p1:+.2f} px, p2 = {p2:+.2f} px at the half-diagonal"


def _fields(d: np.ndarray, R: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(nuisance fields (2N, 6), {pattern kind: fields (2N, k)}) at offsets d (N, 2) px."""
    x, y = d[:, 0] / R, d[:, 1] / R
    r2 = x * x + y * y
    one, zero = np.ones_like(x), np.zeros_like(x)

    def f(u, v):
        out = np.empty(2 * len(x))
        out[0::2], out[1::2] = u, v
        return out

    nuisance = np.column_stack(
        [f(one, zero), f(zero, one), f(x, y), f(-y, x), f(x * r2, y * r2), f(x * r2 * r2, y * r2 * r2)]
    )
    patterns = {
        "aspect": np.column_stack([f(x, -y)]),
        "decentering": np.column_stack([f(2 * x * y, r2 + 2 * y * y), f(r2 + 2 * x * x, 2 * x * y)]),
    }
    return nuisance, patterns


def field_patterns(
    principal_point_px: ArrayLike,
    image_size_wh: tuple[int, int],
    points_px: np.ndarray,
    residuals_px: np.ndarray,
    sigma_px: float,
    sigma_dof: float | None = None,
) -> dict[str, FieldPattern]:
    """The aspect-ratio and decentering patterns of residuals (observed minus predicted, px) at
    ``points_px`` (N, 2) (module docstring). Rows with a NaN are ignored; {} when sigma is not
    positive or there are too few dots (fewer than 2 per fitted field). ``sigma_dof``: as
    :func:`radial_pattern`."""
    uv = np.asarray(points_px, float).reshape(-1, 2)
    e = np.asarray(residuals_px, float).reshape(-1, 2)
    keep = np.all(np.isfinite(uv), axis=1) & np.all(np.isfinite(e), axis=1)
    uv, e = uv[keep], e[keep]
    if not (sigma_px and np.isfinite(sigma_px) and sigma_px > 0):
        return {}
    R = 0.5 * float(np.hypot(*image_size_wh))
    nuisance, patterns = _fields(uv - np.asarray(principal_point_px, float), R)
    n_fields = nuisance.shape[1] + sum(p.shape[1] for p in patterns.values())
    if 2 * len(uv) < 2 * n_fields:
        return {}
    B = np.column_stack([nuisance, *patterns.values()])
    sv = np.linalg.svd(B, compute_uv=False)
    if sv[-1] < 1e-8 * sv[0]:  # the dots do not span the fields (a single row, a tiny patch)
        return {}
    M = np.linalg.inv(B.T @ B)
    beta = M @ (B.T @ e.ravel())
    out = {}
    col = nuisance.shape[1]
    for kind, P in patterns.items():
        k = P.shape[1]
        sl = slice(col, col + k)
        col += k
        b, Mp = beta[sl], M[sl, sl]
        stat = float(b @ np.linalg.solve(Mp, b)) / sigma_px**2
        limit = _limit(k, sigma_dof)
        big = float(np.max(np.abs(b))) > MIN_RADIAL_PX
        out[kind] = FieldPattern(kind, b, sigma_px**2 * Mp, stat, limit, R, bool(stat > limit and big))
    return out


def lens_warnings(photos: Sequence[dict], sigma_px: float, sigma_dof: float | None = None) -> dict[str, str]:
    """{photo name: warning} for photos (and cameras, pooled) whose residuals show a systematic
    radial, aspect-ratio or decentering pattern (module docstring).

    Args:
        photos: dicts with ``name``, ``camera_id`` (physical camera), ``lens_model``, ``camera``
            (the solved TsaiCamera), ``points_px`` (N, 2) and ``residuals_px`` (N, 2) of the used
            dots; ``sx_fitted`` (optional, False): the solve fitted the camera's sx.
        sigma_px: the dot std of the solve.
        sigma_dof: the degrees of freedom it was estimated from (None: many, a joint solve).
    """
    out: dict[str, str] = {}
    groups: dict[str, list[dict]] = {}
    for ph in photos:
        groups.setdefault(ph["camera_id"], []).append(ph)
        msgs = _check(ph, ph["points_px"], ph["residuals_px"], sigma_px, sigma_dof, "its")
        if msgs:
            out[ph["name"]] = "; ".join(msgs)
    for cid, phs in groups.items():
        if len(phs) < 2:
            continue
        pts = np.vstack([np.asarray(p["points_px"], float).reshape(-1, 2) for p in phs])
        res = np.vstack([np.asarray(p["residuals_px"], float).reshape(-1, 2) for p in phs])
        names = ", ".join(p["name"] for p in phs[:8]) + (" ..." if len(phs) > 8 else "")
        whose = f"camera {cid!r}'s (its {len(phs)} photos {names} pooled)"
        msgs = _check(phs[0], pts, res, sigma_px, sigma_dof, whose)
        if msgs:
            first = phs[0]["name"]  # once per camera, on its first photo
            out[first] = "; ".join(([out[first]] if first in out else []) + msgs)
    return out


#: The old name (radial patterns were the first ones checked).
radial_warnings = lens_warnings


def _check(ph: dict, pts, res, sigma_px: float, sigma_dof: float | None, whose: str) -> list[str]:
    cam, msgs = ph["camera"], []
    pat = radial_pattern(cam.principal_point_px, cam.image_size_wh, pts, res, sigma_px, sigma_dof)
    if pat is not None and pat.systematic:
        msgs.append(_message(pat, ph["lens_model"], whose))
    fps = field_patterns(cam.principal_point_px, cam.image_size_wh, pts, res, sigma_px, sigma_dof)
    aspect, dec = fps.get("aspect"), fps.get("decentering")
    if aspect is not None and aspect.systematic and not ph.get("sx_fitted", False):
        msg = _field_message(aspect, whose, True)
        if dec is not None and dec.systematic:  # the fit moves the principal point to follow an aspect
            msg += (
                f" (they also show a decentering pattern, {dec.chi2:.0f} against {dec.limit:.0f}, which non-square "
                "pixels leave too once the principal point has moved to follow them: correct the aspect first)"
            )
        msgs.append(msg)
    elif dec is not None and dec.systematic:
        msgs.append(_field_message(dec, whose, ph.get("fit_principal_point", True)))
    return msgs


def _field_message(fp: FieldPattern, whose: str, pp_fitted: bool) -> str:
    head = f"{whose} residuals show a systematic {'aspect-ratio' if fp.kind == 'aspect' else 'decentering'} pattern"
    head += f" ({fp.describe()}; {fp.chi2:.0f} against {fp.limit:.0f} for noise)"
    if fp.kind == "aspect":
        ratio, _ = fp.aspect
        return (
            f"{head}: the pixels are not square and this solve holds sx = 1 (the figure is what the fit left "
            f"of it, a lower bound); a photo's stated std carry sx = 1 +- {SX_PRIOR_STD:g}, an aspect beyond "
            f"~{300 * SX_PRIOR_STD:.1g} % makes them optimistic: give two or more photos of this camera from "
            "different poses one camera_id (the joint solve then fits sx; fit_sx: false holds it), or resample "
            "the photos' width by fy / fx (square pixels) and calibrate again"
        )
    if not pp_fitted:  # a principal point held off the lens axis leaves the same field (radial lens)
        return (
            f"{head}: the principal point is held, and a held principal point off the lens's axis leaves this "
            "pattern: set fit_principal_point to true for this camera (if it stays, the lens is decentred)"
        )
    return (
        f"{head}: the lens is decentred (tangential distortion: a tilted or shifted element) and no lens model "
        "here has tangential terms: this camera's stated std are optimistic; check the lens is seated, or "
        "calibrate it with a tool that fits tangential distortion"
    )


def _message(pat: RadialPattern, lens_model: str, whose: str) -> str:
    what = (
        "set lens_model to kappa1_kappa2 (a second radial term) for this camera"
        if lens_model == "kappa1"
        else "even two radial terms do not follow this lens: its stated std are optimistic"
    )
    return (
        f"{whose} residuals show a systematic radial pattern ({pat.describe()}; {pat.chi2:.0f} against "
        f"{pat.limit:.0f} for noise): the lens model {lens_model} cannot follow this lens; {what}"
    )
