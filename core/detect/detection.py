"""The grid finder's options, its answer and the grid order (see :mod:`core.detect.grid_finder`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..target import DominoTarget

POLARITIES = ("light", "dark", "auto")
METHODS = ("production", "paper")
THRESHOLD_METHODS = ("auto", "multilevel", "otsu", "fixed")
#: The most dots ``GridFinderOptions.max_missing`` lets a grid lack.
MAX_MISSING_LIMIT = 4


# ============================================================================================
# Public data
# ============================================================================================
@dataclass(frozen=True)
class GridFinderOptions:
    """How to look for the grid.

    Attributes:
        polarity: ``"light"`` dots on a dark board (the paper's), ``"dark"``, or ``"auto"``.
        dot_size_range_px: (min, max) side of a dot in px at full resolution (square root of
            its image area); None derives it from the image and grid size (min 3 px at the
            working scale, max such that rows*cols dots of that size fit the image).
        threshold_method: ``"auto"`` (production: ``multilevel``; paper: ``fixed`` at 0.90),
            ``"multilevel"`` (production only), ``"otsu"`` or ``"fixed"`` (one global threshold
            on the histogram-equalised image, Olsen & Hoover Sec. 4.1).
        threshold: the level in [0, 1] for ``"fixed"``.
        method: ``"production"`` or ``"paper"``.
        target: tile and dot dimensions (sets the expected dot-to-cell area ratio).
        refine: production only: sub-pixel refinement (False returns lattice centroids).
        max_work_side_px: candidates are detected on an image downscaled so that its longer
            side is at most this (full resolution is used for refinement).
        max_residual_frac, max_residual_px: a dot off its neighbours' prediction (the
            homography of its 3 x 3 block) by more than the larger of max_residual_px,
            max_residual_frac times the local dot spacing and 5 times the photo's own noise is
            DOUBTFUL: returned flagged (``GridDetection.doubtful``, a large ``sigma_px``)
            rather than refusing the photo; one off by more than twice the larger of the first
            two is first restarted from the prediction and refined again (a dot the refinement
            lost; below that the prediction's own error through a wide lens). A dot off by more
            than the larger of max_residual_px and 5 times the noise, and 5 times as far as its
            neighbours are off theirs, is doubtful too (an isolated misfit, e.g. an occluder read
            as the dot: the share of the spacing is there for a lens or a curled sheet, which
            move a region of dots alike; core.detect.verify._isolated_misfits).
        topology_tolerance_frac: a dot off its neighbours' prediction by more than this
            fraction of the spacing puts the grid's identity in doubt (a dot on the wrong
            lattice position is off by a whole cell): the grid is refused, unless such dots are
            at most one in eight of the grid, each left out of its neighbours' fits while they
            fit and off by less than a third of the spacing (a dot partly hidden): those are
            doubtful (core.detect.production, ``LONE_MISFIT_MAX_FRAC``).
        paper_max_candidates: paper only: keep at most this many regions (closest to the
            median area) so that the O(n^5) search finishes.
        paper_line_tolerance_frac: paper only: T_close of eq. (3) as a fraction of the median
            dot side.
        max_missing: production only: a lattice of the grid's exact extent with at most this many
            dots missing (cut by the photo's border, or hidden: read and not a dot) is the grid,
            its missing dots NaN rows of ``points_px`` (``GridDetection.missing``); tried only
            when no whole grid is found (:func:`core.detect.lattice._holed_grid`). 0 (the
            default): such a photo is refused.
    """

    polarity: str = "auto"
    dot_size_range_px: tuple | None = None
    threshold_method: str = "auto"
    threshold: float | None = None
    method: str = "production"
    target: DominoTarget = field(default_factory=DominoTarget)
    refine: bool = True
    max_work_side_px: int = 1024
    max_residual_frac: float = 0.03
    max_residual_px: float = 1.0
    topology_tolerance_frac: float = 0.1
    paper_max_candidates: int = 40
    paper_line_tolerance_frac: float = 0.4
    max_missing: int = 0

    def __post_init__(self) -> None:
        if self.polarity not in POLARITIES:
            raise InputError(
                f"polarity must be one of {', '.join(POLARITIES)}, got {self.polarity!r}", field="polarity"
            )
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}", field="method")
        if self.threshold_method not in THRESHOLD_METHODS:
            raise InputError(
                f"threshold_method must be one of {', '.join(THRESHOLD_METHODS)}, got {self.threshold_method!r}",
                field="threshold_method",
            )
        if self.threshold_method == "fixed":
            if self.threshold is None or not (0.0 < float(self.threshold) < 1.0):
                raise InputError("threshold_method 'fixed' needs threshold in (0, 1)", field="threshold")
        if self.threshold_method == "multilevel" and self.method == "paper":
            raise InputError(
                "the paper's method uses a single threshold: use 'otsu' or 'fixed'", field="threshold_method"
            )
        if self.dot_size_range_px is not None:
            lo, hi = (float(x) for x in self.dot_size_range_px)
            if not (0 < lo < hi):
                raise InputError("dot_size_range_px must be (min, max) with 0 < min < max", field="dot_size_range_px")
            object.__setattr__(self, "dot_size_range_px", (lo, hi))
        if not (0.0 < float(self.topology_tolerance_frac) < 0.5):
            raise InputError("topology_tolerance_frac must be in (0, 0.5)", field="topology_tolerance_frac")
        if isinstance(self.max_missing, bool) or not isinstance(self.max_missing, (int, np.integer)):
            raise InputError(f"max_missing must be a whole number, got {self.max_missing!r}", field="max_missing")
        if not (0 <= int(self.max_missing) <= MAX_MISSING_LIMIT):
            raise InputError(
                f"max_missing must be 0 to {MAX_MISSING_LIMIT} (dots a grid may lack), got {self.max_missing}",
                field="max_missing",
            )
        if self.max_missing and self.method == "paper":
            raise InputError(
                "max_missing needs the production method (the paper's finds whole grids only)", field="max_missing"
            )
        if int(self.max_work_side_px) < 64:
            raise InputError("max_work_side_px must be >= 64", field="max_work_side_px")


@dataclass(frozen=True, eq=False)
class GridDiagnostics:
    """What the finder saw (for reports and debugging).

    Attributes:
        method: ``"production"`` or ``"paper"``.
        polarity: polarity of the answer (or of the best attempt), ``"light"``/``"dark"``.
        n_candidates: dot-like regions considered (of the answer's polarity).
        thresholds: levels used (production: of the image divided by its local mean, negative
            for the 3x smaller window's mean; paper: the single threshold of the equalised
            image, in [0, 1]).
        work_scale: full-resolution px per working px for candidate detection.
        dot_area_range_px: (min, max) dot area accepted, px^2 at full resolution.
        n_dots_found: dots in the best lattice found (rows*cols when found).
        residual_rms_px: RMS of the dots' residuals against their neighbours' predictions
            (production; :func:`core.detect.verify._local_fit`).
        noise_px: the photo's own localisation noise, px per axis, estimated from those
            residuals (production).
        lens_kappa1: the radial lens the neighbour fits went through (production, where the
            block homographies alone leave the residuals bent: a wide lens): Tsai's kappa1 about
            the image centre, per half-diagonal^2 (> 0: barrel); None when none
            (:func:`core.detect.verify._fit_lens`). For the verification only: the dots are
            measured in the photo's own px either way.
        n_doubtful: dots flagged doubtful in the answer.
        time_s: wall time of the call.
        partial_points_px: (K, 2) dots of the best incomplete lattice when not found.
        missing_note: a found grid with missing dots: which and why ("dots (0, 3), (1, 3) not
            found (outside the photo)"); None otherwise.
    """

    method: str = "production"
    polarity: str | None = None
    n_candidates: int = 0
    thresholds: tuple = ()
    work_scale: float = 1.0
    dot_area_range_px: tuple = (0.0, 0.0)
    n_dots_found: int = 0
    residual_rms_px: float | None = None
    noise_px: float | None = None
    lens_kappa1: float | None = None
    n_doubtful: int = 0
    time_s: float = 0.0
    partial_points_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    missing_note: str | None = None


@dataclass(frozen=True, eq=False)
class GridDetection:
    """The finder's answer.

    Attributes:
        found: True when exactly one rows x cols grid was found and verified.
        rows, cols: the grid size asked for.
        points_px: (rows*cols, 2) float64 dot centres (u, v) in px, row-major over (r, c) in the
            finder's order (module docstring); (0, 2) when not found.
        quality: (rows*cols,) per-dot quality in [0, 1]: contrast-to-noise (saturating at 20
            sigmas) times agreement with the neighbours' prediction (1 at 0 px, 0.5 at 1 % of
            the spacing), a quarter of that for a doubtful dot; (0,) when not found.
        reason: None when found, else one sentence saying what to change.
        diagnostics: :class:`GridDiagnostics`.
        sigma_px: (rows*cols,) estimated localisation std per axis, px: the photo's own
            noise (``diagnostics.noise_px``), or a doubtful dot's residual; (0,) when not found.
        doubtful: (rows*cols,) bool: dots off their neighbours beyond the photo's noise, passed
            on with their large ``sigma_px`` (the solver's outlier test decides); (0,) when not
            found.
        missing: (rows*cols,) bool: dots not found in a grid accepted with holes
            (``GridFinderOptions.max_missing``): NaN rows in ``points_px`` and ``sigma_px``,
            quality 0; all False for a whole grid; (0,) when not found.
    """

    found: bool
    rows: int
    cols: int
    points_px: np.ndarray
    quality: np.ndarray
    reason: str | None
    diagnostics: GridDiagnostics
    sigma_px: np.ndarray = field(default_factory=lambda: np.zeros(0))
    doubtful: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    missing: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    @property
    def time_s(self) -> float:
        return self.diagnostics.time_s

    def points_rc_px(self) -> np.ndarray:
        """Dot centres as a (rows, cols, 2) array (found grids only)."""
        if not self.found:
            raise ValueError("no grid was found: " + str(self.reason))
        return self.points_px.reshape(self.rows, self.cols, 2)

    def to_dict(self, image: str | None = None) -> dict:
        """The grid JSON (``domino-grid/1``, docs/file_format.md) as a dict: the contract's
        fields, then ``sigma_px`` (per dot) and ``doubtful`` ([r, c] of each flagged dot) when
        found, and the production finder's ``noise_px`` and ``lens_kappa1`` (null: no lens taken;
        :class:`GridDiagnostics`); with missing dots (a grid with holes), null at those in
        ``points_px`` and ``sigma_px`` and ``missing`` ([r, c] of each)."""
        out: dict[str, Any] = {
            "format": "domino-grid/1",
            "image": image,
            "rows": int(self.rows),
            "cols": int(self.cols),
            "found": bool(self.found),
            "points_px": [
                [float(u), float(v)] if np.isfinite(u) and np.isfinite(v) else None for u, v in self.points_px
            ],
            "time_s": float(round(self.time_s, 6)),
            "reason": self.reason,
        }
        if self.found and len(self.sigma_px) == len(self.points_px):
            out["sigma_px"] = [float(round(s, 4)) if np.isfinite(s) else None for s in self.sigma_px]
            out["doubtful"] = [[int(k // self.cols), int(k % self.cols)] for k in np.flatnonzero(self.doubtful)]
        if self.found and self.diagnostics.noise_px is not None:
            out["noise_px"] = float(round(self.diagnostics.noise_px, 4))
            k = self.diagnostics.lens_kappa1
            out["lens_kappa1"] = None if k is None else float(round(k, 4))
        if self.found and self.missing.any():
            out["missing"] = [[int(k // self.cols), int(k % self.cols)] for k in np.flatnonzero(self.missing)]
        return out


def canonical_grid_order(G: np.ndarray) -> np.ndarray:
    """Reorder a (R, C, 2) grid of dot centres into the finder's order (module docstring).

    Args:
        G: (R, C, 2) px; any of the grid's symmetric orderings (for R == C also transposed).

    Returns:
        (R, C, 2) px with dot (0, 0) at the left-most corner, row 0 along the edge with C dots
        (for R == C, the edge closer in direction to image +u; ties: the one pointing up).
    """
    G = np.asarray(G, dtype=float)
    R, C = G.shape[:2]
    cands = [G, G[::-1], G[:, ::-1], G[::-1, ::-1]]
    if R == C:
        cands += [np.transpose(g, (1, 0, 2)) for g in cands]

    def key(g):
        corner = g[0, 0]
        edge = g[0, -1] - g[0, 0]
        ang = float(np.arctan2(edge[1], edge[0]))
        return (round(float(corner[0]), 9), round(float(corner[1]), 9), round(abs(ang), 12), ang)

    # the left-most corner first, then the row-0 direction rule
    return min(cands, key=key).copy()


def _result(
    found, rows, cols, pts, quality, reason, t0, sigma_px=None, doubtful=None, missing=None, **diag
) -> GridDetection:
    if callable(reason):
        reason = reason()  # a failure's reason worded lazily (:func:`_lattice_decision`)
    d = GridDiagnostics(time_s=time.perf_counter() - t0, **diag)
    if not found:
        pts = np.zeros((0, 2))
        quality = np.zeros(0)
        sigma_px, doubtful, missing = None, None, None
    n = 0 if pts is None else len(pts)
    return GridDetection(
        found=found,
        rows=rows,
        cols=cols,
        points_px=np.asarray(pts, float),
        quality=np.asarray(quality, float),
        reason=reason,
        diagnostics=d,
        sigma_px=np.zeros(0) if sigma_px is None else np.asarray(sigma_px, float).reshape(n),
        doubtful=np.zeros(0, bool) if doubtful is None else np.asarray(doubtful, bool).reshape(n),
        missing=np.zeros(n, bool) if missing is None else np.asarray(missing, bool).reshape(n),
    )


def _check_size(rows, cols) -> tuple[int, int]:
    try:
        r, c = int(rows), int(cols)
    except (TypeError, ValueError):
        raise InputError(f"rows and cols must be integers, got {rows!r} x {cols!r}", field="rows") from None
    if r != rows or c != cols:
        raise InputError(f"rows and cols must be integers, got {rows!r} x {cols!r}", field="rows")
    if r < 2 or c < 2:
        raise InputError(f"a grid needs at least 2 rows and 2 columns of dots, got {r} x {c}", field="rows")
    if r * c > 10000:
        raise InputError(f"{r} x {c} dots is more than this finder handles (10000)", field="rows")
    return r, c


def _order_with_perm(G: np.ndarray):
    """canonical_grid_order plus the permutation of flat indices it applied."""
    R, C = G.shape[:2]
    idx = np.arange(R * C).reshape(R, C)
    cands = [(G, idx), (G[::-1], idx[::-1]), (G[:, ::-1], idx[:, ::-1]), (G[::-1, ::-1], idx[::-1, ::-1])]
    if R == C:
        cands += [(np.transpose(g, (1, 0, 2)), i.T) for g, i in cands]
    ordered = canonical_grid_order(G)
    for g, i in cands:
        if np.array_equal(g, ordered):
            return g.copy(), i.copy()
    return G.copy(), idx


def doubtful_sentence(det: GridDetection) -> str:
    """ "dot (1, 2) doubtful (std 3.1 px: partly hidden, or cut by the border?), weighed by its own
    std": a found grid's doubtful dots (finder order) for a status line."""
    k = np.flatnonzero(det.doubtful)
    one = len(k) == 1
    names = ", ".join(f"({i // det.cols}, {i % det.cols})" for i in k)
    std = det.sigma_px[k]
    how = f"{std[0]:.1f} px" if one else f"{std.min():.1f}-{std.max():.1f} px"
    return (
        f"dot{'' if one else 's'} {names} doubtful (std {how}: partly hidden, or cut by the border?), "
        f"weighed by {'its' if one else 'their'} own std"
    )
