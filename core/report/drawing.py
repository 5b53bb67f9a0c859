"""Drawing primitives of the report's figures (OpenCV and numpy only): text, 1-2-5 numbers, PNG
encoding, the top-view map frame with its metre grid and scale bar, arrows."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..io.survey import atomic_write_bytes

#: Width of the floor-map and placement figures, px.
MAP_WIDTH_PX = 1000
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX
_SHIFT = 4  # sub-pixel bits for cv2 drawing
_WHITE = (255, 255, 255)
_BLACK = (0, 0, 0)
_GREY = (150, 150, 150)
_LIGHT = (228, 228, 228)
_RED = (40, 40, 210)


# ----------------------------------------------------------------------------- drawing helpers
def _cv2():
    import cv2

    return cv2


def _ip(xy) -> tuple[int, int]:
    """Canvas point (float px) -> cv2 fixed-point (shift = _SHIFT)."""
    return int(round(float(xy[0]) * (1 << _SHIFT))), int(round(float(xy[1]) * (1 << _SHIFT)))


def _text(img, s: str, org, *, scale: float = 0.45, colour=_BLACK, thickness: int = 1, centre: bool = False) -> None:
    cv2 = _cv2()
    s = s.encode("ascii", "replace").decode("ascii")
    x, y = int(round(org[0])), int(round(org[1]))
    if centre:
        (w, _), _ = cv2.getTextSize(s, _FONT, scale, thickness)
        x -= w // 2
    cv2.putText(img, s, (x, y), _FONT, scale, colour, thickness, cv2.LINE_AA)


def _nice(x: float, mode: str = "floor") -> float:
    """A 1-2-5 number near x (floor: the largest <= x; round: the nearest)."""
    if not x > 0 or not math.isfinite(x):
        return 1.0
    e = math.floor(math.log10(x))
    cands = [m * 10.0**k for k in (e - 1, e, e + 1) for m in (1, 2, 5)]
    if mode == "floor":
        return max(c for c in cands if c <= x * (1 + 1e-9))
    return min(cands, key=lambda c: abs(math.log(c / x)))


def _fmt_num(x: float) -> str:
    return f"{x:g}"


def _save_png(path: Path, img: np.ndarray) -> Path:
    ok, buf = _cv2().imencode(".png", img)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode {path.name}")
    return atomic_write_bytes(path, buf.tobytes())


# ----------------------------------------------------------------------------- floor map
class _MapFrame:
    """World XY (m) <-> canvas px of a top view: +X right, +Y up."""

    def __init__(self, xy_min, xy_max, width_px: int = MAP_WIDTH_PX, margin_px: int = 60, top_px: int = 36):
        lo, hi = np.asarray(xy_min, float), np.asarray(xy_max, float)
        span = np.maximum(hi - lo, 1e-6)
        pad = np.maximum(0.06 * span.max(), 0.3)
        lo, hi = lo - pad, hi + pad
        span = hi - lo
        want = np.maximum(span, [2.0, max(2.0, 0.4 * span[0])])  # at least 2 m, not a thin strip
        c = (lo + hi) / 2
        lo, hi = c - want / 2, c + want / 2
        span = hi - lo
        self.margin, self.top = margin_px, top_px
        ppm = (width_px - 2 * margin_px) / span[0]
        h_px = span[1] * ppm
        if h_px > 1.1 * width_px:  # tall site: limit the height instead
            ppm *= 1.1 * width_px / h_px
        self.ppm = float(ppm)
        self.lo, self.hi = lo, hi
        self.W = int(math.ceil(span[0] * ppm)) + 2 * margin_px
        self.H = int(math.ceil(span[1] * ppm)) + top_px + margin_px

    def px(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.margin + (xy[:, 0] - self.lo[0]) * self.ppm, self.top + (self.hi[1] - xy[:, 1]) * self.ppm]
        )

    def near(self, xy, factor: float = 1.0) -> np.ndarray:
        """Boolean: points within ``factor`` canvas-spans of the canvas (safe to draw)."""
        p = self.px(xy)
        ok = np.all(np.isfinite(p), axis=1)
        lim = factor * max(self.W, self.H)
        return ok & (np.abs(p[:, 0] - self.W / 2) < lim) & (np.abs(p[:, 1] - self.H / 2) < lim)

    def canvas(self) -> np.ndarray:
        return np.full((self.H, self.W, 3), 255, np.uint8)


def _polyline(img, frame: _MapFrame, xy: np.ndarray, colour, thickness: int = 1, closed: bool = False) -> None:
    """Draw a world polyline, split where points are non-finite or far off the canvas."""
    cv2 = _cv2()
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if closed and len(xy):
        xy = np.vstack([xy, xy[:1]])
    ok = frame.near(xy, 2.0)
    p = frame.px(np.where(ok[:, None], xy, 0.0))
    run: list[tuple[int, int]] = []
    for k in range(len(xy) + 1):
        if k < len(xy) and ok[k]:
            run.append(_ip(p[k]))
            continue
        if len(run) >= 2:
            cv2.polylines(
                img, [np.array(run, np.int32).reshape(-1, 1, 2)], False, colour, thickness, cv2.LINE_AA, _SHIFT
            )
        run = []


def _draw_grid_and_scale(img, frame: _MapFrame, title: str) -> None:
    cv2 = _cv2()
    span = frame.hi - frame.lo
    step = _nice(span.max() / 8.0, "round")
    for axis in (0, 1):
        v = math.ceil(frame.lo[axis] / step) * step
        while v <= frame.hi[axis] + 1e-9:
            if axis == 0:
                a, b = frame.px([[v, frame.lo[1]], [v, frame.hi[1]]])
                cv2.line(img, _ip(a), _ip(b), _LIGHT, 1, cv2.LINE_AA, _SHIFT)
                _text(img, f"{v:g}", (a[0], frame.H - frame.margin + 16), scale=0.4, colour=(90, 90, 90), centre=True)
            else:
                a, b = frame.px([[frame.lo[0], v], [frame.hi[0], v]])
                cv2.line(img, _ip(a), _ip(b), _LIGHT, 1, cv2.LINE_AA, _SHIFT)
                _text(img, f"{v:g}", (frame.margin - 8 - 7 * len(f"{v:g}"), a[1] + 4), scale=0.4, colour=(90, 90, 90))
            v += step
    _text(img, "x (m)", (frame.W / 2, frame.H - frame.margin + 34), scale=0.45, colour=(60, 60, 60), centre=True)
    _text(img, "y (m)", (6, frame.top - 8), scale=0.45, colour=(60, 60, 60))
    # scale bar, bottom right inside the map
    L_m = _nice(span[0] / 5.0, "round")
    L = L_m * frame.ppm
    x1 = frame.W - frame.margin - 10
    y = frame.H - frame.margin - 14
    cv2.rectangle(img, (int(x1 - L - 8), y - 22), (x1 + 8, y + 8), _WHITE, -1)
    cv2.line(img, (int(round(x1 - L)), y), (x1, y), _BLACK, 3)
    for x in (int(round(x1 - L)), x1):
        cv2.line(img, (x, y - 6), (x, y + 6), _BLACK, 1)
    _text(img, f"{L_m:g} m", ((x1 - L + x1) / 2, y - 9), scale=0.45, centre=True)
    _text(img, title, (frame.margin, 22), scale=0.55)


def _arrow(img, a, b, colour, thickness=2) -> None:
    cv2 = _cv2()
    L = float(np.hypot(*(np.asarray(b) - np.asarray(a))))
    if L < 1.0:
        return
    cv2.arrowedLine(img, _ip(a), _ip(b), colour, thickness, cv2.LINE_AA, _SHIFT, min(0.4, 10.0 / L))
