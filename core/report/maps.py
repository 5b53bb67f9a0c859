"""Floor maps of the plan: coverage (pixel-density bands, overlap count) and the predicted
back-projection error, drawn for people (the computation is core.plan.coverage / core.plan.prediction).

Every map is north up with world axes in metres, a scale bar, the evaluation height stated, camera
centres with viewing directions and labels placed so that none overlaps another or a wall, and a
legend of exactly the marks drawn. Colours are colour-blind safe and mean the same in every map:
viridis from dark (worst) to bright yellow (best), grey for "not seen" / "no camera", white
outside the floor.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..geometry.camera_model import TsaiCamera
from .drawing import (
    _BLACK,
    _DARK,
    Figure,
    Labels,
    Legend,
    MapFrame,
    _nice,
    _polyline,
    _text,
    colour_bar,
    draw_axes,
)

if TYPE_CHECKING:
    from ..plan.coverage import CoverageResult
    from ..plan.prediction import Prediction

#: "not seen" / "no camera" (BGR), the same in every map.
UNSEEN_BGR = (170, 170, 170)


def viridis_bgr(t: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 BGR viridis colours of t in [0, 1]."""
    import cv2

    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[None], cv2.COLORMAP_VIRIDIS)[0]
    return lut[np.clip(np.round(np.asarray(t, float) * 255), 0, 255).astype(int)]


def _paint(img, frame: MapFrame, raster, bgr: np.ndarray) -> None:
    """Paint a (rows, cols, 3) raster (north up, over the floor's bounding box) into the frame's plot."""
    import cv2

    rows, cols = raster.shape
    tl = frame.px([[raster.x0_m, raster.y1_m]])[0]
    br = frame.px([[raster.x0_m + cols * raster.resolution_m, raster.y1_m - rows * raster.resolution_m]])[0]
    x0, y0 = int(round(tl[0])), int(round(tl[1]))
    w, h = max(1, int(round(br[0] - tl[0]))), max(1, int(round(br[1] - tl[1])))
    big = cv2.resize(np.ascontiguousarray(bgr), (w, h), interpolation=cv2.INTER_NEAREST)
    H, W = img.shape[:2]
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + w, W), min(y0 + h, H)
    if xb > xa and yb > ya:
        img[ya:yb, xa:xb] = big[ya - y0 : yb - y0, xa - x0 : xb - x0]


def _cameras_and_walls(img, frame, labels: Labels, legend: Legend, marks: set, walls_m, cameras) -> None:
    import cv2

    if walls_m is not None and len(walls_m):
        for a, b in np.asarray(walls_m, dtype=float).reshape(-1, 2, 2):
            _polyline(img, frame, np.array([a, b]), _BLACK, 3)
            p, q = frame.px(np.array([a, b]))
            labels.reserve_line(p, q)  # labels never hide a wall
        marks.add("wall")
        legend.use("wall", "wall", lambda im, x, y: cv2.line(im, (x, y), (x + 20, y), _BLACK, 3))
    if not cameras:
        return
    pos = {}
    for name, cam in cameras.items():
        c = cam.position_m
        p = frame.px(c[None, :2])[0]
        ax = cam.R_cam_world[2, :2]
        ax = ax / max(np.linalg.norm(ax), 1e-9)
        q = frame.px((c[:2] + 0.6 * ax)[None])[0]
        cv2.arrowedLine(img, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), _BLACK, 2, cv2.LINE_AA, tipLength=0.35)
        cv2.circle(img, (int(p[0]), int(p[1])), 5, (255, 255, 255), -1, cv2.LINE_AA)
        cv2.circle(img, (int(p[0]), int(p[1])), 5, _BLACK, 1, cv2.LINE_AA)
        labels.reserve((p[0] - 6, p[1] - 6, p[0] + 6, p[1] + 6))
        labels.reserve_line(p, q)
        pos[name] = p
    marks.add("camera")
    legend.use(
        "camera",
        "camera and viewing direction",
        lambda im, x, y: (
            cv2.circle(im, (x + 4, y), 4, _BLACK, 1, cv2.LINE_AA),
            cv2.arrowedLine(im, (x + 8, y), (x + 21, y), _BLACK, 2, cv2.LINE_AA, 0, 0.35),
        ),
    )
    for name in sorted(pos):
        labels.place(img, name, pos[name], scale=0.45, colour=_BLACK, bg=True)


def _frame_for(raster, cameras, bottom_px: int) -> MapFrame:
    rows, cols = raster.shape
    lo = np.array([raster.x0_m, raster.y1_m - rows * raster.resolution_m])
    hi = np.array([raster.x0_m + cols * raster.resolution_m, raster.y1_m])
    pts = [lo[None], hi[None]] + [c.position_m[None, :2] for c in (cameras or {}).values()]
    allp = np.vstack(pts)
    return MapFrame(allp.min(axis=0), allp.max(axis=0), bottom_px=bottom_px, pad_m=0.3)


def coverage_map_figure(
    result: CoverageResult,
    kind: str = "density",
    *,
    walls_m: np.ndarray | None = None,
    cameras: Mapping[str, TsaiCamera] | None = None,
    title: str | None = None,
    target_height_m: float = 0.0,
) -> Figure:
    """The density-band or overlap map of a :class:`core.plan.coverage.CoverageResult`."""
    import cv2

    from ..plan.coverage import BAND_NAMES, BAND_THRESHOLDS_PX_PER_M

    frame = _frame_for(result.raster, cameras, bottom_px=120)
    img = frame.canvas()
    legend, marks = Legend(), set()
    inside = result.raster.inside
    n_levels = len(BAND_NAMES) if kind == "density" else 6
    if kind == "density":
        idx = result.band.astype(int)
        seen = idx >= 0
    else:
        idx = np.clip(result.overlap_count.astype(int), 0, 6) - 1
        seen = idx >= 0
    t = np.where(seen, idx, 0) / max(n_levels - 1, 1)
    bgr = viridis_bgr(t)
    bgr[~seen] = UNSEEN_BGR
    bgr[~inside] = (255, 255, 255)
    _paint(img, frame, result.raster, bgr)
    labels = Labels((frame.W, frame.H))
    draw_axes(img, frame, labels, grid=False)
    if kind == "density":
        lows = (0.0,) + tuple(BAND_THRESHOLDS_PX_PER_M)
        entries: list[tuple[str, str, tuple[int, ...]]] = [("unseen", "not seen", UNSEEN_BGR)]
        for k, name in enumerate(BAND_NAMES):
            lab = f"{name} (>= {lows[k]:g} px/m)" if k else f"{name} (< {BAND_THRESHOLDS_PX_PER_M[0]:g} px/m)"
            entries.append((f"band{k}", lab, tuple(int(v) for v in viridis_bgr(k / (n_levels - 1)))))
        present = {f"band{k}" for k in np.unique(idx[inside & seen])} | (
            {"unseen"} if np.any(inside & ~seen) else set()
        )
    else:
        entries = [("unseen", "no camera (blind)", UNSEEN_BGR)]
        for n in range(1, 7):
            entries.append(
                (
                    f"n{n}",
                    f"{n}{'+' if n == 6 else ''} camera{'s' if n > 1 else ''}",
                    tuple(int(v) for v in viridis_bgr((n - 1) / 5)),
                )
            )
        present = {f"n{k + 1}" for k in np.unique(idx[inside & seen])} | (
            {"unseen"} if np.any(inside & ~seen) else set()
        )
    for key, lab, col in entries:
        if key in present:
            marks.add(key)
            # the default argument binds this entry's colour; mypy cannot infer a lambda with one
            legend.use(key, lab, lambda im, x, y, c=col: cv2.rectangle(im, (x, y - 7), (x + 20, y + 7), c, -1))  # type: ignore[misc]
    _cameras_and_walls(img, frame, labels, legend, marks, walls_m, cameras)
    x0, _, x1, y1 = frame.plot_box
    labels.reserve(legend.draw(img, x0, y1 + 48, x1 - x0))
    if title is None:
        title = (
            f"Pixel density, EN 62676-4 bands [{result.definition}], target at z = {target_height_m:.2f} m"
            if kind == "density"
            else "Cameras seeing each floor point (z = 0, walls occlude)"
        )
    _text(img, title, (x0, 24), scale=0.55)
    cap = title + ". Top view, north up, metres; grey: not seen; brighter: better."
    return Figure(img, cap, tuple(labels.placed), legend.kinds, frozenset(marks), dropped=tuple(labels.dropped))


def prediction_map_figure(
    prediction: Prediction,
    *,
    px_per_m: float = 40.0,
    max_std_mm: float | None = None,
    floor_m: np.ndarray | None = None,
    walls_m: np.ndarray | None = None,
) -> Figure:
    """The predicted back-projection error (best camera at each floor point, z = 0), viridis with a
    mm colour bar, from a :class:`core.plan.prediction.Prediction`."""
    import cv2
    from scipy.spatial import cKDTree

    from ..plan.layout import points_in_polygon

    pts = [c.floor_points_m for c in prediction.photos if c.floor_points_m is not None and len(c.floor_points_m)]
    allp = np.vstack(pts + ([np.asarray(floor_m, float)] if floor_m is not None else [])) if pts else np.zeros((1, 2))
    allp = np.vstack([allp] + [c.camera.position_m[None, :2] for c in prediction.photos])
    width = int(np.clip((allp.max(axis=0) - allp.min(axis=0))[0] * px_per_m + 80, 500, 1400))
    frame = MapFrame(allp.min(axis=0), allp.max(axis=0), width_px=width, bottom_px=110, pad_m=0.4)
    img = frame.canvas()
    x0, y0, x1, y1 = frame.plot_box
    gx, gy = np.meshgrid(np.arange(x0, x1, 3) + 1.5, np.arange(y0, y1, 3) + 1.5)
    world = frame.world(np.column_stack([gx.ravel(), gy.ravel()]))
    best = np.full(len(world), np.inf)
    for c in prediction.photos:
        if c.floor_points_m is None or len(c.floor_points_m) < 3:
            continue
        hull = cv2.convexHull(c.floor_points_m.astype(np.float32)).reshape(-1, 2).astype(float)
        lo, hi = hull.min(axis=0), hull.max(axis=0)
        inside = np.all((world >= lo) & (world <= hi), axis=1)
        if inside.any():
            inside[inside] = points_in_polygon(world[inside], hull)
        if not inside.any():
            continue
        _, nn = cKDTree(c.floor_points_m).query(world[inside])
        best[inside] = np.minimum(best[inside], c.single_view_floor_std_mm[nn])  # type: ignore[index]  # set with floor_points_m
    finite = np.isfinite(best)
    top = max_std_mm or _nice(float(np.percentile(best[finite], 90)) if finite.any() else 1.0, "ceil")
    bgr = viridis_bgr(1.0 - np.clip(np.where(finite, best, 0) / top, 0, 1))  # bright = accurate
    bgr[~finite] = UNSEEN_BGR
    small = bgr.reshape(gx.shape + (3,))
    big = np.repeat(np.repeat(small, 3, 0), 3, 1)[: y1 - y0, : x1 - x0]
    img[y0 : y0 + big.shape[0], x0 : x0 + big.shape[1]] = big
    legend, marks = Legend(), set()
    labels = Labels((frame.W, frame.H))
    if floor_m is not None:
        _polyline(img, frame, np.asarray(floor_m, float), _DARK, 2, closed=True)
        marks.add("floor")
        legend.use("floor", "floor outline", lambda im, x, y: cv2.line(im, (x, y), (x + 20, y), _DARK, 2))
    draw_axes(img, frame, labels, grid=False)
    if np.any(~finite):
        marks.add("unseen")
        legend.use(
            "unseen",
            "seen by no camera",
            lambda im, x, y: cv2.rectangle(im, (x, y - 7), (x + 20, y + 7), UNSEEN_BGR, -1),
        )
    cams = {c.name: c.camera for c in prediction.photos}
    _cameras_and_walls(img, frame, labels, legend, marks, walls_m, cams)
    marks.add("heat")
    legend.use(
        "heat",
        "predicted error (colour bar)",
        lambda im, x, y: cv2.rectangle(im, (x, y - 7), (x + 20, y + 7), tuple(int(v) for v in viridis_bgr(0.7)), -1),
    )
    labels.reserve(legend.draw(img, x0, y1 + 48, max(200, x1 - x0 - 300)))
    labels.reserve(colour_bar(img, x1 - 270, y1 + 60, 260, top, "predicted floor error std (mm, z = 0)", reverse=True))
    title = f"Predicted floor error before the shoot (dot noise {prediction.sigma_px:g} px, floor z = 0)"
    _text(img, title, (x0, 24), scale=0.55)
    return Figure(img, title + ".", tuple(labels.placed), legend.kinds, frozenset(marks), dropped=tuple(labels.dropped))
