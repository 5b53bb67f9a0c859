"""Benchmark: joint network calibration (core.calib.network_solver) on a simulated Olsen-Hoover site.

Run: ``.venv/bin/python bench/network.py [--quick] [--md docs/benchmarks/network.md]``

Scores against the truth, side by side in one run:

- joint: :func:`solve_network` (cameras + placements + priors), initialised by per-camera Tsai.
- tsai: per-camera Tsai coplanar (core.calib.tsai) on the NOMINAL placements (Olsen & Hoover's method).
- pnp: OpenCV solvePnP with the NOMINAL lens K (f = focal_length_mm, principal point at the image
  centre, no distortion) on the nominal placements.
- calib1: OpenCV calibrateCamera on the single view (nominal K as guess; principal point, aspect
  and tangential fixed; k1 estimated, k2 = k3 = 0) on the nominal placements.
- ml: the solver started from the TRUE cameras and placements (the ML/MAP optimum of the same
  correspondences and priors, for the "within 1.1x of the optimum" check).

Figures: world error = the TRUE (noise-free) image positions of the dots back-projected to the
floor through the ESTIMATED cameras, against the dots' TRUE world positions (mean / max mm);
camera-centre error (mm); RMS reprojection (px); and, labelled as such, the paper-style residual
(Olsen & Hoover's 4.3 mm): the MEASURED dots back-projected through the estimated cameras against
the world coordinates each method used for calibration (nominal, or the refined placements).
"""

from __future__ import annotations

import argparse
import pathlib
import resource
import sys
import time
import tracemalloc

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))

import cv2  # noqa: E402

from domino_grid.core.calib.network_solver import NetworkOptions, pnp_initial_camera, predict_network, solve_network  # noqa: E402
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar  # noqa: E402
from domino_grid.core.errors import CalibrationError  # noqa: E402
from domino_grid.core.sim.synthetic import simulated_site  # noqa: E402

SIGMA_PX = 0.15
PAPER_WORLD_MM = 4.3


# ------------------------------------------------------------------------------- baselines
def tsai_cameras(net):
    out = []
    for j, ph in enumerate(net.photos):
        try:
            r = calibrate_coplanar(
                net.nominal_world_points(j),
                ph.points_px,
                image_size_wh=ph.camera_true.image_size_wh,
                pixel_size_mm=ph.camera_true.pixel_size_mm,
                options=TsaiOptions(focal_length_mm=ph.focal_length_mm, check_outliers=False),
            )
            out.append(r.camera)
        except CalibrationError:
            out.append(pnp_cameras_one(net, j))
    return out


def pnp_cameras_one(net, j):
    ph = net.photos[j]
    return pnp_initial_camera(
        net.nominal_world_points(j),
        ph.points_px,
        f_mm=ph.focal_length_mm,
        pixel_size_mm=ph.camera_true.pixel_size_mm,
        image_size_wh=ph.camera_true.image_size_wh,
    )


class CvCamera:
    """An OpenCV pinhole + (k1) camera with backproject_to_plane / project like TsaiCamera."""

    def __init__(self, K, dist, rvec, tvec):
        self.K, self.dist = K, dist
        self.R, _ = cv2.Rodrigues(rvec)
        self.t = np.asarray(tvec, dtype=float).reshape(3)

    @property
    def position_m(self):
        return -self.R.T @ self.t

    def project(self, P):
        uv, _ = cv2.projectPoints(
            np.asarray(P, dtype=np.float64).reshape(-1, 1, 3), cv2.Rodrigues(self.R)[0], self.t, self.K, self.dist
        )
        return uv.reshape(-1, 2)

    def backproject_to_plane(self, uv, z_m=0.0):
        n = cv2.undistortPoints(np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2), self.K, self.dist).reshape(-1, 2)
        d = np.column_stack([n, np.ones(len(n))]) @ self.R  # world directions
        c = self.position_m
        s = (z_m - c[2]) / d[:, 2]
        return c + d * s[:, None]


def calib1_cameras(net):
    out = []
    flags = (
        cv2.CALIB_USE_INTRINSIC_GUESS
        | cv2.CALIB_FIX_PRINCIPAL_POINT
        | cv2.CALIB_FIX_ASPECT_RATIO
        | cv2.CALIB_ZERO_TANGENT_DIST
        | cv2.CALIB_FIX_K2
        | cv2.CALIB_FIX_K3
    )
    for j, ph in enumerate(net.photos):
        c = ph.camera_true
        K = np.array(
            [
                [ph.focal_length_mm / c.pixel_size_mm[0], 0, (c.image_size_wh[0] - 1) / 2],
                [0, ph.focal_length_mm / c.pixel_size_mm[1], (c.image_size_wh[1] - 1) / 2],
                [0, 0, 1.0],
            ]
        )
        P = net.nominal_world_points(j).astype(np.float32).reshape(-1, 1, 3)
        uv = ph.points_px.astype(np.float32).reshape(-1, 1, 2)
        _, K2, dist, rv, tv = cv2.calibrateCamera([P], [uv], tuple(c.image_size_wh), K.copy(), np.zeros(5), flags=flags)
        out.append(CvCamera(K2, dist.reshape(-1), rv[0], tv[0]))
    return out


def pnp_cv_cameras(net):
    out = []
    for j in range(len(net.photos)):
        cam = pnp_cameras_one(net, j)
        out.append(cam)
    return out


# ------------------------------------------------------------------------------- scoring
def score(net, cams, calib_world=None):
    """World error (mm), camera-centre error (mm), RMS px, paper-style residual (mm)."""
    w_err, p_err, rep = [], [], []
    for j, ph in enumerate(net.photos):
        P_true = net.true_world_points(j)
        B = cams[j].backproject_to_plane(ph.points_px_true, 0.0)
        w_err.append(np.linalg.norm(B[:, :2] - P_true[:, :2], axis=1))
        Pc = net.nominal_world_points(j) if calib_world is None else calib_world[j]
        Bm = cams[j].backproject_to_plane(ph.points_px, 0.0)
        p_err.append(np.linalg.norm(Bm[:, :2] - Pc[:, :2], axis=1))
        rep.append(np.linalg.norm(cams[j].project(Pc) - ph.points_px, axis=1))
    w = np.concatenate(w_err) * 1000
    p = np.concatenate(p_err) * 1000
    rp = np.concatenate(rep)
    cc = (
        np.linalg.norm(np.array([c.position_m for c in cams]) - [c.position_m for c in net.true_cameras()], axis=1)
        * 1000
    )
    return dict(
        world_mean=w.mean(),
        world_max=w.max(),
        cam_mean=cc.mean(),
        cam_max=cc.max(),
        rms_px=float(np.sqrt(np.mean(rp**2))),
        paper_mean=p.mean(),
    )


def refined_world(net, res):
    """The world coordinates the joint solver used for each photo's dots (refined placements)."""
    out = []
    ref = {p.id: p for p in res.placements}
    for j, ph in enumerate(net.photos):
        P = net.nominal_world_points(j)
        ids = net.dot_placements(j)
        W = P.copy()
        for d, pid in enumerate(ids):
            nom = net.placement(pid, true=False)
            q = (P[d, :2] - np.asarray(nom.corner_m)) @ np.array(
                [
                    [np.cos(np.radians(nom.yaw_deg)), -np.sin(np.radians(nom.yaw_deg))],
                    [np.sin(np.radians(nom.yaw_deg)), np.cos(np.radians(nom.yaw_deg))],
                ]
            )
            dots = net.target.dot_centres_local_m("dotted")
            q = dots[np.argmin(np.linalg.norm(dots - q, axis=1))]
            r = ref.get(f"{pid}@{ph.step}") or ref[pid]
            W[d, :2] = r.local_to_world_m(q[None])[0]
        out.append(W)
    return out


VARIANTS = {
    "open chain": dict(),
    "loop closed": dict(close_loop=True),
    "4 surveyed (2 mm)": dict(n_surveyed=4),
    "loop closed + 4 surveyed": dict(close_loop=True, n_surveyed=4),
}


def run_variant(kw, seeds):
    rows = {k: [] for k in ("joint", "tsai", "pnp", "calib1", "ml")}
    extra = dict(
        ratio_ml=[],
        cost_ml=[],
        z_cam=[],
        z_pl=[],
        e_cam=[],
        s_cam=[],
        e_pl=[],
        s_pl=[],
        t=[],
        loops=[],
        true_gap=[],
        pred_ratio=[],
    )
    opts = NetworkOptions()
    for seed in seeds:
        net = simulated_site(12, seed=seed, sigma_px=SIGMA_PX, **kw)
        init = tsai_cameras(net)
        t0 = time.perf_counter()
        res = solve_network(net.problem(init), opts)
        extra["t"].append(time.perf_counter() - t0)
        rows["joint"].append(score(net, res.cameras, refined_world(net, res)))
        rows["tsai"].append(score(net, init))
        rows["pnp"].append(score(net, pnp_cv_cameras(net)))
        rows["calib1"].append(score(net, calib1_cameras(net)))
        prob_ml = net.problem(net.true_cameras())
        import dataclasses

        prob_ml = dataclasses.replace(prob_ml, initial_placements=net.placements_true)
        ml = solve_network(prob_ml, opts)
        rows["ml"].append(score(net, ml.cameras, refined_world(net, ml)))
        extra["ratio_ml"].append(rows["joint"][-1]["world_mean"] / rows["ml"][-1]["world_mean"])
        extra["cost_ml"].append(res.cost / ml.cost)
        cov = res.covariance
        ec = np.array([c.position_m for c in res.cameras]) - [c.position_m for c in net.true_cameras()]
        extra["e_cam"].append(ec), extra["s_cam"].append(cov.camera_centre_std_m)
        true = {p.id: p for p in net.placements_true}
        ep = np.array([np.subtract(p.corner_m, true[p.id].corner_m) for p in res.placements])
        keep = cov.placement_std_m[:, 0] > 0
        extra["e_pl"].append(ep[keep]), extra["s_pl"].append(cov.placement_std_m[keep])
        if res.loop_closures:
            lc = res.loop_closures[0]
            extra["loops"].append(lc)
        if seed == seeds[0]:
            pred = predict_network(net.problem(init, measured=False), SIGMA_PX)
            extra["pred_ratio"].append(np.median(pred.placement_std_m[keep] / cov.placement_std_m[keep]))
    return rows, extra


def mean_rows(rows):
    return {k: {m: float(np.mean([r[m] for r in v])) for m in v[0]} for k, v in rows.items()}


def scaling(ns, seed=1):
    out = []
    for n in ns:
        net = simulated_site(n, seed=seed, sigma_px=SIGMA_PX, close_loop=True)
        init = [pnp_cameras_one(net, j) for j in range(n)]
        prob = net.problem(init)
        tracemalloc.start()
        t0 = time.perf_counter()
        res = solve_network(prob)
        dt = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        n_par = 8 * n + 3 * (len(res.placements) - 1)
        out.append(
            dict(
                n=n,
                placements=len(res.placements),
                dots=int(sum(res.n_points)),
                params=n_par,
                time_s=dt,
                peak_mb=peak / 2**20,
                rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                rms=res.rms_px_total,
                faults=len(res.faults),
            )
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds per variant, scaling up to 200 cameras")
    ap.add_argument("--md", type=pathlib.Path, default=None, help="also write the tables to this markdown file")
    a = ap.parse_args(argv)
    seeds = [11, 12] if a.quick else [11, 12, 13, 14, 15, 16]
    lines = [
        f"Simulated site: 12 cameras (2.5-3 m high, 6 mm lens, 640x480, 7.4 um pixels, kappa1 in [0, 0.004] "
        f"mm^-2), 48 dotted tiles leapfrogged around a loop (4x4-dot view per camera), placement error "
        f"1.2 mm / 0.05 deg per adjoinment (accumulating), pixel noise {SIGMA_PX} px; mean over "
        f"{len(seeds)} seeds. World error: TRUE dot images back-projected through the estimated cameras vs the "
        f"TRUE dot positions. 'paper-style' = measured dots back-projected vs the coordinates used for "
        f"calibration (what Olsen & Hoover's {PAPER_WORLD_MM} mm measures).",
        "",
    ]
    lines += [
        "| variant | method | world mean mm | world max mm | cam centre mean mm | RMS px | paper-style mm |",
        "|---|---|---|---|---|---|---|",
    ]
    summary = []
    for name, kw in VARIANTS.items():
        rows, extra = run_variant(kw, seeds)
        m = mean_rows(rows)
        for meth in ("joint", "tsai", "pnp", "calib1", "ml"):
            r = m[meth]
            lines.append(
                f"| {name} | {meth} | {r['world_mean']:.2f} | {r['world_max']:.2f} | {r['cam_mean']:.1f} | "
                f"{r['rms_px']:.3f} | {r['paper_mean']:.2f} |"
            )
        ec, sc = np.concatenate(extra["e_cam"]), np.concatenate(extra["s_cam"])
        ep, spl = np.concatenate(extra["e_pl"]), np.concatenate(extra["s_pl"])
        ratio_cam = np.sqrt(np.mean(ec**2)) / np.sqrt(np.mean(sc**2))
        ratio_pl = np.sqrt(np.mean(ep**2)) / np.sqrt(np.mean(spl**2))
        loop = ""
        if extra["loops"]:
            g = np.array([np.hypot(*lc.gap_mm) for lc in extra["loops"]])
            loop = f"; loop-closure gap {g.mean():.1f} mm ({extra['loops'][0].n_adjoinments} adjoinments)"
        summary.append(
            f"- {name}: joint/tsai world error {m['joint']['world_mean'] / m['tsai']['world_mean']:.2f}; "
            f"joint/ML-optimum world error {np.mean(extra['ratio_ml']):.3f} (cost ratio "
            f"{np.mean(extra['cost_ml']):.4f}); achieved/predicted RMS error: camera centres "
            f"{ratio_cam:.2f}, placements {ratio_pl:.2f}; predict_network/solve std "
            f"{np.mean(extra['pred_ratio']):.2f}; solve time {np.mean(extra['t']):.2f} s{loop}"
        )
        print(f"done {name}", file=sys.stderr)
    lines += ["", *summary, ""]
    ns = [12, 50, 200] if a.quick else [12, 50, 200, 1000]
    sc = scaling(ns)
    lines += [
        "Scaling (closed loop, points given, PnP initialisation, full solve: MVSC, robust MVMC, fault checks, "
        "final solve, sigma estimate, sparse covariance; tracemalloc peak of the solve; ru_maxrss of the process):",
        "",
        "| cameras | placements | dots | parameters | time s | s per camera | peak MB (tracemalloc) | max RSS MB | RMS px |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sc:
        lines.append(
            f"| {r['n']} | {r['placements']} | {r['dots']} | {r['params']} | {r['time_s']:.2f} | "
            f"{r['time_s'] / r['n'] * 1000:.1f} ms | {r['peak_mb']:.0f} | {r['rss_mb']:.0f} | {r['rms']:.3f} |"
        )
    text = "\n".join(lines)
    print(text)
    if a.md:
        a.md.parent.mkdir(parents=True, exist_ok=True)
        a.md.write_text(
            "# Benchmark: joint network calibration\n\n`.venv/bin/python bench/network.py"
            + (" --quick" if a.quick else "")
            + "`\n\n"
            + text
            + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
