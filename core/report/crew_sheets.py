"""Crew sheets: one PNG per step, a north-up plan view (floorplan image
underneath when the site has one) with walls, the tiles of the step (new ones numbered in laying
order and outlined in orange, lifted ones dashed red), the camera(s) to photograph with their
floor footprint and grid outline, and a side panel listing what to lift, what to lay (kind, corner
in metres, where the tile comes from) and what to photograph, plus a legend.
"""

from __future__ import annotations

import os

import numpy as np

from ..plan.leapfrog import Plan
from ..plan.site import Site
from ..target import DominoTarget, Placement

# ----------------------------------------------------------------------------- crew sheets
_KIND_BGR = {
    "dotted": (40, 40, 40),
    "blank": (150, 150, 150),
    "half_length": (120, 170, 200),
    "half_width": (120, 170, 200),
}
_NEW_BGR = (0, 140, 255)
_LIFT_BGR = (40, 40, 230)
_SURVEY_BGR = (160, 0, 120)
_CAM_BGR = (200, 80, 20)
_GRID_BGR = (40, 180, 40)


class _Canvas:
    def __init__(self, site: Site, max_px: int = 1100, panel_px: int = 470, window=None):
        fl = site.floor_m
        self.lo, self.hi = fl.min(axis=0) - 0.4, fl.max(axis=0) + 0.4
        if window is not None:
            self.lo, self.hi = np.asarray(window[0], float), np.asarray(window[1], float)
        span = self.hi - self.lo
        self.ppm = float(min(90.0, max_px / max(span)))
        self.w_plan = int(np.ceil(span[0] * self.ppm))
        self.h_plan = int(np.ceil(span[1] * self.ppm))
        self.top = 50
        self.panel = panel_px
        self.W = self.w_plan + panel_px
        self.H = max(self.h_plan + self.top + 10, 760)

    def px(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack([(xy[:, 0] - self.lo[0]) * self.ppm, self.top + (self.hi[1] - xy[:, 1]) * self.ppm])

    def ipx(self, xy) -> np.ndarray:
        return np.round(self.px(xy)).astype(np.int32)


def _base_image(site: Site, cv: _Canvas):
    import cv2

    img = np.full((cv.H, cv.W, 3), 255, np.uint8)
    cv2.fillPoly(img, [cv.ipx(site.floor_m)], (238, 238, 238))
    path = site.floorplan_path()
    if path and os.path.exists(path):
        fp = cv2.imread(path, cv2.IMREAD_COLOR)
        if fp is not None:
            # world -> floorplan px is u = u0 + x ppm_f, v = v0 - y ppm_f; sheet px = (x - lo) ppm, top + (hi - y) ppm
            f = site.floorplan
            s = cv.ppm / f.pixels_per_m
            M = np.array(
                [
                    [s, 0.0, -s * f.origin_px[0] - cv.lo[0] * cv.ppm],
                    [0.0, s, cv.top + cv.hi[1] * cv.ppm - s * f.origin_px[1]],
                ]
            )
            warped = cv2.warpAffine(fp, M, (cv.W, cv.H), flags=cv2.INTER_LINEAR, borderValue=(255, 255, 255))
            mask = np.zeros((cv.H, cv.W), np.uint8)
            cv2.fillPoly(mask, [cv.ipx(site.floor_m)], 255)
            faded = (0.35 * warped + 0.65 * 255).astype(np.uint8)
            img[mask > 0] = faded[mask > 0]
    cv2.polylines(img, [cv.ipx(site.floor_m)], True, (160, 160, 160), 1, cv2.LINE_AA)
    for a, b in site.walls_m:
        p = cv.ipx([a, b])
        cv2.line(img, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), (0, 0, 0), 4, cv2.LINE_AA)
    img[:, cv.w_plan :] = 255
    return img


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


def _draw_tile(img, cv: _Canvas, p: Placement, target: DominoTarget, *, outline=None, thick=1):
    import cv2

    poly = cv.ipx(p.outline_world_m(target))
    cv2.fillPoly(img, [poly], _KIND_BGR[p.kind], cv2.LINE_AA)
    for quad in target.dot_corners_local_m(p.kind):
        cv2.fillPoly(img, [cv.ipx(p.local_to_world_m(quad))], (255, 255, 255), cv2.LINE_AA)
    cv2.polylines(img, [poly], True, outline or (90, 90, 90), thick, cv2.LINE_AA)


def _text(img, s, org, scale=0.5, colour=(0, 0, 0), thick=1):
    import cv2

    cv2.putText(img, s, (int(org[0]), int(org[1])), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick, cv2.LINE_AA)


def render_crew_sheet(
    site: Site, plan: Plan, step: int, footprints: dict | None = None, min_px_per_m: float = 60.0
) -> np.ndarray:
    """The crew sheet of one step (BGR uint8; see the module docstring).

    Args:
        site: the site planned.
        plan: the plan.
        step: step index.
        footprints: optional camera name -> list of (N, 2) world polygons (e.g. from
            :func:`core.plan.coverage.camera_coverage`); drawn for the cameras of the step.
        min_px_per_m: when the whole floor would be drawn smaller than this, the sheet zooms to
            the step's tiles and cameras and adds an overview of the whole floor.
    """
    import cv2

    target = plan.target
    st = plan.steps[step]
    by_id = {p.id: p for p in plan.placements}
    prev = set(plan.steps[step - 1].placements) if step else set()
    lifted = sorted(prev - set(st.placements), key=lambda s: int(s[1:]))
    # big sites: zoom to what happens in this step (an overview inset shows where)
    full = _Canvas(site)
    window = None
    if full.ppm < min_px_per_m:
        pts = [by_id[p].outline_world_m(target) for p in list(st.placements) + lifted]
        for name in st.cameras:
            pts.append(np.array([site.camera(name).position_m[:2]]))
            pts += list((footprints or {}).get(name, []))
        pts = np.vstack(pts) if pts else site.floor_m
        lo, hi = pts.min(axis=0) - 1.5, pts.max(axis=0) + 1.5
        size = np.maximum(hi - lo, [12.0, 9.0])
        mid = (lo + hi) / 2
        lo = np.maximum(mid - size / 2, full.lo)
        hi = np.minimum(lo + size, full.hi)
        lo = np.maximum(hi - size, full.lo)
        window = (lo, hi)
    cv = _Canvas(site, window=window)
    img = _base_image(site, cv)
    new_order = {pid: k + 1 for k, (pid, _) in enumerate(st.moves)}
    # camera footprints under everything
    overlay = img.copy()
    for name in st.cameras:
        for poly in (footprints or {}).get(name, []):
            cv2.fillPoly(overlay, [cv.ipx(poly)], (250, 215, 170))
    img = cv2.addWeighted(overlay, 0.6, img, 0.4, 0)
    for pid in lifted:
        _dashed_poly(img, cv.ipx(by_id[pid].outline_world_m(target)), _LIFT_BGR, 2)
    for pid in st.placements:
        p = by_id[pid]
        is_new = pid in new_order
        _draw_tile(img, cv, p, target, outline=_NEW_BGR if is_new else None, thick=3 if is_new else 1)
        if p.surveyed:
            _dashed_poly(img, cv.ipx(p.outline_world_m(target)), _SURVEY_BGR, 3)
    for pid in lifted:
        c = cv.px(by_id[pid].outline_world_m(target)).mean(axis=0)
        cv2.drawMarker(img, (int(c[0]), int(c[1])), _LIFT_BGR, cv2.MARKER_TILTED_CROSS, 14, 2)
    for pid, k in new_order.items():
        c = cv.px(by_id[pid].outline_world_m(target)).mean(axis=0)
        cv2.circle(img, (int(c[0]), int(c[1])), 11, _NEW_BGR, -1, cv2.LINE_AA)
        _text(img, str(k), (c[0] - (4 if k < 10 else 8), c[1] + 5), 0.45, (0, 0, 0), 1)
    planned = {c.name: c for c in plan.cameras}
    for name in st.cameras:
        pc = planned[name]
        g = pc.grid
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
        sc = site.camera(name)
        p = cv.px(np.array(sc.position_m[:2]))[0]
        d = np.subtract(sc.look_at_m[:2], sc.position_m[:2])
        q = cv.px(np.array(sc.position_m[:2]) + 0.8 * d / max(np.linalg.norm(d), 1e-9))[0]
        cv2.arrowedLine(img, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), _CAM_BGR, 3, cv2.LINE_AA, tipLength=0.3)
        cv2.circle(img, (int(p[0]), int(p[1])), 7, _CAM_BGR, -1, cv2.LINE_AA)
        _text(img, name, (p[0] + 9, p[1] - 8), 0.55, _CAM_BGR, 2)
    # other cameras, small
    for sc in site.cameras:
        if sc.name in st.cameras:
            continue
        p = cv.px(np.array(sc.position_m[:2]))[0]
        cv2.circle(img, (int(p[0]), int(p[1])), 3, (150, 150, 150), -1, cv2.LINE_AA)
    # title and panel
    n = len(plan.steps)
    title = f"Step {step} ({step + 1} of {n}): " + (
        f"photograph {', '.join(st.cameras)}" if st.cameras else "transit (no photo): leapfrog the tiles"
    )
    _text(img, title, (10, 32), 0.75, (0, 0, 0), 2)
    x0, y = cv.w_plan + 15, 70
    lines: list[tuple[str, tuple]] = []
    if lifted:
        lines.append((f"1) Lift {len(lifted)} tile(s) (red dashed):", (0, 0, 160)))
        for pid in lifted:
            lines.append((f"   {pid} ({by_id[pid].kind})", (0, 0, 0)))
    if st.moves:
        lines.append((f"{2 if lifted else 1}) Lay {len(st.moves)} tile(s) in this order (orange):", (0, 90, 200)))
        for k, (pid, src) in enumerate(st.moves):
            p = by_id[pid]
            c = p.corner_m
            frm = f"from {src}" if src else "from stock"
            adj = f", against {','.join(p.adjoins[:2])}" if p.adjoins else ""
            lines.append((f"   {k + 1}. {pid} {p.kind} corner ({c[0]:.3f}, {c[1]:.3f}) m, {frm}{adj}", (0, 0, 0)))
            if p.surveyed:
                lines.append(
                    (
                        f"      SURVEY {pid}: measure its corner from the walls (+-{p.sigma_m * 1000:.0f} mm) "
                        "into survey.json",
                        _SURVEY_BGR,
                    )
                )
    if st.cameras:
        lines.append(("Photograph:", _CAM_BGR))
        for name in st.cameras:
            g = planned[name].grid
            lines.append(
                (
                    f"   {name}: {g.rows} x {g.cols} = {g.n_points} dots, dot (0,0) at "
                    f"({g.origin_m[0]:.3f}, {g.origin_m[1]:.3f}) m",
                    (0, 0, 0),
                )
            )
    max_lines = (cv.H - 260 - y) // 19
    if len(lines) > max_lines:
        lines = lines[: max_lines - 1] + [(f"   ... {len(lines) - max_lines + 1} more lines in plan.json", (0, 0, 0))]
    for s, col in lines:
        _text(img, s, (x0, y), 0.42, col, 1)
        y += 19
    if window is not None:
        _overview(img, site, plan, step, window, (x0, cv.H - 250 - 200), (cv.panel - 30, 190))
    # legend
    demo = [
        ("dotted tile", _KIND_BGR["dotted"], None),
        ("blank tile", _KIND_BGR["blank"], None),
        ("half tile", _KIND_BGR["half_length"], None),
        ("newly laid (number = order)", (238, 238, 238), _NEW_BGR),
        ("lifted for this step", (255, 255, 255), _LIFT_BGR),
        ("camera footprint", (250, 215, 170), None),
        ("camera grid", (255, 255, 255), _GRID_BGR),
    ]
    if any(p.surveyed for p in plan.placements):
        demo.append(("surveyed: measure its corner", (255, 255, 255), _SURVEY_BGR))
    y = cv.H - 230 - 24 * (len(demo) - 7)
    _text(img, "Legend", (x0, y), 0.55, (0, 0, 0), 2)
    y += 12
    for label, fill, edge in demo:
        cv2.rectangle(img, (x0, y + 6), (x0 + 30, y + 22), fill, -1)
        cv2.rectangle(img, (x0, y + 6), (x0 + 30, y + 22), edge or (90, 90, 90), 2 if edge else 1)
        _text(img, label, (x0 + 40, y + 20), 0.45)
        y += 24
    # scale bar
    sb = cv.ipx(np.array([[cv.lo[0] + 0.2, cv.lo[1] + 0.15], [cv.lo[0] + 1.2, cv.lo[1] + 0.15]]))
    cv2.line(img, tuple(int(v) for v in sb[0]), tuple(int(v) for v in sb[1]), (0, 0, 0), 3)
    _text(img, "1 m", (sb[0][0], sb[0][1] - 6), 0.45)
    return img


def _overview(img, site: Site, plan: Plan, step: int, window, org, size) -> None:
    """A small whole-floor map with the zoom window (red) and the step's tiles, drawn into ``img``."""
    import cv2

    lo, hi = site.floor_m.min(axis=0), site.floor_m.max(axis=0)
    s = min(size[0] / (hi[0] - lo[0]), size[1] / (hi[1] - lo[1]))

    def px(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return (
            np.column_stack([org[0] + (xy[:, 0] - lo[0]) * s, org[1] + (hi[1] - xy[:, 1]) * s]).round().astype(np.int32)
        )

    cv2.fillPoly(img, [px(site.floor_m)], (238, 238, 238))
    for a, b in site.walls_m:
        p = px([a, b])
        cv2.line(img, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), (60, 60, 60), 1)
    for p in plan.step_placements(step):
        cv2.fillPoly(img, [px(p.outline_world_m(plan.target))], _NEW_BGR)
    w0, w1 = np.asarray(window[0]), np.asarray(window[1])
    cv2.rectangle(img, tuple(int(v) for v in px(w0[None])[0]), tuple(int(v) for v in px(w1[None])[0]), _LIFT_BGR, 2)
    _text(img, "overview (red: area shown)", (org[0], org[1] - 6), 0.42)
