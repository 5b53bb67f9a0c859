"""Grid finder benchmark: production vs. the paper's method vs. cv2.findCirclesGrid, one run.

    .venv/bin/python bench/grid_finder.py            # full run (~100 photos per condition)
    .venv/bin/python bench/grid_finder.py --quick    # smoke run
    .venv/bin/python bench/grid_finder.py --markdown docs/benchmarks/grid_finder.md

Photos come from core.sim.synthetic.images (seeded): for every condition, rows x cols drawn in
3..8 x 3..10, a random camera, exact dot centres. Methods:

* ``production``: ``find_grid`` with default options (auto polarity, no size hint).
* ``paper``: ``find_grid(method="paper")`` given the polarity and the TRUE dot size range
  (0.7 x smallest .. 1.4 x largest dot side), as its GUI user would set them.
* ``cv2``: ``cv2.findCirclesGrid`` (symmetric grid) with a SimpleBlobDetector tuned to the
  truth: blob colour per polarity, area limited to the true dot areas (x0.5 .. x2), circularity
  off (dots are squares), convexity >= 0.8, inertia >= 0.05; without and with
  ``CALIB_CB_CLUSTERING``.

Per condition and method: detection rate (found AND every dot within 2 px of its true match
under the grid's symmetries), WRONG grids (found but some dot > 2 px off: a wrong grid
returned as found), RMS of the centre errors px over correct detections, median time per
photo. ``extra_tiles`` shows a larger lattice than asked: there the right answer is to refuse,
so its "wrong" column counts every grid returned.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import zlib

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if __package__ in (None, ""):
    sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))  # the folder holding domino_grid

from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid  # noqa: E402
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS, grid_photo  # noqa: E402

CONDITIONS = [
    "clean",
    "clutter10",
    "clutter30",
    "blur",
    "low_contrast",
    "jpeg",
    "dark_dots",
    "grazing",
    "distortion",
    "uneven_lighting",
    "noise",
    "size_4000x3000",
    "extra_tiles",
]
METHODS = ["production", "paper", "cv2", "cv2+clustering"]
TARGETS = {
    "clean": 0.99,
    "clutter10": 0.99,
    "blur": 0.99,
    "low_contrast": 0.99,
    "jpeg": 0.99,
    "dark_dots": 0.99,
    "clutter30": 0.95,
}


def _symmetries(T):
    out = [T, T[::-1], T[:, ::-1], T[::-1, ::-1]]
    if T.shape[0] == T.shape[1]:
        out += [np.transpose(t, (1, 0, 2)) for t in out]
    return out


def _errors(points, photo):
    """(R*C,) errors px of points (R*C, 2) against the truth, best grid symmetry."""
    T = photo.points_px.reshape(photo.rows, photo.cols, 2)
    P = np.asarray(points, float).reshape(photo.rows, photo.cols, 2)
    best = None
    for t in _symmetries(T):
        e = np.linalg.norm(t - P, axis=2).ravel()
        if best is None or e.max() < best.max():
            best = e
    return best


def _dot_areas(photo):
    c = photo.dot_corners_px
    return 0.5 * np.abs(
        np.sum(c[:, :, 0] * np.roll(c[:, :, 1], -1, 1) - np.roll(c[:, :, 0], -1, 1) * c[:, :, 1], axis=1)
    )


def run_cv2(image, rows, cols, polarity, areas, clustering):
    params = cv2.SimpleBlobDetector_Params()
    params.filterByColor = True
    params.blobColor = 255 if polarity == "light" else 0
    params.filterByArea = True
    params.minArea = float(0.5 * areas.min())
    params.maxArea = float(2.0 * areas.max())
    params.filterByCircularity = False
    params.filterByConvexity = True
    params.minConvexity = 0.8
    params.filterByInertia = True
    params.minInertiaRatio = 0.05
    detector = cv2.SimpleBlobDetector_create(params)
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if gray.dtype != np.uint8:
        gray = (gray / 257).astype(np.uint8)
    flags = cv2.CALIB_CB_SYMMETRIC_GRID | (cv2.CALIB_CB_CLUSTERING if clustering else 0)
    ok, centres = cv2.findCirclesGrid(gray, (cols, rows), flags=flags, blobDetector=detector)
    if not ok or centres is None:
        return None
    return np.asarray(centres, float).reshape(-1, 2)  # (N, 1, 2) in OpenCV 4, (N, 2) in 5


def run_method(method, photo):
    rows, cols = photo.rows, photo.cols
    pol = photo.conditions.polarity
    areas = _dot_areas(photo)
    t0 = time.perf_counter()
    if method == "production":
        det = find_grid(photo.image, rows, cols)
        pts = det.points_px if det.found else None
    elif method == "paper":
        opts = GridFinderOptions(
            method="paper", polarity=pol, dot_size_range_px=(0.7 * np.sqrt(areas.min()), 1.4 * np.sqrt(areas.max()))
        )
        det = find_grid(photo.image, rows, cols, options=opts)
        pts = det.points_px if det.found else None
    else:
        pts = run_cv2(photo.image, rows, cols, pol, areas, clustering=(method == "cv2+clustering"))
    return pts, time.perf_counter() - t0


def bench(n_small: int, n_big: int, conditions, methods, progress=True):
    stats = {}
    for name in conditions:
        cond = PHOTO_CONDITIONS[name]
        n = n_big if cond.image_size_wh[0] > 1000 else n_small
        rng = np.random.default_rng(zlib.crc32(name.encode()))
        rec = {m: {"found": 0, "wrong": 0, "err": [], "time": []} for m in methods}
        for k in range(n):
            rows, cols = int(rng.integers(3, 9)), int(rng.integers(3, 11))
            photo = grid_photo(rows, cols, cond, rng=10_000 + k)
            for m in methods:
                pts, dt = run_method(m, photo)
                r = rec[m]
                r["time"].append(dt)
                if pts is None:
                    continue
                if name == "extra_tiles":
                    r["wrong"] += 1  # the only right answer is to refuse
                    continue
                e = _errors(pts, photo)
                if e.max() > 2.0:
                    r["wrong"] += 1
                else:
                    r["found"] += 1
                    r["err"].append(e)
            if progress:
                sys.stderr.write(f"\r{name}: {k + 1}/{n}   ")
                sys.stderr.flush()
        if progress:
            sys.stderr.write("\n")
        stats[name] = (n, rec)
    return stats


def table(stats, methods) -> str:
    head = "| condition | n | " + " | ".join(f"{m} det. | {m} wrong | {m} RMS px | {m} ms" for m in methods) + " |"
    sep = "|" + "---|" * (2 + 4 * len(methods))
    lines = [head, sep]
    for name, (n, rec) in stats.items():
        cells = [name, str(n)]
        for m in methods:
            r = rec[m]
            rate = r["found"] / n if name != "extra_tiles" else float("nan")
            rms = np.sqrt(np.mean(np.concatenate(r["err"]) ** 2)) if r["err"] else float("nan")
            cells += [
                "—" if name == "extra_tiles" else f"{100 * rate:.0f}%",
                str(r["wrong"]),
                "—" if not r["err"] else f"{rms:.3f}",
                f"{1e3 * np.median(r['time']):.1f}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def verdict(stats) -> str:
    out = []
    for name, target in TARGETS.items():
        if name in stats:
            n, rec = stats[name]
            rate = rec["production"]["found"] / n
            out.append(
                f"- {name}: detection {100 * rate:.1f}% (target >= {100 * target:.0f}%): "
                f"{'MET' if rate >= target else 'NOT MET'}"
            )
    wrong = sum(rec["production"]["wrong"] for n, rec in stats.values())
    out.append(f"- wrong grids returned by production: {wrong} (target 0): {'MET' if wrong == 0 else 'NOT MET'}")
    if "clean" in stats:
        e = stats["clean"][1]["production"]["err"]
        rms = np.sqrt(np.mean(np.concatenate(e) ** 2)) if e else float("nan")
        out.append(
            f"- centre RMS on clean 640x480: {rms:.4f} px (target <= 0.03): {'MET' if rms <= 0.03 else 'NOT MET'}"
        )
    for name in ("clean", "size_4000x3000"):
        if name in stats and "cv2" in stats[name][1]:
            rec = stats[name][1]
            ours = np.median(rec["production"]["time"])
            theirs = min(np.median(rec[m]["time"]) for m in ("cv2", "cv2+clustering") if m in rec)
            out.append(
                f"- time {name}: production {1e3 * ours:.1f} ms vs cv2.findCirclesGrid (faster variant) "
                f"{1e3 * theirs:.1f} ms: {'MET' if ours <= theirs else 'NOT MET'}"
            )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 8 photos per condition (2 at 4000x3000)")
    ap.add_argument("--n", type=int, default=100, help="photos per 640x480 condition (default 100)")
    ap.add_argument("--n-big", type=int, default=20, help="photos at 4000x3000 (default 20)")
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--markdown", metavar="FILE", help="also write the table and verdict to FILE")
    args = ap.parse_args(argv)
    n_small, n_big = (8, 2) if args.quick else (args.n, args.n_big)
    conditions = [c for c in args.conditions.split(",") if c]
    methods = [m for m in args.methods.split(",") if m]
    t0 = time.time()
    stats = bench(n_small, n_big, conditions, methods)
    text = table(stats, methods)
    ver = verdict(stats) if "production" in methods else ""
    print(text)
    print()
    print(ver)
    print(f"\n(total {time.time() - t0:.0f} s; OpenCV {cv2.__version__}, numpy {np.__version__})")
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(text + "\n\n" + ver + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
