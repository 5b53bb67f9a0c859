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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import chi2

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


def radial_pattern(
    principal_point_px: ArrayLike,
    image_size_wh: tuple[int, int],
    points_px: np.ndarray,
    residuals_px: np.ndarray,
    sigma_px: float,
) -> RadialPattern | None:
    """The radial profile of residuals (observed minus predicted, px) at ``points_px`` (N, 2).

    Rows with a NaN are ignored. Returns None when fewer than two bins have enough dots or sigma
    is not positive.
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
    limit = float(chi2.ppf(1.0 - FALSE_ALARM, df))
    systematic = bool(z2 > limit and np.nanmax(np.abs(mean)) > MIN_RADIAL_PX)
    return RadialPattern(float(z2), limit, df, mean, n, systematic)


def radial_warnings(photos: Sequence[dict], sigma_px: float) -> dict[str, str]:
    """{photo name: warning} for photos (and cameras, pooled) with a systematic radial pattern.

    Args:
        photos: dicts with ``name``, ``camera_id`` (physical camera), ``lens_model``, ``camera``
            (the solved TsaiCamera), ``points_px`` (N, 2) and ``residuals_px`` (N, 2) of the used dots.
        sigma_px: the dot std of the solve.
    """
    out: dict[str, str] = {}
    groups: dict[str, list[dict]] = {}
    for ph in photos:
        groups.setdefault(ph["camera_id"], []).append(ph)
        cam = ph["camera"]
        pat = radial_pattern(cam.principal_point_px, cam.image_size_wh, ph["points_px"], ph["residuals_px"], sigma_px)
        if pat is not None and pat.systematic:
            out[ph["name"]] = _message(pat, ph["lens_model"], "its")
    for cid, phs in groups.items():
        if len(phs) < 2:
            continue
        cam = phs[0]["camera"]
        pts = np.vstack([np.asarray(p["points_px"], float).reshape(-1, 2) for p in phs])
        res = np.vstack([np.asarray(p["residuals_px"], float).reshape(-1, 2) for p in phs])
        pat = radial_pattern(cam.principal_point_px, cam.image_size_wh, pts, res, sigma_px)
        if pat is not None and pat.systematic:
            names = ", ".join(p["name"] for p in phs[:8]) + (" ..." if len(phs) > 8 else "")
            msg = _message(pat, phs[0]["lens_model"], f"camera {cid!r}'s (its {len(phs)} photos {names} pooled)")
            first = phs[0]["name"]  # once per camera, on its first photo
            out[first] = out[first] + "; " + msg if first in out else msg
    return out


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
