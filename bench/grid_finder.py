"""Grid finder benchmark: production vs. the paper's method vs. cv2.findCirclesGrid, one run.

    .venv/bin/python bench/grid_finder.py            # full run (~100 photos per condition)
    .venv/bin/python bench/grid_finder.py --quick    # smoke run
    .venv/bin/python bench/grid_finder.py --markdown docs/benchmarks/grid_finder.md

Photos come from core.sim.synthetic.images (seeded): for every condition, rows x cols drawn in
3..8 x 3..10, a random camera, exact dot centres; ``raster_*`` conditions from the second,
independent renderer core.sim.synthetic.raster (3..7 x 3..8; other optics, tone curve, sensor,
anti-aliasing, lens model); ``real_photos`` are the 26 photos of tests/data/real_photos (4 x 3
dark squares; no truth: "error" is the distance to core.sim.photo_reference.square_centres_px,
an independent edge-line estimate within ~0.04 px of the truth on renders). Methods:

* ``production``: ``find_grid`` with default options (auto polarity, no size hint), told the
  target's dimensions and dot shape where the photos are not of domino tiles (printed sheets,
  round dots: what a survey's ``target`` says).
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
so its "wrong" column counts every grid returned. A second table puts the finder's stated noise
(``diagnostics.noise_px``, production and baseline) beside the dots' error per axis (RMS over
sqrt 2), medians over the photos found.

``--clock cpu`` times by the process's CPU time (user + system) instead of the wall clock: on a
loaded machine the wall clock also counts the waits for a core, longer for longer calls.
``--baseline DIR`` adds the method ``baseline``: the production finder of another source tree
(e.g. ``git archive main | tar -x -C /tmp/base``), imported under another package name and
timed in the same run, interleaved with the others photo by photo (before / after figures of a
change on the same photos at the same load).
"""

from __future__ import annotations

import argparse
import glob
import importlib
import importlib.util
import os
import sys
import time
import zlib
from dataclasses import dataclass

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


if __package__ in (None, ""):
    from own_tree import bind_own_tree

    bind_own_tree()

from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid, load_image  # noqa: E402
from domino_grid.core.sim.photo_reference import square_centres_px  # noqa: E402
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS, RASTER_CONDITIONS, grid_photo, raster_photo  # noqa: E402
from domino_grid.core.target import DominoTarget  # noqa: E402

REAL_PHOTOS = os.path.join(os.path.dirname(HERE), "tests", "data", "real_photos")
#: the printed sheet of the real photos: 60 mm square lattice, 30 mm dark squares
SHEET = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")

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
    "light_floor",
    "dark_beside",
    "round_dots",
    "textured_floor",
    "raster_clean",
    "raster_clean_round",
    "raster_tiles",
    "raster_camera",
    "raster_camera_round",
    "real_photos",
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
    "light_floor": 0.99,
    "dark_beside": 0.99,
    "round_dots": 0.99,
    "textured_floor": 0.99,
    "raster_clean": 0.99,
    "raster_tiles": 0.99,
    "real_photos": 1.0,
}


@dataclass(frozen=True, eq=False)
class Photo:
    """What a method needs and what it is scored against, whichever source made the photo."""

    image: np.ndarray
    rows: int
    cols: int
    points_px: np.ndarray  # (rows*cols, 2) truth (or the independent estimate for real photos)
    polarity: str
    dot_areas_px: np.ndarray  # (N,) px^2, to tune the baselines as their users would
    target: DominoTarget | None  # told to production (None: its defaults)
    ordered: bool = True  # points_px row-major over the grid (else an unordered reference set)


def _photo_from_grid_photo(p) -> Photo:
    cond = p.conditions
    told = cond.target is not None or cond.dot_shape is not None
    target = None
    if told:
        target = cond.target if cond.target is not None else DominoTarget()
        if cond.dot_shape is not None:
            target = DominoTarget(
                target.tile_length_m, target.tile_width_m, target.dot_size_m, target.dot_polarity, cond.dot_shape
            )
    return Photo(p.image, p.rows, p.cols, p.points_px, cond.polarity, _dot_areas(p), target)


def _photos(name: str, n: int, rng) -> list:
    """The photos of a condition, seeded by its name."""
    if name == "real_photos":
        out = []
        for path in sorted(glob.glob(os.path.join(REAL_PHOTOS, "*", "*.jpg"))):
            img = load_image(path)
            ref, areas = square_centres_px(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
            out.append(Photo(img, 4, 3, ref, "dark", areas, SHEET, ordered=False))
        return out[:n] if n < len(out) else out
    if name.startswith("raster_"):
        cond = RASTER_CONDITIONS[name[len("raster_") :]]
        out = []
        for k in range(n):
            rows, cols = int(rng.integers(3, 8)), int(rng.integers(3, 9))
            p = raster_photo(rows, cols, cond, rng=20_000 + k)
            out.append(Photo(p.image, rows, cols, p.points_px, cond.polarity, p.dot_areas_px, p.target))
        return out
    cond = PHOTO_CONDITIONS[name]
    out = []
    for k in range(n):
        rows, cols = int(rng.integers(3, 9)), int(rng.integers(3, 11))
        out.append(_photo_from_grid_photo(grid_photo(rows, cols, cond, rng=10_000 + k)))
    return out


def _symmetries(T):
    out = [T, T[::-1], T[:, ::-1], T[::-1, ::-1]]
    if T.shape[0] == T.shape[1]:
        out += [np.transpose(t, (1, 0, 2)) for t in out]
    return out


def _errors(points, photo):
    """(R*C,) errors px of points (R*C, 2) against the truth, best grid symmetry; for real
    photos (whose reference is an unordered set of square centres) the nearest reference
    centre of each point."""
    P = np.asarray(points, float).reshape(-1, 2)
    if not photo.ordered:
        d = np.linalg.norm(P[:, None] - photo.points_px[None], axis=2)
        return d.min(axis=1) if d.size else np.full(len(P), np.inf)
    T = photo.points_px.reshape(photo.rows, photo.cols, 2)
    P = P.reshape(photo.rows, photo.cols, 2)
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


#: the clock of :func:`run_method` (``--clock``)
CLOCK = {"now": time.perf_counter}


#: find_grid of the ``--baseline`` tree (set by :func:`load_baseline`)
BASELINE = {}


def load_baseline(tree: str) -> None:
    """Import the grid finder of the source tree ``tree`` (a folder holding core/) as the
    package ``dg_baseline`` (core/ imports only relatively) for the method ``baseline``."""
    init = os.path.join(tree, "__init__.py")
    if not os.path.isfile(os.path.join(tree, "core", "detect", "grid_finder.py")):
        raise SystemExit(f"--baseline {tree}: no core/detect/grid_finder.py there; give the folder holding core/")
    spec = importlib.util.spec_from_file_location("dg_baseline", init, submodule_search_locations=[tree])
    pkg = importlib.util.module_from_spec(spec)
    sys.modules["dg_baseline"] = pkg
    spec.loader.exec_module(pkg)
    gf = importlib.import_module("dg_baseline.core.detect.grid_finder")
    tg = importlib.import_module("dg_baseline.core.target")
    BASELINE.update(find_grid=gf.find_grid, options=gf.GridFinderOptions, target=tg.DominoTarget)


def _baseline_options(target):
    """The baseline tree's options for a target of this tree (its own DominoTarget type)."""
    if target is None:
        return BASELINE["options"]()
    t = BASELINE["target"](
        target.tile_length_m, target.tile_width_m, target.dot_size_m, target.dot_polarity, target.dot_shape
    )
    return BASELINE["options"](target=t)


def run_method(method, photo):
    rows, cols = photo.rows, photo.cols
    pol = photo.polarity
    areas = photo.dot_areas_px
    opts = GridFinderOptions() if photo.target is None else GridFinderOptions(target=photo.target)
    bopts = _baseline_options(photo.target) if method == "baseline" else None
    now = CLOCK["now"]
    t0 = now()
    det = None
    if method == "baseline":
        det = BASELINE["find_grid"](photo.image, rows, cols, options=bopts)
        pts = det.points_px if det.found else None
    elif method == "production":
        det = find_grid(photo.image, rows, cols, options=opts)
        pts = det.points_px if det.found else None
    elif method == "paper":
        opts = GridFinderOptions(
            method="paper",
            polarity=pol,
            dot_size_range_px=(0.7 * np.sqrt(areas.min()), 1.4 * np.sqrt(areas.max())),
            target=opts.target,
        )
        det = find_grid(photo.image, rows, cols, options=opts)
        pts = det.points_px if det.found else None
    else:
        pts = run_cv2(photo.image, rows, cols, pol, areas, clustering=(method == "cv2+clustering"))
    dt = now() - t0
    noise = None if det is None or not det.found else det.diagnostics.noise_px
    return pts, dt, noise


def bench(n_small: int, n_big: int, conditions, methods, progress=True, repeat: int = 1):
    stats = {}
    for name in conditions:
        big = name in PHOTO_CONDITIONS and PHOTO_CONDITIONS[name].image_size_wh[0] > 1000
        n = n_big if big else n_small
        rng = np.random.default_rng(zlib.crc32(name.encode()))
        rec = {m: {"found": 0, "wrong": 0, "err": [], "time": [], "noise": []} for m in methods}
        photos = _photos(name, n, rng)
        n = len(photos)
        for k, photo in enumerate(photos):
            for m in methods:
                pts, dt, noise = run_method(m, photo)
                for _ in range(repeat - 1):  # the time is the best of ``repeat`` runs (a loaded machine)
                    dt = min(dt, run_method(m, photo)[1])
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
                    if noise is not None:  # the finder's stated noise against the error per axis
                        r["noise"].append((noise, float(np.sqrt(np.mean(e**2) / 2.0))))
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


def noise_table(stats, methods) -> str:
    """The finder's stated noise (``diagnostics.noise_px``) against the dots' error per axis (RMS
    over sqrt 2; for real photos against the independent estimate), medians over the found photos."""
    ours = [m for m in methods if m in ("production", "baseline")]
    head = (
        "| condition | "
        + " | ".join(f"{m} stated noise px | error per axis px | {m} stated / error" for m in ours)
        + " |"
    )
    lines = [head, "|" + "---|" * (1 + 3 * len(ours))]
    for name, (_n, rec) in stats.items():
        cells = [name]
        for m in ours:
            v = np.array(rec[m]["noise"]).reshape(-1, 2)
            ok = len(v) > 0
            cells += [
                f"{np.median(v[:, 0]):.3f}" if ok else "—",
                f"{np.median(v[:, 1]):.3f}" if ok else "—",
                f"{np.median(v[:, 0] / np.maximum(v[:, 1], 1e-12)):.2f}" if ok else "—",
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
    for name in stats:  # every condition, the 4000 x 3000 one included
        rec = stats[name][1]
        if "production" not in rec or not any(m in rec for m in ("cv2", "cv2+clustering")):
            continue
        ours = np.median(rec["production"]["time"])
        theirs = min(np.median(rec[m]["time"]) for m in ("cv2", "cv2+clustering") if m in rec)
        line = (
            f"- time {name}: production {1e3 * ours:.1f} ms vs cv2.findCirclesGrid (faster variant) "
            f"{1e3 * theirs:.1f} ms: {'MET' if ours <= theirs else 'NOT MET'} ({ours / theirs:.2f}x)"
        )
        if "baseline" in rec:
            line += f"; baseline tree {1e3 * np.median(rec['baseline']['time']):.1f} ms"
        out.append(line)
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 8 photos per condition (2 at 4000x3000)")
    ap.add_argument("--n", type=int, default=100, help="photos per 640x480 condition (default 100)")
    ap.add_argument("--n-big", type=int, default=20, help="photos at 4000x3000 (default 20)")
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--markdown", metavar="FILE", help="also write the table and verdict to FILE")
    ap.add_argument("--repeat", type=int, default=1, help="time each method this many times per photo, keep the best")
    ap.add_argument("--baseline", metavar="DIR", help="also time the production finder of this source tree")
    ap.add_argument(
        "--clock", choices=("wall", "cpu"), default="wall", help="time by wall clock or by the process's CPU time"
    )
    args = ap.parse_args(argv)
    # process_time: user + system CPU time of the process
    CLOCK["now"] = time.process_time if args.clock == "cpu" else time.perf_counter
    if args.baseline:
        load_baseline(os.path.abspath(args.baseline))
    n_small, n_big = (8, 2) if args.quick else (args.n, args.n_big)
    conditions = [c for c in args.conditions.split(",") if c]
    methods = [m for m in args.methods.split(",") if m]
    if args.baseline and "baseline" not in methods:
        methods.insert(methods.index("production") + 1 if "production" in methods else 0, "baseline")
    t0 = time.time()
    stats = bench(n_small, n_big, conditions, methods, repeat=max(1, args.repeat))
    text = table(stats, methods)
    if "production" in methods or "baseline" in methods:
        text += "\n\nStated noise against the error (medians over the photos found):\n\n" + noise_table(stats, methods)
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
