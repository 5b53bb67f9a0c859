"""Find a rows x cols dot grid in a photo (Olsen & Hoover 2001, Sec. 4, and a faster, safer finder).

Two methods share one interface, :func:`find_grid` (grid size in, ordered dot centres out):

``method="paper"``  Olsen & Hoover's finder, kept as the reference: histogram equalisation, ONE
    threshold (keeping the brightest 10 % of the equalised image unless ``threshold`` or Otsu
    is asked for: the paper's GUI left it to the user), connected components, a size filter,
    region centroids, then the corner search of Sec. 4.2 with the line validation test of
    Sec. 4.3 (eqs. 1-3), O((r + c) n^5). Departures, documented at :func:`_paper_find`: the
    typos of eqs. (1)-(2) are corrected and the candidates are capped so that benchmarks end.

``method="production"`` (default)
    0. Scales: detection runs on a box-averaged copy (at most ``max_work_side_px`` wide; photos
       up to 1 MP at half size), then on finer copies while no grid is found. Refinement always
       reads the full-resolution pixels (only the grid's bounding box is converted).
    1. Candidates: the image is divided by its local mean (box window 1/6 of the image: removes
       uneven lighting) and thresholded at levels from strict to lenient, like maximally stable
       extremal regions; then by a 3x smaller window's mean (faint dots near the board's edge).
       At each level, connected components of dot size and compact shape whose contrast against
       their surround is significant (>= 8 noise sigmas x sqrt(area)) become candidates; a
       region holding one earlier candidate replaces it unless its contrast dropped (the dot
       grows to its full extent, not into the background), one holding several is a merge of
       neighbours and is dropped unless convex (the fragments of one dot). Regions touching the
       border are partial dots. Either polarity: ``auto`` starts with the target's and probes
       the other when its first level shows no grid. A partial lattice earns a second chance:
       smoothing at the dots' scale and normalising by the grey opening (the board under them).
    2. Lattice: seeds are parallelograms of four candidates of similar size whose area is a
       plausible fraction of the cell's (0.24 for the paper's tiles) and with no candidate at
       the cell's centre or edge midpoints (a two-cell "diagonal" seed); each seed grows over the
       integer lattice, predicting every free neighbouring position by a homography fitted to
       the nearby accepted dots (Gaussian weights in lattice distance: perspective and radial
       distortion) and accepting the candidate within a quarter of a cell along both lattice
       axes whose area matches. O(n log n) per lattice. The basis is then made canonical (the
       primitive directions crossing the fewest lattice lines).
    3. Decision: the requested grid must be the only rows x cols (or cols x rows) window fully
       populated. Lattice members outside it that look like the grid's dots (on the lattice to
       8 % of the spacing, same size, contrast, surround, and the same extents and marginal
       kurtosis in the rectified frame) make the answer ambiguous (reported, never guessed);
       others are clutter and dropped. Dot-like regions one step beyond a side of the grid (in
       the rectified frame, at full resolution after refinement) also make it ambiguous.
       A lattice short of the grid (>= 80 % of its dots at an early level, >= 50 % once the
       levels run out: faint far dots next to a bright floor) is completed by reading the photo
       at full resolution at the missing positions predicted by its homography: each must hold
       a region with the lattice dots' extents and >= half their contrast, centred on the
       prediction; exactly one placement of the grid window must complete (two: ambiguous).
    4. Sub-pixel refinement, coarse to fine on a pyramid of 2x box averages: each dot's window is
       resampled (``cv2.remap``) on a regular grid of its RECTIFIED frame, the homography of its
       3 x 3 block of dots, so the samples are uniform over the floor; the centre is the
       centroid of ``(I - b) / b`` there (b: a robust plane through the board ring around the
       dot), mapped back through the homography: the projection of the square's world centre,
       free of the perspective bias of region centroids (< 1 px per the paper). Iterated,
       refitting the homographies. Where the dots are blurred past the window, and on the last
       iteration wherever the two disagree by > 0.1 px (shadows, lighting steps), the midpoints
       of the 50 % crossings of the rectified marginal profiles replace the centroid. The
       centres must settle (a fixed point: no dot moving > 1.5 px on the last iteration; up to
       three more fine iterations run while one does).
    5. Verification: the refinement must have settled (a grid off as a whole by a smooth
       error fits the camera model as well as the right one); every dot must fit the grid's
       camera model (a homography plus Tsai's radial term about the image centre) to the
       larger of ``max_residual_px`` and ``max_residual_frac`` of the spacing, after one retry
       of the misfits (found worst first, each left out of the model's fit in turn) from the
       model's prediction, and all cells must keep one orientation; the dots' half-extents in the
       rectified frame must be the target's (dot / 2 over each pitch: 0.21 x 0.28 of a cell for
       the paper's tiles, +-25 %), which rules out the board between dots, a lattice of every
       other dot and clutter; and the lattice must not go on past a side (step 3). Otherwise no
       grid is returned.

Grid order (both methods). ``points_px`` is row-major over (r, c), r in [0, rows), c in [0, cols):

* dot (0, 0) is the grid CORNER with the smallest u (the left-most corner, as in the paper;
  ties: smallest v);
* row 0 runs from (0, 0) along the grid edge holding ``cols`` dots, so c increases along it;
  when rows == cols, row 0 is the edge from (0, 0) whose direction (to the far corner) makes the
  smaller angle with the image +u axis (ties: the edge pointing up, i.e. smaller v);
* r increases along the other edge from (0, 0).

The ordering is deterministic but blind to the world: calibration resolves the remaining
symmetry (e.g. with the survey's ``position_hint_m``).

Pixels follow :mod:`core.geometry.conventions`: (0, 0) is the centre of the top-left pixel.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from itertools import combinations

import cv2
import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError
from ..geometry.camera_model import distort_radius_mm
from ..io.images import load_image  # noqa: F401  (moved to core.io.images; kept importable here)
from ..target import DominoTarget

__all__ = [
    "GridDetection",
    "GridDiagnostics",
    "GridFinderOptions",
    "canonical_grid_order",
    "find_grid",
    "load_image",
]

POLARITIES = ("light", "dark", "auto")
METHODS = ("production", "paper")
THRESHOLD_METHODS = ("auto", "multilevel", "otsu", "fixed")

#: Levels of the local-mean-normalised image, strict to lenient (production candidates), then
#: levels of the image normalised by a 3x smaller window (low contrast near the boards' edges).
_LEVELS = (2.2, 1.7, 1.35, 1.15, 1.04, 0.95, ("small", 1.25), ("small", 1.12), ("small", 1.05))
#: The paper's single threshold on the histogram-equalised image (its GUI let the user set it):
#: keep the brightest 10 % of the pixels.
_PAPER_THRESHOLD = 0.90
#: Levels of the image normalised by its grey opening (second chance, faint dots).
_SECOND_LEVELS = (1.6, 1.35, 1.22, 1.14, 1.08, 1.04)
#: Contrast significance of a candidate, in noise sigmas times sqrt(area).
_MIN_SIGNIFICANCE = 8.0
#: Smallest image side the finder accepts, px.
_MIN_IMAGE_SIDE_PX = 12
#: Smallest dot area at the working scale, px^2.
_MIN_DOT_AREA_PX = 9.0
#: A candidate must lie within this fraction of a cell (along each lattice axis) of its
#: predicted position.
_GROW_TOLERANCE = 0.25
#: Refinement: half-size of the first centroid window and its background ring, lattice units.
#: The board ends 0.5 lattice units from an edge dot's centre and the paper's dots reach
#: 0.283 along the short pitch: window, ring and a margin before the board's edge share the rest.
_REFINE_WINDOW = 0.36
_REFINE_RING = (0.36, 0.43)
#: Later windows: the measured half-extent plus this margin (blur), ring as wide again.
_REFINE_MARGIN = 0.07
_REFINE_ITERATIONS = 3
#: Iterations on the coarse pyramid level before the one on the fine level (see
#: :func:`_refine_pyramid`).
_REFINE_COARSE_ITERATIONS = 1
#: The centres have settled when no dot moved by more than this on the last iteration (px at
#: full resolution); up to ``_REFINE_EXTRA_ITERATIONS`` more fine iterations run until they do,
#: and a grid that still moves is refused. The error shrinks by a factor <= 0.5 per iteration,
#: so a settled dot is within about one last step (< 2 px: never a wrong grid) of its fixed
#: point. Settled grids move <= 0.2 px on sharp dots and up to ~1 px on blurred ones (the
#: centroid and edge estimates alternate); an unsettled one 5-15 px.
_REFINE_SETTLE_PX = 1.5
_REFINE_EXTRA_ITERATIONS = 3
#: Refinement runs its first iterations on the pyramid level where dots are at most this
#: side (px), and its last on the finest level where they are at most the second value and
#: the dots' windows hold at most ``_REFINE_PIXEL_BUDGET`` pixels.
_REFINE_SIDE_PX = (16.0, 64.0)
_REFINE_PIXEL_BUDGET = 400_000
#: Lattice completion (:func:`_complete_partial`): a partial lattice holding at least this
#: fraction of the grid's dots is completed by reading the photo at its missing positions.
_COMPLETE_MIN_FRAC = 0.5
#: ... and, before the threshold levels run out, one holding at least this fraction.
_COMPLETE_EARLY_FRAC = 0.8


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
        max_residual_frac, max_residual_px: verification: a dot may be off the grid's model
            (a homography plus Tsai's radial term) by at most the larger of max_residual_px
            and max_residual_frac times the local dot spacing.
        paper_max_candidates: paper only: keep at most this many regions (closest to the
            median area) so that the O(n^5) search finishes.
        paper_line_tolerance_frac: paper only: T_close of eq. (3) as a fraction of the median
            dot side.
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
    paper_max_candidates: int = 40
    paper_line_tolerance_frac: float = 0.4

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
        residual_rms_px: RMS of the leave-one-out residuals of the answer (production).
        time_s: wall time of the call.
        partial_points_px: (K, 2) dots of the best incomplete lattice when not found.
    """

    method: str = "production"
    polarity: str | None = None
    n_candidates: int = 0
    thresholds: tuple = ()
    work_scale: float = 1.0
    dot_area_range_px: tuple = (0.0, 0.0)
    n_dots_found: int = 0
    residual_rms_px: float | None = None
    time_s: float = 0.0
    partial_points_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass(frozen=True, eq=False)
class GridDetection:
    """The finder's answer.

    Attributes:
        found: True when exactly one rows x cols grid was found and verified.
        rows, cols: the grid size asked for.
        points_px: (rows*cols, 2) float64 dot centres (u, v) in px, row-major over (r, c) in the
            finder's order (module docstring); (0, 2) when not found.
        quality: (rows*cols,) per-dot quality in [0, 1]: contrast-to-noise (saturating at 20
            sigmas) times agreement with the grid's model (1 at 0 px, 0.5 at 1 % of the
            spacing); (0,) when not found.
        reason: None when found, else one sentence saying what to change.
        diagnostics: :class:`GridDiagnostics`.
    """

    found: bool
    rows: int
    cols: int
    points_px: np.ndarray
    quality: np.ndarray
    reason: str | None
    diagnostics: GridDiagnostics

    @property
    def time_s(self) -> float:
        return self.diagnostics.time_s

    def points_rc_px(self) -> np.ndarray:
        """Dot centres as a (rows, cols, 2) array (found grids only)."""
        if not self.found:
            raise ValueError("no grid was found: " + str(self.reason))
        return self.points_px.reshape(self.rows, self.cols, 2)

    def to_dict(self, image: str | None = None) -> dict:
        """The CONTRACT grid JSON (``domino-grid/1``) as a dict."""
        return {
            "format": "domino-grid/1",
            "image": image,
            "rows": int(self.rows),
            "cols": int(self.cols),
            "found": bool(self.found),
            "points_px": [[float(u), float(v)] for u, v in self.points_px],
            "time_s": float(round(self.time_s, 6)),
            "reason": self.reason,
        }


# ============================================================================================
# Image input
# ============================================================================================
class _Gray:
    """A gray image kept in its stored depth and normalised on demand to [0, 1]:
    v = clip((raw - lo) / (hi - lo), 0, 1) with (lo, hi) its 0.1 / 99.9 percentiles. Large
    photos are never converted whole: detection reads a downscaled copy, refinement a crop."""

    def __init__(self, raw: np.ndarray, lo: float, hi: float):
        self.raw = raw
        self.lo, self.hi = float(lo), float(hi)
        self.shape = raw.shape
        self._full = None
        self._lut = None
        if raw.dtype == np.uint8:
            # 8-bit: the normalisation as a look-up table (one pass, cv2.LUT)
            v = (np.arange(256, dtype=np.float32) - np.float32(self.lo)) * np.float32(1.0 / (self.hi - self.lo))
            self._lut = np.clip(v, 0.0, 1.0).astype(np.float32).reshape(1, 256)

    def norm(self, a: np.ndarray) -> np.ndarray:
        if self._lut is not None:
            return cv2.LUT(a, self._lut)
        g = (a.astype(np.float32) - np.float32(self.lo)) * np.float32(1.0 / (self.hi - self.lo))
        np.clip(g, 0.0, 1.0, out=g)
        return np.ascontiguousarray(g)

    def full(self) -> np.ndarray:
        if self._full is None:
            self._full = self.norm(self.raw)
        return self._full

    def resized(self, size_wh: tuple[int, int]) -> np.ndarray:
        """Box-averaged (INTER_AREA) copy of size (W, H), normalised."""
        src = self.raw if self.raw.dtype != np.uint8 else self.raw.astype(np.uint16) * np.uint16(256)
        lo, hi = (self.lo, self.hi) if self.raw.dtype != np.uint8 else (self.lo * 256.0, self.hi * 256.0)
        small = cv2.resize(src, size_wh, interpolation=cv2.INTER_AREA)
        g = (small.astype(np.float32) - np.float32(lo)) * np.float32(1.0 / (hi - lo))
        np.clip(g, 0.0, 1.0, out=g)
        return g

    def crop(self, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        if self._full is not None:
            return self._full[y0:y1, x0:x1]
        return self.norm(self.raw[y0:y1, x0:x1])


def _to_gray(image) -> tuple[_Gray | None, str | None]:
    """Any array -> (:class:`_Gray`, None) or (None, reason)."""
    try:
        a = np.asarray(image)
    except Exception:  # noqa: BLE001 - arbitrary objects: answer, do not crash
        return None, "the input is not an image array"
    if a.dtype == object or a.dtype.kind not in "biuf":
        return None, f"the image has data type {a.dtype}; expected 8/16-bit integers or floats"
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (2, 3, 4)):
        return None, f"the image has shape {a.shape}; expected H x W (gray) or H x W x 3 (colour)"
    if a.size == 0:
        return None, "the image is empty (0 pixels)"
    h, w = a.shape[:2]
    if min(h, w) < _MIN_IMAGE_SIDE_PX:
        return None, f"the image is only {w} x {h} px: too small to hold a dot grid"
    if a.dtype.kind == "b":
        a = a.astype(np.uint8)
    if a.ndim == 3:
        if a.shape[2] == 2:
            a = a[:, :, 0]
        else:
            if a.dtype not in (np.uint8, np.uint16, np.float32):
                a = a.astype(np.float32)
            a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if a.dtype in (np.uint8, np.uint16):
        # robust range from the histogram of (a subsample of) the pixels
        step = max(1, int(np.sqrt(a.size / 400000.0)))
        sub = a[::step, ::step]
        if a.dtype == np.uint8:
            hist = cv2.calcHist([np.ascontiguousarray(sub)], [0], None, [256], [0, 256]).ravel()
        else:
            hist = np.bincount(sub.ravel(), minlength=65536)
        cdf = np.cumsum(hist)
        n = cdf[-1]
        lo = float(np.searchsorted(cdf, 0.001 * n))
        hi = float(np.searchsorted(cdf, 0.999 * n))
        if not hi > lo:
            lo, hi = float(a.min()), float(a.max())
        g = np.ascontiguousarray(a)
    else:
        g = a.astype(np.float32)
        finite = np.isfinite(g)
        if not finite.all():
            if not finite.any():
                return None, "the image has no finite pixel values (all NaN or infinite)"
            g = np.where(finite, g, np.float32(np.median(g[finite])))
        step = max(1, int(np.sqrt(g.size / 50000.0)))
        sample = g[::step, ::step]
        lo, hi = (float(x) for x in np.percentile(sample, [0.1, 99.9]))
        if not hi > lo:
            lo, hi = float(g.min()), float(g.max())
    if not hi > lo:
        return None, "the image is constant (no contrast at all): check the exposure and the lens cap"
    return _Gray(np.ascontiguousarray(g), lo, hi), None


def _norm(x: np.ndarray, axis: int) -> np.ndarray:
    """np.linalg.norm(x, axis=axis) of a real array (the same sum of squares), without its
    wrapper's overhead."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.add.reduce(x * x, axis=axis))


def _median(a, axis: int | None = None):
    """np.median (the mean of the two middle values for an even count) of finite values, by
    sorting (or one single-kth partition for long 1-D arrays): np.median partitions with two
    kth for even counts, several times slower on the small arrays used here."""
    a = np.asarray(a)
    if axis is None:
        a, axis = a.ravel(), 0
    n = a.shape[axis]
    k = n // 2
    if a.ndim == 1 and n > 4096:
        p = np.partition(a, k)
        return p[k] if n % 2 else 0.5 * (p[:k].max() + p[k])
    srt = np.sort(a, axis=axis)
    hi = np.take(srt, k, axis=axis)
    return hi if n % 2 else 0.5 * (np.take(srt, k - 1, axis=axis) + hi)


def _noise_sigma(x: np.ndarray) -> float:
    """Robust std of the pixel noise from the median absolute 4-neighbour Laplacian."""
    step = max(1, int(np.sqrt(x.size / 60000.0)))
    if step > 1:
        # Laplacian on a few full-resolution strips (a decimated image would smooth the noise)
        rows = np.arange(1, x.shape[0] - 1, max(3, 3 * step))
        band = np.concatenate([x[r - 1 : r + 2] for r in rows], axis=0) if len(rows) else x
        lap = cv2.Laplacian(band, cv2.CV_32F, ksize=1)
        lap = lap[1::3] if len(rows) else lap
    else:
        lap = cv2.Laplacian(x, cv2.CV_32F, ksize=1)
    lap = lap.ravel()
    if lap.size > 30000:
        lap = lap[:: lap.size // 20000]  # the median of >= 20000 samples: within ~1 %
    med = float(_median(np.abs(lap)))
    return max(med * 1.4826 / np.sqrt(20.0), 1e-4)


# ============================================================================================
# Homographies (lattice (x = c, y = r) -> image (u, v)), batched
# ============================================================================================
def _normaliser(pts: np.ndarray) -> np.ndarray:
    """Hartley normalisation (3, 3): zero mean, mean distance sqrt(2)."""
    c = pts.mean(axis=0)
    d = np.sqrt(((pts - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 1e-12 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _ata(lat_n: np.ndarray, img_n: np.ndarray) -> np.ndarray:
    """Per-point DLT normal matrices (N, 9, 9) for normalised lattice -> image points."""
    x, y = lat_n[:, 0], lat_n[:, 1]
    u, v = img_n[:, 0], img_n[:, 1]
    o, z = np.ones_like(x), np.zeros_like(x)
    r1 = np.stack([x, y, o, z, z, z, -u * x, -u * y, -u], axis=1)
    r2 = np.stack([z, z, z, x, y, o, -v * x, -v * y, -v], axis=1)
    return r1[:, :, None] * r1[:, None, :] + r2[:, :, None] * r2[:, None, :]


def _dlt_moment_map() -> tuple[np.ndarray, np.ndarray]:
    """Where the 8 x 9 block of the DLT normal matrix (h33 = 1) sits in the 36 weighted moments
    of p_i p_j f_k (p = (x, y, 1) lattice, f = (1, u, v, u^2 + v^2) image, normalised): with
    r1 = (p, 0, -u p), r2 = (0, p, -v p), r1 r1^T + r2 r2^T = [[pp, 0, -u pp], [0, pp, -v pp],
    [-u pp, -v pp, (u^2 + v^2) pp]]. Returns (index (8, 9), sign (8, 9))."""
    idx = np.zeros((8, 9), np.int64)
    sgn = np.zeros((8, 9))
    blocks = {
        (0, 0): (0, 1.0),
        (1, 1): (0, 1.0),
        (0, 2): (1, -1.0),
        (2, 0): (1, -1.0),
        (1, 2): (2, -1.0),
        (2, 1): (2, -1.0),
        (2, 2): (3, 1.0),
    }
    for I in range(8):
        for J in range(9):
            (bi, i), (bj, j) = divmod(I, 3), divmod(J, 3)
            if (bi, bj) in blocks:
                f, sg = blocks[(bi, bj)]
                idx[I, J] = (i * 3 + j) * 4 + f
                sgn[I, J] = sg
    return idx, sgn


_DLT_IDX, _DLT_SGN = _dlt_moment_map()
_EYE8_EPS = 1e-12 * np.eye(8)
_SQRT2 = float(np.sqrt(2.0))
_EYE3 = np.eye(3)
_EYE3_EPS9 = 1e-9 * np.eye(3)[None]


try:  # the batched LU solve behind np.linalg.solve, without its ~8 us of checks per call
    from numpy.linalg import _umath_linalg as _ulinalg

    _gu_solve = _ulinalg.solve
except (ImportError, AttributeError):  # pragma: no cover - other numpy builds
    _gu_solve = None


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.linalg.solve for float64 stacks (..., n, n) and (..., n, k): the same LAPACK gufunc,
    called directly; a singular stack (NaN or inf in the result) raises LinAlgError as
    np.linalg.solve does."""
    if _gu_solve is None:
        return np.linalg.solve(A, b)
    try:
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            x = _gu_solve(A, b)
    except (TypeError, ValueError):  # a numpy whose private gufunc has another signature
        return np.linalg.solve(A, b)
    if not np.isfinite(x).all():
        return np.linalg.solve(A, b)  # raises LinAlgError for a singular matrix
    return x


def _fit_homographies(lat: np.ndarray, img: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted DLT homographies (F, 3, 3), lattice -> image, one per row of ``weights`` (F, N).

    Each solves min sum_i w_fi |A_i h|^2 on Hartley-normalised points (Hartley & Zisserman
    Alg. 4.2) with h33 = 1 (the points' centroid maps to a finite point), all in one batched
    linear solve of the 8 x 8 normal equations; the normal matrices are weighted sums of 36
    per-point moments (:func:`_dlt_moment_map`), one matrix product for all F fits. (Written
    for few numpy calls: it runs ~20 times per photo on a few dozen points.)
    """
    lat = np.asarray(lat, np.float64)
    N = len(lat)
    X = np.empty((N, 4))
    X[:, :2] = lat
    X[:, 2:] = img
    c = X.sum(axis=0) / N
    Dv = X - c
    D2 = Dv * Dv
    d = np.sqrt(D2[:, 0::2] + D2[:, 1::2]).sum(axis=0) / N  # mean distances: lattice, image
    sl = _SQRT2 / d[0] if d[0] > 1e-12 else 1.0
    si = _SQRT2 / d[1] if d[1] > 1e-12 else 1.0
    p = np.empty((N, 3))
    p[:, :2] = Dv[:, :2] * sl
    p[:, 2] = 1.0
    f = np.empty((N, 4))
    f[:, 0] = 1.0
    f[:, 1:3] = Dv[:, 2:] * si
    f[:, 3] = f[:, 1] * f[:, 1] + f[:, 2] * f[:, 2]
    Pm = ((p[:, :, None] * p[:, None, :]).reshape(N, 9, 1) * f[:, None, :]).reshape(N, 36)
    M = (np.asarray(weights, np.float64) @ Pm)[:, _DLT_IDX] * _DLT_SGN  # (F, 8, 9)
    M8 = M[:, :, :8] + _EYE8_EPS
    try:
        h8 = _solve(M8, -M[:, :, 8:9])[..., 0]
    except np.linalg.LinAlgError:
        h8 = np.stack([np.linalg.lstsq(m, -v[:, 0], rcond=None)[0] for m, v in zip(M8, M[:, :, 8:9])])
    F = len(h8)
    Hn = np.empty((F, 9))
    Hn[:, :8] = h8
    Hn[:, 8] = 1.0
    # H = Ti^-1 Hn Tl (Tl, Ti: the lattice's and the image's normalisations)
    Tl = _EYE3.copy()
    Tl[0, 0] = Tl[1, 1] = sl
    Tl[0, 2] = -sl * c[0]
    Tl[1, 2] = -sl * c[1]
    Ti_inv = _EYE3.copy()
    Ti_inv[0, 0] = Ti_inv[1, 1] = 1.0 / si
    Ti_inv[0, 2] = c[2]
    Ti_inv[1, 2] = c[3]
    H = Ti_inv @ Hn.reshape(F, 3, 3) @ Tl
    h33 = H[:, 2:3, 2:3]
    return H / np.where(np.abs(h33) > 1e-300, h33, 1.0)


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply homographies (F, 3, 3) to points (F, 2) or (F, K, 2)."""
    if pts.ndim == 2:
        q = np.einsum("fij,fj->fi", H[:, :, :2], pts) + H[:, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return q[:, :2] / q[:, 2:3]
    p = pts
    x, y = p[..., 0], p[..., 1]
    den = H[:, 2, 0, None] * x + H[:, 2, 1, None] * y + H[:, 2, 2, None]
    out = np.empty(p.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out[..., 0] = (H[:, 0, 0, None] * x + H[:, 0, 1, None] * y + H[:, 0, 2, None]) / den
        out[..., 1] = (H[:, 1, 0, None] * x + H[:, 1, 1, None] * y + H[:, 1, 2, None]) / den
    return out


# ============================================================================================
# Candidates (production)
# ============================================================================================
class _Prep:
    """Per-image quantities shared by both polarities (working scale): the image g, its local
    mean (box window 1/6 of the image), a lightly smoothed copy, its integral image and noise."""

    def __init__(self, g: np.ndarray, smooth_px: float | None = None):
        h, w = g.shape
        self.g = g
        self.shape = (h, w)
        win = max(15, (min(h, w) // 6) | 1)
        self.mean = cv2.blur(g, (win, win), borderType=cv2.BORDER_REFLECT)
        self.sigma = _noise_sigma(g)
        # pre-smoothing against noise: 0.8 px, up to 2 px for very noisy images
        self.smooth_px = (
            float(np.clip(0.8 + 50.0 * (self.sigma - 0.01), 0.8, 2.0)) if smooth_px is None else float(smooth_px)
        )
        self.smooth = cv2.GaussianBlur(g, (0, 0), self.smooth_px)
        self.integral = cv2.integral(g, sdepth=cv2.CV_64F)
        self.win = win
        self._mean_small = None

    @property
    def mean_small(self) -> np.ndarray:
        """Local mean over a window 3x smaller (tracks the board near its edges), lazily."""
        if self._mean_small is None:
            win = max(9, (self.win // 3) | 1)
            self._mean_small = cv2.blur(self.g, (win, win), borderType=cv2.BORDER_REFLECT)
        return self._mean_small


class _Candidates:
    """Dot-like regions accumulated over threshold levels for one polarity (working scale)."""

    def __init__(self, prep: _Prep, polarity: str, area_range: tuple[float, float]):
        self.polarity = polarity
        self.prep = prep
        self.shape = prep.shape
        self.sigma = prep.sigma
        self.f = self._ratio(prep.mean)
        self._f_small = None
        self.area_range = area_range
        self.xy = np.zeros((0, 2))
        self.area = np.zeros(0)
        self.z = np.zeros(0)
        self.inner = np.zeros(0)  # mean level inside the bbox
        self.outer = np.zeros(0)  # mean level of the ring around it
        self.levels: list[float] = []
        self.n_border = 0
        self.lattice_xy = None  # the best partial lattice's dots (xy (K, 2), area (K,))
        self.lattice_area = None

    def __len__(self) -> int:
        return len(self.xy)

    def _ratio(self, mean: np.ndarray) -> np.ndarray:
        eps = np.float32(1e-3)
        if self.polarity == "light":
            return self.prep.smooth / (mean + eps)
        return (np.float32(1.0) - self.prep.smooth) / (np.float32(1.0 + 1e-3) - mean)

    @property
    def f_small(self) -> np.ndarray:
        if self._f_small is None:
            self._f_small = self._ratio(self.prep.mean_small)
        return self._f_small

    def use_opening(self, size_px: int) -> None:
        """Normalise by the board level under the dots instead of the local mean: the grey
        opening (light dots; closing for dark) of the smoothed image with a square larger than
        the dots removes them and keeps the board and the floor, edges included."""
        k = max(3, int(size_px) | 1)
        se = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
        op = cv2.MORPH_OPEN if self.polarity == "light" else cv2.MORPH_CLOSE
        self.f = self._ratio(cv2.morphologyEx(self.prep.smooth, op, se))

    def _box(self, x0, y0, x1, y1):
        """Sum of the polarity-oriented image (g, or 1 - g) over boxes [x0, x1) x [y0, y1)."""
        S = self.prep.integral
        s = S[y1, x1] - S[y0, x1] - S[y1, x0] + S[y0, x0]
        return s if self.polarity == "light" else (x1 - x0) * (y1 - y0) - s

    def add_level(self, level, binary: np.ndarray | None = None) -> None:
        """Threshold at ``level`` (or use ``binary``) and merge its regions into the candidates.

        ``level`` is a float (the large-window ratio image) or ("small", float) (the ratio to
        the 3x smaller window's mean)."""
        if isinstance(level, tuple):
            f = self.f_small
            level = level[1]
            self.levels.append(-float(level))  # negative: small-window levels (diagnostics)
        else:
            f = self.f
            self.levels.append(float(level))
        h, w = self.shape
        b = (f > level).astype(np.uint8) if binary is None else binary
        n, lab, st, cen = cv2.connectedComponentsWithStats(b, connectivity=8, ltype=cv2.CV_32S)
        if n <= 1:
            return
        x0, y0, bw, bh, a = (st[1:, i].astype(np.int64) for i in range(5))
        amin, amax = self.area_range
        ok = (a >= amin) & (a <= amax) & (a >= 0.3 * bw * bh) & (np.maximum(bw, bh) <= 6 * np.minimum(bw, bh))
        border = (x0 <= 0) | (y0 <= 0) | (x0 + bw >= w) | (y0 + bh >= h)
        self.n_border = max(self.n_border, int(np.count_nonzero(ok & border)))
        ok &= ~border
        idx = np.nonzero(ok)[0]
        if len(idx) == 0:
            return
        # contrast of the bbox against a ring 0.3 of its size around it (integral image)
        X0, Y0, X1, Y1 = x0[idx], y0[idx], x0[idx] + bw[idx], y0[idx] + bh[idx]
        pad = np.maximum(2, (0.3 * np.maximum(bw[idx], bh[idx])).astype(np.int64))
        PX0, PY0 = np.clip(X0 - pad, 0, w), np.clip(Y0 - pad, 0, h)
        PX1, PY1 = np.clip(X1 + pad, 0, w), np.clip(Y1 + pad, 0, h)
        s_in = self._box(X0, Y0, X1, Y1)
        a_in = (X1 - X0) * (Y1 - Y0)
        s_out = self._box(PX0, PY0, PX1, PY1) - s_in
        a_out = np.maximum((PX1 - PX0) * (PY1 - PY0) - a_in, 1)
        c_in, c_out = s_in / a_in, s_out / a_out
        z = (c_in - c_out) * np.sqrt(a[idx]) / self.sigma
        keep = z >= _MIN_SIGNIFICANCE
        idx, z, c_in, c_out = idx[keep], z[keep], c_in[keep], c_out[keep]
        if len(idx) == 0:
            return
        labels = idx + 1
        if len(self.xy):
            cx = np.clip(np.rint(self.xy[:, 0]).astype(np.int64), 0, w - 1)
            cy = np.clip(np.rint(self.xy[:, 1]).astype(np.int64), 0, h - 1)
            owner = lab[cy, cx]  # label containing each old candidate
            count = np.bincount(owner, minlength=n)[labels]
            # one old candidate inside: the same dot grown at a lower level -> replace it,
            # unless the region leaked into the background (its contrast dropped)
            one = np.nonzero(count == 1)[0]
            if len(one):
                pos_of_label = np.full(n, -1, np.int64)
                inside = np.nonzero(np.isin(owner, labels[one]))[0]
                pos_of_label[owner[inside]] = inside
                old = pos_of_label[labels[one]]
                keep_c = (c_in[one] - c_out[one]) >= 0.7 * (self.inner[old] - self.outer[old])
                one, old = one[keep_c], old[keep_c]
                self._set(old, cen[labels[one]], a[idx[one]], z[one], c_in[one], c_out[one])
            # several: a merge of neighbours, unless convex (fragments of one dot)
            drop, add = [], []
            for m in np.nonzero(count >= 2)[0]:
                lb = labels[m]
                sx, sy, sw, sh, sa = st[lb]
                roi = (lab[sy : sy + sh, sx : sx + sw] == lb).astype(np.uint8)
                cs, _ = cv2.findContours(roi, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
                if not cs:
                    continue
                hull_area = cv2.contourArea(cv2.convexHull(max(cs, key=len)))
                if sa >= 0.85 * hull_area:
                    drop.extend(np.nonzero(owner == lb)[0].tolist())
                    add.append(m)
            if drop:
                keep_old = np.ones(len(self.xy), bool)
                keep_old[drop] = False
                self._subset(keep_old)
            new = np.concatenate([np.nonzero(count == 0)[0], np.array(add, np.int64)])
        else:
            new = np.arange(len(labels))
        if len(new):
            self.xy = np.vstack([self.xy, cen[labels[new]]])
            self.area = np.concatenate([self.area, a[idx[new]].astype(float)])
            self.z = np.concatenate([self.z, z[new]])
            self.inner = np.concatenate([self.inner, c_in[new]])
            self.outer = np.concatenate([self.outer, c_out[new]])

    def _set(self, i, xy, a, z, cin, cout):
        self.xy[i] = xy
        self.area[i] = a
        self.z[i] = np.maximum(self.z[i], z)
        self.inner[i] = cin
        self.outer[i] = cout

    def _subset(self, keep):
        self.xy, self.area, self.z = self.xy[keep], self.area[keep], self.z[keep]
        self.inner, self.outer = self.inner[keep], self.outer[keep]


# ============================================================================================
# Lattice search (production)
# ============================================================================================


def _primitive_dirs(n: int = 3) -> np.ndarray:
    out = []
    for a in range(0, n + 1):
        for b in range(-n, n + 1):
            if (a == 0 and b <= 0) or np.gcd(a, b) != 1:
                continue
            out.append((a, b))
    return np.array(out)


_DIRS = _primitive_dirs()


@dataclass
class _Lattice:
    idx: np.ndarray  # (M,) candidate indices
    rc: np.ndarray  # (M, 2) canonical integer (r, c), min 0
    shape: tuple  # (h, w) of the bounding box in (r, c)
    ratio: float  # median dot area / cell area


class _LatticeSearch:
    """Seeds and homography growth over one set of candidates (working-scale px)."""

    def __init__(self, cands: _Candidates, ratio_range: tuple[float, float], image_shape):
        self.P = cands.xy
        self.A = cands.area
        self.Z = cands.z
        self.n = len(self.P)
        self.ratio_range = ratio_range
        self.h, self.w = image_shape
        self.tree = cKDTree(self.P) if self.n else None

    def seeds(self, check_cells: bool = True) -> np.ndarray:
        """Parallelogram seeds (S, 4) of candidate indices (i, j1, j2, q), best first.

        With ``check_cells=False`` the test for a dot inside the cell (:meth:`true_cells`)
        is left to the caller, who applies it to the seeds it actually uses."""
        n = self.n
        if n < 4:
            return np.zeros((0, 4), np.int64)
        k = min(n, 9)
        dist, nb = self.tree.query(self.P, k=k)
        nb, dist = nb[:, 1:], dist[:, 1:]
        P, A = self.P, self.A
        side = np.sqrt(A)
        ratio_nb = A[nb] / A[:, None]
        good_nb = (ratio_nb < 2.5) & (ratio_nb > 0.4) & (dist > 1.0 * np.sqrt(np.minimum(A[nb], A[:, None])))
        pairs = np.array(list(combinations(range(k - 1), 2)))
        if len(pairs) == 0:
            return np.zeros((0, 4), np.int64)
        J1, J2 = nb[:, pairs[:, 0]], nb[:, pairs[:, 1]]
        ok = good_nb[:, pairs[:, 0]] & good_nb[:, pairs[:, 1]]
        va = P[J1] - P[:, None, :]
        vb = P[J2] - P[:, None, :]
        la, lb = _norm(va, axis=2), _norm(vb, axis=2)
        cross = va[..., 0] * vb[..., 1] - va[..., 1] * vb[..., 0]
        ok &= np.abs(cross) >= 0.3 * la * lb
        ok &= np.maximum(la, lb) <= 4.0 * np.minimum(la, lb)
        ok &= np.maximum(la, lb) <= 10.0 * side[:, None]
        ii, pp = np.nonzero(ok)
        if len(ii) == 0:
            return np.zeros((0, 4), np.int64)
        j1, j2 = J1[ii, pp], J2[ii, pp]
        q_pred = P[j1] + P[j2] - P[ii]
        dq, q = self.tree.query(q_pred)
        lmin = np.minimum(la[ii, pp], lb[ii, pp])
        closure = dq / lmin
        areas = np.stack([A[ii], A[j1], A[j2], A[q]], axis=1)
        spread = areas.max(axis=1) / areas.min(axis=1)
        ratio = areas.mean(axis=1) / np.abs(cross[ii, pp])
        ok2 = (
            (closure <= 0.2)
            & (q != ii)
            & (q != j1)
            & (q != j2)
            & (spread <= 3.0)
            & (ratio >= self.ratio_range[0])
            & (ratio <= self.ratio_range[1])
        )
        sel = np.nonzero(ok2)[0]
        if len(sel) == 0:
            return np.zeros((0, 4), np.int64)
        # prefer well-closed cells of similar, high-contrast regions (the real dots over floor blobs)
        zmin = np.minimum(np.minimum(self.Z[ii[sel]], self.Z[j1[sel]]), np.minimum(self.Z[j2[sel]], self.Z[q[sel]]))
        score = closure[sel] + 0.1 * np.log(spread[sel]) - 0.1 * np.log(np.maximum(zmin, 1.0))
        order = sel[np.argsort(score)]
        out = np.column_stack([ii[order], j1[order], j2[order], q[order]])
        return out[self.true_cells(out)] if check_cells else out

    def true_cells(self, seeds: np.ndarray) -> np.ndarray:
        """(S,) bool: the seed's cell holds no other dot. A candidate of similar area at its
        centre or at an edge's midpoint means the seed spans two cells (a sublattice of index
        2, e.g. a diagonal basis)."""
        if len(seeds) == 0:
            return np.zeros(0, bool)
        P, A = self.P, self.A
        pi, p1, p2, pq = P[seeds[:, 0]], P[seeds[:, 1]], P[seeds[:, 2]], P[seeds[:, 3]]
        lmin = np.minimum(_norm(p1 - pi, axis=1), _norm(p2 - pi, axis=1))
        probes = np.stack([(pi + pq) / 2, (pi + p1) / 2, (pi + p2) / 2, (p1 + pq) / 2, (p2 + pq) / 2], axis=1)
        dpr, ipr = self.tree.query(probes.reshape(-1, 2))
        dpr, ipr = dpr.reshape(-1, 5), ipr.reshape(-1, 5)
        amean = A[seeds].mean(axis=1)
        similar = (A[ipr] > 0.4 * amean[:, None]) & (A[ipr] < 2.5 * amean[:, None])
        return ~((dpr < 0.15 * lmin[:, None]) & similar).any(axis=1)

    def grow(self, seed, used: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
        """Grow a lattice from a seed (i, j1, j2, q) at lattice (0,0), (1,0), (0,1), (1,1).

        Each round predicts every free 8-neighbour of the lattice with a homography fitted to
        the accepted dots near it (Gaussian weights, sigma 1.5 lattice units, cut at 3.5) and
        accepts the unused candidate nearest in lattice units (through the local Jacobian)
        within ``_GROW_TOLERANCE`` of a cell along both axes whose area matches the local cell
        area times the lattice's dot/cell ratio. A position
        that failed is retried only once more of its neighbours are known.

        Returns:
            (candidate indices (M,), integer lattice coords (M, 2)) in the seed's basis.
        """
        P, A = self.P, self.A
        # dense bookkeeping on a window of the lattice around the seed (SP x SP positions, one
        # cell of padding on each side), stored with row stride ``stride`` >= 2 SP - 1 so that
        # the flat index of a position is its key and key differences are unique (the weight
        # table); ``dead``: the support a free position had when it last failed (occupied
        # positions, the padding and the columns beyond SP: never a front)
        half = int(np.sqrt(max_points)) + 6
        SP = 2 * half + 3
        wtab, stride, coords = _grow_tables(SP)
        occ = np.zeros((SP, stride), np.uint8)
        dead = np.full((SP, stride), _NEVER, np.int16)
        dead[1:-1, 1 : SP - 1] = 0
        occ_f, dead_f = occ.reshape(-1), dead.reshape(-1)
        cap = max_points + SP * SP
        latf = np.empty((cap, 2))  # accepted lattice positions (x, y) ...
        img = np.empty((cap, 2))  # ... their candidates' px ...
        idx = np.empty(cap, np.int64)  # ... and indices
        lkey = np.empty(cap, np.int64)  # ... and keys
        m = 4
        seed_keys = (np.array([0, 1, 0, 1]) + half + 1) * stride + np.array([0, 0, 1, 1]) + half + 1
        latf[:4] = coords[seed_keys]
        idx[:4] = seed
        img[:4] = P[idx[:4]]
        occ_f[seed_keys] = 1
        dead_f[seed_keys] = _NEVER
        lkey[:4] = seed_keys
        free = ~used  # neither in an earlier lattice nor taken
        free[idx[:4]] = False
        ratio_sum, ratio_n = 0.0, 0
        rho = None
        kq = min(3, self.n)
        lim_x, lim_y = self.w - 0.5, self.h - 0.5
        n_free = int(np.count_nonzero(free))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # NaN / inf handled below
            for _ in range(4 * max_points):
                if n_free == 0:
                    break  # every candidate is taken: no position can be accepted
                # support: occupied 8-neighbours of every free position (a 3 x 3 box sum)
                sup = cv2.boxFilter(occ, cv2.CV_16S, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT).reshape(
                    -1
                )
                fk = np.flatnonzero(sup > dead_f)
                nf = len(fk)
                if nf == 0:
                    break
                F = coords[fk]
                # Gaussian weights in lattice distance (sigma 1.5, cut at 3.5), from the table
                W = wtab[fk[:, None] - lkey[None, :m]]
                H = _fit_homographies(latf[:m], img[:m], W)
                # the front position and one step along each lattice axis: H (x, y, 1) and its
                # columns added
                q = np.einsum("fij,fj->fi", H[:, :, :2], F)
                q += H[:, :, 2]
                q3 = np.empty((nf, 3, 3))
                q3[:, 0] = q
                q3[:, 1] = q + H[:, :, 0]
                q3[:, 2] = q + H[:, :, 1]
                pr = q3[:, :, :2] / q3[:, :, 2:3]
                pr = np.where(np.isfinite(pr), pr, 1e12)
                pred = pr[:, 0]
                e12 = pr[:, 1:] - pred[:, None, :]  # (nf, 2 axes, 2)
                e1, e2 = e12[:, 0], e12[:, 1]
                det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
                cell = np.abs(det)
                inside = (
                    (np.abs(pr).max(axis=(1, 2)) < 1e11)
                    & (pred[:, 0] > -0.5)
                    & (pred[:, 1] > -0.5)
                    & (pred[:, 0] < lim_x)
                    & (pred[:, 1] < lim_y)
                )
                # nearest candidates (3) measured in lattice units through the local Jacobian
                # [e1 e2]: the tolerance is a fraction of a cell along each lattice axis (positions
                # outside the image are queried too, then ruled out)
                _, nn = self.tree.query(pred, k=kq)
                nn = nn.reshape(nf, kq)
                inv_det = np.where(cell > 1e-12, 1.0 / np.where(cell > 1e-12, det, 1.0), np.nan)[:, None]
                r = P[nn] - pred[:, None, :]  # (nf, k, 2)
                # J^-1 r, by components
                l0 = (e2[:, 1:2] * r[..., 0] - e2[:, 0:1] * r[..., 1]) * inv_det
                l1 = (e1[:, 0:1] * r[..., 1] - e1[:, 1:2] * r[..., 0]) * inv_det
                cheb = np.maximum(np.abs(l0), np.abs(l1))
                cheb[~(cheb < np.inf)] = np.inf  # NaN: never accepted
                best = np.argmin(cheb, axis=1)
                ar = np.arange(nf)
                dq = np.where(inside, cheb[ar, best], np.inf)
                ci = nn[ar, best]
                if rho is None:
                    ok_cell = cell[inside] if inside.any() else np.ones(1)
                    rho = float(_median(A[idx[:m]]) / max(_median(ok_cell), 1e-9))
                arel = A[ci] / (rho * cell)
                ok = (dq <= _GROW_TOLERANCE) & (arel > 0.45) & (arel < 2.2) & free[ci]
                acc = np.flatnonzero(ok)
                if len(acc) > 1:
                    # one candidate claimed by two positions: keep the closer (in lattice units)
                    acc = acc[np.argsort(dq[acc], kind="stable")]
                    srt = np.argsort(ci[acc], kind="stable")
                    cs = ci[acc][srt]
                    dup = cs[1:] == cs[:-1]
                    if dup.any():
                        first = np.ones(len(acc), bool)
                        first[1:] = ~dup
                        acc = acc[np.sort(srt[first])]
                dead_f[fk] = sup[fk]  # failed now: retried on more support
                k = len(acc)
                if k == 0:
                    break
                ka = fk[acc]
                occ_f[ka] = 1
                dead_f[ka] = _NEVER
                Fa = F[acc]
                latf[m : m + k] = Fa
                ca = ci[acc]
                idx[m : m + k] = ca
                img[m : m + k] = P[ca]
                lkey[m : m + k] = ka
                m += k
                free[ca] = False
                n_free -= k
                ratio_sum += float((A[ca] / cell[acc]).sum())
                ratio_n += k
                rho = 0.5 * (rho + ratio_sum / ratio_n) if ratio_n < 8 else ratio_sum / ratio_n
                if m >= max_points or np.abs(Fa).max() >= half - 1:
                    break
        return idx[:m].copy(), latf[:m].astype(np.int64)


_NEVER = np.int16(32767)  # a "support when last failed" no position reaches (occupied, padding)


@functools.lru_cache(maxsize=64)
def _grow_tables(SP: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Tables of :meth:`_LatticeSearch.grow` for a window of SP x SP positions stored with row
    stride ``2 SP + 1`` (key = a * stride + b for window position (a, b)): the Gaussian lattice
    weights (sigma 1.5, cut at 3.5 lattice units) by key difference, table[key_front -
    key_lattice] (a negative difference indexes from the end), and the lattice coordinates
    (x, y) = (a, b) - (SP // 2) of every key (the window is centred on the seed's origin)."""
    stride = 2 * SP + 1
    da, db = np.meshgrid(np.arange(-SP, SP + 1), np.arange(-SP, SP + 1), indexing="ij")
    d2 = da.astype(float) ** 2 + db.astype(float) ** 2
    w = np.exp(-d2 * (1.0 / (2 * 1.5**2))) * (d2 <= 3.5**2)
    table = np.zeros(2 * (SP * stride + SP) + 1)
    table[(da * stride + db).ravel()] = w.ravel()  # negative differences: from the end
    table.setflags(write=False)
    a, b = np.divmod(np.arange(SP * stride), stride)
    coords = np.column_stack([a, b]).astype(float) - float(SP // 2)
    coords.setflags(write=False)
    return table, stride, coords


def _canonical_rc(lat: np.ndarray) -> np.ndarray:
    """Re-index integer lattice coords (M, 2) in the primitive basis crossing the fewest lines.

    For a complete R x C grid, lines parallel to a true grid axis number R (or C), lines along
    any other primitive direction number more; so the two directions with the fewest lines
    (and determinant +-1 between them) are the grid axes, whatever basis the seed had.
    Returns (M, 2) integer (r, c) with minimum 0.
    """
    # lines along direction d: the distinct values of d0 y - d1 x (sorted columns, one per d)
    vals = np.sort(lat[:, 1:2] * _DIRS[None, :, 0] - lat[:, 0:1] * _DIRS[None, :, 1], axis=0)
    counts = 1 + np.count_nonzero(np.diff(vals, axis=0), axis=0)
    order = np.argsort(counts, kind="stable")
    v1 = _DIRS[order[0]]
    v2 = None
    for j in order[1:]:
        d = _DIRS[j]
        if abs(v1[0] * d[1] - v1[1] * d[0]) == 1:
            v2 = d
            break
    if v2 is None:  # cannot happen for primitive directions; keep the input basis
        v1, v2 = np.array([1, 0]), np.array([0, 1])
    B = np.array([[v1[0], v2[0]], [v1[1], v2[1]]], dtype=float)  # columns v1, v2
    k = np.rint(lat @ np.linalg.inv(B).T).astype(np.int64)  # lat = B @ k
    # k[:, 0] steps along v1 (columns of the grid), k[:, 1] along v2 (rows)
    rc = np.column_stack([k[:, 1], k[:, 0]])
    return rc - rc.min(axis=0)


# ============================================================================================
# Refinement, verification, ordering
# ============================================================================================
@functools.lru_cache(maxsize=256)
def _grid_lattice(R: int, C: int) -> np.ndarray:
    """(R*C, 2) float lattice coords (x = c, y = r) of an R x C grid, row-major (read-only)."""
    rr, cc = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")
    lat = np.column_stack([cc.ravel(), rr.ravel()]).astype(float)
    lat.setflags(write=False)
    return lat


@functools.lru_cache(maxsize=256)
def _block_weights(R: int, C: int, half: int, exclude_self: bool) -> np.ndarray:
    """(R*C, R*C) 0/1 weights: for each dot, the dots of its (2 half + 1)^2 block clamped inside
    the grid (shifted, not cut, at the borders so that it keeps its size)."""
    rr, cc = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")
    rr, cc = rr.ravel(), cc.ravel()
    size_r, size_c = min(2 * half + 1, R), min(2 * half + 1, C)
    r0 = np.clip(rr - half, 0, R - size_r)
    c0 = np.clip(cc - half, 0, C - size_c)
    Wr = (rr[None, :] >= r0[:, None]) & (rr[None, :] < r0[:, None] + size_r)
    Wc = (cc[None, :] >= c0[:, None]) & (cc[None, :] < c0[:, None] + size_c)
    W = (Wr & Wc).astype(float)
    if exclude_self:
        np.fill_diagonal(W, 0.0)
    W.setflags(write=False)
    return W


def _local_homographies(G: np.ndarray, half: int = 1, exclude_self: bool = False) -> np.ndarray:
    """Per-dot homographies (R*C, 3, 3), lattice (c, r) -> px, from each dot's block of dots."""
    R, C = G.shape[:2]
    lat = _grid_lattice(R, C)
    Wu, inv = _unique_block_weights(R, C, half, exclude_self)
    return _fit_homographies(lat, G.reshape(-1, 2), Wu)[inv]


@functools.lru_cache(maxsize=256)
def _unique_block_weights(R: int, C: int, half: int, exclude_self: bool) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of :func:`_block_weights` (dots near a border share their block) and,
    per dot, the index of its row: one fit per distinct block."""
    W = _block_weights(R, C, half, exclude_self)
    if exclude_self:
        first, inv = np.arange(R * C), np.arange(R * C)  # every row differs
    else:
        # a dot's block is set by its (clamped) top-left corner
        rr, cc = np.divmod(np.arange(R * C), C)
        r0 = np.clip(rr - half, 0, max(R - (2 * half + 1), 0))
        c0 = np.clip(cc - half, 0, max(C - (2 * half + 1), 0))
        _, first, inv = np.unique(r0 * C + c0, return_index=True, return_inverse=True)
    Wu = W[first]
    Wu.setflags(write=False)
    inv = np.asarray(inv).reshape(-1)
    inv.setflags(write=False)
    return Wu, inv


def _profile_edges(profiles) -> list:
    """Edges of 1-D dot profiles, for several sets of profiles in one pass.

    Each set is (p (D, n), t (n,)): profiles sampled at offsets t (increasing, around 0). The
    level is 0 on the board and the plateau P is the median of p within 0.1 of the centre;
    the 50 % crossings nearest the centre on both sides give the edges (linear interpolation).
    Returns, per set, (centre (D,), half-width (D,), edge width (D,): the mean 25 %-75 %
    distance, 1.349 sigma for a Gaussian blur), NaN where not found.
    """
    levels = np.array([0.25, 0.5, 0.75])
    qs, ts, Ps = [], [], []
    for p, t in profiles:
        i0 = int(np.argmin(np.abs(t)))
        core = np.abs(t - t[i0]) <= 0.1
        P = _median(p[:, core], axis=1)
        qs += [p[:, i0:], p[:, i0::-1]]  # centre outwards, both sides
        ts += [t[i0:], t[i0::-1]]
        Ps += [P, P]
    nb, D, M = len(qs), qs[0].shape[0], max(len(t) for t in ts)
    Q = np.full((nb, D, M), np.inf)  # padding: never below a level
    T = np.zeros((nb, M))
    for j, (q, t) in enumerate(zip(qs, ts)):
        Q[j, :, : len(t)] = q
        T[j, : len(t)] = t
    P = np.stack(Ps)  # (nb, D)
    lv = levels[None, None, :] * P[:, :, None]  # (nb, D, 3)
    below = Q[:, :, None, :] < lv[..., None]  # (nb, D, 3, M)
    has = below.any(axis=3) & ~below[..., 0]
    k = np.where(has, np.argmax(below, axis=3), 1)  # (nb, D, 3)
    q1 = np.take_along_axis(Q, k - 1, axis=2)
    q2 = np.take_along_axis(Q, k, axis=2)
    blk = np.arange(nb)[:, None, None]
    t1, t2 = T[blk, k - 1], T[blk, k]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = t1 + (q1 - lv) / (q1 - q2) * (t2 - t1)
    x = np.where(has & (P[:, :, None] > 0) & (q1 > q2), x, np.nan)
    out = []
    for j in range(0, nb, 2):
        r, l = x[j], x[j + 1]
        width = 0.5 * ((r[:, 0] - r[:, 2]) + (l[:, 2] - l[:, 0]))
        out.append((0.5 * (r[:, 1] + l[:, 1]), 0.5 * (r[:, 1] - l[:, 1]), width))
    return out


def _ring_plane(
    I: np.ndarray, ox: np.ndarray, oy: np.ndarray, polarity: str, sigma: float, rounds: int = 3
) -> np.ndarray:
    """Plane b = p0 + p1 ox + p2 oy per dot through the BOARD samples of a ring I (D, n).

    The ring is contaminated by the dot's own blurred light (on the dot's side of the board
    level: brighter for light dots), and beyond an edge dot or along a tile seam by the floor
    (either side). The fit starts from the median, then keeps, round after round, the samples
    within 2.5 robust sigmas on the dot's side and 3.5 on the other (sigma: the smaller of the
    median absolute deviation and the 16th percentile's distance, at least the image noise)
    and fits them by least squares.
    Returns (D, 3) coefficients.
    """
    I = np.ascontiguousarray(I, dtype=np.float32)
    D, n = I.shape
    light = polarity == "light"
    X = np.empty((3, n), np.float32)  # (3, n): 1, ox, oy
    X[0] = 1.0
    X[1] = ox
    X[2] = oy
    XX = (X[:, None, :] * X[None, :, :]).reshape(9, n)  # products for A
    # the order statistics come from an even subsample of the ring (>= 160 samples: the
    # scale estimate's own error is then < 8 %, far below what moves the 2.5 / 3.5 sigma
    # cuts); the least-squares fit uses every sample
    step = max(1, n // 160)
    m_s = len(range(0, n, step))
    k16, k50 = int(0.16 * (m_s - 1)), int(0.5 * (m_s - 1))
    coef = np.zeros((D, 3), np.float32)
    # order statistics by sorting rows: np.partition with several kth (and, in numpy 1.26, any
    # kth) is several times slower than a sort on rows of a few hundred samples
    coef[:, 0] = np.sort(I[:, ::step], axis=1)[:, k50]
    lo_s = np.float32(2.5)
    nhi_s = np.float32(-3.5)
    c_mad = np.float32(1.4826)
    sig = np.float32(sigma)
    AB = np.empty((D, 12))  # the normal equations (float64): A (9), b (3)
    for _ in range(rounds):
        r = coef @ X
        if light:
            np.subtract(I, r, out=r)  # I - b
        else:
            np.subtract(r, I, out=r)  # b - I: > 0 on the dot's side
        rs = r[:, ::step]
        part = np.sort(rs, axis=1)
        mad = np.sort(np.abs(rs - part[:, k50 : k50 + 1]), axis=1)[:, k50]
        sc = np.maximum(np.minimum(c_mad * mad, -part[:, k16]), sig)[:, None]
        w = r <= lo_s * sc
        w &= r >= nhi_s * sc
        w = w.astype(np.float32)
        AB[:, :9] = w @ XX.T
        AB[:, 9:] = (w * I) @ X.T
        A = AB[:, :9].reshape(D, 3, 3) + _EYE3_EPS9
        coef = _solve(A, AB[:, 9:, None])[..., 0].astype(np.float32)
    coef = coef.astype(np.float64)
    return coef


@functools.lru_cache(maxsize=64)
def _ones32(n: int) -> np.ndarray:
    """A read-only float32 vector of n ones (sums along an axis as a BLAS matrix product)."""
    v = np.ones(n, np.float32)
    v.setflags(write=False)
    return v


def _true_run(mask: np.ndarray) -> slice:
    """The slice of a boolean mask (1-D) whose True values form one run (offsets |t| <= a on a
    symmetric sample grid): a view instead of a copy."""
    i = np.flatnonzero(mask)
    return slice(int(i[0]), int(i[-1]) + 1) if len(i) else slice(0, 0)


def _refine(
    gray: np.ndarray,
    G: np.ndarray,
    polarity: str,
    iterations: int = _REFINE_ITERATIONS,
    sigma: float | None = None,
    half_extent=None,
    samples_per_px: float = 1.0,
    final_edges: bool = False,
    edge_switch_px: float = 0.1,
):
    """Sub-pixel dot centres by intensity centroids in each dot's RECTIFIED frame (step 4).

    For each dot, a homography H maps its lattice frame (x = c, y = r) to px; it is fitted to the
    dot's 3 x 3 block of dots (current centres). The image is resampled (bilinear,
    ``cv2.remap``) on a regular grid of the lattice frame around the dot's current centre x_c,
    so the samples are uniform over the floor and the centroid needs no Jacobian:

        x_new = x_c + sum_k m_k o_k / sum_k m_k,   m = (I - b) / b (light) or (b - I) / b (dark),

    over the samples of offset o_k inside the window (half-extent ``h`` per axis), with b a
    robust plane in o through the ring of samples around the window (:func:`_ring_plane`). The new centre is H(x_new): the
    projection of the square's world centre, free of the perspective bias of image centroids.
    H is refitted from the new centres on every iteration (the error shrinks ~6x per
    iteration). The window starts at ``_REFINE_WINDOW`` lattice units and then follows the
    dots' measured extent (sqrt(3 var) + ``_REFINE_MARGIN`` per axis, the median over dots), so
    neighbouring dots never enter it.

    Args:
        gray: float32 (H, W) image in [0, 1] at the resolution of ``G``.
        G: (R, C, 2) initial centres, px.
        polarity: "light" or "dark".
        iterations: centroid / homography iterations.
        final_edges: on the last iteration, compare with the edge estimate (midpoints of the
            50 % crossings of the marginal profiles) and take it where the two disagree by more
            than ``edge_switch_px``: shadows and lighting steps bend centroids, not edges.
        sigma: noise std of ``gray`` (estimated when None).
        half_extent: (hx, hy) window half-extents in lattice units, or None for
            ``_REFINE_WINDOW``.
        samples_per_px: sampling density along each axis at the largest dot.

    Returns:
        (G_refined (R, C, 2), snr (R*C,) contrast-to-noise of each dot, ok (R*C,) bool: the
        centroid was computed on every iteration, (hx, hy) measured half-extents).
    """
    R, C = G.shape[:2]
    h, w = gray.shape
    D = R * C
    lat_c = _grid_lattice(R, C)
    G = G.reshape(D, 2).astype(float).copy()
    if sigma is None:
        sigma = _noise_sigma(gray)
    snr = np.zeros(D)
    ok = np.ones(D, bool)
    src = np.ascontiguousarray(gray, dtype=np.float32)
    hxy = np.array([_REFINE_WINDOW, _REFINE_WINDOW] if half_extent is None else half_extent, float)
    ring_w = _REFINE_RING[1] - _REFINE_RING[0]
    measured = hxy.copy()
    step = np.zeros(D)
    edge_used = np.zeros(D, bool)
    check_blur = True
    for it in range(iterations):
        H = _local_homographies(G.reshape(R, C, 2))
        det = np.linalg.det(H)
        if not np.all(np.isfinite(det)) or np.any(np.abs(det) < 1e-300):
            ok[:] = False
            break
        Gh = np.ones((D, 3, 1))
        Gh[:, :2, 0] = G
        q = _solve(H, Gh)[:, :, 0]  # H^-1 (G, 1): centres in each dot's
        xc = q[:, :2] / q[:, 2:3]  # lattice frame
        outer = np.minimum(hxy + ring_w, _REFINE_RING[1])
        # samples per axis from the largest lattice-unit length in px
        probe = _apply(H, np.stack([xc, xc + [1.0, 0.0], xc + [0.0, 1.0]], axis=1))
        ex = _norm(probe[:, 1] - probe[:, 0], axis=1)
        ey = _norm(probe[:, 2] - probe[:, 0], axis=1)
        if not (np.all(np.isfinite(ex)) and np.all(np.isfinite(ey))):
            ok[:] = False
            break
        nx = int(np.clip(np.ceil(2 * outer[0] * ex.max() * samples_per_px), 8, 400))
        ny = int(np.clip(np.ceil(2 * outer[1] * ey.max() * samples_per_px), 8, 400))
        if nx * ny * D > 12_000_000:
            ok[:] = False
            break
        tx = ((np.arange(nx) + 0.5) / nx * 2.0 - 1.0) * outer[0]
        ty = ((np.arange(ny) + 0.5) / ny * 2.0 - 1.0) * outer[1]
        OX, OY = np.broadcast_to(tx, (ny, nx)), np.broadcast_to(ty[:, None], (ny, nx))  # lattice offsets
        inner = (np.abs(ty) <= hxy[1])[:, None] & (np.abs(tx) <= hxy[0])[None, :]
        ring = ~inner
        # sample positions in px: H (x_c + (tx_i, ty_j)) for all dots; the numerators and the
        # denominator are affine in tx and ty, so they are outer sums (float32)
        Hc = H.astype(np.float64)
        base = Hc[:, :, 0] * xc[:, 0:1] + Hc[:, :, 1] * xc[:, 1:2] + Hc[:, :, 2]  # (D, 3)
        tx32, ty32 = tx.astype(np.float32), ty.astype(np.float32)
        b32, H32 = base.astype(np.float32), Hc.astype(np.float32)

        def comp(k, b32=b32, H32=H32, tx32=tx32, ty32=ty32):
            return (
                b32[:, k, None, None]
                + H32[:, k, 0, None, None] * tx32[None, None, :]
                + H32[:, k, 1, None, None] * ty32[None, :, None]
            )

        den = comp(2)
        mapx = comp(0) / den
        mapy = comp(1) / den
        # every sample inside the image: the window maps to a convex quadrilateral when the
        # denominator (affine in tx, ty) keeps its sign, so its four corner samples decide
        cx_, cy_, cd_ = mapx[:, :: ny - 1, :: nx - 1], mapy[:, :: ny - 1, :: nx - 1], den[:, :: ny - 1, :: nx - 1]
        inside_d = np.all((cx_ >= -0.5) & (cx_ <= w - 0.5) & (cy_ >= -0.5) & (cy_ <= h - 0.5), axis=(1, 2)) & (
            np.all(cd_ > 0, axis=(1, 2)) | np.all(cd_ < 0, axis=(1, 2))
        )
        I = cv2.remap(
            src, mapx.reshape(D * ny, nx), mapy.reshape(D * ny, nx), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).reshape(D, ny * nx)
        coef = _ring_plane(I[:, ring.ravel()], OX[ring], OY[ring], polarity, sigma)
        # (I - b) / b: the dot's reflectance ratio, free of the light's gradient; b is floored
        # (a black board) without adding a pedestal where I = b. The window is the rectangle
        # of samples with |tx| <= hx, |ty| <= hy: a slice of the sample grid
        c32 = coef.astype(np.float32)
        b_all = (
            c32[:, 0, None, None]
            + c32[:, 1, None, None] * tx32[None, None, :]
            + c32[:, 2, None, None] * ty32[None, :, None]
        )  # (D, ny, nx)
        I3 = I.reshape(D, ny, nx)
        d_all = I3 - b_all if polarity == "light" else b_all - I3
        m_all = d_all / np.maximum(b_all, np.float32(max(3.0 * sigma, 0.02)))
        hxy_it = hxy.copy()
        xs = np.nonzero(np.abs(tx) <= hxy[0])[0]
        ys = np.nonzero(np.abs(ty) <= hxy[1])[0]
        xs, ys = slice(xs[0], xs[-1] + 1), slice(ys[0], ys[-1] + 1)
        m = m_all[:, ys, xs]
        ox, oy = tx32[xs], ty32[ys]
        # marginal sums as matrix products (BLAS: several times faster than numpy's reductions
        # over these strided windows; float32 sums of <= 400 terms, relative error ~1e-6)
        mx = (_ones32(m.shape[1]) @ m).astype(np.float64)  # (D, nx')
        my = (m @ _ones32(m.shape[2])).astype(np.float64)  # (D, ny')
        mass = mx.sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.column_stack([mx @ ox, my @ oy]) / mass[:, None]
            var = np.column_stack([mx @ (ox * ox), my @ (oy * oy)]) / mass[:, None]
        good = (mass > 0) & np.all(np.isfinite(off), axis=1) & inside_d
        off = np.where(np.isfinite(off), off, 0.0)
        # blurred dots: the window truncates their tails, so take the midpoints of the 50 %
        # crossings of the marginal profiles instead (unbiased under symmetric blur)
        last = it == iterations - 1
        off_edge = np.full_like(off, np.nan)
        if check_blur or (last and final_edges):
            rows_c = _true_run(np.abs(ty) <= 0.5 * hxy[1])
            cols_c = _true_run(np.abs(tx) <= 0.5 * hxy[0])
            pr_r, pr_c = m_all[:, rows_c, :], m_all[:, :, cols_c]
            profiles = (
                ((_ones32(pr_r.shape[1]) @ pr_r).astype(np.float64) / pr_r.shape[1], tx),
                ((pr_c @ _ones32(pr_c.shape[2])).astype(np.float64) / pr_c.shape[2], ty),
            )
            for axis, (c50, half50, width) in enumerate(_profile_edges(profiles)):
                off_edge[:, axis] = c50
                blurred = np.isfinite(c50) & (half50 + 2.5 * width / 1.349 > hxy[axis])
                off[blurred, axis] = c50[blurred]
                edge_used[blurred] = True
        check_blur = bool(edge_used.any())  # sharp dots: no need to look again
        if last and final_edges:
            # where the two estimators disagree (a shadow's edge or a lighting step across the
            # dot bends the centroid), trust the edges: they use only the levels near each edge
            fin = np.all(np.isfinite(off_edge), axis=1)
            if fin.any():
                pe = _apply(H[fin], xc[fin] + off_edge[fin])
                pc = _apply(H[fin], xc[fin] + off[fin])
                dis = _norm(pe - pc, axis=1)
                swap = np.nonzero(fin)[0][dis > edge_switch_px]
                off[swap] = off_edge[swap]
                edge_used[swap] = True
        newc = _apply(H, xc + off)
        good &= np.all(np.isfinite(newc), axis=1)
        # a centre may not move more than a quarter of a cell from the lattice's prediction
        good &= np.max(np.abs(xc + off - lat_c), axis=1) < 0.25
        step = np.where(good, _norm(np.where(good[:, None], newc, G) - G, axis=1), 0.0)
        G[good] = newc[good]
        ok &= good
        cx_s, cy_s = np.abs(tx) <= min(0.15, hxy_it[0]), np.abs(ty) <= min(0.15, hxy_it[1])
        if cx_s.any() and cy_s.any():
            snr = np.abs(d_all[:, _true_run(cy_s), _true_run(cx_s)].mean(axis=(1, 2))) / sigma
        # the dots' half-extents (uniform square: var = a^2 / 3), the median over good dots
        if good.sum() >= 2:
            v = var[good] - off[good] ** 2
            a = np.sqrt(np.clip(3.0 * _median(v, axis=0), 0.0, None))
            measured = a
            hxy = np.clip(a + _REFINE_MARGIN, 0.12, _REFINE_WINDOW)
    return G.reshape(R, C, 2), snr, ok, measured, step


def _downsample2(img: np.ndarray) -> np.ndarray:
    """Exact 2 x 2 box average (crops an odd last row/column): pixel centres map as
    u_half = (u + 0.5) / 2 - 0.5."""
    h, w = img.shape
    img = img[: h - h % 2, : w - w % 2]
    return cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)


def _refine_pyramid(
    gray: np.ndarray, G: np.ndarray, polarity: str, sigma: float | None = None, coarse_iterations: int | None = None
):
    """:func:`_refine` coarse to fine, until the centres settle.

    ``_REFINE_COARSE_ITERATIONS`` iterations on a coarse pyramid level (2x box averages) where
    the median dot is <= 16 px but the thinnest dot extent still >= 3 px, then one on the
    finest affordable level (largest cell <= 150 px and the batched samples within budget); two
    iterations when both are the same level. The refined centre is a fixed point of the
    estimator: while a dot still moved by more than ``_REFINE_SETTLE_PX`` on the last iteration
    (a start far inside the window: the error shrinks by a factor per iteration, so a large
    last step means a large remaining error), up to ``_REFINE_EXTRA_ITERATIONS`` more
    iterations run on the finest level. The last step is returned for verification
    (:func:`_finish` refuses a grid that has not settled).

    Returns:
        (G (R, C, 2) px, snr (R*C,), ok (R*C,) bool, measured half-extents (2,) lattice units,
        step (R*C,) px at full resolution: how far each dot moved on the last iteration).
    """
    R, C = G.shape[:2]
    e_c = _norm(np.diff(G, axis=1), axis=2)  # spacings along rows (c steps)
    e_r = _norm(np.diff(G, axis=0), axis=2)  # along columns (r steps)
    thin = 0.4 * min(e_c.min(), e_r.min())  # thinnest dot extent, px
    big = max(e_c.max(), e_r.max())  # largest spacing, px
    side = np.sqrt(0.24 * _median(e_c[:-1, :] * e_r[:, :-1])) if R > 1 and C > 1 else thin
    coarse = 0
    while side / 2**coarse > _REFINE_SIDE_PX[0] and thin / 2 ** (coarse + 1) >= 3.0 and coarse < 6:
        coarse += 1
    fine = 0
    while fine < coarse and (big / 2**fine > 150.0 or R * C * (big / 2**fine) ** 2 > _REFINE_PIXEL_BUDGET):
        fine += 1
    pyramid = [gray]
    for _ in range(coarse):
        if min(pyramid[-1].shape) < 32:
            break
        pyramid.append(_downsample2(pyramid[-1]))
    coarse = min(coarse, len(pyramid) - 1)
    fine = min(fine, coarse)
    n_coarse = _REFINE_COARSE_ITERATIONS if coarse_iterations is None else int(coarse_iterations)
    plan = [(coarse, n_coarse), (fine, 1)] if coarse > fine else [(fine, 2)]
    plan += [(fine, 1)] * _REFINE_EXTRA_ITERATIONS  # used only while the dots still move
    snr = np.zeros(R * C)
    ok = np.ones(R * C, bool)
    half = None
    measured = np.array([_REFINE_WINDOW, _REFINE_WINDOW])
    step = np.zeros(R * C)
    sigma0 = _noise_sigma(gray) if sigma is None else float(sigma)
    n_main = len(plan) - _REFINE_EXTRA_ITERATIONS
    for k, (level, iters) in enumerate(plan):
        if k >= n_main and not step.max() > _REFINE_SETTLE_PX:
            break
        f = 2.0**level
        Gs, snr, ok_l, measured, step_l = _refine(
            pyramid[level],
            (G + 0.5) / f - 0.5,
            polarity,
            iterations=iters,
            sigma=sigma0 / f,
            half_extent=half,
            final_edges=(k >= n_main - 1),
            edge_switch_px=0.1 / f,
        )
        half = np.clip(measured + _REFINE_MARGIN, 0.12, _REFINE_WINDOW)
        G = np.where(ok_l.reshape(R, C, 1), (Gs + 0.5) * f - 0.5, G)
        step = step_l * f
        ok &= ok_l
    return G, snr, ok, measured, step


def _loo_residuals(G: np.ndarray, return_pred: bool = False):
    """Leave-one-out residuals (R*C,) px and local spacing (R*C,) px of a grid (R, C, 2): each
    dot against the homography fitted to the other dots of its 5 x 5 block (and, with
    ``return_pred``, the predictions (R*C, 2))."""
    R, C = G.shape[:2]
    half = 2
    W = _block_weights(R, C, half, exclude_self=True)
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    if R * C - 1 < 4:
        out = (np.zeros(R * C), np.ones(R * C))
        return out + (pts.copy(),) if return_pred else out
    H = _fit_homographies(lat, pts, W)
    probe = np.stack([lat, lat + [1.0, 0.0], lat + [0.0, 1.0]], axis=1)
    pr = _apply(H, probe)
    res = _norm(pr[:, 0] - pts, axis=1)
    spacing = np.minimum(_norm(pr[:, 1] - pr[:, 0], axis=1), _norm(pr[:, 2] - pr[:, 0], axis=1))
    return (res, spacing, pr[:, 0]) if return_pred else (res, spacing)


def _replace_outliers(G: np.ndarray, max_frac: float = 0.1, rounds: int = 4) -> np.ndarray:
    """Coarse lattice dots that disagree with their neighbours (a noise blob accepted instead
    of a faint dot) are moved, worst first, to the leave-one-out prediction of their block, so
    that refinement starts inside the dot. Returns a new (R, C, 2) array."""
    G = G.copy()
    for _ in range(rounds):
        res, spacing, pred = _loo_residuals(G, return_pred=True)
        frac = res / np.maximum(spacing, 1e-9)
        k = int(np.argmax(frac))
        if not frac[k] > max_frac or not np.all(np.isfinite(pred[k])):
            break
        G.reshape(-1, 2)[k] = pred[k]
    return G


def _radial_homography_residuals(
    G: np.ndarray,
    centre_px: tuple[float, float],
    radius_px: float,
    weights: np.ndarray | None = None,
    return_pred: bool = False,
):
    """Residuals (R*C,) px of a grid against a homography plus Tsai's radial term.

    The model of the camera: undistorted u = c + (p - c)(1 + lam |p - c|^2 / radius^2) (Tsai's
    X_u = X_d (1 + kappa1 r_d^2) in normalised pixels, c = the image centre) is a homography of
    the lattice. lam is found by golden-section search on the (weighted) DLT residual (skipped
    when the plain homography already fits to 0.05 px); residuals are mapped back to
    distorted pixels. ``weights`` (R*C,) leave dots out of the fit (0) without losing their
    residuals. Returns (residuals (R*C,) px, lam) and, with ``return_pred``, the model's
    positions (R*C, 2) in distorted px.
    """
    R, C = G.shape[:2]
    lat = _grid_lattice(R, C)
    p = G.reshape(-1, 2).astype(float)
    c = np.asarray(centre_px, float)
    d = p - c
    r2 = (d**2).sum(axis=1) / radius_px**2
    wts = (np.ones(len(p)) if weights is None else np.asarray(weights, float))[None]

    def model(lam):
        s = 1.0 + lam * r2
        u = c + d * s[:, None]
        H = _fit_homographies(lat, u, wts)
        pred = _apply(np.repeat(H, len(p), axis=0), lat)
        return _norm(pred - u, axis=1) / np.maximum(np.abs(s), 1e-6), pred

    def cost(lam):
        r, _ = model(lam)
        return float(np.sum(wts[0] * r**2))

    base, base_pred = model(0.0)
    lam = 0.0
    if len(p) >= 6 and np.max(base * (wts[0] > 0)) >= 0.05:
        lo, hi = -0.6, 0.6
        gr = (np.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - gr * (hi - lo), lo + gr * (hi - lo)
        fa, fb = cost(a), cost(b)
        for _ in range(22):
            if fa < fb:
                hi, b, fb = b, a, fa
                a = hi - gr * (hi - lo)
                fa = cost(a)
            else:
                lo, a, fa = a, b, fb
                b = lo + gr * (hi - lo)
                fb = cost(b)
        lam = 0.5 * (lo + hi)
        if cost(lam) >= cost(0.0):
            lam = 0.0
    res, pred_u = model(lam) if lam else (base, base_pred)
    if not return_pred:
        return res, lam
    # undistorted prediction -> distorted px: r_u = r_d (1 + lam r_d^2) in radius units, the camera
    # kernel's inversion; past its fold (no image) the undistorted prediction is the restart point
    du = pred_u - c
    ru = _norm(du, axis=1) / radius_px
    rd = distort_radius_mm(ru, lam)
    rd = np.where(np.isfinite(rd), rd, ru)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(ru > 1e-12, rd / ru, 1.0)
    return res, lam, c + du * scale[:, None]


def _model_misfits(G: np.ndarray, centre_px, radius_px: float, limit_px: np.ndarray, max_bad: int):
    """The dots (bool (R*C,)) off the grid's camera model: worst first, each misfit is left out
    of the fit of :func:`_radial_homography_residuals` (one lost dot bends a fit over all of
    them past the limit of several good ones) until the others fit to ``limit_px`` (R*C,).
    Returns None when more than ``max_bad`` dots would have to be left out, else (misfits,
    the residuals (R*C,) px of the fit over all dots when none was left out, else None)."""
    n = G.shape[0] * G.shape[1]
    wts = np.ones(n)
    for _ in range(max_bad + 1):
        res, _ = _radial_homography_residuals(G, centre_px, radius_px, weights=None if wts.all() else wts)
        ratio = np.where(wts > 0, res / limit_px, 0.0)
        k = int(np.argmax(ratio))
        if not ratio[k] > 1.0:
            if (wts == 0).any():
                return (res > limit_px) & (wts == 0), None
            return np.zeros(n, bool), res
        if np.count_nonzero(wts == 0) >= max_bad:
            return None
        wts[k] = 0.0
    return None


def _spacing(G: np.ndarray) -> np.ndarray:
    """Local dot spacing (R*C,) px: the shorter of the distances to the next dot along rows and
    along columns (one-sided at the grid's edges)."""
    R, C = G.shape[:2]
    dc = np.sqrt(((G[:, 1:] - G[:, :-1]) ** 2).sum(axis=2))  # (R, C-1)
    dr = np.sqrt(((G[1:] - G[:-1]) ** 2).sum(axis=2))  # (R-1, C)
    out = np.full((R, C), np.inf)
    out[:, :-1] = dc
    out[:, 1:] = np.minimum(out[:, 1:], dc)
    out[:-1] = np.minimum(out[:-1], dr)
    out[1:] = np.minimum(out[1:], dr)
    return out.ravel()


def _cells_consistent(G: np.ndarray) -> bool:
    """All cells convex with one orientation (no fold or twist in the grid)."""
    a, b = G[:-1, :-1], G[:-1, 1:]
    c, d = G[1:, 1:], G[1:, :-1]
    quad = [a, b, c, d]
    signs = []
    for k in range(4):
        p, q, r = quad[k], quad[(k + 1) % 4], quad[(k + 2) % 4]
        e1, e2 = q - p, r - q
        signs.append(np.sign(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]))
    s = np.stack(signs)
    return bool(np.all(s == s.flat[0]) and s.flat[0] != 0)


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


# ============================================================================================
# find_grid
# ============================================================================================
def _derive_area_range(shape_hw, rows, cols, scale, options) -> tuple[float, float]:
    """(min, max) dot area at the working scale, px^2."""
    h, w = shape_hw
    if options.dot_size_range_px is not None:
        lo, hi = options.dot_size_range_px
        return max(4.0, (lo / scale) ** 2), max(9.0, (hi / scale) ** 2)
    amax = min(0.25 * h * w, 1.0 * h * w / (rows * cols))
    return _MIN_DOT_AREA_PX, max(amax, 4 * _MIN_DOT_AREA_PX)


def _expected_ratio_range(target: DominoTarget) -> tuple[float, float]:
    """Plausible (dot area / cell area) in the image: the world ratio x [0.45, 2.6] (threshold
    level, blur and perspective change the measured region areas)."""
    rho = target.dot_size_m**2 / (target.pitch_length_m * target.pitch_width_m)
    return 0.45 * rho, min(0.95, 2.6 * rho)


def _result(found, rows, cols, pts, quality, reason, t0, **diag) -> GridDetection:
    if callable(reason):
        reason = reason()  # a failure's reason worded lazily (:func:`_lattice_decision`)
    d = GridDiagnostics(time_s=time.perf_counter() - t0, **diag)
    if not found:
        pts = np.zeros((0, 2))
        quality = np.zeros(0)
    return GridDetection(
        found=found,
        rows=rows,
        cols=cols,
        points_px=np.asarray(pts, float),
        quality=np.asarray(quality, float),
        reason=reason,
        diagnostics=d,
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


def find_grid(image, rows: int, cols: int, *, options: GridFinderOptions = GridFinderOptions()) -> GridDetection:
    """Find the rows x cols dot grid in a photo.

    Args:
        image: (H, W) gray or (H, W, 3) BGR / (H, W, 4) BGRA array; uint8, uint16 or float
            (any range; NaN tolerated). Any size from 640 x 480 up to 24 MP and beyond.
        rows, cols: grid size in dots (>= 2 each; the paper's method needs >= 3).
        options: :class:`GridFinderOptions`.

    Returns:
        :class:`GridDetection`. A failure is an answer (``found=False`` with a ``reason``
        saying what to change), never an exception, whatever the image holds.

    Raises:
        InputError: rows/cols are not integers >= 2 (bad usage, not a bad photo).
    """
    t0 = time.perf_counter()
    rows, cols = _check_size(rows, cols)
    gray, why = _to_gray(image)
    if gray is None:
        return _result(False, rows, cols, None, None, why, t0, method=options.method)
    if options.method == "paper":
        return _paper_find(gray.full(), rows, cols, options, t0)
    return _production_find(gray, rows, cols, options, t0)


def _seed_score(c: _Candidates, ratio_range) -> int:
    return len(_LatticeSearch(c, ratio_range, c.shape).seeds()) if len(c) >= 4 else 0


def _production_find(gray: _Gray, rows: int, cols: int, options: GridFinderOptions, t0: float):
    """Coarse to fine over working scales: the first at most ``max_work_side_px`` wide (photos
    up to 1 MP start at half size: 4x fewer pixels, and box averaging halves the noise), then
    finer ones while the grid is not found (small dots may vanish when downscaled)."""
    H, W = gray.shape
    scale = max(1.0, max(H, W) / float(options.max_work_side_px))
    if options.dot_size_range_px is not None:
        scale = max(1.0, min(scale, options.dot_size_range_px[0] / 4.0))
    elif scale < 2.0 and min(H, W) >= 360:
        scale = 2.0
    attempts = [scale]
    while attempts[-1] > 1.0:
        attempts.append(max(1.0, attempts[-1] / 2.5 if attempts[-1] > 2.5 else 1.0))
    best_fail = None
    for i, s in enumerate(attempts):
        res = _production_at_scale(gray, rows, cols, options, t0, s, second_chance=(i == len(attempts) - 1))
        if res.found or (res.reason or "").startswith("several"):
            return res
        if best_fail is None or res.diagnostics.n_dots_found > best_fail.diagnostics.n_dots_found:
            best_fail = res
    return _result(
        False,
        rows,
        cols,
        None,
        None,
        best_fail.reason,
        t0,
        **{
            k: getattr(best_fail.diagnostics, k)
            for k in (
                "method",
                "polarity",
                "n_candidates",
                "thresholds",
                "work_scale",
                "dot_area_range_px",
                "n_dots_found",
                "residual_rms_px",
                "partial_points_px",
            )
        },
    )


def _production_at_scale(gray, rows, cols, options, t0, scale, second_chance: bool = True):
    H, W = gray.shape
    if scale > 1.0:
        work = gray.resized((max(1, int(round(W / scale))), max(1, int(round(H / scale)))))
        sx, sy = W / work.shape[1], H / work.shape[0]
    else:
        work, sx, sy = gray.full(), 1.0, 1.0
    area_range = (
        _derive_area_range(work.shape, rows, cols, 1.0, options)
        if options.dot_size_range_px is None
        else _derive_area_range(work.shape, rows, cols, (sx + sy) / 2, options)
    )
    ratio_range = _expected_ratio_range(options.target)
    diag_common = dict(
        method="production",
        work_scale=float((sx + sy) / 2),
        dot_area_range_px=(float(area_range[0] * sx * sy), float(area_range[1] * sx * sy)),
    )
    prep = _Prep(work)
    tm = options.threshold_method
    if options.polarity != "auto":
        order = [options.polarity]
    else:
        order = [options.target.dot_polarity if options.target.dot_polarity in ("light", "dark") else "light"]
        order.append("dark" if order[0] == "light" else "light")

    def start(pol):
        """Candidates of the first level (or the single threshold) and the remaining levels."""
        c = _Candidates(prep, pol, area_range)
        if tm in ("otsu", "fixed"):
            eq = _equalised_u8(work if pol == "light" else 1.0 - work)
            if tm == "otsu":
                thr, b = cv2.threshold(eq, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
                thr = thr / 255.0
            else:
                thr = float(options.threshold)
                b = (eq > thr * 255.0).astype(np.uint8)
            c.add_level(thr, binary=b)
            return c, []
        c.add_level(_LEVELS[0])
        return c, list(_LEVELS[1:])

    state = {order[0]: start(order[0])}
    first_outcome = _lattice_decision(state[order[0]][0], rows, cols, ratio_range, work)
    outcomes = {order[0]: first_outcome}
    evident = (
        first_outcome["status"] == "partial"
        and first_outcome.get("fits", False)
        and first_outcome["n"] >= 0.5 * rows * cols
    )
    if len(order) == 2 and first_outcome["status"] not in ("found", "ambiguous") and not evident:
        # the target's polarity gave no grid at its first level: probe the other one and go on
        # with whichever shows more lattice seeds (not when its first level already shows half
        # the grid's lattice: the other polarity is still searched if this one fails)
        state[order[1]] = start(order[1])
        if _seed_score(state[order[1]][0], ratio_range) > _seed_score(state[order[0]][0], ratio_range):
            order = order[::-1]
    best = None  # best failure: (n_dots, reason, polarity, n_cand, levels, partial)
    for pol in order:
        cands, schedule = state[pol] if pol in state else start(pol)
        outcome = outcomes.get(pol)
        best_partial = None
        early_tries = 0
        while True:
            if outcome is None:
                outcome = _lattice_decision(cands, rows, cols, ratio_range, work)
            if outcome["status"] in ("found", "ambiguous"):
                break
            if outcome["status"] == "partial" and (
                best_partial is None
                or (outcome.get("fits", False), outcome["n"]) > (best_partial.get("fits", False), best_partial["n"])
            ):
                best_partial = outcome
            if (
                schedule
                and early_tries < 2
                and outcome["status"] == "partial"
                and outcome.get("fits", False)
                and outcome["n"] >= _COMPLETE_EARLY_FRAC * rows * cols
            ):
                # a few dots short of the grid: reading the photo at their positions is cheaper
                # than the next level, and a completion that fails verification costs nothing
                # but time (the schedule goes on)
                early_tries += 1
                comp = _complete_partial(gray, cands, outcome, rows, cols, sx, sy)
                if comp is not None and comp["status"] == "found":
                    G = comp["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
                    res = _finish(gray, G, rows, cols, pol, options, t0, cands, diag_common)
                    if res.found or res.reason.startswith("several"):
                        return res
            if not schedule:
                outcome = best_partial or outcome
                if outcome["status"] == "partial" and outcome.get("fits", False):
                    outcome = _complete_partial(gray, cands, outcome, rows, cols, sx, sy) or outcome
                break
            cands.add_level(schedule.pop(0))
            outcome = None
        if outcome["status"] == "found":
            G = outcome["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
            res = _finish(gray, G, rows, cols, pol, options, t0, cands, diag_common)
            if res.found or res.reason.startswith("several"):
                return res
            outcome = {
                "status": "fail",
                "n": rows * cols,
                "reason": res.reason,
                "partial": res.diagnostics.partial_points_px,
            }
        if outcome["status"] == "ambiguous":
            return _result(
                False,
                rows,
                cols,
                None,
                None,
                outcome["reason"],
                t0,
                polarity=pol,
                n_candidates=len(cands),
                thresholds=tuple(cands.levels),
                n_dots_found=outcome["n"],
                **diag_common,
            )
        partial = outcome.get("partial")
        if partial is not None and outcome["status"] != "fail":
            partial = partial * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
        cands.lattice_xy = outcome.get("lattice_xy")
        cands.lattice_area = outcome.get("lattice_area")
        cand = (
            outcome["n"],
            outcome["reason"],
            pol,
            len(cands),
            tuple(cands.levels),
            partial,
            cands if outcome["status"] == "partial" else None,
        )
        if best is None or cand[0] > best[0]:
            best = cand
    n, reason, pol, ncand, levels, partial, _ = best
    if second_chance and best[6] is not None and 4 <= n < rows * cols and tm in ("auto", "multilevel"):
        # a partial lattice: faint, noisy dots. Smooth at the scale of the dots found (a
        # matched filter) and search that polarity again
        side = float(np.sqrt(np.median(best[6].lattice_area))) if best[6].lattice_area is not None else 0.0
        if side >= 6.0:
            prep2 = _Prep(work, smooth_px=max(prep.smooth_px, side / 5.0))
            c2 = _Candidates(prep2, pol, area_range)
            c2.use_opening(int(np.ceil(2.0 * side)))
            outcome = None
            for lv in _SECOND_LEVELS:
                c2.add_level(lv)
                outcome = _lattice_decision(c2, rows, cols, ratio_range, work)
                if outcome["status"] in ("found", "ambiguous"):
                    break
            if outcome["status"] == "found":
                G = outcome["grid"] * np.array([sx, sy]) + 0.5 * np.array([sx - 1.0, sy - 1.0])
                res = _finish(gray, G, rows, cols, pol, options, t0, c2, diag_common)
                if res.found:
                    return res
            elif outcome["status"] == "ambiguous":
                return _result(
                    False,
                    rows,
                    cols,
                    None,
                    None,
                    outcome["reason"],
                    t0,
                    polarity=pol,
                    n_candidates=len(c2),
                    thresholds=tuple(c2.levels),
                    n_dots_found=outcome["n"],
                    **diag_common,
                )
    return _result(
        False,
        rows,
        cols,
        None,
        None,
        reason,
        t0,
        polarity=pol,
        n_candidates=ncand,
        thresholds=levels,
        n_dots_found=n,
        partial_points_px=np.zeros((0, 2)) if partial is None else partial,
        **diag_common,
    )


def _equalised_u8(x: np.ndarray) -> np.ndarray:
    return cv2.equalizeHist(np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8))


def _lattice_decision(cands: _Candidates, rows: int, cols: int, ratio_range, work: np.ndarray) -> dict:
    """Search lattices among the candidates and decide: found / ambiguous / partial / none."""
    pol = cands.polarity
    n_want = rows * cols
    if len(cands) == 0:
        return {
            "status": "none",
            "n": 0,
            "reason": f"no region of dot size: check polarity ({pol} dots looked for) or exposure",
        }
    search = _LatticeSearch(cands, ratio_range, work.shape)
    pending = search.seeds(check_cells=False)  # best first; the cell test on use, in chunks
    used = np.zeros(len(cands), bool)
    lattices: list[_Lattice] = []
    max_points = 4 * n_want + 16
    seeds = pending[:0]
    while len(lattices) < 12:
        if not len(seeds):
            if not len(pending):
                break
            seeds, pending = pending[:32], pending[32:]
            seeds = seeds[search.true_cells(seeds)]
            continue
        seed = seeds[0]
        seeds = seeds[1:]
        idx, lat = search.grow(tuple(int(x) for x in seed), used, max_points)
        if len(idx) < 4:
            continue
        used[idx] = True
        seeds = seeds[~used[seeds].any(axis=1)]
        pending = pending[~used[pending].any(axis=1)]
        rc = _canonical_rc(lat)
        lattices.append(
            _Lattice(
                idx=idx, rc=rc, shape=tuple(int(x) for x in rc.max(axis=0) + 1), ratio=float(_median(cands.area[idx]))
            )
        )
        if len(idx) >= n_want and np.count_nonzero(~used) < n_want and _full_windows(lattices[-1], rows, cols):
            # a lattice holds the grid and the unused candidates are too few for another one:
            # further lattices cannot change the decision (it only looks at full windows)
            break
    if not lattices:
        return {
            "status": "none",
            "n": 0,
            "reason": f"found {len(cands)} {pol} dot-like regions but no grid structure among them: check "
            "rows/cols, the polarity and that the tiles are in view",
        }
    full = []  # (lattice, r0, c0, transposed)
    for L in lattices:
        full += [(L,) + w for w in _full_windows(L, rows, cols)]
    # a window is clean when no dot of its lattice outside it looks like a grid dot
    clean = []
    for L, r0, c0, wr, wc, _tr in full:
        inwin = (L.rc[:, 0] >= r0) & (L.rc[:, 0] < r0 + wr) & (L.rc[:, 1] >= c0) & (L.rc[:, 1] < c0 + wc)
        extras = np.nonzero(~inwin)[0]
        n_strong = int(_strong_extra_mask(cands, L, inwin).sum()) if len(extras) else 0
        clean.append(n_strong == 0)
    n_lattices = len({id(f[0]) for f in full})
    if n_lattices > 1:
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles (found {n_lattices} "
            "separate grids)",
        }
    if len(full) >= 1 and sum(clean) != 1:
        L = full[0][0]
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles (the photo shows "
            f"{len(L.idx)} dots of one lattice, {len(L.idx) - n_want} more than the grid)",
        }
    if full:
        full = [f for f, ok in zip(full, clean) if ok]
    if len(full) == 1:
        L, r0, c0, wr, wc, tr = full[0]
        inwin = (L.rc[:, 0] >= r0) & (L.rc[:, 0] < r0 + wr) & (L.rc[:, 1] >= c0) & (L.rc[:, 1] < c0 + wc)
        extras = np.nonzero(~inwin)[0]
        G = np.zeros((wr, wc, 2))
        sel = L.idx[inwin]
        rc = L.rc[inwin] - [r0, c0]
        G[rc[:, 0], rc[:, 1]] = cands.xy[sel]
        if tr:
            G = np.transpose(G, (1, 0, 2))
        beyond = _dot_beyond_edges(cands, work, G, cands.xy[sel])
        if beyond:
            return {
                "status": "ambiguous",
                "n": n_want,
                "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles (a dot on the "
                f"board continues the grid beyond its {beyond} edge)",
            }
        return {"status": "found", "n": n_want, "grid": G, "reason": None}
    # no full window: the best partial lattice, preferring those that fit in the grid's size
    # (a chain of floor blobs may be longer than a half-hidden grid) and then the larger

    def fits_in(L):
        h, w = L.shape
        return (h <= rows and w <= cols) or (h <= cols and w <= rows)

    L = max(lattices, key=lambda L: (fits_in(L), len(L.idx), float(_median(cands.z[L.idx]))))
    n = len(L.idx)
    h, w = L.shape
    fits = fits_in(L)
    partial = cands.xy[L.idx]
    if fits:
        shape = work.shape

        def reason() -> str:
            # worded only when the search fails (the count of dots outside the photo costs a
            # fit and a scan of the placements; a completed lattice never needs it)
            missing = n_want - n
            outside = _count_outside(L, cands, rows, cols, shape)
            if outside >= missing and missing > 0:
                why = f"{missing} outside the photo"
            elif outside > 0:
                why = f"{outside} outside the photo, {missing - outside} hidden, too faint or blurred"
            else:
                why = f"{missing} hidden, too faint or blurred"
            if n == h * w and (h, w) not in ((rows, cols), (cols, rows)):
                return (
                    f"found {n} of {n_want} dots: a complete {h}x{w} grid ({why}?); check rows/cols "
                    "or make the whole grid visible"
                )
            return f"found {n} of {n_want} dots ({why}); make the whole grid visible or check rows/cols"

        return {
            "status": "partial",
            "n": n,
            "reason": reason,
            "partial": partial,
            "lattice_xy": partial.copy(),
            "lattice_area": cands.area[L.idx].copy(),
            "fits": True,
            "lattice_rc": L.rc.copy(),
        }
    return {
        "status": "partial",
        "n": n,
        "partial": partial,
        "lattice_xy": partial.copy(),
        "lattice_area": cands.area[L.idx].copy(),
        "reason": f"found a {h}x{w} lattice of {n} dots that does not contain a complete {rows}x{cols} grid: "
        "check rows/cols, or cover the extra tiles",
    }


def _full_windows(L: _Lattice, rows: int, cols: int) -> list:
    """The fully populated rows x cols (or cols x rows) windows of a lattice: (r0, c0, wr, wc,
    transposed) each."""
    occ = np.zeros(L.shape, bool)
    occ[L.rc[:, 0], L.rc[:, 1]] = True
    out = []
    for wr, wc, tr in ((rows, cols, False), (cols, rows, True)) if rows != cols else ((rows, cols, False),):
        if occ.shape[0] < wr or occ.shape[1] < wc:
            continue
        S = np.pad(occ.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
        cnt = S[wr:, wc:] - S[:-wr, wc:] - S[wr:, :-wc] + S[:-wr, :-wc]
        out += [(int(r0), int(c0), wr, wc, tr) for r0, c0 in zip(*np.nonzero(cnt == wr * wc))]
    return out


def _strong_extra_mask(cands: _Candidates, L: _Lattice, inwin: np.ndarray) -> np.ndarray:
    """Which lattice members outside the window look like more dots of the grid (bool, one per
    extra, in the order of ``np.nonzero(~inwin)``).

    An extra is a dot (not clutter that happens to sit near a lattice position) when all hold:
    it sits on the lattice (within 8 % of the spacing of the position predicted by the grid's
    nearby dots), its size matches the grid's dots (area / cell area within x0.7..1.4 of their
    median), its contrast is at least 60 % of theirs and its surround is the board (as dark, or
    as light, as the surround of the nearest grid dots, within 4 robust sigmas).
    """
    gsel, esel = np.nonzero(inwin)[0], np.nonzero(~inwin)[0]
    if len(esel) == 0:
        return np.zeros(0, bool)
    gidx, eidx = L.idx[gsel], L.idx[esel]
    glat = L.rc[gsel][:, ::-1].astype(float)  # (c, r)
    elat = L.rc[esel][:, ::-1].astype(float)
    gpts = cands.xy[gidx]
    d2 = ((elat[:, None, :] - glat[None, :, :]) ** 2).sum(axis=2)
    W = np.exp(-d2 / (2 * 1.5**2))
    H = _fit_homographies(glat, gpts, W)
    with np.errstate(invalid="ignore", over="ignore"):
        pr = _apply(H, np.stack([elat, elat + [1.0, 0.0], elat + [0.0, 1.0]], axis=1))
        e1, e2 = pr[:, 1] - pr[:, 0], pr[:, 2] - pr[:, 0]
        spacing = np.minimum(_norm(e1, axis=1), _norm(e2, axis=1))
        cell_e = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        on_lattice = _norm(pr[:, 0] - cands.xy[eidx], axis=1) <= 0.08 * spacing
    # the grid dots' own area / cell ratio (cells from a homography over the whole window)
    Hg = _fit_homographies(glat, gpts, np.ones((1, len(glat))))[0]
    Hg = np.repeat(Hg[None], len(glat), axis=0)
    pg = _apply(Hg, np.stack([glat, glat + [1.0, 0.0], glat + [0.0, 1.0]], axis=1))
    f1, f2 = pg[:, 1] - pg[:, 0], pg[:, 2] - pg[:, 0]
    cell_g = np.abs(f1[:, 0] * f2[:, 1] - f1[:, 1] * f2[:, 0])
    rho = np.median(cands.area[gidx] / cell_g)
    with np.errstate(divide="ignore", invalid="ignore"):
        size_ok = np.abs(np.log(cands.area[eidx] / (rho * cell_e))) <= np.log(1.4)
    gi, go = cands.inner[gidx], cands.outer[gidx]
    contrast = np.median(gi - go)
    bright_ok = (cands.inner[eidx] - cands.outer[eidx]) >= 0.6 * contrast
    # surround: compared with the 3 nearest grid dots (lighting varies across the photo)
    near = np.argsort(d2, axis=1)[:, :3]
    ref = np.median(go[near], axis=1)
    spread = max(1.4826 * np.median(np.abs(go - np.median(go))), 2.0 * cands.sigma, 0.03 * abs(contrast))
    board_ok = np.abs(cands.outer[eidx] - ref) <= 4.0 * spread
    strong = on_lattice & size_ok & bright_ok & board_ok
    if strong.any():
        # shape: the extents of the region in the grid's rectified frame must match the dots'
        # (clutter of about the right size and place is rarely a square of the right size)
        Hg_all = _fit_homographies(
            glat, gpts, np.exp(-((glat[:, None, :] - glat[None, :, :]) ** 2).sum(axis=2) / (2 * 1.5**2))
        )
        g_ext, _, g_kurt, _ = _rectified_extents(cands.prep.g, Hg_all, glat, cands.polarity, cands.sigma)
        ref_ext, ref_kurt = _nanmedian(g_ext), _nanmedian(g_kurt)
        cand = np.nonzero(strong)[0]
        e_ext, e_off, e_kurt, _ = _rectified_extents(cands.prep.g, H[cand], elat[cand], cands.polarity, cands.sigma)
        with np.errstate(invalid="ignore", divide="ignore"):
            same = (
                np.all(np.abs(np.log(e_ext / ref_ext)) <= np.log(1.25), axis=1)
                & np.all(np.abs(e_off) <= 0.05, axis=1)
                & np.all(np.abs(e_kurt - ref_kurt) <= 0.12, axis=1)
            )
        strong[cand] = same
    return strong


def _nanmedian(a: np.ndarray):
    """np.nanmedian over axis 0 (NaN where a column has no finite value), without its overhead
    in the common case of no NaN."""
    a = np.asarray(a, float)
    if not np.isnan(a).any():
        return np.median(a, axis=0)
    if a.ndim == 1:
        f = a[~np.isnan(a)]
        return float(np.median(f)) if len(f) else float("nan")
    return np.array([_nanmedian(a[:, j]) for j in range(a.shape[1])])


def _rectified_extents(
    g: np.ndarray, H: np.ndarray, lat: np.ndarray, polarity: str, sigma: float, half: float = 0.43, n: int = 20
):
    """Half-extents (K, 2), centroid offsets (K, 2) (lattice units) and marginal kurtoses (K, 2)
    of the regions around lattice points ``lat`` (K, 2) (x = c, y = r) seen through homographies
    H (K, 3, 3): the image is resampled on an n x n grid of the rectified frame, the background
    is the robust ring plane of :func:`_ring_plane`; a uniform square of half-side a has variance
    a^2 / 3 and, aligned with the axes, marginal kurtosis 1.8 (2.4 turned by 45 degrees)."""
    K = len(lat)
    t = ((np.arange(n) + 0.5) / n * 2.0 - 1.0) * half
    OX, OY = np.meshgrid(t, t)
    # H (lat + (t_i, t_j)): numerators and denominator are affine in t (outer sums), float32
    base = H[:, :, 0] * lat[:, 0:1] + H[:, :, 1] * lat[:, 1:2] + H[:, :, 2]  # (K, 3)
    H32, b32, t32 = H.astype(np.float32), base.astype(np.float32), t.astype(np.float32)
    comp = [
        (b32[:, k, None] + H32[:, k, 0, None] * t32[None, :])[:, None, :]
        + (H32[:, k, 1, None] * t32[None, :])[:, :, None]
        for k in range(3)
    ]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        mx, my = comp[0] / comp[2], comp[1] / comp[2]
    mx = np.where(np.isfinite(mx), mx, np.float32(-10.0)).reshape(K * n, n)
    my = np.where(np.isfinite(my), my, np.float32(-10.0)).reshape(K * n, n)
    I = cv2.remap(
        np.ascontiguousarray(g, dtype=np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    ).reshape(K, n * n)
    ring = ((np.abs(OX) > 0.36) | (np.abs(OY) > 0.36)).ravel()
    coef = _ring_plane(I[:, ring], OX.ravel()[ring], OY.ravel()[ring], polarity, sigma)
    # the region inside the ring is the rectangle |t| <= 0.36 (a slice of the sample grid): its
    # moments come from the marginal sums of m along each axis
    win = np.nonzero(np.abs(t) <= 0.36)[0]
    sl = slice(win[0], win[-1] + 1)
    tw = t[sl]
    b = coef[:, 0, None, None] + coef[:, 1, None, None] * tw[None, None, :] + coef[:, 2, None, None] * tw[None, :, None]
    Iw = I.reshape(K, n, n)[:, sl, sl]
    m = (Iw - b) / np.maximum(b, 0.02) if polarity == "light" else (b - Iw) / np.maximum(b, 0.02)
    mx, my = m.sum(axis=1), m.sum(axis=2)  # (K, n'): along c (x) and r (y)
    mass = mx.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ox = mx @ tw / mass
        oy = my @ tw / mass
        vx = mx @ (tw * tw) / mass - ox**2
        vy = my @ (tw * tw) / mass - oy**2
        qx = (tw[None] - ox[:, None]) ** 2
        qy = (tw[None] - oy[:, None]) ** 2
        kx = (mx * qx * qx).sum(axis=1) / mass / vx**2
        ky = (my * qy * qy).sum(axis=1) / mass / vy**2
    ext = np.sqrt(3.0 * np.clip(np.column_stack([vx, vy]), 0.0, None))
    ext[~(mass > 0)] = np.nan
    cs = np.abs(tw) <= 0.12
    contrast = m[:, cs][:, :, cs].mean(axis=(1, 2))
    return ext, np.column_stack([ox, oy]), np.column_stack([kx, ky]), contrast


@functools.lru_cache(maxsize=256)
def _beyond_layout(R: int, C: int) -> np.ndarray:
    """(R*C + 2 (R + C), 2) lattice positions (c, r) :func:`_dot_beyond_edges` measures: the
    grid's dots, then one step beyond its first row, last row, first and last column."""
    ext = np.array(
        [(c, -1) for c in range(C)]
        + [(c, R) for c in range(C)]
        + [(-1, r) for r in range(R)]
        + [(C, r) for r in range(R)],
        float,
    )
    out = np.concatenate([_grid_lattice(R, C), ext])
    out.setflags(write=False)
    return out


def _dot_beyond_edges(cands: _Candidates, work: np.ndarray, G: np.ndarray, grid_pts: np.ndarray) -> str | None:
    """Is there a dot-like bright (polarity-wise) spot on board one step beyond a grid edge?

    Uses the integral image: the mean in a box of ~0.3 cell at the predicted position against
    a ring of ~0.3 cell around it, compared with the same measure on the grid's own dots.
    """
    R, C = G.shape[:2]
    h, w = cands.shape
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    Wt = np.ones((1, len(lat)))
    Hg = _fit_homographies(lat, pts, Wt)[0]

    def measure(latpts):
        latpts = np.asarray(latpts, float)
        Hr = np.repeat(Hg[None], len(latpts), 0)
        pr = _apply(Hr, np.stack([latpts, latpts + [1.0, 0.0], latpts + [0.0, 1.0]], axis=1))
        p, p10, p01 = pr[:, 0], pr[:, 1], pr[:, 2]
        sp = np.minimum(_norm(p10 - p, axis=1), _norm(p01 - p, axis=1))
        r_in = np.maximum(1, (0.12 * sp)).astype(np.int64)
        r_out = np.maximum(r_in + 1, (0.3 * sp)).astype(np.int64)
        ok = np.all(np.isfinite(p), axis=1)
        px = np.where(ok, p[:, 0], -1e9)
        py = np.where(ok, p[:, 1], -1e9)
        cx, cy = np.rint(px).astype(np.int64), np.rint(py).astype(np.int64)
        inside = ok & (cx - r_out >= 0) & (cy - r_out >= 0) & (cx + r_out + 1 <= w) & (cy + r_out + 1 <= h)
        vin = np.full(len(p), np.nan)
        vout = np.full(len(p), np.nan)
        if inside.any():
            i = np.nonzero(inside)[0]
            a_in = cands._box(cx[i] - r_in[i], cy[i] - r_in[i], cx[i] + r_in[i] + 1, cy[i] + r_in[i] + 1)
            n_in = (2 * r_in[i] + 1) ** 2
            a_out = cands._box(cx[i] - r_out[i], cy[i] - r_out[i], cx[i] + r_out[i] + 1, cy[i] + r_out[i] + 1)
            n_out = (2 * r_out[i] + 1) ** 2 - n_in
            vin[i] = a_in / n_in
            vout[i] = (a_out - a_in) / n_out
        return vin, vout

    sides, _, _, _ = _continuation_layout(R, C)
    allpts = _beyond_layout(R, C)
    vin_all, vout_all = measure(allpts)
    gin, gout = vin_all[: len(lat)], vout_all[: len(lat)]
    good = np.isfinite(gin)
    if good.sum() < 3:
        return None
    contrast = _median(gin[good] - gout[good])
    board = _median(gout[good])
    if not contrast > 0:
        return None
    start = len(lat)
    for name, count in sides:
        vin, vout = vin_all[start : start + count], vout_all[start : start + count]
        start += count
        m = np.isfinite(vin)
        if not m.any():
            continue
        is_dot = ((vin[m] - vout[m]) >= 0.5 * contrast) & (np.abs(vout[m] - board) <= 0.25 * contrast)
        if is_dot.sum() >= max(1, 0.5 * m.sum()):
            return name
    return None


@functools.lru_cache(maxsize=256)
def _continuation_layout(R: int, C: int):
    """The positions :func:`_grid_continues` reads for an R x C grid (they depend on the size
    only): the sides' names and their positions one step beyond, (c, r) each; all positions
    (K, 2), the grid's outer dots (the reference) first; their count; and the Gaussian weights
    (K, R*C) (sigma 1.5 lattice units) of the homography read at each."""
    lat = _grid_lattice(R, C)
    sides = (("first-row", C), ("last-row", C), ("first-column", R), ("last-column", R))
    ext_lat = np.array(
        [(c, -1) for c in range(C)]
        + [(c, R) for c in range(C)]
        + [(-1, r) for r in range(R)]
        + [(C, r) for r in range(R)],
        float,
    )
    edge = (lat[:, 0] == 0) | (lat[:, 1] == 0) | (lat[:, 0] == C - 1) | (lat[:, 1] == R - 1)
    allat = np.concatenate([lat[edge], ext_lat])
    d2 = ((allat[:, None, :] - lat[None, :, :]) ** 2).sum(axis=2)
    Wt = np.exp(-d2 / (2 * 1.5**2))
    for a in (allat, Wt):
        a.setflags(write=False)
    return sides, allat, int(edge.sum()), Wt


def _grid_continues(img: np.ndarray, G: np.ndarray, polarity: str, sigma: float) -> str | None:
    """Does the lattice go on past a side of the grid? (full resolution, refined centres)

    The grid's homography (Gaussian-weighted to the nearest dots, so distortion is followed) is
    extrapolated one step past each side and the image is read in the rectified frame there
    (:func:`_rectified_extents`). A side is continued when at least half (and two) of its
    positions that lie inside the image hold a region like the grid's dots: contrast >= 40 % of
    theirs, extents within x0.7 .. x1.4, marginal kurtosis within 0.3 and centred to 0.15 of a
    cell. Returns the side's name or None.
    """
    R, C = G.shape[:2]
    h, w = img.shape
    lat = _grid_lattice(R, C)
    pts = G.reshape(-1, 2)
    sides, allat, nref, Wt = _continuation_layout(R, C)
    H = _fit_homographies(lat, pts, Wt)
    with np.errstate(invalid="ignore", over="ignore"):
        corners = _apply(H, allat[:, None, :] + 0.5 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)[None])
    inside = (
        np.all(np.isfinite(corners), axis=(1, 2))
        & (corners[..., 0].min(axis=1) >= 0)
        & (corners[..., 1].min(axis=1) >= 0)
        & (corners[..., 0].max(axis=1) <= w - 1)
        & (corners[..., 1].max(axis=1) <= h - 1)
    )
    ext, off, kurt, con = _rectified_extents(img, H, allat, polarity, sigma)
    g_ext, g_con = _nanmedian(ext[:nref]), _nanmedian(con[:nref])
    g_kurt = _nanmedian(kurt[:nref])
    if not (g_con > 0) or not np.all(np.isfinite(g_ext)):
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        dotlike = (
            (con >= 0.4 * g_con)
            & np.all((ext >= 0.7 * g_ext) & (ext <= 1.4 * g_ext), axis=1)
            & np.all(np.abs(off) <= 0.15, axis=1)
            & np.all(np.abs(kurt - g_kurt) <= 0.3, axis=1)
        )
    start = nref
    for name, count in sides:
        sl = slice(start, start + count)
        start += count
        ins = inside[sl]
        if dotlike[sl][ins].sum() >= max(2, 0.5 * ins.sum()):
            return name
    return None


def _count_outside(L: _Lattice, cands: _Candidates, rows: int, cols: int, shape) -> int:
    """How many of the missing dots of the smallest rows x cols completion fall outside the image."""
    n = len(L.idx)
    if n < 4:
        return 0
    lat = L.rc[:, ::-1].astype(float)  # (c, r)
    pts = cands.xy[L.idx]
    Hg = _fit_homographies(lat, pts, np.ones((1, n)))[0]
    h, w = L.shape
    best = 0
    for wr, wc in ((rows, cols), (cols, rows)):
        if h > wr or w > wc:
            continue
        # slide the window over all placements covering the lattice; count predicted outside
        for r0 in range(h - wr, 1):
            for c0 in range(w - wc, 1):
                rr, cc = np.meshgrid(np.arange(r0, r0 + wr), np.arange(c0, c0 + wc), indexing="ij")
                allrc = np.column_stack([rr.ravel(), cc.ravel()])
                have = {tuple(x) for x in L.rc.tolist()}
                miss = np.array([x for x in allrc.tolist() if tuple(x) not in have], float)
                if len(miss) == 0:
                    continue
                p = _apply(np.repeat(Hg[None], len(miss), 0), miss[:, ::-1])
                out = (
                    ~np.all(np.isfinite(p), axis=1)
                    | (p[:, 0] < 0)
                    | (p[:, 1] < 0)
                    | (p[:, 0] > shape[1] - 1)
                    | (p[:, 1] > shape[0] - 1)
                )
                best = max(best, int(out.sum()))
    return best


def _complete_partial(
    gray: _Gray, cands: _Candidates, outcome: dict, rows: int, cols: int, sx: float, sy: float
) -> dict | None:
    """Complete a partial lattice by reading the photo where its missing dots should be.

    Faint far dots next to a bright floor may pass no threshold level. For every placement of a
    rows x cols (or cols x rows) window covering the partial lattice, the missing positions are
    predicted by the homography of the nearby lattice dots (Gaussian weights, sigma 1.5
    lattice units, as in growth) and read at full resolution in their rectified frame
    (:func:`_rectified_extents`, the test of :func:`_grid_continues`): a position holds a dot
    when its contrast is >= 50 % of the lattice dots' median, its half-extents within x0.75 ..
    x1.33 of theirs and its centroid within 0.12 of a cell of the prediction (not the marginal
    kurtosis: the board's corner lets floor light into the windows of corner dots). Only a
    placement whose missing positions all hold dots (and lie in the photo) completes the grid;
    two such placements are ambiguous. The completed grid then goes through the same
    refinement and verification as any other (:func:`_finish`), so a wrong completion is
    refused there, never returned.

    Returns:
        None (no completion), {"status": "found", "grid": (R, C, 2) working px, ...} or
        {"status": "ambiguous", ...}.
    """
    rc, xy = outcome.get("lattice_rc"), outcome.get("lattice_xy")
    n_want = rows * cols
    if rc is None or xy is None or len(rc) < max(6, _COMPLETE_MIN_FRAC * n_want) or len(rc) >= n_want:
        return None
    h, w = (int(x) for x in rc.max(axis=0) + 1)
    have = np.zeros((h, w), bool)
    have[rc[:, 0], rc[:, 1]] = True
    placements = []  # (wr, wc, transposed, r0, c0, missing (K, 2) rc)
    for wr, wc, tr in ((rows, cols, False), (cols, rows, True)) if rows != cols else ((rows, cols, False),):
        if h > wr or w > wc:
            continue
        for r0 in range(h - wr, 1):
            for c0 in range(w - wc, 1):
                rr, cc = np.meshgrid(np.arange(r0, r0 + wr), np.arange(c0, c0 + wc), indexing="ij")
                rr, cc = rr.ravel(), cc.ravel()
                inl = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                known = np.zeros(len(rr), bool)
                known[inl] = have[rr[inl], cc[inl]]
                placements.append((wr, wc, tr, r0, c0, np.column_stack([rr[~known], cc[~known]])))
    if not placements:
        return None
    allmiss, inv = np.unique(np.concatenate([p[5] for p in placements]), axis=0, return_inverse=True)
    inv = np.asarray(inv).ravel()
    if len(allmiss) > 4 * n_want:
        return None
    lat = rc[:, ::-1].astype(float)  # (c, r)
    qlat = allmiss[:, ::-1].astype(float)
    allat = np.concatenate([lat, qlat])
    d2 = ((allat[:, None, :] - lat[None, :, :]) ** 2).sum(axis=2)
    Wt = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (2 * 1.5**2))
    Hw = _fit_homographies(lat, np.asarray(xy, float), Wt)  # lattice -> working px
    S = np.array([[sx, 0.0, 0.5 * (sx - 1.0)], [0.0, sy, 0.5 * (sy - 1.0)], [0.0, 0.0, 1.0]])
    Hf = S[None] @ Hw  # lattice -> full-resolution px
    Himg, Wimg = gray.shape
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        corners = _apply(Hf, allat[:, None, :] + 0.5 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)[None])
    fin = np.all(np.isfinite(corners), axis=(1, 2))
    if not fin[: len(lat)].all():
        return None
    cf = np.where(np.isfinite(corners), corners, -1.0)
    inside = (
        fin
        & (cf[..., 0].min(axis=1) >= 0)
        & (cf[..., 1].min(axis=1) >= 0)
        & (cf[..., 0].max(axis=1) <= Wimg - 1)
        & (cf[..., 1].max(axis=1) <= Himg - 1)
    )
    if not inside[len(lat) :].any():
        return None
    use = cf[inside]
    x0, y0 = (int(max(0, np.floor(use[..., k].min()) - 2)) for k in (0, 1))
    x1 = int(min(Wimg, np.ceil(use[..., 0].max()) + 3))
    y1 = int(min(Himg, np.ceil(use[..., 1].max()) + 3))
    T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    sel = np.nonzero(inside)[0]
    ext, off, _, con = _rectified_extents(
        gray.crop(x0, y0, x1, y1), T[None] @ Hf[sel], allat[sel], cands.polarity, cands.sigma * 0.5 * (sx + sy)
    )
    nref = int(np.count_nonzero(sel < len(lat)))
    if nref < 4:
        return None
    if not np.all(np.isfinite(ext[:nref])) or not np.all(np.isfinite(con[:nref])):
        return None  # a lattice dot without a measurable extent: not a grid to complete
    g_ext, g_con = np.median(ext[:nref], axis=0), np.median(con[:nref])
    if not (g_con > 0):
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        dot = (
            (con >= 0.5 * g_con)
            & np.all((ext >= 0.75 * g_ext) & (ext <= 1.33 * g_ext), axis=1)
            & np.all(np.abs(off) <= 0.12, axis=1)
        )
    is_dot = np.zeros(len(allat), bool)
    is_dot[sel] = dot
    offs = np.zeros((len(allat), 2))
    offs[sel] = np.where(np.isfinite(off), off, 0.0)
    miss_dot, miss_off = is_dot[len(lat) :], offs[len(lat) :]
    done, start = [], 0
    for pl in placements:
        ids = inv[start : start + len(pl[5])]
        start += len(pl[5])
        if len(ids) and miss_dot[ids].all():
            done.append((pl, ids))
    if not done:
        return None
    if len(done) > 1:
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles ({len(done)} placements "
            "of the grid complete the lattice found)",
        }
    (wr, wc, tr, r0, c0, miss), ids = done[0]
    G = np.zeros((wr, wc, 2))
    G[rc[:, 0] - r0, rc[:, 1] - c0] = xy
    q = qlat[ids] + miss_off[ids]
    G[miss[:, 0] - r0, miss[:, 1] - c0] = _apply(Hw[len(lat) + ids], q)
    if tr:
        G = np.transpose(G, (1, 0, 2))
    beyond = _dot_beyond_edges(cands, cands.prep.g, G, G.reshape(-1, 2))
    if beyond:
        return {
            "status": "ambiguous",
            "n": n_want,
            "reason": f"several {rows}x{cols} grids fit: crop or cover the extra tiles (a dot on the "
            f"board continues the grid beyond its {beyond} edge)",
        }
    return {"status": "found", "n": n_want, "grid": G, "reason": None}


def _finish(gray, G, rows, cols, pol, options, t0, cands, diag_common) -> GridDetection:
    """Refine, verify and order a found grid (full-resolution px)."""
    R, C = G.shape[:2]
    snr = np.full(R * C, 20.0)
    ok = np.ones(R * C, bool)
    if options.refine:
        G = _replace_outliers(G)
        # refine on the grid's bounding box (1.6 cells of margin) at full resolution
        H, W = gray.shape
        cellmax = float(max(_norm(np.diff(G, axis=0), axis=2).max(), _norm(np.diff(G, axis=1), axis=2).max()))
        x0 = int(max(0, np.floor(G[..., 0].min() - 1.6 * cellmax)))
        y0 = int(max(0, np.floor(G[..., 1].min() - 1.6 * cellmax)))
        x1 = int(min(W, np.ceil(G[..., 0].max() + 1.6 * cellmax) + 1))
        y1 = int(min(H, np.ceil(G[..., 1].max() + 1.6 * cellmax) + 1))
        off = np.array([x0, y0], float)
        sigma_full = cands.sigma * diag_common["work_scale"]  # box-averaged noise scales ~1/scale
        crop = gray.crop(x0, y0, x1, y1)
        G, snr, ok, extents, step = _refine_pyramid(crop, G - off, pol, sigma=sigma_full)
        G = G + off
        # a few dots off the grid's model (refinement lost them: faint, noisy): restart them
        # from the model fitted to the others and refine again
        Himg, Wimg = gray.shape
        centre, radius = ((Wimg - 1) / 2.0, (Himg - 1) / 2.0), 0.5 * np.hypot(Wimg, Himg)
        limit0 = np.maximum(options.max_residual_px, options.max_residual_frac * _spacing(G))
        bad0 = _model_misfits(G, centre, radius, limit0, max(1, R * C // 5))
        bad0, res_all = bad0 if bad0 is not None else (None, None)
        if bad0 is not None and bad0.any():
            _, _, pred = _radial_homography_residuals(G, centre, radius, weights=~bad0, return_pred=True)
            G2 = G.reshape(-1, 2).copy()
            G2[bad0] = pred[bad0]
            G2, snr2, ok2, extents, step = _refine_pyramid(crop, G2.reshape(R, C, 2) - off, pol, sigma=sigma_full)
            G, snr, ok = G2 + off, snr2, ok2
            res_all = None  # G changed: fit again below
    else:
        res_all = None
        step = np.zeros(R * C)
    if step.max() > _REFINE_SETTLE_PX:
        # not a fixed point of the estimator: the grid may be off as a whole (a smooth error
        # that fits the camera model) and is refused
        k = int(np.argmax(step))
        r, c = divmod(k, C)
        return _result(
            False,
            rows,
            cols,
            None,
            None,
            f"the dot centres did not settle (dot {r},{c} still moved {step[k]:.1f} px on the last "
            "refinement iteration): dots may be partly hidden, torn or in a hard shadow",
            t0,
            polarity=pol,
            n_candidates=len(cands),
            thresholds=tuple(cands.levels),
            n_dots_found=R * C,
            partial_points_px=G.reshape(-1, 2),
            **diag_common,
        )
    # verification: a homography plus the radial distortion term, over the whole grid (the
    # misfit search already fitted it when it left no dot out)
    Himg, Wimg = gray.shape
    if res_all is not None:
        res = res_all
    else:
        res, _ = _radial_homography_residuals(G, ((Wimg - 1) / 2.0, (Himg - 1) / 2.0), 0.5 * np.hypot(Wimg, Himg))
    spacing = _spacing(G)
    frac = res / np.maximum(spacing, 1e-9)
    limit = np.maximum(options.max_residual_px, options.max_residual_frac * spacing)
    bad = np.nonzero(res > limit)[0]
    if len(bad) or not _cells_consistent(G):
        k = int(bad[np.argmax((res / limit)[bad])]) if len(bad) else 0
        r, c = divmod(k, C)
        return _result(
            False,
            rows,
            cols,
            None,
            None,
            f"the dots found do not fit one planar grid (dot {r},{c} is {res[k]:.1f} px off): a dot "
            "may be partly hidden, torn or in a hard shadow, or the tiles are not flat",
            t0,
            polarity=pol,
            n_candidates=len(cands),
            thresholds=tuple(cands.levels),
            n_dots_found=R * C,
            partial_points_px=G.reshape(-1, 2),
            **diag_common,
        )
    if options.refine:
        # the dots must be the target's squares: half-extents in the rectified frame (lattice
        # units, along c and r) against dot / 2 over the two pitches (either way round)
        t = options.target
        want = np.sort([t.dot_size_m / 2 / t.pitch_length_m, t.dot_size_m / 2 / t.pitch_width_m])
        got = np.sort(np.asarray(extents, float))
        if not (np.all(np.isfinite(got)) and np.all(got >= 0.75 * want) and np.all(got <= 1.35 * want)):
            return _result(
                False,
                rows,
                cols,
                None,
                None,
                f"the regions found are not the target's dots (their half-extents are "
                f"{got[0]:.2f} x {got[1]:.2f} of a cell, the target's {want[0]:.2f} x {want[1]:.2f}): "
                "check the polarity and the target's dimensions",
                t0,
                polarity=pol,
                n_candidates=len(cands),
                thresholds=tuple(cands.levels),
                n_dots_found=R * C,
                partial_points_px=G.reshape(-1, 2),
                **diag_common,
            )
        side_name = _grid_continues(crop, G - off, pol, sigma_full)
        if side_name:
            return _result(
                False,
                rows,
                cols,
                None,
                None,
                f"several {rows}x{cols} grids fit: crop or cover the extra tiles (dots on the board "
                f"continue the grid beyond its {side_name} edge)",
                t0,
                polarity=pol,
                n_candidates=len(cands),
                thresholds=tuple(cands.levels),
                n_dots_found=R * C,
                partial_points_px=G.reshape(-1, 2),
                **diag_common,
            )
    q_snr = np.clip(snr / 20.0, 0.0, 1.0)
    q_fit = 1.0 / (1.0 + (frac / 0.01) ** 2)
    quality = q_snr * q_fit * np.where(ok, 1.0, 0.5)
    Gc, perm = _order_with_perm(G)
    if Gc.shape[:2] != (rows, cols):
        Gc = np.transpose(Gc, (1, 0, 2))
        perm = perm.T
    return _result(
        True,
        rows,
        cols,
        Gc.reshape(-1, 2),
        quality[perm.ravel()],
        None,
        t0,
        polarity=pol,
        n_candidates=len(cands),
        thresholds=tuple(cands.levels),
        n_dots_found=R * C,
        residual_rms_px=float(np.sqrt(np.mean(res**2))),
        **diag_common,
    )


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


# ============================================================================================
# The paper's method (Olsen & Hoover 2001, Sec. 4)
# ============================================================================================
def _paper_find(gray: np.ndarray, rows: int, cols: int, options: GridFinderOptions, t0: float) -> GridDetection:
    """Olsen & Hoover 2001 Sec. 4.1-4.3, faithfully, with two documented departures.

    Preprocessing (Sec. 4.1): histogram equalisation, a single threshold on the equalised image
    (``options.threshold``, default 0.90: the brightest 10 % of the pixels; or Otsu's),
    8-connected components, the candidates are the regions within the size range, each taken
    as its centroid.

    Grid search (Sec. 4.2, pseudo code): for i (left to right), j (right to left), if the line
    i-j holds exactly cols - 2 points (the top line), for k (top to bottom), l (bottom to top),
    if k-l holds cols - 2 points (the bottom line), validate the columns joining the m-th points
    of both lines (rows - 2 points each) and the rows joining the m-th points of the left (i-k)
    and right (j-l) columns (cols - 2 points each); the first grid that validates is returned.
    Both assignments of rows/cols to the image's lines are tried when rows != cols.

    Line validation (Sec. 4.3, eqs. 1-3): point P lies on segment AB when its distance to the
    line AB is below T_close and it lies strictly between A and B. Departures: eq. (1) as
    printed divides by |BC| and eq. (2) as printed tests (A - B)/(C - B), which is > 1 between
    A and B and undefined for axis-parallel lines; we use the intended perpendicular distance
    |(B - A) x (C - A)| / |B - A| and the position t = (C - A).(B - A) / |B - A|^2 in (0, 1).
    The candidates are capped at max(``paper_max_candidates``, rows * cols + 10) (those closest
    to the median area) so that the O(n^5) search ends; line tests are tabulated once (same
    answers, less time).
    """
    pols = [options.polarity] if options.polarity != "auto" else ["light", "dark"]
    H, W = gray.shape
    amin, amax = _derive_area_range((H, W), rows, cols, 1.0, options)
    fails = []
    for pol in pols:
        x = gray if pol == "light" else 1.0 - gray
        eq = _equalised_u8(x)
        if options.threshold_method == "otsu":
            t_otsu, b = cv2.threshold(eq, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
            thr = t_otsu / 255.0
        else:
            thr = float(options.threshold) if options.threshold is not None else _PAPER_THRESHOLD
            b = (eq > thr * 255.0).astype(np.uint8)
        _, _, st, cen = cv2.connectedComponentsWithStats(b, connectivity=8)
        a = st[1:, 4].astype(float)
        keep = np.nonzero((a >= amin) & (a <= amax))[0]
        P, A = cen[1:][keep], a[keep]
        diag = dict(
            method="paper",
            polarity=pol,
            n_candidates=int(len(P)),
            thresholds=(float(thr),),
            dot_area_range_px=(float(amin), float(amax)),
        )
        if len(P) == 0:
            fails.append(
                (
                    0,
                    _result(
                        False,
                        rows,
                        cols,
                        None,
                        None,
                        f"no region of dot size: check polarity ({pol} dots looked for) or exposure",
                        t0,
                        **diag,
                    ),
                )
            )
            continue
        cap = max(int(options.paper_max_candidates), rows * cols + 10)
        if len(P) > cap:
            med = np.median(np.log(A))
            sel = np.argsort(np.abs(np.log(A) - med))[:cap]
            P, A = P[sel], A[sel]
        if len(P) < rows * cols:
            fails.append(
                (
                    len(P),
                    _result(
                        False,
                        rows,
                        cols,
                        None,
                        None,
                        f"found {len(P)} dot-size regions, fewer than the {rows * cols} dots of the grid "
                        "(paper method)",
                        t0,
                        **diag,
                    ),
                )
            )
            continue
        tol = options.paper_line_tolerance_frac * float(np.median(np.sqrt(A)))
        G = _paper_search(P, rows, cols, tol)
        if G is None:
            fails.append(
                (
                    len(P),
                    _result(
                        False,
                        rows,
                        cols,
                        None,
                        None,
                        f"no {rows}x{cols} grid validates among {len(P)} regions (paper method)",
                        t0,
                        **diag,
                    ),
                )
            )
            continue
        Gc = canonical_grid_order(G)
        if Gc.shape[:2] != (rows, cols):
            Gc = np.transpose(Gc, (1, 0, 2))
        return _result(
            True, rows, cols, Gc.reshape(-1, 2), np.ones(rows * cols), None, t0, n_dots_found=rows * cols, **diag
        )
    return max(fails, key=lambda f: f[0])[1]


def _paper_search(P: np.ndarray, rows: int, cols: int, tol: float):
    """The corner search of Sec. 4.2 over points P (n, 2). Returns a (rows', cols', 2) grid or None."""
    n = len(P)
    # between[i, j] = sorted indices strictly inside segment ij within tol (eq. 3)
    A = P[:, None, None, :]
    B = P[None, :, None, :]
    Cp = P[None, None, :, :]
    AB = B - A
    L2 = (AB**2).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((Cp - A) * AB).sum(-1) / L2
        dist = np.abs(AB[..., 0] * (Cp - A)[..., 1] - AB[..., 1] * (Cp - A)[..., 0]) / np.sqrt(L2)
    inside = (dist < tol) & (t > 0) & (t < 1)
    idx = np.arange(n)
    inside[idx, :, idx] = False
    inside[:, idx, idx] = False
    count = inside.sum(-1)
    order_left = np.argsort(P[:, 0])
    order_right = order_left[::-1]
    order_top = np.argsort(P[:, 1])
    order_bottom = order_top[::-1]

    def line_points(i, j):
        k = np.nonzero(inside[i, j])[0]
        return [i] + k[np.argsort(t[i, j, k])].tolist() + [j]

    shapes = [(rows, cols)] if rows == cols else [(rows, cols), (cols, rows)]
    for nr, nc in shapes:
        n_top = nc - 2
        n_side = nr - 2
        valid_top = count == n_top
        for i in order_left:
            for j in order_right:
                if i == j or not valid_top[i, j]:
                    continue
                top = line_points(i, j)
                top_set = set(top)
                for k in order_top:
                    if k in top_set:
                        continue
                    for l in order_bottom:
                        if l == k or l in top_set or not valid_top[k, l]:
                            continue
                        bottom = line_points(k, l)
                        if top_set.intersection(bottom):
                            continue
                        if not all(count[top[m], bottom[m]] == n_side for m in range(nc)):
                            continue
                        left = line_points(i, k)
                        right = line_points(j, l)
                        if not all(count[left[m], right[m]] == n_top for m in range(nr)):
                            continue
                        G = np.array([P[line_points(left[m], right[m])] for m in range(nr)])
                        return G
    return None
