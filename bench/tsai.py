"""Benchmark: Tsai coplanar calibration (core.calib.tsai) vs cv2.calibrateCamera on single views.

Monte-Carlo over random oblique views of a 6 x 8 domino dot grid (48 dots, pitch 0.382 x
0.510 m), 640 x 480, f = 6 mm, 7.4 um pixels, kappa1 ~ U(0, 0.005) mm^-2, sigma = 0.2 px.
For every view both solvers get the same noisy pixels:

- ours: ``calibrate_coplanar`` (principal point fixed at the image centre, kappa1 fitted);
- OpenCV: ``cv2.calibrateCamera`` on the one view, initial K from the nominal f
  (CALIB_USE_INTRINSIC_GUESS), CALIB_FIX_PRINCIPAL_POINT | CALIB_FIX_ASPECT_RATIO |
  CALIB_ZERO_TANGENT_DIST | CALIB_FIX_K2 | CALIB_FIX_K3 (one radial term k1).

Reported: median and p90 absolute errors of f, kappa1 and the camera centre; the ratio of the
empirical std of the normalised errors (error / Cramer-Rao std at the truth) to 1, i.e.
empirical std / CRB; time per camera. The data follow Tsai's distortion model; OpenCV's k1 is a
polynomial in the undistorted radius, so a second run with kappa1 = 0 (where both models are
exact) is printed too. A third run fits the principal point and checks the global optimum: the
kept solution's SSR is no larger than any start's local optimum nor than an LM run started at
the truth.

Usage: ``.venv/bin/python bench/tsai.py [--views 200] [--quick] [--seed 0]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from domino_grid.core.calib.tsai import (
    _I_CX,
    _I_CY,
    _I_F,
    _I_K,
    TsaiOptions,
    _solve,
    calibrate_coplanar,
    coplanar_cramer_rao,
)
from domino_grid.core.errors import DominoError
from domino_grid.core.sim.synthetic import add_pixel_noise, random_oblique_view

IMG = (640, 480)
PIX = (0.0074, 0.0074)
F_MM = 6.0
SIGMA_PX = 0.2


def make_views(n, seed, kappa_range, distance_range, rows=6, cols=8):
    views = []
    s = 0
    while len(views) < n:
        rng = np.random.default_rng([seed, s])
        s += 1
        try:
            v = random_oblique_view(
                rng,
                rows=rows,
                cols=cols,
                distance_range_m=distance_range,
                f_mm=F_MM,
                pixel_size_mm=PIX,
                image_size_wh=IMG,
                kappa1_range_per_mm2=kappa_range,
            )
        except RuntimeError:
            continue
        views.append((v, add_pixel_noise(v.points_px, SIGMA_PX, rng)))
    return views


def run_ours(P, uv, fit_pp=False, multistart=True, full=True):
    t = time.process_time()
    r = calibrate_coplanar(
        P,
        uv,
        image_size_wh=IMG,
        pixel_size_mm=PIX,
        options=TsaiOptions(
            focal_length_mm=F_MM, fit_principal_point=fit_pp, multistart=multistart, full_optimization=full
        ),
    )
    dt = time.process_time() - t
    c = r.camera
    return dict(
        f=c.f_mm, k=c.kappa1_per_mm2, c=c.position_m, pp=np.array(c.principal_point_px), t=dt, ssr=2 * r.cost, res=r
    )


def run_opencv(P, uv, fit_pp=False):
    K0 = np.array([[F_MM / PIX[0], 0, (IMG[0] - 1) / 2], [0, F_MM / PIX[1], (IMG[1] - 1) / 2], [0, 0, 1.0]])
    flags = (
        cv2.CALIB_USE_INTRINSIC_GUESS
        | cv2.CALIB_FIX_ASPECT_RATIO
        | cv2.CALIB_ZERO_TANGENT_DIST
        | cv2.CALIB_FIX_K2
        | cv2.CALIB_FIX_K3
    )
    if not fit_pp:
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    obj = [P.astype(np.float32)]
    img = [uv.astype(np.float32).reshape(-1, 1, 2)]
    t = time.process_time()
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, IMG, K0.copy(), np.zeros(5), flags=flags, criteria=crit)
    dt = time.process_time() - t
    R, _ = cv2.Rodrigues(rvecs[0])
    c = -R.T @ tvecs[0].ravel()
    f_mm = K[0, 0] * PIX[0]
    k1 = float(np.ravel(dist)[0])
    proj, _ = cv2.projectPoints(P, rvecs[0], tvecs[0], K, dist)
    ssr = float(np.sum((proj.reshape(-1, 2) - uv) ** 2))
    return dict(
        f=f_mm,
        k=-k1 / f_mm**2,
        c=c,
        pp=K[:2, 2].copy(),
        t=dt,
        ssr=ssr,  # Tsai kappa1 ~ -k1 / f^2
        R=R,
        tvec=tvecs[0].ravel(),
    )


def summarise(name, views, runs):
    ef, ek, ec, zf, zc, ts = [], [], [], [], [], []
    for (v, _), r in zip(views, runs):
        cam = v.camera
        C, names, Cpos = coplanar_cramer_rao(cam, v.points_world_m, SIGMA_PX)
        sf = np.sqrt(C[names.index("f_mm"), names.index("f_mm")])
        ef.append(abs(r["f"] - cam.f_mm))
        ek.append(abs(r["k"] - cam.kappa1_per_mm2))
        d = r["c"] - cam.position_m
        ec.append(np.linalg.norm(d))
        zf.append((r["f"] - cam.f_mm) / sf)
        zc.extend(d / np.sqrt(np.diag(Cpos)))
        ts.append(r["t"])
    q = lambda a, p: float(np.percentile(a, p))  # noqa: E731
    return dict(
        name=name,
        f50=q(ef, 50),
        f90=q(ef, 90),
        k50=q(ek, 50),
        k90=q(ek, 90),
        c50=q(ec, 50),
        c90=q(ec, 90),
        rf=float(np.std(zf, ddof=1)),
        rc=float(np.std(zc, ddof=1)),
        t=1e3 * np.median(ts),
    )


def table(rows, title):
    print(f"\n### {title}\n")
    print(
        "| solver | f err median / p90 (mm) | kappa1 err median / p90 (mm^-2) | centre err median / p90 (mm) "
        "| std/CRB f | std/CRB centre | CPU time / camera (ms) |"
    )
    print("|---|---|---|---|---|---|---|")
    for s in rows:
        print(
            f"| {s['name']} | {s['f50']:.4f} / {s['f90']:.4f} | {s['k50']:.2e} / {s['k90']:.2e} | "
            f"{1e3 * s['c50']:.1f} / {1e3 * s['c90']:.1f} | {s['rf']:.3f} | {s['rc']:.3f} | {s['t']:.2f} |"
        )


def section(views, title):
    ours = [run_ours(v.points_world_m, uv) for v, uv in views]
    single = [run_ours(v.points_world_m, uv, multistart=False) for v, uv in views]
    two = [run_ours(v.points_world_m, uv, full=False) for v, uv in views]
    ocv = [run_opencv(v.points_world_m, uv) for v, uv in views]
    table(
        [
            summarise("core.calib.tsai (multistart)", views, ours),
            summarise("core.calib.tsai (single start)", views, single),
            summarise("Tsai two-stage only (paper / Willson)", views, two),
            summarise("cv2.calibrateCamera", views, ocv),
        ],
        title,
    )
    better = np.mean(
        [
            np.linalg.norm(a["c"] - v.camera.position_m) <= np.linalg.norm(b["c"] - v.camera.position_m) + 1e-6
            for (v, _), a, b in zip(views, ours, ocv)
        ]
    )
    print(
        f"\nviews where our centre error <= OpenCV's (+1 um): {100 * better:.0f}%; "
        f"median SSR ours {np.median([r['ssr'] for r in ours]):.3f} px^2 vs OpenCV "
        f"{np.median([r['ssr'] for r in ocv]):.3f} px^2"
    )


def global_optimum_section(views, title):
    """Principal point fitted: is the kept solution the global least-squares optimum?"""
    free = list(range(6)) + [_I_F, _I_K, _I_CX, _I_CY]
    n_ok = n_same = n_le_truth = n_le_start = n_le_ocv = n_single_worse = 0
    worst_ratio, worst_single = 1.0, 1.0
    e_pp, e_pp_ocv, ts, ts_ocv = [], [], [], []
    failed = []
    for v, uv in views:
        cam = v.camera
        try:
            r = run_ours(v.points_world_m, uv, fit_pp=True)
        except DominoError as e:
            failed.append(type(e).__name__)
            continue
        n_ok += 1
        res = r["res"]
        costs = np.array(res.start_costs)
        n_same += int(costs.max() <= costs.min() * (1 + 1e-6))
        worst_ratio = max(worst_ratio, float(costs.max() / res.cost))
        n_le_start += int(res.cost <= costs.min() * (1 + 1e-12))
        p_true = np.array([0, 0, 0, *cam.t_cam_world_m, cam.f_mm, cam.kappa1_per_mm2, *cam.principal_point_px])
        _, _, c_truth = _solve(v.points_world_m, uv, PIX, cam.R_cam_world, p_true, free, 400)
        n_le_truth += int(res.cost <= c_truth * (1 + 1e-9))
        single = calibrate_coplanar(
            v.points_world_m,
            uv,
            image_size_wh=IMG,
            pixel_size_mm=PIX,
            options=TsaiOptions(
                focal_length_mm=F_MM,
                fit_principal_point=True,
                multistart=False,
                check_outliers=False,
                max_rel_std_f=np.inf,
            ),
        )
        n_single_worse += int(single.cost > res.cost * (1 + 1e-6))
        worst_single = max(worst_single, float(single.cost / res.cost))
        o = run_opencv(v.points_world_m, uv, fit_pp=True)
        p_ocv = np.array([0, 0, 0, *o["tvec"], o["f"], o["k"], *o["pp"]])
        _, _, c_ocv = _solve(v.points_world_m, uv, PIX, o["R"], p_ocv, free, 400)
        n_le_ocv += int(res.cost <= c_ocv * (1 + 1e-9))
        e_pp.append(np.linalg.norm(r["pp"] - cam.principal_point_px))
        e_pp_ocv.append(np.linalg.norm(o["pp"] - cam.principal_point_px))
        ts.append(r["t"])
        ts_ocv.append(o["t"])
    n = n_ok
    print(f"\n### {title}\n")
    print("| check | value |\n|---|---|")
    print(f"| views solved / refused | {n} / {len(failed)} ({', '.join(sorted(set(failed))) or '-'}) |")
    print(f"| kept SSR <= every start's local optimum | {n_le_start}/{n} |")
    print(f"| kept SSR <= LM started at the truth | {n_le_truth}/{n} |")
    print(f"| kept SSR <= LM started at OpenCV's solution (k1, pp free) | {n_le_ocv}/{n} |")
    print(f"| all starts reached the same optimum | {n_same}/{n} (worst start SSR / kept: {worst_ratio:.3f}) |")
    print(
        f"| a single start (Tsai chain) stopped at a worse optimum | {n_single_worse}/{n} "
        f"(worst SSR ratio {worst_single:.3f}) |"
    )
    if n:
        print(
            f"| principal point error median: ours / OpenCV (px) | {np.median(e_pp):.1f} / {np.median(e_pp_ocv):.1f} |"
        )
        print(f"| CPU time / camera: ours / OpenCV (ms) | {1e3 * np.median(ts):.2f} / {1e3 * np.median(ts_ocv):.2f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="30 views")
    args = ap.parse_args(argv)
    n = 30 if args.quick else args.views
    dist_range = (3.0, 6.0)
    views = make_views(n, args.seed, (0.0, 0.005), dist_range)
    d = [np.linalg.norm(v.camera.position_m) for v, _ in views]
    tilt = [np.degrees(np.arccos(abs(v.camera.R_cam_world[2, 2]))) for v, _ in views]
    print(f"# Tsai coplanar benchmark: {n} views, 6x8 grid (48 dots), sigma {SIGMA_PX} px, seed {args.seed}")
    print(
        f"camera distance from the grid centre {min(d):.1f}-{max(d):.1f} m (requested {dist_range}; the grid must "
        f"fit the 43-degree view), tilt from frontal {min(tilt):.0f}-{max(tilt):.0f} deg; cv2 {cv2.__version__}"
    )
    section(views, "kappa1 ~ U(0, 0.005) mm^-2 (Tsai's distortion model)")
    views0 = make_views(n, args.seed + 1, (0.0, 0.0), dist_range)
    section(views0, "kappa1 = 0 (both distortion models exact)")
    m = max(10, n // 4)
    global_optimum_section(views[:m], "Principal point fitted, 6x8 grid (global optimum check)")
    views33 = make_views(m, args.seed + 2, (0.0, 0.005), dist_range, rows=3, cols=3)
    global_optimum_section(views33, "Principal point fitted, 3x3 grid (9 dots; global optimum check)")


if __name__ == "__main__":
    main()
