"""Benchmark: is the joint solve's estimated sigma right when priors hold parameters? (effective dof)

Run: ``.venv/bin/python bench/sigma.py [--seeds N] [--first-seed S] [--cameras N] [--cases ...] [--md FILE]``

Every seed draws a new truth from the one generator (``core.sim.synthetic.simulated_site``, the
draw of bench/uncertainty_consider.py: a loop of 12 view blocks, 0.15 px dot noise, tiles off by
1.2 mm / 0.05 deg per adjoinment, f off by 2 %, kappa1 in [0, 0.004] mm^-2, the principal point
off the centre by N(0, 6.4 px) per axis and started at the centre; noise estimated as
``calibrate`` does, per-photo weights on). Cases:

- ``held``: every principal point held at the image centre, 6.4 px from the truth (consider
  covariance): the held error's own misfit is in the residuals, the one case where the model does
  not hold;
- ``held_exact``: every principal point held where it truly is (every case below starts the held
  ones there too, so that each shows its priors alone);
- ``fitted``: every principal point fitted from the image centre (its 20 px prior, wider than the
  6.4 px truth);
- ``loop``: the loop closed, only the closing camera fits its principal point (from the centre);
- ``lens_tight`` / ``lens_loose``: the lens prior's relative std 0.02 (the truth's spread) / 0.5
  (the default 0.1);
- ``survey``: 3 surveyed tiles (absolute priors, 2 mm / 0.1 deg, the truth's spread).

Each draw is solved twice, interleaved: ``prior_chi2`` (the estimate before:
``RSS / (rows - parameters - chi^2 of the priors)``) and ``effective`` (``RSS / (2K - tr(H_d))``,
:func:`core.calib.uncertainty.effective_sigma`). Figures: the estimated sigma over the true one
(mean, its standard error over the seeds, and the std of one seed's ratio against
``1/sqrt(2 dof)``, the spread a right estimator has), the camera centres' and the dots' floor
errors against their stated stds (per axis within 1/2/3 std; 68.3 / 95.4 / 99.7 % when right; RMS
of the normalised errors) and the solve's CPU time.

``--cost-sizes 200 1000`` instead times the joint solve alone (the only part of ``calibrate`` this
changes) on the scale benchmark's chain (``leapfrog_chain_site``, bench/scale.py), both estimators
interleaved ``--cost-reps`` times, CPU time of this process, with the estimated sigma over the true.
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
sys.path.insert(0, str(ROOT / "bench"))

import uncertainty_consider as uc  # noqa: E402

from domino_grid.core.calib.network_solver import NetworkOptions, solve_network  # noqa: E402
from domino_grid.core.geometry.conventions import image_centre_px  # noqa: E402
from domino_grid.core.sim.synthetic import leapfrog_chain_site, simulated_site  # noqa: E402

SIGMA_PX = uc.SIGMA_PX
CASES = ("held", "held_exact", "fitted", "loop", "lens_tight", "lens_loose", "survey")
MODES = ("prior_chi2", "effective")


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def draw(seed: int, case: str, n_cameras: int):
    """(network, problem, options) of one seed and case."""
    net = simulated_site(
        n_cameras,
        seed=seed,
        pp_std_px=uc.PP_STD_PX,
        close_loop=case == "loop",
        sigma_px=SIGMA_PX,
        n_surveyed=3 if case == "survey" else 0,
    )
    true = net.true_cameras()
    centre = [c.replace(principal_point_px=image_centre_px(c.image_size_wh)) for c in true]
    init = centre if case in ("held", "fitted") else list(true)
    prob = net.problem(init, fit_principal_point=case == "fitted")
    if case == "loop":
        photos = list(prob.photos)
        photos[-1] = dataclasses.replace(photos[-1], initial_camera=centre[-1], fit_principal_point=True)
        prob = dataclasses.replace(prob, photos=tuple(photos))
    opts = NetworkOptions()
    if case == "lens_tight":
        opts = dataclasses.replace(opts, focal_prior_rel_std=0.02)
    elif case == "lens_loose":
        opts = dataclasses.replace(opts, focal_prior_rel_std=0.5)
    return net, prob, opts


def cost(sizes, reps: int) -> str:
    """Markdown table: joint-solve CPU per size and estimator (interleaved), sigma / true."""
    lines = [
        "| cameras | placements | sigma estimator | solve CPU s (median) | final + covariance CPU s | sigma / true | dof |",
        "|---|---|---|---|---|---|---|",
    ]
    for n in sizes:
        net = leapfrog_chain_site(n, seed=1, sigma_px=SIGMA_PX)
        prob = net.problem(net.true_cameras())
        got: dict = {m: [] for m in MODES}
        for _ in range(reps):
            for mode in MODES:
                c0 = _cpu()
                res = solve_network(prob, NetworkOptions(sigma_estimator=mode))
                got[mode].append((_cpu() - c0, res))
            print(f"{n} cameras: rep done", file=sys.stderr, flush=True)
        for mode in MODES:
            t = [c for c, _ in got[mode]]
            res = got[mode][-1][1]
            wall_share = (res.timing_s["final"] + res.timing_s["covariance"]) / max(res.time_s, 1e-9)
            lines.append(
                f"| {n} | {len(prob.placements)} | {mode} | {np.median(t):.2f} ({', '.join(f'{c:.2f}' for c in t)}) | "
                f"{wall_share * np.median(t):.2f} | {res.sigma_px / SIGMA_PX:.3f} | {res.dof_effective:.0f} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--cameras", type=int, default=12)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--md", type=pathlib.Path, default=None, help="also write the table as markdown")
    ap.add_argument("--cost-sizes", type=int, nargs="*", help="time the joint solve at these sizes instead")
    ap.add_argument("--cost-reps", type=int, default=3)
    a = ap.parse_args(argv)
    if a.cost_sizes:
        text = cost(a.cost_sizes, a.cost_reps)
        print(text)
        if a.md is not None:
            a.md.write_text(text + "\n")
        return 0
    cases = a.cases.split(",")
    rows: dict = {(c, m): [] for c in cases for m in MODES}
    dofs: dict = {c: [] for c in cases}
    cpu = {m: 0.0 for m in MODES}
    t0 = time.time()
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for case in cases:
            net, prob, opts = draw(seed, case, a.cameras)
            for mode in MODES:  # interleaved: the same draw, one after the other
                c0 = _cpu()
                res = solve_network(prob, dataclasses.replace(opts, sigma_estimator=mode))
                cpu[mode] += _cpu() - c0
                rows[(case, mode)].append(uc.score(net, res))
                if mode == "effective" and res.dof_effective is not None:
                    dofs[case].append(res.dof_effective)
        print(f"seed {seed} done ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)
    head = (
        "| case | sigma estimator | cameras | sigma / true | its std per seed (expected) | centre per axis within 1/2/3 "
        "std % | RMS z centre | dots per axis within 1/2/3 std % | dots 2-D within 1/2/3 % | RMS z dots |"
    )
    lines = [head, "|" + "---|" * 10]
    lines.append(
        f"| expected | | | 1.000 | 1/sqrt(2 dof) | {uc.fmt3(uc.EXPECT_AXIS)} | 1.00 | {uc.fmt3(uc.EXPECT_AXIS)} | "
        f"{uc.fmt3(uc.EXPECT_2D)} | 1.00 |"
    )
    for case in cases:
        exp_sd = float(np.mean(1.0 / np.sqrt(2.0 * np.array(dofs[case])))) if dofs[case] else float("nan")
        for mode in MODES:
            s = uc.summarise(rows[(case, mode)])
            sig = np.array([r["sigma_ratio"] for r in rows[(case, mode)]])
            zd = np.concatenate([r["z_dot"] for r in rows[(case, mode)]])
            lines.append(
                f"| {case} | {mode} | {s['n_cam']} | {s['sigma_ratio'][0]:.3f} +- {s['sigma_ratio'][1]:.3f} | "
                f"{np.std(sig, ddof=1) if sig.size > 1 else float('nan'):.3f} ({exp_sd:.3f}) | {uc.fmt3(s['axis'])} | "
                f"{s['z_rms_c']:.2f} | {uc.fmt3(uc.within(np.abs(zd).ravel()))} | {uc.fmt3(s['dot'])} | "
                f"{s['z_rms_d']:.2f} |"
            )
    n_solves = len(cases) * a.seeds
    lines.append("")
    lines.append(
        f"seeds {a.first_seed}..{a.first_seed + a.seeds - 1}, {a.cameras} cameras; solve CPU per solve: "
        + ", ".join(f"{m} {cpu[m] / n_solves:.3f} s" for m in MODES)
        + " (interleaved)"
    )
    text = "\n".join(lines)
    print(text)
    if a.md is not None:
        a.md.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
