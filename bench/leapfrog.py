"""Leapfrog planning benchmark: tile moves and steps vs a naive plan, and planning time.

Naive baseline (same geometry code, same grid candidates): cameras in the site file's order,
every camera's tiles laid afresh (only one anchor tile kept from the previous step), one step per
photo, no shared grids. Domino Grid: travelling-salesman order over the grids (or the site order,
whichever is better), reuse of tiles already lying where needed, grids shared by overlapping
cameras, one-step lookahead. Both plans are checked with ``validate_plan``.

Run: ``.venv/bin/python bench/leapfrog.py [--quick]``. Deterministic (seeded site generators).
"""

from __future__ import annotations

import argparse
import sys
import time

from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.sim.sample_site import compact_site, grid_site, sample_site

NAIVE = PlanOptions(order="site", reuse=False, merge=False, lookahead=0, future_weight=0.0)
OURS = PlanOptions()


def _run(site, opt, validate=True):
    t = time.perf_counter()
    plan = plan_site(site, opt)
    dt = time.perf_counter() - t
    problems = validate_plan(site, plan) if validate else []
    return plan, dt, problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sites (about 30 s)")
    args = ap.parse_args(argv)
    cases = [
        ("sample (Fig. 4 style, 12 cams)", "barely", sample_site(with_floorplan=False)),
        ("compact room, 6 cams", "overlap", compact_site(6, seed=0)),
        ("compact room, 10 cams", "overlap", compact_site(10, seed=1)),
    ]
    if not args.quick:
        cases += [("compact room, 8 cams", "overlap", compact_site(8, seed=2))]
        cases += [(f"office 3x3 rooms, 18 cams, seed {s}", "barely", grid_site(3, 3, seed=s)) for s in range(4)]
        cases += [("office 4x4 rooms, 32 cams", "barely", grid_site(4, 4, cameras_per_room=2, seed=1))]
    hdr = (
        f"{'site':36s} {'kind':7s} | {'naive moves':>11s} {'steps':>5s} | {'ours moves':>10s} {'steps':>5s} "
        f"{'photo':>5s} | {'ratio':>5s} | {'carry m naive/ours':>18s} | {'t ours s':>8s} | valid"
    )
    print(hdr)
    print("-" * len(hdr))
    ok_all = True
    rows = []
    for label, kind, site in cases:
        pn, tn, prn = _run(site, NAIVE)
        po, to, pro = _run(site, OURS)
        ratio = po.moves_total / max(pn.moves_total, 1)
        valid = not prn and not pro and not pn.unplanned and not po.unplanned
        target_ok = ratio <= 0.6 if kind == "overlap" else po.moves_total <= pn.moves_total
        ok_all &= valid and target_ok
        rows.append((label, kind, pn.moves_total, len(pn.steps), po.moves_total, len(po.steps), ratio))
        print(
            f"{label:36s} {kind:7s} | {pn.moves_total:11d} {len(pn.steps):5d} | {po.moves_total:10d} "
            f"{len(po.steps):5d} {po.stats['photo_steps']:5d} | {ratio:5.2f} | "
            f"{pn.carry_m_total:8.1f}/{po.carry_m_total:<9.1f} | {to:8.2f} | "
            f"{'yes' if valid else 'NO'}{'' if target_ok else ' (target missed)'}"
        )
    print()
    print(
        "Planning time (ours: PlanOptions(), order 'auto' = the site order and travelling-salesman orders are "
        "planned and the best kept; 200 cameras: 2 orders)"
    )
    big = grid_site(10, 10, cameras_per_room=2, seed=0)
    for label, site in (
        ("12 cameras (sample site)", sample_site(with_floorplan=False)),
        ("200 cameras (10x10 rooms, 60 x 60 m)", big),
    ):
        plan, dt, _ = _run(site, OURS, validate=False)
        pn, dtn, _ = _run(site, NAIVE, validate=False)
        print(
            f"  {label:36s}: {dt:6.2f} s (analysis {plan.stats['analyse_s']:.2f} s), naive {dtn:5.2f} s; "
            f"moves {plan.moves_total} vs naive {pn.moves_total} ({plan.moves_total / pn.moves_total:.2f}), "
            f"steps {len(plan.steps)} vs {len(pn.steps)}, unplanned {len(plan.unplanned)}"
        )
        if site is big:
            ok_all &= dt < 10.0
    print()
    print(
        "targets: moves <= 60% of naive on overlapping sites, <= naive on barely-overlapping ones, "
        f"200 cameras < 10 s: {'met' if ok_all else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
