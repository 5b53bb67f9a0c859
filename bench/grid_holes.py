"""Grid finder benchmark: a grid with dots missing (``GridFinderOptions.max_missing``), one run.

    .venv/bin/python bench/grid_holes.py                       # all parts
    .venv/bin/python bench/grid_holes.py --parts conditions --n 40
    .venv/bin/python bench/grid_holes.py --quick

Parts, each printing max_missing = 0 (today's finder) beside max_missing = 2 on the same photos:

* ``conditions``: every condition of bench/grid_finder.py (its seeded photos, real_photos
  included): photos found by both with bit-identical points (must be all that 0 finds), photos
  whose answer changed, WRONG grids (a found grid with a present dot > 2 px from the truth under
  the grid's symmetries; on ``extra_tiles`` every grid returned is wrong), and refused photos that
  become found.
* ``holes``: clean photos (core.sim.synthetic.grid_photo, seeded) with one dot cut by a border
  (core.sim.synthetic.cut_dot_photo, each side) or hidden by an occluder
  (core.sim.synthetic.occluded_photo: of the board's level or grey, one or two dots): found
  (every present dot within 2 px, the missing one the truth's), wrong, the present dots' centre RMS
  beside the same dots' RMS on the whole photo, and the camera solved by ``calibrate_survey`` from
  the holed photo against the one from the whole photo (position error against the truth, mm;
  the truth's principal point and a position hint given, f and the pose solved).
* ``partly``: dots partly hidden (1-3 of a 4 x 4 or 4 x 5 grid, 15-25 % or half of each), not
  missing: each hidden dot flagged doubtful with a std that covers its error, no good dot flagged,
  the others read as on the whole photo (core.detect.verify, core.detect.production).
* ``aimed``: the sample site's plan met by cameras mounted 1 and 2 degrees off their aim
  (bench/aim_tolerance.py's truth and renderer): photos found / refused / wrong.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import zlib

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

if __package__ in (None, ""):
    from own_tree import bind_own_tree

    bind_own_tree()

from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid  # noqa: E402
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS, cut_dot_photo, grid_photo, occluded_photo  # noqa: E402

sys.path.insert(0, HERE)
import grid_finder as gf_bench  # noqa: E402


def _opts(target, k):
    return GridFinderOptions(max_missing=k) if target is None else GridFinderOptions(target=target, max_missing=k)


def _present_errors(points, photo):
    """(R*C,) errors px (NaN at missing dots) against the truth, best symmetry (bench/grid_finder.py's rule)."""
    P = np.asarray(points, float).reshape(-1, 2)
    if not photo.ordered:
        ok = np.all(np.isfinite(P), axis=1)
        e = np.full(len(P), np.nan)
        d = np.linalg.norm(P[ok][:, None] - photo.points_px[None], axis=2)
        e[ok] = d.min(axis=1) if d.size else np.inf
        return e
    T = photo.points_px.reshape(photo.rows, photo.cols, 2)
    P = P.reshape(photo.rows, photo.cols, 2)
    best = None
    for t in gf_bench._symmetries(T):
        if t.shape != P.shape:
            continue
        e = np.linalg.norm(t - P, axis=2).ravel()
        if best is None or np.nanmax(e) < np.nanmax(best):
            best = e
    return best


def part_conditions(n: int, n_big: int) -> str:
    lines = [
        "| condition | n | found (0) | found (2) | same points | changed | wrong (0) | wrong (2) | refused -> found |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in gf_bench.CONDITIONS:
        big = name in PHOTO_CONDITIONS and PHOTO_CONDITIONS[name].image_size_wh[0] > 1000
        rng = np.random.default_rng(zlib.crc32(name.encode()))
        photos = gf_bench._photos(name, n_big if big else n, rng)
        c = dict(f0=0, f2=0, same=0, changed=0, w0=0, w2=0, gained=0)
        for photo in photos:
            d0 = find_grid(photo.image, photo.rows, photo.cols, options=_opts(photo.target, 0))
            d2 = find_grid(photo.image, photo.rows, photo.cols, options=_opts(photo.target, 2))
            for d, fk, wk in ((d0, "f0", "w0"), (d2, "f2", "w2")):
                if not d.found:
                    continue
                if name == "extra_tiles" or np.nanmax(_present_errors(d.points_px, photo)) > 2.0:
                    c[wk] += 1
                else:
                    c[fk] += 1
            if d0.found:
                same = d2.found and np.array_equal(d0.points_px, d2.points_px, equal_nan=True)
                c["same" if same else "changed"] += 1
            elif d2.found:
                c["gained"] += 1
            sys.stderr.write(f"\r{name}      ")
        lines.append(
            f"| {name} | {len(photos)} | {c['f0']} | {c['f2']} | {c['same']} | {c['changed']} | {c['w0']} | "
            f"{c['w2']} | {c['gained']} |"
        )
        sys.stderr.write("\n")
        print(lines[-1], flush=True)
    return "\n".join(lines)


def _calibrated_error_mm(h, whole: bool, folder: str) -> float:
    from domino_grid.core.io.survey import load_survey
    from domino_grid.core.pipeline import PipelineOptions, calibrate_survey

    img_path = os.path.join(folder, "whole.png" if whole else "holed.png")
    cv2.imwrite(img_path, h.source.image if whole else h.image)
    path = os.path.join(folder, "survey.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(h.survey_dict(img_path, name="cam", whole=whole), fh)
    (o,) = calibrate_survey(load_survey(path), PipelineOptions(max_missing=2)).photos
    if o.status != "ok":
        return float("nan")
    return 1e3 * float(np.linalg.norm(o.camera.position_m - h.source.camera.position_m))


def part_holes(n: int) -> str:
    kinds = ["cut-left", "cut-right", "cut-top", "cut-bottom", "occluded board", "occluded grey", "two occluded"]
    kinds += ["large occluder", "two large occluders"]
    rec = {k: dict(n=0, f0=0, f2=0, wrong=0, wrong_s=0, err=[], base=[], cal=[], cal_base=[]) for k in kinds}
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(n):
            rng = np.random.default_rng([77, seed])
            rows, cols = int(rng.integers(3, 7)), int(rng.integers(3, 8))
            p = grid_photo(rows, cols, PHOTO_CONDITIONS["clean"], rng=10_000 + seed)
            whole = find_grid(p.image, rows, cols)
            cases = []
            for side in ("left", "right", "top", "bottom"):
                h = cut_dot_photo(p, side)
                if h is not None:
                    cases.append(("cut-" + side, h))
            k1, k2 = rng.choice(rows * cols, 2, replace=False)
            cases.append(("occluded board", occluded_photo(p, [k1], rng=seed)))
            cases.append(("occluded grey", occluded_photo(p, [k1], rng=seed, level="grey")))
            cases.append(("two occluded", occluded_photo(p, [k1, k2], rng=seed)))
            big = dict(scale=1.6, turn=True)
            cases.append(("large occluder", occluded_photo(p, [k1], rng=seed, **big)))
            cases.append(("two large occluders", occluded_photo(p, [k1, k2], rng=seed, **big)))
            for kind, h in cases:
                r = rec[kind]
                r["n"] += 1
                d0 = find_grid(h.image, rows, cols)
                d2 = find_grid(h.image, rows, cols, options=GridFinderOptions(max_missing=2))
                r["f0"] += int(d0.found)
                if not d2.found:
                    continue
                gp = gf_bench.Photo(h.image, rows, cols, h.points_px, "light", np.ones(1), None)
                e = _present_errors(d2.points_px, gp)
                # wrong beyond its stated sigma too (a doubtful dot carries its own: bench/aim_tolerance.py)
                r["wrong_s"] += int(bool(np.any(e > np.maximum(2.0, 3.0 * np.nan_to_num(d2.sigma_px)))))
                if np.nanmax(e) > 2.0:
                    r["wrong"] += 1
                    continue
                r["f2"] += 1
                if not d2.missing.any() or not whole.found:
                    continue  # found whole (the occluder read as the dot): no hole to compare
                eb = _present_errors(whole.points_px - np.array(h.offset_px, float), gp)
                ok = np.isfinite(e)
                r["err"].append(e[ok])
                r["base"].append(eb[ok])
                r["cal"].append(_calibrated_error_mm(h, False, folder))
                r["cal_base"].append(_calibrated_error_mm(h, True, folder))
            sys.stderr.write(f"\rholes: {seed + 1}/{n}   ")
    sys.stderr.write("\n")
    lines = [
        "| photos | n | found (0) | found (2) | wrong (2): > 2 px / beyond 3 sigma_px | with holes | "
        "present dots' RMS px (whole photo's) | camera position error mm, median (whole photo's) |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def rms(a):
        return float(np.sqrt(np.mean(np.concatenate(a) ** 2))) if a else float("nan")

    for k, r in rec.items():
        lines.append(
            f"| {k} | {r['n']} | {r['f0']} | {r['f2']} | {r['wrong']} / {r['wrong_s']} | {len(r['err'])} | "
            f"{rms(r['err']):.3f} ({rms(r['base']):.3f}) | "
            f"{np.nanmedian(r['cal']) if r['cal'] else float('nan'):.1f} "
            f"({np.nanmedian(r['cal_base']) if r['cal_base'] else float('nan'):.1f}) |"
        )
    return "\n".join(lines)


def part_partly(n: int) -> str:
    """Dots partly hidden (core.sim.synthetic.occlusion.cover_part_of_dot: 15-25 % of each dot,
    from a random edge, as bench/dot_weights.py hides them; 50 % for "half"), 1-3 of a 4 x 4 or
    4 x 5 grid, seeded, on four conditions: found, every hidden dot flagged doubtful, hidden dots
    beyond 3 of their stated std, good dots flagged, and the other dots' RMS against the whole
    photo's (the grid finder's default options)."""
    from domino_grid.core.sim.synthetic.occlusion import cover_part_of_dot

    lines = [
        "| condition | grids | hidden per grid | found | hidden dots flagged | hidden dots beyond 3 sigma_px "
        "| good dots flagged | good dots' RMS px (whole photo's) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cond in ("clean", "noise", "blur", "distortion"):
        for n_hidden, frac in ((1, None), (2, None), (3, None), (1, 0.5), (2, 0.5)):
            found = flagged = beyond = false = total = 0
            err, base = [], []
            for seed in range(n):
                rng = np.random.default_rng([91, seed, n_hidden])
                rows, cols = 4, int(rng.integers(4, 6))
                p = grid_photo(rows, cols, PHOTO_CONDITIONS[cond], rng=20_000 + seed)
                hidden = rng.choice(rows * cols, n_hidden, replace=False)
                img = p.image
                for k in hidden:
                    f = float(rng.uniform(0.15, 0.25)) if frac is None else frac
                    img = cover_part_of_dot(img, p.dot_corners_px[k], f, edge=int(rng.integers(4)))
                total += n_hidden
                d = find_grid(img, rows, cols)
                whole = find_grid(p.image, rows, cols)
                if not d.found:
                    continue
                found += 1
                D = np.linalg.norm(d.points_px[:, None] - p.points_px[None], axis=2)
                e, is_hidden = D.min(axis=1), np.isin(D.argmin(axis=1), hidden)
                flagged += int(np.sum(is_hidden & d.doubtful))
                beyond += int(np.sum(is_hidden & (e > 3.0 * d.sigma_px)))
                false += int(np.sum(~is_hidden & d.doubtful))
                if whole.found:
                    e0 = np.linalg.norm(whole.points_px[:, None] - p.points_px[None], axis=2).min(axis=1)
                    err.append(e[~is_hidden])
                    base.append(e0[~is_hidden])
            rms = float(np.sqrt(np.mean(np.concatenate(err) ** 2))) if err else float("nan")
            rms0 = float(np.sqrt(np.mean(np.concatenate(base) ** 2))) if base else float("nan")
            label = f"{n_hidden}" + (" half" if frac else "")
            lines.append(
                f"| {cond} | {n} | {label} | {found} | {flagged} / {total} | {beyond} | {false} | {rms:.3f} ({rms0:.3f}) |"
            )
            print(lines[-1], flush=True)
    return "\n".join(lines)


def part_aimed(errors_deg, trials: int, seed: int = 7) -> str:
    from aim_tolerance import aimed_photos  # (bench/: the same truth and renderer)

    from domino_grid.core.plan.leapfrog import PlanOptions, plan_site
    from domino_grid.core.sim.sample_site import sample_site

    site = sample_site()
    plan = plan_site(site, PlanOptions())
    lines = [
        "| aim error | photos | found (0) / refused / wrong | found (2) / refused / wrong | found with holes |",
        "|---|---|---|---|---|",
    ]
    for err in errors_deg:
        c = {0: [0, 0, 0], 2: [0, 0, 0]}
        holes = 0
        n = 0
        for ph, img, uv in aimed_photos(site, plan, err, trials, seed):
            n += 1
            for k in (0, 2):
                g = find_grid(img, ph.grid.rows, ph.grid.cols, options=GridFinderOptions(max_missing=k))
                if not g.found:
                    c[k][1] += 1
                    continue
                ok_pts = np.all(np.isfinite(g.points_px), axis=1)
                off = np.min(np.linalg.norm(g.points_px[ok_pts][:, None] - uv[None], axis=2), axis=1)
                good = bool(np.all(off < np.maximum(2.0, 3.0 * g.sigma_px[ok_pts])))
                c[k][0 if good else 2] += 1
                holes += int(k == 2 and g.missing.any())
            sys.stderr.write(f"\raimed {err:g} deg: {n}   ")
        sys.stderr.write("\n")
        lines.append(f"| {err:g} deg | {n} | {' / '.join(map(str, c[0]))} | {' / '.join(map(str, c[2]))} | {holes} |")
        print(lines[-1], flush=True)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--parts",
        nargs="+",
        default=["holes", "partly", "aimed", "conditions"],
        choices=["conditions", "holes", "partly", "aimed"],
    )
    ap.add_argument("--n", type=int, default=40, help="photos per condition (conditions) and grids (holes)")
    ap.add_argument("--n-big", type=int, default=8, help="photos of the 4000 x 3000 condition")
    ap.add_argument("--aim-errors", type=float, nargs="+", default=[1.0, 2.0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--markdown", metavar="FILE", help="also write the tables to FILE")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.n_big, args.trials = 6, 2, 1
    out = []
    t0 = time.process_time()
    for part in args.parts:
        if part == "conditions":
            out.append(part_conditions(args.n, args.n_big))
        elif part == "holes":
            out.append(part_holes(args.n))
        elif part == "partly":
            out.append(part_partly(args.n))
        else:
            out.append(part_aimed(args.aim_errors, args.trials))
        print("\n" + out[-1] + "\n", flush=True)
    text = "\n\n".join(out) + f"\n\n(CPU {time.process_time() - t0:.0f} s)\n"
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
