"""The report's figures (each a :class:`core.report.drawing.Figure`).

- :func:`residual_figure`: one camera's residuals over its photo (greyed, original pixels) at one
  magnification shared by every camera, pixel axes, excluded dots marked; beside it a histogram
  of the residual components against the expected noise N(0, sigma) and the residual length
  against the distance from the principal point (a radial trend means a lens-model error).
  Pedersini, Sarti & Tubaro 1999, Fig. 6; mrcal's and Kalibr's residual plots.
- :func:`residual_histogram_figure`: every camera's residual components against N(0, sigma).
- :func:`floor_map_figure`: the floor from above: a heatmap of the predicted floor error (the
  std of a floor point back-projected through the best camera seeing it, propagated from the
  camera's covariance, at z = 0), site walls, the solved tiles (surveyed and check tiles marked),
  1-sigma ellipses of the camera centres and the tiles (magnified, stated), camera labels placed
  so that none overlaps.
- :func:`placement_figure`: the joint solve's tile corrections (solved minus nominal) as
  magnified arrows with the tiles' 1-sigma ellipses, tile labels placed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..geometry.camera_model import TsaiCamera
from ..target import DominoTarget, yaw_matrix
from .drawing import (
    _BLACK,
    _DARK,
    _GREY,
    _SHIFT,
    MAP_WIDTH_PX,
    OI_BLUE,
    OI_ORANGE,
    OI_PURPLE,
    OI_SKY,
    OI_VERMILLION,
    Figure,
    Labels,
    Legend,
    MapFrame,
    _arrow,
    _cv2,
    _fmt_num,
    _ip,
    _nice,
    _polyline,
    _text,
    colour_bar,
    draw_axes,
    ellipse_points,
    ellipses_points,
    polylines,
    text_size,
)
from .gather import _Cam, _site_parts, _vec

if TYPE_CHECKING:
    from ..plan.site import Site

#: Largest width of the photo panel of a residual figure, px (larger photos are drawn scaled down).
RESIDUAL_MAX_WIDTH_PX = 640
#: The 99th percentile of the residuals of all cameras is drawn about this fraction of the
#: photo diagonal (one magnification for every camera).
RESIDUAL_ARROW_FRACTION = 0.07
#: Width of the plots beside a residual photo, px.
_SIDE_W = 300


def common_magnification(cams: Sequence[_Cam]) -> float:
    """One 1-2-5 magnification for every camera's residual vectors: the 99th percentile of the used
    residual lengths (all cameras) is drawn RESIDUAL_ARROW_FRACTION of the median photo diagonal."""
    lengths, diags = [], []
    for c in cams:
        if c.camera is None or c.residuals_px is None or not len(c.residuals_px):
            continue
        r = np.hypot(c.residuals_px[:, 0], c.residuals_px[:, 1])
        u = c.used if c.used is not None else np.ones(len(r), bool)
        lengths.append(r[u & np.isfinite(r)])
        w, h = c.camera.image_size_wh
        diags.append(math.hypot(w, h) * _photo_scale(w))
    if not lengths:
        return 1.0
    allr = np.concatenate(lengths)
    if not allr.size or not np.max(allr) > 1e-9:
        return 1.0
    p99 = float(np.percentile(allr, 99))
    return _nice(RESIDUAL_ARROW_FRACTION * float(np.median(diags)) / (max(p99, 1e-9) * _photo_scale_median(cams)))


def _photo_scale(w: int) -> float:
    s = min(1.0, RESIDUAL_MAX_WIDTH_PX / w)
    return 480.0 / w if w * s < 480 else s


def _photo_scale_median(cams) -> float:
    s = [_photo_scale(c.camera.image_size_wh[0]) for c in cams if c.camera is not None]
    return float(np.median(s)) if s else 1.0


def _load_grey(path: str | None, size_wh) -> np.ndarray | None:
    """The photo as a lightened grey BGR image, or None when it cannot be read or has the wrong size."""
    if not path:
        return None
    cv2 = _cv2()
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None or (img.shape[1], img.shape[0]) != tuple(size_wh):
        return None
    light = (0.45 * img.astype(np.float32) + 0.55 * 255).astype(np.uint8)
    return cv2.cvtColor(light, cv2.COLOR_GRAY2BGR)


def residual_figure(cam: _Cam, mag: float, *, sigma_px: float | None = None, photo: bool = True) -> Figure:
    """One camera's residual figure (see the module docstring). ``mag``: vector magnification
    (the same for every camera); ``sigma_px``: the expected dot noise per axis."""
    cv2 = _cv2()
    assert cam.camera is not None and cam.points_px is not None and cam.residuals_px is not None  # drawable
    w, h = cam.camera.image_size_wh
    s = _photo_scale(w)
    left, top, bottom = 52, 46, 70
    pw, ph = int(math.ceil(w * s)), int(math.ceil(h * s))
    W = left + pw + 24 + _SIDE_W + 16
    H = max(top + ph + bottom, top + 2 * 190 + 40)
    img = np.full((H, W, 3), 255, np.uint8)
    legend = Legend()
    marks: set[str] = set()
    bg = _load_grey(cam.image_path, (w, h)) if photo else None
    if bg is not None:
        img[top : top + ph, left : left + pw] = cv2.resize(bg, (pw, ph), interpolation=cv2.INTER_AREA)
    cv2.rectangle(img, (left, top), (left + pw, top + ph), _GREY, 1)

    def to_canvas(uv):
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return np.column_stack([left + (uv[:, 0] + 0.5) * s, top + (uv[:, 1] + 0.5) * s])

    # pixel axes (photo pixels)
    step = _nice(max(w, h) / 6.0, "round")
    for axis, n in ((0, w), (1, h)):
        v = 0.0
        while v <= n + 1e-9:
            if axis == 0:
                x = left + v * s
                cv2.line(img, (int(x), top), (int(x), top - 5), _DARK, 1)
                _text(img, f"{v:g}", (x, top - 9), scale=0.4, colour=_DARK, centre=True)
            else:
                y = top + v * s
                cv2.line(img, (left - 5, int(y)), (left, int(y)), _DARK, 1)
                lab = f"{v:g}"
                _text(img, lab, (left - 8 - text_size(lab, 0.4)[0], y + 5), scale=0.4, colour=_DARK)
            v += step
    _text(img, "u (px)", (left + pw - 40, top - 26), scale=0.42, colour=_DARK)
    _text(img, "v (px)", (2, top + ph + 16), scale=0.42, colour=_DARK)
    pp = to_canvas(cam.camera.principal_point_px)[0]
    cv2.drawMarker(img, (int(round(pp[0])), int(round(pp[1]))), _DARK, cv2.MARKER_CROSS, 14, 1, cv2.LINE_AA)
    legend.use("pp", "principal point", lambda im, x, y: cv2.drawMarker(im, (x + 8, y), _DARK, cv2.MARKER_CROSS, 12, 1))
    marks.add("pp")
    pts, res = cam.points_px, cam.residuals_px
    used = cam.used if cam.used is not None else np.ones(len(pts), bool)
    norms = np.hypot(res[:, 0], res[:, 1])
    P = to_canvas(pts)
    clip = 0.2 * math.hypot(pw, ph)
    clipped = False
    for k in range(len(P)):
        colour = OI_BLUE if used[k] else OI_VERMILLION
        L = norms[k] * mag * s
        tip = P[k] + res[k] * mag * s * (min(1.0, clip / L) if L > 0 else 1.0)
        clipped = clipped or L > clip
        if used[k]:
            cv2.circle(img, _ip(P[k]), 3 << _SHIFT, _BLACK, 1, cv2.LINE_AA, _SHIFT)
            marks.add("dot")
        else:
            cv2.drawMarker(
                img, (int(P[k][0]), int(P[k][1])), OI_VERMILLION, cv2.MARKER_TILTED_CROSS, 14, 2, cv2.LINE_AA
            )
            marks.add("excluded")
        if L >= 0.5:
            cv2.arrowedLine(img, _ip(P[k]), _ip(tip), colour, 2, cv2.LINE_AA, _SHIFT, min(0.35, 7.0 / max(L, 1)))
            marks.add("arrow")
    if "dot" in marks:
        legend.use("dot", "dot found", lambda im, x, y: cv2.circle(im, (x + 8, y), 3, _BLACK, 1, cv2.LINE_AA))
    if "arrow" in marks:
        legend.use(
            "arrow",
            f"residual x{_fmt_num(mag)}",
            lambda im, x, y: cv2.arrowedLine(im, (x, y), (x + 20, y), OI_BLUE, 2, cv2.LINE_AA, 0, 0.35),
        )
    if "excluded" in marks:
        legend.use(
            "excluded",
            "excluded as a fault",
            lambda im, x, y: cv2.drawMarker(im, (x + 8, y), OI_VERMILLION, cv2.MARKER_TILTED_CROSS, 12, 2),
        )
    nu = int(used.sum())
    rms = float(np.sqrt(np.mean(norms[used] ** 2))) if nu else float("nan")
    title = f"{cam.name}: {nu} dots, RMS {rms:.3f} px" + (f" (noise {sigma_px:.3f} px per axis)" if sigma_px else "")
    if nu < len(used):
        title += f", {len(used) - nu} excluded"
    _text(img, title, (left, 20), scale=0.55, thickness=1)
    # scale bar for the vectors (below the photo) and the legend
    y = top + ph + 36
    bar_px = _nice(max(float(np.percentile(norms[used], 90)) if nu else 0.1, 1e-3), "round")
    Lb = bar_px * mag * s
    x0 = left
    cv2.line(img, (x0, y), (int(round(x0 + Lb)), y), OI_BLUE, 3, cv2.LINE_AA)
    for x in (x0, int(round(x0 + Lb))):
        cv2.line(img, (x, y - 5), (x, y + 5), OI_BLUE, 1)
    _text(img, f"= {_fmt_num(bar_px)} px residual (x{_fmt_num(mag)}, all cameras)", (x0 + Lb + 8, y + 5), scale=0.42)
    legend.draw(img, left, y + 12, pw)
    # side plots
    sx0 = left + pw + 24
    _histogram(img, (sx0, top + 10, _SIDE_W, 160), res[used].ravel() if nu else np.zeros(0), sigma_px, "components")
    _radius_plot(img, (sx0, top + 230, _SIDE_W, 150), pts, norms, used, cam.camera.principal_point_px, sigma_px, (w, h))
    cap = (
        f"{cam.name}: residuals (found minus predicted) {cam.residual_source}, over the photo in its own pixels; "
        f"vectors magnified x{_fmt_num(mag)} (the same for every camera). Right: the residual components "
        "against the expected noise, and the residual length against the distance from the principal point "
        "(a trend with radius means the lens model does not fit)."
        + (" Arrows longer than a fifth of the photo (excluded dots) are shortened to that." if clipped else "")
    )
    return Figure(img, cap, (), legend.kinds, frozenset(marks), photo=bg is not None)


def _histogram(img, box, values: np.ndarray, sigma_px: float | None, what: str) -> None:
    """Histogram of residual components (px) in ``box`` (x, y, w, h) with N(0, sigma) scaled to the counts."""
    cv2 = _cv2()
    x0, y0, w, h = box
    v = values[np.isfinite(values)]
    lim = _nice(max(3.5 * (sigma_px or 0.0), float(np.max(np.abs(v))) * 1.05 if v.size else 0.1, 1e-3), "ceil")
    nb = 20 if v.size > 200 else 14
    edges = np.linspace(-lim, lim, nb + 1)
    counts, _ = np.histogram(np.clip(v, -lim, lim), edges)
    expect = None
    if sigma_px and v.size:
        from math import erf, sqrt

        cdf = np.array([0.5 * (1 + erf(e / (sigma_px * sqrt(2)))) for e in edges])
        expect = np.diff(cdf) * v.size
    top = max(float(counts.max()) if counts.size else 1.0, float(expect.max()) if expect is not None else 0.0, 1.0)
    cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), _GREY, 1)
    bw = w / nb
    for k, c in enumerate(counts):
        bh = c / top * (h - 4)
        cv2.rectangle(img, (int(x0 + k * bw + 1), int(y0 + h - bh)), (int(x0 + (k + 1) * bw - 1), y0 + h), OI_SKY, -1)
    if expect is not None:
        pts = [(int(x0 + (k + 0.5) * bw), int(y0 + h - e / top * (h - 4))) for k, e in enumerate(expect)]
        cv2.polylines(img, [np.array(pts, np.int32).reshape(-1, 1, 2)], False, OI_VERMILLION, 2, cv2.LINE_AA)
    for t in (-lim, 0.0, lim):
        x = x0 + (t + lim) / (2 * lim) * w
        cv2.line(img, (int(x), y0 + h), (int(x), y0 + h + 4), _DARK, 1)
        _text(img, f"{t:g}", (x, y0 + h + 17), scale=0.38, colour=_DARK, centre=True)
    _text(img, f"residual {what} (px); count max {int(top)}", (x0, y0 - 6), scale=0.4, colour=_DARK)
    if expect is not None:
        cv2.line(img, (x0 + 6, y0 + 12), (x0 + 26, y0 + 12), OI_VERMILLION, 2)
        _text(img, f"expected N(0, {sigma_px:.3f} px)", (x0 + 30, y0 + 16), scale=0.38, colour=_DARK)


def _radius_plot(img, box, pts, norms, used, pp, sigma_px, size_wh) -> None:
    """|residual| (px) against the distance from the principal point (px), excluded dots as crosses."""
    cv2 = _cv2()
    x0, y0, w, h = box
    r = np.hypot(pts[:, 0] - pp[0], pts[:, 1] - pp[1])
    rmax = _nice(0.5 * math.hypot(*size_wh), "ceil")
    vmax = _nice(max(float(np.max(norms[used])) if used.any() else 0.1, 3.0 * (sigma_px or 0.0), 1e-3) * 1.1, "ceil")
    cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), _GREY, 1)
    if sigma_px:
        yv = y0 + h - math.sqrt(2.0) * sigma_px / vmax * h
        cv2.line(img, (x0, int(yv)), (x0 + w, int(yv)), OI_VERMILLION, 1, cv2.LINE_AA)
        _text(img, "expected RMS", (x0 + w - 100, yv - 4), scale=0.36, colour=OI_VERMILLION)
    for k in range(len(r)):
        p = (int(x0 + min(r[k] / rmax, 1.0) * w), int(y0 + h - min(norms[k] / vmax, 1.0) * h))
        if used[k]:
            cv2.circle(img, p, 3, OI_BLUE, -1, cv2.LINE_AA)
        else:
            cv2.drawMarker(img, p, OI_VERMILLION, cv2.MARKER_TILTED_CROSS, 9, 2)
    for t in (0.0, rmax / 2, rmax):
        x = x0 + t / rmax * w
        _text(img, f"{t:g}", (x, y0 + h + 16), scale=0.38, colour=_DARK, centre=True)
    _text(img, f"{vmax:g}", (x0 + 3, y0 + 13), scale=0.36, colour=_DARK)
    _text(img, "|residual| (px) vs radius from the principal point (px)", (x0, y0 - 6), scale=0.38, colour=_DARK)


def residual_histogram_figure(cams: Sequence[_Cam], sigma_px: float | None) -> Figure | None:
    """All cameras' used residual components against N(0, sigma)."""
    vals = [c.residuals_px[c.used].ravel() for c in cams if c.residuals_px is not None and c.used is not None]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    v = np.concatenate(vals)
    img = np.full((250, 560, 3), 255, np.uint8)
    _histogram(img, (50, 40, 480, 170), v, sigma_px, f"components, all cameras ({v.size // 2} dots)")
    cap = (
        "Residual components (u and v, px) of every dot used, all cameras, against the normal distribution the "
        "network's dot noise predicts: a wider histogram or heavy tails mean the photos are worse than the model "
        "assumes (blur, mis-detections, moved tiles)."
    )
    return Figure(img, cap, (), ("histogram", "expected"), frozenset({"histogram", "expected"}))


# ----------------------------------------------------------------------------- floor map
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
        if floor is None:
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


def _wall_height(site) -> float:
    if site is None:
        return 2.5
    v = site.get("wall_height_m", 2.5) if isinstance(site, Mapping) else getattr(site, "wall_height_m", 2.5)
    return float(v) if isinstance(v, (int, float)) else 2.5


def floor_error_raster(
    cams: Sequence[_Cam],
    frame: MapFrame,
    floor: np.ndarray | None,
    cell_px: int = 6,
    max_cameras: int = 400,
    walls: np.ndarray | None = None,
    wall_height_m: float = 2.5,
) -> tuple[np.ndarray, int]:
    """(rows, cols) predicted floor error std (mm, per axis RMS) of the best camera at each cell of the
    map's plot area (NaN where no calibrated camera with a covariance sees the floor), and cell_px.

    Each camera's covariance is propagated (:func:`core.plan.prediction.backprojection_std_mm`) at a 9 x 7
    grid of its pixels; a cell takes the value of its nearest sample inside that camera's footprint,
    where no wall hides it from the camera."""
    import cv2

    from ..plan.layout import points_in_polygon
    from ..plan.prediction import backprojection_std_mm

    x0, y0, x1, y1 = frame.plot_box
    nx, ny = max(1, (x1 - x0) // cell_px), max(1, (y1 - y0) // cell_px)
    cx = x0 + (np.arange(nx) + 0.5) * cell_px
    cy = y0 + (np.arange(ny) + 0.5) * cell_px
    gx, gy = np.meshgrid(cx, cy)
    world = frame.world(np.column_stack([gx.ravel(), gy.ravel()]))
    best = np.full(len(world), np.inf)
    inside = points_in_polygon(world, floor) if floor is not None else np.ones(len(world), bool)
    for c in [c for c in cams if c.camera is not None and c.camera_cov is not None][:max_cameras]:
        assert c.camera is not None and c.camera_cov is not None  # filtered above
        w, h = c.camera.image_size_wh
        uu, vv = np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0, h - 1, 7))
        uv = np.column_stack([uu.ravel(), vv.ravel()])
        try:
            xy, std = backprojection_std_mm(c.camera, np.asarray(c.camera_cov), len(c.camera_cov), uv, per_axis=True)
        except (ValueError, np.linalg.LinAlgError):
            continue
        fp = _footprint_xy(c.camera)
        fp = fp[np.all(np.isfinite(fp), axis=1)]
        if len(xy) < 3 or len(fp) < 3:
            continue
        # cap the footprint where it runs off to the horizon
        far = np.linalg.norm(fp - c.camera.position_m[:2], axis=1)
        reach = np.percentile(np.linalg.norm(xy - c.camera.position_m[:2], axis=1), 100) * 1.05
        fp = fp[far <= reach] if np.sum(far <= reach) >= 3 else fp
        lo, hi = fp.min(axis=0), fp.max(axis=0)
        cand = np.flatnonzero(inside & np.all((world >= lo) & (world <= hi), axis=1))
        if not len(cand):
            continue
        mask = np.zeros((ny, nx), np.uint8)
        cpx = (frame.px(fp) - np.array([x0, y0])) / cell_px - 0.5
        cv2.fillPoly(mask, [np.round(cpx * 16).astype(np.int32).reshape(-1, 1, 2)], 1, cv2.LINE_8, 4)
        sel = cand[mask.ravel()[cand] > 0]
        if walls is not None and len(walls) and len(sel):
            from ..plan.coverage import occluded_by_walls

            pts3 = np.column_stack([world[sel], np.zeros(len(sel))])
            sel = sel[~occluded_by_walls(c.camera.position_m, pts3, np.asarray(walls), wall_height_m)]
        if not len(sel):
            continue
        d2 = ((world[sel, None, :] - xy[None, :, :]) ** 2).sum(axis=2)
        best[sel] = np.minimum(best[sel], std[np.argmin(d2, axis=1)])
    best[~np.isfinite(best)] = np.nan
    return best.reshape(ny, nx), cell_px


def floor_map_figure(
    cams: Sequence[_Cam],
    site: Site | None,
    placements: Sequence[dict],
    target: DominoTarget,
    *,
    placement_cov: Mapping[str, np.ndarray] | None = None,
    heatmap: bool = True,
    tolerance_mm: float | None = None,
) -> Figure | None:
    """The floor map (see the module docstring). ``placement_cov``: {id: (2, 2) xy covariance m^2}."""
    cv2 = _cv2()
    floor, walls, planned = _site_parts(site)
    outlines = [(p, o) for p, o in ((p, _placement_outline(p, target)) for p in placements) if o is not None]
    ext = _map_extent(cams, floor, walls, planned, [o for _, o in outlines])
    if ext is None:
        return None
    frame = MapFrame(*ext, bottom_px=130)
    img = frame.canvas()
    legend = Legend()
    marks: set[str] = set()
    ok = [c for c in cams if c.camera is not None]
    vmax = None
    if heatmap and any(c.camera_cov is not None for c in ok):
        grid, cell = floor_error_raster(ok, frame, floor, walls=walls, wall_height_m=_wall_height(site))
        if np.isfinite(grid).any():
            # the scale runs to twice the tolerance (the tolerance is marked on the bar); without one,
            # to the 90th percentile: the far fringes of wide views would flatten the rest
            vmax = _nice(2.0 * tolerance_mm if tolerance_mm else float(np.nanpercentile(grid, 90)), "ceil")
            norm = np.clip(np.nan_to_num(grid, nan=0.0) / vmax, 0, 1)
            col = cv2.applyColorMap((255 * norm).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
            col = (0.55 * col + 0.45 * 255).astype(np.uint8)  # light enough for marks on top
            big = cv2.resize(col, (col.shape[1] * cell, col.shape[0] * cell), interpolation=cv2.INTER_NEAREST)
            mask = cv2.resize(
                np.isfinite(grid).astype(np.uint8), (col.shape[1] * cell, col.shape[0] * cell), interpolation=0
            )
            x0, y0 = frame.plot_box[:2]
            region = img[y0 : y0 + big.shape[0], x0 : x0 + big.shape[1]]
            region[mask > 0] = big[: region.shape[0], : region.shape[1]][mask[: region.shape[0], : region.shape[1]] > 0]
            marks.add("heat")
    if floor is not None:
        _polyline(img, frame, floor, (80, 80, 80), 2, closed=True)
        marks.add("floor")
    labels = Labels((frame.W, frame.H))
    draw_axes(img, frame, labels, grid=vmax is None)
    # tiles
    surveyed, check = [], []
    polylines(img, frame, [o for _, o in outlines], (120, 120, 120), 1)
    for p, _o in outlines:
        marks.add("tile")
        if p.get("check_only"):
            check.append((p, _o))
        elif p.get("surveyed"):
            surveyed.append((p, _o))
    for group, colour, kind in ((surveyed, OI_PURPLE, "surveyed"), (check, OI_ORANGE, "check")):
        for _p, o in group:
            _polyline(img, frame, o, colour, 3, closed=True)
            marks.add(kind)
    for seg in walls:
        _polyline(img, frame, seg, (30, 30, 30), 4)
        labels.reserve_line(*frame.px(seg))  # labels never hide a wall
        marks.add("wall")
    for c in ok:
        d = _floor_dots(c)
        for q in frame.px(d):
            cv2.circle(img, _ip(q), 2 << _SHIFT, _DARK, -1, cv2.LINE_AA, _SHIFT)
        if len(d):
            marks.add("dots")
    # ellipses: one magnification for cameras, one for tiles, both 1-2-5 numbers
    cam_cov = {c.name: c.centre_cov_m2[:2, :2] for c in ok if c.centre_cov_m2 is not None}
    for c in ok:
        if c.name not in cam_cov:
            std = _vec((c.entry.get("std") or {}).get("position_m"), 3)
            if std is not None:
                cam_cov[c.name] = np.diag(std[:2] ** 2)
    cam_mag = tile_mag = None
    if cam_cov:
        big_axis = max(math.sqrt(max(np.linalg.eigvalsh(v).max(), 0.0)) for v in cam_cov.values())
        if big_axis > 0:
            cam_mag = _nice(0.35 / big_axis, "floor") if big_axis * 1 > 0 else None
    pcov = dict(placement_cov or {})
    for p, _ in outlines:
        if str(p.get("id")) not in pcov:
            sxy = _vec(p.get("std_xy_m"), 2)
            if sxy is not None:
                pcov[str(p.get("id"))] = np.diag(sxy**2)
    if pcov:
        big_axis = max(math.sqrt(max(np.linalg.eigvalsh(v).max(), 0.0)) for v in pcov.values())
        if big_axis > 0:
            tile_mag = _nice(0.25 / big_axis, "floor")
    if tile_mag:
        have = [(o.mean(axis=0), pcov[str(p.get("id"))]) for p, o in outlines if str(p.get("id")) in pcov]
        if have:
            polylines(img, frame, ellipses_points([h[0] for h in have], [h[1] for h in have], tile_mag), OI_SKY, 2)
            marks.add("tile_ellipse")
    # cameras: centre, axis arrow, ellipse; label boxes reserved for every camera mark first
    cam_px = {}
    for c in ok:
        assert c.camera is not None  # ok: solved
        q = frame.px(c.camera.position_m[None, :2])[0]
        cam_px[c.name] = q
        labels.reserve((q[0] - 7, q[1] - 7, q[0] + 7, q[1] + 7))
    for _name, pos in planned:
        q = frame.px(pos[None, :2])[0]
        cv2.rectangle(img, _ip(q - 5), _ip(q + 5), _DARK, 1, cv2.LINE_AA, _SHIFT)
        marks.add("planned")
    for c in ok:
        assert c.camera is not None  # ok: solved
        q = cam_px[c.name]
        look = _look_at_xy(c.camera)
        if look is None:
            look = _axis_end_xy(c.camera)
        d = look - c.camera.position_m[:2]
        n = float(np.linalg.norm(d))
        tip = c.camera.position_m[:2] + (d / n * min(n, 1.2) if n > 1e-9 else d)
        _arrow(img, q, frame.px(tip[None])[0], _BLACK, 2)
        labels.reserve_line(q, frame.px(tip[None])[0])
        if cam_mag and c.name in cam_cov:
            _polyline(
                img, frame, ellipse_points(c.camera.position_m[:2], cam_cov[c.name], cam_mag), OI_VERMILLION, 2, True
            )
            marks.add("cam_ellipse")
        cv2.circle(img, _ip(q), 6 << _SHIFT, c.colour_bgr, -1, cv2.LINE_AA, _SHIFT)
        cv2.circle(img, _ip(q), 6 << _SHIFT, _BLACK, 1, cv2.LINE_AA, _SHIFT)
        marks.update({"camera", "axis"})
    # legend and colour bar (reserved before any label is placed)
    x0, y0, x1, y1 = frame.plot_box
    for kind, label, sw in (
        ("camera", "camera centre", lambda im, x, y: cv2.circle(im, (x + 8, y), 6, OI_BLUE, -1, cv2.LINE_AA)),
        ("axis", "viewing direction", lambda im, x, y: cv2.arrowedLine(im, (x, y), (x + 20, y), _BLACK, 2, 8, 0, 0.4)),
        (
            "cam_ellipse",
            f"camera centre 1-sigma x{_fmt_num(cam_mag or 1)}",
            lambda im, x, y: cv2.ellipse(im, (x + 10, y), (10, 5), 0, 0, 360, OI_VERMILLION, 2, cv2.LINE_AA),
        ),
        ("dots", "dots found (back-projected)", lambda im, x, y: cv2.circle(im, (x + 8, y), 2, _DARK, -1)),
        (
            "tile",
            "tile (as solved)",
            lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), (120, 120, 120), 1),
        ),
        (
            "tile_ellipse",
            f"tile 1-sigma x{_fmt_num(tile_mag or 1)}",
            lambda im, x, y: cv2.ellipse(im, (x + 10, y), (10, 5), 0, 0, 360, OI_SKY, 2, cv2.LINE_AA),
        ),
        ("surveyed", "surveyed tile", lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), OI_PURPLE, 3)),
        (
            "check",
            "check tile (held out)",
            lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), OI_ORANGE, 3),
        ),
        ("planned", "planned camera", lambda im, x, y: cv2.rectangle(im, (x + 3, y - 5), (x + 13, y + 5), _DARK, 1)),
        ("wall", "wall", lambda im, x, y: cv2.line(im, (x, y), (x + 20, y), (30, 30, 30), 4)),
        ("floor", "floor outline", lambda im, x, y: cv2.line(im, (x, y), (x + 20, y), (80, 80, 80), 2)),
        (
            "heat",
            "predicted floor error (colour bar)",
            lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), (140, 190, 120), -1),
        ),
    ):
        if kind in marks:
            legend.use(kind, label, sw)
    lb = legend.draw(img, x0, y1 + 50, x1 - x0 - 300)
    labels.reserve(lb)
    if vmax is not None:
        labels.reserve(
            colour_bar(
                img,
                x1 - 260,
                y1 + 64,
                250,
                vmax,
                "floor error std (mm, z = 0)",
                mark=tolerance_mm,
                mark_label="tolerance",
            )
        )
    title = "Floor map (top view, north up): predicted floor error, cameras and tiles"
    _text(img, title, (x0, 24), scale=0.55)
    labels.reserve((0, 0, frame.W, 30))
    for c in sorted(ok, key=lambda c: c.name):
        labels.place(img, c.name, cam_px[c.name], scale=0.45, colour=_BLACK)
    cap = (
        "Seen from above, metres, +X right, +Y up. Colour: the predicted std of a floor point (z = 0) "
        "back-projected through the best calibrated camera seeing it, from each camera's covariance after the "
        "joint solve (per axis, mm)."
        if vmax is not None
        else "Seen from above, metres, +X right, +Y up."
    )
    if cam_mag:
        cap += f" Camera-centre ellipses: 1 sigma in x, y, magnified x{_fmt_num(cam_mag)}."
    if tile_mag:
        cap += f" Tile ellipses: 1 sigma of the tile's position, magnified x{_fmt_num(tile_mag)}."
    cap += " Small dots: the grid dots found in each photo, back-projected onto the floor; they must form the lattice."
    if labels.dropped:
        cap += " Not labelled for lack of room: " + ", ".join(labels.dropped) + "."
    return Figure(img, cap, tuple(labels.placed), legend.kinds, frozenset(marks), dropped=tuple(labels.dropped))


def _correction_xy_mm(p: Mapping) -> np.ndarray | None:
    return _vec(p.get("correction_mm"), 2)


def placement_figure(
    placements: Sequence[dict], target: DominoTarget, *, placement_cov: Mapping[str, np.ndarray] | None = None
) -> Figure | None:
    """Tile corrections (solved minus nominal), magnified, with 1-sigma ellipses and placed labels."""
    cv2 = _cv2()
    outlines = [(p, o) for p, o in ((p, _placement_outline(p, target)) for p in placements) if o is not None]
    corr = [(p, o, c) for p, o in outlines if (c := _correction_xy_mm(p)) is not None]
    if not corr:
        return None
    allp = np.vstack([o for _, o in outlines])
    frame = MapFrame(allp.min(axis=0), allp.max(axis=0), bottom_px=100)
    img = frame.canvas()
    labels = Labels((frame.W, frame.H))
    draw_axes(img, frame, labels)
    legend = Legend()
    marks: set[str] = set()
    cmax = max(float(np.hypot(*c)) for _, _, c in corr)
    pcov = dict(placement_cov or {})
    for p, _ in outlines:
        if str(p.get("id")) not in pcov and (std_xy := _vec(p.get("std_xy_m"), 2)) is not None:
            pcov[str(p.get("id"))] = np.diag(std_xy**2)
    smax = max((math.sqrt(max(np.linalg.eigvalsh(v).max(), 0)) * 1000 for v in pcov.values()), default=0.0)
    ref = max(cmax, smax)
    mag = _nice(0.5 * min(target.tile_length_m, target.tile_width_m) / (ref / 1000.0), "floor") if ref > 0 else 1.0
    polylines(
        img, frame, [o for p, o in outlines if not p.get("surveyed") and not p.get("check_only")], (130, 130, 130)
    )
    polylines(img, frame, [o for p, o in outlines if p.get("surveyed") and not p.get("check_only")], OI_PURPLE, 3)
    polylines(img, frame, [o for p, o in outlines if p.get("check_only")], OI_ORANGE, 3)
    for p, _o in outlines:
        marks.add("check" if p.get("check_only") else "surveyed" if p.get("surveyed") else "tile")
    centres = {}
    have = [(o.mean(axis=0), pcov[str(p["id"])]) for p, o, _ in corr if str(p["id"]) in pcov]
    if have and ref > 0:
        polylines(img, frame, ellipses_points([h[0] for h in have], [h[1] for h in have], mag), OI_SKY, 2)
        marks.add("ellipse")
    for p, o, c in corr:
        centre = o.mean(axis=0)
        a = frame.px(centre[None])[0]
        centres[str(p["id"])] = a
        cv2.circle(img, _ip(a), 2 << _SHIFT, _BLACK, -1, cv2.LINE_AA, _SHIFT)
        b = frame.px((centre + c / 1000.0 * mag)[None])[0]
        _arrow(img, a, b, OI_VERMILLION, 2)
        marks.add("arrow")
        labels.reserve((a[0] - 3, a[1] - 3, a[0] + 3, a[1] + 3))
    x0, y0, x1, y1 = frame.plot_box
    for kind, label, sw in (
        (
            "arrow",
            f"correction x{_fmt_num(mag)}",
            lambda im, x, y: cv2.arrowedLine(im, (x, y), (x + 20, y), OI_VERMILLION, 2, 8, 0, 0.4),
        ),
        (
            "ellipse",
            f"1-sigma x{_fmt_num(mag)}",
            lambda im, x, y: cv2.ellipse(im, (x + 10, y), (10, 5), 0, 0, 360, OI_SKY, 2),
        ),
        ("tile", "tile", lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), (130, 130, 130), 1)),
        ("surveyed", "surveyed tile", lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), OI_PURPLE, 3)),
        (
            "check",
            "check tile (held out)",
            lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), OI_ORANGE, 3),
        ),
    ):
        if kind in marks:
            legend.use(kind, label, sw)
    labels.reserve(legend.draw(img, x0, y1 + 50, x1 - x0))
    bar_mm = _nice(ref, "round") if ref > 0 else 1.0
    L = bar_mm / 1000.0 * mag * frame.ppm
    yb = y1 + 84
    cv2.line(img, (x0, yb), (int(round(x0 + L)), yb), OI_VERMILLION, 3)
    labels.reserve(_text(img, f"= {bar_mm:g} mm (x{mag:g})", (x0 + L + 8, yb + 5), scale=0.45))
    labels.reserve((x0, yb - 5, x0 + L, yb + 5))
    _text(
        img,
        f"Tile placements: joint-solve corrections (solved minus nominal), magnified x{mag:g}",
        (x0, 24),
        scale=0.55,
    )
    labels.reserve((0, 0, frame.W, 30))
    tile_px = min(target.tile_length_m, target.tile_width_m) * frame.ppm
    label_tiles = tile_px >= 14 and len(corr) <= 400  # else unreadable: the ids are in the table
    for p, _o, _ in sorted(corr, key=lambda t: str(t[0]["id"])) if label_tiles else ():
        labels.place(img, str(p["id"]), centres[str(p["id"])], scale=0.4, colour=_DARK)
    cap = (
        f"Each tile as solved (grey; surveyed purple; check tiles orange) with its correction from the nominal pose "
        f"(arrow) and its 1-sigma position ellipse, both magnified x{mag:g}; metres, +X right, +Y up."
    )
    if not label_tiles:
        cap += " The tiles are too small at this scale to label: their ids are in the table below."
    if labels.dropped:
        cap += " Not labelled for lack of room: " + ", ".join(labels.dropped) + "."
    return Figure(img, cap, tuple(labels.placed), legend.kinds, frozenset(marks), dropped=tuple(labels.dropped))


__all__ = [
    "MAP_WIDTH_PX",
    "RESIDUAL_ARROW_FRACTION",
    "RESIDUAL_MAX_WIDTH_PX",
    "common_magnification",
    "floor_map_figure",
    "placement_figure",
    "residual_figure",
    "residual_histogram_figure",
]
