"""Benchmark: why fixed cameras tie the sample site's leapfrog chain so little (issue 11's target).

Run: ``.venv/bin/python bench/fixed_links.py [--md FILE]`` (no photos, no truth: the plan's own
predicted error; about a minute)

A fixed camera ties two leapfrog steps together only when it photographs, in a further step, a
complete grid on tiles OTHER than those of its main photo (the same tiles at the same pose are a
repeat: a placement keeps one pose over every step it lies in, so the network already links the
steps through it). This script plans the sample site (``core.sim.demo.demo_site``, one photo per
camera), then for every camera and every step of the plan reads what the camera sees of the step's
dots (the planner's own visibility: ``core.plan.leapfrog.analyse_view``, walls occluding, the
margin), under three rules:

- ``seen``: any dot of the step in view;
- ``strict``: the finder's rule, which the planner's extra photos use: every dot in view is fully in
  the image with the margin and together they form one complete rows x cols >= 3 x 3 grid (no
  other dot of the step in view: the finder reports that ambiguous, core/detect/grid_finder.py);
- ``window``: a complete >= 3 x 3 window of fully visible dots, other dots of the step allowed in
  view (a finder that took the grid where the camera's known pose puts it; today's finder does not).

and, for each, whether the window shows tiles other than the main photo's (``new``). Then the
plan's predicted world error (joint network covariance, Pedersini et al. 1999 Eq. 10 / A.5, dot
sigma 0.1 px, RMS over the main photos' dots: ``core.plan.leapfrog.extras.predicted_errors_mm``)
with extra photos added one at a time (largest single gain first) for the ``strict`` and
``window`` candidates, beside two hypotheticals that the site's geometry forbids: every camera
photographing a 3 x 3 grid of every ADJACENT step (k - 1, k + 1: the step's 3 x 3 window of dots
nearest the camera's aim, in front of it but not necessarily in its image), and of EVERY step.
``--exact-dots 2,5``: the open chain against the loop closed (``plan --close-loop``) on exact dots,
solved by bench/exact_ml.py with the principal point true or held at the image centre.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))

from domino_grid.core.plan.layout import build_lattice_map, dot_owners, step_dots_world_m  # noqa: E402
from domino_grid.core.plan.leapfrog import PlanOptions, analyse_view, plan_site  # noqa: E402
from domino_grid.core.plan.leapfrog.extras import predicted_errors_mm  # noqa: E402
from domino_grid.core.plan.leapfrog.planner import grid_spec  # noqa: E402
from domino_grid.core.plan.leapfrog.result import PlannedPhoto, extra_photo_name  # noqa: E402
from domino_grid.core.sim.demo import demo_site  # noqa: E402

MIN = 3  # the smallest grid: 3 x 3 dots


def _step_cells(plan, target, lattice, lmap, step: int) -> dict:
    """{(a, b) local map index: placement id} of every dot on the floor in ``step``."""
    xy = step_dots_world_m(plan.placements, target, step)
    if not len(xy):
        return {}
    ij = lattice.snap_dot(xy)
    owners = dot_owners([p for p in plan.placements if step in p.steps], target, xy)
    return {(int(i - lmap.i0), int(j - lmap.j0)): o[0] for (i, j), o in zip(ij, owners) if o}


def _windows(cells: set, min_rows: int = MIN, min_cols: int = MIN):
    """Every fully populated window (a0, b0, cols, rows) of ``cells`` with at least min x min dots,
    largest first."""
    if not cells:
        return []
    c = np.array(sorted(cells))
    a_lo, b_lo = c.min(axis=0)
    a_hi, b_hi = c.max(axis=0)
    out = []
    for a0 in range(a_lo, a_hi - min_cols + 2):
        for b0 in range(b_lo, b_hi - min_rows + 2):
            for cols in range(min_cols, a_hi - a0 + 2):
                if any((a0 + cols - 1, b0 + r) not in cells for r in range(min_rows)):
                    break
                for rows in range(min_rows, b_hi - b0 + 2):
                    if any((a0 + q, b0 + rows - 1) not in cells for q in range(cols)):
                        break
                    out.append((a0, b0, cols, rows))
    out.sort(key=lambda w: -w[2] * w[3])
    return out


def _photo(name: str, step: int, lattice, lmap, grid, site) -> PlannedPhoto:
    sc = site.camera(name)
    return PlannedPhoto(
        extra_photo_name(name, step), step, grid_spec(lattice, lmap, grid), 0.0, tuple(sc.position_m), camera=name
    )


def _in_front(site, name: str, spec) -> bool:
    cam = site.camera(name).to_camera()
    pts = spec.points_world_m()
    pc = (np.asarray(cam.R_cam_world) @ pts.T).T + np.asarray(cam.t_cam_world_m)
    return bool(np.all(pc[:, 2] > 0.3))


def analyse(site, plan):
    """Per camera and step: what it sees; the candidate extra photos under each rule; hypotheticals."""
    lattice = site.lattice
    lmap = build_lattice_map(site.floor_m, site.walls_m, lattice, None)
    opts = PlanOptions()
    main = {c.name: c for c in plan.cameras}
    views = {n: analyse_view(n, site.camera(n).to_camera(), lmap, site.walls_m, site.wall_height_m, opts) for n in main}
    cells_of = [_step_cells(plan, site.target, lattice, lmap, k) for k in range(len(plan.steps))]
    main_tiles = {}
    for n, c in main.items():
        g = c.grid
        pts = g.points_world_m()[:, :2]
        main_tiles[n] = {o[0] for o in dot_owners([p for p in plan.placements if c.step in p.steps], site.target, pts)}
    rows, strict, window, adjacent, every = [], [], [], [], []
    for n, c in main.items():
        v = views[n]
        aim = np.asarray(site.camera(n).look_at_m[:2], float)
        r = {"camera": n, "step": c.step, "seen": 0, "strict": 0, "strict_new": 0, "window": 0, "window_new": 0}
        for k, cells in enumerate(cells_of):
            if k == c.step or not cells:
                continue
            ab = np.array(list(cells))
            sn = v.seen_at(ab[:, 0], ab[:, 1])
            fl = v.full_at(ab[:, 0], ab[:, 1])
            if sn.any():
                r["seen"] += 1
            full = {tuple(x) for x in ab[fl]}
            wins = _windows(full)
            # strict: every seen dot is full and the full dots are exactly one complete rectangle
            if not np.any(sn & ~fl) and wins and wins[0][2] * wins[0][3] == len(full):
                r["strict"] += 1
                new = {cells[(a, b)] for a, b in full} - main_tiles[n]
                if new:
                    r["strict_new"] += 1
                    strict.append(_photo(n, k, lattice, lmap, wins[0], site))
            if wins:
                r["window"] += 1
                best = max(wins, key=lambda w: (len(_new(w, cells, main_tiles[n])) > 0, w[2] * w[3]))
                if _new(best, cells, main_tiles[n]):
                    r["window_new"] += 1
                    window.append(_photo(n, k, lattice, lmap, best, site))
            # hypotheticals: the step's 3 x 3 window nearest the camera's aim, tiles new to the camera
            cand = [w for w in _windows(set(cells), MIN, MIN) if w[2] == MIN and w[3] == MIN]
            cand = [w for w in cand if _new(w, cells, main_tiles[n])]
            if cand:
                centre = lambda w: lattice.dot_world_m(lmap.i0 + w[0] + 1, lmap.j0 + w[1] + 1)[0]  # noqa: E731
                cand.sort(key=lambda w: float(np.linalg.norm(centre(w) - aim)))
                for w in cand:
                    ph = _photo(n, k, lattice, lmap, w, site)
                    if _in_front(site, n, ph.grid):
                        every.append(ph)
                        if abs(k - c.step) == 1:
                            adjacent.append(ph)
                        break
        rows.append(r)
    return rows, strict, window, adjacent, every


def _new(w, cells, tiles) -> set:
    a0, b0, cols, rows = w
    return {cells[(a0 + q, b0 + r)] for q in range(cols) for r in range(rows)} - tiles


def curve(site, plan, extras, progress=None) -> list:
    """[(n extra photos, predicted main-photo world error mm)], the extras added largest single gain first."""
    _, base = predicted_errors_mm(site, plan, list(plan.cameras))
    if not extras:
        return [(0, base, "")]
    gain = []
    for e in extras:
        _, w = predicted_errors_mm(site, plan, list(plan.cameras) + [e])
        gain.append(base - w)
    order = [extras[i] for i in np.argsort(gain)[::-1]]
    out = [(0, base, "")]
    for k in range(1, len(order) + 1):
        _, w = predicted_errors_mm(site, plan, list(plan.cameras) + order[:k])
        out.append((k, w, order[k - 1].name))
    return out


def exact_dots(site, seeds, noise_px: float = 0.05) -> list[str]:
    """The open chain against the loop closed (``close_loop``) on EXACT dots (the true dots through the
    true cameras + ``noise_px``, no finder), solved by bench/exact_ml.py with the principal point
    true or held at the image centre (the lenses have it ~3 px off): what the closing link needs."""
    from exact_ml import ExactML

    from domino_grid.core.geometry.camera_model import TsaiCamera
    from domino_grid.core.io.plan import survey_skeleton
    from domino_grid.core.io.survey import parse_survey
    from domino_grid.core.sim.demo import demo_truth
    from domino_grid.core.sim.scoring import score_cameras

    plans = {
        "open chain": plan_site(site, PlanOptions(extra_photos=False)),
        "loop closed": plan_site(site, PlanOptions(all_extra_photos=True, close_loop=True)),
    }
    out = []
    for seed in seeds:
        for label, plan in plans.items():
            sk = survey_skeleton(site, plan)
            s0 = parse_survey(sk, check_files=False, require_photos=False)
            planned = {
                c.name: site.camera(c.camera_id if c.fixed_pose and c.camera_id else c.name).to_camera()
                for c in s0.photos
            }
            truth = demo_truth(s0, planned, seed)
            main_names = {c["name"] for c in sk["cameras"] if not (c.get("camera_id") and c["camera_id"] != c["name"])}
            for pp_true in (True, False):
                rng = np.random.default_rng(seed)
                cams = []
                for c in sk["cameras"]:
                    tc = truth.cameras[c["name"]]
                    dots = truth.dots_world_m[c["name"]]
                    uv = tc.project(dots) + rng.normal(0.0, noise_px, (len(dots), 2))
                    d = dict(c, points_px=uv.tolist())
                    if pp_true:
                        d["principal_point_px"] = list(tc.principal_point_px)
                    cams.append(d)
                ml = ExactML(dict(sk, cameras=cams), noise_px)
                ex = ml.solve()
                est = {n: TsaiCamera(sx=1.0, **c) for n, c in ml.photo_cameras(ex["x"]).items() if n in main_names}
                tr = {k: v for k, v in truth.cameras.items() if k in main_names}
                sc = score_cameras(est, {}, tr, truth.dots_world_m)
                w = float(np.sqrt(np.mean([x.world_error_rms_mm**2 for x in sc])))
                pp = "true principal point" if pp_true else "principal point held at the centre"
                out.append(
                    f"- seed {seed}, {label}, {pp}: exact ML world error {w:.2f} mm (converged {ex['converged']})"
                )
                print(out[-1], flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--md", default=None, help="write the tables as Markdown to this file")
    ap.add_argument(
        "--exact-dots",
        default=None,
        metavar="SEEDS",
        help="instead: the open chain vs the loop closed on exact dots, principal point true or held, "
        "seeds comma separated (e.g. 2,5)",
    )
    args = ap.parse_args(argv)
    if args.exact_dots:
        sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
        text = "\n".join(exact_dots(demo_site(), [int(v) for v in args.exact_dots.split(",")]))
        if args.md:
            pathlib.Path(args.md).write_text(text + "\n")
        return 0
    t0 = time.perf_counter()
    site = demo_site()
    plan = plan_site(site, PlanOptions(extra_photos=False))
    planner_extra = plan_site(site, PlanOptions(all_extra_photos=True)).stats.get("extra_candidate_names", [])
    rows, strict, window, adjacent, every = analyse(site, plan)
    n_steps = len(plan.steps)
    lines = [
        f"Sample site plan: {len(plan.cameras)} cameras, {len(plan.placements)} placements, {plan.moves_total} moves, "
        f"{n_steps} steps. Extra photos the planner finds (`plan --all-extra-photos`): "
        f"{', '.join(planner_extra) or 'none'}.",
        "",
        "Further steps (of the other "
        f"{n_steps - 1}) in which each camera sees: any dot; a complete grid by the finder's rule (strict); a "
        "complete >= 3 x 3 window among other dots (window); `new`: on tiles other than its main photo's",
        "",
        "| camera | main step | any dot | strict | strict, new tiles | window | window, new tiles |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['camera']} | {r['step']} | {r['seen']} | {r['strict']} | {r['strict_new']} | {r['window']} "
            f"| {r['window_new']} |"
        )
    tot = {k: sum(r[k] for r in rows) for k in ("seen", "strict", "strict_new", "window", "window_new")}
    lines.append(
        f"| all | | {tot['seen']} | {tot['strict']} | {tot['strict_new']} | {tot['window']} | {tot['window_new']} |"
    )
    lines += [
        "",
        "Predicted world error (mm RMS over the main photos' dots, sigma 0.1 px) as extra photos of fixed cameras "
        "are added (largest single gain first):",
        "",
        "| extra photos | n | predicted mm: none -> each one more | first added | last added |",
        "|---|---|---|---|---|",
    ]
    summary = {}
    for label, ex in (
        ("strict (the finder's rule: what `plan` adds)", strict),
        ("window (strays allowed; not findable today)", window),
        ("hypothetical: every camera sees a 3 x 3 grid of each ADJACENT step", adjacent),
        ("hypothetical: every camera sees a 3 x 3 grid of EVERY step", every),
    ):
        cv = curve(site, plan, ex)
        summary[label] = (len(ex), cv[0][1], cv[-1][1])
        shown = cv if len(cv) <= 12 else cv[:6] + cv[-3:]
        lines.append(
            f"| {label} | {len(ex)} | {' -> '.join(f'{w:.2f}' for _, w, _ in shown)}"
            f"{' (...)' if len(cv) > 12 else ''} | {cv[1][2] if len(cv) > 1 else ''} | {cv[-1][2]} |"
        )
        print(label, len(ex), f"{cv[0][1]:.2f} -> {cv[-1][1]:.2f} mm", flush=True)
    lines += [""] + [
        f"- {label}: {n} photos, {a:.2f} -> {b:.2f} mm ({b / a:.2f}x)" for label, (n, a, b) in summary.items()
    ]
    # what the planner can do: close the loop (a first-step camera photographs the chain's end)
    lines += [
        "",
        "Planner options (every possible extra photo kept), moves against the plan's predicted world error:",
        "",
        "| plan | moves | steps | extra photos | predicted mm, main photos only | with the extra photos |",
        "|---|---|---|---|---|---|",
    ]
    variants = [("as planned (`plan --all-extra-photos`)", PlanOptions(all_extra_photos=True))]
    variants.append(("`plan --close-loop`", PlanOptions(all_extra_photos=True, close_loop=True)))
    variants += [
        (f"revisit {n} at the end", PlanOptions(all_extra_photos=True, revisit=(n,))) for n in plan.steps[0].cameras
    ]
    for label, opt in variants:
        p = plan_site(site, opt)
        lines.append(
            f"| {label} | {p.moves_total} | {len(p.steps)} | {', '.join(c.name for c in p.extra_photos) or '-'} "
            f"| {p.stats.get('predicted_without_mm', float('nan')):.2f} "
            f"| {p.stats.get('predicted_with_mm', float('nan')):.2f} |"
        )
        print(lines[-1], flush=True)
    lines.append(f"- run time {time.perf_counter() - t0:.0f} s, load (1 min) {os.getloadavg()[0]:.1f}")
    text = "\n".join(lines)
    print(text)
    if args.md:
        pathlib.Path(args.md).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
