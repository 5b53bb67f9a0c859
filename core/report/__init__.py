"""The calibration report: one HTML page with PNG figures, readable without knowing the code.

:func:`write_report` writes ``OUT/report.html`` and its figures in ``OUT/report_files/`` (relative
links, so the folder can be moved or zipped). Every file is written atomically. Figures are
drawn with OpenCV and numpy only. Sections, in order:

1. Summary: cameras solved / failed, overall RMS reprojection error, solver, run time and, when
   ground truth is given, the world error.
2. Cameras: per camera f (mm), kappa1 (mm^-2), principal point (px), centre (m) with their
   a-posteriori standard deviations, RMS and max residual (px), number of dots.
3. What failed and why: the error sentence of every failed camera (it says what to change).
4. Residuals: per camera, every dot at its image position with its residual (observed minus
   predicted) magnified into a vector (Pedersini, Sarti & Tubaro 1999, Fig. 6). Random arrows
   mean noise; arrows that turn together mean a model error (wrong kappa1, moved tile, ...).
5. Floor map: all dots back-projected through their camera onto the floor z = 0
   (:meth:`TsaiCamera.backproject_to_plane`), coloured by camera, with camera centres, viewing
   directions, image footprints, a metre grid and a scale bar (Olsen & Hoover 2001, Fig. 12);
   the site's floor and walls when given.
6. Tile placements: the joint solve's per-placement corrections (mm) and loop closure, when given.
7. Predicted vs achieved accuracy: with ground truth, each camera's centre error against its
   predicted standard deviation and the world back-projection error; with only a prediction,
   predicted against a-posteriori standard deviations.
8. Conventions used in the numbers.

Optional inputs are plain data, so other solvers can feed the report (all may be None):

``run``
    :class:`core.pipeline.PipelineRun`: gives each camera's dots and residuals (sections 4, 5).
``truth``
    ``{camera name: TsaiCamera}`` (the true cameras), or ``{"cameras": {name: TsaiCamera},
    "points_world_m": {name: (N, 3) true dot positions, m}, "placements": {id: {"corner_m": [x, y],
    "yaw_deg": yaw}} or [Placement]}``. The world error of a camera is measured by projecting the
    true dot positions through the TRUE camera (their true image positions), back-projecting those
    pixels through the ESTIMATED camera onto the dots' plane and comparing with the true
    positions. Without true dot positions, the run's dot positions (the survey's nominal ones) are
    used, else a 9 x 7 grid of floor points seen by the true camera.
``predicted``
    ``{camera name: {"position_m": [sx, sy, sz] (std, m), "f_mm": std, "kappa1_per_mm2": std}}``
    (the result's ``std`` block layout; a value may also be a camera entry holding ``std``), or a
    result-like ``{"cameras": [{"name", "std"}]}``. Default: the result's a-posteriori std.
``network``
    Outputs of a joint (network) solve: ``"placements"``: [{``id``, ``corner_m``, ``yaw_deg``,
    ``kind``, ``correction_mm`` ([dx, dy] world axes, or a number), ``correction_yaw_deg``,
    ``std_m`` or ``std_mm`` (number or [sx, sy]), ``std_yaw_deg``}] merged by id over the result's
    ``placements``; ``"loop_closure"``: a number (mm) or a {name: value} mapping (e.g.
    ``{"misfit_mm": [dx, dy], "std_mm": s, "n_adjoinments": n}``); ``"residuals_px"`` /
    ``"points_px"``: {camera name: (N, 2)} residuals and dots after the joint solve; ``"summary"``:
    {name: value} extra figures.
``site``
    :class:`core.plan.site.Site` or a site dict (``floor_m``, ``walls_m``, ``cameras`` with
    ``name`` / ``position_m``): drawn on the floor map (planned cameras as hollow squares).
"""

from __future__ import annotations

import colorsys
import dataclasses
import datetime
import html
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry.camera_model import TsaiCamera
from ..io.survey import RESULT_FORMAT, atomic_write_bytes, atomic_write_text, load_result
from ..sim.scoring import world_errors_mm as _world_errors_mm
from ..target import DominoTarget, yaw_matrix

#: Folder (inside the output folder) holding the report's figures.
REPORT_FILES_DIR = "report_files"
#: Width of the floor-map and placement figures, px.
MAP_WIDTH_PX = 1000
#: Largest width of a residual figure, px (larger photos are drawn scaled down).
RESIDUAL_MAX_WIDTH_PX = 800
#: The longest residual vector is drawn about this fraction of the image diagonal.
RESIDUAL_ARROW_FRACTION = 0.07

_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX
_SHIFT = 4  # sub-pixel bits for cv2 drawing
_WHITE = (255, 255, 255)
_BLACK = (0, 0, 0)
_GREY = (150, 150, 150)
_LIGHT = (228, 228, 228)
_RED = (40, 40, 210)


# ----------------------------------------------------------------------------- gathered data
@dataclass(frozen=True, eq=False)
class _Cam:
    """One camera as the report sees it."""

    name: str
    status: str
    error: str | None
    entry: dict
    colour_bgr: tuple[int, int, int]
    camera: TsaiCamera | None = None
    points_px: np.ndarray | None = None  # (N, 2) observed dots
    residuals_px: np.ndarray | None = None  # (N, 2) observed minus predicted
    residual_source: str = ""
    figure: str | None = None  # residual PNG, relative to the report


@dataclass(frozen=True, eq=False)
class _Truth:
    cameras: dict = field(default_factory=dict)
    points_world_m: dict = field(default_factory=dict)
    placements: dict = field(default_factory=dict)


def _colour(i: int) -> tuple[int, int, int]:
    """Distinct, print-friendly BGR colour for camera i (golden-ratio hues)."""
    h = (0.07 + i * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.85, 0.80)
    return int(b * 255), int(g * 255), int(r * 255)


def _hex(bgr) -> str:
    return f"#{bgr[2]:02x}{bgr[1]:02x}{bgr[0]:02x}"


def _finite(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


def _vec(v, n: int) -> np.ndarray | None:
    """A finite (n,) float array, or None."""
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        return None
    return a if a.size == n and np.all(np.isfinite(a)) else None


def _pts(v, dim: int) -> np.ndarray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.size % dim:
        raise InputError(f"expected an (N, {dim}) array, got shape {a.shape}")
    return a.reshape(-1, dim)


def _safe_name(name: str, used: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.-]", "_", name)[:60] or "camera"
    s, k = base, 2
    while s.lower() in used:
        s, k = f"{base}_{k}", k + 1
    used.add(s.lower())
    return s


def _gather_cameras(result: dict, run, network: Mapping | None) -> list[_Cam]:
    outcomes = {o.name: o for o in (run.cameras if run is not None else ())}
    net_res = dict((network or {}).get("residuals_px") or {})
    net_pts = dict((network or {}).get("points_px") or {})
    cams = []
    for i, c in enumerate(result.get("cameras") or []):
        if not isinstance(c, Mapping):
            raise InputError("must be a JSON object {...}", path="<result>", field=f"cameras[{i}]")
        name = str(c.get("name", f"camera {i}"))
        status = str(c.get("status", "failed"))
        camera = None
        if status == "ok":
            try:
                camera = TsaiCamera.from_dict(c)
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(
                    f"is not a valid calibrated camera ({exc})", path="<result>", field=f"cameras[{i}]"
                ) from None
        pts = res = None
        source = ""
        o = outcomes.get(name)
        if camera is not None and name in net_res:
            res = _pts(net_res[name], 2)
            pts = _pts(net_pts.get(name), 2)
            if pts is None and o is not None and o.correspondences is not None:
                pts = np.asarray(o.correspondences.points_px, dtype=float).reshape(-1, 2)
            source = "after the joint solve"
            if pts is None or len(pts) != len(res):
                pts = res = None
        elif camera is not None and o is not None and o.correspondences is not None:
            corr = o.correspondences
            pts = np.asarray(corr.points_px, dtype=float).reshape(-1, 2)
            tsai = o.tsai
            if tsai is not None and o.camera is tsai.camera and len(tsai.residuals_px) == len(pts):
                res = np.asarray(tsai.residuals_px, dtype=float).reshape(-1, 2)
                source = "of the per-camera Tsai solve"
            else:
                res = pts - camera.project(np.asarray(corr.points_world_m, dtype=float))
                source = "of the final camera against the survey's dot positions"
        cams.append(_Cam(name, status, c.get("error"), dict(c), _colour(i), camera, pts, res, source))
    return cams


def _gather_truth(truth) -> _Truth:
    if truth is None:
        return _Truth()
    if not isinstance(truth, Mapping):
        raise InputError("truth must be {camera name: TsaiCamera} or {'cameras': {...}, 'points_world_m': {...}}")
    if isinstance(truth.get("cameras"), Mapping):
        cams = dict(truth["cameras"])
        pts = {k: _pts(v, 3) for k, v in dict(truth.get("points_world_m") or {}).items()}
        pl_raw = truth.get("placements") or {}
    else:
        cams, pts, pl_raw = dict(truth), {}, {}
    for k, v in cams.items():
        if not isinstance(v, TsaiCamera):
            raise InputError(f"truth camera {k!r} must be a TsaiCamera, got {type(v).__name__}")
    placements = {}
    items = pl_raw.items() if isinstance(pl_raw, Mapping) else ((getattr(p, "id", None), p) for p in pl_raw)
    for pid, p in items:
        corner = _vec(p.get("corner_m") if isinstance(p, Mapping) else getattr(p, "corner_m", None), 2)
        yaw = p.get("yaw_deg", 0.0) if isinstance(p, Mapping) else getattr(p, "yaw_deg", 0.0)
        if pid is not None and corner is not None:
            placements[str(pid)] = (corner, float(yaw))
    return _Truth(cams, pts, placements)


def _gather_predicted(predicted) -> dict[str, dict]:
    if predicted is None:
        return {}
    if not isinstance(predicted, Mapping):
        raise InputError("predicted must be {camera name: std dict} or {'cameras': [{'name', 'std'}]}")
    if isinstance(predicted.get("cameras"), list):
        return {str(c.get("name")): dict(c.get("std") or {}) for c in predicted["cameras"] if isinstance(c, Mapping)}
    out = {}
    for k, v in predicted.items():
        if isinstance(v, Mapping):
            out[str(k)] = dict(v.get("std")) if isinstance(v.get("std"), Mapping) else dict(v)
    return out


def _gather_placements(result: dict, network: Mapping | None, run) -> list[dict]:
    by_id: dict[str, dict] = {}
    order: list[str] = []
    for src in (result.get("placements") or [], (network or {}).get("placements") or []):
        for p in src:
            if not isinstance(p, Mapping) or p.get("id") is None:
                continue
            pid = str(p["id"])
            if pid not in by_id:
                by_id[pid] = {}
                order.append(pid)
            by_id[pid].update(p)
    kinds = {}
    if run is not None and getattr(run, "survey", None) is not None:
        kinds = {p.id: p.kind for p in run.survey.placements}
    out = []
    for pid in order:
        p = by_id[pid]
        p.setdefault("kind", kinds.get(pid, "dotted"))
        out.append(p)
    return out


def _site_parts(site) -> tuple[np.ndarray | None, np.ndarray, list[tuple[str, np.ndarray]]]:
    """(floor polygon (N, 2) or None, walls (K, 2, 2), [(planned camera name, position (3,))])."""
    if site is None:
        return None, np.zeros((0, 2, 2)), []
    get = site.get if isinstance(site, Mapping) else (lambda k, d=None: getattr(site, k, d))
    floor = get("floor_m", None)
    floor = None if floor is None or len(floor) == 0 else np.asarray(floor, dtype=float).reshape(-1, 2)
    walls = get("walls_m", None)
    walls = (
        np.zeros((0, 2, 2)) if walls is None or len(walls) == 0 else np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    )
    planned = []
    for c in get("cameras", None) or ():
        name = c.get("name") if isinstance(c, Mapping) else getattr(c, "name", None)
        pos = _vec(c.get("position_m") if isinstance(c, Mapping) else getattr(c, "position_m", None), 3)
        if name is not None and pos is not None:
            planned.append((str(name), pos))
    return floor, walls, planned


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


# ----------------------------------------------------------------------------- residual figure
def _residual_figure(cam: _Cam) -> np.ndarray:
    """Pedersini-style residual vector field of one camera (BGR image)."""
    cv2 = _cv2()
    w, h = cam.camera.image_size_wh
    s = min(1.0, RESIDUAL_MAX_WIDTH_PX / w)
    if w * s < 400:
        s = 400.0 / w
    top, bottom, side = 30, 46, 12
    W, H = int(math.ceil(w * s)) + 2 * side, int(math.ceil(h * s)) + top + bottom
    img = np.full((H, W, 3), 255, np.uint8)

    def to_canvas(uv):
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return np.column_stack([side + (uv[:, 0] + 0.5) * s, top + (uv[:, 1] + 0.5) * s])

    cv2.rectangle(img, (side, top), (side + int(round(w * s)), top + int(round(h * s))), _GREY, 1, cv2.LINE_AA)
    pp = to_canvas(cam.camera.principal_point_px)[0]
    cv2.drawMarker(img, (int(round(pp[0])), int(round(pp[1]))), _GREY, cv2.MARKER_CROSS, 12, 1, cv2.LINE_AA)
    pts, res = cam.points_px, cam.residuals_px
    norms = np.hypot(res[:, 0], res[:, 1]) if res is not None and len(res) else np.zeros(0)
    rmax = float(np.max(norms)) if norms.size else 0.0
    diag_canvas = math.hypot(w, h) * s
    if rmax > 1e-9:
        mag = _nice(RESIDUAL_ARROW_FRACTION * diag_canvas / (rmax * s), "floor")
    else:
        mag = 1.0
    P = to_canvas(pts)
    for k in range(len(P)):
        cv2.circle(img, _ip(P[k]), 3 << _SHIFT, (90, 90, 90), 1, cv2.LINE_AA, _SHIFT)
    for k in range(len(P)):
        if norms[k] * mag * s < 0.5:
            continue
        tip = P[k] + res[k] * mag * s
        cv2.arrowedLine(img, _ip(P[k]), _ip(tip), _RED, 1, cv2.LINE_AA, _SHIFT, min(0.35, 6.0 / (norms[k] * mag * s)))
    rms = float(np.sqrt(np.mean(norms**2))) if norms.size else float("nan")
    _text(img, f"{cam.name}: {len(P)} dots, RMS {rms:.3f} px, max {rmax:.3f} px", (side, 20), scale=0.5)
    y = H - bottom + 28
    if rmax > 1e-9:
        bar_px = _nice(rmax, "round")
        L = bar_px * mag * s
        x0 = side + 4
        cv2.line(img, (x0, y), (int(round(x0 + L)), y), _RED, 2, cv2.LINE_AA)
        cv2.line(img, (x0, y - 5), (x0, y + 5), _RED, 1)
        cv2.line(img, (int(round(x0 + L)), y - 5), (int(round(x0 + L)), y + 5), _RED, 1)
        _text(img, f"= {_fmt_num(bar_px)} px residual (vectors magnified x{_fmt_num(mag)})", (x0 + L + 8, y + 5))
    else:
        _text(img, "all residuals below 1e-9 px (nothing to draw)", (side + 4, y + 5))
    _text(img, "+ principal point", (W - 150, y + 5), colour=(110, 110, 110))
    return img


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


def _look_at_xy(cam: TsaiCamera) -> np.ndarray | None:
    """Where the optical axis meets the floor (2,), or None when it points above the horizon."""
    hit = cam.backproject_to_plane(np.array([cam.principal_point_px]), 0.0)[0]
    return hit[:2] if np.all(np.isfinite(hit)) else None


def _axis_end_xy(cam: TsaiCamera, length_m: float = 1.0) -> np.ndarray:
    """XY (2,) ``length_m`` from the camera along the horizontal part of its optical axis."""
    axis = cam.R_cam_world[2, :2]
    n = float(np.linalg.norm(axis))
    return cam.position_m[:2] + (axis / n if n > 1e-9 else np.zeros(2)) * length_m


def _footprint_xy(cam: TsaiCamera, n: int = 40) -> np.ndarray:
    """The image border back-projected onto the floor (M, 2); NaN where the ray misses it."""
    w, h = cam.image_size_wh
    u = np.linspace(-0.5, w - 0.5, n)
    v = np.linspace(-0.5, h - 0.5, n)
    border = np.vstack(
        [
            np.column_stack([u, np.full(n, -0.5)]),
            np.column_stack([np.full(n, w - 0.5), v]),
            np.column_stack([u[::-1], np.full(n, h - 0.5)]),
            np.column_stack([np.full(n, -0.5), v[::-1]]),
        ]
    )
    return cam.backproject_to_plane(border, 0.0)[:, :2]


def _floor_dots(c: _Cam) -> np.ndarray:
    if c.camera is None or c.points_px is None or not len(c.points_px):
        return np.zeros((0, 2))
    xy = c.camera.backproject_to_plane(c.points_px, 0.0)[:, :2]
    return xy[np.all(np.isfinite(xy), axis=1)]


def _placement_outline(p: Mapping, target: DominoTarget) -> np.ndarray | None:
    corner = _vec(p.get("corner_m"), 2)
    if corner is None:
        return None
    kind = p.get("kind", "dotted")
    try:
        L, W = target.tile_size_m(kind)
    except (KeyError, ValueError):
        L, W = target.tile_length_m, target.tile_width_m
    yaw = float(p.get("yaw_deg") or 0.0)
    return np.array([[0, 0], [L, 0], [L, W], [0, W]], float) @ yaw_matrix(yaw).T + corner


def _map_extent(cams: Sequence[_Cam], floor, walls, planned, outlines) -> tuple[np.ndarray, np.ndarray] | None:
    pts = []
    for c in cams:
        if c.camera is None:
            continue
        pos = c.camera.position_m[:2]
        pts.append(pos[None])
        d = _floor_dots(c)
        if len(d):
            pts.append(d)
        look = _look_at_xy(c.camera)
        if look is not None:
            reach = 1.5 * np.linalg.norm(look - pos) + 0.5
        else:
            look, reach = _axis_end_xy(c.camera), 2.0
        pts.append(look[None])
        fp = _footprint_xy(c.camera)
        fp = fp[np.all(np.isfinite(fp), axis=1)]
        if len(fp):
            pts.append(fp[np.linalg.norm(fp - pos, axis=1) <= reach])
    if floor is not None:
        pts.append(floor)
    if len(walls):
        pts.append(walls.reshape(-1, 2))
    for _, pos in planned:
        pts.append(pos[None, :2])
    for o in outlines:
        pts.append(o)
    pts = [p for p in pts if len(p)]
    if not pts:
        return None
    allp = np.vstack(pts)
    return allp.min(axis=0), allp.max(axis=0)


def _arrow(img, a, b, colour, thickness=2) -> None:
    cv2 = _cv2()
    L = float(np.hypot(*(np.asarray(b) - np.asarray(a))))
    if L < 1.0:
        return
    cv2.arrowedLine(img, _ip(a), _ip(b), colour, thickness, cv2.LINE_AA, _SHIFT, min(0.4, 10.0 / L))


def _floor_map_figure(
    cams: Sequence[_Cam], site, placements: Sequence[dict], target: DominoTarget
) -> np.ndarray | None:
    cv2 = _cv2()
    floor, walls, planned = _site_parts(site)
    outlines = [o for o in (_placement_outline(p, target) for p in placements) if o is not None]
    ext = _map_extent(cams, floor, walls, planned, outlines)
    if ext is None:
        return None
    frame = _MapFrame(*ext)
    img = frame.canvas()
    if floor is not None:
        poly = np.array([_ip(p) for p in frame.px(floor)], np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(img, [poly], (246, 246, 240), cv2.LINE_AA, _SHIFT)
    _draw_grid_and_scale(img, frame, "Floor map: dots back-projected onto z = 0, coloured by camera (top view)")
    if floor is not None:
        _polyline(img, frame, floor, (80, 80, 80), 2, closed=True)
    for o in outlines:
        _polyline(img, frame, o, (170, 200, 215), 1, closed=True)
    for seg in walls:
        _polyline(img, frame, seg, (30, 30, 30), 4)
    ok = [c for c in cams if c.camera is not None]
    for c in ok:
        _polyline(img, frame, _footprint_xy(c.camera), tuple(int(0.35 * v + 165) for v in c.colour_bgr), 1, closed=True)
    for c in ok:
        d = _floor_dots(c)
        for p in frame.px(d):
            cv2.circle(img, _ip(p), 3 << _SHIFT, c.colour_bgr, -1, cv2.LINE_AA, _SHIFT)
    calibrated = {c.name: c.camera.position_m for c in ok}
    for name, pos in planned:
        p = frame.px(pos[None, :2])[0]
        cv2.rectangle(img, _ip(p - 5), _ip(p + 5), (110, 110, 110), 1, cv2.LINE_AA, _SHIFT)
        if name in calibrated:
            q = frame.px(calibrated[name][None, :2])[0]
            cv2.line(img, _ip(p), _ip(q), (110, 110, 110), 1, cv2.LINE_AA, _SHIFT)
        else:
            _text(img, f"{name} (planned)", (p[0] + 8, p[1] + 14), scale=0.38, colour=(110, 110, 110))
    for c in ok:
        pos = c.camera.position_m
        p = frame.px(pos[None, :2])[0]
        look = _look_at_xy(c.camera)
        if look is None:  # looks above the horizon: 1 m along the axis
            look = _axis_end_xy(c.camera)
        _arrow(img, p, frame.px(look[None])[0], c.colour_bgr, 2)
        cv2.circle(img, _ip(p), 7 << _SHIFT, c.colour_bgr, -1, cv2.LINE_AA, _SHIFT)
        cv2.circle(img, _ip(p), 7 << _SHIFT, _BLACK, 1, cv2.LINE_AA, _SHIFT)
        _text(img, f"{c.name} ({pos[2]:.2f} m)", (p[0] + 10, p[1] - 8), scale=0.42, colour=_BLACK)
    # legend
    y = frame.H - 12
    x = frame.margin
    items = [("camera centre (height)", "cam"), ("viewing direction", "arrow")]
    if any(len(_floor_dots(c)) for c in ok):
        items.append(("dots seen", "dot"))
    if ok:
        items.append(("image footprint", "foot"))
    if not ok:
        items = []
    if planned:
        items.append(("planned camera", "plan"))
    if len(walls):
        items.append(("wall", "wall"))
    for label, kind in items:
        if kind == "cam":
            cv2.circle(img, (x + 6, y - 4), 6, (60, 60, 60), -1, cv2.LINE_AA)
        elif kind == "arrow":
            cv2.arrowedLine(img, (x, y - 4), (x + 18, y - 4), (60, 60, 60), 2, cv2.LINE_AA, 0, 0.4)
        elif kind == "dot":
            cv2.circle(img, (x + 6, y - 4), 3, (60, 60, 60), -1, cv2.LINE_AA)
        elif kind == "foot":
            cv2.rectangle(img, (x, y - 10), (x + 16, y + 2), (150, 150, 150), 1)
        elif kind == "plan":
            cv2.rectangle(img, (x + 1, y - 9), (x + 11, y + 1), (110, 110, 110), 1)
        elif kind == "wall":
            cv2.line(img, (x, y - 4), (x + 18, y - 4), (30, 30, 30), 4)
        _text(img, label, (x + 24, y), scale=0.4, colour=(60, 60, 60))
        x += 24 + 8 * len(label) + 18
    return img


def _correction_xy_mm(p: Mapping) -> np.ndarray | None:
    return _vec(p.get("correction_mm"), 2)


def _placement_figure(placements: Sequence[dict], target: DominoTarget) -> np.ndarray | None:
    cv2 = _cv2()
    outlines = [(p, _placement_outline(p, target)) for p in placements]
    outlines = [(p, o) for p, o in outlines if o is not None]
    corr = [(p, o, _correction_xy_mm(p)) for p, o in outlines]
    corr = [(p, o, c) for p, o, c in corr if c is not None]
    if not corr:
        return None
    allp = np.vstack([o for _, o in outlines])
    frame = _MapFrame(allp.min(axis=0), allp.max(axis=0))
    img = frame.canvas()
    cmax = max(float(np.hypot(*c)) for _, _, c in corr)
    mag = _nice(0.6 * min(target.tile_length_m, target.tile_width_m) / (cmax / 1000.0), "floor") if cmax > 0 else 1.0
    _draw_grid_and_scale(img, frame, f"Tile placement corrections (solved minus nominal), magnified x{mag:g}")
    for _, o in outlines:
        _polyline(img, frame, o, (120, 150, 170), 1, closed=True)
    for p, o, c in corr:
        centre = o.mean(axis=0)
        a = frame.px(centre[None])[0]
        b = frame.px((centre + c / 1000.0 * mag)[None])[0]
        cv2.circle(img, _ip(a), 2 << _SHIFT, _BLACK, -1, cv2.LINE_AA, _SHIFT)
        _arrow(img, a, b, _RED, 2)
        o_px = frame.px(o)
        _text(img, str(p["id"]), (o_px[:, 0].min() + 4, o_px[:, 1].min() + 14), scale=0.38, colour=(80, 80, 80))
    bar_mm = _nice(cmax, "round") if cmax > 0 else 1.0
    L = bar_mm / 1000.0 * mag * frame.ppm
    y = frame.H - 16
    x0 = frame.margin
    cv2.line(img, (x0, y), (int(round(x0 + L)), y), _RED, 3)
    _text(img, f"= {bar_mm:g} mm correction (arrows magnified x{mag:g})", (x0 + L + 8, y + 5), scale=0.45)
    return img


# ----------------------------------------------------------------------------- numbers
def _truth_points(c: _Cam, truth: _Truth, run) -> tuple[np.ndarray | None, str]:
    if c.name in truth.points_world_m and truth.points_world_m[c.name] is not None:
        return truth.points_world_m[c.name], "true dot positions"
    if run is not None:
        for o in run.cameras:
            if o.name == c.name and o.correspondences is not None:
                return np.asarray(o.correspondences.points_world_m, float).reshape(-1, 3), "survey dot positions"
    true = truth.cameras.get(c.name)
    if true is None:
        return None, ""
    w, h = true.image_size_wh
    uu, vv = np.meshgrid(np.linspace(0.05 * w, 0.95 * w, 9), np.linspace(0.05 * h, 0.95 * h, 7))
    W = true.backproject_to_plane(np.column_stack([uu.ravel(), vv.ravel()]), 0.0)
    return W[np.all(np.isfinite(W), axis=1)], "floor points seen by the true camera"


def _std_pos_m(std: Mapping | None) -> np.ndarray | None:
    return _vec((std or {}).get("position_m"), 3)


def _std_scalar(std: Mapping | None, key: str) -> float | None:
    v = (std or {}).get(key)
    return float(v) if _finite(v) else None


@dataclass(frozen=True)
class _Accuracy:
    name: str
    centre_err_m: np.ndarray | None
    pos_std_m: np.ndarray | None
    f_err_mm: float | None
    f_std_mm: float | None
    k_err: float | None
    k_std: float | None
    world_err_mm: np.ndarray
    world_source: str


def _accuracy(cams: Sequence[_Cam], truth: _Truth, predicted: dict, run) -> list[_Accuracy]:
    out = []
    for c in cams:
        true = truth.cameras.get(c.name)
        if c.camera is None or true is None:
            continue
        std = predicted.get(c.name, c.entry.get("std") or {})
        W, src = _truth_points(c, truth, run)
        we = _world_errors_mm(c.camera, true, W) if W is not None and len(W) else np.zeros(0)
        out.append(
            _Accuracy(
                c.name,
                c.camera.position_m - true.position_m,
                _std_pos_m(std),
                c.camera.f_mm - true.f_mm,
                _std_scalar(std, "f_mm"),
                c.camera.kappa1_per_mm2 - true.kappa1_per_mm2,
                _std_scalar(std, "kappa1_per_mm2"),
                we,
                src,
            )
        )
    return out


# ----------------------------------------------------------------------------- HTML helpers
_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2em auto;max-width:1100px;
     padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em} h2{margin-top:2em;border-bottom:1px solid #ddd;padding-bottom:.2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em} th,td{border:1px solid #ccc;padding:.25em .5em}
th{background:#f3f3f3;text-align:left} td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.ok{color:#176b1d;font-weight:600} .failed{color:#b00020;font-weight:600}
.sw{display:inline-block;width:.9em;height:.9em;border-radius:50%;vertical-align:-.1em;margin-right:.35em}
.note{color:#555;font-size:.92em} .figs{display:flex;flex-wrap:wrap;gap:12px}
.figs figure{margin:0;width:390px} .figs img{width:100%;border:1px solid #ddd}
figure img{max-width:100%} figcaption{font-size:.85em;color:#555}
.summary td:first-child{font-weight:600;background:#fafafa}
"""


def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _n(v, fmt: str = "{:.3f}", none: str = "&mdash;") -> str:
    if v is None or not _finite(v):
        return none
    return fmt.format(float(v))


def _fx(v: float, digits: int) -> str:
    """Fixed-point text without a negative zero ("0.000", not "-0.000")."""
    return f"{round(float(v), digits) + 0.0:.{digits}f}"


def _sg(v: float, digits: int) -> str:
    """Signed fixed-point text without a negative zero ("+0.0", not "-0.0")."""
    return f"{round(float(v), digits) + 0.0:+.{digits}f}"


def _pm(v, s, fmt: str = "{:.3f}", sfmt: str | None = None) -> str:
    if v is None or not _finite(v):
        return "&mdash;"
    out = fmt.format(float(v))
    if s is not None and _finite(s) and s > 0:
        out += " &plusmn; " + (sfmt or fmt).format(float(s))
    return out


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool] | None = None) -> str:
    numeric = numeric or [False] * len(header)
    h = "".join(f"<th>{c}</th>" for c in header)
    body = "".join(
        "<tr>"
        + "".join(f'<td class="n">{v}</td>' if numeric[k] else f"<td>{v}</td>" for k, v in enumerate(r))
        + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _value_text(v) -> str:
    if isinstance(v, bool) or v is None:
        return _e(v)
    if _finite(v):
        return _e(f"{float(v):.6g}")
    if isinstance(v, (list, tuple, np.ndarray)):
        a = list(np.asarray(v, dtype=object).ravel())[:12]
        return "[" + ", ".join(_value_text(x) for x in a) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_e(k)}: {_value_text(x)}" for k, x in list(v.items())[:12]) + "}"
    return _e(v)


def _loop_text(lc: Mapping) -> str:
    gap = _vec(lc.get("gap_mm"), 2)
    std = _vec(lc.get("gap_std_mm"), 2)
    out = f"{np.hypot(*gap):.1f} mm" if gap is not None else "&mdash;"
    if std is not None:
        out += f" (std {np.hypot(*std):.1f} mm)"
    if lc.get("n_adjoinments"):
        out += f" over {int(lc['n_adjoinments'])} adjoinments"
    if _finite(lc.get("per_adjoinment_mm")):
        out += f", {float(lc['per_adjoinment_mm']):.2f} mm per adjoinment"
    return out


def _summary_extras(extra: dict, placements) -> list[tuple[str, str]]:
    """Summary rows for the joint solve's and the demo's fields, in words; unknown fields as they are."""
    rows = []
    extra = dict(extra)
    wstd = extra.pop("world_std_rms_mm", None)
    if _finite(wstd):
        rows.append(("Predicted world error (joint covariance, at the dots)", f"{float(wstd):.1f} mm RMS"))
    sig = extra.pop("sigma_px", None)
    est = extra.pop("sigma_estimated", None)
    if _finite(sig):
        rows.append(
            (
                "Dot localisation sigma",
                f"{float(sig):.3f} px"
                + (" (estimated from the residuals)" if est else " (given)" if est is not None else ""),
            )
        )
    faults = extra.pop("faults", None)
    if faults is not None:
        rows.append(
            (
                "Faults excluded",
                "none"
                if not faults
                else "<br>".join(_e(f.get("message", f)) if isinstance(f, Mapping) else _e(f) for f in faults),
            )
        )
    loops = extra.pop("loop_closures", None)
    if loops:
        worst = max(
            loops,
            key=lambda c: np.hypot(*(_vec(c.get("gap_mm"), 2) if _vec(c.get("gap_mm"), 2) is not None else (0.0, 0.0))),
        )
        rows.append(
            (
                "Loops of adjoinments",
                f"{len(loops)}; worst: {_e(worst.get('placement'))} against "
                f"{_e(worst.get('adjoins'))}, {_loop_text(worst)}",
            )
        )
    anchors = extra.pop("anchors", None)
    surveyed = [p.get("id") for p in placements if p.get("surveyed")]
    if surveyed:
        rows.append(
            (
                "World frame",
                f"the floor plan, through {len(surveyed)} surveyed tile(s): {_e(', '.join(map(str, surveyed)))}",
            )
        )
    elif anchors:
        rows.append(
            ("World frame", f"anchor tile {_e(', '.join(map(str, anchors)))} at its nominal pose (no surveyed tile)")
        )
    warnings = extra.pop("warnings", None)
    if warnings:
        rows.append(("Warnings", "<br>".join(_e(w) for w in warnings)))
    it = extra.pop("joint_iterations", None)
    if it is not None:
        rows.append(("Joint solve iterations", _value_text(it)))
    if extra.get("joint_error"):
        rows.append(("Joint solve", f'<span class="failed">{_e(extra.pop("joint_error"))}</span>'))
    truth = extra.pop("truth", None)
    if isinstance(truth, Mapping) and truth.get("n_ok"):
        line = []
        if _finite(truth.get("world_error_rms_mm")):
            line.append(
                f"world error {float(truth['world_error_rms_mm']):.1f} mm RMS against a predicted "
                f"{float(truth.get('world_std_rms_mm', np.nan)):.1f} mm "
                f"(ratio {float(truth.get('world_achieved_over_predicted', np.nan)):.2f})"
            )
        if _finite(truth.get("centre_error_rms_mm")):
            line.append(
                f"camera centres {float(truth['centre_error_rms_mm']):.1f} mm RMS against a predicted "
                f"{float(truth.get('centre_std_rms_mm', np.nan)):.1f} mm "
                f"(ratio {float(truth.get('achieved_over_predicted', np.nan)):.2f})"
            )
        rows.append(("Against the truth", "; ".join(line) + ' (<a href="#accuracy">details</a>)'))
    for k, v in extra.items():
        rows.append((_e(k), _value_text(v)))
    return rows


# ----------------------------------------------------------------------------- sections
def _section_summary(result: dict, cams: Sequence[_Cam], acc: Sequence[_Accuracy], placements, network) -> str:
    s = result.get("summary") or {}
    n_ok = sum(c.status == "ok" for c in cams)
    n_fail = len(cams) - n_ok
    rows = [
        (
            "Cameras calibrated",
            f'<span class="ok">{n_ok}</span> of {len(cams)}'
            + (f' (<a href="#failures" class="failed">{n_fail} failed</a>)' if n_fail else ""),
        )
    ]
    rms = s.get("rms_px")
    if not _finite(rms):
        allres = [c.residuals_px for c in cams if c.residuals_px is not None and len(c.residuals_px)]
        rms = float(np.sqrt(np.mean(np.sum(np.vstack(allres) ** 2, axis=1)))) if allres else None
    rows.append(
        (
            "Reprojection error (RMS over all dots)",
            f"{_n(rms)} px"
            if rms is not None
            else "&mdash; (no camera solved)"
            if not n_ok
            else "&mdash; (not in the result)",
        )
    )
    rows.append(("Solver", _e(s.get("solver", "per-camera"))))
    rows.append(("Run time", f"{_n(s.get('time_s'), '{:.2f}')} s"))
    if acc:
        we = np.concatenate([a.world_err_mm for a in acc]) if acc else np.zeros(0)
        ce = [float(np.linalg.norm(a.centre_err_m)) * 1000 for a in acc if a.centre_err_m is not None]
        if we.size:
            rows.append(
                (
                    "World error (true dots back-projected through the estimated cameras)",
                    f"mean {we.mean():.2f} mm, max {we.max():.2f} mm over {we.size} points",
                )
            )
        if ce:
            rows.append(
                (
                    "Camera centre error",
                    f"median {np.median(ce):.1f} mm, max {max(ce):.1f} mm ({len(ce)} cameras with ground truth)",
                )
            )
    corr = [np.hypot(*c) for c in (_correction_xy_mm(p) for p in placements) if c is not None]
    if placements:
        rows.append(
            (
                "Tile placements solved",
                f"{len(placements)}" + (f", largest correction {max(corr):.1f} mm" if corr else ""),
            )
        )
    lc = (network or {}).get("loop_closure")
    if lc is not None:
        rows.append(
            (
                "Loop closure (worst loop)",
                _loop_text(lc)
                if isinstance(lc, Mapping) and "gap_mm" in lc
                else _value_text(lc) + (" mm" if _finite(lc) else ""),
            )
        )
    known = {"cameras_ok", "cameras_failed", "rms_px", "time_s", "solver"}
    extra = {k: v for k, v in s.items() if k not in known}
    extra.update(dict((network or {}).get("summary") or {}))
    rows += _summary_extras(extra, placements)
    body = "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in rows)
    verdict = (
        "Every camera was calibrated."
        if cams and not n_fail
        else 'No camera was calibrated: see <a href="#failures">what failed and why</a>.'
        if not n_ok
        else f'{n_fail} camera(s) could not be calibrated: see <a href="#failures">what failed and why</a>.'
    )
    return (
        f'<h2 id="summary">Summary</h2><p>{verdict}</p><table class="summary">{body}</table>'
        '<p class="note">How to read this report: the <b>reprojection error</b> is the distance in the photo '
        "between where a dot was found and where the calibrated camera says it should be; with good photos it "
        "is a few tenths of a pixel. The &plusmn; values are one standard deviation of each estimate, from the "
        "dot measurement noise propagated through the solve. The floor map is the quickest sanity check: every "
        "camera must sit where it is mounted and look where it points, and dots seen by two cameras must "
        "land on top of each other.</p>"
    )


def _section_cameras(cams: Sequence[_Cam]) -> str:
    rows = []
    for c in cams:
        e = c.entry
        std = e.get("std") or {}
        status = f'<span class="{"ok" if c.status == "ok" else "failed"}">{_e(c.status)}</span>'
        name = f'<span class="sw" style="background:{_hex(c.colour_bgr)}"></span>{_e(c.name)}'
        if c.camera is None:
            rows.append([name, status] + ["&mdash;"] * 8 + [_e(c.error or "")])
            continue
        cam = c.camera
        pp_std = _vec(std.get("principal_point_px"), 2)
        pp = f"{cam.principal_point_px[0]:.1f}, {cam.principal_point_px[1]:.1f}" + (
            f" &plusmn; {pp_std[0]:.1f}, {pp_std[1]:.1f}" if pp_std is not None else " (fixed)"
        )
        pos = cam.position_m
        ps = _std_pos_m(std)
        pos_s = ", ".join(_fx(v, 3) for v in pos)
        ps_s = ", ".join(f"{v * 1000:.1f}" for v in ps) if ps is not None else "&mdash;"
        note = _e(e.get("grid_ordering") or "")
        rows.append(
            [
                name,
                status,
                _pm(cam.f_mm, _std_scalar(std, "f_mm"), "{:.4f}"),
                _pm(cam.kappa1_per_mm2, _std_scalar(std, "kappa1_per_mm2"), "{:.3e}", "{:.1e}"),
                pp,
                pos_s,
                ps_s,
                _n(e.get("rms_px")),
                _n(e.get("max_px")),
                _n(e.get("n_points"), "{:.0f}"),
                note,
            ]
        )
    table = _table(
        [
            "Camera",
            "Status",
            "f (mm)",
            "&kappa;<sub>1</sub> (mm<sup>-2</sup>)",
            "Principal point (px)",
            "Centre x, y, z (m)",
            "&plusmn; std x, y, z (mm)",
            "RMS (px)",
            "Max (px)",
            "Dots",
            "Grid order / note",
        ],
        rows,
        [False, False, True, True, True, True, True, True, True, True, False],
    )
    return (
        '<h2 id="cameras">Cameras</h2><p class="note">f is the focal length; &kappa;<sub>1</sub> is Tsai\'s radial '
        "distortion (positive = barrel); the principal point is where the optical axis meets the photo, in "
        "pixels from the centre of the top-left pixel; the centre is the camera's position in the world "
        "(metres, floor z = 0). RMS and Max are the reprojection errors of the camera's dots.</p>" + table
    )


def _section_failures(cams: Sequence[_Cam]) -> str:
    failed = [c for c in cams if c.status != "ok"]
    if not failed:
        body = "<p>Nothing failed: every camera of the survey was calibrated.</p>"
    else:
        items = "".join(f"<li><b>{_e(c.name)}</b>: {_e(c.error or 'no reason was recorded')}</li>" for c in failed)
        body = (
            "<p>These cameras have no calibration. Each sentence says what went wrong and what to change "
            f"(photo, grid size, survey fields); fix it and run the calibration again.</p><ul>{items}</ul>"
        )
    return f'<h2 id="failures">What failed and why</h2>{body}'


def _section_residuals(cams: Sequence[_Cam]) -> str:
    figs = [c for c in cams if c.figure]
    head = (
        '<h2 id="residuals">Residuals in the photos</h2><p class="note">Each circle is a dot where it was found '
        "in the photo; the red arrow is its residual (found minus predicted by the calibrated camera), "
        "magnified as the scale bar says. Arrows of random lengths and directions mean measurement noise only. "
        "Arrows that turn together across the photo (all outwards, all one way) mean the model does not fit: a "
        "wrong distortion, a tile that moved, a dot matched to the wrong world point.</p>"
    )
    if not figs:
        why = (
            "no camera was calibrated"
            if not any(c.camera is not None for c in cams)
            else "the dot positions are not in the result file; pass the pipeline run to draw them"
        )
        return head + f"<p>No residual figure: {why}.</p>"
    items = "".join(
        f'<figure><a href="{_e(c.figure)}"><img src="{_e(c.figure)}" alt="residuals of {_e(c.name)}">'
        f"</a><figcaption>{_e(c.name)}: residuals {_e(c.residual_source)}</figcaption></figure>"
        for c in figs
    )
    return head + f'<div class="figs">{items}</div>'


def _section_floor(fig: str | None, cams: Sequence[_Cam]) -> str:
    head = (
        '<h2 id="floor-map">Floor map</h2><p class="note">Seen from above, +X to the right, +Y up, metres. '
        "Each camera is a filled circle at its calibrated centre (height in brackets) with an arrow to where "
        "its optical axis meets the floor; the thin outline is the part of the floor its photo covers. The "
        "small dots are the grid dots found in each photo, back-projected onto the floor through that camera: "
        "they must form the regular tile lattice, and dots seen by two cameras must coincide.</p>"
    )
    if fig is None:
        return head + "<p>Nothing to draw: no camera was calibrated and no site was given.</p>"
    no_dots = any(c.camera is not None for c in cams) and not any(c.points_px is not None for c in cams)
    extra = '<p class="note">(Dots are not drawn: pass the pipeline run to the report.)</p>' if no_dots else ""
    return head + f'<figure><a href="{_e(fig)}"><img src="{_e(fig)}" alt="floor map"></a></figure>{extra}'


def _section_placements(placements: Sequence[dict], fig: str | None, network) -> str:
    head = '<h2 id="placements">Tile placements</h2>'
    if not placements:
        return head + (
            "<p>This result has no jointly solved tile placements (each camera was solved on its own "
            "from the survey's nominal dot positions).</p>"
        )
    rows = []
    for p in placements:
        corner = _vec(p.get("corner_m"), 2)
        corr = p.get("correction_mm")
        cv = _vec(corr, 2)
        corr_s = (
            f"{_sg(cv[0], 2)}, {_sg(cv[1], 2)} ({np.hypot(*cv):.2f})"
            if cv is not None
            else _n(corr, "{:.2f}")
            if _finite(corr)
            else "&mdash;"
        )
        std_mm = p.get("std_mm")
        if std_mm is None and p.get("std_m") is not None:
            std_mm = np.asarray(p["std_m"], dtype=float) * 1000.0
        sv = np.asarray(std_mm, dtype=float).ravel() if std_mm is not None else np.zeros(0)
        std_s = ", ".join(f"{v:.2f}" for v in sv) if sv.size and np.all(np.isfinite(sv)) else "&mdash;"
        role = " (surveyed)" if p.get("surveyed") else " (anchor)" if p.get("anchor") else ""
        rows.append(
            [
                _e(p.get("id")),
                _e(p.get("kind", "") + role),
                f"{corner[0]:.4f}, {corner[1]:.4f}" if corner is not None else "&mdash;",
                _pm(p.get("yaw_deg"), p.get("std_yaw_deg"), "{:.3f}"),
                corr_s,
                _n(p.get("correction_yaw_deg"), "{:+.3f}"),
                std_s,
            ]
        )
    table = _table(
        [
            "Placement",
            "Kind",
            "Corner x, y (m)",
            "Yaw (deg)",
            "Correction dx, dy (|d|) (mm)",
            "Yaw correction (deg)",
            "Std (mm)",
        ],
        rows,
        [False, False, True, True, True, True, True],
    )
    text = (
        '<p class="note">The joint solve moves every tile placement from where the survey says it lies '
        "(nominal) to where the photos say it lies; the correction is solved minus nominal, in world axes. "
        "A <b>surveyed</b> tile's nominal pose was measured on site and ties the network to the floor plan; "
        "without any, the <b>anchor</b> tile defines the world frame.</p>"
    )
    lc = (network or {}).get("loop_closure")
    if lc is not None:
        lc_s = (
            _loop_text(lc)
            if isinstance(lc, Mapping) and "gap_mm" in lc
            else _value_text(lc) + (" mm" if _finite(lc) else "")
        )
        text += (
            f"<p><b>Loop closure</b>: {lc_s}. The placements are laid "
            "one against the other around the loop; this is how far the chain is off when it comes back to "
            "its start.</p>"
        )
    figure = (
        f'<figure><a href="{_e(fig)}"><img src="{_e(fig)}" alt="placement corrections"></a></figure>' if fig else ""
    )
    return head + text + table + figure


def _section_accuracy(
    cams: Sequence[_Cam], acc: Sequence[_Accuracy], predicted: dict, truth: _Truth, placements: Sequence[dict]
) -> str:
    head = '<h2 id="accuracy">Predicted vs achieved accuracy</h2>'
    ok = [c for c in cams if c.camera is not None]
    parts = []
    if acc:
        src = "the plan's prediction" if predicted else "the calibration's own a-posteriori std"
        rows, z = [], []
        entries = {c.name: c.entry for c in cams}
        w_sq, w_std_sq, w_n = 0.0, 0.0, 0
        for a in acc:
            e = a.centre_err_m * 1000.0
            s = a.pos_std_m * 1000.0 if a.pos_std_m is not None else None
            ratio = None
            if s is not None and np.all(s > 0):
                ratio = float(np.linalg.norm(e) / np.linalg.norm(s))
                z.extend((e / s).tolist())
            we = a.world_err_mm
            w_pred = (entries.get(a.name) or {}).get("world_std_mm")
            if we.size and _finite(w_pred):
                w_sq += float(np.sum(we**2))
                w_std_sq += float(w_pred) ** 2 * we.size
                w_n += we.size
            rows.append(
                [
                    _e(a.name),
                    ", ".join(_sg(v, 1) for v in e),
                    f"{np.linalg.norm(e):.1f}",
                    ", ".join(f"{v:.1f}" for v in s) if s is not None else "&mdash;",
                    _n(ratio, "{:.2f}"),
                    _pm(a.f_err_mm, None, "{:+.4f}") + (f" (std {a.f_std_mm:.4f})" if a.f_std_mm else ""),
                    _pm(a.k_err, None, "{:+.2e}") + (f" (std {a.k_std:.1e})" if a.k_std else ""),
                    f"{we.mean():.2f}" if we.size else "&mdash;",
                    f"{we.max():.2f}" if we.size else "&mdash;",
                    f"{np.sqrt(np.mean(we**2)):.2f}" if we.size else "&mdash;",
                    _n(w_pred, "{:.2f}"),
                    f"{we.size} ({_e(a.world_source)})" if we.size else "&mdash;",
                ]
            )
        table = _table(
            [
                "Camera",
                "Centre error dx, dy, dz (mm)",
                "|error| (mm)",
                "Predicted std x, y, z (mm)",
                "|error| / |std|",
                "f error (mm)",
                "&kappa;<sub>1</sub> error",
                "World error mean (mm)",
                "World error max (mm)",
                "World error RMS (mm)",
                "Predicted world error RMS (mm)",
                "Points",
            ],
            rows,
            [False] + [True] * 11,
        )
        if w_n:
            ratio_w = np.sqrt(w_sq / w_n) / np.sqrt(w_std_sq / w_n)
            table += (
                f"<p><b>World error over all dots</b>: {np.sqrt(w_sq / w_n):.2f} mm RMS against a predicted "
                f"{np.sqrt(w_std_sq / w_n):.2f} mm (ratio {ratio_w:.2f}; the prediction is the joint solve's "
                "covariance propagated to the floor at each camera's dots). One survey is one draw: the "
                "ratio scatters around 1, the more so the fewer tiles were surveyed (on the sample site it "
                "stays within 25 % in 11 of 12 simulated surveys with 6 survey tiles, 9 of 12 with 4).</p>"
            )
        zs = (
            (
                f"<p><b>RMS of the normalised centre errors</b> (error / predicted std, per axis, over "
                f"{len(z)} values): {float(np.sqrt(np.mean(np.square(z)))):.2f}. It is about 1 when the predicted "
                "uncertainty is right, clearly above 1 (say 2) when the prediction is optimistic and below 1 when it "
                "is pessimistic; with few cameras it scatters.</p>"
            )
            if z
            else ""
        )
        parts.append(
            f'<p class="note">Ground truth was given. Predicted std: {src}. The <b>world error</b> is what a '
            "user of the cameras sees: the true dot positions are projected into each photo with the true "
            "camera, back-projected onto the floor with the estimated camera and compared with the true "
            "positions.</p>" + table + zs
        )
        pl_rows = []
        for p in placements:
            t = truth.placements.get(str(p.get("id")))
            est = _vec(p.get("corner_m"), 2)
            if t is None or est is None:
                continue
            d = (est - t[0]) * 1000.0
            pl_rows.append(
                [
                    _e(p["id"]),
                    f"{_sg(d[0], 2)}, {_sg(d[1], 2)}",
                    f"{np.hypot(*d):.2f}",
                    _n(float(p.get("yaw_deg") or 0.0) - t[1], "{:+.3f}"),
                ]
            )
        if pl_rows:
            parts.append(
                "<p>Placements against the true placements:</p>"
                + _table(
                    ["Placement", "Corner error dx, dy (mm)", "|error| (mm)", "Yaw error (deg)"],
                    pl_rows,
                    [False, True, True, True],
                )
            )
    elif predicted and ok:
        rows = []
        for c in ok:
            p = predicted.get(c.name)
            if p is None:
                continue
            sp, sa = _std_pos_m(p), _std_pos_m(c.entry.get("std"))
            ratio = (
                float(np.linalg.norm(sa) / np.linalg.norm(sp))
                if sp is not None and sa is not None and np.any(sp)
                else None
            )
            rows.append(
                [
                    _e(c.name),
                    ", ".join(f"{v * 1000:.1f}" for v in sp) if sp is not None else "&mdash;",
                    ", ".join(f"{v * 1000:.1f}" for v in sa) if sa is not None else "&mdash;",
                    _n(ratio, "{:.2f}"),
                    _n(_std_scalar(p, "f_mm"), "{:.4f}"),
                    _n(_std_scalar(c.entry.get("std"), "f_mm"), "{:.4f}"),
                ]
            )
        parts.append(
            '<p class="note">No ground truth was given: the plan\'s predicted standard deviations are '
            "compared with those the calibration achieved (a-posteriori, from its residuals).</p>"
            + _table(
                [
                    "Camera",
                    "Predicted centre std x, y, z (mm)",
                    "Achieved centre std (mm)",
                    "Achieved / predicted",
                    "Predicted f std (mm)",
                    "Achieved f std (mm)",
                ],
                rows,
                [False, True, True, True, True, True],
            )
        )
    else:
        parts.append(
            "<p>No ground truth and no prediction were given, so there is nothing to compare. (The demo and "
            "the benchmarks pass the true cameras; the <code>predict</code> command gives the prediction.) "
            "The &plusmn; values in the camera table are the achieved a-posteriori uncertainties.</p>"
        )
    return head + "".join(parts)


def _section_conventions() -> str:
    return (
        '<h2 id="conventions">Conventions</h2><ul class="note">'
        "<li>World: metres, right-handed, the floor is z = 0, +Z up (Blender's frame).</li>"
        "<li>Camera frame: OpenCV's (x right, y down, z forward); a world point p is p_cam = R p + t.</li>"
        "<li>Pixels: (u, v) with u right and v down; (0, 0) is the centre of the top-left pixel.</li>"
        "<li>Lens: Tsai's model, focal length and pixel size in mm, &kappa;<sub>1</sub> in mm<sup>-2</sup> on "
        "the sensor: X<sub>u</sub> = X<sub>d</sub> (1 + &kappa;<sub>1</sub> r<sub>d</sub><sup>2</sup>).</li>"
        "<li>Standard deviations are 1 sigma. Residuals are observed minus predicted.</li></ul>"
    )


# ----------------------------------------------------------------------------- public API
def write_report(
    out_dir,
    result: Mapping | str | Path | None = None,
    *,
    run=None,
    truth=None,
    predicted=None,
    network: Mapping | None = None,
    site=None,
    title: str | None = None,
) -> Path:
    """Write ``out_dir/report.html`` and its PNG figures in ``out_dir/report_files/``.

    Never fails because a camera failed or an optional input is missing: the sections say what
    is missing instead. See the module docstring for the sections and the optional inputs.

    Args:
        out_dir: output folder (created).
        result: the result dict (CONTRACT.md ``domino-result/1``) or the path of result.json;
            None: ``run.result``.
        run: the :class:`core.pipeline.PipelineRun` (dots and residuals per camera), optional.
        truth: true cameras (and optionally true dot / placement positions), optional.
        predicted: predicted std per camera, optional.
        network: joint-solve outputs (placement corrections, loop closure, residuals), optional.
        site: :class:`core.plan.site.Site` or a site dict, optional.
        title: page title (default "Domino Grid calibration report").

    Returns:
        The path of report.html.

    Raises:
        InputError: the result (or an optional input) is malformed.
    """
    if result is None:
        if run is None:
            raise InputError("write_report needs a result (dict or result.json path) or a pipeline run")
        result = run.result
    if isinstance(result, (str, Path)):
        result = load_result(result)
    if not isinstance(result, Mapping):
        raise InputError(f"the result must be a dict (domino-result/1), got {type(result).__name__}")
    result = dict(result)
    if result.get("format") not in (None, RESULT_FORMAT):
        raise InputError(f"is {result.get('format')!r}, expected {RESULT_FORMAT!r}", path="<result>", field="format")
    if not isinstance(result.get("cameras", []), list):
        raise InputError("must be a list", path="<result>", field="cameras")
    out = Path(out_dir)
    files = out / REPORT_FILES_DIR
    target = run.survey.target if run is not None and getattr(run, "survey", None) is not None else DominoTarget()

    cams = _gather_cameras(result, run, network)
    tr = _gather_truth(truth)
    pred = _gather_predicted(predicted)
    placements = _gather_placements(result, network, run)

    used: set[str] = {"floor_map", "placements"}
    drawn = []
    for c in cams:
        if c.camera is not None and c.points_px is not None and c.residuals_px is not None and len(c.points_px):
            rel = f"{REPORT_FILES_DIR}/residuals_{_safe_name(c.name, used)}.png"
            _save_png(out / rel, _residual_figure(c))
            c = dataclasses.replace(c, figure=rel)
        drawn.append(c)
    cams = drawn
    floor_fig = placement_fig = None
    img = _floor_map_figure(cams, site, placements, target)
    if img is not None:
        floor_fig = f"{REPORT_FILES_DIR}/floor_map.png"
        _save_png(out / floor_fig, img)
    img = _placement_figure(placements, target)
    if img is not None:
        placement_fig = f"{REPORT_FILES_DIR}/placements.png"
        _save_png(out / placement_fig, img)
    files.mkdir(parents=True, exist_ok=True)

    acc = _accuracy(cams, tr, pred, run)
    title = title or "Domino Grid calibration report"
    stamp = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    body = "".join(
        [
            f'<h1>{_e(title)}</h1><p class="note">Written {_e(stamp)} by Domino Grid. Sections: '
            '<a href="#summary">summary</a> &middot; <a href="#cameras">cameras</a> &middot; '
            '<a href="#failures">what failed</a> &middot; <a href="#residuals">residuals</a> &middot; '
            '<a href="#floor-map">floor map</a> &middot; <a href="#placements">placements</a> &middot; '
            '<a href="#accuracy">accuracy</a> &middot; <a href="#conventions">conventions</a></p>',
            _section_summary(result, cams, acc, placements, network),
            _section_cameras(cams),
            _section_failures(cams),
            _section_residuals(cams),
            _section_floor(floor_fig, cams),
            _section_placements(placements, placement_fig, network),
            _section_accuracy(cams, acc, pred, tr, placements),
            _section_conventions(),
        ]
    )
    page = (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{_e(title)}</title>'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><style>{_CSS}</style></head>'
        f"<body>\n{body}\n</body></html>\n"
    )
    return atomic_write_text(out / "report.html", page)
