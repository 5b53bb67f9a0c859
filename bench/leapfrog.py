"""Leapfrog planning benchmark: shared tile blocks vs the planners before them, and plan cost on large floors.

Every site is planned, in one run, by

- **fresh**: issue 15's yardstick, 4 fresh tiles per camera (4 x cameras moves; not a plan);
- **naive**: a real plan of that idea: the cameras in the site file's order, every camera's tiles laid
  afresh (one anchor tile kept from the previous step), one step per photo;
- **greedy**: the simple greedy set-cover planner of issue 15: 2 x 2-tile blocks that the most cameras
  still unserved see whole, on a shortest tour of their centres, chained from the tiles left in place
  (``PlanOptions(strategy="greedy")``, the same transitions as ours);
- **previous**: the planner before shared blocks, one camera after the other along site and
  travelling-salesman orders (``strategy="cameras"``; it gets this branch's fixes: no lift-and-relay
  at the same pose, exact visibility of dots crossing a camera's principal plane);
- **main**: main's planner, ``PlanOptions()`` of the checkout given with ``--main-tree`` (in a child
  process, right before ours; without it: this tree with ``improve=0, tie_break=0``: the beam
  search's plans, as main's before the local search was on by default);
- **ours**: ``PlanOptions()`` (``strategy="auto"``: block sequences from a beam search over a set
  cover of the cameras by shared blocks, and the camera orders, the plan moving fewest tiles kept;
  then the exact local search, keeping changes no less accurate than the beam search's plan, and
  the accuracy tie-break; photos their own Tsai would refuse rank after every other plan).

The baselines (naive, greedy, previous) run without the local search and the tie-break.

On the corridor and junction sites a **lower bound** on the moves of any valid plan is printed
beside them (:mod:`core.plan.leapfrog.bound`: the fewest tile placements a connected chain of grids
can use, an integer programme solved for ``--bound-s`` seconds; '+' marks HiGHS's bound at the time
limit, below the true minimum): where it exceeds 0.6 x fresh, no plan can meet that target.

Every plan is checked with ``validate_plan`` (grids, strays, walls, inventory, the adjoinment chain).
Predicted world error: the RMS length of the floor error over every planned dot of the main photos
(joint network covariance from the plan, 0.1 px dots, no survey tiles; ``plan`` writes the error over
all photos into survey.json), and "view": the same over every lattice dot each camera sees fully,
grid or not (what small grids give away). Large floors: ``plan_site`` in a child process, wall and CPU
seconds and peak memory.

Run: ``.venv/bin/python bench/leapfrog.py [--quick] [--skip-large] [--bound-s 90]``. Deterministic (seeded sites).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from domino_grid.core.calib.network_solver import NetworkProblem, predict_network
from domino_grid.core.plan.layout import build_lattice_map
from domino_grid.core.plan.leapfrog import PlanOptions, analyse_view, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.bound import moves_lower_bound
from domino_grid.core.plan.leapfrog.extras import network_photos
from domino_grid.core.plan.prediction import (
    DEFAULT_SIGMA_PX,
    backprojection_std_mm,
    joint_dot_std_by_photo_mm,
    pooled_rms,
)
from domino_grid.core.plan.site import Inventory, Site, SiteCamera
from domino_grid.core.sim import planning_sites as ps
from domino_grid.core.sim.sample_site import compact_site, grid_site, sample_site

_PLAIN = dict(improve=0, tie_break=0)  # the baselines: no local search, no accuracy tie-break
NAIVE = PlanOptions(
    strategy="cameras", order="site", reuse=False, merge=False, lookahead=0, future_weight=0.0, **_PLAIN
)
PLANNERS = (
    ("naive", NAIVE),
    ("greedy", PlanOptions(strategy="greedy", **_PLAIN)),
    ("previous", PlanOptions(strategy="cameras", **_PLAIN)),
    ("main", None),  # main's planner: PlanOptions() of the --main-tree checkout, in a child process
    ("ours", PlanOptions()),  # the local search and the tie-break, guarded (on by default)
)


def main_here() -> PlanOptions:
    """Main's plans when no --main-tree is given: this tree without the local search and the accuracy
    tie-break (the beam search's plans). A function: an older main's PlanOptions has neither."""
    return PlanOptions(**_PLAIN)


def predicted_mm(site, plan) -> tuple[float, float]:
    """(RMS world error over the main photos' dots, the same over all fully seen lattice dots), mm."""
    photos = network_photos(site, plan.cameras)
    if not photos:
        return float("nan"), float("nan")
    cov = predict_network(
        NetworkProblem(photos=tuple(photos), placements=tuple(plan.placements), target=plan.target), DEFAULT_SIGMA_PX
    )
    dots = pooled_rms(joint_dot_std_by_photo_mm(photos, cov))
    lmap = build_lattice_map(site.floor_m, site.walls_m, site.lattice)
    pairs = []
    for j, ph in enumerate(photos):
        v = analyse_view(ph.name, ph.initial_camera, lmap, site.walls_m, site.wall_height_m)
        a, b = np.nonzero(v.full_w)
        if not len(a):
            continue
        xy = lmap.cell_centres_m()[a + v.a0, b + v.b0]
        if len(xy) > 60:
            xy = xy[np.linspace(0, len(xy) - 1, 60).astype(int)]
        uv = ph.initial_camera.project(np.column_stack([xy, np.zeros(len(xy))]))
        _, std = backprojection_std_mm(ph.initial_camera, cov.camera_cov[j], len(cov.camera_cov[j]), uv, per_axis=False)
        pairs.append((float(np.sqrt(np.mean(std**2))), len(std)))
    return dots, pooled_rms(pairs)


#: sites whose lower bound on moves is computed (corridors and junctions: where 0.6 x fresh is in doubt)
BOUND_SITES = ("L corridor", "T junction", "hall, seed 1")


def overlap_cases(quick: bool):
    """(label, site expression) of the sites whose views overlap (expressions: a child process of
    another checkout builds the same site)."""
    cases = [
        ("hall 15 x 11 m, pillar, 9 cams on 4 walls", "ps.hall_site(0)"),
        ("L corridor 12 + 10 m, 6 cams, shared doors", "ps.l_corridor_site(0)"),
        ("T junction of 3 m corridors, 12 cams", "ps.t_junction_site(0)"),
        ("L corridor, 6 cams spread along it", "ps.l_corridor_even_site(0)"),
        ("T junction, 12 cams spread along it", "ps.t_junction_even_site(0)"),
        ("4-wall room 10 x 8 m, 8 cams", "ps.room_site(0)"),
    ]
    if not quick:
        cases += [
            ("hall, seed 1", "ps.hall_site(1)"),
            ("hall, seed 2", "ps.hall_site(2)"),
            ("L corridor, seed 1", "ps.l_corridor_site(1)"),
            ("T junction, seed 1", "ps.t_junction_site(1)"),
            ("T junction, seed 2", "ps.t_junction_site(2)"),
            ("L corridor, spread along it, seed 1", "ps.l_corridor_even_site(1)"),
            ("T junction, spread along them, seed 1", "ps.t_junction_even_site(1)"),
            ("room, seed 1", "ps.room_site(1)"),
            ("room, seed 2", "ps.room_site(2)"),
            ("compact room 8 x 6 m, 6 cams", "compact_site(6, seed=0)"),
            ("compact room 8 x 6 m, 10 cams", "compact_site(10, seed=1)"),
        ]
    return cases


def barely_cases(quick: bool):
    cases = [("sample (Fig. 4 style, 12 cams)", "sample_site(with_floorplan=False)")]
    if not quick:
        cases += [(f"office 3x3 rooms, 18 cams, seed {s}", f"grid_site(3, 3, seed={s})") for s in range(2)]
        cases += [("office 4x4 rooms, 32 cams", "grid_site(4, 4, cameras_per_room=2, seed=1)")]
    return cases


def make_site(expr: str):
    """The site of a case's expression (the planning_sites / sample_site generators only)."""
    return eval(expr, {"ps": ps, "compact_site": compact_site, "grid_site": grid_site, "sample_site": sample_site})


def planner_row(site, opt) -> dict:
    """Plan ``site`` with ``opt`` and measure the plan (CPU and wall seconds of ``plan_site`` alone)."""
    t, c = time.perf_counter(), time.process_time()
    plan = plan_site(site, opt)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    problems = validate_plan(site, plan)
    dots, view = predicted_mm(site, plan)
    return {
        "moves": plan.moves_total,
        "steps": len(plan.steps),
        "carry": plan.carry_m_total,
        "t": dt,
        "cpu": dc,
        "dots": dots,
        "view": view,
        "ok": not problems and not plan.unplanned,
        "max_cams": max((len(s.cameras) for s in plan.steps), default=0),
        "extra": len(plan.extra_photos),
        # per step: grid / relay / blank tiles laid and whether a photo is taken (None: a tree without roles)
        "roles": _roles(plan),
    }


def _roles(plan) -> list | None:
    try:  # (main's checkout in a child process may predate core.plan.leapfrog.roles)
        from domino_grid.core.plan.leapfrog.roles import step_roles
    except ImportError:
        return None
    return [[r.grid, r.relay, r.blank, bool(r.photos)] for r in step_roles(plan)]


def _child_row(expr: str) -> None:
    """(--child-row) the row of PlanOptions() on the site of ``expr``, as JSON on stdout."""
    import domino_grid.core.calib.network_solver  # noqa: F401  (imported before the clock starts)

    site = make_site(expr)
    plan_site(site, PlanOptions(predict=False))  # warm-up: module-level caches, as in the parent
    print(json.dumps(planner_row(site, PlanOptions())))


def _child_big() -> None:
    """(--child-big) plan_site(PlanOptions(predict=False)) of the 200-camera office: wall s, CPU s,
    peak MB, moves, cameras planned, as JSON on stdout."""
    site = grid_site(10, 10, cameras_per_room=2, seed=0)
    t, c = time.perf_counter(), time.process_time()
    plan = plan_site(site, PlanOptions(predict=False))
    mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps([time.perf_counter() - t, time.process_time() - c, mb, plan.moves_total, len(plan.cameras)]))


def tree_big(tree: str) -> list:
    """The 200-camera timing (:func:`_child_big`) of the planner of the checkout ``tree``."""
    return _in_tree(tree, ["--child-big"])


def _in_tree(tree: str, args: list[str]):
    with tempfile.TemporaryDirectory() as d:
        os.symlink(os.path.abspath(tree), os.path.join(d, "domino_grid"))
        env = dict(os.environ, PYTHONPATH=d)
        out = subprocess.run(
            [sys.executable, os.path.abspath(__file__), *args], env=env, capture_output=True, text=True, check=True
        ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main_row(tree: str, expr: str) -> dict:
    """The row of main's planner: this script's --child-row run against the checkout ``tree``."""
    return _in_tree(tree, ["--child-row", expr])


def run_site(label: str, expr: str, bound_s: float = 0.0, main_tree: str | None = None) -> dict:
    site = make_site(expr)
    n = len(site.cameras)
    row = {"label": label, "n": n, "fresh": 4 * n, "bound": None}
    if bound_s > 0 and label.startswith(BOUND_SITES):
        row["bound"] = moves_lower_bound(site, time_limit_s=bound_s)
    for name, opt in PLANNERS:
        if name == "main":
            row[name] = main_row(main_tree, expr) if main_tree else planner_row(site, main_here())
        else:
            row[name] = planner_row(site, opt)
    return row


def _print_rows(rows, kind: str) -> bool:
    ok_all = True
    hdr = (
        f"{'site':44s} {'n':>2s} | {'fresh':>5s} | {'naive':>9s} | {'greedy':>9s} | {'previous':>9s} | {'main':>9s} | "
        f"{'ours':>9s} {'/fresh':>6s} {'cams/st':>7s} {'xtra':>4s} | {'bound':>5s} {'/fresh':>6s} | "
        f"{'carried m g/p/o':>17s} | {'CPU s main/ours':>15s} | valid"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        o, g, p, nv, m = r["ours"], r["greedy"], r["previous"], r["naive"], r["main"]
        valid = all(r[k]["ok"] for k, _ in PLANNERS)
        if kind == "overlap":  # fewer than greedy, or both at the minimum: one 4-tile block for all
            target = o["moves"] <= 0.6 * r["fresh"] and (o["moves"] < g["moves"] or o["moves"] == 4)
        else:
            target = o["moves"] <= p["moves"]
        ok_all &= valid and target
        b = r["bound"]
        bound = f"{b.moves:4d}{'' if b.exact else '+'} {b.moves / r['fresh']:6.2f}" if b else f"{'-':>5s} {'':6s}"
        out_of_reach = b is not None and b.moves > 0.6 * r["fresh"]
        print(
            f"{r['label']:44s} {r['n']:2d} | {r['fresh']:5d} | {nv['moves']:4d}/{nv['steps']:<4d} | "
            f"{g['moves']:4d}/{g['steps']:<4d} | {p['moves']:4d}/{p['steps']:<4d} | {m['moves']:4d}/{m['steps']:<4d} | "
            f"{o['moves']:4d}/{o['steps']:<4d} "
            f"{o['moves'] / r['fresh']:6.2f} {o['max_cams']:7d} {o['extra']:4d} | {bound} | "
            f"{g['carry']:5.0f}/{p['carry']:5.0f}/{o['carry']:<5.0f} | {m['cpu']:7.1f}/{o['cpu']:<7.1f} | "
            f"{'yes' if valid else 'NO'}{'' if target else ' (target missed)'}"
            f"{' (0.6 x fresh out of reach: bound)' if out_of_reach else ''}"
        )
    print()
    print(f"{'predicted world error, mm: dots / view':44s}    | " + " | ".join(f"{k:>11s}" for k, _ in PLANNERS))
    for r in rows:
        cells = " | ".join(f"{r[k]['dots']:5.1f}/{r[k]['view']:<5.1f}" for k, _ in PLANNERS)
        print(f"{r['label']:44s}    | {cells}")
    print()
    missed = [r for r in rows if kind == "overlap" and r["ours"]["moves"] > 0.6 * r["fresh"]]
    if missed:
        print("Where ours' moves go on the sites above 0.6 x fresh (core.plan.leapfrog.roles): tiles laid per step")
        print(
            "as grid+relay+blank (grid: dots on a photo's grid; relay: dotted, on no grid; blank: no dots); * transit"
        )
        for r in missed:
            roles = r["ours"]["roles"]
            tot = [sum(x[k] for x in roles) for k in range(3)]
            steps = " ".join(f"{g}+{rl}+{b}{'' if ph else '*'}" for g, rl, b, ph in roles)
            print(
                f"{r['label']:44s} {r['ours']['moves']:3d} = {tot[0]:2d} grid + {tot[1]:2d} relay + {tot[2]:2d} blank | {steps}"
            )
        print()
    return ok_all


# ----------------------------------------------------------------------------- large floors
def _cluster_cams(n: int, centre, seed: int, prefix: str = "cam"):
    rng = np.random.default_rng(seed)
    cams = []
    for k in range(n):
        a = 2 * np.pi * k / n + rng.uniform(-0.3, 0.3)
        pos = np.asarray(centre) + rng.uniform(4.0, 5.0) * np.array([np.cos(a), np.sin(a)])
        look = np.asarray(centre) + rng.uniform(-0.8, 0.8, 2)
        cams.append(
            SiteCamera(
                f"{prefix}{k:03d}", (pos[0], pos[1], 2.8), (look[0], look[1], 0.0), 0.0, (640, 480), (0.0074,) * 2, 6.0
            )
        )
    return tuple(cams)


def _square(size_m: float):
    return np.array([[0, 0], [size_m, 0], [size_m, size_m], [0, size_m]], float)


def _child(site, opt, q) -> None:
    t, c = time.perf_counter(), time.process_time()
    plan = plan_site(site, opt)
    q.put(
        (
            time.perf_counter() - t,
            time.process_time() - c,
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            plan.moves_total,
            len(plan.cameras),
            len(plan.unplanned),
            plan.stats.get("roi_cells"),
            plan.stats.get("map_cells"),
        )
    )


def measure(site, opt=PlanOptions(predict=False)):
    """(wall s, CPU s, peak MB, moves, planned, unplanned, roi cells, map cells) of plan_site in a child."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(site, opt, q))
    p.start()
    out = q.get()
    p.join()
    return out


def large_floors() -> None:
    inv = Inventory(8, 2, 1, 1)
    cams5 = _cluster_cams(5, (50.0, 50.0), 0)
    cases = [
        ("5 cams, 100 x 100 m floor", Site(_square(100.0), np.zeros((0, 2, 2)), cams5, inv)),
        ("5 cams (the same), 1 km x 1 km floor", Site(_square(1000.0), np.zeros((0, 2, 2)), cams5, inv)),
        ("50 cams in 10 groups, 100 x 100 m floor", ps.large_floor_site(50, size_m=100.0)),
        ("50 cams in 10 groups, 1 km x 1 km floor", ps.large_floor_site(50, size_m=1000.0)),
    ]
    print("Large floors (plan_site without prediction, in a child process; CPU = user + system of that process)")
    print(
        f"{'site':42s} | {'wall s':>7s} | {'CPU s':>6s} | {'peak MB':>7s} | {'moves':>5s} | planned | map cells / used"
    )
    for label, site in cases:
        wall, cpu, mb, moves, planned, unpl, roi, cells = measure(site)
        print(
            f"{label:42s} | {wall:7.1f} | {cpu:6.1f} | {mb:7.0f} | {moves:5d} | {planned:2d}/{planned + unpl:<2d}   | "
            f"{cells:,} / {roi:,}"
        )
    print()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the four overlapping sites and the sample site only")
    ap.add_argument("--skip-large", action="store_true", help="skip the 200-camera and large-floor timings")
    ap.add_argument(
        "--bound-s", type=float, default=90.0, help="seconds for each corridor site's lower bound (0: skip bounds)"
    )
    ap.add_argument(
        "--main-tree",
        default=None,
        help="checkout of main whose planner fills the 'main' column (timed in a child process, interleaved); "
        "without it the column is this tree with PlanOptions(improve=0, tie_break=0)",
    )
    ap.add_argument("--child-row", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-big", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child_row:
        _child_row(args.child_row)
        return 0
    if args.child_big:
        _child_big()
        return 0
    print(f"main column: {args.main_tree or 'this tree, PlanOptions(improve=0, tie_break=0)'}")
    print("Sites whose views overlap (moves/steps; targets: ours <= 0.6 x fresh and fewer than greedy)")
    print("bound: no valid plan moves fewer tiles (core.plan.leapfrog.bound; '+': HiGHS's bound at the time limit)")
    rows = [run_site(label, expr, args.bound_s, args.main_tree) for label, expr in overlap_cases(args.quick)]
    ok = _print_rows(rows, "overlap")
    print("Sites whose views barely overlap (target: ours no more moves than previous)")
    ok &= _print_rows(
        [run_site(label, expr, 0.0, args.main_tree) for label, expr in barely_cases(args.quick)], "barely"
    )
    if not args.skip_large:
        big = grid_site(10, 10, cameras_per_room=2, seed=0)
        print("Planning time, 200 cameras (10 x 10 rooms, 60 x 60 m, 364 walls), interleaved runs, no prediction")
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        for rep in range(2):
            for name, tree in (("previous", None), ("main", args.main_tree or here), ("ours", here)):
                if tree is None:
                    wall, cpu, mb, moves, planned, unpl, _, _ = measure(
                        big, PlanOptions(strategy="cameras", predict=False)
                    )
                else:
                    wall, cpu, mb, moves, planned = tree_big(tree)
                print(
                    f"  run {rep + 1} {name:9s}: {wall:6.1f} s wall, {cpu:6.1f} s CPU, {mb:5.0f} MB, {moves} moves, {planned}/200 planned"
                )
        print()
        large_floors()
    print(f"targets on these sites: {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
