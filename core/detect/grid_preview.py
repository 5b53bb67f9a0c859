"""A picture of what the grid finder found: the photo with every dot circled and numbered."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from ..detect.detection import GridDetection


def _to_bgr8(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        hi = float(np.nanmax(img)) if img.size else 1.0
        img = np.clip(np.nan_to_num(img.astype(np.float64)) * (255.0 / (hi if hi > 0 else 1.0)), 0, 255).astype(
            np.uint8
        )
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img.copy()


def draw_detection(image: np.ndarray, detection: GridDetection, *, max_side_px: int = 1600) -> np.ndarray:
    """BGR uint8 preview: found dots numbered in the finder's row-major order (0 = grid (0, 0)),
    grid lines along rows and columns, and the diagnostics (or the reason it failed) as a caption.
    A grid found with missing dots (NaN rows): the lines break there, the missing dots are named in
    the caption.

    Args:
        image: the photo, (H, W) or (H, W, C), any dtype.
        detection: core.detect.grid_finder.GridDetection.
        max_side_px: the preview is downscaled so its longer side is at most this.
    """
    img = _to_bgr8(image)
    h, w = img.shape[:2]
    s = min(1.0, max_side_px / max(h, w))
    if s < 1.0:
        img = cv2.resize(img, (int(round(w * s)), int(round(h * s))), interpolation=cv2.INTER_AREA)
    scale_txt = max(0.35, min(img.shape[:2]) / 900.0)
    thick = max(1, int(round(scale_txt * 2)))

    def p(uv):
        return (int(round((uv[0] + 0.5) * s - 0.5)), int(round((uv[1] + 0.5) * s - 0.5)))

    d = detection.diagnostics
    if detection.found:
        pts = detection.points_px.reshape(detection.rows, detection.cols, 2)
        seen = np.all(np.isfinite(pts), axis=2)

        def lines(row, ok, colour):
            # one polyline per run of seen dots (a missing dot breaks the line)
            run: list = []
            for q, o in zip(list(row) + [None], list(ok) + [False]):
                if o:
                    run.append(p(q))
                    continue
                if len(run) > 1:
                    cv2.polylines(img, [np.array(run, np.int32)], False, colour, thick)
                run = []

        for r in range(detection.rows):
            lines(pts[r], seen[r], (255, 160, 0))
        for c in range(detection.cols):
            lines(pts[:, c], seen[:, c], (0, 160, 255))
        for k, uv in enumerate(detection.points_px):
            if not np.all(np.isfinite(uv)):
                continue
            q = p(uv)
            cv2.circle(img, q, max(3, int(6 * scale_txt)), (0, 255, 0), thick)
            cv2.putText(img, str(k), (q[0] + 5, q[1] - 5), cv2.FONT_HERSHEY_SIMPLEX, scale_txt, (0, 0, 0), thick + 2)
            cv2.putText(img, str(k), (q[0] + 5, q[1] - 5), cv2.FONT_HERSHEY_SIMPLEX, scale_txt, (0, 255, 255), thick)
        rms = f", fit {d.residual_rms_px:.2f} px" if d.residual_rms_px is not None else ""
        caption = (
            f"found {detection.rows}x{detection.cols} ({d.polarity} dots{rms}), "
            f"{d.n_candidates} candidates, {d.time_s * 1000:.0f} ms"
        )
        if d.missing_note:
            caption += f"; {d.missing_note}"
        colour = (0, 200, 0)
    else:
        for uv in np.asarray(d.partial_points_px).reshape(-1, 2):
            cv2.circle(img, p(uv), max(3, int(6 * scale_txt)), (0, 0, 255), thick)
        caption = f"not found: {detection.reason}"
        colour = (0, 0, 255)
    _caption(img, caption, colour, scale_txt, thick)
    return img


def _caption(img: np.ndarray, text: str, colour, scale: float, thick: int) -> None:
    """Word-wrapped caption on a dark band at the top."""
    words, lines, cur = text.split(), [], ""
    max_chars = max(20, int(img.shape[1] / (scale * 19)))
    for wd in words:
        if len(cur) + len(wd) + 1 > max_chars and cur:
            lines.append(cur)
            cur = wd
        else:
            cur = f"{cur} {wd}".strip()
    lines.append(cur)
    line_h = int(28 * scale) + 4
    cv2.rectangle(img, (0, 0), (img.shape[1], line_h * len(lines) + 6), (30, 30, 30), -1)
    for i, ln in enumerate(lines):
        cv2.putText(img, ln, (6, line_h * (i + 1)), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick)
