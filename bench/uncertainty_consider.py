"""Benchmark: do the joint solve's stated stds hold when the principal point is held? (consider covariance)

Run: ``.venv/bin/python bench/uncertainty_consider.py [--seeds N] [--first-seed S] [--cameras N] [--sx-std S] [--md FILE]``

With ``--sx-std S`` the true pixel aspects are drawn about 1 with std S (square pixels are held,
as for every camera seen from one pose) and a third covariance is printed: ``pp only`` (the held
principal point considered, sx exact: the covariance before sx was considered).

Every seed draws a new truth from the one generator (``core.sim.synthetic.simulated_site``: a loop
of 12 view blocks, 0.15 px dot noise, tiles laid off by 1.2 mm / 0.05 deg per adjoinment, real
lenses: f off by 2 %, kappa1 in [0, 0.004] mm^-2 and the principal point off the image centre by
N(0, 6.4 px) per axis, 1 % of the 640 px width: the solver's documented default std of a held
principal point, ``core.calib.network.data.HELD_PRINCIPAL_POINT_STD_FRACTION``). The photos'
initial cameras are the true ones with the principal point at the image centre (where a survey
without ``principal_point_px`` holds it); the noise is estimated (``sigma_px`` None, as
``calibrate`` does). Cases, each solved with the stated covariance as before (held parameters
exact: ``consider_held=False``) and with the consider covariance (``consider_held=True``, the
default now), the same estimates:

- ``held``: every principal point held at the centre;
- ``fitted``: every principal point fitted (its 20 px prior about the centre);
- ``loop``: the loop closed (``close_loop``: the last block's tiles adjoin the first tile) and only
  the last camera, whose view closes it, fits its principal point (what ``plan --close-loop``
  writes); the others held.

Figures per case and covariance, over every camera of every seed: the camera centre error against
its stated covariance, per axis (|e| / std within 1, 2, 3: 68.3 / 95.4 / 99.7 % when the std is
right) and in 3-D (Mahalanobis distance, e^T C^-1 e <= k^2: 19.9 / 73.9 / 97.1 % for chi^2 with 3
degrees of freedom); the floor error of every true dot (projected through the true camera,
back-projected through the estimated one, against its true position) against its stated 2x2
covariance (the camera's covariance propagated, ``core.plan.prediction.floor_point_jacobian``):
39.3 / 86.5 / 98.9 % for 2-D; the RMS of the per-axis normalised errors (1 when right); and the
estimated sigma over the true one.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import resource
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))

from domino_grid.core.calib.network_solver import NetworkOptions, solve_network  # noqa: E402
from domino_grid.core.geometry.conventions import image_centre_px  # noqa: E402
from domino_grid.core.plan.prediction import floor_point_jacobian  # noqa: E402
from domino_grid.core.sim.synthetic import simulated_site  # noqa: E402

SIGMA_PX = 0.15
PP_STD_PX = 6.4  # 1 % of the 640 px image width
EXPECT_AXIS = (68.27, 95.45, 99.73)
EXPECT_3D = (19.87, 73.85, 97.07)
EXPECT_2D = (39.35, 86.47, 98.89)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def draw(seed: int, case: str, n_cameras: int, sx_std: float = 0.0):
    """(network, problem) of one seed and case (``sx_std``: the true pixel aspects' spread about 1)."""
    net = simulated_site(
        n_cameras, seed=seed, pp_std_px=PP_STD_PX, sx_std=sx_std, close_loop=case == "loop", sigma_px=SIGMA_PX
    )
    init = [c.replace(principal_point_px=image_centre_px(c.image_size_wh), sx=1.0) for c in net.true_cameras()]
    prob = net.problem(init, fit_principal_point=case == "fitted")
    if case == "loop":
        photos = list(prob.photos)
        photos[-1] = dataclasses.replace(photos[-1], fit_principal_point=True)
        prob = dataclasses.replace(prob, photos=tuple(photos))
    return net, prob


def score(net, res) -> dict:
    """Normalised errors of one solve: centre per axis (M, 3), centre 3-D Mahalanobis^2 (M,),
    dots 2-D Mahalanobis^2 (K,), dots per-axis z (K, 2), world error and stated std (RMS, mm)."""
    cov = res.covariance
    z_axis, d2_c, d2_dot, z_dot, e_w, s_w = [], [], [], [], [], []
    for j, ph in enumerate(net.photos):
        if res.photo_status[j] != "ok":
            continue
        est, true = res.cameras[j], ph.camera_true
        e = est.position_m - true.position_m
        C = cov.camera_centre_cov_m2[j]
        z_axis.append(e / np.sqrt(np.diag(C)))
        d2_c.append(float(e @ np.linalg.solve(C, e)))
        W = net.true_world_points(j)
        uv = true.project(W)
        Cc = cov.camera_cov[j]
        base, Jf = floor_point_jacobian(est, uv, len(Cc))
        if len(base) != len(W):
            continue
        err = base - W[:, :2]
        Cf = np.einsum("kia,ab,kjb->kij", Jf, Cc, Jf)
        d2_dot.extend(np.einsum("ki,ki->k", err, np.linalg.solve(Cf, err[:, :, None])[:, :, 0]))
        z_dot.append(err / np.sqrt(np.diagonal(Cf, axis1=1, axis2=2)))
        e_w.extend(np.sum(err**2, axis=1))
        s_w.extend(np.trace(Cf, axis1=1, axis2=2))
    return {
        "z_axis": np.array(z_axis).reshape(-1, 3),
        "d2_c": np.array(d2_c),
        "d2_dot": np.array(d2_dot),
        "z_dot": np.concatenate(z_dot).reshape(-1, 2) if z_dot else np.zeros((0, 2)),
        "e_w2": np.array(e_w),
        "s_w2": np.array(s_w),
        "sigma_ratio": res.sigma_px / SIGMA_PX,
    }


def within(x: np.ndarray, ks=(1, 2, 3)) -> tuple[float, ...]:
    return tuple(100.0 * float(np.mean(x <= k)) for k in ks)


def summarise(rows: list[dict]) -> dict:
    z = np.concatenate([r["z_axis"] for r in rows])
    d2c = np.concatenate([r["d2_c"] for r in rows])
    d2d = np.concatenate([r["d2_dot"] for r in rows])
    zd = np.concatenate([r["z_dot"] for r in rows])
    ew = np.concatenate([r["e_w2"] for r in rows])
    sw = np.concatenate([r["s_w2"] for r in rows])
    sig = np.array([r["sigma_ratio"] for r in rows])
    return {
        "n_cam": len(d2c),
        "n_dot": len(d2d),
        "axis": within(np.abs(z).ravel()),
        "c3d": within(np.sqrt(d2c)),
        "dot": within(np.sqrt(d2d)),
        "z_rms_c": float(np.sqrt(np.mean(z**2))),
        "z_rms_d": float(np.sqrt(np.mean(zd**2))),
        "world_rms_mm": float(np.sqrt(np.mean(ew))) * 1000.0,
        "world_std_mm": float(np.sqrt(np.mean(sw))) * 1000.0,
        "sigma_ratio": (float(np.mean(sig)), float(np.std(sig) / np.sqrt(max(len(sig), 1)))),
    }


def fmt3(t):
    return " / ".join(f"{v:.1f}" for v in t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--cameras", type=int, default=12)
    ap.add_argument("--cases", default="held,fitted,loop")
    ap.add_argument("--md", type=pathlib.Path, default=None, help="also write the table as markdown")
    ap.add_argument(
        "--sx-std",
        type=float,
        default=0.0,
        help="true pixel aspects drawn about 1 with this std (held at 1 by the solve); adds the row "
        "'pp only' (the principal point considered, sx exact: the covariance before sx was considered)",
    )
    a = ap.parse_args(argv)
    cases = a.cases.split(",")
    modes = ("before", "pp only", "consider") if a.sx_std else ("before", "consider")
    options = {
        "before": NetworkOptions(consider_held=False),
        "pp only": NetworkOptions(held_sx_std=0.0),
        "consider": NetworkOptions(),
    }
    rows: dict = {(c, m): [] for c in cases for m in modes}
    cpu = {m: 0.0 for m in modes}
    t0 = time.time()
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for case in cases:
            net, prob = draw(seed, case, a.cameras, a.sx_std)
            for mode in modes:  # interleaved: the same draw, one after the other
                c0 = _cpu()
                res = solve_network(prob, options[mode])
                cpu[mode] += _cpu() - c0
                rows[(case, mode)].append(score(net, res))
        print(f"seed {seed} done ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)
    head = (
        "| case | covariance | cameras | centre per axis within 1/2/3 std % | centre 3-D within 1/2/3 % "
        "| dots 2-D within 1/2/3 % | RMS z centre | RMS z dots | world RMS mm | stated RMS mm | sigma / true |"
    )
    lines = [head, "|" + "---|" * 11]
    lines.append(
        f"| expected | | | {fmt3(EXPECT_AXIS)} | {fmt3(EXPECT_3D)} | {fmt3(EXPECT_2D)} | 1.00 | 1.00 | | | 1.000 |"
    )
    for case in cases:
        for mode in modes:
            s = summarise(rows[(case, mode)])
            lines.append(
                f"| {case} | {mode} | {s['n_cam']} | {fmt3(s['axis'])} | {fmt3(s['c3d'])} | {fmt3(s['dot'])} | "
                f"{s['z_rms_c']:.2f} | {s['z_rms_d']:.2f} | {s['world_rms_mm']:.2f} | {s['world_std_mm']:.2f} | "
                f"{s['sigma_ratio'][0]:.3f} +- {s['sigma_ratio'][1]:.3f} |"
            )
    n_solves = len(cases) * a.seeds
    lines.append("")
    lines.append(
        f"seeds {a.first_seed}..{a.first_seed + a.seeds - 1}, {a.cameras} cameras, true sx std {a.sx_std:g}; solve "
        "CPU per solve (interleaved): " + ", ".join(f"{m} {cpu[m] / n_solves:.3f} s" for m in modes)
    )
    text = "\n".join(lines)
    print(text)
    if a.md is not None:
        a.md.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
