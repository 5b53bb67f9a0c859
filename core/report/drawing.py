"""Drawing primitives of the report's figures (OpenCV and numpy only).

- a colour-blind-safe palette (Okabe & Ito 2008) and viridis for continuous values;
- :class:`Labels`, a label placer: every label is tried at candidate positions around its anchor
  (rings of growing radius, eight directions) and drawn at the first one whose box overlaps no
  label placed before and no reserved box (legend, colour bar, marks), with a leader line when it
  had to move away; the placed boxes are kept so tests can check that none overlap;
- :class:`Legend`, built from the marks actually drawn (one entry per kind of mark);
- :class:`MapFrame`, a top view (world XY metres, +X right, +Y up) with a metre grid, axis
  ticks in metres, a scale bar and a north-up note;
- :class:`Figure`, a finished image with its label boxes, legend entries and marks drawn.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence

    from ..hints import ArrayLike

#: Width of the floor-map and placement figures, px.
MAP_WIDTH_PX = 1000
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX
_SHIFT = 4  # sub-pixel bits for cv2 drawing
_WHITE = (255, 255, 255)
_BLACK = (0, 0, 0)
_GREY = (150, 150, 150)
_DARK = (70, 70, 70)
_LIGHT = (228, 228, 228)

#: Okabe-Ito colours, BGR (colour-blind safe).
OI_ORANGE = (0, 159, 230)
OI_SKY = (233, 180, 86)
OI_GREEN = (115, 158, 0)
OI_YELLOW = (66, 228, 240)
OI_BLUE = (178, 114, 0)
OI_VERMILLION = (0, 94, 213)
OI_PURPLE = (167, 121, 204)
OKABE_ITO = (OI_BLUE, OI_ORANGE, OI_GREEN, OI_VERMILLION, OI_PURPLE, OI_SKY, (0, 0, 0))
_RED = OI_VERMILLION  # residual arrows (kept name)
#: Traffic lights (HTML and figures): Okabe-Ito bluish green, orange, vermillion.
LIGHT_BGR = {"green": OI_GREEN, "amber": OI_ORANGE, "red": OI_VERMILLION}


def camera_colour(i: int) -> tuple[int, int, int]:
    """BGR colour of camera i (Okabe-Ito, cycled; labels tell cameras apart)."""
    return OKABE_ITO[i % (len(OKABE_ITO) - 1)]


def hex_colour(bgr: Sequence[int]) -> str:
    return f"#{bgr[2]:02x}{bgr[1]:02x}{bgr[0]:02x}"


def _cv2():
    import cv2

    return cv2


def _ip(xy) -> tuple[int, int]:
    """Canvas point (float px) -> cv2 fixed-point (shift = _SHIFT)."""
    return int(round(float(xy[0]) * (1 << _SHIFT))), int(round(float(xy[1]) * (1 << _SHIFT)))


def text_size(s: str, scale: float, thickness: int = 1) -> tuple[int, int, int]:
    """(width, height above the baseline, descent) px of ``s`` in the figures' font."""
    (w, h), base = _cv2().getTextSize(_ascii(s), _FONT, scale, thickness)
    return w, h, base


def _ascii(s: str) -> str:
    return str(s).replace("\u00b1", "+/-").replace("\u00d7", "x").encode("ascii", "replace").decode("ascii")


def _text(
    img, s: str, org, *, scale: float = 0.45, colour=_BLACK, thickness: int = 1, centre: bool = False, halo=False
) -> tuple[int, int, int, int]:
    """Draw text with its baseline at ``org`` (left, or centred); returns its box (x0, y0, x1, y1)."""
    cv2 = _cv2()
    s = _ascii(s)
    w, h, base = text_size(s, scale, thickness)
    x, y = int(round(org[0])), int(round(org[1]))
    if centre:
        x -= w // 2
    if halo:
        cv2.putText(img, s, (x, y), _FONT, scale, _WHITE, thickness + 3, cv2.LINE_AA)
    cv2.putText(img, s, (x, y), _FONT, scale, colour, thickness, cv2.LINE_AA)
    return x, y - h, x + w, y + base


def boxes_overlap(a: Sequence[float], b: Sequence[float], pad: float = 0.0) -> bool:
    return not (a[2] + pad <= b[0] or b[2] + pad <= a[0] or a[3] + pad <= b[1] or b[3] + pad <= a[1])


class Labels:
    """Places labels so that none overlaps another label or a reserved box (see the module docstring)."""

    RADII = (0, 6, 12, 20, 30, 44, 60, 80, 105, 135, 170, 210)
    DIRS = ((1, -1), (1, 1), (-1, -1), (-1, 1), (1, 0), (-1, 0), (0, -1), (0, 1))

    CELL = 48  # px: boxes are bucketed on this grid, so a test touches only its neighbours

    def __init__(self, size_wh: tuple[int, int], reserved: Iterable[Sequence[float]] = ()):
        self.W, self.H = int(size_wh[0]), int(size_wh[1])
        self.placed: list[tuple[str, tuple[int, int, int, int]]] = []
        self.reserved: list[tuple[int, int, int, int]] = []
        self.dropped: list[str] = []
        self._grid: dict[tuple[int, int], list[tuple[tuple[int, int, int, int], float]]] = {}
        for b in reserved:
            self.reserve(b)

    def _cells(self, box):
        c = self.CELL
        for i in range(int(box[0]) // c, int(box[2]) // c + 1):
            for j in range(int(box[1]) // c, int(box[3]) // c + 1):
                yield i, j

    def _add(self, box, pad: float) -> None:
        for k in self._cells(box):
            self._grid.setdefault(k, []).append((box, pad))

    def reserve_line(self, a: ArrayLike, b: ArrayLike, half: float = 3.0, spacing: float = 6.0) -> None:
        """Keep labels off the segment a-b (canvas px): small boxes along it."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(2, int(np.hypot(*(b - a)) // spacing) + 1)
        for t in np.linspace(0.0, 1.0, n):
            c = a + t * (b - a)
            self.reserve((c[0] - half, c[1] - half, c[0] + half, c[1] + half))

    def reserve(self, box: Sequence[float]) -> None:
        b = (int(round(box[0])), int(round(box[1])), int(round(box[2])), int(round(box[3])))
        self.reserved.append(b)
        self._add(b, 0.0)

    def free(self, box: Sequence[float]) -> bool:
        if box[0] < 1 or box[1] < 1 or box[2] > self.W - 1 or box[3] > self.H - 1:
            return False
        for k in self._cells(box):
            for other, pad in self._grid.get(k, ()):
                if boxes_overlap(box, other, pad):
                    return False
        return True

    def place(
        self,
        img: np.ndarray,
        s: str,
        anchor: Sequence[float],
        *,
        scale: float = 0.42,
        colour: tuple[int, int, int] = _BLACK,
        thickness: int = 1,
        leader_colour: tuple[int, int, int] | None = None,
        bg: bool = False,
    ) -> tuple[int, int, int, int] | None:
        """Draw ``s`` near ``anchor`` (canvas px) where it is free; returns its box (None: no room)."""
        cv2 = _cv2()
        w, h, base = text_size(s, scale, thickness)
        ax, ay = float(anchor[0]), float(anchor[1])
        cands = [(0, (0, 0))] + [(r, d) for r in self.RADII[1:] for d in self.DIRS]
        for r, (dx, dy) in cands:
            x0 = ax + dx * r if dx > 0 else ax - w - r if dx < 0 else ax - w / 2
            y1 = ay + dy * r + h if dy > 0 else ay - r if dy < 0 else ay + h / 2
            box = (int(round(x0)) - 1, int(round(y1 - h)) - 1, int(round(x0 + w)) + 1, int(round(y1 + base)) + 1)
            if not self.free(box):
                continue
            if r > self.RADII[2]:
                near = (min(max(ax, box[0]), box[2]), min(max(ay, box[1]), box[3]))
                cv2.line(
                    img,
                    (int(ax), int(ay)),
                    (int(near[0]), int(near[1])),
                    leader_colour or _GREY,
                    1,
                    cv2.LINE_AA,
                )
            if bg:  # a white label box (over dark tiles)
                cv2.rectangle(img, (box[0], box[1]), (box[2], box[3]), _WHITE, -1)
                cv2.rectangle(img, (box[0], box[1]), (box[2], box[3]), _GREY, 1)
            _text(img, s, (box[0] + 1, y1), scale=scale, colour=colour, thickness=thickness, halo=not bg)
            self.placed.append((s, box))
            self._add(box, 1.0)
            return box
        self.dropped.append(s)
        return None


@dataclass
class Legend:
    """Legend entries in the order first drawn: kind -> (label, draw function (img, x, y))."""

    entries: dict = field(default_factory=dict)

    def use(self, kind: str, label: str, swatch: Callable[[np.ndarray, int, int], object]) -> None:
        if kind not in self.entries:
            self.entries[kind] = (label, swatch)

    def size(self, scale: float = 0.42, max_w: int = 10_000) -> tuple[int, int]:
        rows = self._rows(scale, max_w)
        return (max((sum(w for w in r) for r in rows), default=0), 20 * len(rows) + 4)

    def _rows(self, scale, max_w):
        rows: list[list] = []
        cur: list = []
        x = 0
        for label, _ in self.entries.values():
            w = 30 + text_size(label, scale)[0] + 16
            if cur and x + w > max_w:
                rows.append(cur)
                cur, x = [], 0
            cur.append(w)
            x += w
        if cur:
            rows.append(cur)
        return rows

    def draw(self, img: np.ndarray, x0: int, y0: int, max_w: int, scale: float = 0.42) -> tuple[int, int, int, int]:
        """Draw the entries in rows from (x0, y0) (top left); returns the box used."""
        x, y, xmax = x0, y0, x0
        for label, swatch in self.entries.values():
            w = 30 + text_size(label, scale)[0] + 16
            if x > x0 and x + w > x0 + max_w:
                x, y = x0, y + 20
            swatch(img, x + 2, y + 10)
            _text(img, label, (x + 28, y + 15), scale=scale, colour=_DARK)
            x += w
            xmax = max(xmax, x)
        return x0, y0, xmax, y + 20

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(self.entries)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(v[0] for v in self.entries.values())


@dataclass(frozen=True, eq=False)
class Figure:
    """A finished figure.

    Attributes:
        image: (H, W, 3) uint8 BGR.
        caption: what it shows, with units and magnifications.
        labels: (text, box (x0, y0, x1, y1) px) of every placed label.
        legend: the legend's entry kinds.  marks: the kinds of mark drawn.
        photo: True when drawn over a photo (encoded as JPEG).
        dropped: labels that found no room (listed in the caption instead).
    """

    image: np.ndarray
    caption: str
    labels: tuple = ()
    legend: tuple[str, ...] = ()
    marks: frozenset = frozenset()
    photo: bool = False
    dropped: tuple[str, ...] = ()

    def encode(self) -> tuple[str, bytes]:
        """(MIME type, bytes): JPEG for photos, PNG otherwise."""
        cv2 = _cv2()
        if self.photo:
            ok, buf = cv2.imencode(".jpg", self.image, [cv2.IMWRITE_JPEG_QUALITY, 88])
            mime = "image/jpeg"
        else:
            ok, buf = cv2.imencode(".png", self.image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
            mime = "image/png"
        if not ok:
            raise RuntimeError("OpenCV could not encode a report figure")
        return mime, buf.tobytes()

    def data_uri(self) -> str:
        mime, data = self.encode()
        return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


def _nice(x: float, mode: str = "floor") -> float:
    """A 1-2-5 number near x (floor: the largest <= x; round: the nearest; ceil: the smallest >= x)."""
    if not x > 0 or not math.isfinite(x):
        return 1.0
    e = math.floor(math.log10(x))
    cands = [m * 10.0**k for k in (e - 1, e, e + 1) for m in (1, 2, 5)]
    if mode == "floor":
        return max(c for c in cands if c <= x * (1 + 1e-9))
    if mode == "ceil":
        return min(c for c in cands if c >= x * (1 - 1e-9))
    return min(cands, key=lambda c: abs(math.log(c / x)))


def _fmt_num(x: float) -> str:
    return f"{x:g}"


def ellipse_axes(cov2: np.ndarray) -> tuple[float, float, float]:
    """(semi-major, semi-minor, angle of the major axis from +x in degrees) of a 2x2 covariance's
    1-sigma ellipse (units of sqrt(cov))."""
    c = np.asarray(cov2, dtype=float).reshape(2, 2)
    c = (c + c.T) / 2
    w, v = np.linalg.eigh(c)
    w = np.sqrt(np.maximum(w, 0.0))
    return float(w[1]), float(w[0]), float(np.degrees(np.arctan2(v[1, 1], v[0, 1])))


def ellipse_points(centre_xy: ArrayLike, cov2: ArrayLike, scale: float, n: int = 48) -> np.ndarray:
    """(n, 2) points of the 1-sigma ellipse of ``cov2`` around ``centre_xy``, magnified ``scale``."""
    c = np.asarray(cov2, dtype=float).reshape(2, 2)
    w, v = np.linalg.eigh((c + c.T) / 2)
    t = np.linspace(0, 2 * np.pi, n)
    unit = np.column_stack([np.cos(t), np.sin(t)]) * np.sqrt(np.maximum(w, 0.0))
    return np.asarray(centre_xy, float) + scale * unit @ v.T


# ----------------------------------------------------------------------------- map frame
class MapFrame:
    """World XY (m) <-> canvas px of a top view: +X right, +Y up; margins hold the axes."""

    def __init__(
        self,
        xy_min: ArrayLike,
        xy_max: ArrayLike,
        width_px: int = MAP_WIDTH_PX,
        margin_px: int = 56,
        top_px: int = 40,
        bottom_px: int = 60,
        right_px: int = 20,
        max_aspect: float = 1.1,
        pad_m: float | None = None,
    ):
        lo, hi = np.asarray(xy_min, float), np.asarray(xy_max, float)
        span = np.maximum(hi - lo, 1e-6)
        pad = np.maximum(0.04 * span.max(), 0.3) if pad_m is None else pad_m
        lo, hi = lo - pad, hi + pad
        span = hi - lo
        want = np.maximum(span, [2.0, max(2.0, 0.35 * span[0])])
        c = (lo + hi) / 2
        lo, hi = c - want / 2, c + want / 2
        span = hi - lo
        self.margin, self.top, self.bottom, self.right = margin_px, top_px, bottom_px, right_px
        ppm = (width_px - margin_px - right_px) / span[0]
        h_px = span[1] * ppm
        if h_px > max_aspect * width_px:
            ppm *= max_aspect * width_px / h_px
        self.ppm = float(ppm)
        self.lo, self.hi = lo, hi
        self.W = int(math.ceil(span[0] * ppm)) + margin_px + right_px
        self.plot_h = int(math.ceil(span[1] * ppm))
        self.H = self.plot_h + top_px + bottom_px

    def px(self, xy: ArrayLike) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.margin + (xy[:, 0] - self.lo[0]) * self.ppm, self.top + (self.hi[1] - xy[:, 1]) * self.ppm]
        )

    def world(self, px: ArrayLike) -> np.ndarray:
        p = np.asarray(px, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.lo[0] + (p[:, 0] - self.margin) / self.ppm, self.hi[1] - (p[:, 1] - self.top) / self.ppm]
        )

    def near(self, xy: ArrayLike, factor: float = 1.0) -> np.ndarray:
        p = self.px(xy)
        ok = np.all(np.isfinite(p), axis=1)
        lim = factor * max(self.W, self.H)
        return ok & (np.abs(p[:, 0] - self.W / 2) < lim) & (np.abs(p[:, 1] - self.H / 2) < lim)

    def canvas(self) -> np.ndarray:
        return np.full((self.H, self.W, 3), 255, np.uint8)

    @property
    def plot_box(self) -> tuple[int, int, int, int]:
        return self.margin, self.top, self.W - self.right, self.top + self.plot_h


def _polyline(img, frame: MapFrame, xy: np.ndarray, colour, thickness: int = 1, closed: bool = False) -> None:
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


def polylines(
    img: np.ndarray,
    frame: MapFrame,
    shapes: Iterable[np.ndarray],
    colour: tuple[int, int, int],
    thickness: int = 1,
    closed: bool = True,
) -> None:
    """Draw many world polylines (each (N, 2), finite and near the canvas) in one OpenCV call."""
    cv2 = _cv2()
    shapes = [np.asarray(xy, dtype=float).reshape(-1, 2) for xy in shapes]
    shapes = [xy for xy in shapes if len(xy) >= 2]
    if not shapes:
        return
    lens = np.array([len(xy) for xy in shapes])
    allp = np.vstack(shapes)
    ok = frame.near(allp, 2.0)
    px = np.round(frame.px(np.where(ok[:, None], allp, 0.0)) * (1 << _SHIFT)).astype(np.int32)
    ends = np.cumsum(lens)
    pts = [px[e - n : e].reshape(-1, 1, 2) for n, e in zip(lens, ends) if ok[e - n : e].all()]
    if pts:
        cv2.polylines(img, pts, closed, colour, thickness, cv2.LINE_AA, _SHIFT)


def ellipses_points(centres_xy: ArrayLike, covs: ArrayLike, scale: float, n: int = 36) -> np.ndarray:
    """(P, n, 2) 1-sigma ellipses of covariances ``covs`` (P, 2, 2) around ``centres_xy`` (P, 2), magnified."""
    c = np.asarray(covs, dtype=float).reshape(-1, 2, 2)
    w, v = np.linalg.eigh((c + np.swapaxes(c, 1, 2)) / 2)
    t = np.linspace(0, 2 * np.pi, n)
    unit = np.stack([np.cos(t), np.sin(t)], axis=1)  # (n, 2)
    pts = np.einsum("nk,pk,pjk->pnj", unit, np.sqrt(np.maximum(w, 0.0)), v)
    return np.asarray(centres_xy, float).reshape(-1, 1, 2) + scale * pts


def draw_axes(img: np.ndarray, frame: MapFrame, labels: Labels | None = None, grid: bool = True) -> None:
    """Metre grid, tick labels in the margins (x below, y left), axis names and a scale bar."""
    cv2 = _cv2()
    x0, y0, x1, y1 = frame.plot_box
    span = frame.hi - frame.lo
    tick = _nice(span.max() / 8.0, "round")
    for axis in (0, 1):
        v = math.ceil(frame.lo[axis] / tick) * tick
        while v <= frame.hi[axis] + 1e-9:
            s = f"{v:g}"
            if axis == 0:
                a, b = frame.px([[v, frame.lo[1]], [v, frame.hi[1]]])
                if grid:
                    cv2.line(img, _ip(a), _ip(b), _LIGHT, 1, cv2.LINE_AA, _SHIFT)
                cv2.line(img, (int(a[0]), y1), (int(a[0]), y1 + 5), _DARK, 1)
                _text(img, s, (a[0], y1 + 19), scale=0.42, colour=_DARK, centre=True)
            else:
                a, b = frame.px([[frame.lo[0], v], [frame.hi[0], v]])
                if grid:
                    cv2.line(img, _ip(a), _ip(b), _LIGHT, 1, cv2.LINE_AA, _SHIFT)
                cv2.line(img, (x0 - 5, int(a[1])), (x0, int(a[1])), _DARK, 1)
                w = text_size(s, 0.42)[0]
                _text(img, s, (x0 - 8 - w, a[1] + 5), scale=0.42, colour=_DARK)
            v += tick
    cv2.rectangle(img, (x0, y0), (x1, y1), _GREY, 1)
    _text(img, "x (m)", ((x0 + x1) / 2, y1 + 38), scale=0.45, colour=_DARK, centre=True)
    _text(img, "y (m)", (4, y0 - 8), scale=0.45, colour=_DARK)
    # scale bar, bottom right inside the plot
    L_m = _nice(span[0] / 6.0, "round")
    L = L_m * frame.ppm
    xr = x1 - 12
    yb = y1 - 12
    box = (int(xr - L - 8), yb - 24, xr + 8, yb + 8)
    cv2.rectangle(img, box[:2], box[2:], _WHITE, -1)
    cv2.line(img, (int(round(xr - L)), yb), (xr, yb), _BLACK, 3)
    for x in (int(round(xr - L)), xr):
        cv2.line(img, (x, yb - 6), (x, yb + 6), _BLACK, 1)
    _text(img, f"{L_m:g} m", (xr - L / 2, yb - 9), scale=0.45, centre=True)
    if labels is not None:
        labels.reserve(box)


def colour_bar(
    img: np.ndarray,
    x0: int,
    y0: int,
    w: int,
    vmax: float,
    title: str,
    cmap: int | None = None,
    mark: float | None = None,
    mark_label: str = "",
    reverse: bool = False,
) -> tuple:
    """A horizontal viridis colour bar 0..vmax with 1-2-5 ticks (and a marked value); returns its box."""
    cv2 = _cv2()
    cmap = cv2.COLORMAP_VIRIDIS if cmap is None else cmap
    ramp = cv2.applyColorMap(np.linspace(0, 255, max(w, 2)).astype(np.uint8)[None], cmap)
    if reverse:  # bright at 0 (e.g. an error: small is good)
        ramp = ramp[:, ::-1]
    img[y0 : y0 + 14, x0 : x0 + w] = np.repeat(ramp, 14, axis=0)
    cv2.rectangle(img, (x0, y0), (x0 + w, y0 + 14), _DARK, 1)
    tick = _nice(vmax / 5.0, "round")
    v = 0.0
    while v <= vmax + 1e-9:
        x = x0 + int(round(v / vmax * w))
        cv2.line(img, (x, y0 + 14), (x, y0 + 19), _DARK, 1)
        _text(img, f"{v:g}", (x, y0 + 33), scale=0.4, colour=_DARK, centre=True)
        v += tick
    if mark is not None and 0 < mark <= vmax:
        x = x0 + int(round(mark / vmax * w))
        cv2.line(img, (x, y0 - 3), (x, y0 + 17), _BLACK, 3)
        title = f"{title}; bar: {mark_label}"
    _text(img, title, (x0, y0 - 6), scale=0.42, colour=_DARK)
    return x0 - 12, y0 - 22, x0 + w + 16, y0 + 38


def _arrow(img, a, b, colour, thickness=2) -> None:
    cv2 = _cv2()
    L = float(np.hypot(*(np.asarray(b) - np.asarray(a))))
    if L < 1.0:
        return
    cv2.arrowedLine(img, _ip(a), _ip(b), colour, thickness, cv2.LINE_AA, _SHIFT, min(0.4, 10.0 / L))
