"""Crew sheets: what the crew lifts, lays, measures and photographs in each leapfrog step.

Per step, :func:`crew_map` draws a north-up plan of the step's working area (the tiles lifted and
laid, the cameras to photograph and their grids, with a margin; floorplan image underneath when the
site has one) and a small inset of the whole site with the area shown; world axes in metres on the
border, the world origin marked where it is in view (and always in the inset); every tile on the
floor labelled with its id (new ones with their lay order beside it, in an orange disc), each new
tile's reference corner (``corner_m``: the tile's local origin, its min-x, min-y corner at yaw 0)
marked with a filled triangle; lifted tiles dashed with a cross; survey tiles (measure their corner)
purple dashed, the walls they are measured from named on the map; the camera(s) to photograph with
their names, viewing direction and grid outline; other cameras small and grey. Labels are placed so
that none overlaps another (:class:`core.report.drawing.Labels`), and the legend has one entry per
kind of mark drawn.

:func:`render_crew_sheet` puts that map beside a text panel (the PNG sheet); :func:`crew_sheets_html`
writes every step as one printed page each in ``crew_sheets.html`` (images embedded, the lay list,
survey measurements with empty boxes to write the measured distances in, the photos to take).

Survey measurements: a survey tile's reference corner is measured from two walls (of the site's
``walls_m`` and the floor outline's edges, named W1, W2 ... and "floor edge N/E/S/W"), nearly at
right angles, whose perpendicular foot lies on the wall; a third distance, from the first wall to
the tile's second corner along its length, gives the heading. The sheet prints the planned
distances and how the measured ones give ``corner_m`` / ``yaw_deg``.
"""

from __future__ import annotations

import base64
import html as _html
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..plan.leapfrog import Plan
from ..plan.site import Site
from ..target import DominoTarget, Placement
from .drawing import (
    _BLACK,
    _DARK,
    _GREY,
    OI_BLUE,
    OI_GREEN,
    OI_PURPLE,
    OI_VERMILLION,
    Figure,
    Labels,
    Legend,
    _nice,
    _text,
    text_size,
)

if TYPE_CHECKING:
    from ..hints import ArrayLike

_KIND_BGR = {
    "dotted": (40, 40, 40),
    "blank": (150, 150, 150),
    "half_length": (120, 170, 200),
    "half_width": (120, 170, 200),
}
_NEW_BGR = (0, 140, 255)  # orange outline of newly laid tiles (Okabe-Ito orange is (0, 159, 230))
_LIFT_BGR = OI_VERMILLION
_SURVEY_BGR = OI_PURPLE
_CAM_BGR = OI_BLUE
_GRID_BGR = OI_GREEN
#: The working area is drawn at least this large (m), with this margin around what happens (m).
MIN_WINDOW_M = (6.0, 4.5)
WINDOW_MARGIN_M = 1.0


class _Canvas:
    """World XY (m) <-> sheet px for the map part of a sheet (north up), with axis margins."""

    def __init__(self, lo, hi, max_px: int = 1000, left: int = 50, top: int = 46, bottom: int = 40):
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        span = self.hi - self.lo
        self.ppm = float(min(120.0, max_px / max(span)))
        self.left, self.top = left, top
        self.w_plan = int(np.ceil(span[0] * self.ppm))
        self.h_plan = int(np.ceil(span[1] * self.ppm))
        self.W = self.w_plan + left + 12
        self.H = self.h_plan + top + bottom

    def px(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.left + (xy[:, 0] - self.lo[0]) * self.ppm, self.top + (self.hi[1] - xy[:, 1]) * self.ppm]
        )

    def ipx(self, xy) -> np.ndarray:
        return np.round(self.px(xy)).astype(np.int32)


@dataclass(frozen=True)
class WallRef:
    """A wall a survey distance is measured from: name, segment (2, 2) m, unit normal into the room."""

    name: str
    a: np.ndarray
    b: np.ndarray

    def distance_m(self, p: ArrayLike) -> float:
        d = self.b - self.a
        n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-12)
        return float(abs(np.dot(np.asarray(p, float) - self.a, n)))

    def foot_on_wall(self, p: ArrayLike, tol_m: float = 0.05) -> bool:
        d = self.b - self.a
        t = float(np.dot(np.asarray(p, float) - self.a, d) / max(float(np.dot(d, d)), 1e-12))
        return -tol_m <= t * float(np.linalg.norm(d)) <= float(np.linalg.norm(d)) + tol_m


def site_walls(site: Site) -> list[WallRef]:
    """Every wall a crew can measure from: ``walls_m`` as W1, W2, ... and the floor outline's edges
    named by the side they face (floor edge N / E / S / W; others F1, F2 ...)."""
    out = [WallRef(f"W{k + 1}", np.asarray(a, float), np.asarray(b, float)) for k, (a, b) in enumerate(site.walls_m)]
    fl = np.asarray(site.floor_m, float)
    c = fl.mean(axis=0)
    used: dict[str, int] = {}
    for k in range(len(fl)):
        a, b = fl[k], fl[(k + 1) % len(fl)]
        d = b - a
        mid = (a + b) / 2
        n = np.array([-d[1], d[0]])
        if np.dot(n, mid - c) < 0:
            n = -n
        ang = math.degrees(math.atan2(n[1], n[0]))
        side = min((("E", 0), ("N", 90), ("W", 180), ("S", -90), ("W", -180)), key=lambda s: abs(ang - s[1]))[0]
        aligned = min(abs(ang - v) for v in (0, 90, 180, -90, -180)) < 5
        name = f"floor edge {side}" if aligned else f"floor edge F{k + 1}"
        if name in used:
            used[name] += 1
            name = f"{name}{used[name]}"
        else:
            used[name] = 1
        out.append(WallRef(name, a, b))
    return out


def survey_walls(p: Placement, target: DominoTarget, walls: list[WallRef]) -> tuple[WallRef, WallRef] | None:
    """Two walls to measure tile ``p``'s reference corner from: the nearest wall whose foot lies on it,
    then the nearest one at 60-120 degrees to it; None when there are no such two."""
    corner = np.asarray(p.corner_m, float)
    cands = sorted((w for w in walls if w.foot_on_wall(corner)), key=lambda w: w.distance_m(corner))
    for i, w1 in enumerate(cands):
        d1 = (w1.b - w1.a) / max(float(np.linalg.norm(w1.b - w1.a)), 1e-12)
        for w2 in cands[i + 1 :]:
            d2 = (w2.b - w2.a) / max(float(np.linalg.norm(w2.b - w2.a)), 1e-12)
            if abs(float(np.dot(d1, d2))) < 0.5:
                return w1, w2
    return None


def survey_distances(p: Placement, target: DominoTarget, walls: list[WallRef]) -> list[tuple[str, str, float]]:
    """[(what, wall name, planned distance m)] for survey tile ``p``: its reference corner from two
    walls and its second corner (along its length) from the first; [] when no two walls fit."""
    pair = survey_walls(p, target, walls)
    if pair is None:
        return []
    L, _ = target.tile_size_m(p.kind)
    second = p.local_to_world_m(np.array([[L, 0.0]]))[0]
    w1, w2 = pair
    return [
        ("reference corner", w1.name, w1.distance_m(p.corner_m)),
        ("reference corner", w2.name, w2.distance_m(p.corner_m)),
        (f"second corner ({L:.3f} m along the tile)", w1.name, w1.distance_m(second)),
    ]


def _step_parts(plan: Plan, step: int):
    st = plan.steps[step]
    prev = set(plan.steps[step - 1].placements) if step else set()
    lifted = sorted(prev - set(st.placements), key=lambda s: (len(s), s))
    return st, lifted


def _step_photos(plan: Plan, step: int) -> dict:
    """Camera name -> the photo it takes in ``step`` (its main photo, or an extra photo <camera>.sNN)."""
    return {c.camera_name: c for c in plan.step_photos(step)}


def _window(site: Site, plan: Plan, step: int, footprints) -> tuple[np.ndarray, np.ndarray]:
    """The working area of a step (m): lifted and new tiles, the cameras to photograph and their grids."""
    st, lifted = _step_parts(plan, step)
    by_id = {p.id: p for p in plan.placements}
    target = plan.target
    new = [pid for pid, _ in st.moves]
    pts = [by_id[p].outline_world_m(target) for p in new + lifted if p in by_id]
    planned = _step_photos(plan, step)
    for name in st.cameras:
        sc = site.camera(name) if any(c.name == name for c in site.cameras) else None
        if sc is not None:
            pts.append(np.array([sc.position_m[:2]]))
        if name in planned:
            pts.append(planned[name].grid.points_world_m()[:, :2])
    if not pts:
        pts = [p.outline_world_m(target) for p in plan.step_placements(step)] or [site.floor_m]
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - WINDOW_MARGIN_M, allp.max(axis=0) + WINDOW_MARGIN_M
    size = np.maximum(hi - lo, MIN_WINDOW_M)
    mid = (lo + hi) / 2
    flo, fhi = site.floor_m.min(axis=0) - 0.4, site.floor_m.max(axis=0) + 0.4
    size = np.minimum(size, fhi - flo)
    lo = np.clip(mid - size / 2, flo, fhi - size)
    return lo, lo + size


def _dashed_poly(img, pts: np.ndarray, colour, thick=2, dash=8):
    import cv2

    n = len(pts)
    for k in range(n):
        a, b = pts[k].astype(float), pts[(k + 1) % n].astype(float)
        L = float(np.hypot(*(b - a)))
        steps = max(1, int(L // dash))
        for s in range(0, steps, 2):
            p = a + (b - a) * (s / steps)
            q = a + (b - a) * (min(s + 1, steps) / steps)
            cv2.line(img, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), colour, thick, cv2.LINE_AA)


def _base(site: Site, cv: _Canvas) -> np.ndarray:
    import cv2

    img = np.full((cv.H, cv.W, 3), 255, np.uint8)
    cv2.fillPoly(img, [cv.ipx(site.floor_m)], (238, 238, 238))
    path = site.floorplan_path()
    if path and os.path.exists(path):
        fp = cv2.imread(path, cv2.IMREAD_COLOR)
        if fp is not None:
            f = site.floorplan
            assert f is not None  # floorplan_path() gave a path
            s = cv.ppm / f.pixels_per_m
            M = np.array(
                [
                    [s, 0.0, cv.left - s * f.origin_px[0] - cv.lo[0] * cv.ppm],
                    [0.0, s, cv.top + cv.hi[1] * cv.ppm - s * f.origin_px[1]],
                ]
            )
            warped = cv2.warpAffine(fp, M, (cv.W, cv.H), flags=cv2.INTER_LINEAR, borderValue=(255, 255, 255))
            mask = np.zeros((cv.H, cv.W), np.uint8)
            cv2.fillPoly(mask, [cv.ipx(site.floor_m)], 255)
            faded = (0.35 * warped + 0.65 * 255).astype(np.uint8)
            img[mask > 0] = faded[mask > 0]
    cv2.polylines(img, [cv.ipx(site.floor_m)], True, (120, 120, 120), 2, cv2.LINE_AA)
    for a, b in site.walls_m:
        p = cv.ipx([a, b])
        cv2.line(img, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), (0, 0, 0), 4, cv2.LINE_AA)
    return img


def _clear_margins(img, cv: _Canvas) -> None:
    img[: cv.top] = 255
    img[cv.top + cv.h_plan :] = 255
    img[:, : cv.left] = 255
    img[:, cv.left + cv.w_plan :] = 255


def _axes(img, cv: _Canvas) -> None:
    import cv2

    x0, y0, x1, y1 = cv.left, cv.top, cv.left + cv.w_plan, cv.top + cv.h_plan
    cv2.rectangle(img, (x0, y0), (x1, y1), _GREY, 1)
    tick = _nice(max(cv.hi - cv.lo) / 8.0, "round")
    for axis in (0, 1):
        v = math.ceil(cv.lo[axis] / tick) * tick
        while v <= cv.hi[axis] + 1e-9:
            s = f"{v:g}"
            if axis == 0:
                x = int(cv.px([[v, cv.lo[1]]])[0, 0])
                cv2.line(img, (x, y1), (x, y1 + 5), _DARK, 1)
                _text(img, s, (x, y1 + 19), scale=0.42, colour=_DARK, centre=True)
            else:
                y = int(cv.px([[cv.lo[0], v]])[0, 1])
                cv2.line(img, (x0 - 5, y), (x0, y), _DARK, 1)
                _text(img, s, (x0 - 8 - text_size(s, 0.42)[0], y + 5), scale=0.42, colour=_DARK)
            v += tick
    _text(img, "x (m)", (x1 - 40, y1 + 34), scale=0.45, colour=_DARK)
    _text(img, "y (m)", (4, y0 - 6), scale=0.45, colour=_DARK)


def crew_map(
    site: Site, plan: Plan, step: int, footprints: dict | None = None, *, max_px: int = 1000, zoom: bool = True
) -> Figure:
    """The map of one step's crew sheet (see the module docstring).

    Args:
        site: the site planned.  plan: the plan.  step: step index.
        footprints: optional camera name -> list of (N, 2) world polygons (e.g. from
            :func:`core.plan.coverage.camera_coverage`), drawn for the cameras of the step.
        max_px: the longer side of the map, px.
        zoom: draw the step's working area (False: the whole floor).
    """
    import cv2

    target = plan.target
    st, lifted = _step_parts(plan, step)
    by_id = {p.id: p for p in plan.placements}
    if zoom:
        lo, hi = _window(site, plan, step, footprints)
    else:
        lo, hi = site.floor_m.min(axis=0) - 0.4, site.floor_m.max(axis=0) + 0.4
    cv = _Canvas(lo, hi, max_px=max_px)
    img = _base(site, cv)
    legend = Legend()
    marks: set[str] = set()
    labels = Labels((cv.W, cv.H))

    def use(kind, label, sw):
        marks.add(kind)
        legend.use(kind, label, sw)

    new_order = {pid: k + 1 for k, (pid, _) in enumerate(st.moves)}
    if footprints:
        overlay = img.copy()
        for name in st.cameras:
            for poly in footprints.get(name, []):
                cv2.fillPoly(overlay, [cv.ipx(poly)], (250, 215, 170))
        if any(footprints.get(n) for n in st.cameras):
            img = cv2.addWeighted(overlay, 0.6, img, 0.4, 0)
            use(
                "foot",
                "camera's floor view",
                lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), (250, 215, 170), -1),
            )
    use("wall", "wall", lambda im, x, y: cv2.line(im, (x, y), (x + 20, y), _BLACK, 4))
    for pid in lifted:
        _dashed_poly(img, cv.ipx(by_id[pid].outline_world_m(target)), _LIFT_BGR, 2)
    for pid in st.placements:
        p = by_id[pid]
        poly = cv.ipx(p.outline_world_m(target))
        cv2.fillPoly(img, [poly], _KIND_BGR.get(p.kind, (40, 40, 40)), cv2.LINE_AA)
        for quad in target.dot_corners_local_m(p.kind):
            cv2.fillPoly(img, [cv.ipx(p.local_to_world_m(quad))], (255, 255, 255), cv2.LINE_AA)
        is_new = pid in new_order
        cv2.polylines(img, [poly], True, _NEW_BGR if is_new else (90, 90, 90), 3 if is_new else 1, cv2.LINE_AA)
        kind = {"dotted": "dotted", "blank": "blank"}.get(p.kind, "half")
        use(
            kind,
            {"dotted": "dotted tile", "blank": "blank tile", "half": "half tile"}[kind],
            lambda im, x, y, c=_KIND_BGR.get(p.kind, (40, 40, 40)): cv2.rectangle(
                im, (x, y - 6), (x + 20, y + 6), c, -1
            ),
        )
        if is_new:
            use(
                "new",
                "laid in this step (lay order in brackets)",
                lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), _NEW_BGR, 3),
            )
        if p.surveyed:
            _dashed_poly(img, poly.astype(float), _SURVEY_BGR, 3)
            use(
                "survey",
                "survey tile: measure its corner",
                lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), _SURVEY_BGR, 2),
            )
    if lifted:
        use(
            "lift",
            "lift (take up) for this step",
            lambda im, x, y: cv2.drawMarker(im, (x + 10, y), _LIFT_BGR, cv2.MARKER_TILTED_CROSS, 12, 2),
        )
    for pid in lifted:
        c = cv.px(by_id[pid].outline_world_m(target)).mean(axis=0)
        cv2.drawMarker(img, (int(c[0]), int(c[1])), _LIFT_BGR, cv2.MARKER_TILTED_CROSS, 16, 2)
    # reference corners of the new tiles
    for pid in new_order:
        c = cv.px(np.array([by_id[pid].corner_m]))[0]
        yaw = math.radians(by_id[pid].yaw_deg)
        ux, uy = math.cos(yaw), -math.sin(yaw)  # the tile's local x on the sheet (v down)
        vx, vy = -math.sin(yaw), -math.cos(yaw)
        tri = np.array([[c[0], c[1]], [c[0] + 14 * ux, c[1] + 14 * uy], [c[0] + 14 * vx, c[1] + 14 * vy]])
        cv2.fillPoly(img, [np.round(tri).astype(np.int32)], OI_VERMILLION, cv2.LINE_AA)
        use(
            "corner",
            "reference corner (corner_m)",
            lambda im, x, y: cv2.fillPoly(
                im, [np.array([[x + 4, y + 6], [x + 18, y + 6], [x + 4, y - 8]], np.int32)], OI_VERMILLION
            ),
        )
    # cameras
    planned = _step_photos(plan, step)
    names_on_site = {c.name for c in site.cameras}
    for sc in site.cameras:
        if sc.name in st.cameras:
            continue
        p = cv.px(np.array(sc.position_m[:2]))[0]
        if 0 <= p[0] < cv.W and 0 <= p[1] < cv.H:
            cv2.circle(img, (int(p[0]), int(p[1])), 4, (150, 150, 150), -1, cv2.LINE_AA)
            use(
                "other_cam",
                "other camera (not now)",
                lambda im, x, y: cv2.circle(im, (x + 10, y), 4, (150, 150, 150), -1),
            )
    cam_px = {}
    for name in st.cameras:
        if name in planned:
            g = planned[name].grid
            o = np.asarray(g.origin_m)
            rs, cs = np.asarray(g.row_step_m), np.asarray(g.col_step_m)
            h = target.dot_size_m
            u = cs / np.linalg.norm(cs) * h
            v = rs / np.linalg.norm(rs) * h
            quad = np.array(
                [
                    o - u - v,
                    o + (g.cols - 1) * cs + u - v,
                    o + (g.cols - 1) * cs + (g.rows - 1) * rs + u + v,
                    o + (g.rows - 1) * rs - u + v,
                ]
            )
            cv2.polylines(img, [cv.ipx(quad)], True, _GRID_BGR, 2, cv2.LINE_AA)
            use(
                "grid",
                "grid the photo must show",
                lambda im, x, y: cv2.rectangle(im, (x, y - 6), (x + 20, y + 6), _GRID_BGR, 2),
            )
        if name not in names_on_site:
            continue
        sc = site.camera(name)
        p = cv.px(np.array(sc.position_m[:2]))[0]
        d = np.subtract(sc.look_at_m[:2], sc.position_m[:2])
        q = cv.px(np.array(sc.position_m[:2]) + 0.8 * d / max(np.linalg.norm(d), 1e-9))[0]
        cv2.arrowedLine(img, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), _CAM_BGR, 3, cv2.LINE_AA, tipLength=0.3)
        cv2.circle(img, (int(p[0]), int(p[1])), 8, _CAM_BGR, -1, cv2.LINE_AA)
        cam_px[name] = p
        labels.reserve_line(p, q)
        use("cam", "camera to photograph", lambda im, x, y: cv2.circle(im, (x + 10, y), 7, _CAM_BGR, -1, cv2.LINE_AA))
    # world origin where it is in view
    o = cv.px(np.zeros((1, 2)))[0]
    if cv.left <= o[0] <= cv.left + cv.w_plan and cv.top <= o[1] <= cv.top + cv.h_plan:
        _origin(img, o, 40)
        use("origin", "world origin (0, 0), +x, +y", lambda im, x, y: _origin(im, (x + 2, y + 6), 16, text=False))
        labels.reserve((o[0] - 4, o[1] - 44, o[0] + 44, o[1] + 4))
    _clear_margins(img, cv)
    _axes(img, cv)
    # labels: cameras, walls measured from, then every tile id (new ones with the lay order)
    for p in cam_px.values():
        labels.reserve((p[0] - 9, p[1] - 9, p[0] + 9, p[1] + 9))
    for pid in lifted:  # the lift crosses stay visible
        c = cv.px(by_id[pid].outline_world_m(target)).mean(axis=0)
        labels.reserve((c[0] - 9, c[1] - 9, c[0] + 9, c[1] + 9))
    ids_boxes = {}
    walls = site_walls(site)
    for name, p in cam_px.items():
        labels.place(img, name, p, scale=0.55, colour=_CAM_BGR, thickness=2)
    wanted_walls = set()
    for pid in st.placements:
        if by_id[pid].surveyed:
            for _, wname, _ in survey_distances(by_id[pid], target, walls):
                wanted_walls.add(wname)
    for w in walls:
        if w.name in wanted_walls:
            mid = cv.px(((w.a + w.b) / 2)[None])[0]
            mid = np.clip(mid, [cv.left + 5, cv.top + 5], [cv.left + cv.w_plan - 5, cv.top + cv.h_plan - 5])
            labels.place(img, w.name, mid, scale=0.5, colour=_SURVEY_BGR, thickness=2)
    for pid in sorted(st.placements, key=lambda q: (q not in new_order, new_order.get(q, 0), q)):
        c = cv.px(by_id[pid].outline_world_m(target)).mean(axis=0)
        if not (cv.left <= c[0] <= cv.left + cv.w_plan and cv.top <= c[1] <= cv.top + cv.h_plan):
            continue
        text = f"{pid} ({new_order[pid]})" if pid in new_order else pid
        box = labels.place(img, text, c, scale=0.5 if pid in new_order else 0.42, colour=_BLACK, bg=True)
        if box is not None and pid in new_order:
            ids_boxes[pid] = box
    for pid in lifted:
        c = cv.px(by_id[pid].outline_world_m(target)).mean(axis=0)
        labels.place(img, f"lift {pid}", c, scale=0.45, colour=_LIFT_BGR, bg=True)
    n = len(plan.steps)
    title = f"Step {step} ({step + 1} of {n}): " + (
        f"photograph {', '.join(st.cameras)}" if st.cameras else "transit (no photo): leapfrog the tiles"
    )
    _text(img, title, (cv.left, 28), scale=0.65, thickness=2)
    # the legend below the map
    lw, lh = legend.size(max_w=cv.W - 20)
    out = np.full((cv.H + lh + 16, cv.W, 3), 255, np.uint8)
    out[: cv.H] = img
    legend.draw(out, 10, cv.H + 6, cv.W - 20)
    cap = (
        f"Step {step}: the working area, north up, metres (world axes on the border). Tile ids on every tile; "
        "laid in this step: orange, lay order in brackets; the filled triangle is each new tile's reference "
        "corner (corner_m)."
    )
    if labels.dropped:
        cap += " Not labelled for lack of room: " + ", ".join(labels.dropped) + "."
    return Figure(out, cap, tuple(labels.placed), legend.kinds, frozenset(marks), dropped=tuple(labels.dropped))


def _origin(img, o, L: int, text: bool = True) -> None:
    import cv2

    x, y = int(o[0]), int(o[1])
    cv2.arrowedLine(img, (x, y), (x + L, y), _BLACK, 2, cv2.LINE_AA, tipLength=0.25)
    cv2.arrowedLine(img, (x, y), (x, y - L), _BLACK, 2, cv2.LINE_AA, tipLength=0.25)
    cv2.circle(img, (x, y), 4, _BLACK, -1, cv2.LINE_AA)
    if text:
        _text(img, "x", (x + L + 3, y + 5), scale=0.45, colour=_BLACK)
        _text(img, "y", (x - 4, y - L - 5), scale=0.45, colour=_BLACK)


def overview(
    site: Site, plan: Plan, step: int, window: tuple[np.ndarray, np.ndarray], size_px: tuple[int, int] = (300, 220)
) -> np.ndarray:
    """A small whole-site map: the step's tiles, the area the sheet shows (red box), the origin."""
    import cv2

    lo, hi = site.floor_m.min(axis=0) - 0.3, site.floor_m.max(axis=0) + 0.3
    s = min((size_px[0] - 10) / (hi[0] - lo[0]), (size_px[1] - 30) / (hi[1] - lo[1]))
    W, H = int((hi[0] - lo[0]) * s) + 10, int((hi[1] - lo[1]) * s) + 30
    img = np.full((H, W, 3), 255, np.uint8)

    def px(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack([5 + (xy[:, 0] - lo[0]) * s, 25 + (hi[1] - xy[:, 1]) * s]).round().astype(np.int32)

    cv2.fillPoly(img, [px(site.floor_m)], (238, 238, 238))
    cv2.polylines(img, [px(site.floor_m)], True, (120, 120, 120), 1)
    for a, b in site.walls_m:
        p = px([a, b])
        cv2.line(img, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), (40, 40, 40), 2)
    for p in plan.step_placements(step):
        cv2.fillPoly(img, [px(p.outline_world_m(plan.target))], _NEW_BGR)
    w0, w1 = np.asarray(window[0]), np.asarray(window[1])
    cv2.rectangle(img, tuple(int(v) for v in px(w0[None])[0]), tuple(int(v) for v in px(w1[None])[0]), _LIFT_BGR, 2)
    o = px(np.zeros((1, 2)))[0]
    if 0 <= o[0] < W and 0 <= o[1] < H:
        _origin(img, o, 18, text=False)
    _text(img, "whole site: red = area shown; arrows: origin", (5, 16), scale=0.4, colour=_DARK)
    return img


def render_crew_sheet(
    site: Site, plan: Plan, step: int, footprints: dict | None = None, min_px_per_m: float = math.inf
) -> np.ndarray:
    """The crew sheet of one step as one BGR image: the map, the inset and a text panel.

    Args:
        site, plan, step: the step to draw.
        footprints: optional camera name -> list of (N, 2) world polygons of its floor view.
        min_px_per_m: when the whole floor would be drawn at fewer px per metre than this, the
            sheet shows the step's working area with a whole-site inset (default: always; 0: never).
    """
    import cv2

    whole = (site.floor_m.max(axis=0) - site.floor_m.min(axis=0)) + 0.8
    zoom = min_px_per_m > 0 and 1000.0 / max(whole) < min_px_per_m
    fig = crew_map(site, plan, step, footprints, zoom=zoom)
    m = fig.image
    lines = panel_lines(site, plan, step)
    panel_w = max([560] + [text_size(t, 0.45, 2 if b else 1)[0] + 30 for t, _, b in lines])
    ov = overview(site, plan, step, _window(site, plan, step, footprints)) if zoom else None
    need_h = 30 + 20 * len(lines) + (ov.shape[0] + 20 if ov is not None else 0)
    H = max(m.shape[0], need_h)
    img = np.full((H, m.shape[1] + panel_w, 3), 255, np.uint8)
    img[: m.shape[0], : m.shape[1]] = m
    x0, y = m.shape[1] + 12, 40
    if ov is not None:
        img[y : y + ov.shape[0], x0 : x0 + ov.shape[1]] = ov
        y += ov.shape[0] + 24
    for s, col, bold in lines:
        _text(img, s, (x0, y), scale=0.45, colour=col, thickness=2 if bold else 1)
        y += 20
    cv2.line(img, (m.shape[1] + 2, 0), (m.shape[1] + 2, H), _GREY, 1)
    return img


def panel_lines(site: Site, plan: Plan, step: int) -> list[tuple[str, tuple, bool]]:
    """The sheet's text: (line, BGR colour, bold) for lift, lay (with corners), survey and photograph."""
    target = plan.target
    st, lifted = _step_parts(plan, step)
    by_id = {p.id: p for p in plan.placements}
    walls = site_walls(site)
    out: list[tuple[str, tuple, bool]] = []
    k = 1
    if lifted:
        out.append((f"{k}) Lift {len(lifted)} tile(s) (red crosses): {', '.join(lifted)}", _LIFT_BGR, True))
        k += 1
    if st.moves:
        out.append((f"{k}) Lay in this order (orange; corner = reference corner):", _BLACK, True))
        k += 1
        for j, (pid, src) in enumerate(st.moves):
            p = by_id[pid]
            frm = f"from {src}" if src else "from stock"
            adj = f", against {', '.join(p.adjoins[:2])}" if p.adjoins else ""
            out.append(
                (
                    f"  ({j + 1}) {pid} {p.kind}: corner ({p.corner_m[0]:.3f}, {p.corner_m[1]:.3f}) m, {frm}{adj}",
                    _BLACK,
                    False,
                )
            )
    surveys = [by_id[pid] for pid in st.placements if by_id[pid].surveyed and (pid in dict(st.moves) or step == 0)]
    if surveys:
        out.append((f"{k}) Measure from the walls (tape/laser, boxes on crew_sheets.html):", _SURVEY_BGR, True))
        k += 1
        for p in surveys:
            dist = survey_distances(p, target, walls)
            if not dist:
                out.append(
                    (
                        f"  {p.id}: corner ({p.corner_m[0]:.3f}, {p.corner_m[1]:.3f}) m from two walls",
                        _SURVEY_BGR,
                        False,
                    )
                )
            for what, wname, d in dist:
                short = "ref. corner" if what == "reference corner" else "2nd corner"
                out.append((f"  {p.id} {short} to {wname}: plan {d:.3f} m, measured ______", _SURVEY_BGR, False))
    if st.cameras:
        planned = _step_photos(plan, step)
        out.append((f"{k}) Photograph (blue), the whole green grid in view:", _CAM_BGR, True))
        for name in st.cameras:
            g = planned[name].grid if name in planned else None
            desc = f" {g.rows} x {g.cols} = {g.n_points} dots" if g is not None else ""
            photo = f" (photo {planned[name].name})" if name in planned and planned[name].name != name else ""
            out.append((f"  {name}{photo}:{desc}", _BLACK, False))
    return out


# ----------------------------------------------------------------------------- HTML document
_SHEET_CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1em auto;max-width:1100px;padding:0 1em;
     color:#222}
.sheet{break-after:page;page-break-after:always;margin-bottom:2em}
.sheet:last-child{break-after:auto;page-break-after:auto}
h1{font-size:1.3em;margin:.2em 0} h2{font-size:1.05em;margin:.6em 0 .2em}
img{max-width:100%;height:auto;display:block;border:1px solid #ccc}
.cols{display:flex;gap:1em;flex-wrap:wrap;align-items:flex-start} .cols>div{flex:1 1 320px;min-width:0}
table{border-collapse:collapse;width:100%;font-size:.9em;table-layout:fixed}
th,td{border:1px solid #999;padding:.2em .35em;vertical-align:top;overflow-wrap:anywhere;text-align:left}
td.box{height:2em;background:#fff}
.note{color:#555;font-size:.88em}
@media print{body{max-width:none;margin:0;padding:0;font-size:9.5pt} table{font-size:8.5pt}
  .sheet{margin:0}}
"""


def _uri(img: np.ndarray) -> str:
    from ..io.images import encode_png

    return "data:image/png;base64," + base64.b64encode(encode_png(img, what="a crew-sheet map")).decode("ascii")


def crew_sheets_html(site: Site, plan: Plan, footprints: dict | None = None, title: str = "Crew sheets") -> str:
    """Every step as one printed page: the map (working area, inset), the lift / lay / measure /
    photograph lists, and boxes to write the survey measurements in. One self-contained HTML file."""
    e = _html.escape
    target = plan.target
    by_id = {p.id: p for p in plan.placements}
    walls = site_walls(site)
    pages = []
    for k in range(len(plan.steps)):
        st, lifted = _step_parts(plan, k)
        fig = crew_map(site, plan, k, footprints)
        ov = overview(site, plan, k, _window(site, plan, k, footprints))
        meta = ";".join(",".join(str(int(v)) for v in b) for _, b in fig.labels)
        parts = [
            f'<section class="sheet" id="step-{k}"><h1>{e(title)}: step {k} ({k + 1} of {len(plan.steps)})</h1>',
            f'<img src="{_uri(fig.image)}" alt="step {k} map" data-label-boxes="{meta}" '
            f'data-legend="{e(" ".join(fig.legend))}" data-marks="{e(" ".join(sorted(fig.marks)))}">',
            f'<p class="note">{e(fig.caption)}</p><div class="cols"><div>',
        ]
        if lifted:
            parts.append(f"<h2>1. Lift</h2><p>{e(', '.join(lifted))}</p>")
        if st.moves:
            rows = "".join(
                f"<tr><td>{j + 1}</td><td><b>{e(pid)}</b></td><td>{e(by_id[pid].kind)}</td>"
                f"<td>{by_id[pid].corner_m[0]:.3f}, {by_id[pid].corner_m[1]:.3f}</td><td>{by_id[pid].yaw_deg:g}</td>"
                f"<td>{e(src or 'stock')}</td><td>{e(', '.join(by_id[pid].adjoins[:3]) or '-')}</td></tr>"
                for j, (pid, src) in enumerate(st.moves)
            )
            parts.append(
                "<h2>2. Lay, in this order</h2><table><tr><th>#</th><th>Tile</th><th>Kind</th>"
                "<th>Reference corner x, y (m)</th><th>Yaw (deg)</th><th>From</th><th>Against</th></tr>"
                f"{rows}</table>"
            )
        parts.append("</div><div>")
        parts.append(f'<img src="{_uri(ov)}" alt="step {k} site inset">')
        surveys = [by_id[pid] for pid in st.placements if by_id[pid].surveyed and (pid in dict(st.moves) or k == 0)]
        if surveys:
            lines = []
            for p in surveys:
                dist = survey_distances(p, target, walls)
                for what, wname, d in dist:
                    lines.append(
                        f"<tr><td><b>{e(p.id)}</b> {e(what)}</td><td>{e(wname)}</td><td>{d:.3f}</td>"
                        '<td class="box"></td></tr>'
                    )
                if not dist:
                    lines.append(
                        f"<tr><td><b>{e(p.id)}</b> reference corner</td><td>x, y</td>"
                        f'<td>{p.corner_m[0]:.3f}, {p.corner_m[1]:.3f}</td><td class="box"></td></tr>'
                    )
            parts.append(
                "<h2>3. Measure (survey tiles)</h2><table><tr><th>What</th><th>From wall</th><th>Planned (m)</th>"
                "<th>Measured (m)</th></tr>" + "".join(lines) + "</table>"
                '<p class="note">Distances are perpendicular to the wall. The corner_m of the survey entry is the '
                "planned corner moved by the measured minus planned distances along each wall's normal; yaw_deg "
                "changes by atan((second - reference corner distance difference, measured minus planned) / tile "
                "length).</p>"
            )
        if st.cameras:
            planned = _step_photos(plan, k)
            items = "".join(
                f"<li><b>{e(n)}</b>"
                + (f" (photo {e(planned[n].name)})" if n in planned and planned[n].name != n else "")
                + (f": {planned[n].grid.rows} x {planned[n].grid.cols} dots" if n in planned else "")
                + "</li>"
                for n in st.cameras
            )
            parts.append(
                f"<h2>4. Photograph</h2><ul>{items}</ul><p class='note'>The whole green grid in view, "
                "no other dots of this step, in focus.</p>"
            )
        parts.append("</div></div></section>")
        pages.append("".join(parts))
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{e(title)}</title>'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><style>{_SHEET_CSS}</style></head>'
        f"<body>{''.join(pages)}</body></html>\n"
    )
