"""Grid finder, step 1: dot candidates (see :mod:`core.detect.grid_finder`, step 1).

The photo as a normalised gray image (:class:`_Gray`), the per-scale preparation shared by both
polarities (:class:`_Prep`) and the dot-like regions accumulated over threshold levels
(:class:`_Candidates`).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..target import DominoTarget
from .numerics import _noise_sigma

#: Levels of the local-mean-normalised image, strict to lenient (production candidates), then
#: levels of the image normalised by a 3x smaller window (low contrast near the boards' edges).
_LEVELS = (2.2, 1.7, 1.35, 1.15, 1.04, 0.95, ("small", 1.25), ("small", 1.12), ("small", 1.05))


#: Levels of the image normalised by its grey opening (second chance, faint dots).
_SECOND_LEVELS = (1.6, 1.35, 1.22, 1.14, 1.08, 1.04)
#: Contrast significance of a candidate, in noise sigmas times sqrt(area).
_MIN_SIGNIFICANCE = 8.0
#: Smallest image side the finder accepts, px.
_MIN_IMAGE_SIDE_PX = 12
#: Smallest dot area at the working scale, px^2.
_MIN_DOT_AREA_PX = 9.0


class _Gray:
    """A gray image kept in its stored depth and normalised on demand to [0, 1]:
    v = clip((raw - lo) / (hi - lo), 0, 1) with (lo, hi) its 0.1 / 99.9 percentiles. Large
    photos are never converted whole: detection reads a downscaled copy, refinement a crop
    (:meth:`linear_crop`) scaled but neither shifted nor clipped: the refinement's
    (I - b) / b is free of the light only when zero is black, and the brightest 0.1 % of a
    photo are often the tops of light dots (subtracting the 0.1 percentile, the dark board's
    level, moved centroids by 0.03 px under a 20 % light gradient across the photo)."""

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
        # the linear scale: raw / (hi - lo0), zero at black (lo0 = 0 unless the data go negative)
        self.lo0 = min(self.lo, 0.0)
        self.linear_gain = (self.hi - self.lo) / (self.hi - self.lo0)  # linear = gain * norm + offset
        self._lut_linear = None
        if raw.dtype == np.uint8:
            v = (np.arange(256, dtype=np.float32) - np.float32(self.lo0)) * np.float32(1.0 / (self.hi - self.lo0))
            self._lut_linear = v.astype(np.float32).reshape(1, 256)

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
        src = self.raw if self.raw.dtype != np.uint8 else np.multiply(self.raw, np.uint16(256), dtype=np.uint16)
        lo, hi = (self.lo, self.hi) if self.raw.dtype != np.uint8 else (self.lo * 256.0, self.hi * 256.0)
        small = cv2.resize(src, size_wh, interpolation=cv2.INTER_AREA)
        g = (small.astype(np.float32) - np.float32(lo)) * np.float32(1.0 / (hi - lo))
        np.clip(g, 0.0, 1.0, out=g)
        return g

    def crop(self, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        if self._full is not None:
            return self._full[y0:y1, x0:x1]
        return self.norm(self.raw[y0:y1, x0:x1])

    def linear_crop(self, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        """float32 crop scaled as raw / (hi - lo0): zero at black, not clipped (the photo's noise
        std there is ``linear_gain`` times that of the normalised image)."""
        a = np.ascontiguousarray(self.raw[y0:y1, x0:x1])
        if self._lut_linear is not None:
            return cv2.LUT(a, self._lut_linear)
        return (a.astype(np.float32) - np.float32(self.lo0)) * np.float32(1.0 / (self.hi - self.lo0))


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
        stride = max(1, int(np.sqrt(a.size / 400000.0)))
        sub = a[::stride, ::stride]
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
        stride = max(1, int(np.sqrt(g.size / 50000.0)))
        sample = g[::stride, ::stride]
        lo, hi = (float(x) for x in np.percentile(sample, [0.1, 99.9]))
        if not hi > lo:
            lo, hi = float(g.min()), float(g.max())
    if not hi > lo:
        return None, "the image is constant (no contrast at all): check the exposure and the lens cap"
    return _Gray(np.ascontiguousarray(g), lo, hi), None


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
    rho = target.dot_area_m2 / (target.pitch_length_m * target.pitch_width_m)
    return 0.45 * rho, min(0.95, 2.6 * rho)


def _equalised_u8(x: np.ndarray) -> np.ndarray:
    return cv2.equalizeHist(np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8))
