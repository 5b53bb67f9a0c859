"""The report's figures: residual vectors per camera, the floor map, the placement corrections."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..geometry.camera_model import TsaiCamera
from ..target import DominoTarget, yaw_matrix
from .drawing import (
    _BLACK,
    _GREY,
    _RED,
    _SHIFT,
    _arrow,
    _cv2,
    _draw_grid_and_scale,
    _fmt_num,
    _ip,
    _MapFrame,
    _nice,
    _polyline,
    _text,
)
from .gather import _Cam, _site_parts, _vec

#: Largest width of a residual figure, px (larger photos are drawn scaled down).
RESIDUAL_MAX_WIDTH_PX = 800
#: The longest residual vector is drawn about this fraction of the image diagonal.
RESIDUAL_ARROW_FRACTION = 0.07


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
